//! The reasoner interface: the four decisions the negotiation protocol asks for, as
//! structured requests and replies. Requests and replies are plain data (serde): an
//! LLM reasoner renders the request as its prompt (`v2x_llm::prompts`, the one
//! renderer of prompt text) and parses the answer back ([`parse_reply`]); records keep
//! the structured request as JSON. The decisions and orders the replies carry are in
//! [`super::decision`], which the rule checker ([`super::validate`]) reads as well.

use async_trait::async_trait;
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use thiserror::Error;

use super::decision::{GlobalEntry, GroupOrder, PairDecision, VehiclePair};
use super::validate::Violation;
use crate::conflict::{Precedence, Situation};

/// Decision 1: a vehicle's own viewpoint on every conflicting pair of its group.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ViewpointRequest {
    /// Whose viewpoint: decide from this vehicle's safety and efficiency.
    pub vehicle: String,
    /// The group members.
    pub group: Vec<String>,
    /// Conflict and following information of the group.
    pub situation: Situation,
    /// The pairs to decide.
    pub pairs: Vec<VehiclePair>,
    /// Precedences that are physical facts (leader before follower, a vehicle already
    /// holding a zone before the other).
    pub required: Vec<Precedence>,
}

/// A vehicle's viewpoint.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ViewpointReply {
    /// One decision per requested pair.
    pub decisions: Vec<PairDecision>,
    /// Free-text justification.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub reason: String,
}

/// One vehicle's vote on a pair.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Vote {
    /// The voting vehicle.
    pub vehicle: String,
    /// Who it wants to pass first.
    pub first: String,
}

/// The votes on one pair.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PairVotes {
    /// One vehicle.
    pub a: String,
    /// The other.
    pub b: String,
    /// The votes, one per vehicle that gave a viewpoint on this pair.
    pub votes: Vec<Vote>,
}

impl PairVotes {
    /// `(votes for a first, votes for b first)`.
    pub fn tally(&self) -> (usize, usize) {
        let a = self.votes.iter().filter(|v| v.first == self.a).count();
        (a, self.votes.len() - a)
    }
}

/// The consistency classes of the paper.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Consistency {
    /// Every viewpoint agrees: the decision is kept as it is.
    Exact,
    /// Most agree: goes to divergence resolution.
    Basic,
    /// No agreement: goes to divergence resolution.
    None,
}

/// Decision 2: classify the consistency of the viewpoints on each pair.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ConsistencyRequest {
    /// The group members.
    pub group: Vec<String>,
    /// The votes per pair.
    pub pairs: Vec<PairVotes>,
}

/// The class of one pair.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PairClass {
    /// One vehicle.
    pub a: String,
    /// The other.
    pub b: String,
    /// Its class.
    pub class: Consistency,
}

/// The classes of all pairs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ConsistencyReply {
    /// One class per pair.
    pub classes: Vec<PairClass>,
}

/// Decision 3: resolve the pairs without exact consensus.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ResolveRequest {
    /// The group members.
    pub group: Vec<String>,
    /// Conflict and following information of the group.
    pub situation: Situation,
    /// Pairs already agreed (exact consensus): keep them.
    pub agreed: Vec<PairDecision>,
    /// Pairs to decide, with the vehicles' preferences.
    pub disputed: Vec<PairVotes>,
    /// Physical precedences that must hold.
    pub required: Vec<Precedence>,
    /// 1 for the first negotiation, then 2, 3, ... for renegotiations.
    pub round: u32,
    /// What was wrong with the previous answer (empty in round 1).
    pub violations: Vec<Violation>,
}

/// Decisions for the disputed pairs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ResolveReply {
    /// One decision per disputed pair.
    pub decisions: Vec<PairDecision>,
    /// Free-text justification.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub reason: String,
}

/// Decision 4: the global pass order from the groups' orders (roadside unit).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GlobalOrderRequest {
    /// Each group's agreed order.
    pub groups: Vec<GroupOrder>,
    /// Conflict information of all vehicles (speeds, distances to conflict points) and
    /// the leader-follower pairs.
    pub situation: Situation,
    /// Physical precedences that must hold.
    pub required: Vec<Precedence>,
    /// Intra-group priorities that cannot all hold together with `required` and are
    /// therefore waived (normally empty).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub waived: Vec<PairDecision>,
    /// 1 for the first negotiation, then 2, 3, ...
    pub round: u32,
    /// What was wrong with the previous answer.
    pub violations: Vec<Violation>,
}

/// The global pass order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GlobalOrderReply {
    /// Every vehicle once, first to pass first.
    pub order: Vec<GlobalEntry>,
    /// Free-text justification.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub reason: String,
}

/// A reasoner failure (transport, parse, model).
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum ReasonerError {
    /// The reply was not valid JSON of the expected shape.
    #[error("unparsable reply: {0}")]
    Parse(String),
    /// The reasoner could not be reached or failed.
    #[error("reasoner unavailable: {0}")]
    Unavailable(String),
    /// The reasoner cannot decide this request.
    #[error("reasoner failed: {0}")]
    Failed(String),
}

/// The decisions the negotiation protocol asks for. Implementations must be usable from
/// several tasks (`Send + Sync`); the deterministic one is
/// [`RuleReasoner`](super::rule::RuleReasoner).
#[async_trait]
pub trait Reasoner: Send + Sync {
    /// A short name for logs and results.
    fn name(&self) -> &str;
    /// Decision 1: the viewpoint of `req.vehicle`.
    async fn viewpoint(&self, req: &ViewpointRequest) -> Result<ViewpointReply, ReasonerError>;
    /// Decision 2: consistency classes.
    async fn classify(&self, req: &ConsistencyRequest) -> Result<ConsistencyReply, ReasonerError>;
    /// Decision 3: divergence resolution.
    async fn resolve(&self, req: &ResolveRequest) -> Result<ResolveReply, ReasonerError>;
    /// Decision 4: the global order.
    async fn global_order(
        &self,
        req: &GlobalOrderRequest,
    ) -> Result<GlobalOrderReply, ReasonerError>;
}

/// Parses a reply from model output: the outermost `{...}` in `text`, so that prose or
/// code fences around the JSON are tolerated.
pub fn parse_reply<T: DeserializeOwned>(text: &str) -> Result<T, ReasonerError> {
    let (Some(start), Some(end)) = (text.find('{'), text.rfind('}')) else {
        return Err(ReasonerError::Parse("no JSON object in the reply".into()));
    };
    if end < start {
        return Err(ReasonerError::Parse("no JSON object in the reply".into()));
    }
    serde_json::from_str(&text[start..=end]).map_err(|e| ReasonerError::Parse(e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn replies_parse_from_model_text() {
        let r: ResolveReply = parse_reply(
            "Sure!\n```json\n{\"decisions\":[{\"first\":\"a\",\"second\":\"b\"}]}\n```",
        )
        .unwrap();
        assert_eq!(r.decisions, vec![PairDecision::new("a", "b")]);
        assert!(matches!(
            parse_reply::<ResolveReply>("no json"),
            Err(ReasonerError::Parse(_))
        ));
        assert!(matches!(
            parse_reply::<ResolveReply>("{\"decisions\": 3}"),
            Err(ReasonerError::Parse(_))
        ));
        let g: GlobalOrderReply = parse_reply(r#"{"order":[{"id":"a","group":0}]}"#).unwrap();
        assert_eq!(
            g.order[0],
            GlobalEntry {
                id: "a".into(),
                group: 0
            }
        );
        let c: ConsistencyReply =
            parse_reply(r#"{"classes":[{"a":"x","b":"y","class":"basic"}]}"#).unwrap();
        assert_eq!(c.classes[0].class, Consistency::Basic);
    }

    #[test]
    fn requests_round_trip_through_json() {
        let req = ResolveRequest {
            group: vec!["a".into(), "b".into()],
            situation: Situation {
                vehicles: vec![],
                conflicts: vec![],
                leader_follower: vec![],
                zone_radius: 3.5,
            },
            agreed: vec![],
            disputed: vec![PairVotes {
                a: "a".into(),
                b: "b".into(),
                votes: vec![
                    Vote {
                        vehicle: "a".into(),
                        first: "a".into(),
                    },
                    Vote {
                        vehicle: "b".into(),
                        first: "b".into(),
                    },
                ],
            }],
            required: vec![],
            round: 2,
            violations: vec![Violation::Cycle {
                ids: vec!["a".into(), "b".into(), "a".into()],
            }],
        };
        let back: ResolveRequest =
            serde_json::from_str(&serde_json::to_string(&req).unwrap()).unwrap();
        assert_eq!(back, req);
    }
}
