//! The geometry of a pair of vehicle paths, computed once per set of routes: where they
//! cross, where they share a lane, and how long the conflict zone around each point is
//! for vehicles of the configured size.
//!
//! * A **crossing** is a proper intersection of two path segments at an angle of at
//!   least `heading_tolerance`.
//! * A **shared section** is a stretch where the two paths run within
//!   `shared_tolerance` of each other in the same direction. If neither path starts in
//!   it, it is a **merge** (e.g. a shared exit lane) and its start is a conflict point;
//!   otherwise the paths start on the same lane and the vehicles follow each other there.

use serde::{Deserialize, Serialize};

use crate::error::{CoreError, CoreResult};
use crate::footprint::footprints_overlap;
use crate::kinematics::Limits;
use crate::map::{Point, Polyline};

/// Kind of conflict point.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ConflictKind {
    /// Two paths cross.
    Crossing,
    /// Two paths join and go on together (a shared exit lane).
    Merge,
}

/// Options of the conflict analysis.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ConflictOptions {
    /// Spacing of the samples used to find shared sections (m).
    pub sample_step: f64,
    /// Two paths closer than this (m), in the same direction, share a lane.
    pub shared_tolerance: f64,
    /// Paths whose directions differ by less than this (rad) do not cross, they share.
    pub heading_tolerance: f64,
    /// Least radius (m) of the conflict zone around a conflict point. A vehicle occupies
    /// the zone while its centre is within this distance of the point, or its footprint
    /// (`limits.length` x `limits.width`, grown by `clearance`) can overlap the other
    /// vehicle's anywhere on the other path near the point; after a merge point only the
    /// disc counts. The default, (length + width) / 2 of a 5 m x 2 m car, is about what a
    /// right-angle crossing needs; shallower crossings get longer zones.
    pub zone_radius: f64,
    /// Extra room (m) around each footprint when the zones are measured.
    pub clearance: f64,
    /// Limits used for the free-flow arrival-time estimates, and the vehicle size.
    pub limits: Limits,
}

impl Default for ConflictOptions {
    fn default() -> Self {
        Self {
            sample_step: 0.25,
            shared_tolerance: 0.3,
            heading_tolerance: 30f64.to_radians(),
            zone_radius: 3.5,
            clearance: 0.25,
            limits: Limits::default(),
        }
    }
}

impl ConflictOptions {
    /// Rejects non-positive tolerances and bad limits.
    pub fn validate(&self) -> CoreResult<()> {
        for (name, v) in [
            ("sample_step", self.sample_step),
            ("shared_tolerance", self.shared_tolerance),
            ("heading_tolerance", self.heading_tolerance),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(CoreError::Invalid(format!(
                    "conflict option {name} = {v} must be positive"
                )));
            }
        }
        for (name, v) in [
            ("zone_radius", self.zone_radius),
            ("clearance", self.clearance),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(CoreError::Invalid(format!(
                    "conflict option {name} = {v} must be >= 0"
                )));
            }
        }
        self.limits.validate()
    }
}

/// A conflict point between two paths, in arc length along each.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PathConflict {
    /// Crossing or merge.
    pub kind: ConflictKind,
    /// Where it is.
    pub point: Point,
    /// Arc length on the first path.
    pub s_a: f64,
    /// Arc length on the second path.
    pub s_b: f64,
    /// Zone on the first path: arc lengths from its entry to the point and from the
    /// point to its exit (see [`ConflictOptions::zone_radius`]).
    pub zone_a: [f64; 2],
    /// Zone on the second path.
    pub zone_b: [f64; 2],
}

/// Walks from `s` along `path` in direction `dir` (+1 / -1) while `inside(s')` holds and
/// returns the arc length to where it stops (at most `limit`, the path's end included).
fn extent(path: &Polyline, s: f64, dir: f64, limit: f64, inside: impl Fn(f64) -> bool) -> f64 {
    let limit = limit
        .min(if dir < 0.0 { s } else { path.length() - s })
        .max(0.0);
    let step_len = 0.1;
    let mut d = 0.0;
    while d < limit {
        let next = (d + step_len).min(limit);
        if !inside(s + dir * next) {
            let (mut lo, mut hi) = (d, next);
            for _ in 0..30 {
                let m = 0.5 * (lo + hi);
                if inside(s + dir * m) {
                    lo = m;
                } else {
                    hi = m;
                }
            }
            return hi;
        }
        d = next;
    }
    limit
}

/// The zone of a conflict point on path `a`: arc lengths `[before, after]` from the
/// point at `s` over which a vehicle's footprint on `a` overlaps a footprint anywhere on
/// `b` near the point (footprints `limits.length` x `limits.width`, grown by
/// `clearance` on every side; `b` sampled every `sample_step`), and at least the disc of
/// radius `zone_radius`. `after_shared` = the paths go on together after the point (a
/// merge): there the zone ends at the disc's edge.
fn conflict_zone(
    a: &Polyline,
    s: f64,
    b: &Polyline,
    s_b: f64,
    point: Point,
    opts: &ConflictOptions,
    after_shared: bool,
) -> [f64; 2] {
    let (len, width) = (
        opts.limits.length + 2.0 * opts.clearance,
        opts.limits.width + 2.0 * opts.clearance,
    );
    let reach = 25.0;
    let diag = len.hypot(width);
    let n = (2.0 * reach / opts.sample_step).ceil() as usize;
    let on_b: Vec<(Point, f64)> = (0..=n)
        .map(|k| s_b - reach + k as f64 * opts.sample_step)
        .filter(|x| (0.0..=b.length()).contains(x))
        .map(|x| (b.point_at(x), b.heading_at(x)))
        .collect();
    let touches = |x: f64| {
        let (c, h) = (a.point_at(x), a.heading_at(x));
        on_b.iter().any(|&(p, hb)| {
            (p - c).norm() < diag && footprints_overlap([c.x, c.y], h, [p.x, p.y], hb, len, width)
        })
    };
    let disc = |x: f64| (a.point_at(x) - point).norm() < opts.zone_radius;
    let before = extent(a, s, -1.0, reach, touches).max(extent(a, s, -1.0, reach, disc));
    let after = if after_shared {
        extent(a, s, 1.0, reach, disc)
    } else {
        extent(a, s, 1.0, reach, touches).max(extent(a, s, 1.0, reach, disc))
    };
    [before, after]
}

/// A stretch where two paths share a lane: `[a_start, a_end]` on the first path
/// corresponds to `[b_start, b_end]` on the second.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SharedSection {
    /// Start on the first path.
    pub a_start: f64,
    /// End on the first path.
    pub a_end: f64,
    /// Start on the second path.
    pub b_start: f64,
    /// End on the second path.
    pub b_end: f64,
}

/// Everything two paths have in common.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PairGeometry {
    /// Crossings and merges, by arc length on the first path.
    pub conflicts: Vec<PathConflict>,
    /// Shared sections, by arc length on the first path.
    pub shared: Vec<SharedSection>,
    /// Where the paths run closer than a vehicle width in the same direction: a
    /// vehicle ahead there is followed (a wider version of `shared`).
    pub follow: Vec<SharedSection>,
}

fn angle_diff(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(std::f64::consts::TAU);
    d.min(std::f64::consts::TAU - d)
}

fn shared_sections(
    a: &Polyline,
    b: &Polyline,
    opts: &ConflictOptions,
    tolerance: f64,
) -> Vec<SharedSection> {
    let n = (a.length() / opts.sample_step).ceil() as usize;
    // Samples outside b's bounding box (grown by the tolerance) cannot be on b.
    let (lo, hi) = b.points().iter().fold(
        (
            Point::repeat(f64::INFINITY),
            Point::repeat(f64::NEG_INFINITY),
        ),
        |(lo, hi), p| (lo.inf(p), hi.sup(p)),
    );
    let near_box = |p: &Point| {
        p.x >= lo.x - tolerance
            && p.x <= hi.x + tolerance
            && p.y >= lo.y - tolerance
            && p.y <= hi.y + tolerance
    };
    let mut runs: Vec<(f64, f64)> = Vec::new();
    let mut start: Option<f64> = None;
    let mut last = 0.0;
    for i in 0..=n {
        let s = (i as f64 * opts.sample_step).min(a.length());
        let p = a.point_at(s);
        let on = near_box(&p) && {
            let pr = b.project(&p);
            pr.distance <= tolerance
                && angle_diff(pr.heading, a.heading_at(s)) <= opts.heading_tolerance
        };
        match (on, start) {
            (true, None) => start = Some(s),
            (false, Some(s0)) => {
                runs.push((s0, last));
                start = None;
            }
            _ => {}
        }
        last = s;
    }
    if let Some(s0) = start {
        runs.push((s0, last));
    }
    runs.into_iter()
        .filter(|(s0, s1)| s1 - s0 >= opts.sample_step)
        .map(|(s0, s1)| SharedSection {
            a_start: s0,
            a_end: s1,
            b_start: b.project(&a.point_at(s0)).s,
            b_end: b.project(&a.point_at(s1)).s,
        })
        .collect()
}

fn segment_intersection(p: Point, p2: Point, q: Point, q2: Point) -> Option<(f64, f64)> {
    let r = p2 - p;
    let s = q2 - q;
    let denom = r.x * s.y - r.y * s.x;
    if denom.abs() < 1e-12 {
        return None;
    }
    let qp = q - p;
    let t = (qp.x * s.y - qp.y * s.x) / denom;
    let u = (qp.x * r.y - qp.y * r.x) / denom;
    ((0.0..=1.0).contains(&t) && (0.0..=1.0).contains(&u)).then_some((t, u))
}

/// Crossings, merges and shared sections of two paths.
pub fn pair_geometry(a: &Polyline, b: &Polyline, opts: &ConflictOptions) -> PairGeometry {
    let shared = shared_sections(a, b, opts, opts.shared_tolerance);
    let follow = shared_sections(a, b, opts, opts.shared_tolerance.max(opts.limits.width));
    let in_shared = |s: f64| {
        shared
            .iter()
            .any(|sec| s >= sec.a_start - 1.0 && s <= sec.a_end + 1.0)
    };
    let mut conflicts: Vec<PathConflict> = Vec::new();
    for (p, p2, sp) in a.segments() {
        for (q, q2, sq) in b.segments() {
            let Some((t, u)) = segment_intersection(p, p2, q, q2) else {
                continue;
            };
            let ha = (p2 - p).y.atan2((p2 - p).x);
            let hb = (q2 - q).y.atan2((q2 - q).x);
            if angle_diff(ha, hb) < opts.heading_tolerance {
                continue;
            }
            let s_a = sp + t * (p2 - p).norm();
            let s_b = sq + u * (q2 - q).norm();
            let point = p + (p2 - p) * t;
            if in_shared(s_a) || conflicts.iter().any(|c| (c.point - point).norm() < 1.0) {
                continue;
            }
            let zone_a = conflict_zone(a, s_a, b, s_b, point, opts, false);
            let zone_b = conflict_zone(b, s_b, a, s_a, point, opts, false);
            conflicts.push(PathConflict {
                kind: ConflictKind::Crossing,
                point,
                s_a,
                s_b,
                zone_a,
                zone_b,
            });
        }
    }
    let eps = 2.0 * opts.sample_step;
    for sec in &shared {
        if sec.a_start > eps && sec.b_start > eps {
            let point = a.point_at(sec.a_start);
            conflicts.push(PathConflict {
                kind: ConflictKind::Merge,
                point,
                s_a: sec.a_start,
                s_b: sec.b_start,
                zone_a: conflict_zone(a, sec.a_start, b, sec.b_start, point, opts, true),
                zone_b: conflict_zone(b, sec.b_start, a, sec.a_start, point, opts, true),
            });
        }
    }
    conflicts.sort_by(|x, y| x.s_a.total_cmp(&y.s_a));
    PairGeometry {
        conflicts,
        shared,
        follow,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::{Entry, Intersection, Turn};

    fn path(entry: u8, turn: Turn) -> Polyline {
        Intersection::default()
            .route(Entry::new(entry).unwrap(), turn)
            .path
    }

    #[test]
    fn perpendicular_straights_cross_once() {
        let opts = ConflictOptions::default();
        let g = pair_geometry(&path(0, Turn::Straight), &path(1, Turn::Straight), &opts);
        assert_eq!(g.conflicts.len(), 1);
        let c = g.conflicts[0];
        assert_eq!(c.kind, ConflictKind::Crossing);
        // South entry goes north along x = 2, west entry east along y = -2: they cross at
        // (2, -2), 9 m past the south stop line and 13 m past the west one.
        assert!(
            (c.s_a - 109.0).abs() < 1e-6 && (c.s_b - 113.0).abs() < 1e-6,
            "{c:?}"
        );
        assert!((c.point - Point::new(2.0, -2.0)).norm() < 1e-6);
        assert!(g.shared.is_empty());
    }

    #[test]
    fn shared_exit_lane_is_a_merge() {
        // South turning right and north turning left both exit east (o3).
        let opts = ConflictOptions::default();
        let a = path(0, Turn::Right);
        let b = path(2, Turn::Left);
        let g = pair_geometry(&a, &b, &opts);
        let merges: Vec<_> = g
            .conflicts
            .iter()
            .filter(|c| c.kind == ConflictKind::Merge)
            .collect();
        assert_eq!(merges.len(), 1, "{g:?}");
        assert!(
            (merges[0].point - Point::new(11.0, -2.0)).norm() < 3.0,
            "{:?}",
            merges[0].point
        );
        assert_eq!(g.shared.len(), 1);
    }

    #[test]
    fn zones_cover_the_footprints() {
        let opts = ConflictOptions::default();
        // Right angle: (length + width) / 2 plus twice the clearance on both sides.
        let g = pair_geometry(&path(0, Turn::Straight), &path(1, Turn::Straight), &opts);
        for z in [g.conflicts[0].zone_a, g.conflicts[0].zone_b] {
            assert!(
                (z[0] - 4.0).abs() < 0.01 && (z[1] - 4.0).abs() < 0.01,
                "{z:?}"
            );
        }
        // Two left turns cross at about 64 deg: longer zones.
        let g = pair_geometry(&path(1, Turn::Left), &path(2, Turn::Left), &opts);
        assert_eq!(g.conflicts.len(), 1);
        assert!(
            g.conflicts[0].zone_a[0] > 4.2 && g.conflicts[0].zone_a[1] > 4.2,
            "{:?}",
            g.conflicts[0]
        );
        // Before a merge the converging lanes need room; after it only the disc.
        let g = pair_geometry(&path(0, Turn::Right), &path(2, Turn::Left), &opts);
        let m = g
            .conflicts
            .iter()
            .find(|c| c.kind == ConflictKind::Merge)
            .unwrap();
        assert!(
            m.zone_a[0] > 4.0 && (m.zone_a[1] - 3.5).abs() < 0.01,
            "{m:?}"
        );
    }
}
