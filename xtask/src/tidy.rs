//! The repo's own rules, as an ordinary `#[test]` (after rust-analyzer's `tidy.rs`).
//!
//! Each check takes a workspace root and returns the violations it finds, so the tests below
//! can show every check firing on a deliberately broken tree. The invariants are the ones
//! written in `ARCHITECTURE.md`.
use std::path::Path;

/// The sections of a Cargo manifest, each with its `key = value` lines (very small parser:
/// enough for the manifests this repo writes).
fn sections(manifest: &str) -> Vec<(String, Vec<String>)> {
    let mut out: Vec<(String, Vec<String>)> = vec![(String::new(), Vec::new())];
    for line in manifest.lines() {
        let t = line.trim();
        if t.starts_with('[') && t.ends_with(']') {
            out.push((
                t.trim_matches(|c| c == '[' || c == ']').to_string(),
                Vec::new(),
            ));
        } else if !t.is_empty() && !t.starts_with('#') {
            out.last_mut().unwrap().1.push(t.to_string());
        }
    }
    out
}

fn dep_sections(manifest: &str) -> Vec<(String, Vec<String>)> {
    sections(manifest)
        .into_iter()
        .filter(|(name, _)| name.ends_with("dependencies") && !name.starts_with("workspace"))
        .collect()
}

fn dep_name(line: &str) -> Option<&str> {
    let name = line.split(['=', '.']).next()?.trim();
    (!name.is_empty()).then_some(name)
}

fn read(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap_or_default()
}

fn members(root: &Path) -> Vec<(String, std::path::PathBuf)> {
    let mut v: Vec<(String, std::path::PathBuf)> = crate::util::crate_names(root)
        .into_iter()
        .map(|c| (c.clone(), root.join("crates").join(c)))
        .collect();
    if root.join("xtask/Cargo.toml").is_file() {
        v.push(("xtask".into(), root.join("xtask")));
    }
    v
}

/// Every violation of every invariant under `root`.
pub fn check(root: &Path) -> Vec<String> {
    let mut errs = Vec::new();
    let crates = crate::util::crate_names(root);
    let ours: Vec<&str> = crates.iter().map(String::as_str).collect();

    // The toolchain is the installed one.
    if !read(&root.join("rust-toolchain.toml")).contains("channel = \"1.95.0\"") {
        errs.push("rust-toolchain.toml must name channel = \"1.95.0\"".into());
    }

    for (name, dir) in members(root) {
        let manifest = read(&dir.join("Cargo.toml"));
        // Folder name equals package name.
        let pkg = sections(&manifest)
            .into_iter()
            .find(|(s, _)| s == "package")
            .and_then(|(_, lines)| {
                lines
                    .iter()
                    .find(|l| l.starts_with("name"))
                    .map(|l| l.split('"').nth(1).unwrap_or("").to_string())
            });
        if pkg.as_deref() != Some(name.as_str()) {
            errs.push(format!(
                "{name}: package name {pkg:?} differs from its folder"
            ));
        }
        // Opts into the workspace lints.
        let lints = sections(&manifest)
            .into_iter()
            .any(|(s, l)| s == "lints" && l.iter().any(|l| l.replace(' ', "") == "workspace=true"));
        if !lints {
            errs.push(format!(
                "{name}: does not opt into the workspace lints ([lints] workspace = true)"
            ));
        }
        // Every dependency version is declared once, in the workspace.
        for (sec, lines) in dep_sections(&manifest) {
            for l in &lines {
                if !l.replace(' ', "").contains("workspace=true") {
                    errs.push(format!(
                        "{name}: [{sec}] `{l}` does not use `workspace = true` (declare the version once in the root)"
                    ));
                }
            }
        }
        if name == "xtask" {
            continue;
        }
        let deps: Vec<String> = dep_sections(&manifest)
            .into_iter()
            .filter(|(s, _)| s == "dependencies")
            .flat_map(|(_, l)| l)
            .filter_map(|l| dep_name(&l).map(str::to_string))
            .collect();
        if name == "core-math" {
            for d in &deps {
                if ours.contains(&d.as_str()) {
                    errs.push(format!(
                        "core-math depends on `{d}`: it must depend on no crate of ours"
                    ));
                }
            }
        } else if !deps.iter().any(|d| d == "core-math") {
            errs.push(format!("{name}: does not depend on core-math"));
        }
        if !dir.join("README.md").is_file() {
            errs.push(format!("{name}: has no README.md"));
        }
        errs.extend(publishable(root, &name, &dir, &manifest));
        if !root.join("docs").join(format!("{name}.md")).is_file() {
            errs.push(format!("{name}: has no docs/{name}.md"));
        }
        // No circle of imports among a crate's modules: each module can be read, tested and
        // moved with only what it imports.
        if let Some(c) = import_circle(&dir.join("src")) {
            errs.push(format!("{name}: an import circle: {}", c.join(" → ")));
        }
        let arch = read(&root.join("ARCHITECTURE.md"));
        if !arch.contains(&format!("crates/{name}")) {
            errs.push(format!(
                "{name}: not in ARCHITECTURE.md's codemap (crates/{name})"
            ));
        }
    }

    // No stubs or debug leftovers in the crates; `unsafe` (denied workspace-wide) allowed only
    // where a measured kernel needs it.
    let banned = [
        concat!("todo", "!("),
        concat!("unimplemented", "!("),
        concat!("dbg", "!("),
    ];
    let unsafe_ok: Vec<std::path::PathBuf> = UNSAFE_ALLOWED.iter().map(|f| root.join(f)).collect();
    for p in crate::util::files_below(&root.join("crates")) {
        if p.extension().is_some_and(|x| x == "rs") {
            for (i, line) in read(&p).lines().enumerate() {
                for b in banned {
                    if line.contains(b) {
                        errs.push(format!("{}:{}: `{b}` left in", p.display(), i + 1));
                    }
                }
                if line.contains(concat!("allow(", "unsafe_code)")) && !unsafe_ok.contains(&p) {
                    errs.push(format!(
                        "{}:{}: allows unsafe code (only {} may)",
                        p.display(),
                        i + 1,
                        UNSAFE_ALLOWED.join(", ")
                    ));
                }
            }
        }
    }
    errs
}

/// What `cargo package` and crates.io need of a crate, and what keeps the package whole: its
/// metadata, the licence files, a README whose links work outside this repository, no file
/// outside the package read at build, test or doc time, every feature documented, nothing
/// under a committed `target/`.
fn publishable(root: &Path, name: &str, dir: &Path, manifest: &str) -> Vec<String> {
    let mut errs = Vec::new();
    let secs = sections(manifest);
    let package: Vec<String> = secs
        .iter()
        .find(|(s, _)| s == "package")
        .map(|(_, l)| l.clone())
        .unwrap_or_default();
    let key = |k: &str| {
        package
            .iter()
            .find(|l| {
                l.split('=').next().is_some_and(|x| {
                    let x = x.trim();
                    x == k || x.strip_suffix(".workspace") == Some(k)
                })
            })
            .cloned()
    };
    for k in [
        "description",
        "keywords",
        "categories",
        "documentation",
        "readme",
        "include",
        "license",
    ] {
        if key(k).is_none() {
            errs.push(format!("{name}: Cargo.toml [package] has no `{k}`"));
        }
    }
    if key("repository").is_some_and(|l| l.contains("example.invalid"))
        || read(&root.join("Cargo.toml")).contains("example.invalid")
    {
        errs.push(format!(
            "{name}: an invented repository URL (example.invalid)"
        ));
    }
    if !secs.iter().any(|(s, l)| {
        s == "package.metadata.docs.rs"
            && l.iter().any(|l| l.replace(' ', "") == "all-features=true")
    }) {
        errs.push(format!(
            "{name}: no [package.metadata.docs.rs] with all-features = true"
        ));
    }
    for lic in ["LICENSE-MIT", "LICENSE-APACHE"] {
        let here = std::fs::read(dir.join(lic)).ok();
        if here.is_none() || here != std::fs::read(root.join(lic)).ok() {
            errs.push(format!("{name}: {lic} missing or not the root's"));
        }
    }
    // links in the README must work on crates.io: absolute or in-page only
    let readme = read(&dir.join("README.md"));
    for (i, line) in readme.lines().enumerate() {
        for (j, _) in line.match_indices("](") {
            let target = &line[j + 2..];
            if !(target.starts_with("http") || target.starts_with('#')) {
                errs.push(format!(
                    "{name}/README.md:{}: a relative link (broken on crates.io): {}",
                    i + 1,
                    target.split(')').next().unwrap_or("")
                ));
            }
        }
    }
    // every optional feature is documented in the crate docs
    let lib = read(&dir.join("src/lib.rs"));
    if let Some((_, feats)) = secs.iter().find(|(s, _)| s == "features") {
        for f in feats
            .iter()
            .filter(|l| l.contains('='))
            .filter_map(|l| dep_name(l))
        {
            if f != "default" && !lib.contains(&format!("//! - `{f}`")) {
                errs.push(format!(
                    "{name}: feature `{f}` is not documented in src/lib.rs (a `//! - `{f}`` line)"
                ));
            }
        }
    }
    for p in crate::util::files_below(dir) {
        let rel = p.strip_prefix(dir).unwrap_or(&p);
        if rel.components().any(|c| c.as_os_str() == "target") {
            errs.push(format!(
                "{name}: {} is under a target/ folder (build output is never committed)",
                rel.display()
            ));
            continue;
        }
        if p.extension().is_none_or(|x| x != "rs") {
            continue;
        }
        let text = read(&p);
        // testdata/ belongs to xtask's fixtures: a crate's test reads the files it names
        if text.contains("testdata") && text.contains(concat!("read_", "dir(")) {
            errs.push(format!(
                "{}: lists a folder and names testdata/ (only xtask reads testdata wholesale)",
                p.display()
            ));
        }
        // one error style: every crate's error enum can grow without breaking its users
        let lines: Vec<&str> = text.lines().collect();
        for (i, l) in lines.iter().enumerate() {
            if l.trim_start().starts_with("pub enum Error")
                && !lines[i.saturating_sub(4)..i]
                    .iter()
                    .any(|x| x.trim() == "#[non_exhaustive]")
            {
                errs.push(format!(
                    "{}:{}: `pub enum Error` without #[non_exhaustive]",
                    p.display(),
                    i + 1
                ));
            }
        }
        let here = p.parent().unwrap_or(dir);
        for (i, line) in text.lines().enumerate() {
            for mac in ["include_str!(\"", "include_bytes!(\""] {
                for (j, _) in line.match_indices(mac) {
                    let arg = line[j + mac.len()..].split('"').next().unwrap_or("");
                    if !stays_inside(here, arg, dir) {
                        errs.push(format!(
                            "{}:{}: `{mac}{arg}\")` reads outside the package",
                            p.display(),
                            i + 1
                        ));
                    }
                }
            }
        }
    }
    errs
}

/// Whether `rel`, taken from folder `from`, names a path inside `package` (lexically).
fn stays_inside(from: &Path, rel: &str, package: &Path) -> bool {
    let mut parts: Vec<std::ffi::OsString> = from
        .components()
        .map(|c| c.as_os_str().to_os_string())
        .collect();
    for seg in rel.split('/') {
        match seg {
            "" | "." => {}
            ".." => {
                parts.pop();
            }
            s => parts.push(s.into()),
        }
    }
    let p: std::path::PathBuf = parts.iter().collect();
    p.starts_with(package)
}

/// A crate's modules by path (`a::b`; the root is `crate`), each with its file: every `.rs`
/// under `src/` but `bin/`, `main.rs` and files of inline-declared modules.
fn modules(src: &Path) -> std::collections::BTreeMap<String, std::path::PathBuf> {
    let mut out = std::collections::BTreeMap::new();
    for p in crate::util::files_below(src) {
        let Ok(rel) = p.strip_prefix(src) else {
            continue;
        };
        if p.extension().is_none_or(|x| x != "rs") || rel.starts_with("bin") {
            continue;
        }
        let mut parts: Vec<String> = rel
            .with_extension("")
            .components()
            .map(|c| c.as_os_str().to_string_lossy().into_owned())
            .collect();
        if parts.last().is_some_and(|l| l == "mod") {
            parts.pop();
        }
        let name = match parts.as_slice() {
            [one] if one == "lib" || one == "main" => "crate".to_string(),
            _ => parts.join("::"),
        };
        out.insert(name, p);
    }
    out
}

/// The modules that `module`'s code (not its comments, not its tests: nothing after the
/// first `#[cfg(test)]`) names through `crate::`, `super::` or `self::` paths, or declares
/// with `mod`; the root and the module itself left out.
fn imports(
    module: &str,
    text: &str,
    known: &std::collections::BTreeMap<String, std::path::PathBuf>,
) -> std::collections::BTreeSet<String> {
    let parent = |m: &str| {
        m.rsplit_once("::")
            .map_or("crate".to_string(), |(p, _)| p.to_string())
    };
    let join = |base: &str, rest: &str| {
        if base == "crate" {
            rest.to_string()
        } else {
            format!("{base}::{rest}")
        }
    };
    // the longest known module that `path` (segments after a base) starts with
    let resolve = |base: &str, path: &[&str]| -> Option<String> {
        let mut best = None;
        for k in 1..=path.len() {
            let cand = join(base, &path[..k].join("::"));
            if known.contains_key(&cand) {
                best = Some(cand);
            }
        }
        best
    };
    let mut out = std::collections::BTreeSet::new();
    for line in text.lines() {
        let t = line.trim_start();
        if t.starts_with("#[cfg(test)]") {
            break;
        }
        if t.starts_with("//") {
            continue;
        }
        if let Some(rest) = t
            .strip_prefix("mod ")
            .or_else(|| t.strip_prefix("pub mod "))
            .or_else(|| t.strip_prefix("pub(crate) mod "))
        {
            let name = rest.trim_end_matches(';').trim();
            if rest.ends_with(';') {
                out.insert(join(module, name));
            }
        }
        for (i, _) in line.match_indices("::") {
            let before = &line[..i];
            let start = before
                .rfind(|c: char| !(c.is_alphanumeric() || c == '_' || c == ':'))
                .map_or(0, |j| j + 1);
            let head: Vec<&str> = before[start..].split("::").collect();
            if head.iter().any(|h| h.is_empty()) {
                continue; // the middle of a longer path: its start is handled
            }
            let mut base = match head.first().copied() {
                Some("crate") => "crate".to_string(),
                Some("super") => parent(module),
                Some("self") => module.to_string(),
                _ => continue,
            };
            for h in &head[1..] {
                match *h {
                    "super" => base = parent(&base),
                    _ => base = join(&base, h),
                }
            }
            // the segments after this `::`, and one level of `{a::b, c}`
            let tail = &line[i + 2..];
            let segs = |s: &str| -> Vec<String> {
                s.split("::")
                    .map(|x| {
                        x.chars()
                            .take_while(|c| c.is_alphanumeric() || *c == '_')
                            .collect::<String>()
                    })
                    .take_while(|x| {
                        !x.is_empty() && x.chars().next().is_some_and(|c| c.is_lowercase())
                    })
                    .collect()
            };
            let mut paths = vec![segs(tail)];
            if let Some(group) = tail.strip_prefix('{') {
                let inner = group.split('}').next().unwrap_or("");
                paths.extend(inner.split(',').map(|x| segs(x.trim())));
            }
            for p in paths {
                let p: Vec<&str> = p.iter().map(String::as_str).collect();
                let target = if known.contains_key(&base) || base == "crate" {
                    resolve(&base, &p).or_else(|| (base != "crate").then(|| base.clone()))
                } else {
                    None
                };
                if let Some(t) = target {
                    out.insert(t);
                }
            }
        }
    }
    out.remove("crate");
    out.remove(module);
    out
}

/// A circle of imports among a crate's modules, if there is one (as the list of modules).
fn import_circle(src: &Path) -> Option<Vec<String>> {
    use std::collections::BTreeMap;
    let known = modules(src);
    let graph: BTreeMap<String, Vec<String>> = known
        .iter()
        .map(|(m, p)| {
            (
                m.clone(),
                imports(m, &read(p), &known).into_iter().collect(),
            )
        })
        .collect();
    // depth-first search with the path on the stack: 0 unseen, 1 on the path, 2 done
    fn visit(
        m: &str,
        graph: &BTreeMap<String, Vec<String>>,
        state: &mut BTreeMap<String, u8>,
        path: &mut Vec<String>,
    ) -> Option<Vec<String>> {
        state.insert(m.to_string(), 1);
        path.push(m.to_string());
        for n in graph.get(m).into_iter().flatten() {
            match state.get(n).copied().unwrap_or(0) {
                1 => {
                    let from = path.iter().position(|x| x == n).unwrap_or(0);
                    let mut c = path[from..].to_vec();
                    c.push(n.clone());
                    return Some(c);
                }
                0 => {
                    if let Some(c) = visit(n, graph, state, path) {
                        return Some(c);
                    }
                }
                _ => {}
            }
        }
        path.pop();
        state.insert(m.to_string(), 2);
        None
    }
    let mut state = BTreeMap::new();
    for m in graph.keys() {
        if state.get(m).copied().unwrap_or(0) == 0
            && let Some(c) = visit(m, &graph, &mut state, &mut Vec::new())
        {
            return Some(c);
        }
    }
    None
}

/// The files that may allow `unsafe`, each for one reason: median-denoise's dispatch
/// (`simd/mod.rs`: its row kernels' AVX2 and AVX-512 builds, a measured 1.5× and 1.3×, called
/// after the CPU check, and the token of that check) and the paper method's AVX-512
/// intrinsic kernels (`paper/avx512.rs`, callable only with that token).
const UNSAFE_ALLOWED: &[&str] = &[
    "crates/median-denoise/src/simd/mod.rs",
    "crates/median-denoise/src/paper/avx512.rs",
];

/// The README's table of each crate's dependencies without default features
/// (`| `crate` | a, b, c | N |`): crate → (direct dependencies, crates in the whole tree).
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
fn minimal_deps() -> Result<(), String> {
    let root = crate::util::root();
    let listed = readme_deps(&std::fs::read_to_string(root.join("README.md")).unwrap_or_default());
    let tree = |krate: &str, depth: Option<&str>| -> Result<Vec<String>, String> {
        let mut c = crate::util::cargo();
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
    use std::fs;

    #[test]
    fn repo_is_tidy() {
        let errs = check(&crate::util::root());
        assert!(errs.is_empty(), "tidy violations:\n{}", errs.join("\n"));
    }

    /// A minimal tidy workspace in a temporary folder.
    fn good_tree(tag: &str) -> std::path::PathBuf {
        let root = std::env::temp_dir().join(format!("xtask-tidy-{tag}-{}", std::process::id()));
        let _ = fs::remove_dir_all(&root);
        for c in ["core-math", "alpha"] {
            fs::create_dir_all(root.join("crates").join(c).join("src")).unwrap();
            fs::write(root.join("crates").join(c).join("README.md"), "x").unwrap();
        }
        fs::create_dir_all(root.join("docs")).unwrap();
        fs::write(root.join("docs/core-math.md"), "x").unwrap();
        fs::write(root.join("docs/alpha.md"), "x").unwrap();
        fs::write(
            root.join("rust-toolchain.toml"),
            "[toolchain]\nchannel = \"1.95.0\"\n",
        )
        .unwrap();
        fs::write(
            root.join("ARCHITECTURE.md"),
            "crates/core-math crates/alpha",
        )
        .unwrap();
        fs::write(root.join("LICENSE-MIT"), "MIT").unwrap();
        fs::write(root.join("LICENSE-APACHE"), "Apache").unwrap();
        for c in ["core-math", "alpha"] {
            let d = root.join("crates").join(c);
            fs::write(d.join("LICENSE-MIT"), "MIT").unwrap();
            fs::write(d.join("LICENSE-APACHE"), "Apache").unwrap();
            fs::write(d.join("src/lib.rs"), "//! - `extra`: more\npub fn f() {}\n").unwrap();
        }
        fs::write(
            root.join("crates/core-math/Cargo.toml"),
            format!("[package]\nname = \"core-math\"\n{PUBLISHABLE}[dependencies]\nnalgebra = {{ workspace = true }}\n[lints]\nworkspace = true\n{DOCS_RS}"),
        )
        .unwrap();
        fs::write(
            root.join("crates/alpha/Cargo.toml"),
            format!("[package]\nname = \"alpha\"\n{PUBLISHABLE}[features]\nextra = []\n[dependencies]\ncore-math.workspace = true\n[lints]\nworkspace = true\n{DOCS_RS}"),
        )
        .unwrap();
        root
    }

    /// The `[package]` keys every crate must have, as a test tree's manifests write them.
    const PUBLISHABLE: &str = "description = \"d\"\nkeywords = []\ncategories = []\ndocumentation = \"https://docs.rs/x\"\nreadme = \"README.md\"\ninclude = [\"src/**\"]\nlicense = \"MIT OR Apache-2.0\"\n";
    const DOCS_RS: &str = "[package.metadata.docs.rs]\nall-features = true\n";

    #[test]
    fn a_good_tree_passes() {
        let root = good_tree("good");
        assert_eq!(check(&root), Vec::<String>::new());
        fs::remove_dir_all(root).unwrap();
    }

    #[test]
    fn each_invariant_fires() {
        type Break = fn(&Path);
        let cases: [(&str, Break, &str); 21] = [
            (
                "licence",
                |r| fs::write(r.join("crates/alpha/LICENSE-MIT"), "other").unwrap(),
                "LICENSE-MIT missing or not the root's",
            ),
            (
                "metadata",
                |r| {
                    let m = r.join("crates/alpha/Cargo.toml");
                    let t = fs::read_to_string(&m)
                        .unwrap()
                        .replace("keywords = []\n", "");
                    fs::write(m, t).unwrap()
                },
                "has no `keywords`",
            ),
            (
                "docs-rs",
                |r| {
                    let m = r.join("crates/alpha/Cargo.toml");
                    let t = fs::read_to_string(&m).unwrap().replace(DOCS_RS, "");
                    fs::write(m, t).unwrap()
                },
                "no [package.metadata.docs.rs]",
            ),
            (
                "relative-link",
                |r| {
                    fs::write(
                        r.join("crates/alpha/README.md"),
                        "See [x](../../docs/alpha.md).",
                    )
                    .unwrap()
                },
                "a relative link",
            ),
            (
                "feature-doc",
                |r| fs::write(r.join("crates/alpha/src/lib.rs"), "pub fn f() {}\n").unwrap(),
                "feature `extra` is not documented",
            ),
            (
                "include-outside",
                |r| {
                    fs::write(
                        r.join("crates/alpha/src/lib.rs"),
                        concat!(
                            "//! - `extra`: more\n",
                            "pub const S: &str = include_str",
                            "!(\"../../../testdata/x\");\n"
                        ),
                    )
                    .unwrap()
                },
                "reads outside the package",
            ),
            (
                "exhaustive-error",
                |r| {
                    fs::write(
                        r.join("crates/alpha/src/lib.rs"),
                        "//! - `extra`: more\n#[derive(Debug)]\npub enum Error {\n    A,\n}\n",
                    )
                    .unwrap()
                },
                "without #[non_exhaustive]",
            ),
            (
                "testdata-wholesale",
                |r| {
                    fs::create_dir_all(r.join("crates/alpha/tests")).unwrap();
                    fs::write(
                        r.join("crates/alpha/tests/t.rs"),
                        concat!(
                            "fn f() { std::fs::read_",
                            "dir(\"../../testdata/alpha\"); }\n"
                        ),
                    )
                    .unwrap()
                },
                "only xtask reads testdata wholesale",
            ),
            (
                "committed-target",
                |r| {
                    fs::create_dir_all(r.join("crates/alpha/target/criterion")).unwrap();
                    fs::write(r.join("crates/alpha/target/criterion/a.json"), "{}").unwrap();
                },
                "under a target/ folder",
            ),
            (
                "circle",
                |r| {
                    let src = r.join("crates/alpha/src");
                    fs::write(src.join("lib.rs"), "mod a;\nmod b;\n").unwrap();
                    fs::write(src.join("a.rs"), "use crate::b::B;\npub struct A;\n").unwrap();
                    fs::write(src.join("b.rs"), "pub struct B(crate::a::A);\n").unwrap();
                },
                "import circle: a → b → a",
            ),
            (
                "circle-through-parent",
                |r| {
                    let src = r.join("crates/alpha/src");
                    fs::create_dir_all(src.join("m")).unwrap();
                    fs::write(src.join("lib.rs"), "mod m;\n").unwrap();
                    fs::write(src.join("m/mod.rs"), "mod k;\npub struct T;\n").unwrap();
                    fs::write(src.join("m/k.rs"), "use super::{T};\n").unwrap();
                },
                "import circle: m → m::k → m",
            ),
            (
                "nocore",
                |r| {
                    fs::write(
                        r.join("crates/alpha/Cargo.toml"),
                        "[package]\nname = \"alpha\"\n[lints]\nworkspace = true\n",
                    )
                    .unwrap()
                },
                "does not depend on core-math",
            ),
            (
                "coredep",
                |r| {
                    fs::write(r.join("crates/core-math/Cargo.toml"), "[package]\nname = \"core-math\"\n[dependencies]\nalpha = { workspace = true }\n[lints]\nworkspace = true\n").unwrap()
                },
                "must depend on no crate of ours",
            ),
            (
                "lints",
                |r| {
                    fs::write(
                        r.join("crates/alpha/Cargo.toml"),
                        "[package]\nname = \"alpha\"\n[dependencies]\ncore-math.workspace = true\n",
                    )
                    .unwrap()
                },
                "workspace lints",
            ),
            (
                "version",
                |r| {
                    fs::write(r.join("crates/alpha/Cargo.toml"), "[package]\nname = \"alpha\"\n[dependencies]\ncore-math.workspace = true\nserde = \"1\"\n[lints]\nworkspace = true\n").unwrap()
                },
                "does not use `workspace = true`",
            ),
            (
                "readme",
                |r| fs::remove_file(r.join("crates/alpha/README.md")).unwrap(),
                "has no README.md",
            ),
            (
                "docs",
                |r| fs::remove_file(r.join("docs/alpha.md")).unwrap(),
                "has no docs/alpha.md",
            ),
            (
                "stub",
                |r| {
                    fs::write(
                        r.join("crates/alpha/src/lib.rs"),
                        concat!("pub fn f() { ", "todo", "!() }\n"),
                    )
                    .unwrap()
                },
                "left in",
            ),
            (
                "unsafe",
                |r| {
                    fs::write(
                        r.join("crates/alpha/src/lib.rs"),
                        concat!("#![allow(", "unsafe_code)]\npub fn f() {}\n"),
                    )
                    .unwrap()
                },
                "allows unsafe code",
            ),
            (
                "toolchain",
                |r| {
                    fs::write(
                        r.join("rust-toolchain.toml"),
                        "[toolchain]\nchannel = \"stable\"\n",
                    )
                    .unwrap()
                },
                "1.95.0",
            ),
            (
                "codemap",
                |r| fs::write(r.join("ARCHITECTURE.md"), "crates/core-math").unwrap(),
                "codemap",
            ),
        ];
        for (tag, breaker, needle) in cases {
            let root = good_tree(tag);
            breaker(&root);
            let errs = check(&root);
            assert!(
                errs.iter().any(|e| e.contains(needle)),
                "{tag}: expected a violation containing {needle:?}, got {errs:?}"
            );
            fs::remove_dir_all(root).unwrap();
        }
    }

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
