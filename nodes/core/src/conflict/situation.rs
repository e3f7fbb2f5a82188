//! The [`Situation`]: the serialisable conflict and following information of a set of
//! vehicles at one instant, which the negotiation, the planner and the schedules work on
//! (and which the reasoners receive), and the precedences it forces whatever the
//! negotiation says.

use std::collections::{HashMap, HashSet};

use serde::{Deserialize, Serialize};

use super::geometry::{ConflictKind, ConflictOptions};
use crate::error::{CoreError, CoreResult};

/// One vehicle as the negotiation and the planner see it. Distances are along its own
/// path from its current position.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VehicleInfo {
    /// Vehicle id.
    pub id: String,
    /// Position `[x, y]` (m).
    pub position: [f64; 2],
    /// Speed (m/s).
    pub speed: f64,
    /// Distance to the stop line (m) if the map knows it; negative once past.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub to_stop_line: Option<f64>,
    /// Distance (m) after which the vehicle is clear of every conflict zone it has and
    /// of the box: the end of its delay measurement. 0 if already clear.
    pub clear_distance: f64,
    /// Free-flow arrival time (s) at the stop line, or else at its first conflict zone;
    /// 0 if it has passed both.
    pub eta: f64,
}

/// A conflict point between two vehicles that neither has cleared yet.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Conflict {
    /// First vehicle of the pair (ids ordered as in the input).
    pub a: String,
    /// Second vehicle.
    pub b: String,
    /// Crossing or merge.
    pub kind: ConflictKind,
    /// Location `[x, y]` (m).
    pub point: [f64; 2],
    /// Distance of `a` to the point along its path (m); negative once past it.
    pub dist_a: f64,
    /// Distance of `b` to the point (m).
    pub dist_b: f64,
    /// Free-flow arrival time of `a` at the point (s), 0 once past.
    pub eta_a: f64,
    /// Free-flow arrival time of `b` (s).
    pub eta_b: f64,
    /// `a`'s zone around the point: arc lengths from entering it to the point and from
    /// the point to leaving it, along its path (see [`ConflictOptions::zone_radius`]).
    pub zone_a: [f64; 2],
    /// `b`'s zone.
    pub zone_b: [f64; 2],
    /// Seconds since `a` left the zone, when it has (only with an [`ExitTracker`](super::ExitTracker)).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cleared_a: Option<f64>,
    /// Seconds since `b` left the zone, when it has.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cleared_b: Option<f64>,
}

impl Conflict {
    /// A crossing at the origin with zones of the default radius on both sides and
    /// arrival times at a constant `speed`: for synthetic situations.
    pub fn crossing(a: &str, b: &str, dist_a: f64, dist_b: f64, speed: f64) -> Self {
        let r = ConflictOptions::default().zone_radius;
        let eta = |d: f64| if speed > 0.0 { d.max(0.0) / speed } else { 0.0 };
        Self {
            a: a.to_string(),
            b: b.to_string(),
            kind: ConflictKind::Crossing,
            point: [0.0, 0.0],
            dist_a,
            dist_b,
            eta_a: eta(dist_a),
            eta_b: eta(dist_b),
            zone_a: [r, r],
            zone_b: [r, r],
            cleared_a: None,
            cleared_b: None,
        }
    }

    /// `(distance to zone entry, distance to zone exit)` of `id`, if it is in the pair.
    pub fn zone_of(&self, id: &str) -> Option<(f64, f64)> {
        if self.a == id {
            Some((self.dist_a - self.zone_a[0], self.dist_a + self.zone_a[1]))
        } else if self.b == id {
            Some((self.dist_b - self.zone_b[0], self.dist_b + self.zone_b[1]))
        } else {
            None
        }
    }

    /// `(own distance, other's distance, other id)` from `id`'s side, if it is in the pair.
    pub fn side(&self, id: &str) -> Option<(f64, f64, &str)> {
        if self.a == id {
            Some((self.dist_a, self.dist_b, &self.b))
        } else if self.b == id {
            Some((self.dist_b, self.dist_a, &self.a))
        } else {
            None
        }
    }

    /// Whether the pair is `{x, y}` in either order.
    pub fn is_pair(&self, x: &str, y: &str) -> bool {
        (self.a == x && self.b == y) || (self.a == y && self.b == x)
    }
}

/// `follower` drives behind `leader` on the same lane.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LeaderFollower {
    /// The vehicle ahead.
    pub leader: String,
    /// The vehicle behind.
    pub follower: String,
    /// Centre-to-centre distance along the lane (m).
    pub gap: f64,
    /// How far (m) the leader still drives before it is clear of the follower's path:
    /// to where the paths are a vehicle width apart, plus one vehicle length.
    pub shared_ahead: f64,
}

/// The conflict and following information of a set of vehicles at one instant.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Situation {
    /// The vehicles.
    pub vehicles: Vec<VehicleInfo>,
    /// Conflict points not yet cleared by both vehicles.
    pub conflicts: Vec<Conflict>,
    /// Immediate leader-follower pairs.
    pub leader_follower: Vec<LeaderFollower>,
    /// Half-length of every conflict zone (m), see [`ConflictOptions::zone_radius`].
    pub zone_radius: f64,
}

impl Situation {
    /// The vehicle with `id`.
    pub fn vehicle(&self, id: &str) -> Option<&VehicleInfo> {
        self.vehicles.iter().find(|v| v.id == id)
    }

    /// The vehicle ids in input order.
    pub fn ids(&self) -> Vec<String> {
        self.vehicles.iter().map(|v| v.id.clone()).collect()
    }

    /// The same situation restricted to `ids` (conflicts and pairs among them only).
    pub fn restrict(&self, ids: &[String]) -> Self {
        let keep: HashSet<&str> = ids.iter().map(String::as_str).collect();
        Self {
            vehicles: self
                .vehicles
                .iter()
                .filter(|v| keep.contains(v.id.as_str()))
                .cloned()
                .collect(),
            conflicts: self
                .conflicts
                .iter()
                .filter(|c| keep.contains(c.a.as_str()) && keep.contains(c.b.as_str()))
                .cloned()
                .collect(),
            leader_follower: self
                .leader_follower
                .iter()
                .filter(|p| keep.contains(p.leader.as_str()) && keep.contains(p.follower.as_str()))
                .cloned()
                .collect(),
            zone_radius: self.zone_radius,
        }
    }

    /// The distinct conflicting pairs `(a, b)`, in first-appearance order.
    pub fn conflicting_pairs(&self) -> Vec<(String, String)> {
        let mut seen = HashSet::new();
        self.conflicts
            .iter()
            .filter(|c| seen.insert(pair_key(&c.a, &c.b)))
            .map(|c| (c.a.clone(), c.b.clone()))
            .collect()
    }

    /// Checks that every id is known and unique and every number finite.
    pub fn validate(&self) -> CoreResult<()> {
        let mut seen = HashSet::new();
        for v in &self.vehicles {
            if v.id.is_empty() {
                return Err(CoreError::EmptyId);
            }
            if !seen.insert(v.id.as_str()) {
                return Err(CoreError::DuplicateId(v.id.clone()));
            }
            let nums = [
                ("speed", v.speed),
                ("clear_distance", v.clear_distance),
                ("eta", v.eta),
            ];
            for (field, value) in nums {
                if !value.is_finite() {
                    return Err(CoreError::NonFinite {
                        id: v.id.clone(),
                        field,
                        value,
                    });
                }
            }
        }
        let known = |id: &str| {
            if seen.contains(id) {
                Ok(())
            } else {
                Err(CoreError::UnknownId(id.to_string()))
            }
        };
        for c in &self.conflicts {
            known(&c.a)?;
            known(&c.b)?;
            if c.a == c.b {
                return Err(CoreError::Invalid(format!(
                    "conflict of vehicle {:?} with itself",
                    c.a
                )));
            }
            for (field, value) in [("dist_a", c.dist_a), ("dist_b", c.dist_b)] {
                if !value.is_finite() {
                    return Err(CoreError::NonFinite {
                        id: c.a.clone(),
                        field,
                        value,
                    });
                }
            }
        }
        for p in &self.leader_follower {
            known(&p.leader)?;
            known(&p.follower)?;
        }
        if !(self.zone_radius.is_finite() && self.zone_radius >= 0.0) {
            return Err(CoreError::Invalid(format!(
                "zone_radius = {} must be >= 0",
                self.zone_radius
            )));
        }
        Ok(())
    }
}

/// Distance (m) within which a vehicle counts as at a zone's edge, not inside it
/// (rounding only: the planner stops waiting vehicles
/// [`PlannerOptions::edge_allowance`](crate::planner::PlannerOptions::edge_allowance)
/// before the edge).
pub const EDGE_TOLERANCE: f64 = 1e-6;

/// Why one vehicle must pass before another whatever the negotiation says.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PrecedenceReason {
    /// The first is the leader of the second on the same lane.
    Leader,
    /// The first is already in (or past) the shared zone, or can no longer stop before
    /// it, and the second is not.
    Committed,
}

/// A precedence fixed by the physical situation.
#[derive(Debug, Clone, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Precedence {
    /// Passes first.
    pub first: String,
    /// Passes second.
    pub second: String,
    /// Why.
    pub reason: PrecedenceReason,
}

impl Situation {
    /// The precedences that no order may contradict: every leader before its follower,
    /// and at each conflict point a vehicle that holds the zone before the other. A
    /// vehicle holds a zone when it is in or past it, or cannot stop before it braking
    /// at `brake_max`; if both can no longer stop, the one already inside holds it.
    pub fn forced_precedence(&self, brake_max: f64) -> Vec<Precedence> {
        let speed: HashMap<&str, f64> = self
            .vehicles
            .iter()
            .map(|v| (v.id.as_str(), v.speed))
            .collect();
        // `d` = distance to the zone entry.
        let committed = |d: f64, v: f64| d < v * v / (2.0 * brake_max) - EDGE_TOLERANCE;
        let mut out: Vec<Precedence> = self
            .leader_follower
            .iter()
            .map(|lf| Precedence {
                first: lf.leader.clone(),
                second: lf.follower.clone(),
                reason: PrecedenceReason::Leader,
            })
            .collect();
        for c in &self.conflicts {
            let (va, vb) = (
                speed.get(c.a.as_str()).copied().unwrap_or(0.0),
                speed.get(c.b.as_str()).copied().unwrap_or(0.0),
            );
            let (ea, eb) = (c.dist_a - c.zone_a[0], c.dist_b - c.zone_b[0]);
            let (ca, cb) = (committed(ea, va), committed(eb, vb));
            let (ia, ib) = (ea < -EDGE_TOLERANCE, eb < -EDGE_TOLERANCE);
            let pair = if ca && (!cb || (ia && !ib)) {
                Some((&c.a, &c.b))
            } else if cb && (!ca || (ib && !ia)) {
                Some((&c.b, &c.a))
            } else {
                None
            };
            if let Some((f, s)) = pair {
                let p = Precedence {
                    first: f.clone(),
                    second: s.clone(),
                    reason: PrecedenceReason::Committed,
                };
                if !out
                    .iter()
                    .any(|q| q.first == p.first && q.second == p.second)
                {
                    out.push(p);
                }
            }
        }
        out
    }
}

/// An unordered pair key.
pub(crate) fn pair_key(a: &str, b: &str) -> (String, String) {
    if a <= b {
        (a.to_string(), b.to_string())
    } else {
        (b.to_string(), a.to_string())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn forced_precedence_of_zone_holders() {
        let mut sit = Situation {
            vehicles: vec![
                VehicleInfo {
                    id: "a".into(),
                    position: [0.0; 2],
                    speed: 8.0,
                    to_stop_line: None,
                    clear_distance: 20.0,
                    eta: 0.0,
                },
                VehicleInfo {
                    id: "b".into(),
                    position: [0.0; 2],
                    speed: 8.0,
                    to_stop_line: None,
                    clear_distance: 50.0,
                    eta: 0.0,
                },
            ],
            conflicts: vec![Conflict::crossing("a", "b", 6.0, 40.0, 8.0)],
            leader_follower: vec![],
            zone_radius: 3.5,
        };
        // a is 2.5 m from the zone at 8 m/s: it cannot stop at 6 m/s^2 (5.3 m).
        let f = sit.forced_precedence(6.0);
        assert_eq!(
            f,
            vec![Precedence {
                first: "a".into(),
                second: "b".into(),
                reason: PrecedenceReason::Committed
            }]
        );
        sit.conflicts[0].dist_a = 30.0;
        assert!(sit.forced_precedence(6.0).is_empty());
    }
}
