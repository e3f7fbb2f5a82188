//! The algorithm core of v2x-coop.
//!
//! Everything here is pure: callers hand in vehicle states (and later paths and
//! orders) and get results back. No DDS, no ROS, no files, no clocks. The ROS nodes
//! and the `v2x` command line are thin shells around this crate.
//!
//! Pipeline (paper Section III-A):
//! [`influence::direct_influence_matrix`] (Eq. 2) ->
//! [`cumulative::cumulative_influence`] (Eq. 3) ->
//! [`motif::motif_adjacency`] (Eq. 4) -> [`grouping::divide_groups`].
//!
//! Negotiation and planning (Sections III-B, III-C; `docs/NEGOTIATION.md`):
//! routes ([`map`]) -> [`conflict::ConflictMap`] -> [`conflict::Situation`] ->
//! [`negotiation::negotiate_group`] (V2V) -> [`negotiation::negotiate_global`] (V2I) ->
//! [`planner::plan`]; [`modes::decide`] runs IVD, IGN or I&IGN in one call, over any
//! [`negotiation::Reasoner`].
//!
//! Real time (`docs/ARCHITECTURE.md`, "Deadlines and fail-safes"):
//! [`mrm::minimal_risk_accel`] is what a vehicle does when its command lapses;
//! [`order_switch::switch_violations`] says whether a late order may replace the one in
//! force.
//!
//! Matrix convention everywhere: row `i` is the influencing vehicle, column `j`
//! the influenced one.

#![deny(missing_docs)]

pub mod conflict;
pub mod cumulative;
pub mod error;
pub mod footprint;
pub mod grouping;
pub mod influence;
pub mod kinematics;
pub mod map;
pub mod metrics;
pub mod modes;
pub mod motif;
pub mod mrm;
pub mod negotiation;
pub mod order_switch;
pub mod planner;
pub mod scc;
pub mod scene;
pub mod schedule;

pub use error::{CoreError, CoreResult};
pub use scene::{Scene, VehicleState};
