//! Prompt templates (`nodes/llm/prompts/*.txt`, format in its README) and the text
//! renderings of the negotiation requests that fill them.

use std::fmt::Write as _;
use std::path::Path;

use v2x_core::conflict::{Precedence, PrecedenceReason, Situation};
use v2x_core::negotiation::{GroupOrder, PairDecision, PairVotes, Violation};

use crate::error::{LlmError, LlmResult};

/// Environment variable naming a folder of templates to use instead of the built-in ones.
pub const PROMPTS_DIR_ENV: &str = "V2X_LLM_PROMPTS_DIR";

const BUILTIN: [(&str, &str); 5] = [
    ("viewpoint", include_str!("../prompts/viewpoint.txt")),
    ("classify", include_str!("../prompts/classify.txt")),
    ("resolve", include_str!("../prompts/resolve.txt")),
    ("global_order", include_str!("../prompts/global_order.txt")),
    ("rules", include_str!("../prompts/rules.txt")),
];

/// One parsed template: a system and a user message with `{{placeholders}}`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Template {
    /// The decision it renders (`viewpoint`, ...; the file name without `.txt`).
    pub name: String,
    /// Its `# version: N` line: bumped whenever the text changes, so transcripts and
    /// replays name the exact wording (`name@version`).
    pub version: u32,
    system: String,
    user: String,
}

fn template_error(name: &str, reason: impl std::fmt::Display) -> LlmError {
    LlmError::Config(format!("prompt template {name}: {reason}"))
}

/// Comment-free lines of a template file and its `# version: N`.
fn strip_comments(name: &str, text: &str) -> LlmResult<(Vec<String>, u32)> {
    let mut version = None;
    let mut lines = Vec::new();
    for line in text.lines() {
        match line.strip_prefix('#') {
            Some(c) => {
                if let Some(v) = c.trim().strip_prefix("version:") {
                    let v = v
                        .trim()
                        .parse()
                        .map_err(|_| template_error(name, format!("bad version {v:?}")))?;
                    version = Some(v);
                }
            }
            None => lines.push(line.to_owned()),
        }
    }
    let version = version.ok_or_else(|| template_error(name, "no `# version: N` line"))?;
    Ok((lines, version))
}

impl Template {
    /// Parse a template file's text.
    pub fn parse(name: &str, text: &str) -> LlmResult<Self> {
        let (lines, version) = strip_comments(name, text)?;
        let (mut system, mut user, mut section) = (Vec::new(), Vec::new(), None);
        for line in lines {
            match line.trim() {
                "[system]" => section = Some(true),
                "[user]" => section = Some(false),
                _ => match section {
                    Some(true) => system.push(line),
                    Some(false) => user.push(line),
                    None if line.trim().is_empty() => {}
                    None => return Err(template_error(name, "text before [system]/[user]")),
                },
            }
        }
        if system.is_empty() || user.is_empty() {
            return Err(template_error(
                name,
                "needs a [system] and a [user] section",
            ));
        }
        Ok(Self {
            name: name.to_owned(),
            version,
            system: system.join("\n"),
            user: user.join("\n"),
        })
    }

    /// `name@version`, as recorded in transcripts.
    pub fn id(&self) -> String {
        format!("{}@{}", self.name, self.version)
    }

    /// Render `(system, user)` with `vars`. A line that is only a placeholder with an empty
    /// value is dropped; an unknown placeholder is an error.
    pub fn render(&self, vars: &[(&str, String)]) -> LlmResult<(String, String)> {
        Ok((
            self.render_text(&self.system, vars)?,
            self.render_text(&self.user, vars)?,
        ))
    }

    fn render_text(&self, text: &str, vars: &[(&str, String)]) -> LlmResult<String> {
        let mut out = Vec::new();
        for line in text.lines() {
            let mut rendered = String::new();
            let mut rest = line;
            while let Some(start) = rest.find("{{") {
                let end = rest[start..].find("}}").ok_or_else(|| {
                    template_error(&self.name, format!("unclosed placeholder in {line:?}"))
                })?;
                let key = rest[start + 2..start + end].trim();
                let value = vars
                    .iter()
                    .find(|(k, _)| *k == key)
                    .map(|(_, v)| v.as_str())
                    .ok_or_else(|| {
                        template_error(&self.name, format!("unknown placeholder {{{{{key}}}}}"))
                    })?;
                rendered.push_str(&rest[..start]);
                rendered.push_str(value);
                rest = &rest[start + end + 2..];
            }
            rendered.push_str(rest);
            let only_placeholder = line.trim().starts_with("{{")
                && line.trim().ends_with("}}")
                && line.matches("{{").count() == 1;
            if !(only_placeholder && rendered.trim().is_empty()) {
                out.push(rendered);
            }
        }
        Ok(out.join("\n").trim_end().to_owned())
    }
}

/// The templates of the four decisions and the shared rules text.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Prompts {
    /// Decision 1, a vehicle's viewpoint.
    pub viewpoint: Template,
    /// Decision 2, consistency classes.
    pub classify: Template,
    /// Decision 3, divergence resolution.
    pub resolve: Template,
    /// Decision 4, the global order at the roadside unit.
    pub global_order: Template,
    /// Text of `rules.txt` (its version in [`Prompts::rules_version`]).
    pub rules: String,
    /// The `# version: N` of `rules.txt`.
    pub rules_version: u32,
}

impl Prompts {
    /// The templates compiled into the crate (`nodes/llm/prompts/`).
    pub fn builtin() -> LlmResult<Self> {
        Self::from_texts(|name| {
            BUILTIN
                .iter()
                .find(|(n, _)| *n == name)
                .map(|(_, t)| (*t).to_owned())
                .ok_or_else(|| template_error(name, "missing built-in template"))
        })
    }

    /// The templates in `dir` (`viewpoint.txt`, `classify.txt`, `resolve.txt`,
    /// `global_order.txt`, `rules.txt`).
    pub fn from_dir(dir: &Path) -> LlmResult<Self> {
        Self::from_texts(|name| {
            let path = dir.join(format!("{name}.txt"));
            std::fs::read_to_string(&path)
                .map_err(|e| template_error(name, format!("{}: {e}", path.display())))
        })
    }

    /// [`Prompts::from_dir`] of `$V2X_LLM_PROMPTS_DIR` if set, else [`Prompts::builtin`].
    pub fn from_env() -> LlmResult<Self> {
        match std::env::var_os(PROMPTS_DIR_ENV) {
            Some(dir) => Self::from_dir(Path::new(&dir)),
            None => Self::builtin(),
        }
    }

    fn from_texts(get: impl Fn(&str) -> LlmResult<String>) -> LlmResult<Self> {
        let (rules, rules_version) = strip_comments("rules", &get("rules")?)?;
        Ok(Self {
            viewpoint: Template::parse("viewpoint", &get("viewpoint")?)?,
            classify: Template::parse("classify", &get("classify")?)?,
            resolve: Template::parse("resolve", &get("resolve")?)?,
            global_order: Template::parse("global_order", &get("global_order")?)?,
            rules: rules.join(" ").trim().to_owned(),
            rules_version,
        })
    }
}

/// The JSON key of a pair in replies: `"a vs b"`.
pub fn pair_key(a: &str, b: &str) -> String {
    format!("{a} vs {b}")
}

fn metres(d: f64) -> String {
    format!("{d:.1} m")
}

/// Vehicles, conflict points and car following of a situation.
pub fn situation(s: &Situation) -> String {
    let mut out =
        String::from("Vehicles (speed; distance to the stop line; free-flow arrival time):\n");
    for v in &s.vehicles {
        let stop = match v.to_stop_line {
            Some(d) if d >= 0.0 => format!("{} to the stop line", metres(d)),
            Some(_) => "past the stop line".to_owned(),
            None => "no stop line".to_owned(),
        };
        let _ = writeln!(
            out,
            "- {}: {:.1} m/s; {stop}; arrives in {:.1} s",
            v.id, v.speed, v.eta
        );
    }
    if s.conflicts.is_empty() {
        out.push_str("Conflict points: none.\n");
    } else {
        out.push_str(
            "Conflict points (each vehicle's distance to it and free-flow arrival time):\n",
        );
        for c in &s.conflicts {
            let kind = serde_json::to_value(c.kind)
                .ok()
                .and_then(|v| v.as_str().map(str::to_owned))
                .unwrap_or_default();
            let _ = writeln!(
                out,
                "- {} and {} ({kind}): {} {} / {:.1} s, {} {} / {:.1} s",
                c.a,
                c.b,
                c.a,
                metres(c.dist_a),
                c.eta_a,
                c.b,
                metres(c.dist_b),
                c.eta_b
            );
        }
    }
    if s.leader_follower.is_empty() {
        out.push_str("Car following: none.");
    } else {
        out.push_str("Car following (leader -> follower, gap):");
        for p in &s.leader_follower {
            let _ = write!(
                out,
                "\n- {} -> {} ({})",
                p.leader,
                p.follower,
                metres(p.gap)
            );
        }
    }
    out
}

/// The precedences fixed by physics, or "" if none.
pub fn required(required: &[Precedence]) -> String {
    if required.is_empty() {
        return String::new();
    }
    let mut out = String::from("Fixed precedences (they must hold):");
    for p in required {
        let why = match p.reason {
            PrecedenceReason::Leader => "leader before follower",
            PrecedenceReason::Committed => "already committed to the conflict zone",
        };
        let _ = write!(out, "\n- {} before {} ({why})", p.first, p.second);
    }
    out
}

/// One line per pair: `- "a vs b": a or b`.
pub fn pair_lines<'a>(pairs: impl IntoIterator<Item = (&'a str, &'a str)>) -> String {
    let lines: Vec<String> = pairs
        .into_iter()
        .map(|(a, b)| format!("- \"{}\": {a} or {b}", pair_key(a, b)))
        .collect();
    lines.join("\n")
}

/// The answer shape for per-pair replies: `{"a vs b": "<a or b>", ...}`.
pub fn pair_shape<'a>(
    pairs: impl IntoIterator<Item = (&'a str, &'a str)>,
    value: impl Fn(&str, &str) -> String,
) -> String {
    let items: Vec<String> = pairs
        .into_iter()
        .map(|(a, b)| format!("\"{}\": \"<{}>\"", pair_key(a, b), value(a, b)))
        .collect();
    format!("{{{}}}", items.join(", "))
}

/// One line per pair with each vehicle's vote.
pub fn votes(pairs: &[PairVotes]) -> String {
    let lines: Vec<String> = pairs
        .iter()
        .map(|p| {
            let votes: Vec<String> = p
                .votes
                .iter()
                .map(|v| format!("{} wants {} first", v.vehicle, v.first))
                .collect();
            let votes = if votes.is_empty() {
                "no viewpoint".to_owned()
            } else {
                votes.join("; ")
            };
            format!("- \"{}\": {votes}", pair_key(&p.a, &p.b))
        })
        .collect();
    lines.join("\n")
}

/// The agreed pairs, or "" if none.
pub fn agreed(agreed: &[PairDecision]) -> String {
    decisions("Agreed by all (keep them):", agreed)
}

/// The waived intra-group priorities, or "" if none.
pub fn waived(waived: &[PairDecision]) -> String {
    decisions(
        "These group priorities cannot be kept together with the fixed precedences and are waived:",
        waived,
    )
}

fn decisions(title: &str, ds: &[PairDecision]) -> String {
    if ds.is_empty() {
        return String::new();
    }
    let mut out = title.to_owned();
    for d in ds {
        let _ = write!(out, "\n- {} before {}", d.first, d.second);
    }
    out
}

/// The disputed pairs with their tallies.
pub fn disputed(pairs: &[PairVotes]) -> String {
    let lines: Vec<String> = pairs
        .iter()
        .map(|p| {
            let (a, b) = p.tally();
            format!(
                "- \"{}\": {a} prefer {} first, {b} prefer {} first",
                pair_key(&p.a, &p.b),
                p.a,
                p.b
            )
        })
        .collect();
    lines.join("\n")
}

/// The broken rules of the previous round, or "" in round 1.
pub fn violations(round: u32, violations: &[Violation]) -> String {
    if violations.is_empty() {
        return String::new();
    }
    let mut out =
        format!("This is renegotiation round {round}. The previous answer broke these rules:");
    for v in violations {
        let _ = write!(out, "\n- {v}");
    }
    out
}

/// One line per group order.
pub fn groups(groups: &[GroupOrder]) -> String {
    let lines: Vec<String> = groups
        .iter()
        .map(|g| format!("- group {}: {}", g.group, g.order.join(" -> ")))
        .collect();
    lines.join("\n")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builtin_templates_parse_with_versions() {
        let p = Prompts::builtin().unwrap();
        for t in [&p.viewpoint, &p.classify, &p.resolve, &p.global_order] {
            assert!(t.version >= 1, "{}", t.name);
            assert!(
                !t.system.contains("{{"),
                "{}: system messages carry no per-request data",
                t.name
            );
        }
        assert_eq!(p.viewpoint.id(), "viewpoint@2");
        assert!(
            p.rules.starts_with("no vehicle may be omitted"),
            "{}",
            p.rules
        );
    }

    #[test]
    fn rendering_fills_drops_empty_lines_and_rejects_unknown_keys() {
        let t = Template::parse(
            "t",
            "# version: 3\n[system]\nS {{a}}\n[user]\nline {{a}}\n{{empty}}\n{{b}}\nend",
        )
        .unwrap();
        let (s, u) = t
            .render(&[
                ("a", "x".into()),
                ("empty", String::new()),
                ("b", "y\nz".into()),
            ])
            .unwrap();
        assert_eq!(s, "S x");
        assert_eq!(u, "line x\ny\nz\nend");
        let e = t.render(&[("a", "x".into())]).unwrap_err().to_string();
        assert!(e.contains("{{empty}}"), "{e}");
        assert!(Template::parse("t", "[system]\nx\n[user]\ny")
            .unwrap_err()
            .to_string()
            .contains("version"));
        assert!(Template::parse("t", "# version: 1\n[user]\ny")
            .unwrap_err()
            .to_string()
            .contains("[system]"));
        let e = Template::parse("t", "# version: 1\n[system]\n{{x\n[user]\ny")
            .unwrap()
            .render(&[])
            .unwrap_err();
        assert!(e.to_string().contains("unclosed"), "{e}");
    }

    #[test]
    fn from_dir_reads_the_repository_templates() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("prompts");
        assert_eq!(
            Prompts::from_dir(&dir).unwrap(),
            Prompts::builtin().unwrap()
        );
        let e = Prompts::from_dir(Path::new("/nonexistent"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("/nonexistent"), "{e}");
    }

    #[test]
    fn request_data_renders_readably() {
        assert_eq!(pair_lines([("a", "b")]), "- \"a vs b\": a or b");
        assert_eq!(
            pair_shape([("a", "b"), ("a", "c")], |x, y| format!("{x} or {y}")),
            r#"{"a vs b": "<a or b>", "a vs c": "<a or c>"}"#
        );
        assert_eq!(agreed(&[]), "");
        assert_eq!(
            agreed(&[PairDecision::new("a", "b")]),
            "Agreed by all (keep them):\n- a before b"
        );
        let v = violations(
            2,
            &[Violation::Cycle {
                ids: vec!["a".into(), "b".into(), "a".into()],
            }],
        );
        assert!(
            v.starts_with("This is renegotiation round 2") && v.contains("a before b before a"),
            "{v}"
        );
        assert_eq!(violations(1, &[]), "");
        assert_eq!(
            groups(&[GroupOrder {
                group: 1,
                order: vec!["a".into(), "b".into()]
            }]),
            "- group 1: a -> b"
        );
    }
}
