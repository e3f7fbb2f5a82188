//! The [`ConflictMap`]: the pair geometry of a fixed set of routes, kept for the run,
//! and from it the [`Situation`] at every control step (distances and free-flow arrival
//! times to every conflict point not yet cleared, the immediate leader-follower pairs).
//! The [`ExitTracker`] lives here because the map reads the exits it remembers and it
//! walks the map's conflict points.

use std::collections::{HashMap, HashSet};

use super::geometry::{pair_geometry, ConflictOptions, PairGeometry, PathConflict};
use super::situation::{Conflict, LeaderFollower, Situation, VehicleInfo};
use crate::error::{CoreError, CoreResult};
use crate::map::Route;
use crate::scene::VehicleState;

/// Where a vehicle is on its route.
#[derive(Debug, Clone, PartialEq)]
pub struct Progress {
    /// Vehicle id.
    pub id: String,
    /// Arc length along its route (m).
    pub s: f64,
    /// Speed (m/s).
    pub speed: f64,
}

/// The pairwise geometry of a fixed set of routes, reused every control step.
#[derive(Debug, Clone)]
pub struct ConflictMap {
    ids: Vec<String>,
    routes: Vec<Route>,
    index: HashMap<String, usize>,
    /// `pairs[(i, j)]` for `i < j`.
    pairs: HashMap<(usize, usize), PairGeometry>,
    opts: ConflictOptions,
}

impl ConflictMap {
    /// Computes the geometry of every pair of routes.
    ///
    /// # Complexity
    /// O(n^2 (L / sample_step) m) for n routes of length L with m segments.
    pub fn new(routes: Vec<(String, Route)>, opts: ConflictOptions) -> CoreResult<Self> {
        opts.validate()?;
        let mut index = HashMap::new();
        for (i, (id, _)) in routes.iter().enumerate() {
            if id.is_empty() {
                return Err(CoreError::EmptyId);
            }
            if index.insert(id.clone(), i).is_some() {
                return Err(CoreError::DuplicateId(id.clone()));
            }
        }
        let (ids, routes): (Vec<String>, Vec<Route>) = routes.into_iter().unzip();
        let mut pairs = HashMap::new();
        for i in 0..routes.len() {
            for j in i + 1..routes.len() {
                pairs.insert(
                    (i, j),
                    pair_geometry(&routes[i].path, &routes[j].path, &opts),
                );
            }
        }
        Ok(Self {
            ids,
            routes,
            index,
            pairs,
            opts,
        })
    }

    /// The route of `id`.
    pub fn route(&self, id: &str) -> Option<&Route> {
        self.index.get(id).map(|&i| &self.routes[i])
    }

    /// The options the map was built with.
    pub fn options(&self) -> &ConflictOptions {
        &self.opts
    }

    /// The geometric conflicts of the pair `(a, b)`, as `(kind, point, s_a, s_b)`.
    pub fn path_conflicts(&self, a: &str, b: &str) -> Vec<PathConflict> {
        let (Some(&i), Some(&j)) = (self.index.get(a), self.index.get(b)) else {
            return Vec::new();
        };
        match (i < j, self.pairs.get(&(i.min(j), i.max(j)))) {
            (_, None) => Vec::new(),
            (true, Some(g)) => g.conflicts.clone(),
            (false, Some(g)) => g
                .conflicts
                .iter()
                .map(|c| PathConflict {
                    s_a: c.s_b,
                    s_b: c.s_a,
                    zone_a: c.zone_b,
                    zone_b: c.zone_a,
                    ..*c
                })
                .collect(),
        }
    }

    /// Projects each state onto its route and builds the [`Situation`]. States of ids
    /// without a route are an error; routes without a state are left out.
    pub fn situation(&self, states: &[VehicleState]) -> CoreResult<Situation> {
        let progress = states
            .iter()
            .map(|st| {
                let i = *self
                    .index
                    .get(&st.id)
                    .ok_or_else(|| CoreError::UnknownId(st.id.clone()))?;
                let s = self.routes[i].path.project(&st.position).s;
                Ok(Progress {
                    id: st.id.clone(),
                    s,
                    speed: st.speed(),
                })
            })
            .collect::<CoreResult<Vec<_>>>()?;
        self.situation_at(&progress)
    }

    /// Builds the [`Situation`] from each vehicle's arc length along its route. A
    /// conflict point is left out as soon as one of the two has left its zone.
    pub fn situation_at(&self, progress: &[Progress]) -> CoreResult<Situation> {
        self.build(progress, None)
    }

    /// Like [`ConflictMap::situation_at`], but a conflict point that one vehicle has
    /// left stays in, with the time since it left (from `tracker`, observed up to
    /// `now`), until the other one has left it too: the planner still holds the second
    /// vehicle back until `dt_safe` after the first one's exit.
    pub fn situation_tracked(
        &self,
        progress: &[Progress],
        tracker: &ExitTracker,
        now: f64,
    ) -> CoreResult<Situation> {
        self.build(progress, Some((tracker, now)))
    }

    fn build(
        &self,
        progress: &[Progress],
        history: Option<(&ExitTracker, f64)>,
    ) -> CoreResult<Situation> {
        let mut at: Vec<(usize, f64, f64)> = Vec::with_capacity(progress.len());
        let mut seen = HashSet::new();
        for p in progress {
            let i = *self
                .index
                .get(&p.id)
                .ok_or_else(|| CoreError::UnknownId(p.id.clone()))?;
            if !seen.insert(i) {
                return Err(CoreError::DuplicateId(p.id.clone()));
            }
            for (field, value) in [("s", p.s), ("speed", p.speed)] {
                if !value.is_finite() {
                    return Err(CoreError::NonFinite {
                        id: p.id.clone(),
                        field,
                        value,
                    });
                }
            }
            at.push((i, p.s, p.speed.max(0.0)));
        }
        let r = self.opts.zone_radius;
        let lim = &self.opts.limits;
        let mut conflicts = Vec::new();
        let mut clear: Vec<f64> = vec![0.0; at.len()];
        let mut first_zone: Vec<Option<f64>> = vec![None; at.len()];
        let mut best_leader: Vec<Option<(f64, usize, f64)>> = vec![None; at.len()];
        for x in 0..at.len() {
            for y in x + 1..at.len() {
                let ((i, si, vi), (j, sj, vj)) = (at[x], at[y]);
                let geom = &self.pairs[&(i.min(j), i.max(j))];
                let swap = i > j;
                for (ci, pc) in geom.conflicts.iter().enumerate() {
                    let (pa, pb) = if swap {
                        (pc.s_b, pc.s_a)
                    } else {
                        (pc.s_a, pc.s_b)
                    };
                    let (za, zb) = if swap {
                        (pc.zone_b, pc.zone_a)
                    } else {
                        (pc.zone_a, pc.zone_b)
                    };
                    let (da, db) = (pa - si, pb - sj);
                    let cleared = |own: usize, other: usize, d: f64| -> Option<Option<f64>> {
                        if d > 0.0 {
                            return Some(None);
                        }
                        let (tracker, now) = history?;
                        let t = tracker.exits.get(&(
                            self.ids[own].clone(),
                            self.ids[other].clone(),
                            ci,
                        ))?;
                        Some(Some((now - t).max(0.0)))
                    };
                    let (Some(cleared_a), Some(cleared_b)) =
                        (cleared(i, j, da + za[1]), cleared(j, i, db + zb[1]))
                    else {
                        continue;
                    };
                    if cleared_a.is_some() && cleared_b.is_some() {
                        continue;
                    }
                    for (k, d, z) in [(x, da, za), (y, db, zb)] {
                        if d + z[1] > 0.0 {
                            clear[k] = clear[k].max(d + z[1]);
                            first_zone[k] =
                                Some(first_zone[k].map_or(d - z[0], |f: f64| f.min(d - z[0])));
                        }
                    }
                    conflicts.push(Conflict {
                        a: self.ids[i].clone(),
                        b: self.ids[j].clone(),
                        kind: pc.kind,
                        point: [pc.point.x, pc.point.y],
                        dist_a: da,
                        dist_b: db,
                        eta_a: lim.free_flow_time(da, vi),
                        eta_b: lim.free_flow_time(db, vj),
                        zone_a: za,
                        zone_b: zb,
                        cleared_a,
                        cleared_b,
                    });
                }
                for sec in &geom.follow {
                    // Section bounds on the paths of x and y.
                    let (xs, xe, ys, ye) = if swap {
                        (sec.b_start, sec.b_end, sec.a_start, sec.a_end)
                    } else {
                        (sec.a_start, sec.a_end, sec.b_start, sec.b_end)
                    };
                    let tol = self.opts.sample_step;
                    // The follower is on the section; the leader may already be up to one
                    // vehicle length past its end (its body is still in the way).
                    let on = |s: f64, lo: f64, hi: f64, ahead: bool| {
                        s >= lo - tol && s <= hi + if ahead { lim.length } else { 0.0 }
                    };
                    // Offset of x mapped onto y's path, minus y.
                    let gap = (ys + (si - xs)) - sj;
                    if !(on(si, xs, xe, gap >= 0.0) && on(sj, ys, ye, gap < 0.0)) {
                        continue;
                    }
                    let (lead, foll, g, ahead) = if gap >= 0.0 {
                        (x, y, gap, xe + lim.length - si)
                    } else {
                        (y, x, -gap, ye + lim.length - sj)
                    };
                    if best_leader[foll].is_none_or(|(bg, _, _)| g < bg) {
                        best_leader[foll] = Some((g, lead, ahead));
                    }
                }
            }
        }
        let leader_follower = best_leader
            .iter()
            .enumerate()
            .filter_map(|(f, b)| {
                b.map(|(gap, l, ahead)| LeaderFollower {
                    leader: self.ids[at[l].0].clone(),
                    follower: self.ids[at[f].0].clone(),
                    gap,
                    shared_ahead: ahead.max(0.0),
                })
            })
            .collect();
        let vehicles = at
            .iter()
            .enumerate()
            .map(|(k, &(i, s, v))| {
                let route = &self.routes[i];
                let to_stop = route.box_entry.map(|b| b - s);
                let box_clear = route.box_exit.map_or(0.0, |b| b - s).max(0.0);
                let arrive = to_stop
                    .filter(|d| *d > 0.0)
                    .or(first_zone[k])
                    .unwrap_or(0.0);
                let p = route.path.point_at(s);
                VehicleInfo {
                    id: self.ids[i].clone(),
                    position: [p.x, p.y],
                    speed: v,
                    to_stop_line: to_stop,
                    clear_distance: clear[k].max(box_clear),
                    eta: lim.free_flow_time(arrive, v),
                }
            })
            .collect();
        Ok(Situation {
            vehicles,
            conflicts,
            leader_follower,
            zone_radius: r,
        })
    }
}

/// Remembers when each vehicle left each conflict zone, from successive observations
/// of its progress (time is the caller's, in seconds). Exit times are interpolated
/// linearly between observations.
#[derive(Debug, Clone, Default)]
pub struct ExitTracker {
    last: HashMap<String, (f64, f64)>,
    /// `(vehicle, other, conflict index of the pair)` -> exit time.
    exits: HashMap<(String, String, usize), f64>,
}

impl ExitTracker {
    /// An empty tracker.
    pub fn new() -> Self {
        Self::default()
    }

    /// Records the progress observed at time `now`.
    pub fn observe(&mut self, map: &ConflictMap, now: f64, progress: &[Progress]) {
        for p in progress {
            if let Some(&(t0, s0)) = self.last.get(&p.id) {
                for other in &map.ids {
                    if *other == p.id {
                        continue;
                    }
                    for (ci, pc) in map.path_conflicts(&p.id, other).iter().enumerate() {
                        let x = pc.s_a + pc.zone_a[1];
                        if s0 < x && p.s >= x {
                            let t = t0 + (now - t0) * (x - s0) / (p.s - s0);
                            self.exits.insert((p.id.clone(), other.clone(), ci), t);
                        }
                    }
                }
            }
            self.last.insert(p.id.clone(), (now, p.s));
        }
    }
}

/// One-shot analysis: states with their routes.
pub fn analyze(vehicles: &[(VehicleState, Route)], opts: ConflictOptions) -> CoreResult<Situation> {
    let map = ConflictMap::new(
        vehicles
            .iter()
            .map(|(s, r)| (s.id.clone(), r.clone()))
            .collect(),
        opts,
    )?;
    let states: Vec<VehicleState> = vehicles.iter().map(|(s, _)| s.clone()).collect();
    map.situation(&states)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::conflict::ConflictKind;
    use crate::map::{Entry, Intersection, Polyline, Turn};

    fn builtin(entry: u8, turn: Turn) -> Route {
        Intersection::default().route(Entry::new(entry).unwrap(), turn)
    }

    #[test]
    fn same_entry_vehicles_follow() {
        let routes = vec![
            ("lead".to_string(), builtin(0, Turn::Left)),
            ("foll".to_string(), builtin(0, Turn::Right)),
        ];
        let map = ConflictMap::new(routes, ConflictOptions::default()).unwrap();
        let sit = map
            .situation_at(&[
                Progress {
                    id: "foll".into(),
                    s: 30.0,
                    speed: 8.0,
                },
                Progress {
                    id: "lead".into(),
                    s: 50.0,
                    speed: 8.0,
                },
            ])
            .unwrap();
        assert_eq!(sit.leader_follower.len(), 1);
        let lf = &sit.leader_follower[0];
        assert_eq!((lf.leader.as_str(), lf.follower.as_str()), ("lead", "foll"));
        assert!((lf.gap - 20.0).abs() < 0.5);
        assert!(
            lf.shared_ahead > 55.0 && lf.shared_ahead < 60.0,
            "{}",
            lf.shared_ahead
        );
        // Same entry, different turns: they diverge, no conflict point.
        assert!(sit.conflicts.is_empty());
    }

    #[test]
    fn cleared_conflicts_are_dropped_and_distances_shift() {
        let routes = vec![
            ("a".to_string(), builtin(0, Turn::Straight)),
            ("b".to_string(), builtin(1, Turn::Straight)),
        ];
        let map = ConflictMap::new(routes, ConflictOptions::default()).unwrap();
        let at = |sa: f64| {
            map.situation_at(&[
                Progress {
                    id: "a".into(),
                    s: sa,
                    speed: 8.0,
                },
                Progress {
                    id: "b".into(),
                    s: 40.0,
                    speed: 8.0,
                },
            ])
            .unwrap()
        };
        let s0 = at(40.0);
        assert_eq!(s0.conflicts.len(), 1);
        let s1 = at(50.0);
        assert!((s0.conflicts[0].dist_a - s1.conflicts[0].dist_a - 10.0).abs() < 1e-9);
        assert!(at(130.0).conflicts.is_empty());
        assert!((s0.vehicles[0].to_stop_line.unwrap() - 60.0).abs() < 1e-9);
    }

    #[test]
    fn polyline_paths_merge_and_follow() {
        // Two roads joining at (0, 0) then sharing the lane along +x.
        let a = Route::from_path(
            Polyline::from_xy(&[[-20.0, -20.0], [0.0, 0.0], [30.0, 0.0]]).unwrap(),
        );
        let b =
            Route::from_path(Polyline::from_xy(&[[-20.0, 20.0], [0.0, 0.0], [30.0, 0.0]]).unwrap());
        let c = Route::from_path(Polyline::from_xy(&[[10.0, 0.0], [30.0, 0.0]]).unwrap());
        let st = |id: &str, x: f64, y: f64| VehicleState::new(id, x, y, 5.0, 0.0);
        let sit = analyze(
            &[
                (st("a", -20.0, -20.0), a),
                (st("b", -20.0, 20.0), b),
                (st("c", 10.0, 0.0), c),
            ],
            ConflictOptions::default(),
        )
        .unwrap();
        let ab: Vec<_> = sit
            .conflicts
            .iter()
            .filter(|c| c.is_pair("a", "b"))
            .collect();
        assert_eq!(ab.len(), 1);
        assert_eq!(ab[0].kind, ConflictKind::Merge);
        assert!(ab[0].point[0].abs() < 1.0 && ab[0].point[1].abs() < 1.0);
        // c starts on the shared lane ahead: no conflict, and nobody follows it yet.
        assert!(sit.conflicts.iter().all(|x| !x.is_pair("a", "c")));
        assert!(sit.leader_follower.is_empty());
    }

    #[test]
    fn tracked_exits_keep_the_conflict_until_both_left() {
        let routes = vec![
            ("a".to_string(), builtin(0, Turn::Straight)),
            ("b".to_string(), builtin(1, Turn::Straight)),
        ];
        let map = ConflictMap::new(routes, ConflictOptions::default()).unwrap();
        let at = |sa: f64| {
            vec![
                Progress {
                    id: "a".into(),
                    s: sa,
                    speed: 8.0,
                },
                Progress {
                    id: "b".into(),
                    s: 40.0,
                    speed: 0.0,
                },
            ]
        };
        let mut tracker = ExitTracker::new();
        tracker.observe(&map, 0.0, &at(100.0));
        tracker.observe(&map, 2.0, &at(120.0));
        let exit = map.path_conflicts("a", "b")[0];
        let sit = map.situation_tracked(&at(120.0), &tracker, 3.0).unwrap();
        assert_eq!(sit.conflicts.len(), 1);
        let left_at = 2.0 * (exit.s_a + exit.zone_a[1] - 100.0) / 20.0;
        assert!((sit.conflicts[0].cleared_a.unwrap() - (3.0 - left_at)).abs() < 1e-9);
        assert!(map.situation_at(&at(120.0)).unwrap().conflicts.is_empty());
    }

    #[test]
    fn situation_rejects_unknown_ids() {
        let map = ConflictMap::new(
            vec![("a".into(), builtin(0, Turn::Left))],
            ConflictOptions::default(),
        )
        .unwrap();
        assert!(matches!(
            map.situation_at(&[Progress {
                id: "z".into(),
                s: 0.0,
                speed: 1.0
            }]),
            Err(CoreError::UnknownId(_))
        ));
        assert!(ConflictMap::new(
            vec![
                ("a".into(), builtin(0, Turn::Left)),
                ("a".into(), builtin(1, Turn::Left))
            ],
            ConflictOptions::default()
        )
        .is_err());
    }
}
