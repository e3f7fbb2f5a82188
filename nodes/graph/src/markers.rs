//! `/v2x/markers`: one step of the scene as a `visualization_msgs/MarkerArray` in the
//! `map` frame, for Foxglove and RViz. Built from validated types only (a [`Frame`] of
//! the states, the [`Division`] in force, the orders), so it is unit-tested without DDS.
//!
//! The array starts with a `DELETEALL`, so vehicles that left do not linger, then holds
//! (namespace: what):
//! - `lanes`: one `LINE_STRIP` per route of the map, grey ([`simplify`]d);
//! - `vehicles`: one `CUBE` per vehicle (its length, width and heading), coloured by its
//!   group ([`group_color`]), grey when in no group, dark red when crashed;
//! - `labels`: one `TEXT_VIEW_FACING` per vehicle, `"<id> #<rank>"` with its rank in the
//!   RSU's global order, or `"<id> g<group>#<rank>"` in its group's order when no global
//!   order covers it (IGN, IVD), or just `"<id>"`;
//! - `conflicts`: one `SPHERE_LIST` of the conflict points between the division's
//!   vehicles that are not cleared by both;
//! - `order`: one `TEXT_VIEW_FACING` above the intersection with the division and the
//!   RSU's global order (`"division 3 | RSU: a > b > c"`).

use std::collections::HashMap;

use v2x_msgs::builtin_interfaces::Duration;
use v2x_msgs::geometry_msgs::{Point, Pose, Quaternion, Vector3};
use v2x_msgs::std_msgs::ColorRGBA;
use v2x_msgs::visualization_msgs::{Marker, MarkerArray};

use crate::convert::{header, Division, OrderIn, OrderSource, MAP_FRAME};
use crate::world::Frame;

/// Height of a vehicle box [m].
const BOX_HEIGHT: f64 = 1.5;
/// Height of the label text [m], and how far above the ground it floats.
const LABEL_SIZE: f64 = 2.0;
const LABEL_Z: f64 = 3.5;
/// Where the order text floats: above the intersection centre, higher than the labels.
const ORDER_POSE: [f64; 3] = [0.0, 0.0, 12.0];
/// Line width of the lanes and diameter of the conflict points [m].
const LANE_WIDTH: f64 = 0.3;
const CONFLICT_SIZE: f64 = 1.6;

/// Group colours, distinguishable and bright on a dark background (Foxglove, RViz).
const PALETTE: [[f32; 3]; 8] = [
    [0.12, 0.47, 0.71],
    [1.00, 0.50, 0.05],
    [0.17, 0.63, 0.17],
    [0.84, 0.15, 0.16],
    [0.58, 0.40, 0.74],
    [0.09, 0.75, 0.81],
    [0.89, 0.47, 0.76],
    [0.74, 0.74, 0.13],
];
const NO_GROUP: [f32; 3] = [0.6, 0.6, 0.6];
const CRASHED: [f32; 3] = [0.4, 0.0, 0.0];
const LANE: [f32; 3] = [0.45, 0.45, 0.45];
const CONFLICT: [f32; 3] = [1.0, 0.1, 0.1];
const TEXT: [f32; 3] = [1.0, 1.0, 1.0];

/// How far a lane's drawn line may stray from its route [m].
pub const LANE_TOLERANCE: f64 = 0.05;

/// `points` with as few kept as keep every dropped point within `tolerance` of the line
/// drawn: each kept point's line runs on to the farthest point for which all the points
/// between stay that close. A straight route becomes its two ends, an arc keeps what its
/// curve needs; the first and last points are always kept. The routes of the map are
/// sampled every metre or so, and sending every sample each step made the lanes most of
/// an array's bytes.
pub fn simplify(points: &[[f64; 2]], tolerance: f64) -> Vec<[f64; 2]> {
    let Some(&first) = points.first() else {
        return Vec::new();
    };
    let off = |p: [f64; 2], a: [f64; 2], b: [f64; 2]| {
        let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
        let len = dx.hypot(dy);
        if len > 0.0 {
            ((p[0] - a[0]) * dy - (p[1] - a[1]) * dx).abs() / len
        } else {
            (p[0] - a[0]).hypot(p[1] - a[1])
        }
    };
    let mut kept = vec![first];
    let mut start = 0;
    for end in 2..points.len() {
        let (a, b) = (points[start], points[end]);
        if points[start + 1..end]
            .iter()
            .any(|p| off(*p, a, b) > tolerance)
        {
            start = end - 1;
            kept.push(points[start]);
        }
    }
    if points.len() > 1 {
        kept.push(points[points.len() - 1]);
    }
    kept
}

/// The colour of group `id` (the palette repeats after 8 groups).
pub fn group_color(id: u32) -> [f32; 3] {
    PALETTE[id as usize % PALETTE.len()]
}

/// What one step of the scene is drawn from.
#[derive(Debug, Clone, Copy)]
pub struct Scene<'a> {
    /// The states of the step, with its conflict situation.
    pub frame: &'a Frame,
    /// The lanes: each route's polyline in the map frame.
    pub lanes: &'a [Vec<[f64; 2]>],
    /// The division in force at the step.
    pub division: Option<&'a Division>,
    /// The newest global order (RSU), if any.
    pub global: Option<&'a OrderIn>,
    /// The newest local orders (groups, or vehicles in IVD).
    pub locals: &'a [OrderIn],
}

/// A vehicle's place in the order in force: in the RSU's global order, or in its
/// group's (or its own) local order.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Rank {
    /// 1-based position in the global order.
    Global(usize),
    /// 1-based position in the local order of group `group`.
    Local {
        /// The group of that order.
        group: u32,
        /// The position.
        rank: usize,
    },
}

/// Every ordered vehicle's [`Rank`]: the global order first, then the local orders for
/// the vehicles it does not cover.
pub fn ranks(global: Option<&OrderIn>, locals: &[OrderIn]) -> HashMap<String, Rank> {
    let mut out = HashMap::new();
    for order in locals {
        for (i, (id, group)) in order.entries.iter().enumerate() {
            out.insert(
                id.clone(),
                Rank::Local {
                    group: *group,
                    rank: i + 1,
                },
            );
        }
    }
    if let Some(order) = global {
        for (i, (id, _)) in order.entries.iter().enumerate() {
            out.insert(id.clone(), Rank::Global(i + 1));
        }
    }
    out
}

fn label(id: &str, rank: Option<&Rank>) -> String {
    match rank {
        Some(Rank::Global(r)) => format!("{id} #{r}"),
        Some(Rank::Local { group, rank }) => format!("{id} g{group}#{rank}"),
        None => id.to_string(),
    }
}

fn color([r, g, b]: [f32; 3], a: f32) -> ColorRGBA {
    ColorRGBA { r, g, b, a }
}

fn point(x: f64, y: f64, z: f64) -> Point {
    Point { x, y, z }
}

/// Rotation about z by `yaw` [rad].
fn yaw(yaw: f64) -> Quaternion {
    let half = yaw / 2.0;
    Quaternion {
        x: 0.0,
        y: 0.0,
        z: half.sin(),
        w: half.cos(),
    }
}

/// The markers of one step, see the module docs. Stamped with the states' stamp.
pub fn scene_markers(scene: &Scene<'_>) -> MarkerArray {
    let stamp = scene.frame.header.stamp.clone();
    let base = |ns: &str, id: usize, kind: i32| Marker {
        header: header(stamp.clone(), MAP_FRAME),
        ns: ns.to_string(),
        id: i32::try_from(id).unwrap_or(i32::MAX),
        r#type: kind,
        action: Marker::ADD,
        pose: Pose::default(),
        // Zero: until replaced by the next array's DELETEALL.
        lifetime: Duration::default(),
        ..Default::default()
    };
    let mut markers = vec![Marker {
        action: Marker::DELETEALL,
        ..base("", 0, Marker::CUBE)
    }];
    for (i, lane) in scene.lanes.iter().enumerate() {
        markers.push(Marker {
            scale: Vector3 {
                x: LANE_WIDTH,
                ..Default::default()
            },
            color: color(LANE, 1.0),
            points: lane.iter().map(|p| point(p[0], p[1], 0.0)).collect(),
            ..base("lanes", i, Marker::LINE_STRIP)
        });
    }
    let ranks = ranks(scene.global, scene.locals);
    for (i, v) in scene.frame.vehicles.iter().enumerate() {
        let group = scene.division.and_then(|d| d.group_of(&v.id));
        let rgb = match (v.crashed, group) {
            (true, _) => CRASHED,
            (false, Some(g)) => group_color(g.id),
            (false, None) => NO_GROUP,
        };
        let (x, y) = (v.state.position.x, v.state.position.y);
        markers.push(Marker {
            pose: Pose {
                position: point(x, y, BOX_HEIGHT / 2.0),
                orientation: yaw(v.heading),
            },
            scale: Vector3 {
                x: v.length,
                y: v.width,
                z: BOX_HEIGHT,
            },
            color: color(rgb, 0.9),
            ..base("vehicles", i, Marker::CUBE)
        });
        markers.push(Marker {
            pose: Pose {
                position: point(x, y, LABEL_Z),
                orientation: Quaternion::default(),
            },
            scale: Vector3 {
                z: LABEL_SIZE,
                ..Default::default()
            },
            color: color(TEXT, 1.0),
            text: label(&v.id, ranks.get(&v.id)),
            ..base("labels", i, Marker::TEXT_VIEW_FACING)
        });
    }
    let in_division = |id: &str| scene.division.is_none_or(|d| d.group_of(id).is_some());
    let conflicts: Vec<Point> = scene
        .frame
        .situation
        .conflicts
        .iter()
        .filter(|c| in_division(&c.a) && in_division(&c.b))
        .filter(|c| c.cleared_a.is_none() || c.cleared_b.is_none())
        .map(|c| point(c.point[0], c.point[1], 0.1))
        .collect();
    if !conflicts.is_empty() {
        markers.push(Marker {
            scale: Vector3 {
                x: CONFLICT_SIZE,
                y: CONFLICT_SIZE,
                z: CONFLICT_SIZE,
            },
            color: color(CONFLICT, 0.6),
            points: conflicts,
            ..base("conflicts", 0, Marker::SPHERE_LIST)
        });
    }
    markers.push(Marker {
        pose: Pose {
            position: point(ORDER_POSE[0], ORDER_POSE[1], ORDER_POSE[2]),
            orientation: Quaternion::default(),
        },
        scale: Vector3 {
            z: LABEL_SIZE * 1.5,
            ..Default::default()
        },
        color: color(TEXT, 1.0),
        text: order_text(scene.division, scene.global),
        ..base("order", 0, Marker::TEXT_VIEW_FACING)
    });
    MarkerArray { markers }
}

fn order_text(division: Option<&Division>, global: Option<&OrderIn>) -> String {
    let division = division.map_or_else(
        || "no division".into(),
        |d| format!("division {}", d.division_id),
    );
    let order = match global {
        Some(o) => {
            let fallback = if o.source == OrderSource::Fallback {
                " (fallback)"
            } else {
                ""
            };
            format!(
                "RSU (division {}){fallback}: {}",
                o.division_id,
                o.ids().join(" > ")
            )
        }
        None => "no RSU order".into(),
    };
    format!("{division} | {order}")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::convert::Group;
    use crate::testing::{map_msg, states_msg, Car};
    use crate::world::World;

    fn frame(cars: &[Car]) -> std::sync::Arc<Frame> {
        let mut w = World::default();
        w.set_map(&map_msg()).unwrap();
        w.ingest(&states_msg(4, cars)).unwrap()
    }

    fn of<'a>(m: &'a MarkerArray, ns: &str) -> Vec<&'a Marker> {
        m.markers.iter().filter(|k| k.ns == ns).collect()
    }

    /// Division `id` of step 4 with groups 0, 1, ... of `members`.
    fn division(id: u32, groups: &[&[&str]]) -> Division {
        Division {
            step: 4,
            division_id: id,
            groups: (0..)
                .zip(groups)
                .map(|(id, members)| Group {
                    id,
                    members: members.iter().map(|m| m.to_string()).collect(),
                })
                .collect(),
        }
    }

    fn order(source: OrderSource, entries: &[(&str, u32)]) -> OrderIn {
        OrderIn {
            division_id: 2,
            source,
            entries: entries.iter().map(|(id, g)| (id.to_string(), *g)).collect(),
            decided_by: String::new(),
        }
    }

    #[test]
    fn one_box_and_label_per_vehicle_coloured_by_group_with_its_rank() {
        let mut crashed = Car::new("d", 3, "straight", 30.0);
        crashed.crashed = true;
        let cars = [
            Car::new("a", 0, "straight", 50.0),
            Car::new("b", 1, "left", 55.0),
            Car::new("c", 2, "right", 40.0),
            crashed,
        ];
        let f = frame(&cars);
        let division = division(2, &[&["a", "b"], &["d"]]);
        let global = order(OrderSource::InterGroup, &[("b", 0), ("a", 0)]);
        let locals = [order(OrderSource::IntraGroup, &[("d", 1)])];
        let lanes = vec![vec![[0.0, -50.0], [0.0, 50.0]]];
        let m = scene_markers(&Scene {
            frame: &f,
            lanes: &lanes,
            division: Some(&division),
            global: Some(&global),
            locals: &locals,
        });
        assert_eq!(m.markers[0].action, Marker::DELETEALL);
        let boxes = of(&m, "vehicles");
        assert_eq!(boxes.len(), 4);
        assert!(boxes.iter().all(|b| b.r#type == Marker::CUBE
            && b.header.frame_id == "map"
            && b.scale.x == 5.0
            && b.scale.y == 2.0));
        let rgb = |b: &Marker| [b.color.r, b.color.g, b.color.b];
        assert_eq!(rgb(boxes[0]), group_color(0));
        assert_eq!(rgb(boxes[1]), group_color(0));
        assert_eq!(rgb(boxes[2]), NO_GROUP);
        assert_eq!(rgb(boxes[3]), CRASHED);
        assert_ne!(group_color(0), group_color(1));
        // The box turns with the heading: a quaternion about z of the vehicle's heading.
        let h = cars[1].msg().heading;
        assert!((boxes[1].pose.orientation.z - (h / 2.0).sin()).abs() < 1e-12);
        let texts: Vec<&str> = of(&m, "labels").iter().map(|l| l.text.as_str()).collect();
        assert_eq!(texts, ["a #2", "b #1", "c", "d g1#1"]);
        assert_eq!(
            of(&m, "order")[0].text,
            "division 2 | RSU (division 2): b > a"
        );
        let lanes = of(&m, "lanes");
        assert_eq!(lanes.len(), 1);
        assert_eq!(lanes[0].points.len(), 2);
        assert_eq!(
            m.markers
                .iter()
                .filter(|k| k.header.stamp == f.header.stamp)
                .count(),
            m.markers.len()
        );
    }

    #[test]
    fn conflict_points_are_those_between_the_divisions_vehicles() {
        let cars = [
            Car::new("a", 0, "straight", 50.0),
            Car::new("b", 1, "straight", 50.0),
            Car::new("c", 2, "left", 50.0),
        ];
        let f = frame(&cars);
        let draw = |division: Option<&Division>| {
            scene_markers(&Scene {
                frame: &f,
                lanes: &[],
                division,
                global: None,
                locals: &[],
            })
        };
        let all = draw(None);
        let n_all = of(&all, "conflicts")[0].points.len();
        assert_eq!(n_all, f.situation.conflicts.len());
        let only_ab = division(1, &[&["a", "b"]]);
        let some = draw(Some(&only_ab));
        let expected = f
            .situation
            .conflicts
            .iter()
            .filter(|c| c.a != "c" && c.b != "c")
            .count();
        assert!(expected > 0 && expected < n_all, "{expected} of {n_all}");
        assert_eq!(of(&some, "conflicts")[0].points.len(), expected);
        assert_eq!(of(&some, "order")[0].text, "division 1 | no RSU order");
        let alone = division(1, &[&["a"]]);
        let none = draw(Some(&alone));
        assert!(of(&none, "conflicts").is_empty());
    }

    #[test]
    fn lanes_keep_their_shape_with_fewer_points() {
        let straight: Vec<[f64; 2]> = (0..=100).map(|i| [0.0, f64::from(i)]).collect();
        assert_eq!(
            simplify(&straight, LANE_TOLERANCE),
            [[0.0, 0.0], [0.0, 100.0]]
        );
        // A quarter circle of radius 10 sampled every degree: fewer points, none of the
        // dropped ones farther than the tolerance from the line drawn.
        let arc: Vec<[f64; 2]> = (0..=90)
            .map(|d| {
                let a = f64::from(d).to_radians();
                [10.0 * a.cos(), 10.0 * a.sin()]
            })
            .collect();
        let kept = simplify(&arc, LANE_TOLERANCE);
        assert!(
            kept.len() > 2 && kept.len() < arc.len() / 2,
            "{}",
            kept.len()
        );
        assert_eq!((kept[0], kept[kept.len() - 1]), (arc[0], arc[90]));
        let dist = |p: [f64; 2], a: [f64; 2], b: [f64; 2]| {
            let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
            let t =
                (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / (dx * dx + dy * dy)).clamp(0.0, 1.0);
            (p[0] - a[0] - t * dx).hypot(p[1] - a[1] - t * dy)
        };
        for p in &arc {
            let nearest = kept
                .windows(2)
                .map(|w| dist(*p, w[0], w[1]))
                .fold(f64::INFINITY, f64::min);
            assert!(nearest <= 2.0 * LANE_TOLERANCE, "{p:?} {nearest}");
        }
        assert_eq!(simplify(&[[1.0, 2.0]], LANE_TOLERANCE), [[1.0, 2.0]]);
        assert!(simplify(&[], LANE_TOLERANCE).is_empty());
    }

    #[test]
    fn the_global_order_outranks_a_local_one() {
        let local = order(OrderSource::IntraGroup, &[("a", 0), ("b", 0)]);
        let global = order(OrderSource::Fallback, &[("b", 0)]);
        let r = ranks(Some(&global), std::slice::from_ref(&local));
        assert_eq!(r["b"], Rank::Global(1));
        assert_eq!(r["a"], Rank::Local { group: 0, rank: 1 });
        assert!(order_text(None, Some(&global)).ends_with("(fallback): b"));
    }
}
