//! Reading a bag back, including one whose recording was cut off (a crash or a kill):
//! everything up to the last complete chunk is read, and the bag says it is truncated.

use std::collections::BTreeMap;
use std::fs;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use mcap::read::{MessageStream, Summary};

use crate::error::{BagError, BagResult};
use crate::writer::mcap_file_name;

/// One channel (topic) of a bag.
#[derive(Debug, Clone, PartialEq)]
pub struct ChannelInfo {
    /// MCAP channel id.
    pub id: u16,
    /// Topic name.
    pub topic: String,
    /// Message encoding, `cdr` for ROS 2.
    pub message_encoding: String,
    /// Schema name: the ROS type, e.g. `v2x_msgs/msg/PassOrder`.
    pub type_name: String,
    /// Schema encoding, `ros2msg` for ROS 2.
    pub schema_encoding: String,
    /// Schema data: the definition text.
    pub definition: String,
    /// Channel metadata (`offered_qos_profiles`, `topic_type_hash`).
    pub metadata: BTreeMap<String, String>,
}

/// One recorded message.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BagMessage {
    /// Its channel.
    pub channel_id: u16,
    /// Per-channel sequence number.
    pub sequence: u32,
    /// Receive time, ns since the epoch.
    pub log_time_ns: u64,
    /// Publish time, ns since the epoch.
    pub publish_time_ns: u64,
    /// The serialized message (CDR with its encapsulation header).
    pub data: Vec<u8>,
}

/// A bag read into memory, in file order.
#[derive(Debug, Clone)]
pub struct Bag {
    /// The MCAP file read.
    pub mcap_path: PathBuf,
    /// Its MCAP profile (`ros2`).
    pub profile: String,
    /// The channels, by id.
    pub channels: BTreeMap<u16, ChannelInfo>,
    /// The messages, in file order.
    pub messages: Vec<BagMessage>,
    /// `None` for a complete file; otherwise why reading stopped early (the file was
    /// cut off, e.g. by a crash, and has no summary).
    pub truncated: Option<String>,
    /// Whether the directory holds a `metadata.yaml`.
    pub has_metadata_yaml: bool,
}

/// The MCAP file of a bag: `path` itself if it is a file, otherwise `path/<dir>_0.mcap`
/// or else the only `.mcap` file in the directory `path`.
///
/// # Errors
/// [`BagError::NotABag`] or an I/O error.
pub fn find_mcap(path: &Path) -> BagResult<PathBuf> {
    if path.is_file() {
        return Ok(path.to_path_buf());
    }
    if let Ok(name) = mcap_file_name(path) {
        let standard = path.join(name);
        if standard.is_file() {
            return Ok(standard);
        }
    }
    let mut found: Vec<PathBuf> = fs::read_dir(path)
        .map_err(BagError::io(path))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "mcap") && p.is_file())
        .collect();
    found.sort();
    match found.len() {
        1 => Ok(found.remove(0)),
        _ => Err(BagError::NotABag(path.to_path_buf())),
    }
}

fn profile_of(buf: &[u8]) -> String {
    // The header record comes first.
    match mcap::read::LinearReader::new_with_options(
        buf,
        mcap::read::Options::IgnoreEndMagic.into(),
    )
    .ok()
    .and_then(|mut records| records.next())
    {
        Some(Ok(mcap::records::Record::Header(h))) => h.profile,
        _ => String::new(),
    }
}

impl Bag {
    /// Reads the bag at `path` (a bag directory or an MCAP file).
    ///
    /// # Errors
    /// An I/O error, or an MCAP error in a file whose summary is intact (a damaged
    /// file rather than a cut-off one).
    pub fn open(path: &Path) -> BagResult<Self> {
        let mcap_path = find_mcap(path)?;
        let buf = fs::read(&mcap_path).map_err(BagError::io(&mcap_path))?;
        let dir = if path.is_dir() {
            path
        } else {
            mcap_path.parent().unwrap_or(Path::new("."))
        };
        // A file with a readable footer and summary was closed properly; without them
        // it was cut off, and reading stops at the first incomplete record.
        let summary = Summary::read(&buf).ok().flatten();
        let complete = summary.is_some();
        let mut stream = MessageStream::new(&buf).map_err(BagError::mcap(&mcap_path))?;
        let mut channels = BTreeMap::new();
        let mut messages = Vec::new();
        let mut truncated = None;
        for item in &mut stream {
            match item {
                Ok(msg) => {
                    let channel = &msg.channel;
                    channels
                        .entry(channel.id)
                        .or_insert_with(|| channel_info(channel));
                    messages.push(BagMessage {
                        channel_id: channel.id,
                        sequence: msg.sequence,
                        log_time_ns: msg.log_time,
                        publish_time_ns: msg.publish_time,
                        data: msg.data.into_owned(),
                    });
                }
                Err(e) if !complete => {
                    truncated = Some(format!("cut off after {} messages: {e}", messages.len()));
                    break;
                }
                Err(e) => return Err(BagError::mcap(&mcap_path)(e)),
            }
        }
        if let Some(summary) = &summary {
            // Channels without messages are only in the summary.
            for channel in summary.channels.values() {
                channels
                    .entry(channel.id)
                    .or_insert_with(|| channel_info(channel));
            }
        } else if truncated.is_none() {
            truncated = Some(format!(
                "no summary section after {} messages",
                messages.len()
            ));
        }
        Ok(Self {
            profile: profile_of(&buf),
            has_metadata_yaml: dir.join("metadata.yaml").is_file(),
            mcap_path,
            channels,
            messages,
            truncated,
        })
    }

    /// The channel of `msg`.
    pub fn channel(&self, msg: &BagMessage) -> &ChannelInfo {
        &self.channels[&msg.channel_id]
    }
}

fn channel_info(channel: &Arc<mcap::Channel<'_>>) -> ChannelInfo {
    let (type_name, schema_encoding, definition) = match &channel.schema {
        Some(s) => (
            s.name.clone(),
            s.encoding.clone(),
            String::from_utf8_lossy(&s.data).into_owned(),
        ),
        None => Default::default(),
    };
    ChannelInfo {
        id: channel.id,
        topic: channel.topic.clone(),
        message_encoding: channel.message_encoding.clone(),
        type_name,
        schema_encoding,
        definition,
        metadata: channel.metadata.clone(),
    }
}
