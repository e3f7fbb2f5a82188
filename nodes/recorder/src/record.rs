//! The recorder: raw DDS subscriptions whose samples go into a [`BagWriter`] as received.
//!
//! `ros2-client`'s typed subscriptions decode every sample; a recorder needs the bytes.
//! So the readers are RustDDS readers on the node's participant with a deserializer
//! adapter ([`RawCdr`]) that keeps the serialized payload, prefixed with its
//! encapsulation header (RustDDS hands over the representation id; the option bytes are
//! written as zero, as `rmw` delivers them). What is stored is what `rmw` gives rosbag2:
//! the payload without the up to 3 bytes of end padding a DDS writer may add (Fast DDS
//! does, and declares them in the option bytes, which RustDDS does not pass on; they
//! are found by decoding the message, see [`MessageType::without_end_padding`]). The
//! readers are not listed under the recorder node in `ros_discovery_info`, so
//! `ros2 node info /recorder` shows no subscriptions; the topics themselves are matched
//! and visible as usual.
//!
//! Writing happens on a thread of its own, so compression and disk writes never delay
//! the reception of samples. A topic's channel is added when its first sample arrives,
//! with the QoS its publishers offered as discovery reported them (history unknown, as
//! in rosbag2), or the subscription's profile if discovery has none.

use std::future::Future;
use std::path::PathBuf;
use std::sync::mpsc;
use std::thread;
use std::time::Duration;

use futures::stream::{self, StreamExt};
use ros2_client::dds::rustdds::no_key::{DefaultDecoder, DeserializerAdapter};
use ros2_client::dds::rustdds::{self, RepresentationIdentifier, Timestamp};
use ros2_client::{Context, MessageTypeName, Name, QosProfile};
use v2x_ros::V2xNode;

use crate::catalog::MessageType;
use crate::error::BagError;
use crate::metadata::BagMetadata;
use crate::qos::{HistoryPolicy, OfferedQos};
use crate::writer::{BagWriter, Stamp, WriterOptions};

/// One topic to record.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordTopic {
    /// Absolute topic name, e.g. `/v2x/vehicle_states`.
    pub name: String,
    /// Its message type.
    pub message_type: MessageType,
    /// The subscription's QoS: it must be compatible with the publishers' (reliable
    /// only if they all are, transient local only if they all are).
    pub qos: QosProfile,
}

/// What went wrong while recording.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RecordError {
    /// The bag could not be written.
    #[error(transparent)]
    Bag(#[from] BagError),
    /// A topic name ROS does not accept.
    #[error("bad topic name {name:?}: {reason}")]
    BadName {
        /// The name.
        name: String,
        /// Why.
        reason: String,
    },
    /// A DDS entity could not be created.
    #[error("cannot create {what}: {reason}")]
    Dds {
        /// What.
        what: String,
        /// The middleware's message.
        reason: String,
    },
    /// The recorder node could not be set up.
    #[error(transparent)]
    Ros(#[from] v2x_ros::RosError),
    /// The writer thread stopped unexpectedly.
    #[error("the bag writer thread panicked")]
    WriterPanicked,
}

/// A sample as received: encapsulation header and payload.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RawSample(pub Vec<u8>);

/// RustDDS deserializer adapter that keeps the serialized bytes of plain CDR samples.
#[derive(Debug, Clone, Copy)]
pub struct RawCdr;

/// The decoder of [`RawCdr`]: copies the bytes behind a 4-byte encapsulation header.
#[derive(Debug, Clone, Copy)]
pub struct RawCdrDecoder;

/// [`RawCdr`] never fails.
#[derive(Debug, thiserror::Error)]
#[error("unreachable")]
pub enum NoError {}

const ENCODINGS: [RepresentationIdentifier; 2] = [
    RepresentationIdentifier::CDR_LE,
    RepresentationIdentifier::CDR_BE,
];

impl DeserializerAdapter<RawSample> for RawCdr {
    type Error = NoError;
    type Decoded = RawSample;

    fn supported_encodings() -> &'static [RepresentationIdentifier] {
        &ENCODINGS
    }

    fn transform_decoded(decoded: RawSample) -> RawSample {
        decoded
    }
}

impl DefaultDecoder<RawSample> for RawCdr {
    type Decoder = RawCdrDecoder;
    const DECODER: RawCdrDecoder = RawCdrDecoder;
}

impl<'de> rustdds::no_key::Decode<'de, RawSample> for RawCdrDecoder {
    type Error = NoError;

    fn decode_bytes(
        self,
        input: &'de [u8],
        encoding: RepresentationIdentifier,
    ) -> Result<RawSample, NoError> {
        let id = if encoding == RepresentationIdentifier::CDR_LE {
            0x01
        } else {
            0x00
        };
        let mut bytes = Vec::with_capacity(input.len() + 4);
        bytes.extend_from_slice(&[0x00, id, 0x00, 0x00]);
        bytes.extend_from_slice(input);
        Ok(RawSample(bytes))
    }
}

/// Nanoseconds since the epoch of a DDS timestamp (`None` for the invalid one).
fn timestamp_nanos(t: Timestamp) -> Option<u64> {
    if t == Timestamp::INVALID {
        return None;
    }
    let ticks = t.to_ticks();
    let (secs, fraction) = (ticks >> 32, ticks & 0xFFFF_FFFF);
    Some(secs * 1_000_000_000 + ((fraction * 1_000_000_000) >> 32))
}

/// The QoS publishers of `dds_topic` offered, from discovery.
fn discovered_offers(participant: &rustdds::DomainParticipant, dds_topic: &str) -> Vec<OfferedQos> {
    participant
        .discovered_writers()
        .iter()
        .filter(|w| w.publication_topic_data.topic_name == dds_topic)
        .map(|w| {
            let profile = QosProfile::from(&w.publication_topic_data.qos());
            // SEDP does not carry the history of remote writers.
            OfferedQos {
                history: HistoryPolicy::Unknown,
                ..OfferedQos::from(&profile)
            }
        })
        .collect()
}

enum Event {
    /// The first sample of topic `index` comes next: add its channel.
    Topic {
        index: usize,
        offers: Vec<OfferedQos>,
    },
    Sample {
        index: usize,
        stamp: Stamp,
        data: Vec<u8>,
    },
}

/// Counts of what a recording wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordSummary {
    /// The bag's metadata as written to `metadata.yaml`.
    pub metadata: BagMetadata,
    /// Samples RustDDS could not deliver (logged and skipped).
    pub receive_errors: u64,
}

fn writer_thread(
    mut writer: BagWriter,
    topics: Vec<RecordTopic>,
    events: mpsc::Receiver<Event>,
    tick: Duration,
) -> Result<BagMetadata, BagError> {
    loop {
        match events.recv_timeout(tick) {
            Ok(Event::Topic { index, offers }) => {
                let t = &topics[index];
                let offers = if offers.is_empty() {
                    vec![OfferedQos::from(&t.qos)]
                } else {
                    offers
                };
                writer.add_topic(&t.name, &t.message_type, &offers)?;
            }
            Ok(Event::Sample { index, stamp, data }) => {
                let t = &topics[index];
                writer.write(&t.name, stamp, t.message_type.without_end_padding(&data))?;
            }
            Err(mpsc::RecvTimeoutError::Timeout) => {
                writer.flush_if_due(std::time::Instant::now())?
            }
            Err(mpsc::RecvTimeoutError::Disconnected) => return writer.finish(),
        }
    }
}

/// Records `topics` into a new bag directory `output` until `stop` completes, then
/// finishes the bag (summary, `rosbag2` record, `metadata.yaml`).
///
/// The recorder is a node `/recorder` of `context` (it logs to `/rosout`); call this
/// inside a tokio runtime.
///
/// # Errors
/// [`RecordError`] if the bag cannot be created or written, or a reader cannot be made.
pub async fn record(
    context: &Context,
    output: PathBuf,
    topics: Vec<RecordTopic>,
    options: WriterOptions,
    stop: impl Future<Output = ()>,
) -> Result<RecordSummary, RecordError> {
    let dds = |what: String| {
        move |e: rustdds::dds::CreateError| RecordError::Dds {
            what,
            reason: e.to_string(),
        }
    };
    let writer = BagWriter::create(&output, &options)?;
    let mut node = V2xNode::with_context(context, "/", "recorder")?;
    let participant = context.domain_participant();
    let subscriber = participant
        .create_subscriber(&rustdds::QosPolicies::qos_none())
        .map_err(dds("subscriber".into()))?;

    let mut readers = Vec::with_capacity(topics.len());
    let mut dds_names = Vec::with_capacity(topics.len());
    for t in &topics {
        let name = Name::parse(&t.name).map_err(|e| RecordError::BadName {
            name: t.name.clone(),
            reason: format!("{e:?}"),
        })?;
        let ty = MessageTypeName::new(t.message_type.package, t.message_type.name);
        let topic = node
            .ros_node()
            .create_topic(&name, ty, &t.qos)
            .map_err(|e| RecordError::Dds {
                what: format!("topic {}", t.name),
                reason: e.to_string(),
            })?;
        dds_names.push(rustdds::TopicDescription::name(&topic));
        let reader = subscriber
            .create_simple_datareader_no_key::<RawSample, RawCdr>(&topic, Some((&t.qos).into()))
            .map_err(dds(format!("reader of {}", t.name)))?;
        readers.push(reader);
    }
    node.start_spinner()?;
    node.logger().info(format_args!(
        "recording {} topics into {}",
        topics.len(),
        output.display()
    ));

    let (tx, rx) = mpsc::channel();
    let tick = options_tick(&options);
    let thread_topics = topics.clone();
    let handle = thread::Builder::new()
        .name("bag-writer".into())
        .spawn(move || writer_thread(writer, thread_topics, rx, tick))
        .map_err(|e| RecordError::Bag(BagError::io(&output)(e)))?;

    let mut merged = stream::select_all(
        readers
            .iter()
            .enumerate()
            .map(|(i, r)| r.as_async_stream().map(move |s| (i, s)).boxed()),
    );
    let mut seen = vec![false; topics.len()];
    let mut receive_errors = 0u64;
    tokio::pin!(stop);
    loop {
        tokio::select! {
            () = &mut stop => break,
            item = merged.next() => match item {
                Some((index, Ok(sample))) => {
                    let log_time_ns = timestamp_nanos(sample.receive_instant)
                        .unwrap_or_else(|| timestamp_nanos(Timestamp::now()).unwrap_or(0));
                    let publish_time_ns = sample.source_timestamp().and_then(timestamp_nanos).unwrap_or(log_time_ns);
                    if !seen[index] {
                        seen[index] = true;
                        let offers = discovered_offers(&participant, &dds_names[index]);
                        if tx.send(Event::Topic { index, offers }).is_err() { break; }
                    }
                    let data = sample.into_value().0;
                    let stamp = Stamp { log_time_ns, publish_time_ns };
                    if tx.send(Event::Sample { index, stamp, data }).is_err() { break; }
                }
                Some((index, Err(e))) => {
                    receive_errors += 1;
                    log::warn!("recorder: sample on {} skipped: {e}", topics[index].name);
                }
                None => break,
            },
        }
    }
    drop(merged);
    drop(tx);
    let written = handle.join().map_err(|_| RecordError::WriterPanicked)?;
    drop(readers);
    match &written {
        Ok(m) => node.logger().info(format_args!(
            "wrote {} messages on {} topics to {}",
            m.message_count,
            m.topics.len(),
            output.display()
        )),
        Err(e) => node
            .logger()
            .error(format_args!("the bag is incomplete: {e}")),
    }
    node.shutdown().await;
    Ok(RecordSummary {
        metadata: written?,
        receive_errors,
    })
}

fn options_tick(options: &WriterOptions) -> Duration {
    options
        .flush_interval_value()
        .map_or(Duration::from_millis(500), |d| {
            (d / 2).max(Duration::from_millis(10))
        })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rustdds::no_key::Decode;

    #[test]
    fn raw_decoder_restores_the_encapsulation_header() {
        let le = RawCdrDecoder
            .decode_bytes(&[1, 2, 3], RepresentationIdentifier::CDR_LE)
            .unwrap();
        assert_eq!(le.0, [0, 1, 0, 0, 1, 2, 3]);
        let be = RawCdrDecoder
            .decode_bytes(&[9], RepresentationIdentifier::CDR_BE)
            .unwrap();
        assert_eq!(be.0, [0, 0, 0, 0, 9]);
    }

    #[test]
    fn dds_timestamps_convert_to_nanoseconds() {
        assert_eq!(timestamp_nanos(Timestamp::INVALID), None);
        assert_eq!(timestamp_nanos(Timestamp::ZERO), Some(0));
        let t = Timestamp::from_ticks((1_700_000_000u64 << 32) | (1u64 << 31));
        assert_eq!(timestamp_nanos(t), Some(1_700_000_000_500_000_000));
    }
}

/// The `/rosout` topic: every node's log. The subscription is volatile (it matches
/// transient-local and volatile publishers alike) and keeps 1000 like rcl's.
pub const ROSOUT: &str = "/rosout";

fn rosout_qos() -> QosProfile {
    use ros2_client::qos::{History, Reliability, WhenFull};
    QosProfile::subscription_default()
        .reliability(Reliability::Reliable {
            when_full: WhenFull::DEFAULT,
        })
        .history(History::KeepLast { depth: 1000 })
}

/// Every topic of the v2x graph (`v2x_ros::topics::all()`: the v2x topics and `/clock`)
/// plus `/rosout`, each with the QoS of the topic table.
pub fn graph_topics() -> Vec<RecordTopic> {
    let mut topics: Vec<RecordTopic> = v2x_ros::topics::all()
        .into_iter()
        .filter_map(|t| {
            let message_type = crate::catalog::lookup(t.type_name)?;
            Some(RecordTopic {
                name: t.name,
                message_type,
                qos: t.qos,
            })
        })
        .collect();
    if let Some(log) = crate::catalog::lookup("rcl_interfaces/msg/Log") {
        topics.push(RecordTopic {
            name: ROSOUT.to_string(),
            message_type: log,
            qos: rosout_qos(),
        });
    }
    topics
}

#[cfg(test)]
mod graph_tests {
    use super::*;

    #[test]
    fn graph_topics_cover_the_table_clock_and_rosout() {
        let topics = graph_topics();
        assert_eq!(topics.len(), v2x_ros::topics::all().len() + 1);
        for name in [
            "/v2x/vehicle_states",
            "/v2x/negotiation/records",
            "/clock",
            "/rosout",
        ] {
            assert!(topics.iter().any(|t| t.name == name), "{name}");
        }
        let clock = topics.iter().find(|t| t.name == "/clock").unwrap();
        assert_eq!(clock.message_type.type_name, "rosgraph_msgs/msg/Clock");
    }
}
