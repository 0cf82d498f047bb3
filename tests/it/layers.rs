//! The layout rules of `src/`, checked on every test run (docs/architecture.md):
//!
//! 1. One folder per layer, in this order: physics < setup < engine < study < stats < output <
//!    cli. A module imports only from its own layer or lower ones, never upward.
//! 2. No import circle between modules (files), inside a layer or across layers. Declaring a
//!    child module (`mod x;`) is not an import.
//! 3. No source file over 600 lines (its unit tests aside), and no function over 80 lines unless
//!    the line above it says `// layout: report template` (a report's text, read top to bottom).
//!
//! The checker reads the sources as text: `use` trees (braces expanded), inline `crate::…`
//! paths, and `super::`/`self::` paths, with comments stripped. Its own unit tests below feed
//! it small sources that break each rule, so that a checker that finds nothing fails.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// The layers, lowest first.
const LAYERS: [&str; 7] = [
    "physics", "setup", "engine", "study", "stats", "output", "cli",
];
const MAX_FILE_LINES: usize = 600;
const MAX_FN_LINES: usize = 80;
const TEMPLATE_MARK: &str = "// layout: report template";

type ModPath = Vec<String>;

/// A source file: its module path (`src/a/b.rs` → `a::b`, `src/a/mod.rs` → `a`) and its text.
struct Source {
    module: ModPath,
    file: String,
    text: String,
}

fn module_of(rel: &Path) -> ModPath {
    let mut parts: Vec<String> = rel
        .with_extension("")
        .components()
        .map(|c| c.as_os_str().to_string_lossy().into_owned())
        .collect();
    if parts.last().is_some_and(|p| p == "mod") {
        parts.pop();
    }
    if parts.len() == 1 && (parts[0] == "lib" || parts[0] == "main") {
        parts.clear();
    }
    parts
}

fn read_sources(root: &Path) -> Vec<Source> {
    fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
        for e in std::fs::read_dir(dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                walk(&p, out);
            } else if p.extension().is_some_and(|x| x == "rs") {
                out.push(p);
            }
        }
    }
    let mut files = Vec::new();
    walk(root, &mut files);
    files.sort();
    files
        .into_iter()
        .map(|p| {
            let rel = p.strip_prefix(root).unwrap().to_path_buf();
            Source {
                module: module_of(&rel),
                file: format!("src/{}", rel.display()),
                text: std::fs::read_to_string(&p).unwrap(),
            }
        })
        .collect()
}

/// The code before the unit tests, with `//` comments removed.
fn code_of(text: &str) -> String {
    let before_tests = text.split("#[cfg(test)]").next().unwrap_or("");
    before_tests
        .lines()
        .map(|l| match l.find("//") {
            Some(i) => &l[..i],
            None => l,
        })
        .collect::<Vec<_>>()
        .join("\n")
}

/// Expands one `use` tree (`a::{b, c::{d, e}}`) into full paths.
fn expand_use(tree: &str) -> Vec<String> {
    let tree: String = tree.chars().filter(|c| !c.is_whitespace()).collect();
    let Some(open) = tree.find('{') else {
        return vec![tree.split(" as ").next().unwrap_or(&tree).to_string()];
    };
    let prefix = &tree[..open];
    let inner = &tree[open + 1..tree.len() - 1];
    let mut parts = Vec::new();
    let (mut depth, mut start) = (0, 0);
    for (i, ch) in inner.char_indices() {
        match ch {
            '{' => depth += 1,
            '}' => depth -= 1,
            ',' if depth == 0 => {
                parts.push(&inner[start..i]);
                start = i + 1;
            }
            _ => {}
        }
    }
    parts.push(&inner[start..]);
    parts
        .into_iter()
        .filter(|p| !p.is_empty())
        .flat_map(|p| {
            expand_use(p).into_iter().map(move |q| {
                if q == "self" {
                    prefix.trim_end_matches("::").to_string()
                } else {
                    format!("{prefix}{q}")
                }
            })
        })
        .collect()
}

/// Every path the code refers to that starts with `crate`, `super` or `self`, resolved to an
/// absolute module path (segments after `crate`).
fn referenced_paths(module: &[String], code: &str) -> Vec<ModPath> {
    let mut raw: Vec<String> = Vec::new();
    // `use` statements, braces expanded.
    let mut rest = code;
    while let Some(i) = rest.find("use ") {
        let boundary = i == 0 || !rest[..i].ends_with(|c: char| c.is_alphanumeric() || c == '_');
        let after = &rest[i + 4..];
        match (boundary, after.find(';')) {
            (true, Some(end)) => {
                raw.extend(expand_use(&after[..end]));
                rest = &after[end + 1..];
            }
            _ => rest = after,
        }
    }
    // Inline paths: crate::a::b, super::x, self::x.
    for start in ["crate::", "super::", "self::"] {
        let mut from = 0;
        while let Some(i) = code[from..].find(start) {
            let at = from + i;
            let before_ok = at == 0
                || !code[..at].ends_with(|c: char| c.is_alphanumeric() || c == '_' || c == ':');
            let path: String = code[at..]
                .chars()
                .take_while(|c| c.is_alphanumeric() || *c == '_' || *c == ':')
                .collect();
            if before_ok {
                raw.push(path.clone());
            }
            from = at + path.len().max(1);
        }
    }
    raw.into_iter()
        .filter_map(|p| resolve(module, &p))
        .collect()
}

/// `use child::x` (a path relative to the current module, as Rust 2018 allows) for every child
/// module the file declares with `mod child;`.
fn relative_uses(module: &[String], code: &str) -> Vec<ModPath> {
    let children: Vec<&str> = code
        .lines()
        .filter_map(|l| {
            let t = l.trim();
            let t = t.strip_prefix("pub ").unwrap_or(t);
            let t = t.strip_prefix("pub(crate) ").unwrap_or(t);
            t.strip_prefix("mod ")?.strip_suffix(';')
        })
        .collect();
    let mut out = Vec::new();
    for stmt in code.split(';') {
        let Some(i) = stmt.find("use ") else { continue };
        for p in expand_use(&stmt[i + 4..]) {
            let first = p.split("::").next().unwrap_or("");
            if children.contains(&first) {
                let mut m = module.to_vec();
                m.extend(p.split("::").map(str::to_string));
                out.push(m);
            }
        }
    }
    out
}

/// Resolves `crate::…`, `super::…` and `self::…` against the module the file defines.
fn resolve(module: &[String], path: &str) -> Option<ModPath> {
    let segs: Vec<&str> = path.split("::").filter(|s| !s.is_empty()).collect();
    let (first, tail) = segs.split_first()?;
    // `self` of a file is its own module; `super` of `a/b.rs` (module a::b) is `a`.
    let mut base: ModPath = match *first {
        "crate" => Vec::new(),
        "self" | "super" => module.to_vec(),
        _ => return None,
    };
    let mut tail = tail;
    if *first == "super" {
        base.pop()?;
    }
    while let Some((s, t)) = tail.split_first() {
        if *s != "super" {
            break;
        }
        base.pop()?;
        tail = t;
    }
    base.extend(tail.iter().map(|s| s.to_string()));
    Some(base)
}

fn layer_rank(module: &[String]) -> Option<usize> {
    LAYERS
        .iter()
        .position(|l| module.first().is_some_and(|m| m == l))
}

/// The module a path lands in: its longest prefix that is a file's module, else its layer.
fn target_module(known: &BTreeSet<ModPath>, path: &[String]) -> Option<ModPath> {
    (1..=path.len())
        .rev()
        .map(|k| path[..k].to_vec())
        .find(|p| known.contains(p))
        .or_else(|| layer_rank(path).map(|_| path[..1].to_vec()))
}

/// The import graph: module → modules it imports (itself and the crate root excluded).
fn import_graph(sources: &[Source]) -> BTreeMap<ModPath, BTreeSet<ModPath>> {
    let known: BTreeSet<ModPath> = sources.iter().map(|s| s.module.clone()).collect();
    sources
        .iter()
        .map(|s| {
            let code = code_of(&s.text);
            let mut paths = referenced_paths(&s.module, &code);
            paths.extend(relative_uses(&s.module, &code));
            let targets = paths
                .iter()
                .filter_map(|p| target_module(&known, p))
                .filter(|t| *t != s.module && !t.is_empty())
                .collect();
            (s.module.clone(), targets)
        })
        .collect()
}

fn upward_imports(sources: &[Source]) -> Vec<String> {
    let graph = import_graph(sources);
    let mut bad = Vec::new();
    for s in sources {
        let Some(own) = layer_rank(&s.module) else {
            continue;
        };
        for t in &graph[&s.module] {
            if let Some(r) = layer_rank(t) {
                if r > own {
                    bad.push(format!(
                        "{} ({}) imports {} ({}), a higher layer",
                        s.file,
                        LAYERS[own],
                        t.join("::"),
                        LAYERS[r]
                    ));
                }
            }
        }
    }
    bad
}

fn cycles(sources: &[Source]) -> Vec<String> {
    let graph = import_graph(sources);
    let mut state: BTreeMap<&ModPath, u8> = BTreeMap::new();
    let mut stack: Vec<&ModPath> = Vec::new();
    let mut found = Vec::new();
    fn visit<'a>(
        u: &'a ModPath,
        graph: &'a BTreeMap<ModPath, BTreeSet<ModPath>>,
        state: &mut BTreeMap<&'a ModPath, u8>,
        stack: &mut Vec<&'a ModPath>,
        found: &mut Vec<String>,
    ) {
        state.insert(u, 1);
        stack.push(u);
        for v in graph.get(u).into_iter().flatten() {
            match state.get(v) {
                Some(1) => {
                    let i = stack.iter().position(|w| *w == v).unwrap();
                    let mut c: Vec<String> = stack[i..].iter().map(|m| m.join("::")).collect();
                    c.push(v.join("::"));
                    found.push(c.join(" -> "));
                }
                Some(_) => {}
                None => visit(v, graph, state, stack, found),
            }
        }
        stack.pop();
        state.insert(u, 2);
    }
    for u in graph.keys() {
        if !state.contains_key(u) {
            visit(u, &graph, &mut state, &mut stack, &mut found);
        }
    }
    found
}

fn oversized(sources: &[Source]) -> Vec<String> {
    let mut bad = Vec::new();
    for s in sources {
        let lines: Vec<&str> = s.text.lines().collect();
        let code_lines = lines
            .iter()
            .position(|l| l.starts_with("#[cfg(test)]"))
            .unwrap_or(lines.len());
        if code_lines > MAX_FILE_LINES {
            bad.push(format!(
                "{}: {code_lines} lines before its tests (at most {MAX_FILE_LINES})",
                s.file
            ));
        }
        for (i, l) in lines[..code_lines].iter().enumerate() {
            let t = l.trim_start();
            let indent = &l[..l.len() - t.len()];
            let is_fn = [
                "fn ",
                "pub fn ",
                "pub(crate) fn ",
                "const fn ",
                "pub const fn ",
            ]
            .iter()
            .any(|p| t.starts_with(p));
            if !is_fn || t.ends_with(';') {
                continue;
            }
            let close = format!("{indent}}}");
            let Some(len) = lines[i..code_lines]
                .iter()
                .position(|m| *m == close)
                .map(|k| k + 1)
            else {
                continue;
            };
            let marked = (0..i)
                .rev()
                .map(|k| lines[k].trim())
                .take_while(|m| m.starts_with("//") || m.starts_with("#["))
                .any(|m| m == TEMPLATE_MARK);
            if len > MAX_FN_LINES && !marked {
                bad.push(format!(
                    "{}:{}: a function of {len} lines (at most {MAX_FN_LINES})",
                    s.file,
                    i + 1
                ));
            }
        }
    }
    bad
}

fn crate_sources() -> Vec<Source> {
    read_sources(&Path::new(env!("CARGO_MANIFEST_DIR")).join("src"))
}

#[test]
fn every_module_lives_in_a_layer_folder() {
    let strays: Vec<String> = crate_sources()
        .iter()
        .filter(|s| !s.module.is_empty() && layer_rank(&s.module).is_none())
        .map(|s| s.file.clone())
        .collect();
    assert!(
        strays.is_empty(),
        "files outside the layer folders {LAYERS:?}: {strays:?}"
    );
}

#[test]
fn no_import_goes_upward() {
    let bad = upward_imports(&crate_sources());
    assert!(bad.is_empty(), "upward imports:\n{}", bad.join("\n"));
}

#[test]
fn no_import_circle() {
    let bad = cycles(&crate_sources());
    assert!(bad.is_empty(), "import circles:\n{}", bad.join("\n"));
}

#[test]
fn files_and_functions_stay_small() {
    let bad = oversized(&crate_sources());
    assert!(bad.is_empty(), "too long:\n{}", bad.join("\n"));
}

// The checker itself, on sources made to break each rule.

fn src(file: &str, text: &str) -> Source {
    Source {
        module: module_of(Path::new(file)),
        file: file.to_string(),
        text: text.to_string(),
    }
}

#[test]
fn checker_finds_an_upward_import_in_every_form() {
    for text in [
        "use crate::cli::Backend;\n",
        "use crate::{physics::model, cli::args::{self, ConfigArgs}};\n",
        "fn f() { let _ = crate::output::files::fmt_f(1.0); }\n",
        "use super::super::study::runner::ArmRecord;\n",
    ] {
        let s = [
            src("engine/gpu/mod.rs", text),
            src("cli/args.rs", ""),
            src("output/files.rs", ""),
            src("study/runner.rs", ""),
            src("physics/model.rs", ""),
        ];
        assert_eq!(upward_imports(&s).len(), 1, "{text}");
    }
    let ok = [
        src(
            "study/runner.rs",
            "use crate::engine::Engine; // crate::cli::x\n",
        ),
        src("engine/mod.rs", ""),
        src("cli/mod.rs", ""),
    ];
    assert!(upward_imports(&ok).is_empty());
}

#[test]
fn checker_finds_a_circle_but_not_a_child_declaration() {
    let s = [
        src(
            "output/paper.rs",
            "use crate::output::paper_plots::write_plots;\n",
        ),
        src("output/paper_plots.rs", "use super::paper::dt_cases;\n"),
    ];
    assert_eq!(cycles(&s).len(), 1);
    let facade = [
        src(
            "output/plot/mod.rs",
            "mod band;\npub use band::{band_plot, band_plot_svg};\n",
        ),
        src("output/plot/band.rs", "use super::Band;\n"),
    ];
    assert_eq!(cycles(&facade).len(), 1);
    let ok = [
        src(
            "engine/mod.rs",
            "pub mod cpu;\nuse crate::engine::cpu as _c;\n",
        ),
        src("engine/cpu.rs", "use crate::physics::real::Real;\n"),
        src("physics/real.rs", ""),
    ];
    assert!(cycles(&ok).is_empty());
}

#[test]
fn checker_finds_long_functions_and_files_and_honours_the_template_mark() {
    let long_fn = format!("fn f() {{\n{}}}\n", "    let _ = 1;\n".repeat(MAX_FN_LINES));
    assert_eq!(oversized(&[src("stats/a.rs", &long_fn)]).len(), 1);
    let marked = format!("{TEMPLATE_MARK}\n{long_fn}");
    assert!(oversized(&[src("stats/a.rs", &marked)]).is_empty());
    let long_file = "const X: u8 = 0;\n".repeat(MAX_FILE_LINES + 1);
    assert_eq!(oversized(&[src("stats/a.rs", &long_file)]).len(), 1);
    let tested = format!("fn g() {{}}\n#[cfg(test)]\nmod tests {{\n{long_file}}}\n");
    assert!(oversized(&[src("stats/a.rs", &tested)]).is_empty());
}
