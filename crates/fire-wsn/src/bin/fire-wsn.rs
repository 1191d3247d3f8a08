//! `fire-wsn`: server, gateway, simulator, clients, database statistics and a one-command demo.
//!
//! ```text
//! fire-wsn server --listen ADDR --db FILE (--tls-cert F --tls-key F | --plaintext) [--config FILE] [--http ADDR] [--site NAME] [--sites A,B,..] [--mqtt HOST:PORT [--mqtt-id ID] [--mqtt-user U] [--mqtt-ca FILE]]
//! fire-wsn gateway (--serial DEV [--baud B] | --sim SCENARIO) [--coordinator xbee|znp|paper] (--server ADDR | --mqtt HOST:PORT [--site S] [--mqtt-user U] [--mqtt-ca FILE]) [--name N]
//!                  [--mural-nodes A,B,..] [--ca FILE | --plaintext] [--spool DIR] [--speed X] [--duration S] [--poll S] [--json]
//! fire-wsn sim SCENARIO [--coordinator xbee|znp|paper] [--speed X] [--duration S] [--serial DEV [--baud B]]
//! fire-wsn client watch --server ADDR [--user U] (--ca FILE | --plaintext) [--json]
//! fire-wsn client command (alarm on|off | ack ID | silence ID | reset ID | extinguish water|powder NODE
//!                         | disable (node N | zone Z | speakers | release N) REASON… | enable (node N | zone Z | speakers | release N)
//!                         | test zone Z (on REASON… | off)) --server ADDR [--user U] (--ca FILE | --plaintext)
//! fire-wsn db stats --db FILE [--json]
//! fire-wsn hash-password   (a password on stdin → its Argon2id PHC string)
//! fire-wsn demo [--scenario NAME] [--coordinator xbee|znp|paper] [--duration S] [--speed X] [--http ADDR] [--json]
//! fire-wsn completions SHELL
//! ```
//! Secrets never go on the command line (other users see it in `ps`): the server's role tokens
//! come from its config file or `FIRE_WSN_GATEWAY_TOKEN`, `FIRE_WSN_OPERATOR_TOKEN`,
//! `FIRE_WSN_VIEWER_TOKEN`; a gateway's secret from `FIRE_WSN_GATEWAY_SECRET`; a client's
//! password from `FIRE_WSN_PASSWORD` (with `--user`), else its token from `FIRE_WSN_TOKEN`;
//! MQTT passwords from `FIRE_WSN_MQTT_PASSWORD`. Logs go to stderr, their level from `RUST_LOG` (default `warn`).
//! Exit codes: 0, 1 for bad input (one line on stderr), 2 for a usage error.
use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use clap::{CommandFactory, Parser, Subcommand};
use core_math::validate::ParamGuard;
use fire_wsn::client::Client;
use fire_wsn::clock::Clock;
use fire_wsn::demo::{self, DemoOptions};
use fire_wsn::detect::Point;
use fire_wsn::frame::Agent;
use fire_wsn::gateway::{Gateway, GatewayConfig};
use fire_wsn::mqtt::MqttConfig;
use fire_wsn::proto::{Command, Down, Up};
use fire_wsn::radio::CoordinatorKind;
use fire_wsn::radio::emulate::SimOptions;
use fire_wsn::server::{FileConfig, Server, ServerConfig};
use fire_wsn::sim::{Building, Coordinator, Environment, Radio, Scenario, ScenarioKind};
use fire_wsn::store::Store;

/// Fire monitoring for heritage buildings: the server, a gateway on a serial coordinator (or
/// the simulator), clients, database statistics and a one-command demo. Secrets come from the
/// environment or the server's config file, never the command line.
#[derive(Parser)]
#[command(name = "fire-wsn", version, about)]
struct Cli {
    #[command(subcommand)]
    verb: Verb,
}

/// A positive number (seconds, a speed factor).
fn positive(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if core_math::validate::positive(v).is_ok() => Ok(v),
        _ => Err(format!("`{s}`: expected a positive number")),
    }
}

/// A comma-separated list of node addresses.
fn nodes(s: &str) -> Result<Vec<u16>, String> {
    s.split(',')
        .map(|n| {
            n.trim()
                .parse::<u16>()
                .map_err(|_| format!("`{n}` is not a node address (0-65535)"))
        })
        .collect()
}

/// `--mqtt HOST:PORT [--mqtt-id ID] [--mqtt-user U] [--mqtt-ca FILE]`; the password comes from
/// `FIRE_WSN_MQTT_PASSWORD`.
#[derive(clap::Args)]
struct MqttArgs {
    /// The MQTT broker, HOST:PORT.
    #[arg(long)]
    mqtt: Option<String>,
    /// The MQTT client id.
    #[arg(long, requires = "mqtt")]
    mqtt_id: Option<String>,
    /// The MQTT user (password in FIRE_WSN_MQTT_PASSWORD).
    #[arg(long, requires = "mqtt")]
    mqtt_user: Option<String>,
    /// The CA certificate that verifies the broker (feature `mqtt-tls`).
    #[arg(long, requires = "mqtt")]
    mqtt_ca: Option<PathBuf>,
}

/// How a client verifies the server: `--ca FILE` or `--plaintext`.
#[derive(clap::Args)]
struct ClientLink {
    /// The server, HOST:PORT.
    #[arg(long)]
    server: String,
    /// Log in as this user (password in FIRE_WSN_PASSWORD); else a role token in
    /// FIRE_WSN_TOKEN.
    #[arg(long)]
    user: Option<String>,
    /// The CA certificate that verifies the server.
    #[arg(
        long,
        required_unless_present = "plaintext",
        conflicts_with = "plaintext"
    )]
    ca: Option<PathBuf>,
    /// No TLS (a test network only).
    #[arg(long)]
    plaintext: bool,
}

#[derive(Subcommand)]
enum ClientVerb {
    /// Print the open events, then every reading and event as it arrives.
    Watch {
        #[command(flatten)]
        link: ClientLink,
        /// One JSON object per line.
        #[arg(long)]
        json: bool,
    },
    /// Send one command: alarm on|off, ack ID, silence ID, reset ID, extinguish water|powder
    /// NODE, disable node NODE|zone NAME|speakers|release NODE REASON…, enable node
    /// NODE|zone NAME|speakers|release NODE, test zone NAME on REASON…|off.
    Command {
        #[command(flatten)]
        link: ClientLink,
        /// The command's words.
        #[arg(required = true, num_args = 1..)]
        words: Vec<String>,
    },
}

#[derive(Subcommand)]
enum DbVerb {
    /// Counts of readings, alarms, troubles, events and commands, per gateway.
    Stats {
        /// The server's SQLite database (opened read-only).
        #[arg(long)]
        db: PathBuf,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
}

#[derive(Subcommand)]
enum Verb {
    /// Run the server: gateways and clients over TLS, the dashboard, the database.
    Server(ServerArgs),
    /// Run a gateway: a serial coordinator (or the simulator) to the server or the broker.
    Gateway(GatewayArgs),
    /// Simulate the building's coordinator on stdin/stdout or a serial port (over XBee and
    /// ZNP the nodes report every 2 s on their own; on stdout the module is taken as already
    /// up, its ZNP endpoint registered).
    Sim {
        /// normal, butter-lamps, smouldering, flaming, sensor-fault, node-death or link-loss.
        scenario: ScenarioKind,
        /// The simulated clock's speed.
        #[arg(long, default_value = "1", value_parser = positive, allow_negative_numbers = true)]
        speed: f64,
        /// Serve on this serial device instead of stdin/stdout.
        #[arg(long)]
        serial: Option<String>,
        /// The coordinator's serial protocol: xbee (API mode 2), znp (Z-Stack MT) or paper.
        #[arg(long, default_value = "paper")]
        coordinator: CoordinatorKind,
        /// Stop after this many simulated seconds.
        #[arg(long, value_parser = positive, allow_negative_numbers = true)]
        duration: Option<f64>,
        /// The serial rate.
        #[arg(long, default_value_t = 115_200, value_parser = clap::value_parser!(u32).range(1..=4_000_000))]
        baud: u32,
    },
    /// Watch the server or send it a command.
    Client {
        #[command(subcommand)]
        verb: ClientVerb,
    },
    /// The database.
    Db {
        #[command(subcommand)]
        verb: DbVerb,
    },
    /// Read a password on stdin; print its Argon2id PHC string (for [[user]] in the config).
    HashPassword,
    /// The whole system in one process: simulator, gateway, server (and dashboard).
    Demo {
        /// normal, butter-lamps, smouldering, flaming, sensor-fault, node-death or link-loss.
        #[arg(long, default_value = "flaming")]
        scenario: ScenarioKind,
        /// Simulated seconds to run.
        #[arg(long, value_parser = positive, allow_negative_numbers = true)]
        duration: Option<f64>,
        /// The simulated clock's speed.
        #[arg(long, value_parser = positive, allow_negative_numbers = true)]
        speed: Option<f64>,
        /// Serve the dashboard on this address (runs until Ctrl-C without --duration).
        #[arg(long)]
        http: Option<String>,
        /// Bytes of line noise before every coordinator answer (the gateway must resync).
        #[arg(long, default_value_t = 0)]
        garbage: usize,
        /// The coordinator's serial protocol: xbee (API mode 2), znp (Z-Stack MT) or paper.
        #[arg(long, default_value = "paper")]
        coordinator: CoordinatorKind,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    /// Print a shell completion script.
    Completions {
        /// bash, zsh, fish, elvish or powershell.
        shell: clap_complete::Shell,
    },
}

fn runtime() -> Result<tokio::runtime::Runtime, String> {
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .map_err(|e| e.to_string())
}

fn pretty(v: &impl serde::Serialize) -> Result<String, String> {
    serde_json::to_string_pretty(v).map_err(|e| e.to_string())
}

/// The server verb's arguments.
#[derive(clap::Args)]
struct ServerArgs {
    /// The address gateways and clients connect to (or [server] listen).
    #[arg(long)]
    listen: Option<String>,
    /// The SQLite database (or [server] db).
    #[arg(long)]
    db: Option<PathBuf>,
    /// The TLS certificate chain (PEM).
    #[arg(long, requires = "tls_key")]
    tls_cert: Option<PathBuf>,
    /// The TLS private key (PEM).
    #[arg(long, requires = "tls_cert")]
    tls_key: Option<PathBuf>,
    /// No TLS (a test network only).
    #[arg(long)]
    plaintext: bool,
    /// The config file (TOML, mode 0600: it may hold tokens and password hashes).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Serve the dashboard on this address.
    #[arg(long)]
    http: Option<String>,
    /// The default site's name.
    #[arg(long)]
    site: Option<String>,
    /// More sites, comma-separated.
    #[arg(long, value_delimiter = ',')]
    sites: Vec<String>,
    #[command(flatten)]
    mqtt: MqttArgs,
    /// Check the configuration (names, TLS files, secrets, users, engine) and exit without
    /// opening a socket or the database.
    #[arg(long)]
    check: bool,
}

fn server_cmd(a: ServerArgs) -> Result<String, String> {
    let check_only = a.check;
    let file = match &a.config {
        Some(p) => FileConfig::from_path(p).map_err(|e| e.to_string())?,
        None => FileConfig::default(),
    };
    let own = file.server.clone();
    let listen = a
        .listen
        .or(own.listen)
        .ok_or("--listen (or [server] listen) is required")?;
    let db = a.db.or(own.db).ok_or("--db (or [server] db) is required")?;
    let cert = a.tls_cert.or(own.tls_cert);
    let key = a.tls_key.or(own.tls_key);
    let plaintext = a.plaintext || own.plaintext;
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
    let http = a.http.or(own.http);
    let site = a.site.or(own.site).unwrap_or_else(|| "site".into());
    let extra_sites: Vec<String> = a.sites.iter().map(|s| s.trim().to_string()).collect();
    let mqtt = mqtt_of(a.mqtt, "fire-wsn-server")?;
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
    let checked = cfg.check().map_err(|e| e.to_string())?;
    if check_only {
        let c = checked.config();
        return Ok(format!(
            "configuration valid: site {}, {} more sites, {} gateway identities, {} users",
            c.site,
            c.sites.len(),
            c.gateways.len(),
            c.users.len()
        ));
    }
    runtime()?.block_on(async move {
        let server = Server::start_checked(checked)
            .await
            .map_err(|e| e.to_string())?;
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
fn mqtt_of(a: MqttArgs, default_id: &str) -> Result<Option<MqttConfig>, String> {
    let MqttArgs {
        mqtt,
        mqtt_id: id,
        mqtt_user: user,
        mqtt_ca: ca,
    } = a;
    let Some(broker) = mqtt else {
        return Ok(None);
    };
    let mut m = MqttConfig::new(broker, id.unwrap_or_else(|| default_id.to_string()));
    m.ca = ca;
    if let Some(u) = user {
        let p = std::env::var("FIRE_WSN_MQTT_PASSWORD")
            .map_err(|_| "--mqtt-user needs FIRE_WSN_MQTT_PASSWORD in the environment")?;
        m.credentials = Some((u, p));
    }
    Ok(Some(m))
}

fn building(kind: ScenarioKind) -> Coordinator {
    let b = Building::monastery();
    let s = Scenario::new(kind, &b);
    Coordinator::new(Environment::new(b, s), Radio::default())
}

/// The gateway verb's arguments.
#[derive(clap::Args)]
struct GatewayArgs {
    /// The coordinator's serial device.
    #[arg(long, conflicts_with = "sim", required_unless_present = "sim")]
    serial: Option<String>,
    /// The coordinator's serial protocol: xbee (API mode 2), znp (Z-Stack MT) or paper.
    #[arg(long, default_value = "paper")]
    coordinator: CoordinatorKind,
    /// The serial rate.
    #[arg(long, default_value_t = 115_200, value_parser = clap::value_parser!(u32).range(1..=4_000_000))]
    baud: u32,
    /// Simulate the building instead: normal, butter-lamps, smouldering, flaming,
    /// sensor-fault, node-death or link-loss.
    #[arg(long)]
    sim: Option<ScenarioKind>,
    /// The server, HOST:PORT (or --mqtt).
    #[arg(long, conflicts_with = "mqtt", required_unless_present = "mqtt")]
    server: Option<String>,
    /// The gateway's name.
    #[arg(long, default_value = "gateway")]
    name: String,
    /// The site (over MQTT).
    #[arg(long, default_value = "site")]
    site: String,
    /// Nodes above murals: water is never released there.
    #[arg(long, value_parser = nodes)]
    mural_nodes: Option<Vec<u16>>,
    /// The CA certificate that verifies the server.
    #[arg(long, conflicts_with = "plaintext")]
    ca: Option<PathBuf>,
    /// No TLS (a test network only).
    #[arg(long)]
    plaintext: bool,
    /// The journal of unacknowledged readings.
    #[arg(long, default_value = "fire-wsn-spool")]
    spool: PathBuf,
    /// The simulated clock's speed.
    #[arg(long, default_value = "1", value_parser = positive, allow_negative_numbers = true)]
    speed: f64,
    /// Stop after this many seconds.
    #[arg(long, value_parser = positive, allow_negative_numbers = true)]
    duration: Option<f64>,
    /// The poll period, s.
    #[arg(long, default_value = "2", value_parser = positive, allow_negative_numbers = true)]
    poll: f64,
    /// Print the final counts as JSON.
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    mqtt: MqttArgs,
}

fn gateway_cmd(a: GatewayArgs) -> Result<String, String> {
    let GatewayArgs {
        serial,
        coordinator,
        baud,
        sim,
        name,
        site,
        ca,
        plaintext,
        spool,
        speed,
        duration,
        poll,
        json,
        ..
    } = a;
    let token = std::env::var("FIRE_WSN_GATEWAY_SECRET")
        .map_err(|_| "give the gateway's secret in FIRE_WSN_GATEWAY_SECRET")?;
    let mural_nodes = a.mural_nodes.unwrap_or_default().into_iter().collect();
    let mqtt = mqtt_of(a.mqtt, &format!("fire-wsn-gateway-{site}-{name}"))?;
    let server = a.server.unwrap_or_default();
    let clock = if sim.is_some() {
        Clock::simulated(speed)
    } else {
        Clock::system()
    };
    let cfg = GatewayConfig {
        name,
        poll_s: poll,
        clock,
        coordinator,
        mqtt,
        site,
        mural_nodes,
        ca,
        plaintext,
        ..GatewayConfig::new(server, token, spool)
    };
    runtime()?.block_on(async move {
        let gw = match (serial, sim) {
            (_, Some(kind)) => {
                let (ours, theirs) = tokio::io::duplex(1 << 16);
                let opts = SimOptions {
                    report_s: poll,
                    ..SimOptions::default()
                };
                tokio::spawn(fire_wsn::radio::emulate::serve(
                    coordinator,
                    building(kind),
                    clock,
                    theirs,
                    opts,
                ));
                Gateway::start(cfg, ours).map_err(|e| e.to_string())?
            }
            (Some(dev), None) => serial_gateway(cfg, &dev, baud)?,
            (None, None) => return Err("give --serial DEV or --sim SCENARIO".into()),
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

fn sim_cmd(
    kind: ScenarioKind,
    speed: f64,
    serial: Option<String>,
    baud: u32,
    coordinator: CoordinatorKind,
    duration: Option<f64>,
) -> Result<String, String> {
    let clock = Clock::simulated(speed);
    runtime()?.block_on(async move {
        let coord = building(kind);
        let serve = async {
            match serial {
                #[cfg(feature = "serial")]
                Some(dev) => {
                    let port =
                        fire_wsn::gateway::open_serial(&dev, baud).map_err(|e| e.to_string())?;
                    fire_wsn::radio::emulate::serve(
                        coordinator,
                        coord,
                        clock,
                        port,
                        SimOptions::default(),
                    )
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
                    // on stdout the module is taken as already up (ZNP: endpoint registered)
                    let opts = SimOptions {
                        running: true,
                        outlive_input: true,
                        ..SimOptions::default()
                    };
                    fire_wsn::radio::emulate::serve(coordinator, coord, clock, io, opts)
                        .await
                        .map_err(|e| e.to_string())?;
                }
            }
            Ok::<(), String>(())
        };
        match duration {
            Some(d) => {
                tokio::select! {
                    r = serve => r?,
                    _ = clock.sleep(d) => {}
                }
            }
            None => serve.await?,
        }
        Ok(String::new())
    })
}

/// `node N`, `speakers` or `release N` at the start of `w`: the point and the words after it.
fn point_of<'a, 'b>(w: &'a [&'b str]) -> Result<(Point, &'a [&'b str]), String> {
    let node = |s: &str| {
        s.parse::<u16>()
            .map_err(|_| format!("node `{s}`: expected an address 0-65535"))
    };
    Ok(match w {
        ["node", n, rest @ ..] => (Point::Node { node: node(n)? }, rest),
        ["speakers", rest @ ..] => (Point::Speakers, rest),
        ["release", n, rest @ ..] => (Point::Release { node: node(n)? }, rest),
        _ => {
            return Err(format!(
                "point `{}`: expected node NODE, speakers or release NODE",
                w.join(" ")
            ));
        }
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
        ["disable", "zone", zone, why @ ..] => {
            if why.is_empty() {
                return Err(format!("disable zone {zone}: give a reason after it"));
            }
            Command::DisableZone {
                zone: zone.to_string(),
                reason: why.join(" "),
            }
        }
        ["enable", "zone", zone] => Command::EnableZone {
            zone: zone.to_string(),
        },
        ["test", "zone", zone, "on", why @ ..] => {
            if why.is_empty() {
                return Err(format!("test zone {zone} on: give a reason after it"));
            }
            Command::Test {
                zone: zone.to_string(),
                on: true,
                reason: why.join(" "),
            }
        }
        ["test", "zone", zone, "off"] => Command::Test {
            zone: zone.to_string(),
            on: false,
            reason: String::new(),
        },
        ["disable", rest @ ..] => {
            let (point, why) = point_of(rest)?;
            if why.is_empty() {
                return Err(format!("disable {point}: give a reason after it"));
            }
            Command::Disable {
                point,
                reason: why.join(" "),
            }
        }
        ["enable", rest @ ..] => match point_of(rest)? {
            (point, []) => Command::Enable { point },
            (point, more) => {
                return Err(format!("enable {point}: unexpected `{}`", more.join(" ")));
            }
        },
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
                "command `{}`: expected alarm on|off, ack ID, silence ID, reset ID, extinguish water|powder NODE, disable node NODE|zone NAME|speakers|release NODE REASON…, enable node NODE|zone NAME|speakers|release NODE or test zone NAME on REASON…|off",
                w.join(" ")
            ));
        }
    })
}

/// Connects as `link` says: TLS verified by its CA (or plaintext), a user's password or a
/// role token from the environment.
async fn connect(link: &ClientLink) -> Result<Client, String> {
    let token = match &link.user {
        Some(_) => std::env::var("FIRE_WSN_PASSWORD")
            .map_err(|_| "--user needs the password in FIRE_WSN_PASSWORD")?,
        None => std::env::var("FIRE_WSN_TOKEN").map_err(|_| {
            "give --user NAME (password in FIRE_WSN_PASSWORD) or a role token in FIRE_WSN_TOKEN"
        })?,
    };
    let tls = match &link.ca {
        Some(ca) => Some(fire_wsn::tls::connector(ca).map_err(|e| e.to_string())?),
        None => None,
    };
    Client::connect_as(&link.server, link.user.as_deref(), &token, tls.as_ref())
        .await
        .map_err(|e| e.to_string())
}

fn client_cmd(verb: ClientVerb) -> Result<String, String> {
    match verb {
        ClientVerb::Watch { link, json } => runtime()?.block_on(async move {
            let mut c = connect(&link).await?;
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
        }),
        ClientVerb::Command { link, words } => {
            let cmd = parse_command(&words)?;
            runtime()?.block_on(async move {
                let mut c = connect(&link).await?;
                c.command(cmd).await.map_err(|e| e.to_string())
            })
        }
    }
}

/// `fire-wsn hash-password`: one line from stdin, its Argon2id PHC string on stdout.
fn hash_password_cmd() -> Result<String, String> {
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

fn db_cmd(verb: DbVerb) -> Result<String, String> {
    let DbVerb::Stats { db, json } = verb;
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

fn demo_cmd(
    kind: ScenarioKind,
    given: Option<f64>,
    speed: Option<f64>,
    http: Option<String>,
    garbage: usize,
    coordinator: CoordinatorKind,
    json: bool,
) -> Result<String, String> {
    let mut o = DemoOptions::new(kind);
    o.garbage = garbage;
    o.coordinator = coordinator;
    if let Some(d) = given {
        o.duration_s = d;
    }
    if let Some(v) = speed {
        o.speed = v;
    }
    o.http = http;
    let until_stopped = o.http.is_some() && given.is_none();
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
    let out = match Cli::parse().verb {
        Verb::Server(a) => server_cmd(a),
        Verb::Gateway(a) => gateway_cmd(a),
        Verb::Sim {
            scenario,
            speed,
            serial,
            baud,
            coordinator,
            duration,
        } => sim_cmd(scenario, speed, serial, baud, coordinator, duration),
        Verb::Client { verb } => client_cmd(verb),
        Verb::Db { verb } => db_cmd(verb),
        Verb::HashPassword => hash_password_cmd(),
        Verb::Demo {
            scenario,
            duration,
            speed,
            http,
            garbage,
            coordinator,
            json,
        } => demo_cmd(scenario, duration, speed, http, garbage, coordinator, json),
        Verb::Completions { shell } => {
            let mut out = Vec::new();
            clap_complete::generate(shell, &mut Cli::command(), "fire-wsn", &mut out);
            Ok(String::from_utf8_lossy(&out).into_owned())
        }
    };
    match out {
        Ok(s) => {
            let s = s.trim_end();
            if !s.is_empty() {
                println!("{s}");
            }
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("fire-wsn: {}", e.replace('\n', " "));
            ExitCode::FAILURE
        }
    }
}
