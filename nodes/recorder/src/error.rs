//! The error type of bag writing and reading.

use std::path::PathBuf;

/// What can go wrong with a bag.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum BagError {
    /// A file or directory could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// The system's error.
        #[source]
        source: std::io::Error,
    },
    /// The MCAP library refused to write or read.
    #[error("{path}: MCAP: {source}")]
    Mcap {
        /// The MCAP file.
        path: PathBuf,
        /// The library's error.
        #[source]
        source: mcap::McapError,
    },
    /// The bag directory exists already (a recording never overwrites one).
    #[error("{0} exists already; choose another output directory")]
    Exists(PathBuf),
    /// The directory holds no `.mcap` file.
    #[error("{0} is not a bag: no .mcap file in it")]
    NotABag(PathBuf),
    /// A bag directory must have a file name (it names the MCAP file inside).
    #[error("bad bag directory {0:?}: it needs a final path component")]
    BadDirectory(PathBuf),
    /// The type is not one of the message types this crate knows.
    #[error("unknown message type {0:?}")]
    UnknownType(String),
    /// A message for a topic that was never added.
    #[error("no topic {0:?} in this bag")]
    UnknownTopic(String),
    /// A topic added twice with different types.
    #[error("topic {topic:?} has type {existing}, not {requested}")]
    TopicTypeMismatch {
        /// The topic.
        topic: String,
        /// Its type in the bag.
        existing: String,
        /// The type asked for.
        requested: String,
    },
    /// A recorded message does not decode as its channel's type.
    #[error("message {index} on {topic}: {source}")]
    Decode {
        /// The topic.
        topic: String,
        /// Position of the message in the file, from 0.
        index: u64,
        /// Why it did not decode.
        #[source]
        source: v2x_msgs::CdrError,
    },
    /// The episode renderer (bridge_py's `v2x-render`) could not be started.
    #[error(
        "cannot start the renderer {program:?}: {cause} (it is bridge_py's v2x-render; \
         `source launch_scripts/env.sh` puts it on PATH)"
    )]
    Renderer {
        /// The program run.
        program: PathBuf,
        /// Why it did not start.
        cause: std::io::Error,
    },
    /// Output (e.g. JSON lines) could not be written.
    #[error("cannot write the output: {0}")]
    Output(#[source] std::io::Error),
}

impl BagError {
    pub(crate) fn io(path: impl Into<PathBuf>) -> impl FnOnce(std::io::Error) -> Self {
        let path = path.into();
        move |source| Self::Io { path, source }
    }

    pub(crate) fn mcap(path: impl Into<PathBuf>) -> impl FnOnce(mcap::McapError) -> Self {
        let path = path.into();
        move |source| Self::Mcap { path, source }
    }
}

/// `Result` with [`BagError`].
pub type BagResult<T> = Result<T, BagError>;
