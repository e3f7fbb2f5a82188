//! Conversions between `v2x_msgs` messages and `v2x-core` types: the one place that
//! knows both. Incoming messages are validated here (finite numbers, unique and
//! non-empty ids, consistent groups); what comes out is safe to hand to the core.

mod commands;
mod diagnostics;
mod exchange;
mod groups;
mod map;
mod order;
mod records;
mod states;
mod viewpoint;

pub use commands::commands_msg;
pub use diagnostics::diagnostics_msg;
pub use exchange::{exchange_from_msg, exchange_msg, exchange_msgs};
pub use groups::{division_from_msg, groups_msg, Division, Group};
pub use map::routes_from_map;
pub use order::{global_entries, order_from_msg, order_msg, OrderIn, OrderSource};
pub use records::{inter_records, intra_records};
pub use states::{states_from_msg, Observed, StatesIn};
pub use viewpoint::{viewpoint_from_msg, viewpoint_msg, ViewpointIn};

use std::collections::HashSet;

use v2x_msgs::builtin_interfaces::Time;
use v2x_msgs::std_msgs::Header;

use crate::error::{InputError, InputResult};

/// Frame id of the map frame (REP-103, origin at the intersection centre).
pub const MAP_FRAME: &str = "map";

fn invalid(what: impl Into<String>) -> InputError {
    InputError::Invalid(what.into())
}

/// Seconds of a stamp (simulation time), checked.
pub fn stamp_secs(t: &Time) -> InputResult<f64> {
    if t.nanosec >= 1_000_000_000 {
        return Err(invalid(format!("stamp nanosec {} out of range", t.nanosec)));
    }
    Ok(t.as_secs_f64())
}

/// A header with `frame_id` at simulation time `stamp`.
pub fn header(stamp: Time, frame_id: &str) -> Header {
    Header {
        stamp,
        frame_id: frame_id.to_string(),
    }
}

fn check_id(id: &str, what: &str) -> InputResult<()> {
    if id.is_empty() {
        return Err(invalid(format!("empty {what} id")));
    }
    Ok(())
}

fn check_unique<'a>(ids: impl IntoIterator<Item = &'a str>, what: &str) -> InputResult<()> {
    let mut seen = HashSet::new();
    for id in ids {
        check_id(id, what)?;
        if !seen.insert(id) {
            return Err(invalid(format!("duplicate {what} id {id:?}")));
        }
    }
    Ok(())
}
