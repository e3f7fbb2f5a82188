//! Test helpers: the built-in intersection as a map message and vehicles on it.

use v2x_core::map::{Entry, Intersection, Turn};
use v2x_msgs::builtin_interfaces::Time;
use v2x_msgs::geometry_msgs::Point;
use v2x_msgs::msg;

const APPROACH: [&str; 4] = ["s", "w", "n", "e"];
const TURNS: [(&str, Turn); 3] = [
    ("right", Turn::Right),
    ("straight", Turn::Straight),
    ("left", Turn::Left),
];

fn turn(name: &str) -> Turn {
    TURNS.iter().find(|(n, _)| *n == name).expect("turn name").1
}

/// The 12 routes of the built-in intersection, ids `"{s,w,n,e}:{right,straight,left}"`.
pub fn map_msg() -> msg::IntersectionMap {
    let map = Intersection::default();
    let mut routes = Vec::new();
    for (k, a) in APPROACH.iter().enumerate() {
        for (name, t) in TURNS {
            let r = map.route(Entry::new(k as u8).unwrap(), t);
            routes.push(msg::Route {
                id: format!("{a}:{name}"),
                entry_approach: k as u8,
                exit_approach: Entry::new(k as u8).unwrap().exit(t),
                turn: match t {
                    Turn::Right => msg::Route::TURN_RIGHT,
                    Turn::Straight => msg::Route::TURN_STRAIGHT,
                    Turn::Left => msg::Route::TURN_LEFT,
                },
                points: r
                    .path
                    .points()
                    .iter()
                    .map(|p| Point {
                        x: p.x,
                        y: p.y,
                        z: 0.0,
                    })
                    .collect(),
                stop_line_s: r.box_entry.unwrap(),
                box_exit_s: r.box_exit.unwrap(),
            });
        }
    }
    msg::IntersectionMap {
        routes,
        speed_limit: map.speed_limit,
        lane_width: map.lane_width,
        ..Default::default()
    }
}

/// A vehicle at arc length `s` of the route from `entry` turning `turn`.
#[derive(Debug, Clone)]
pub struct Car {
    pub id: String,
    pub entry: u8,
    pub turn: String,
    pub s: f64,
    pub speed: f64,
    pub crashed: bool,
}

impl Car {
    pub fn new(id: &str, entry: u8, turn: &str, s: f64) -> Self {
        Self {
            id: id.into(),
            entry,
            turn: turn.into(),
            s,
            speed: 30.5 / 3.6,
            crashed: false,
        }
    }

    pub fn msg(&self) -> msg::VehicleState {
        let r = Intersection::default().route(Entry::new(self.entry).unwrap(), turn(&self.turn));
        let p = r.path.point_at(self.s);
        let h = r.path.heading_at(self.s);
        msg::VehicleState {
            id: self.id.clone(),
            x: p.x,
            y: p.y,
            heading: h,
            vx: self.speed * h.cos(),
            vy: self.speed * h.sin(),
            speed: self.speed,
            length: 5.0,
            width: 2.0,
            route_id: format!("{}:{}", APPROACH[self.entry as usize], self.turn),
            route_s: self.s,
            crashed: self.crashed,
            ..Default::default()
        }
    }
}

/// The states of `cars` at `step` (stamp step * 0.1 s).
pub fn states_msg(step: u32, cars: &[Car]) -> msg::VehicleStateArray {
    let mut m = msg::VehicleStateArray {
        step,
        vehicles: cars.iter().map(Car::msg).collect(),
        ..Default::default()
    };
    m.header.stamp = Time::from_secs_f64(f64::from(step) * 0.1).unwrap();
    m.header.frame_id = "map".into();
    m
}
