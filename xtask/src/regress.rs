//! `cargo xtask regress [--bless] [CRATE...]`.
//!
//! A case is a folder `testdata/<crate>/<case>/` with
//! - `case.json`: `{"kind": K, "tolerance": T, "peer": P?, "note": ...?}`;
//! - `input.json` (optional): what the case kind reads;
//! - `expected.json`: the recorded output.
//!
//! The kind `K` of crate `<crate>` is looked up in [`crate::cases::KINDS`] (the one place a
//! crate registers its cases), run on the input, and its output compared with the expectation
//! number by number: `|a − b| ≤ T·max(1, |a|, |b|)`; other JSON values must be equal. A case
//! with a `peer` records another program's output (SciPy, NumPy, …): `--bless` never rewrites
//! it; regenerate it with the script beside it.
use std::path::{Path, PathBuf};

use serde_json::Value;

use crate::util::{read_json, root, write_json};

/// One difference between expectation and output.
#[derive(Debug, Clone, PartialEq)]
pub struct Diff {
    /// JSON path, e.g. `$.matrices[3][1][2]`.
    pub path: String,
    /// What was recorded.
    pub expected: String,
    /// What was computed.
    pub got: String,
}

/// Compares two JSON values within a tolerance, appending every difference (at most `limit`).
pub fn compare(expected: &Value, got: &Value, tol: f64, path: &str, out: &mut Vec<Diff>) {
    let mut push = |e: String, g: String| {
        out.push(Diff {
            path: path.to_string(),
            expected: e,
            got: g,
        })
    };
    match (expected, got) {
        (Value::Number(a), Value::Number(b)) => {
            let (a, b) = (
                a.as_f64().unwrap_or(f64::NAN),
                b.as_f64().unwrap_or(f64::NAN),
            );
            let scale = 1f64.max(a.abs()).max(b.abs());
            let diff = (a - b).abs();
            if diff.is_nan() || diff > tol * scale {
                push(
                    format!("{a:e}"),
                    format!("{b:e} (|Δ| = {:.3e})", (a - b).abs()),
                );
            }
        }
        (Value::Array(a), Value::Array(b)) => {
            if a.len() != b.len() {
                push(
                    format!("{} elements", a.len()),
                    format!("{} elements", b.len()),
                );
                return;
            }
            for (i, (x, y)) in a.iter().zip(b).enumerate() {
                compare(x, y, tol, &format!("{path}[{i}]"), out);
            }
        }
        (Value::Object(a), Value::Object(b)) => {
            for (k, x) in a {
                match b.get(k) {
                    Some(y) => compare(x, y, tol, &format!("{path}.{k}"), out),
                    None => out.push(Diff {
                        path: format!("{path}.{k}"),
                        expected: short(x),
                        got: "(missing)".into(),
                    }),
                }
            }
            for k in b.keys().filter(|k| !a.contains_key(*k)) {
                out.push(Diff {
                    path: format!("{path}.{k}"),
                    expected: "(missing)".into(),
                    got: short(&b[k]),
                });
            }
        }
        (a, b) if a == b => {}
        (a, b) => push(short(a), short(b)),
    }
}

fn short(v: &Value) -> String {
    let s = v.to_string();
    if s.len() > 60 {
        format!("{}…", &s[..60])
    } else {
        s
    }
}

/// The outcome of one case.
#[derive(Debug)]
pub struct Outcome {
    /// `<crate>/<case>`.
    pub name: String,
    /// Differences (empty = pass).
    pub diffs: Vec<Diff>,
    /// An error that kept the case from running.
    pub error: Option<String>,
    /// Whether `--bless` rewrote the expectation.
    pub blessed: bool,
}

/// Every case folder of the selected crates (all when `crates` is empty), sorted.
pub fn case_dirs(testdata: &Path, crates: &[String]) -> Vec<(String, PathBuf)> {
    let mut out = Vec::new();
    let Ok(rd) = std::fs::read_dir(testdata) else {
        return out;
    };
    let mut crate_dirs: Vec<PathBuf> = rd.filter_map(|e| e.ok().map(|e| e.path())).collect();
    crate_dirs.sort();
    for cd in crate_dirs.into_iter().filter(|p| p.is_dir()) {
        let cname = cd.file_name().unwrap().to_string_lossy().to_string();
        if !crates.is_empty() && !crates.contains(&cname) {
            continue;
        }
        let mut cases: Vec<PathBuf> = std::fs::read_dir(&cd)
            .map(|rd| rd.filter_map(|e| e.ok().map(|e| e.path())).collect())
            .unwrap_or_default();
        cases.sort();
        for c in cases {
            if c.join("case.json").is_file() {
                out.push((cname.clone(), c));
            }
        }
    }
    out
}

/// Runs one case folder.
pub fn run_case(crate_name: &str, dir: &Path, bless: bool) -> Outcome {
    let name = format!(
        "{crate_name}/{}",
        dir.file_name().unwrap_or_default().to_string_lossy()
    );
    let mut outcome = Outcome {
        name,
        diffs: Vec::new(),
        error: None,
        blessed: false,
    };
    let res = (|| -> Result<(), String> {
        let case = read_json(&dir.join("case.json"))?;
        let kind = case["kind"]
            .as_str()
            .ok_or("case.json has no string `kind`")?;
        let tol = case["tolerance"]
            .as_f64()
            .ok_or("case.json has no numeric `tolerance`")?;
        let input_path = dir.join("input.json");
        let input = if input_path.is_file() {
            read_json(&input_path)?
        } else {
            Value::Null
        };
        let k = crate::cases::find(crate_name, kind)
            .ok_or_else(|| format!("no case kind `{kind}` registered for crate `{crate_name}`"))?;
        let got = (k.run)(&input)?;
        let expected_path = dir.join("expected.json");
        // A peer's recording is compared even under --bless: it is never ours to rewrite.
        if bless && case.get("peer").is_none() {
            write_json(&expected_path, &got)?;
            outcome.blessed = true;
            return Ok(());
        }
        let expected = read_json(&expected_path)?;
        compare(&expected, &got, tol, "$", &mut outcome.diffs);
        Ok(())
    })();
    if let Err(e) = res {
        outcome.error = Some(e);
    }
    outcome
}

/// Runs the selected cases, prints the diffs, fails if any case moved.
pub fn run(crates: &[String], bless: bool) -> Result<(), String> {
    let root = root();
    let known = crate::util::crate_names(&root);
    if let Some(bad) = crates.iter().find(|c| !known.contains(c)) {
        return Err(format!(
            "unknown crate `{bad}` (known: {})",
            known.join(", ")
        ));
    }
    let dirs = case_dirs(&root.join("testdata"), crates);
    let (mut passed, mut failed) = (0, 0);
    for (c, d) in &dirs {
        let o = run_case(c, d, bless);
        if let Some(e) = &o.error {
            failed += 1;
            println!("FAIL {}: {e}", o.name);
        } else if o.blessed {
            passed += 1;
            println!("bless {}", o.name);
        } else if o.diffs.is_empty() {
            passed += 1;
            println!("ok   {}", o.name);
        } else {
            failed += 1;
            println!("FAIL {}: {} values moved", o.name, o.diffs.len());
            for d in o.diffs.iter().take(20) {
                println!("       {}: expected {}, got {}", d.path, d.expected, d.got);
            }
            if o.diffs.len() > 20 {
                println!("       … and {} more", o.diffs.len() - 20);
            }
        }
    }
    println!("regress: {passed} passed, {failed} failed");
    if failed > 0 {
        Err(format!("{failed} regression case(s) failed"))
    } else if dirs.is_empty() {
        Err("no regression cases found".into())
    } else {
        Ok(())
    }
}

/// Parses `[--bless] [CRATE...]`.
pub fn run_cli(args: &[String]) -> Result<(), String> {
    let bless = args.iter().any(|a| a == "--bless");
    let crates: Vec<String> = args.iter().filter(|a| *a != "--bless").cloned().collect();
    if let Some(f) = crates.iter().find(|a| a.starts_with('-')) {
        return Err(format!("unknown flag `{f}`"));
    }
    run(&crates, bless)
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn compare_reports_paths_and_respects_tolerance() {
        let e = json!({"a": [1.0, 2.0, 3.0], "b": "x", "c": {"d": 1e6}});
        let g = json!({"a": [1.0, 2.0000001, 3.5], "b": "y", "c": {"d": 1.0000001e6}});
        let mut d = Vec::new();
        compare(&e, &g, 1e-6, "$", &mut d);
        let paths: Vec<&str> = d.iter().map(|d| d.path.as_str()).collect();
        assert_eq!(paths, vec!["$.a[2]", "$.b"]);
        let mut d = Vec::new();
        compare(&json!([1, 2]), &json!([1]), 0.0, "$", &mut d);
        assert_eq!(d.len(), 1);
        let mut d = Vec::new();
        compare(&json!({"x": 1}), &json!({"y": 1}), 0.0, "$", &mut d);
        assert_eq!(d.len(), 2, "missing on both sides");
    }

    #[test]
    fn every_shipped_case_has_a_registered_kind() {
        for (c, d) in case_dirs(&root().join("testdata"), &[]) {
            let case = read_json(&d.join("case.json")).unwrap();
            let kind = case["kind"].as_str().unwrap();
            assert!(
                crate::cases::find(&c, kind).is_some(),
                "{}: kind {kind} not registered",
                d.display()
            );
        }
    }
}
