//! `/v2x/negotiation/records`: one record per negotiation round, with its share of the
//! reasoner transcript.

use v2x_core::negotiation::{Consistency, InterOutcome, IntraOutcome, PairOutcome, Violation};
use v2x_msgs::builtin_interfaces::Time;
use v2x_msgs::msg;

use super::header;
use crate::transcript::Call;

fn consistency_code(c: Consistency) -> u8 {
    match c {
        Consistency::Exact => msg::PairConsistency::EXACT,
        Consistency::Basic => msg::PairConsistency::BASIC,
        Consistency::None => msg::PairConsistency::INCONSISTENT,
    }
}

/// `[kind]` headed sections of the calls' requests and replies.
fn transcript<'a>(calls: impl IntoIterator<Item = &'a Call>) -> (String, String) {
    let (mut request, mut reply) = (String::new(), String::new());
    for c in calls {
        for (out, text) in [(&mut request, &c.request), (&mut reply, &c.reply)] {
            if !out.is_empty() {
                out.push_str("\n\n");
            }
            out.push_str(&format!("[{}]\n{text}", c.kind));
        }
    }
    (request, reply)
}

/// The calls of each round: round 1 gets the calls before the first divergence
/// resolution (or global order) and that one; each later round one more.
fn calls_per_round(calls: &[Call], rounds: u32) -> Vec<Vec<&Call>> {
    let mut out: Vec<Vec<&Call>> = vec![Vec::new(); rounds as usize];
    let mut round = 0usize;
    for c in calls {
        if c.kind.closes_round() {
            if let Some(slot) = out.get_mut(round) {
                slot.push(c);
            }
            round += 1;
        } else {
            let last = out.len().saturating_sub(1);
            if let Some(slot) = out.get_mut(round.min(last)) {
                slot.push(c);
            }
        }
    }
    out
}

/// What the records of one negotiation share.
struct Negotiation<'a> {
    stamp: &'a Time,
    division_id: u32,
    group_id: u32,
    level: u8,
    reasoner: &'a str,
    rounds: u32,
    fallback: bool,
    violations: &'a [Vec<Violation>],
    calls: &'a [Call],
}

impl Negotiation<'_> {
    /// Rounds 1..=rounds, each with `pairs(last)`: its rule violations (if it was
    /// rejected), its share of the transcript, fallback and settled on the last.
    fn records(
        &self,
        pairs: impl Fn(bool) -> Vec<msg::PairConsistency>,
    ) -> Vec<msg::NegotiationRecord> {
        let per_round = calls_per_round(self.calls, self.rounds);
        (1..=self.rounds)
            .map(|round| {
                let last = round == self.rounds;
                let (request, reply) = transcript(per_round[round as usize - 1].iter().copied());
                msg::NegotiationRecord {
                    header: header(self.stamp.clone(), ""),
                    division_id: self.division_id,
                    group_id: self.group_id,
                    level: self.level,
                    round,
                    pairs: pairs(last),
                    rule_violations: self
                        .violations
                        .get(round as usize - 1)
                        .map(|v| v.iter().map(ToString::to_string).collect())
                        .unwrap_or_default(),
                    reasoner: self.reasoner.to_string(),
                    request,
                    reply,
                    fallback: last && self.fallback,
                    settled: last,
                }
            })
            .collect()
    }
}

fn pair_consistency(p: &PairOutcome, last: bool) -> msg::PairConsistency {
    let (a, b) = if p.a <= p.b {
        (&p.a, &p.b)
    } else {
        (&p.b, &p.a)
    };
    let for_a = p.votes.iter().filter(|v| v.first == *a).count();
    // Exact pairs are kept from round 1; the others settle in the last round.
    let decided = last || p.consistency == Consistency::Exact;
    msg::PairConsistency {
        vehicle_a: a.clone(),
        vehicle_b: b.clone(),
        consistency: consistency_code(p.consistency),
        a_first_share: if p.votes.is_empty() {
            f64::NAN
        } else {
            for_a as f64 / p.votes.len() as f64
        },
        decided_first: if decided {
            p.decision.first.clone()
        } else {
            String::new()
        },
    }
}

/// One record per round of a group's negotiation (none for 0 rounds). `calls` is the
/// transcript of the coordinator's reasoner during [`conclude`](v2x_core::negotiation::conclude).
pub fn intra_records(
    stamp: &Time,
    division_id: u32,
    group_id: u32,
    outcome: &IntraOutcome,
    reasoner: &str,
    calls: &[Call],
) -> Vec<msg::NegotiationRecord> {
    let n = Negotiation {
        stamp,
        division_id,
        group_id,
        level: msg::NegotiationRecord::LEVEL_INTRA_GROUP,
        reasoner,
        rounds: outcome.rounds,
        fallback: outcome.fallback,
        violations: &outcome.violations,
        calls,
    };
    n.records(|last| {
        outcome
            .pairs
            .iter()
            .map(|p| pair_consistency(p, last))
            .collect()
    })
}

/// One record per round of the inter-group negotiation (none for 0 rounds). Pair
/// consistency is an intra-group notion: `pairs` is empty.
pub fn inter_records(
    stamp: &Time,
    division_id: u32,
    outcome: &InterOutcome,
    reasoner: &str,
    calls: &[Call],
) -> Vec<msg::NegotiationRecord> {
    let n = Negotiation {
        stamp,
        division_id,
        group_id: 0,
        level: msg::NegotiationRecord::LEVEL_INTER_GROUP,
        reasoner,
        rounds: outcome.rounds,
        fallback: outcome.fallback,
        violations: &outcome.violations,
        calls,
    };
    n.records(|_| Vec::new())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::transcript::CallKind;

    #[test]
    fn transcripts_are_split_by_round() {
        let call = |kind, n: u32| Call {
            kind,
            request: format!("q{n}"),
            reply: format!("r{n}"),
        };
        let calls = vec![
            call(CallKind::Classify, 0),
            call(CallKind::Resolve, 1),
            call(CallKind::Resolve, 2),
        ];
        let rounds = calls_per_round(&calls, 2);
        assert_eq!(rounds[0].len(), 2);
        assert_eq!(rounds[1][0].request, "q2");
        let (req, rep) = transcript(rounds[0].iter().copied());
        assert_eq!(req, "[classify]\nq0\n\n[resolve]\nq1");
        assert_eq!(rep, "[classify]\nr0\n\n[resolve]\nr1");
        // A classification without any resolution belongs to round 1.
        assert_eq!(calls_per_round(&calls[..1], 1)[0].len(), 1);
    }
}
