//! The roadside unit's logic (V2I).
//!
//! * I&IGN: once every group of the new division has its local order (or after
//!   `order_timeout`, a missing group taking its first-come-first-served order), the
//!   core's [`negotiate_global`] gives the global order; one record per round (none for
//!   a single group) and the order on `/v2x/pass_order` (`SOURCE_INTER_GROUP`, or
//!   `SOURCE_FALLBACK` when a fallback decided).
//! * FCFS / optimal: on each new division, the core's [`fcfs`] or [`optimal`] order of
//!   the active vehicles, published the same way (`SOURCE_INTER_GROUP`, no records).
//! * IVD / IGN: nothing.

use std::collections::BTreeMap;
use std::sync::Arc;
use std::time::{Duration, Instant};

use async_trait::async_trait;
use v2x_core::modes::{DecisionOptions, Mode};
use v2x_core::negotiation::{negotiate_global, GroupOrder};
use v2x_core::schedule::{fcfs, optimal, SearchOptions};
use v2x_msgs::msg;

use crate::convert::{
    exchange_msgs, global_entries, inter_records, order_from_msg, order_msg, Division, OrderIn,
    OrderSource,
};
use crate::feed::{DivisionFeed, Started};
use crate::io::{Event, Input, Level, Logic, Output, Outputs};
use crate::reasoner::NodeReasoner;
use crate::transcript::Transcribing;
use crate::world::Frame;

/// Options of the roadside unit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RsuOptions {
    /// Decision mode.
    pub mode: Mode,
    /// Negotiation and planner options.
    pub decision: DecisionOptions,
    /// How long to wait for the groups' local orders (wall time).
    pub order_timeout: Duration,
    /// Limits of the optimal order's search.
    pub search: SearchOptions,
    /// Wall-time budget of the inter-group negotiation: reasoner calls after it fail at
    /// once, so the fallback decides in time.
    pub negotiation_deadline: Duration,
}

impl Default for RsuOptions {
    fn default() -> Self {
        Self {
            mode: Mode::Iign,
            decision: DecisionOptions::default(),
            order_timeout: Duration::from_secs(6),
            search: SearchOptions::default(),
            negotiation_deadline: Duration::from_secs(2),
        }
    }
}

#[derive(Debug)]
struct Pending {
    division: Division,
    frame: Arc<Frame>,
    orders: BTreeMap<u32, (Vec<String>, OrderSource)>,
    deadline: Instant,
}

/// The roadside unit.
pub struct Rsu {
    opts: RsuOptions,
    reasoner: NodeReasoner,
    feed: DivisionFeed<OrderIn>,
    pending: Option<Pending>,
}

impl std::fmt::Debug for Rsu {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Rsu")
            .field("mode", &self.opts.mode)
            .field("reasoner", &self.reasoner.name())
            .finish_non_exhaustive()
    }
}

impl Rsu {
    /// A roadside unit.
    pub fn new(opts: RsuOptions, reasoner: impl Into<NodeReasoner>) -> Self {
        Self {
            opts,
            reasoner: reasoner.into(),
            feed: DivisionFeed::default(),
            pending: None,
        }
    }

    /// Takes the map, the states of a step or a division message (other events: nothing).
    async fn on_input(&mut self, event: &Event, now: Instant) -> Outputs {
        let mut out = Outputs::default();
        let started = self.feed.take(event, &mut out);
        self.start(started, now, &mut out).await;
        out
    }

    /// Takes a local order (a group's, or a vehicle's in IVD, which is not for the RSU).
    pub async fn on_local_order(&mut self, m: &msg::PassOrder, now: Instant) -> Outputs {
        let mut out = Outputs::default();
        if self.opts.mode != Mode::Iign || m.source == msg::PassOrder::SOURCE_INDIVIDUAL {
            return out;
        }
        let order = match order_from_msg(m) {
            Ok(o) => o,
            Err(e) => {
                out.rejected(format!("local order ignored: {e}"));
                return out;
            }
        };
        let Some(order) = self.feed.hold(order.division_id, order) else {
            return out;
        };
        self.take_order(order, &mut out);
        self.global_if_ready(now, false, &mut out).await;
        out
    }

    /// Checks the timeout.
    pub async fn on_tick(&mut self, now: Instant) -> Outputs {
        let mut out = Outputs::default();
        self.global_if_ready(now, true, &mut out).await;
        out
    }

    /// Checks a local order of the current division against it, and keeps it while
    /// that division's global order is pending.
    fn take_order(&mut self, order: OrderIn, out: &mut Outputs) {
        let Some(division) = self
            .feed
            .current()
            .filter(|d| d.division_id == order.division_id)
        else {
            return;
        };
        let group = order
            .entries
            .first()
            .and_then(|(_, g)| division.group(*g))
            .filter(|g| {
                let mut ids = order.ids();
                ids.sort();
                order.entries.iter().all(|(_, gid)| *gid == g.id) && ids == g.members
            });
        let Some(group_id) = group.map(|g| g.id) else {
            out.rejected(format!(
                "local order {:?} for division {} ignored: it is not one group's members",
                order.ids(),
                order.division_id
            ));
            return;
        };
        if let Some(p) = self
            .pending
            .as_mut()
            .filter(|p| p.division.division_id == order.division_id)
        {
            p.orders
                .entry(group_id)
                .or_insert_with(|| (order.ids(), order.source));
        }
    }

    async fn start(&mut self, started: Option<Started>, now: Instant, out: &mut Outputs) {
        let Some((division, frame)) = started else {
            return;
        };
        if let Some(old) = self.pending.take() {
            out.warn(format!(
                "division {} superseded by {} before all its local orders came",
                old.division.division_id, division.division_id
            ));
        }
        match self.opts.mode {
            Mode::Iign => {
                self.pending = Some(Pending {
                    division: division.clone(),
                    frame,
                    orders: BTreeMap::new(),
                    deadline: now + self.opts.order_timeout,
                });
                for o in self.feed.release(division.division_id) {
                    self.take_order(o, out);
                }
                self.global_if_ready(now, false, out).await;
            }
            Mode::Fcfs | Mode::Optimal => self.schedule(&division, &frame, out),
            Mode::Ivd | Mode::Ign => {}
        }
    }

    fn schedule(&self, division: &Division, frame: &Frame, out: &mut Outputs) {
        let members = division.members();
        let sit = frame.situation.restrict(&members);
        let brake_max = self.opts.decision.negotiation.brake_max;
        let order = if self.opts.mode == Mode::Optimal {
            match optimal(&sit, &[], &self.opts.decision.planner, &self.opts.search) {
                Ok(s) => {
                    if !s.exact {
                        out.warn(format!(
                            "division {}: optimal search stopped after {} nodes; best order found",
                            division.division_id, s.nodes
                        ));
                    }
                    s.order
                }
                Err(e) => {
                    out.warn(format!(
                        "division {}: optimal order failed ({e}); FCFS",
                        division.division_id
                    ));
                    fcfs(&sit, brake_max)
                }
            }
        } else {
            fcfs(&sit, brake_max)
        };
        out.pass_orders.push(order_msg(
            frame.header.stamp.clone(),
            division.division_id,
            OrderSource::InterGroup,
            &with_groups(division, order),
            "",
        ));
    }

    async fn global_if_ready(&mut self, now: Instant, timed: bool, out: &mut Outputs) {
        let ready = self.pending.as_ref().is_some_and(|p| {
            p.orders.len() == p.division.groups.len() || (timed && now >= p.deadline)
        });
        if !ready {
            return;
        }
        let p = self.pending.take().expect("checked");
        let d = &p.division;
        let brake_max = self.opts.decision.negotiation.brake_max;
        let mut missing = Vec::new();
        let mut fallback = false;
        let groups: Vec<GroupOrder> = d
            .groups
            .iter()
            .map(|g| {
                let order = match p.orders.get(&g.id) {
                    Some((order, source)) => {
                        fallback |= *source == OrderSource::Fallback;
                        order.clone()
                    }
                    None => {
                        missing.push(g.id);
                        fcfs(&p.frame.situation.restrict(&g.members), brake_max)
                    }
                };
                GroupOrder {
                    group: g.id as usize,
                    order,
                }
            })
            .collect();
        if !missing.is_empty() {
            fallback = true;
            out.missed(format!(
                "division {}: no local order from group(s) {missing:?} within {:?}; their members go first come, first served",
                d.division_id, self.opts.order_timeout
            ));
        }
        let transcribing = Transcribing::new(self.reasoner.get());
        self.reasoner.set_budget(self.opts.negotiation_deadline);
        let result = negotiate_global(
            &transcribing,
            &groups,
            &p.frame.situation,
            &self.opts.decision.negotiation,
        )
        .await;
        let calls = transcribing.into_calls();
        let stamp = p.frame.header.stamp.clone();
        out.exchanges.extend(exchange_msgs(
            self.reasoner.take_exchanges(),
            "rsu",
            &stamp,
            d.division_id,
        ));
        let entries = match result {
            Ok(outcome) => {
                out.records.extend(inter_records(
                    &stamp,
                    d.division_id,
                    &outcome,
                    self.reasoner.name(),
                    &calls,
                ));
                fallback |= outcome.fallback;
                out.note(
                    Level::Info,
                    format!(
                        "division {}: global order {:?} after {} round(s)",
                        d.division_id,
                        outcome
                            .order
                            .iter()
                            .map(|e| e.id.as_str())
                            .collect::<Vec<_>>(),
                        outcome.rounds
                    ),
                );
                global_entries(&outcome.order)
            }
            Err(e) => {
                fallback = true;
                out.warn(format!(
                    "division {}: global negotiation failed ({e}); first come, first served",
                    d.division_id
                ));
                let sit = p.frame.situation.restrict(&d.members());
                with_groups(d, fcfs(&sit, brake_max))
            }
        };
        let source = if fallback {
            OrderSource::Fallback
        } else {
            OrderSource::InterGroup
        };
        out.pass_orders
            .push(order_msg(stamp, d.division_id, source, &entries, ""));
    }
}

#[async_trait]
impl Logic for Rsu {
    const NAME: &'static str = "rsu_negotiator";
    const INPUTS: &'static [Input] =
        &[Input::Map, Input::States, Input::Groups, Input::LocalOrders];
    const OUTPUTS: &'static [Output] = &[Output::PassOrder, Output::Records, Output::Exchanges];

    async fn handle(&mut self, event: Event, now: Instant) -> Outputs {
        match event {
            Event::LocalOrder(m) => self.on_local_order(&m, now).await,
            other => self.on_input(&other, now).await,
        }
    }

    async fn tick(&mut self, now: Instant) -> Outputs {
        self.on_tick(now).await
    }
}

/// `(vehicle, its group id)` for each vehicle of `order`.
fn with_groups(division: &Division, order: Vec<String>) -> Vec<(String, u32)> {
    order
        .into_iter()
        .map(|id| {
            let g = division.group_of(&id).map_or(0, |g| g.id);
            (id, g)
        })
        .collect()
}
