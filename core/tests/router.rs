//! The shipped router configuration on loopback with the ACL `spirit router` generates:
//! identities are authenticated, the ACL denies by default, a supervisor's pedal never reaches
//! the authority node, a wrong password cannot join, robot A's identities cannot act on robot B;
//! a router that goes away and comes back is rejoined by its clients on their own. Over TLS
//! (`router-tls.json5`, certificates from `net::certs`): a supervisor with its client
//! certificate receives the authority state, identities are the certificates' common names, and
//! a client without a certificate, one another CA signed, or a plain TCP one is refused.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use spirit_core::authority::PedalRequest;
use spirit_core::msg::convert::pedal_to_wire;
use spirit_core::msg::{Topic, v1};
use spirit_core::net::{
    AccessControl, Certificates, Identify, NetArgs, Node, TlsArgs, ZenohMode, open_router,
};
use spirit_core::runtime::free_loopback_port;

fn repo_file(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join(rel)
}

/// The shipped router.json5 with an absolute credentials path (tests do not run from the root):
/// the shipped credentials, plus the identities of robots r1 and r2.
fn router_config(dir: &Path) -> PathBuf {
    let text =
        std::fs::read_to_string(repo_file("config/zenoh/router.json5")).expect("shipped config");
    let mut creds = std::fs::read_to_string(repo_file("config/zenoh/credentials.txt"))
        .expect("shipped credentials");
    for r in ["r1", "r2", "rr"] {
        for role in ["robot", "authority", "operator"] {
            let _ = writeln!(creds, "{role}-{r}:change-me-{role}");
        }
    }
    let creds_path = dir.join("credentials.txt");
    std::fs::write(&creds_path, creds).expect("write credentials");
    let text = text.replace(
        "config/zenoh/credentials.txt",
        &creds_path.display().to_string(),
    );
    let path = dir.join("router.json5");
    std::fs::write(&path, text).expect("write config");
    path
}

fn client(dir: &Path, endpoint: &str, user: &str, password: &str) -> NetArgs {
    let password_file = dir.join(format!("{user}-{password}.pw"));
    std::fs::write(&password_file, format!("{password}\n")).expect("password file");
    NetArgs {
        mode: Some(ZenohMode::Client),
        connect: vec![endpoint.to_string()],
        listen: Vec::new(),
        no_multicast_scouting: true,
        zenoh_config: None,
        user: Some(user.to_string()),
        password_file: Some(password_file),
        tls: TlsArgs::default(),
    }
}

fn acl(robots: &[&str]) -> AccessControl {
    let robots: Vec<String> = robots.iter().map(ToString::to_string).collect();
    AccessControl::for_robots(&robots, &[]).expect("valid robots")
}

fn wait_for<T>(timeout: Duration, mut f: impl FnMut() -> Option<T>) -> Option<T> {
    let start = Instant::now();
    while start.elapsed() < timeout {
        if let Some(v) = f() {
            return Some(v);
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    None
}

#[test]
fn the_acl_keeps_a_supervisor_off_the_pedal_and_a_wrong_password_out() {
    let dir = std::env::temp_dir().join(format!("spirit-router-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let endpoint = format!("tcp/127.0.0.1:{}", free_loopback_port().expect("port"));
    let (_router, _) = open_router(
        &router_config(&dir),
        std::slice::from_ref(&endpoint),
        &acl(&["r1"]),
    )
    .expect("router opens");

    let authority = Node::open(
        &client(&dir, &endpoint, "authority-r1", "change-me-authority"),
        "r1",
        "authority",
    )
    .expect("authority authenticates");
    let pedal = authority
        .latest::<v1::Pedal>(Topic::CmdPedal)
        .expect("subscribe to pedal");
    let state_pub = authority
        .publisher::<v1::AuthorityState>(Topic::AuthorityState)
        .expect("authority publisher");

    let operator = Node::open(
        &client(&dir, &endpoint, "operator-r1", "change-me-operator"),
        "r1",
        "operator",
    )
    .expect("operator authenticates");
    let operator_pedal = operator
        .publisher::<v1::Pedal>(Topic::CmdPedal)
        .expect("pedal publisher");
    let supervisor = Node::open(
        &client(&dir, &endpoint, "supervisor", "change-me-supervisor"),
        "r1",
        "supervisor",
    )
    .expect("supervisor authenticates");
    let supervisor_pedal = supervisor
        .publisher::<v1::Pedal>(Topic::CmdPedal)
        .expect("declaring is local");
    let watched_state = supervisor
        .latest::<v1::AuthorityState>(Topic::AuthorityState)
        .expect("supervisor subscribes");

    // The operator's pedal reaches the authority node.
    let got = wait_for(Duration::from_secs(10), || {
        operator_pedal
            .put(&pedal_to_wire(1, PedalRequest::ForceTeleop, true))
            .expect("put");
        pedal.get()
    })
    .expect("operator pedal delivered");
    assert_eq!(got.0.request, v1::PedalRequest::ForceTeleop as i32);
    // Let the operator's last in-flight puts land before counting.
    std::thread::sleep(Duration::from_millis(500));
    let accepted = pedal.stats().accepted;

    // The supervisor's never does, however often it tries.
    for k in 0..50 {
        supervisor_pedal
            .put(&pedal_to_wire(100 + k, PedalRequest::ForceAssist, true))
            .expect("put is local; the router drops it");
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_millis(500));
    let (last, _) = pedal.get().expect("still the operator's");
    assert_eq!(
        last.request,
        v1::PedalRequest::ForceTeleop as i32,
        "supervisor pedal got through"
    );
    assert_eq!(
        pedal.stats().accepted,
        accepted,
        "no message from the supervisor arrived"
    );

    // The supervisor still sees what it may see.
    let seen = wait_for(Duration::from_secs(10), || {
        state_pub
            .put(&v1::AuthorityState {
                alpha: 1.0,
                ..Default::default()
            })
            .expect("put");
        watched_state.get()
    });
    assert!(seen.is_some(), "supervisor receives authority/state");

    // A wrong password cannot open a session at all.
    let wrong = client(&dir, &endpoint, "operator-r1", "not-the-password");
    let started = Instant::now();
    let result = Node::open(&wrong, "r1", "intruder");
    assert!(result.is_err(), "wrong password connected");
    assert!(started.elapsed() < Duration::from_secs(30));
    // An unknown user neither.
    assert!(Node::open(&client(&dir, &endpoint, "mallory", "x"), "r1", "intruder").is_err());
    let _ = std::fs::remove_dir_all(&dir);
}

/// While the router is gone the authority node hears no pedal (a force-assist request lapses,
/// DESIGN §3.3); once it is back the clients reconnect by themselves.
#[test]
fn clients_reconnect_when_the_router_comes_back() {
    let dir = std::env::temp_dir().join(format!("spirit-router-restart-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let config = router_config(&dir);
    let endpoint = format!("tcp/127.0.0.1:{}", free_loopback_port().expect("port"));
    let (router, _) =
        open_router(&config, std::slice::from_ref(&endpoint), &acl(&["rr"])).expect("router");
    let authority = Node::open(
        &client(&dir, &endpoint, "authority-rr", "change-me-authority"),
        "rr",
        "authority",
    )
    .expect("a");
    let pedal = authority.latest::<v1::Pedal>(Topic::CmdPedal).expect("sub");
    let operator = Node::open(
        &client(&dir, &endpoint, "operator-rr", "change-me-operator"),
        "rr",
        "operator",
    )
    .expect("o");
    let pedal_pub = operator
        .publisher::<v1::Pedal>(Topic::CmdPedal)
        .expect("pub");
    let deliver = |stamp: i64, timeout: Duration| {
        let start = Instant::now();
        while start.elapsed() < timeout {
            let _ = pedal_pub.put(&pedal_to_wire(stamp, PedalRequest::ForceTeleop, true));
            if pedal
                .get()
                .is_some_and(|(m, _)| m.timestamp.is_some_and(|t| i64::from(t.nanos) == stamp))
            {
                return true;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        false
    };
    assert!(
        deliver(1, Duration::from_secs(10)),
        "pedal through the first router"
    );

    drop(router);
    std::thread::sleep(Duration::from_millis(500));
    assert!(!deliver(2, Duration::from_secs(2)), "no router, no pedal");

    let _router =
        open_router(&config, std::slice::from_ref(&endpoint), &acl(&["rr"])).expect("router again");
    assert!(
        deliver(3, Duration::from_secs(30)),
        "clients reconnected by themselves"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// Identities are per robot: robot r1's identity cannot publish r2's estimate, r1's operator
/// cannot press r2's pedal — while r2's own identities can (the positive control, on the same
/// router and the same subscribers).
#[test]
fn robot_a_cannot_publish_robot_bs_estimate_nor_operator_a_press_bs_pedal() {
    let dir = std::env::temp_dir().join(format!("spirit-router-acl-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let endpoint = format!("tcp/127.0.0.1:{}", free_loopback_port().expect("port"));
    let (_router, identify) = open_router(
        &router_config(&dir),
        std::slice::from_ref(&endpoint),
        &acl(&["r1", "r2"]),
    )
    .expect("router opens");
    assert_eq!(identify, Identify::Password);
    let open = |user: &str, password: &str, robot: &str, name: &str| {
        Node::open(&client(&dir, &endpoint, user, password), robot, name)
            .unwrap_or_else(|e| panic!("{user} joins: {e}"))
    };
    // r2's authority node listens to r2's estimate and pedal.
    let authority_r2 = open("authority-r2", "change-me-authority", "r2", "authority");
    let estimates = authority_r2
        .latest::<v1::Estimate>(Topic::PerceptionEstimate)
        .expect("subscribe estimate");
    let pedal = authority_r2
        .latest::<v1::Pedal>(Topic::CmdPedal)
        .expect("subscribe pedal");

    // Intruders: r1's identities, writing under r2's keys.
    let robot_r1 = open("robot-r1", "change-me-robot", "r2", "perception");
    let forged_estimate = robot_r1
        .publisher::<v1::Estimate>(Topic::PerceptionEstimate)
        .expect("declaring is local");
    let operator_r1 = open("operator-r1", "change-me-operator", "r2", "console");
    let forged_pedal = operator_r1
        .publisher::<v1::Pedal>(Topic::CmdPedal)
        .expect("declaring is local");
    for k in 0..50 {
        forged_estimate
            .put(&v1::Estimate {
                method: "forged".into(),
                ..Default::default()
            })
            .expect("put is local; the router drops it");
        forged_pedal
            .put(&pedal_to_wire(1000 + k, PedalRequest::ForceAssist, true))
            .expect("put is local; the router drops it");
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_millis(500));
    assert!(
        estimates.get().is_none(),
        "robot-r1 published r2's estimate"
    );
    assert!(pedal.get().is_none(), "operator-r1 pressed r2's pedal");

    // r2's own identities get through the same router to the same subscribers.
    let robot_r2 = open("robot-r2", "change-me-robot", "r2", "perception");
    let estimate_pub = robot_r2
        .publisher::<v1::Estimate>(Topic::PerceptionEstimate)
        .expect("publisher");
    let operator_r2 = open("operator-r2", "change-me-operator", "r2", "console");
    let pedal_pub = operator_r2
        .publisher::<v1::Pedal>(Topic::CmdPedal)
        .expect("publisher");
    let got = wait_for(Duration::from_secs(10), || {
        estimate_pub
            .put(&v1::Estimate {
                method: "own".into(),
                ..Default::default()
            })
            .expect("put");
        estimates.get()
    })
    .expect("robot-r2's estimate delivered");
    assert_eq!(got.0.method, "own");
    let got = wait_for(Duration::from_secs(10), || {
        pedal_pub
            .put(&pedal_to_wire(1, PedalRequest::ForceTeleop, true))
            .expect("put");
        pedal.get()
    })
    .expect("operator-r2's pedal delivered");
    assert_eq!(got.0.request, v1::PedalRequest::ForceTeleop as i32);
    assert_eq!(pedal.stats().rejected, 0);

    // A file with ACL rules of its own is refused: the generated list is the only one.
    let text = std::fs::read_to_string(router_config(&dir)).expect("config");
    let widened = text.replacen(
        "mode: \"router\",",
        "mode: \"router\", access_control: { enabled: true, rules: [{ id: \"all\", permission: \"allow\", messages: [\"put\"], flows: [\"ingress\"], key_exprs: [\"**\"] }] },",
        1,
    );
    let path = dir.join("widened.json5");
    std::fs::write(&path, widened).expect("write");
    let err = open_router(&path, &[], &acl(&["r1"])).expect_err("own rules refused");
    assert!(err.to_string().contains("rules of its own"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

fn write_certs(dir: &Path, certs: &Certificates) {
    for c in [&certs.ca, &certs.router].into_iter().chain(&certs.clients) {
        std::fs::write(dir.join(format!("{}.pem", c.name)), &c.cert_pem).expect("pem");
        std::fs::write(dir.join(format!("{}.key", c.name)), &c.key_pem).expect("key");
    }
}

/// The shipped router-tls.json5 with this test's certificate directory.
fn tls_router_config(dir: &Path) -> PathBuf {
    let text = std::fs::read_to_string(repo_file("config/zenoh/router-tls.json5"))
        .expect("shipped config");
    let text = text.replace("config/zenoh/tls/", &format!("{}/", dir.display()));
    let path = dir.join("router-tls.json5");
    std::fs::write(&path, text).expect("config");
    path
}

fn tls_client(endpoint: &str, ca: &Path, identity: Option<(&Path, &str)>) -> NetArgs {
    NetArgs {
        mode: Some(ZenohMode::Client),
        connect: vec![endpoint.to_string()],
        no_multicast_scouting: true,
        tls: TlsArgs {
            tls_ca: Some(ca.to_path_buf()),
            tls_cert: identity.map(|(dir, name)| dir.join(format!("{name}.pem"))),
            tls_key: identity.map(|(dir, name)| dir.join(format!("{name}.key"))),
        },
        ..NetArgs::default()
    }
}

#[test]
fn a_supervisor_over_mtls_sees_the_state_and_clients_without_a_valid_certificate_are_refused() {
    let dir = std::env::temp_dir().join(format!("spirit-router-tls-{}", std::process::id()));
    let other = dir.join("other-ca");
    std::fs::create_dir_all(&other).expect("dirs");
    let acl = AccessControl::for_robots(&["r1".to_string()], &[]).expect("acl");
    let users: Vec<String> = acl.identities().iter().map(|i| i.user.clone()).collect();
    let hosts = ["localhost".to_string(), "127.0.0.1".to_string()];
    write_certs(&dir, &Certificates::issue(&hosts, &users).expect("certs"));
    // Another deployment's certificates: same names, another CA.
    write_certs(&other, &Certificates::issue(&hosts, &users).expect("certs"));

    let port = free_loopback_port().expect("port");
    let endpoint = format!("tls/127.0.0.1:{port}");
    let (_router, identify) = open_router(
        &tls_router_config(&dir),
        std::slice::from_ref(&endpoint),
        &acl,
    )
    .expect("TLS router opens");
    assert_eq!(
        identify,
        Identify::Certificate,
        "mTLS config: identities by certificate"
    );
    let ca = dir.join("ca.pem");

    let authority = Node::open(
        &tls_client(&endpoint, &ca, Some((&dir, "authority-r1"))),
        "r1",
        "authority",
    )
    .expect("authority joins over mTLS");
    let state_pub = authority
        .publisher::<v1::AuthorityState>(Topic::AuthorityState)
        .expect("publisher");
    let pedal = authority
        .latest::<v1::Pedal>(Topic::CmdPedal)
        .expect("subscribe pedal");
    let supervisor = Node::open(
        &tls_client(&endpoint, &ca, Some((&dir, "supervisor"))),
        "r1",
        "console",
    )
    .expect("supervisor joins over mTLS");
    let watched = supervisor
        .latest::<v1::AuthorityState>(Topic::AuthorityState)
        .expect("subscribe state");
    let seen = wait_for(Duration::from_secs(10), || {
        state_pub
            .put(&v1::AuthorityState {
                alpha: 0.5,
                ..Default::default()
            })
            .expect("put");
        watched.get()
    });
    assert!(
        seen.is_some(),
        "the supervisor receives authority/state over TLS"
    );

    // The ACL knows the supervisor by its certificate: its pedal never arrives.
    let supervisor_pedal = supervisor
        .publisher::<v1::Pedal>(Topic::CmdPedal)
        .expect("declaring is local");
    for k in 0..30 {
        supervisor_pedal
            .put(&pedal_to_wire(k, PedalRequest::ForceAssist, true))
            .expect("put is local");
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_millis(300));
    assert!(pedal.get().is_none(), "the supervisor's pedal got through");
    let operator = Node::open(
        &tls_client(&endpoint, &ca, Some((&dir, "operator-r1"))),
        "r1",
        "console",
    )
    .expect("operator joins over mTLS");
    let operator_pedal = operator
        .publisher::<v1::Pedal>(Topic::CmdPedal)
        .expect("publisher");
    let got = wait_for(Duration::from_secs(10), || {
        operator_pedal
            .put(&pedal_to_wire(1, PedalRequest::ForceTeleop, true))
            .expect("put");
        pedal.get()
    });
    assert!(got.is_some(), "operator-r1's pedal is delivered");

    // Refused: no client certificate, a certificate of another CA, plain TCP on the TLS port.
    assert!(
        Node::open(&tls_client(&endpoint, &ca, None), "r1", "anonymous").is_err(),
        "a client without a certificate joined"
    );
    assert!(
        Node::open(
            &tls_client(&endpoint, &ca, Some((&other, "supervisor"))),
            "r1",
            "impostor"
        )
        .is_err(),
        "a certificate from another CA was accepted"
    );
    let plain = NetArgs {
        mode: Some(ZenohMode::Client),
        connect: vec![format!("tcp/127.0.0.1:{port}")],
        no_multicast_scouting: true,
        ..NetArgs::default()
    };
    assert!(
        Node::open(&plain, "r1", "plain").is_err(),
        "a plain TCP client joined a TLS-only router"
    );
    // A wrong path is named before zenoh is asked.
    let missing = tls_client(&endpoint, &dir.join("nope.pem"), None);
    let err = missing.to_config().expect_err("missing CA file");
    assert!(err.to_string().contains("--tls-ca"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}
