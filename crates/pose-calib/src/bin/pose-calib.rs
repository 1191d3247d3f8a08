//! `pose-calib`: robot tool orientation from laser-tracker points, JSON in, JSON out.
//!
//! ```text
//! pose-calib solve FILE.json [--method rodrigues|kabsch|horn|default]   (FILE `-` = stdin)
//! pose-calib calibrate-base FILE.json
//! pose-calib completions SHELL
//! ```
//! `solve` takes one request object or an array of them (then prints an array). Exit codes:
//! 0, 1 for bad input (one line on stderr), 2 for a usage error.
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::{CommandFactory, Parser, Subcommand};
use patharg::InputArg;
use pose_calib::io::{CalibrateRequest, SolveRequest, run_calibrate, run_solve};
use pose_calib::solve::Method;

/// Robot tool orientation from laser-tracker points: JSON in, JSON out (see the crate's
/// docs/pose-calib.md for the fields).
#[derive(Parser)]
#[command(name = "pose-calib", version, about)]
struct Cli {
    #[command(subcommand)]
    verb: Verb,
}

#[derive(Subcommand)]
enum Verb {
    /// Solve one request object, or an array of them (prints an array).
    Solve {
        /// The request JSON; `-` reads standard input.
        file: InputArg,
        /// rodrigues (the paper), kabsch, horn, or default (exact at every angle).
        #[arg(long)]
        method: Option<Method>,
    },
    /// Calibrate the base frame (`R_B^L`, `t_B^L`) from tool-centre positions.
    CalibrateBase {
        /// The request JSON; `-` reads standard input.
        file: InputArg,
    },
    /// Print a shell completion script.
    Completions {
        /// bash, zsh, fish, elvish or powershell.
        shell: clap_complete::Shell,
    },
}

fn read(file: &InputArg) -> Result<String> {
    file.read_to_string()
        .with_context(|| format!("cannot read {file}"))
}

fn run(cli: Cli) -> Result<String> {
    match cli.verb {
        Verb::Solve { file, method } => {
            let v: serde_json::Value = serde_json::from_str(&read(&file)?)
                .with_context(|| format!("{file}: invalid JSON"))?;
            let out = if let serde_json::Value::Array(items) = v {
                let mut res = Vec::with_capacity(items.len());
                for (i, item) in items.into_iter().enumerate() {
                    let req: SolveRequest =
                        serde_json::from_value(item).with_context(|| format!("item {i}"))?;
                    res.push(run_solve(&req, method).with_context(|| format!("item {i}"))?);
                }
                serde_json::to_string_pretty(&res)?
            } else {
                let req: SolveRequest =
                    serde_json::from_value(v).with_context(|| format!("{file}"))?;
                serde_json::to_string_pretty(&run_solve(&req, method)?)?
            };
            Ok(out)
        }
        Verb::CalibrateBase { file } => {
            let req: CalibrateRequest =
                serde_json::from_str(&read(&file)?).with_context(|| format!("{file}"))?;
            Ok(serde_json::to_string_pretty(&run_calibrate(&req)?)?)
        }
        Verb::Completions { shell } => {
            let mut out = Vec::new();
            clap_complete::generate(shell, &mut Cli::command(), "pose-calib", &mut out);
            Ok(String::from_utf8(out)?)
        }
    }
}

fn main() -> ExitCode {
    match run(Cli::parse()) {
        Ok(s) => {
            println!("{}", s.trim_end());
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("pose-calib: {}", format!("{e:#}").replace('\n', " "));
            ExitCode::FAILURE
        }
    }
}
