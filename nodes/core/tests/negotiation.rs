//! The negotiation protocol through its public API: round counting, renegotiation with
//! the violations stated, the fallback after 20 renegotiations or as soon as a rejected
//! answer is repeated, the deterministic reasoner's decisions.

use std::sync::Mutex;

use async_trait::async_trait;
use v2x_core::conflict::{Conflict, LeaderFollower, Situation, VehicleInfo};
use v2x_core::negotiation::validate::{check_global, check_order, Violation};
use v2x_core::negotiation::{
    block_on, negotiate_global, negotiate_group, ConsistencyReply, ConsistencyRequest, GlobalEntry,
    GlobalOrderReply, GlobalOrderRequest, GroupOrder, NegotiationOptions, PairDecision, Reasoner,
    ReasonerError, ResolveReply, ResolveRequest, RuleReasoner, ViewpointReply, ViewpointRequest,
};

fn veh(id: &str, eta: f64) -> VehicleInfo {
    VehicleInfo {
        id: id.into(),
        position: [0.0, 0.0],
        speed: 8.0,
        to_stop_line: Some(40.0),
        clear_distance: 70.0,
        eta,
    }
}

fn crossing(a: &str, b: &str, da: f64, db: f64) -> Conflict {
    Conflict::crossing(a, b, da, db, 8.0)
}

/// Three vehicles, every pair in conflict.
fn triangle() -> Situation {
    Situation {
        vehicles: vec![veh("a", 5.0), veh("b", 5.5), veh("c", 6.0)],
        conflicts: vec![
            crossing("a", "b", 45.0, 47.0),
            crossing("b", "c", 46.0, 48.0),
            crossing("c", "a", 47.0, 49.0),
        ],
        leader_follower: vec![],
        zone_radius: 3.5,
    }
}

/// `leader` 10 m ahead of `follower` on a shared lane.
fn leads(leader: &str, follower: &str) -> LeaderFollower {
    LeaderFollower {
        leader: leader.into(),
        follower: follower.into(),
        gap: 10.0,
        shared_ahead: 50.0,
    }
}

/// Group `group`'s local order.
fn group(group: usize, order: &[&str]) -> GroupOrder {
    GroupOrder {
        group,
        order: ids(order),
    }
}

fn ids(v: &[&str]) -> Vec<String> {
    v.iter().map(|s| s.to_string()).collect()
}

/// Votes the cyclic a < b < c < a everywhere and resolves with the same cycle; its
/// global orders always leave a vehicle out (the last one). When it `wavers`, every
/// second answer is wrong another way (no resolution; the first vehicle left out), so
/// no answer repeats the one before it.
#[derive(Default)]
struct Stubborn {
    wavers: bool,
    resolve_requests: Mutex<Vec<ResolveRequest>>,
    global_requests: Mutex<Vec<GlobalOrderRequest>>,
}

impl Stubborn {
    fn wavering() -> Self {
        Self {
            wavers: true,
            ..Self::default()
        }
    }

    fn other_way(&self, round: u32) -> bool {
        self.wavers && round.is_multiple_of(2)
    }
}

fn cyclic(a: &str, b: &str) -> PairDecision {
    let rank = |x: &str| match x {
        "a" => 0,
        "b" => 1,
        _ => 2,
    };
    // a before b, b before c, c before a.
    let (first, second) = if (rank(b) + 3 - rank(a)) % 3 == 1 {
        (a, b)
    } else {
        (b, a)
    };
    PairDecision::new(first, second)
}

#[async_trait]
impl Reasoner for Stubborn {
    fn name(&self) -> &str {
        "stubborn"
    }
    async fn viewpoint(&self, req: &ViewpointRequest) -> Result<ViewpointReply, ReasonerError> {
        Ok(ViewpointReply {
            decisions: req.pairs.iter().map(|p| cyclic(&p.a, &p.b)).collect(),
            reason: String::new(),
        })
    }
    async fn classify(&self, req: &ConsistencyRequest) -> Result<ConsistencyReply, ReasonerError> {
        RuleReasoner::default().classify(req).await
    }
    async fn resolve(&self, req: &ResolveRequest) -> Result<ResolveReply, ReasonerError> {
        self.resolve_requests.lock().unwrap().push(req.clone());
        let decisions = if self.other_way(req.round) {
            Vec::new()
        } else {
            req.disputed.iter().map(|p| cyclic(&p.a, &p.b)).collect()
        };
        Ok(ResolveReply {
            decisions,
            reason: String::new(),
        })
    }
    async fn global_order(
        &self,
        req: &GlobalOrderRequest,
    ) -> Result<GlobalOrderReply, ReasonerError> {
        self.global_requests.lock().unwrap().push(req.clone());
        let mut order: Vec<GlobalEntry> = req
            .groups
            .iter()
            .flat_map(|g| {
                g.order.iter().map(|id| GlobalEntry {
                    id: id.clone(),
                    group: g.group,
                })
            })
            .collect();
        if self.other_way(req.round) {
            order.remove(0);
        } else {
            order.pop();
        }
        Ok(GlobalOrderReply {
            order,
            reason: String::new(),
        })
    }
}

#[test]
fn a_reasoner_that_keeps_answering_wrongly_ends_in_the_fallback_after_20_renegotiations() {
    let sit = triangle();
    let r = Stubborn::wavering();
    let opts = NegotiationOptions::default();
    let out = block_on(negotiate_group(&r, 0, &ids(&["a", "b", "c"]), &sit, &opts)).unwrap();
    assert!(out.fallback);
    assert_eq!(out.rounds, 21);
    assert_eq!(out.violations.len(), 21);
    for (i, v) in out.violations.iter().enumerate() {
        match i % 2 {
            0 => assert!(matches!(&v[..], [Violation::Cycle { .. }]), "{v:?}"),
            _ => assert!(matches!(&v[..], [Violation::MissingPair { .. }]), "{v:?}"),
        }
    }
    // The exact pairs a<b and b<c are kept; c<a would close the cycle and was disputed.
    assert_eq!(out.order, ids(&["a", "b", "c"]));
    assert!(check_order(&ids(&["a", "b", "c"]), &out.order, &[]).is_empty());
    // Each renegotiation states the previous violations.
    let reqs = r.resolve_requests.lock().unwrap();
    assert_eq!(reqs.len(), 21);
    assert!(reqs[0].violations.is_empty() && reqs[0].round == 1);
    assert!(
        matches!(&reqs[20].violations[..], [Violation::MissingPair { .. }]) && reqs[20].round == 21
    );
    // 3 viewpoints + 1 classification + 21 resolutions.
    assert_eq!(out.reasoner_calls, 25);
}

#[test]
fn a_repeated_rejected_answer_ends_the_negotiation_in_the_fallback() {
    let sit = triangle();
    let r = Stubborn::default();
    let opts = NegotiationOptions::default();
    let out = block_on(negotiate_group(&r, 0, &ids(&["a", "b", "c"]), &sit, &opts)).unwrap();
    assert_eq!((out.rounds, out.fallback), (2, true));
    assert_eq!(out.violations.len(), 2);
    // The second request named the cycle; the answer was the same cycle.
    let reqs = r.resolve_requests.lock().unwrap();
    assert!(matches!(&reqs[1].violations[..], [Violation::Cycle { .. }]));
    assert_eq!(reqs[0].disputed, reqs[1].disputed);
    // 3 viewpoints + 1 classification + 2 resolutions.
    assert_eq!(out.reasoner_calls, 6);
    assert_eq!(out.order, ids(&["a", "b", "c"]));

    let groups = vec![group(0, &["a", "b"]), group(1, &["c"])];
    let out = block_on(negotiate_global(&r, &groups, &sit, &opts)).unwrap();
    assert_eq!((out.rounds, out.fallback, out.reasoner_calls), (2, true, 2));
}

#[test]
fn renegotiation_limit_is_configurable_and_counts_rounds() {
    let sit = triangle();
    let r = Stubborn::wavering();
    let opts = NegotiationOptions {
        max_renegotiations: 3,
        ..NegotiationOptions::default()
    };
    let out = block_on(negotiate_group(&r, 0, &ids(&["a", "b", "c"]), &sit, &opts)).unwrap();
    assert_eq!((out.rounds, out.fallback), (4, true));
}

/// Answers the global order wrong once, then right.
struct LearnsOnce {
    calls: Mutex<u32>,
}

#[async_trait]
impl Reasoner for LearnsOnce {
    fn name(&self) -> &str {
        "learns-once"
    }
    async fn viewpoint(&self, req: &ViewpointRequest) -> Result<ViewpointReply, ReasonerError> {
        RuleReasoner::default().viewpoint(req).await
    }
    async fn classify(&self, req: &ConsistencyRequest) -> Result<ConsistencyReply, ReasonerError> {
        RuleReasoner::default().classify(req).await
    }
    async fn resolve(&self, req: &ResolveRequest) -> Result<ResolveReply, ReasonerError> {
        RuleReasoner::default().resolve(req).await
    }
    async fn global_order(
        &self,
        req: &GlobalOrderRequest,
    ) -> Result<GlobalOrderReply, ReasonerError> {
        let n = {
            let mut n = self.calls.lock().unwrap();
            *n += 1;
            *n
        };
        if n == 1 {
            // Reverses group 0.
            let order = vec![
                GlobalEntry {
                    id: "b".into(),
                    group: 0,
                },
                GlobalEntry {
                    id: "a".into(),
                    group: 0,
                },
                GlobalEntry {
                    id: "c".into(),
                    group: 1,
                },
            ];
            return Ok(GlobalOrderReply {
                order,
                reason: String::new(),
            });
        }
        assert_eq!(req.round, 2);
        assert!(req.violations.contains(&Violation::IntraOrderViolated {
            group: 0,
            first: "a".into(),
            second: "b".into()
        }));
        RuleReasoner::default().global_order(req).await
    }
}

#[test]
fn global_negotiation_renegotiates_with_the_violation_stated() {
    let sit = triangle();
    let groups = vec![group(0, &["a", "b"]), group(1, &["c"])];
    let r = LearnsOnce {
        calls: Mutex::new(0),
    };
    let out = block_on(negotiate_global(
        &r,
        &groups,
        &sit,
        &NegotiationOptions::default(),
    ))
    .unwrap();
    assert_eq!(
        (out.rounds, out.fallback, out.reasoner_calls),
        (2, false, 2)
    );
    assert_eq!(out.violations.len(), 1);
    assert!(check_global(&groups, &out.order, &[], &[]).is_empty());
}

#[test]
fn global_fallback_keeps_the_groups_and_leaders() {
    let mut sit = triangle();
    sit.leader_follower.push(leads("c", "a"));
    let groups = vec![group(0, &["a", "b"]), group(1, &["c"])];
    let r = Stubborn::wavering();
    let out = block_on(negotiate_global(
        &r,
        &groups,
        &sit,
        &NegotiationOptions::default(),
    ))
    .unwrap();
    assert_eq!((out.rounds, out.fallback), (21, true));
    for (i, v) in out.violations.iter().enumerate() {
        let left_out = if i % 2 == 0 { "c" } else { "a" };
        assert!(
            v.contains(&Violation::Omitted {
                id: left_out.into()
            }),
            "{v:?}"
        );
    }
    let order: Vec<&str> = out.order.iter().map(|e| e.id.as_str()).collect();
    assert_eq!(order, vec!["c", "a", "b"]);
}

#[test]
fn cyclic_group_orders_and_leaders_waive_an_intra_priority() {
    // Group 0 says a before b, group 1 says c before d, but d leads a and b leads c.
    let mut sit = triangle();
    sit.vehicles.push(veh("d", 7.0));
    sit.conflicts = vec![
        crossing("a", "b", 40.0, 42.0),
        crossing("c", "d", 44.0, 46.0),
    ];
    sit.leader_follower = vec![leads("d", "a"), leads("b", "c")];
    let groups = vec![group(0, &["a", "b"]), group(1, &["c", "d"])];
    let out = block_on(negotiate_global(
        &RuleReasoner::default(),
        &groups,
        &sit,
        &NegotiationOptions::default(),
    ))
    .unwrap();
    assert_eq!(out.waived, vec![PairDecision::new("c", "d")]);
    assert!(!out.fallback);
    let order: Vec<&str> = out.order.iter().map(|e| e.id.as_str()).collect();
    let pos = |x: &str| order.iter().position(|y| *y == x).unwrap();
    assert!(pos("d") < pos("a") && pos("b") < pos("c") && pos("a") < pos("b"));
}

#[test]
fn lone_vehicles_and_single_groups_need_no_rounds() {
    let sit = triangle();
    let r = RuleReasoner::default();
    let opts = NegotiationOptions::default();
    let lone = block_on(negotiate_group(&r, 0, &ids(&["a"]), &sit, &opts)).unwrap();
    assert_eq!(
        (lone.rounds, lone.reasoner_calls, lone.order.clone()),
        (0, 0, ids(&["a"]))
    );
    let one = block_on(negotiate_global(&r, &[group(0, &["b", "a"])], &sit, &opts)).unwrap();
    assert_eq!((one.rounds, one.reasoner_calls), (0, 0));
    assert!(block_on(negotiate_group(&r, 0, &ids(&["a", "zz"]), &sit, &opts)).is_err());
}

#[test]
fn rule_reasoner_self_interest_and_resolution() {
    // a arrives 0.25 s before b: both want to go first (margin 1 s): no consensus.
    let sit = Situation {
        vehicles: vec![veh("a", 5.0), veh("b", 5.25)],
        conflicts: vec![crossing("a", "b", 40.0, 42.0)],
        leader_follower: vec![],
        zone_radius: 3.5,
    };
    let r = RuleReasoner::default();
    let out = block_on(negotiate_group(
        &r,
        0,
        &ids(&["a", "b"]),
        &sit,
        &NegotiationOptions::default(),
    ))
    .unwrap();
    assert_eq!(out.rounds, 1);
    assert!(!out.fallback);
    assert_eq!(
        out.pairs[0].consistency,
        v2x_core::negotiation::Consistency::None
    );
    // Resolution: the earlier arrival first is the least delay here.
    assert_eq!(out.order, ids(&["a", "b"]));
    // With b 2 s later, b concedes: exact consensus, no resolution call.
    let mut late = sit.clone();
    late.conflicts[0].eta_b = 7.5;
    let out = block_on(negotiate_group(
        &r,
        0,
        &ids(&["a", "b"]),
        &late,
        &NegotiationOptions::default(),
    ))
    .unwrap();
    assert_eq!(
        out.pairs[0].consistency,
        v2x_core::negotiation::Consistency::Exact
    );
    assert_eq!(out.reasoner_calls, 3);
    // Deterministic: same input, same output.
    let again = block_on(negotiate_group(
        &r,
        0,
        &ids(&["a", "b"]),
        &late,
        &NegotiationOptions::default(),
    ))
    .unwrap();
    assert_eq!(out, again);
}

/// Answers every global order with `error`, the rest as the rule reasoner.
struct Failing(ReasonerError);

#[async_trait]
impl Reasoner for Failing {
    fn name(&self) -> &str {
        "failing"
    }
    async fn viewpoint(&self, req: &ViewpointRequest) -> Result<ViewpointReply, ReasonerError> {
        RuleReasoner::default().viewpoint(req).await
    }
    async fn classify(&self, req: &ConsistencyRequest) -> Result<ConsistencyReply, ReasonerError> {
        RuleReasoner::default().classify(req).await
    }
    async fn resolve(&self, req: &ResolveRequest) -> Result<ResolveReply, ReasonerError> {
        RuleReasoner::default().resolve(req).await
    }
    async fn global_order(
        &self,
        _: &GlobalOrderRequest,
    ) -> Result<GlobalOrderReply, ReasonerError> {
        Err(self.0.clone())
    }
}

/// A reasoner that checks its replies itself reports a rule-breaking one as unparsable:
/// the same one twice is a repeated answer; an unreachable reasoner gives no answer and
/// keeps its 21 rounds.
#[test]
fn the_same_unparsable_reply_twice_ends_the_negotiation_but_failures_do_not() {
    let sit = triangle();
    let groups = vec![group(0, &["a", "b"]), group(1, &["c"])];
    let opts = NegotiationOptions::default();
    let run =
        |e: ReasonerError| block_on(negotiate_global(&Failing(e), &groups, &sit, &opts)).unwrap();
    let out = run(ReasonerError::Parse(
        "$.order[1]: \"b\" must come after \"c\"".into(),
    ));
    assert_eq!((out.rounds, out.fallback, out.reasoner_calls), (2, true, 2));
    let out = run(ReasonerError::Unavailable("HTTP 502".into()));
    assert_eq!(
        (out.rounds, out.fallback, out.reasoner_calls),
        (21, true, 21)
    );
}
