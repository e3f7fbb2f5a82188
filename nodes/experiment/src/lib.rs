//! The paper's evaluation (Section IV): a grid of methods x vehicle counts x seeds run
//! through the node graph, one [`EpisodeRecord`] per episode, aggregated into a
//! [`Summary`] (Table II layout) and figures in the spirit of Fig. 4 and Fig. 5.

#![deny(missing_docs)]

pub mod environment;
pub mod evaluate;
pub mod figures;
pub mod graph;
pub mod grid;
pub mod llm_server;
pub mod observer;
pub mod record;
pub mod report;
pub mod runner;
pub mod summary;
pub mod supervisor;
pub mod timing;

pub use grid::{Grid, GridError, Method};
pub use record::{EpisodeRecord, GroupRounds, PairPet};
pub use summary::{summarize, Summary};
