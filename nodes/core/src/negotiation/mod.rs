//! Pass-order negotiation (paper Section III-B): intra-group V2V negotiation
//! ([`intra`]) and inter-group V2I negotiation at the roadside unit ([`inter`]), over
//! one [`Reasoner`] interface ([`reasoner`]) with a deterministic implementation
//! ([`rule::RuleReasoner`]) and a rule checker ([`validate`]); [`decision`] holds the
//! pairwise decisions and pass orders that the reasoner returns and the checker checks.
//!
//! # Rounds
//! The first negotiation of a group is round 1; each renegotiation after a rule
//! violation adds one, up to [`NegotiationOptions::max_renegotiations`] (20), so at most
//! 21 rounds. A lone vehicle needs no negotiation: 0 rounds. The inter-group
//! negotiation counts the same way; with a single group it is not needed (0 rounds).
//!
//! A reasoner that gives the same rejected answer twice in a row (the same rule-breaking
//! or unparsable reply), although the second request named its violations, is stuck (a
//! model at temperature 0 asked the same thing again answers the same): the negotiation
//! ends there, after the rounds made, as if the limit had been reached. Failed calls are
//! not answers. The cap of 20 is a limit, not a quota.
//!
//! # Fallback
//! When the limit is reached, the result is the **fallback order**: the topological order
//! of the decisions that are known to be sound (the exact-consensus pairs within a group;
//! the groups' own orders at the roadside unit) together with the physical precedences
//! (leaders before followers, zone holders first), ties broken by free-flow arrival time
//! and then by id. It is first-come-first-served wherever nothing else decides, it always
//! passes the checker, and the result says `fallback = true`. No order that fails the
//! checker ever leaves this module.

use std::future::Future;
use std::sync::Arc;
use std::task::{Context, Poll, Wake};

use serde::{Deserialize, Serialize};

use crate::kinematics::Limits;

pub mod decision;
pub mod inter;
pub mod intra;
pub mod reasoner;
pub mod rule;
pub mod validate;

pub use decision::{GlobalEntry, GroupOrder, PairDecision, VehiclePair};
pub use inter::{negotiate_global, InterOutcome};
pub use intra::{conclude, negotiate_group, viewpoint_request, IntraOutcome, PairOutcome};
pub use reasoner::{
    parse_reply, Consistency, ConsistencyReply, ConsistencyRequest, GlobalOrderReply,
    GlobalOrderRequest, PairClass, PairVotes, Reasoner, ReasonerError, ResolveReply,
    ResolveRequest, ViewpointReply, ViewpointRequest, Vote,
};
pub use rule::RuleReasoner;
pub use validate::Violation;

/// The paper's cap on renegotiations.
pub const MAX_RENEGOTIATIONS: u32 = 20;

/// Options of the negotiation protocol.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct NegotiationOptions {
    /// Renegotiations allowed after the first round.
    pub max_renegotiations: u32,
    /// Hardest braking (m/s^2) used to decide whether a vehicle can still stop before
    /// a zone (see [`Situation::forced_precedence`](crate::conflict::Situation::forced_precedence));
    /// keep it equal to the planner's `limits.brake_max`.
    pub brake_max: f64,
}

impl Default for NegotiationOptions {
    fn default() -> Self {
        Self {
            max_renegotiations: MAX_RENEGOTIATIONS,
            brake_max: Limits::default().brake_max,
        }
    }
}

/// Whether a reasoner is stuck: each rejected answer compared with the one before. An
/// answer is a reply that broke a rule or one that did not parse
/// ([`ReasonerError::Parse`]: a reasoner that checks replies itself reports a rule-breaking
/// one so); a call that failed is no answer and breaks the run.
#[derive(Debug, Default)]
struct Repeats(Option<String>);

impl Repeats {
    /// Notes a rejected answer (`key` tells answers apart); true if it is the one before.
    fn again(&mut self, key: String) -> bool {
        let same = self.0.as_ref() == Some(&key);
        self.0 = Some(key);
        same
    }

    /// Notes a call that returned `error`; true if it is the answer before, unparsed again.
    fn failed(&mut self, error: &ReasonerError) -> bool {
        match error {
            ReasonerError::Parse(m) => self.again(format!("unparsable: {m}")),
            ReasonerError::Unavailable(_) | ReasonerError::Failed(_) => {
                self.0 = None;
                false
            }
        }
    }
}

/// Runs a future to completion on the current thread. Enough for the deterministic
/// reasoner and for callers without an async runtime.
pub fn block_on<F: Future>(fut: F) -> F::Output {
    struct Unpark(std::thread::Thread);
    impl Wake for Unpark {
        fn wake(self: Arc<Self>) {
            self.0.unpark();
        }
    }
    let waker = Arc::new(Unpark(std::thread::current())).into();
    let mut cx = Context::from_waker(&waker);
    let mut fut = std::pin::pin!(fut);
    loop {
        match fut.as_mut().poll(&mut cx) {
            Poll::Ready(v) => return v,
            Poll::Pending => std::thread::park(),
        }
    }
}
