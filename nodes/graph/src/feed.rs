//! Following the divisions on `/v2x/groups` together with the states they were computed
//! from, for the nodes that act once per division (vehicle agents, RSU).
//!
//! A division message and the states of its step come from different publishers, so
//! either may arrive first: a new division waits until its frame is known. Messages that
//! belong to a division not seen yet (a viewpoint, a local order) wait too.

use std::collections::VecDeque;
use std::sync::Arc;

use v2x_msgs::msg::{GroupAssignment, IntersectionMap, VehicleStateArray};

use crate::convert::{division_from_msg, Division};
use crate::io::{Event, Level, Outputs};
use crate::world::{Frame, World};

/// Messages kept for divisions not seen yet.
const EARLY_KEPT: usize = 256;

/// A new division and the frame of its step.
pub type Started = (Division, Arc<Frame>);

/// The world, the divisions seen so far, and messages of type `T` that came before
/// their division.
#[derive(Debug)]
pub struct DivisionFeed<T> {
    world: World,
    last: u32,
    waiting: Option<Division>,
    current: Option<Division>,
    early: VecDeque<(u32, T)>,
}

impl<T> Default for DivisionFeed<T> {
    fn default() -> Self {
        Self {
            world: World::default(),
            last: 0,
            waiting: None,
            current: None,
            early: VecDeque::new(),
        }
    }
}

impl<T> DivisionFeed<T> {
    /// The division in force (the last new one whose frame was known).
    pub fn current(&self) -> Option<&Division> {
        self.current.as_ref()
    }

    /// Takes the map, states or a division (other events are not its business); returns
    /// the division it starts, if any.
    pub fn take(&mut self, event: &Event, out: &mut Outputs) -> Option<Started> {
        match event {
            Event::Map(m) => self.on_map(m, out),
            Event::States(m) => self.on_states(m, out),
            Event::Groups(m) => self.on_groups(m, out),
            Event::Viewpoint(_) | Event::LocalOrder(_) | Event::PassOrder(_) => None,
        }
    }

    /// Takes the map; a division waiting for its frame may start.
    fn on_map(&mut self, m: &IntersectionMap, out: &mut Outputs) -> Option<Started> {
        if self.world.take_map(m, out).is_empty() {
            return None;
        }
        self.resolve(out)
    }

    /// Takes states; a division waiting for their frame may start.
    fn on_states(&mut self, m: &VehicleStateArray, out: &mut Outputs) -> Option<Started> {
        self.world.take_states(m, out)?;
        self.resolve(out)
    }

    /// Takes a division message: a new division starts when its frame is known.
    fn on_groups(&mut self, m: &GroupAssignment, out: &mut Outputs) -> Option<Started> {
        if m.division_id <= self.last {
            return None;
        }
        match division_from_msg(m) {
            Ok(d) => {
                self.last = d.division_id;
                self.waiting = Some(d);
                self.resolve(out)
            }
            Err(e) => {
                out.rejected(format!("division {} ignored: {e}", m.division_id));
                None
            }
        }
    }

    /// Keeps `item` of division `division_id` if that division is still to come;
    /// otherwise hands it back.
    pub fn hold(&mut self, division_id: u32, item: T) -> Option<T> {
        if division_id <= self.last {
            return Some(item);
        }
        if self.early.len() == EARLY_KEPT {
            self.early.pop_front();
        }
        self.early.push_back((division_id, item));
        None
    }

    /// The held items of division `division_id`, in arrival order; those of older
    /// divisions are dropped.
    pub fn release(&mut self, division_id: u32) -> Vec<T> {
        let mut out = Vec::new();
        for (d, item) in std::mem::take(&mut self.early) {
            match d.cmp(&division_id) {
                std::cmp::Ordering::Equal => out.push(item),
                std::cmp::Ordering::Greater => self.early.push_back((d, item)),
                std::cmp::Ordering::Less => {}
            }
        }
        out
    }

    fn resolve(&mut self, out: &mut Outputs) -> Option<Started> {
        let step = self.waiting.as_ref()?.step;
        let Some(frame) = self.world.frame(step) else {
            if self.world.last_step().is_some_and(|last| last >= step) {
                let d = self.waiting.take().expect("checked");
                out.warn(format!(
                    "division {} ignored: the states of its step {step} are not known",
                    d.division_id
                ));
            }
            return None;
        };
        let division = self.waiting.take().expect("checked");
        if let Some(bad) = division
            .members()
            .into_iter()
            .find(|id| !frame.is_driving(id))
        {
            out.warn(format!(
                "division {} ignored: member {bad:?} is not driving at step {step}",
                division.division_id
            ));
            return None;
        }
        out.note(
            Level::Debug,
            format!(
                "division {} at step {step}: {} group(s)",
                division.division_id,
                division.groups.len()
            ),
        );
        self.current = Some(division.clone());
        Some((division, frame))
    }
}
