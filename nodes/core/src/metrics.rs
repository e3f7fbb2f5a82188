//! Experiment metrics from recorded trajectories: post-encroachment time (PET) of every
//! conflicting pair, average speed, delay against free flow, footprint overlap (a
//! collision check for simulators without one). Negotiation counts (rounds, reasoner
//! calls) are summed by [`NegotiationStats`].

use serde::{Deserialize, Serialize};

use crate::conflict::EDGE_TOLERANCE;
use crate::error::{CoreError, CoreResult};
use crate::negotiation::{InterOutcome, IntraOutcome};

/// The collision check of recorded trajectories (it lives in [`crate::footprint`], which
/// the conflict zones share).
pub use crate::footprint::footprints_overlap;

/// One sample of a trajectory: time (s) and position (m).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Sample {
    /// Time (s).
    pub t: f64,
    /// x (m).
    pub x: f64,
    /// y (m).
    pub y: f64,
}

/// A vehicle's recorded trajectory, samples in increasing time.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Trajectory {
    /// Vehicle id.
    pub id: String,
    /// Samples.
    pub samples: Vec<Sample>,
}

impl Trajectory {
    /// Rejects non-finite samples and non-increasing times.
    pub fn validate(&self) -> CoreResult<()> {
        for w in self.samples.windows(2) {
            if w[1].t.is_nan() || w[1].t <= w[0].t {
                return Err(CoreError::Invalid(format!(
                    "trajectory {:?}: times must increase",
                    self.id
                )));
            }
        }
        for s in &self.samples {
            for (field, value) in [("t", s.t), ("x", s.x), ("y", s.y)] {
                if !value.is_finite() {
                    return Err(CoreError::NonFinite {
                        id: self.id.clone(),
                        field,
                        value,
                    });
                }
            }
        }
        Ok(())
    }

    /// Driven distance (m).
    pub fn distance(&self) -> f64 {
        self.samples
            .windows(2)
            .map(|w| (w[1].x - w[0].x).hypot(w[1].y - w[0].y))
            .sum()
    }

    /// Average speed (m/s): driven distance over elapsed time; `None` for fewer than two samples.
    pub fn mean_speed(&self) -> Option<f64> {
        let (first, last) = (self.samples.first()?, self.samples.last()?);
        (last.t > first.t).then(|| self.distance() / (last.t - first.t))
    }
}

/// When a trajectory first occupies a zone: the disc of `radius` around `point`.
/// `exit` is `None` if it is still inside at the end.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Occupancy {
    /// Entry time (s).
    pub enter: f64,
    /// Exit time (s).
    pub exit: Option<f64>,
}

/// The parameter interval `[u0, u1]` within `[0, 1]` where the segment `p -> q` is
/// inside the disc `|x - c| < r`, if any.
fn inside_interval(p: [f64; 2], q: [f64; 2], c: [f64; 2], r: f64) -> Option<(f64, f64)> {
    let (dx, dy) = (q[0] - p[0], q[1] - p[1]);
    let (fx, fy) = (p[0] - c[0], p[1] - c[1]);
    let a = dx * dx + dy * dy;
    let cc = fx * fx + fy * fy - r * r;
    if a == 0.0 {
        return (cc < 0.0).then_some((0.0, 1.0));
    }
    let b = 2.0 * (fx * dx + fy * dy);
    let disc = b * b - 4.0 * a * cc;
    if disc <= 0.0 {
        return None;
    }
    let (u0, u1) = (
        (-b - disc.sqrt()) / (2.0 * a),
        (-b + disc.sqrt()) / (2.0 * a),
    );
    let (u0, u1) = (u0.max(0.0), u1.min(1.0));
    (u0 < u1).then_some((u0, u1))
}

/// The first occupancy of the zone, positions interpolated linearly between samples.
/// A vehicle waiting at the zone's edge (within [`EDGE_TOLERANCE`]) is not inside.
pub fn occupancy(samples: &[Sample], point: [f64; 2], radius: f64) -> Option<Occupancy> {
    let radius = radius - EDGE_TOLERANCE;
    let mut enter: Option<f64> = None;
    for w in samples.windows(2) {
        let lerp = |u: f64| w[0].t + u * (w[1].t - w[0].t);
        let Some((u0, u1)) = inside_interval([w[0].x, w[0].y], [w[1].x, w[1].y], point, radius)
        else {
            if let Some(t) = enter {
                // Left exactly at the previous sample.
                return Some(Occupancy {
                    enter: t,
                    exit: Some(w[0].t),
                });
            }
            continue;
        };
        let t_in = *enter.get_or_insert(lerp(u0));
        if u1 < 1.0 {
            return Some(Occupancy {
                enter: t_in,
                exit: Some(lerp(u1)),
            });
        }
    }
    if enter.is_none() && samples.len() == 1 {
        let s = samples[0];
        if (s.x - point[0]).hypot(s.y - point[1]) < radius {
            enter = Some(s.t);
        }
    }
    enter.map(|t| Occupancy {
        enter: t,
        exit: None,
    })
}

/// PET of one pair at one point: the time from the first vehicle leaving the zone to the
/// second entering it; negative when both occupy it at once.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PairPet {
    /// The vehicle that entered first.
    pub first: String,
    /// The other one.
    pub second: String,
    /// Conflict point `[x, y]`.
    pub point: [f64; 2],
    /// PET (s).
    pub pet: f64,
}

/// PET at `point` (zone radius `radius`) between two trajectories; `None` unless both
/// entered the zone and the first one also left it or the second entered while it was
/// inside.
pub fn pet(a: &Trajectory, b: &Trajectory, point: [f64; 2], radius: f64) -> Option<PairPet> {
    let (oa, ob) = (
        occupancy(&a.samples, point, radius)?,
        occupancy(&b.samples, point, radius)?,
    );
    let (first, second, of, os) = if oa.enter <= ob.enter {
        (a, b, oa, ob)
    } else {
        (b, a, ob, oa)
    };
    let pet = match of.exit {
        Some(x) => os.enter - x,
        // Still inside when the recording ends, and the second one came in meanwhile.
        None => os.enter - first.samples.last().map_or(os.enter, |s| s.t.max(os.enter)),
    };
    Some(PairPet {
        first: first.id.clone(),
        second: second.id.clone(),
        point,
        pet,
    })
}

/// Delay (s): travel time minus free-flow travel time.
pub fn delay(travel_time: f64, free_flow_time: f64) -> f64 {
    travel_time - free_flow_time
}

/// Negotiation counts of one decision: rounds per group, inter-group rounds, totals.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct NegotiationStats {
    /// Rounds of each group's intra-group negotiation, by group.
    pub intra_rounds: Vec<u32>,
    /// Rounds of the inter-group negotiation (0 if none).
    pub inter_rounds: u32,
    /// All rounds.
    pub total_rounds: u32,
    /// Reasoner calls.
    pub reasoner_calls: u32,
    /// Negotiations that ended in the fallback order.
    pub fallbacks: u32,
}

impl NegotiationStats {
    /// Sums the outcomes.
    pub fn from_outcomes(intra: &[IntraOutcome], inter: Option<&InterOutcome>) -> Self {
        let intra_rounds: Vec<u32> = intra.iter().map(|o| o.rounds).collect();
        let inter_rounds = inter.map_or(0, |o| o.rounds);
        Self {
            total_rounds: intra_rounds.iter().sum::<u32>() + inter_rounds,
            reasoner_calls: intra.iter().map(|o| o.reasoner_calls).sum::<u32>()
                + inter.map_or(0, |o| o.reasoner_calls),
            fallbacks: intra.iter().filter(|o| o.fallback).count() as u32
                + u32::from(inter.is_some_and(|o| o.fallback)),
            intra_rounds,
            inter_rounds,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn line(id: &str, x0: f64, y0: f64, vx: f64, vy: f64, t0: f64) -> Trajectory {
        Trajectory {
            id: id.into(),
            samples: (0..=100)
                .map(|i| {
                    let t = i as f64 * 0.1;
                    Sample {
                        t: t0 + t,
                        x: x0 + vx * t,
                        y: y0 + vy * t,
                    }
                })
                .collect(),
        }
    }

    #[test]
    fn occupancy_of_a_straight_pass() {
        // 1 m/s through a disc of radius 2 centred 5 m ahead: inside from t=3 to t=7.
        let a = line("a", 0.0, 0.0, 1.0, 0.0, 0.0);
        let o = occupancy(&a.samples, [5.0, 0.0], 2.0).unwrap();
        assert!((o.enter - 3.0).abs() < 1e-5 && (o.exit.unwrap() - 7.0).abs() < 1e-5);
        assert!(occupancy(&a.samples, [5.0, 10.0], 2.0).is_none());
        // A coarse trajectory skipping over the disc is still seen.
        let coarse = Trajectory {
            id: "c".into(),
            samples: vec![
                Sample {
                    t: 0.0,
                    x: 0.0,
                    y: 0.0,
                },
                Sample {
                    t: 1.0,
                    x: 10.0,
                    y: 0.0,
                },
            ],
        };
        let o = occupancy(&coarse.samples, [5.0, 0.0], 2.0).unwrap();
        assert!((o.enter - 0.3).abs() < 1e-5 && (o.exit.unwrap() - 0.7).abs() < 1e-5);
    }

    #[test]
    fn pet_of_crossing_vehicles() {
        // a passes (5, 0) inside [3, 7]; b, 4 s later, enters at 7 + 1 = 8 -> PET 1.
        let a = line("a", 0.0, 0.0, 1.0, 0.0, 0.0);
        let b = line("b", 5.0, -5.0, 0.0, 1.0, 5.0);
        let p = pet(&a, &b, [5.0, 0.0], 2.0).unwrap();
        assert_eq!((p.first.as_str(), p.second.as_str()), ("a", "b"));
        assert!((p.pet - 1.0).abs() < 1e-5);
        // Simultaneous: negative.
        let c = line("c", 5.0, -5.0, 0.0, 1.0, 0.0);
        assert!(pet(&a, &c, [5.0, 0.0], 2.0).unwrap().pet < 0.0);
    }

    #[test]
    fn speed_delay_and_validation() {
        let a = line("a", 0.0, 0.0, 3.0, 4.0, 0.0);
        assert!((a.mean_speed().unwrap() - 5.0).abs() < 1e-5);
        assert_eq!(delay(12.0, 10.0), 2.0);
        let bad = Trajectory {
            id: "x".into(),
            samples: vec![
                Sample {
                    t: 1.0,
                    x: 0.0,
                    y: 0.0,
                },
                Sample {
                    t: 0.5,
                    x: 0.0,
                    y: 0.0,
                },
            ],
        };
        assert!(bad.validate().is_err());
    }
}

/// When a vehicle occupies a zone given by arc lengths along its route: the first time
/// its arc length reaches `enter` and the first time it passes `exit`, interpolated
/// linearly between samples `(t, s)`. `None` if it never reaches `enter`; the exit is
/// `None` if it is still inside at the last sample.
pub fn zone_interval(track: &[(f64, f64)], enter: f64, exit: f64) -> Option<(f64, Option<f64>)> {
    let crossing = |level: f64| -> Option<f64> {
        let first = track.first()?;
        if first.1 >= level {
            return Some(first.0);
        }
        track.windows(2).find(|w| w[1].1 >= level).map(|w| {
            let (t0, s0, t1, s1) = (w[0].0, w[0].1, w[1].0, w[1].1);
            t0 + (t1 - t0) * (level - s0) / (s1 - s0)
        })
    };
    let entry = crossing(enter)?;
    Some((entry, crossing(exit)))
}

/// PET at one conflict zone, from arc-length tracks `(t, s)` of two vehicles and each
/// one's zone `[enter, exit]` in its own arc length.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ZonePet {
    /// Whether vehicle `a` entered the zone first.
    pub a_first: bool,
    /// Time from the first vehicle leaving the zone to the second entering it (s);
    /// negative when both were inside at once.
    pub pet: f64,
}

/// [`ZonePet`] of two tracks; `None` unless both entered the zone. A first vehicle that
/// never leaves counts as leaving at its last sample, so an overlap stays negative.
pub fn zone_pet(
    a: &[(f64, f64)],
    zone_a: [f64; 2],
    b: &[(f64, f64)],
    zone_b: [f64; 2],
) -> Option<ZonePet> {
    let (a_in, a_out) = zone_interval(a, zone_a[0], zone_a[1])?;
    let (b_in, b_out) = zone_interval(b, zone_b[0], zone_b[1])?;
    let last = |track: &[(f64, f64)]| track.last().map_or(f64::INFINITY, |p| p.0);
    let a_first = a_in <= b_in;
    let pet = if a_first {
        b_in - a_out.unwrap_or(last(a))
    } else {
        a_in - b_out.unwrap_or(last(b))
    };
    Some(ZonePet { a_first, pet })
}

#[cfg(test)]
mod zone_tests {
    use super::*;

    #[test]
    fn zone_pet_by_hand() {
        // a at 10 m/s from s = 0: zone [20, 30] -> inside from t = 2 to t = 3.
        let a: Vec<(f64, f64)> = (0..=60).map(|k| (0.1 * k as f64, k as f64)).collect();
        // b at 5 m/s from s = 0: zone [20, 24] -> enters at t = 4 (after a left at 3).
        let b: Vec<(f64, f64)> = (0..=60).map(|k| (0.1 * k as f64, 0.5 * k as f64)).collect();
        let p = zone_pet(&a, [20.0, 30.0], &b, [20.0, 24.0]).unwrap();
        assert!(p.a_first);
        assert!((p.pet - 1.0).abs() < 1e-9, "{p:?}");
        let q = zone_pet(&b, [20.0, 24.0], &a, [20.0, 30.0]).unwrap();
        assert!(!q.a_first && (q.pet - 1.0).abs() < 1e-9);
        // Overlap: b's zone starts at 12 m (t = 2.4) while a is inside [2, 3].
        assert!(zone_pet(&a, [20.0, 30.0], &b, [12.0, 20.0]).unwrap().pet < 0.0);
        // b never reaches the zone.
        assert_eq!(zone_pet(&a, [20.0, 30.0], &b, [50.0, 60.0]), None);
        assert_eq!(zone_interval(&a, 55.0, 70.0), Some((5.5, None)));
    }
}
