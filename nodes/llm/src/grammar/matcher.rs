//! The byte matcher: a [`Matcher`] walks a compiled [`Grammar`] one byte at a time,
//! accepting exactly the prefixes of compact JSON documents the schema allows, and can
//! close any prefix ([`Matcher::completion`]). The decoder's token masks
//! ([`crate::constrain`]) are built from it.

use smallvec::SmallVec;

use super::compiled::{Grammar, Node, NodeId, SCALAR_TRIE};
use crate::error::{LlmError, LlmResult};

/// Frames kept inline in a matcher (deeper stacks spill to the heap).
const INLINE_FRAMES: usize = 12;
/// Longest integer / fraction / exponent the number grammars generate.
const MAX_INT_DIGITS: u8 = 18;
const MAX_EXP_DIGITS: u8 = 2;
const ANY_MAX_STRING: u32 = 512;

impl Grammar {
    /// A fresh matcher at the start of a document.
    pub fn matcher(&self) -> Matcher<'_> {
        let mut stack = SmallVec::new();
        stack.push(self.start(self.root, 0));
        Matcher { g: self, stack }
    }

    /// Whether `text` is exactly a complete document of this grammar (compact form).
    pub fn matches(&self, text: &str) -> bool {
        let mut m = self.matcher();
        text.bytes().all(|b| m.advance(b)) && m.is_complete()
    }

    fn start(&self, node: NodeId, used: u128) -> Frame {
        match &self.nodes[node as usize] {
            Node::Object { .. } => Frame::Object {
                node,
                part: 0,
                pos: 0,
            },
            Node::Array { .. } => Frame::Array {
                node,
                count: 0,
                used: 0,
                phase: Seq::Open,
            },
            Node::Literal { trie, .. } => Frame::Lit {
                trie: *trie,
                at: 0,
                used,
            },
            Node::String { min, max, .. } => Frame::Str(Str::new(*min, *max)),
            Node::Integer { min, .. } => Frame::Num {
                phase: Num::Start,
                n: 0,
                signed: min.is_none_or(|m| m < 0),
                int_only: true,
            },
            Node::Number { min, .. } => Frame::Num {
                phase: Num::Start,
                n: 0,
                signed: min.is_none_or(|m| m < 0.0),
                int_only: false,
            },
            Node::Any { depth, object_only } => Frame::AnyVal {
                depth: *depth,
                object_only: *object_only,
            },
        }
    }
}

/// Phases of arrays and of the generic object/array frames.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Seq {
    /// Nothing read yet: expects `[` (or `{`).
    Open,
    /// Right after the opening bracket.
    First,
    /// A child (item, or a generic object's key) is being read.
    Child,
    /// A generic object's value is being read.
    ValueChild,
    /// A key was read: expects `:` (generic objects only).
    Colon,
    /// After `:`: a value follows (generic objects only).
    Value,
    /// After a complete item: expects `,` or the closing bracket.
    After,
    /// After `,`: an item (or key) follows.
    Next,
}

/// Phases of the number grammar.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Num {
    Start,
    Minus,
    Zero,
    Int,
    Dot,
    Frac,
    E,
    ESign,
    Exp,
}

/// State inside a JSON string.
#[derive(Debug, Clone, Copy)]
struct Str {
    min: u32,
    max: u32,
    len: u32,
    open: bool,
    escape: bool,
    /// Continuation bytes still expected, and the allowed range of the next one.
    need: u8,
    lo: u8,
    hi: u8,
}

impl Str {
    fn new(min: u32, max: u32) -> Self {
        Self {
            min,
            max,
            len: 0,
            open: false,
            escape: false,
            need: 0,
            lo: 0x80,
            hi: 0xBF,
        }
    }

    fn lead(&mut self, need: u8, lo: u8, hi: u8) -> Step {
        if self.len >= self.max {
            return Step::Reject;
        }
        self.need = need;
        self.lo = lo;
        self.hi = hi;
        Step::Accept
    }

    fn step(&mut self, b: u8) -> Step {
        if !self.open {
            return if b == b'"' {
                self.open = true;
                Step::Accept
            } else {
                Step::Reject
            };
        }
        if self.need > 0 {
            if !(self.lo..=self.hi).contains(&b) {
                return Step::Reject;
            }
            self.need -= 1;
            (self.lo, self.hi) = (0x80, 0xBF);
            if self.need == 0 {
                self.len += 1;
            }
            return Step::Accept;
        }
        if self.escape {
            return if b"\"\\/bfnrt".contains(&b) {
                self.escape = false;
                self.len += 1;
                Step::Accept
            } else {
                Step::Reject
            };
        }
        match b {
            b'"' if self.len >= self.min => Step::Done(None),
            b'"' | 0x00..=0x1F => Step::Reject,
            b'\\' if self.len < self.max => {
                self.escape = true;
                Step::Accept
            }
            0x20..=0x7F if self.len < self.max && b != b'\\' => {
                self.len += 1;
                Step::Accept
            }
            0xC2..=0xDF => self.lead(1, 0x80, 0xBF),
            0xE0 => self.lead(2, 0xA0, 0xBF),
            0xE1..=0xEC | 0xEE | 0xEF => self.lead(2, 0x80, 0xBF),
            0xED => self.lead(2, 0x80, 0x9F),
            0xF0 => self.lead(3, 0x90, 0xBF),
            0xF1..=0xF3 => self.lead(3, 0x80, 0xBF),
            0xF4 => self.lead(3, 0x80, 0x8F),
            _ => Step::Reject,
        }
    }
}

/// One level of the matcher's stack.
#[derive(Debug, Clone, Copy)]
enum Frame {
    Object {
        node: NodeId,
        part: u32,
        pos: u32,
    },
    Array {
        node: NodeId,
        count: u32,
        used: u128,
        phase: Seq,
    },
    Lit {
        trie: u32,
        at: u32,
        used: u128,
    },
    Str(Str),
    Num {
        phase: Num,
        n: u8,
        signed: bool,
        int_only: bool,
    },
    /// A generic value whose kind is decided by its first byte.
    AnyVal {
        depth: u8,
        object_only: bool,
    },
    AnyObj {
        depth: u8,
        phase: Seq,
    },
    AnyArr {
        depth: u8,
        phase: Seq,
    },
}

/// What a frame does with a byte.
enum Step {
    /// Consumed; the frame goes on.
    Accept,
    /// Consumed; the frame is complete (with the literal alternative it matched).
    Done(Option<u16>),
    /// Not consumed: start this child and give it the byte.
    Push(Frame),
    /// Not consumed: replace this frame and give the new one the byte.
    Become(Frame),
    /// Not consumed: the frame is complete and the byte belongs to its parent.
    Pass(Option<u16>),
    Reject,
}

impl Frame {
    fn can_end(&self, g: &Grammar) -> bool {
        match *self {
            Frame::Lit { trie, at, used } => g.tries[trie as usize].open(at, used).is_some(),
            Frame::Num { phase, .. } => {
                matches!(phase, Num::Zero | Num::Int | Num::Frac | Num::Exp)
            }
            _ => false,
        }
    }

    fn step(&mut self, b: u8, g: &Grammar) -> Step {
        match self {
            Frame::Object { node, part, pos } => {
                let Node::Object { parts, close, .. } = &g.nodes[*node as usize] else {
                    unreachable!()
                };
                match parts.get(*part as usize) {
                    Some(p) if (*pos as usize) < p.prefix.len() => {
                        if p.prefix[*pos as usize] == b {
                            *pos += 1;
                            Step::Accept
                        } else {
                            Step::Reject
                        }
                    }
                    Some(p) => Step::Push(g.start(p.value, 0)),
                    None if close.get(*pos as usize) == Some(&b) => {
                        *pos += 1;
                        if *pos as usize == close.len() {
                            Step::Done(None)
                        } else {
                            Step::Accept
                        }
                    }
                    None => Step::Reject,
                }
            }
            Frame::Array {
                node,
                count,
                used,
                phase,
            } => {
                let Node::Array {
                    item,
                    min,
                    max,
                    unique,
                    after,
                    ..
                } = &g.nodes[*node as usize]
                else {
                    unreachable!()
                };
                // Items not available now: used ones, and those still waiting for a predecessor.
                let waiting = after
                    .iter()
                    .enumerate()
                    .filter(|(_, m)| *m & !*used != 0)
                    .fold(0u128, |m, (i, _)| m | 1 << i);
                let excluded = *used | waiting;
                let item_live = || {
                    !*unique || {
                        let Node::Literal { trie, .. } = &g.nodes[*item as usize] else {
                            unreachable!()
                        };
                        g.tries[*trie as usize].live(0, excluded)
                    }
                };
                match *phase {
                    Seq::Open if b == b'[' => {
                        *phase = Seq::First;
                        Step::Accept
                    }
                    Seq::First if b == b']' && *min == 0 => Step::Done(None),
                    Seq::First | Seq::Next if *count < *max => {
                        *phase = Seq::Child;
                        Step::Push(g.start(*item, excluded))
                    }
                    Seq::After if b == b',' && *count < *max && item_live() => {
                        *phase = Seq::Next;
                        Step::Accept
                    }
                    Seq::After if b == b']' && *count >= *min => Step::Done(None),
                    _ => Step::Reject,
                }
            }
            Frame::Lit { trie, at, used } => {
                let t = &g.tries[*trie as usize];
                let node = &t.nodes[*at as usize];
                if let Some(&(_, child)) = node.children.iter().find(|(c, _)| *c == b) {
                    if t.live(child, *used) {
                        *at = child;
                        let cn = &t.nodes[child as usize];
                        return if cn.children.is_empty() {
                            Step::Done(cn.alt)
                        } else {
                            Step::Accept
                        };
                    }
                }
                match t.open(*at, *used) {
                    Some(a) => Step::Pass(Some(a)),
                    None => Step::Reject,
                }
            }
            Frame::Str(s) => s.step(b),
            Frame::Num {
                phase,
                n,
                signed,
                int_only,
            } => {
                let digit = b.is_ascii_digit();
                let next = match (*phase, b) {
                    (Num::Start, b'-') if *signed => Some((Num::Minus, 0)),
                    (Num::Start | Num::Minus, b'0') => Some((Num::Zero, 0)),
                    (Num::Start | Num::Minus, b'1'..=b'9') => Some((Num::Int, 1)),
                    (Num::Int, _) if digit && *n < MAX_INT_DIGITS => Some((Num::Int, *n + 1)),
                    (Num::Zero | Num::Int, b'.') if !*int_only => Some((Num::Dot, 0)),
                    (Num::Dot, _) if digit => Some((Num::Frac, 1)),
                    (Num::Frac, _) if digit && *n < MAX_INT_DIGITS => Some((Num::Frac, *n + 1)),
                    (Num::Zero | Num::Int | Num::Frac, b'e' | b'E') if !*int_only => {
                        Some((Num::E, 0))
                    }
                    (Num::E, b'+' | b'-') => Some((Num::ESign, 0)),
                    (Num::E | Num::ESign, _) if digit => Some((Num::Exp, 1)),
                    (Num::Exp, _) if digit && *n < MAX_EXP_DIGITS => Some((Num::Exp, *n + 1)),
                    _ => None,
                };
                let ends = matches!(*phase, Num::Zero | Num::Int | Num::Frac | Num::Exp);
                match next {
                    Some((p, k)) => {
                        *phase = p;
                        *n = k;
                        Step::Accept
                    }
                    None if ends => Step::Pass(None),
                    None => Step::Reject,
                }
            }
            Frame::AnyVal { depth, object_only } => {
                let depth = *depth;
                match b {
                    b'{' if depth > 0 => Step::Become(Frame::AnyObj {
                        depth,
                        phase: Seq::Open,
                    }),
                    _ if *object_only => Step::Reject,
                    b'[' if depth > 0 => Step::Become(Frame::AnyArr {
                        depth,
                        phase: Seq::Open,
                    }),
                    b'"' => Step::Become(Frame::Str(Str::new(0, ANY_MAX_STRING))),
                    b'-' | b'0'..=b'9' => Step::Become(Frame::Num {
                        phase: Num::Start,
                        n: 0,
                        signed: true,
                        int_only: false,
                    }),
                    b't' | b'f' | b'n' => Step::Become(Frame::Lit {
                        trie: SCALAR_TRIE,
                        at: 0,
                        used: 0,
                    }),
                    _ => Step::Reject,
                }
            }
            Frame::AnyObj { depth, phase } => {
                let key = || Frame::Str(Str::new(0, ANY_MAX_STRING));
                match (*phase, b) {
                    (Seq::Open, b'{') => {
                        *phase = Seq::First;
                        Step::Accept
                    }
                    (Seq::First, b'}') | (Seq::After, b'}') => Step::Done(None),
                    (Seq::First | Seq::Next, b'"') => {
                        *phase = Seq::Child;
                        Step::Push(key())
                    }
                    (Seq::Colon, b':') => {
                        *phase = Seq::Value;
                        Step::Accept
                    }
                    (Seq::Value, _) => {
                        *phase = Seq::ValueChild;
                        Step::Push(Frame::AnyVal {
                            depth: *depth - 1,
                            object_only: false,
                        })
                    }
                    (Seq::After, b',') => {
                        *phase = Seq::Next;
                        Step::Accept
                    }
                    _ => Step::Reject,
                }
            }
            Frame::AnyArr { depth, phase } => match (*phase, b) {
                (Seq::Open, b'[') => {
                    *phase = Seq::First;
                    Step::Accept
                }
                (Seq::First, b']') | (Seq::After, b']') => Step::Done(None),
                (Seq::First | Seq::Next, _) => {
                    *phase = Seq::Child;
                    Step::Push(Frame::AnyVal {
                        depth: *depth - 1,
                        object_only: false,
                    })
                }
                (Seq::After, b',') => {
                    *phase = Seq::Next;
                    Step::Accept
                }
                _ => Step::Reject,
            },
        }
    }

    /// A child of this frame completed, matching literal alternative `alt` if any.
    fn child_done(&mut self, alt: Option<u16>, g: &Grammar) {
        match self {
            Frame::Object { part, pos, .. } => {
                *part += 1;
                *pos = 0;
            }
            Frame::Array {
                node,
                count,
                used,
                phase,
            } => {
                *count += 1;
                if let (Node::Array { unique: true, .. }, Some(a)) = (&g.nodes[*node as usize], alt)
                {
                    *used |= 1u128 << a;
                }
                *phase = Seq::After;
            }
            Frame::AnyObj { phase, .. } => {
                *phase = if *phase == Seq::Child {
                    Seq::Colon
                } else {
                    Seq::After
                };
            }
            Frame::AnyArr { phase, .. } => *phase = Seq::After,
            Frame::Lit { .. } | Frame::Str(_) | Frame::Num { .. } | Frame::AnyVal { .. } => {
                unreachable!("scalar frames have no children")
            }
        }
    }
}

/// A position inside a [`Grammar`]: decides which bytes may come next.
#[derive(Debug, Clone)]
pub struct Matcher<'g> {
    g: &'g Grammar,
    stack: SmallVec<[Frame; INLINE_FRAMES]>,
}

/// Byte preference of [`Matcher::completion`]: closers first, so it ends quickly.
const COMPLETION_ORDER: &[u8] = b"\"]}0,:";

impl<'g> Matcher<'g> {
    /// Feed one byte. `false` means the byte is not allowed here; the matcher is then
    /// spent and must be dropped (probe with a clone).
    pub fn advance(&mut self, b: u8) -> bool {
        loop {
            let Some(top) = self.stack.last_mut() else {
                return false;
            };
            match top.step(b, self.g) {
                Step::Accept => return true,
                Step::Done(alt) => {
                    self.pop(alt);
                    return true;
                }
                Step::Push(f) => self.stack.push(f),
                Step::Become(f) => *top = f,
                Step::Pass(alt) => self.pop(alt),
                Step::Reject => return false,
            }
        }
    }

    /// Drop the finished top frame and tell its parent.
    fn pop(&mut self, alt: Option<u16>) {
        self.stack.pop();
        if let Some(parent) = self.stack.last_mut() {
            parent.child_done(alt, self.g);
        }
    }

    /// Feed several bytes; `false` if any is refused (the matcher is then spent).
    pub fn advance_bytes(&mut self, bytes: &[u8]) -> bool {
        bytes.iter().all(|&b| self.advance(b))
    }

    /// Whether `bytes` would be accepted from here (leaves `self` unchanged).
    pub fn accepts(&self, bytes: &[u8]) -> bool {
        self.clone().advance_bytes(bytes)
    }

    /// The bytes so far form a complete document (more may still be possible, e.g. digits).
    pub fn is_complete(&self) -> bool {
        self.stack.iter().all(|f| f.can_end(self.g))
    }

    /// The document is complete and no further byte is possible.
    pub fn is_finished(&self) -> bool {
        self.stack.is_empty()
    }

    /// A short byte sequence that completes the document from here (used when the token
    /// budget runs out, so the reply still parses).
    pub fn completion(&self) -> LlmResult<Vec<u8>> {
        const STEP_LIMIT: usize = 1 << 16;
        let mut m = self.clone();
        let mut out = Vec::new();
        let order = COMPLETION_ORDER
            .iter()
            .copied()
            .chain((0x20u8..=0xFF).filter(|b| !COMPLETION_ORDER.contains(b)));
        let order: Vec<u8> = order.collect();
        while !m.is_complete() {
            if out.len() >= STEP_LIMIT {
                return Err(LlmError::Grammar(format!(
                    "no completion within {STEP_LIMIT} bytes"
                )));
            }
            let next = order.iter().copied().find_map(|b| {
                let mut probe = m.clone();
                probe.advance(b).then_some((b, probe))
            });
            let Some((b, probe)) = next else {
                return Err(LlmError::Grammar("dead end: no byte can follow".to_owned()));
            };
            out.push(b);
            m = probe;
        }
        Ok(out)
    }
}
