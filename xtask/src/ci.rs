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
    // SLR's bracket, and SLR within 1 % of its optimum on three days), fire-wsn's MQTT over TLS (`mqtt-tls`, against a Mosquitto TLS listener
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
        "slr_within",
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
    // quickest build that proves they compile. The verification unpacks the packaged members
    // into `$CARGO_HOME/registry/src/-<hash>/` (a local registry), never unpacks a version
    // again once it is there, and does not see that a copy unpacked anew changed: a member
    // that gained an item its dependants now use would be verified against the previous
    // run's copy, or its build. Both go first.
    forget_packaged_members()?;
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
    // The controllers must build for a microcontroller: core-math, ld-thermal's firmware and
    // tof-ais's illumination driver without `std`.
    for krate in ["core-math", "ld-thermal", "tof-ais"] {
        run_cmd(cargo().args(["check", "-p", krate, "--no-default-features"]))?;
    }
    // (that each crate those builds compile declares itself no_std is a test: `nostd`)
    // and ld-thermal's bridge outputs on embedded-hal
    run_cmd(cargo().args([
        "check",
        "-p",
        "ld-thermal",
        "--no-default-features",
        "--features",
        "hal",
    ]))?;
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

/// Removes the unpacked copies of the workspace's crates from the local registries `cargo
/// package` made (`$CARGO_HOME/registry/src/-<hash>/<crate>-<version>`; crates.io's
/// `index.crates.io-*` is left alone) and the fingerprints of their builds, so both are made
/// anew.
fn forget_packaged_members() -> Result<(), String> {
    let home = std::env::var_os("CARGO_HOME")
        .map(std::path::PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|h| std::path::Path::new(&h).join(".cargo")))
        .ok_or("neither CARGO_HOME nor HOME is set")?;
    let names = crate::util::crate_names(&crate::util::root());
    // the builds of those copies: dep-info naming a local registry's source
    let debug = crate::util::target_dir().join("debug");
    for name in &names {
        let stem = name.replace('-', "_");
        for d in std::fs::read_dir(debug.join("deps"))
            .into_iter()
            .flatten()
            .flatten()
        {
            let f = d.file_name().to_string_lossy().into_owned();
            let Some(hash) = f
                .strip_prefix(&format!("{stem}-"))
                .and_then(|r| r.strip_suffix(".d"))
            else {
                continue;
            };
            let from_registry =
                std::fs::read_to_string(d.path()).is_ok_and(|s| s.contains("/registry/src/-"));
            let fp = debug.join(".fingerprint").join(format!("{name}-{hash}"));
            if from_registry && fp.exists() {
                std::fs::remove_dir_all(&fp).map_err(|e| format!("{}: {e}", fp.display()))?;
            }
        }
    }
    let Ok(registries) = std::fs::read_dir(home.join("registry/src")) else {
        return Ok(());
    };
    for reg in registries.flatten() {
        if !reg.file_name().to_string_lossy().starts_with('-') {
            continue;
        }
        for unpacked in std::fs::read_dir(reg.path())
            .into_iter()
            .flatten()
            .flatten()
        {
            let n = unpacked.file_name().to_string_lossy().into_owned();
            let ours = names.iter().any(|c| {
                n.strip_prefix(c.as_str())
                    .and_then(|v| v.strip_prefix('-'))
                    .is_some_and(|v| v.starts_with(|ch: char| ch.is_ascii_digit()))
            });
            if ours {
                std::fs::remove_dir_all(unpacked.path())
                    .map_err(|e| format!("{}: {e}", unpacked.path().display()))?;
            }
        }
    }
    Ok(())
}
