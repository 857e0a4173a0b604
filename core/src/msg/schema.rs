//! Schema names and descriptor sets, registered once per MCAP channel and advertised to
//! WebSocket clients, so other tools decode our bytes without our code.

use prost::Message;

use super::v1;

/// The `FileDescriptorSet` of `spirit.v1` (every spirit message), serialised.
pub const SPIRIT_V1_DESCRIPTOR: &[u8] =
    include_bytes!(concat!(env!("OUT_DIR"), "/spirit_v1_descriptor.bin"));

/// A message type that travels with a named protobuf schema.
pub trait WireMessage: Message + Default {
    /// Fully qualified schema name, e.g. `spirit.v1.Estimate`.
    const SCHEMA_NAME: &'static str;
    /// The serialised `FileDescriptorSet` defining it.
    fn descriptor() -> &'static [u8] {
        SPIRIT_V1_DESCRIPTOR
    }
    /// The message's own stamp (ns since the epoch) when it has a valid one: what orders
    /// samples that arrive out of order.
    fn stamp_ns(&self) -> Option<i64> {
        None
    }
}

macro_rules! wire {
    ($($ty:ident),*) => {
        $(impl WireMessage for v1::$ty {
            const SCHEMA_NAME: &'static str = concat!("spirit.v1.", stringify!($ty));

            fn stamp_ns(&self) -> Option<i64> {
                super::convert::stamp_ns(self.timestamp.as_ref(), Self::SCHEMA_NAME).ok()
            }
        })*
    };
}

wire!(
    Estimate,
    AuthorityState,
    AuthorityEvent,
    Wrench,
    Pedal,
    RobotState,
    HapticState
);

/// Foxglove's well-known schemas, with the descriptor sets the `foxglove` crate ships.
macro_rules! foxglove_wire {
    ($($ty:ident => $name:literal),*) => {
        $(impl WireMessage for foxglove::messages::$ty {
            const SCHEMA_NAME: &'static str = $name;

            fn descriptor() -> &'static [u8] {
                static DESCRIPTOR: std::sync::OnceLock<Vec<u8>> = std::sync::OnceLock::new();
                DESCRIPTOR.get_or_init(|| {
                    <Self as foxglove::Encode>::get_schema()
                        .map(|s| s.data.into_owned())
                        .unwrap_or_default()
                })
            }
        })*

        /// The descriptor set of a schema spirit publishes, by its fully qualified name: what a
        /// recorder needs to register a channel for bytes it did not decode.
        pub fn descriptor_for(schema_name: &str) -> Option<&'static [u8]> {
            if schema_name.starts_with("spirit.v1.") {
                return Some(SPIRIT_V1_DESCRIPTOR);
            }
            $(if schema_name == $name {
                return Some(foxglove::messages::$ty::descriptor());
            })*
            None
        }
    };
}

foxglove_wire!(
    PointCloud => "foxglove.PointCloud",
    CompressedImage => "foxglove.CompressedImage",
    SceneUpdate => "foxglove.SceneUpdate"
);

/// Decodes `bytes` as `M`, naming the message in the error.
pub fn decode<M: WireMessage>(bytes: &[u8]) -> Result<M, super::MsgError> {
    M::decode(bytes).map_err(|e| super::MsgError::Decode {
        message: M::SCHEMA_NAME,
        detail: e.to_string(),
    })
}
