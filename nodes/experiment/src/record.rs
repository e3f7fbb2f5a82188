//! One line of `episodes.jsonl`.

use serde::{Deserialize, Serialize};
use v2x_llm::{Exchange, Validation};

use crate::timing::{SyncMode, Timing};

/// Post-encroachment time of one conflicting pair at one conflict point.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PairPet {
    /// The vehicle that passed first.
    pub first: String,
    /// The vehicle that passed second.
    pub second: String,
    /// Seconds from `first` leaving the conflict zone to `second` entering it.
    pub pet: f64,
}

/// Negotiation rounds of one group (or of the roadside unit).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GroupRounds {
    /// Vehicles taking part.
    pub size: usize,
    /// Rounds: 0 for a lone vehicle, 1 for an agreement at the first try, at most 21.
    pub rounds: u32,
    /// `intra` (V2V) or `inter` (V2I).
    pub level: String,
    /// Whether the safe fallback order was used.
    pub fallback: bool,
}

/// What an LLM reasoner did in one episode, from its exchanges.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct LlmUse {
    /// Calls to the model.
    pub calls: u32,
    /// Calls whose reply was usable.
    pub valid: u32,
    /// Calls whose reply could not be used (not JSON, schema, unknown ids).
    pub invalid: u32,
    /// Calls with no reply (timeout, HTTP error, deadline).
    pub failed: u32,
    /// Prompt tokens over all calls.
    pub prompt_tokens: u64,
    /// Generated tokens over all calls.
    pub completion_tokens: u64,
    /// Wall seconds per call.
    pub latency_mean_s: Option<f64>,
    /// Wall seconds of the slowest call.
    pub latency_max_s: Option<f64>,
}

impl LlmUse {
    /// Counts and latencies of `exchanges` (`None` latencies without any).
    pub fn of(exchanges: &[Exchange]) -> Self {
        let mut u = Self {
            calls: exchanges.len() as u32,
            ..Self::default()
        };
        for e in exchanges {
            match e.validation {
                Validation::Valid => u.valid += 1,
                Validation::Invalid { .. } => u.invalid += 1,
                Validation::Failed { .. } => u.failed += 1,
            }
            u.prompt_tokens += u64::from(e.prompt_tokens);
            u.completion_tokens += u64::from(e.completion_tokens);
            u.latency_max_s = Some(u.latency_max_s.map_or(e.latency_s, |m| m.max(e.latency_s)));
        }
        if !exchanges.is_empty() {
            u.latency_mean_s =
                Some(exchanges.iter().map(|e| e.latency_s).sum::<f64>() / exchanges.len() as f64);
        }
        u
    }
}

/// The outcome of one episode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeRecord {
    /// The method's name (`ivd`, `ign`, `iign`, ..., `idm`).
    pub method: String,
    /// Vehicles spawned.
    pub vehicles: usize,
    /// Scenario seed.
    pub seed: u64,
    /// `None` when the episode ran to its end; otherwise why it failed. A failed
    /// episode is never counted as safe.
    pub failure: Option<String>,
    /// Why earlier attempts at this episode failed to run (it was run again).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub earlier_failures: Vec<String>,
    /// Whether any vehicle crashed.
    pub collision: bool,
    /// The vehicles that crashed.
    pub crashed_vehicles: Vec<String>,
    /// The vehicles that left the box.
    pub cleared_vehicles: Vec<String>,
    /// Smallest PET in seconds; `None` if no pair conflicted.
    pub min_pet: Option<f64>,
    /// PET of every pair at every conflict zone both entered.
    pub pets: Vec<PairPet>,
    /// Mean over vehicles of their mean speed, m/s (`None` if nothing ran).
    pub mean_speed: Option<f64>,
    /// Mean over cleared vehicles of travel time minus free-flow travel time, s.
    pub mean_delay: Option<f64>,
    /// Rounds of every settled negotiation (Fig. 5).
    pub rounds: Vec<GroupRounds>,
    /// Negotiations that ended in the fallback order.
    pub fallbacks: u32,
    /// Reasoner calls: viewpoints, individual decisions and reasoner-taken decisions.
    pub reasoner_calls: u32,
    /// LLM calls, tokens and latency (LLM reasoners only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub llm: Option<LlmUse>,
    /// How simulated time advanced.
    #[serde(default)]
    pub sync: SyncMode,
    /// Policy steps simulated.
    #[serde(default)]
    pub steps: u64,
    /// Deadlines and fail-safe, as the bridge counted them.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub timing: Option<Timing>,
    /// Simulated seconds.
    pub sim_s: f64,
    /// Wall-clock seconds.
    pub wall_s: f64,
}

impl EpisodeRecord {
    /// A record for an episode that could not be run to its end.
    pub fn failed(method: &str, vehicles: usize, seed: u64, reason: String, wall_s: f64) -> Self {
        Self {
            method: method.to_owned(),
            vehicles,
            seed,
            failure: Some(reason),
            earlier_failures: Vec::new(),
            collision: false,
            crashed_vehicles: Vec::new(),
            cleared_vehicles: Vec::new(),
            min_pet: None,
            pets: Vec::new(),
            mean_speed: None,
            mean_delay: None,
            rounds: Vec::new(),
            fallbacks: 0,
            reasoner_calls: 0,
            llm: None,
            sync: SyncMode::default(),
            steps: 0,
            timing: None,
            sim_s: 0.0,
            wall_s,
        }
    }

    /// Ran to the end without a collision.
    pub fn safe(&self) -> bool {
        self.failure.is_none() && !self.collision
    }
}
