//! Validation of a parsed JSON value against a compiled [`Grammar`] (any formatting, any
//! key order): the LLM reasoner checks every reply with it, whether or not the server
//! constrained its output, and the tests check the matcher's walks with it.

use serde_json::Value;

use super::compiled::{Grammar, Node, NodeId};

impl Grammar {
    /// Check a parsed JSON value against the schema (any formatting, any key order).
    /// On failure, the error names the JSON path and the violated constraint.
    pub fn validate(&self, value: &Value) -> Result<(), String> {
        self.validate_node(self.root, value, "$")
    }

    fn validate_node(&self, node: NodeId, v: &Value, path: &str) -> Result<(), String> {
        match &self.nodes[node as usize] {
            Node::Object {
                parts, additional, ..
            } => {
                let Value::Object(o) = v else {
                    return Err(format!("{path}: expected an object"));
                };
                for p in parts {
                    match o.get(&p.key) {
                        Some(x) => self.validate_node(p.value, x, &format!("{path}.{}", p.key))?,
                        None if p.required => {
                            return Err(format!("{path}: missing key {:?}", p.key))
                        }
                        None => {}
                    }
                }
                if !additional {
                    if let Some(k) = o.keys().find(|k| !parts.iter().any(|p| &p.key == *k)) {
                        return Err(format!("{path}: unexpected key {k:?}"));
                    }
                }
                Ok(())
            }
            Node::Array {
                item,
                min,
                limit,
                unique,
                after,
                ..
            } => {
                let Value::Array(a) = v else {
                    return Err(format!("{path}: expected an array"));
                };
                let n = a.len() as u64;
                if n < u64::from(*min) || limit.is_some_and(|m| n > u64::from(m)) {
                    let max = limit.map_or("".to_owned(), |m| m.to_string());
                    return Err(format!("{path}: {n} items, expected {min}..={max}"));
                }
                for (i, x) in a.iter().enumerate() {
                    self.validate_node(*item, x, &format!("{path}[{i}]"))?;
                    if *unique && a[..i].contains(x) {
                        return Err(format!("{path}[{i}]: duplicate item {x}"));
                    }
                }
                if let (false, Node::Literal { values, .. }) =
                    (after.is_empty(), &self.nodes[*item as usize])
                {
                    for (i, x) in a.iter().enumerate() {
                        let k = values.iter().position(|v| v == x).unwrap_or_default();
                        if let Some(e) = (0..values.len())
                            .find(|&e| after[k] & (1 << e) != 0 && !a[..i].contains(&values[e]))
                        {
                            return Err(format!("{path}[{i}]: {x} must come after {}", values[e]));
                        }
                    }
                }
                Ok(())
            }
            Node::Literal { values, .. } => {
                if values.contains(v) {
                    Ok(())
                } else {
                    let allowed: Vec<String> =
                        values.iter().take(12).map(Value::to_string).collect();
                    Err(format!(
                        "{path}: {v} is not one of [{}{}]",
                        allowed.join(", "),
                        if values.len() > 12 { ", ..." } else { "" }
                    ))
                }
            }
            Node::String { min, limit, .. } => {
                let Value::String(s) = v else {
                    return Err(format!("{path}: expected a string"));
                };
                let n = s.chars().count() as u64;
                if n < u64::from(*min) || limit.is_some_and(|m| n > u64::from(m)) {
                    return Err(format!(
                        "{path}: string of {n} characters, expected {min}..={}",
                        limit.map_or("".to_owned(), |m| m.to_string())
                    ));
                }
                Ok(())
            }
            Node::Integer { min, max } => {
                let Some(i) = v.as_i64() else {
                    return Err(format!("{path}: expected an integer, got {v}"));
                };
                if min.is_some_and(|m| i < m) || max.is_some_and(|m| i > m) {
                    return Err(format!("{path}: {i} outside [{min:?}, {max:?}]"));
                }
                Ok(())
            }
            Node::Number { min, max } => {
                let Some(x) = v.as_f64() else {
                    return Err(format!("{path}: expected a number, got {v}"));
                };
                if min.is_some_and(|m| x < m) || max.is_some_and(|m| x > m) {
                    return Err(format!("{path}: {x} outside [{min:?}, {max:?}]"));
                }
                Ok(())
            }
            Node::Any { object_only, .. } => {
                if *object_only && !v.is_object() {
                    return Err(format!("{path}: expected an object"));
                }
                Ok(())
            }
        }
    }
}
