//! Test helper for Rust <-> rclpy interoperability of every message type of `v2x-msgs`.
//!
//! For each type `pkg/msg/Name` it subscribes to `<prefix>/<pkg>/<Name>/in`, and for
//! every message received it republishes the decoded value on `<prefix>/<pkg>/<Name>/out`
//! and prints a JSON line `{"event":"received","type":...,"cdr":<hex of the Rust CDR
//! encoding of the decoded value>}` to stdout. It prints `{"event":"ready"}` once all
//! endpoints exist, and exits on SIGINT/SIGTERM.
//!
//! `v2x-msgs-echo --definitions` prints `{type: full definition}` as one JSON object and
//! exits. Options: `--prefix /name` (default `/v2x_echo`). The domain is `ROS_DOMAIN_ID`.

use std::io::Write;
use std::process::ExitCode;

use serde_json::json;
use tokio::task::JoinSet;
use v2x_msgs::{to_cdr, MessageVisitor, RosMessage};
use v2x_ros::ros2_client::qos::Durability;
use v2x_ros::ros2_client::QosProfile;
use v2x_ros::{
    topics::STREAM_QOS, RosError, Shutdown, Topic, TypedPublisher, TypedSubscription, V2xNode,
};

/// Reliable, keep last 10, transient local both ways: a sample written before the other
/// end has matched (discovery is not symmetric in time) still arrives.
const ECHO_QOS: QosProfile = STREAM_QOS.durability(Durability::TransientLocal);

fn emit(value: serde_json::Value) {
    let mut out = std::io::stdout().lock();
    // The test reads stdout; if it has gone away there is nobody left to tell.
    let _ = writeln!(out, "{value}").and_then(|()| out.flush());
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

struct Definitions(serde_json::Map<String, serde_json::Value>);

impl MessageVisitor for Definitions {
    fn visit<M: RosMessage>(&mut self) {
        self.0
            .insert(M::TYPE_NAME.to_string(), M::DEFINITION.into());
    }
}

/// Creates the endpoints of every type and spawns their echo loops.
struct Echoes<'a> {
    node: &'a mut V2xNode,
    prefix: &'a str,
    tasks: JoinSet<()>,
    error: Option<RosError>,
}

impl MessageVisitor for Echoes<'_> {
    fn visit<M: RosMessage>(&mut self) {
        if self.error.is_some() {
            return;
        }
        let base = format!("{}/{}/{}", self.prefix, M::PACKAGE, M::NAME);
        let sub = self
            .node
            .subscription(&Topic::<M>::with_name(format!("{base}/in"), ECHO_QOS));
        let publ = self
            .node
            .publisher(&Topic::<M>::with_name(format!("{base}/out"), ECHO_QOS));
        match (sub, publ) {
            (Ok(sub), Ok(publ)) => {
                self.tasks
                    .spawn(echo_loop(sub, publ, self.node.logger().clone()));
            }
            (Err(e), _) | (_, Err(e)) => self.error = Some(e),
        }
    }
}

async fn echo_loop<M: RosMessage>(
    sub: TypedSubscription<M>,
    publ: TypedPublisher<M>,
    logger: v2x_ros::Logger,
) {
    loop {
        match sub.recv().await {
            Ok(msg) => {
                match to_cdr(&msg) {
                    Ok(bytes) => {
                        emit(json!({"event": "received", "type": M::TYPE_NAME, "cdr": hex(&bytes)}))
                    }
                    Err(e) => logger.error(format_args!("{e}")),
                }
                if let Err(e) = publ.publish_async(msg).await {
                    logger.error(format_args!("{e}"));
                }
            }
            Err(e) => {
                logger.warn(format_args!("{e}"));
                emit(json!({"event": "error", "type": M::TYPE_NAME, "error": e.to_string()}));
            }
        }
    }
}

async fn run(prefix: &str) -> Result<(), RosError> {
    let shutdown = Shutdown::on_signals()?;
    let mut node = V2xNode::new("/", "v2x_msgs_echo")?;
    let mut echoes = Echoes {
        node: &mut node,
        prefix,
        tasks: JoinSet::new(),
        error: None,
    };
    v2x_msgs::visit_all(&mut echoes);
    let Echoes {
        mut tasks, error, ..
    } = echoes;
    if let Some(e) = error {
        return Err(e);
    }
    node.start_spinner()?;
    node.logger().info(format_args!(
        "echoing {} types under {prefix} on domain {}",
        v2x_msgs::ALL_TYPE_NAMES.len(),
        node.domain_id()
    ));
    emit(
        json!({"event": "ready", "domain_id": node.domain_id(), "types": v2x_msgs::ALL_TYPE_NAMES}),
    );
    let reason = shutdown.wait().await;
    node.logger()
        .info(format_args!("shutting down ({reason:?})"));
    tasks.shutdown().await;
    node.shutdown().await;
    Ok(())
}

fn main() -> ExitCode {
    v2x_ros::init_stderr_logging();
    let mut prefix = "/v2x_echo".to_string();
    let mut args = std::env::args().skip(1);
    while let Some(arg) = args.next() {
        match arg.as_str() {
            "--definitions" => {
                let mut defs = Definitions(serde_json::Map::new());
                v2x_msgs::visit_all(&mut defs);
                emit(serde_json::Value::Object(defs.0));
                return ExitCode::SUCCESS;
            }
            "--prefix" => match args.next() {
                Some(p) => prefix = p,
                None => {
                    eprintln!("error: --prefix needs a value");
                    return ExitCode::from(2);
                }
            },
            other => {
                eprintln!(
                    "error: unknown argument {other:?} (options: --prefix NAME, --definitions)"
                );
                return ExitCode::from(2);
            }
        }
    }
    let runtime = match tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
    {
        Ok(rt) => rt,
        Err(e) => {
            eprintln!("error: cannot start the async runtime: {e}");
            return ExitCode::FAILURE;
        }
    };
    match runtime.block_on(run(&prefix)) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
