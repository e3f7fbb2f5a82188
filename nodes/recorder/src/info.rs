//! `v2x bag info`: what a bag holds (topics, types, counts, duration).

use std::collections::BTreeMap;
use std::fmt;
use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::error::BagResult;
use crate::reader::Bag;

/// One topic of a bag.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct TopicSummary {
    /// Topic name.
    pub name: String,
    /// ROS type.
    pub type_name: String,
    /// Message encoding (`cdr`).
    pub serialization_format: String,
    /// Messages on the topic.
    pub message_count: u64,
}

/// A summary of a bag, computed from its messages (so it is right for a truncated file
/// too).
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct BagInfo {
    /// The MCAP file.
    pub mcap_path: PathBuf,
    /// MCAP profile (`ros2`).
    pub profile: String,
    /// Messages in the bag.
    pub message_count: u64,
    /// First log time, ns since the epoch (`None` for an empty bag).
    pub start_ns: Option<u64>,
    /// Last log time, ns since the epoch.
    pub end_ns: Option<u64>,
    /// Topics, sorted by name.
    pub topics: Vec<TopicSummary>,
    /// `None` when the file is complete, otherwise why it ends early.
    pub truncated: Option<String>,
    /// Whether `metadata.yaml` is there (it is written when a recording finishes).
    pub has_metadata_yaml: bool,
}

impl BagInfo {
    /// Last minus first log time, ns (0 for an empty bag).
    pub fn duration_ns(&self) -> u64 {
        match (self.start_ns, self.end_ns) {
            (Some(s), Some(e)) => e.saturating_sub(s),
            _ => 0,
        }
    }

    /// Summarises `bag`.
    pub fn of(bag: &Bag) -> Self {
        let mut counts: BTreeMap<u16, u64> = bag.channels.keys().map(|&id| (id, 0)).collect();
        for msg in &bag.messages {
            *counts.entry(msg.channel_id).or_default() += 1;
        }
        let mut topics: Vec<TopicSummary> = bag
            .channels
            .values()
            .map(|c| TopicSummary {
                name: c.topic.clone(),
                type_name: c.type_name.clone(),
                serialization_format: c.message_encoding.clone(),
                message_count: counts[&c.id],
            })
            .collect();
        topics.sort_by(|a, b| a.name.cmp(&b.name));
        Self {
            mcap_path: bag.mcap_path.clone(),
            profile: bag.profile.clone(),
            message_count: bag.messages.len() as u64,
            start_ns: bag.messages.iter().map(|m| m.log_time_ns).min(),
            end_ns: bag.messages.iter().map(|m| m.log_time_ns).max(),
            topics,
            truncated: bag.truncated.clone(),
            has_metadata_yaml: bag.has_metadata_yaml,
        }
    }
}

/// Reads the bag at `dir` and summarises it.
///
/// # Errors
/// As [`Bag::open`].
pub fn info(dir: &Path) -> BagResult<BagInfo> {
    Ok(BagInfo::of(&Bag::open(dir)?))
}

fn secs(ns: u64) -> f64 {
    ns as f64 * 1e-9
}

impl fmt::Display for BagInfo {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "Files:             {}", self.mcap_path.display())?;
        writeln!(f, "Storage id:        mcap (profile {})", self.profile)?;
        writeln!(f, "Duration:          {:.3}s", secs(self.duration_ns()))?;
        if let (Some(s), Some(e)) = (self.start_ns, self.end_ns) {
            writeln!(f, "Start:             {:.3} (ns {s})", secs(s))?;
            writeln!(f, "End:               {:.3} (ns {e})", secs(e))?;
        }
        writeln!(f, "Messages:          {}", self.message_count)?;
        match &self.truncated {
            None => writeln!(f, "Complete:          yes")?,
            Some(why) => writeln!(f, "Complete:          no ({why}); see `v2x bag recover`")?,
        }
        if !self.has_metadata_yaml {
            writeln!(f, "metadata.yaml:     missing")?;
        }
        let width = self.topics.iter().map(|t| t.name.len()).max().unwrap_or(0);
        write!(f, "Topic information:")?;
        if self.topics.is_empty() {
            writeln!(f, " none")?;
        }
        for (i, t) in self.topics.iter().enumerate() {
            let lead = if i == 0 { " " } else { "                   " };
            writeln!(
                f,
                "{lead}Topic: {:<width$} | Type: {} | Count: {} | Serialization Format: {}",
                t.name, t.type_name, t.message_count, t.serialization_format
            )?;
        }
        Ok(())
    }
}
