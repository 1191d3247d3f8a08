//! `cargo xtask reproduce [--full] [CRATE...]`: each paper's experiments on the shipped data.
//!
//! A crate registers its experiment in [`EXPERIMENTS`]; each returns a [`Report`], written as
//! `docs/results/<crate>.json` (the numbers) and `docs/results/<crate>.md` (rendered from the
//! same report), with PNG figures beside them. The default run is the one a new user waits
//! for; `--full` adds the long sweeps (every setting of a pipeline on every render, every
//! density), which the default run states it left out.
use std::path::Path;
use std::time::{Duration, Instant};

use crate::report::Report;
use crate::util::root;

/// What a run covers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Scope {
    /// The full sweeps too (`--full`).
    pub full: bool,
}

/// A paper's reproduction.
pub struct Experiment {
    /// The crate.
    pub crate_name: &'static str,
    /// Runs the experiment (figures into the folder); returns the report.
    pub run: fn(&Path, Scope) -> Result<Report, String>,
}

/// Every crate's experiment (core-math has no paper of its own).
pub const EXPERIMENTS: &[Experiment] = &[
    Experiment {
        crate_name: "pose-calib",
        run: crate::experiments::pose_calib::run,
    },
    Experiment {
        crate_name: "ld-thermal",
        run: crate::experiments::ld_thermal::run,
    },
    Experiment {
        crate_name: "median-denoise",
        run: crate::experiments::median_denoise::run,
    },
    Experiment {
        crate_name: "tof-ais",
        run: crate::experiments::tof_ais::run,
    },
    Experiment {
        crate_name: "ev-aggregator",
        run: crate::experiments::ev_aggregator::run,
    },
    Experiment {
        crate_name: "underwater-enhance",
        run: crate::experiments::underwater_enhance::run,
    },
    Experiment {
        crate_name: "fire-wsn",
        run: crate::experiments::fire_wsn::run,
    },
];

/// Progress of a long loop on stdout, with an estimate of the time left (at most one line
/// every few seconds).
pub struct Progress {
    label: String,
    total: usize,
    done: usize,
    start: Instant,
    last: Instant,
}

impl Progress {
    /// A loop of `total` steps.
    pub fn new(label: impl Into<String>, total: usize) -> Self {
        let now = Instant::now();
        Progress {
            label: label.into(),
            total,
            done: 0,
            start: now,
            last: now,
        }
    }

    /// One more step done.
    pub fn step(&mut self) {
        self.done += 1;
        let now = Instant::now();
        if self.done == self.total || now - self.last >= Duration::from_secs(5) {
            self.last = now;
            println!("  {}", self.line(now - self.start));
        }
    }

    fn line(&self, elapsed: Duration) -> String {
        let left = eta(elapsed, self.done, self.total);
        format!(
            "{}: {}/{} after {:.0} s{}",
            self.label,
            self.done,
            self.total,
            elapsed.as_secs_f64(),
            left.map_or(String::new(), |s| format!(", about {s:.0} s left"))
        )
    }
}

/// The time left, by the mean time per step so far; `None` before the first or after the last.
fn eta(elapsed: Duration, done: usize, total: usize) -> Option<f64> {
    (done > 0 && done < total).then(|| elapsed.as_secs_f64() / done as f64 * (total - done) as f64)
}

/// Runs the selected experiments (all when no crate is named).
pub fn run(args: &[String]) -> Result<(), String> {
    let full = args.iter().any(|a| a == "--full");
    let names: Vec<&String> = args.iter().filter(|a| *a != "--full").collect();
    if let Some(flag) = names.iter().find(|a| a.starts_with('-')) {
        return Err(format!(
            "unknown flag `{flag}` (reproduce takes `--full` and crate names)"
        ));
    }
    let out = root().join("docs/results");
    std::fs::create_dir_all(&out).map_err(|e| e.to_string())?;
    let known: Vec<&str> = EXPERIMENTS.iter().map(|e| e.crate_name).collect();
    if let Some(a) = names.iter().find(|a| !known.contains(&a.as_str())) {
        return Err(format!(
            "no experiment registered for `{a}` (registered: {})",
            known.join(", ")
        ));
    }
    let selected: Vec<&Experiment> = EXPERIMENTS
        .iter()
        .filter(|e| names.is_empty() || names.iter().any(|a| *a == e.crate_name))
        .collect();
    let scope = Scope { full };
    let all = Instant::now();
    for (i, e) in selected.iter().enumerate() {
        println!(
            "[{}/{}] reproducing {}{} …",
            i + 1,
            selected.len(),
            e.crate_name,
            if full { " (full)" } else { "" }
        );
        let t = Instant::now();
        let report = (e.run)(&out, scope)?;
        report.check()?;
        let md = report.to_markdown();
        for (ext, body) in [("json", report.to_json()?), ("md", md.clone())] {
            let path = out.join(format!("{}.{ext}", e.crate_name));
            std::fs::write(&path, body).map_err(|err| format!("{}: {err}", path.display()))?;
        }
        println!("{md}");
        println!(
            "[{}/{}] {} done in {:.1} s → docs/results/{}.{{md,json}} ({:.0} s in all)",
            i + 1,
            selected.len(),
            e.crate_name,
            t.elapsed().as_secs_f64(),
            e.crate_name,
            all.elapsed().as_secs_f64()
        );
    }
    Ok(())
}

/// Every registered crate's `<crate>.json` in `dir` parses, is well formed and renders exactly
/// its `<crate>.md`: the committed pages come from the numbers, never edited by hand.
#[cfg(test)]
pub fn check_results(dir: &Path) -> Vec<String> {
    let mut errs = Vec::new();
    for e in EXPERIMENTS {
        let (json, md) = (
            dir.join(format!("{}.json", e.crate_name)),
            dir.join(format!("{}.md", e.crate_name)),
        );
        let (Ok(j), Ok(m)) = (std::fs::read_to_string(&json), std::fs::read_to_string(&md)) else {
            errs.push(format!(
                "{}: {}.json or .md missing",
                dir.display(),
                e.crate_name
            ));
            continue;
        };
        let report: Report = match serde_json::from_str(&j) {
            Ok(r) => r,
            Err(err) => {
                errs.push(format!("{}: {err}", json.display()));
                continue;
            }
        };
        if let Err(err) = report.check() {
            errs.push(err);
        }
        if report.to_markdown() != m {
            errs.push(format!(
                "{} is not the rendering of {} (run `cargo xtask reproduce {}`)",
                md.display(),
                json.display(),
                e.crate_name
            ));
        }
    }
    errs
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_committed_results_are_rendered_from_their_json() {
        let errs = check_results(&root().join("docs/results"));
        assert!(errs.is_empty(), "{}", errs.join("\n"));
    }

    #[test]
    fn an_edited_page_or_a_missing_json_is_caught() {
        let dir = std::env::temp_dir().join(format!("xtask-results-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        for e in EXPERIMENTS {
            let mut r = Report::new(e.crate_name, "t");
            r.text("x");
            std::fs::write(
                dir.join(format!("{}.json", e.crate_name)),
                r.to_json().unwrap(),
            )
            .unwrap();
            std::fs::write(dir.join(format!("{}.md", e.crate_name)), r.to_markdown()).unwrap();
        }
        assert!(check_results(&dir).is_empty());
        std::fs::write(dir.join("pose-calib.md"), "# t\n\ny\n").unwrap();
        std::fs::remove_file(dir.join("tof-ais.json")).unwrap();
        let errs = check_results(&dir);
        std::fs::remove_dir_all(&dir).unwrap();
        assert_eq!(errs.len(), 2, "{errs:?}");
        assert!(
            errs[0].contains("pose-calib.md is not the rendering"),
            "{errs:?}"
        );
        assert!(errs[1].contains("tof-ais.json or .md missing"), "{errs:?}");
    }

    #[test]
    fn the_estimate_is_the_mean_step_times_the_steps_left() {
        assert_eq!(eta(Duration::from_secs(10), 2, 6), Some(20.0));
        assert_eq!(eta(Duration::from_secs(10), 0, 6), None);
        assert_eq!(eta(Duration::from_secs(10), 6, 6), None);
    }

    #[test]
    fn an_unknown_flag_or_crate_is_refused_before_anything_runs() {
        let e = run(&["--fast".to_string()]).unwrap_err();
        assert!(e.contains("unknown flag `--fast`"), "{e}");
        let e = run(&["--full".to_string(), "nope".to_string()]).unwrap_err();
        assert!(e.contains("no experiment registered for `nope`"), "{e}");
    }
}
