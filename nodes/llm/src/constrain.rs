//! Token masks for constrained decoding: which vocabulary entries keep the output a valid
//! prefix of the grammar.
//!
//! The vocabulary is stored as a byte trie. Walking it depth-first with a clone of the
//! [`Matcher`] per trie edge prunes every token that shares a refused prefix at once, so
//! in the typical state (inside fixed keys or an enum of ids) only a few hundred trie
//! nodes are visited out of the ~150k of a 49k-token vocabulary.

use crate::grammar::Matcher;

#[derive(Debug, Clone, Copy)]
struct TrieNode {
    /// Range of this node's outgoing edges in `edges`.
    edges: (u32, u32),
    /// Range of the tokens ending at this node in `ends`.
    ends: (u32, u32),
}

/// The byte trie of a tokenizer's vocabulary (special tokens excluded).
#[derive(Debug, Clone)]
pub struct TokenTrie {
    nodes: Vec<TrieNode>,
    edges: Vec<(u8, u32)>,
    ends: Vec<u32>,
    vocab_size: usize,
}

impl TokenTrie {
    /// Build from `(token id, raw bytes)` pairs. Tokens with no bytes are skipped (they
    /// could never advance the output).
    pub fn new(tokens: impl IntoIterator<Item = (u32, Vec<u8>)>) -> Self {
        // Build with sorted child lists, then lay nodes out breadth-first.
        #[derive(Default)]
        struct Building {
            children: Vec<(u8, usize)>,
            ends: Vec<u32>,
        }
        let mut b = vec![Building::default()];
        let mut vocab_size = 0usize;
        for (id, bytes) in tokens {
            vocab_size = vocab_size.max(id as usize + 1);
            if bytes.is_empty() {
                continue;
            }
            let mut at = 0usize;
            for byte in bytes {
                at = match b[at].children.binary_search_by_key(&byte, |&(c, _)| c) {
                    Ok(i) => b[at].children[i].1,
                    Err(i) => {
                        b.push(Building::default());
                        let n = b.len() - 1;
                        b[at].children.insert(i, (byte, n));
                        n
                    }
                };
            }
            b[at].ends.push(id);
        }
        let mut nodes = Vec::with_capacity(b.len());
        let mut edges = Vec::with_capacity(b.len());
        let mut ends = Vec::new();
        // Breadth-first renumbering keeps a node's edges contiguous.
        let mut order = vec![0usize];
        let mut new_id = vec![0u32; b.len()];
        let mut i = 0;
        while i < order.len() {
            let old = order[i];
            new_id[old] = i as u32;
            order.extend(b[old].children.iter().map(|&(_, c)| c));
            i += 1;
        }
        for &old in &order {
            let e0 = edges.len() as u32;
            edges.extend(b[old].children.iter().map(|&(c, child)| (c, child as u32)));
            let t0 = ends.len() as u32;
            ends.extend(&b[old].ends);
            nodes.push(TrieNode {
                edges: (e0, edges.len() as u32),
                ends: (t0, ends.len() as u32),
            });
        }
        for e in &mut edges {
            e.1 = new_id[e.1 as usize];
        }
        Self {
            nodes,
            edges,
            ends,
            vocab_size,
        }
    }

    /// One past the largest token id given to [`TokenTrie::new`].
    pub fn vocab_size(&self) -> usize {
        self.vocab_size
    }

    /// Number of trie nodes (for diagnostics).
    pub fn len(&self) -> usize {
        self.nodes.len()
    }

    /// Whether the trie holds no token (only its root).
    pub fn is_empty(&self) -> bool {
        self.nodes.len() <= 1
    }

    /// Append to `out` every token whose bytes the matcher accepts from its current state.
    pub fn allowed(&self, matcher: &Matcher<'_>, out: &mut Vec<u32>) {
        let mut stack = vec![(0u32, matcher.clone())];
        while let Some((node, m)) = stack.pop() {
            let n = self.nodes[node as usize];
            for &(byte, child) in &self.edges[n.edges.0 as usize..n.edges.1 as usize] {
                let mut next = m.clone();
                if !next.advance(byte) {
                    continue;
                }
                let c = self.nodes[child as usize];
                out.extend_from_slice(&self.ends[c.ends.0 as usize..c.ends.1 as usize]);
                if c.edges.0 < c.edges.1 {
                    stack.push((child, next));
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use rand::rngs::StdRng;
    use rand::{Rng, SeedableRng};
    use serde_json::json;

    use super::*;
    use crate::grammar::Grammar;

    /// A toy vocabulary: all single bytes plus multi-byte pieces typical of BPE output.
    fn vocab() -> Vec<Vec<u8>> {
        let mut v: Vec<Vec<u8>> = (0u8..=255).map(|b| vec![b]).collect();
        for piece in [
            "{\"", "\":", "\":\"", "\",\"", "\"}", "\"]", "\"]}", "[\"", "\",", "veh", "veh1",
            "veh2", "veh3", "order", "first", "true", "false", "12", " {", "\n", "}\n", "ve",
            "h1\"", "h2\",\"", "rst\":\"",
        ] {
            v.push(piece.as_bytes().to_vec());
        }
        v
    }

    fn brute_force(m: &Matcher<'_>, vocab: &[Vec<u8>]) -> Vec<u32> {
        (0..vocab.len() as u32)
            .filter(|&i| m.accepts(&vocab[i as usize]))
            .collect()
    }

    #[test]
    fn trie_mask_equals_brute_force_along_random_decodes() {
        let vocab = vocab();
        let trie = TokenTrie::new(
            vocab
                .iter()
                .cloned()
                .enumerate()
                .map(|(i, b)| (i as u32, b)),
        );
        assert_eq!(trie.vocab_size(), vocab.len());
        let schema = json!({
            "type": "object",
            "properties": {
                "order": {"type": "array", "items": {"enum": ["veh1", "veh2", "veh3"]}, "minItems": 3, "maxItems": 3, "uniqueItems": true},
                "first": {"enum": ["veh1", "veh2"]},
                "n": {"type": "integer", "minimum": 0, "maximum": 12}
            },
            "required": ["order", "first", "n"]
        });
        let g = Grammar::from_schema(&schema).unwrap();
        for seed in 0..50u64 {
            let mut rng = StdRng::seed_from_u64(seed);
            let mut m = g.matcher();
            let mut text = Vec::new();
            while !m.is_finished() {
                let mut allowed = Vec::new();
                trie.allowed(&m, &mut allowed);
                allowed.sort_unstable();
                assert_eq!(
                    allowed,
                    brute_force(&m, &vocab),
                    "after {:?}",
                    String::from_utf8_lossy(&text)
                );
                if allowed.is_empty() {
                    assert!(m.is_complete());
                    break;
                }
                let t = allowed[rng.random_range(0..allowed.len())];
                assert!(m.advance_bytes(&vocab[t as usize]));
                text.extend(&vocab[t as usize]);
            }
            let v: serde_json::Value = serde_json::from_slice(&text).unwrap();
            g.validate(&v).unwrap();
            let order = v["order"].as_array().unwrap();
            let mut ids: Vec<&str> = order.iter().map(|x| x.as_str().unwrap()).collect();
            ids.sort_unstable();
            assert_eq!(ids, ["veh1", "veh2", "veh3"]);
        }
    }
}
