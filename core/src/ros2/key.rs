//! rmw_zenoh's key expressions (`ros2/rmw_zenoh`, `docs/design.md` "Topic and Service name
//! mapping to Zenoh key expressions" and "Graph Cache"; `liveliness_utils.cpp`):
//!
//! - data: `<domain>/<topic without leading or trailing '/'>/<pkg>::msg::dds_::<Type>_/<hash>`,
//!   e.g. `0/chatter/std_msgs::msg::dds_::String_/RIHS01_df66…`;
//! - liveliness, for `ros2 node list` / `ros2 topic list`:
//!   `@ros2_lv/<domain>/<zid>/<node id>/<entity id>/<kind>/<enclave>/<namespace>/<node>` for a
//!   node (kind `NN`), followed by `/<topic>/<type>/<hash>/<qos>` for a publisher (`MP`) or a
//!   subscription (`MS`); names mangled (`/` → `%`), empty ones written `%`;
//! - QoS as `<reliability>:<durability>:<history>,<depth>:<deadline s>,<ns>:<lifespan s>,<ns>:
//!   <liveliness>,<s>,<ns>` with the defaults (reliable, volatile, keep last) left empty.

/// rmw_zenoh's liveliness admin space.
pub const LIVELINESS_PREFIX: &str = "@ros2_lv";

/// Why a ROS name was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum NameError {
    /// Not a valid ROS 2 name (REP 144: alphanumerics and `_`, `/`-separated, no empty token).
    #[error("{what} {name:?} is not a valid ROS 2 name (alphanumerics and '_', '/'-separated)")]
    Invalid {
        /// Which name.
        what: &'static str,
        /// The name.
        name: String,
    },
    /// A type name that is not `pkg/msg/Type`.
    #[error("type {0:?} is not of the form pkg/msg/Type")]
    Type(String),
}

/// Checks a topic, namespace or node name (REP 144, without substitutions): tokens of
/// alphanumerics and `_`, separated by `/`, not starting with a digit.
pub fn check_name(what: &'static str, name: &str) -> Result<(), NameError> {
    let bad = || NameError::Invalid {
        what,
        name: name.to_string(),
    };
    let inner = name.trim_start_matches('/');
    if inner.is_empty() && what != "namespace" {
        return Err(bad());
    }
    if inner.is_empty() {
        return Ok(());
    }
    for token in inner.split('/') {
        let ok = token
            .chars()
            .next()
            .is_some_and(|c| c.is_ascii_alphabetic() || c == '_')
            && token.chars().all(|c| c.is_ascii_alphanumeric() || c == '_');
        if !ok {
            return Err(bad());
        }
    }
    Ok(())
}

/// `sensor_msgs/msg/PointCloud2` → `sensor_msgs::msg::dds_::PointCloud2_`, the DDS type name
/// rmw_zenoh puts in keys.
pub fn dds_type_name(type_name: &str) -> Result<String, NameError> {
    match type_name.split('/').collect::<Vec<_>>().as_slice() {
        [pkg, "msg", ty] if !pkg.is_empty() && !ty.is_empty() => {
            Ok(format!("{pkg}::msg::dds_::{ty}_"))
        }
        _ => Err(NameError::Type(type_name.to_string())),
    }
}

/// The data key of `topic` (a ROS name such as `/camera/depth/points`) in `domain`.
pub fn data_key(
    domain: u32,
    topic: &str,
    type_name: &str,
    type_hash: &str,
) -> Result<String, NameError> {
    check_name("topic", topic)?;
    let topic = topic.trim_matches('/');
    Ok(format!(
        "{domain}/{topic}/{}/{type_hash}",
        dds_type_name(type_name)?
    ))
}

/// The subscription key for `topic` of any type hash, so a distribution whose hashes differ
/// (Humble writes `TypeHashNotSupported`) still matches.
pub fn data_key_any_hash(domain: u32, topic: &str, type_name: &str) -> Result<String, NameError> {
    data_key(domain, topic, type_name, "*")
}

/// `/` → `%`; an empty name is `%`.
pub fn mangle(name: &str) -> String {
    if name.is_empty() {
        "%".into()
    } else {
        name.replace('/', "%")
    }
}

/// Reliability of a ROS endpoint.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reliability {
    /// Retransmitted until delivered (rmw_zenoh's default).
    Reliable,
    /// May drop (sensor data).
    BestEffort,
}

/// The QoS of a ROS endpoint as far as spirit sets it: reliability and keep-last depth;
/// volatile durability and the default deadline, lifespan and liveliness.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Qos {
    /// Reliability.
    pub reliability: Reliability,
    /// Keep-last depth.
    pub depth: u32,
}

impl Qos {
    /// ROS 2's default profile: reliable, keep last 10.
    pub const DEFAULT: Self = Self {
        reliability: Reliability::Reliable,
        depth: 10,
    };
    /// ROS 2's sensor-data profile: best effort, keep last 5.
    pub const SENSOR_DATA: Self = Self {
        reliability: Reliability::BestEffort,
        depth: 5,
    };

    /// rmw_zenoh's key-expression form (defaults empty), e.g. `::,10:,:,:,,`.
    pub fn to_keyexpr(&self) -> String {
        // rmw's enum values: RMW_QOS_POLICY_RELIABILITY_BEST_EFFORT = 2.
        let reliability = match self.reliability {
            Reliability::Reliable => "",
            Reliability::BestEffort => "2",
        };
        format!("{reliability}::,{}:,:,:,,", self.depth)
    }
}

/// What a liveliness token announces.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EntityKind {
    /// A node (`NN`).
    Node,
    /// A publisher (`MP`).
    Publisher,
    /// A subscription (`MS`).
    Subscription,
}

impl EntityKind {
    fn code(self) -> &'static str {
        match self {
            Self::Node => "NN",
            Self::Publisher => "MP",
            Self::Subscription => "MS",
        }
    }
}

/// The node a session's endpoints belong to in the ROS graph.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RosNode {
    /// ROS domain id (`ROS_DOMAIN_ID`, 0 by default).
    pub domain: u32,
    /// The zenoh session id, as zenoh prints it.
    pub zid: String,
    /// The node's id within the session.
    pub node_id: u32,
    /// Namespace (`/` or e.g. `/spirit`).
    pub namespace: String,
    /// Node name.
    pub name: String,
}

impl RosNode {
    /// Checks the names.
    pub fn new(domain: u32, zid: String, namespace: &str, name: &str) -> Result<Self, NameError> {
        check_name("namespace", namespace)?;
        check_name("node name", name)?;
        if name.contains('/') {
            return Err(NameError::Invalid {
                what: "node name",
                name: name.to_string(),
            });
        }
        Ok(Self {
            domain,
            zid,
            node_id: 0,
            namespace: namespace.to_string(),
            name: name.to_string(),
        })
    }

    fn mangled_namespace(&self) -> String {
        if self.namespace.trim_matches('/').is_empty() {
            "%".into()
        } else {
            mangle(&self.namespace)
        }
    }

    /// The node's own token (`NN`, entity id = node id).
    pub fn node_token(&self) -> String {
        format!(
            "{LIVELINESS_PREFIX}/{}/{}/{}/{}/{}/%/{}/{}",
            self.domain,
            self.zid,
            self.node_id,
            self.node_id,
            EntityKind::Node.code(),
            self.mangled_namespace(),
            self.name
        )
    }

    /// The token of a publisher or subscription `entity_id` on `topic`.
    pub fn endpoint_token(
        &self,
        kind: EntityKind,
        entity_id: u32,
        topic: &str,
        type_name: &str,
        type_hash: &str,
        qos: Qos,
    ) -> Result<String, NameError> {
        check_name("topic", topic)?;
        let fq = format!("/{}", topic.trim_matches('/'));
        Ok(format!(
            "{LIVELINESS_PREFIX}/{}/{}/{}/{entity_id}/{}/%/{}/{}/{}/{}/{type_hash}/{}",
            self.domain,
            self.zid,
            self.node_id,
            kind.code(),
            self.mangled_namespace(),
            self.name,
            mangle(&fq),
            dds_type_name(type_name)?,
            qos.to_keyexpr()
        ))
    }
}

/// A ROS node as another session's `NN` token announces it.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
pub struct AnnouncedNode {
    /// The announcing zenoh session (as zenoh prints it).
    pub zid: String,
    /// Namespace, unmangled (`/` or e.g. `/spirit`).
    pub namespace: String,
    /// Node name.
    pub name: String,
}

impl AnnouncedNode {
    /// The fully qualified name, `/spirit/sim_robot` (what `ros2 node list` prints).
    pub fn fully_qualified(&self) -> String {
        format!("{}/{}", self.namespace.trim_end_matches('/'), self.name)
    }
}

/// The node announced by an `NN` liveliness token of domain `domain`
/// (`@ros2_lv/<domain>/<zid>/<node id>/<entity id>/NN/<enclave>/<namespace>/<node>`, rmw_zenoh's
/// `liveliness_utils.cpp`); `None` for any other token (an endpoint, another domain, not
/// rmw_zenoh's).
pub fn parse_node_token(domain: u32, key: &str) -> Option<AnnouncedNode> {
    let mut parts = key.split('/');
    if parts.next()? != LIVELINESS_PREFIX || parts.next()?.parse::<u32>().ok()? != domain {
        return None;
    }
    let zid = parts.next()?.to_string();
    let (_node_id, _entity_id) = (parts.next()?, parts.next()?);
    if parts.next()? != EntityKind::Node.code() {
        return None;
    }
    let _enclave = parts.next()?;
    let namespace = parts.next()?.replace('%', "/");
    let name = parts.next()?.to_string();
    if parts.next().is_some() || name.is_empty() {
        return None;
    }
    Some(AnnouncedNode {
        zid,
        namespace: if namespace.is_empty() {
            "/".into()
        } else {
            namespace
        },
        name,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn node_tokens_parse_back_and_others_are_not_nodes() {
        // rmw_zenoh's design document's talker, and a namespaced node of our own making.
        let talker = parse_node_token(
            0,
            "@ros2_lv/0/22363ddafe5dc19901b95b42cce0393b/0/0/NN/%/%/talker",
        )
        .expect("a node");
        assert_eq!(talker.fully_qualified(), "/talker");
        assert_eq!(talker.zid, "22363ddafe5dc19901b95b42cce0393b");
        let ns = RosNode::new(3, "ab".into(), "/spirit/arm", "driver").expect("names");
        let parsed = parse_node_token(3, &ns.node_token()).expect("our own token parses");
        assert_eq!(parsed.fully_qualified(), "/spirit/arm/driver");
        assert_eq!(parsed.namespace, "/spirit/arm");
        assert!(
            parse_node_token(0, &ns.node_token()).is_none(),
            "another domain"
        );
        let endpoint = RosNode::new(0, "ab".into(), "/", "talker")
            .expect("names")
            .endpoint_token(
                EntityKind::Publisher,
                10,
                "/chatter",
                "std_msgs/msg/String",
                "RIHS01_x",
                Qos::DEFAULT,
            )
            .expect("token");
        assert!(
            parse_node_token(0, &endpoint).is_none(),
            "a publisher is no node"
        );
        for junk in [
            "",
            "@ros2_lv",
            "@ros2_lv/x/a/0/0/NN/%/%/n",
            "spirit/demo/alive/sim",
        ] {
            assert!(parse_node_token(0, junk).is_none(), "{junk:?}");
        }
    }

    const HASH: &str = "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18";

    #[test]
    fn keys_and_tokens_have_rmw_zenohs_form() {
        // The talker of rmw_zenoh's design document.
        assert_eq!(
            data_key(0, "/chatter", "std_msgs/msg/String", HASH).as_deref(),
            Ok(format!("0/chatter/std_msgs::msg::dds_::String_/{HASH}").as_str())
        );
        assert_eq!(
            data_key(
                2,
                "/camera/depth/points",
                "sensor_msgs/msg/PointCloud2",
                "*"
            )
            .as_deref(),
            Ok("2/camera/depth/points/sensor_msgs::msg::dds_::PointCloud2_/*")
        );
        let node = RosNode::new(0, "22363ddafe5dc19901b95b42cce0393b".into(), "/", "talker")
            .expect("names");
        assert_eq!(
            node.node_token(),
            "@ros2_lv/0/22363ddafe5dc19901b95b42cce0393b/0/0/NN/%/%/talker"
        );
        assert_eq!(
            node.endpoint_token(
                EntityKind::Publisher,
                10,
                "/chatter",
                "std_msgs/msg/String",
                HASH,
                Qos::DEFAULT
            )
            .as_deref(),
            Ok(format!(
                "@ros2_lv/0/22363ddafe5dc19901b95b42cce0393b/0/10/MP/%/%/talker/%chatter/\
                 std_msgs::msg::dds_::String_/{HASH}/::,10:,:,:,,"
            )
            .as_str())
        );
        let ns = RosNode::new(0, "ab".into(), "/spirit", "console").expect("names");
        assert!(ns.node_token().ends_with("/NN/%/%spirit/console"));
        assert_eq!(Qos::SENSOR_DATA.to_keyexpr(), "2::,5:,:,:,,");
    }

    #[test]
    fn bad_names_and_types_are_refused_by_name() {
        for bad in ["", "/", "/a//b", "/a/", "/1abc", "/a b", "/a-b"] {
            assert!(check_name("topic", bad).is_err(), "{bad:?}");
        }
        assert!(check_name("namespace", "/").is_ok());
        assert!(RosNode::new(0, "z".into(), "/", "a/b").is_err());
        assert_eq!(
            dds_type_name("PointCloud2"),
            Err(NameError::Type("PointCloud2".into()))
        );
    }
}
