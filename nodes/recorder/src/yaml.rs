//! A small block-style YAML emitter for rosbag2's metadata (the layout yaml-cpp writes),
//! so that the bag's `metadata.yaml` and its MCAP metadata record look like rosbag2's.

use std::fmt::Write;

/// A YAML value. Maps keep their insertion order.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Yaml {
    Null,
    Bool(bool),
    Int(i128),
    Str(String),
    Seq(Vec<Yaml>),
    Map(Vec<(&'static str, Yaml)>),
}

impl Yaml {
    pub(crate) fn str(s: impl Into<String>) -> Self {
        Self::Str(s.into())
    }

    pub(crate) fn int(i: impl Into<i128>) -> Self {
        Self::Int(i.into())
    }

    /// The document text, ending with a newline.
    pub(crate) fn to_document(&self) -> String {
        let mut out = String::new();
        self.emit(&mut out, 0);
        if !out.ends_with('\n') {
            out.push('\n');
        }
        out
    }

    fn is_block(&self) -> bool {
        matches!(self, Self::Seq(s) if !s.is_empty())
            || matches!(self, Self::Map(m) if !m.is_empty())
    }

    fn scalar(&self) -> String {
        match self {
            Self::Null => "~".to_string(),
            Self::Bool(b) => b.to_string(),
            Self::Int(i) => i.to_string(),
            Self::Str(s) => quote(s),
            Self::Seq(_) => "[]".to_string(),
            Self::Map(_) => "{}".to_string(),
        }
    }

    /// Emits the value as the content of a block at `indent` (already positioned).
    fn emit(&self, out: &mut String, indent: usize) {
        match self {
            Self::Map(entries) if !entries.is_empty() => {
                for (i, (key, value)) in entries.iter().enumerate() {
                    if i > 0 {
                        out.push_str(&" ".repeat(indent));
                    }
                    out.push_str(key);
                    out.push(':');
                    emit_child(out, value, indent);
                }
            }
            Self::Seq(items) if !items.is_empty() => {
                for (i, item) in items.iter().enumerate() {
                    if i > 0 {
                        out.push_str(&" ".repeat(indent));
                    }
                    out.push_str("- ");
                    if item.is_block() {
                        item.emit(out, indent + 2);
                    } else {
                        let _ = writeln!(out, "{}", item.scalar());
                    }
                }
            }
            scalar => {
                let _ = writeln!(out, "{}", scalar.scalar());
            }
        }
    }
}

/// A map value after `key:`: scalars on the same line, blocks indented below.
fn emit_child(out: &mut String, value: &Yaml, indent: usize) {
    if value.is_block() {
        out.push('\n');
        let child = indent + 2;
        out.push_str(&" ".repeat(child));
        value.emit(out, child);
    } else {
        let _ = writeln!(out, " {}", value.scalar());
    }
}

/// A plain scalar when YAML reads it back as the same string, otherwise double-quoted.
fn quote(s: &str) -> String {
    let plain = !s.is_empty()
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || "_/.-".contains(c))
        && s.starts_with(|c: char| c.is_ascii_alphabetic() || c == '/' || c == '_')
        && !matches!(
            s.to_ascii_lowercase().as_str(),
            "true" | "false" | "yes" | "no" | "on" | "off" | "null" | "y" | "n" | "nan" | "inf"
        );
    if plain {
        return s.to_string();
    }
    // A JSON string is a valid double-quoted YAML scalar.
    serde_json::to_string(s).expect("strings always serialize")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nested_maps_and_sequences_use_block_style() {
        let doc = Yaml::Map(vec![
            ("name", Yaml::str("/v2x/map")),
            ("empty", Yaml::str("")),
            ("count", Yaml::int(3)),
            (
                "profiles",
                Yaml::Seq(vec![Yaml::Map(vec![
                    ("history", Yaml::str("keep_last")),
                    (
                        "deadline",
                        Yaml::Map(vec![("sec", Yaml::int(1)), ("nsec", Yaml::int(0))]),
                    ),
                ])]),
            ),
            ("paths", Yaml::Seq(vec![Yaml::str("bag_0.mcap")])),
            ("none", Yaml::Seq(vec![])),
            ("custom", Yaml::Null),
            ("flag", Yaml::Bool(false)),
        ]);
        let want = "name: /v2x/map\nempty: \"\"\ncount: 3\nprofiles:\n  - history: keep_last\n    \
                    deadline:\n      sec: 1\n      nsec: 0\npaths:\n  - bag_0.mcap\nnone: []\n\
                    custom: ~\nflag: false\n";
        assert_eq!(doc.to_document(), want);
    }

    #[test]
    fn ambiguous_strings_are_quoted() {
        for s in [
            "", "true", "No", "12", "1.5", "a: b", "x\ny", "-x", "#c", "~",
        ] {
            assert!(quote(s).starts_with('"'), "{s}");
        }
        for s in [
            "jazzy",
            "mcap",
            "v2x_msgs/msg/VehicleState",
            "/clock",
            "cdr",
        ] {
            assert_eq!(quote(s), s);
        }
        assert_eq!(quote("x\ny"), "\"x\\ny\"");
    }
}
