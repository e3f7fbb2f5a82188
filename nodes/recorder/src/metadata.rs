//! rosbag2's bag metadata (`metadata.yaml`, and the MCAP metadata record `rosbag2`),
//! in the format of metadata version 9 (ROS 2 Jazzy).

use crate::qos::{profiles_yaml, OfferedQos};
use crate::yaml::Yaml;

/// The metadata version written (Jazzy's rosbag2).
pub const METADATA_VERSION: u32 = 9;

/// The ROS distribution the bag's types come from.
pub const ROS_DISTRO: &str = "jazzy";

/// One topic of a bag.
#[derive(Debug, Clone, PartialEq)]
pub struct TopicMetadata {
    /// Topic name, e.g. `/v2x/vehicle_states`.
    pub name: String,
    /// ROS type, e.g. `v2x_msgs/msg/VehicleStateArray`.
    pub type_name: String,
    /// Serialization format: `cdr`.
    pub serialization_format: String,
    /// The QoS its publishers offered.
    pub offered_qos_profiles: Vec<OfferedQos>,
    /// The RIHS01 type hash, "" when not known.
    pub type_description_hash: String,
    /// Messages recorded on the topic.
    pub message_count: u64,
}

/// What `metadata.yaml` says about a one-file MCAP bag.
#[derive(Debug, Clone, PartialEq)]
pub struct BagMetadata {
    /// The MCAP file, relative to the bag directory (`DIR_0.mcap`).
    pub relative_file_path: String,
    /// Log time of the first message, ns since the epoch (0 for an empty bag).
    pub starting_time_ns: u64,
    /// Last minus first log time, ns.
    pub duration_ns: u64,
    /// Messages in the bag.
    pub message_count: u64,
    /// The topics, in channel order.
    pub topics: Vec<TopicMetadata>,
}

impl BagMetadata {
    /// The mapping rosbag2 serializes (`rosbag2_bagfile_information` in `metadata.yaml`,
    /// and the `serialized_metadata` of the MCAP metadata record).
    pub(crate) fn to_yaml(&self) -> Yaml {
        let duration = || Yaml::Map(vec![("nanoseconds", Yaml::int(self.duration_ns))]);
        let start = || {
            Yaml::Map(vec![(
                "nanoseconds_since_epoch",
                Yaml::int(self.starting_time_ns),
            )])
        };
        let topics = self
            .topics
            .iter()
            .map(|t| {
                Yaml::Map(vec![
                    (
                        "topic_metadata",
                        Yaml::Map(vec![
                            ("name", Yaml::str(&t.name)),
                            ("type", Yaml::str(&t.type_name)),
                            ("serialization_format", Yaml::str(&t.serialization_format)),
                            (
                                "offered_qos_profiles",
                                profiles_yaml(&t.offered_qos_profiles),
                            ),
                            ("type_description_hash", Yaml::str(&t.type_description_hash)),
                        ]),
                    ),
                    ("message_count", Yaml::int(t.message_count)),
                ])
            })
            .collect();
        Yaml::Map(vec![
            ("version", Yaml::int(METADATA_VERSION)),
            ("storage_identifier", Yaml::str("mcap")),
            ("duration", duration()),
            ("starting_time", start()),
            ("message_count", Yaml::int(self.message_count)),
            ("topics_with_message_count", Yaml::Seq(topics)),
            ("compression_format", Yaml::str("")),
            ("compression_mode", Yaml::str("")),
            (
                "relative_file_paths",
                Yaml::Seq(vec![Yaml::str(&self.relative_file_path)]),
            ),
            (
                "files",
                Yaml::Seq(vec![Yaml::Map(vec![
                    ("path", Yaml::str(&self.relative_file_path)),
                    ("starting_time", start()),
                    ("duration", duration()),
                    ("message_count", Yaml::int(self.message_count)),
                ])]),
            ),
            ("custom_data", Yaml::Null),
            ("ros_distro", Yaml::str(ROS_DISTRO)),
        ])
    }

    /// The `serialized_metadata` value of the MCAP metadata record `rosbag2`.
    pub fn serialized_metadata(&self) -> String {
        self.to_yaml().to_document()
    }

    /// The text of `metadata.yaml`.
    pub fn metadata_yaml(&self) -> String {
        Yaml::Map(vec![("rosbag2_bagfile_information", self.to_yaml())]).to_document()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn metadata_yaml_has_rosbag2s_layout() {
        let meta = BagMetadata {
            relative_file_path: "run_0.mcap".into(),
            starting_time_ns: 1_700_000_000_000_000_000,
            duration_ns: 2_500_000_000,
            message_count: 7,
            topics: vec![TopicMetadata {
                name: "/clock".into(),
                type_name: "rosgraph_msgs/msg/Clock".into(),
                serialization_format: "cdr".into(),
                offered_qos_profiles: vec![],
                type_description_hash: String::new(),
                message_count: 7,
            }],
        };
        let text = meta.metadata_yaml();
        let want = "\
rosbag2_bagfile_information:
  version: 9
  storage_identifier: mcap
  duration:
    nanoseconds: 2500000000
  starting_time:
    nanoseconds_since_epoch: 1700000000000000000
  message_count: 7
  topics_with_message_count:
    - topic_metadata:
        name: /clock
        type: rosgraph_msgs/msg/Clock
        serialization_format: cdr
        offered_qos_profiles: []
        type_description_hash: \"\"
      message_count: 7
  compression_format: \"\"
  compression_mode: \"\"
  relative_file_paths:
    - run_0.mcap
  files:
    - path: run_0.mcap
      starting_time:
        nanoseconds_since_epoch: 1700000000000000000
      duration:
        nanoseconds: 2500000000
      message_count: 7
  custom_data: ~
  ros_distro: jazzy
";
        assert_eq!(text, want);
        assert!(meta
            .serialized_metadata()
            .starts_with("version: 9\nstorage_identifier: mcap\n"));
    }
}
