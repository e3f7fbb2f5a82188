//! Intra-group negotiation (V2V): viewpoints, consistency classes, divergence resolution
//! with renegotiation, and the group's pass order.
//!
//! In a distributed deployment each vehicle agent computes its own viewpoint
//! ([`viewpoint_request`] + [`Reasoner::viewpoint`]) and the group's coordinator runs
//! [`conclude`] on the collected viewpoints; [`negotiate_group`] does both in one place.

use std::collections::{HashMap, HashSet};

use serde::{Deserialize, Serialize};

use super::decision::{PairDecision, VehiclePair};
use super::reasoner::{
    Consistency, ConsistencyRequest, PairVotes, Reasoner, ReasonerError, ResolveRequest,
    ViewpointReply, ViewpointRequest, Vote,
};
use super::validate::{check_decisions, check_order, find_cycle, Violation};
use super::{NegotiationOptions, Repeats};
use crate::conflict::{pair_key, Precedence, Situation};
use crate::error::{CoreError, CoreResult};
use crate::schedule::ordered_topologically;

/// The outcome for one conflicting pair.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PairOutcome {
    /// One vehicle.
    pub a: String,
    /// The other.
    pub b: String,
    /// The viewpoints' votes.
    pub votes: Vec<Vote>,
    /// The consistency class (after the checks described in [`conclude`]).
    pub consistency: Consistency,
    /// The final decision.
    pub decision: PairDecision,
}

/// The outcome of a group's negotiation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct IntraOutcome {
    /// Group index.
    pub group: usize,
    /// The agreed pass order (every member once).
    pub order: Vec<String>,
    /// Per conflicting pair: votes, class, decision.
    pub pairs: Vec<PairOutcome>,
    /// Negotiation rounds (0 for a lone vehicle, at most 1 + max renegotiations).
    pub rounds: u32,
    /// Whether the fallback order was used.
    pub fallback: bool,
    /// The violations of every rejected answer, one list per rejected round.
    pub violations: Vec<Vec<Violation>>,
    /// Reasoner errors met on the way (the protocol carried on without that answer).
    pub errors: Vec<String>,
    /// Reasoner calls made, viewpoints included.
    pub reasoner_calls: u32,
}

fn group_situation(members: &[String], situation: &Situation) -> CoreResult<Situation> {
    let mut seen = HashSet::new();
    for m in members {
        if situation.vehicle(m).is_none() {
            return Err(CoreError::UnknownId(m.clone()));
        }
        if !seen.insert(m.as_str()) {
            return Err(CoreError::DuplicateId(m.clone()));
        }
    }
    Ok(situation.restrict(members))
}

fn pairs_of(situation: &Situation) -> Vec<VehiclePair> {
    situation
        .conflicting_pairs()
        .into_iter()
        .map(|(a, b)| VehiclePair { a, b })
        .collect()
}

/// The request for `vehicle`'s viewpoint on its group `members`.
pub fn viewpoint_request(
    vehicle: &str,
    members: &[String],
    situation: &Situation,
    opts: &NegotiationOptions,
) -> CoreResult<ViewpointRequest> {
    if !members.iter().any(|m| m == vehicle) {
        return Err(CoreError::UnknownId(vehicle.to_string()));
    }
    let sit = group_situation(members, situation)?;
    Ok(ViewpointRequest {
        vehicle: vehicle.to_string(),
        group: members.to_vec(),
        pairs: pairs_of(&sit),
        required: sit.forced_precedence(opts.brake_max),
        situation: sit,
    })
}

/// The deterministic consistency class of a pair's votes: unanimous (at least one
/// vote) = exact; a strict majority = basic; otherwise (a tie, or no votes) = none.
pub fn classify_votes(votes: &PairVotes) -> Consistency {
    let (a, b) = votes.tally();
    match (a, b) {
        (0, 0) => Consistency::None,
        (_, 0) | (0, _) => Consistency::Exact,
        _ if a != b => Consistency::Basic,
        _ => Consistency::None,
    }
}

fn eta_key(situation: &Situation) -> impl Fn(&str) -> f64 + '_ {
    move |id| situation.vehicle(id).map_or(f64::INFINITY, |v| v.eta)
}

fn edges(decisions: &[PairDecision], required: &[Precedence]) -> Vec<(String, String)> {
    decisions
        .iter()
        .map(|d| (d.first.clone(), d.second.clone()))
        .chain(required.iter().map(|p| (p.first.clone(), p.second.clone())))
        .collect()
}

/// Negotiates the pass order of one group: every member's viewpoint from `reasoner`,
/// then [`conclude`].
pub async fn negotiate_group(
    reasoner: &dyn Reasoner,
    group: usize,
    members: &[String],
    situation: &Situation,
    opts: &NegotiationOptions,
) -> CoreResult<IntraOutcome> {
    let sit = group_situation(members, situation)?;
    let mut viewpoints = Vec::with_capacity(members.len());
    if members.len() > 1 && !sit.conflicts.is_empty() {
        for m in members {
            let req = viewpoint_request(m, members, &sit, opts)?;
            viewpoints.push((m.clone(), reasoner.viewpoint(&req).await));
        }
    }
    conclude(reasoner, group, members, &sit, &viewpoints, opts).await
}

/// Concludes a group's negotiation from its members' viewpoints (a missing or failed
/// viewpoint abstains):
/// 1. the votes per conflicting pair are classified by the reasoner; a class of
///    `exact` is only accepted for unanimous votes (else it counts as `basic`), and a
///    pair the reasoner does not classify gets [`classify_votes`];
/// 2. exact pairs are kept, in pair order, unless a kept pair would contradict a
///    physical precedence or close a cycle with the ones kept before: such a pair is
///    classed `basic` and resolved with the rest;
/// 3. the other pairs go to divergence resolution; its answer is checked
///    ([`check_decisions`]) and, on violations, asked again with the violations stated,
///    up to `max_renegotiations` times (fewer if an answer repeats the rejected one
///    before it); then the fallback order is used;
/// 4. the order is the topological order of the decisions and physical precedences,
///    ties by free-flow arrival time, then id.
///
/// Viewpoints count as reasoner calls.
pub async fn conclude(
    reasoner: &dyn Reasoner,
    group: usize,
    members: &[String],
    situation: &Situation,
    viewpoints: &[(String, Result<ViewpointReply, ReasonerError>)],
    opts: &NegotiationOptions,
) -> CoreResult<IntraOutcome> {
    let sit = group_situation(members, situation)?;
    let required = sit.forced_precedence(opts.brake_max);
    let key = eta_key(&sit);
    let mut errors = Vec::new();
    let mut calls = viewpoints.len() as u32;
    if members.len() <= 1 {
        return Ok(IntraOutcome {
            group,
            order: members.to_vec(),
            pairs: Vec::new(),
            rounds: 0,
            fallback: false,
            violations: Vec::new(),
            errors,
            reasoner_calls: calls,
        });
    }
    let pairs = pairs_of(&sit);
    // Votes.
    let mut votes: Vec<PairVotes> = pairs
        .iter()
        .map(|p| PairVotes {
            a: p.a.clone(),
            b: p.b.clone(),
            votes: Vec::new(),
        })
        .collect();
    for (vehicle, reply) in viewpoints {
        if !members.contains(vehicle) {
            return Err(CoreError::UnknownId(vehicle.clone()));
        }
        match reply {
            Ok(r) => {
                for pv in votes.iter_mut() {
                    if let Some(d) = r.decisions.iter().find(|d| d.is_pair(&pv.a, &pv.b)) {
                        pv.votes.push(Vote {
                            vehicle: vehicle.clone(),
                            first: d.first.clone(),
                        });
                    }
                }
            }
            Err(e) => errors.push(format!("viewpoint of {vehicle}: {e}")),
        }
    }
    // Classes.
    let mut classes: Vec<Consistency> = votes.iter().map(classify_votes).collect();
    if !pairs.is_empty() {
        calls += 1;
        match reasoner
            .classify(&ConsistencyRequest {
                group: members.to_vec(),
                pairs: votes.clone(),
            })
            .await
        {
            Ok(reply) => {
                for (i, pv) in votes.iter().enumerate() {
                    if let Some(c) = reply
                        .classes
                        .iter()
                        .find(|c| pair_key(&c.a, &c.b) == pair_key(&pv.a, &pv.b))
                    {
                        classes[i] = match c.class {
                            Consistency::Exact if classify_votes(pv) != Consistency::Exact => {
                                Consistency::Basic
                            }
                            other => other,
                        };
                    }
                }
            }
            Err(e) => errors.push(format!("classification: {e}")),
        }
    }
    // Keep the exact pairs that are sound.
    let mut agreed: Vec<PairDecision> = Vec::new();
    for (i, pv) in votes.iter().enumerate() {
        if classes[i] != Consistency::Exact {
            continue;
        }
        let first = &pv.votes[0].first;
        let second = if *first == pv.a { &pv.b } else { &pv.a };
        let d = PairDecision::new(first.clone(), second.clone());
        let mut trial = agreed.clone();
        trial.push(d.clone());
        if find_cycle(&edges(&trial, &required)).is_some() {
            classes[i] = Consistency::Basic;
        } else {
            agreed = trial;
        }
    }
    let disputed: Vec<PairVotes> = votes
        .iter()
        .zip(&classes)
        .filter(|(_, c)| **c != Consistency::Exact)
        .map(|(v, _)| v.clone())
        .collect();
    let disputed_pairs: Vec<VehiclePair> = disputed
        .iter()
        .map(|v| VehiclePair {
            a: v.a.clone(),
            b: v.b.clone(),
        })
        .collect();

    let mut history: Vec<Vec<Violation>> = Vec::new();
    let mut settled: Option<(u32, Vec<PairDecision>)> = None;
    let mut rounds = 0;
    let mut repeats = Repeats::default();
    for round in 1..=1 + opts.max_renegotiations {
        rounds = round;
        let decisions = if disputed.is_empty() {
            Vec::new()
        } else {
            calls += 1;
            let req = ResolveRequest {
                group: members.to_vec(),
                situation: sit.clone(),
                agreed: agreed.clone(),
                disputed: disputed.clone(),
                required: required.clone(),
                round,
                violations: history.last().cloned().unwrap_or_default(),
            };
            match reasoner.resolve(&req).await {
                Ok(r) => r.decisions,
                Err(e) => {
                    history.push(vec![Violation::ReasonerFailed {
                        message: e.to_string(),
                    }]);
                    if repeats.failed(&e) {
                        break;
                    }
                    continue;
                }
            }
        };
        match check_decisions(
            members,
            &pairs,
            &agreed,
            &disputed_pairs,
            &decisions,
            &required,
        ) {
            Ok(all) => {
                settled = Some((round, all));
                break;
            }
            Err(v) => {
                history.push(v);
                if repeats.again(format!("{decisions:?}")) {
                    break;
                }
            }
        }
    }
    let (rounds, fallback, decisions) = match settled {
        Some((r, all)) => (r, false, all),
        None => (rounds, true, agreed.clone()),
    };
    let order =
        ordered_topologically(members, &edges(&decisions, &required), &key).ok_or_else(|| {
            CoreError::Invalid(format!(
                "group {group}: the physical precedences of the group form a cycle"
            ))
        })?;
    let bad = check_order(members, &order, &required);
    if !bad.is_empty() {
        // Unreachable by construction; never let an invalid order out.
        return Err(CoreError::Invalid(format!(
            "group {group}: internal order check failed: {}",
            bad[0]
        )));
    }
    let pos: HashMap<&str, usize> = order
        .iter()
        .enumerate()
        .map(|(i, id)| (id.as_str(), i))
        .collect();
    let pair_outcomes = votes
        .into_iter()
        .zip(classes)
        .map(|(pv, consistency)| {
            let decision = if pos[pv.a.as_str()] < pos[pv.b.as_str()] {
                PairDecision::new(pv.a.clone(), pv.b.clone())
            } else {
                PairDecision::new(pv.b.clone(), pv.a.clone())
            };
            PairOutcome {
                a: pv.a,
                b: pv.b,
                votes: pv.votes,
                consistency,
                decision,
            }
        })
        .collect();
    Ok(IntraOutcome {
        group,
        order,
        pairs: pair_outcomes,
        rounds,
        fallback,
        violations: history,
        errors,
        reasoner_calls: calls,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn votes(a: &str, b: &str, firsts: &[&str]) -> PairVotes {
        PairVotes {
            a: a.into(),
            b: b.into(),
            votes: firsts
                .iter()
                .enumerate()
                .map(|(i, f)| Vote {
                    vehicle: format!("v{i}"),
                    first: f.to_string(),
                })
                .collect(),
        }
    }

    #[test]
    fn consistency_classes() {
        assert_eq!(
            classify_votes(&votes("a", "b", &["a", "a", "a"])),
            Consistency::Exact
        );
        assert_eq!(classify_votes(&votes("a", "b", &["b"])), Consistency::Exact);
        assert_eq!(
            classify_votes(&votes("a", "b", &["a", "a", "b"])),
            Consistency::Basic
        );
        assert_eq!(
            classify_votes(&votes("a", "b", &["a", "b"])),
            Consistency::None
        );
        assert_eq!(classify_votes(&votes("a", "b", &[])), Consistency::None);
    }
}
