//! `/v2x/acceleration_commands`: the planner's accelerations, with their validity and
//! conflict-zone times.

use v2x_core::mrm::Zone;
use v2x_core::planner::VehiclePlan;
use v2x_msgs::builtin_interfaces::Time;
use v2x_msgs::msg;
use v2x_msgs::std_msgs::Header;

/// One command per plan, in the given order, valid for `validity` seconds after the
/// states' stamp, each with the zones ahead of its vehicle (`zones(id)`, route arc
/// lengths) for its minimal-risk manoeuvre. Target times: the first planned conflict-zone
/// entry and the planned clear time, NaN when unknown (e.g. past the box).
pub fn commands_msg(
    states_header: &Header,
    step: u32,
    validity: f64,
    plans: &[VehiclePlan],
    zones: impl Fn(&str) -> Vec<Zone>,
) -> msg::AccelerationCommandArray {
    let valid_until = Time::from_nanos(
        states_header
            .stamp
            .to_nanos()
            .saturating_add((validity * 1e9).round() as i64),
    );
    msg::AccelerationCommandArray {
        header: states_header.clone(),
        step,
        valid_until,
        commands: plans
            .iter()
            .map(|p| {
                let zones = zones(&p.id);
                msg::AccelerationCommand {
                    vehicle_id: p.id.clone(),
                    acceleration: p.accel,
                    target_entry_time: p
                        .targets
                        .iter()
                        .filter_map(|t| t.enter)
                        .min_by(f64::total_cmp)
                        .unwrap_or(f64::NAN),
                    target_exit_time: p.clear_time.unwrap_or(f64::NAN),
                    zone_entry_s: zones.iter().map(|z| z.entry).collect(),
                    zone_exit_s: zones.iter().map(|z| z.exit).collect(),
                }
            })
            .collect(),
    }
}
