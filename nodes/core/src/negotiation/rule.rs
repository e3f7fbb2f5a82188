//! The deterministic reasoner. Same request, same reply.
//!
//! * **Viewpoint** of vehicle `v` on a pair `{a, b}`: a physical precedence between
//!   them decides. Otherwise take the pair's conflict point reached first (smallest
//!   free-flow arrival of either) with arrival times `t_a`, `t_b`. If `v` is `a`, it
//!   wants to go first unless `b` arrives more than `margin` earlier: `a` first iff
//!   `t_a <= t_b + margin` (and symmetrically for `b`). A third vehicle is neutral:
//!   the earlier arrival first, ties by id.
//! * **Classification**: [`classify_votes`] (unanimous =
//!   exact, strict majority = basic, else none).
//! * **Divergence resolution**: among the orders of the group that keep the agreed
//!   pairs and the physical precedences, the one with the least total delay as the
//!   planner realises it ([`schedule::optimal`](crate::schedule::optimal)); its
//!   decisions on the disputed pairs.
//! * **Global order**: likewise over all vehicles, keeping each group's order.

use async_trait::async_trait;

use super::decision::{GlobalEntry, PairDecision};
use super::intra::classify_votes;
use super::reasoner::{
    ConsistencyReply, ConsistencyRequest, GlobalOrderReply, GlobalOrderRequest, PairClass,
    Reasoner, ReasonerError, ResolveReply, ResolveRequest, ViewpointReply, ViewpointRequest,
};
use crate::conflict::Situation;
use crate::planner::PlannerOptions;
use crate::schedule::{optimal, SearchOptions};

/// The deterministic reasoner.
#[derive(Debug, Clone, PartialEq)]
pub struct RuleReasoner {
    /// Self-interest margin (s): how much earlier the other vehicle must arrive before a
    /// vehicle concedes the pass.
    pub margin: f64,
    /// The planner that judges the candidate orders.
    pub planner: PlannerOptions,
    /// Limits of the order search.
    pub search: SearchOptions,
}

impl Default for RuleReasoner {
    fn default() -> Self {
        Self {
            margin: 1.0,
            planner: PlannerOptions::default(),
            search: SearchOptions::default(),
        }
    }
}

impl RuleReasoner {
    /// With the given planner options, default margin and search.
    pub fn with_planner(planner: PlannerOptions) -> Self {
        Self {
            planner,
            ..Self::default()
        }
    }

    fn best_order(
        &self,
        situation: &Situation,
        precedence: Vec<(String, String)>,
    ) -> Result<Vec<String>, ReasonerError> {
        optimal(situation, &precedence, &self.planner, &self.search)
            .map(|s| s.order)
            .map_err(|e| ReasonerError::Failed(e.to_string()))
    }
}

/// `(eta of a, eta of b)` at the pair's conflict point reached first.
fn pair_etas(situation: &Situation, a: &str, b: &str) -> Option<(f64, f64)> {
    situation
        .conflicts
        .iter()
        .filter(|c| c.is_pair(a, b))
        .map(|c| {
            if c.a == a {
                (c.eta_a, c.eta_b)
            } else {
                (c.eta_b, c.eta_a)
            }
        })
        .min_by(|x, y| x.0.min(x.1).total_cmp(&y.0.min(y.1)))
}

#[async_trait]
impl Reasoner for RuleReasoner {
    fn name(&self) -> &str {
        "rule"
    }

    async fn viewpoint(&self, req: &ViewpointRequest) -> Result<ViewpointReply, ReasonerError> {
        let me = req.vehicle.as_str();
        let decisions = req
            .pairs
            .iter()
            .map(|p| {
                if let Some(f) = req
                    .required
                    .iter()
                    .find(|f| PairDecision::new(&*f.first, &*f.second).is_pair(&p.a, &p.b))
                {
                    return PairDecision::new(f.first.clone(), f.second.clone());
                }
                let (ta, tb) = pair_etas(&req.situation, &p.a, &p.b).unwrap_or((0.0, 0.0));
                let a_first = if me == p.a {
                    ta <= tb + self.margin
                } else if me == p.b {
                    tb > ta + self.margin
                } else {
                    ta < tb || (ta == tb && p.a <= p.b)
                };
                if a_first {
                    PairDecision::new(p.a.clone(), p.b.clone())
                } else {
                    PairDecision::new(p.b.clone(), p.a.clone())
                }
            })
            .collect();
        Ok(ViewpointReply {
            decisions,
            reason: String::new(),
        })
    }

    async fn classify(&self, req: &ConsistencyRequest) -> Result<ConsistencyReply, ReasonerError> {
        Ok(ConsistencyReply {
            classes: req
                .pairs
                .iter()
                .map(|p| PairClass {
                    a: p.a.clone(),
                    b: p.b.clone(),
                    class: classify_votes(p),
                })
                .collect(),
        })
    }

    async fn resolve(&self, req: &ResolveRequest) -> Result<ResolveReply, ReasonerError> {
        let precedence = req
            .agreed
            .iter()
            .map(|d| (d.first.clone(), d.second.clone()))
            .collect();
        let order = self.best_order(&req.situation, precedence)?;
        let pos = |id: &str| order.iter().position(|x| x == id);
        let decisions = req
            .disputed
            .iter()
            .map(|p| match (pos(&p.a), pos(&p.b)) {
                (Some(i), Some(j)) if j < i => PairDecision::new(p.b.clone(), p.a.clone()),
                _ => PairDecision::new(p.a.clone(), p.b.clone()),
            })
            .collect();
        Ok(ResolveReply {
            decisions,
            reason: "least total planned delay".into(),
        })
    }

    async fn global_order(
        &self,
        req: &GlobalOrderRequest,
    ) -> Result<GlobalOrderReply, ReasonerError> {
        let precedence = req
            .groups
            .iter()
            .flat_map(|g| g.order.windows(2).map(|w| (w[0].clone(), w[1].clone())))
            .filter(|(a, b)| !req.waived.iter().any(|d| d.first == *a && d.second == *b))
            .collect();
        let order = self.best_order(&req.situation, precedence)?;
        let group_of = |id: &str| {
            req.groups
                .iter()
                .find(|g| g.order.iter().any(|x| x == id))
                .map_or(0, |g| g.group)
        };
        Ok(GlobalOrderReply {
            order: order
                .into_iter()
                .map(|id| GlobalEntry {
                    group: group_of(&id),
                    id,
                })
                .collect(),
            reason: "least total planned delay keeping every group's order".into(),
        })
    }
}
