//! `/v2x/groups`: a division into cooperative groups, checked (disjoint, non-empty groups
//! of known vehicles, one coordinator each).

use std::collections::HashSet;

use v2x_msgs::msg;
use v2x_msgs::std_msgs::Header;

use super::{check_unique, header, invalid};
use crate::error::InputResult;

/// One group of a division.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Group {
    /// Group id (unique in its division).
    pub id: u32,
    /// Members, sorted; the first is the group's coordinator.
    pub members: Vec<String>,
}

/// A validated [`msg::GroupAssignment`].
#[derive(Debug, Clone, PartialEq)]
pub struct Division {
    /// The step it was computed from.
    pub step: u32,
    /// Its id.
    pub division_id: u32,
    /// Its groups.
    pub groups: Vec<Group>,
}

impl Division {
    /// The group of `vehicle`.
    pub fn group_of(&self, vehicle: &str) -> Option<&Group> {
        self.groups
            .iter()
            .find(|g| g.members.iter().any(|m| m == vehicle))
    }

    /// The group with id `id`.
    pub fn group(&self, id: u32) -> Option<&Group> {
        self.groups.iter().find(|g| g.id == id)
    }

    /// Every member of every group, sorted.
    pub fn members(&self) -> Vec<String> {
        let mut all: Vec<String> = self
            .groups
            .iter()
            .flat_map(|g| g.members.iter().cloned())
            .collect();
        all.sort();
        all
    }
}

/// The division message for `groups` (each sorted, numbered by position).
pub fn groups_msg(
    states_header: &Header,
    step: u32,
    division_id: u32,
    groups: &[Vec<String>],
    silhouette: Option<f64>,
) -> msg::GroupAssignment {
    msg::GroupAssignment {
        header: header(states_header.stamp.clone(), ""),
        step,
        division_id,
        k: groups.len() as u32,
        silhouette: silhouette.unwrap_or(f64::NAN),
        groups: groups
            .iter()
            .enumerate()
            .map(|(i, members)| {
                let mut vehicle_ids = members.clone();
                vehicle_ids.sort();
                msg::VehicleGroup {
                    group_id: i as u32,
                    vehicle_ids,
                }
            })
            .collect(),
    }
}

/// Validates a division: unique group ids, non-empty groups, every vehicle in one group
/// only, `k` equal to the number of groups. Members are sorted.
pub fn division_from_msg(m: &msg::GroupAssignment) -> InputResult<Division> {
    if m.k as usize != m.groups.len() {
        return Err(invalid(format!(
            "division {}: k = {} but {} groups",
            m.division_id,
            m.k,
            m.groups.len()
        )));
    }
    let mut ids = HashSet::new();
    let mut groups = Vec::with_capacity(m.groups.len());
    for g in &m.groups {
        if !ids.insert(g.group_id) {
            return Err(invalid(format!(
                "division {}: group id {} twice",
                m.division_id, g.group_id
            )));
        }
        if g.vehicle_ids.is_empty() {
            return Err(invalid(format!(
                "division {}: group {} is empty",
                m.division_id, g.group_id
            )));
        }
        let mut members = g.vehicle_ids.clone();
        members.sort();
        groups.push(Group {
            id: g.group_id,
            members,
        });
    }
    check_unique(
        groups
            .iter()
            .flat_map(|g| g.members.iter().map(String::as_str)),
        "group member",
    )?;
    Ok(Division {
        step: m.step,
        division_id: m.division_id,
        groups,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    #[test]
    fn divisions_round_trip_and_reject_overlaps() {
        let groups = vec![vec!["c".to_string(), "a".into()], vec!["b".into()]];
        let m = groups_msg(&Header::default(), 7, 2, &groups, None);
        assert!(m.silhouette.is_nan());
        let d = division_from_msg(&m).unwrap();
        assert_eq!(d.groups[0].members, vec!["a", "c"]);
        assert_eq!(d.group_of("b").unwrap().id, 1);
        assert_eq!(d.members(), vec!["a", "b", "c"]);
        let mut bad = m.clone();
        bad.groups[1].vehicle_ids = vec!["a".into()];
        assert!(division_from_msg(&bad).is_err());
        let mut bad = m.clone();
        bad.k = 3;
        assert!(division_from_msg(&bad).is_err());
        let mut bad = m;
        bad.groups[1].group_id = 0;
        assert!(division_from_msg(&bad).is_err());
    }
}
