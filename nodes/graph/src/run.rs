//! The DDS loop every node shares, and the only code here that knows DDS: the
//! subscriptions a node's [`Logic`] declares feeding one event queue, its [`Outputs`]
//! published and logged, a tick for timeouts, the node's [`Health`] on `/diagnostics`
//! once a second, and a clean shutdown on SIGINT/SIGTERM.

use std::time::{Duration, Instant};

use clap::{Args, ValueEnum};
use tokio::sync::mpsc;
use tokio::task::JoinHandle;
use v2x_msgs::builtin_interfaces::Time;
use v2x_msgs::msg;
use v2x_msgs::visualization_msgs::MarkerArray;
use v2x_msgs::RosMessage;
use v2x_ros::ros2_client::qos::History;
use v2x_ros::{
    topics, Logger, RosError, Shutdown, Topic, TypedPublisher, TypedSubscription, V2xNode,
};

use crate::convert::diagnostics_msg;
use crate::health::Health;
use crate::io::{Event, Input, Level, Logic, Output, Outputs};

/// Reader history of every subscription: deep enough that a burst (one order per
/// vehicle, one viewpoint per member) is never cut while the node is busy.
const READER_DEPTH: usize = 256;

/// How often the timeouts are checked.
const TICK: Duration = Duration::from_millis(20);

/// How often `/diagnostics` is published (the rate operators' tools expect).
const DIAGNOSTICS_PERIOD: Duration = Duration::from_secs(1);

/// How long closing the node may take before the process exits anyway.
const SHUTDOWN_GRACE: Duration = Duration::from_secs(2);

/// Ends the process with status 1 if it is still running after `grace`: a DDS
/// participant that hangs while closing must not leave the process behind.
fn watchdog(grace: Duration) {
    std::thread::spawn(move || {
        std::thread::sleep(grace);
        eprintln!("error: the node did not close within {grace:?}; exiting");
        std::process::exit(1);
    });
}

/// Log level of a node.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum LogLevel {
    /// Everything, one line per step.
    Debug,
    /// Negotiation results and ignored input.
    Info,
    /// Ignored input, timeouts, fallbacks.
    Warn,
    /// Errors only.
    Error,
}

/// Options of the process (not of the decisions).
#[derive(Debug, Clone, PartialEq, Args)]
pub struct NodeArgs {
    /// What goes to /rosout and stderr (stderr: unless V2X_LOG says otherwise).
    #[arg(long, value_enum, default_value_t = LogLevel::Info)]
    pub log_level: LogLevel,
    /// ROS namespace of the node (topic names are absolute and do not change); also
    /// `--ros-args -r __ns:=NS`.
    #[arg(long)]
    pub namespace: Option<String>,
    /// ROS name of the node (default: the executable's); also `--ros-args -r
    /// __node:=NAME`.
    #[arg(long)]
    pub node_name: Option<String>,
}

impl NodeArgs {
    /// The node's namespace and name: the given ones, else the defaults.
    pub fn name<'a>(
        &'a self,
        default_namespace: &'a str,
        default_name: &'a str,
    ) -> (&'a str, &'a str) {
        (
            self.namespace.as_deref().unwrap_or(default_namespace),
            self.node_name.as_deref().unwrap_or(default_name),
        )
    }

    /// The fully qualified name, `/ns/name`.
    pub fn fully_qualified(&self, default_namespace: &str, default_name: &str) -> String {
        let (ns, name) = self.name(default_namespace, default_name);
        format!("{}/{name}", ns.trim_end_matches('/'))
    }

    /// Sets up stderr logging at the chosen level. Call first thing in `main`.
    pub fn init_logging(&self) {
        if std::env::var_os("V2X_LOG").is_none() {
            let level = match self.log_level {
                LogLevel::Debug => "debug",
                LogLevel::Info => "info",
                LogLevel::Warn => "warn",
                LogLevel::Error => "error",
            };
            // Before any other thread exists.
            std::env::set_var("V2X_LOG", level);
        }
        v2x_ros::init_stderr_logging();
    }
}

/// A node executable's options, [`NodeArgs`] among them, parsed with its ROS arguments
/// ([`crate::params`]) by [`parse_args`].
pub trait NodeCli: clap::CommandFactory + clap::FromArgMatches {
    /// The process options.
    fn node(&self) -> &NodeArgs;
    /// The namespace when none is given.
    fn default_namespace(&self) -> String {
        "/".to_owned()
    }
    /// The node's fully qualified name, `/ns/name`, for the logic `L`.
    fn fully_qualified<L: Logic>(&self) -> String {
        self.node()
            .fully_qualified(&self.default_namespace(), L::NAME)
    }
}

/// This process's options for the node of logic `L`, its ROS parameters and remappings
/// applied; exits with status 2 and one line on stderr when they are bad.
pub fn parse_args<C: NodeCli, L: Logic>() -> crate::params::Parsed<C> {
    crate::params::parse_or_exit(L::NAME, C::fully_qualified::<L>)
}

fn subscribe<M: RosMessage>(
    node: &mut V2xNode,
    topic: &Topic<M>,
) -> Result<TypedSubscription<M>, RosError> {
    let qos = topic.qos().clone().history(History::KeepLast {
        depth: READER_DEPTH,
    });
    node.subscription(&Topic::with_name(topic.name(), qos))
}

fn forward<M: RosMessage>(
    sub: TypedSubscription<M>,
    tx: mpsc::UnboundedSender<Event>,
    wrap: fn(M) -> Event,
    logger: Logger,
) -> JoinHandle<()> {
    tokio::spawn(async move {
        loop {
            match sub.recv().await {
                Ok(m) => {
                    if tx.send(wrap(m)).is_err() {
                        break;
                    }
                }
                Err(e) => logger.warn(format_args!("ignored: {e}")),
            }
        }
    })
}

#[derive(Default)]
struct Publishers {
    groups: Option<TypedPublisher<msg::GroupAssignment>>,
    viewpoints: Option<TypedPublisher<msg::PassOrderViewpoint>>,
    local_orders: Option<TypedPublisher<msg::PassOrder>>,
    pass_order: Option<TypedPublisher<msg::PassOrder>>,
    records: Option<TypedPublisher<msg::NegotiationRecord>>,
    exchanges: Option<TypedPublisher<msg::ReasonerExchange>>,
    commands: Option<TypedPublisher<msg::AccelerationCommandArray>>,
    markers: Option<TypedPublisher<MarkerArray>>,
}

fn send<M: RosMessage>(publisher: &Option<TypedPublisher<M>>, msgs: Vec<M>, logger: &Logger) {
    if msgs.is_empty() {
        return;
    }
    let Some(p) = publisher else {
        logger.error(format_args!(
            "{} {} message(s) with no publisher",
            msgs.len(),
            M::TYPE_NAME
        ));
        return;
    };
    for m in msgs {
        if let Err(e) = p.publish(m) {
            logger.error(e);
        }
    }
}

impl Publishers {
    fn new(node: &mut V2xNode, outputs: &[Output]) -> Result<Self, RosError> {
        let mut p = Self::default();
        for o in outputs {
            match o {
                Output::Groups => p.groups = Some(node.publisher(&topics::GROUPS)?),
                Output::Viewpoints => p.viewpoints = Some(node.publisher(&topics::VIEWPOINTS)?),
                Output::LocalOrders => {
                    p.local_orders = Some(node.publisher(&topics::LOCAL_ORDERS)?)
                }
                Output::PassOrder => p.pass_order = Some(node.publisher(&topics::PASS_ORDER)?),
                Output::Records => p.records = Some(node.publisher(&topics::NEGOTIATION_RECORDS)?),
                Output::Exchanges => {
                    p.exchanges = Some(node.publisher(&topics::REASONER_EXCHANGES)?)
                }
                Output::Commands => {
                    p.commands = Some(node.publisher(&topics::ACCELERATION_COMMANDS)?)
                }
                Output::Markers => p.markers = Some(node.publisher(&topics::MARKERS)?),
            }
        }
        Ok(p)
    }

    /// Logs, then publishes in pipeline order (records before the orders they led to).
    fn publish(&self, out: Outputs, logger: &Logger, level: LogLevel) {
        for (l, line) in &out.log {
            match (l, level) {
                (Level::Warn, LogLevel::Error) => {}
                (Level::Warn, _) => logger.warn(line),
                (Level::Info, LogLevel::Debug | LogLevel::Info) => logger.info(line),
                (Level::Debug, LogLevel::Debug) => logger.debug(line),
                _ => {}
            }
        }
        send(&self.groups, out.groups, logger);
        send(&self.viewpoints, out.viewpoints, logger);
        send(&self.exchanges, out.exchanges, logger);
        send(&self.records, out.records, logger);
        send(&self.local_orders, out.local_orders, logger);
        send(&self.pass_order, out.pass_orders, logger);
        send(&self.commands, out.commands, logger);
        send(&self.markers, out.markers, logger);
    }
}

/// Runs `logic` as ROS node [`Logic::NAME`] until SIGINT/SIGTERM: subscribes to its
/// inputs, publishes its outputs, and feeds it every message.
///
/// # Errors
/// [`RosError`] if the node, a topic or the signal handlers cannot be set up.
pub async fn run_node<L: Logic>(
    args: &NodeArgs,
    default_namespace: &str,
    mut logic: L,
) -> Result<(), RosError> {
    let shutdown = Shutdown::on_signals()?;
    let (namespace, name) = args.name(default_namespace, L::NAME);
    let mut node = V2xNode::new(namespace, name)?;
    let logger = node.logger().clone();
    let (tx, mut rx) = mpsc::unbounded_channel();
    let mut tasks = Vec::new();
    for input in L::INPUTS {
        let (tx, l) = (tx.clone(), logger.clone());
        tasks.push(match input {
            Input::Map => forward(subscribe(&mut node, &topics::MAP)?, tx, Event::Map, l),
            Input::States => forward(
                subscribe(&mut node, &topics::VEHICLE_STATES)?,
                tx,
                Event::States,
                l,
            ),
            Input::Groups => forward(subscribe(&mut node, &topics::GROUPS)?, tx, Event::Groups, l),
            Input::Viewpoints => forward(
                subscribe(&mut node, &topics::VIEWPOINTS)?,
                tx,
                Event::Viewpoint,
                l,
            ),
            Input::LocalOrders => forward(
                subscribe(&mut node, &topics::LOCAL_ORDERS)?,
                tx,
                Event::LocalOrder,
                l,
            ),
            Input::PassOrder => forward(
                subscribe(&mut node, &topics::PASS_ORDER)?,
                tx,
                Event::PassOrder,
                l,
            ),
        });
    }
    drop(tx);
    let publishers = Publishers::new(&mut node, L::OUTPUTS)?;
    let diagnostics = node.publisher(&topics::DIAGNOSTICS)?;
    node.start_spinner()?;
    let name = node.fully_qualified_name();
    let mut health = Health::new(L::INPUTS, Instant::now());
    // Stamped with the newest states' time: the simulation time the node is at.
    let mut stamp = Time::default();
    logger.info(format_args!(
        "{} up on domain {}",
        node.fully_qualified_name(),
        node.domain_id()
    ));
    let mut tick = tokio::time::interval(TICK);
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let mut report = tokio::time::interval(DIAGNOSTICS_PERIOD);
    report.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let reason = loop {
        let (out, started) = tokio::select! {
            biased;
            reason = shutdown.wait() => break format!("{reason:?}"),
            event = rx.recv() => match event {
                Some(event) => {
                    let now = Instant::now();
                    health.on_event(&event, now);
                    if let Event::States(m) = &event {
                        stamp = m.header.stamp.clone();
                    }
                    (logic.handle(event, now).await, now)
                }
                None => break "subscriptions closed".to_string(),
            },
            _ = tick.tick() => {
                let now = Instant::now();
                (logic.tick(now).await, now)
            }
            _ = report.tick() => {
                let now = Instant::now();
                let mut statuses = health.report(now);
                statuses.extend(logic.diagnostics(now));
                let m = diagnostics_msg(stamp.clone(), &name, &statuses);
                if let Err(e) = diagnostics.publish(m) {
                    logger.error(e);
                }
                continue;
            }
        };
        let done = Instant::now();
        health.on_outputs(&out, done.duration_since(started), done);
        publishers.publish(out, &logger, args.log_level);
    };
    logger.info(format_args!("shutting down ({reason})"));
    watchdog(SHUTDOWN_GRACE);
    for t in &tasks {
        t.abort();
    }
    for t in tasks {
        if let Err(e) = t.await {
            if !e.is_cancelled() {
                logger.error(format_args!("subscription task failed: {e}"));
            }
        }
    }
    drop(publishers);
    drop(diagnostics);
    node.shutdown().await;
    Ok(())
}

/// Runs a node's `main` future on a two-worker tokio runtime; exit status 0, or 1 with
/// the error on stderr.
pub fn main_with(
    fut: impl std::future::Future<Output = anyhow::Result<()>>,
    name: &str,
) -> std::process::ExitCode {
    let runtime = match tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
    {
        Ok(rt) => rt,
        Err(e) => {
            eprintln!("{name}: error: cannot start the runtime: {e}");
            return std::process::ExitCode::from(1);
        }
    };
    match runtime.block_on(fut) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("{name}: error: {e:#}");
            std::process::ExitCode::from(1)
        }
    }
}
