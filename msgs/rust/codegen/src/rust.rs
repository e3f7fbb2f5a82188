//! Rust source generation.
//!
//! The generated code expects the crate that includes it to provide:
//! `crate::RosMessage` (a trait with the associated constants `PACKAGE`, `NAME`,
//! `TYPE_NAME`, `DEFINITION`), `crate::MessageVisitor` (with `fn visit<M: RosMessage>`),
//! `crate::__private::fixed_array` (a serde `with` module for `[T; N]` of any N) and
//! `crate::__private::ros2_client` (the `ros2-client` crate), and to depend on `serde`.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use crate::error::CodegenError;
use crate::parse::{ArrayKind, BaseType, Field, Literal, MsgSpec, Primitive};
use crate::registry::Registry;

/// Where each ROS package's types live in the generated crate, e.g.
/// `v2x_msgs -> crate::msg`, `std_msgs -> crate::std_msgs`.
#[derive(Debug, Clone, Default)]
pub struct ModulePaths(BTreeMap<String, String>);

impl ModulePaths {
    /// Every package at `crate::<package>`, except those given in `overrides`.
    pub fn new<'a>(
        registry: &Registry,
        overrides: impl IntoIterator<Item = (&'a str, &'a str)>,
    ) -> Self {
        let mut map: BTreeMap<String, String> = registry
            .packages()
            .into_iter()
            .map(|p| (p.to_string(), format!("crate::{p}")))
            .collect();
        for (pkg, path) in overrides {
            map.insert(pkg.to_string(), path.to_string());
        }
        Self(map)
    }

    fn path(&self, package: &str) -> &str {
        // Every package of a validated registry is in the map (see `new`).
        self.0.get(package).map(String::as_str).unwrap_or("crate")
    }
}

const RUST_KEYWORDS: &[&str] = &[
    "as", "async", "await", "break", "const", "continue", "dyn", "else", "enum", "extern", "false",
    "fn", "for", "gen", "if", "impl", "in", "let", "loop", "match", "mod", "move", "mut", "pub",
    "ref", "return", "static", "struct", "trait", "true", "type", "union", "unsafe", "use",
    "where", "while", "abstract", "become", "box", "do", "final", "macro", "override", "priv",
    "try", "typeof", "unsized", "virtual", "yield",
];

fn ident(name: &str) -> String {
    if RUST_KEYWORDS.contains(&name) {
        format!("r#{name}")
    } else {
        name.to_string()
    }
}

fn primitive_type(p: Primitive) -> &'static str {
    match p {
        Primitive::Bool => "bool",
        Primitive::Byte | Primitive::Char | Primitive::UInt8 => "u8",
        Primitive::Int8 => "i8",
        Primitive::Int16 => "i16",
        Primitive::UInt16 => "u16",
        Primitive::Int32 => "i32",
        Primitive::UInt32 => "u32",
        Primitive::Int64 => "i64",
        Primitive::UInt64 => "u64",
        Primitive::Float32 => "f32",
        Primitive::Float64 => "f64",
    }
}

fn base_type(base: &BaseType, paths: &ModulePaths) -> String {
    match base {
        BaseType::Primitive(p) => primitive_type(*p).to_string(),
        BaseType::String { .. } => "::std::string::String".to_string(),
        BaseType::Named { package, name } => format!("{}::{name}", paths.path(package)),
    }
}

fn field_type(field: &Field, paths: &ModulePaths) -> String {
    let base = base_type(&field.base, paths);
    match field.array {
        ArrayKind::Single => base,
        ArrayKind::Fixed(n) => format!("[{base}; {n}]"),
        ArrayKind::Bounded(_) | ArrayKind::Unbounded => format!("::std::vec::Vec<{base}>"),
    }
}

/// A Rust expression for a scalar literal (`&str` for a string constant).
fn scalar_expr(lit: &Literal, as_const: bool) -> String {
    match lit {
        Literal::Str(s) if as_const => format!("{s:?}"),
        Literal::Str(s) => format!("::std::string::String::from({s:?})"),
        lit => lit.to_string(),
    }
}

fn value_expr(lit: &Literal, field: &Field) -> String {
    match (lit, field.array) {
        (Literal::List(items), ArrayKind::Fixed(_)) => {
            let items: Vec<String> = items.iter().map(|i| scalar_expr(i, false)).collect();
            format!("[{}]", items.join(", "))
        }
        (Literal::List(items), _) => {
            let items: Vec<String> = items.iter().map(|i| scalar_expr(i, false)).collect();
            format!("::std::vec![{}]", items.join(", "))
        }
        (lit, _) => scalar_expr(lit, false),
    }
}

/// Doc-comment text with the characters rustdoc would take for links or HTML escaped.
fn doc_line(out: &mut String, indent: &str, line: &str) {
    let mut escaped = String::with_capacity(line.len());
    for c in line.chars() {
        if matches!(c, '[' | ']' | '<' | '>' | '`' | '*') {
            escaped.push('\\');
        }
        escaped.push(c);
    }
    let _ = writeln!(
        out,
        "{indent}///{}{escaped}",
        if escaped.is_empty() { "" } else { " " }
    );
}

fn write_struct(
    out: &mut String,
    spec: &MsgSpec,
    registry: &Registry,
    paths: &ModulePaths,
) -> Result<(), CodegenError> {
    let name = &spec.name;
    for line in &spec.doc {
        doc_line(out, "", line);
    }
    if !spec.doc.is_empty() {
        out.push_str("///\n");
    }
    let _ = writeln!(
        out,
        "/// ROS type `{}`; fields in `.msg` order (CDR is positional).",
        spec.type_name()
    );
    // std implements Default for arrays only up to 32 elements.
    let manual_default = spec
        .fields
        .iter()
        .any(|f| f.default.is_some() || matches!(f.array, ArrayKind::Fixed(n) if n > 32));
    let _ = writeln!(
        out,
        "#[derive(Debug, Clone, PartialEq, {}serde::Serialize, serde::Deserialize)]",
        if manual_default { "" } else { "Default, " }
    );
    let _ = writeln!(out, "pub struct {name} {{");
    for field in &spec.fields {
        for line in &field.doc {
            doc_line(out, "    ", line);
        }
        if matches!(field.array, ArrayKind::Fixed(_)) {
            out.push_str("    #[serde(with = \"crate::__private::fixed_array\")]\n");
        }
        let _ = writeln!(
            out,
            "    pub {}: {},",
            ident(&field.name),
            field_type(field, paths)
        );
    }
    out.push_str("}\n\n");

    if !spec.constants.is_empty() {
        let _ = writeln!(out, "impl {name} {{");
        for c in &spec.constants {
            for line in &c.doc {
                doc_line(out, "    ", line);
            }
            let ty = match &c.ty {
                BaseType::String { .. } => "&'static str".to_string(),
                other => base_type(other, paths),
            };
            let _ = writeln!(
                out,
                "    pub const {}: {ty} = {};",
                c.name,
                scalar_expr(&c.value, true)
            );
        }
        out.push_str("}\n\n");
    }

    if manual_default {
        let _ = writeln!(out, "impl ::core::default::Default for {name} {{");
        out.push_str("    fn default() -> Self {\n        Self {\n");
        for field in &spec.fields {
            let value = match (&field.default, field.array) {
                (Some(lit), _) => value_expr(lit, field),
                (None, ArrayKind::Fixed(_)) => {
                    "::core::array::from_fn(|_| ::core::default::Default::default())".to_string()
                }
                (None, _) => "::core::default::Default::default()".to_string(),
            };
            let _ = writeln!(out, "            {}: {value},", ident(&field.name));
        }
        out.push_str("        }\n    }\n}\n\n");
    }

    let definition = registry.full_definition(&format!("{}/{}", spec.package, spec.name))?;
    let _ = writeln!(
        out,
        "impl crate::__private::ros2_client::Message for {name} {{}}\n"
    );
    let _ = writeln!(out, "impl crate::RosMessage for {name} {{");
    let _ = writeln!(out, "    const PACKAGE: &'static str = {:?};", spec.package);
    let _ = writeln!(out, "    const NAME: &'static str = {:?};", spec.name);
    let _ = writeln!(
        out,
        "    const TYPE_NAME: &'static str = {:?};",
        spec.type_name()
    );
    let _ = writeln!(out, "    const DEFINITION: &'static str = {definition:?};");
    out.push_str("}\n\n");
    Ok(())
}

/// The module body (no inner attributes, so that it can be `include!`d) holding every
/// message of `package`.
///
/// # Errors
/// [`CodegenError`] from [`Registry::validate`].
pub fn generate_package(
    registry: &Registry,
    package: &str,
    paths: &ModulePaths,
) -> Result<String, CodegenError> {
    registry.validate()?;
    let mut out =
        String::from("// Generated by v2x-msgs-codegen from the .msg files; do not edit.\n\n");
    for spec in registry.specs().filter(|s| s.package == package) {
        write_struct(&mut out, spec, registry, paths)?;
    }
    Ok(out)
}

/// `visit_all` and `ALL_TYPE_NAMES` over every message of the registry.
///
/// # Errors
/// [`CodegenError`] from [`Registry::validate`].
pub fn generate_index(registry: &Registry, paths: &ModulePaths) -> Result<String, CodegenError> {
    registry.validate()?;
    let mut out =
        String::from("// Generated by v2x-msgs-codegen from the .msg files; do not edit.\n\n");
    out.push_str(
        "/// Calls `visitor.visit::<M>()` for every message type of this crate, ordered by\n",
    );
    out.push_str(
        "/// package and name.\npub fn visit_all<V: crate::MessageVisitor>(visitor: &mut V) {\n",
    );
    for spec in registry.specs() {
        let _ = writeln!(
            out,
            "    visitor.visit::<{}::{}>();",
            paths.path(&spec.package),
            spec.name
        );
    }
    out.push_str(
        "}\n\n/// The ROS names (`pkg/msg/Type`) of every message type, in `visit_all` order.\n",
    );
    out.push_str("pub const ALL_TYPE_NAMES: &[&str] = &[\n");
    for spec in registry.specs() {
        let _ = writeln!(out, "    {:?},", spec.type_name());
    }
    out.push_str("];\n");
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::parse::parse_msg;

    #[test]
    fn generates_fields_constants_defaults_and_definition() {
        let mut reg = Registry::new();
        reg.add(
            parse_msg(
                "p",
                "Leaf",
                "# A leaf.\n\nuint8 K=7\nstring NAME=\"x\"\nint32 v 3\n",
            )
            .unwrap(),
        )
        .unwrap();
        reg.add(
            parse_msg(
                "p",
                "Tree",
                "Leaf[] leaves  # [n]\nfloat64[40] big\nbool type\nfloat32 f 1\n",
            )
            .unwrap(),
        )
        .unwrap();
        let paths = ModulePaths::new(&reg, [("p", "crate::msg")]);
        let code = generate_package(&reg, "p", &paths).unwrap();
        assert!(code.contains("/// A leaf.\n"), "{code}");
        assert!(code.contains("pub const K: u8 = 7;"), "{code}");
        assert!(
            code.contains("pub const NAME: &'static str = \"x\";"),
            "{code}"
        );
        assert!(code.contains("            v: 3,"), "{code}");
        assert!(
            code.contains("/// \\[n\\]\n    pub leaves: ::std::vec::Vec<crate::msg::Leaf>,"),
            "{code}"
        );
        assert!(code.contains(
            "#[serde(with = \"crate::__private::fixed_array\")]\n    pub big: [f64; 40],"
        ));
        assert!(code.contains("pub r#type: bool,"), "{code}");
        assert!(code.contains("            f: 1.0,"), "{code}");
        // Leaf has a default value, Tree a 40-element array: both need a written Default.
        assert!(!code.contains("Default, serde"), "{code}");
        let mut plain = Registry::new();
        plain
            .add(parse_msg("p", "P", "int8[4] a\nstring s\n").unwrap())
            .unwrap();
        let plain_code = generate_package(&plain, "p", &ModulePaths::new(&plain, [])).unwrap();
        assert!(
            plain_code.contains("PartialEq, Default, serde::Serialize"),
            "{plain_code}"
        );
        assert!(
            !plain_code.contains("impl ::core::default::Default"),
            "{plain_code}"
        );
        assert!(code.contains("const TYPE_NAME: &'static str = \"p/msg/Tree\";"));
        let def = reg.full_definition("p/Tree").unwrap();
        assert!(def.contains("MSG: p/Leaf\n# A leaf."));
        assert!(code.contains(&format!("const DEFINITION: &'static str = {def:?};")));

        let index = generate_index(&reg, &paths).unwrap();
        let leaf = index.find("visit::<crate::msg::Leaf>").unwrap();
        let tree = index.find("visit::<crate::msg::Tree>").unwrap();
        assert!(leaf < tree, "{index}");
        assert!(index.contains("\"p/msg/Leaf\",\n    \"p/msg/Tree\","));
    }

    #[test]
    fn generation_fails_on_unresolved_types() {
        let mut reg = Registry::new();
        reg.add(parse_msg("p", "A", "q/Nope n\n").unwrap()).unwrap();
        let paths = ModulePaths::new(&reg, []);
        assert!(matches!(
            generate_package(&reg, "p", &paths),
            Err(CodegenError::UnknownType { .. })
        ));
    }
}
