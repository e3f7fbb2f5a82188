//! The five nodes of the v2x graph, as thin shells over `v2x-core`:
//!
//! | executable | logic | subscribes | publishes |
//! | --- | --- | --- | --- |
//! | `group_divider` | [`divider::GroupDivider`] | map, states | groups |
//! | `vehicle_agent` (one per vehicle) | [`agent::VehicleAgent`] | map, states, groups, viewpoints | viewpoints, local orders, records |
//! | `rsu_negotiator` | [`rsu::Rsu`] | map, states, groups, local orders | pass order, records |
//! | `action_planner` | [`planner::ActionPlanner`] | map, states, groups, local orders, pass order | commands |
//! | `graph_visualizer` | [`visualizer::Visualizer`] | map, states, groups, local orders, pass order | markers |
//!
//! Every node also publishes its health on `/diagnostics` once a second ([`health`]).
//!
//! Each logic struct is plain code driven by messages and a clock passed in, so unit
//! tests run it without DDS; it declares its topics and handles its messages through
//! [`io::Logic`], next to its own code. [`run::run_node`] is the one DDS loop around any
//! logic. Messages are converted to and from core types in [`convert`] only (one file per
//! message family); [`world::World`] keeps the map and the recent states of every node;
//! [`feed::DivisionFeed`] follows the divisions for the nodes that act once per division. Every output that derives from
//! states names the step or division it was computed from, so that a lock-step run is
//! the same whatever the DDS timing.
#![deny(missing_docs)]

pub mod agent;
pub mod convert;
pub mod divider;
pub mod error;
pub mod feed;
pub mod health;
pub mod io;
pub mod markers;
pub mod options;
pub mod params;
pub mod planner;
pub mod reasoner;
pub mod rsu;
pub mod run;
pub mod transcript;
pub mod visualizer;
pub mod world;

#[cfg(test)]
mod pipeline_tests;
#[cfg(test)]
pub(crate) mod testing;

pub use error::{ConfigError, InputError, InputResult};
pub use io::{Event, Logic, Outputs};
pub use options::DecisionArgs;
pub use reasoner::{make_reasoner, ReasonerArgs, ReasonerKind};
pub use v2x_core::modes::Mode;
