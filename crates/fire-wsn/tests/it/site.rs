//! A simulated site for the tests: server, gateway and coordinator on loopback, one clock.
use std::path::PathBuf;
use std::time::Duration;

use fire_wsn::clock::Clock;
use fire_wsn::detect::EngineConfig;
use fire_wsn::gateway::{Gateway, GatewayConfig, GatewayStats};
use fire_wsn::server::{Server, ServerConfig, Tokens};
use fire_wsn::sim::{Building, Coordinator, Environment, Radio, Scenario, ScenarioKind};

pub const GATEWAY: &str = "gw-token";
pub const OPERATOR: &str = "op-token";
pub const VIEWER: &str = "view-token";

pub fn tokens() -> Tokens {
    Tokens {
        gateway: Some(GATEWAY.into()),
        operator: Some(OPERATOR.into()),
        viewer: Some(VIEWER.into()),
    }
}

/// The tests' runtime: two workers, as the machine has two cores.
pub fn rt() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap()
}

/// A fresh directory under the system's temporary directory.
pub fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("fire-wsn-it-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

pub fn engine_for(b: &Building) -> EngineConfig {
    let mut e = EngineConfig::default();
    e.mural_nodes.extend(b.mural_nodes());
    e
}

/// The tests' server for the default building: plain TCP on a free port, the database in
/// `dir`, the tests' tokens, the building's mural nodes.
pub fn server_config(dir: &std::path::Path, clock: Clock) -> ServerConfig {
    ServerConfig {
        engine: engine_for(&Building::monastery()),
        clock,
        plaintext: true,
        ..ServerConfig::new("127.0.0.1:0", dir.join("fire.db"), tokens())
    }
}

pub struct Site {
    pub server: Server,
    pub gateway: Gateway,
    pub sim: tokio::task::JoinHandle<std::io::Result<Coordinator>>,
    pub dir: PathBuf,
}

impl Site {
    pub async fn start(name: &str, kind: ScenarioKind, speed: f64) -> Site {
        Self::start_with(name, kind, speed, |_| {}).await
    }

    /// [`Site::start`] with the server's configuration changed by `server`.
    pub async fn start_with(
        name: &str,
        kind: ScenarioKind,
        speed: f64,
        server: impl FnOnce(&mut ServerConfig),
    ) -> Site {
        let dir = scratch(name);
        let b = Building::monastery();
        let scenario = Scenario::new(kind, &b);
        let clock = Clock::simulated(speed);
        let mut cfg = server_config(&dir, clock);
        server(&mut cfg);
        let server = Server::start(cfg).await.unwrap();
        let (ours, theirs) = tokio::io::duplex(1 << 16);
        let coord = Coordinator::new(Environment::new(b, scenario), Radio::default());
        let sim = tokio::spawn(fire_wsn::sim::serve(coord, clock, theirs, 0));
        let gateway = Gateway::start(
            GatewayConfig {
                name: "site".into(),
                clock,
                plaintext: true,
                ..GatewayConfig::new(server.local_addr().to_string(), GATEWAY, dir.join("spool"))
            },
            ours,
        )
        .unwrap();
        Site {
            server,
            gateway,
            sim,
            dir,
        }
    }

    pub fn addr(&self) -> String {
        self.server.local_addr().to_string()
    }

    /// Stops everything; the gateway's counters and the coordinator (its nodes' state).
    pub async fn stop(self) -> (GatewayStats, Coordinator, PathBuf) {
        let st = self.gateway.stop(Duration::from_secs(10)).await;
        let coord = self.sim.await.unwrap().unwrap();
        self.server.shutdown().await.unwrap();
        (st, coord, self.dir)
    }
}

/// Starts `fire-wsn server` as a process on `listen` with the gateway token `gateway` (the
/// tests' operator and viewer tokens too, all from the environment) and `more` flags; the
/// child and the address it printed.
pub fn spawn_server_with(
    listen: &str,
    db: &std::path::Path,
    gateway: &str,
    more: &[&str],
) -> (std::process::Child, String) {
    use std::io::BufRead;
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_fire-wsn"))
        .args(["server", "--listen", listen, "--db"])
        .arg(db)
        .arg("--plaintext")
        .env("FIRE_WSN_GATEWAY_TOKEN", gateway)
        .env("FIRE_WSN_OPERATOR_TOKEN", OPERATOR)
        .env("FIRE_WSN_VIEWER_TOKEN", VIEWER)
        .args(more)
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let mut line = String::new();
    std::io::BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    let addr = line.trim().rsplit(' ').next().unwrap().to_string();
    (child, addr)
}

/// [`spawn_server_with`] with the tests' gateway token.
pub fn spawn_server(
    listen: &str,
    db: &std::path::Path,
    more: &[&str],
) -> (std::process::Child, String) {
    spawn_server_with(listen, db, GATEWAY, more)
}

/// Polls `f` every 20 ms for up to `secs` real seconds; whether it became true.
pub async fn wait_for<F: Fn() -> bool>(f: F, secs: f64) -> bool {
    let until = tokio::time::Instant::now() + Duration::from_secs_f64(secs);
    while tokio::time::Instant::now() < until {
        if f() {
            return true;
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    f()
}

/// A CA and a server certificate for 127.0.0.1 and localhost (openssl), in `dir`: (CA,
/// certificate, key).
pub fn certificates(dir: &std::path::Path, name: &str) -> [std::path::PathBuf; 3] {
    let run = |args: &[&str]| {
        let out = std::process::Command::new("openssl")
            .args(args)
            .current_dir(dir)
            .output()
            .expect("openssl");
        assert!(
            out.status.success(),
            "openssl {args:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    };
    let (ca, ca_key) = (format!("{name}-ca.crt"), format!("{name}-ca.key"));
    let subj = format!("/CN=fire-wsn test CA {name}");
    run(&[
        "req", "-x509", "-newkey", "rsa:2048", "-nodes", "-keyout", &ca_key, "-out", &ca, "-days",
        "2", "-subj", &subj,
    ]);
    run(&[
        "req",
        "-newkey",
        "rsa:2048",
        "-nodes",
        "-keyout",
        "broker.key",
        "-out",
        "broker.csr",
        "-subj",
        "/CN=127.0.0.1",
    ]);
    std::fs::write(
        dir.join("ext.cnf"),
        "subjectAltName=IP:127.0.0.1,DNS:localhost\nbasicConstraints=CA:FALSE\nextendedKeyUsage=serverAuth\n",
    )
    .unwrap();
    run(&[
        "x509",
        "-req",
        "-in",
        "broker.csr",
        "-CA",
        &ca,
        "-CAkey",
        &ca_key,
        "-CAcreateserial",
        "-out",
        "broker.crt",
        "-days",
        "2",
        "-extfile",
        "ext.cnf",
    ]);
    [dir.join(ca), dir.join("broker.crt"), dir.join("broker.key")]
}
