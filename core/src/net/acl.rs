//! [`AccessControl`]: the router's access-control list, generated per robot (issue #15, item 13).
//!
//! One table says what each role may publish ([`Role::publishes`], from [`Topic`]); every
//! identity is bound to the robots it is given, so `robot-r1` may publish only under
//! `spirit/r1/…` and `operator-r1` may press only r1's pedal. The result is zenoh's own
//! `access_control` section (default deny; rules, subjects and policies as in zenoh's
//! `DEFAULT_CONFIG.json5`), inserted into the router's configuration by [`super::open_router`]
//! or printed for a router run elsewhere (`spirit router --print-acl`, e.g. for a robot's own
//! `zenohd`/`rmw_zenohd`). Pure: no I/O.

use serde_json::{Value, json};

use crate::msg::Topic;

/// What an identity does in a deployment (DESIGN §4).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum Role {
    /// The robot's own nodes: sensor, robot state, task mode, camera, perception.
    Robot,
    /// The authority node: the command, the authority state and events, haptic feedback, the
    /// scene.
    Authority,
    /// The operator's station: the pedal and the haptic device.
    Operator,
    /// Watches only (a remote supervisor, a recorder).
    Supervisor,
    /// Watches only (the XR bridge).
    Xr,
}

impl Role {
    /// Every role, in the order of DESIGN §4.
    pub const ALL: [Self; 5] = [
        Self::Robot,
        Self::Authority,
        Self::Operator,
        Self::Supervisor,
        Self::Xr,
    ];

    /// The role's name (the user-name prefix of its default identities).
    pub fn name(self) -> &'static str {
        match self {
            Self::Robot => "robot",
            Self::Authority => "authority",
            Self::Operator => "operator",
            Self::Supervisor => "supervisor",
            Self::Xr => "xr",
        }
    }

    /// The topics this role may publish (under `spirit/<robot>/`).
    pub fn publishes(self) -> &'static [Topic] {
        match self {
            Self::Robot => &[
                Topic::SensorPoints,
                Topic::RobotState,
                Topic::TaskMode,
                Topic::CameraDepth,
                Topic::PerceptionEstimate,
            ],
            Self::Authority => &[
                Topic::CmdWrench,
                Topic::AuthorityState,
                Topic::AuthorityEvents,
                Topic::HapticFeedback,
                Topic::Scene,
            ],
            Self::Operator => &[Topic::CmdPedal, Topic::HapticState],
            Self::Supervisor | Self::Xr => &[],
        }
    }

    /// Roles that act on a robot must be bound to one; watchers may watch every robot.
    pub fn needs_robot(self) -> bool {
        !self.publishes().is_empty()
    }
}

/// One user name the router authenticates, its role and the robots it is bound to (empty: every
/// robot, for a watcher only).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Identity {
    /// The zenoh user name (`transport.auth.usrpwd`).
    pub user: String,
    /// What it may do.
    pub role: Role,
    /// The robots it may act on or watch; empty: every robot (watchers only).
    pub robots: Vec<String>,
}

impl Identity {
    /// Parses `USER=ROLE[:ROBOT,ROBOT…]` (the `--bind` flag), e.g. `alice=operator:r1,r2`.
    pub fn parse(text: &str) -> Result<Self, String> {
        let (user, rest) = text
            .split_once('=')
            .ok_or_else(|| format!("--bind {text:?}: expected USER=ROLE[:ROBOT,…]"))?;
        let (role, robots) = rest.split_once(':').unwrap_or((rest, ""));
        let role = Role::ALL
            .into_iter()
            .find(|r| r.name() == role)
            .ok_or_else(|| {
                let names = Role::ALL.map(Role::name).join(", ");
                format!("--bind {text:?}: unknown role {role:?} (one of {names})")
            })?;
        let robots = robots
            .split(',')
            .filter(|r| !r.is_empty())
            .map(str::to_string)
            .collect();
        let identity = Self {
            user: user.to_string(),
            role,
            robots,
        };
        identity
            .validate()
            .map_err(|e| format!("--bind {text:?}: {e}"))?;
        Ok(identity)
    }

    fn validate(&self) -> Result<(), String> {
        check_name("user name", &self.user)?;
        for r in &self.robots {
            check_name("robot name", r)?;
        }
        if self.role.needs_robot() && self.robots.is_empty() {
            return Err(format!(
                "a {} identity must be bound to at least one robot",
                self.role.name()
            ));
        }
        Ok(())
    }
}

/// A robot or user name becomes part of a key expression or an ACL id: letters, digits, `-`
/// and `_` only, so no name can widen a rule (`*`, `**`, `/`, `$` are zenoh syntax).
pub(crate) fn check_name(what: &str, name: &str) -> Result<(), String> {
    if name.is_empty() || name.len() > 64 {
        return Err(format!("{what} {name:?} must be 1–64 characters"));
    }
    if let Some(c) = name
        .chars()
        .find(|c| !(c.is_ascii_alphanumeric() || *c == '-' || *c == '_'))
    {
        return Err(format!(
            "{what} {name:?} has {c:?}; only letters, digits, '-' and '_' are allowed"
        ));
    }
    Ok(())
}

/// How the router tells identities apart: the user name of `transport.auth.usrpwd`, or the
/// common name of the client's TLS certificate (mTLS, `spirit certs`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Identify {
    /// User name and password.
    Password,
    /// The client certificate's common name (the router has `enable_mtls`).
    Certificate,
}

/// The identities of a deployment, turned into zenoh's `access_control` section.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct AccessControl {
    identities: Vec<Identity>,
}

impl AccessControl {
    /// The default identities for `robots` — `robot-<name>`, `authority-<name>` and
    /// `operator-<name>` bound to each, `supervisor` and `xr` watching all — then `extra`
    /// (`--bind`), which replaces a default identity of the same user name.
    pub fn for_robots(robots: &[String], extra: &[Identity]) -> Result<Self, String> {
        if robots.is_empty() && extra.is_empty() {
            return Err("no robot given (--robot NAME) and no identity bound (--bind)".into());
        }
        let mut identities = Vec::new();
        for r in robots {
            check_name("robot name", r)?;
            for role in [Role::Robot, Role::Authority, Role::Operator] {
                identities.push(Identity {
                    user: format!("{}-{r}", role.name()),
                    role,
                    robots: vec![r.clone()],
                });
            }
        }
        for role in [Role::Supervisor, Role::Xr] {
            identities.push(Identity {
                user: role.name().to_string(),
                role,
                robots: Vec::new(),
            });
        }
        for e in extra {
            e.validate()?;
            identities.retain(|i| i.user != e.user);
            identities.push(e.clone());
        }
        Ok(Self { identities })
    }

    /// The identities, in order.
    pub fn identities(&self) -> &[Identity] {
        &self.identities
    }

    /// zenoh's `access_control` section: default deny; per identity, subscribe and receive
    /// under its robots (`spirit/<robot>/**`, or `spirit/**` for an unbound watcher), announce
    /// liveliness only under `spirit/<robot>/alive/**`, and publish only its role's topics of
    /// its robots. Subjects match `identify`'s attribute.
    pub fn to_json(&self, identify: Identify) -> Value {
        let mut rules = Vec::new();
        let mut subjects = Vec::new();
        let mut policies = Vec::new();
        for i in &self.identities {
            let scopes: Vec<String> = if i.robots.is_empty() {
                vec!["spirit/*".into()]
            } else {
                i.robots.iter().map(|r| format!("spirit/{r}")).collect()
            };
            let under = |tail: &str| -> Vec<String> {
                scopes.iter().map(|s| format!("{s}/{tail}")).collect()
            };
            let mut own = Vec::new();
            let mut rule = |name: &str, flows: &[&str], messages: &[&str], keys: Vec<String>| {
                let id = format!("{}-{name}", i.user);
                rules.push(json!({
                    "id": id,
                    "permission": "allow",
                    "flows": flows,
                    "messages": messages,
                    "key_exprs": keys,
                }));
                own.push(id);
            };
            rule(
                "observe",
                &["ingress", "egress"],
                &[
                    "declare_subscriber",
                    "declare_liveliness_subscriber",
                    "liveliness_query",
                ],
                under("**"),
            );
            rule(
                "receive",
                &["egress"],
                &["put", "liveliness_token"],
                under("**"),
            );
            rule(
                "announce",
                &["ingress"],
                &["liveliness_token"],
                under("alive/**"),
            );
            let topics = i.role.publishes();
            if !topics.is_empty() {
                let keys = scopes
                    .iter()
                    .flat_map(|s| {
                        topics
                            .iter()
                            .map(move |t| format!("{s}/{}", publish_key(*t)))
                    })
                    .collect();
                rule("publish", &["ingress"], &["put"], keys);
            }
            subjects.push(match identify {
                Identify::Password => json!({ "id": i.user, "usernames": [i.user] }),
                Identify::Certificate => json!({ "id": i.user, "cert_common_names": [i.user] }),
            });
            policies.push(json!({ "rules": own, "subjects": [i.user] }));
        }
        json!({
            "enabled": true,
            "default_permission": "deny",
            "rules": rules,
            "subjects": subjects,
            "policies": policies,
        })
    }
}

/// The key a role publishes a topic under: the camera is a family (`camera/**`), the rest one
/// key each.
fn publish_key(t: Topic) -> String {
    match t {
        Topic::CameraDepth => "camera/**".into(),
        t => t.suffix().into(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rule<'a>(acl: &'a Value, id: &str) -> &'a Value {
        acl["rules"]
            .as_array()
            .and_then(|r| r.iter().find(|r| r["id"] == id))
            .unwrap_or_else(|| panic!("no rule {id}"))
    }

    #[test]
    fn each_identity_publishes_only_its_roles_topics_of_its_robot() {
        let acl = AccessControl::for_robots(&["r1".into(), "r2".into()], &[])
            .expect("valid")
            .to_json(Identify::Password);
        assert_eq!(acl["default_permission"], "deny");
        let keys = rule(&acl, "robot-r1-publish")["key_exprs"].clone();
        assert_eq!(
            keys,
            json!([
                "spirit/r1/sensor/points",
                "spirit/r1/robot/state",
                "spirit/r1/task/mode",
                "spirit/r1/camera/**",
                "spirit/r1/perception/estimate"
            ])
        );
        assert_eq!(
            rule(&acl, "operator-r2-publish")["key_exprs"],
            json!(["spirit/r2/cmd/pedal", "spirit/r2/haptic/state"])
        );
        // Watchers publish nothing and see every robot.
        let rules = acl["rules"].as_array().expect("rules");
        assert!(!rules.iter().any(|r| r["id"] == "supervisor-publish"));
        assert_eq!(
            rule(&acl, "supervisor-observe")["key_exprs"],
            json!(["spirit/*/**"])
        );
        // Every identity has a subject and a policy holding exactly its own rules.
        assert_eq!(acl["subjects"].as_array().map(Vec::len), Some(8));
        assert_eq!(acl["subjects"][0]["usernames"], json!(["robot-r1"]));
        for p in acl["policies"].as_array().expect("policies") {
            let user = p["subjects"][0].as_str().expect("user");
            for r in p["rules"].as_array().expect("rules") {
                assert!(r.as_str().expect("id").starts_with(&format!("{user}-")));
            }
        }
    }

    #[test]
    fn a_bound_operator_gets_exactly_its_robots() {
        let alice = Identity::parse("alice=operator:r1,r3").expect("valid");
        assert_eq!(alice.robots, ["r1", "r3"]);
        let acl = AccessControl::for_robots(&["r1".into()], &[alice])
            .expect("valid")
            .to_json(Identify::Password);
        assert_eq!(
            rule(&acl, "alice-publish")["key_exprs"],
            json!([
                "spirit/r1/cmd/pedal",
                "spirit/r1/haptic/state",
                "spirit/r3/cmd/pedal",
                "spirit/r3/haptic/state"
            ])
        );
        assert_eq!(
            rule(&acl, "alice-announce")["key_exprs"],
            json!(["spirit/r1/alive/**", "spirit/r3/alive/**"])
        );
    }

    #[test]
    fn names_that_would_widen_a_rule_are_refused() {
        for bad in ["*", "r1/**", "a$b", "", "r 1"] {
            let e = AccessControl::for_robots(&[bad.into()], &[]).expect_err(bad);
            assert!(e.contains("robot name"), "{e}");
        }
        let e = Identity::parse("mallory=operator:*").expect_err("wildcard robot");
        assert!(e.contains("'*'"), "{e}");
        let e = Identity::parse("bob=operator").expect_err("no robot");
        assert!(e.contains("at least one robot"), "{e}");
        let e = Identity::parse("bob=pilot:r1").expect_err("no such role");
        assert!(e.contains("unknown role") && e.contains("operator"), "{e}");
        assert!(Identity::parse("bob").is_err());
        assert!(AccessControl::for_robots(&[], &[]).is_err());
        // A watcher may be bound or not.
        assert!(Identity::parse("carol=supervisor").is_ok());
        assert!(Identity::parse("carol=supervisor:r2").is_ok());
    }

    #[test]
    fn with_mtls_subjects_are_certificate_common_names() {
        let acl = AccessControl::for_robots(&["r1".into()], &[])
            .expect("valid")
            .to_json(Identify::Certificate);
        assert_eq!(
            acl["subjects"][0],
            json!({ "id": "robot-r1", "cert_common_names": ["robot-r1"] })
        );
        assert!(acl["subjects"][0].get("usernames").is_none());
    }

    #[test]
    fn a_bound_identity_replaces_the_default_of_its_name() {
        let narrower = Identity::parse("supervisor=supervisor:r1").expect("valid");
        let acl = AccessControl::for_robots(&["r1".into()], &[narrower]).expect("valid");
        let sup: Vec<_> = acl
            .identities()
            .iter()
            .filter(|i| i.user == "supervisor")
            .collect();
        assert_eq!(sup.len(), 1);
        assert_eq!(sup[0].robots, ["r1"]);
    }
}
