//! The shipped router configuration on loopback: identities are authenticated, the ACL denies by
//! default, a supervisor's pedal never reaches the authority node, a wrong password cannot join;
//! a router that goes away and comes back is rejoined by its clients on their own.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use spirit_core::authority::PedalRequest;
use spirit_core::msg::convert::pedal_to_wire;
use spirit_core::msg::v1;
use spirit_core::net::{NetArgs, Node, Topic, ZenohMode, open_router};
use spirit_core::runtime::free_loopback_port;

fn repo_file(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join(rel)
}

/// The shipped router.json5 with an absolute credentials path (tests do not run from the root).
fn router_config(dir: &Path) -> PathBuf {
    let text =
        std::fs::read_to_string(repo_file("config/zenoh/router.json5")).expect("shipped config");
    let creds = repo_file("config/zenoh/credentials.txt");
    let text = text.replace("config/zenoh/credentials.txt", &creds.display().to_string());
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
    }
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
    let _router =
        open_router(&router_config(&dir), std::slice::from_ref(&endpoint)).expect("router opens");

    let authority = Node::open(
        &client(&dir, &endpoint, "authority", "change-me-authority"),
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
        &client(&dir, &endpoint, "operator", "change-me-operator"),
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
    let wrong = client(&dir, &endpoint, "operator", "not-the-password");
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
    let router = open_router(&config, std::slice::from_ref(&endpoint)).expect("router");
    let authority = Node::open(
        &client(&dir, &endpoint, "authority", "change-me-authority"),
        "rr",
        "authority",
    )
    .expect("a");
    let pedal = authority.latest::<v1::Pedal>(Topic::CmdPedal).expect("sub");
    let operator = Node::open(
        &client(&dir, &endpoint, "operator", "change-me-operator"),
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

    let _router = open_router(&config, std::slice::from_ref(&endpoint)).expect("router again");
    assert!(
        deliver(3, Duration::from_secs(30)),
        "clients reconnected by themselves"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
