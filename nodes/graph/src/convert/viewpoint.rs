//! `/v2x/negotiation/viewpoints`: one vehicle's pass-order viewpoint in its group's
//! negotiation.

use v2x_core::negotiation::{PairDecision, ViewpointReply};
use v2x_msgs::builtin_interfaces::Time;
use v2x_msgs::msg;

use super::{check_id, header, invalid};
use crate::error::InputResult;

/// The viewpoint message of `vehicle` in round `round`.
pub fn viewpoint_msg(
    stamp: Time,
    vehicle: &str,
    division_id: u32,
    group_id: u32,
    round: u32,
    reply: &ViewpointReply,
) -> msg::PassOrderViewpoint {
    msg::PassOrderViewpoint {
        header: header(stamp, ""),
        vehicle_id: vehicle.to_string(),
        division_id,
        group_id,
        round,
        decisions: reply
            .decisions
            .iter()
            .map(|d| msg::PairDecision {
                first: d.first.clone(),
                second: d.second.clone(),
            })
            .collect(),
    }
}

/// A validated viewpoint: who holds it and its decisions.
#[derive(Debug, Clone, PartialEq)]
pub struct ViewpointIn {
    /// The division negotiated.
    pub division_id: u32,
    /// The group negotiating.
    pub group_id: u32,
    /// The round.
    pub round: u32,
    /// The vehicle holding the view.
    pub vehicle: String,
    /// Its decisions.
    pub reply: ViewpointReply,
}

/// Validates a viewpoint: non-empty ids, no pair decided against itself.
pub fn viewpoint_from_msg(m: &msg::PassOrderViewpoint) -> InputResult<ViewpointIn> {
    check_id(&m.vehicle_id, "viewpoint vehicle")?;
    let mut decisions = Vec::with_capacity(m.decisions.len());
    for d in &m.decisions {
        check_id(&d.first, "decision vehicle")?;
        check_id(&d.second, "decision vehicle")?;
        if d.first == d.second {
            return Err(invalid(format!(
                "viewpoint of {:?}: {:?} before itself",
                m.vehicle_id, d.first
            )));
        }
        decisions.push(PairDecision::new(d.first.clone(), d.second.clone()));
    }
    Ok(ViewpointIn {
        division_id: m.division_id,
        group_id: m.group_id,
        round: m.round,
        vehicle: m.vehicle_id.clone(),
        reply: ViewpointReply {
            decisions,
            reason: String::new(),
        },
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn viewpoints_round_trip_and_reject_self_pairs() {
        let reply = ViewpointReply {
            decisions: vec![PairDecision::new("a", "b")],
            reason: String::new(),
        };
        let v = viewpoint_from_msg(&viewpoint_msg(Time::default(), "a", 1, 0, 1, &reply)).unwrap();
        assert_eq!((v.vehicle.as_str(), v.reply), ("a", reply));
        let mut m = viewpoint_msg(
            Time::default(),
            "a",
            1,
            0,
            1,
            &ViewpointReply {
                decisions: vec![],
                reason: String::new(),
            },
        );
        m.decisions.push(msg::PairDecision {
            first: "a".into(),
            second: "a".into(),
        });
        assert!(viewpoint_from_msg(&m).is_err());
    }
}
