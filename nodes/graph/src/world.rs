//! What every node knows of the world: the routes from `/v2x/map`, the conflict
//! geometry of the vehicles on them, and the recent steps of `/v2x/vehicle_states`
//! as [`Frame`]s (a ring buffer by step), each with its core [`Situation`].

use std::collections::{HashMap, VecDeque};
use std::sync::Arc;

use v2x_core::conflict::{ConflictMap, ConflictOptions, ExitTracker, Progress, Situation};
use v2x_core::map::Route;
use v2x_core::mrm::{self, Zone};
use v2x_core::VehicleState;
use v2x_msgs::msg;
use v2x_msgs::std_msgs::Header;

use crate::convert::{routes_from_map, states_from_msg, Observed};
use crate::error::{InputError, InputResult};
use crate::io::{Incident, Level, Outputs};

/// Frames kept for look-up by step.
pub const FRAMES_KEPT: usize = 64;

/// States messages kept while no map has arrived.
const EARLY_KEPT: usize = 16;

/// One step of the states, with the core's view of it.
#[derive(Debug, Clone)]
pub struct Frame {
    /// The step.
    pub step: u32,
    /// Its simulation time [s].
    pub time: f64,
    /// The states' header (answers carry its stamp).
    pub header: Header,
    /// The vehicles, sorted by id.
    pub vehicles: Vec<Observed>,
    /// Every vehicle on the road, crashed ones included (as obstacles); a conflict
    /// point one vehicle has left stays until the other has left it too.
    pub situation: Situation,
    /// The vehicles still taking part in the decisions, sorted: not crashed, and before
    /// the end of the conflict box or before a conflict zone of theirs.
    pub active: Vec<String>,
}

impl Frame {
    /// The vehicles that drive (on the road, not crashed), sorted: those that need a
    /// command.
    pub fn driving(&self) -> Vec<String> {
        self.vehicles
            .iter()
            .filter(|v| !v.crashed)
            .map(|v| v.id.clone())
            .collect()
    }

    /// Whether `id` drives.
    pub fn is_driving(&self, id: &str) -> bool {
        self.vehicles.iter().any(|v| v.id == id && !v.crashed)
    }

    /// The grouping states of `ids`, in that order (unknown ids skipped).
    pub fn states_of(&self, ids: &[String]) -> Vec<VehicleState> {
        ids.iter()
            .filter_map(|id| self.vehicles.iter().find(|v| v.id == *id))
            .map(|v| v.state.clone())
            .collect()
    }

    /// The conflict zones ahead of `id` in its route's arc length, for its minimal-risk
    /// manoeuvre; empty for an unknown id.
    pub fn zones_ahead(&self, id: &str) -> Vec<Zone> {
        self.vehicles
            .iter()
            .find(|v| v.id == id)
            .map_or_else(Vec::new, |v| mrm::zones_ahead(&self.situation, id, v.s))
    }

    /// The driving vehicles not in `covered`, sorted: planned ahead of every order.
    pub fn lead(&self, covered: &[String]) -> Vec<String> {
        self.driving()
            .into_iter()
            .filter(|id| !covered.contains(id))
            .collect()
    }
}

/// The active vehicles of `situation` (see [`Frame::active`]), sorted.
fn active_vehicles(
    vehicles: &[Observed],
    routes: &HashMap<String, Route>,
    situation: &Situation,
) -> Vec<String> {
    vehicles
        .iter()
        .filter(|v| !v.crashed)
        .filter(|v| {
            let before_exit = routes
                .get(&v.route_id)
                .and_then(|r| r.box_exit)
                .is_some_and(|exit| v.s < exit);
            let zone_ahead = situation.conflicts.iter().any(|c| {
                (c.a == v.id && c.dist_a + c.zone_a[1] > 0.0)
                    || (c.b == v.id && c.dist_b + c.zone_b[1] > 0.0)
            });
            before_exit || zone_ahead
        })
        .map(|v| v.id.clone())
        .collect()
}

/// The map, the conflict geometry and the recent frames.
#[derive(Debug)]
pub struct World {
    opts: ConflictOptions,
    map_routes: Vec<msg::Route>,
    routes: HashMap<String, Route>,
    conflicts: Option<ConflictMap>,
    /// Vehicle -> route id, for every vehicle in `conflicts`.
    assigned: HashMap<String, String>,
    tracker: ExitTracker,
    frames: VecDeque<Arc<Frame>>,
    early: VecDeque<msg::VehicleStateArray>,
    last_step: Option<u32>,
}

impl Default for World {
    fn default() -> Self {
        Self::new(ConflictOptions::default())
    }
}

impl World {
    /// An empty world; conflicts are computed with `opts`.
    pub fn new(opts: ConflictOptions) -> Self {
        Self {
            opts,
            map_routes: Vec::new(),
            routes: HashMap::new(),
            conflicts: None,
            assigned: HashMap::new(),
            tracker: ExitTracker::new(),
            frames: VecDeque::new(),
            early: VecDeque::new(),
            last_step: None,
        }
    }

    /// Whether a map has arrived.
    pub fn has_map(&self) -> bool {
        !self.routes.is_empty()
    }

    /// Takes a map. The same map again changes nothing (`Ok(None)`); a different one
    /// starts over (frames dropped). States that came before the first map are
    /// processed now; their results are returned.
    ///
    /// # Errors
    /// [`InputError::BadMap`]; the map in force (if any) stays.
    #[allow(clippy::type_complexity)]
    pub fn set_map(
        &mut self,
        m: &msg::IntersectionMap,
    ) -> InputResult<Option<Vec<InputResult<Arc<Frame>>>>> {
        if self.has_map() && m.routes == self.map_routes {
            return Ok(None);
        }
        let routes = routes_from_map(m)?;
        *self = Self {
            opts: self.opts,
            map_routes: m.routes.clone(),
            routes,
            early: std::mem::take(&mut self.early),
            ..Self::new(self.opts)
        };
        let early: Vec<_> = self.early.drain(..).collect();
        Ok(Some(early.iter().map(|s| self.ingest(s)).collect()))
    }

    /// Takes the states of one step: validates them, tracks conflict-zone exits and
    /// keeps the frame.
    ///
    /// # Errors
    /// [`InputError::NoMap`] (the states are kept for when the map comes),
    /// [`InputError::Stale`], [`InputError::NoVehicles`], [`InputError::Invalid`]
    /// (non-finite values, duplicate ids, unknown routes, a vehicle changing route).
    pub fn ingest(&mut self, m: &msg::VehicleStateArray) -> InputResult<Arc<Frame>> {
        if !self.has_map() {
            if self.early.len() == EARLY_KEPT {
                self.early.pop_front();
            }
            self.early.push_back(m.clone());
            return Err(InputError::NoMap);
        }
        if let Some(last) = self.last_step.filter(|last| m.step <= *last) {
            return Err(InputError::Stale { step: m.step, last });
        }
        let states = states_from_msg(m)?;
        if states.vehicles.is_empty() {
            return Err(InputError::NoVehicles { step: m.step });
        }
        let mut new_vehicles = false;
        for v in &states.vehicles {
            if !self.routes.contains_key(&v.route_id) {
                return Err(InputError::Invalid(format!(
                    "vehicle {:?} is on route {:?}, which the map does not have",
                    v.id, v.route_id
                )));
            }
            match self.assigned.get(&v.id) {
                Some(r) if *r != v.route_id => {
                    return Err(InputError::Invalid(format!(
                        "vehicle {:?} changed route from {r:?} to {:?}",
                        v.id, v.route_id
                    )))
                }
                Some(_) => {}
                None => new_vehicles = true,
            }
        }
        if new_vehicles || self.conflicts.is_none() {
            let mut assigned = self.assigned.clone();
            for v in &states.vehicles {
                assigned.insert(v.id.clone(), v.route_id.clone());
            }
            let mut ids: Vec<&String> = assigned.keys().collect();
            ids.sort();
            let routes = ids
                .iter()
                .map(|id| ((*id).clone(), self.routes[&assigned[*id]].clone()))
                .collect();
            self.conflicts = Some(ConflictMap::new(routes, self.opts)?);
            self.assigned = assigned;
        }
        let cmap = self.conflicts.as_ref().expect("built above");
        let progress: Vec<Progress> = states
            .vehicles
            .iter()
            .map(|v| Progress {
                id: v.id.clone(),
                s: v.s,
                speed: v.speed,
            })
            .collect();
        self.tracker.observe(cmap, states.time, &progress);
        let situation = cmap.situation_tracked(&progress, &self.tracker, states.time)?;
        let active = active_vehicles(&states.vehicles, &self.routes, &situation);
        let frame = Arc::new(Frame {
            step: states.step,
            time: states.time,
            header: states.header,
            vehicles: states.vehicles,
            situation,
            active,
        });
        if self.frames.len() == FRAMES_KEPT {
            self.frames.pop_front();
        }
        self.frames.push_back(Arc::clone(&frame));
        self.last_step = Some(frame.step);
        Ok(frame)
    }

    /// The frame of `step`, if still kept.
    pub fn frame(&self, step: u32) -> Option<Arc<Frame>> {
        self.frames.iter().rev().find(|f| f.step == step).cloned()
    }

    /// The last step taken.
    pub fn last_step(&self) -> Option<u32> {
        self.last_step
    }

    /// The latest frame.
    pub fn latest(&self) -> Option<Arc<Frame>> {
        self.frames.back().cloned()
    }

    /// Takes the map, logging into `out`; the frames of states that waited for it.
    pub fn take_map(&mut self, map: &msg::IntersectionMap, out: &mut Outputs) -> Vec<Arc<Frame>> {
        match self.set_map(map) {
            Ok(None) => Vec::new(),
            Ok(Some(replayed)) => {
                out.note(Level::Info, format!("map with {} routes", map.routes.len()));
                replayed
                    .into_iter()
                    .filter_map(|r| {
                        r.map_err(|e| note_input_error(out, "early states", &e))
                            .ok()
                    })
                    .collect()
            }
            Err(e) => {
                out.rejected(format!("map ignored: {e}"));
                Vec::new()
            }
        }
    }

    /// Takes states, logging into `out` why not if they are not; the new frame.
    pub fn take_states(
        &mut self,
        states: &msg::VehicleStateArray,
        out: &mut Outputs,
    ) -> Option<Arc<Frame>> {
        self.ingest(states)
            .map_err(|e| note_input_error(out, &format!("states of step {}", states.step), &e))
            .ok()
    }
}

/// Logs why a states message was not taken, at a level that fits the reason; a
/// warning is a rejected message ([`Incident::Rejected`]).
pub fn note_input_error(out: &mut Outputs, what: &str, e: &InputError) {
    let level = match e {
        InputError::NoMap | InputError::NoVehicles { .. } => Level::Info,
        _ => {
            out.incidents.push(Incident::Rejected);
            Level::Warn
        }
    };
    out.note(level, format!("{what} ignored: {e}"));
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::testing::{map_msg, states_msg, Car};

    #[test]
    fn states_wait_for_the_map_and_frames_are_kept_by_step() {
        let mut w = World::default();
        let cars = [
            Car::new("a", 0, "straight", 50.0),
            Car::new("b", 1, "left", 55.0),
        ];
        assert!(matches!(
            w.ingest(&states_msg(0, &cars)),
            Err(InputError::NoMap)
        ));
        let replayed = w.set_map(&map_msg()).unwrap().unwrap();
        assert_eq!(replayed.len(), 1);
        let f0 = replayed[0].clone().unwrap();
        assert_eq!(f0.step, 0);
        assert_eq!(f0.active, vec!["a", "b"]);
        assert!(!f0.situation.conflicts.is_empty());
        // The same map again is a no-op.
        assert!(w.set_map(&map_msg()).unwrap().is_none());
        assert!(matches!(
            w.ingest(&states_msg(0, &cars)),
            Err(InputError::Stale { step: 0, last: 0 })
        ));
        let f1 = w.ingest(&states_msg(1, &cars)).unwrap();
        assert_eq!(w.frame(0).unwrap().step, 0);
        assert_eq!(w.latest().unwrap().step, f1.step);
    }

    #[test]
    fn bad_states_are_refused_whole() {
        let mut w = World::default();
        w.set_map(&map_msg()).unwrap();
        let cars = [Car::new("a", 0, "straight", 50.0)];
        let mut m = states_msg(1, &cars);
        m.vehicles[0].route_id = "x:nowhere".into();
        assert!(matches!(w.ingest(&m), Err(InputError::Invalid(e)) if e.contains("does not have")));
        assert!(matches!(
            w.ingest(&states_msg(2, &[])),
            Err(InputError::NoVehicles { step: 2 })
        ));
        w.ingest(&states_msg(3, &cars)).unwrap();
        let moved = [Car::new("a", 1, "straight", 50.0)];
        assert!(
            matches!(w.ingest(&states_msg(4, &moved)), Err(InputError::Invalid(e)) if e.contains("changed route"))
        );
    }

    #[test]
    fn vehicles_past_the_box_are_not_active() {
        let mut w = World::default();
        w.set_map(&map_msg()).unwrap();
        let mut crashed = Car::new("c", 2, "straight", 40.0);
        crashed.crashed = true;
        let cars = [
            Car::new("a", 0, "straight", 150.0),
            Car::new("b", 1, "straight", 50.0),
            crashed,
        ];
        let f = w.ingest(&states_msg(0, &cars)).unwrap();
        assert_eq!(f.active, vec!["b"]);
        assert_eq!(f.driving(), vec!["a", "b"]);
        assert_eq!(f.lead(&f.active), vec!["a"]);
        assert_eq!(f.situation.vehicles.len(), 3);
    }
}
