//! From the bridge's episode summary (`v2x-bridge --out episode.json`) to the metrics of
//! an [`EpisodeRecord`]: collision, cleared vehicles, PET of every conflicting pair at
//! every conflict zone, mean speed and delay.
//!
//! Conflict zones come from the core's [`ConflictMap`] built over the routes the bridge
//! published, so PET is measured on exactly the zones the planner keeps apart: the time
//! from the first vehicle leaving a zone (arc length past its exit) to the second
//! entering it.

use serde::Deserialize;
use thiserror::Error;
use v2x_core::conflict::{ConflictMap, ConflictOptions};
use v2x_core::kinematics::Limits;
use v2x_core::map::{Polyline, Route};
use v2x_core::metrics::zone_pet;

use crate::record::PairPet;
use crate::timing::Timing;

/// The bridge's summary could not be used.
#[derive(Debug, Error)]
pub enum EvaluateError {
    /// Not JSON, or not the summary's shape.
    #[error("episode summary is not valid JSON: {0}")]
    Json(#[from] serde_json::Error),
    /// A route polyline or the conflict map was rejected by the core.
    #[error("episode summary: {0}")]
    Core(#[from] v2x_core::CoreError),
    /// A vehicle names a route the summary does not list.
    #[error("episode summary: vehicle {vehicle} drives unknown route {route}")]
    UnknownRoute {
        /// The vehicle.
        vehicle: String,
        /// The route id it names, absent from `routes`.
        route: String,
    },
}

/// The parts of the bridge's summary that the metrics need.
#[derive(Debug, Deserialize)]
pub struct BridgeSummary {
    /// Policy steps simulated.
    pub steps: u64,
    /// Simulated time at the end (s).
    pub sim_time: f64,
    /// Why the episode ended (e.g. `max_steps`, or the environment's reason).
    pub end_reason: String,
    /// Vehicles that left the intersection box.
    pub cleared: Vec<String>,
    /// Vehicles that crashed: any one makes the episode a collision.
    pub crashed: Vec<String>,
    /// Every vehicle's record.
    pub vehicles: Vec<VehicleRecord>,
    /// The routes the bridge published, for the conflict zones.
    pub routes: Vec<RoutePolyline>,
    /// The bridge's counters (empty for older bridges).
    #[serde(default)]
    pub bridge: BridgeBlock,
}

/// The bridge's own counters.
#[derive(Debug, Default, Deserialize)]
pub struct BridgeBlock {
    /// Deadlines and fail-safe (absent from bridges before real time counted them).
    pub timing: Option<Timing>,
}

/// One vehicle of the summary.
#[derive(Debug, Deserialize)]
pub struct VehicleRecord {
    /// Vehicle id.
    pub id: String,
    /// Id of its route in [`BridgeSummary::routes`].
    pub route_id: String,
    /// Speed at spawn (m/s): where free flow starts.
    pub v0: f64,
    /// When it left the box (s); `None` if it never did (no delay is counted).
    pub cleared_t: Option<f64>,
    /// Its samples.
    pub trajectory: Track,
}

/// Samples every policy step: time, position and arc length along the route.
#[derive(Debug, Deserialize)]
pub struct Track {
    /// Time (s).
    pub t: Vec<f64>,
    /// x (m).
    pub x: Vec<f64>,
    /// y (m).
    pub y: Vec<f64>,
    /// Arc length along the route (m): what the zones are measured in.
    pub s: Vec<f64>,
}

/// A route as the bridge published it.
#[derive(Debug, Deserialize)]
pub struct RoutePolyline {
    /// Route id.
    pub id: String,
    /// x of the polyline points (m).
    pub xs: Vec<f64>,
    /// y of the polyline points (m).
    pub ys: Vec<f64>,
    /// Arc length of the stop line, where the box starts (m).
    pub stop_line_s: f64,
    /// Arc length where the route leaves the box (m).
    pub box_exit_s: f64,
}

/// The metrics of one episode.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeMetrics {
    /// Whether any vehicle crashed.
    pub collision: bool,
    /// The vehicles that crashed.
    pub crashed: Vec<String>,
    /// The vehicles that left the box.
    pub cleared: Vec<String>,
    /// PET of every pair at every conflict zone both entered.
    pub pets: Vec<PairPet>,
    /// The least PET (s); `None` without any pair.
    pub min_pet: Option<f64>,
    /// Mean over vehicles of driven distance / time (m/s).
    pub mean_speed: Option<f64>,
    /// Mean over cleared vehicles of travel time minus free-flow time (s).
    pub mean_delay: Option<f64>,
    /// Simulated time (s).
    pub sim_s: f64,
    /// Why the episode ended.
    pub end_reason: String,
    /// Policy steps simulated.
    pub steps: u64,
    /// Deadline and fail-safe counters, when the bridge reported them.
    pub timing: Option<Timing>,
}

/// Parses the summary and computes the metrics. `limits` define free flow (the
/// planner's: full acceleration to the speed limit).
pub fn evaluate(summary_json: &str, limits: &Limits) -> Result<EpisodeMetrics, EvaluateError> {
    let summary: BridgeSummary = serde_json::from_str(summary_json)?;
    let routes = summary
        .routes
        .iter()
        .map(|r| {
            let points: Vec<[f64; 2]> = r.xs.iter().zip(&r.ys).map(|(&x, &y)| [x, y]).collect();
            let mut route = Route::from_path(Polyline::from_xy(&points)?);
            route.box_entry = Some(r.stop_line_s);
            route.box_exit = Some(r.box_exit_s);
            Ok((r.id.clone(), route))
        })
        .collect::<Result<Vec<_>, v2x_core::CoreError>>()?;
    let map = ConflictMap::new(routes, ConflictOptions::default())?;
    for v in &summary.vehicles {
        if map.route(&v.route_id).is_none() {
            return Err(EvaluateError::UnknownRoute {
                vehicle: v.id.clone(),
                route: v.route_id.clone(),
            });
        }
    }
    let track = |v: &VehicleRecord| -> Vec<(f64, f64)> {
        v.trajectory
            .t
            .iter()
            .copied()
            .zip(v.trajectory.s.iter().copied())
            .collect()
    };

    let mut pets = Vec::new();
    for (i, a) in summary.vehicles.iter().enumerate() {
        for b in &summary.vehicles[i + 1..] {
            let (ta, tb) = (track(a), track(b));
            for c in map.path_conflicts(&a.route_id, &b.route_id) {
                let zone_a = [c.s_a - c.zone_a[0], c.s_a + c.zone_a[1]];
                let zone_b = [c.s_b - c.zone_b[0], c.s_b + c.zone_b[1]];
                if let Some(p) = zone_pet(&ta, zone_a, &tb, zone_b) {
                    let (first, second) = if p.a_first { (a, b) } else { (b, a) };
                    pets.push(PairPet {
                        first: first.id.clone(),
                        second: second.id.clone(),
                        pet: p.pet,
                    });
                }
            }
        }
    }
    let min_pet = pets.iter().map(|p| p.pet).reduce(f64::min);

    let speeds: Vec<f64> = summary
        .vehicles
        .iter()
        .filter_map(|v| {
            let t = &v.trajectory;
            let (n, dt) = (t.t.len(), t.t.last()? - t.t.first()?);
            let distance: f64 = (1..n)
                .map(|k| (t.x[k] - t.x[k - 1]).hypot(t.y[k] - t.y[k - 1]))
                .sum();
            (dt > 0.0).then(|| distance / dt)
        })
        .collect();
    let delays: Vec<f64> = summary
        .vehicles
        .iter()
        .filter_map(|v| {
            let cleared = v.cleared_t?;
            let t = &v.trajectory;
            let distance = t.s.last()? - t.s.first()?;
            Some(cleared - t.t.first()? - limits.free_flow_time(distance, v.v0))
        })
        .collect();
    let mean = |v: &[f64]| (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64);
    Ok(EpisodeMetrics {
        collision: !summary.crashed.is_empty(),
        crashed: summary.crashed,
        cleared: summary.cleared,
        pets,
        min_pet,
        mean_speed: mean(&speeds),
        mean_delay: mean(&delays),
        sim_s: summary.sim_time,
        end_reason: summary.end_reason,
        steps: summary.steps,
        timing: summary.bridge.timing,
    })
}
