//! [`Node`], [`TypedPublisher`], [`Latest`], [`AliveNodes`].

use std::collections::{BTreeMap, BTreeSet};
use std::marker::PhantomData;
use std::sync::{Arc, Mutex, PoisonError};

use zenoh::Wait;
use zenoh::bytes::Encoding;
use zenoh::qos::CongestionControl;
use zenoh::sample::{Sample, SampleKind};

use super::{NetArgs, NetError};
use crate::msg::DecodeStats;
use crate::msg::RawSample;
use crate::msg::Topic;
use crate::msg::schema::{WireMessage, decode};

/// Wall-clock ns since the epoch: the receive stamp of network edges (never used by pure logic).
pub fn wall_clock_ns() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| i64::try_from(d.as_nanos()).unwrap_or(i64::MAX))
}

/// Rejections of one cause are logged at most once per this interval.
const LOG_INTERVAL_NS: i64 = 5_000_000_000;

/// A zenoh session for one spirit process, announcing itself with a liveliness token.
pub struct Node {
    session: zenoh::Session,
    robot: String,
    name: String,
    _alive: zenoh::liveliness::LivelinessToken,
}

impl Node {
    /// Opens a session with `args` and declares `spirit/<robot>/alive/<name>/<session>` (the
    /// session's zenoh id last: two processes that both call themselves `<name>` of `<robot>` —
    /// two robots started with the same name — hold two tokens, and watchers can say so).
    pub fn open(args: &NetArgs, robot: &str, name: &str) -> Result<Self, NetError> {
        // A name is spliced into key expressions: `--robot '*'` would subscribe to every robot
        // and publish on a wildcard, so only the ACL's name characters are accepted.
        super::acl::check_name("robot name", robot).map_err(NetError::Name)?;
        super::acl::check_name("node name", name).map_err(NetError::Name)?;
        let session = zenoh::open(args.to_config()?).wait()?;
        let alive = session
            .liveliness()
            .declare_token(format!("spirit/{robot}/alive/{name}/{}", session.zid()))
            .wait()?;
        Ok(Self {
            session,
            robot: robot.to_string(),
            name: name.to_string(),
            _alive: alive,
        })
    }

    /// A ROS 2 node `name` in `namespace` of ROS domain `domain` on this session (rmw_zenoh's
    /// wire format, [`crate::ros2`]).
    pub fn ros2_node(
        &self,
        domain: u32,
        namespace: &str,
        name: &str,
    ) -> Result<super::ros2::Ros2Node, NetError> {
        super::ros2::Ros2Node::new(&self.session, domain, namespace, name)
    }

    /// The ROS 2 nodes alive in domain `domain` of this session's network (their `NN`
    /// liveliness tokens).
    pub fn ros2_graph_nodes(&self, domain: u32) -> Result<super::ros2::Ros2GraphNodes, NetError> {
        super::ros2::Ros2GraphNodes::subscribe(&self.session, domain)
    }

    /// The node's name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The robot whose topics `spirit/<robot>/…` this node uses.
    pub fn robot(&self) -> &str {
        &self.robot
    }

    /// A publisher of `M` on `topic`.
    pub fn publisher<M: WireMessage>(&self, topic: Topic) -> Result<TypedPublisher<M>, NetError> {
        check_topic_schema::<M>(topic)?;
        let congestion = if topic.is_reliable() {
            CongestionControl::Block
        } else {
            CongestionControl::Drop
        };
        let publisher = self
            .session
            .declare_publisher(topic.key(&self.robot))
            .encoding(Encoding::APPLICATION_PROTOBUF.with_schema(M::SCHEMA_NAME))
            .congestion_control(congestion)
            .wait()?;
        Ok(TypedPublisher {
            publisher,
            _message: PhantomData,
        })
    }

    /// Publishes raw bytes on a topic with an explicit encoding (tools, tests, foreign schemas).
    pub fn put_raw(
        &self,
        topic: Topic,
        bytes: Vec<u8>,
        encoding: Encoding,
    ) -> Result<(), NetError> {
        self.session
            .put(topic.key(&self.robot), bytes)
            .encoding(encoding)
            .wait()?;
        Ok(())
    }

    /// Publishes already-encoded protobuf bytes of `schema` on `spirit/<robot>/<suffix>`, blocking
    /// under congestion (replay and tools: nothing may be lost, and nothing here is the control
    /// path).
    pub fn put_suffix(&self, suffix: &str, bytes: Vec<u8>, schema: &str) -> Result<(), NetError> {
        self.session
            .put(format!("spirit/{}/{suffix}", self.robot), bytes)
            .encoding(Encoding::APPLICATION_PROTOBUF.with_schema(schema))
            .congestion_control(CongestionControl::Block)
            .wait()?;
        Ok(())
    }

    /// Keeps the newest valid `M` received on `topic`: newest by its own stamp, so a sample
    /// delivered late (stamped before the one held) is rejected rather than replacing it, for up
    /// to `OUT_OF_ORDER_HOLD_NS` after the held one arrived. Decoding happens in zenoh's
    /// callback; the caller only ever takes a lock for a copy, so it never waits on the network.
    pub fn latest<M: WireMessage + Clone + Send + 'static>(
        &self,
        topic: Topic,
    ) -> Result<Latest<M>, NetError> {
        check_topic_schema::<M>(topic)?;
        let state: Arc<Mutex<LatestState<M>>> = Arc::new(Mutex::new(LatestState {
            value: None,
            stats: DecodeStats::default(),
        }));
        let sink = Arc::clone(&state);
        let key = topic.key(&self.robot);
        let subscriber = self
            .session
            .declare_subscriber(key.clone())
            .callback(move |sample: Sample| {
                let now = wall_clock_ns();
                let outcome = check_schema::<M>(&sample).and_then(|()| {
                    decode::<M>(&sample.payload().to_bytes()).map_err(|e| e.to_string())
                });
                let mut s = sink.lock().unwrap_or_else(PoisonError::into_inner);
                let outcome = outcome.and_then(|m| match &s.value {
                    Some((held, held_ns)) if superseded(&m, held, *held_ns, now) => {
                        Err("stamped before the value already held".to_string())
                    }
                    _ => Ok(m),
                });
                match outcome {
                    Ok(m) => {
                        s.stats.accept();
                        s.value = Some((m, now));
                    }
                    Err(cause) => {
                        if s.stats.reject(&cause, now, LOG_INTERVAL_NS) {
                            tracing::warn!(topic = %key, %cause, "rejected message");
                        }
                    }
                }
            })
            .wait()?;
        Ok(Latest {
            state,
            _subscriber: subscriber,
        })
    }

    /// Calls `on_sample` with every sample under `spirit/<robot>/**` (liveliness excluded), raw:
    /// for recorders and bridges that forward bytes without decoding them. The callback runs on
    /// zenoh's thread and must not block.
    pub fn raw_subscriber(
        &self,
        on_sample: impl Fn(RawSample) + Send + Sync + 'static,
    ) -> Result<RawSubscriber, NetError> {
        self.raw_subscriber_from(&self.robot, zenoh::sample::Locality::Any, on_sample)
    }

    /// [`Node::raw_subscriber`] for another robot's `spirit/<robot>/**`: a supervisor console
    /// watching several robots on one session (the router's ACL decides what arrives).
    pub fn raw_subscriber_of(
        &self,
        robot: &str,
        on_sample: impl Fn(RawSample) + Send + Sync + 'static,
    ) -> Result<RawSubscriber, NetError> {
        super::acl::check_name("robot name", robot).map_err(NetError::Name)?;
        self.raw_subscriber_from(robot, zenoh::sample::Locality::Any, on_sample)
    }

    /// [`Node::raw_subscriber`] for samples from other sessions only: a bridge that also
    /// publishes on `spirit/<robot>/**` (the ROS 2 link's ingest) does not hear itself.
    pub fn remote_raw_subscriber(
        &self,
        on_sample: impl Fn(RawSample) + Send + Sync + 'static,
    ) -> Result<RawSubscriber, NetError> {
        self.raw_subscriber_from(&self.robot, zenoh::sample::Locality::Remote, on_sample)
    }

    fn raw_subscriber_from(
        &self,
        robot: &str,
        origin: zenoh::sample::Locality,
        on_sample: impl Fn(RawSample) + Send + Sync + 'static,
    ) -> Result<RawSubscriber, NetError> {
        let prefix = format!("spirit/{robot}/");
        let subscriber = self
            .session
            .declare_subscriber(format!("{prefix}**"))
            .allowed_origin(origin)
            .callback(move |sample: Sample| {
                if sample.kind() != SampleKind::Put {
                    return;
                }
                let encoding = sample.encoding().to_string();
                let schema = encoding
                    .strip_prefix("application/protobuf;")
                    .map(str::to_string);
                on_sample(RawSample {
                    key: sample.key_expr().as_str().to_string(),
                    schema,
                    payload: sample.payload().to_bytes().into_owned(),
                    received_ns: wall_clock_ns(),
                });
            })
            .wait()?;
        Ok(RawSubscriber {
            _subscriber: subscriber,
        })
    }

    /// Tracks which robots have nodes alive on this network (`spirit/*/alive/**`), and which
    /// nodes: what a supervisor may watch. The router's ACL decides which robots an identity
    /// hears about (a supervisor every one, a robot's identities their own).
    pub fn alive_robots(&self) -> Result<AliveRobots, NetError> {
        let robots = Arc::new(Mutex::new(BTreeMap::<String, NodeSessions>::new()));
        let sink = Arc::clone(&robots);
        let subscriber = self
            .session
            .liveliness()
            .declare_subscriber("spirit/*/alive/**")
            .history(true)
            .callback(move |sample: Sample| {
                let key = sample.key_expr().as_str();
                let Some((robot, token)) = crate::msg::split_key(key)
                    .and_then(|(robot, suffix)| Some((robot, suffix.strip_prefix("alive/")?)))
                else {
                    return;
                };
                let mut map = sink.lock().unwrap_or_else(PoisonError::into_inner);
                let nodes = map.entry(robot.to_string()).or_default();
                track_token(nodes, token, sample.kind() == SampleKind::Put);
                if nodes.is_empty() {
                    map.remove(robot);
                }
            })
            .wait()?;
        Ok(AliveRobots {
            robots,
            _subscriber: subscriber,
        })
    }

    /// Keeps every robot's newest `authority/state` (`spirit/*/authority/state`, what the ACL lets
    /// this identity hear), raw with its receive time: a supervisor's view of the fleet at a
    /// glance. The callback only stores bytes (1 kHz per robot); [`RobotsAuthority::snapshot`]
    /// decodes.
    pub fn robots_authority(&self) -> Result<RobotsAuthority, NetError> {
        let latest = Arc::new(Mutex::new(BTreeMap::<String, RawSample>::new()));
        let sink = Arc::clone(&latest);
        let subscriber = self
            .session
            .declare_subscriber(Topic::AuthorityState.key("*"))
            .callback(move |sample: Sample| {
                if sample.kind() != SampleKind::Put {
                    return;
                }
                let key = sample.key_expr().as_str();
                let Some(robot) = crate::msg::split_key(key)
                    .and_then(|(robot, s)| (s == Topic::AuthorityState.suffix()).then_some(robot))
                else {
                    return;
                };
                let encoding = sample.encoding().to_string();
                let raw = RawSample {
                    key: key.to_string(),
                    schema: encoding
                        .strip_prefix("application/protobuf;")
                        .map(str::to_string),
                    payload: sample.payload().to_bytes().into_owned(),
                    received_ns: wall_clock_ns(),
                };
                sink.lock()
                    .unwrap_or_else(PoisonError::into_inner)
                    .insert(robot.to_string(), raw);
            })
            .wait()?;
        Ok(RobotsAuthority {
            latest,
            _subscriber: subscriber,
        })
    }

    /// Tracks which nodes of this robot are alive.
    pub fn alive_nodes(&self) -> Result<AliveNodes, NetError> {
        let names = Arc::new(Mutex::new(NodeSessions::new()));
        let sink = Arc::clone(&names);
        let prefix = format!("spirit/{}/alive/", self.robot);
        let subscriber = self
            .session
            .liveliness()
            .declare_subscriber(format!("{prefix}**"))
            .history(true)
            .callback(move |sample: Sample| {
                let key = sample.key_expr().as_str();
                let token = key.strip_prefix(&prefix).unwrap_or(key);
                let mut nodes = sink.lock().unwrap_or_else(PoisonError::into_inner);
                track_token(&mut nodes, token, sample.kind() == SampleKind::Put);
            })
            .wait()?;
        Ok(AliveNodes {
            names,
            _subscriber: subscriber,
        })
    }
}

/// How long a held value's stamp wins over later arrivals stamped before it (ns). Longer would
/// let a sender whose clock stepped back be ignored for longer; every consumer's staleness
/// limit is shorter, so within it order is kept.
pub const OUT_OF_ORDER_HOLD_NS: i64 = 1_000_000_000;

/// How far ahead of this clock a held value may be stamped and still win over later arrivals
/// (ns): the authority's default future tolerance. A value stamped further ahead is a broken
/// clock and must not shut out real samples.
pub const OUT_OF_ORDER_FUTURE_SLACK_NS: i64 = 50_000_000;

/// True when `new` (arriving at `now_ns`) is older than `held` (which arrived at `held_ns`), so
/// a late-delivered sample must not replace the newer one — unless `held` arrived long ago or
/// is stamped implausibly far ahead of this clock. Messages without stamps keep arrival order.
fn superseded<M: WireMessage>(new: &M, held: &M, held_ns: i64, now_ns: i64) -> bool {
    let (Some(new_stamp), Some(held_stamp)) = (new.stamp_ns(), held.stamp_ns()) else {
        return false;
    };
    new_stamp < held_stamp
        && now_ns.saturating_sub(held_ns) < OUT_OF_ORDER_HOLD_NS
        && held_stamp.saturating_sub(now_ns) <= OUT_OF_ORDER_FUTURE_SLACK_NS
}

/// The encoding must be protobuf with `M`'s schema: another version or type is a rejection.
fn check_schema<M: WireMessage>(sample: &Sample) -> Result<(), String> {
    let encoding = sample.encoding();
    if encoding != &Encoding::APPLICATION_PROTOBUF.with_schema(M::SCHEMA_NAME) {
        return Err(format!(
            "unexpected encoding {encoding}, expected application/protobuf;{}",
            M::SCHEMA_NAME
        ));
    }
    Ok(())
}

/// Publishes `M` on one topic.
pub struct TypedPublisher<M> {
    publisher: zenoh::pubsub::Publisher<'static>,
    _message: PhantomData<M>,
}

impl<M: WireMessage> TypedPublisher<M> {
    /// Encodes and publishes one message.
    pub fn put(&self, message: &M) -> Result<(), NetError> {
        self.publisher.put(message.encode_to_vec()).wait()?;
        Ok(())
    }
}

struct LatestState<M> {
    value: Option<(M, i64)>,
    stats: DecodeStats,
}

/// The newest valid message of a topic and what was rejected.
pub struct Latest<M> {
    state: Arc<Mutex<LatestState<M>>>,
    _subscriber: zenoh::pubsub::Subscriber<()>,
}

impl<M: Clone> Latest<M> {
    /// The newest valid message and its receive time (ns, wall clock), if any arrived.
    pub fn get(&self) -> Option<(M, i64)> {
        self.state
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .value
            .clone()
    }

    /// When the newest valid message arrived (ns, wall clock), without copying it: for
    /// watchdogs that only need to know a message came (the authority's dead-sensor watchdog).
    pub fn received_ns(&self) -> Option<i64> {
        self.state
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .value
            .as_ref()
            .map(|(_, t)| *t)
    }

    /// The newest valid message if it arrived after `received_after_ns` (wall clock), without
    /// copying an old one: for consumers that act once per message (perception per cloud).
    pub fn newer_than(&self, received_after_ns: i64) -> Option<(M, i64)> {
        let s = self.state.lock().unwrap_or_else(PoisonError::into_inner);
        match &s.value {
            Some((_, t)) if *t > received_after_ns => s.value.clone(),
            _ => None,
        }
    }

    /// Counters of accepted and rejected messages.
    pub fn stats(&self) -> DecodeStats {
        self.state
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .stats
            .clone()
    }
}

/// One robot's alive nodes: node name → the sessions (zenoh ids) holding a token of that name.
/// More than one session is two processes with the same robot and node name.
type NodeSessions = BTreeMap<String, BTreeSet<String>>;

/// A token `<node>/<session>` (after `spirit/<robot>/alive/`) appeared (`put`) or went. A token
/// without a session part (an older spirit, another tool) counts as a session of its own.
fn track_token(nodes: &mut NodeSessions, token: &str, put: bool) {
    let (node, session) = token.split_once('/').unwrap_or((token, ""));
    if put {
        nodes
            .entry(node.to_string())
            .or_default()
            .insert(session.to_string());
    } else if let Some(sessions) = nodes.get_mut(node) {
        sessions.remove(session);
        if sessions.is_empty() {
            nodes.remove(node);
        }
    }
}

/// Nodes of `nodes` declared by more than one session, with how many.
fn same_name(nodes: &NodeSessions) -> BTreeMap<String, usize> {
    nodes
        .iter()
        .filter(|(_, s)| s.len() > 1)
        .map(|(n, s)| (n.clone(), s.len()))
        .collect()
}

/// Names of this robot's live nodes.
pub struct AliveNodes {
    names: Arc<Mutex<NodeSessions>>,
    _subscriber: zenoh::pubsub::Subscriber<()>,
}

/// The robots with nodes alive, from [`Node::alive_robots`] (keeps its subscriber).
pub struct AliveRobots {
    robots: Arc<Mutex<BTreeMap<String, NodeSessions>>>,
    _subscriber: zenoh::pubsub::Subscriber<()>,
}

impl AliveRobots {
    /// Each robot with at least one node alive, and its nodes, sorted.
    pub fn snapshot(&self) -> BTreeMap<String, BTreeSet<String>> {
        self.robots
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .iter()
            .map(|(r, nodes)| (r.clone(), nodes.keys().cloned().collect()))
            .collect()
    }

    /// Per robot, its node names declared by more than one session and how many: two robots
    /// (or two copies of a node) started under the same name, whose messages mix on
    /// `spirit/<robot>/**`. Robots without such a node are left out.
    pub fn same_name(&self) -> BTreeMap<String, BTreeMap<String, usize>> {
        self.robots
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .iter()
            .map(|(r, nodes)| (r.clone(), same_name(nodes)))
            .filter(|(_, d)| !d.is_empty())
            .collect()
    }
}

/// Every robot's newest authority state ([`Node::robots_authority`]).
pub struct RobotsAuthority {
    latest: Arc<Mutex<BTreeMap<String, RawSample>>>,
    _subscriber: zenoh::pubsub::Subscriber<()>,
}

/// One robot's newest authority state as heard.
#[derive(Debug, Clone, PartialEq)]
pub struct RobotAuthority {
    /// The state, or why its bytes were refused (schema, garbage, α out of range).
    pub state: Result<crate::viewer::AuthorityView, String>,
    /// When it arrived (ns, this machine's clock).
    pub received_ns: i64,
}

impl RobotsAuthority {
    /// Each robot heard from, with its newest state decoded (`viewer::decode`'s checks).
    pub fn snapshot(&self) -> BTreeMap<String, RobotAuthority> {
        let latest = self
            .latest
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .clone();
        latest
            .into_iter()
            .map(|(robot, raw)| {
                let state = match crate::viewer::decode(
                    Topic::AuthorityState,
                    raw.schema.as_deref(),
                    &raw.payload,
                ) {
                    Ok(crate::viewer::Decoded::Authority(a)) => Ok(a),
                    Ok(_) => Err("not an authority state".to_string()),
                    Err(e) => Err(e.to_string()),
                };
                (
                    robot,
                    RobotAuthority {
                        state,
                        received_ns: raw.received_ns,
                    },
                )
            })
            .collect()
    }
}

impl AliveNodes {
    /// The nodes alive now, sorted.
    pub fn names(&self) -> Vec<String> {
        self.names
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .keys()
            .cloned()
            .collect()
    }

    /// This robot's node names declared by more than one session, and how many
    /// ([`AliveRobots::same_name`]).
    pub fn same_name(&self) -> BTreeMap<String, usize> {
        same_name(&self.names.lock().unwrap_or_else(PoisonError::into_inner))
    }
}

/// A typed entity on `topic` must use the message the topic carries ([`Topic::schema`]): a
/// mismatch would publish bytes every receiver refuses, or subscribe to a type never sent.
fn check_topic_schema<M: WireMessage>(topic: Topic) -> Result<(), NetError> {
    match topic.schema() {
        Some(expected) if expected == M::SCHEMA_NAME => Ok(()),
        expected => Err(NetError::Schema {
            topic: topic.suffix(),
            expected: expected.unwrap_or("no message of its own"),
            got: M::SCHEMA_NAME,
        }),
    }
}

/// Keeps a [`Node::raw_subscriber`] alive.
pub struct RawSubscriber {
    _subscriber: zenoh::pubsub::Subscriber<()>,
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A wildcard or a slash in `--robot` would widen every key expression the node uses
    /// (`spirit/*/…` subscribes to every robot); it is refused before a session opens.
    #[test]
    fn names_that_are_not_plain_words_are_refused() {
        let args = NetArgs::loopback(None, None);
        for (robot, name) in [
            ("*", "sim"),
            ("**", "sim"),
            ("a/b", "sim"),
            ("", "sim"),
            ("demo", "x*"),
        ] {
            let err = Node::open(&args, robot, name).err().map(|e| e.to_string());
            assert!(
                err.as_deref().is_some_and(
                    |e| e.contains("name") && (e.contains("allowed") || e.contains("1–64"))
                ),
                "{robot:?}/{name:?}: {err:?}"
            );
        }
    }

    /// A typed publisher or subscriber with another message than its topic carries is refused
    /// when declared (the pure check: no session needed).
    #[test]
    fn a_typed_entity_must_use_its_topics_message() {
        use crate::msg::v1;
        assert!(check_topic_schema::<v1::Estimate>(Topic::PerceptionEstimate).is_ok());
        assert!(check_topic_schema::<v1::Wrench>(Topic::HapticFeedback).is_ok());
        let err = check_topic_schema::<v1::RobotState>(Topic::PerceptionEstimate)
            .expect_err("wrong message")
            .to_string();
        assert_eq!(
            err,
            "perception/estimate carries spirit.v1.Estimate, not spirit.v1.RobotState"
        );
        assert!(check_topic_schema::<v1::RobotState>(Topic::TaskMode).is_err());
    }
}
