//! Schema compilation: a JSON schema (the subset in the [module docs](super)) into a
//! [`Grammar`]. Anything outside the subset is rejected with
//! [`LlmError::UnsupportedSchema`], never silently ignored.

use serde_json::Value;

use super::compiled::{Grammar, LitTrie, Node, NodeId, Part, MAX_UNIQUE_ALTS};
use crate::error::{LlmError, LlmResult};

/// Items generated for an array schema without `maxItems`.
pub const DEFAULT_MAX_ITEMS: u32 = 64;
/// Characters generated for a string schema without `maxLength`.
pub const DEFAULT_MAX_STRING: u32 = 256;
/// Nesting limit of [`Grammar::any_object`].
pub const ANY_MAX_DEPTH: u8 = 6;
/// Widest integer range that is decoded as an exact set of values.
const MAX_INT_RANGE: i64 = 1024;
/// Deepest schema nesting accepted.
const MAX_NESTING: usize = 24;

const ANNOTATIONS: &[&str] = &[
    "title",
    "description",
    "$schema",
    "$id",
    "$comment",
    "default",
    "examples",
];

impl Grammar {
    /// Compile a JSON schema (subset described in the module docs).
    pub fn from_schema(schema: &Value) -> LlmResult<Self> {
        let mut g = Self::empty();
        g.root = g.compile(schema, "#", 0)?;
        Ok(g)
    }

    /// The grammar of `json_object` mode: any JSON object.
    pub fn any_object() -> Self {
        let mut g = Self::empty();
        g.root = g.push(Node::Any {
            depth: ANY_MAX_DEPTH,
            object_only: true,
        });
        g
    }

    /// A grammar without nodes; trie [`SCALAR_TRIE`] is `true`/`false`/`null`.
    fn empty() -> Self {
        let texts = [b"true".to_vec(), b"false".to_vec(), b"null".to_vec()];
        Grammar {
            nodes: Vec::new(),
            tries: vec![LitTrie::new(&texts)],
            root: 0,
        }
    }

    fn push(&mut self, node: Node) -> NodeId {
        self.nodes.push(node);
        (self.nodes.len() - 1) as NodeId
    }

    fn literal(&mut self, values: Vec<Value>, path: &str) -> LlmResult<NodeId> {
        if values.is_empty() {
            return Err(LlmError::unsupported(
                path,
                "empty enum: no value can be generated",
            ));
        }
        let mut texts: Vec<Vec<u8>> = Vec::with_capacity(values.len());
        for v in &values {
            let t =
                serde_json::to_vec(v).map_err(|e| LlmError::unsupported(path, e.to_string()))?;
            if texts.contains(&t) {
                return Err(LlmError::unsupported(
                    path,
                    format!("duplicate enum value {v}"),
                ));
            }
            texts.push(t);
        }
        if texts.len() > u16::MAX as usize {
            return Err(LlmError::unsupported(
                path,
                "enum has more than 65535 values",
            ));
        }
        self.tries.push(LitTrie::new(&texts));
        let trie = (self.tries.len() - 1) as u32;
        Ok(self.push(Node::Literal { trie, values }))
    }

    fn compile(&mut self, s: &Value, path: &str, depth: usize) -> LlmResult<NodeId> {
        if depth >= MAX_NESTING {
            return Err(LlmError::unsupported(
                path,
                format!("nested deeper than {MAX_NESTING} levels"),
            ));
        }
        let obj = match s {
            Value::Object(o) => o,
            Value::Bool(true) => {
                return Ok(self.push(Node::Any {
                    depth: ANY_MAX_DEPTH,
                    object_only: false,
                }))
            }
            _ => return Err(LlmError::unsupported(path, "a schema must be an object")),
        };
        let known: &[&str] = &[
            "type",
            "enum",
            "const",
            "properties",
            "required",
            "additionalProperties",
            "items",
            "minItems",
            "maxItems",
            "uniqueItems",
            "minLength",
            "maxLength",
            "minimum",
            "maximum",
            "x-after",
        ];
        if let Some(k) = obj
            .keys()
            .find(|k| !known.contains(&k.as_str()) && !ANNOTATIONS.contains(&k.as_str()))
        {
            return Err(LlmError::unsupported(
                path,
                format!("keyword {k:?} is not supported"),
            ));
        }
        if let Some(c) = obj.get("const") {
            return self.literal(vec![c.clone()], path);
        }
        if let Some(e) = obj.get("enum") {
            let Value::Array(values) = e else {
                return Err(LlmError::unsupported(path, "enum must be an array"));
            };
            return self.literal(values.clone(), path);
        }
        let ty = match obj.get("type") {
            Some(Value::String(t)) => t.as_str(),
            Some(_) => return Err(LlmError::unsupported(path, "type must be a single string")),
            None => {
                return Err(LlmError::unsupported(
                    path,
                    "schema needs a type, enum or const",
                ))
            }
        };
        match ty {
            "object" => self.compile_object(obj, path, depth),
            "array" => self.compile_array(obj, path, depth),
            "string" => {
                let min = get_u32(obj, "minLength", path)?.unwrap_or(0);
                let limit = get_u32(obj, "maxLength", path)?;
                let max = limit.unwrap_or(DEFAULT_MAX_STRING.max(min));
                if min > max {
                    return Err(LlmError::unsupported(path, "minLength > maxLength"));
                }
                Ok(self.push(Node::String { min, max, limit }))
            }
            "integer" => {
                let min = get_i64(obj, "minimum", path)?;
                let max = get_i64(obj, "maximum", path)?;
                match (min, max) {
                    (Some(a), Some(b)) if a > b => {
                        Err(LlmError::unsupported(path, "minimum > maximum"))
                    }
                    (Some(a), Some(b)) if b - a < MAX_INT_RANGE => {
                        self.literal((a..=b).map(Value::from).collect(), path)
                    }
                    _ => Ok(self.push(Node::Integer { min, max })),
                }
            }
            "number" => {
                let min = obj
                    .get("minimum")
                    .map(|v| num(v, "minimum", path))
                    .transpose()?;
                let max = obj
                    .get("maximum")
                    .map(|v| num(v, "maximum", path))
                    .transpose()?;
                Ok(self.push(Node::Number { min, max }))
            }
            "boolean" => self.literal(vec![Value::Bool(true), Value::Bool(false)], path),
            "null" => self.literal(vec![Value::Null], path),
            other => Err(LlmError::unsupported(
                path,
                format!("type {other:?} is not supported"),
            )),
        }
    }

    fn compile_object(
        &mut self,
        obj: &serde_json::Map<String, Value>,
        path: &str,
        depth: usize,
    ) -> LlmResult<NodeId> {
        let closed = matches!(obj.get("additionalProperties"), Some(Value::Bool(false)));
        let props = match obj.get("properties") {
            // `{"type":"object"}` alone is any object (OpenAI's `json_object` mode).
            None if !closed && obj.get("required").is_none() => {
                return Ok(self.push(Node::Any {
                    depth: ANY_MAX_DEPTH,
                    object_only: true,
                }));
            }
            None => serde_json::Map::new(),
            Some(Value::Object(p)) => p.clone(),
            Some(_) => return Err(LlmError::unsupported(path, "properties must be an object")),
        };
        let mut order: Vec<String> = Vec::new();
        match obj.get("required") {
            None => {}
            Some(Value::Array(req)) => {
                for r in req {
                    let Value::String(k) = r else {
                        return Err(LlmError::unsupported(path, "required must list strings"));
                    };
                    if !props.contains_key(k) {
                        return Err(LlmError::unsupported(
                            path,
                            format!("required key {k:?} has no schema in properties"),
                        ));
                    }
                    if !order.contains(k) {
                        order.push(k.clone());
                    }
                }
            }
            Some(_) => return Err(LlmError::unsupported(path, "required must be an array")),
        }
        let n_required = order.len();
        order.extend(
            props
                .keys()
                .filter(|k| !order.contains(k))
                .cloned()
                .collect::<Vec<_>>(),
        );
        let additional = match obj.get("additionalProperties") {
            None | Some(Value::Bool(true)) | Some(Value::Object(_)) => true,
            Some(Value::Bool(false)) => false,
            Some(_) => {
                return Err(LlmError::unsupported(
                    path,
                    "additionalProperties must be a boolean or schema",
                ))
            }
        };
        let mut parts = Vec::with_capacity(order.len());
        for (i, key) in order.iter().enumerate() {
            let value =
                self.compile(&props[key], &format!("{path}/properties/{key}"), depth + 1)?;
            let mut prefix = if i == 0 { b"{".to_vec() } else { b",".to_vec() };
            prefix.extend(serde_json::to_vec(key).expect("a string serialises"));
            prefix.push(b':');
            parts.push(Part {
                prefix,
                key: key.clone(),
                value,
                required: i < n_required,
            });
        }
        let close = if parts.is_empty() {
            b"{}".to_vec()
        } else {
            b"}".to_vec()
        };
        Ok(self.push(Node::Object {
            parts,
            close,
            additional,
        }))
    }

    fn compile_array(
        &mut self,
        obj: &serde_json::Map<String, Value>,
        path: &str,
        depth: usize,
    ) -> LlmResult<NodeId> {
        let items = obj
            .get("items")
            .ok_or_else(|| LlmError::unsupported(path, "array schema needs items"))?;
        let item = self.compile(items, &format!("{path}/items"), depth + 1)?;
        let unique = matches!(obj.get("uniqueItems"), Some(Value::Bool(true)));
        let min = get_u32(obj, "minItems", path)?.unwrap_or(0);
        let limit = get_u32(obj, "maxItems", path)?;
        let mut max = limit.unwrap_or(DEFAULT_MAX_ITEMS.max(min));
        if unique {
            let Node::Literal { trie, values } = &self.nodes[item as usize] else {
                return Err(LlmError::unsupported(
                    path,
                    "uniqueItems needs items to be an enum, const or boolean",
                ));
            };
            if !self.tries[*trie as usize].masked {
                return Err(LlmError::unsupported(
                    path,
                    format!("uniqueItems supports at most {MAX_UNIQUE_ALTS} values"),
                ));
            }
            max = max.min(values.len() as u32);
            if min > max {
                return Err(LlmError::unsupported(
                    path,
                    "minItems exceeds the number of distinct values",
                ));
            }
        }
        if min > max {
            return Err(LlmError::unsupported(path, "minItems > maxItems"));
        }
        let after = match obj.get("x-after") {
            None => Vec::new(),
            Some(spec) if unique => self.precedence(item, spec, path)?,
            Some(_) => return Err(LlmError::unsupported(path, "x-after needs uniqueItems")),
        };
        Ok(self.push(Node::Array {
            item,
            min,
            max,
            limit,
            unique,
            after,
        }))
    }

    /// The predecessor masks of an `x-after` map over the string values of enum `item`.
    fn precedence(&self, item: NodeId, spec: &Value, path: &str) -> LlmResult<Vec<u128>> {
        let Node::Literal { values, .. } = &self.nodes[item as usize] else {
            return Err(LlmError::unsupported(path, "x-after needs enum items"));
        };
        let index = |id: &str| {
            values
                .iter()
                .position(|v| v.as_str() == Some(id))
                .ok_or_else(|| {
                    LlmError::unsupported(
                        path,
                        format!("x-after names {id:?}, which is not an item"),
                    )
                })
        };
        let Value::Object(map) = spec else {
            return Err(LlmError::unsupported(
                path,
                "x-after must map items to lists of items",
            ));
        };
        let mut after = vec![0u128; values.len()];
        for (later, earlier) in map {
            let i = index(later)?;
            let Value::Array(earlier) = earlier else {
                return Err(LlmError::unsupported(
                    path,
                    format!("x-after of {later:?} must be a list"),
                ));
            };
            for e in earlier {
                let e = e
                    .as_str()
                    .ok_or_else(|| LlmError::unsupported(path, "x-after lists item strings"))?;
                after[i] |= 1u128 << index(e)?;
            }
        }
        // Acyclic: repeatedly take the items whose predecessors are all taken.
        let all: u128 = if values.len() == 128 {
            u128::MAX
        } else {
            (1u128 << values.len()) - 1
        };
        let mut done = 0u128;
        while done != all {
            let ready = (0..values.len())
                .filter(|&i| done & (1 << i) == 0 && after[i] & !done == 0)
                .fold(0u128, |m, i| m | 1 << i);
            if ready == 0 {
                return Err(LlmError::unsupported(path, "x-after has a cycle"));
            }
            done |= ready;
        }
        Ok(after)
    }
}

fn get_u32(obj: &serde_json::Map<String, Value>, key: &str, path: &str) -> LlmResult<Option<u32>> {
    obj.get(key)
        .map(|v| {
            v.as_u64()
                .and_then(|n| u32::try_from(n).ok())
                .ok_or_else(|| {
                    LlmError::unsupported(path, format!("{key} must be a non-negative integer"))
                })
        })
        .transpose()
}

fn get_i64(obj: &serde_json::Map<String, Value>, key: &str, path: &str) -> LlmResult<Option<i64>> {
    obj.get(key)
        .map(|v| {
            v.as_i64()
                .ok_or_else(|| LlmError::unsupported(path, format!("{key} must be an integer")))
        })
        .transpose()
}

fn num(v: &Value, key: &str, path: &str) -> LlmResult<f64> {
    v.as_f64()
        .ok_or_else(|| LlmError::unsupported(path, format!("{key} must be a number")))
}
