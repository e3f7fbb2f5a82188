//! Code generator for ROS 2 `.msg` files: parses them ([`parse_msg`]), resolves their
//! cross references in a [`Registry`] (which also builds rosbag2's complete definition
//! text, [`Registry::full_definition`]) and writes serde structs for `ros2-client`
//! ([`generate_package`], [`generate_index`]).
//!
//! It is the build-time half of the `v2x-msgs` crate, whose `build.rs` runs it over
//! `msgs/v2x_msgs/msg` and the vendored common interfaces, so the `.msg` files stay the
//! single source of truth.
//!
//! ```
//! use v2x_msgs_codegen::{parse_msg, Registry};
//! let mut reg = Registry::new();
//! reg.add(parse_msg("demo", "Pose2", "float64 x  # [m]\nfloat64 y\n")?)?;
//! reg.validate()?;
//! assert_eq!(reg.get("demo/Pose2").unwrap().fields.len(), 2);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
#![deny(missing_docs)]

mod error;
mod parse;
mod registry;
mod rust;

pub use error::{CodegenError, ParseError};
pub use parse::{parse_msg, ArrayKind, BaseType, Constant, Field, Literal, MsgSpec, Primitive};
pub use registry::{Registry, DEFINITION_DELIMITER};
pub use rust::{generate_index, generate_package, ModulePaths};
