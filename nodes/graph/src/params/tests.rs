use clap::Parser;
use v2x_core::modes::Mode;

use super::*;
use crate::options::DecisionArgs;
use crate::run::{LogLevel, NodeArgs};

/// A node's options as the nodes have them: its own, the decision's, the process's; its
/// default namespace follows from its vehicle id, as a vehicle agent's does.
#[derive(Debug, Parser, PartialEq)]
struct Cli {
    #[arg(long)]
    vehicle_id: String,
    #[arg(long, default_value_t = 5)]
    max_nodes: u64,
    #[arg(long, default_value_t = 0.5)]
    order_timeout: f64,
    #[arg(long)]
    llm_url: Option<String>,
    #[command(flatten)]
    decision: DecisionArgs,
    #[command(flatten)]
    node: NodeArgs,
}

fn fqn(c: &Cli) -> String {
    c.node
        .fully_qualified(&format!("/{}", c.vehicle_id), "agent")
}

fn parse(args: &[&str]) -> Result<Parsed<Cli>, ParamError> {
    super::parse("agent", args.iter().map(OsString::from), fqn)
}

fn cli(args: &[&str]) -> Cli {
    parse(args).unwrap_or_else(|e| panic!("{args:?}: {e}")).cli
}

fn error(args: &[&str]) -> String {
    let e = parse(args).expect_err("an error").to_string();
    assert!(!e.contains('\n'), "one line: {e}");
    e
}

/// A parameter file of this test's own.
fn file(name: &str, text: &str) -> String {
    let path = std::env::temp_dir().join(format!("v2x-params-{}-{name}.yaml", std::process::id()));
    std::fs::write(&path, text).unwrap();
    path.display().to_string()
}

#[test]
fn the_parameters_are_the_long_options_named_with_underscores() {
    let cmd = Cli::command();
    let params = parameters(&cmd);
    let names: Vec<(&str, Kind)> = params.iter().map(|p| (p.name.as_str(), p.kind)).collect();
    assert_eq!(
        names,
        [
            ("vehicle_id", Kind::String),
            ("max_nodes", Kind::Integer),
            ("order_timeout", Kind::Double),
            ("llm_url", Kind::String),
            ("mode", Kind::String),
            ("dt_safe", Kind::Double),
            ("strict", Kind::Bool),
            ("detect_range", Kind::Double),
            ("log_level", Kind::String),
        ],
        "no help, version, namespace or node name"
    );
}

#[test]
fn p_sets_options_by_type() {
    let c = cli(&[
        "--ros-args",
        "-p",
        "vehicle_id:=cav2",
        "-p",
        "max_nodes:=7",
        "-p",
        "order_timeout:=2",
        "-p",
        "dt_safe:=1.25",
        "-p",
        "strict:=true",
        "-p",
        "mode:=fcfs",
        "-p",
        "llm_url:=http://h:1/v1",
        "-p",
        "log_level:=debug",
    ]);
    assert_eq!(c.vehicle_id, "cav2");
    assert_eq!(c.max_nodes, 7);
    assert_eq!(c.order_timeout, 2.0, "an integer is taken for a double");
    assert_eq!(c.decision.dt_safe, 1.25);
    assert!(c.decision.strict);
    assert_eq!(c.decision.mode, Mode::Fcfs);
    assert_eq!(c.llm_url.as_deref(), Some("http://h:1/v1"));
    assert_eq!(c.node.log_level, LogLevel::Debug);
    let off = cli(&["--vehicle-id", "a", "--ros-args", "-p", "strict:=false"]);
    assert!(!off.decision.strict);
    let neg = cli(&["--vehicle-id", "a", "--ros-args", "-p", "dt_safe:=-1"]);
    assert_eq!(neg.decision.dt_safe, -1.0, "a negative value is a value");
}

#[test]
fn flags_win_over_parameters_and_later_parameters_over_earlier() {
    let defaults = file(
        "prec",
        "/**:\n  ros__parameters:\n    max_nodes: 1\n    dt_safe: 3.0\n    order_timeout: 9.0\n",
    );
    let c = cli(&[
        "--vehicle-id",
        "cav0",
        "--dt-safe",
        "2",
        "--ros-args",
        "--params-file",
        &defaults,
        "-p",
        "max_nodes:=4",
        "-p",
        "dt_safe:=5.0",
    ]);
    assert_eq!(c.max_nodes, 4, "-p after the file");
    assert_eq!(c.decision.dt_safe, 2.0, "the flag over both");
    assert_eq!(c.order_timeout, 9.0, "the file over the default");
    let level = cli(&[
        "--vehicle-id",
        "a",
        "--ros-args",
        "-p",
        "log_level:=error",
        "--log-level",
        "WARN",
    ]);
    assert_eq!(level.node.log_level, LogLevel::Warn);
}

#[test]
fn node_keys_select_by_the_name_the_options_give() {
    let f = file(
        "keys",
        "
/**:
  ros__parameters:
    max_nodes: 2
/**/agent:
  ros__parameters:
    order_timeout: 3.0
/cav1/agent:
  ros__parameters:
    dt_safe: 4.0
/fleet/cav1/agent:
  ros__parameters:
    detect_range: 60.0
/cav1/other:
  ros__parameters:
    unknown_here: 1
",
    );
    // The default namespace comes from the vehicle id, given as a flag or a parameter.
    for args in [
        &["--vehicle-id", "cav1", "--ros-args", "--params-file", &f][..],
        &["--ros-args", "--params-file", &f, "-p", "vehicle_id:=cav1"][..],
    ] {
        let c = cli(args);
        assert_eq!(
            (c.max_nodes, c.order_timeout, c.decision.dt_safe),
            (2, 3.0, 4.0),
            "{args:?}"
        );
        assert_eq!(
            c.decision.detect_range,
            DecisionArgs::default().detect_range
        );
    }
    let c = cli(&[
        "--vehicle-id",
        "cav1",
        "--ros-args",
        "--params-file",
        &f,
        "-r",
        "__ns:=/fleet/cav1",
    ]);
    assert_eq!(c.node.namespace.as_deref(), Some("/fleet/cav1"));
    assert_eq!(c.decision.detect_range, 60.0);
    assert_eq!(c.decision.dt_safe, DecisionArgs::default().dt_safe);
    // Renamed, the node takes only the keys of its new name.
    let renamed = cli(&[
        "--vehicle-id",
        "cav1",
        "--ros-args",
        "--params-file",
        &f,
        "-r",
        "__node:=other2",
    ]);
    assert_eq!(renamed.node.node_name.as_deref(), Some("other2"));
    assert_eq!((renamed.max_nodes, renamed.order_timeout), (2, 0.5));
    let e = error(&[
        "--vehicle-id",
        "cav1",
        "--ros-args",
        "--params-file",
        &f,
        "-r",
        "__node:=other",
    ]);
    assert!(e.starts_with("unknown parameter unknown_here ("), "{e}");
    assert!(e.contains("key /cav1/other) for /cav1/other"), "{e}");
    assert!(e.contains("its parameters: vehicle_id, max_nodes"), "{e}");
}

#[test]
fn remapping_wins_over_the_namespace_flag() {
    let c = cli(&[
        "--vehicle-id",
        "a",
        "--namespace",
        "/x",
        "--ros-args",
        "-r",
        "__ns:=/y",
    ]);
    assert_eq!(c.node.namespace.as_deref(), Some("/y"));
    assert_eq!(fqn(&c), "/y/agent");
    assert_eq!(fqn(&cli(&["--vehicle-id", "a"])), "/a/agent");
    let root = cli(&["--vehicle-id", "a", "--ros-args", "-r", "__ns:=/"]);
    assert_eq!(fqn(&root), "/agent");
}

#[test]
fn bad_parameters_are_one_line_each() {
    let id = ["--vehicle-id", "a", "--ros-args"];
    fn with<'a>(id: &[&'a str], more: &[&'a str]) -> Vec<&'a str> {
        [id, more].concat()
    }
    let with = |more: &[&'static str]| with(&id, more);
    for (args, says) in [
        (
            with(&["-p", "max_node:=1"]),
            "unknown parameter max_node (-p) for /a/agent",
        ),
        (with(&["-p", "max-nodes:=1"]), "unknown parameter max-nodes"),
        (
            with(&["-p", "namespace:=/x"]),
            "unknown parameter namespace",
        ),
        (with(&["-p", "help:=true"]), "unknown parameter help"),
        (
            with(&["-p", "max_nodes:=1.5"]),
            "max_nodes (-p) must be an integer, got double 1.5",
        ),
        (
            with(&["-p", "dt_safe:=fast"]),
            "dt_safe (-p) must be a double, got string \"fast\"",
        ),
        (
            with(&["-p", "strict:=1"]),
            "strict (-p) must be a bool, got integer 1",
        ),
        (
            with(&["-p", "vehicle_id:=3"]),
            "vehicle_id (-p) must be a string, got integer 3",
        ),
        (
            with(&["-p", "mode:=[ivd]"]),
            "mode (-p) must be a string, got list",
        ),
        (
            with(&["-p", "mode:=fast"]),
            "invalid value 'fast' for '--mode",
        ),
        (
            with(&["-p", "max_nodes:=-1"]),
            "invalid value '-1' for '--max-nodes",
        ),
        (
            with(&["--params-file", "/nonexistent/p.yaml"]),
            "--params-file /nonexistent/p.yaml: ",
        ),
    ] {
        let e = error(&args);
        assert!(e.contains(says), "{args:?}: {e}");
    }
    let typed = file(
        "typed",
        "/**:\n  ros__parameters:\n    order_timeout: \"1.0\"\n",
    );
    let e = error(&[&id[..], &["--params-file", &typed]].concat());
    assert!(
        e.contains(&format!(
            "order_timeout ({typed}, key /**) must be a double, got string \"1.0\""
        )),
        "{e}"
    );
    let malformed = file("malformed", "/**:\n  ros__parameters: {a: 1\n");
    let e = error(&[&id[..], &["--params-file", &malformed]].concat());
    assert!(
        e.starts_with(&format!("{malformed}: malformed YAML: ")),
        "{e}"
    );
    let e = error(&["--ros-args", "-p", "max_nodes:=2"]);
    assert!(
        e.contains("--vehicle-id"),
        "a missing option is clap's line: {e}"
    );
    for f in [typed, malformed] {
        std::fs::remove_file(f).unwrap();
    }
}

#[test]
fn the_values_in_force_are_every_parameter_set_or_defaulted() {
    let p = parse(&["--vehicle-id", "cav0", "--ros-args", "-p", "dt_safe:=2.5"]).unwrap();
    let get = |name: &str| {
        p.values
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, v)| v.clone())
    };
    assert_eq!(get("vehicle_id"), Some(Value::String("cav0".into())));
    assert_eq!(get("dt_safe"), Some(Value::Double(2.5)));
    assert_eq!(get("max_nodes"), Some(Value::Integer(5)));
    assert_eq!(get("strict"), Some(Value::Bool(false)));
    assert_eq!(get("mode"), Some(Value::String("iign".into())));
    assert_eq!(get("llm_url"), None, "no value, not listed");
}

#[test]
fn help_is_not_an_error_line() {
    match parse(&["--help"]) {
        Err(ParamError::Cli(e)) => assert!(!e.use_stderr()),
        other => panic!("{other:?}"),
    }
}
