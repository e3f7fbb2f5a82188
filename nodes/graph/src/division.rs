//! Following `/v2x/groups`: which division is new, and the frame it was computed from.
//!
//! A division message and the states of its step come from different publishers, so
//! either may arrive first; a new division waits here until its frame is known.

use std::sync::Arc;

use v2x_msgs::msg::GroupAssignment;

use crate::convert::{division_from_msg, Division};
use crate::outputs::{Level, Outputs};
use crate::world::{Frame, World};

/// The divisions seen so far.
#[derive(Debug, Clone, Default)]
pub struct DivisionFeed {
    last: u32,
    waiting: Option<Division>,
    current: Option<Division>,
}

impl DivisionFeed {
    /// The division in force (the last new one whose frame was known).
    pub fn current(&self) -> Option<&Division> {
        self.current.as_ref()
    }

    /// The highest division id seen.
    pub fn last_id(&self) -> u32 {
        self.last
    }

    /// Takes a division message. Returns the division and its frame when the division
    /// is new and the frame is known; a new division whose frame is still to come waits.
    pub fn offer(
        &mut self,
        m: &GroupAssignment,
        world: &World,
        out: &mut Outputs,
    ) -> Option<(Division, Arc<Frame>)> {
        if m.division_id <= self.last {
            return None;
        }
        let division = match division_from_msg(m) {
            Ok(d) => d,
            Err(e) => {
                out.warn(format!("division {} ignored: {e}", m.division_id));
                return None;
            }
        };
        self.last = division.division_id;
        self.waiting = Some(division);
        self.resolve(world, out)
    }

    /// After a new frame: the waiting division, if its frame is now known.
    pub fn on_frame(&mut self, world: &World, out: &mut Outputs) -> Option<(Division, Arc<Frame>)> {
        self.resolve(world, out)
    }

    fn resolve(&mut self, world: &World, out: &mut Outputs) -> Option<(Division, Arc<Frame>)> {
        let step = self.waiting.as_ref()?.step;
        let Some(frame) = world.frame(step) else {
            if world.last_step().is_some_and(|last| last >= step) {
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
