//! The action planner's logic: one command array per states message.
//!
//! For the states of step k it waits for the division in force at k (the division
//! message of step k) and that division's orders: the global pass order (I&IGN, FCFS,
//! optimal), every group's local order (IGN) or every active vehicle's own order (IVD).
//! Then it plans exactly as the core's `modes::decide` does ([`plan_iign`],
//! [`plan_ign`], [`plan_ivd`]), with the vehicles already past their conflicts planned
//! first (free flow, still behind their leaders). If the orders are not complete after
//! `order_timeout`, the previous orders are kept (vehicles they do not cover follow
//! them first come, first served) and that is logged.
//!
//! Anytime (real time, [`PlannerNodeOptions::anytime`]): the planner never waits. A step
//! whose orders are not complete is planned at once from the order last planned from
//! (its vehicles that still drive) and first come, first served for the others, the
//! fallback above. A negotiated order that completes later replaces it only if the switch
//! is feasible ([`switch_violations`]: no vehicle that can no longer stop loses its
//! precedence, no leader overtaken); otherwise it is refused, logged once per division,
//! and the step is planned as if it had not come.
//!
//! Every driving vehicle of step k gets exactly one command, and no other vehicle.

use std::collections::{BTreeMap, BTreeSet};
use std::sync::Arc;
use std::time::{Duration, Instant};

use async_trait::async_trait;
use v2x_core::modes::{plan_ign, plan_iign, plan_ivd, DecisionOptions, IvdBelief, Mode};
use v2x_core::order_switch::switch_violations;
use v2x_core::planner::VehiclePlan;
use v2x_core::schedule::fcfs;
use v2x_core::CoreResult;
use v2x_msgs::msg;

use crate::convert::{
    commands_msg, division_from_msg, order_from_msg, Division, OrderIn, OrderSource,
};
use crate::health::{HealthLevel, Status};
use crate::io::{Event, Input, Level, Logic, Output, Outputs};
use crate::world::{Frame, World, FRAMES_KEPT};

/// Divisions whose orders are kept.
const DIVISIONS_KEPT: u32 = 16;

/// Options of the action planner.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlannerNodeOptions {
    /// Decision mode.
    pub mode: Mode,
    /// Planner options (and the braking used for FCFS fallbacks).
    pub decision: DecisionOptions,
    /// How long to wait for the orders of a step's division (wall time).
    pub order_timeout: Duration,
    /// How long after the states' stamp a command may still be applied (simulation time).
    pub command_validity: Duration,
    /// Never wait for orders: plan every step at once from the best order at hand, and
    /// take a newer order only where the switch is feasible (real time). Off: wait up to
    /// `order_timeout` (lock-step, reproducible).
    pub anytime: bool,
}

impl Default for PlannerNodeOptions {
    fn default() -> Self {
        Self {
            mode: Mode::Iign,
            decision: DecisionOptions::default(),
            order_timeout: Duration::from_secs(10),
            command_validity: Duration::from_millis(200),
            anytime: false,
        }
    }
}

/// The orders a step is planned from.
#[derive(Debug, Clone, PartialEq)]
enum InForce {
    Global(Vec<String>),
    Groups(Vec<Vec<String>>),
    Beliefs(Vec<IvdBelief>),
}

impl InForce {
    /// One sequence (for the timeout fallback): the global order, or the group orders
    /// one after the other; beliefs give none.
    fn flatten(&self) -> Vec<String> {
        match self {
            Self::Global(ids) => ids.clone(),
            Self::Groups(groups) => groups.concat(),
            Self::Beliefs(_) => Vec::new(),
        }
    }

    /// The sequences whose precedences a switch to these orders changes: the global
    /// order, or each group's (groups are planned apart); none for beliefs.
    fn sequences(&self) -> &[Vec<String>] {
        match self {
            Self::Global(ids) => std::slice::from_ref(ids),
            Self::Groups(groups) => groups,
            Self::Beliefs(_) => &[],
        }
    }
}

#[derive(Debug)]
struct Pending {
    frame: Arc<Frame>,
    since: Instant,
}

/// The action planner.
#[derive(Debug)]
pub struct ActionPlanner {
    opts: PlannerNodeOptions,
    world: World,
    /// Divisions by the step they are in force at.
    divisions: BTreeMap<u32, Division>,
    globals: BTreeMap<u32, OrderIn>,
    locals: BTreeMap<u32, Vec<OrderIn>>,
    /// Divisions whose orders were found unusable (warned once).
    refused: BTreeSet<u32>,
    /// Divisions whose orders did not come within `order_timeout`: their later steps
    /// are answered at once from the previous orders (until the orders come), so a
    /// missing node costs one timeout per division, not one per step.
    given_up: BTreeSet<u32>,
    /// Anytime: divisions whose orders came too late to be switched to (warned once).
    switch_refused: BTreeSet<u32>,
    pending: Option<Pending>,
    previous: Option<InForce>,
    /// The order the last step was planned from, as one sequence (anytime switches).
    applied: Vec<String>,
    last_answered: Option<u32>,
}

impl ActionPlanner {
    /// A planner.
    pub fn new(opts: PlannerNodeOptions) -> Self {
        Self {
            opts,
            world: World::default(),
            divisions: BTreeMap::new(),
            globals: BTreeMap::new(),
            locals: BTreeMap::new(),
            refused: BTreeSet::new(),
            given_up: BTreeSet::new(),
            switch_refused: BTreeSet::new(),
            pending: None,
            previous: None,
            applied: Vec::new(),
            last_answered: None,
        }
    }

    /// The step of the last command array sent.
    pub fn last_answered(&self) -> Option<u32> {
        self.last_answered
    }

    /// Takes the map.
    pub fn on_map(&mut self, m: &msg::IntersectionMap, now: Instant) -> Outputs {
        let mut out = Outputs::default();
        for frame in self.world.take_map(m, &mut out) {
            self.set_pending(frame, now, &mut out);
        }
        self.try_answer(now, false, &mut out);
        out
    }

    /// Takes the states of a step: answers at once if its orders are known.
    pub fn on_states(&mut self, m: &msg::VehicleStateArray, now: Instant) -> Outputs {
        let mut out = Outputs::default();
        if let Some(frame) = self.world.take_states(m, &mut out) {
            self.set_pending(frame, now, &mut out);
            self.try_answer(now, false, &mut out);
        }
        out
    }

    fn set_pending(&mut self, frame: Arc<Frame>, now: Instant, out: &mut Outputs) {
        let since = match self.pending.take() {
            Some(old) => {
                out.missed(format!(
                    "states of step {} came before step {} was answered; answering the newer",
                    frame.step, old.frame.step
                ));
                old.since
            }
            None => now,
        };
        let oldest = frame.step.saturating_sub(FRAMES_KEPT as u32);
        self.divisions.retain(|step, _| *step >= oldest);
        self.pending = Some(Pending { frame, since });
    }

    /// Takes a division message.
    pub fn on_groups(&mut self, m: &msg::GroupAssignment, now: Instant) -> Outputs {
        let mut out = Outputs::default();
        match division_from_msg(m) {
            Ok(d) => {
                self.divisions.insert(d.step, d);
                self.try_answer(now, false, &mut out);
            }
            Err(e) => out.rejected(format!("division {} ignored: {e}", m.division_id)),
        }
        out
    }

    /// Takes a global pass order.
    pub fn on_pass_order(&mut self, m: &msg::PassOrder, now: Instant) -> Outputs {
        let mut out = Outputs::default();
        match order_from_msg(m) {
            Ok(o) => {
                self.globals.insert(o.division_id, o);
                self.prune_orders();
                self.try_answer(now, false, &mut out);
            }
            Err(e) => out.rejected(format!("pass order ignored: {e}")),
        }
        out
    }

    /// Takes a local order (a group's or a vehicle's).
    pub fn on_local_order(&mut self, m: &msg::PassOrder, now: Instant) -> Outputs {
        let mut out = Outputs::default();
        match order_from_msg(m) {
            Ok(o) => {
                self.locals.entry(o.division_id).or_default().push(o);
                self.prune_orders();
                self.try_answer(now, false, &mut out);
            }
            Err(e) => out.rejected(format!("local order ignored: {e}")),
        }
        out
    }

    /// Answers a step whose orders did not come in time.
    pub fn on_tick(&mut self, now: Instant) -> Outputs {
        let mut out = Outputs::default();
        self.try_answer(now, true, &mut out);
        out
    }

    fn prune_orders(&mut self) {
        let newest = self
            .globals
            .keys()
            .chain(self.locals.keys())
            .max()
            .copied()
            .unwrap_or(0);
        let oldest = newest.saturating_sub(DIVISIONS_KEPT);
        self.globals.retain(|d, _| *d >= oldest);
        self.locals.retain(|d, _| *d >= oldest);
        self.refused.retain(|d| *d >= oldest);
        self.given_up.retain(|d| *d >= oldest);
        self.switch_refused.retain(|d| *d >= oldest);
    }

    fn try_answer(&mut self, now: Instant, timed: bool, out: &mut Outputs) {
        let Some((frame, since)) = self
            .pending
            .as_ref()
            .map(|p| (Arc::clone(&p.frame), p.since))
        else {
            return;
        };
        let division = self.divisions.get(&frame.step).cloned();
        let in_force = division
            .as_ref()
            .and_then(|d| self.orders_for(d, &frame, out));
        let in_force = match (&division, in_force) {
            (Some(d), Some(in_force)) if self.opts.anytime => {
                self.switchable(d, in_force, &frame, out)
            }
            (_, in_force) => in_force,
        };
        let plans = match (&division, in_force) {
            (Some(d), Some(in_force)) => {
                let members = driving_members(d, &frame);
                match self.plan(&in_force, &frame, &members) {
                    Ok(plans) => {
                        self.applied = in_force.flatten();
                        self.previous = Some(in_force);
                        plans
                    }
                    Err(e) => {
                        out.warn(format!(
                            "step {}: planning failed ({e}); first come, first served",
                            frame.step
                        ));
                        self.fallback(&frame, Some(d), out)
                    }
                }
            }
            (Some(d), None) if self.given_up.contains(&d.division_id) => {
                out.note(
                    Level::Debug,
                    format!(
                        "step {}: division {} still incomplete; previous orders",
                        frame.step, d.division_id
                    ),
                );
                self.fallback(&frame, Some(d), out)
            }
            _ if self.opts.anytime => {
                out.note(
                    Level::Debug,
                    format!(
                        "step {}: orders not complete; planned from the order at hand",
                        frame.step
                    ),
                );
                self.fallback(&frame, division.as_ref(), out)
            }
            _ if timed && now.duration_since(since) >= self.opts.order_timeout => {
                let what = match &division {
                    None => format!("no division for step {}", frame.step),
                    Some(d) => {
                        self.given_up.insert(d.division_id);
                        format!("the orders of division {} are incomplete", d.division_id)
                    }
                };
                out.missed(format!(
                    "step {}: {what} after {:?}; keeping the previous orders until they come",
                    frame.step, self.opts.order_timeout
                ));
                self.fallback(&frame, division.as_ref(), out)
            }
            _ => return,
        };
        self.pending = None;
        let commands = self.commands(&frame, &plans, out);
        out.commands.push(commands);
        self.last_answered = Some(frame.step);
    }

    /// `in_force` if switching to it from the order last planned from is feasible, else
    /// `None` (refused, warned once for `d`).
    fn switchable(
        &mut self,
        d: &Division,
        in_force: InForce,
        frame: &Frame,
        out: &mut Outputs,
    ) -> Option<InForce> {
        let brake = self.opts.decision.planner.limits.brake;
        let violation = in_force.sequences().iter().find_map(|seq| {
            switch_violations(&self.applied, seq, &frame.situation, brake)
                .into_iter()
                .next()
        });
        let Some(v) = violation else {
            return Some(in_force);
        };
        if self.switch_refused.insert(d.division_id) {
            out.warn(format!(
                "step {}: the orders of division {} came too late to switch to ({v}); \
                 planning from the order at hand",
                frame.step, d.division_id
            ));
        }
        None
    }

    /// The orders of `d`, once complete; vehicles that no longer drive are left out.
    fn orders_for(&mut self, d: &Division, frame: &Frame, out: &mut Outputs) -> Option<InForce> {
        let members = driving_members(d, frame);
        if d.groups.is_empty() {
            return Some(InForce::Global(Vec::new()));
        }
        let keep = |ids: Vec<String>| -> Vec<String> {
            ids.into_iter().filter(|id| frame.is_driving(id)).collect()
        };
        let refuse = |refused: &mut BTreeSet<u32>, out: &mut Outputs, why: String| {
            if refused.insert(d.division_id) {
                out.warn(format!(
                    "orders of division {} ignored: {why}",
                    d.division_id
                ));
            }
        };
        let all = d.members();
        match self.opts.mode {
            Mode::Iign | Mode::Fcfs | Mode::Optimal => {
                let o = self.globals.get(&d.division_id)?;
                let mut sorted = o.ids();
                sorted.sort();
                if sorted != all {
                    refuse(
                        &mut self.refused,
                        out,
                        format!(
                            "global order {:?} is not the division's vehicles {all:?}",
                            o.ids()
                        ),
                    );
                    return None;
                }
                Some(InForce::Global(keep(o.ids())))
            }
            Mode::Ign => {
                let locals = self.locals.get(&d.division_id)?;
                let mut groups = Vec::with_capacity(d.groups.len());
                for g in &d.groups {
                    let o = locals.iter().find(|o| {
                        matches!(o.source, OrderSource::IntraGroup | OrderSource::Fallback) && {
                            let mut ids = o.ids();
                            ids.sort();
                            ids == g.members
                        }
                    })?;
                    groups.push(keep(o.ids()));
                }
                Some(InForce::Groups(groups))
            }
            Mode::Ivd => {
                let locals = self.locals.get(&d.division_id)?;
                let mut beliefs = Vec::with_capacity(members.len());
                for v in &members {
                    let o = locals.iter().find(|o| {
                        o.decided_by == *v
                            && matches!(o.source, OrderSource::Individual | OrderSource::Fallback)
                    })?;
                    if let Some(bad) = o.ids().into_iter().find(|id| !all.contains(id)) {
                        refuse(
                            &mut self.refused,
                            out,
                            format!("{v}'s order names {bad:?}, not of the division"),
                        );
                        return None;
                    }
                    let order = keep(o.ids());
                    beliefs.push(IvdBelief {
                        vehicle: v.clone(),
                        visible: order.clone(),
                        order,
                        dropped: 0,
                    });
                }
                Some(InForce::Beliefs(beliefs))
            }
        }
    }

    fn plan(
        &self,
        in_force: &InForce,
        frame: &Frame,
        members: &[String],
    ) -> CoreResult<Vec<VehiclePlan>> {
        let lead = frame.lead(members);
        let planner = &self.opts.decision.planner;
        match in_force {
            InForce::Global(ids) => plan_iign(&lead, ids, &frame.situation, planner),
            InForce::Groups(groups) => plan_ign(&lead, groups, &frame.situation, planner),
            InForce::Beliefs(beliefs) => plan_ivd(&lead, beliefs, &frame.situation, planner),
        }
    }

    /// The previous orders (as one sequence) for the vehicles they cover, then the others
    /// first come, first served; braking if even that cannot be planned.
    fn fallback(
        &mut self,
        frame: &Frame,
        division: Option<&Division>,
        out: &mut Outputs,
    ) -> Vec<VehiclePlan> {
        let active = division.map_or_else(|| frame.active.clone(), |d| driving_members(d, frame));
        let mut order: Vec<String> = self
            .previous
            .as_ref()
            .map(InForce::flatten)
            .unwrap_or_default()
            .into_iter()
            .filter(|id| active.contains(id))
            .collect();
        let rest = frame.situation.restrict(&active);
        for id in fcfs(&rest, self.opts.decision.negotiation.brake_max) {
            if !order.contains(&id) {
                order.push(id);
            }
        }
        let plans = plan_iign(
            &frame.lead(&active),
            &order,
            &frame.situation,
            &self.opts.decision.planner,
        )
        .unwrap_or_else(|e| {
            out.warn(format!(
                "step {}: fallback planning failed ({e}); braking",
                frame.step
            ));
            Vec::new()
        });
        self.applied = order;
        plans
    }

    /// One command per driving vehicle, from its plan; braking where there is none.
    fn commands(
        &self,
        frame: &Frame,
        plans: &[VehiclePlan],
        out: &mut Outputs,
    ) -> msg::AccelerationCommandArray {
        let brake = -self.opts.decision.planner.limits.brake;
        let per_vehicle: Vec<VehiclePlan> = frame
            .driving()
            .into_iter()
            .map(
                |id| match plans.iter().find(|p| p.id == id && p.accel.is_finite()) {
                    Some(p) => p.clone(),
                    None => {
                        out.warn(format!("step {}: no plan for {id}; braking", frame.step));
                        VehiclePlan {
                            id,
                            accel: brake,
                            targets: Vec::new(),
                            clear_time: None,
                            delay: 0.0,
                        }
                    }
                },
            )
            .collect();
        out.note(
            Level::Debug,
            format!("step {}: {} command(s)", frame.step, per_vehicle.len()),
        );
        commands_msg(
            &frame.header,
            frame.step,
            self.opts.command_validity.as_secs_f64(),
            &per_vehicle,
            |id| frame.zones_ahead(id),
        )
    }
}

#[async_trait]
impl Logic for ActionPlanner {
    const NAME: &'static str = "action_planner";
    const INPUTS: &'static [Input] = &[
        Input::Map,
        Input::States,
        Input::Groups,
        Input::LocalOrders,
        Input::PassOrder,
    ];
    const OUTPUTS: &'static [Output] = &[Output::Commands];

    async fn handle(&mut self, event: Event, now: Instant) -> Outputs {
        match event {
            Event::Map(m) => self.on_map(&m, now),
            Event::States(m) => self.on_states(&m, now),
            Event::Groups(m) => self.on_groups(&m, now),
            Event::LocalOrder(m) => self.on_local_order(&m, now),
            Event::PassOrder(m) => self.on_pass_order(&m, now),
            Event::Viewpoint(_) => Outputs::default(),
        }
    }

    async fn tick(&mut self, now: Instant) -> Outputs {
        self.on_tick(now)
    }

    /// `commands`: the last step answered and the step waiting for its orders; WARN
    /// once a step has waited half the order timeout (the timeout itself is a missed
    /// deadline).
    fn diagnostics(&self, now: Instant) -> Vec<Status> {
        let mut findings = Vec::new();
        let mut values = vec![(
            "last step answered".to_string(),
            self.last_answered
                .map_or_else(|| "none".into(), |s| s.to_string()),
        )];
        if let Some(p) = &self.pending {
            let waited = now.duration_since(p.since);
            values.push(("waiting step".into(), p.frame.step.to_string()));
            values.push(("waiting [s]".into(), format!("{:.3}", waited.as_secs_f64())));
            if waited > self.opts.order_timeout / 2 {
                findings.push((
                    HealthLevel::Warn,
                    format!(
                        "step {} waiting {:.1} s for its orders",
                        p.frame.step,
                        waited.as_secs_f64()
                    ),
                ));
            }
        }
        vec![Status::assess(
            "commands",
            findings,
            "answering every step",
            values,
        )]
    }
}

/// The division's members that drive at `frame`, sorted.
fn driving_members(d: &Division, frame: &Frame) -> Vec<String> {
    d.members()
        .into_iter()
        .filter(|id| frame.is_driving(id))
        .collect()
}

#[cfg(test)]
mod tests {
    use v2x_core::map::{Entry, Intersection, Turn};
    use v2x_msgs::builtin_interfaces::Time;

    use super::*;
    use crate::convert::{groups_msg, order_msg};
    use crate::testing::{map_msg, states_msg, Car};

    /// s arc length of the box entry of the route from `entry` going straight.
    fn box_entry(entry: u8) -> f64 {
        Intersection::default()
            .route(Entry::new(entry).unwrap(), Turn::Straight)
            .box_entry
            .unwrap()
    }

    /// An anytime planner that has planned step 0 of `cars` (one group, division 1)
    /// without any order, then is handed the global order `late` for division 1 and
    /// the states of step 1.
    fn planner_with_late_order(cars: &[Car], late: &[&str]) -> (ActionPlanner, Outputs) {
        let now = Instant::now();
        let mut p = ActionPlanner::new(PlannerNodeOptions {
            anytime: true,
            ..PlannerNodeOptions::default()
        });
        let ids: Vec<String> = cars.iter().map(|c| c.id.clone()).collect();
        p.on_map(&map_msg(), now);
        for step in 0..2 {
            let states = states_msg(step, cars);
            p.on_groups(
                &groups_msg(&states.header, step, 1, std::slice::from_ref(&ids), None),
                now,
            );
            let out = p.on_states(&states, now);
            assert_eq!(out.commands.len(), 1, "step {step} answered at once");
            if step == 0 {
                assert_eq!(p.applied, ["a", "b"], "first come, first served");
                let entries: Vec<(String, u32)> =
                    late.iter().map(|id| ((*id).to_owned(), 0)).collect();
                let order = order_msg(Time::default(), 1, OrderSource::InterGroup, &entries, "");
                p.on_pass_order(&order, now);
            } else {
                return (p, out);
            }
        }
        unreachable!("two steps")
    }

    #[test]
    fn anytime_refuses_a_late_order_that_a_committed_vehicle_would_yield_in() {
        // a is 1 m before the box at 8.5 m/s: it cannot stop (12 m at 3 m/s^2).
        let cars = [
            Car::new("a", 0, "straight", box_entry(0) - 1.0),
            Car::new("b", 1, "straight", box_entry(1) - 40.0),
        ];
        let (p, out) = planner_with_late_order(&cars, &["b", "a"]);
        assert_eq!(p.applied, ["a", "b"], "the order at hand is kept");
        let warnings = out.warnings().join("\n");
        assert!(warnings.contains("too late to switch"), "{warnings}");
        assert!(warnings.contains("a can no longer stop"), "{warnings}");
    }

    #[test]
    fn anytime_switches_to_a_late_order_that_is_still_feasible() {
        let cars = [
            Car::new("a", 0, "straight", box_entry(0) - 40.0),
            Car::new("b", 1, "straight", box_entry(1) - 45.0),
        ];
        let (p, out) = planner_with_late_order(&cars, &["b", "a"]);
        assert_eq!(p.applied, ["b", "a"]);
        assert!(out.warnings().is_empty(), "{:?}", out.warnings());
    }

    /// A planner holding step 0 of one vehicle, whose division 1 has no order yet.
    fn planner_waiting(now: Instant) -> ActionPlanner {
        let mut p = ActionPlanner::new(PlannerNodeOptions::default());
        let cars = [Car::new("a", 0, "straight", 20.0)];
        p.on_map(&map_msg(), now);
        let states = states_msg(0, &cars);
        p.on_groups(
            &groups_msg(&states.header, 0, 1, &[vec!["a".into()]], None),
            now,
        );
        assert!(p.on_states(&states, now).commands.is_empty());
        p
    }

    #[test]
    fn lock_step_waits_for_the_orders() {
        let now = Instant::now();
        let mut p = planner_waiting(now);
        let order = order_msg(
            Time::default(),
            1,
            OrderSource::InterGroup,
            &[("a".into(), 0)],
            "",
        );
        assert_eq!(p.on_pass_order(&order, now).commands.len(), 1);
    }

    #[test]
    fn a_step_waiting_half_the_order_timeout_is_a_warning_and_the_timeout_a_miss() {
        let now = Instant::now();
        let opts = PlannerNodeOptions::default();
        let mut p = planner_waiting(now);
        let status = |p: &ActionPlanner, at| p.diagnostics(at).remove(0);
        assert_eq!(status(&p, now).level, HealthLevel::Ok);
        let late = status(&p, now + opts.order_timeout / 2 + Duration::from_millis(1));
        assert_eq!(late.level, HealthLevel::Warn);
        assert_eq!(late.component, "commands");
        assert!(late.message.contains("step 0 waiting"), "{}", late.message);
        let out = p.on_tick(now + opts.order_timeout);
        assert_eq!(out.commands.len(), 1);
        assert_eq!(out.incidents, [crate::io::Incident::DeadlineMiss]);
        let answered = status(&p, now + opts.order_timeout);
        assert_eq!(answered.level, HealthLevel::Ok);
        assert_eq!(answered.values[0].1, "0");
    }
}
