//! A ROS 2 node with typed publishers and subscriptions for the v2x topics.

use std::fmt;
use std::panic::Location;
use std::sync::Arc;
use std::time::Duration;

use futures::stream::{Stream, StreamExt};
use ros2_client::ros2::LogLevel;
use ros2_client::rosout::RosoutRaw;
use ros2_client::{Context, MessageInfo, Name, NodeLoggingHandle, NodeName, NodeOptions};
use v2x_msgs::RosMessage;

use crate::context::context_from_env;
use crate::error::{RosError, RosResult};
use crate::topics::Topic;

/// How long [`V2xNode::shutdown`] lets reliable writers deliver their last samples before
/// the endpoints go. `ros2-client` does not expose RustDDS's `wait_for_acknowledgments`,
/// and a writer dropped right after `publish` loses the sample.
pub const SHUTDOWN_LINGER: Duration = Duration::from_millis(200);

/// A node of the v2x graph: rosout logging on, parameter services off (parameters come
/// from the command line), created on the `ROS_DOMAIN_ID` domain.
///
/// Create publishers and subscriptions, then call [`V2xNode::start_spinner`] (the
/// spinner serves discovery and the graph: rclpy's `get_node_names` and
/// `wait_for_subscription` need it), and finish with [`V2xNode::shutdown`].
pub struct V2xNode {
    // Declared before `context` so that the node is dropped first.
    node: ros2_client::Node,
    context: Context,
    logger: Logger,
    spinner: Option<tokio::task::JoinHandle<()>>,
}

impl fmt::Debug for V2xNode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("V2xNode")
            .field("name", &self.node.fully_qualified_name())
            .field("domain_id", &self.context.domain_id())
            .field("spinning", &self.spinner.is_some())
            .finish()
    }
}

fn bad_name(name: &str, e: impl fmt::Debug) -> RosError {
    RosError::BadName {
        name: name.to_string(),
        reason: format!("{e:?}"),
    }
}

impl V2xNode {
    /// Node `name` in `namespace` (`"/"` for the root) on a new context for the domain
    /// `ROS_DOMAIN_ID` names.
    ///
    /// # Errors
    /// A bad domain id or name, or a DDS failure.
    pub fn new(namespace: &str, name: &str) -> RosResult<Self> {
        Self::with_context(&context_from_env()?, namespace, name)
    }

    /// Node `name` in `namespace` on an existing context (several nodes can share one
    /// participant, as in tests).
    ///
    /// # Errors
    /// A bad name or a DDS failure.
    pub fn with_context(context: &Context, namespace: &str, name: &str) -> RosResult<Self> {
        let node_name = NodeName::new(namespace, name).map_err(|e| bad_name(name, e))?;
        let options = NodeOptions::new()
            .enable_rosout(true)
            .start_parameter_services(false);
        let node = context
            .new_node(node_name, options)
            .map_err(|e| RosError::Create {
                what: format!("node {namespace}/{name}"),
                reason: e.to_string(),
            })?;
        let logger = Logger {
            handle: Arc::new(node.logging_handle()),
            name: node.fully_qualified_name(),
        };
        Ok(Self {
            node,
            context: context.clone(),
            logger,
            spinner: None,
        })
    }

    fn ros_topic<M: RosMessage>(
        &self,
        topic: &Topic<M>,
    ) -> RosResult<ros2_client::dds::rustdds::Topic> {
        let name = Name::parse(topic.name()).map_err(|e| bad_name(topic.name(), e))?;
        self.node
            .create_topic(&name, M::message_type_name(), topic.qos())
            .map_err(|e| RosError::Create {
                what: format!("topic {} [{}]", topic.name(), M::TYPE_NAME),
                reason: e.to_string(),
            })
    }

    /// A publisher on `topic` with its QoS.
    ///
    /// # Errors
    /// [`RosError::BadName`] or [`RosError::Create`].
    pub fn publisher<M: RosMessage>(&mut self, topic: &Topic<M>) -> RosResult<TypedPublisher<M>> {
        let dds_topic = self.ros_topic(topic)?;
        let inner = self
            .node
            .create_publisher(&dds_topic, Some(topic.qos().clone()))
            .map_err(|e| RosError::Create {
                what: format!("publisher on {}", topic.name()),
                reason: e.to_string(),
            })?;
        Ok(TypedPublisher {
            inner,
            topic: topic.name().to_string(),
        })
    }

    /// A subscription to `topic` with its QoS.
    ///
    /// # Errors
    /// [`RosError::BadName`] or [`RosError::Create`].
    pub fn subscription<M: RosMessage>(
        &mut self,
        topic: &Topic<M>,
    ) -> RosResult<TypedSubscription<M>> {
        let dds_topic = self.ros_topic(topic)?;
        let inner = self
            .node
            .create_subscription(&dds_topic, Some(topic.qos().clone()))
            .map_err(|e| RosError::Create {
                what: format!("subscription to {}", topic.name()),
                reason: e.to_string(),
            })?;
        Ok(TypedSubscription {
            inner,
            topic: topic.name().to_string(),
        })
    }

    /// Runs the node's spinner on the current tokio runtime until [`V2xNode::shutdown`]
    /// (or the node is dropped). Call it after creating the publishers and subscriptions.
    ///
    /// # Errors
    /// [`RosError::Create`] if the spinner cannot be made (e.g. it already runs).
    ///
    /// # Panics
    /// Outside a tokio runtime.
    pub fn start_spinner(&mut self) -> RosResult<()> {
        let spinner = self.node.spinner().map_err(|e| RosError::Create {
            what: format!("spinner of {}", self.node.fully_qualified_name()),
            reason: e.to_string(),
        })?;
        let logger = self.logger.clone();
        self.spinner = Some(tokio::spawn(async move {
            if let Err(e) = spinner.spin().await {
                logger.error(format_args!("spinner stopped: {e}"));
            }
        }));
        Ok(())
    }

    /// The node's logger (cheap to clone into tasks).
    pub fn logger(&self) -> &Logger {
        &self.logger
    }

    /// The DDS domain of the node.
    pub fn domain_id(&self) -> u16 {
        self.context.domain_id()
    }

    /// `/namespace/name`.
    pub fn fully_qualified_name(&self) -> String {
        self.node.fully_qualified_name()
    }

    /// The context the node lives in.
    pub fn context(&self) -> &Context {
        &self.context
    }

    /// The underlying `ros2-client` node, for what this wrapper does not cover.
    pub fn ros_node(&mut self) -> &mut ros2_client::Node {
        &mut self.node
    }

    /// Waits [`SHUTDOWN_LINGER`] for reliable samples still in flight (the last commands,
    /// the "shutting down" log line), drops the node (which stops its spinner: RustDDS
    /// then tells its peers that the node's endpoints are gone), waits for the spinner to
    /// end, then drops the context. Drop the node's publishers, subscriptions and
    /// [`Logger`] clones first.
    pub async fn shutdown(self) {
        let Self {
            node,
            context,
            logger,
            spinner,
        } = self;
        tokio::time::sleep(SHUTDOWN_LINGER).await;
        drop(node);
        if let Some(handle) = spinner {
            if let Err(e) = handle.await {
                logger.error(format_args!("spinner task failed: {e}"));
            }
        }
        // The logger holds the rosout writer, which must go while the participant lives.
        drop(logger);
        drop(context);
    }
}

/// A publisher of `M` on one topic.
pub struct TypedPublisher<M: RosMessage> {
    inner: ros2_client::Publisher<M>,
    topic: String,
}

impl<M: RosMessage> fmt::Debug for TypedPublisher<M> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("TypedPublisher")
            .field("topic", &self.topic)
            .field("type", &M::TYPE_NAME)
            .finish()
    }
}

impl<M: RosMessage> TypedPublisher<M> {
    /// Publishes `msg`; a reliable topic waits up to 100 ms for room in the send window.
    ///
    /// # Errors
    /// [`RosError::Publish`], e.g. when the send window stays full.
    pub fn publish(&self, msg: M) -> RosResult<()> {
        self.inner.publish(msg).map_err(|e| RosError::Publish {
            topic: self.topic.clone(),
            reason: e.to_string(),
        })
    }

    /// Publishes `msg` without blocking the executor.
    ///
    /// # Errors
    /// [`RosError::Publish`].
    pub async fn publish_async(&self, msg: M) -> RosResult<()> {
        self.inner
            .async_publish(msg)
            .await
            .map_err(|e| RosError::Publish {
                topic: self.topic.clone(),
                reason: e.to_string(),
            })
    }

    /// The topic name.
    pub fn topic(&self) -> &str {
        &self.topic
    }

    /// Matched subscriptions now (needs the spinner running).
    pub fn subscription_count(&self, node: &V2xNode) -> usize {
        self.inner.get_subscription_count(&node.node)
    }

    /// Waits until at least one subscription is matched (needs the spinner running).
    pub async fn wait_for_subscription(&self, node: &V2xNode) {
        self.inner.wait_for_subscription(&node.node).await;
    }
}

/// A subscription to `M` on one topic.
pub struct TypedSubscription<M: RosMessage> {
    inner: ros2_client::Subscription<M>,
    topic: String,
}

impl<M: RosMessage> fmt::Debug for TypedSubscription<M> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("TypedSubscription")
            .field("topic", &self.topic)
            .field("type", &M::TYPE_NAME)
            .finish()
    }
}

impl<M: RosMessage> TypedSubscription<M> {
    fn receive_error(&self, e: impl fmt::Display) -> RosError {
        RosError::Receive {
            topic: self.topic.clone(),
            reason: e.to_string(),
        }
    }

    /// The next message. A sample that does not decode as `M` is an error for this call
    /// only: log it and call again.
    ///
    /// # Errors
    /// [`RosError::Receive`].
    pub async fn recv(&self) -> RosResult<M> {
        self.recv_with_info().await.map(|(m, _)| m)
    }

    /// The next message with its metadata (publisher, timestamps, sequence number).
    ///
    /// # Errors
    /// [`RosError::Receive`].
    pub async fn recv_with_info(&self) -> RosResult<(M, MessageInfo)> {
        self.inner
            .async_take()
            .await
            .map_err(|e| self.receive_error(e))
    }

    /// A message if one is waiting, without blocking.
    ///
    /// # Errors
    /// [`RosError::Receive`].
    pub fn try_recv(&self) -> RosResult<Option<M>> {
        match self.inner.take() {
            Ok(m) => Ok(m.map(|(m, _)| m)),
            Err(e) => Err(self.receive_error(e)),
        }
    }

    /// The messages as a stream (never ends while the subscription lives).
    pub fn stream(&self) -> impl Stream<Item = RosResult<M>> + '_ {
        self.inner
            .async_stream()
            .map(move |r| r.map(|(m, _)| m).map_err(|e| self.receive_error(e)))
    }

    /// The topic name.
    pub fn topic(&self) -> &str {
        &self.topic
    }

    /// Matched publishers now (needs the spinner running).
    pub fn publisher_count(&self, node: &V2xNode) -> usize {
        self.inner.get_publisher_count(&node.node)
    }

    /// Waits until at least one publisher is matched (needs the spinner running).
    pub async fn wait_for_publisher(&self, node: &V2xNode) {
        self.inner.wait_for_publisher(&node.node).await;
    }
}

/// Logs to `/rosout` (what operators see in ROS tools) and to the `log` crate (stderr,
/// see [`crate::init_stderr_logging`]). The caller's file and line go into the record.
#[derive(Clone)]
pub struct Logger {
    handle: Arc<NodeLoggingHandle>,
    name: String,
}

impl fmt::Debug for Logger {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Logger").field("name", &self.name).finish()
    }
}

impl Logger {
    /// Logs `msg` at `level` from `location`.
    pub fn log_at(&self, level: LogLevel, msg: &dyn fmt::Display, location: &Location<'_>) {
        let text = msg.to_string();
        let log_level = match level {
            LogLevel::Debug => log::Level::Debug,
            LogLevel::Info => log::Level::Info,
            LogLevel::Warn => log::Level::Warn,
            LogLevel::Error | LogLevel::Fatal => log::Level::Error,
        };
        log::log!(target: "v2x", log_level, "[{}] {text}", self.name);
        self.handle.rosout_raw(
            ros2_client::builtin_interfaces::Time::now(),
            level,
            self.handle.base_name(),
            &text,
            location.file(),
            "",
            location.line(),
        );
    }

    /// Debug level.
    #[track_caller]
    pub fn debug(&self, msg: impl fmt::Display) {
        self.log_at(LogLevel::Debug, &msg, Location::caller());
    }

    /// Info level.
    #[track_caller]
    pub fn info(&self, msg: impl fmt::Display) {
        self.log_at(LogLevel::Info, &msg, Location::caller());
    }

    /// Warning level: bad input that was ignored, and the like.
    #[track_caller]
    pub fn warn(&self, msg: impl fmt::Display) {
        self.log_at(LogLevel::Warn, &msg, Location::caller());
    }

    /// Error level.
    #[track_caller]
    pub fn error(&self, msg: impl fmt::Display) {
        self.log_at(LogLevel::Error, &msg, Location::caller());
    }
}
