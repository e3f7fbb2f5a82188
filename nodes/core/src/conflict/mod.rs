//! Conflict points between vehicle paths, leader-follower pairs, and the
//! [`Situation`]: the serialisable conflict and following information that the
//! negotiation, the planner and the schedules work on.
//!
//! Three jobs, one file each, in the order the data flows: `geometry` finds the
//! crossings, merges and shared sections of two paths, once per set of routes; `map`
//! keeps them for a fixed set of routes ([`ConflictMap`]) and turns each control step's
//! progress into a [`Situation`] ([`ConflictMap::situation_at`]), remembering zone exits
//! with an [`ExitTracker`]; `situation` is the model itself and the precedences it
//! forces ([`Situation::forced_precedence`]).

mod geometry;
mod map;
mod situation;

pub use geometry::{
    pair_geometry, ConflictKind, ConflictOptions, PairGeometry, PathConflict, SharedSection,
};
pub use map::{analyze, ConflictMap, ExitTracker, Progress};
pub(crate) use situation::pair_key;
pub use situation::{
    Conflict, LeaderFollower, Precedence, PrecedenceReason, Situation, VehicleInfo, EDGE_TOLERANCE,
};
