//! The DDS context, on the domain `ROS_DOMAIN_ID` names.

use ros2_client::{Context, ContextOptions};

use crate::error::{RosError, RosResult};

/// Largest domain id RTPS port mapping allows with the default port parameters.
pub const MAX_DOMAIN_ID: u16 = 232;

/// The domain id from the value of `ROS_DOMAIN_ID`: 0 when unset or empty (as rcl does),
/// otherwise an integer in `0..=MAX_DOMAIN_ID`.
///
/// # Errors
/// [`RosError::BadDomainId`] for anything else.
pub fn parse_domain_id(value: Option<&str>) -> RosResult<u16> {
    let Some(raw) = value else { return Ok(0) };
    let trimmed = raw.trim();
    if trimmed.is_empty() {
        return Ok(0);
    }
    match trimmed.parse::<u16>() {
        Ok(id) if id <= MAX_DOMAIN_ID => Ok(id),
        _ => Err(RosError::BadDomainId {
            value: raw.to_string(),
        }),
    }
}

/// The domain id of this process's environment.
///
/// # Errors
/// As [`parse_domain_id`]; a value that is not Unicode is also refused.
pub fn domain_id_from_env() -> RosResult<u16> {
    match std::env::var("ROS_DOMAIN_ID") {
        Ok(v) => parse_domain_id(Some(&v)),
        Err(std::env::VarError::NotPresent) => parse_domain_id(None),
        Err(std::env::VarError::NotUnicode(v)) => Err(RosError::BadDomainId {
            value: v.to_string_lossy().into_owned(),
        }),
    }
}

/// A context on `domain_id`.
///
/// # Errors
/// [`RosError::Create`] if the DDS participant cannot be created.
pub fn context_on_domain(domain_id: u16) -> RosResult<Context> {
    Context::with_options(ContextOptions::new().domain_id(domain_id)).map_err(|e| {
        RosError::Create {
            what: format!("DDS participant on domain {domain_id}"),
            reason: e.to_string(),
        }
    })
}

/// A context on the domain of `ROS_DOMAIN_ID` (`ros2_client::Context::new` always uses 0).
///
/// # Errors
/// As [`domain_id_from_env`] and [`context_on_domain`].
pub fn context_from_env() -> RosResult<Context> {
    context_on_domain(domain_id_from_env()?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn domain_ids_parse_like_rcl() {
        assert_eq!(parse_domain_id(None).unwrap(), 0);
        assert_eq!(parse_domain_id(Some("")).unwrap(), 0);
        assert_eq!(parse_domain_id(Some(" 42 ")).unwrap(), 42);
        assert_eq!(parse_domain_id(Some("232")).unwrap(), 232);
        for bad in ["233", "-1", "abc", "1.5", "70000"] {
            let e = parse_domain_id(Some(bad)).unwrap_err();
            assert!(
                matches!(e, RosError::BadDomainId { ref value } if value == bad),
                "{bad}"
            );
        }
    }
}
