//! `pose-calib`: robot tool orientation from laser-tracker points, JSON in, JSON out.
//!
//! ```text
//! pose-calib solve FILE.json [--method rodrigues|kabsch|horn|default]   (FILE `-` = stdin)
//! pose-calib calibrate-base FILE.json
//! ```
//! `solve` takes one request object or an array of them (then prints an array). Bad input:
//! a one-line reason on stderr and exit code 1 (2 for a usage error).
use std::io::Read;
use std::process::ExitCode;

use core_math::cli;
use pose_calib::io::{CalibrateRequest, SolveRequest, run_calibrate, run_solve};
use pose_calib::solve::Method;

const USAGE: &str = "usage: pose-calib solve FILE.json [--method rodrigues|kabsch|horn|default]
       pose-calib calibrate-base FILE.json
FILE may be `-` for standard input. See docs/pose-calib.md for the JSON fields.";

fn read_input(path: &str) -> Result<String, String> {
    if path == "-" {
        let mut s = String::new();
        std::io::stdin()
            .read_to_string(&mut s)
            .map_err(|e| format!("cannot read standard input: {e}"))?;
        Ok(s)
    } else {
        std::fs::read_to_string(path).map_err(|e| format!("cannot read {path}: {e}"))
    }
}

fn solve_cmd(args: &[String]) -> Result<String, String> {
    let mut file = None;
    let mut method = None;
    let mut it = args.iter();
    while let Some(a) = it.next() {
        match a.as_str() {
            "--method" => {
                let v = it.next().ok_or("--method needs a value")?;
                method = Some(v.parse::<Method>()?);
            }
            f if file.is_none() && (f == "-" || !f.starts_with('-')) => file = Some(f.to_string()),
            other => return Err(format!("unexpected argument `{other}`")),
        }
    }
    let file = file.ok_or("solve needs a FILE (or - for stdin)")?;
    let text = read_input(&file)?;
    let v: serde_json::Value =
        serde_json::from_str(&text).map_err(|e| format!("{file}: invalid JSON: {e}"))?;
    let out = if let serde_json::Value::Array(items) = v {
        let mut res = Vec::with_capacity(items.len());
        for (i, item) in items.into_iter().enumerate() {
            let req: SolveRequest =
                serde_json::from_value(item).map_err(|e| format!("item {i}: {e}"))?;
            res.push(run_solve(&req, method).map_err(|e| format!("item {i}: {e}"))?);
        }
        serde_json::to_string_pretty(&res)
    } else {
        let req: SolveRequest = serde_json::from_value(v).map_err(|e| format!("{file}: {e}"))?;
        serde_json::to_string_pretty(&run_solve(&req, method).map_err(|e| e.to_string())?)
    };
    out.map_err(|e| e.to_string())
}

fn calibrate_cmd(args: &[String]) -> Result<String, String> {
    let [file] = args else {
        return Err("calibrate-base needs exactly one FILE".into());
    };
    let text = read_input(file)?;
    let req: CalibrateRequest = serde_json::from_str(&text).map_err(|e| format!("{file}: {e}"))?;
    serde_json::to_string_pretty(&run_calibrate(&req).map_err(|e| e.to_string())?)
        .map_err(|e| e.to_string())
}

fn main() -> ExitCode {
    cli::run(
        "pose-calib",
        USAGE,
        &[
            ("solve", |a| solve_cmd(&a.into_inner())),
            ("calibrate-base", |a| calibrate_cmd(&a.into_inner())),
        ],
    )
}
