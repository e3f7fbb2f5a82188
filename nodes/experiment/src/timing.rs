//! Real time in the experiment: the synchronisation mode of the bridge, the deadline and
//! fail-safe figures of one episode (the bridge's `timing` block), and their aggregate
//! over a cell.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

/// How simulated time advances.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SyncMode {
    /// The simulation waits for every command of a step (reproducible, the default).
    #[default]
    Lockstep,
    /// Simulated time runs at wall rate (times a factor); a vehicle without a valid
    /// command performs its minimal-risk manoeuvre.
    Realtime,
}

impl SyncMode {
    /// The bridge's arguments for this mode.
    pub fn bridge_args(self, realtime_factor: f64) -> Vec<String> {
        match self {
            Self::Lockstep => Vec::new(),
            Self::Realtime => vec![
                "--sync".into(),
                "realtime".into(),
                "--realtime-factor".into(),
                realtime_factor.to_string(),
            ],
        }
    }
}

impl fmt::Display for SyncMode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::Lockstep => "lockstep",
            Self::Realtime => "realtime",
        })
    }
}

/// A sync mode that is neither `lockstep` nor `realtime`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("sync must be lockstep or realtime, got {0:?}")]
pub struct UnknownSyncMode(pub String);

impl FromStr for SyncMode {
    type Err = UnknownSyncMode;
    fn from_str(s: &str) -> Result<Self, UnknownSyncMode> {
        match s {
            "lockstep" => Ok(Self::Lockstep),
            "realtime" => Ok(Self::Realtime),
            _ => Err(UnknownSyncMode(s.to_owned())),
        }
    }
}

/// Median, 99th percentile and maximum of a sample (`n` = 0: none).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Quantiles {
    /// Sample size.
    pub n: u64,
    /// Median.
    pub p50: Option<f64>,
    /// 99th percentile.
    pub p99: Option<f64>,
    /// Maximum.
    pub max: Option<f64>,
}

/// Deadlines and fail-safe of one episode, as the bridge counted them.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Timing {
    /// Steps on which some driving vehicle had no command answering that step.
    pub steps_missed: u64,
    /// Vehicle-steps applied from a command answering that very step.
    pub fresh_commands: u64,
    /// Vehicle-steps applied from an older, still valid command.
    pub old_commands_applied: u64,
    /// Older valid commands refused because they would commit the vehicle to a zone.
    pub old_commands_refused: u64,
    /// Vehicle-steps of minimal-risk manoeuvre.
    pub mrm_vehicle_steps: u64,
    /// How often a minimal-risk manoeuvre began.
    pub mrm_triggered: u64,
    /// Simulated seconds from the states a command answers to its application.
    pub command_age_s: Quantiles,
    /// Wall seconds from publishing a step's states to the first commands answering it.
    pub command_latency_s: Quantiles,
}

/// The timing of a cell's completed episodes.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TimingCell {
    /// Steps simulated.
    pub steps: u64,
    /// Steps on which a command deadline was missed.
    pub steps_missed: u64,
    /// `steps_missed / steps`; `None` without steps.
    pub miss_rate: Option<f64>,
    /// Minimal-risk manoeuvres begun.
    pub mrm_triggered: u64,
    /// Vehicle-steps of minimal-risk manoeuvre.
    pub mrm_vehicle_steps: u64,
    /// Command age at application (simulated s): median of the episodes' medians.
    pub age_p50: Option<f64>,
    /// Command age: the worst episode's 99th percentile.
    pub age_p99_worst: Option<f64>,
    /// Command age: the maximum.
    pub age_max: Option<f64>,
    /// States -> commands latency (wall s): the worst episode's 99th percentile.
    pub latency_p99_worst: Option<f64>,
    /// States -> commands latency: the maximum.
    pub latency_max: Option<f64>,
}

impl TimingCell {
    /// Aggregates `(steps, timing)` of each episode; `None` when none has timing.
    pub fn of<'a>(episodes: impl IntoIterator<Item = (u64, &'a Timing)>) -> Option<Self> {
        let episodes: Vec<(u64, &Timing)> = episodes.into_iter().collect();
        if episodes.is_empty() {
            return None;
        }
        let steps: u64 = episodes.iter().map(|(s, _)| s).sum();
        let missed: u64 = episodes.iter().map(|(_, t)| t.steps_missed).sum();
        let worst = |f: fn(&Timing) -> Option<f64>| {
            episodes.iter().filter_map(|(_, t)| f(t)).reduce(f64::max)
        };
        let mut medians: Vec<f64> = episodes
            .iter()
            .filter_map(|(_, t)| t.command_age_s.p50)
            .collect();
        medians.sort_by(f64::total_cmp);
        Some(Self {
            steps,
            steps_missed: missed,
            miss_rate: (steps > 0).then(|| missed as f64 / steps as f64),
            mrm_triggered: episodes.iter().map(|(_, t)| t.mrm_triggered).sum(),
            mrm_vehicle_steps: episodes.iter().map(|(_, t)| t.mrm_vehicle_steps).sum(),
            age_p50: medians.get(medians.len() / 2).copied(),
            age_p99_worst: worst(|t| t.command_age_s.p99),
            age_max: worst(|t| t.command_age_s.max),
            latency_p99_worst: worst(|t| t.command_latency_s.p99),
            latency_max: worst(|t| t.command_latency_s.max),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sync_modes_parse_and_give_the_bridge_arguments() {
        assert_eq!("realtime".parse::<SyncMode>(), Ok(SyncMode::Realtime));
        assert!("fast".parse::<SyncMode>().is_err());
        assert!(SyncMode::Lockstep.bridge_args(1.0).is_empty());
        assert_eq!(
            SyncMode::Realtime.bridge_args(0.5),
            ["--sync", "realtime", "--realtime-factor", "0.5"]
        );
    }

    #[test]
    fn timing_adds_up_over_episodes() {
        let t = |missed, p50, p99, max| Timing {
            steps_missed: missed,
            mrm_triggered: missed,
            command_age_s: Quantiles {
                n: 10,
                p50: Some(p50),
                p99: Some(p99),
                max: Some(max),
            },
            ..Timing::default()
        };
        let (a, b, c) = (
            t(0, 0.0, 0.0, 0.0),
            t(2, 0.1, 0.2, 0.3),
            t(1, 0.0, 0.1, 0.1),
        );
        let cell = TimingCell::of([(100, &a), (100, &b), (200, &c)]).unwrap();
        assert_eq!(
            (cell.steps, cell.steps_missed, cell.mrm_triggered),
            (400, 3, 3)
        );
        assert_eq!(cell.miss_rate, Some(3.0 / 400.0));
        assert_eq!(cell.age_p50, Some(0.0));
        assert_eq!(
            (cell.age_p99_worst, cell.age_max, cell.latency_max),
            (Some(0.2), Some(0.3), None)
        );
        assert!(TimingCell::of([]).is_none());
        // The bridge's block parses, "n": 0 quantiles included.
        let parsed: Timing = serde_json::from_str(
            r#"{"steps_missed": 1, "command_age_s": {"n": 0}, "mrm_phases": {"clearing": 3}}"#,
        )
        .unwrap();
        assert_eq!(parsed.steps_missed, 1);
        assert_eq!(parsed.command_age_s.p99, None);
    }
}
