//! Recording the v2x graph into rosbag2-compatible MCAP bags, and reading them back.
//!
//! - [`BagWriter`] writes a rosbag2 bag directory (`DIR/DIR_0.mcap` + `DIR/metadata.yaml`)
//!   the way rosbag2's MCAP storage plugin does (profile `ros2`, `ros2msg` schemas, `cdr`
//!   messages, `offered_qos_profiles`, the `rosbag2` metadata record, chunked with
//!   statistics and summary).
//! - [`record`] is the recorder node: raw DDS subscriptions to the v2x topics (plus
//!   `/clock` and `/rosout`) whose received bytes go into a [`BagWriter`] unchanged.
//! - [`Bag`] reads a bag, also one that was cut off; [`info`], [`negotiations`] and
//!   [`recover`] are `v2x bag info | negotiations | recover`, and [`cli`] holds their
//!   command-line arguments.
//!
//! ```
//! use v2x_recorder::{catalog, info, BagWriter, Stamp, WriterOptions};
//! use v2x_msgs::{msg::PassOrder, to_cdr};
//!
//! let dir = std::env::temp_dir().join(format!("doc_bag_{}", std::process::id()));
//! let mut bag = BagWriter::create(&dir, &WriterOptions::new())?;
//! let ty = catalog::lookup("v2x_msgs/msg/PassOrder").unwrap();
//! bag.add_topic("/v2x/pass_order", &ty, &[])?;
//! let stamp = Stamp { log_time_ns: 1_000, publish_time_ns: 990 };
//! bag.write("/v2x/pass_order", stamp, &to_cdr(&PassOrder::default())?)?;
//! bag.finish()?;
//! assert_eq!(info(&dir)?.message_count, 1);
//! # std::fs::remove_dir_all(&dir)?;
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
#![deny(missing_docs)]

pub mod catalog;
pub mod cli;
mod error;
mod info;
mod metadata;
mod negotiations;
mod qos;
mod reader;
pub mod record;
mod recover;
mod writer;
mod yaml;

pub use error::{BagError, BagResult};
pub use info::{info, BagInfo, TopicSummary};
pub use metadata::{BagMetadata, TopicMetadata, METADATA_VERSION, ROS_DISTRO};
pub use negotiations::{events, negotiations, write_json_lines, EventKind, NegotiationEvent};
pub use qos::{offered_qos_profiles_text, HistoryPolicy, OfferedQos};
pub use reader::{find_mcap, Bag, BagMessage, ChannelInfo};
pub use recover::{recover, RecoverReport};
pub use writer::{
    mcap_file_name, write_metadata_yaml, BagWriter, ChunkCompression, Stamp, WriterOptions,
};
