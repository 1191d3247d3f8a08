//! `fire-wsn`: server, gateway, simulator, clients, database statistics and a one-command demo.
//!
//! ```text
//! fire-wsn server --listen ADDR --db FILE (--tls-cert F --tls-key F | --plaintext) [--config FILE] [--http ADDR] [--site NAME] [--sites A,B,..] [--mqtt HOST:PORT [--mqtt-id ID] [--mqtt-user U] [--mqtt-ca FILE]]
//! fire-wsn gateway (--serial DEV [--baud B] | --sim SCENARIO) (--server ADDR | --mqtt HOST:PORT [--site S] [--mqtt-user U] [--mqtt-ca FILE]) [--name N]
//!                  [--mural-nodes A,B,..] [--ca FILE | --plaintext] [--spool DIR] [--speed X] [--duration S] [--poll S] [--json]
//! fire-wsn sim SCENARIO [--speed X] [--serial DEV [--baud B]]
//! fire-wsn client watch --server ADDR [--user U] (--ca FILE | --plaintext) [--json]
//! fire-wsn client command (alarm on|off | ack ID | silence ID | reset ID | extinguish water|powder NODE) --server ADDR [--user U] (--ca FILE | --plaintext)
//! fire-wsn db stats --db FILE [--json]
//! fire-wsn hash-password   (a password on stdin → its Argon2id PHC string)
//! fire-wsn demo [--scenario NAME] [--duration S] [--speed X] [--http ADDR] [--json]
//! ```
//! Secrets never go on the command line (other users see it in `ps`): the server's role tokens
//! come from its config file or `FIRE_WSN_GATEWAY_TOKEN`, `FIRE_WSN_OPERATOR_TOKEN`,
//! `FIRE_WSN_VIEWER_TOKEN`; a gateway's secret from `FIRE_WSN_GATEWAY_SECRET`; a client's
//! password from `FIRE_WSN_PASSWORD` (with `--user`), else its token from `FIRE_WSN_TOKEN`;
//! MQTT passwords from `FIRE_WSN_MQTT_PASSWORD`. Logs go to stderr, their level from `RUST_LOG` (default `warn`).
//! Bad input: one line on stderr, exit 1.
use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use core_math::cli::{self, Args};
use fire_wsn::client::Client;
use fire_wsn::clock::Clock;
use fire_wsn::demo::{self, DemoOptions};
use fire_wsn::frame::Agent;
use fire_wsn::gateway::{Gateway, GatewayConfig};
use fire_wsn::mqtt::MqttConfig;
use fire_wsn::proto::{Command, Down, Up};
use fire_wsn::server::{FileConfig, Server, ServerConfig};
use fire_wsn::sim::{Building, Coordinator, Environment, Radio, Scenario, ScenarioKind};
use fire_wsn::store::Store;

const USAGE: &str = "usage: fire-wsn server --listen ADDR --db FILE (--tls-cert F --tls-key F | --plaintext) [--config FILE] [--http ADDR] [--site NAME] [--sites A,B,..] [--mqtt HOST:PORT [--mqtt-id ID] [--mqtt-user U] [--mqtt-ca FILE]]
       fire-wsn gateway (--serial DEV [--baud B] | --sim SCENARIO) (--server ADDR | --mqtt HOST:PORT [--site S] [--mqtt-user U] [--mqtt-ca FILE]) [--name N] [--mural-nodes A,B,..] [--ca FILE | --plaintext] [--spool DIR] [--speed X] [--duration S] [--poll S] [--json]
       fire-wsn sim SCENARIO [--speed X] [--serial DEV [--baud B]]
       fire-wsn client watch --server ADDR [--user U] (--ca FILE | --plaintext) [--json]
       fire-wsn client command (alarm on|off | ack ID | silence ID | reset ID | extinguish water|powder NODE) --server ADDR [--user U] (--ca FILE | --plaintext)
       fire-wsn db stats --db FILE [--json]
       fire-wsn hash-password   (a password on stdin → its Argon2id PHC string)
       fire-wsn demo [--scenario NAME] [--duration S] [--speed X] [--http ADDR] [--json]
scenarios: normal, butter-lamps, smouldering, flaming, sensor-fault, node-death, link-loss";

fn runtime() -> Result<tokio::runtime::Runtime, String> {
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .map_err(|e| e.to_string())
}

fn need(a: &mut Args, flag: &str) -> Result<String, String> {
    a.take(flag)?.ok_or_else(|| format!("{flag} is required"))
}

fn positive(a: &mut Args, flag: &str, default: f64) -> Result<f64, String> {
    match a.num(flag)? {
        None => Ok(default),
        Some(v) if v.is_finite() && v > 0.0 => Ok(v),
        Some(v) => Err(format!("{flag} {v}: must be a positive number")),
    }
}

fn baud(a: &mut Args) -> Result<u32, String> {
    match a.num("--baud")? {
        None => Ok(115_200),
        Some(v) if (1.0..=4e6).contains(&v) && v.fract() == 0.0 => Ok(v as u32),
        Some(v) => Err(format!("--baud {v}: expected a whole rate in 1-4000000")),
    }
}

fn pretty(v: &impl serde::Serialize) -> Result<String, String> {
    serde_json::to_string_pretty(v).map_err(|e| e.to_string())
}

fn server_cmd(mut a: Args) -> Result<String, String> {
    let file = match a.take("--config")? {
        Some(p) => FileConfig::from_path(std::path::Path::new(&p)).map_err(|e| e.to_string())?,
        None => FileConfig::default(),
    };
    let own = file.server.clone();
    let listen = a
        .take("--listen")?
        .or(own.listen)
        .ok_or("--listen (or [server] listen) is required")?;
    let db = a
        .take("--db")?
        .map(PathBuf::from)
        .or(own.db)
        .ok_or("--db (or [server] db) is required")?;
    let cert = a.take("--tls-cert")?.map(PathBuf::from).or(own.tls_cert);
    let key = a.take("--tls-key")?.map(PathBuf::from).or(own.tls_key);
    let plaintext = a.flag("--plaintext") || own.plaintext;
    let tls = match (cert, key) {
        (Some(cert), Some(key)) => Some(fire_wsn::tls::TlsFiles { cert, key }),
        (None, None) => None,
        _ => return Err("--tls-cert and --tls-key go together".into()),
    };
    // secrets come from the file or the environment, never the command line (`ps` shows it)
    let mut tokens = file.tokens;
    for (var, slot) in [
        ("FIRE_WSN_GATEWAY_TOKEN", &mut tokens.gateway),
        ("FIRE_WSN_OPERATOR_TOKEN", &mut tokens.operator),
        ("FIRE_WSN_VIEWER_TOKEN", &mut tokens.viewer),
    ] {
        if let Ok(t) = std::env::var(var) {
            *slot = Some(t);
        }
    }
    let http = a.take("--http")?.or(own.http);
    let site = a
        .take("--site")?
        .or(own.site)
        .unwrap_or_else(|| "site".into());
    let extra_sites: Vec<String> = a
        .take("--sites")?
        .map(|l| l.split(',').map(|s| s.trim().to_string()).collect())
        .unwrap_or_default();
    let mqtt = mqtt_of(&mut a, "fire-wsn-server")?;
    a.done()?;
    let cfg = ServerConfig {
        engine: file.engine,
        http,
        site,
        mqtt,
        plan: file.plan,
        sites: file
            .site
            .into_iter()
            .map(|s| s.name)
            .chain(extra_sites)
            .collect(),
        gateways: file.gateway,
        users: file.user,
        tls,
        plaintext,
        ..ServerConfig::new(listen, db, tokens)
    };
    runtime()?.block_on(async move {
        let server = Server::start(cfg).await.map_err(|e| e.to_string())?;
        println!("fire-wsn server listening on {}", server.local_addr());
        if let Some(h) = server.http_addr() {
            println!("dashboard on http://{h}/");
        }
        let _ = std::io::stdout().flush();
        let _ = tokio::signal::ctrl_c().await;
        server.shutdown().await.map_err(|e| e.to_string())?;
        Ok("fire-wsn server stopped".to_string())
    })
}

/// `--mqtt HOST:PORT [--mqtt-id ID] [--mqtt-user U] [--mqtt-ca FILE]`, the password from the
/// environment.
fn mqtt_of(a: &mut Args, default_id: &str) -> Result<Option<MqttConfig>, String> {
    let id = a.take("--mqtt-id")?;
    let user = a.take("--mqtt-user")?;
    let ca = a.take("--mqtt-ca")?;
    let Some(broker) = a.take("--mqtt")? else {
        if id.is_some() || user.is_some() || ca.is_some() {
            return Err("--mqtt-id, --mqtt-user and --mqtt-ca need --mqtt HOST:PORT".into());
        }
        return Ok(None);
    };
    let mut m = MqttConfig::new(broker, id.unwrap_or_else(|| default_id.to_string()));
    m.ca = ca.map(PathBuf::from);
    if let Some(u) = user {
        let p = std::env::var("FIRE_WSN_MQTT_PASSWORD")
            .map_err(|_| "--mqtt-user needs FIRE_WSN_MQTT_PASSWORD in the environment")?;
        m.credentials = Some((u, p));
    }
    Ok(Some(m))
}

fn scenario_of(name: &str) -> Result<ScenarioKind, String> {
    name.parse::<ScenarioKind>().map_err(|e| e.to_string())
}

fn coordinator(kind: ScenarioKind) -> Coordinator {
    let b = Building::monastery();
    let s = Scenario::new(kind, &b);
    Coordinator::new(Environment::new(b, s), Radio::default())
}

fn gateway_cmd(mut a: Args) -> Result<String, String> {
    let serial = a.take("--serial")?;
    let sim = a.take("--sim")?;
    let baud = baud(&mut a)?;
    let server = a.take("--server")?;
    let token = std::env::var("FIRE_WSN_GATEWAY_SECRET")
        .map_err(|_| "give the gateway's secret in FIRE_WSN_GATEWAY_SECRET")?;
    let name = a.take("--name")?.unwrap_or_else(|| "gateway".into());
    let ca = a.take("--ca")?.map(PathBuf::from);
    let plaintext = a.flag("--plaintext");
    let mural_nodes = match a.take("--mural-nodes")? {
        None => Default::default(),
        Some(list) => list
            .split(',')
            .map(|n| {
                n.trim()
                    .parse::<u16>()
                    .map_err(|_| format!("--mural-nodes: `{n}` is not a node address (0-65535)"))
            })
            .collect::<Result<_, _>>()?,
    };
    let site = a.take("--site")?.unwrap_or_else(|| "site".into());
    let mqtt = mqtt_of(&mut a, &format!("fire-wsn-gateway-{site}-{name}"))?;
    let server = match (server, &mqtt) {
        (Some(_), Some(_)) => return Err("give --server or --mqtt, not both".into()),
        (None, None) => return Err("give --server ADDR or --mqtt HOST:PORT".into()),
        (s, _) => s.unwrap_or_default(),
    };
    let spool = PathBuf::from(
        a.take("--spool")?
            .unwrap_or_else(|| "fire-wsn-spool".into()),
    );
    let speed = positive(&mut a, "--speed", 1.0)?;
    let duration = a.num("--duration")?;
    let poll = positive(&mut a, "--poll", 2.0)?;
    let json = a.flag("--json");
    a.done()?;
    if let Some(d) = duration.filter(|d| !(d.is_finite() && *d > 0.0)) {
        return Err(format!("--duration {d}: must be a positive number"));
    }
    let clock = if sim.is_some() {
        Clock::simulated(speed)
    } else {
        Clock::system()
    };
    let cfg = GatewayConfig {
        name,
        poll_s: poll,
        clock,
        mqtt,
        site,
        mural_nodes,
        ca,
        plaintext,
        ..GatewayConfig::new(server, token, spool)
    };
    runtime()?.block_on(async move {
        let gw = match (serial, sim) {
            (Some(_), Some(_)) => return Err("give --serial or --sim, not both".into()),
            (None, None) => return Err("give --serial DEV or --sim SCENARIO".into()),
            (None, Some(s)) => {
                let kind = scenario_of(&s)?;
                let (ours, theirs) = tokio::io::duplex(1 << 16);
                tokio::spawn(fire_wsn::sim::serve(coordinator(kind), clock, theirs, 0));
                Gateway::start(cfg, ours).map_err(|e| e.to_string())?
            }
            (Some(dev), None) => serial_gateway(cfg, &dev, baud)?,
        };
        match duration {
            Some(d) => clock.sleep(d).await,
            None => {
                let _ = tokio::signal::ctrl_c().await;
            }
        }
        let st = gw.stop(Duration::from_secs(30)).await;
        if json {
            return pretty(&st);
        }
        Ok(format!(
            "readings_produced {} readings_acknowledged {} (resent {}, reconnects {}, frame errors {})",
            st.readings_produced,
            st.readings_acknowledged,
            st.readings_resent,
            st.reconnects,
            st.frame_errors
        ))
    })
}

#[cfg(feature = "serial")]
fn serial_gateway(cfg: GatewayConfig, dev: &str, baud: u32) -> Result<Gateway, String> {
    let port = fire_wsn::gateway::open_serial(dev, baud).map_err(|e| e.to_string())?;
    Gateway::start(cfg, port).map_err(|e| e.to_string())
}

#[cfg(not(feature = "serial"))]
fn serial_gateway(_: GatewayConfig, dev: &str, _: u32) -> Result<Gateway, String> {
    Err(format!(
        "--serial {dev}: this build has no serial support (feature `serial`)"
    ))
}

fn sim_cmd(mut a: Args) -> Result<String, String> {
    let name = a
        .remove_first()
        .filter(|s| !s.starts_with('-'))
        .ok_or("give a SCENARIO")?;
    let kind = scenario_of(&name)?;
    let speed = positive(&mut a, "--speed", 1.0)?;
    let serial = a.take("--serial")?;
    let baud = baud(&mut a)?;
    a.done()?;
    let clock = Clock::simulated(speed);
    runtime()?.block_on(async move {
        let coord = coordinator(kind);
        match serial {
            #[cfg(feature = "serial")]
            Some(dev) => {
                let port = fire_wsn::gateway::open_serial(&dev, baud).map_err(|e| e.to_string())?;
                fire_wsn::sim::serve(coord, clock, port, 0)
                    .await
                    .map_err(|e| e.to_string())?;
            }
            #[cfg(not(feature = "serial"))]
            Some(dev) => {
                let _ = baud;
                return Err(format!("--serial {dev}: this build has no serial support"));
            }
            None => {
                let io = tokio::io::join(tokio::io::stdin(), tokio::io::stdout());
                fire_wsn::sim::serve(coord, clock, io, 0)
                    .await
                    .map_err(|e| e.to_string())?;
            }
        }
        Ok(String::new())
    })
}

fn parse_command(words: &[String]) -> Result<Command, String> {
    let w: Vec<&str> = words.iter().map(String::as_str).collect();
    let id = |s: &str| {
        s.parse::<i64>()
            .map_err(|_| format!("`{s}` is not an event id"))
    };
    Ok(match w.as_slice() {
        ["alarm", "on"] => Command::Alarm { on: true },
        ["alarm", "off"] => Command::Alarm { on: false },
        ["ack", i] => Command::Ack { id: id(i)? },
        ["silence", i] => Command::Silence { id: id(i)? },
        ["reset", i] => Command::Reset { id: id(i)? },
        ["extinguish", agent, node] => Command::Extinguish {
            agent: match *agent {
                "water" => Agent::Water,
                "powder" => Agent::Powder,
                o => return Err(format!("agent `{o}`: water or powder")),
            },
            node: node
                .parse::<u16>()
                .map_err(|_| format!("node `{node}`: expected an address 0-65535"))?,
        },
        _ => {
            return Err(format!(
                "command `{}`: expected alarm on|off, ack ID, silence ID, reset ID or extinguish water|powder NODE",
                w.join(" ")
            ));
        }
    })
}

fn client_cmd(mut a: Args) -> Result<String, String> {
    let verb = a.remove_first().ok_or("client watch or client command")?;
    let server = need(&mut a, "--server")?;
    let user = a.take("--user")?;
    let token = match &user {
        Some(_) => std::env::var("FIRE_WSN_PASSWORD")
            .map_err(|_| "--user needs the password in FIRE_WSN_PASSWORD")?,
        None => std::env::var("FIRE_WSN_TOKEN").map_err(|_| {
            "give --user NAME (password in FIRE_WSN_PASSWORD) or a role token in FIRE_WSN_TOKEN"
        })?,
    };
    let tls = match (a.take("--ca")?, a.flag("--plaintext")) {
        (Some(ca), false) => {
            Some(fire_wsn::tls::connector(std::path::Path::new(&ca)).map_err(|e| e.to_string())?)
        }
        (None, true) => None,
        (Some(_), true) => return Err("give --ca or --plaintext, not both".into()),
        (None, false) => {
            return Err("give --ca FILE to verify the server, or --plaintext".into());
        }
    };
    match verb.as_str() {
        "watch" => {
            let json = a.flag("--json");
            a.done()?;
            runtime()?.block_on(async move {
                let mut c = Client::connect_as(&server, user.as_deref(), &token, tls.as_ref())
                    .await
                    .map_err(|e| e.to_string())?;
                c.send(&Up::Status).await.map_err(|e| e.to_string())?;
                c.send(&Up::Watch).await.map_err(|e| e.to_string())?;
                let mut out = std::io::stdout();
                while let Some(d) = c.recv().await.map_err(|e| e.to_string())? {
                    let line = if json {
                        serde_json::to_string(&d).map_err(|e| e.to_string())?
                    } else {
                        human(&d)
                    };
                    if writeln!(out, "{line}").and_then(|_| out.flush()).is_err() {
                        break;
                    }
                }
                Ok("server closed the connection".into())
            })
        }
        "command" => {
            let words = a.into_inner();
            let cmd = parse_command(&words)?;
            runtime()?.block_on(async move {
                let mut c = Client::connect_as(&server, user.as_deref(), &token, tls.as_ref())
                    .await
                    .map_err(|e| e.to_string())?;
                c.command(cmd).await.map_err(|e| e.to_string())
            })
        }
        o => Err(format!("client {o}: expected watch or command")),
    }
}

/// `fire-wsn hash-password`: one line from stdin, its Argon2id PHC string on stdout.
fn hash_password_cmd(a: Args) -> Result<String, String> {
    a.done()?;
    let mut line = String::new();
    std::io::stdin()
        .read_line(&mut line)
        .map_err(|e| format!("read the password from stdin: {e}"))?;
    let pw = line.trim_end_matches(['\n', '\r']);
    if pw.is_empty() {
        return Err("an empty password".into());
    }
    fire_wsn::server::hash_password(pw).map_err(|e| e.to_string())
}

fn node_name(n: Option<u16>) -> String {
    n.map_or("-".into(), |n| n.to_string())
}

fn opt<T: std::fmt::Display>(v: Option<T>, unit: &str) -> String {
    v.map_or("fault".into(), |x| format!("{x:.1}{unit}"))
}

fn human(d: &Down) -> String {
    match d {
        Down::Reading { gateway, reading } => {
            let r = &reading.record;
            format!(
                "{:.1} {gateway} node {:>5}: T {} RH {} CO {} smoke {} flame {} battery {}",
                reading.t,
                r.node,
                opt(r.temperature_c, " °C"),
                opt(r.humidity_pct, " %"),
                opt(r.co_ppm, " ppm"),
                opt(r.smoke_pct_m, " %/m"),
                r.flame.map_or("fault".into(), |f| f.to_string()),
                r.battery_pct.map_or("mains".into(), |b| format!("{b} %")),
            )
        }
        Down::Event { event: e } => format!(
            "{:.1} EVENT {} {:?} {} node {} {:?}: {}{}",
            e.updated_at,
            e.id,
            e.class,
            e.kind.name(),
            node_name(e.node),
            e.state,
            e.detail,
            e.recommendation
                .map_or(String::new(), |a| format!(" (recommended: {a:?})"))
        ),
        Down::Status { events } => {
            let mut s = format!("{} open events", events.len());
            for e in events {
                s.push_str(&format!(
                    "\n  {} {:?} {} node {} {:?}: {}",
                    e.id,
                    e.class,
                    e.kind.name(),
                    node_name(e.node),
                    e.state,
                    e.detail
                ));
            }
            s
        }
        other => serde_json::to_string(other).unwrap_or_default(),
    }
}

fn db_cmd(mut a: Args) -> Result<String, String> {
    match a.remove_first().as_deref() {
        Some("stats") => {}
        other => return Err(format!("db {}: expected stats", other.unwrap_or(""))),
    }
    let db = PathBuf::from(need(&mut a, "--db")?);
    let json = a.flag("--json");
    a.done()?;
    let st = Store::open_read_only(&db)
        .and_then(|s| s.stats())
        .map_err(|e| e.to_string())?;
    if json {
        return pretty(&st);
    }
    let mut out = format!(
        "readings {} alarms {} troubles {} events {} commands {} (refused {})",
        st.readings, st.alarms, st.troubles, st.events, st.commands, st.refused
    );
    for g in &st.gateways {
        out.push_str(&format!(
            "\n  gateway {}: readings {} epochs {} nodes {}",
            g.gateway, g.readings, g.epochs, g.nodes
        ));
    }
    Ok(out)
}

fn demo_cmd(mut a: Args) -> Result<String, String> {
    let kind = scenario_of(&a.take("--scenario")?.unwrap_or_else(|| "flaming".into()))?;
    let mut o = DemoOptions::new(kind);
    let given = a.num("--duration")?;
    if let Some(d) = given {
        if !(d.is_finite() && d > 0.0) {
            return Err(format!("--duration {d}: must be a positive number"));
        }
        o.duration_s = d;
    }
    o.speed = positive(&mut a, "--speed", o.speed)?;
    o.http = a.take("--http")?;
    let until_stopped = o.http.is_some() && given.is_none();
    let json = a.flag("--json");
    a.done()?;
    let duration = o.duration_s;
    let r = runtime()?
        .block_on(async move {
            let w = demo::World::start(o).await?;
            if let Some(h) = w.server().http_addr() {
                let [_, op, viewer] = demo::TOKENS;
                println!(
                    "dashboard on http://{h}/ (operator token {op}, viewer token {viewer}); {}",
                    if until_stopped {
                        "Ctrl-C stops"
                    } else {
                        "stops after --duration"
                    }
                );
                let _ = std::io::stdout().flush();
            }
            if until_stopped {
                let _ = tokio::signal::ctrl_c().await;
            } else {
                w.clock().sleep(duration).await;
            }
            w.finish().await
        })
        .map_err(|e| e.to_string())?;
    if json {
        return pretty(&r);
    }
    let mut s = format!(
        "{}: {} readings stored ({} produced, {} acknowledged); detectable at {}",
        r.scenario,
        r.readings,
        r.gateway.readings_produced,
        r.gateway.readings_acknowledged,
        r.detectable_at.map_or("-".into(), |t| format!("{t:.1} s"))
    );
    for x in &r.alarms {
        s.push_str(&format!(
            "\n  alarm {} at node {} at {:.1} s{}",
            x.kind,
            node_name(x.node),
            x.raised_at,
            x.latency_s
                .map_or(String::new(), |l| format!(" (latency {l:.1} s)"))
        ));
    }
    for x in &r.troubles {
        s.push_str(&format!(
            "\n  {} at node {} at {:.1} s ({:.1} s after the start)",
            x.kind,
            node_name(x.node),
            x.raised_at,
            x.after_start_s
        ));
    }
    Ok(s)
}

fn main() -> ExitCode {
    // logs on stderr, the level from RUST_LOG (default: warnings and errors)
    tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("warn")),
        )
        .init();
    cli::run(
        "fire-wsn",
        USAGE,
        &[
            ("server", server_cmd),
            ("gateway", gateway_cmd),
            ("sim", sim_cmd),
            ("client", client_cmd),
            ("db", db_cmd),
            ("demo", demo_cmd),
            ("hash-password", hash_password_cmd),
        ],
    )
}
