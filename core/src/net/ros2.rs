//! [`Ros2Node`]: a ROS 2 node on a spirit process's own zenoh session, speaking rmw_zenoh's wire
//! format (`ros2/rmw_zenoh` `docs/design.md`): its `NN` liveliness token, publishers with their
//! `MP` tokens that attach sequence number, source timestamp and GID to every sample, and
//! subscriptions with `MS` tokens that match any type hash of the type. The bytes are CDR made
//! by [`crate::ros2::msgs`].

use std::sync::atomic::{AtomicI64, AtomicU32, Ordering};

use sha2::{Digest, Sha256};
use zenoh::Wait;
use zenoh::qos::CongestionControl;
use zenoh::sample::{Sample, SampleKind};

use super::{NetError, wall_clock_ns};
use crate::ros2::attachment::{Attachment, AttachmentError};
use crate::ros2::key::{
    AnnouncedNode, EntityKind, LIVELINESS_PREFIX, NameError, Qos, Reliability, RosNode, data_key,
    data_key_any_hash, parse_node_token,
};
use crate::ros2::type_hash::rihs01;

impl From<NameError> for NetError {
    fn from(e: NameError) -> Self {
        Self::Name(e.to_string())
    }
}

/// A ROS 2 node announced on a zenoh session.
pub struct Ros2Node {
    session: zenoh::Session,
    node: RosNode,
    next_entity: AtomicU32,
    _token: zenoh::liveliness::LivelinessToken,
}

/// One sample received on a ROS 2 topic.
#[derive(Debug, Clone)]
pub struct Ros2Sample {
    /// The data key it arrived on (its last segment is the sender's type hash).
    pub key: String,
    /// CDR bytes, encapsulation header included.
    pub payload: Vec<u8>,
    /// The rmw_zenoh attachment, or why it is unusable (rmw_zenoh itself drops such samples;
    /// spirit counts them as refused).
    pub attachment: Result<Attachment, AttachmentError>,
    /// Receive time (ns, wall clock).
    pub received_ns: i64,
}

impl Ros2Sample {
    /// The type hash segment of the key.
    pub fn type_hash(&self) -> &str {
        self.key.rsplit('/').next().unwrap_or("")
    }
}

/// A ROS 2 publisher: `put` attaches what rmw_zenoh expects.
pub struct Ros2Publisher {
    publisher: zenoh::pubsub::Publisher<'static>,
    gid: [u8; 16],
    sequence: AtomicI64,
    _token: zenoh::liveliness::LivelinessToken,
}

/// A ROS 2 subscription (dropping it undeclares it and its token).
pub struct Ros2Subscriber {
    _subscriber: zenoh::pubsub::Subscriber<()>,
    _token: zenoh::liveliness::LivelinessToken,
}

/// The ROS 2 nodes alive in one domain, from their `NN` liveliness tokens (what `ros2 node
/// list` shows): a robot's own ROS nodes in the console's link panel.
pub struct Ros2GraphNodes {
    nodes: std::sync::Arc<std::sync::Mutex<std::collections::BTreeSet<AnnouncedNode>>>,
    _subscriber: zenoh::pubsub::Subscriber<()>,
}

impl Ros2GraphNodes {
    /// Subscribes to `@ros2_lv/<domain>/**` on `session` (with the tokens already present).
    pub(super) fn subscribe(session: &zenoh::Session, domain: u32) -> Result<Self, NetError> {
        let nodes = std::sync::Arc::new(std::sync::Mutex::new(std::collections::BTreeSet::new()));
        let sink = std::sync::Arc::clone(&nodes);
        let subscriber = session
            .liveliness()
            .declare_subscriber(format!("{LIVELINESS_PREFIX}/{domain}/**"))
            .history(true)
            .callback(move |sample: Sample| {
                let Some(node) = parse_node_token(domain, sample.key_expr().as_str()) else {
                    return;
                };
                let mut set = sink
                    .lock()
                    .unwrap_or_else(std::sync::PoisonError::into_inner);
                if sample.kind() == SampleKind::Put {
                    set.insert(node);
                } else {
                    set.remove(&node);
                }
            })
            .wait()?;
        Ok(Self {
            nodes,
            _subscriber: subscriber,
        })
    }

    /// The nodes alive now (every session's, this process's own included).
    pub fn snapshot(&self) -> std::collections::BTreeSet<AnnouncedNode> {
        self.nodes
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .clone()
    }
}

impl Ros2Node {
    /// Declares node `name` in `namespace` of ROS domain `domain` on `session`
    /// ([`super::Node::ros2_node`] for a spirit process's session).
    pub(super) fn new(
        session: &zenoh::Session,
        domain: u32,
        namespace: &str,
        name: &str,
    ) -> Result<Self, NetError> {
        let node = RosNode::new(domain, session.zid().to_string(), namespace, name)?;
        let token = session
            .liveliness()
            .declare_token(node.node_token())
            .wait()?;
        Ok(Self {
            session: session.clone(),
            node,
            next_entity: AtomicU32::new(1),
            _token: token,
        })
    }

    /// The node as the ROS graph sees it.
    pub fn node(&self) -> &RosNode {
        &self.node
    }

    /// The type hash of `type_name` and the liveliness token of a new `kind` endpoint on `topic`.
    fn endpoint(
        &self,
        kind: EntityKind,
        topic: &str,
        type_name: &str,
        qos: Qos,
    ) -> Result<(String, String), NetError> {
        let hash = rihs01(type_name).map_err(|e| NetError::Name(e.to_string()))?;
        let entity_id = self.next_entity.fetch_add(1, Ordering::Relaxed);
        let token = self
            .node
            .endpoint_token(kind, entity_id, topic, type_name, &hash, qos)?;
        Ok((hash, token))
    }

    /// A publisher of `type_name` (e.g. `geometry_msgs/msg/PoseWithCovarianceStamped`) on `topic`.
    pub fn publisher(
        &self,
        topic: &str,
        type_name: &str,
        qos: Qos,
    ) -> Result<Ros2Publisher, NetError> {
        let (hash, token_key) = self.endpoint(EntityKind::Publisher, topic, type_name, qos)?;
        let key = data_key(self.node.domain, topic, type_name, &hash)?;
        // rmw_zenoh derives a publisher's GID from its identity; the first 16 bytes of the
        // token's SHA-256 are as unique as the token.
        let mut gid = [0u8; 16];
        gid.copy_from_slice(&Sha256::digest(token_key.as_bytes())[..16]);
        // zenoh's per-publisher reliability is unstable API: a best-effort endpoint is
        // expressed, as for spirit's own latest-wins topics, by dropping under congestion.
        let congestion = match qos.reliability {
            Reliability::Reliable => CongestionControl::Block,
            Reliability::BestEffort => CongestionControl::Drop,
        };
        let publisher = self
            .session
            .declare_publisher(key)
            .congestion_control(congestion)
            .wait()?;
        let token = self.session.liveliness().declare_token(token_key).wait()?;
        Ok(Ros2Publisher {
            publisher,
            gid,
            sequence: AtomicI64::new(0),
            _token: token,
        })
    }

    /// A subscription to `topic` of `type_name` under any type hash; `on_sample` runs on zenoh's
    /// thread and must not block.
    pub fn subscriber(
        &self,
        topic: &str,
        type_name: &str,
        qos: Qos,
        on_sample: impl Fn(Ros2Sample) + Send + Sync + 'static,
    ) -> Result<Ros2Subscriber, NetError> {
        let (_, token_key) = self.endpoint(EntityKind::Subscription, topic, type_name, qos)?;
        let key = data_key_any_hash(self.node.domain, topic, type_name)?;
        let subscriber = self
            .session
            .declare_subscriber(key)
            .callback(move |sample: Sample| {
                if sample.kind() != SampleKind::Put {
                    return;
                }
                let attachment = match sample.attachment() {
                    Some(a) => Attachment::from_bytes(&a.to_bytes()),
                    None => Err(AttachmentError::Length { len: 0 }),
                };
                on_sample(Ros2Sample {
                    key: sample.key_expr().as_str().to_string(),
                    payload: sample.payload().to_bytes().into_owned(),
                    attachment,
                    received_ns: wall_clock_ns(),
                });
            })
            .wait()?;
        let token = self.session.liveliness().declare_token(token_key).wait()?;
        Ok(Ros2Subscriber {
            _subscriber: subscriber,
            _token: token,
        })
    }
}

impl Ros2Publisher {
    /// Publishes CDR bytes, stamped now, with the next sequence number.
    pub fn put(&self, cdr: Vec<u8>) -> Result<(), NetError> {
        let attachment = Attachment {
            sequence_number: self.sequence.fetch_add(1, Ordering::Relaxed) + 1,
            source_timestamp_ns: wall_clock_ns(),
            source_gid: self.gid,
        };
        self.publisher
            .put(cdr)
            .attachment(attachment.to_bytes().to_vec())
            .wait()?;
        Ok(())
    }

    /// The publisher's GID (in every attachment).
    pub fn gid(&self) -> [u8; 16] {
        self.gid
    }
}
