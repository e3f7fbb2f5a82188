//! `/v2x/vehicle_states`: what each vehicle reports, checked (finite numbers, unique
//! non-empty ids) and sorted by id.

use v2x_core::VehicleState;
use v2x_msgs::msg;
use v2x_msgs::std_msgs::Header;

use super::{check_id, check_unique, invalid, stamp_secs};
use crate::error::InputResult;

/// One vehicle of a states message, validated.
#[derive(Debug, Clone, PartialEq)]
pub struct Observed {
    /// Vehicle id.
    pub id: String,
    /// Its route (an id of the map's routes).
    pub route_id: String,
    /// Arc length along the route [m].
    pub s: f64,
    /// Speed along the heading [m/s].
    pub speed: f64,
    /// Heading in the map frame [rad] (for drawing).
    pub heading: f64,
    /// Body length along the heading and width across it [m] (for drawing).
    pub length: f64,
    /// See `length`.
    pub width: f64,
    /// Position and velocity for the grouping.
    pub state: VehicleState,
    /// Whether it has collided.
    pub crashed: bool,
}

/// A validated [`msg::VehicleStateArray`]: vehicles sorted by id.
#[derive(Debug, Clone, PartialEq)]
pub struct StatesIn {
    /// The step.
    pub step: u32,
    /// Its simulation time [s].
    pub time: f64,
    /// The header, for the answers' stamps.
    pub header: Header,
    /// The vehicles, sorted by id.
    pub vehicles: Vec<Observed>,
}

/// Validates a states message: every number finite, ids non-empty and unique, a route
/// named for each vehicle.
pub fn states_from_msg(m: &msg::VehicleStateArray) -> InputResult<StatesIn> {
    let time = stamp_secs(&m.header.stamp)?;
    check_unique(m.vehicles.iter().map(|v| v.id.as_str()), "vehicle")?;
    let mut vehicles = Vec::with_capacity(m.vehicles.len());
    for v in &m.vehicles {
        let fields = [
            ("x", v.x),
            ("y", v.y),
            ("vx", v.vx),
            ("vy", v.vy),
            ("speed", v.speed),
            ("route_s", v.route_s),
            ("heading", v.heading),
            ("length", v.length),
            ("width", v.width),
        ];
        if let Some((field, value)) = fields.iter().find(|(_, x)| !x.is_finite()) {
            return Err(invalid(format!(
                "vehicle {:?}: {field} is not finite ({value})",
                v.id
            )));
        }
        check_id(&v.route_id, &format!("route of vehicle {:?}: an", v.id))?;
        vehicles.push(Observed {
            id: v.id.clone(),
            route_id: v.route_id.clone(),
            s: v.route_s,
            speed: v.speed,
            heading: v.heading,
            length: v.length,
            width: v.width,
            state: VehicleState::new(v.id.clone(), v.x, v.y, v.vx, v.vy),
            crashed: v.crashed,
        });
    }
    vehicles.sort_by(|a, b| a.id.cmp(&b.id));
    Ok(StatesIn {
        step: m.step,
        time,
        header: m.header.clone(),
        vehicles,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error::InputError;
    use v2x_msgs::builtin_interfaces::Time;
    fn state(id: &str, x: f64) -> msg::VehicleState {
        msg::VehicleState {
            id: id.into(),
            x,
            y: -40.0,
            vy: 8.0,
            speed: 8.0,
            route_id: "s:straight".into(),
            route_s: 60.0,
            ..Default::default()
        }
    }

    #[test]
    fn states_are_validated_and_sorted() {
        let mut m = msg::VehicleStateArray {
            step: 3,
            vehicles: vec![state("b", 2.0), state("a", 2.0)],
            ..Default::default()
        };
        m.header.stamp = Time::from_secs_f64(0.3).unwrap();
        let s = states_from_msg(&m).unwrap();
        assert_eq!(s.step, 3);
        assert!((s.time - 0.3).abs() < 1e-9);
        assert_eq!(s.vehicles[0].id, "a");
        m.vehicles[0].vx = f64::NAN;
        assert!(matches!(states_from_msg(&m), Err(InputError::Invalid(e)) if e.contains("vx")));
        m.vehicles[0] = state("a", 1.0);
        assert!(
            matches!(states_from_msg(&m), Err(InputError::Invalid(e)) if e.contains("duplicate"))
        );
        m.vehicles[0] = state("", 1.0);
        assert!(states_from_msg(&m).is_err());
        m.vehicles[0] = state("c", 1.0);
        m.vehicles[0].route_id.clear();
        assert!(states_from_msg(&m).is_err());
    }
}
