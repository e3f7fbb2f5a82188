//! `v2x bag recover`: turns a bag whose recording was cut off (crash, SIGKILL, power
//! loss) into a complete one: the messages up to the last complete chunk, with summary,
//! `rosbag2` metadata record and `metadata.yaml`.

use std::fs;
use std::path::{Path, PathBuf};

use crate::error::{BagError, BagResult};
use crate::metadata::{BagMetadata, TopicMetadata};
use crate::qos::parse_offered_qos_profiles;
use crate::reader::{Bag, ChannelInfo};
use crate::writer::{write_metadata_yaml, BagWriter, Stamp, WriterOptions};

/// What [`recover`] did.
#[derive(Debug, Clone, PartialEq)]
pub struct RecoverReport {
    /// The metadata of the recovered bag (as written to `metadata.yaml`).
    pub metadata: BagMetadata,
    /// Where the cut-off file was kept; `None` when the file was complete and was left
    /// as it is.
    pub damaged_copy: Option<PathBuf>,
    /// Whether `metadata.yaml` was written.
    pub wrote_metadata_yaml: bool,
}

/// Recovers the bag directory `dir` in place. A cut-off MCAP file is renamed to
/// `<file>.damaged`, its readable messages are written to a complete file of the
/// original name, and `metadata.yaml` is written. A complete bag is left as it is; only
/// a missing `metadata.yaml` is written.
///
/// # Errors
/// As [`Bag::open`], or an I/O or MCAP error while writing.
pub fn recover(dir: &Path) -> BagResult<RecoverReport> {
    let bag = Bag::open(dir)?;
    let metadata = metadata_from_bag(&bag);
    if bag.truncated.is_none() {
        let missing = !bag.has_metadata_yaml;
        if missing {
            write_metadata_yaml(dir, &metadata)?;
        }
        return Ok(RecoverReport {
            metadata,
            damaged_copy: None,
            wrote_metadata_yaml: missing,
        });
    }
    let name = dir
        .file_name()
        .ok_or_else(|| BagError::BadDirectory(dir.to_path_buf()))?;
    let staging = dir.join(".recovering");
    let staged_dir = staging.join(name);
    let staged = write_copy(&bag, &staged_dir)?;
    let damaged = with_suffix(&bag.mcap_path, ".damaged");
    fs::rename(&bag.mcap_path, &damaged).map_err(BagError::io(&damaged))?;
    fs::rename(&staged, &bag.mcap_path).map_err(BagError::io(&bag.mcap_path))?;
    fs::remove_dir_all(&staging).map_err(BagError::io(&staging))?;
    write_metadata_yaml(dir, &metadata)?;
    Ok(RecoverReport {
        metadata,
        damaged_copy: Some(damaged),
        wrote_metadata_yaml: true,
    })
}

fn qos_of(channel: &ChannelInfo) -> Vec<crate::qos::OfferedQos> {
    let text = channel
        .metadata
        .get("offered_qos_profiles")
        .map_or("", String::as_str);
    parse_offered_qos_profiles(text).unwrap_or_default()
}

/// The metadata of `bag`'s messages, for a `metadata.yaml` beside its MCAP file.
fn metadata_from_bag(bag: &Bag) -> BagMetadata {
    let start = bag
        .messages
        .iter()
        .map(|m| m.log_time_ns)
        .min()
        .unwrap_or(0);
    let end = bag
        .messages
        .iter()
        .map(|m| m.log_time_ns)
        .max()
        .unwrap_or(0);
    let topics = bag
        .channels
        .values()
        .map(|c| TopicMetadata {
            name: c.topic.clone(),
            type_name: c.type_name.clone(),
            serialization_format: c.message_encoding.clone(),
            offered_qos_profiles: qos_of(c),
            type_description_hash: c
                .metadata
                .get("topic_type_hash")
                .cloned()
                .unwrap_or_default(),
            message_count: bag.messages.iter().filter(|m| m.channel_id == c.id).count() as u64,
        })
        .collect();
    BagMetadata {
        relative_file_path: bag
            .mcap_path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default(),
        starting_time_ns: start,
        duration_ns: end - start,
        message_count: bag.messages.len() as u64,
        topics,
    }
}

/// Writes the messages of `bag` into a new bag directory `out`; returns its MCAP file.
fn write_copy(bag: &Bag, out: &Path) -> BagResult<PathBuf> {
    let mut writer = BagWriter::create(out, &WriterOptions::new().flush_interval(None))?;
    for channel in bag.channels.values() {
        writer.add_topic_with_schema(
            &channel.topic,
            &channel.type_name,
            &channel.definition,
            &qos_of(channel),
        )?;
    }
    for msg in &bag.messages {
        let stamp = Stamp {
            log_time_ns: msg.log_time_ns,
            publish_time_ns: msg.publish_time_ns,
        };
        writer.write(&bag.channel(msg).topic, stamp, &msg.data)?;
    }
    let path = writer.mcap_path().to_path_buf();
    writer.finish()?;
    Ok(path)
}

fn with_suffix(path: &Path, suffix: &str) -> PathBuf {
    let mut s = path.as_os_str().to_os_string();
    s.push(suffix);
    PathBuf::from(s)
}
