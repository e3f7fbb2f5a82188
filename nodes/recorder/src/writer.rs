//! Writing a bag: a rosbag2 bag directory `DIR/` holding `DIR/DIR_0.mcap` and, once the
//! recording is finished, `DIR/metadata.yaml`.
//!
//! The MCAP file follows the `ros2` profile the way rosbag2's MCAP storage plugin writes
//! it: one schema per message type (encoding `ros2msg`, data = the full definition
//! text), one channel per topic (message encoding `cdr`, metadata
//! `offered_qos_profiles`), messages as the serialized CDR bytes, chunked and compressed,
//! and at the end the metadata record `rosbag2` (key `serialized_metadata`) followed by
//! the summary section (schemas, channels, statistics, chunk and metadata indexes).

use std::collections::{BTreeMap, HashMap};
use std::fs::{self, File};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use mcap::records::{MessageHeader, Metadata};
use mcap::{Compression, WriteOptions};

use crate::catalog::MessageType;
use crate::error::{BagError, BagResult};
use crate::metadata::{BagMetadata, TopicMetadata, ROS_DISTRO};
use crate::qos::{offered_qos_profiles_text, OfferedQos};

/// Chunk compression.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum ChunkCompression {
    /// Zstandard (what `ros2 bag record --storage-preset-profile zstd_fast` uses).
    #[default]
    Zstd,
    /// LZ4 frames.
    Lz4,
    /// No compression.
    None,
}

/// How a [`BagWriter`] writes.
#[derive(Debug, Clone, PartialEq, Eq)]
#[must_use]
pub struct WriterOptions {
    compression: ChunkCompression,
    chunk_size: u64,
    flush_interval: Option<Duration>,
}

impl Default for WriterOptions {
    fn default() -> Self {
        Self {
            compression: ChunkCompression::Zstd,
            chunk_size: 1024 * 1024,
            flush_interval: Some(Duration::from_secs(1)),
        }
    }
}

impl WriterOptions {
    /// Zstd chunks of up to 1 MiB, closed at least every second.
    pub fn new() -> Self {
        Self::default()
    }

    /// Chunk compression.
    pub fn compression(mut self, compression: ChunkCompression) -> Self {
        self.compression = compression;
        self
    }

    /// Uncompressed size at which a chunk is closed, bytes.
    pub fn chunk_size(mut self, bytes: u64) -> Self {
        self.chunk_size = bytes.max(1);
        self
    }

    /// The flush interval set.
    pub fn flush_interval_value(&self) -> Option<Duration> {
        self.flush_interval
    }

    /// The longest time a message stays in an open chunk: after a crash, everything
    /// older is in closed chunks on disk. `None`: chunks close only when full.
    pub fn flush_interval(mut self, interval: Option<Duration>) -> Self {
        self.flush_interval = interval;
        self
    }
}

/// Times and sequence number of one message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Stamp {
    /// When the recorder received the message, ns since the epoch (MCAP `log_time`).
    pub log_time_ns: u64,
    /// When the publisher sent it, ns since the epoch (MCAP `publish_time`); the
    /// receive time when the middleware gave no source timestamp.
    pub publish_time_ns: u64,
}

struct Channel {
    id: u16,
    meta: TopicMetadata,
    sequence: u32,
}

/// Writes one bag. Call [`BagWriter::finish`] at the end: it completes the MCAP file
/// and writes `metadata.yaml`. A writer dropped without it still completes the MCAP
/// file (but writes no `metadata.yaml`).
pub struct BagWriter {
    dir: PathBuf,
    file_name: String,
    mcap_path: PathBuf,
    mcap: mcap::Writer<BufWriter<File>>,
    schemas: HashMap<String, u16>,
    channels: BTreeMap<String, Channel>,
    first_log_ns: Option<u64>,
    last_log_ns: u64,
    message_count: u64,
    flush_interval: Option<Duration>,
    last_flush: Instant,
    unflushed: bool,
}

impl std::fmt::Debug for BagWriter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("BagWriter")
            .field("mcap_path", &self.mcap_path)
            .field("topics", &self.channels.keys().collect::<Vec<_>>())
            .field("message_count", &self.message_count)
            .finish()
    }
}

/// The MCAP file of bag directory `dir`: `dir/<name of dir>_0.mcap`.
///
/// # Errors
/// [`BagError::BadDirectory`] if `dir` has no final component (e.g. `/` or `..`).
pub fn mcap_file_name(dir: &Path) -> BagResult<String> {
    let name = dir
        .file_name()
        .and_then(|n| n.to_str())
        .filter(|n| !n.is_empty() && *n != "." && *n != "..")
        .ok_or_else(|| BagError::BadDirectory(dir.to_path_buf()))?;
    Ok(format!("{name}_0.mcap"))
}

impl BagWriter {
    /// Creates the bag directory `dir` (which must not exist) and its MCAP file.
    ///
    /// # Errors
    /// [`BagError::Exists`], [`BagError::BadDirectory`], or an I/O or MCAP error.
    pub fn create(dir: &Path, options: &WriterOptions) -> BagResult<Self> {
        let file_name = mcap_file_name(dir)?;
        if dir.exists() {
            return Err(BagError::Exists(dir.to_path_buf()));
        }
        fs::create_dir_all(dir).map_err(BagError::io(dir))?;
        let mcap_path = dir.join(&file_name);
        let file = File::create_new(&mcap_path).map_err(BagError::io(&mcap_path))?;
        let compression = match options.compression {
            ChunkCompression::Zstd => Some(Compression::Zstd),
            ChunkCompression::Lz4 => Some(Compression::Lz4),
            ChunkCompression::None => None,
        };
        let mcap = WriteOptions::new()
            .profile("ros2")
            .library(concat!("v2x-recorder ", env!("CARGO_PKG_VERSION")))
            .compression(compression)
            // In-thread compression: the machine is small and chunks are small.
            .compression_threads(0)
            .chunk_size(Some(options.chunk_size))
            .create(BufWriter::new(file))
            .map_err(BagError::mcap(&mcap_path))?;
        Ok(Self {
            dir: dir.to_path_buf(),
            file_name,
            mcap_path,
            mcap,
            schemas: HashMap::new(),
            channels: BTreeMap::new(),
            first_log_ns: None,
            last_log_ns: 0,
            message_count: 0,
            flush_interval: options.flush_interval,
            last_flush: Instant::now(),
            unflushed: false,
        })
    }

    /// The bag directory.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The MCAP file.
    pub fn mcap_path(&self) -> &Path {
        &self.mcap_path
    }

    /// Whether `topic` has been added.
    pub fn has_topic(&self, topic: &str) -> bool {
        self.channels.contains_key(topic)
    }

    /// Messages written so far.
    pub fn message_count(&self) -> u64 {
        self.message_count
    }

    /// Adds `topic` of type `ty`, whose publishers offered `qos`: its schema (once per
    /// type) and its channel. Adding a topic again with the same type does nothing.
    ///
    /// # Errors
    /// [`BagError::TopicTypeMismatch`] for the same topic with another type, or an MCAP
    /// error.
    pub fn add_topic(
        &mut self,
        topic: &str,
        ty: &MessageType,
        qos: &[OfferedQos],
    ) -> BagResult<()> {
        self.add_topic_with_schema(topic, ty.type_name, ty.definition, qos)
    }

    /// As [`BagWriter::add_topic`], for a type given by its name and `ros2msg`
    /// definition text (e.g. copied from another bag).
    ///
    /// # Errors
    /// As [`BagWriter::add_topic`].
    pub fn add_topic_with_schema(
        &mut self,
        topic: &str,
        type_name: &str,
        definition: &str,
        qos: &[OfferedQos],
    ) -> BagResult<()> {
        if let Some(existing) = self.channels.get(topic) {
            if existing.meta.type_name == type_name {
                return Ok(());
            }
            return Err(BagError::TopicTypeMismatch {
                topic: topic.to_string(),
                existing: existing.meta.type_name.clone(),
                requested: type_name.to_string(),
            });
        }
        let schema_id = match self.schemas.get(type_name) {
            Some(&id) => id,
            None => {
                let id = self
                    .mcap
                    .add_schema(type_name, "ros2msg", definition.as_bytes())
                    .map_err(BagError::mcap(&self.mcap_path))?;
                self.schemas.insert(type_name.to_string(), id);
                id
            }
        };
        let metadata = BTreeMap::from([
            (
                "offered_qos_profiles".to_string(),
                offered_qos_profiles_text(qos),
            ),
            ("topic_type_hash".to_string(), String::new()),
        ]);
        let id = self
            .mcap
            .add_channel(schema_id, topic, "cdr", &metadata)
            .map_err(BagError::mcap(&self.mcap_path))?;
        let meta = TopicMetadata {
            name: topic.to_string(),
            type_name: type_name.to_string(),
            serialization_format: "cdr".to_string(),
            offered_qos_profiles: qos.to_vec(),
            type_description_hash: String::new(),
            message_count: 0,
        };
        self.channels.insert(
            topic.to_string(),
            Channel {
                id,
                meta,
                sequence: 0,
            },
        );
        Ok(())
    }

    /// Writes one message: `data` is its serialized form (CDR with the 4-byte
    /// encapsulation header), stored as is. Closes the open chunk when the flush
    /// interval has passed.
    ///
    /// # Errors
    /// [`BagError::UnknownTopic`] or an MCAP error.
    pub fn write(&mut self, topic: &str, stamp: Stamp, data: &[u8]) -> BagResult<()> {
        let channel = self
            .channels
            .get_mut(topic)
            .ok_or_else(|| BagError::UnknownTopic(topic.to_string()))?;
        channel.sequence = channel.sequence.wrapping_add(1);
        let header = MessageHeader {
            channel_id: channel.id,
            sequence: channel.sequence,
            log_time: stamp.log_time_ns,
            publish_time: stamp.publish_time_ns,
        };
        self.mcap
            .write_to_known_channel(&header, data)
            .map_err(BagError::mcap(&self.mcap_path))?;
        channel.meta.message_count += 1;
        self.message_count += 1;
        self.first_log_ns = Some(
            self.first_log_ns
                .map_or(stamp.log_time_ns, |t| t.min(stamp.log_time_ns)),
        );
        self.last_log_ns = self.last_log_ns.max(stamp.log_time_ns);
        self.unflushed = true;
        self.flush_if_due(Instant::now())
    }

    /// Closes the open chunk and flushes the file if the flush interval has passed
    /// since the last flush and a message is waiting. Call it periodically when no
    /// messages arrive, so that the last ones reach the disk too.
    ///
    /// # Errors
    /// An I/O or MCAP error.
    pub fn flush_if_due(&mut self, now: Instant) -> BagResult<()> {
        match self.flush_interval {
            Some(interval) if self.unflushed && now.duration_since(self.last_flush) >= interval => {
                self.flush()
            }
            _ => Ok(()),
        }
    }

    /// Closes the open chunk and flushes the file: everything written so far survives
    /// a crash.
    ///
    /// # Errors
    /// An I/O or MCAP error.
    pub fn flush(&mut self) -> BagResult<()> {
        self.mcap.flush().map_err(BagError::mcap(&self.mcap_path))?;
        self.last_flush = Instant::now();
        self.unflushed = false;
        Ok(())
    }

    /// The metadata of what was written so far.
    pub fn metadata(&self) -> BagMetadata {
        let start = self.first_log_ns.unwrap_or(0);
        BagMetadata {
            relative_file_path: self.file_name.clone(),
            starting_time_ns: start,
            duration_ns: self.last_log_ns.saturating_sub(start),
            message_count: self.message_count,
            topics: self.channels.values().map(|c| c.meta.clone()).collect(),
        }
    }

    /// Writes the `rosbag2` metadata record and the summary, closes the MCAP file and
    /// writes `metadata.yaml` (through a temporary file, so it is never half written).
    ///
    /// # Errors
    /// An I/O or MCAP error.
    pub fn finish(mut self) -> BagResult<BagMetadata> {
        let meta = self.metadata();
        let record = Metadata {
            name: "rosbag2".to_string(),
            metadata: BTreeMap::from([
                (
                    "serialized_metadata".to_string(),
                    meta.serialized_metadata(),
                ),
                ("ROS_DISTRO".to_string(), ROS_DISTRO.to_string()),
            ]),
        };
        self.mcap
            .write_metadata(&record)
            .map_err(BagError::mcap(&self.mcap_path))?;
        self.mcap
            .finish()
            .map_err(BagError::mcap(&self.mcap_path))?;
        let mut file = self.mcap.into_inner();
        file.flush().map_err(BagError::io(&self.mcap_path))?;
        file.get_ref()
            .sync_all()
            .map_err(BagError::io(&self.mcap_path))?;
        write_metadata_yaml(&self.dir, &meta)?;
        Ok(meta)
    }
}

/// Writes `dir/metadata.yaml` for `meta`, replacing any old one atomically.
///
/// # Errors
/// An I/O error.
pub fn write_metadata_yaml(dir: &Path, meta: &BagMetadata) -> BagResult<()> {
    let path = dir.join("metadata.yaml");
    let tmp = dir.join("metadata.yaml.tmp");
    fs::write(&tmp, meta.metadata_yaml()).map_err(BagError::io(&tmp))?;
    fs::rename(&tmp, &path).map_err(BagError::io(&path))
}
