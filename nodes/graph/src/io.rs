//! What passes between a node's logic and its DDS loop: the topics a node declares
//! ([`Input`], [`Output`]), the messages it is handed ([`Event`]) and what it hands back
//! ([`Outputs`]), and the contract of a node's logic ([`Logic`]). No DDS here: the logic
//! of every node is plain code that unit tests drive directly.

use std::time::Instant;

use async_trait::async_trait;
use v2x_msgs::msg::{
    self, AccelerationCommandArray, GroupAssignment, NegotiationRecord, PassOrder,
    PassOrderViewpoint, ReasonerExchange,
};
use v2x_msgs::visualization_msgs::MarkerArray;

use crate::health::Status;

/// A topic a node can subscribe to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Input {
    /// `/v2x/map`.
    Map,
    /// `/v2x/vehicle_states`.
    States,
    /// `/v2x/groups`.
    Groups,
    /// `/v2x/negotiation/viewpoints`.
    Viewpoints,
    /// `/v2x/negotiation/local_orders`.
    LocalOrders,
    /// `/v2x/pass_order`.
    PassOrder,
}

/// A message received on one of the [`Input`] topics.
#[derive(Debug, Clone)]
pub enum Event {
    /// On [`Input::Map`].
    Map(msg::IntersectionMap),
    /// On [`Input::States`].
    States(msg::VehicleStateArray),
    /// On [`Input::Groups`].
    Groups(GroupAssignment),
    /// On [`Input::Viewpoints`].
    Viewpoint(PassOrderViewpoint),
    /// On [`Input::LocalOrders`].
    LocalOrder(PassOrder),
    /// On [`Input::PassOrder`].
    PassOrder(PassOrder),
}

/// A topic a node can publish, in the order a node's [`Outputs`] are published
/// (records before the orders they led to).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Output {
    /// `/v2x/groups`: [`Outputs::groups`].
    Groups,
    /// `/v2x/negotiation/viewpoints`: [`Outputs::viewpoints`].
    Viewpoints,
    /// `/v2x/negotiation/exchanges`: [`Outputs::exchanges`].
    Exchanges,
    /// `/v2x/negotiation/records`: [`Outputs::records`].
    Records,
    /// `/v2x/negotiation/local_orders`: [`Outputs::local_orders`].
    LocalOrders,
    /// `/v2x/pass_order`: [`Outputs::pass_orders`].
    PassOrder,
    /// `/v2x/acceleration_commands`: [`Outputs::commands`].
    Commands,
    /// `/v2x/markers`: [`Outputs::markers`].
    Markers,
}

/// A node's logic: what it takes and gives, and how it handles each message.
#[async_trait]
pub trait Logic: Send {
    /// The ROS node name.
    const NAME: &'static str;
    /// The topics it subscribes to; it is handed only [`Event`]s of these.
    const INPUTS: &'static [Input];
    /// The topics it publishes; any other field of its [`Outputs`] stays empty.
    const OUTPUTS: &'static [Output];
    /// Handles one message received at `now`.
    async fn handle(&mut self, event: Event, now: Instant) -> Outputs;
    /// Checks timeouts at `now` (called every few tens of milliseconds).
    async fn tick(&mut self, now: Instant) -> Outputs;
    /// What this logic alone knows of its health at `now`, beside what the DDS loop
    /// measures for every node (input ages, [`Incident`]s, negotiation latency); published
    /// on `/diagnostics` once a second. None by default.
    fn diagnostics(&self, _now: Instant) -> Vec<Status> {
        Vec::new()
    }
}

/// Something that went wrong while handling an event, counted on `/diagnostics`
/// (the line that explains it goes to the log).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Incident {
    /// A message was refused (invalid, stale, of an unknown vehicle).
    Rejected,
    /// A deadline passed: a timeout decided instead of the messages waited for.
    DeadlineMiss,
}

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
    /// Scene markers.
    pub markers: Vec<MarkerArray>,
    /// What went wrong, for `/diagnostics`.
    pub incidents: Vec<Incident>,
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

    /// Adds a warning about a refused message, counted as [`Incident::Rejected`].
    pub fn rejected(&mut self, line: impl Into<String>) {
        self.incidents.push(Incident::Rejected);
        self.warn(line);
    }

    /// Adds a warning about a missed deadline, counted as [`Incident::DeadlineMiss`].
    pub fn missed(&mut self, line: impl Into<String>) {
        self.incidents.push(Incident::DeadlineMiss);
        self.warn(line);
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
        self.markers.extend(other.markers);
        self.incidents.extend(other.incidents);
        self.log.extend(other.log);
    }
}
