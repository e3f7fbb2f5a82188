//! The message types a bag can hold: every type of the `v2x-msgs` crate (the v2x
//! interfaces, `rosgraph_msgs/Clock`, `rcl_interfaces/Log` and their dependencies).

use std::collections::BTreeMap;
use std::sync::OnceLock;

use v2x_msgs::{visit_all, MessageVisitor, RosMessage};

/// One message type: its names and rosbag2's `ros2msg` definition text.
#[derive(Clone, Copy)]
pub struct MessageType {
    /// Package, e.g. `v2x_msgs`.
    pub package: &'static str,
    /// Name inside the package, e.g. `VehicleState`.
    pub name: &'static str,
    /// ROS name, e.g. `v2x_msgs/msg/VehicleState` (the MCAP schema name).
    pub type_name: &'static str,
    /// The `.msg` text and those of its dependencies, in rosbag2's concatenated format.
    pub definition: &'static str,
    serialized_len: fn(&[u8]) -> Option<usize>,
}

impl std::fmt::Debug for MessageType {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MessageType")
            .field("type_name", &self.type_name)
            .finish_non_exhaustive()
    }
}

impl PartialEq for MessageType {
    fn eq(&self, other: &Self) -> bool {
        self.type_name == other.type_name && self.definition == other.definition
    }
}

impl Eq for MessageType {}

/// Length of the message in `bytes` (encapsulation header included), decoded as `M`.
fn serialized_len<M: RosMessage>(bytes: &[u8]) -> Option<usize> {
    use ros2_client::dds::rustdds::serialization::deserialize_from_cdr_with_rep_id;
    use ros2_client::dds::rustdds::RepresentationIdentifier;
    let encoding = match bytes.get(..2)? {
        [0x00, 0x01] => RepresentationIdentifier::CDR_LE,
        [0x00, 0x00] => RepresentationIdentifier::CDR_BE,
        _ => return None,
    };
    let (_, used) = deserialize_from_cdr_with_rep_id::<M>(&bytes[4..], encoding).ok()?;
    Some(4 + used)
}

impl MessageType {
    /// The type of `M`.
    pub fn of<M: RosMessage>() -> Self {
        Self {
            package: M::PACKAGE,
            name: M::NAME,
            type_name: M::TYPE_NAME,
            definition: M::DEFINITION,
            serialized_len: serialized_len::<M>,
        }
    }

    /// `bytes` (a serialized message with its encapsulation header) without the end
    /// padding: DDS pads a payload to a multiple of 4 bytes and says how many bytes it
    /// added in the encapsulation options, which `rmw` strips (so rosbag2 stores the
    /// message without them) but RustDDS does not report. The padding is found by
    /// decoding; bytes that do not decode as this type are returned unchanged.
    pub fn without_end_padding<'a>(&self, bytes: &'a [u8]) -> &'a [u8] {
        match (self.serialized_len)(bytes) {
            Some(len) if len < bytes.len() && bytes.len() - len <= 3 => &bytes[..len],
            _ => bytes,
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
        assert!(
            t.definition.contains("\nMSG: std_msgs/Header\n"),
            "{}",
            t.definition
        );
        assert!(t.definition.contains("\nMSG: v2x_msgs/PairConsistency\n"));
        assert_eq!(
            lookup("rcl_interfaces/msg/Log"),
            Some(MessageType::of::<Log>())
        );
        assert!(lookup("rosgraph_msgs/msg/Clock").is_some());
        assert_eq!(lookup("v2x_msgs/msg/Nope"), None);
    }

    #[test]
    fn end_padding_is_cut_and_only_padding() {
        use v2x_msgs::msg::PairDecision;
        let t = MessageType::of::<PairDecision>();
        let m = PairDecision {
            first: "a".into(),
            second: "bc".into(),
        };
        let exact = v2x_msgs::to_cdr(&m).unwrap();
        assert_eq!(exact.len(), 19);
        let mut padded = exact.clone();
        padded.push(0);
        assert_eq!(t.without_end_padding(&padded), &exact[..]);
        assert_eq!(t.without_end_padding(&exact), &exact[..]);
        // Not a PairDecision (a truncated one): left alone.
        assert_eq!(t.without_end_padding(&exact[..10]), &exact[..10]);
    }
}
