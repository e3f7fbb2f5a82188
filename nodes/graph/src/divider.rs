//! The group divider's logic: the division in force for every step.
//!
//! The active vehicles ([`Frame::active`]) are regrouped with the core's
//! [`divide_groups`] every `regroup_period` seconds of simulation time and at once when
//! the active set changes. When the membership that comes out differs from the one in
//! force, the division id goes up by one. Every step gets a division message, so that
//! the other nodes know which division is in force at that step.
//!
//! The first division's id is its step + 1 (1 when the divider is up from step 0). A
//! divider gives at most one new id per step, so every id it gave by step k is at most
//! k + 1: a divider that starts later (restarted after a crash) starts above every id its
//! predecessor can have given, and the agents, the RSU and the planner, which take only
//! ids above the last one seen, never mistake its divisions for old ones.

use std::time::Instant;

use async_trait::async_trait;
use v2x_core::grouping::{divide_groups, GroupingOptions};
use v2x_msgs::msg::{self, GroupAssignment};

use crate::convert::groups_msg;
use crate::error::InputResult;
use crate::io::{Event, Input, Level, Logic, Output, Outputs};
use crate::world::{Frame, World};

/// Options of the divider.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DividerOptions {
    /// Regroup every this many seconds of simulation time [s].
    pub regroup_period: f64,
    /// The grouping pipeline.
    pub grouping: GroupingOptions,
}

impl Default for DividerOptions {
    fn default() -> Self {
        Self {
            regroup_period: 1.0,
            grouping: GroupingOptions::default(),
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
struct InForce {
    active: Vec<String>,
    groups: Vec<Vec<String>>,
    silhouette: Option<f64>,
    grouped_at: f64,
}

/// The divider's state.
#[derive(Debug)]
pub struct GroupDivider {
    opts: DividerOptions,
    world: World,
    division_id: u32,
    in_force: Option<InForce>,
}

impl GroupDivider {
    /// A divider; the first division gets id step + 1 (see the module docs).
    pub fn new(opts: DividerOptions) -> Self {
        Self {
            opts,
            world: World::default(),
            division_id: 0,
            in_force: None,
        }
    }

    /// Takes the map (and answers the states that waited for it).
    pub fn on_map(&mut self, m: &msg::IntersectionMap) -> Outputs {
        let mut out = Outputs::default();
        for frame in self.world.take_map(m, &mut out) {
            self.divide(&frame, &mut out);
        }
        out
    }

    /// Takes the states of a step: the division in force at that step.
    pub fn on_states(&mut self, m: &msg::VehicleStateArray) -> Outputs {
        let mut out = Outputs::default();
        if let Some(frame) = self.world.take_states(m, &mut out) {
            self.divide(&frame, &mut out);
        }
        out
    }

    fn divide(&mut self, frame: &Frame, out: &mut Outputs) {
        let before = self.division_id;
        match self.on_frame(frame) {
            Ok(g) => {
                if g.division_id != before {
                    out.note(
                        Level::Info,
                        format!(
                            "division {} at step {}: {:?}",
                            g.division_id,
                            g.step,
                            g.groups.iter().map(|g| &g.vehicle_ids).collect::<Vec<_>>()
                        ),
                    );
                }
                out.groups.push(g);
            }
            Err(e) => out.warn(format!("states of step {} not grouped: {e}", frame.step)),
        }
    }

    /// The id of the division in force (0 before the first).
    pub fn division_id(&self) -> u32 {
        self.division_id
    }

    /// The division in force at `frame`'s step, regrouping if due.
    ///
    /// # Errors
    /// The grouping's error for states it cannot group (the division in force stays).
    pub fn on_frame(&mut self, frame: &Frame) -> InputResult<GroupAssignment> {
        let due = match &self.in_force {
            None => true,
            Some(f) => {
                f.active != frame.active
                    || frame.time - f.grouped_at >= self.opts.regroup_period - 1e-9
            }
        };
        if due {
            let (groups, silhouette) = if frame.active.is_empty() {
                (Vec::new(), None)
            } else {
                let g = divide_groups(&frame.states_of(&frame.active), &self.opts.grouping)?;
                (g.groups, g.clustering.silhouette)
            };
            let changed = self
                .in_force
                .as_ref()
                .is_none_or(|f| f.groups != groups || f.active != frame.active);
            if changed {
                self.division_id = if self.in_force.is_none() {
                    frame.step + 1
                } else {
                    self.division_id + 1
                };
                self.in_force = Some(InForce {
                    active: frame.active.clone(),
                    groups,
                    silhouette,
                    grouped_at: frame.time,
                });
            } else if let Some(f) = self.in_force.as_mut() {
                f.grouped_at = frame.time;
            }
        }
        let f = self.in_force.as_ref().expect("set above");
        Ok(groups_msg(
            &frame.header,
            frame.step,
            self.division_id,
            &f.groups,
            f.silhouette,
        ))
    }
}

#[async_trait]
impl Logic for GroupDivider {
    const NAME: &'static str = "group_divider";
    const INPUTS: &'static [Input] = &[Input::Map, Input::States];
    const OUTPUTS: &'static [Output] = &[Output::Groups];

    async fn handle(&mut self, event: Event, _now: Instant) -> Outputs {
        match event {
            Event::Map(m) => self.on_map(&m),
            Event::States(m) => self.on_states(&m),
            _ => Outputs::default(),
        }
    }

    async fn tick(&mut self, _now: Instant) -> Outputs {
        Outputs::default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::{map_msg, states_msg, Car};
    use crate::world::World;

    #[test]
    fn divisions_change_with_the_active_set_only() {
        let mut w = World::default();
        w.set_map(&map_msg()).unwrap();
        let mut d = GroupDivider::new(DividerOptions::default());
        let mut cars = vec![
            Car::new("a", 0, "straight", 60.0),
            Car::new("b", 1, "left", 55.0),
            Car::new("c", 2, "right", 30.0),
        ];
        let mut last = 0;
        for step in 0..30 {
            for c in &mut cars {
                c.s += c.speed * 0.1;
            }
            let f = w.ingest(&states_msg(step, &cars)).unwrap();
            let g = d.on_frame(&f).unwrap();
            assert_eq!(g.step, step);
            assert_eq!(g.k as usize, g.groups.len());
            let members: usize = g.groups.iter().map(|g| g.vehicle_ids.len()).sum();
            assert_eq!(members, f.active.len());
            assert!(g.division_id >= last);
            if step == 0 {
                assert_eq!(g.division_id, 1);
            }
            last = g.division_id;
        }
        // Nothing left the box within 3 s: the grouping of these states is stable.
        assert_eq!(last, 1);
        // "a" goes past the box: a new division without it.
        cars[0].s = 140.0;
        let f = w.ingest(&states_msg(30, &cars)).unwrap();
        let g = d.on_frame(&f).unwrap();
        assert_eq!(g.division_id, 2);
        assert!(g
            .groups
            .iter()
            .all(|g| !g.vehicle_ids.contains(&"a".to_string())));
    }

    #[test]
    fn a_divider_started_later_gives_ids_above_its_predecessors() {
        let mut w = World::default();
        w.set_map(&map_msg()).unwrap();
        let cars = |k: u32| -> Vec<Car> {
            // One more car every step: a new division at every step, the most ids a
            // divider can give.
            (0..=k)
                .map(|i| {
                    Car::new(
                        &format!("c{i}"),
                        (i % 4) as u8,
                        "straight",
                        10.0 + f64::from(i),
                    )
                })
                .collect()
        };
        let mut first = GroupDivider::new(DividerOptions::default());
        let mut last = 0;
        for step in 0..6 {
            let f = w.ingest(&states_msg(step, &cars(step))).unwrap();
            last = first.on_frame(&f).unwrap().division_id;
        }
        assert_eq!(last, 6, "one new division per step from 1");
        // The first divider dies after step 5; its successor first sees step 6.
        let mut second = GroupDivider::new(DividerOptions::default());
        let f = w.ingest(&states_msg(6, &cars(6))).unwrap();
        assert_eq!(second.on_frame(&f).unwrap().division_id, 7);
    }
}
