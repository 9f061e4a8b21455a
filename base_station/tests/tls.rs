//! zenoh's transport security on loopback: the team over mutual TLS with
//! the mission's access rules (`rule-station certs`, `--tls-*`), a car of
//! another certificate authority kept off the network, a car showing
//! another car's certificate kept from speaking as itself, and the access
//! rules themselves: what a node with a valid certificate may not say
//! never arrives. Every process is bounded (`--once`, timeouts, `--wait`)
//! and killed when its test ends.

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Duration;

use sim_hal::net::{AccessRules, Endpoints, Security, Tls};
use zenoh::Wait;

mod common;

use common::{Dir, Proc, Procs, free_port, scratch_example};

const STATION: &str = env!("CARGO_BIN_EXE_rule-station");
const CAR: &str = env!("CARGO_BIN_EXE_rule-car");

/// The paper's example with a station key pair, the robots enrolled, and
/// the team's certificates in tls/ (and, in other/, those of another authority).
fn example(tag: &str) -> Dir {
    let p = scratch_example("tls", "rule_city", tag);
    for args in [
        &["keygen"][..],
        &["enroll", "mission.toml"],
        &["certs", "mission.toml"],
        &["certs", "mission.toml", "--out", "other"],
    ] {
        let o = Command::new(STATION).current_dir(&p).args(args).output().unwrap();
        assert!(o.status.success(), "{args:?}: {}", String::from_utf8_lossy(&o.stderr));
    }
    Dir(p)
}

fn tls_flags(ca: &str, cert: &str) -> Vec<String> {
    ["--tls-ca", ca, "--tls-cert", &format!("{cert}.pem"), "--tls-key", &format!("{cert}.key")]
        .iter()
        .map(|s| (*s).to_owned())
        .collect()
}

/// `rule-car --name NAME` over TLS with certificate `cert` (a path
/// without its extension) of authority `ca`.
fn car(dir: &Path, name: &str, port: u16, ca: &str, cert: &str) -> Proc {
    car_with(dir, name, port, ca, cert, &[])
}

fn car_with(dir: &Path, name: &str, port: u16, ca: &str, cert: &str, more: &[&str]) -> Proc {
    Proc::spawn(
        Command::new(CAR)
            .current_dir(dir)
            .args(["--name", name, "--mission", "mission.toml", "--once", "--tick-ms", "2"])
            .args(["--connect", &format!("tls/127.0.0.1:{port}")])
            .args(["--idle-timeout", "60", "--run-timeout", "90"])
            .args(tls_flags(ca, cert))
            .args(more)
            .stdout(Stdio::null()),
    )
}

fn deploy(dir: &Path, port: u16, wait: &str) -> std::process::Output {
    Command::new(STATION)
        .current_dir(dir)
        .args(["deploy", "task.re", "--json", "--timeout", "90", "--time-scale", "20"])
        .args(["--wait", wait, "--listen", &format!("tls/127.0.0.1:{port}")])
        .args(tls_flags("tls/ca.pem", "tls/station"))
        .output()
        .unwrap()
}

#[test]
fn the_team_deploys_over_mutual_tls_with_the_access_rules() {
    let dir = example("team");
    let port = free_port();
    let mut procs = Procs::default();
    for n in ["C1", "C2"] {
        procs.0.push(car(&dir.0, n, port, "tls/ca.pem", &format!("tls/{n}")));
    }
    let out = deploy(&dir.0, port, "20");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let v: serde_json::Value = serde_json::from_str(stdout.lines().last().unwrap_or_default())
        .unwrap_or_else(|e| panic!("{e}: {stdout}\n{}", String::from_utf8_lossy(&out.stderr)));
    assert_eq!(v["verdict"], "satisfied", "{v}\n{}", String::from_utf8_lossy(&out.stderr));
    for c in procs.0.drain(..) {
        let (status, err) = c.output();
        assert!(status.success(), "{err}");
    }
}

#[test]
fn a_car_of_another_authority_or_with_another_car_s_certificate_is_not_on_the_network() {
    let dir = example("strangers");
    let port = free_port();
    let mut procs = Procs::default();
    // C1 is genuine; a car calling itself C2 shows a certificate of
    // another authority: the TLS handshake fails, it never joins.
    procs.0.push(car(&dir.0, "C1", port, "tls/ca.pem", "tls/C1"));
    procs.0.push(car(&dir.0, "C2", port, "other/ca.pem", "other/C2"));
    let out = deploy(&dir.0, port, "4");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("car C2 is not on the network"), "{err}");
    assert!(!err.contains("car C1 is not"), "{err}");
    // A car of the team's authority that shows C1's certificate while
    // running as C2: the access rules keep it from declaring C2's
    // liveliness and table, so for the station there is no C2.
    procs.0.remove(1).kill();
    procs.0.push(car(&dir.0, "C2", port, "tls/ca.pem", "tls/C1"));
    let port2 = port; // the same station endpoint, a new station run
    let out = deploy(&dir.0, port2, "4");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("car C2 is not on the network"), "{err}");
}

fn tls(dir: &Path, node: &str) -> Tls {
    Tls {
        ca: dir.join("tls/ca.pem"),
        cert: dir.join(format!("tls/{node}.pem")),
        key: dir.join(format!("tls/{node}.key")),
    }
}

/// What the station's node receives first when a node with C2's
/// certificate puts, in order, on keys it may not use and then on its
/// own status key, with or without the access rules on the station's side.
fn first_heard(with_rules: bool) -> String {
    let dir = example(if with_rules { "rules" } else { "norules" });
    let port = free_port();
    let rules =
        AccessRules { root: "rule/rule-city".into(), robots: vec!["C1".into(), "C2".into()] };
    let station = sim_hal::net::open(&Endpoints {
        connect: vec![],
        listen: vec![format!("tls/127.0.0.1:{port}")],
        security: Some(Security {
            tls: tls(&dir.0, "station"),
            rules: with_rules.then(|| rules.clone()),
        }),
    })
    .unwrap();
    let heard = station.declare_subscriber("rule/rule-city/**").wait().unwrap();
    let c2 = sim_hal::net::open(&Endpoints::car(
        vec![format!("tls/127.0.0.1:{port}")],
        vec![],
        Some(Security { tls: tls(&dir.0, "C2"), rules: Some(rules) }),
    ))
    .unwrap();
    let own = c2.declare_publisher("rule/rule-city/car/C2/status").wait().unwrap();
    // Once the station's subscriber is known here, everything put below
    // travels the one link, in order.
    let t0 = std::time::Instant::now();
    while !own.matching_status().wait().unwrap().matching() {
        assert!(t0.elapsed() < Duration::from_secs(20), "the two nodes never met");
        std::thread::yield_now();
    }
    // The forgeries, then its own; again, until something arrives (a
    // frame put while zenoh was still settling the link was seen lost).
    let forged = [
        "rule/rule-city/control",
        "rule/rule-city/light/I1",
        "rule/rule-city/car/C1/status",
        "rule/rule-city/car/C1/events",
    ];
    let t0 = std::time::Instant::now();
    loop {
        for key in forged {
            c2.put(key, b"forged".to_vec()).wait().unwrap();
        }
        own.put(b"mine".to_vec()).wait().unwrap();
        if let Ok(Some(first)) = heard.recv_timeout(Duration::from_millis(500)) {
            return first.key_expr().as_str().to_owned();
        }
        assert!(t0.elapsed() < Duration::from_secs(20), "nothing arrived in 20 s");
    }
}

#[test]
fn the_access_rules_keep_a_car_to_its_own_keys() {
    assert_eq!(first_heard(true), "rule/rule-city/car/C2/status");
    // The same without the rules: the first forgery arrives first (the
    // test can tell the two apart).
    assert_eq!(first_heard(false), "rule/rule-city/control");
}

#[test]
fn tls_flags_and_endpoints_are_checked_before_anything_is_done() {
    let dir = example("flags");
    let run =
        |args: &[&str]| Command::new(STATION).current_dir(&dir.0).args(args).output().unwrap();
    // A TCP endpoint with TLS on; a TLS endpoint without certificates; a
    // missing certificate file; half the flags.
    let tls = tls_flags("tls/ca.pem", "tls/station");
    let tls: Vec<&str> = tls.iter().map(String::as_str).collect();
    let cases: [(Vec<&str>, &str); 4] = [
        ([&["monitor", "out", "--listen", "tcp/127.0.0.1:1"][..], &tls].concat(), "is not TLS"),
        (vec!["monitor", "out", "--listen", "tls/127.0.0.1:1"], "--tls-ca"),
        (
            vec![
                "monitor",
                "out",
                "--tls-ca",
                "nope.pem",
                "--tls-cert",
                "tls/station.pem",
                "--tls-key",
                "tls/station.key",
            ],
            "nope.pem: no such file",
        ),
        (vec!["monitor", "out", "--tls-ca", "tls/ca.pem"], "--tls-cert"),
    ];
    let o = run(&["compile", "task.re"]);
    assert!(o.status.success());
    for (args, said) in cases {
        let o = run(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(said), "{args:?}: {err}");
    }
    // TLS files that are not what their flag says, cut short, or open to
    // others: exit 2 naming the flag, before zenoh reads them; and key
    // files of the wrong kind.
    let key = std::fs::read_to_string(dir.0.join("tls/station.key")).unwrap();
    let cut = &key[..key.len() / 2];
    std::fs::write(dir.0.join("cut.key"), cut).unwrap();
    let wrong_end = key.replace("END PRIVATE KEY", "END CERTIFICATE");
    std::fs::write(dir.0.join("wrong.key"), wrong_end).unwrap();
    std::fs::write(dir.0.join("open.key"), &key).unwrap();
    use std::os::unix::fs::PermissionsExt;
    for f in ["cut.key", "wrong.key"] {
        std::fs::set_permissions(dir.0.join(f), std::fs::Permissions::from_mode(0o600)).unwrap();
    }
    std::fs::set_permissions(dir.0.join("open.key"), std::fs::Permissions::from_mode(0o644))
        .unwrap();
    let tls_key = |k: &str| {
        vec![
            "monitor".to_owned(),
            "out".into(),
            "--tls-ca".into(),
            "tls/ca.pem".into(),
            "--tls-cert".into(),
            "tls/station.pem".into(),
            "--tls-key".into(),
            k.into(),
        ]
    };
    for (args, said) in [
        (tls_key("cut.key"), "--tls-key: the PRIVATE KEY has no `-----END PRIVATE KEY-----`"),
        (tls_key("wrong.key"), "--tls-key: the PRIVATE KEY has no `-----END PRIVATE KEY-----`"),
        (
            tls_key("tls/station.pem"),
            "--tls-key: expects a PEM PRIVATE KEY, this file holds a CERTIFICATE",
        ),
        (tls_key("open.key"), "--tls-key: this secret key may be read by others (mode 0644)"),
        (
            vec!["monitor".into(), "out".into(), "--key".into(), "station.pub".into()],
            "--key expects the station's secret key",
        ),
        (
            vec!["monitor".into(), "out".into(), "--robots".into(), "station.pub".into()],
            "--robots expects the enrolled robots' keys",
        ),
    ] {
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let o = run(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(said), "{args:?}: {err}");
    }
    // The authority's key is not among the nodes' files: kept only where
    // --ca-key says, outside --out.
    assert!(!dir.0.join("tls/ca.key").exists(), "the CA's key is in the nodes' folder");
    let o = run(&["certs", "mission.toml", "--out", "kept", "--ca-key", "kept/ca.key"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--ca-key"), "{o:?}");
    let o = run(&["certs", "mission.toml", "--out", "kept", "--ca-key", "authority/ca.key"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let mode = std::fs::metadata(dir.0.join("authority/ca.key")).unwrap().permissions().mode();
    assert_eq!(mode & 0o777, 0o600);
    assert!(!dir.0.join("kept/ca.key").exists());
    // certs refuses to overwrite, and a robot named like a node of its own.
    let o = run(&["certs", "mission.toml"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("already here"));
    let m = std::fs::read_to_string(dir.0.join("mission.toml")).unwrap();
    std::fs::write(dir.0.join("bad.toml"), m.replace("\"C2\"", "\"station\"")).unwrap();
    let o = run(&["certs", "bad.toml", "--out", "bad"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("robot `station`"), "{err}");
}

#[test]
fn a_router_from_the_generated_zenohd_configuration_carries_the_team() {
    // The configuration `certs` writes for zenohd, with its listen port
    // changed, loaded by zenoh itself and run as the router between the
    // station and the cars, all over mutual TLS with the access rules.
    let dir = example("router");
    let port = free_port();
    let text = std::fs::read_to_string(dir.0.join("tls/zenohd.json5")).unwrap();
    assert!(text.contains("tls/127.0.0.1:7447") && text.contains("access_control"), "{text}");
    // Its paths are relative to the directory `certs` ran in.
    let abs = dir.0.join("tls");
    let text = text
        .replace("tls/127.0.0.1:7447", &format!("tls/127.0.0.1:{port}"))
        .replace("\"tls/ca.pem", &format!("\"{}/ca.pem", abs.display()))
        .replace("\"tls/router.", &format!("\"{}/router.", abs.display()));
    let file = dir.0.join("tls/zenohd-test.json5");
    std::fs::write(&file, text).unwrap();
    let _router = zenoh::open(zenoh::Config::from_file(&file).unwrap()).wait().unwrap();
    // The cars are the router's clients (`--via-router`), as at a site: as
    // peers of each other and of the station too, a TLS link between a car
    // and the station that dropped (zenoh-link-tls 1.10.2, "Links that
    // drop" in docs/deployment.md) took that car from the station's view
    // for good, the router carrying neither its token nor its frames
    // again (one CI run of 2026-12-24, under load).
    let mut procs = Procs::default();
    for n in ["C1", "C2"] {
        let cert = format!("tls/{n}");
        procs.0.push(car_with(&dir.0, n, port, "tls/ca.pem", &cert, &["--via-router"]));
    }
    let out = Command::new(STATION)
        .current_dir(&dir.0)
        .args(["deploy", "task.re", "--json", "--timeout", "90", "--time-scale", "20"])
        // Up to 60 s for the cars (it goes on as soon as they are there):
        // five TLS tests at once on two cores are slow to connect.
        .args(["--wait", "60", "--connect", &format!("tls/127.0.0.1:{port}")])
        .args(tls_flags("tls/ca.pem", "tls/station"))
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    if !stdout.contains("\"verdict\":\"satisfied\"") {
        let cars: Vec<String> = procs.0.drain(..).map(|p| p.kill_for_log()).collect();
        panic!(
            "{stdout}\n{}\nthe cars said:\n{}",
            String::from_utf8_lossy(&out.stderr),
            cars.join("\n---\n")
        );
    }
}
