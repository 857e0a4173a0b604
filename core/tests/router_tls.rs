//! The shipped TLS router configuration on loopback with certificates from `net::certs`
//! (issue #15, item 15): a supervisor console over `tls/…` with its client certificate receives
//! the authority state; identities are the certificates' common names, so the ACL still keeps
//! the supervisor off the pedal; a client without a certificate, one whose certificate another
//! CA signed, and a plain TCP client are all refused.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use spirit_core::authority::PedalRequest;
use spirit_core::msg::convert::pedal_to_wire;
use spirit_core::msg::v1;
use spirit_core::net::{
    AccessControl, Certificates, Identify, NetArgs, Node, TlsArgs, Topic, ZenohMode, open_router,
};
use spirit_core::runtime::free_loopback_port;

fn write_certs(dir: &Path, certs: &Certificates) {
    for c in [&certs.ca, &certs.router].into_iter().chain(&certs.clients) {
        std::fs::write(dir.join(format!("{}.pem", c.name)), &c.cert_pem).expect("pem");
        std::fs::write(dir.join(format!("{}.key", c.name)), &c.key_pem).expect("key");
    }
}

/// The shipped router-tls.json5 with this test's certificate directory.
fn router_config(dir: &Path) -> PathBuf {
    let shipped = Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/zenoh/router-tls.json5");
    let text = std::fs::read_to_string(shipped).expect("shipped config");
    let text = text.replace("config/zenoh/tls/", &format!("{}/", dir.display()));
    let path = dir.join("router-tls.json5");
    std::fs::write(&path, text).expect("config");
    path
}

fn client(endpoint: &str, ca: &Path, identity: Option<(&Path, &str)>) -> NetArgs {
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
    let (_router, identify) =
        open_router(&router_config(&dir), std::slice::from_ref(&endpoint), &acl)
            .expect("TLS router opens");
    assert_eq!(
        identify,
        Identify::Certificate,
        "mTLS config: identities by certificate"
    );
    let ca = dir.join("ca.pem");

    let authority = Node::open(
        &client(&endpoint, &ca, Some((&dir, "authority-r1"))),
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
        &client(&endpoint, &ca, Some((&dir, "supervisor"))),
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
        &client(&endpoint, &ca, Some((&dir, "operator-r1"))),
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
        Node::open(&client(&endpoint, &ca, None), "r1", "anonymous").is_err(),
        "a client without a certificate joined"
    );
    assert!(
        Node::open(
            &client(&endpoint, &ca, Some((&other, "supervisor"))),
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
    let missing = client(&endpoint, &dir.join("nope.pem"), None);
    let err = missing.to_config().expect_err("missing CA file");
    assert!(err.to_string().contains("--tls-ca"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}
