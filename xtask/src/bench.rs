//! `cargo xtask bench [CRATE...]`: our criterion benchmarks and the peers, in one run.
//!
//! For each selected crate with a `benches/` folder: `cargo bench -p <crate>` (criterion writes
//! `target/criterion/**/new/{benchmark,estimates}.json`, which are read back), then the peer
//! script `xtask/peers/<crate>.py` in a virtual environment under `target/peer-venv` with the
//! pinned `xtask/peers/requirements.txt`. A peer script prints a JSON array of
//! `{"id", "ours", "mean_ns", "elements"}` where `ours` names the criterion benchmark it is
//! compared with. A crate's Rust peers are criterion benchmarks behind its `peers` feature,
//! with ids `peer/<name>@<our id>`. The peer script runs twice, before and after ours, and
//! each peer timing is the faster of its two (this VM's slow phases last minutes: one run of
//! `cv2.medianBlur` measured 14.8 ms where the runs around it took 9.8-11.9 ms; the faster
//! peer time keeps the ratios from crediting us with the peer's bad phase; a peer whose
//! inputs our benchmarks write fails before ours on a fresh machine, and then its run after
//! ours alone counts). Results go to
//! `docs/results/bench/<crate>.json`; `docs/results/bench.md` is rebuilt from all of them,
//! with the machine's description. `cargo xtask bench --native CRATE` builds our side with
//! `-C target-cpu=native` into `target/native` and writes `<crate>-native.json`, a section of
//! its own.
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::SystemTime;

use serde_json::{Value, json};

use crate::util::{cargo, read_json, root, run_cmd, write_json};

fn venv_python(root: &Path) -> PathBuf {
    root.join("target/peer-venv/bin/python")
}

/// Creates or updates the peer environment; returns its python.
fn ensure_venv(root: &Path) -> Result<PathBuf, String> {
    let req = root.join("xtask/peers/requirements.txt");
    let want = std::fs::read_to_string(&req).map_err(|e| format!("{}: {e}", req.display()))?;
    let venv = root.join("target/peer-venv");
    let marker = venv.join(".installed");
    if std::fs::read_to_string(&marker).ok().as_deref() == Some(want.as_str()) {
        return Ok(venv_python(root));
    }
    println!(
        "==> creating the peer environment in {} (pinned: {})",
        venv.display(),
        req.display()
    );
    run_cmd(Command::new("python3").args(["-m", "venv"]).arg(&venv))?;
    run_cmd(
        Command::new(venv_python(root))
            .args(["-m", "pip", "install", "--quiet", "-r"])
            .arg(&req),
    )?;
    std::fs::write(&marker, want).map_err(|e| e.to_string())?;
    Ok(venv_python(root))
}

/// Criterion results written after `since`: `full_id → (mean ns, elements)`.
fn criterion_results(dir: &Path, since: SystemTime) -> Vec<(String, f64, Option<f64>)> {
    let mut out = Vec::new();
    for p in crate::util::files_below(dir) {
        if !(p.file_name().is_some_and(|n| n == "benchmark.json")
            && p.parent().is_some_and(|q| q.ends_with("new")))
        {
            continue;
        }
        let fresh = std::fs::metadata(&p)
            .and_then(|m| m.modified())
            .is_ok_and(|m| m >= since);
        if !fresh {
            continue;
        }
        let (Ok(b), Ok(est)) = (
            read_json(&p),
            read_json(&p.with_file_name("estimates.json")),
        ) else {
            continue;
        };
        let id = b["full_id"].as_str().unwrap_or_default().to_string();
        let mean = est["mean"]["point_estimate"].as_f64().unwrap_or(f64::NAN);
        let elements = b["throughput"]["Elements"].as_f64();
        out.push((id, mean, elements));
    }
    out.sort_by(|a, b| a.0.cmp(&b.0));
    out
}

fn machine() -> String {
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .map(|l| l.split(':').nth(1).unwrap_or("").trim().to_string())
        })
        .unwrap_or_else(|| "unknown CPU".into());
    let cores = std::thread::available_parallelism().map_or(0, |n| n.get());
    let rustc = Command::new("rustc")
        .arg("-V")
        .output()
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        .unwrap_or_default();
    format!("{cpu}, {cores} cores; {rustc}")
}

fn fmt_rate(per_s: f64) -> String {
    if per_s >= 1e9 {
        format!("{:.2} G/s", per_s / 1e9)
    } else if per_s >= 1e6 {
        format!("{:.1} M/s", per_s / 1e6)
    } else if per_s >= 1e3 {
        format!("{:.1} k/s", per_s / 1e3)
    } else {
        format!("{per_s:.1} /s")
    }
}

fn render(root: &Path) -> Result<(), String> {
    let dir = root.join("docs/results/bench");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .map(|rd| {
            rd.flatten()
                .map(|e| e.path())
                .filter(|p| p.extension().is_some_and(|x| x == "json"))
                .collect()
        })
        .unwrap_or_default();
    files.sort();
    let mut md = String::from(
        "# Benchmarks\n\nWritten by `cargo xtask bench [CRATE...]`: our criterion benchmarks and the \
         peers' scripts (pinned in `xtask/peers/requirements.txt`) in the same run, before and after \
         ours (each peer timing the faster of the two). Throughput is \
         elements per second (pixels for image kernels, solves for solvers); the ratio is ours / \
         peer (> 1: we are faster). Each crate's section says on which machine it was measured.\n",
    );
    for f in files {
        let v = read_json(&f)?;
        md.push_str(&format!(
            "\n## {}\n\nMachine: {}. Peers: {}. Measured {}.\n\n",
            v["crate"].as_str().unwrap_or("?"),
            v["machine"].as_str().unwrap_or("?"),
            v["peers"].as_str().unwrap_or("none"),
            v["date"].as_str().unwrap_or("?"),
        ));
        md.push_str("| benchmark | ours (mean) | ours (throughput) | peer | peer (mean) | peer (throughput) | ratio |\n|---|---|---|---|---|---|---|\n");
        for r in v["rows"].as_array().into_iter().flatten() {
            let ours_ns = r["mean_ns"].as_f64().unwrap_or(f64::NAN);
            let el = r["elements"].as_f64();
            let tp = |ns: f64| el.map_or("-".into(), |e| fmt_rate(e / ns * 1e9));
            let peers = r["peers"].as_array().cloned().unwrap_or_default();
            if peers.is_empty() {
                md.push_str(&format!(
                    "| {} | {} | {} | - | - | - | - |\n",
                    r["id"].as_str().unwrap_or(""),
                    fmt_ns(ours_ns),
                    tp(ours_ns)
                ));
            }
            for p in peers {
                let pns = p["mean_ns"].as_f64().unwrap_or(f64::NAN);
                md.push_str(&format!(
                    "| {} | {} | {} | {} | {} | {} | {:.2} |\n",
                    r["id"].as_str().unwrap_or(""),
                    fmt_ns(ours_ns),
                    tp(ours_ns),
                    p["id"].as_str().unwrap_or(""),
                    fmt_ns(pns),
                    tp(pns),
                    pns / ours_ns
                ));
            }
        }
        let notes = v["extra"]["notes"].as_array().cloned().unwrap_or_default();
        if !notes.is_empty() {
            md.push_str("\nAlso measured in the same run:\n\n");
            for n in notes {
                md.push_str(&format!(
                    "- {}: {}\n",
                    n["what"].as_str().unwrap_or(""),
                    n["value"].as_str().unwrap_or("")
                ));
            }
        }
    }
    std::fs::write(root.join("docs/results/bench.md"), md).map_err(|e| e.to_string())
}

fn fmt_ns(ns: f64) -> String {
    if ns >= 1e6 {
        format!("{:.2} ms", ns / 1e6)
    } else if ns >= 1e3 {
        format!("{:.2} µs", ns / 1e3)
    } else {
        format!("{ns:.1} ns")
    }
}

fn today() -> String {
    Command::new("date")
        .arg("+%Y-%m-%d")
        .output()
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        .unwrap_or_default()
}

/// Splits `--native` off the crate names.
fn parse_args(args: &[String]) -> (bool, Vec<String>) {
    let native = args.iter().any(|a| a == "--native");
    let crates = args.iter().filter(|a| *a != "--native").cloned().collect();
    (native, crates)
}

/// Runs the selected crates' benchmarks and peers. With `--native` our code is built with
/// `-C target-cpu=native` (in `target/native`, so the default build stays as it is) and the
/// results go to `docs/results/bench/<crate>-native.json`, their own section; the peers run
/// as always, in the same run.
pub fn run(args: &[String]) -> Result<(), String> {
    let (native, args) = parse_args(args);
    let args = &args[..];
    let root = root();
    let target = if native {
        root.join("target/native")
    } else {
        root.join("target")
    };
    let with_benches: Vec<String> = crate::util::crate_names(&root)
        .into_iter()
        .filter(|c| root.join("crates").join(c).join("benches").is_dir())
        .collect();
    for a in args {
        if !with_benches.contains(a) {
            return Err(format!(
                "`{a}` has no benchmarks (crates with benches: {})",
                with_benches.join(", ")
            ));
        }
    }
    let selected: Vec<&String> = with_benches
        .iter()
        .filter(|c| args.is_empty() || args.contains(c))
        .collect();
    let mut python = None;
    for c in selected {
        let script = root.join("xtask/peers").join(format!("{c}.py"));
        let py = if script.is_file() {
            if python.is_none() {
                python = Some(ensure_venv(&root)?);
            }
            python.clone()
        } else {
            None
        };
        // The peer reads inputs our benchmarks write: on a fresh machine they do not exist
        // yet, and only the run after ours counts.
        let before = py.as_ref().and_then(|py| {
            run_peer_script(py, &script, &root)
                .map_err(|e| {
                    println!("==> the peer before ours failed ({e}); its run after ours is used")
                })
                .ok()
        });
        let since = SystemTime::now();
        // A crate's Rust peers (e.g. imageproc) sit behind its `peers` feature, out of the
        // default build; their criterion ids are `peer/<name>@<our id>`.
        let manifest = std::fs::read_to_string(root.join("crates").join(c).join("Cargo.toml"))
            .unwrap_or_default();
        let mut cmd = cargo();
        cmd.args(["bench", "-p", c]);
        if native {
            cmd.env("RUSTFLAGS", "-C target-cpu=native")
                .env("CARGO_TARGET_DIR", &target);
        }
        if manifest
            .lines()
            .any(|l| l.trim_start().starts_with("peers ="))
        {
            cmd.args(["--features", "peers"]);
        }
        run_cmd(&mut cmd)?;
        let (rust_peers, ours): (Vec<_>, Vec<_>) =
            criterion_results(&target.join("criterion"), since)
                .into_iter()
                .partition(|r| r.0.starts_with("peer/"));
        let rust_peer_rows: Vec<Value> = rust_peers
            .iter()
            .filter_map(|(id, ns, el)| {
                let (name, target) = id.strip_prefix("peer/")?.split_once('@')?;
                Some(json!({"id": name, "ours": target, "mean_ns": ns, "elements": el}))
            })
            .collect();
        let mut peer_rows: Vec<Value> = Vec::new();
        let mut peers_desc = "none".to_string();
        if let Some(py) = &py {
            let (desc, second) = run_peer_script(py, &script, &root)?;
            peers_desc = desc;
            peer_rows = match before {
                Some((_, first)) => faster_of(first, &second),
                None => second,
            };
        }
        if !rust_peer_rows.is_empty() {
            peers_desc.push_str("; Rust peers in the same criterion run (feature `peers`)");
            peer_rows.extend(rust_peer_rows);
        }
        let rows: Vec<Value> = ours
            .iter()
            .map(|(id, ns, el)| {
                let peers: Vec<Value> = peer_rows
                    .iter()
                    .filter(|p| p["ours"].as_str() == Some(id))
                    .cloned()
                    .collect();
                json!({"id": id, "mean_ns": ns, "elements": el, "peers": peers})
            })
            .collect();
        for r in &rows {
            let ns = r["mean_ns"].as_f64().unwrap_or(f64::NAN);
            print!("{:<40} {:>12}", r["id"].as_str().unwrap_or(""), fmt_ns(ns));
            for p in r["peers"].as_array().into_iter().flatten() {
                let pns = p["mean_ns"].as_f64().unwrap_or(f64::NAN);
                print!(
                    "   {} {} (ratio {:.2})",
                    p["id"].as_str().unwrap_or(""),
                    fmt_ns(pns),
                    pns / ns
                );
            }
            println!();
        }
        // Figures a criterion mean cannot carry (percentiles): the bench writes them to
        // `target/criterion/<crate>-extra.json` as `{"notes": [{"what", "value"}]}`.
        let extra_path = target.join(format!("criterion/{c}-extra.json"));
        let extra = std::fs::metadata(&extra_path)
            .and_then(|m| m.modified())
            .is_ok_and(|m| m >= since)
            .then(|| read_json(&extra_path).ok())
            .flatten()
            .unwrap_or(Value::Null);
        for n in extra["notes"].as_array().into_iter().flatten() {
            println!(
                "{:<40} {}",
                n["what"].as_str().unwrap_or(""),
                n["value"].as_str().unwrap_or("")
            );
        }
        let dir = root.join("docs/results/bench");
        std::fs::create_dir_all(&dir).map_err(|e| e.to_string())?;
        let (file, section) = if native {
            (
                format!("{c}-native.json"),
                format!("{c} (built with -C target-cpu=native)"),
            )
        } else {
            (format!("{c}.json"), c.to_string())
        };
        write_json(
            &dir.join(file),
            &json!({"crate": section, "machine": machine(), "peers": peers_desc, "date": today(), "rows": rows, "extra": extra}),
        )?;
    }
    render(&root)?;
    println!("wrote docs/results/bench.md");
    Ok(())
}

/// Runs a peer script; returns its description and result rows.
fn run_peer_script(py: &Path, script: &Path, root: &Path) -> Result<(String, Vec<Value>), String> {
    println!("==> {} {}", py.display(), script.display());
    let mut cmd = Command::new(py);
    cmd.arg(script).current_dir(root);
    let v = crate::util::json_output(
        &cmd,
        &script.display().to_string(),
        crate::util::step_timeout(),
    )?;
    Ok((
        v["peers"].as_str().unwrap_or("").to_string(),
        v["results"].as_array().cloned().unwrap_or_default(),
    ))
}

/// The rows of `first` with each `mean_ns` the smaller of its own and that of the row of
/// `second` with the same `ours` and the same id up to its first `;` (a peer may append a
/// verdict on our results there, which the second run, made after ours, has fresh: that
/// row's id is kept); a row missing from `second` keeps its own.
fn faster_of(mut first: Vec<Value>, second: &[Value]) -> Vec<Value> {
    let key = |v: &Value| {
        let id = v["id"].as_str().unwrap_or_default();
        id.split(';').next().unwrap_or(id).to_string()
    };
    for r in &mut first {
        let twin = second
            .iter()
            .find(|q| key(q) == key(r) && q["ours"] == r["ours"]);
        if let (Some(a), Some(q)) = (r["mean_ns"].as_f64(), twin) {
            if let Some(b) = q["mean_ns"].as_f64() {
                r["mean_ns"] = json!(a.min(b));
            }
            r["id"] = q["id"].clone();
        }
    }
    first
}

#[cfg(test)]
mod tests {
    use serde_json::json;

    #[test]
    fn the_faster_peer_timing_is_kept() {
        let row = |id: &str, ours: &str, ns: f64| json!({"id": id, "ours": ours, "mean_ns": ns});
        let first = vec![
            row("cv", "a", 10.0),
            row("cv", "b", 5.0),
            row("x", "a", 7.0),
        ];
        let second = [row("cv", "b", 4.0), row("cv", "a", 12.0)];
        let got = super::faster_of(first, &second);
        assert_eq!(
            got,
            vec![
                row("cv", "a", 10.0),
                row("cv", "b", 4.0),
                row("x", "a", 7.0)
            ]
        );
        // a verdict after `;` may differ between the runs: the second run's is kept
        let first = vec![row("milp (day; ours 1.0)", "a", 9.0)];
        let second = [row("milp (day; ours 2.0)", "a", 11.0)];
        assert_eq!(
            super::faster_of(first, &second),
            vec![row("milp (day; ours 2.0)", "a", 9.0)]
        );
    }

    #[test]
    fn native_flag_is_split_off() {
        let a = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<Vec<_>>();
        assert_eq!(super::parse_args(&a(&[])), (false, vec![]));
        assert_eq!(
            super::parse_args(&a(&["median-denoise", "--native"])),
            (true, a(&["median-denoise"]))
        );
        assert_eq!(
            super::parse_args(&a(&["tof-ais"])),
            (false, a(&["tof-ais"]))
        );
    }
}
