//! The command-line plumbing every tool of the workspace shares: flag parsing over the
//! argument list, and a `main` that dispatches verbs, prints the result on stdout or one line
//! on stderr, and exits with 0 (success), 1 (bad input) or 2 (usage).
//!
//! ```
//! use core_math::cli::Args;
//! let mut a = Args::new(vec!["--gain".into(), "2.5".into(), "--json".into(), "in.json".into()]);
//! assert_eq!(a.num("--gain").unwrap(), Some(2.5));
//! assert!(a.flag("--json"));
//! assert_eq!(a.remove_first().as_deref(), Some("in.json"));
//! assert!(a.done().is_ok());
//! ```
use std::process::ExitCode;

/// The arguments of one verb, consumed flag by flag.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Args(Vec<String>);

impl Args {
    /// Wraps the arguments that follow the verb.
    pub fn new(args: Vec<String>) -> Self {
        Self(args)
    }
    /// Removes `flag VALUE` and returns VALUE; an error if the value is missing.
    pub fn take(&mut self, flag: &str) -> Result<Option<String>, String> {
        match self.0.iter().position(|a| a == flag) {
            Some(i) if i + 1 < self.0.len() => {
                let v = self.0.remove(i + 1);
                self.0.remove(i);
                Ok(Some(v))
            }
            Some(_) => Err(format!("{flag} needs a value")),
            None => Ok(None),
        }
    }
    /// Removes a boolean flag; whether it was there.
    pub fn flag(&mut self, flag: &str) -> bool {
        let found = self.0.iter().position(|a| a == flag);
        if let Some(i) = found {
            self.0.remove(i);
        }
        found.is_some()
    }
    /// [`Args::take`] parsed as a number.
    pub fn num(&mut self, flag: &str) -> Result<Option<f64>, String> {
        self.take(flag)?
            .map(|v| {
                v.parse::<f64>()
                    .map_err(|_| format!("{flag}: `{v}` is not a number"))
            })
            .transpose()
    }
    /// The first remaining argument.
    pub fn first(&self) -> Option<&str> {
        self.0.first().map(String::as_str)
    }
    /// Removes and returns the first remaining argument.
    pub fn remove_first(&mut self) -> Option<String> {
        (!self.0.is_empty()).then(|| self.0.remove(0))
    }
    /// An error naming the first argument nobody consumed.
    pub fn done(&self) -> Result<(), String> {
        match self.0.first() {
            Some(a) => Err(format!("unexpected argument `{a}`")),
            None => Ok(()),
        }
    }
    /// The remaining arguments.
    pub fn into_inner(self) -> Vec<String> {
        self.0
    }
}

/// A verb: its arguments to the text it prints, or a one-line reason.
pub type Verb = fn(Args) -> Result<String, String>;

/// A tool's `main`: dispatches the first process argument among `verbs` (`-h`/`--help` print
/// `usage`), prints the result, or `tool: reason` on one line of stderr. Exit codes: 0, 1 for
/// bad input, 2 for a missing or unknown verb.
pub fn run(tool: &str, usage: &str, verbs: &[(&str, Verb)]) -> ExitCode {
    let mut args: Vec<String> = std::env::args().skip(1).collect();
    let verb = if args.is_empty() {
        String::new()
    } else {
        args.remove(0)
    };
    if verb == "-h" || verb == "--help" {
        println!("{usage}");
        return ExitCode::SUCCESS;
    }
    let Some((_, f)) = verbs.iter().find(|(name, _)| *name == verb) else {
        eprintln!("{usage}");
        return ExitCode::from(2);
    };
    match f(Args::new(args)) {
        Ok(s) => {
            println!("{s}");
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("{tool}: {}", e.replace('\n', " "));
            ExitCode::FAILURE
        }
    }
}

/// Runs a tool (e.g. `env!("CARGO_BIN_EXE_<name>")` in an integration test) with `args`;
/// returns its exit code (−1 if killed by a signal), stdout and stderr.
///
/// Errors: the executable cannot be started.
pub fn run_captured(exe: &str, args: &[&str]) -> std::io::Result<(i32, String, String)> {
    let out = std::process::Command::new(exe).args(args).output()?;
    Ok((
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn args(v: &[&str]) -> Args {
        Args::new(v.iter().map(|s| s.to_string()).collect())
    }

    #[test]
    fn flags_values_and_leftovers() {
        let mut a = args(&["x", "--n", "3", "--v"]);
        assert_eq!(a.take("--n").unwrap().as_deref(), Some("3"));
        assert!(a.flag("--v") && !a.flag("--v"));
        assert_eq!(a.done().unwrap_err(), "unexpected argument `x`");
        assert_eq!(a.first(), Some("x"));
        assert_eq!(a.into_inner(), vec!["x".to_string()]);
        assert_eq!(args(&["--n"]).take("--n").unwrap_err(), "--n needs a value");
        assert_eq!(
            args(&["--n", "abc"]).num("--n").unwrap_err(),
            "--n: `abc` is not a number"
        );
        assert_eq!(args(&[]).num("--n").unwrap(), None);
        assert_eq!(args(&[]).remove_first(), None);
    }
}
