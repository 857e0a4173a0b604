//! The zenoh layer (DESIGN §4, layer 8): typed publishers and latest-value subscribers over the
//! key expressions `spirit/<robot>/…`, liveliness per node, one shared argument struct.
//!
//! - [`NetArgs`]: `--mode`, `--connect`, `--listen`, `--no-multicast-scouting`, `--zenoh-config`.
//! - [`crate::msg::Topic`] (in `msg`): every key expression of DESIGN §4 with its delivery.
//! - [`Node`]: a zenoh session with a liveliness token `spirit/<robot>/alive/<node>`.
//! - [`TypedPublisher`], [`Latest`]: protobuf on the wire, encoding `application/protobuf;<schema>`;
//!   subscribers never block the publisher and count what they reject, by cause.
//!
//! - [`open_router`]: the deployment router with user/password identities and a default-deny ACL
//!   (`config/zenoh/router.json5`), generated per robot by [`AccessControl`]; over TLS with
//!   client certificates (`config/zenoh/router-tls.json5`, [`Certificates`]).

mod acl;
mod args;
mod certs;
mod node;
mod ros2;
mod router;

pub use acl::{AccessControl, Identify, Identity, Role};
pub use args::{NetArgs, TlsArgs, ZenohMode};
pub use certs::{Certificates, IssuedCert};
pub use node::{
    AliveNodes, AliveRobots, Latest, Node, RawSubscriber, RobotAuthority, RobotsAuthority,
    TypedPublisher, wall_clock_ns,
};
pub use ros2::{Ros2GraphNodes, Ros2Node, Ros2Publisher, Ros2Sample, Ros2Subscriber};
pub use router::open_router;

/// What went wrong opening a session or declaring an entity.
#[derive(Debug, thiserror::Error)]
pub enum NetError {
    /// The zenoh configuration is invalid.
    #[error("zenoh configuration: {0}")]
    Config(String),
    /// A robot or node name that cannot be part of a key expression.
    #[error("{0}")]
    Name(String),
    /// zenoh refused an operation.
    #[error("zenoh: {0}")]
    Zenoh(String),
    /// A typed publisher or subscriber declared with a message its topic does not carry.
    #[error("{topic} carries {expected}, not {got}")]
    Schema {
        /// The topic's key below `spirit/<robot>/`.
        topic: &'static str,
        /// What it carries (`Topic::schema`).
        expected: &'static str,
        /// What was asked for.
        got: &'static str,
    },
}

impl From<zenoh::Error> for NetError {
    fn from(e: zenoh::Error) -> Self {
        Self::Zenoh(e.to_string())
    }
}
