//! A real Mosquitto broker on loopback for the MQTT tests and the benchmark (Debian's
//! `mosquitto`, which `.ci/run` installs): its own port, configuration and persistence
//! directory; killed on drop.
#![allow(dead_code)]
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// The broker binary: `$MOSQUITTO` or Debian's path, if it exists.
pub fn binary() -> Option<PathBuf> {
    let p = std::env::var_os("MOSQUITTO")
        .map_or_else(|| PathBuf::from("/usr/sbin/mosquitto"), PathBuf::from);
    p.exists().then_some(p)
}

/// A running broker.
pub struct Broker {
    child: Option<Child>,
    bin: PathBuf,
    conf: PathBuf,
    /// `127.0.0.1:PORT`.
    pub addr: String,
}

impl Drop for Broker {
    fn drop(&mut self) {
        self.kill();
    }
}

impl Broker {
    /// Starts a broker keeping its state in `dir` (sessions and queued QoS 1 messages survive
    /// a restart; saved every second and on a clean stop).
    pub fn start(bin: &Path, dir: &Path) -> Broker {
        Self::start_with(bin, dir, "")
    }

    /// [`Broker::start`] with `listener` lines added for its one listener (TLS files, say).
    pub fn start_with(bin: &Path, dir: &Path, listener: &str) -> Broker {
        std::fs::create_dir_all(dir).unwrap();
        let port = std::net::TcpListener::bind("127.0.0.1:0")
            .unwrap()
            .local_addr()
            .unwrap()
            .port();
        let conf = dir.join("mosquitto.conf");
        // started as root, Mosquitto switches to user `mosquitto`, which cannot read the test's
        // key files or write its persistence directory: stay the user we are
        let user = std::env::var("USER").unwrap_or_else(|_| "root".into());
        // anonymous clients unless the extra lines say otherwise
        let anonymous = if listener.contains("allow_anonymous") {
            ""
        } else {
            "allow_anonymous true\n"
        };
        std::fs::write(
            &conf,
            format!(
                "user {user}\nlistener {port} 127.0.0.1\n{listener}{anonymous}persistence true\n\
                 persistence_location {}/\nautosave_interval 1\nmax_queued_messages 1000000\n\
                 max_inflight_messages 100\nset_tcp_nodelay true\nlog_dest file {}\n\
                 log_type error\nlog_type warning\nlog_type notice\n",
                dir.display(),
                dir.join("mosquitto.log").display()
            ),
        )
        .unwrap();
        let mut b = Broker {
            child: None,
            bin: bin.to_path_buf(),
            conf,
            addr: format!("127.0.0.1:{port}"),
        };
        b.restart();
        b
    }

    /// Kills the broker at once (SIGKILL: no final save).
    pub fn kill(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }

    /// Starts it again on the same port and state; waits until it accepts connections.
    pub fn restart(&mut self) {
        self.kill();
        let child = Command::new(&self.bin)
            .arg("-c")
            .arg(&self.conf)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("start mosquitto");
        self.child = Some(child);
        let until = Instant::now() + Duration::from_secs(10);
        while std::net::TcpStream::connect(&self.addr).is_err() {
            if Instant::now() >= until {
                // its log says why (a bad certificate, a port taken, a permission)
                let log = self.conf.with_file_name("mosquitto.log");
                panic!(
                    "mosquitto did not listen on {} within 10 s; {}:\n{}",
                    self.addr,
                    log.display(),
                    std::fs::read_to_string(&log).unwrap_or_default()
                );
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}
