//! `/v2x/map`: the routes of the intersection, checked (finite, sound polylines, unique ids).

use std::collections::HashMap;

use v2x_core::map::{Point, Polyline, Route};
use v2x_msgs::msg;

use super::check_unique;
use crate::error::{InputError, InputResult};

/// The routes of an [`msg::IntersectionMap`], by route id.
pub fn routes_from_map(map: &msg::IntersectionMap) -> InputResult<HashMap<String, Route>> {
    if map.routes.is_empty() {
        return Err(InputError::BadMap("no routes".into()));
    }
    check_unique(map.routes.iter().map(|r| r.id.as_str()), "route")
        .map_err(|e| InputError::BadMap(e.to_string()))?;
    let mut out = HashMap::with_capacity(map.routes.len());
    for r in &map.routes {
        let bad = |reason: String| InputError::BadMap(format!("route {:?}: {reason}", r.id));
        let points: Vec<Point> = r.points.iter().map(|p| Point::new(p.x, p.y)).collect();
        let path = Polyline::new(points).map_err(|e| bad(e.to_string()))?;
        let (entry, exit) = (r.stop_line_s, r.box_exit_s);
        if !(entry.is_finite() && exit.is_finite() && 0.0 <= entry && entry <= exit) {
            return Err(bad(format!(
                "stop_line_s {entry} and box_exit_s {exit} are not 0 <= entry <= exit"
            )));
        }
        if exit > path.length() + 1e-6 {
            return Err(bad(format!(
                "box_exit_s {exit} beyond the route's length {}",
                path.length()
            )));
        }
        out.insert(
            r.id.clone(),
            Route {
                path,
                box_entry: Some(entry),
                box_exit: Some(exit),
            },
        );
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use v2x_msgs::geometry_msgs::Point as MsgPoint;
    #[test]
    fn maps_need_sound_routes() {
        let route = |id: &str, pts: &[(f64, f64)], entry: f64, exit: f64| msg::Route {
            id: id.into(),
            points: pts
                .iter()
                .map(|&(x, y)| MsgPoint { x, y, z: 0.0 })
                .collect(),
            stop_line_s: entry,
            box_exit_s: exit,
            ..Default::default()
        };
        let ok = route("r", &[(0.0, 0.0), (0.0, 50.0)], 20.0, 30.0);
        let map = |routes: Vec<msg::Route>| msg::IntersectionMap {
            routes,
            ..Default::default()
        };
        let table = routes_from_map(&map(vec![ok.clone()])).unwrap();
        assert_eq!(table["r"].box_exit, Some(30.0));
        assert!(routes_from_map(&map(vec![])).is_err());
        assert!(routes_from_map(&map(vec![ok.clone(), ok.clone()])).is_err());
        assert!(routes_from_map(&map(vec![route("r", &[(0.0, 0.0)], 0.0, 0.0)])).is_err());
        assert!(
            routes_from_map(&map(vec![route("r", &[(0.0, 0.0), (0.0, 5.0)], 1.0, 9.0)])).is_err()
        );
        assert!(routes_from_map(&map(vec![route(
            "r",
            &[(0.0, f64::NAN), (0.0, 5.0)],
            1.0,
            2.0
        )]))
        .is_err());
    }
}
