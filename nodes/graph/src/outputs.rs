//! What a node's logic hands back to its DDS loop: messages to publish and lines to log.

use std::sync::Arc;

use v2x_msgs::msg::{
    AccelerationCommandArray, GroupAssignment, NegotiationRecord, PassOrder, PassOrderViewpoint,
    ReasonerExchange,
};

use crate::error::InputError;
use crate::world::{Frame, World};

/// How loud a log line is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Level {
    /// Details.
    Debug,
    /// Normal events.
    Info,
    /// Bad input that was ignored, timeouts, fallbacks.
    Warn,
}

/// The messages and log lines produced by one event.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Outputs {
    /// Group divisions.
    pub groups: Vec<GroupAssignment>,
    /// Viewpoints.
    pub viewpoints: Vec<PassOrderViewpoint>,
    /// Orders below the RSU (`/v2x/negotiation/local_orders`).
    pub local_orders: Vec<PassOrder>,
    /// Global orders (`/v2x/pass_order`).
    pub pass_orders: Vec<PassOrder>,
    /// Negotiation records.
    pub records: Vec<NegotiationRecord>,
    /// LLM exchanges.
    pub exchanges: Vec<ReasonerExchange>,
    /// Commands.
    pub commands: Vec<AccelerationCommandArray>,
    /// Lines to log.
    pub log: Vec<(Level, String)>,
}

impl Outputs {
    /// Adds a log line.
    pub fn note(&mut self, level: Level, line: impl Into<String>) {
        self.log.push((level, line.into()));
    }

    /// Adds a warning.
    pub fn warn(&mut self, line: impl Into<String>) {
        self.note(Level::Warn, line);
    }

    /// The warnings, for tests and summaries.
    pub fn warnings(&self) -> Vec<&str> {
        self.log
            .iter()
            .filter(|(l, _)| *l == Level::Warn)
            .map(|(_, s)| s.as_str())
            .collect()
    }

    /// Appends everything of `other`.
    pub fn extend(&mut self, other: Outputs) {
        self.groups.extend(other.groups);
        self.viewpoints.extend(other.viewpoints);
        self.local_orders.extend(other.local_orders);
        self.pass_orders.extend(other.pass_orders);
        self.records.extend(other.records);
        self.exchanges.extend(other.exchanges);
        self.commands.extend(other.commands);
        self.log.extend(other.log);
    }
}

/// Logs why a states message was not taken, at a level that fits the reason.
pub fn note_input_error(out: &mut Outputs, what: &str, e: &InputError) {
    let level = match e {
        InputError::NoMap | InputError::NoVehicles { .. } => Level::Info,
        _ => Level::Warn,
    };
    out.note(level, format!("{what} ignored: {e}"));
}

/// Feeds a map to `world`; returns the frames of states that waited for it.
pub fn take_map(
    world: &mut World,
    map: &v2x_msgs::msg::IntersectionMap,
    out: &mut Outputs,
) -> Vec<Arc<Frame>> {
    match world.set_map(map) {
        Ok(None) => Vec::new(),
        Ok(Some(replayed)) => {
            out.note(Level::Info, format!("map with {} routes", map.routes.len()));
            replayed
                .into_iter()
                .filter_map(|r| {
                    r.map_err(|e| note_input_error(out, "early states", &e))
                        .ok()
                })
                .collect()
        }
        Err(e) => {
            out.warn(format!("map ignored: {e}"));
            Vec::new()
        }
    }
}

/// Feeds states to `world`; the new frame, if they were taken.
pub fn take_states(
    world: &mut World,
    states: &v2x_msgs::msg::VehicleStateArray,
    out: &mut Outputs,
) -> Option<Arc<Frame>> {
    world
        .ingest(states)
        .map_err(|e| note_input_error(out, &format!("states of step {}", states.step), &e))
        .ok()
}
