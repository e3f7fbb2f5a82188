//! The error type of the ROS glue.

/// Anything that can go wrong setting up or using a node.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RosError {
    /// `ROS_DOMAIN_ID` is set to something that is not a domain id.
    #[error("ROS_DOMAIN_ID={value:?} is not a domain id (an integer in 0..={max})", max = crate::context::MAX_DOMAIN_ID)]
    BadDomainId {
        /// The variable's value.
        value: String,
    },
    /// A node or topic name that ROS does not accept.
    #[error("bad ROS name {name:?}: {reason}")]
    BadName {
        /// The name as given.
        name: String,
        /// Why it was refused.
        reason: String,
    },
    /// The DDS participant, a topic, publisher or subscription could not be created.
    #[error("cannot create {what}: {reason}")]
    Create {
        /// What was being created.
        what: String,
        /// The middleware's message.
        reason: String,
    },
    /// A message could not be published.
    #[error("cannot publish on {topic}: {reason}")]
    Publish {
        /// The topic.
        topic: String,
        /// The middleware's message.
        reason: String,
    },
    /// A message could not be received or decoded.
    #[error("cannot receive on {topic}: {reason}")]
    Receive {
        /// The topic.
        topic: String,
        /// The middleware's message.
        reason: String,
    },
    /// The SIGINT/SIGTERM handlers could not be installed.
    #[error("cannot install the signal handlers: {0}")]
    Signal(#[source] std::io::Error),
}

/// `Result` with [`RosError`].
pub type RosResult<T> = Result<T, RosError>;
