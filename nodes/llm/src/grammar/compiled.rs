//! The compiled form of a reply schema: a flat arena of [`Node`]s and the byte tries of
//! its literal alternatives. `schema` writes it; `matcher` walks it byte by byte and
//! `validate` checks parsed values against it, so the three share
//! this one representation and nothing else.

use serde_json::Value;

/// Most alternatives of an enum used with `uniqueItems` (bit mask width).
pub(super) const MAX_UNIQUE_ALTS: usize = 128;

/// Index of a node in [`Grammar`]'s arena.
pub(super) type NodeId = u32;
/// Index of the `true`/`false`/`null` trie that generic values use.
pub(super) const SCALAR_TRIE: u32 = 0;

/// One property of an object node, with the fixed text that introduces it.
#[derive(Debug, Clone)]
pub(super) struct Part {
    /// Fixed text before the value: `{"key":` for the first property, `,"key":` after.
    pub(super) prefix: Vec<u8>,
    pub(super) key: String,
    pub(super) value: NodeId,
    pub(super) required: bool,
}

/// One node of the grammar: what may come at one place of the document.
#[derive(Debug, Clone)]
pub(super) enum Node {
    Object {
        parts: Vec<Part>,
        close: Vec<u8>,
        additional: bool,
    },
    /// `max` bounds generation; `limit` is the schema's own `maxItems`, if any;
    /// `after[i]` is the mask of items that must precede item `i` (`x-after`).
    Array {
        item: NodeId,
        min: u32,
        max: u32,
        limit: Option<u32>,
        unique: bool,
        after: Vec<u128>,
    },
    Literal {
        trie: u32,
        values: Vec<Value>,
    },
    String {
        min: u32,
        max: u32,
        limit: Option<u32>,
    },
    Integer {
        min: Option<i64>,
        max: Option<i64>,
    },
    Number {
        min: Option<f64>,
        max: Option<f64>,
    },
    /// Any JSON value (`object_only`: any object), at most `depth` levels deep.
    Any {
        depth: u8,
        object_only: bool,
    },
}

/// A byte trie over the JSON texts of a set of literal alternatives.
#[derive(Debug, Clone)]
pub(super) struct LitTrie {
    pub(super) nodes: Vec<LitNode>,
    /// Whether `mask` is maintained (at most 128 alternatives).
    pub(super) masked: bool,
}

/// One trie node: the bytes that may follow and the alternatives it ends or leads to.
#[derive(Debug, Clone, Default)]
pub(super) struct LitNode {
    pub(super) children: Vec<(u8, u32)>,
    /// The alternative that ends here.
    pub(super) alt: Option<u16>,
    /// Alternatives ending in this subtree (bit i = alternative i), if `masked`.
    pub(super) mask: u128,
}

impl LitTrie {
    pub(super) fn new(texts: &[Vec<u8>]) -> Self {
        let masked = texts.len() <= MAX_UNIQUE_ALTS;
        let mut nodes = vec![LitNode::default()];
        for (alt, text) in texts.iter().enumerate() {
            let bit = if masked { 1u128 << alt } else { 0 };
            let mut at = 0usize;
            nodes[0].mask |= bit;
            for &b in text {
                let next = match nodes[at].children.iter().find(|(c, _)| *c == b) {
                    Some(&(_, n)) => n as usize,
                    None => {
                        nodes.push(LitNode::default());
                        let n = nodes.len() - 1;
                        nodes[at].children.push((b, n as u32));
                        n
                    }
                };
                at = next;
                nodes[at].mask |= bit;
            }
            nodes[at].alt = Some(alt as u16);
        }
        Self { nodes, masked }
    }

    pub(super) fn live(&self, node: u32, used: u128) -> bool {
        !self.masked || self.nodes[node as usize].mask & !used != 0
    }

    pub(super) fn open(&self, node: u32, used: u128) -> Option<u16> {
        self.nodes[node as usize]
            .alt
            .filter(|&a| !self.masked || used & (1u128 << a) == 0)
    }
}

/// A compiled reply schema.
#[derive(Debug, Clone)]
pub struct Grammar {
    pub(super) nodes: Vec<Node>,
    pub(super) tries: Vec<LitTrie>,
    pub(super) root: NodeId,
}
