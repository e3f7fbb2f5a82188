//! The reasoner behind the negotiation, chosen on the command line ([`ReasonerArgs`], one
//! factory [`make_reasoner`]), with the deadline and exchanges of an LLM reasoner
//! ([`NodeReasoner`]).

use std::fmt;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};

use clap::{Args, ValueEnum};
use v2x_core::negotiation::{Reasoner, RuleReasoner};
use v2x_core::planner::PlannerOptions;
use v2x_llm::prompts::Prompts;
use v2x_llm::transcript::read_jsonl;
use v2x_llm::{replay_reasoner, Exchange, HttpConfig, LlmReasoner};

use crate::error::ConfigError;

/// The reasoners a node can use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
#[non_exhaustive]
pub enum ReasonerKind {
    /// The deterministic rule reasoner of v2x-core.
    Rule,
    /// The embedded model (SmolLM2-135M, in this process; `V2X_LLM_MODEL_PATH`).
    Embedded,
    /// An OpenAI-compatible server (`--llm-url`, `--llm-model`, `V2X_LLM_*`).
    Openai,
    /// A recorded transcript (`--transcript`), no model.
    Replay,
}

/// Command-line options of the reasoner.
#[derive(Debug, Clone, PartialEq, Args)]
pub struct ReasonerArgs {
    /// Who answers the negotiation's questions.
    #[arg(long, value_enum, default_value_t = ReasonerKind::Rule)]
    pub reasoner: ReasonerKind,
    /// Rule reasoner: how much earlier [s] another vehicle must arrive before a vehicle
    /// concedes the pass in its own viewpoint.
    #[arg(long, default_value_t = RuleReasoner::default().margin)]
    pub rule_margin: f64,
    /// OpenAI reasoner: the server's base URL up to `/v1` (default: $V2X_LLM_BASE_URL,
    /// else `v2x llm-serve`'s address).
    #[arg(long)]
    pub llm_url: Option<String>,
    /// OpenAI reasoner: the model name (default: $V2X_LLM_MODEL, else the embedded one).
    #[arg(long)]
    pub llm_model: Option<String>,
    /// Replay reasoner: the JSON Lines transcript to answer from (an experiment
    /// episode's `exchanges.jsonl`).
    #[arg(long)]
    pub transcript: Option<PathBuf>,
}

impl Default for ReasonerArgs {
    fn default() -> Self {
        Self {
            reasoner: ReasonerKind::Rule,
            rule_margin: RuleReasoner::default().margin,
            llm_url: None,
            llm_model: None,
            transcript: None,
        }
    }
}

/// A node's reasoner: what the negotiation asks, and for an LLM reasoner its deadline
/// and the exchanges it made, which the node publishes.
#[derive(Clone)]
pub struct NodeReasoner {
    reasoner: Arc<dyn Reasoner>,
    llm: Option<Arc<LlmReasoner>>,
}

impl fmt::Debug for NodeReasoner {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_tuple("NodeReasoner").field(&self.name()).finish()
    }
}

impl<R: Reasoner + 'static> From<Arc<R>> for NodeReasoner {
    fn from(reasoner: Arc<R>) -> Self {
        Self {
            reasoner,
            llm: None,
        }
    }
}

impl From<LlmReasoner> for NodeReasoner {
    fn from(reasoner: LlmReasoner) -> Self {
        let llm = Arc::new(reasoner);
        Self {
            reasoner: llm.clone(),
            llm: Some(llm),
        }
    }
}

impl NodeReasoner {
    /// The reasoner to ask.
    pub fn get(&self) -> &dyn Reasoner {
        self.reasoner.as_ref()
    }

    /// Its name, for records and logs.
    pub fn name(&self) -> &str {
        self.reasoner.name()
    }

    /// Calls made more than `budget` from now fail at once, so that a negotiation
    /// reaches its fallback in time (LLM reasoners; the rule reasoner never waits).
    pub fn set_budget(&self, budget: Duration) {
        if let Some(llm) = &self.llm {
            llm.set_deadline(Some(Instant::now() + budget));
        }
    }

    /// The LLM exchanges since the last call, in order (none for the rule reasoner).
    pub fn take_exchanges(&self) -> Vec<Exchange> {
        self.llm
            .as_ref()
            .map_or_else(Vec::new, |l| l.transcript().take())
    }
}

fn llm_error(e: v2x_llm::LlmError) -> ConfigError {
    ConfigError::Reasoner(e.to_string())
}

/// The reasoner `args` name, judging orders with `planner` where it plans.
///
/// # Errors
/// [`ConfigError`] for unusable options, a model that does not load, or a transcript
/// that cannot be read.
pub fn make_reasoner(
    args: &ReasonerArgs,
    planner: &PlannerOptions,
) -> Result<NodeReasoner, ConfigError> {
    let misplaced = |option: &'static str, given: bool, kinds: &str| {
        if given {
            Err(ConfigError::BadOption {
                option,
                reason: format!("only applies to --reasoner {kinds}"),
            })
        } else {
            Ok(())
        }
    };
    let openai = args.reasoner == ReasonerKind::Openai;
    misplaced("llm-url", args.llm_url.is_some() && !openai, "openai")?;
    misplaced("llm-model", args.llm_model.is_some() && !openai, "openai")?;
    let replay = args.reasoner == ReasonerKind::Replay;
    misplaced("transcript", args.transcript.is_some() && !replay, "replay")?;
    match args.reasoner {
        ReasonerKind::Rule => {
            if !(args.rule_margin.is_finite() && args.rule_margin >= 0.0) {
                return Err(ConfigError::BadOption {
                    option: "rule-margin",
                    reason: format!("must be a finite number >= 0, got {}", args.rule_margin),
                });
            }
            Ok(Arc::new(RuleReasoner {
                margin: args.rule_margin,
                ..RuleReasoner::with_planner(*planner)
            })
            .into())
        }
        ReasonerKind::Embedded => Ok(LlmReasoner::embedded().map_err(llm_error)?.into()),
        ReasonerKind::Openai => {
            let lookup = |key: &str| match key {
                "V2X_LLM_BASE_URL" if args.llm_url.is_some() => args.llm_url.clone(),
                "V2X_LLM_MODEL" if args.llm_model.is_some() => args.llm_model.clone(),
                _ => std::env::var(key).ok().filter(|v| !v.is_empty()),
            };
            let config = HttpConfig::from_lookup(lookup).map_err(llm_error)?;
            Ok(LlmReasoner::openai_with(config).map_err(llm_error)?.into())
        }
        ReasonerKind::Replay => {
            let path = args.transcript.as_deref().ok_or(ConfigError::BadOption {
                option: "transcript",
                reason: "--reasoner replay needs the transcript to replay".to_owned(),
            })?;
            let exchanges = read_jsonl(path).map_err(llm_error)?;
            let prompts = Prompts::from_env().map_err(llm_error)?;
            Ok(replay_reasoner(exchanges, prompts).into())
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_factory_checks_its_options() {
        let planner = PlannerOptions::default();
        let r = make_reasoner(&ReasonerArgs::default(), &planner).unwrap();
        assert_eq!(r.name(), "rule");
        assert!(r.take_exchanges().is_empty());
        let bad = ReasonerArgs {
            rule_margin: -1.0,
            ..ReasonerArgs::default()
        };
        assert!(make_reasoner(&bad, &planner).is_err());
        let url_for_rule = ReasonerArgs {
            llm_url: Some("http://127.0.0.1:1/v1".into()),
            ..ReasonerArgs::default()
        };
        let e = make_reasoner(&url_for_rule, &planner).unwrap_err();
        assert!(e.to_string().contains("--llm-url"), "{e}");
        let replay_without_file = ReasonerArgs {
            reasoner: ReasonerKind::Replay,
            ..ReasonerArgs::default()
        };
        let e = make_reasoner(&replay_without_file, &planner).unwrap_err();
        assert!(e.to_string().contains("--transcript"), "{e}");
        let replay_missing_file = ReasonerArgs {
            reasoner: ReasonerKind::Replay,
            transcript: Some("/nonexistent/exchanges.jsonl".into()),
            ..ReasonerArgs::default()
        };
        let e = make_reasoner(&replay_missing_file, &planner).unwrap_err();
        assert!(
            e.to_string().contains("/nonexistent/exchanges.jsonl"),
            "{e}"
        );
    }

    #[test]
    fn an_openai_reasoner_is_made_without_contacting_the_server() {
        let args = ReasonerArgs {
            reasoner: ReasonerKind::Openai,
            llm_url: Some("http://127.0.0.1:9/v1".into()),
            llm_model: Some("some-model".into()),
            ..ReasonerArgs::default()
        };
        let r = make_reasoner(&args, &PlannerOptions::default()).unwrap();
        assert_eq!(r.name(), "llm:some-model");
    }
}
