//! JSON-schema-constrained generation: a schema is compiled into a [`Grammar`], and a
//! [`Matcher`] walks it byte by byte, accepting exactly the prefixes of compact JSON
//! documents valid against the schema. The decoder asks the matcher which tokens keep the
//! output a valid prefix (see [`crate::constrain`]), so every completed reply parses and
//! validates.
//!
//! Supported schema subset (anything else is rejected with
//! [`LlmError::UnsupportedSchema`](crate::LlmError::UnsupportedSchema), never silently ignored):
//! - `{"type":"object","properties":{..},"required":[..],"additionalProperties":..}`:
//!   the decoder emits every property, in the order of `required` and then by name;
//! - `enum` / `const` of any JSON values (vehicle ids are string enums);
//! - `{"type":"array","items":S,"minItems":a,"maxItems":b,"uniqueItems":true}`;
//!   `uniqueItems` needs `items` to be an `enum`/`const`/`boolean` (at most 128 values) and
//!   then yields, with `minItems = maxItems = n`, a permutation of the `n` values;
//!   without `maxItems` at most [`DEFAULT_MAX_ITEMS`] items are generated;
//! - extension `"x-after": {"b": ["a", ...], ...}` on such a unique array of string enums:
//!   an item may only follow all of its listed predecessors (a precedence order; it must
//!   be acyclic). For a server that does not know them, [`strip_extensions`] removes `x-`
//!   keywords and [`lower_extensions`] first turns an `x-after` permutation into the `enum`
//!   of its admissible orders (up to [`MAX_LOWERED_ORDERS`]); [`Grammar::validate`] still
//!   checks them;
//! - `{"type":"string","minLength":a,"maxLength":b}` (no `pattern`/`format`; without
//!   `maxLength` at most [`DEFAULT_MAX_STRING`] characters are generated);
//! - `{"type":"integer","minimum":a,"maximum":b}` (a range of at most 1024 values is
//!   decoded exactly; wider ranges are only checked by [`Grammar::validate`]),
//!   `{"type":"number"}`, `{"type":"boolean"}`, `{"type":"null"}`;
//! - annotations (`title`, `description`, `$schema`, `default`, `examples`) are ignored.
//!
//! `{"type":"object"}` without `properties` (and [`Grammar::any_object`]) is any JSON
//! object, nested at most [`ANY_MAX_DEPTH`] levels: OpenAI's `json_object` mode; the schema
//! `true` is any JSON value.
//!
//! Output is compact: no whitespace outside strings; strings use only the escapes
//! `\" \\ \/ \b \f \n \r \t` and must be valid UTF-8.
//!
//! One job per file: `schema` compiles a schema into the representation in `compiled`,
//! which `matcher` walks byte by byte and `validate` checks parsed values against;
//! `lower` rewrites schemas for servers without the extensions.

mod compiled;
mod lower;
mod matcher;
mod schema;
mod validate;

#[cfg(test)]
mod tests;

pub use compiled::Grammar;
pub use lower::{lower_extensions, strip_extensions, MAX_LOWERED_ORDERS};
pub use matcher::Matcher;
pub use schema::{ANY_MAX_DEPTH, DEFAULT_MAX_ITEMS, DEFAULT_MAX_STRING};
