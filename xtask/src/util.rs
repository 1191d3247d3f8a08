//! Small helpers shared by the verbs.
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

/// A shipped test image (`testdata/images/<name>.png`) as 8-bit gray (Rec. 709 luma for
/// colour ones).
pub fn gray_test_image(name: &str) -> Result<image::GrayImage, String> {
    let p = root().join(format!("testdata/images/{name}.png"));
    image::open(&p)
        .map(|i| i.to_luma8())
        .map_err(|e| format!("{}: {e}", p.display()))
}

/// The workspace root (the parent of `xtask/`).
pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("xtask sits in the workspace root")
        .to_path_buf()
}

/// The crate folders under `crates/`, sorted.
pub fn crate_names(root: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(root.join("crates"))
        .map(|rd| {
            rd.filter_map(|e| e.ok())
                .filter(|e| e.path().join("Cargo.toml").is_file())
                .filter_map(|e| e.file_name().into_string().ok())
                .collect()
        })
        .unwrap_or_default();
    v.sort();
    v
}

/// How long one step may run before it is stopped: a stuck browser, broker or solver fails
/// the step within minutes instead of hanging CI (`XTASK_STEP_TIMEOUT` seconds overrides it).
pub fn step_timeout() -> std::time::Duration {
    let secs = std::env::var("XTASK_STEP_TIMEOUT")
        .ok()
        .and_then(|s| s.parse::<u64>().ok())
        .unwrap_or(30 * 60);
    std::time::Duration::from_secs(secs)
}

/// Runs a command in the root, echoing it, failing on a non-zero exit or after
/// [`step_timeout`] (then its whole process group is killed: test binaries, browsers, brokers).
pub fn run_cmd(cmd: &mut Command) -> Result<(), String> {
    run_cmd_within(cmd, step_timeout())
}

/// `cmd` under coreutils' `timeout`: it runs the command in its own process group and, past
/// `limit`, stops the whole group (TERM, then KILL 30 s later); the exit status then says so
/// ([`timed_out`]). With `foreground` it stays in the caller's group instead, so that Ctrl-C
/// at a terminal still reaches it (a timeout then stops the command itself only).
pub fn within(cmd: &Command, limit: std::time::Duration, foreground: bool) -> Command {
    let mut timed = Command::new("timeout");
    if foreground {
        timed.arg("--foreground");
    }
    timed
        .arg("--kill-after=30")
        .arg(format!("{:.3}", limit.as_secs_f64()))
        .arg(cmd.get_program())
        .args(cmd.get_args());
    for (k, v) in cmd.get_envs() {
        match v {
            Some(v) => timed.env(k, v),
            None => timed.env_remove(k),
        };
    }
    if let Some(d) = cmd.get_current_dir() {
        timed.current_dir(d);
    }
    timed
}

/// Whether a command run through [`within`] was stopped at its deadline.
pub fn timed_out(status: std::process::ExitStatus) -> bool {
    matches!(status.code(), Some(124) | Some(137))
}

/// [`run_cmd`] with an explicit deadline (through [`within`]; in the foreground at a terminal).
pub fn run_cmd_within(cmd: &mut Command, limit: std::time::Duration) -> Result<(), String> {
    let shown = format!("{cmd:?}").replace('"', "");
    println!("==> {shown}");
    let t = Instant::now();
    if cmd.get_current_dir().is_none() {
        cmd.current_dir(root());
    }
    let foreground = std::io::IsTerminal::is_terminal(&std::io::stdin());
    let status = within(cmd, limit, foreground)
        .status()
        .map_err(|e| format!("cannot start {shown}: {e}"))?;
    println!("    ({:.1} s)", t.elapsed().as_secs_f64());
    if status.success() {
        Ok(())
    } else if timed_out(status) {
        Err(format!(
            "`{shown}` still running after {} s: stopped (XTASK_STEP_TIMEOUT)",
            limit.as_secs()
        ))
    } else {
        Err(format!("`{shown}` failed with {status}"))
    }
}

/// `cargo` as the toolchain that runs xtask would call it.
pub fn cargo() -> Command {
    Command::new(std::env::var("CARGO").unwrap_or_else(|_| "cargo".into()))
}

/// An error as the one-line message the verbs report (for `map_err` on any crate's error).
pub fn err(e: impl std::fmt::Display) -> String {
    e.to_string()
}

/// Runs `cmd` under [`within`] (`limit`, its own process group) and parses its standard
/// output as JSON; a failure, a timeout or bad JSON is an error naming `what`, with the
/// command's standard error.
pub fn json_output(
    cmd: &Command,
    what: &str,
    limit: std::time::Duration,
) -> Result<serde_json::Value, String> {
    let o = within(cmd, limit, false)
        .output()
        .map_err(|e| format!("cannot run {what}: {e}"))?;
    if !o.status.success() {
        return Err(format!(
            "{what} {}: {}",
            if timed_out(o.status) {
                "timed out"
            } else {
                "failed"
            },
            String::from_utf8_lossy(&o.stderr).trim()
        ));
    }
    serde_json::from_slice(&o.stdout).map_err(|e| format!("{what}: bad JSON: {e}"))
}

/// Cargo's target folder (`CARGO_TARGET_DIR` or `target/` in the root).
pub fn target_dir() -> PathBuf {
    std::env::var_os("CARGO_TARGET_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| root().join("target"))
}

/// Reads a JSON file.
pub fn read_json(path: &Path) -> Result<serde_json::Value, String> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    serde_json::from_str(&text).map_err(|e| format!("{}: invalid JSON: {e}", path.display()))
}

/// Writes pretty JSON with a trailing newline.
pub fn write_json(path: &Path, v: &serde_json::Value) -> Result<(), String> {
    let mut s = serde_json::to_string_pretty(v).map_err(|e| e.to_string())?;
    s.push('\n');
    std::fs::write(path, s).map_err(|e| format!("cannot write {}: {e}", path.display()))
}

/// Every file below `dir` (recursively; unreadable folders are skipped), unsorted.
pub fn files_below(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        let Ok(rd) = std::fs::read_dir(&d) else {
            continue;
        };
        for e in rd.flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.push(p);
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn json_output_parses_stdout_and_names_a_failure() {
        let sh = |script: &str| {
            let mut c = Command::new("sh");
            c.args(["-c", script]);
            c
        };
        let limit = std::time::Duration::from_secs(20);
        let v = json_output(&sh(r#"echo '{"a": 1}'"#), "ok", limit).unwrap();
        assert_eq!(v["a"], 1);
        let e = json_output(&sh("echo oops >&2; exit 3"), "tool", limit).unwrap_err();
        assert_eq!(e, "tool failed: oops");
        let e = json_output(&sh("echo not-json"), "tool", limit).unwrap_err();
        assert!(e.starts_with("tool: bad JSON"), "{e}");
        let e = json_output(
            &sh("sleep 5"),
            "slow",
            std::time::Duration::from_millis(200),
        );
        assert!(e.unwrap_err().starts_with("slow timed out"));
    }

    #[test]
    fn a_step_past_its_deadline_is_stopped() {
        let t = Instant::now();
        let pidfile = std::env::temp_dir().join(format!("xtask-timeout-{}", std::process::id()));
        let script = format!("sleep 30 & echo $! > {}; sleep 30", pidfile.display());
        let e = run_cmd_within(
            Command::new("sh").args(["-c", &script]),
            std::time::Duration::from_millis(500),
        )
        .unwrap_err();
        assert!(e.contains("still running after"), "{e}");
        assert!(t.elapsed().as_secs() < 10);
        // the command's own child went with it
        let pid = std::fs::read_to_string(&pidfile).unwrap();
        std::thread::sleep(std::time::Duration::from_millis(200));
        // gone, or a zombie left for init to reap
        let stat =
            std::fs::read_to_string(format!("/proc/{}/stat", pid.trim())).unwrap_or_default();
        let alive = stat
            .rsplit_once(") ")
            .is_some_and(|(_, rest)| !rest.starts_with('Z'));
        assert!(!alive, "the background child {pid} survived the timeout");
        std::fs::remove_file(pidfile).unwrap();
        assert!(
            run_cmd_within(
                &mut Command::new("true"),
                std::time::Duration::from_secs(30)
            )
            .is_ok()
        );
        assert!(
            run_cmd_within(
                &mut Command::new("false"),
                std::time::Duration::from_secs(30)
            )
            .is_err()
        );
    }
}
