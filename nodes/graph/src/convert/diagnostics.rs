//! `/diagnostics`: a node's [`Status`]es as one `diagnostic_msgs/DiagnosticArray`.

use v2x_msgs::builtin_interfaces::Time;
use v2x_msgs::diagnostic_msgs::{DiagnosticArray, DiagnosticStatus, KeyValue};

use super::header;
use crate::health::Status;

/// The array of `node`'s `statuses` at `stamp`: each named `"<node>: <component>"`, with
/// the node's full name as its `hardware_id`.
pub fn diagnostics_msg(stamp: Time, node: &str, statuses: &[Status]) -> DiagnosticArray {
    DiagnosticArray {
        header: header(stamp, ""),
        status: statuses
            .iter()
            .map(|s| DiagnosticStatus {
                level: s.level.code(),
                name: format!("{node}: {}", s.component),
                message: s.message.clone(),
                hardware_id: node.to_string(),
                values: s
                    .values
                    .iter()
                    .map(|(key, value)| KeyValue {
                        key: key.clone(),
                        value: value.clone(),
                    })
                    .collect(),
            })
            .collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::health::HealthLevel;

    #[test]
    fn levels_use_the_message_constants() {
        let status = |level| Status {
            level,
            component: "inputs".into(),
            message: "m".into(),
            values: vec![("k".into(), "v".into())],
        };
        let m = diagnostics_msg(
            Time { sec: 3, nanosec: 0 },
            "/n",
            &[
                status(HealthLevel::Ok),
                status(HealthLevel::Warn),
                status(HealthLevel::Error),
            ],
        );
        let levels: Vec<u8> = m.status.iter().map(|s| s.level).collect();
        assert_eq!(
            levels,
            [
                DiagnosticStatus::OK,
                DiagnosticStatus::WARN,
                DiagnosticStatus::ERROR
            ]
        );
        assert_eq!(m.header.stamp.sec, 3);
        assert_eq!(m.status[0].hardware_id, "/n");
        assert_eq!(m.status[0].name, "/n: inputs");
        assert_eq!(m.status[0].values[0].key, "k");
    }
}
