//! ROS 2 on zenoh (issue #17, DESIGN §1 layer 6): what spirit needs to speak rmw_zenoh's wire
//! format on its own zenoh session, so a ROS 2 robot whose `rmw_zenohd` router *is* a zenoh
//! network joins without a DDS bridge. Pure: keys, bytes and transforms; the sessions live in
//! `net` and the runners.
//!
//! The wire format follows `ros2/rmw_zenoh` `docs/design.md` (Jazzy/Kilted):
//! - [`key`]: data keys `<domain>/<topic>/<pkg>::msg::dds_::<Type>_/<RIHS01 hash>` and the
//!   `@ros2_lv/…` liveliness tokens of nodes, publishers and subscriptions, with QoS;
//! - [`attachment`]: the sequence number, source timestamp and GID every sample carries;
//! - [`cdr`]: little-endian plain CDR with its encapsulation header;
//! - [`type_hash`]: RIHS01 hashes computed from the `.msg` definitions (REP 2011);
//! - [`msgs`]: PointCloud2, TFMessage, PoseStamped, Joy, Bool, String, JointState in;
//!   PoseWithCovarianceStamped, WrenchStamped, DiagnosticArray out;
//! - [`tf`]: the TF tree resolved to `world_from_sensor` at a cloud's stamp;
//! - [`link`]: what `spirit ros2` publishes — its config and each spirit sample's ROS message;
//! - [`ingest`]: what a ROS robot tells spirit — its topics and frames, assembled into spirit's
//!   cloud, robot state, haptic state and pedal.
//!
//! Why not `hiroz` (ZettaScale's native ROS 2 on zenoh): it opens a session of its own and pulls
//! zenoh's full default features, while spirit's processes already hold one session each (with
//! their ACL identity and TLS) and build zenoh with a chosen feature set; the part spirit needs —
//! keys, tokens, attachment, CDR for eleven message types — is small and pure.
//!
//! Not finished (issue #17): recording straight to a bag (`spirit export --ros2` converts after
//! the fact), `visualization_msgs/MarkerArray` glyphs, velocities from a TwistStamped.

pub mod attachment;
pub mod cdr;
pub mod ingest;
pub mod key;
pub mod link;
pub mod msgs;
pub mod tf;
pub mod type_hash;
