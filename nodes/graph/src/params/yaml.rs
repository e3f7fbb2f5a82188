//! Parameter files in rcl's layout: node keys (`/ns/node`, nested namespace keys, the
//! wildcards `*` for one name and `**` for any number, `/**` for every node), each with
//! `ros__parameters` (nested mappings are dotted parameter names). A key without a
//! leading `/` is in the root namespace, as rcl reads it.

use std::fmt;

use yaml_rust2::{Yaml, YamlLoader};

use super::ParamError;

/// A parameter value.
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    /// `true` / `false`.
    Bool(bool),
    /// An integer.
    Integer(i64),
    /// A floating-point number.
    Double(f64),
    /// A string.
    String(String),
    /// Anything else (a list, null): no node parameter takes it.
    Other(&'static str),
}

impl Value {
    /// The type's name in errors, as ROS calls it.
    pub fn type_name(&self) -> &'static str {
        match self {
            Self::Bool(_) => "bool",
            Self::Integer(_) => "integer",
            Self::Double(_) => "double",
            Self::String(_) => "string",
            Self::Other(what) => what,
        }
    }
}

impl fmt::Display for Value {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Bool(b) => write!(f, "{b}"),
            Self::Integer(i) => write!(f, "{i}"),
            Self::Double(x) => write!(f, "{x}"),
            Self::String(s) => write!(f, "{s:?}"),
            Self::Other(what) => f.write_str(what),
        }
    }
}

fn value(y: &Yaml) -> Value {
    match y {
        Yaml::Boolean(b) => Value::Bool(*b),
        Yaml::Integer(i) => Value::Integer(*i),
        // A Real is a float literal, so it parses.
        Yaml::Real(_) => Value::Double(y.as_f64().unwrap_or(f64::NAN)),
        Yaml::String(s) => Value::String(s.clone()),
        Yaml::Array(_) => Value::Other("list"),
        Yaml::Hash(_) => Value::Other("mapping"),
        Yaml::Null => Value::Other("null"),
        Yaml::Alias(_) | Yaml::BadValue => Value::Other("alias"),
    }
}

fn load(text: &str) -> Result<Vec<Yaml>, String> {
    YamlLoader::load_from_str(text).map_err(|e| e.to_string().replace('\n', " "))
}

/// A `-p` value, typed as YAML types it (`2` integer, `2.0` double, `true` bool, else
/// a string).
///
/// # Errors
/// The YAML error, on one line.
pub fn scalar(text: &str) -> Result<Value, String> {
    Ok(match load(text)?.first() {
        None => Value::String(String::new()),
        Some(y) => value(y),
    })
}

/// One parameter of a file, under the node key it was given for.
#[derive(Debug, Clone, PartialEq)]
pub struct Entry {
    /// The node key as a fully qualified pattern: `/ns/node`, `/**`, `/**/node`.
    pub node: String,
    /// The parameter name (dotted when nested).
    pub name: String,
    /// Its value.
    pub value: Value,
}

/// Every parameter of a file, in file order.
///
/// # Errors
/// [`ParamError::File`]: malformed YAML, or not rcl's layout.
pub fn parse_file(text: &str, path: &str) -> Result<Vec<Entry>, ParamError> {
    let err = |reason: String| ParamError::File {
        path: path.to_owned(),
        reason,
    };
    let docs = load(text).map_err(|e| err(format!("malformed YAML: {e}")))?;
    let mut out = Vec::new();
    match docs.as_slice() {
        [] | [Yaml::Null] => {}
        [Yaml::Hash(top)] => walk(top, "", &mut out).map_err(err)?,
        [_] => {
            return Err(err(
                "the top level must map node names to their parameters".into()
            ))
        }
        _ => return Err(err("more than one YAML document".into())),
    }
    Ok(out)
}

fn key(y: &Yaml) -> Result<&str, String> {
    y.as_str()
        .ok_or_else(|| format!("key {y:?} is not a string"))
}

/// Node keys and namespaces down to `ros__parameters`.
fn walk(map: &yaml_rust2::yaml::Hash, prefix: &str, out: &mut Vec<Entry>) -> Result<(), String> {
    for (k, v) in map {
        let k = key(k)?;
        if k == "ros__parameters" {
            if prefix.is_empty() {
                return Err("ros__parameters must be under a node name".into());
            }
            let Yaml::Hash(params) = v else {
                return Err(format!("{prefix}: ros__parameters must be a mapping"));
            };
            flatten(params, prefix, "", out)?;
            continue;
        }
        let trimmed = k.trim_matches('/');
        if trimmed.is_empty() {
            return Err(format!("empty node key {k:?}"));
        }
        let node = format!("{prefix}/{trimmed}");
        match v {
            Yaml::Hash(inner) => walk(inner, &node, out)?,
            _ => {
                return Err(format!(
                    "{node} is not a mapping (parameters go under NODE: ros__parameters:)"
                ))
            }
        }
    }
    Ok(())
}

/// Parameters, nested mappings as dotted names.
fn flatten(
    map: &yaml_rust2::yaml::Hash,
    node: &str,
    prefix: &str,
    out: &mut Vec<Entry>,
) -> Result<(), String> {
    for (k, v) in map {
        let name = format!("{prefix}{}", key(k)?);
        match v {
            Yaml::Hash(inner) => flatten(inner, node, &format!("{name}."), out)?,
            _ => out.push(Entry {
                node: node.to_owned(),
                name,
                value: value(v),
            }),
        }
    }
    Ok(())
}

/// Whether the node key `pattern` names the node `fqn` (`/ns/name`): name by name,
/// `*` standing for one name and `**` for any number of them.
pub fn node_matches(pattern: &str, fqn: &str) -> bool {
    fn go(p: &[&str], n: &[&str]) -> bool {
        match (p.split_first(), n.split_first()) {
            (None, None) => true,
            (Some((&"**", rest)), _) => go(rest, n) || (!n.is_empty() && go(p, &n[1..])),
            (Some((&"*", rest)), Some((_, n_rest))) => go(rest, n_rest),
            (Some((a, rest)), Some((b, n_rest))) => a == b && go(rest, n_rest),
            _ => false,
        }
    }
    let tokens = |s: &'_ str| -> Vec<String> {
        s.split('/')
            .filter(|t| !t.is_empty())
            .map(str::to_owned)
            .collect()
    };
    let (p, n) = (tokens(pattern), tokens(fqn));
    let p: Vec<&str> = p.iter().map(String::as_str).collect();
    let n: Vec<&str> = n.iter().map(String::as_str).collect();
    go(&p, &n)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_rcl_layout_gives_node_keys_and_dotted_names() {
        let text = "
/**:
  ros__parameters:
    log_level: warn
fleet:
  cav1:
    vehicle_agent:
      ros__parameters:
        dt_safe: 2
        strict: true
        llm:
          model: m
/**/rsu_negotiator:
  ros__parameters: {order_timeout: 5.5, mode: \"fcfs\", sizes: [1, 2]}
group_divider: {ros__parameters: {}}
";
        let entries = parse_file(text, "p.yaml").unwrap();
        let got: Vec<(&str, &str, &Value)> = entries
            .iter()
            .map(|e| (e.node.as_str(), e.name.as_str(), &e.value))
            .collect();
        assert_eq!(
            got,
            [
                ("/**", "log_level", &Value::String("warn".into())),
                ("/fleet/cav1/vehicle_agent", "dt_safe", &Value::Integer(2)),
                ("/fleet/cav1/vehicle_agent", "strict", &Value::Bool(true)),
                (
                    "/fleet/cav1/vehicle_agent",
                    "llm.model",
                    &Value::String("m".into())
                ),
                ("/**/rsu_negotiator", "order_timeout", &Value::Double(5.5)),
                ("/**/rsu_negotiator", "mode", &Value::String("fcfs".into())),
                ("/**/rsu_negotiator", "sizes", &Value::Other("list")),
            ]
        );
        assert!(parse_file("", "e.yaml").unwrap().is_empty());
    }

    #[test]
    fn malformed_files_say_where_and_what_on_one_line() {
        for (text, says) in [
            ("a: [1, 2\n", "malformed YAML"),
            ("a: {ros__parameters: 1}", "must be a mapping"),
            ("ros__parameters: {a: 1}", "under a node name"),
            ("- a\n- b\n", "top level"),
            ("node:\n  x: 1\n", "/node/x is not a mapping"),
            ("a: 1\n---\nb: 2\n", "more than one"),
        ] {
            let e = parse_file(text, "bad.yaml").unwrap_err().to_string();
            assert!(e.starts_with("bad.yaml: "), "{e}");
            assert!(e.contains(says), "{text:?}: {e}");
            assert!(!e.contains('\n'), "{e}");
        }
    }

    #[test]
    fn node_keys_match_names_and_wildcards() {
        for (pattern, fqn, want) in [
            ("/**", "/action_planner", true),
            ("/**", "/cav3/vehicle_agent", true),
            ("/action_planner", "/action_planner", true),
            ("/action_planner", "/x/action_planner", false),
            ("/**/vehicle_agent", "/vehicle_agent", true),
            ("/**/vehicle_agent", "/a/b/vehicle_agent", true),
            ("/*/vehicle_agent", "/cav3/vehicle_agent", true),
            ("/*/vehicle_agent", "/vehicle_agent", false),
            ("/*", "/cav3/vehicle_agent", false),
            ("/cav3/*", "/cav3/vehicle_agent", true),
            ("/cav3/vehicle_agent", "/cav4/vehicle_agent", false),
        ] {
            assert_eq!(node_matches(pattern, fqn), want, "{pattern} ~ {fqn}");
        }
    }

    #[test]
    fn scalars_are_typed_as_yaml_types_them() {
        assert_eq!(scalar("3").unwrap(), Value::Integer(3));
        assert_eq!(scalar("3.0").unwrap(), Value::Double(3.0));
        assert_eq!(scalar("-1e-3").unwrap(), Value::Double(-1e-3));
        assert_eq!(scalar("true").unwrap(), Value::Bool(true));
        assert_eq!(scalar("cav3").unwrap(), Value::String("cav3".into()));
        assert_eq!(scalar("'3'").unwrap(), Value::String("3".into()));
        assert_eq!(scalar("").unwrap(), Value::String(String::new()));
        assert_eq!(scalar("[1]").unwrap().type_name(), "list");
        assert!(scalar("[1").is_err());
    }
}
