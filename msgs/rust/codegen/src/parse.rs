//! Parser for the ROS 2 `.msg` format (fields, constants, defaults, arrays).

use std::fmt;

use crate::error::ParseError;

/// A primitive (non-string) ROS type.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Primitive {
    /// `bool`.
    Bool,
    /// `byte`.
    Byte,
    /// `char`.
    Char,
    /// `float32`.
    Float32,
    /// `float64`.
    Float64,
    /// `int8`.
    Int8,
    /// `uint8`.
    UInt8,
    /// `int16`.
    Int16,
    /// `uint16`.
    UInt16,
    /// `int32`.
    Int32,
    /// `uint32`.
    UInt32,
    /// `int64`.
    Int64,
    /// `uint64`.
    UInt64,
}

impl Primitive {
    fn from_name(name: &str) -> Option<Self> {
        Some(match name {
            "bool" => Self::Bool,
            "byte" => Self::Byte,
            "char" => Self::Char,
            "float32" => Self::Float32,
            "float64" => Self::Float64,
            "int8" => Self::Int8,
            "uint8" => Self::UInt8,
            "int16" => Self::Int16,
            "uint16" => Self::UInt16,
            "int32" => Self::Int32,
            "uint32" => Self::UInt32,
            "int64" => Self::Int64,
            "uint64" => Self::UInt64,
            _ => return None,
        })
    }

    /// The `.msg` spelling.
    pub fn ros_name(self) -> &'static str {
        match self {
            Self::Bool => "bool",
            Self::Byte => "byte",
            Self::Char => "char",
            Self::Float32 => "float32",
            Self::Float64 => "float64",
            Self::Int8 => "int8",
            Self::UInt8 => "uint8",
            Self::Int16 => "int16",
            Self::UInt16 => "uint16",
            Self::Int32 => "int32",
            Self::UInt32 => "uint32",
            Self::Int64 => "int64",
            Self::UInt64 => "uint64",
        }
    }

    /// Inclusive integer range, or `None` for bool and floats.
    pub fn int_range(self) -> Option<(i128, i128)> {
        Some(match self {
            Self::Byte | Self::Char | Self::UInt8 => (0, u8::MAX.into()),
            Self::Int8 => (i8::MIN.into(), i8::MAX.into()),
            Self::Int16 => (i16::MIN.into(), i16::MAX.into()),
            Self::UInt16 => (0, u16::MAX.into()),
            Self::Int32 => (i32::MIN.into(), i32::MAX.into()),
            Self::UInt32 => (0, u32::MAX.into()),
            Self::Int64 => (i64::MIN.into(), i64::MAX.into()),
            Self::UInt64 => (0, u64::MAX.into()),
            Self::Bool | Self::Float32 | Self::Float64 => return None,
        })
    }

    /// True for float32 and float64.
    pub fn is_float(self) -> bool {
        matches!(self, Self::Float32 | Self::Float64)
    }
}

/// The element type of a field, without its array part.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum BaseType {
    /// A number, `bool`, `byte` or `char`.
    Primitive(Primitive),
    /// `string` or `string<=N` (the bound is kept for documentation only: it does not
    /// change the wire format).
    String {
        /// `N` of `string<=N`.
        bound: Option<usize>,
    },
    /// Another message; `package` is filled in from the context when the `.msg` names the
    /// type without one.
    Named {
        /// The package, e.g. `std_msgs`.
        package: String,
        /// The type, e.g. `Header`.
        name: String,
    },
}

impl BaseType {
    /// `pkg/Type` for a named type (the form rosbag2 uses in its `MSG:` lines).
    pub fn dependency_name(&self) -> Option<String> {
        match self {
            Self::Named { package, name } => Some(format!("{package}/{name}")),
            _ => None,
        }
    }
}

/// Array part of a field type.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ArrayKind {
    /// A single value.
    Single,
    /// `T[N]`: exactly N elements, no length on the wire.
    Fixed(usize),
    /// `T[<=N]`: at most N elements, length-prefixed like an unbounded sequence.
    Bounded(usize),
    /// `T[]`.
    Unbounded,
}

/// A literal value from a constant or a default.
#[derive(Debug, Clone, PartialEq)]
pub enum Literal {
    /// `true`/`false` (also `1`/`0` for bool fields).
    Bool(bool),
    /// An integer, wide enough for every ROS integer type.
    Int(i128),
    /// A floating-point number.
    Float(f64),
    /// A string, unquoted.
    Str(String),
    /// `[a, b, ...]`, an array's default.
    List(Vec<Literal>),
}

impl fmt::Display for Literal {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Bool(b) => write!(f, "{b}"),
            Self::Int(i) => write!(f, "{i}"),
            Self::Float(x) => write!(f, "{x:?}"),
            Self::Str(s) => write!(f, "{s:?}"),
            Self::List(items) => {
                write!(f, "[")?;
                for (i, item) in items.iter().enumerate() {
                    if i > 0 {
                        write!(f, ", ")?;
                    }
                    write!(f, "{item}")?;
                }
                write!(f, "]")
            }
        }
    }
}

/// One field of a message, in wire order.
#[derive(Debug, Clone, PartialEq)]
pub struct Field {
    /// Field name.
    pub name: String,
    /// Element type.
    pub base: BaseType,
    /// Scalar, fixed-size, bounded or unbounded array.
    pub array: ArrayKind,
    /// Default value, if the file gives one.
    pub default: Option<Literal>,
    /// The comment lines directly above the field and its trailing comment.
    pub doc: Vec<String>,
}

/// A constant (`TYPE NAME=VALUE`).
#[derive(Debug, Clone, PartialEq)]
pub struct Constant {
    /// Constant name.
    pub name: String,
    /// Its type.
    pub ty: BaseType,
    /// Its value.
    pub value: Literal,
    /// The comment lines directly above it and its trailing comment.
    pub doc: Vec<String>,
}

/// A parsed `.msg` file.
#[derive(Debug, Clone, PartialEq)]
pub struct MsgSpec {
    /// The interface package (`v2x_msgs`).
    pub package: String,
    /// The message name (`VehicleState`).
    pub name: String,
    /// The file's text, verbatim (used for the full definition).
    pub text: String,
    /// The leading comment block, separated from the first member by a blank line.
    pub doc: Vec<String>,
    /// Fields in wire order.
    pub fields: Vec<Field>,
    /// Constants in file order.
    pub constants: Vec<Constant>,
}

impl MsgSpec {
    /// `pkg/msg/Type`.
    pub fn type_name(&self) -> String {
        format!("{}/msg/{}", self.package, self.name)
    }

    /// The named types of the fields, as `pkg/Type`, sorted and without duplicates.
    pub fn dependencies(&self) -> Vec<String> {
        let mut deps: Vec<String> = self
            .fields
            .iter()
            .filter_map(|f| f.base.dependency_name())
            .collect();
        deps.sort();
        deps.dedup();
        deps
    }
}

fn is_ident(s: &str) -> bool {
    let mut chars = s.chars();
    matches!(chars.next(), Some(c) if c.is_ascii_alphabetic())
        && chars.all(|c| c.is_ascii_alphanumeric() || c == '_')
}

fn is_field_name(s: &str) -> bool {
    // rosidl: lower case letter first, then lower case letters, digits and single
    // underscores, not ending in an underscore.
    let mut chars = s.chars();
    matches!(chars.next(), Some(c) if c.is_ascii_lowercase())
        && s.chars()
            .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_')
        && !s.ends_with('_')
        && !s.contains("__")
}

fn is_constant_name(s: &str) -> bool {
    let mut chars = s.chars();
    matches!(chars.next(), Some(c) if c.is_ascii_uppercase())
        && s.chars()
            .all(|c| c.is_ascii_uppercase() || c.is_ascii_digit() || c == '_')
}

/// Splits `line` at the first `#` that is not inside a quoted string.
fn split_comment(line: &str) -> (&str, Option<&str>) {
    let mut quote: Option<char> = None;
    let mut escaped = false;
    for (i, c) in line.char_indices() {
        match quote {
            Some(q) => {
                if escaped {
                    escaped = false;
                } else if c == '\\' {
                    escaped = true;
                } else if c == q {
                    quote = None;
                }
            }
            None if c == '"' || c == '\'' => quote = Some(c),
            None if c == '#' => return (&line[..i], Some(&line[i + 1..])),
            None => {}
        }
    }
    (line, None)
}

fn parse_usize(s: &str, what: &str) -> Result<usize, String> {
    s.trim()
        .parse::<usize>()
        .map_err(|_| format!("bad {what} '{s}'"))
}

/// Parses `string`, `string<=N`, `pkg/Type`, `Type`, each optionally followed by
/// `[]`, `[N]` or `[<=N]`.
fn parse_type(spec: &str, package: &str) -> Result<(BaseType, ArrayKind), String> {
    let (base_str, array) = match spec.find('[') {
        None => (spec, ArrayKind::Single),
        Some(open) => {
            let inner = spec[open + 1..]
                .strip_suffix(']')
                .ok_or_else(|| format!("unclosed array bracket in '{spec}'"))?;
            let array = if inner.is_empty() {
                ArrayKind::Unbounded
            } else if let Some(bound) = inner.strip_prefix("<=") {
                ArrayKind::Bounded(parse_usize(bound, "array bound")?)
            } else {
                let n = parse_usize(inner, "array size")?;
                if n == 0 {
                    return Err(format!("array size 0 in '{spec}'"));
                }
                ArrayKind::Fixed(n)
            };
            (&spec[..open], array)
        }
    };
    let base = if let Some(p) = Primitive::from_name(base_str) {
        BaseType::Primitive(p)
    } else if base_str == "string" {
        BaseType::String { bound: None }
    } else if let Some(bound) = base_str.strip_prefix("string<=") {
        BaseType::String {
            bound: Some(parse_usize(bound, "string bound")?),
        }
    } else if base_str == "wstring" || base_str.starts_with("wstring<=") {
        return Err("wstring is not supported".to_string());
    } else {
        let parts: Vec<&str> = base_str.split('/').collect();
        let (pkg, name) = match parts.as_slice() {
            [name] => (package, *name),
            [pkg, name] => (*pkg, *name),
            [pkg, "msg", name] => (*pkg, *name),
            _ => return Err(format!("bad type name '{base_str}'")),
        };
        if !is_ident(pkg) || !is_ident(name) || !name.starts_with(|c: char| c.is_ascii_uppercase())
        {
            return Err(format!("bad type name '{base_str}'"));
        }
        BaseType::Named {
            package: pkg.to_string(),
            name: name.to_string(),
        }
    };
    Ok((base, array))
}

/// Parses one scalar literal for `ty`.
fn parse_scalar(text: &str, ty: &BaseType) -> Result<Literal, String> {
    let text = text.trim();
    match ty {
        BaseType::Primitive(Primitive::Bool) => match text.to_ascii_lowercase().as_str() {
            "true" | "1" => Ok(Literal::Bool(true)),
            "false" | "0" => Ok(Literal::Bool(false)),
            _ => Err(format!("bad bool value '{text}'")),
        },
        BaseType::Primitive(p) if p.is_float() => {
            let x: f64 = text
                .parse()
                .map_err(|_| format!("bad {} value '{text}'", p.ros_name()))?;
            let finite = if *p == Primitive::Float32 {
                (x as f32).is_finite()
            } else {
                x.is_finite()
            };
            if !finite {
                return Err(format!("{} value '{text}' is not finite", p.ros_name()));
            }
            Ok(Literal::Float(x))
        }
        BaseType::Primitive(p) => {
            let (lo, hi) = p.int_range().expect("integer primitive");
            let v =
                parse_int(text).ok_or_else(|| format!("bad {} value '{text}'", p.ros_name()))?;
            if v < lo || v > hi {
                return Err(format!(
                    "{} value {v} out of range [{lo}, {hi}]",
                    p.ros_name()
                ));
            }
            Ok(Literal::Int(v))
        }
        BaseType::String { bound } => {
            let s = unquote(text)?;
            if let Some(b) = bound {
                if s.len() > *b {
                    return Err(format!("string value longer than its bound {b}"));
                }
            }
            Ok(Literal::Str(s))
        }
        BaseType::Named { .. } => Err("a message-typed field cannot have a value".to_string()),
    }
}

fn parse_int(text: &str) -> Option<i128> {
    let (neg, digits) = match text.strip_prefix('-') {
        Some(rest) => (true, rest),
        None => (false, text.strip_prefix('+').unwrap_or(text)),
    };
    let v = if let Some(hex) = digits
        .strip_prefix("0x")
        .or_else(|| digits.strip_prefix("0X"))
    {
        i128::from_str_radix(hex, 16).ok()?
    } else {
        digits.parse::<i128>().ok()?
    };
    Some(if neg { -v } else { v })
}

/// A string literal: quoted with `"` or `'` (backslash escapes the quote and itself), or
/// bare (taken as is).
fn unquote(text: &str) -> Result<String, String> {
    let mut chars = text.chars();
    let Some(q @ ('"' | '\'')) = chars.next() else {
        return Ok(text.to_string());
    };
    let mut out = String::new();
    let mut escaped = false;
    for (i, c) in text.char_indices().skip(1) {
        if escaped {
            if c != q && c != '\\' {
                out.push('\\');
            }
            out.push(c);
            escaped = false;
        } else if c == '\\' {
            escaped = true;
        } else if c == q {
            if !text[i + 1..].trim().is_empty() {
                return Err(format!("text after closing quote in {text}"));
            }
            return Ok(out);
        } else {
            out.push(c);
        }
    }
    Err(format!("unterminated string {text}"))
}

/// Splits `[a, b, "c,d"]` into its items, respecting quotes.
fn split_list(text: &str) -> Result<Vec<String>, String> {
    let inner = text
        .trim()
        .strip_prefix('[')
        .and_then(|t| t.strip_suffix(']'))
        .ok_or_else(|| format!("array value '{text}' is not in [brackets]"))?;
    if inner.trim().is_empty() {
        return Ok(Vec::new());
    }
    let mut items = Vec::new();
    let mut current = String::new();
    let mut quote: Option<char> = None;
    let mut escaped = false;
    for c in inner.chars() {
        match quote {
            Some(q) => {
                current.push(c);
                if escaped {
                    escaped = false;
                } else if c == '\\' {
                    escaped = true;
                } else if c == q {
                    quote = None;
                }
            }
            None if c == ',' => items.push(std::mem::take(&mut current)),
            None => {
                if c == '"' || c == '\'' {
                    quote = Some(c);
                }
                current.push(c);
            }
        }
    }
    items.push(current);
    Ok(items.into_iter().map(|s| s.trim().to_string()).collect())
}

fn parse_value(text: &str, base: &BaseType, array: ArrayKind) -> Result<Literal, String> {
    match array {
        ArrayKind::Single => parse_scalar(text, base),
        _ => {
            let items = split_list(text)?
                .iter()
                .map(|item| parse_scalar(item, base))
                .collect::<Result<Vec<_>, _>>()?;
            match array {
                ArrayKind::Fixed(n) if items.len() != n => Err(format!(
                    "array default has {} items, the type has {n}",
                    items.len()
                )),
                ArrayKind::Bounded(n) if items.len() > n => Err(format!(
                    "array default has {} items, the bound is {n}",
                    items.len()
                )),
                _ => Ok(Literal::List(items)),
            }
        }
    }
}

/// Parses the text of `package/msg/name.msg`.
///
/// # Errors
/// [`ParseError`] naming the line for anything rosidl would reject that this parser
/// checks: unknown syntax, bad names, duplicate members, out-of-range values, and the
/// unsupported `wstring`.
pub fn parse_msg(package: &str, name: &str, text: &str) -> Result<MsgSpec, ParseError> {
    let err = |line: usize, message: String| ParseError {
        file: format!("{package}/msg/{name}.msg"),
        line,
        message,
    };
    if !is_ident(name) || !name.starts_with(|c: char| c.is_ascii_uppercase()) {
        return Err(err(0, format!("bad message name '{name}'")));
    }
    let mut spec = MsgSpec {
        package: package.to_string(),
        name: name.to_string(),
        text: text.to_string(),
        doc: Vec::new(),
        fields: Vec::new(),
        constants: Vec::new(),
    };
    let mut pending_doc: Vec<String> = Vec::new();
    let mut leading = true;
    let mut names = std::collections::HashSet::new();
    // The leading comment of the member on the previous line, which also documents the
    // members right below it (`# Position [m].` above `float64 x` and `float64 y`).
    let mut block_doc: Option<Vec<String>> = None;
    for (idx, raw) in text.lines().enumerate() {
        let lineno = idx + 1;
        let (code, comment) = split_comment(raw);
        let code = code.trim();
        if code.is_empty() {
            block_doc = None;
            match comment {
                Some(c) => pending_doc.push(c.trim_start_matches('#').trim().to_string()),
                None => {
                    // A blank line ends the file's leading comment block.
                    if leading && !pending_doc.is_empty() {
                        spec.doc.append(&mut pending_doc);
                    }
                    pending_doc.clear();
                }
            }
            continue;
        }
        leading = false;
        let mut doc = std::mem::take(&mut pending_doc);
        if doc.is_empty() {
            doc = block_doc.clone().unwrap_or_default();
        }
        block_doc = Some(doc.clone());
        if let Some(c) = comment {
            let c = c.trim();
            if !c.is_empty() {
                doc.push(c.to_string());
            }
        }
        let (type_str, rest) = code
            .split_once(char::is_whitespace)
            .ok_or_else(|| err(lineno, format!("expected 'TYPE NAME', got '{code}'")))?;
        let (base, array) = parse_type(type_str, package).map_err(|m| err(lineno, m))?;
        let rest = rest.trim();
        // `NAME=VALUE` or `NAME = VALUE` is a constant; `name VALUE` a field with a default
        // (whose value may itself contain '=').
        let name_end = rest
            .find(|c: char| c.is_whitespace() || c == '=')
            .unwrap_or(rest.len());
        let after_name = rest[name_end..].trim_start();
        if let Some(value) = after_name.strip_prefix('=') {
            let cname = &rest[..name_end];
            if !is_constant_name(cname) {
                return Err(err(
                    lineno,
                    format!("bad constant name '{cname}' (UPPER_CASE)"),
                ));
            }
            if array != ArrayKind::Single || matches!(base, BaseType::Named { .. }) {
                return Err(err(
                    lineno,
                    "constants must be of a primitive or string type".into(),
                ));
            }
            let value = parse_scalar(value, &base).map_err(|m| err(lineno, m))?;
            if !names.insert(cname.to_string()) {
                return Err(err(lineno, format!("duplicate name '{cname}'")));
            }
            spec.constants.push(Constant {
                name: cname.to_string(),
                ty: base,
                value,
                doc,
            });
        } else {
            let (fname, default) = match rest.split_once(char::is_whitespace) {
                Some((n, d)) => (n, Some(d.trim())),
                None => (rest, None),
            };
            if !is_field_name(fname) {
                return Err(err(
                    lineno,
                    format!("bad field name '{fname}' (lower_snake_case)"),
                ));
            }
            let default = match default {
                Some(d) => Some(parse_value(d, &base, array).map_err(|m| err(lineno, m))?),
                None => None,
            };
            if !names.insert(fname.to_string()) {
                return Err(err(lineno, format!("duplicate name '{fname}'")));
            }
            spec.fields.push(Field {
                name: fname.to_string(),
                base,
                array,
                default,
                doc,
            });
        }
    }
    Ok(spec)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<MsgSpec, ParseError> {
        parse_msg("pkg", "Thing", text)
    }

    #[test]
    fn fields_keep_file_order_and_types() {
        let spec = parse(
            "# Doc of the message.\n\n# x doc\nfloat64 x  # [m]\nstring<=8 name\n\
             Other[] others\nstd_msgs/Header header\nuint8[4] quad\nint32[<=3] few\n",
        )
        .unwrap();
        assert_eq!(spec.doc, vec!["Doc of the message."]);
        let names: Vec<&str> = spec.fields.iter().map(|f| f.name.as_str()).collect();
        assert_eq!(names, ["x", "name", "others", "header", "quad", "few"]);
        assert_eq!(spec.fields[0].doc, vec!["x doc", "[m]"]);
        // The block comment carries over to the next line, the trailing one does not.
        assert_eq!(spec.fields[1].doc, vec!["x doc"]);
        assert_eq!(spec.fields[1].base, BaseType::String { bound: Some(8) });
        assert_eq!(
            spec.fields[2].base,
            BaseType::Named {
                package: "pkg".into(),
                name: "Other".into()
            }
        );
        assert_eq!(spec.fields[2].array, ArrayKind::Unbounded);
        assert_eq!(spec.fields[4].array, ArrayKind::Fixed(4));
        assert_eq!(spec.fields[5].array, ArrayKind::Bounded(3));
        assert_eq!(spec.dependencies(), ["pkg/Other", "std_msgs/Header"]);
    }

    #[test]
    fn constants_and_defaults() {
        let spec = parse(
            "uint8 A=3\nint8 NEG = -128\nfloat32 F=1\nstring S=\"a # not a comment\" # c\n\
             bool B=True\nint32 v 7\nstring eq \"a=b\"\nfloat64[2] w [1.5, -2]\nstring s 'it\\'s'\n",
        )
        .unwrap();
        let values: Vec<&Literal> = spec.constants.iter().map(|c| &c.value).collect();
        assert_eq!(
            values,
            [
                &Literal::Int(3),
                &Literal::Int(-128),
                &Literal::Float(1.0),
                &Literal::Str("a # not a comment".into()),
                &Literal::Bool(true)
            ]
        );
        assert_eq!(spec.constants[3].doc, vec!["c"]);
        assert_eq!(spec.fields[0].default, Some(Literal::Int(7)));
        assert_eq!(spec.fields[1].default, Some(Literal::Str("a=b".into())));
        assert_eq!(
            spec.fields[2].default,
            Some(Literal::List(vec![
                Literal::Float(1.5),
                Literal::Float(-2.0)
            ]))
        );
        assert_eq!(spec.fields[3].default, Some(Literal::Str("it's".into())));
    }

    #[test]
    fn rejects_bad_input_with_the_line() {
        let cases = [
            ("uint8 A=256\n", "out of range"),
            ("float32 F=1e39\n", "not finite"),
            ("uint8 x\nuint8 x\n", "duplicate"),
            ("float64 BadName\n", "bad field name"),
            ("uint8 lower=1\n", "bad constant name"),
            ("wstring w\n", "wstring"),
            ("int32[0] z\n", "size 0"),
            ("int32[2] z [1]\n", "1 items"),
            ("float64\n", "expected 'TYPE NAME'"),
            ("Foo[] f [1]\n", "cannot have a value"),
            ("string s \"open\n", "unterminated"),
        ];
        for (text, needle) in cases {
            let e = parse(text).unwrap_err();
            assert!(e.to_string().contains(needle), "{text:?}: {e}");
            assert!(e.line >= 1, "{text:?}: {e}");
        }
    }
}
