//! Schemas for servers that do not know the `x-` extensions. [`strip_extensions`] drops
//! them; [`lower_extensions`] first says in standard keywords what it can: a permutation
//! with `x-after` becomes the `enum` of its admissible orders, so a server that turns
//! `enum` into a grammar (llama.cpp and llama-cpp-python do) keeps the precedences by
//! construction instead of leaving them to the prompt and the validator.

use serde_json::{Map, Value};

/// Most admissible orders [`lower_extensions`] spells out (every order of 5 vehicles);
/// beyond it the precedences go to the prompt and the validator only.
pub const MAX_LOWERED_ORDERS: usize = 120;

/// A copy of `schema` without the `x-` extension keywords (for remote servers).
pub fn strip_extensions(schema: &Value) -> Value {
    map_objects(schema, &|_| None)
}

/// A copy of `schema` in standard keywords: every unique string-enum permutation with an
/// `x-after` that admits at most `max_orders` orders becomes `{"enum": [orders]}`; other
/// `x-` keywords are dropped, as by [`strip_extensions`].
pub fn lower_extensions(schema: &Value, max_orders: usize) -> Value {
    map_objects(schema, &|o| {
        admissible_orders(o, max_orders).map(|orders| {
            let orders = orders
                .into_iter()
                .map(|o| Value::Array(o.into_iter().map(Value::from).collect()))
                .collect();
            Value::Object(Map::from_iter([("enum".to_owned(), Value::Array(orders))]))
        })
    })
}

/// `schema` with each object either replaced by `replace` or kept without its `x-` keys.
fn map_objects(schema: &Value, replace: &dyn Fn(&Map<String, Value>) -> Option<Value>) -> Value {
    match schema {
        Value::Object(o) => replace(o).unwrap_or_else(|| {
            Value::Object(
                o.iter()
                    .filter(|(k, _)| !k.starts_with("x-"))
                    .map(|(k, v)| (k.clone(), map_objects(v, replace)))
                    .collect(),
            )
        }),
        Value::Array(a) => Value::Array(a.iter().map(|v| map_objects(v, replace)).collect()),
        other => other.clone(),
    }
}

/// The orders an `{"type":"array","items":{"enum":[ids]},"minItems":n,"maxItems":n,
/// "uniqueItems":true,"x-after":{..}}` admits, in lexicographic order of item positions;
/// `None` if `o` is not such a schema (malformed or cyclic ones included: the compiler
/// reports those) or admits more than `limit` orders.
fn admissible_orders(o: &Map<String, Value>, limit: usize) -> Option<Vec<Vec<String>>> {
    let after = o.get("x-after")?.as_object()?;
    let ids: Vec<&str> = o
        .get("items")?
        .get("enum")?
        .as_array()?
        .iter()
        .map(Value::as_str)
        .collect::<Option<_>>()?;
    let n = ids.len() as u64;
    let full = |k: &str| o.get(k).and_then(Value::as_u64) == Some(n);
    if o.get("uniqueItems") != Some(&Value::Bool(true)) || !full("minItems") || !full("maxItems") {
        return None;
    }
    let index = |id: &Value| ids.iter().position(|x| Some(*x) == id.as_str());
    let mut before = vec![Vec::new(); ids.len()];
    for (later, earlier) in after {
        let later = index(&Value::from(later.as_str()))?;
        for e in earlier.as_array()? {
            before[later].push(index(e)?);
        }
    }
    let mut orders = Vec::new();
    let mut prefix = Vec::with_capacity(ids.len());
    let mut placed = vec![false; ids.len()];
    let complete = extend(&before, &mut prefix, &mut placed, &mut orders, limit);
    (complete && !orders.is_empty()).then(|| {
        orders
            .into_iter()
            .map(|o: Vec<usize>| o.into_iter().map(|i| ids[i].to_owned()).collect())
            .collect()
    })
}

/// Adds every completion of `prefix` to `out`; false as soon as `out` would exceed
/// `limit` (a cyclic `before` completes nothing).
fn extend(
    before: &[Vec<usize>],
    prefix: &mut Vec<usize>,
    placed: &mut [bool],
    out: &mut Vec<Vec<usize>>,
    limit: usize,
) -> bool {
    if prefix.len() == before.len() {
        out.push(prefix.clone());
        return out.len() <= limit;
    }
    for i in 0..before.len() {
        if placed[i] || before[i].iter().any(|&p| !placed[p]) {
            continue;
        }
        placed[i] = true;
        prefix.push(i);
        let ok = extend(before, prefix, placed, out, limit);
        prefix.pop();
        placed[i] = false;
        if !ok {
            return false;
        }
    }
    true
}

#[cfg(test)]
mod tests {
    use serde_json::json;

    use super::*;
    use crate::grammar::Grammar;

    fn permutation(ids: &[&str], after: Value) -> Value {
        let n = ids.len();
        json!({"type": "array", "items": {"enum": ids}, "minItems": n, "maxItems": n,
               "uniqueItems": true, "x-after": after})
    }

    /// Counted by hand: c after a and b leaves a,b in either order, then c, with d
    /// anywhere: 2 orders of a,b,c times 4 places for d = 8.
    #[test]
    fn precedences_become_the_enum_of_the_admissible_orders() {
        let s = permutation(&["a", "b", "c", "d"], json!({"c": ["a", "b"]}));
        let lowered = lower_extensions(&json!({"properties": {"order": s.clone()}}), 120);
        let orders = lowered["properties"]["order"]["enum"].as_array().unwrap();
        assert_eq!(orders.len(), 8);
        assert_eq!(orders[0], json!(["a", "b", "c", "d"]));
        let g = Grammar::from_schema(&s).unwrap();
        for o in orders {
            assert!(g.validate(o).is_ok(), "{o} keeps the precedences");
        }
        assert!(!orders.contains(&json!(["c", "a", "b", "d"])));
        assert_eq!(
            lowered["properties"]["order"].as_object().unwrap().len(),
            1,
            "only the enum is left"
        );
    }

    #[test]
    fn too_many_orders_or_no_permutation_are_only_stripped() {
        let free = permutation(&["a", "b", "c", "d", "e", "f"], json!({}));
        assert_eq!(lower_extensions(&free, 120), strip_extensions(&free));
        assert!(
            lower_extensions(&free, 720)["enum"]
                .as_array()
                .unwrap()
                .len()
                == 720
        );
        let mut partial = permutation(&["a", "b", "c"], json!({"b": ["a"]}));
        partial["minItems"] = json!(2);
        assert_eq!(lower_extensions(&partial, 120), strip_extensions(&partial));
        let cyclic = permutation(&["a", "b"], json!({"a": ["b"], "b": ["a"]}));
        assert_eq!(lower_extensions(&cyclic, 120), strip_extensions(&cyclic));
        let unknown = permutation(&["a", "b"], json!({"z": ["a"]}));
        assert_eq!(lower_extensions(&unknown, 120), strip_extensions(&unknown));
    }

    #[test]
    fn stripping_removes_every_extension_keyword() {
        let stripped = strip_extensions(&json!({"a": {"x-after": {}, "b": [{"x-y": 1, "c": 2}]}}));
        assert_eq!(stripped, json!({"a": {"b": [{"c": 2}]}}));
    }
}
