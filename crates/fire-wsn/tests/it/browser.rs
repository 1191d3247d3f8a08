//! The dashboard in a real browser: headless Chromium driven over WebDriver (chromedriver)
//! against the demo building. `.ci/run` installs Debian's `chromium` and `chromium-driver`
//! and sets `FIRE_WSN_REQUIRE_BROWSER=1`, so there a missing browser fails the test; elsewhere
//! it is skipped with a message. `FIRE_WSN_SCREENSHOTS=DIR` keeps the screenshots in `DIR`.
use std::io::{Read, Write};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use fire_wsn::client::Client;
use fire_wsn::demo::{DemoOptions, TOKENS, World};
use fire_wsn::detect::{Class, EventState};
use fire_wsn::proto::{Down, Up};
use fire_wsn::sim::ScenarioKind;
use serde_json::{Value, json};

/// One HTTP/1.1 request on a fresh connection: status and JSON body (`Null` if none).
pub fn http(
    addr: &str,
    method: &str,
    path: &str,
    body: Option<&Value>,
    auth: Option<&str>,
) -> (u16, Value) {
    let mut s = TcpStream::connect(addr).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(60))).unwrap();
    let body = body.map(|b| b.to_string()).unwrap_or_default();
    let auth = auth.map_or(String::new(), |t| format!("Authorization: Bearer {t}\r\n"));
    write!(
        s,
        "{method} {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n{auth}Content-Type: application/json\r\nContent-Length: {}\r\n\r\n{body}",
        body.len()
    )
    .unwrap();
    // read the head, then exactly the body (chromedriver keeps connections open)
    let mut raw = Vec::new();
    let mut buf = [0u8; 65536];
    let head_end = loop {
        if let Some(i) = raw.windows(4).position(|w| w == b"\r\n\r\n") {
            break i + 4;
        }
        let n = s.read(&mut buf).unwrap();
        assert!(n > 0, "connection closed before the head");
        raw.extend_from_slice(&buf[..n]);
    };
    let head = String::from_utf8_lossy(&raw[..head_end]).to_ascii_lowercase();
    let status: u16 = head
        .split(' ')
        .nth(1)
        .and_then(|c| c.parse().ok())
        .unwrap_or(0);
    let length = head
        .lines()
        .find_map(|l| l.strip_prefix("content-length:"))
        .and_then(|v| v.trim().parse::<usize>().ok());
    let chunked = head.contains("transfer-encoding: chunked");
    let done = |raw: &[u8]| match (length, chunked) {
        (Some(n), _) => raw.len() >= head_end + n,
        (None, true) => raw.ends_with(b"0\r\n\r\n"),
        (None, false) => false,
    };
    while !done(&raw) {
        let n = s.read(&mut buf).unwrap();
        if n == 0 {
            break;
        }
        raw.extend_from_slice(&buf[..n]);
    }
    let rest = String::from_utf8_lossy(&raw[head_end..]).to_string();
    let mut payload = String::new();
    if chunked {
        let mut r = rest.as_str();
        while let Some((size, tail)) = r.split_once("\r\n") {
            let n = usize::from_str_radix(size.trim(), 16).unwrap_or(0);
            if n == 0 || tail.len() < n {
                break;
            }
            payload.push_str(&tail[..n]);
            r = tail[n..].trim_start_matches("\r\n");
        }
    } else {
        payload.push_str(&rest);
    }
    (
        status,
        serde_json::from_str(&payload).unwrap_or(Value::Null),
    )
}

/// chromedriver and Chromium, or `None` (skipped with a message) where they are missing and
/// `FIRE_WSN_REQUIRE_BROWSER` is not set.
fn browser() -> Option<(PathBuf, PathBuf)> {
    let found =
        which("CHROMEDRIVER", "/usr/bin/chromedriver").zip(which("CHROME", "/usr/bin/chromium"));
    if found.is_none() {
        assert!(
            std::env::var_os("FIRE_WSN_REQUIRE_BROWSER").is_none(),
            "FIRE_WSN_REQUIRE_BROWSER is set but chromedriver or chromium is missing"
        );
        eprintln!(
            "skipped: no /usr/bin/chromedriver and /usr/bin/chromium (apt-get install chromium chromium-driver)"
        );
    }
    found
}

fn which(env: &str, default: &str) -> Option<PathBuf> {
    let p = std::env::var_os(env).map_or_else(|| PathBuf::from(default), PathBuf::from);
    p.exists().then_some(p)
}

struct Driver {
    addr: String,
    child: Child,
    chrome: PathBuf,
    profiles: PathBuf,
}

impl Drop for Driver {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
        let _ = std::fs::remove_dir_all(&self.profiles);
    }
}

impl Driver {
    fn start(driver: &Path, chrome: PathBuf, profiles: PathBuf) -> Driver {
        let port = std::net::TcpListener::bind("127.0.0.1:0")
            .unwrap()
            .local_addr()
            .unwrap()
            .port();
        std::fs::create_dir_all(&profiles).unwrap();
        let log = profiles.join("chromedriver.log");
        let child = Command::new(driver)
            .arg(format!("--port={port}"))
            .arg(format!("--log-path={}", log.display()))
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        let d = Driver {
            addr: format!("127.0.0.1:{port}"),
            child,
            chrome,
            profiles,
        };
        let until = Instant::now() + Duration::from_secs(20);
        while Instant::now() < until {
            if TcpStream::connect(&d.addr).is_ok()
                && http(&d.addr, "GET", "/status", None, None).1["value"]["ready"] == true
            {
                return d;
            }
            std::thread::sleep(Duration::from_millis(100));
        }
        // its log says why (a missing library, a Chromium it cannot find)
        panic!(
            "chromedriver did not start on {} within 20 s; {}:\n{}",
            d.addr,
            log.display(),
            std::fs::read_to_string(&log).unwrap_or_default()
        );
    }

    /// A new browser window of `w` × `h` CSS pixels.
    fn session(&self, name: &str, w: u32, h: u32) -> Session<'_> {
        let profile = self.profiles.join(name);
        let caps = json!({"capabilities": {"alwaysMatch": {
            "browserName": "chrome",
            "goog:chromeOptions": {
                "binary": self.chrome,
                "args": ["--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                         "--disable-quic", "--no-first-run", "--disable-background-networking",
                         "--disable-component-update", "--disable-sync", "--hide-scrollbars",
                         "--autoplay-policy=no-user-gesture-required",
                         format!("--window-size={w},{h}"),
                         format!("--user-data-dir={}", profile.display())]
            }
        }}});
        let (st, v) = http(&self.addr, "POST", "/session", Some(&caps), None);
        assert_eq!(st, 200, "new session: {v}");
        let id = v["value"]["sessionId"].as_str().unwrap().to_string();
        Session { d: self, id }
    }
}

struct Session<'a> {
    d: &'a Driver,
    id: String,
}

impl Drop for Session<'_> {
    fn drop(&mut self) {
        let _ = http(
            &self.d.addr,
            "DELETE",
            &format!("/session/{}", self.id),
            None,
            None,
        );
    }
}

impl Session<'_> {
    fn call(&self, method: &str, path: &str, body: Value) -> Value {
        let b = (method == "POST").then_some(&body);
        let (st, v) = http(
            &self.d.addr,
            method,
            &format!("/session/{}{path}", self.id),
            b,
            None,
        );
        assert_eq!(st, 200, "{method} {path}: {v}");
        v["value"].clone()
    }

    fn goto(&self, url: &str) {
        self.call("POST", "/url", json!({ "url": url }));
    }

    /// Runs `script` (its `return` value; a returned promise is awaited).
    fn js(&self, script: &str) -> Value {
        self.call(
            "POST",
            "/execute/sync",
            json!({ "script": script, "args": [] }),
        )
    }

    fn element(&self, css: &str) -> String {
        let v = self.call(
            "POST",
            "/element",
            json!({ "using": "css selector", "value": css }),
        );
        v.as_object()
            .unwrap()
            .values()
            .next()
            .unwrap()
            .as_str()
            .unwrap()
            .to_string()
    }

    /// Clicks the element `css` selects (found again if the page redrew it meanwhile).
    fn click(&self, css: &str) {
        for _ in 0..5 {
            let e = self.element(css);
            let path = format!("/session/{}/element/{e}/click", self.id);
            let (st, v) = http(&self.d.addr, "POST", &path, Some(&json!({})), None);
            match st {
                200 => return,
                404 if v["value"]["error"] == "stale element reference" => continue,
                _ => panic!("click {css}: {v}"),
            }
        }
        panic!("click {css}: the element kept going stale");
    }

    fn type_into(&self, css: &str, text: &str) {
        let e = self.element(css);
        self.call(
            "POST",
            &format!("/element/{e}/value"),
            json!({ "text": text }),
        );
    }

    /// Polls `script` every 25 ms until it returns true; when, or `None` after `timeout`.
    fn wait(&self, script: &str, timeout: Duration) -> Option<Instant> {
        let until = Instant::now() + timeout;
        loop {
            if self.js(script) == Value::Bool(true) {
                return Some(Instant::now());
            }
            if Instant::now() > until {
                return None;
            }
            std::thread::sleep(Duration::from_millis(25));
        }
    }

    fn login(&self, url: &str, token: &str) {
        self.goto(url);
        self.wait(
            "return !!document.querySelector('#token')",
            Duration::from_secs(10),
        )
        .expect("login form");
        self.type_into("#token", token);
        self.click("#loginform button[type=submit]");
        self.wait(
            "return !document.querySelector('#app').hidden && document.querySelectorAll('.node').length === 19",
            Duration::from_secs(15),
        )
        .expect("the dashboard with 19 nodes after login");
    }

    fn screenshot(&self, dir: &Path, name: &str) {
        let b64 = self.call("GET", "/screenshot", Value::Null);
        let png = base64(b64.as_str().unwrap());
        assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n", "{name} is a PNG");
        std::fs::write(dir.join(name), png).unwrap();
    }
}

fn base64(s: &str) -> Vec<u8> {
    let val = |c: u8| match c {
        b'A'..=b'Z' => c - b'A',
        b'a'..=b'z' => c - b'a' + 26,
        b'0'..=b'9' => c - b'0' + 52,
        b'+' => 62,
        _ => 63,
    };
    let bytes: Vec<u8> = s
        .bytes()
        .filter(|c| *c != b'=' && !c.is_ascii_whitespace())
        .collect();
    let mut out = Vec::with_capacity(bytes.len() * 3 / 4);
    for ch in bytes.chunks(4) {
        let mut acc = 0u32;
        for (i, c) in ch.iter().enumerate() {
            acc |= u32::from(val(*c)) << (18 - 6 * i);
        }
        let n = ch.len() * 6 / 8;
        out.extend_from_slice(&acc.to_be_bytes()[1..1 + n]);
    }
    out
}

#[test]
fn base64_decodes_what_it_should() {
    assert_eq!(base64("aGVsbG8="), b"hello");
    assert_eq!(base64("aGk="), b"hi");
    assert_eq!(base64("YWJj"), b"abc");
}

/// When the watcher saw the first alarm, and when it saw that alarm acknowledged.
#[derive(Default)]
struct Seen {
    alarm: Option<(i64, Instant)>,
    acked: Option<Instant>,
}

#[test]
fn an_operator_sees_the_alarm_within_2_s_and_acknowledges_it_and_a_viewer_cannot() {
    let Some((driver, chrome)) = browser() else {
        return;
    };
    let shots = std::env::var_os("FIRE_WSN_SCREENSHOTS")
        .map_or_else(|| crate::site::scratch("screens"), PathBuf::from);
    std::fs::create_dir_all(&shots).unwrap();
    let rt = tokio::runtime::Runtime::new().unwrap();
    let mut o = DemoOptions::new(ScenarioKind::Flaming);
    o.speed = 10.0; // the fire starts at 60 s: 6 s in
    o.http = Some("127.0.0.1:0".into());
    let world = rt.block_on(World::start(o)).unwrap();
    let http_addr = world.server().http_addr().unwrap().to_string();
    let tcp = world.server().local_addr().to_string();
    let url = format!("http://{http_addr}/");
    // an independent watcher on the TCP protocol timestamps the server's alarm
    let seen = Arc::new(Mutex::new(Seen::default()));
    let s2 = seen.clone();
    rt.spawn(async move {
        let mut c = Client::connect(&tcp, TOKENS[2]).await.unwrap();
        c.send(&Up::Watch).await.unwrap();
        while let Ok(Some(d)) = c.recv().await {
            if let Down::Event { event } = d {
                let mut s = s2.lock().unwrap();
                match s.alarm {
                    None if event.class == Class::Alarm => {
                        s.alarm = Some((event.id, Instant::now()))
                    }
                    Some((id, _)) if id == event.id && event.state == EventState::Acknowledged => {
                        s.acked.get_or_insert(Instant::now());
                    }
                    _ => {}
                }
            }
        }
    });

    let profiles = crate::site::scratch("chrome-profiles");
    let d = Driver::start(&driver, chrome, profiles);
    let op = d.session("operator", 1280, 1000);
    op.login(&url, TOKENS[1]);
    assert_eq!(
        op.js("return document.querySelector('#who').textContent"),
        "operator"
    );
    assert!(
        op.js("return document.querySelectorAll('button.cmd').length")
            .as_u64()
            .unwrap()
            >= 2
    );
    op.wait(
        "return document.querySelectorAll('#plan circle').length === 19",
        Duration::from_secs(5),
    )
    .expect("the floor plan");
    op.screenshot(&shots, "fire-wsn-dashboard-normal.png");
    let viewer = d.session("viewer", 412, 915);
    viewer.login(&url, TOKENS[2]);

    // the alarm: the server raises it, both pages show the banner within 2 s
    let until = Instant::now() + Duration::from_secs(60);
    let (alarm_id, raised) = loop {
        if let Some(a) = seen.lock().unwrap().alarm {
            break a;
        }
        assert!(Instant::now() < until, "no alarm from the server in 60 s");
        std::thread::sleep(Duration::from_millis(10));
    };
    let banner = "return !document.querySelector('#banner').hidden";
    let op_at = op
        .wait(banner, Duration::from_secs(5))
        .expect("operator's banner");
    let viewer_at = viewer
        .wait(banner, Duration::from_secs(5))
        .expect("viewer's banner");
    let lag = |t: Instant| t.saturating_duration_since(raised);
    eprintln!(
        "banner after the server's alarm: operator {:?}, viewer {:?}",
        lag(op_at),
        lag(viewer_at)
    );
    assert!(
        lag(op_at) <= Duration::from_secs(2),
        "operator {:?}",
        lag(op_at)
    );
    assert!(
        lag(viewer_at) <= Duration::from_secs(2),
        "viewer {:?}",
        lag(viewer_at)
    );
    assert_eq!(
        op.js("return document.querySelector('#banner').dataset.id"),
        alarm_id.to_string()
    );
    assert!(
        op.js("return document.querySelector('#banner').textContent")
            .as_str()
            .unwrap()
            .contains("FIRE ALARM")
    );

    // a viewer: no command buttons, and the server refuses its command anyway (and logs it)
    assert_eq!(
        viewer.js("return document.querySelectorAll('button.cmd, #banner button').length"),
        0
    );
    assert_eq!(viewer.js("return document.querySelector('#sitecmds').hidden && document.querySelector('#refusedbox').hidden"), true);
    let status = viewer.js(&format!(
        "return fetch('/api/command', {{method: 'POST', headers: {{'Content-Type': 'application/json'}}, body: JSON.stringify({{cmd: 'ack', id: {alarm_id}}})}}).then(r => r.status)"
    ));
    assert_eq!(status, 403);
    let (st, v) = http(
        &http_addr,
        "POST",
        "/api/command",
        Some(&json!({"cmd": "ack", "id": alarm_id})),
        Some(TOKENS[2]),
    );
    assert_eq!(st, 403, "{v}");
    let (st, _) = http(
        &http_addr,
        "GET",
        "/api/snapshot",
        None,
        Some("not-a-token"),
    );
    assert_eq!(st, 401);
    let (st, _) = http(&http_addr, "GET", "/api/snapshot", None, Some(TOKENS[0]));
    assert_eq!(st, 401, "a gateway token does not open the dashboard");
    op.screenshot(&shots, "fire-wsn-dashboard-alarm.png");
    viewer.screenshot(&shots, "fire-wsn-dashboard-alarm-phone-viewer.png");

    // the operator acknowledges: the state changes everywhere
    let clicked = Instant::now();
    op.click("#banner button.ack");
    let acked = format!(
        "const b = document.querySelector('#banner'); return b.dataset.id === '{alarm_id}' && b.dataset.state === 'acknowledged'"
    );
    let acked = acked.as_str();
    op.wait(acked, Duration::from_secs(2))
        .expect("operator page acknowledged within 2 s");
    viewer
        .wait(acked, Duration::from_secs(2))
        .expect("viewer page acknowledged within 2 s");
    let until = Instant::now() + Duration::from_secs(2);
    while seen.lock().unwrap().acked.is_none() {
        assert!(
            Instant::now() < until,
            "the TCP watcher did not see the acknowledgement"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    eprintln!(
        "acknowledged everywhere {:?} after the click",
        clicked.elapsed()
    );
    let row = format!(
        "return document.querySelector('#events tr[data-id=\"{alarm_id}\"] .state').textContent"
    );
    assert_eq!(viewer.js(&row), "acknowledged");
    // the operator sees the viewer's refused commands
    op.wait(
        "return document.querySelectorAll('#refused tbody tr').length >= 2",
        Duration::from_secs(5),
    )
    .expect("refused commands listed for the operator");
    let refused = op.js("return document.querySelector('#refused tbody').textContent");
    assert!(refused.as_str().unwrap().contains("viewer"), "{refused}");
    // a node's history
    let origin = op.js("return document.querySelector('.node.s-alarm').dataset.node");
    op.click(&format!(
        ".node[data-node=\"{}\"]",
        origin.as_str().unwrap()
    ));
    op.wait(
        "return document.querySelectorAll('#charts polyline').length === 3",
        Duration::from_secs(5),
    )
    .expect("three history charts");
    op.js("document.querySelector('#detail').scrollIntoView(); return true");
    op.screenshot(&shots, "fire-wsn-dashboard-acknowledged-history.png");
    drop(op);
    drop(viewer);
    drop(d);
    let report = rt.block_on(world.finish()).unwrap();
    assert!(!report.alarms.is_empty());
}

/// Zones, a zone's disablement and a walk test on the dashboard: the demo building in three
/// zones; an operator disables one zone and starts a walk test in another through the API;
/// the page shows the zone as disabled, the disablement and test events with their own
/// buttons (screenshot `fire-wsn-dashboard-zones-disabled-test.png`); the End test and Enable
/// buttons end both.
#[test]
fn the_dashboard_shows_zones_disablements_and_a_walk_test() {
    use fire_wsn::detect::Zone;
    let Some((driver, chrome)) = browser() else {
        return;
    };
    let shots = std::env::var_os("FIRE_WSN_SCREENSHOTS")
        .map_or_else(|| crate::site::scratch("screens-zones"), PathBuf::from);
    std::fs::create_dir_all(&shots).unwrap();
    let b = fire_wsn::sim::Building::monastery();
    let of = |prefix: &str| -> Vec<u16> {
        b.nodes
            .iter()
            .filter(|n| n.name.starts_with(prefix))
            .map(|n| n.addr)
            .collect()
    };
    let assembly = of("assembly hall");
    let scripture = of("scripture hall");
    let rest: Vec<u16> = b
        .nodes
        .iter()
        .map(|n| n.addr)
        .filter(|a| !assembly.contains(a) && !scripture.contains(a))
        .collect();
    let rt = tokio::runtime::Runtime::new().unwrap();
    let mut o = DemoOptions::new(ScenarioKind::Normal);
    o.speed = 10.0;
    o.http = Some("127.0.0.1:0".into());
    o.engine.zones = vec![
        Zone {
            name: "assembly-hall".into(),
            nodes: assembly,
            mural: true,
        },
        Zone {
            name: "scripture-hall".into(),
            nodes: scripture,
            mural: false,
        },
        Zone {
            name: "outbuildings".into(),
            nodes: rest,
            mural: false,
        },
    ];
    let world = rt.block_on(World::start(o)).unwrap();
    let http_addr = world.server().http_addr().unwrap().to_string();
    let url = format!("http://{http_addr}/");
    let d = Driver::start(
        &driver,
        chrome,
        crate::site::scratch("chrome-profiles-zones"),
    );
    let op = d.session("operator", 1280, 1100);
    op.login(&url, TOKENS[1]);
    op.wait(
        "return document.querySelectorAll('#zones .zone').length === 3",
        Duration::from_secs(10),
    )
    .expect("three zones on the page");
    let post = |c: Value| {
        let (st, v) = http(
            &http_addr,
            "POST",
            "/api/command",
            Some(&c),
            Some(TOKENS[1]),
        );
        assert_eq!(st, 200, "{v}");
        assert_eq!(v["ok"], true, "{v}");
    };
    post(json!({"cmd": "disable_zone", "zone": "scripture-hall", "reason": "roof works"}));
    post(json!({"cmd": "test", "zone": "assembly-hall", "on": true, "reason": "annual walk test"}));
    op.wait(
        "return document.querySelector('#zones [data-zone=\"scripture-hall\"]').dataset.state === 'disabled' \
         && document.querySelectorAll('#events tr.c-disablement').length > 0 \
         && document.querySelectorAll('#events tr.c-test button.endtest').length === 1",
        Duration::from_secs(10),
    )
    .expect("the disabled zone, its disablements and the walk test on the page");
    assert_eq!(
        op.js("return document.querySelectorAll('.node.s-disabled').length"),
        json!(
            b.nodes
                .iter()
                .filter(|n| n.name.starts_with("scripture hall"))
                .count()
        )
    );
    op.screenshot(&shots, "fire-wsn-dashboard-zones-disabled-test.png");
    op.click("#events tr.c-test button.endtest");
    op.wait(
        "return document.querySelectorAll('#events tr.c-test').length === 0",
        Duration::from_secs(10),
    )
    .expect("the walk test ended from its button");
    op.click("#zones [data-zone=\"scripture-hall\"] button.enable");
    op.wait(
        "return document.querySelector('#zones [data-zone=\"scripture-hall\"]').dataset.state !== 'disabled' \
         && document.querySelectorAll('#events tr.c-disablement').length === 0",
        Duration::from_secs(10),
    )
    .expect("the zone enabled from its button");
    drop(op);
    drop(d);
    rt.block_on(world.finish()).unwrap();
}
