//! `cargo xtask`: the workspace's task runner.
//!
//! Verbs: `reproduce`, `regress`, `bench`, `ci` (see `cargo xtask --help`). Dependencies are
//! kept few (the crates of the workspace and `serde_json`) so it builds with the tests.
#![deny(missing_docs)]

mod bench;
mod cases;
mod ci;
mod clicheck;
mod experiments;
#[cfg(test)]
mod nostd;
mod plot;
mod regress;
mod report;
mod reproduce;
#[cfg(test)]
mod tidy;
mod util;

use std::process::ExitCode;

const HELP: &str = "\
cargo xtask <VERB> [ARGS]

Verbs:
  reproduce [--full] [CRATE...] run each paper's experiments on the shipped data; tables beside
                                the paper's numbers, written to docs/results/<crate>.md, the
                                numbers to <crate>.json (+ PNG); --full adds the long sweeps
  regress [--bless] [CRATE...]  recompute every case under testdata/<crate>/<case>/ and compare
                                with its recorded expectation within the case's tolerance;
                                --bless rewrites our own expectations (never a peer's)
  bench [--native] [CRATE...]   the crates' criterion benchmarks and the peer scripts (Python
                                peers installed into target/peer-venv), side by side; ratio
                                table written to docs/results/bench.md; --native builds our
                                side with -C target-cpu=native (target/native, own section)
  cli                           every tool and verb: --help, --version, exit 2 on usage errors,
                                no panic on a non-UTF-8 or empty argument
  ci                            fmt check, clippy -D warnings, tests, docs -D warnings, no_std
                                check of core-math, regress (the tidy test runs with the tests)

With no CRATE, a verb covers every crate it knows.";

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let Some(verb) = args.first() else {
        eprintln!("{HELP}");
        return ExitCode::from(2);
    };
    let rest = &args[1..];
    let result = match verb.as_str() {
        "-h" | "--help" | "help" => {
            println!("{HELP}");
            Ok(())
        }
        "reproduce" => reproduce::run(rest),
        "regress" => regress::run_cli(rest),
        "bench" => bench::run(rest),
        "ci" => ci::run(rest),
        "cli" => clicheck::run(rest),
        other => Err(format!("unknown verb `{other}`; see `cargo xtask --help`")),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("xtask: {e}");
            ExitCode::FAILURE
        }
    }
}
