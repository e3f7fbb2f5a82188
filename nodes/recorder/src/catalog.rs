//! The message types a bag can hold: every type of the `v2x-msgs` crate (the v2x
//! interfaces, `rosgraph_msgs/Clock`, `rcl_interfaces/Log` and their dependencies).

use std::collections::BTreeMap;
use std::sync::OnceLock;

use v2x_msgs::{visit_all, MessageVisitor, RosMessage};

/// One message type: its names and rosbag2's `ros2msg` definition text.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MessageType {
    /// Package, e.g. `v2x_msgs`.
    pub package: &'static str,
    /// Name inside the package, e.g. `VehicleState`.
    pub name: &'static str,
    /// ROS name, e.g. `v2x_msgs/msg/VehicleState` (the MCAP schema name).
    pub type_name: &'static str,
    /// The `.msg` text and those of its dependencies, in rosbag2's concatenated format.
    pub definition: &'static str,
}

impl MessageType {
    /// The type of `M`.
    pub fn of<M: RosMessage>() -> Self {
        Self {
            package: M::PACKAGE,
            name: M::NAME,
            type_name: M::TYPE_NAME,
            definition: M::DEFINITION,
        }
    }

    /// The DDS type name ROS 2 uses on the wire, e.g. `v2x_msgs::msg::dds_::VehicleState_`.
    pub fn dds_type_name(&self) -> String {
        ros2_client::MessageTypeName::new(self.package, self.name).dds_msg_type()
    }
}

struct Collect(BTreeMap<&'static str, MessageType>);

impl MessageVisitor for Collect {
    fn visit<M: RosMessage>(&mut self) {
        self.0.insert(M::TYPE_NAME, MessageType::of::<M>());
    }
}

fn all() -> &'static BTreeMap<&'static str, MessageType> {
    static TYPES: OnceLock<BTreeMap<&'static str, MessageType>> = OnceLock::new();
    TYPES.get_or_init(|| {
        let mut collect = Collect(BTreeMap::new());
        visit_all(&mut collect);
        collect.0
    })
}

/// The type named `type_name` (`pkg/msg/Type`), if the crate knows it.
pub fn lookup(type_name: &str) -> Option<MessageType> {
    all().get(type_name).copied()
}

#[cfg(test)]
mod tests {
    use super::*;
    use v2x_msgs::msg::NegotiationRecord;
    use v2x_msgs::rcl_interfaces::Log;

    #[test]
    fn lookup_finds_project_and_common_types() {
        let t = lookup("v2x_msgs/msg/NegotiationRecord").unwrap();
        assert_eq!(t, MessageType::of::<NegotiationRecord>());
        assert_eq!(t.dds_type_name(), "v2x_msgs::msg::dds_::NegotiationRecord_");
        // Dependencies follow the main text, each after a delimiter line.
        assert!(t.definition.contains("\nMSG: std_msgs/Header\n"), "{}", t.definition);
        assert!(t.definition.contains("\nMSG: v2x_msgs/PairConsistency\n"));
        assert_eq!(lookup("rcl_interfaces/msg/Log"), Some(MessageType::of::<Log>()));
        assert!(lookup("rosgraph_msgs/msg/Clock").is_some());
        assert_eq!(lookup("v2x_msgs/msg/Nope"), None);
    }
}
