//! `/v2x/negotiation/local_orders` and `/v2x/pass_order`: pass orders, who decided them
//! and from which division.

use v2x_core::negotiation::GlobalEntry;
use v2x_msgs::builtin_interfaces::Time;
use v2x_msgs::msg;

use super::{check_unique, header, invalid};
use crate::error::InputResult;

/// Who produced a pass order ([`msg::PassOrder`]`::SOURCE_*`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum OrderSource {
    /// One vehicle's own order (IVD).
    Individual,
    /// A group's consensus (IGN, and the input of I&IGN).
    IntraGroup,
    /// The roadside unit's global order (I&IGN, and the reference schedules).
    InterGroup,
    /// A deterministic fallback order.
    Fallback,
}

impl OrderSource {
    /// The `PassOrder.source` code of this source.
    pub(crate) fn code(self) -> u8 {
        match self {
            Self::Individual => msg::PassOrder::SOURCE_INDIVIDUAL,
            Self::IntraGroup => msg::PassOrder::SOURCE_INTRA_GROUP,
            Self::InterGroup => msg::PassOrder::SOURCE_INTER_GROUP,
            Self::Fallback => msg::PassOrder::SOURCE_FALLBACK,
        }
    }

    fn from_code(code: u8) -> Option<Self> {
        [
            Self::Individual,
            Self::IntraGroup,
            Self::InterGroup,
            Self::Fallback,
        ]
        .into_iter()
        .find(|s| s.code() == code)
    }
}

/// A validated pass order.
#[derive(Debug, Clone, PartialEq)]
pub struct OrderIn {
    /// The division it belongs to.
    pub division_id: u32,
    /// Who produced it.
    pub source: OrderSource,
    /// `(vehicle, group id)`, first to pass first.
    pub entries: Vec<(String, u32)>,
    /// The deciding vehicle (individual and intra-group orders).
    pub decided_by: String,
}

impl OrderIn {
    /// The vehicle ids in order.
    pub fn ids(&self) -> Vec<String> {
        self.entries.iter().map(|(id, _)| id.clone()).collect()
    }
}

/// The pass order message.
pub fn order_msg(
    stamp: Time,
    division_id: u32,
    source: OrderSource,
    entries: &[(String, u32)],
    decided_by: &str,
) -> msg::PassOrder {
    msg::PassOrder {
        header: header(stamp, ""),
        division_id,
        source: source.code(),
        entries: entries
            .iter()
            .map(|(id, g)| msg::PassOrderEntry {
                vehicle_id: id.clone(),
                group_id: *g,
            })
            .collect(),
        decided_by: decided_by.to_string(),
    }
}

/// Validates a pass order: a known source, unique non-empty ids; an individual order
/// names its decider, who is in it.
pub fn order_from_msg(m: &msg::PassOrder) -> InputResult<OrderIn> {
    let source = OrderSource::from_code(m.source)
        .ok_or_else(|| invalid(format!("pass order with unknown source {}", m.source)))?;
    check_unique(
        m.entries.iter().map(|e| e.vehicle_id.as_str()),
        "pass order vehicle",
    )?;
    if source == OrderSource::Individual && !m.entries.iter().any(|e| e.vehicle_id == m.decided_by)
    {
        return Err(invalid(format!(
            "individual order of {:?} does not contain it",
            m.decided_by
        )));
    }
    Ok(OrderIn {
        division_id: m.division_id,
        source,
        entries: m
            .entries
            .iter()
            .map(|e| (e.vehicle_id.clone(), e.group_id))
            .collect(),
        decided_by: m.decided_by.clone(),
    })
}

/// The entries of a global order.
pub fn global_entries(order: &[GlobalEntry]) -> Vec<(String, u32)> {
    order
        .iter()
        .map(|e| (e.id.clone(), e.group as u32))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn orders_round_trip_and_name_a_member_as_decider() {
        let entries = vec![("a".to_string(), 0), ("b".to_string(), 1)];
        let m = order_msg(Time::default(), 4, OrderSource::Individual, &entries, "b");
        let o = order_from_msg(&m).unwrap();
        assert_eq!(
            (o.division_id, o.source, o.ids()),
            (4, OrderSource::Individual, vec!["a".into(), "b".into()])
        );
        let m = order_msg(Time::default(), 4, OrderSource::Individual, &entries, "z");
        assert!(order_from_msg(&m).is_err());
        let mut m = order_msg(Time::default(), 4, OrderSource::IntraGroup, &entries, "a");
        m.source = 9;
        assert!(order_from_msg(&m).is_err());
    }
}
