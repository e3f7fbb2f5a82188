//! The experiment's own node: it listens to one episode's negotiation traffic and turns
//! it into rounds per group, fallbacks and reasoner calls.

use std::collections::BTreeMap;
use std::time::Duration;

use v2x_graph::convert::exchange_from_msg;
use v2x_llm::Exchange;
use v2x_ros::v2x_msgs::msg::{GroupAssignment, NegotiationRecord, PassOrder, ReasonerExchange};
use v2x_ros::v2x_msgs::RosMessage;
use v2x_ros::{context_on_domain, topics, RosError, Topic, V2xNode};

use crate::record::GroupRounds;

/// A malformed exchange message, named by its node and position.
#[derive(Debug, thiserror::Error)]
#[error("exchange {seq} of {node}: {source}")]
pub struct ExchangeError {
    /// Its position among the node's exchanges.
    pub seq: u64,
    /// The node that published it.
    pub node: String,
    /// What is wrong with it.
    pub source: v2x_graph::InputError,
}

/// Everything heard on one domain during an episode.
#[derive(Debug, Default, Clone, PartialEq)]
pub struct Observation {
    /// Group sizes of each division, by division id.
    pub divisions: BTreeMap<u32, Vec<usize>>,
    /// Negotiation records, as received.
    pub records: Vec<NegotiationRecord>,
    /// Viewpoints published (one reasoner call each).
    pub viewpoints: usize,
    /// Local orders a vehicle decided alone (IVD; one reasoner call each).
    pub individual_orders: usize,
    /// LLM exchanges, as received.
    pub exchanges: Vec<ReasonerExchange>,
    /// Messages that arrived but could not be read (topic: error), in order.
    pub errors: Vec<String>,
}

impl Observation {
    /// Rounds of every negotiation: per division, one entry per group (a lone vehicle's
    /// group has 0 rounds and needs no record) and one for the roadside unit if it
    /// negotiated. A negotiation's rounds are those of its settling record.
    pub fn rounds(&self) -> Vec<GroupRounds> {
        let mut settled: BTreeMap<(u32, u8, u32), &NegotiationRecord> = BTreeMap::new();
        for r in self.records.iter().filter(|r| r.settled) {
            settled.insert((r.division_id, r.level, r.group_id), r);
        }
        let mut out = Vec::new();
        for (&division, sizes) in &self.divisions {
            for (group, &size) in sizes.iter().enumerate() {
                let record =
                    settled.get(&(division, NegotiationRecord::LEVEL_INTRA_GROUP, group as u32));
                match record {
                    Some(r) => out.push(GroupRounds {
                        size,
                        rounds: r.round,
                        level: "intra".into(),
                        fallback: r.fallback,
                    }),
                    None if size == 1 => out.push(GroupRounds {
                        size,
                        rounds: 0,
                        level: "intra".into(),
                        fallback: false,
                    }),
                    None => {} // not settled before the episode ended
                }
            }
            if let Some(r) = settled.get(&(division, NegotiationRecord::LEVEL_INTER_GROUP, 0)) {
                let size = sizes.iter().sum();
                out.push(GroupRounds {
                    size,
                    rounds: r.round,
                    level: "inter".into(),
                    fallback: r.fallback,
                });
            }
        }
        out
    }

    /// The message received on `topic`, or `None` after noting why it could not be read.
    fn read<M: RosMessage, E: std::fmt::Display>(
        &mut self,
        topic: &Topic<M>,
        received: Result<M, E>,
    ) -> Option<M> {
        received
            .map_err(|e| self.errors.push(format!("{}: {e}", topic.name())))
            .ok()
    }

    /// The LLM exchanges as transcript entries (what `--reasoner replay` reads).
    ///
    /// # Errors
    /// A malformed exchange message, named by its node and position.
    pub fn transcript(&self) -> Result<Vec<Exchange>, ExchangeError> {
        self.exchanges
            .iter()
            .map(|m| {
                exchange_from_msg(m).map_err(|source| ExchangeError {
                    seq: m.seq,
                    node: m.node.clone(),
                    source,
                })
            })
            .collect()
    }

    /// Reasoner calls: every viewpoint, every individual decision, and every record of a
    /// decision taken by a reasoner (one with a request).
    pub fn reasoner_calls(&self) -> u32 {
        let decisions = self
            .records
            .iter()
            .filter(|r| !r.request.is_empty())
            .count();
        (self.viewpoints + self.individual_orders + decisions) as u32
    }
}

/// Listens on `domain_id` until `stop` resolves.
pub async fn observe(
    domain_id: u16,
    stop: impl std::future::Future<Output = ()>,
) -> Result<Observation, RosError> {
    let context = context_on_domain(domain_id)?;
    let mut node = V2xNode::with_context(&context, "/", "v2x_experiment")?;
    let groups = node.subscription(&topics::GROUPS)?;
    let records = node.subscription(&topics::NEGOTIATION_RECORDS)?;
    let viewpoints = node.subscription(&topics::VIEWPOINTS)?;
    let local = node.subscription(&topics::LOCAL_ORDERS)?;
    let exchanges = node.subscription(&topics::REASONER_EXCHANGES)?;
    node.start_spinner()?;
    let mut seen = Observation::default();
    let mut stop = std::pin::pin!(stop);
    loop {
        tokio::select! {
            () = &mut stop => break,
            m = groups.recv() => if let Some(g) = seen.read(&topics::GROUPS, m) { note_division(&mut seen, &g) },
            m = records.recv() => if let Some(r) = seen.read(&topics::NEGOTIATION_RECORDS, m) { seen.records.push(r) },
            m = exchanges.recv() => if let Some(x) = seen.read(&topics::REASONER_EXCHANGES, m) { seen.exchanges.push(x) },
            m = viewpoints.recv() => if seen.read(&topics::VIEWPOINTS, m).is_some() { seen.viewpoints += 1 },
            m = local.recv() => if let Some(o) = seen.read(&topics::LOCAL_ORDERS, m) {
                if o.source == PassOrder::SOURCE_INDIVIDUAL { seen.individual_orders += 1 }
            },
        }
    }
    drop((groups, records, viewpoints, local, exchanges));
    tokio::time::sleep(Duration::from_millis(10)).await;
    node.shutdown().await;
    Ok(seen)
}

fn note_division(seen: &mut Observation, g: &GroupAssignment) {
    seen.divisions.entry(g.division_id).or_insert_with(|| {
        let mut sizes = vec![0; g.groups.len()];
        for group in &g.groups {
            if let Some(slot) = sizes.get_mut(group.group_id as usize) {
                *slot = group.vehicle_ids.len();
            }
        }
        sizes
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record(
        division: u32,
        level: u8,
        group: u32,
        round: u32,
        settled: bool,
    ) -> NegotiationRecord {
        NegotiationRecord {
            division_id: division,
            level,
            group_id: group,
            round,
            settled,
            request: "x".into(),
            ..Default::default()
        }
    }

    #[test]
    fn rounds_per_group_and_inter() {
        let seen = Observation {
            divisions: BTreeMap::from([(1, vec![3, 1])]),
            records: vec![
                record(1, NegotiationRecord::LEVEL_INTRA_GROUP, 0, 1, false),
                record(1, NegotiationRecord::LEVEL_INTRA_GROUP, 0, 2, true),
                record(1, NegotiationRecord::LEVEL_INTER_GROUP, 0, 1, true),
            ],
            viewpoints: 3,
            ..Observation::default()
        };
        let r = seen.rounds();
        assert_eq!(r.len(), 3);
        assert_eq!(
            (r[0].size, r[0].rounds, r[0].level.as_str()),
            (3, 2, "intra")
        );
        assert_eq!((r[1].size, r[1].rounds), (1, 0));
        assert_eq!(
            (r[2].size, r[2].rounds, r[2].level.as_str()),
            (4, 1, "inter")
        );
        assert_eq!(seen.reasoner_calls(), 6);
    }
}
