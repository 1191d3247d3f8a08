//! `cargo xtask ci`: everything CI checks, in one command (the README's test command).
use std::time::Instant;

use crate::util::{cargo, run_cmd};

/// The features that turn on optional backends, tested in their own run.
const OPTIONAL_BACKENDS: &str = "ev-aggregator/highs,fire-wsn/mqtt-tls";

/// The property tests' seed in CI (any fixed value; changing it explores other cases).
const PROPTEST_SEED: u64 = 20261218;

/// Runs every check in order, stopping at the first failure.
pub fn run(args: &[String]) -> Result<(), String> {
    if let Some(a) = args.first() {
        return Err(format!("`ci` takes no arguments, got `{a}`"));
    }
    let t = Instant::now();
    // Property tests draw their cases from this seed unless the caller set one, so a CI run is
    // reproducible: a failure found here fails again on the same commit. Local `cargo test`
    // keeps proptest's fresh seed per run, which keeps exploring.
    let seed = std::env::var("PROPTEST_RNG_SEED").unwrap_or_else(|_| PROPTEST_SEED.to_string());
    println!("==> property tests seeded with PROPTEST_RNG_SEED={seed}");
    let test = |args: &[&str]| {
        let mut c = cargo();
        c.args(args).env("PROPTEST_RNG_SEED", &seed);
        run_cmd(&mut c)
    };
    run_cmd(cargo().args(["fmt", "--all", "--", "--check"]))?;
    run_cmd(cargo().args([
        "clippy",
        "--workspace",
        "--all-targets",
        "--",
        "-D",
        "warnings",
    ]))?;
    test(&["test", "--workspace"])?;
    // The optional backends, in one run with the workspace's feature set plus theirs (a
    // `-p CRATE --features F` run would rebuild every dependency under other features):
    // ev-aggregator's day MILP through HiGHS (`highs` builds HiGHS from source with cmake and
    // libclang, which `.ci/run` installs; checked against an exact dynamic programme and
    // SLR's bracket), fire-wsn's MQTT over TLS (`mqtt-tls`, against a Mosquitto TLS listener
    // with certificates made by openssl) and its plain MQTT test again with it
    test(&[
        "test",
        "--workspace",
        "--features",
        OPTIONAL_BACKENDS,
        "--test",
        "it",
        "--",
        "milp",
        "slr_profit",
        "mqtt::",
    ])?;
    // fire-wsn's flood test loads both cores: alone, after the others, so that neither its
    // latency figures nor the other tests' timings suffer from the overlap (the workspace's
    // features: nothing is rebuilt)
    test(&[
        "test",
        "--workspace",
        "--test",
        "it",
        "--",
        "--ignored",
        "attacks::",
    ])?;
    run_cmd(
        cargo()
            .args(["doc", "--workspace", "--no-deps"])
            .env("RUSTDOCFLAGS", "-D warnings"),
    )?;
    // Every crate packages as crates.io would take it (nothing read from outside its folder,
    // the metadata complete) and builds from its package alone; no publishing. The packaged
    // crates build without the workspace's profiles: unoptimised and without debug info is the
    // quickest build that proves they compile.
    run_cmd(
        cargo()
            .args([
                "package",
                "--workspace",
                "--exclude",
                "xtask",
                "--allow-dirty",
            ])
            .env("CARGO_PROFILE_DEV_DEBUG", "0"),
    )?;
    // fire-wsn's frames and detection without tokio, SQLite, axum or MQTT, and a gateway or
    // a server alone: each builds warning-free
    for features in ["", "gateway", "server"] {
        run_cmd(
            cargo()
                .args(["clippy", "-p", "fire-wsn", "--no-default-features"])
                .args(["--features", features, "--", "-D", "warnings"]),
        )?;
    }
    // The controllers must build for a microcontroller: core-math and ld-thermal's firmware
    // without `std`.
    for krate in ["core-math", "ld-thermal"] {
        run_cmd(cargo().args(["check", "-p", krate, "--no-default-features"]))?;
    }
    println!("==> cli");
    crate::clicheck::run(&[])?;
    println!("==> regress");
    crate::regress::run(&[], false)?;
    println!(
        "ci: all checks passed in {:.0} s",
        t.elapsed().as_secs_f64()
    );
    Ok(())
}

/// The README's table of each crate's dependencies without default features
/// (`| `crate` | a, b, c | N |`): crate → (direct dependencies, crates in the whole tree).
#[cfg(test)]
fn readme_deps(readme: &str) -> Vec<(String, Vec<String>, usize)> {
    readme
        .lines()
        .skip_while(|l| !l.starts_with("## Minimal dependencies"))
        .filter_map(|l| {
            let cells: Vec<&str> = l
                .trim()
                .trim_matches('|')
                .split('|')
                .map(str::trim)
                .collect();
            let [name, deps, total] = cells[..] else {
                return None;
            };
            let name = name.strip_prefix('`')?.strip_suffix('`')?;
            let mut deps: Vec<String> = deps
                .split(',')
                .map(|d| d.trim().to_string())
                .filter(|d| !d.is_empty() && d != "–")
                .collect();
            deps.sort();
            Some((name.to_string(), deps, total.parse().ok()?))
        })
        .collect()
}

/// Each crate's dependencies with no default features (`cargo tree -e normal
/// --no-default-features`) must be the README's: a new dependency of the library core is a
/// decision written down, not an accident of a feature. Run by the test below.
#[cfg(test)]
fn minimal_deps() -> Result<(), String> {
    let root = crate::util::root();
    let listed = readme_deps(&std::fs::read_to_string(root.join("README.md")).unwrap_or_default());
    let tree = |krate: &str, depth: Option<&str>| -> Result<Vec<String>, String> {
        let mut c = cargo();
        c.args([
            "tree",
            "-q",
            "-e",
            "normal",
            "--no-default-features",
            "-p",
            krate,
        ]);
        c.args(["--prefix", "none", "--format", "{p}"]);
        if let Some(d) = depth {
            c.args(["--depth", d]);
        }
        let out = c
            .current_dir(&root)
            .output()
            .map_err(|e| format!("cargo tree: {e}"))?;
        if !out.status.success() {
            return Err(format!(
                "cargo tree -p {krate}: {}",
                String::from_utf8_lossy(&out.stderr)
            ));
        }
        let mut v: Vec<String> = String::from_utf8_lossy(&out.stdout)
            .lines()
            .filter_map(|l| l.split_whitespace().next().map(str::to_string))
            .collect();
        v.sort();
        v.dedup();
        Ok(v)
    };
    let mut errs = Vec::new();
    for krate in crate::util::crate_names(&root) {
        let Some((_, want, want_total)) = listed.iter().find(|(n, _, _)| *n == krate) else {
            errs.push(format!(
                "{krate}: not in the README's \"Minimal dependencies\" table"
            ));
            continue;
        };
        let direct: Vec<String> = tree(&krate, Some("1"))?
            .into_iter()
            .filter(|d| *d != krate)
            .collect();
        let total = tree(&krate, None)?.len();
        if direct != *want || total != *want_total {
            errs.push(format!(
                "{krate}: without default features it depends on {} ({total} crates in the tree); the README lists {} ({want_total})",
                direct.join(", "),
                want.join(", ")
            ));
        }
    }
    if errs.is_empty() {
        Ok(())
    } else {
        Err(errs.join("\n"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_readme_lists_each_crates_minimal_dependencies() {
        minimal_deps().unwrap();
    }

    #[test]
    fn the_readme_table_parses() {
        let t = "x\n## Minimal dependencies\n\n| crate | direct | tree |\n|---|---|---|\n| `a` | z, y | 9 |\n| `b` | – | 1 |\n";
        assert_eq!(
            readme_deps(t),
            vec![
                ("a".to_string(), vec!["y".to_string(), "z".to_string()], 9),
                ("b".to_string(), vec![], 1)
            ]
        );
    }
}
