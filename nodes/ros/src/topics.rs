//! Every topic of the v2x graph, defined once: name, message type and QoS.
//!
//! `docs/TOPICS.md` describes the same table for people; a test checks that the two agree.
//! Publishers and subscriptions of a topic both use its profile, so a late-joining
//! subscription of a transient-local topic gets the samples in force.

use std::borrow::Cow;
use std::marker::PhantomData;
use std::time::Duration;

use ros2_client::qos::{Durability, History, Reliability, WhenFull};
use ros2_client::QosProfile;
use v2x_msgs::diagnostic_msgs::DiagnosticArray;
use v2x_msgs::msg::{
    AccelerationCommandArray, EpisodeStatus, GroupAssignment, IntersectionMap, NegotiationRecord,
    PassOrder, PassOrderViewpoint, ReasonerExchange, VehicleStateArray,
};
use v2x_msgs::rosgraph_msgs::Clock;
use v2x_msgs::visualization_msgs::MarkerArray;
use v2x_msgs::RosMessage;

/// A topic: its name (absolute, or relative to the node's namespace), its message type
/// `M` and the QoS both ends use.
#[derive(Debug, Clone, PartialEq)]
pub struct Topic<M> {
    name: Cow<'static, str>,
    qos: QosProfile,
    message: PhantomData<fn() -> M>,
}

impl<M: RosMessage> Topic<M> {
    /// A topic with a fixed name, usable in `const` items.
    pub const fn new(name: &'static str, qos: QosProfile) -> Self {
        Self {
            name: Cow::Borrowed(name),
            qos,
            message: PhantomData,
        }
    }

    /// A topic whose name is only known at run time (e.g. from the command line).
    pub fn with_name(name: impl Into<String>, qos: QosProfile) -> Self {
        Self {
            name: Cow::Owned(name.into()),
            qos,
            message: PhantomData,
        }
    }

    /// The same type and QoS under another name (a remapping).
    #[must_use]
    pub fn renamed(&self, name: impl Into<String>) -> Self {
        Self::with_name(name, self.qos.clone())
    }

    /// The ROS topic name, e.g. `/v2x/map`.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The QoS profile of both ends.
    pub fn qos(&self) -> &QosProfile {
        &self.qos
    }

    /// The ROS message type, e.g. `v2x_msgs/msg/IntersectionMap`.
    pub fn type_name(&self) -> &'static str {
        M::TYPE_NAME
    }
}

const fn reliable(depth: usize) -> QosProfile {
    QosProfile::subscription_default()
        .reliability(Reliability::Reliable {
            when_full: WhenFull::Wait(Duration::from_millis(100)),
        })
        .history(History::KeepLast { depth })
}

/// Reliable, volatile, keep last 10: streams where every sample matters while both ends
/// are up (commands, status). Compatible with rclpy's default profile.
pub const STREAM_QOS: QosProfile = reliable(10);

/// Reliable, volatile, keep last 100: events that come in bursts (the records of a
/// negotiation round).
pub const EVENT_QOS: QosProfile = reliable(100);

/// Reliable, transient local, keep last 10: the vehicle states. A node that joins late
/// (the lock-step bridge holds step 0 until its commands come) still gets the steps it
/// missed, so a run does not depend on the order the processes start in.
pub const STATES_QOS: QosProfile = reliable(10).durability(Durability::TransientLocal);

/// Reliable, transient local, keep last 100: the viewpoints, which a group's
/// coordinator must get even if it matched a member's writer late.
pub const VIEWPOINTS_QOS: QosProfile = reliable(100).durability(Durability::TransientLocal);

/// Reliable, transient local, keep last 1: the value in force (map, groups, pass order),
/// delivered to subscriptions that join late. Subscribers must ask for transient local
/// too (rclpy: `DurabilityPolicy.TRANSIENT_LOCAL`).
pub const LATCHED_QOS: QosProfile = reliable(1).durability(Durability::TransientLocal);

/// Reliable, transient local, keep last 8 per writer: the orders in force below the RSU,
/// one writer per vehicle agent.
pub const LOCAL_ORDERS_QOS: QosProfile = reliable(8).durability(Durability::TransientLocal);

/// Reliable, volatile, keep last 1: the simulation clock (a best-effort subscription,
/// as rclpy's time source uses, matches it).
pub const CLOCK_QOS: QosProfile = reliable(1);

/// Bridge -> all: the intersection's routes, once per episode.
pub const MAP: Topic<IntersectionMap> = Topic::new("/v2x/map", LATCHED_QOS);

/// Bridge -> all: every vehicle's state, every simulation step.
pub const VEHICLE_STATES: Topic<VehicleStateArray> = Topic::new("/v2x/vehicle_states", STATES_QOS);

/// Bridge -> all: episode progress (crashes, cleared vehicles, the end), every step.
pub const EPISODE_STATUS: Topic<EpisodeStatus> = Topic::new("/v2x/episode_status", STREAM_QOS);

/// Bridge -> all: simulation time, every step.
pub const CLOCK: Topic<Clock> = Topic::new("/clock", CLOCK_QOS);

/// group_divider -> vehicle agents, RSU, planner: the division in force.
pub const GROUPS: Topic<GroupAssignment> = Topic::new("/v2x/groups", LATCHED_QOS);

/// vehicle_agent -> vehicle agents of the same group: each vehicle's viewpoint per round.
pub const VIEWPOINTS: Topic<PassOrderViewpoint> =
    Topic::new("/v2x/negotiation/viewpoints", VIEWPOINTS_QOS);

/// vehicle_agent -> RSU, planner: orders settled below the RSU, a group's consensus
/// (SOURCE_INTRA_GROUP) or, in IVD mode, a vehicle's own (SOURCE_INDIVIDUAL).
pub const LOCAL_ORDERS: Topic<PassOrder> =
    Topic::new("/v2x/negotiation/local_orders", LOCAL_ORDERS_QOS);

/// vehicle_agent and rsu_negotiator -> recorder, analysis: one record per round.
pub const NEGOTIATION_RECORDS: Topic<NegotiationRecord> =
    Topic::new("/v2x/negotiation/records", EVENT_QOS);

/// vehicle_agent and rsu_negotiator -> recorder, experiment runner: every exchange of an
/// LLM reasoner with its model (none with the rule reasoner).
pub const REASONER_EXCHANGES: Topic<ReasonerExchange> =
    Topic::new("/v2x/negotiation/exchanges", EVENT_QOS);

/// rsu_negotiator -> planner: the global pass order in force.
pub const PASS_ORDER: Topic<PassOrder> = Topic::new("/v2x/pass_order", LATCHED_QOS);

/// action_planner -> bridge: accelerations for the step the states were from.
pub const ACCELERATION_COMMANDS: Topic<AccelerationCommandArray> =
    Topic::new("/v2x/acceleration_commands", STREAM_QOS);

/// graph_visualizer -> Foxglove, RViz, recorder: the scene as markers in the `map` frame
/// (vehicles by group with id and rank, conflict points, lanes, the RSU's order), one
/// array per states message.
pub const MARKERS: Topic<MarkerArray> = Topic::new("/v2x/markers", STREAM_QOS);

/// Every node -> operators' tools, recorder: each node's health (input ages, deadline
/// misses, rejected input, reasoner errors), once a second. The ROS-wide name, as
/// Autoware's and CARMA's nodes use.
pub const DIAGNOSTICS: Topic<DiagnosticArray> = Topic::new("/diagnostics", STREAM_QOS);

/// One row per topic of the graph, for documentation checks and tools.
#[derive(Debug, Clone, PartialEq)]
pub struct TopicInfo {
    /// Topic name.
    pub name: String,
    /// ROS message type.
    pub type_name: &'static str,
    /// QoS of both ends.
    pub qos: QosProfile,
}

impl<M: RosMessage> From<&Topic<M>> for TopicInfo {
    fn from(topic: &Topic<M>) -> Self {
        Self {
            name: topic.name().to_string(),
            type_name: M::TYPE_NAME,
            qos: topic.qos.clone(),
        }
    }
}

/// Every topic above.
pub fn all() -> Vec<TopicInfo> {
    vec![
        (&MAP).into(),
        (&VEHICLE_STATES).into(),
        (&EPISODE_STATUS).into(),
        (&CLOCK).into(),
        (&GROUPS).into(),
        (&VIEWPOINTS).into(),
        (&LOCAL_ORDERS).into(),
        (&NEGOTIATION_RECORDS).into(),
        (&REASONER_EXCHANGES).into(),
        (&PASS_ORDER).into(),
        (&ACCELERATION_COMMANDS).into(),
        (&MARKERS).into(),
        (&DIAGNOSTICS).into(),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_valid_unique_ros_names() {
        let mut names: Vec<String> = all().into_iter().map(|t| t.name).collect();
        for name in &names {
            assert!(
                ros2_client::Name::parse(name).is_ok_and(|n| n.is_absolute()),
                "{name}"
            );
        }
        let count = names.len();
        names.sort();
        names.dedup();
        assert_eq!(names.len(), count);
    }

    #[test]
    fn topics_docs_list_every_topic_with_its_type_and_durability() {
        let doc = include_str!("../../../docs/TOPICS.md");
        for t in all() {
            let row = doc
                .lines()
                .find(|l| l.starts_with(&format!("| `{}` ", t.name)))
                .unwrap_or_else(|| panic!("docs/TOPICS.md has no row for {}", t.name));
            assert!(row.contains(&format!("`{}`", t.type_name)), "{row}");
            let durability = match t.qos.durability {
                Durability::TransientLocal => "transient local",
                Durability::Volatile => "volatile",
            };
            assert!(row.contains(durability), "{row}");
            let History::KeepLast { depth } = t.qos.history else {
                panic!("{}", t.name)
            };
            assert!(row.contains(&format!("keep last {depth}")), "{row}");
            assert!(row.contains("reliable"), "{row}");
        }
    }

    #[test]
    fn renamed_keeps_type_and_qos() {
        let t = GROUPS.renamed("/test/groups");
        assert_eq!(t.name(), "/test/groups");
        assert_eq!(t.qos(), GROUPS.qos());
        assert_eq!(t.type_name(), "v2x_msgs/msg/GroupAssignment");
    }
}
