//! The command-line tool: its verbs end to end, and one-line errors with a non-zero exit.
/// Runs the tool with `args` and environment `env`: exit code, stdout, stderr.
fn run_captured(exe: &str, args: &[&str]) -> std::io::Result<(i32, String, String)> {
    run_env(exe, args, &[])
}

fn run_env(
    exe: &str,
    args: &[&str],
    env: &[(&str, &str)],
) -> std::io::Result<(i32, String, String)> {
    let out = std::process::Command::new(exe)
        .args(args)
        .envs(env.iter().copied())
        .output()?;
    Ok((
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    ))
}
use serde_json::Value;

use crate::site::{self, OPERATOR, VIEWER};

const EXE: &str = env!("CARGO_BIN_EXE_fire-wsn");

#[test]
fn bad_input_is_one_line_and_a_non_zero_exit() {
    let cases: &[&[&str]] = &[
        &["db", "stats", "--db", "/nonexistent/fire.db"],
        &["server", "--listen", "127.0.0.1:0", "--db", "/tmp/x.db"],
        &[
            "client",
            "command",
            "launch",
            "--server",
            "127.0.0.1:1",
            "--plaintext",
        ],
        &[
            "client",
            "command",
            "ack",
            "x",
            "--server",
            "127.0.0.1:1",
            "--plaintext",
        ],
    ];
    // the dashboard, sites and MQTT
    let server: &[&str] = &["server", "--listen", "127.0.0.1:0", "--db", "/tmp/x.db"];
    let server = [server, &["--plaintext"]].concat();
    let gateway: &[&str] = &["gateway", "--sim", "normal"];
    let more: [(&[&str], &[&str]); 5] = [
        (gateway, &["--mqtt", "localhost"]),
        (gateway, &["--mqtt", "127.0.0.1:1883", "--site", "a/b"]),
        // no TLS in this build, or no such file
        (
            gateway,
            &[
                "--mqtt",
                "127.0.0.1:1883",
                "--mqtt-ca",
                "/nonexistent/ca.pem",
            ],
        ),
        (&server, &["--site", "no spaces"]),
        (&server, &["--http", "nowhere"]),
    ];
    let more: Vec<Vec<&str>> = more.iter().map(|(a, b)| [*a, *b].concat()).collect();
    // the secrets there, so that each case fails on what it means to test
    let env = [
        ("FIRE_WSN_GATEWAY_TOKEN", "g"),
        ("FIRE_WSN_GATEWAY_SECRET", "g"),
        ("FIRE_WSN_TOKEN", "t"),
    ];
    for args in cases.iter().copied().chain(more.iter().map(Vec::as_slice)) {
        let (code, out, err) = run_env(EXE, args, &env).unwrap();
        assert_eq!(code, 1, "{args:?}: {out} {err}");
        assert_eq!(err.trim().lines().count(), 1, "{args:?}: {err}");
        assert!(err.starts_with("fire-wsn: "), "{err}");
    }
    // usage errors: exit 2 with clap's message naming the argument
    let usage: [(&[&str], &str); 9] = [
        (&["demo", "--scenario", "volcano"], "volcano"),
        (&["demo", "--duration", "-3"], "--duration"),
        (&["gateway", "--server", "127.0.0.1:1"], "--serial"),
        (&["sim", "meteor"], "meteor"),
        (gateway, "--server"),
        (
            &[
                "gateway",
                "--sim",
                "normal",
                "--server",
                "127.0.0.1:1",
                "--mqtt",
                "127.0.0.1:1883",
            ],
            "cannot be used with",
        ),
        (&[&server[..], &["--mqtt-id", "x"]].concat(), "--mqtt"),
        (&["client", "watch", "--server", "x:1"], "--ca"),
        (&["explode"], "explode"),
    ];
    for (args, needle) in usage {
        let (code, _, err) = run_env(EXE, args, &env).unwrap();
        assert_eq!(code, 2, "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: {needle} not in {err}");
    }
    // a secret on the command line is an unknown flag, not a secret
    for (args, flag) in [
        (
            &[
                "gateway",
                "--sim",
                "normal",
                "--plaintext",
                "--server",
                "x:1",
                "--token",
                "t",
            ][..],
            "--token",
        ),
        (
            &[
                "server",
                "--listen",
                "x:1",
                "--db",
                "/tmp/x.db",
                "--plaintext",
                "--gateway-token",
                "g",
            ][..],
            "--gateway-token",
        ),
    ] {
        let (code, _, err) = run_env(EXE, args, &env).unwrap();
        assert_eq!(code, 2, "{args:?}: {err}");
        assert!(err.contains(flag), "{err}");
    }
}

#[test]
fn demo_prints_alarms_with_latency() {
    let (code, out, err) = run_captured(
        EXE,
        &[
            "demo",
            "--scenario",
            "flaming",
            "--duration",
            "100",
            "--speed",
            "50",
            "--json",
        ],
    )
    .unwrap();
    assert_eq!(code, 0, "{err}");
    let v: Value = serde_json::from_str(&out).unwrap();
    let first = &v["alarms"][0];
    assert!(first["node"].is_u64() && first["kind"].is_string());
    let l = first["latency_s"].as_f64().unwrap();
    assert!((-2.0..=10.0).contains(&l), "{l}");
    assert!(v["readings"].as_u64().unwrap() > 500);
    assert!(v["troubles"].as_array().unwrap().is_empty());
}

/// server, gateway --sim, client command and db stats as separate processes.
#[test]
fn server_gateway_client_and_db_as_processes() {
    let dir = site::scratch("tool");
    let db = dir.join("fire.db");
    let (mut server, addr) = site::spawn_server_with("127.0.0.1:0", &db, "g", &[]);
    let spool = dir.join("spool");
    let (code, out, err) = run_env(
        EXE,
        &[
            "gateway",
            "--sim",
            "normal",
            "--server",
            &addr,
            "--plaintext",
            "--speed",
            "50",
            "--duration",
            "60",
            "--json",
            "--spool",
            spool.to_str().unwrap(),
        ],
        &[("FIRE_WSN_GATEWAY_SECRET", "g")],
    )
    .unwrap();
    assert_eq!(code, 0, "{err}");
    let g: Value = serde_json::from_str(&out).unwrap();
    let produced = g["readings_produced"].as_u64().unwrap();
    assert!(produced >= 19 * 20, "{g}");
    assert_eq!(g["readings_acknowledged"].as_u64(), Some(produced));
    let alarm_on = |token: &str| {
        let args = [
            "client",
            "command",
            "alarm",
            "on",
            "--server",
            &addr,
            "--plaintext",
        ];
        run_env(EXE, &args, &[("FIRE_WSN_TOKEN", token)]).unwrap()
    };
    let (code, _, err) = alarm_on(VIEWER);
    assert_eq!(code, 1, "viewer refused");
    assert!(err.contains("cannot command"), "{err}");
    let (code, out, err) = alarm_on(OPERATOR);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("alarm on"));
    let (code, out, err) = run_captured(
        EXE,
        &["db", "stats", "--db", db.to_str().unwrap(), "--json"],
    )
    .unwrap();
    assert_eq!(code, 0, "{err}");
    let s: Value = serde_json::from_str(&out).unwrap();
    assert_eq!(s["readings"].as_u64(), Some(produced));
    assert_eq!(s["alarms"].as_u64(), Some(1), "the manual alarm");
    assert!(s["commands"].as_u64().unwrap() >= 2);
    assert_eq!(s["gateways"][0]["gateway"], "gateway", "{s}");
    assert_eq!(s["gateways"][0]["readings"].as_u64(), Some(produced), "{s}");
    server.kill().unwrap();
    server.wait().unwrap();
}

/// `server --http` with a floor plan from the configuration file: the page, a login, the plan
/// in the snapshot, and viewers refused.
#[test]
fn server_serves_the_dashboard_with_the_configured_plan() {
    use crate::browser::http;
    let dir = site::scratch("tool-http");
    let config = dir.join("fire.toml");
    std::fs::write(
        &config,
        "[[plan]]\nnode = 7\nname = \"west door\"\nx = 1.5\ny = 2.0\n",
    )
    .unwrap();
    // the first line is the TCP listener, the second the dashboard
    use std::io::BufRead;
    let mut line = String::new();
    let mut child = std::process::Command::new(EXE)
        .args(["server", "--listen", "127.0.0.1:0", "--db"])
        .arg(dir.join("fire.db"))
        .env("FIRE_WSN_GATEWAY_TOKEN", "g")
        .env("FIRE_WSN_OPERATOR_TOKEN", OPERATOR)
        .env("FIRE_WSN_VIEWER_TOKEN", VIEWER)
        .args(["--http", "127.0.0.1:0", "--plaintext", "--config"])
        .arg(&config)
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let mut rd = std::io::BufReader::new(child.stdout.take().unwrap());
    rd.read_line(&mut line).unwrap();
    line.clear();
    rd.read_line(&mut line).unwrap();
    let http_addr = line
        .trim()
        .strip_prefix("dashboard on http://")
        .and_then(|a| a.strip_suffix('/'))
        .unwrap_or_else(|| panic!("{line}"))
        .to_string();
    assert_eq!(http(&http_addr, "GET", "/", None, None).0, 200);
    let (st, v) = http(
        &http_addr,
        "POST",
        "/api/login",
        Some(&serde_json::json!({"token": VIEWER})),
        None,
    );
    assert_eq!((st, v["role"].as_str()), (200, Some("viewer")));
    let (st, snap) = http(&http_addr, "GET", "/api/snapshot", None, Some(VIEWER));
    assert_eq!(st, 200);
    let node = &snap["nodes"][0];
    assert_eq!(
        (node["node"].as_u64(), node["name"].as_str()),
        (Some(7), Some("west door"))
    );
    assert_eq!(node["pos"], serde_json::json!([1.5, 2.0]));
    assert_eq!(node["state"], "normal");
    assert!(snap["refused"].as_array().unwrap().is_empty());
    let (st, _) = http(
        &http_addr,
        "POST",
        "/api/command",
        Some(&serde_json::json!({"cmd": "alarm", "on": true})),
        Some(VIEWER),
    );
    assert_eq!(st, 403);
    let (st, snap) = http(&http_addr, "GET", "/api/snapshot", None, Some(OPERATOR));
    assert_eq!(st, 200);
    assert_eq!(snap["refused"].as_array().unwrap().len(), 1, "{snap}");
    let (st, _) = http(
        &http_addr,
        "GET",
        "/api/snapshot?site=elsewhere",
        None,
        Some(OPERATOR),
    );
    assert_eq!(st, 404);
    child.kill().unwrap();
    child.wait().unwrap();
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn server_check_validates_without_opening_the_database_or_a_socket() {
    let dir = std::env::temp_dir().join(format!("fire-wsn-check-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let db = dir.join("fire.db");
    let db = db.to_str().unwrap();
    let env = [
        ("FIRE_WSN_GATEWAY_TOKEN", "gateway-token"),
        ("FIRE_WSN_OPERATOR_TOKEN", OPERATOR),
    ];
    // a port that is taken: --check must not try to bind it
    let taken = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let listen = taken.local_addr().unwrap().to_string();
    let base = [
        "server",
        "--check",
        "--plaintext",
        "--listen",
        &listen,
        "--db",
        db,
    ];
    let (code, out, err) = run_env(EXE, &base, &env).unwrap();
    assert_eq!(code, 0, "{out} {err}");
    assert!(out.contains("configuration valid: site "), "{out}");
    assert!(
        !std::path::Path::new(db).exists(),
        "--check created the database"
    );
    // each a typed error on one line, exit 1
    for (extra, want) in [
        (&["--site", "no spaces"][..], "site name `no spaces`"),
        (&["--sites", "a,a b"][..], "site name `a b`"),
    ] {
        let args = [&base[..], extra].concat();
        let (code, out, err) = run_env(EXE, &args, &env).unwrap();
        assert_eq!(code, 1, "{args:?}: {out} {err}");
        assert!(
            err.contains(want) && err.trim().lines().count() == 1,
            "{err}"
        );
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

/// `sim --coordinator xbee|znp` with no host writes what the module would put on the line:
/// every frame well formed (the XBee and ZNP decoders find no error), each a node's report
/// (XBee Receive Packet, ZNP `AF_INCOMING_MSG`) whose record names its radio sender, every
/// node heard.
#[test]
fn sim_writes_each_coordinators_frames_to_stdout() {
    use fire_wsn::frame::Frame;
    use fire_wsn::radio::WireDecoder;
    use fire_wsn::radio::{xbee, znp};
    let nodes = fire_wsn::sim::Building::monastery().nodes.len();
    for kind in ["xbee", "znp"] {
        let out = std::process::Command::new(EXE)
            .args([
                "sim",
                "normal",
                "--coordinator",
                kind,
                "--speed",
                "20",
                "--duration",
                "6",
            ])
            .stdin(std::process::Stdio::null())
            .output()
            .unwrap();
        assert!(out.status.success(), "{kind}");
        let reports: Vec<(u16, Vec<u8>)> = match kind {
            "xbee" => xbee::Decoder::default()
                .feed(&out.stdout)
                .into_iter()
                .map(|r| match r.unwrap() {
                    xbee::Api::ReceivePacket { src16, data, .. } => (src16, data),
                    other => panic!("{other:?}"),
                })
                .collect(),
            _ => znp::Decoder::default()
                .feed(&out.stdout)
                .into_iter()
                .map(|r| match r.unwrap() {
                    znp::Mt::AfIncomingMsg { src, data, .. } => (src, data),
                    other => panic!("{other:?}"),
                })
                .collect(),
        };
        let mut heard = std::collections::BTreeSet::new();
        for (src, payload) in &reports {
            let f = Frame::parse_body(payload).unwrap();
            assert_eq!(f.records().len(), 1, "{kind}: {f:?}");
            assert_eq!(f.records()[0].node, *src, "{kind}");
            heard.insert(*src);
        }
        println!(
            "{kind}: {} reports, {} bytes",
            reports.len(),
            out.stdout.len()
        );
        assert_eq!(heard.len(), nodes, "{kind}");
    }
}

/// `gateway --serial DEV --coordinator K` as a process on a pseudo-terminal, the simulated
/// coordinator on its other end: the readings reach the server.
#[cfg(feature = "serial")]
#[test]
fn the_gateway_process_reads_a_coordinator_on_a_pseudo_terminal() {
    use fire_wsn::clock::Clock;
    use fire_wsn::radio::CoordinatorKind;
    use fire_wsn::radio::emulate::SimOptions;
    use fire_wsn::sim::{Building, Coordinator, Environment, Radio, Scenario, ScenarioKind};
    use serialport::{SerialPort, TTYPort};
    for kind in CoordinatorKind::ALL {
        let dir = site::scratch(&format!("tool-pty-{kind}"));
        let db = dir.join("fire.db");
        let (mut server, addr) = site::spawn_server_with("127.0.0.1:0", &db, "g", &[]);
        let (master, slave) = TTYPort::pair().unwrap();
        let path = slave.name().unwrap();
        let rt = site::rt();
        let clock = Clock::simulated(50.0);
        let _in_runtime = rt.enter();
        let line = fire_wsn::gateway::serial_stream(Box::new(master), "pty master").unwrap();
        let b = Building::monastery();
        let s = Scenario::new(ScenarioKind::Normal, &b);
        let coord = Coordinator::new(Environment::new(b, s), Radio::default());
        let opts = SimOptions {
            report_s: 2.0,
            ..SimOptions::default()
        };
        let sim = rt.spawn(fire_wsn::radio::emulate::serve(
            kind, coord, clock, line, opts,
        ));
        let spool = dir.join("spool");
        // the gateway's clock is real time here (polls every 2 s: at 0, 2 and 4 s)
        let (code, out, err) = run_env(
            EXE,
            &[
                "gateway",
                "--serial",
                &path,
                "--coordinator",
                kind.name(),
                "--server",
                &addr,
                "--plaintext",
                "--duration",
                "5",
                "--json",
                "--spool",
                spool.to_str().unwrap(),
            ],
            &[("FIRE_WSN_GATEWAY_SECRET", "g")],
        )
        .unwrap();
        assert_eq!(code, 0, "{kind}: {err}");
        let g: Value = serde_json::from_str(&out).unwrap();
        println!("{kind}: {g}");
        let nodes = Building::monastery().nodes.len() as u64;
        assert!(
            g["readings_acknowledged"].as_u64().unwrap() >= 2 * nodes,
            "{kind}: {g}"
        );
        assert_eq!(g["frame_errors"].as_u64(), Some(0), "{kind}: {g}");
        drop(slave);
        sim.abort();
        server.kill().unwrap();
        server.wait().unwrap();
    }
}
