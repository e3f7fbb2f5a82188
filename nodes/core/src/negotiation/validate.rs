//! The rule checker of the negotiation. Every check returns the list of violations,
//! each naming what is wrong, so that a renegotiation can state them.
//!
//! Rules (paper Section III-B):
//! 1. no vehicle omitted or added (nor listed twice);
//! 2. a follower never before its leader (and, here, never against a vehicle that
//!    already holds the conflict zone);
//! 3. the pairwise decisions form no cycle, also transitively;
//! 4. (inter-group) every intra-group priority is preserved and every vehicle carries
//!    its own group.

use std::collections::{BTreeMap, BTreeSet, HashMap, HashSet};
use std::fmt;

use serde::{Deserialize, Serialize};

use super::decision::{GlobalEntry, GroupOrder, PairDecision, VehiclePair};
use crate::conflict::{Precedence, PrecedenceReason};

/// One broken rule.
#[derive(Debug, Clone, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(tag = "rule", rename_all = "snake_case")]
#[non_exhaustive]
pub enum Violation {
    /// A vehicle of the group is missing.
    Omitted {
        /// The missing vehicle.
        id: String,
    },
    /// A vehicle that is not part of the negotiation appears.
    Added {
        /// The unknown vehicle.
        id: String,
    },
    /// A vehicle appears more than once.
    Duplicate {
        /// The repeated vehicle.
        id: String,
    },
    /// A pair that had to be decided was not.
    MissingPair {
        /// One vehicle.
        a: String,
        /// The other.
        b: String,
    },
    /// A pair was decided both ways.
    Contradictory {
        /// One vehicle.
        a: String,
        /// The other.
        b: String,
    },
    /// A decision about two vehicles that do not conflict.
    NotAConflict {
        /// One vehicle.
        a: String,
        /// The other.
        b: String,
    },
    /// A decision reverses an agreed (exact-consensus) decision.
    ContradictsAgreed {
        /// Agreed to pass first.
        first: String,
        /// Agreed to pass second.
        second: String,
    },
    /// A follower is put before its leader.
    FollowerBeforeLeader {
        /// The leader.
        leader: String,
        /// The follower.
        follower: String,
    },
    /// A vehicle is put before one that already holds their conflict zone.
    AgainstCommitted {
        /// Holds the zone.
        first: String,
        /// Was put before it.
        second: String,
    },
    /// The decisions form a cycle (ids along it, first repeated at the end).
    Cycle {
        /// The cycle.
        ids: Vec<String>,
    },
    /// The global order reverses a group's order.
    IntraOrderViolated {
        /// The group.
        group: usize,
        /// First in the group's order.
        first: String,
        /// Second in the group's order.
        second: String,
    },
    /// A vehicle is listed with the wrong group.
    WrongGroup {
        /// The vehicle.
        id: String,
        /// Its group.
        expected: usize,
        /// The group given.
        got: usize,
    },
    /// The reasoner failed to answer.
    ReasonerFailed {
        /// Its error.
        message: String,
    },
}

impl fmt::Display for Violation {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Omitted { id } => write!(f, "vehicle {id} is omitted"),
            Self::Added { id } => write!(f, "vehicle {id} is not part of this negotiation"),
            Self::Duplicate { id } => write!(f, "vehicle {id} appears more than once"),
            Self::MissingPair { a, b } => write!(f, "no decision for the pair {a} and {b}"),
            Self::Contradictory { a, b } => write!(f, "the pair {a} and {b} is decided both ways"),
            Self::NotAConflict { a, b } => write!(f, "{a} and {b} have no conflict to decide"),
            Self::ContradictsAgreed { first, second } => {
                write!(
                    f,
                    "{first} before {second} was agreed by all and must be kept"
                )
            }
            Self::FollowerBeforeLeader { leader, follower } => {
                write!(f, "follower {follower} is put before its leader {leader}")
            }
            Self::AgainstCommitted { first, second } => {
                write!(
                    f,
                    "{second} is put before {first}, which is already in their conflict zone"
                )
            }
            Self::Cycle { ids } => {
                write!(f, "the decisions form a cycle: {}", ids.join(" before "))
            }
            Self::IntraOrderViolated {
                group,
                first,
                second,
            } => {
                write!(
                    f,
                    "group {group} agreed {first} before {second}, the global order reverses it"
                )
            }
            Self::WrongGroup { id, expected, got } => {
                write!(f, "vehicle {id} belongs to group {expected}, not {got}")
            }
            Self::ReasonerFailed { message } => write!(f, "no usable answer: {message}"),
        }
    }
}

fn precedence_violation(p: &Precedence) -> Violation {
    match p.reason {
        PrecedenceReason::Leader => Violation::FollowerBeforeLeader {
            leader: p.first.clone(),
            follower: p.second.clone(),
        },
        PrecedenceReason::Committed => Violation::AgainstCommitted {
            first: p.first.clone(),
            second: p.second.clone(),
        },
    }
}

/// A cycle in the directed graph of `edges` (first -> second), if any: the ids along it
/// with the first repeated at the end. Deterministic (nodes visited in sorted order).
pub fn find_cycle(edges: &[(String, String)]) -> Option<Vec<String>> {
    let mut adj: BTreeMap<&str, BTreeSet<&str>> = BTreeMap::new();
    for (a, b) in edges {
        adj.entry(a).or_default().insert(b);
        adj.entry(b).or_default();
    }
    // 0 = new, 1 = on stack, 2 = done.
    let mut state: HashMap<&str, u8> = HashMap::new();
    for &start in adj.keys() {
        if state.get(start).copied().unwrap_or(0) != 0 {
            continue;
        }
        let mut stack: Vec<(&str, Vec<&str>)> =
            vec![(start, adj[start].iter().copied().rev().collect())];
        state.insert(start, 1);
        while let Some((node, next)) = stack.last_mut() {
            match next.pop() {
                Some(n) => match state.get(n).copied().unwrap_or(0) {
                    0 => {
                        state.insert(n, 1);
                        stack.push((n, adj[n].iter().copied().rev().collect()));
                    }
                    1 => {
                        let pos = stack
                            .iter()
                            .position(|(x, _)| *x == n)
                            .expect("on the stack");
                        let mut ids: Vec<String> =
                            stack[pos..].iter().map(|(x, _)| x.to_string()).collect();
                        ids.push(n.to_string());
                        return Some(ids);
                    }
                    _ => {}
                },
                None => {
                    state.insert(node, 2);
                    stack.pop();
                }
            }
        }
    }
    None
}

/// Checks an order of `members`: everyone exactly once, nobody else, every required
/// precedence among them kept.
pub fn check_order(
    members: &[String],
    order: &[String],
    required: &[Precedence],
) -> Vec<Violation> {
    let mut out = Vec::new();
    let known: HashSet<&str> = members.iter().map(String::as_str).collect();
    let mut pos: HashMap<&str, usize> = HashMap::new();
    for (i, id) in order.iter().enumerate() {
        if !known.contains(id.as_str()) {
            out.push(Violation::Added { id: id.clone() });
        } else if pos.insert(id, i).is_some() {
            out.push(Violation::Duplicate { id: id.clone() });
        }
    }
    for m in members {
        if !pos.contains_key(m.as_str()) {
            out.push(Violation::Omitted { id: m.clone() });
        }
    }
    for p in required {
        if let (Some(a), Some(b)) = (pos.get(p.first.as_str()), pos.get(p.second.as_str())) {
            if a > b {
                out.push(precedence_violation(p));
            }
        }
    }
    out
}

/// Checks the pairwise decisions of an intra-group negotiation: `decisions` must decide
/// every pair of `disputed` exactly once, only conflicting pairs of `members`, without
/// reversing `agreed` or `required`, and `agreed + decisions + required` must be acyclic.
/// Returns the full set of decisions (agreed first) when there is no violation.
pub fn check_decisions(
    members: &[String],
    conflicting: &[VehiclePair],
    agreed: &[PairDecision],
    disputed: &[VehiclePair],
    decisions: &[PairDecision],
    required: &[Precedence],
) -> Result<Vec<PairDecision>, Vec<Violation>> {
    let mut out = Vec::new();
    let known: HashSet<&str> = members.iter().map(String::as_str).collect();
    let mut reported_unknown = HashSet::new();
    let mut decided: HashMap<(String, String), &PairDecision> = HashMap::new();
    for d in decisions {
        let mut ok = true;
        for id in [&d.first, &d.second] {
            if !known.contains(id.as_str()) {
                ok = false;
                if reported_unknown.insert(id.clone()) {
                    out.push(Violation::Added { id: id.clone() });
                }
            }
        }
        if !ok {
            continue;
        }
        if !conflicting.iter().any(|p| d.is_pair(&p.a, &p.b)) {
            out.push(Violation::NotAConflict {
                a: d.first.clone(),
                b: d.second.clone(),
            });
            continue;
        }
        let key = crate::conflict::pair_key(&d.first, &d.second);
        match decided.get(&key) {
            Some(prev) if prev.first != d.first => {
                out.push(Violation::Contradictory {
                    a: key.0.clone(),
                    b: key.1.clone(),
                });
            }
            Some(_) => {}
            None => {
                decided.insert(key, d);
            }
        }
    }
    for p in disputed {
        if !decided.contains_key(&crate::conflict::pair_key(&p.a, &p.b)) {
            out.push(Violation::MissingPair {
                a: p.a.clone(),
                b: p.b.clone(),
            });
        }
    }
    for a in agreed {
        if let Some(d) = decided.get(&crate::conflict::pair_key(&a.first, &a.second)) {
            if d.first != a.first {
                out.push(Violation::ContradictsAgreed {
                    first: a.first.clone(),
                    second: a.second.clone(),
                });
            }
        }
    }
    for p in required {
        if let Some(d) = decided.get(&crate::conflict::pair_key(&p.first, &p.second)) {
            if d.first != p.first {
                out.push(precedence_violation(p));
            }
        }
    }
    // The final set: agreed, then the new decisions on pairs not agreed.
    let mut all: Vec<PairDecision> = agreed.to_vec();
    let mut new: Vec<&PairDecision> = decided
        .values()
        .copied()
        .filter(|d| !agreed.iter().any(|a| a.is_pair(&d.first, &d.second)))
        .collect();
    new.sort();
    all.extend(new.into_iter().cloned());
    let mut edges: Vec<(String, String)> = all
        .iter()
        .map(|d| (d.first.clone(), d.second.clone()))
        .collect();
    edges.extend(required.iter().map(|p| (p.first.clone(), p.second.clone())));
    if let Some(ids) = find_cycle(&edges) {
        out.push(Violation::Cycle { ids });
    }
    if out.is_empty() {
        Ok(all)
    } else {
        Err(out)
    }
}

/// Checks a global order against the groups' orders: every vehicle of every group once
/// and nobody else, each with its own group, required precedences kept, and every
/// intra-group priority kept except the `waived` ones.
pub fn check_global(
    groups: &[GroupOrder],
    order: &[GlobalEntry],
    required: &[Precedence],
    waived: &[PairDecision],
) -> Vec<Violation> {
    let members: Vec<String> = groups
        .iter()
        .flat_map(|g| g.order.iter().cloned())
        .collect();
    let ids: Vec<String> = order.iter().map(|e| e.id.clone()).collect();
    let mut out = check_order(&members, &ids, required);
    let group_of: HashMap<&str, usize> = groups
        .iter()
        .flat_map(|g| g.order.iter().map(move |id| (id.as_str(), g.group)))
        .collect();
    for e in order {
        if let Some(&expected) = group_of.get(e.id.as_str()) {
            if expected != e.group {
                out.push(Violation::WrongGroup {
                    id: e.id.clone(),
                    expected,
                    got: e.group,
                });
            }
        }
    }
    let pos: HashMap<&str, usize> = ids
        .iter()
        .enumerate()
        .map(|(i, id)| (id.as_str(), i))
        .rev()
        .collect();
    for g in groups {
        for w in g.order.windows(2) {
            if waived.iter().any(|d| d.first == w[0] && d.second == w[1]) {
                continue;
            }
            if let (Some(a), Some(b)) = (pos.get(w[0].as_str()), pos.get(w[1].as_str())) {
                if a > b {
                    out.push(Violation::IntraOrderViolated {
                        group: g.group,
                        first: w[0].clone(),
                        second: w[1].clone(),
                    });
                }
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ids(v: &[&str]) -> Vec<String> {
        v.iter().map(|s| s.to_string()).collect()
    }

    fn pair(a: &str, b: &str) -> VehiclePair {
        VehiclePair {
            a: a.into(),
            b: b.into(),
        }
    }

    fn lead(l: &str, f: &str) -> Precedence {
        Precedence {
            first: l.into(),
            second: f.into(),
            reason: PrecedenceReason::Leader,
        }
    }

    #[test]
    fn order_rules_are_each_named() {
        let m = ids(&["a", "b", "c"]);
        assert!(check_order(&m, &ids(&["a", "b", "c"]), &[]).is_empty());
        assert_eq!(
            check_order(&m, &ids(&["a", "b"]), &[]),
            vec![Violation::Omitted { id: "c".into() }]
        );
        assert_eq!(
            check_order(&m, &ids(&["a", "b", "c", "z"]), &[]),
            vec![Violation::Added { id: "z".into() }]
        );
        assert_eq!(
            check_order(&m, &ids(&["a", "b", "c", "a"]), &[]),
            vec![Violation::Duplicate { id: "a".into() }]
        );
        assert_eq!(
            check_order(&m, &ids(&["b", "a", "c"]), &[lead("a", "b")]),
            vec![Violation::FollowerBeforeLeader {
                leader: "a".into(),
                follower: "b".into()
            }]
        );
        let committed = Precedence {
            first: "c".into(),
            second: "a".into(),
            reason: PrecedenceReason::Committed,
        };
        assert_eq!(
            check_order(&m, &ids(&["a", "b", "c"]), &[committed]),
            vec![Violation::AgainstCommitted {
                first: "c".into(),
                second: "a".into()
            }]
        );
    }

    #[test]
    fn cycles_are_found_also_transitively() {
        let e = |a: &str, b: &str| (a.to_string(), b.to_string());
        assert_eq!(find_cycle(&[e("a", "b"), e("b", "c")]), None);
        assert_eq!(
            find_cycle(&[e("a", "b"), e("b", "a")]),
            Some(ids(&["a", "b", "a"]))
        );
        assert_eq!(
            find_cycle(&[e("a", "b"), e("b", "c"), e("c", "a")]),
            Some(ids(&["a", "b", "c", "a"]))
        );
        assert_eq!(
            find_cycle(&[e("x", "y"), e("b", "c"), e("c", "d"), e("d", "b")]),
            Some(ids(&["b", "c", "d", "b"]))
        );
    }

    #[test]
    fn decision_rules_are_each_named() {
        let m = ids(&["a", "b", "c"]);
        let conf = vec![pair("a", "b"), pair("b", "c"), pair("a", "c")];
        let d = |f: &str, s: &str| PairDecision::new(f, s);
        // Valid.
        let all = check_decisions(
            &m,
            &conf,
            &[d("a", "b")],
            &[pair("b", "c"), pair("a", "c")],
            &[d("b", "c"), d("a", "c")],
            &[],
        )
        .unwrap();
        assert_eq!(all.len(), 3);
        let err = |agreed: &[PairDecision],
                   disputed: &[VehiclePair],
                   dec: &[PairDecision],
                   req: &[Precedence]| {
            check_decisions(&m, &conf, agreed, disputed, dec, req).unwrap_err()
        };
        assert_eq!(
            err(&[], &[pair("a", "b")], &[], &[]),
            vec![Violation::MissingPair {
                a: "a".into(),
                b: "b".into()
            }]
        );
        assert!(err(&[], &[pair("a", "b")], &[d("a", "z")], &[])
            .contains(&Violation::Added { id: "z".into() }));
        assert_eq!(
            err(&[], &[pair("a", "b")], &[d("a", "b"), d("b", "a")], &[]),
            vec![Violation::Contradictory {
                a: "a".into(),
                b: "b".into()
            }]
        );
        let m2 = ids(&["a", "b", "c", "d"]);
        assert!(check_decisions(&m2, &conf, &[], &[], &[d("a", "d")], &[])
            .unwrap_err()
            .contains(&Violation::NotAConflict {
                a: "a".into(),
                b: "d".into()
            }));
        assert_eq!(
            err(
                &[d("a", "b")],
                &[pair("b", "c")],
                &[d("c", "b"), d("b", "a")],
                &[]
            ),
            vec![Violation::ContradictsAgreed {
                first: "a".into(),
                second: "b".into()
            }]
        );
        assert!(
            err(&[], &[pair("a", "b")], &[d("b", "a")], &[lead("a", "b")]).contains(
                &Violation::FollowerBeforeLeader {
                    leader: "a".into(),
                    follower: "b".into()
                }
            )
        );
        let cyc = err(
            &[d("a", "b")],
            &[pair("b", "c"), pair("a", "c")],
            &[d("b", "c"), d("c", "a")],
            &[],
        );
        assert_eq!(
            cyc,
            vec![Violation::Cycle {
                ids: ids(&["a", "b", "c", "a"])
            }]
        );
        // Transitive cycle through a leader-follower pair: a < b (decided), b leads... c leads a.
        let cyc2 = err(
            &[],
            &[pair("a", "b"), pair("b", "c")],
            &[d("a", "b"), d("b", "c")],
            &[lead("c", "a")],
        );
        assert!(matches!(&cyc2[..], [Violation::Cycle { .. }]), "{cyc2:?}");
    }

    #[test]
    fn global_rules_are_each_named() {
        let groups = vec![
            GroupOrder {
                group: 0,
                order: ids(&["a", "b"]),
            },
            GroupOrder {
                group: 1,
                order: ids(&["c"]),
            },
        ];
        let e = |id: &str, g: usize| GlobalEntry {
            id: id.into(),
            group: g,
        };
        assert!(check_global(&groups, &[e("c", 1), e("a", 0), e("b", 0)], &[], &[]).is_empty());
        assert_eq!(
            check_global(&groups, &[e("b", 0), e("a", 0), e("c", 1)], &[], &[]),
            vec![Violation::IntraOrderViolated {
                group: 0,
                first: "a".into(),
                second: "b".into()
            }]
        );
        assert!(check_global(
            &groups,
            &[e("b", 0), e("a", 0), e("c", 1)],
            &[],
            &[PairDecision::new("a", "b")]
        )
        .is_empty());
        assert_eq!(
            check_global(&groups, &[e("a", 0), e("b", 1), e("c", 1)], &[], &[]),
            vec![Violation::WrongGroup {
                id: "b".into(),
                expected: 0,
                got: 1
            }]
        );
        assert_eq!(
            check_global(&groups, &[e("a", 0), e("b", 0)], &[], &[]),
            vec![Violation::Omitted { id: "c".into() }]
        );
        assert_eq!(
            check_global(
                &groups,
                &[e("c", 1), e("a", 0), e("b", 0)],
                &[lead("a", "c")],
                &[]
            ),
            vec![Violation::FollowerBeforeLeader {
                leader: "a".into(),
                follower: "c".into()
            }]
        );
        // Every violation reads as one clear sentence.
        assert_eq!(
            Violation::FollowerBeforeLeader {
                leader: "a".into(),
                follower: "c".into()
            }
            .to_string(),
            "follower c is put before its leader a"
        );
    }
}
