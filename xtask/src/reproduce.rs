//! `cargo xtask reproduce [CRATE...]`: each paper's experiments on the shipped data.
//!
//! A crate registers its experiment in [`EXPERIMENTS`]; each writes
//! `docs/results/<crate>.md` (and PNG figures beside it) and returns the Markdown it wrote,
//! which is printed.
use std::path::Path;
use std::time::Instant;

use crate::util::root;

/// A paper's reproduction.
pub struct Experiment {
    /// The crate.
    pub crate_name: &'static str,
    /// Runs the experiment, writing into the results folder; returns the Markdown report.
    pub run: fn(&Path) -> Result<String, String>,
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

/// Runs the selected experiments (all when `args` is empty).
pub fn run(args: &[String]) -> Result<(), String> {
    let out = root().join("docs/results");
    std::fs::create_dir_all(&out).map_err(|e| e.to_string())?;
    let known: Vec<&str> = EXPERIMENTS.iter().map(|e| e.crate_name).collect();
    for a in args {
        if !known.contains(&a.as_str()) {
            return Err(format!(
                "no experiment registered for `{a}` (registered: {})",
                if known.is_empty() {
                    "none yet".to_string()
                } else {
                    known.join(", ")
                }
            ));
        }
    }
    let selected: Vec<&Experiment> = EXPERIMENTS
        .iter()
        .filter(|e| args.is_empty() || args.iter().any(|a| a == e.crate_name))
        .collect();
    if selected.is_empty() {
        println!("reproduce: no paper crate has landed yet; nothing to run");
        return Ok(());
    }
    for (i, e) in selected.iter().enumerate() {
        println!(
            "[{}/{}] reproducing {} …",
            i + 1,
            selected.len(),
            e.crate_name
        );
        let t = Instant::now();
        let md = (e.run)(&out)?;
        let path = out.join(format!("{}.md", e.crate_name));
        std::fs::write(&path, &md).map_err(|err| format!("{}: {err}", path.display()))?;
        println!("{md}");
        println!(
            "[{}/{}] {} done in {:.1} s → {}",
            i + 1,
            selected.len(),
            e.crate_name,
            t.elapsed().as_secs_f64(),
            path.display()
        );
    }
    Ok(())
}
