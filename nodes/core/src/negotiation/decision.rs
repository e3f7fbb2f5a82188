//! What the negotiation decides: pairwise pass-order decisions and pass orders. Plain
//! data (serde) shared by the reasoner's requests and replies ([`super::reasoner`]) and
//! the rule checker ([`super::validate`]), so neither needs the other's module for them.

use serde::{Deserialize, Serialize};

/// A pairwise pass-order decision: `first` passes their conflict point(s) before `second`.
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct PairDecision {
    /// Passes first.
    pub first: String,
    /// Passes second.
    pub second: String,
}

impl PairDecision {
    /// `first` before `second`.
    pub fn new(first: impl Into<String>, second: impl Into<String>) -> Self {
        Self {
            first: first.into(),
            second: second.into(),
        }
    }

    /// Whether it decides the pair `{a, b}`.
    pub fn is_pair(&self, a: &str, b: &str) -> bool {
        (self.first == a && self.second == b) || (self.first == b && self.second == a)
    }
}

/// An unordered conflicting pair.
#[derive(Debug, Clone, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct VehiclePair {
    /// One vehicle.
    pub a: String,
    /// The other.
    pub b: String,
}

/// A group's agreed pass order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GroupOrder {
    /// Group index.
    pub group: usize,
    /// Its pass order.
    pub order: Vec<String>,
}

/// One entry of the global order.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct GlobalEntry {
    /// Vehicle id.
    pub id: String,
    /// Its group index.
    pub group: usize,
}
