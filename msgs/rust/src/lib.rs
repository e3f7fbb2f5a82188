//! Rust types of the `v2x_msgs` ROS 2 interfaces, generated at build time from the
//! `.msg` files in `msgs/v2x_msgs/msg` (the single source of truth, also built by colcon
//! for rclpy), plus the common interfaces they use, vendored in `vendor/`.
//!
//! Every message type implements [`RosMessage`]: `ros2-client`'s
//! [`Message`](ros2_client::Message), its ROS name and its full definition text in
//! rosbag2's format (for recording). [`to_cdr`] and [`from_cdr`] convert to and from the
//! bytes that go over DDS and into bags. Modules: [`msg`] (v2x_msgs), [`std_msgs`],
//! [`builtin_interfaces`], [`geometry_msgs`], [`rosgraph_msgs`], [`rcl_interfaces`],
//! [`visualization_msgs`], [`diagnostic_msgs`] (and [`sensor_msgs`], which markers need).
//!
//! ```
//! use v2x_msgs::{from_cdr, msg::VehicleState, to_cdr, RosMessage};
//! let state = VehicleState { id: "cav1".into(), x: 1.5, speed: 8.3, ..Default::default() };
//! assert_eq!(VehicleState::TYPE_NAME, "v2x_msgs/msg/VehicleState");
//! let bytes = to_cdr(&state)?;
//! assert_eq!(from_cdr::<VehicleState>(&bytes)?, state);
//! # Ok::<(), v2x_msgs::CdrError>(())
//! ```
#![deny(missing_docs)]

use std::fmt;

use ros2_client::dds::rustdds::serialization::{
    deserialize_from_cdr_with_rep_id, to_writer_with_rep_id,
};
use ros2_client::dds::rustdds::RepresentationIdentifier;
use ros2_client::MessageTypeName;

include!(concat!(env!("OUT_DIR"), "/modules.rs"));
include!(concat!(env!("OUT_DIR"), "/index.rs"));

mod time;

/// A ROS 2 message type generated from a `.msg` file.
pub trait RosMessage:
    ros2_client::Message + Clone + fmt::Debug + PartialEq + Default + Send + Sync + 'static
{
    /// ROS package, e.g. `v2x_msgs`.
    const PACKAGE: &'static str;
    /// Type name inside the package, e.g. `VehicleState`.
    const NAME: &'static str;
    /// Full ROS name, e.g. `v2x_msgs/msg/VehicleState`.
    const TYPE_NAME: &'static str;
    /// The `.msg` text followed by those of all its dependencies, in rosbag2's `ros2msg`
    /// encoding (an 80-`=` line and `MSG: pkg/Type` before each dependency).
    const DEFINITION: &'static str;

    /// The type name for `ros2-client`'s `create_topic`.
    fn message_type_name() -> MessageTypeName {
        MessageTypeName::new(Self::PACKAGE, Self::NAME)
    }
}

/// Something to do for each message type, see [`visit_all`].
pub trait MessageVisitor {
    /// Called once per message type `M`.
    fn visit<M: RosMessage>(&mut self);
}

/// The encapsulation header of little-endian plain CDR, which starts every serialized
/// message (as on the wire, in rosbag2 and in `rclpy.serialization`).
pub const CDR_LE_HEADER: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

/// Why bytes could not be converted to or from a message.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum CdrError {
    /// Fewer than the 4 bytes of the encapsulation header.
    #[error("serialized message too short: {0} bytes")]
    TooShort(usize),
    /// An encapsulation other than plain CDR (little or big endian).
    #[error("unsupported CDR encapsulation {0:02x?}")]
    UnsupportedEncapsulation([u8; 2]),
    /// The payload does not decode as the expected type.
    #[error("cannot decode {type_name}: {reason}")]
    Decode {
        /// The expected type.
        type_name: &'static str,
        /// The decoder's message.
        reason: String,
    },
    /// Bytes are left over after the message (more than alignment padding).
    #[error("{extra} bytes left after decoding {type_name}")]
    TrailingBytes {
        /// The expected type.
        type_name: &'static str,
        /// How many bytes were left.
        extra: usize,
    },
    /// The message cannot be encoded (e.g. a sequence longer than `u32::MAX`).
    #[error("cannot encode {type_name}: {reason}")]
    Encode {
        /// The type being encoded.
        type_name: &'static str,
        /// The encoder's message.
        reason: String,
    },
}

/// Serializes `msg` as little-endian CDR, starting with [`CDR_LE_HEADER`].
///
/// # Errors
/// [`CdrError::Encode`] if the serializer refuses the value.
pub fn to_cdr<M: RosMessage>(msg: &M) -> Result<Vec<u8>, CdrError> {
    let mut out = CDR_LE_HEADER.to_vec();
    to_writer_with_rep_id(&mut out, msg, RepresentationIdentifier::CDR_LE).map_err(|e| {
        CdrError::Encode {
            type_name: M::TYPE_NAME,
            reason: e.to_string(),
        }
    })?;
    Ok(out)
}

/// Deserializes a message serialized with an encapsulation header (plain CDR, either
/// byte order). Up to 3 trailing bytes (padding to a multiple of 4) are accepted.
///
/// # Errors
/// [`CdrError`] for a short or foreign buffer, undecodable payload or extra bytes.
pub fn from_cdr<M: RosMessage>(bytes: &[u8]) -> Result<M, CdrError> {
    if bytes.len() < 4 {
        return Err(CdrError::TooShort(bytes.len()));
    }
    let rep = [bytes[0], bytes[1]];
    let encoding = match rep {
        [0x00, 0x01] => RepresentationIdentifier::CDR_LE,
        [0x00, 0x00] => RepresentationIdentifier::CDR_BE,
        other => return Err(CdrError::UnsupportedEncapsulation(other)),
    };
    let payload = &bytes[4..];
    let (msg, used) =
        deserialize_from_cdr_with_rep_id::<M>(payload, encoding).map_err(|e| CdrError::Decode {
            type_name: M::TYPE_NAME,
            reason: e.to_string(),
        })?;
    let extra = payload.len() - used;
    if extra > 3 {
        return Err(CdrError::TrailingBytes {
            type_name: M::TYPE_NAME,
            extra,
        });
    }
    Ok(msg)
}

#[doc(hidden)]
pub mod __private {
    //! Items the generated code refers to; not part of the API.
    pub use ros2_client;

    /// Serde helper for `[T; N]` of any `N`: CDR arrays are tuples (no length prefix),
    /// and serde's own array impls stop at 32 elements.
    pub mod fixed_array {
        use std::marker::PhantomData;

        use serde::de::{Deserialize, Deserializer, Error, SeqAccess, Visitor};
        use serde::ser::{SerializeTuple, Serializer};
        use serde::Serialize;

        /// Serializes the elements in order, without a length.
        pub fn serialize<S, T, const N: usize>(array: &[T; N], s: S) -> Result<S::Ok, S::Error>
        where
            S: Serializer,
            T: Serialize,
        {
            let mut tuple = s.serialize_tuple(N)?;
            for item in array {
                tuple.serialize_element(item)?;
            }
            tuple.end()
        }

        struct ArrayVisitor<T, const N: usize>(PhantomData<T>);

        impl<'de, T: Deserialize<'de>, const N: usize> Visitor<'de> for ArrayVisitor<T, N> {
            type Value = [T; N];

            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                write!(f, "an array of {N} elements")
            }

            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<[T; N], A::Error> {
                let mut items = Vec::with_capacity(N);
                for i in 0..N {
                    items.push(
                        seq.next_element()?
                            .ok_or_else(|| A::Error::invalid_length(i, &self))?,
                    );
                }
                items
                    .try_into()
                    .map_err(|_| A::Error::invalid_length(N, &self))
            }
        }

        /// Reads exactly `N` elements.
        pub fn deserialize<'de, D, T, const N: usize>(d: D) -> Result<[T; N], D::Error>
        where
            D: Deserializer<'de>,
            T: Deserialize<'de>,
        {
            d.deserialize_tuple(N, ArrayVisitor::<T, N>(PhantomData))
        }
    }
}

#[cfg(test)]
mod tests;
