//! `cargo xtask cli`: every command-line tool of the workspace follows the conventions.
//!
//! For each tool and each of its verbs (found from `--help`, subcommands of subcommands
//! included): `--help` and `--version` exit 0; an unknown flag exits 2; a non-UTF-8 argument
//! and an empty string exit 1 or 2, never a panic; nothing waits forever (standard input is
//! empty, every run has a deadline).
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Duration;

use crate::util::{cargo, root, run_cmd, timed_out, within};

/// How long one run of a tool may take before it counts as hanging.
const DEADLINE: Duration = Duration::from_secs(20);

/// Builds every tool, then checks each; the violations, one per line, are the error.
pub fn run(args: &[String]) -> Result<(), String> {
    if let Some(a) = args.first() {
        return Err(format!("`cli` takes no arguments, got `{a}`"));
    }
    // the build `cargo test --workspace` makes (same features: after `ci`'s tests, nothing to do)
    run_cmd(cargo().args(["test", "--workspace", "--no-run"]))?;
    let target = crate::util::target_dir();
    let mut errs = Vec::new();
    let tools = tools(&root());
    for t in &tools {
        let exe = target.join("debug").join(t);
        let e = check_tool(&exe);
        println!("    {t}: {}", if e.is_empty() { "ok" } else { "FAILED" });
        errs.extend(e);
    }
    if errs.is_empty() {
        println!("cli: {} tools follow the conventions", tools.len());
        Ok(())
    } else {
        Err(format!("CLI conventions broken:\n{}", errs.join("\n")))
    }
}

/// The binaries of the workspace's crates (`crates/*/src/bin/<name>.rs`), sorted.
pub fn tools(root: &Path) -> Vec<String> {
    let mut v: Vec<String> = crate::util::crate_names(root)
        .iter()
        .flat_map(|c| crate::util::files_below(&root.join("crates").join(c).join("src/bin")))
        .filter(|p| p.extension().is_some_and(|x| x == "rs"))
        .filter_map(|p| p.file_stem().and_then(|s| s.to_str()).map(str::to_string))
        .collect();
    v.sort();
    v
}

/// One run: exit code (`None`: killed by a signal or past the deadline), stdout, stderr.
fn run_tool(
    exe: &Path,
    args: &[&std::ffi::OsStr],
) -> Result<(Option<i32>, String, String), String> {
    let mut tool = Command::new(exe);
    tool.args(args);
    let out = within(&tool, DEADLINE, false)
        .stdin(Stdio::null())
        .output()
        .map_err(|e| format!("cannot start {}: {e}", exe.display()))?;
    Ok((
        if timed_out(out.status) {
            None
        } else {
            out.status.code()
        },
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    ))
}

/// The subcommands a `--help` text lists under `Commands:` (clap's layout), `help` left out.
fn verbs(help: &str) -> Vec<String> {
    help.lines()
        .skip_while(|l| !l.starts_with("Commands:"))
        .skip(1)
        .take_while(|l| l.starts_with("  "))
        .filter_map(|l| l.split_whitespace().next().map(str::to_string))
        .filter(|v| v != "help")
        .collect()
}

/// Every violation of the conventions by the tool `exe`.
pub fn check_tool(exe: &Path) -> Vec<String> {
    let name = exe
        .file_name()
        .map_or(String::new(), |n| n.to_string_lossy().into_owned());
    let errs = std::cell::RefCell::new(Vec::new());
    let expect = |path: &[String], extra: &[&std::ffi::OsStr], ok: &[i32], what: &str| {
        let mut args: Vec<&std::ffi::OsStr> = path.iter().map(|s| s.as_ref()).collect();
        args.extend_from_slice(extra);
        let shown = format!(
            "{name} {}",
            args.iter()
                .map(|a| a.to_string_lossy())
                .collect::<Vec<_>>()
                .join(" ")
        );
        match run_tool(exe, &args) {
            Err(e) => {
                errs.borrow_mut().push(e);
                None
            }
            Ok((None, _, _)) => {
                errs.borrow_mut()
                    .push(format!("`{shown}` ({what}): hung or was killed"));
                None
            }
            Ok((Some(code), out, err)) => {
                if !ok.contains(&code) || err.contains("panicked") {
                    errs.borrow_mut().push(format!(
                        "`{shown}` ({what}): exit {code}, expected one of {ok:?}: {}",
                        err.lines().next().unwrap_or("")
                    ));
                }
                Some(out)
            }
        }
    };
    let bad_utf8 = {
        use std::os::unix::ffi::OsStrExt;
        std::ffi::OsStr::from_bytes(b"\xff\xfe").to_os_string()
    };
    let (help, version, empty) = (
        std::ffi::OsString::from("--help"),
        std::ffi::OsString::from("--version"),
        std::ffi::OsString::new(),
    );
    let unknown = std::ffi::OsString::from("--no-such-flag");
    if let Some(v) = expect(&[], &[&version], &[0], "--version")
        && !v.contains(|c: char| c.is_ascii_digit())
    {
        errs.borrow_mut()
            .push(format!("`{name} --version` prints no version: {v:?}"));
    }
    expect(&[], &[&unknown], &[2], "an unknown flag is a usage error");
    expect(&[], &[], &[2], "no verb is a usage error");
    // breadth-first over the verbs and their subverbs
    let mut queue: Vec<Vec<String>> = vec![vec![]];
    let mut seen = 0;
    while let Some(path) = queue.pop() {
        let Some(h) = expect(&path, &[&help], &[0], "--help") else {
            continue;
        };
        let subs = verbs(&h);
        if path.is_empty() && subs.is_empty() {
            errs.borrow_mut()
                .push(format!("`{name} --help` lists no verbs"));
        }
        for s in subs {
            let mut p = path.clone();
            p.push(s);
            queue.push(p);
        }
        if path.is_empty() {
            continue;
        }
        seen += 1;
        expect(&path, &[&unknown], &[2], "an unknown flag is a usage error");
        expect(&path, &[&bad_utf8], &[1, 2], "a non-UTF-8 argument");
        expect(&path, &[&empty], &[1, 2], "an empty argument");
    }
    if seen == 0 && errs.borrow().is_empty() {
        errs.borrow_mut().push(format!("{name}: no verb checked"));
    }
    errs.into_inner()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A fake tool (a shell script) whose verb `go` panics on every argument: the check must
    /// report it.
    #[test]
    fn a_panicking_tool_fails_the_check() {
        let dir = std::env::temp_dir().join(format!("xtask-cli-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let exe = dir.join("faketool");
        std::fs::write(
            &exe,
            "#!/bin/sh\ncase \"$*\" in\n  --help) printf 'Usage\\n\\nCommands:\\n  go  do it\\n  help  x\\n'; exit 0;;\n  --version) echo 'faketool 1.0'; exit 0;;\n  'go --help') echo 'go'; exit 0;;\n  go*) echo \"thread 'main' panicked at src/main.rs\" >&2; exit 101;;\n  *) exit 2;;\nesac\n",
        )
        .unwrap();
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&exe, std::fs::Permissions::from_mode(0o755)).unwrap();
        let errs = check_tool(&exe);
        assert!(
            errs.iter()
                .any(|e| e.contains("non-UTF-8") && e.contains("exit 101")),
            "{errs:?}"
        );
        assert!(
            errs.iter().any(|e| e.contains("empty argument")),
            "{errs:?}"
        );
        assert!(
            errs.iter()
                .any(|e| e.contains("unknown flag") && e.contains("go")),
            "{errs:?}"
        );
        std::fs::remove_dir_all(dir).unwrap();
    }

    #[test]
    fn verbs_come_from_clap_help() {
        let h = "x\n\nUsage: t <COMMAND>\n\nCommands:\n  solve   Solve\n  calibrate-base  C\n  help  Print\n\nOptions:\n  -h\n";
        assert_eq!(verbs(h), vec!["solve", "calibrate-base"]);
    }

    #[test]
    fn every_tool_is_found() {
        let t = tools(&root());
        assert!(
            t.contains(&"pose-calib".to_string()) && t.contains(&"fire-wsn".to_string()),
            "{t:?}"
        );
    }
}
