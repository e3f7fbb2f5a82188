//! `ros2-client` glue shared by the v2x nodes.
//!
//! - [`topics`]: every topic of the graph (name, type, QoS) defined once, as
//!   [`Topic`] constants such as [`topics::VEHICLE_STATES`].
//! - [`V2xNode`]: a node on the `ROS_DOMAIN_ID` domain (which `ros2_client::Context::new`
//!   ignores) with rosout logging ([`Logger`]), typed publishers ([`TypedPublisher`]) and
//!   subscriptions ([`TypedSubscription`]) for those topics, and a spinner.
//! - [`Shutdown`]: SIGINT/SIGTERM turned into a flag, so the node can close cleanly.
//!
//! A node's `main`, in outline:
//!
//! ```no_run
//! use v2x_ros::{topics, Shutdown, V2xNode};
//!
//! # async fn run() -> Result<(), v2x_ros::RosError> {
//! let shutdown = Shutdown::on_signals()?;
//! let mut node = V2xNode::new("/", "group_divider")?;
//! let states = node.subscription(&topics::VEHICLE_STATES)?;
//! let groups = node.publisher(&topics::GROUPS)?;
//! node.start_spinner()?;
//! loop {
//!     tokio::select! {
//!         _ = shutdown.wait() => break,
//!         msg = states.recv() => match msg {
//!             Ok(states) => { /* compute, then groups.publish(..)? */ }
//!             Err(e) => node.logger().warn(format_args!("ignored: {e}")),
//!         },
//!     }
//! }
//! drop((states, groups));
//! node.shutdown().await;
//! # Ok(()) }
//! ```
#![deny(missing_docs)]

mod context;
mod error;
mod logging;
mod node;
mod shutdown;
pub mod topics;

pub use context::{
    context_from_env, context_on_domain, domain_id_from_env, parse_domain_id, MAX_DOMAIN_ID,
};
pub use error::{RosError, RosResult};
pub use logging::init_stderr_logging;
pub use node::{Logger, TypedPublisher, TypedSubscription, V2xNode, SHUTDOWN_LINGER};
pub use shutdown::{Shutdown, ShutdownReason};
pub use topics::Topic;

/// The crates the API exposes, for their types (`QosProfile`, `Context`, messages).
pub use {ros2_client, v2x_msgs};
