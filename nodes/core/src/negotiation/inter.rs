//! Inter-group negotiation (V2I) at the roadside unit: one global pass order from the
//! groups' agreed orders.

use std::collections::{HashMap, HashSet};

use serde::{Deserialize, Serialize};

use super::decision::{GlobalEntry, GroupOrder, PairDecision};
use super::reasoner::{GlobalOrderRequest, Reasoner};
use super::validate::{check_global, find_cycle, Violation};
use super::{NegotiationOptions, Repeats};
use crate::conflict::{Precedence, Situation};
use crate::error::{CoreError, CoreResult};
use crate::schedule::ordered_topologically;

/// The outcome of the inter-group negotiation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct InterOutcome {
    /// The global pass order: every group member once, with its group.
    pub order: Vec<GlobalEntry>,
    /// Negotiation rounds (0 with fewer than two groups).
    pub rounds: u32,
    /// Whether the fallback order was used.
    pub fallback: bool,
    /// Intra-group priorities that contradict the physical precedences together with
    /// the other groups' orders, and so could not be kept (normally empty).
    pub waived: Vec<PairDecision>,
    /// The violations of every rejected answer, one list per rejected round.
    pub violations: Vec<Vec<Violation>>,
    /// Reasoner errors met on the way.
    pub errors: Vec<String>,
    /// Reasoner calls made.
    pub reasoner_calls: u32,
}

/// The intra-group priorities (consecutive pairs of each group's order) that can be kept
/// together with `required`: added group by group, a priority that would close a cycle
/// is waived. Returns `(kept, waived)`.
pub fn feasible_priorities(
    groups: &[GroupOrder],
    required: &[Precedence],
) -> (Vec<PairDecision>, Vec<PairDecision>) {
    let mut edges: Vec<(String, String)> = required
        .iter()
        .map(|p| (p.first.clone(), p.second.clone()))
        .collect();
    let (mut kept, mut waived) = (Vec::new(), Vec::new());
    for g in groups {
        for w in g.order.windows(2) {
            edges.push((w[0].clone(), w[1].clone()));
            let d = PairDecision::new(w[0].clone(), w[1].clone());
            if find_cycle(&edges).is_some() {
                edges.pop();
                waived.push(d);
            } else {
                kept.push(d);
            }
        }
    }
    (kept, waived)
}

fn entries(order: Vec<String>, group_of: &HashMap<String, usize>) -> Vec<GlobalEntry> {
    order
        .into_iter()
        .map(|id| GlobalEntry {
            group: group_of[&id],
            id,
        })
        .collect()
}

/// Negotiates the global order of `groups` (disjoint, every member in `situation`).
/// Renegotiation and fallback as in the [module docs](super): the fallback order is
/// the topological order of the kept intra-group priorities and the physical
/// precedences, ties by free-flow arrival time, then id.
pub async fn negotiate_global(
    reasoner: &dyn Reasoner,
    groups: &[GroupOrder],
    situation: &Situation,
    opts: &NegotiationOptions,
) -> CoreResult<InterOutcome> {
    let mut group_of: HashMap<String, usize> = HashMap::new();
    let mut indices = HashSet::new();
    for g in groups {
        if !indices.insert(g.group) {
            return Err(CoreError::Invalid(format!(
                "group index {} is used twice",
                g.group
            )));
        }
        for id in &g.order {
            if situation.vehicle(id).is_none() {
                return Err(CoreError::UnknownId(id.clone()));
            }
            if group_of.insert(id.clone(), g.group).is_some() {
                return Err(CoreError::DuplicateId(id.clone()));
            }
        }
    }
    let members: Vec<String> = groups
        .iter()
        .flat_map(|g| g.order.iter().cloned())
        .collect();
    let sit = situation.restrict(&members);
    let required = sit.forced_precedence(opts.brake_max);
    let (kept, waived) = feasible_priorities(groups, &required);
    let mut errors = Vec::new();
    let mut calls = 0;
    let mut history: Vec<Vec<Violation>> = Vec::new();
    if groups.len() < 2 && waived.is_empty() {
        return Ok(InterOutcome {
            order: entries(members, &group_of),
            rounds: 0,
            fallback: false,
            waived,
            violations: history,
            errors,
            reasoner_calls: 0,
        });
    }
    let mut rounds = 0;
    let mut repeats = Repeats::default();
    for round in 1..=1 + opts.max_renegotiations {
        rounds = round;
        let req = GlobalOrderRequest {
            groups: groups.to_vec(),
            situation: sit.clone(),
            required: required.clone(),
            waived: waived.clone(),
            round,
            violations: history.last().cloned().unwrap_or_default(),
        };
        calls += 1;
        match reasoner.global_order(&req).await {
            Ok(reply) => {
                let v = check_global(groups, &reply.order, &required, &waived);
                if v.is_empty() {
                    return Ok(InterOutcome {
                        order: reply.order,
                        rounds: round,
                        fallback: false,
                        waived,
                        violations: history,
                        errors,
                        reasoner_calls: calls,
                    });
                }
                history.push(v);
                if repeats.again(format!("{:?}", reply.order)) {
                    break;
                }
            }
            Err(e) => {
                errors.push(format!("global order, round {round}: {e}"));
                history.push(vec![Violation::ReasonerFailed {
                    message: e.to_string(),
                }]);
                if repeats.failed(&e) {
                    break;
                }
            }
        }
    }
    let mut edges: Vec<(String, String)> = required
        .iter()
        .map(|p| (p.first.clone(), p.second.clone()))
        .collect();
    edges.extend(kept.iter().map(|d| (d.first.clone(), d.second.clone())));
    let order = ordered_topologically(&members, &edges, |id| {
        sit.vehicle(id).map_or(f64::INFINITY, |v| v.eta)
    })
    .ok_or_else(|| CoreError::Invalid("the physical precedences form a cycle".into()))?;
    let order = entries(order, &group_of);
    let bad = check_global(groups, &order, &required, &waived);
    if !bad.is_empty() {
        return Err(CoreError::Invalid(format!(
            "internal global order check failed: {}",
            bad[0]
        )));
    }
    Ok(InterOutcome {
        order,
        rounds,
        fallback: true,
        waived,
        violations: history,
        errors,
        reasoner_calls: calls,
    })
}
