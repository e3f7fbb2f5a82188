//! End-to-end tests of the grammar: schemas compiled, walked by the matcher, and the
//! walks checked by the validator and by serde_json.

use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use serde_json::{json, Value};

use super::*;

fn ids(n: usize) -> Vec<String> {
    (1..=n).map(|i| format!("veh{i}")).collect()
}

fn order_schema(n: usize) -> Value {
    json!({
        "type": "object",
        "properties": {
            "order": {"type": "array", "items": {"enum": ids(n)}, "minItems": n, "maxItems": n, "uniqueItems": true}
        },
        "required": ["order"],
        "additionalProperties": false
    })
}

/// Schemas of the shapes the reasoners use, plus the generic ones.
fn schemas() -> Vec<Value> {
    vec![
        order_schema(1),
        order_schema(5),
        json!({
            "type": "object",
            "properties": {
                "veh1|veh2": {"enum": ["veh1", "veh2"]},
                "veh2|veh3": {"enum": ["veh2", "veh3"]},
                "ok": {"type": "boolean"},
                "rounds": {"type": "integer", "minimum": 0, "maximum": 21}
            },
            "required": ["veh1|veh2", "veh2|veh3", "ok", "rounds"]
        }),
        json!({
            "type": "object",
            "properties": {
                "pairs": {
                    "type": "array",
                    "items": {
                        "type": "object",
                        "properties": {"first": {"enum": ids(3)}, "second": {"enum": ids(3)}, "class": {"enum": ["exact", "basic", "none"]}},
                        "required": ["first", "second", "class"]
                    },
                    "minItems": 1, "maxItems": 3
                },
                "note": {"type": "string", "maxLength": 20},
                "score": {"type": "number"},
                "n": {"type": "integer"},
                "nothing": {"type": "null"},
                "k": {"const": {"a": [1, 2]}}
            },
            "required": ["pairs"]
        }),
        json!({"type": "array", "items": {"type": "integer", "minimum": 0, "maximum": 12}, "maxItems": 4}),
        json!({"type": "object", "properties": {"x": true}, "required": ["x"]}),
    ]
}

/// Walk from the start choosing uniformly among all allowed bytes; stop when finished
/// or, after `budget` bytes, close with `completion()`.
fn random_document(g: &Grammar, rng: &mut StdRng, budget: usize) -> String {
    let mut m = g.matcher();
    let mut out = Vec::new();
    while !m.is_finished() && out.len() < budget {
        if m.is_complete() && rng.random_bool(0.3) {
            break;
        }
        let allowed: Vec<u8> = (0u8..=255).filter(|&b| m.accepts(&[b])).collect();
        assert!(
            !allowed.is_empty() || m.is_complete(),
            "dead end after {:?}",
            String::from_utf8_lossy(&out)
        );
        if allowed.is_empty() {
            break;
        }
        let b = allowed[rng.random_range(0..allowed.len())];
        assert!(m.advance(b));
        out.push(b);
    }
    out.extend(m.completion().expect("completion"));
    String::from_utf8(out).expect("valid UTF-8")
}

#[test]
fn every_random_walk_parses_and_validates() {
    for (k, schema) in schemas().iter().enumerate() {
        let g = Grammar::from_schema(schema).unwrap();
        for seed in 0..200u64 {
            let mut rng = StdRng::seed_from_u64(seed * 31 + k as u64);
            let budget = rng.random_range(0..120);
            let text = random_document(&g, &mut rng, budget);
            let v: Value =
                serde_json::from_str(&text).unwrap_or_else(|e| panic!("schema {k}: {text:?}: {e}"));
            g.validate(&v)
                .unwrap_or_else(|e| panic!("schema {k}: {text:?}: {e}"));
            assert!(g.matches(&text), "schema {k}: {text:?}");
        }
    }
}

#[test]
fn any_object_walks_parse() {
    let g = Grammar::any_object();
    for seed in 0..200u64 {
        let mut rng = StdRng::seed_from_u64(seed);
        let budget = rng.random_range(0..200);
        let text = random_document(&g, &mut rng, budget);
        let v: Value = serde_json::from_str(&text).unwrap_or_else(|e| panic!("{text:?}: {e}"));
        assert!(v.is_object(), "{text}");
    }
    assert!(!g.matches("[1]"));
    assert!(g.matches(r#"{"a":[1,-2.5e3,"x\n",{"b":null}],"c":true}"#));
}

#[test]
fn unique_array_is_a_permutation_of_the_ids() {
    let g = Grammar::from_schema(&order_schema(3)).unwrap();
    let mut m = g.matcher();
    assert!(m.advance_bytes(br#"{"order":["veh2","veh3","#));
    // Only the unused id may follow, and only after it the array may close.
    assert!(!m.accepts(br#""veh2""#));
    assert!(!m.accepts(br#""veh4""#));
    assert!(m.accepts(br#""veh1"]}"#));
    assert!(!m.clone().advance_bytes(b"]"));
    assert_eq!(m.completion().unwrap(), br#""veh1"]}"#.to_vec());
    assert!(!g.matches(r#"{"order":["veh1","veh1","veh2"]}"#));
    assert!(!g.matches(r#"{"order":["veh1","veh2"]}"#));
    assert!(g.matches(r#"{"order":["veh3","veh1","veh2"]}"#));
}

#[test]
fn x_after_orders_the_permutation() {
    let mut schema = order_schema(4);
    schema["properties"]["order"]["x-after"] = json!({"veh2": ["veh4"], "veh3": ["veh2", "veh1"]});
    let g = Grammar::from_schema(&schema).unwrap();
    for seed in 0..100u64 {
        let mut rng = StdRng::seed_from_u64(seed);
        let text = random_document(&g, &mut rng, 200);
        let v: Value = serde_json::from_str(&text).unwrap();
        g.validate(&v).unwrap();
        let pos = |id: &str| {
            v["order"]
                .as_array()
                .unwrap()
                .iter()
                .position(|x| x == id)
                .unwrap()
        };
        assert!(
            pos("veh4") < pos("veh2") && pos("veh2") < pos("veh3") && pos("veh1") < pos("veh3"),
            "{text}"
        );
    }
    let mut m = g.matcher();
    assert!(m.advance_bytes(br#"{"order":["#));
    assert!(!m.accepts(br#""veh2""#) && !m.accepts(br#""veh3""#) && m.accepts(br#""veh4","veh2""#));
    let e = g
        .validate(&json!({"order": ["veh2", "veh4", "veh1", "veh3"]}))
        .unwrap_err();
    assert!(e.contains("\"veh2\" must come after \"veh4\""), "{e}");
    schema["properties"]["order"]["x-after"] = json!({"veh1": ["veh2"], "veh2": ["veh1"]});
    assert!(Grammar::from_schema(&schema)
        .unwrap_err()
        .to_string()
        .contains("cycle"));
    schema["properties"]["order"]["x-after"] = json!({"veh9": ["veh1"]});
    assert!(Grammar::from_schema(&schema)
        .unwrap_err()
        .to_string()
        .contains("veh9"));
}

#[test]
fn output_is_compact_and_ordered() {
    let schema = json!({
        "type": "object",
        "properties": {"b": {"type": "boolean"}, "a": {"enum": [1, 12]}},
        "required": ["b", "a"]
    });
    let g = Grammar::from_schema(&schema).unwrap();
    assert!(g.matches(r#"{"b":true,"a":12}"#));
    assert!(g.matches(r#"{"b":false,"a":1}"#));
    assert!(!g.matches(r#"{"a":1,"b":true}"#), "keys follow `required`");
    assert!(!g.matches(r#"{ "b":true,"a":1}"#), "no whitespace");
    assert!(!g.matches(r#"{"b":true,"a":2}"#));
    assert!(!g.matches(r#"{"b":true}"#));
    // `1` may end the value or continue to `12`.
    let mut m = g.matcher();
    assert!(m.advance_bytes(br#"{"b":true,"a":1"#));
    assert!(m.accepts(b"2}") && m.accepts(b"}") && !m.accepts(b"3"));
}

#[test]
fn strings_respect_lengths_escapes_and_utf8() {
    let g =
        Grammar::from_schema(&json!({"type": "string", "minLength": 2, "maxLength": 3})).unwrap();
    assert!(g.matches(r#""ab""#) && g.matches(r#""a\nb""#) && g.matches("\"é€\""));
    assert!(!g.matches(r#""a""#) && !g.matches(r#""abcd""#));
    assert!(
        !g.matches("\"a\u{1}b\""),
        "control characters must be escaped"
    );
    assert!(!g.matches(r#""a\qb""#), "unknown escape");
    let mut m = g.matcher();
    assert!(m.advance_bytes(b"\"a"));
    assert!(!m.accepts(&[0xC0, 0x80]), "overlong encoding");
    assert!(!m.accepts(&[0xED, 0xA0, 0x80]), "surrogate");
    assert!(m.accepts(&[0xF0, 0x9F, 0x98, 0x80]));
}

#[test]
fn integer_ranges_are_exact_when_small() {
    let g =
        Grammar::from_schema(&json!({"type": "integer", "minimum": -3, "maximum": 20})).unwrap();
    for i in -3..=20 {
        assert!(g.matches(&i.to_string()), "{i}");
    }
    for bad in ["21", "-4", "03", "1.5", "-", ""] {
        assert!(!g.matches(bad), "{bad}");
    }
    let wide = Grammar::from_schema(&json!({"type": "integer", "minimum": 0})).unwrap();
    assert!(wide.matches("123456") && !wide.matches("-1") && !wide.matches("01"));
    assert!(wide.validate(&json!(5)).is_ok() && wide.validate(&json!(-5)).is_err());
}

#[test]
fn validate_names_the_violation() {
    let g = Grammar::from_schema(&order_schema(3)).unwrap();
    assert!(g
        .validate(&json!({"order": ["veh1", "veh2", "veh3"]}))
        .is_ok());
    let e = g
        .validate(&json!({"order": ["veh1", "veh9", "veh3"]}))
        .unwrap_err();
    assert!(e.contains("$.order[1]") && e.contains("veh9"), "{e}");
    let e = g
        .validate(&json!({"order": ["veh1", "veh1", "veh3"]}))
        .unwrap_err();
    assert!(e.contains("duplicate"), "{e}");
    let e = g.validate(&json!({"order": ["veh1"]})).unwrap_err();
    assert!(e.contains("1 items"), "{e}");
    let e = g.validate(&json!({})).unwrap_err();
    assert!(e.contains("missing key \"order\""), "{e}");
    let e = g
        .validate(&json!({"order": ["veh1", "veh2", "veh3"], "x": 1}))
        .unwrap_err();
    assert!(e.contains("unexpected key \"x\""), "{e}");
    assert!(g.validate(&json!([1])).is_err());
}

#[test]
fn unsupported_schemas_are_rejected_clearly() {
    let cases = [
        (json!({"type": "string", "pattern": "a+"}), "pattern"),
        (json!({"anyOf": [{"type": "string"}]}), "anyOf"),
        (json!({"type": ["string", "null"]}), "single string"),
        (json!({"enum": []}), "empty enum"),
        (
            json!({"type": "array", "items": {"type": "string"}, "uniqueItems": true}),
            "uniqueItems",
        ),
        (
            json!({"type": "array", "items": {"enum": [1, 2]}, "uniqueItems": true, "minItems": 3}),
            "distinct",
        ),
        (
            json!({"type": "object", "properties": {}, "required": ["a"]}),
            "no schema",
        ),
        (
            json!({"type": "integer", "minimum": 3, "maximum": 1}),
            "minimum > maximum",
        ),
        (json!(42), "must be an object"),
    ];
    for (schema, needle) in cases {
        let e = Grammar::from_schema(&schema).unwrap_err().to_string();
        assert!(e.contains(needle), "{schema}: {e}");
    }
}

#[test]
fn completion_closes_every_prefix() {
    let g = Grammar::from_schema(&schemas()[3]).unwrap();
    // Keys: `required` first, then the others by name.
    let doc = r#"{"pairs":[{"first":"veh1","second":"veh3","class":"basic"}],"k":{"a":[1,2]},"n":7,"note":"hi \"x\"","nothing":null,"score":-1.5e2}"#;
    assert!(g.matches(doc));
    for cut in 0..doc.len() {
        let mut m = g.matcher();
        assert!(m.advance_bytes(&doc.as_bytes()[..cut]));
        let mut text = doc.as_bytes()[..cut].to_vec();
        text.extend(m.completion().unwrap());
        let text = String::from_utf8(text).unwrap();
        let v: Value = serde_json::from_str(&text).unwrap_or_else(|e| panic!("{text}: {e}"));
        g.validate(&v).unwrap();
    }
}
