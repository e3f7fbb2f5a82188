//! `graph_visualizer`: the scene on `/v2x/markers` for Foxglove and RViz, one
//! [`MarkerArray`](v2x_msgs::visualization_msgs::MarkerArray) per step. It only listens
//! (map, states, groups, orders) and decides nothing, so it can be left out or restart
//! without changing a run; it is a node of its own rather than a part of the planner or
//! the RSU so that drawing never delays a command.
//!
//! A step is drawn when both its states and its division (`/v2x/groups`, published for
//! every states message) have arrived, whichever comes last, with the newest orders
//! (ranks). The markers themselves: [`crate::markers`].

use std::collections::BTreeMap;
use std::time::Instant;

use async_trait::async_trait;
use v2x_msgs::msg;

use crate::convert::{division_from_msg, order_from_msg, routes_from_map, Division, OrderIn};
use crate::io::{Event, Input, Logic, Output, Outputs};
use crate::markers::{scene_markers, simplify, Scene, LANE_TOLERANCE};
use crate::planner::ActionPlanner;
use crate::world::World;

/// The visualizer's state: the world, the lanes, the newest division and orders.
#[derive(Debug, Default)]
pub struct Visualizer {
    world: World,
    lanes: Vec<Vec<[f64; 2]>>,
    /// Divisions by the step they are in force at, until drawn.
    divisions: BTreeMap<u32, Division>,
    global: Option<OrderIn>,
    /// The newest local order of each decider.
    locals: BTreeMap<String, OrderIn>,
    drawn: u64,
}

impl Visualizer {
    /// A visualizer that has seen nothing.
    pub fn new() -> Self {
        Self::default()
    }

    /// Arrays published so far.
    pub fn drawn(&self) -> u64 {
        self.drawn
    }

    fn on_map(&mut self, m: &msg::IntersectionMap, out: &mut Outputs) {
        let frames = self.world.take_map(m, out);
        if let Ok(routes) = routes_from_map(m) {
            let mut ids: Vec<&String> = routes.keys().collect();
            ids.sort();
            self.lanes = ids
                .into_iter()
                .map(|id| {
                    let points: Vec<[f64; 2]> = routes[id]
                        .path
                        .points()
                        .iter()
                        .map(|p| [p.x, p.y])
                        .collect();
                    simplify(&points, LANE_TOLERANCE)
                })
                .collect();
        }
        for f in frames {
            self.draw(f.step, out);
        }
    }

    fn on_groups(&mut self, m: &msg::GroupAssignment, out: &mut Outputs) {
        match division_from_msg(m) {
            Ok(d) => {
                let step = d.step;
                self.divisions.insert(step, d);
                self.draw(step, out);
            }
            Err(e) => out.rejected(format!("division {} ignored: {e}", m.division_id)),
        }
    }

    fn on_order(&mut self, m: &msg::PassOrder, global: bool, out: &mut Outputs) {
        match order_from_msg(m) {
            Ok(o) if global => {
                if self
                    .global
                    .as_ref()
                    .is_none_or(|g| g.division_id <= o.division_id)
                {
                    self.global = Some(o);
                }
            }
            Ok(o) => {
                let newer = self
                    .locals
                    .get(&o.decided_by)
                    .is_none_or(|l| l.division_id <= o.division_id);
                if newer {
                    self.locals.insert(o.decided_by.clone(), o);
                }
            }
            Err(e) => out.rejected(format!("order ignored: {e}")),
        }
    }

    /// Draws `step` if its frame and its division are both there.
    fn draw(&mut self, step: u32, out: &mut Outputs) {
        let (Some(frame), Some(division)) = (self.world.frame(step), self.divisions.get(&step))
        else {
            return;
        };
        // Only the orders of the division drawn, or of older ones still in force.
        let locals: Vec<OrderIn> = self
            .locals
            .values()
            .filter(|o| o.division_id <= division.division_id)
            .cloned()
            .collect();
        let global = self
            .global
            .as_ref()
            .filter(|o| o.division_id <= division.division_id);
        out.markers.push(scene_markers(&Scene {
            frame: &frame,
            lanes: &self.lanes,
            division: Some(division),
            global,
            locals: &locals,
        }));
        self.drawn += 1;
        self.divisions = self.divisions.split_off(&(step + 1));
    }
}

#[async_trait]
impl Logic for Visualizer {
    const NAME: &'static str = "graph_visualizer";
    /// What the planner takes: the picture is of what the commands are planned from.
    const INPUTS: &'static [Input] = ActionPlanner::INPUTS;
    const OUTPUTS: &'static [Output] = &[Output::Markers];

    async fn handle(&mut self, event: Event, _now: Instant) -> Outputs {
        let mut out = Outputs::default();
        match event {
            Event::Map(m) => self.on_map(&m, &mut out),
            Event::States(m) => {
                if let Some(frame) = self.world.take_states(&m, &mut out) {
                    self.draw(frame.step, &mut out);
                }
            }
            Event::Groups(m) => self.on_groups(&m, &mut out),
            Event::LocalOrder(m) => self.on_order(&m, false, &mut out),
            Event::PassOrder(m) => self.on_order(&m, true, &mut out),
            Event::Viewpoint(_) => {}
        }
        out
    }

    async fn tick(&mut self, _now: Instant) -> Outputs {
        Outputs::default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::convert::{groups_msg, order_msg, OrderSource};
    use crate::testing::{map_msg, states_msg, Car};
    use v2x_core::negotiation::block_on;
    use v2x_msgs::visualization_msgs::Marker;

    fn handle(v: &mut Visualizer, e: Event) -> Outputs {
        block_on(v.handle(e, Instant::now()))
    }

    #[test]
    fn a_step_is_drawn_once_its_states_and_division_are_both_in() {
        let cars = [
            Car::new("a", 0, "straight", 50.0),
            Car::new("b", 1, "left", 55.0),
        ];
        let states = states_msg(0, &cars);
        let groups = |step, division| {
            groups_msg(
                &states.header,
                step,
                division,
                &[vec!["a".to_string()], vec!["b".to_string()]],
                None,
            )
        };
        let mut v = Visualizer::new();
        // Groups before the states and the map: nothing to draw yet.
        assert!(handle(&mut v, Event::Groups(groups(0, 1)))
            .markers
            .is_empty());
        assert!(handle(&mut v, Event::States(states.clone()))
            .markers
            .is_empty());
        let out = handle(&mut v, Event::Map(map_msg()));
        assert_eq!(out.markers.len(), 1, "{:?}", out.log);
        let boxes = |out: &Outputs| {
            out.markers[0]
                .markers
                .iter()
                .filter(|m| m.ns == "vehicles")
                .count()
        };
        assert_eq!(boxes(&out), 2);
        assert_eq!(
            out.markers[0]
                .markers
                .iter()
                .filter(|m| m.ns == "lanes")
                .count(),
            map_msg().routes.len()
        );
        // The RSU's order shows in the next step's labels.
        let order = order_msg(
            states.header.stamp.clone(),
            1,
            OrderSource::InterGroup,
            &[("b".into(), 1), ("a".into(), 0)],
            "",
        );
        assert!(handle(&mut v, Event::PassOrder(order)).markers.is_empty());
        assert!(handle(&mut v, Event::States(states_msg(1, &cars)))
            .markers
            .is_empty());
        let out = handle(&mut v, Event::Groups(groups(1, 1)));
        let labels: Vec<&str> = out.markers[0]
            .markers
            .iter()
            .filter(|m| m.ns == "labels" && m.r#type == Marker::TEXT_VIEW_FACING)
            .map(|m| m.text.as_str())
            .collect();
        assert_eq!(labels, ["a #2", "b #1"]);
        assert_eq!(v.drawn(), 2);
        let mut bad = groups(2, 2);
        bad.k = 7;
        let out = handle(&mut v, Event::Groups(bad));
        assert_eq!(out.incidents, [crate::io::Incident::Rejected]);
    }
}
