//! QoS profiles as rosbag2 stores them (`offered_qos_profiles`, metadata version 9).

use std::time::Duration;

use ros2_client::qos::{Durability, History, Liveliness, Reliability};
use ros2_client::QosProfile;

use crate::yaml::Yaml;

/// `RMW_DURATION_INFINITE` as rosbag2 writes it: `{sec: 9223372036, nsec: 854775807}`.
const INFINITE_NANOS: u64 = i64::MAX as u64;

/// History policy of a profile. Discovery does not carry the history of remote
/// endpoints, so rosbag2 records theirs as `Unknown` with depth 0.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HistoryPolicy {
    /// Keep the last `depth` samples.
    KeepLast(u32),
    /// Keep all samples.
    KeepAll,
    /// Not known (a remote endpoint).
    Unknown,
}

/// One publisher's offered QoS, with rosbag2's fields.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct OfferedQos {
    /// History and depth.
    pub history: HistoryPolicy,
    /// `true` = reliable, `false` = best effort.
    pub reliable: bool,
    /// `true` = transient local, `false` = volatile.
    pub transient_local: bool,
    /// `None` = infinite.
    pub deadline: Option<Duration>,
    /// `None` = infinite.
    pub lifespan: Option<Duration>,
    /// `true` = manual by topic, `false` = automatic.
    pub manual_liveliness: bool,
    /// `None` = infinite.
    pub liveliness_lease: Option<Duration>,
}

impl From<&QosProfile> for OfferedQos {
    fn from(q: &QosProfile) -> Self {
        Self {
            history: match q.history {
                History::KeepLast { depth } => {
                    HistoryPolicy::KeepLast(u32::try_from(depth).unwrap_or(u32::MAX))
                }
                History::KeepAll => HistoryPolicy::KeepAll,
            },
            reliable: matches!(q.reliability, Reliability::Reliable { .. }),
            transient_local: q.durability == Durability::TransientLocal,
            deadline: q.deadline,
            lifespan: q.lifespan,
            manual_liveliness: q.liveliness == Liveliness::ManualByTopic,
            liveliness_lease: q.liveliness_lease,
        }
    }
}

fn duration(d: Option<Duration>) -> Yaml {
    let nanos = d.map_or(INFINITE_NANOS, |d| {
        u64::try_from(d.as_nanos())
            .unwrap_or(INFINITE_NANOS)
            .min(INFINITE_NANOS)
    });
    Yaml::Map(vec![
        ("sec", Yaml::int(nanos / 1_000_000_000)),
        ("nsec", Yaml::int(nanos % 1_000_000_000)),
    ])
}

impl OfferedQos {
    pub(crate) fn to_yaml(&self) -> Yaml {
        let (history, depth) = match self.history {
            HistoryPolicy::KeepLast(d) => ("keep_last", d),
            HistoryPolicy::KeepAll => ("keep_all", 0),
            HistoryPolicy::Unknown => ("unknown", 0),
        };
        Yaml::Map(vec![
            ("history", Yaml::str(history)),
            ("depth", Yaml::int(depth)),
            (
                "reliability",
                Yaml::str(if self.reliable {
                    "reliable"
                } else {
                    "best_effort"
                }),
            ),
            (
                "durability",
                Yaml::str(if self.transient_local {
                    "transient_local"
                } else {
                    "volatile"
                }),
            ),
            ("deadline", duration(self.deadline)),
            ("lifespan", duration(self.lifespan)),
            (
                "liveliness",
                Yaml::str(if self.manual_liveliness {
                    "manual_by_topic"
                } else {
                    "automatic"
                }),
            ),
            ("liveliness_lease_duration", duration(self.liveliness_lease)),
            ("avoid_ros_namespace_conventions", Yaml::Bool(false)),
        ])
    }
}

/// The profiles as one YAML sequence.
pub(crate) fn profiles_yaml(profiles: &[OfferedQos]) -> Yaml {
    Yaml::Seq(profiles.iter().map(OfferedQos::to_yaml).collect())
}

/// The channel metadata value `offered_qos_profiles`: the YAML text of the sequence, as
/// rosbag2's `serialize_rclcpp_qos_vector` writes it ("" for none).
pub fn offered_qos_profiles_text(profiles: &[OfferedQos]) -> String {
    if profiles.is_empty() {
        return String::new();
    }
    profiles_yaml(profiles).to_document().trim_end().to_string()
}

#[cfg(test)]
mod tests {
    use super::*;
    use ros2_client::qos::WhenFull;

    #[test]
    fn a_latched_profile_reads_like_rosbag2s() {
        let q = QosProfile::subscription_default()
            .reliability(Reliability::Reliable {
                when_full: WhenFull::DEFAULT,
            })
            .durability(Durability::TransientLocal)
            .history(History::KeepLast { depth: 1 });
        let text = offered_qos_profiles_text(&[OfferedQos::from(&q)]);
        let want = "- history: keep_last\n  depth: 1\n  reliability: reliable\n  \
                    durability: transient_local\n  deadline:\n    sec: 9223372036\n    \
                    nsec: 854775807\n  lifespan:\n    sec: 9223372036\n    nsec: 854775807\n  \
                    liveliness: automatic\n  liveliness_lease_duration:\n    sec: 9223372036\n    \
                    nsec: 854775807\n  avoid_ros_namespace_conventions: false";
        assert_eq!(text, want);
    }

    #[test]
    fn finite_durations_and_unknown_history() {
        let q = OfferedQos {
            history: HistoryPolicy::Unknown,
            reliable: false,
            transient_local: false,
            deadline: None,
            lifespan: Some(Duration::from_millis(10_500)),
            manual_liveliness: false,
            liveliness_lease: None,
        };
        let text = offered_qos_profiles_text(&[q]);
        assert!(text.starts_with("- history: unknown\n  depth: 0\n  reliability: best_effort\n"));
        assert!(
            text.contains("lifespan:\n    sec: 10\n    nsec: 500000000\n"),
            "{text}"
        );
        assert_eq!(offered_qos_profiles_text(&[]), "");
    }
}

/// Reads `offered_qos_profiles` text back (the block YAML rosbag2 writes, with names as
/// in metadata version 9 or numbers as in version 8). `None` if it is not in that form.
pub fn parse_offered_qos_profiles(text: &str) -> Option<Vec<OfferedQos>> {
    let mut profiles: Vec<std::collections::HashMap<String, String>> = Vec::new();
    let mut parent: Option<(usize, String)> = None;
    for line in text.lines().filter(|l| !l.trim().is_empty()) {
        let mut indent = line.len() - line.trim_start().len();
        let mut body = line.trim_start();
        if let Some(rest) = body.strip_prefix("- ") {
            profiles.push(Default::default());
            parent = None;
            indent += 2;
            body = rest;
        }
        let (key, value) = body.split_once(':')?;
        let (key, value) = (key.trim(), value.trim());
        let profile = profiles.last_mut()?;
        match &parent {
            Some((depth, name)) if indent > *depth => {
                profile.insert(format!("{name}.{key}"), value.to_string());
                continue;
            }
            _ => parent = None,
        }
        if value.is_empty() {
            parent = Some((indent, key.to_string()));
        } else {
            profile.insert(key.to_string(), value.to_string());
        }
    }
    profiles.iter().map(profile_from_fields).collect()
}

fn profile_from_fields(f: &std::collections::HashMap<String, String>) -> Option<OfferedQos> {
    let get = |k: &str| f.get(k).map(String::as_str);
    let time = |k: &str| -> Option<Option<Duration>> {
        let sec: u64 = get(&format!("{k}.sec"))?.parse().ok()?;
        let nsec: u64 = get(&format!("{k}.nsec"))?.parse().ok()?;
        let nanos = sec.checked_mul(1_000_000_000)?.checked_add(nsec)?;
        // rosbag2 reads Foxy-era "infinite" values as infinite too; anything this long is.
        Some((nanos < INFINITE_NANOS && sec < 0x7FFF_FFFF).then(|| Duration::from_nanos(nanos)))
    };
    let depth: u32 = get("depth")?.parse().ok()?;
    Some(OfferedQos {
        history: match get("history")? {
            "keep_last" | "1" => HistoryPolicy::KeepLast(depth),
            "keep_all" | "2" => HistoryPolicy::KeepAll,
            _ => HistoryPolicy::Unknown,
        },
        reliable: match get("reliability")? {
            "reliable" | "1" => true,
            "best_effort" | "2" => false,
            _ => return None,
        },
        transient_local: match get("durability")? {
            "transient_local" | "1" => true,
            "volatile" | "2" => false,
            _ => return None,
        },
        deadline: time("deadline")?,
        lifespan: time("lifespan")?,
        manual_liveliness: match get("liveliness")? {
            "automatic" | "1" => false,
            "manual_by_topic" | "3" => true,
            _ => return None,
        },
        liveliness_lease: time("liveliness_lease_duration")?,
    })
}

#[cfg(test)]
mod parse_tests {
    use super::*;

    #[test]
    fn profiles_round_trip_through_their_text() {
        let a = OfferedQos {
            history: HistoryPolicy::KeepLast(10),
            reliable: true,
            transient_local: true,
            deadline: Some(Duration::from_millis(250)),
            lifespan: None,
            manual_liveliness: false,
            liveliness_lease: None,
        };
        let b = OfferedQos {
            history: HistoryPolicy::Unknown,
            reliable: false,
            ..a.clone()
        };
        let text = offered_qos_profiles_text(&[a.clone(), b.clone()]);
        assert_eq!(parse_offered_qos_profiles(&text), Some(vec![a, b]));
        assert_eq!(parse_offered_qos_profiles(""), Some(vec![]));
        assert_eq!(parse_offered_qos_profiles("not: qos"), None);
    }

    #[test]
    fn version_8_numbers_are_read() {
        let text = "- history: 1\n  depth: 5\n  reliability: 2\n  durability: 2\n  deadline:\n    \
                    sec: 2147483647\n    nsec: 4294967295\n  lifespan:\n    sec: 0\n    nsec: 0\n  \
                    liveliness: 1\n  liveliness_lease_duration:\n    sec: 0\n    nsec: 0\n  \
                    avoid_ros_namespace_conventions: false";
        let q = parse_offered_qos_profiles(text).unwrap();
        assert_eq!(q[0].history, HistoryPolicy::KeepLast(5));
        assert!(!q[0].reliable && !q[0].transient_local);
        assert_eq!(q[0].deadline, None);
        assert_eq!(q[0].lifespan, Some(Duration::ZERO));
    }
}
