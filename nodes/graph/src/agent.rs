//! The vehicle agent's logic (one per vehicle, V2V).
//!
//! On each new division:
//! * IGN / I&IGN: in a group of two or more with conflicting pairs, the agent forms
//!   its viewpoint (core [`viewpoint_request`] + its reasoner) and publishes it. The
//!   group's coordinator, its first member (ids sorted), collects the members'
//!   viewpoints (a missing one abstains after `viewpoint_timeout`), runs the core's
//!   [`conclude`] with its own reasoner, and publishes one record per round and the
//!   group's order (`SOURCE_INTRA_GROUP`, decided by the coordinator). A lone vehicle
//!   publishes its order `[me]` at once (0 rounds).
//! * IVD: the agent forms its own belief ([`ivd_belief`]) over the active vehicles and
//!   publishes it as its order (`SOURCE_INDIVIDUAL`, decided by itself).
//! * FCFS / optimal: nothing (the RSU decides).
//!
//! Everything is computed from the states of the division's step, so that a run does
//! not depend on when messages arrive.

use std::collections::BTreeMap;
use std::sync::Arc;
use std::time::{Duration, Instant};

use async_trait::async_trait;
use v2x_core::modes::{ivd_belief, DecisionOptions, Mode};
use v2x_core::negotiation::{conclude, viewpoint_request, ReasonerError, ViewpointReply};
use v2x_core::schedule::fcfs;
use v2x_msgs::msg;

use crate::convert::{
    exchange_msgs, intra_records, order_msg, viewpoint_from_msg, viewpoint_msg, Division, Group,
    OrderSource, ViewpointIn,
};
use crate::feed::{DivisionFeed, Started};
use crate::io::{Event, Input, Level, Logic, Output, Outputs};
use crate::reasoner::NodeReasoner;
use crate::transcript::Transcribing;
use crate::world::Frame;

/// Options of a vehicle agent.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AgentOptions {
    /// Decision mode.
    pub mode: Mode,
    /// Negotiation, planner and IVD options.
    pub decision: DecisionOptions,
    /// How long a coordinator waits for its members' viewpoints (wall time); also the
    /// budget of the agent's own viewpoint or IVD belief.
    pub viewpoint_timeout: Duration,
    /// Wall-time budget of the coordinator's negotiation once the viewpoints are in:
    /// reasoner calls after it fail at once, so the 21-round fallback decides in time.
    pub negotiation_deadline: Duration,
}

impl Default for AgentOptions {
    fn default() -> Self {
        Self {
            mode: Mode::Iign,
            decision: DecisionOptions::default(),
            viewpoint_timeout: Duration::from_secs(2),
            negotiation_deadline: Duration::from_secs(2),
        }
    }
}

#[derive(Debug)]
struct Coordination {
    division_id: u32,
    group: Group,
    frame: Arc<Frame>,
    /// Whether viewpoints are expected (the group has conflicting pairs).
    expects: bool,
    viewpoints: BTreeMap<String, ViewpointReply>,
    deadline: Instant,
}

impl Coordination {
    fn complete(&self) -> bool {
        !self.expects
            || self
                .group
                .members
                .iter()
                .all(|m| self.viewpoints.contains_key(m))
    }
}

/// One vehicle's agent.
pub struct VehicleAgent {
    id: String,
    opts: AgentOptions,
    reasoner: NodeReasoner,
    feed: DivisionFeed<ViewpointIn>,
    coordinating: Option<Coordination>,
}

impl std::fmt::Debug for VehicleAgent {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("VehicleAgent")
            .field("id", &self.id)
            .field("mode", &self.opts.mode)
            .field("reasoner", &self.reasoner.name())
            .finish_non_exhaustive()
    }
}

impl VehicleAgent {
    /// The agent of vehicle `id`.
    pub fn new(
        id: impl Into<String>,
        opts: AgentOptions,
        reasoner: impl Into<NodeReasoner>,
    ) -> Self {
        Self {
            id: id.into(),
            opts,
            reasoner: reasoner.into(),
            feed: DivisionFeed::default(),
            coordinating: None,
        }
    }

    /// The vehicle's id.
    pub fn id(&self) -> &str {
        &self.id
    }

    /// Takes the map, the states of a step or a division message (other events: nothing).
    async fn on_input(&mut self, event: &Event, now: Instant) -> Outputs {
        let mut out = Outputs::default();
        let started = self.feed.take(event, &mut out);
        self.start(started, now, &mut out).await;
        out
    }

    /// Takes a viewpoint of some vehicle.
    pub async fn on_viewpoint(&mut self, m: &msg::PassOrderViewpoint, now: Instant) -> Outputs {
        let mut out = Outputs::default();
        let vp = match viewpoint_from_msg(m) {
            Ok(vp) => vp,
            Err(e) => {
                out.rejected(format!("viewpoint ignored: {e}"));
                return out;
            }
        };
        let Some(vp) = self.feed.hold(vp.division_id, vp) else {
            return out;
        };
        if self
            .feed
            .current()
            .is_some_and(|d| d.division_id == vp.division_id)
        {
            self.take_viewpoint(vp, &mut out);
            self.conclude_if_ready(now, false, &mut out).await;
        }
        out
    }

    /// Checks the coordinator's timeout.
    pub async fn on_tick(&mut self, now: Instant) -> Outputs {
        let mut out = Outputs::default();
        self.conclude_if_ready(now, true, &mut out).await;
        out
    }

    /// Checks a viewpoint of the current division against it and keeps it if this
    /// agent coordinates its group.
    fn take_viewpoint(&mut self, vp: ViewpointIn, out: &mut Outputs) {
        let Some(division) = self.feed.current() else {
            return;
        };
        let Some(group) = division.group(vp.group_id) else {
            out.rejected(format!(
                "viewpoint of {:?} ignored: division {} has no group {}",
                vp.vehicle, vp.division_id, vp.group_id
            ));
            return;
        };
        if !group.members.contains(&vp.vehicle) {
            out.rejected(format!(
                "viewpoint of {:?} ignored: not a member of group {} of division {}",
                vp.vehicle, vp.group_id, vp.division_id
            ));
            return;
        }
        let Some(c) = self
            .coordinating
            .as_mut()
            .filter(|c| c.division_id == vp.division_id && c.group.id == vp.group_id)
        else {
            return;
        };
        if vp.round != 1 {
            out.rejected(format!(
                "viewpoint of {:?} for round {} ignored: viewpoints are given in round 1",
                vp.vehicle, vp.round
            ));
            return;
        }
        match c.viewpoints.get(&vp.vehicle) {
            Some(known) if *known == vp.reply => {}
            Some(_) => out.rejected(format!(
                "second, different viewpoint of {:?} for division {} ignored",
                vp.vehicle, vp.division_id
            )),
            None => {
                c.viewpoints.insert(vp.vehicle, vp.reply);
            }
        }
    }

    async fn start(&mut self, started: Option<Started>, now: Instant, out: &mut Outputs) {
        let Some((division, frame)) = started else {
            return;
        };
        if let Some(old) = self.coordinating.take() {
            out.warn(format!(
                "division {} superseded by {} before its viewpoints were complete",
                old.division_id, division.division_id
            ));
        }
        match self.opts.mode {
            Mode::Ivd => self.believe(&division, &frame, out).await,
            Mode::Ign | Mode::Iign => {
                if let Some(group) = division.group_of(&self.id).cloned() {
                    self.negotiate(&division, group, frame, now, out).await;
                }
            }
            Mode::Fcfs | Mode::Optimal => {}
        }
        for vp in self.feed.release(division.division_id) {
            self.take_viewpoint(vp, out);
        }
        self.conclude_if_ready(now, false, out).await;
    }

    async fn believe(&self, division: &Division, frame: &Frame, out: &mut Outputs) {
        let members = division.members();
        if !members.contains(&self.id) {
            return;
        }
        let situation = frame.situation.restrict(&members);
        let group_of = |id: &str| division.group_of(id).map_or(0, |g| g.id);
        self.reasoner.set_budget(self.opts.viewpoint_timeout);
        let belief = ivd_belief(
            self.reasoner.get(),
            &self.id,
            &situation,
            &self.opts.decision,
        )
        .await;
        out.exchanges.extend(exchange_msgs(
            self.reasoner.take_exchanges(),
            &self.id,
            &frame.header.stamp,
            division.division_id,
        ));
        let (order, source) = match belief {
            Ok((belief, _)) => (belief.order, OrderSource::Individual),
            Err(e) => {
                out.warn(format!("own belief failed ({e}); first come, first served"));
                (
                    fcfs(&situation, self.opts.decision.negotiation.brake_max),
                    OrderSource::Fallback,
                )
            }
        };
        let entries: Vec<(String, u32)> = order
            .into_iter()
            .map(|id| {
                let g = group_of(&id);
                (id, g)
            })
            .collect();
        out.local_orders.push(order_msg(
            frame.header.stamp.clone(),
            division.division_id,
            source,
            &entries,
            &self.id,
        ));
    }

    async fn negotiate(
        &mut self,
        division: &Division,
        group: Group,
        frame: Arc<Frame>,
        now: Instant,
        out: &mut Outputs,
    ) {
        let stamp = frame.header.stamp.clone();
        if group.members.len() == 1 {
            out.local_orders.push(order_msg(
                stamp,
                division.division_id,
                OrderSource::IntraGroup,
                &[(self.id.clone(), group.id)],
                &self.id,
            ));
            return;
        }
        let request = match viewpoint_request(
            &self.id,
            &group.members,
            &frame.situation,
            &self.opts.decision.negotiation,
        ) {
            Ok(r) => r,
            Err(e) => {
                out.warn(format!(
                    "no viewpoint for division {}: {e}",
                    division.division_id
                ));
                return;
            }
        };
        let expects = !request.pairs.is_empty();
        let mut own = None;
        if expects {
            self.reasoner.set_budget(self.opts.viewpoint_timeout);
            let reply = self.reasoner.get().viewpoint(&request).await;
            out.exchanges.extend(exchange_msgs(
                self.reasoner.take_exchanges(),
                &self.id,
                &stamp,
                division.division_id,
            ));
            // A failed viewpoint is published as an abstention (no decisions), so the
            // coordinator need not wait for it.
            let reply = reply.unwrap_or_else(|e| {
                out.warn(format!(
                    "own viewpoint failed for division {}: {e}; abstaining",
                    division.division_id
                ));
                ViewpointReply {
                    decisions: Vec::new(),
                    reason: String::new(),
                }
            });
            out.viewpoints.push(viewpoint_msg(
                stamp,
                &self.id,
                division.division_id,
                group.id,
                1,
                &reply,
            ));
            own = Some(reply);
        }
        if group.members[0] == self.id {
            let mut viewpoints = BTreeMap::new();
            if let Some(reply) = own {
                viewpoints.insert(self.id.clone(), reply);
            }
            self.coordinating = Some(Coordination {
                division_id: division.division_id,
                group,
                frame,
                expects,
                viewpoints,
                deadline: now + self.opts.viewpoint_timeout,
            });
        }
    }

    async fn conclude_if_ready(&mut self, now: Instant, timed: bool, out: &mut Outputs) {
        let ready = self
            .coordinating
            .as_ref()
            .is_some_and(|c| c.complete() || (timed && now >= c.deadline));
        if !ready {
            return;
        }
        let c = self.coordinating.take().expect("checked");
        let members = &c.group.members;
        let viewpoints: Vec<(String, Result<ViewpointReply, ReasonerError>)> = if c.expects {
            members
                .iter()
                .map(|m| {
                    let reply = match c.viewpoints.get(m) {
                        Some(v) if v.decisions.is_empty() => Err(ReasonerError::Unavailable(
                            format!("{m} abstained (its reasoner failed)"),
                        )),
                        Some(v) => Ok(v.clone()),
                        None => Err(ReasonerError::Unavailable(format!(
                            "no viewpoint from {m} in time"
                        ))),
                    };
                    (m.clone(), reply)
                })
                .collect()
        } else {
            Vec::new()
        };
        let missing: Vec<&String> = members
            .iter()
            .filter(|m| c.expects && !c.viewpoints.contains_key(*m))
            .collect();
        if !missing.is_empty() {
            out.missed(format!(
                "division {} group {}: no viewpoint from {missing:?} within {:?}; they abstain",
                c.division_id, c.group.id, self.opts.viewpoint_timeout
            ));
        }
        let transcribing = Transcribing::new(self.reasoner.get());
        self.reasoner.set_budget(self.opts.negotiation_deadline);
        let result = conclude(
            &transcribing,
            c.group.id as usize,
            members,
            &c.frame.situation,
            &viewpoints,
            &self.opts.decision.negotiation,
        )
        .await;
        let calls = transcribing.into_calls();
        let stamp = c.frame.header.stamp.clone();
        out.exchanges.extend(exchange_msgs(
            self.reasoner.take_exchanges(),
            &self.id,
            &stamp,
            c.division_id,
        ));
        let (order, source) = match result {
            Ok(outcome) => {
                out.records.extend(intra_records(
                    &stamp,
                    c.division_id,
                    c.group.id,
                    &outcome,
                    self.reasoner.name(),
                    &calls,
                ));
                out.note(
                    Level::Info,
                    format!(
                        "division {} group {}: order {:?} after {} round(s){}",
                        c.division_id,
                        c.group.id,
                        outcome.order,
                        outcome.rounds,
                        if outcome.fallback { " (fallback)" } else { "" }
                    ),
                );
                let source = if outcome.fallback {
                    OrderSource::Fallback
                } else {
                    OrderSource::IntraGroup
                };
                (outcome.order, source)
            }
            Err(e) => {
                out.warn(format!(
                    "division {} group {}: negotiation failed ({e}); first come, first served",
                    c.division_id, c.group.id
                ));
                let sit = c.frame.situation.restrict(members);
                (
                    fcfs(&sit, self.opts.decision.negotiation.brake_max),
                    OrderSource::Fallback,
                )
            }
        };
        let entries: Vec<(String, u32)> = order.into_iter().map(|id| (id, c.group.id)).collect();
        out.local_orders
            .push(order_msg(stamp, c.division_id, source, &entries, &self.id));
    }
}

#[async_trait]
impl Logic for VehicleAgent {
    const NAME: &'static str = "vehicle_agent";
    const INPUTS: &'static [Input] = &[Input::Map, Input::States, Input::Groups, Input::Viewpoints];
    const OUTPUTS: &'static [Output] = &[
        Output::Viewpoints,
        Output::LocalOrders,
        Output::Records,
        Output::Exchanges,
    ];

    async fn handle(&mut self, event: Event, now: Instant) -> Outputs {
        match event {
            Event::Viewpoint(m) => self.on_viewpoint(&m, now).await,
            other => self.on_input(&other, now).await,
        }
    }

    async fn tick(&mut self, now: Instant) -> Outputs {
        self.on_tick(now).await
    }
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use v2x_core::negotiation::{block_on, PairDecision, RuleReasoner};

    use super::*;
    use crate::convert::groups_msg;
    use crate::testing::{map_msg, states_msg, Car};

    /// Three vehicles straight across from the south, west and north: every pair
    /// conflicts.
    fn cars() -> Vec<Car> {
        vec![
            Car::new("a", 0, "straight", 45.0),
            Car::new("b", 1, "straight", 40.0),
            Car::new("c", 2, "straight", 35.0),
        ]
    }

    fn agent(id: &str, mode: Mode) -> VehicleAgent {
        let opts = AgentOptions {
            mode,
            ..AgentOptions::default()
        };
        VehicleAgent::new(id, opts, Arc::new(RuleReasoner::default()))
    }

    fn ids(v: &[&str]) -> Vec<String> {
        v.iter().map(|s| s.to_string()).collect()
    }

    /// Map, states of `step` and the division `division_id` of `groups` at that step.
    fn division(
        agent: &mut VehicleAgent,
        step: u32,
        division_id: u32,
        groups: &[Vec<String>],
        now: Instant,
    ) -> Outputs {
        let states = states_msg(step, &cars());
        let mut out = block_on(agent.handle(Event::Map(map_msg()), now));
        out.extend(block_on(agent.handle(Event::States(states.clone()), now)));
        let g = groups_msg(&states.header, step, division_id, groups, None);
        out.extend(block_on(agent.handle(Event::Groups(g.clone()), now)));
        out
    }

    fn viewpoint(
        vehicle: &str,
        division_id: u32,
        round: u32,
        first: &str,
        second: &str,
    ) -> msg::PassOrderViewpoint {
        viewpoint_msg(
            states_msg(0, &cars()).header.stamp,
            vehicle,
            division_id,
            0,
            round,
            &ViewpointReply {
                decisions: vec![PairDecision::new(first, second)],
                reason: String::new(),
            },
        )
    }

    #[test]
    fn the_coordinator_concludes_once_every_member_has_given_its_viewpoint() {
        let now = Instant::now();
        let mut a = agent("a", Mode::Iign);
        let out = division(&mut a, 0, 1, &[ids(&["a", "b", "c"])], now);
        assert_eq!(out.viewpoints.len(), 1, "its own viewpoint");
        assert!(out.local_orders.is_empty(), "b and c have not answered");
        let out = block_on(a.on_viewpoint(&viewpoint("b", 1, 1, "b", "c"), now));
        assert!(out.local_orders.is_empty() && out.warnings().is_empty());
        let out = block_on(a.on_viewpoint(&viewpoint("c", 1, 1, "c", "b"), now));
        assert_eq!(out.local_orders.len(), 1);
        let order = &out.local_orders[0];
        assert_eq!(order.division_id, 1);
        assert_eq!(order.decided_by, "a");
        assert_eq!(order.entries.len(), 3);
        assert!(!out.records.is_empty());
    }

    #[test]
    fn a_second_different_viewpoint_is_ignored_and_the_same_one_again_is_not_a_warning() {
        let now = Instant::now();
        let mut a = agent("a", Mode::Ign);
        division(&mut a, 0, 1, &[ids(&["a", "b", "c"])], now);
        block_on(a.on_viewpoint(&viewpoint("b", 1, 1, "b", "c"), now));
        let same = block_on(a.on_viewpoint(&viewpoint("b", 1, 1, "b", "c"), now));
        assert!(same.warnings().is_empty(), "{:?}", same.warnings());
        let other = block_on(a.on_viewpoint(&viewpoint("b", 1, 1, "c", "b"), now));
        assert_eq!(
            other.warnings(),
            ["second, different viewpoint of \"b\" for division 1 ignored"]
        );
        assert!(other.local_orders.is_empty(), "c is still missing");
    }

    #[test]
    fn viewpoints_of_later_rounds_strangers_and_unknown_groups_are_refused() {
        let now = Instant::now();
        let mut a = agent("a", Mode::Iign);
        division(&mut a, 0, 1, &[ids(&["a", "b"]), ids(&["c"])], now);
        let late = block_on(a.on_viewpoint(&viewpoint("b", 1, 2, "b", "a"), now));
        assert!(
            late.warnings()[0].contains("round 2 ignored"),
            "{:?}",
            late.warnings()
        );
        let stranger = block_on(a.on_viewpoint(&viewpoint("c", 1, 1, "c", "a"), now));
        assert!(stranger.warnings()[0].contains("not a member of group 0"));
        let mut m = viewpoint("b", 1, 1, "b", "a");
        m.group_id = 7;
        let nowhere = block_on(a.on_viewpoint(&m, now));
        assert!(nowhere.warnings()[0].contains("has no group 7"));
        assert!(late.local_orders.is_empty() && nowhere.local_orders.is_empty());
    }

    #[test]
    fn a_new_division_supersedes_an_incomplete_coordination() {
        let now = Instant::now();
        let mut a = agent("a", Mode::Iign);
        division(&mut a, 0, 1, &[ids(&["a", "b", "c"])], now);
        let out = division(&mut a, 1, 2, &[ids(&["a", "b", "c"])], now);
        assert!(
            out.warnings()
                .contains(&"division 1 superseded by 2 before its viewpoints were complete"),
            "{:?}",
            out.warnings()
        );
        // A viewpoint of the superseded division no longer counts.
        let old = block_on(a.on_viewpoint(&viewpoint("b", 1, 1, "b", "c"), now));
        assert!(old.local_orders.is_empty());
    }

    #[test]
    fn missing_viewpoints_abstain_at_the_timeout() {
        let now = Instant::now();
        let mut a = agent("a", Mode::Iign);
        division(&mut a, 0, 1, &[ids(&["a", "b", "c"])], now);
        assert!(block_on(a.on_tick(now)).local_orders.is_empty());
        let out = block_on(a.on_tick(now + AgentOptions::default().viewpoint_timeout));
        assert_eq!(out.local_orders.len(), 1);
        assert!(
            out.warnings()[0].contains("no viewpoint from [\"b\", \"c\"]"),
            "{:?}",
            out.warnings()
        );
    }

    #[test]
    fn a_member_gives_its_viewpoint_and_a_lone_vehicle_its_order() {
        let now = Instant::now();
        let mut b = agent("b", Mode::Iign);
        let out = division(&mut b, 0, 1, &[ids(&["a", "b", "c"])], now);
        assert_eq!(out.viewpoints.len(), 1);
        assert_eq!(out.viewpoints[0].vehicle_id, "b");
        assert!(out.local_orders.is_empty(), "a coordinates");
        let mut c = agent("c", Mode::Ign);
        let out = division(&mut c, 0, 1, &[ids(&["a", "b"]), ids(&["c"])], now);
        assert!(out.viewpoints.is_empty());
        assert_eq!(out.local_orders.len(), 1);
        assert_eq!(out.local_orders[0].entries.len(), 1);
        assert_eq!(out.local_orders[0].source, OrderSource::IntraGroup.code());
    }

    #[test]
    fn ivd_publishes_its_own_belief_and_the_references_nothing() {
        let now = Instant::now();
        let mut a = agent("a", Mode::Ivd);
        let out = division(&mut a, 0, 1, &[ids(&["a", "b", "c"])], now);
        assert!(out.viewpoints.is_empty());
        assert_eq!(out.local_orders.len(), 1);
        assert_eq!(out.local_orders[0].source, OrderSource::Individual.code());
        assert_eq!(out.local_orders[0].decided_by, "a");
        for mode in [Mode::Fcfs, Mode::Optimal] {
            let out = division(&mut agent("a", mode), 0, 1, &[ids(&["a", "b", "c"])], now);
            assert!(
                out.viewpoints.is_empty() && out.local_orders.is_empty(),
                "{mode}"
            );
        }
    }
}
