//! The layout rules of `src/`, checked on every test run (docs/architecture.md):
//!
//! 1. One folder per layer, in this order: physics < setup < engine < stats < study < output <
//!    runtime < cli. A module imports only from its own layer or lower ones, never upward; unit
//!    tests included. A layer may have no files yet.
//! 2. No import circle between modules (files), inside a layer or across layers. Declaring a
//!    child module (`mod x;`) is not an import, and unit tests' imports are not part of it.
//! 3. No source file over 600 lines (its unit tests aside), and no function over 80 lines unless
//!    the line above it says `// layout: report template` (a report's text, read top to bottom).
//!
//! The checker is [`analyse`], a pure function of `(path under src/, text)` pairs that the tests
//! of the real tree and the checker's own tests (at the bottom, one per way a checker can go
//! blind) both call. It lexes each file (comments dropped; string, char and raw-string literals
//! kept whole, so `"http://…"` cuts nothing), reads `use` trees (braces, `self`, `as`), inline
//! paths from `crate`/`$crate`/`self`/`super`, a child module or an imported name, and
//! resolves every path that lands at the crate root through lib.rs: its `use`/`pub use` lines
//! and its macros (a macro's layer is that of the `$crate::` paths of its body). A root path
//! it cannot resolve is itself a violation, and so is a tree in which it finds too few files,
//! imports or functions to be believed.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;
use std::sync::OnceLock;

/// The layers, lowest first.
const LAYERS: [&str; 8] = [
    "physics", "setup", "engine", "stats", "study", "output", "runtime", "cli",
];
const MAX_FILE_LINES: usize = 600;
const MAX_FN_LINES: usize = 80;
const TEMPLATE_MARK: &str = "// layout: report template";
/// Less than this in `src/` means the checker, not the tree, is broken (the tree has about
/// twice as much of each).
const MIN_FILES: usize = 60;
const MIN_EDGES: usize = 200;
const MIN_FUNCTIONS: usize = 500;

type ModPath = Vec<String>;

// ---------------------------------------------------------------------------------------------
// The lexer.

#[derive(Clone, Copy, Debug, PartialEq)]
enum Kind {
    Ident,
    /// A string literal; `text` is its content.
    Str,
    /// A char, byte or number literal, or a lifetime.
    Lit,
    /// `::` or one punctuation character.
    Punct,
}

#[derive(Clone, Debug)]
struct Token {
    kind: Kind,
    text: String,
    line: usize,
}

impl Token {
    fn is(&self, p: &str) -> bool {
        matches!(self.kind, Kind::Punct | Kind::Ident) && self.text == p
    }
}

fn ident_char(c: char) -> bool {
    c.is_alphanumeric() || c == '_'
}

/// The tokens of a Rust source, comments dropped, with their line numbers.
fn lex(text: &str) -> Vec<Token> {
    let c: Vec<char> = text.chars().collect();
    let at = |k: usize| c.get(k).copied().unwrap_or('\0');
    let (mut i, mut line, mut out) = (0, 1, Vec::new());
    let mut push = |kind, text: String, line| out.push(Token { kind, text, line });
    while i < c.len() {
        let ch = c[i];
        let start_line = line;
        if ch == '\n' {
            line += 1;
            i += 1;
        } else if ch.is_whitespace() {
            i += 1;
        } else if ch == '/' && at(i + 1) == '/' {
            while i < c.len() && c[i] != '\n' {
                i += 1;
            }
        } else if ch == '/' && at(i + 1) == '*' {
            let mut depth = 0;
            while i < c.len() {
                if c[i] == '/' && at(i + 1) == '*' {
                    depth += 1;
                    i += 2;
                } else if c[i] == '*' && at(i + 1) == '/' {
                    depth -= 1;
                    i += 2;
                    if depth == 0 {
                        break;
                    }
                } else {
                    line += usize::from(c[i] == '\n');
                    i += 1;
                }
            }
        } else if let Some((content, next)) = string_at(&c, i) {
            line = start_line + c[i..next].iter().filter(|x| **x == '\n').count();
            push(Kind::Str, content, start_line);
            i = next;
        } else if ch == '\'' || (ch == 'b' && at(i + 1) == '\'') {
            let q = if ch == 'b' { i + 1 } else { i };
            if at(q + 1) == '\\' {
                // An escaped char: '\n', '\'', '\u{1F600}'.
                let mut k = q + 3;
                while k < c.len() && c[k] != '\'' {
                    k += 1;
                }
                push(Kind::Lit, c[i..=k.min(c.len() - 1)].iter().collect(), line);
                i = k + 1;
            } else if at(q + 2) == '\'' {
                push(Kind::Lit, c[i..q + 3].iter().collect(), line);
                i = q + 3;
            } else {
                // A lifetime or a label.
                let mut k = q + 1;
                while k < c.len() && ident_char(c[k]) {
                    k += 1;
                }
                push(Kind::Lit, c[i..k].iter().collect(), line);
                i = k;
            }
        } else if ch.is_ascii_digit() {
            let mut k = i;
            while k < c.len() && (ident_char(c[k]) || (c[k] == '.' && at(k + 1).is_ascii_digit())) {
                k += 1;
            }
            push(Kind::Lit, c[i..k].iter().collect(), line);
            i = k;
        } else if ident_char(ch) {
            let mut k = i;
            if ch == 'r' && at(i + 1) == '#' && ident_char(at(i + 2)) {
                k += 2; // a raw identifier: `r#use` is no keyword
            }
            while k < c.len() && ident_char(c[k]) {
                k += 1;
            }
            push(Kind::Ident, c[i..k].iter().collect(), line);
            i = k;
        } else if ch == ':' && at(i + 1) == ':' {
            push(Kind::Punct, "::".to_string(), line);
            i += 2;
        } else {
            push(Kind::Punct, ch.to_string(), line);
            i += 1;
        }
    }
    out
}

/// A string literal starting at `i` (`"…"`, `b"…"`, `c"…"`, `r#"…"#`, `br"…"`, `cr"…"`):
/// its content and the index after it.
fn string_at(c: &[char], i: usize) -> Option<(String, usize)> {
    if i > 0 && ident_char(c[i - 1]) {
        return None;
    }
    let mut k = i;
    if matches!(c.get(k), Some('b' | 'c')) {
        k += 1;
    }
    let raw = c.get(k) == Some(&'r');
    if raw {
        k += 1;
    }
    let hashes = c[k.min(c.len())..]
        .iter()
        .take_while(|x| **x == '#')
        .count();
    if (!raw && hashes > 0) || c.get(k + hashes) != Some(&'"') {
        return None;
    }
    let mut j = k + hashes + 1;
    let body = j;
    while j < c.len() {
        if !raw && c[j] == '\\' {
            j += 2;
            continue;
        }
        if c[j] == '"'
            && c[j + 1..]
                .iter()
                .take(hashes)
                .filter(|x| **x == '#')
                .count()
                == hashes
        {
            let content = c[body..j].iter().collect();
            return Some((content, j + 1 + hashes));
        }
        j += 1;
    }
    Some((c[body..].iter().collect(), c.len()))
}

/// For every bracket token, the index of its partner (unbalanced brackets: none).
fn partners(toks: &[Token]) -> Vec<Option<usize>> {
    let mut out = vec![None; toks.len()];
    let mut stack: Vec<usize> = Vec::new();
    for (i, t) in toks.iter().enumerate() {
        if t.kind != Kind::Punct {
            continue;
        }
        match t.text.as_str() {
            "(" | "[" | "{" => stack.push(i),
            ")" | "]" | "}" => {
                if let Some(o) = stack.pop() {
                    out[o] = Some(i);
                    out[i] = Some(o);
                }
            }
            _ => {}
        }
    }
    out
}

// ---------------------------------------------------------------------------------------------
// One file.

/// A path the code refers to, as written and as an absolute module path (segments after
/// `crate`), with the line and whether it sits in unit tests.
#[derive(Clone, Debug)]
struct Ref {
    written: String,
    path: ModPath,
    line: usize,
    in_test: bool,
}

#[derive(Debug)]
struct FnLen {
    name: String,
    line: usize,
    len: usize,
    marked: bool,
}

#[derive(Default, Debug)]
struct FileInfo {
    refs: Vec<Ref>,
    fns: Vec<FnLen>,
    /// Lines outside the unit tests.
    code_lines: usize,
    /// Top-level `use` paths by the name they bind (lib.rs's re-exports; None: a dependency's
    /// item), and globs.
    root_names: BTreeMap<String, Option<ModPath>>,
    root_globs: Vec<ModPath>,
    /// `macro_rules!` at the top level: name → the `$crate::` paths of its body.
    macros: BTreeMap<String, Vec<ModPath>>,
    /// Child modules declared `#[cfg(test)] mod x;`.
    test_children: BTreeSet<String>,
}

/// An inline module scope: its path, its parent scope and its token range.
struct Scope {
    path: ModPath,
    parent: Option<usize>,
    children: BTreeSet<String>,
    aliases: BTreeMap<String, ModPath>,
    globs: Vec<ModPath>,
}

/// Resolves the segments of a path written in `scope` to an absolute module path: `crate`,
/// `$crate`, `self`, `super`, a child module of the scope or a name a `use` of the scope
/// bound. Anything else (`std::…`, a local) is None.
fn absolute(scopes: &[Scope], scope: usize, segs: &[String]) -> Option<ModPath> {
    let (first, rest) = segs.split_first()?;
    let s = &scopes[scope];
    let mut base = match first.as_str() {
        "crate" | "$crate" => Vec::new(),
        "self" | "super" => s.path.clone(),
        f if s.children.contains(f) => {
            let mut p = s.path.clone();
            p.push(f.to_string());
            p
        }
        f => {
            let mut k = Some(scope);
            loop {
                let sc = &scopes[k?];
                if let Some(a) = sc.aliases.get(f) {
                    break a.clone();
                }
                // `use super::*` makes the parent's names visible.
                let parent = sc.parent?;
                if !sc.globs.contains(&scopes[parent].path) {
                    return None;
                }
                k = Some(parent);
            }
        }
    };
    let mut rest = rest;
    if first == "super" {
        base.pop()?;
    }
    while let Some((s, t)) = rest.split_first() {
        if s != "super" {
            break;
        }
        base.pop()?;
        rest = t;
    }
    base.extend(rest.iter().cloned());
    Some(base)
}

/// A `use` tree from `toks` (the tokens between `use` and `;`), expanded: every path with the
/// name it binds (None for a glob or `as _`).
fn expand_use(toks: &[Token]) -> Vec<(Vec<String>, Option<String>)> {
    fn tree(
        toks: &[Token],
        i: &mut usize,
        prefix: &[String],
        out: &mut Vec<(Vec<String>, Option<String>)>,
    ) {
        let mut path = prefix.to_vec();
        while let Some(t) = toks.get(*i) {
            if t.is("::") {
                *i += 1;
            } else if t.is("{") {
                *i += 1;
                while *i < toks.len() && !toks[*i].is("}") {
                    tree(toks, i, &path, out);
                    if toks.get(*i).is_some_and(|t| t.is(",")) {
                        *i += 1;
                    }
                }
                *i += 1;
                return;
            } else if t.is("*") {
                *i += 1;
                out.push((path, None));
                return;
            } else if t.kind == Kind::Ident && t.text != "as" {
                if t.text == "self" && !path.is_empty() && path.len() == prefix.len() {
                    // `a::{self}` binds `a`.
                } else {
                    path.push(t.text.clone());
                }
                *i += 1;
            } else if t.is("$") {
                *i += 1;
                if let Some(n) = toks.get(*i) {
                    path.push(format!("${}", n.text));
                    *i += 1;
                }
            } else {
                break;
            }
        }
        let mut name = path.last().cloned();
        if toks.get(*i).is_some_and(|t| t.is("as")) {
            name = toks
                .get(*i + 1)
                .map(|t| t.text.clone())
                .filter(|n| n != "_");
            *i += 2;
        }
        if !path.is_empty() {
            out.push((path, name));
        }
    }
    let mut out = Vec::new();
    let mut i = 0;
    while i < toks.len() {
        let before = i;
        tree(toks, &mut i, &[], &mut out);
        if i == before {
            i += 1;
        }
    }
    out
}

/// The token ranges of items under `#[cfg(test)]` (a test module, a test-only helper).
fn test_regions(toks: &[Token], pair: &[Option<usize>]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let pat = ["#", "[", "cfg", "(", "test", ")", "]"];
    for i in 0..toks.len() {
        if toks.len() - i < pat.len() || !pat.iter().zip(&toks[i..]).all(|(p, t)| t.is(p)) {
            continue;
        }
        let mut j = i + pat.len();
        while j + 1 < toks.len() && toks[j].is("#") && toks[j + 1].is("[") {
            j = pair[j + 1].map_or(toks.len(), |k| k + 1);
        }
        while j < toks.len() {
            let t = &toks[j];
            if t.is("(") || t.is("[") {
                j = pair[j].map_or(toks.len(), |k| k + 1);
            } else if t.is("{") {
                j = pair[j].unwrap_or(toks.len() - 1);
                break;
            } else if t.is(";") {
                break;
            } else {
                j += 1;
            }
        }
        out.push((i, j.min(toks.len() - 1)));
    }
    out
}

/// The inline module scopes of a file and, for every token, the innermost scope holding it.
fn scopes_of(
    module: &[String],
    toks: &[Token],
    pair: &[Option<usize>],
) -> (Vec<Scope>, Vec<usize>) {
    // At the crate root every layer is a child module, declared or not.
    let root_children = if module.is_empty() {
        LAYERS.iter().map(|l| l.to_string()).collect()
    } else {
        BTreeSet::new()
    };
    let mut scopes = vec![Scope {
        path: module.to_vec(),
        parent: None,
        children: root_children,
        aliases: BTreeMap::new(),
        globs: Vec::new(),
    }];
    let mut of = vec![0; toks.len()];
    let mut open: Vec<(usize, usize)> = Vec::new(); // (scope, closing token)
    for i in 0..toks.len() {
        while open.last().is_some_and(|&(_, end)| i > end) {
            open.pop();
        }
        let cur = open.last().map_or(0, |&(s, _)| s);
        of[i] = cur;
        let is_decl = toks[i].is("mod")
            && toks.get(i + 1).is_some_and(|t| t.kind == Kind::Ident)
            && (i == 0 || !toks[i - 1].is("::"));
        if !is_decl {
            continue;
        }
        let name = toks[i + 1].text.clone();
        scopes[cur].children.insert(name.clone());
        if toks.get(i + 2).is_some_and(|t| t.is("{")) {
            if let Some(end) = pair[i + 2] {
                let mut path = scopes[cur].path.clone();
                path.push(name);
                scopes.push(Scope {
                    path,
                    parent: Some(cur),
                    children: BTreeSet::new(),
                    aliases: BTreeMap::new(),
                    globs: Vec::new(),
                });
                open.push((scopes.len() - 1, end));
            }
        }
    }
    (scopes, of)
}

/// Everything [`analyse`] needs from one file.
fn read_file(module: &[String], text: &str) -> FileInfo {
    let toks = lex(text);
    let pair = partners(&toks);
    let tests = test_regions(&toks, &pair);
    let in_test = |i: usize| tests.iter().any(|&(a, b)| a <= i && i <= b);
    let (mut scopes, scope_of) = scopes_of(module, &toks, &pair);
    let mut info = FileInfo::default();

    // `use` statements: what each binds, then the paths they name.
    let mut uses: Vec<(usize, usize, usize)> = Vec::new(); // (use token, end, scope)
    for i in 0..toks.len() {
        // `use<'a>` (precise capturing in `impl Trait + use<'a>`) is no `use` statement.
        if toks[i].is("use") && !toks.get(i + 1).is_some_and(|t| t.is("<")) {
            let end = (i..toks.len())
                .find(|&k| toks[k].is(";"))
                .unwrap_or(toks.len());
            uses.push((i, end, scope_of[i]));
        }
    }
    let mut use_refs = Vec::new();
    for pass in 0..2 {
        use_refs.clear();
        for &(i, end, sc) in &uses {
            for (segs, name) in expand_use(&toks[i + 1..end]) {
                let abs = absolute(&scopes, sc, &segs);
                if let Some(abs) = &abs {
                    match &name {
                        Some(n) => {
                            scopes[sc].aliases.insert(n.clone(), abs.clone());
                        }
                        None => {
                            if !scopes[sc].globs.contains(abs) {
                                scopes[sc].globs.push(abs.clone());
                            }
                        }
                    }
                    use_refs.push(Ref {
                        written: segs.join("::"),
                        path: abs.clone(),
                        line: toks[i].line,
                        in_test: in_test(i),
                    });
                }
                if pass == 1 && sc == 0 && module.is_empty() {
                    match (name, abs) {
                        (Some(n), abs) => {
                            info.root_names.insert(n, abs);
                        }
                        (None, Some(abs)) => info.root_globs.push(abs),
                        (None, None) => {}
                    }
                }
            }
        }
    }
    info.refs = use_refs;
    let in_use = |k: usize| uses.iter().any(|&(a, b, _)| a <= k && k <= b);

    // Inline paths, `pub(in path)` aside, and root macros called by their bare name.
    let mut k = 0;
    while k < toks.len() {
        let t = &toks[k];
        if t.is("pub") && toks.get(k + 1).is_some_and(|t| t.is("(")) {
            k = pair[k + 1].map_or(k + 1, |e| e + 1);
            continue;
        }
        let dollar = t.is("$") && toks.get(k + 1).is_some_and(|t| t.is("crate"));
        let starts =
            (t.kind == Kind::Ident || dollar) && (k == 0 || !toks[k - 1].is("::")) && !in_use(k);
        if !starts {
            k += 1;
            continue;
        }
        let mut segs = vec![if dollar {
            "$crate".to_string()
        } else {
            t.text.clone()
        }];
        let mut j = k + if dollar { 2 } else { 1 };
        while toks.get(j).is_some_and(|t| t.is("::"))
            && toks.get(j + 1).is_some_and(|t| t.kind == Kind::Ident)
        {
            segs.push(toks[j + 1].text.clone());
            j += 2;
        }
        let bang = toks.get(j).is_some_and(|t| t.is("!"))
            && toks
                .get(j + 1)
                .is_some_and(|t| t.is("(") || t.is("[") || t.is("{"));
        if segs.len() > 1 || (bang && segs[0] != "macro_rules") {
            let sc = scope_of[k];
            let abs = if segs.len() > 1 {
                absolute(&scopes, sc, &segs)
            } else {
                Some(segs.clone()).filter(|_| !is_local_macro(&toks, &segs[0]))
            };
            if let Some(path) = abs {
                let path = if segs.len() == 1 {
                    vec![format!("{}!", segs[0])]
                } else {
                    path
                };
                info.refs.push(Ref {
                    written: segs.join("::"),
                    path,
                    line: t.line,
                    in_test: in_test(k),
                });
            }
        }
        k = j.max(k + 1);
    }

    // Paths in attributes' strings (`#[serde(with = "crate::x")]`).
    for i in 0..toks.len() {
        if toks[i].kind == Kind::Str && inside_attribute(&toks, &pair, i) {
            let segs: Vec<String> = toks[i].text.split("::").map(str::to_string).collect();
            if segs.len() > 1 && matches!(segs[0].as_str(), "crate" | "self" | "super") {
                if let Some(path) = absolute(&scopes, scope_of[i], &segs) {
                    info.refs.push(Ref {
                        written: toks[i].text.clone(),
                        path,
                        line: toks[i].line,
                        in_test: in_test(i),
                    });
                }
            }
        }
    }

    // Top-level macros and `#[cfg(test)] mod x;`.
    for i in 0..toks.len() {
        if scope_of[i] == 0
            && toks[i].is("macro_rules")
            && toks.get(i + 1).is_some_and(|t| t.is("!"))
        {
            let Some(name) = toks.get(i + 2).filter(|_| i + 3 < toks.len()) else {
                continue;
            };
            let end = pair[i + 3].unwrap_or(i + 3);
            let body: Vec<ModPath> = info
                .refs
                .iter()
                .filter(|r| {
                    r.line >= toks[i + 3].line
                        && r.line <= toks[end].line
                        && r.written.starts_with("$crate")
                })
                .map(|r| r.path.clone())
                .collect();
            info.macros.insert(name.text.clone(), body);
        }
    }
    for &(_, b) in &tests {
        if b >= 2 && toks[b].is(";") && toks[b - 2].is("mod") {
            info.test_children.insert(toks[b - 1].text.clone());
        }
    }

    // Functions: `fn name` with a body, whatever comes before `fn`.
    let lines: Vec<&str> = text.lines().collect();
    for i in 0..toks.len() {
        if !toks[i].is("fn")
            || in_test(i)
            || !toks.get(i + 1).is_some_and(|t| t.kind == Kind::Ident)
        {
            continue;
        }
        let mut j = i + 2;
        let body = loop {
            match toks.get(j) {
                None => break None,
                Some(t) if t.is("(") || t.is("[") => j = pair[j].map_or(toks.len(), |e| e + 1),
                Some(t) if t.is("{") => break pair[j],
                Some(t) if t.is(";") => break None,
                Some(_) => j += 1,
            }
        };
        let Some(close) = body else { continue };
        let line = toks[i].line;
        let marked = (0..line - 1)
            .rev()
            .map(|k| lines.get(k).map_or("", |l| l.trim()))
            .take_while(|m| m.starts_with("//") || m.starts_with("#["))
            .any(|m| m == TEMPLATE_MARK);
        info.fns.push(FnLen {
            name: toks[i + 1].text.clone(),
            line,
            len: toks[close].line - line + 1,
            marked,
        });
    }

    let test_lines: BTreeSet<usize> = tests
        .iter()
        .flat_map(|&(a, b)| toks[a].line..=toks[b].line)
        .collect();
    info.code_lines = text.lines().count() - test_lines.len();
    info
}

fn is_local_macro(toks: &[Token], name: &str) -> bool {
    toks.windows(3)
        .any(|w| w[0].is("macro_rules") && w[1].is("!") && w[2].text == name)
}

fn inside_attribute(toks: &[Token], pair: &[Option<usize>], i: usize) -> bool {
    (0..i).rev().take(64).any(|k| {
        toks[k].is("[")
            && k > 0
            && (toks[k - 1].is("#") || (toks[k - 1].is("!") && k > 1 && toks[k - 2].is("#")))
            && pair[k].is_some_and(|e| e > i)
    })
}

// ---------------------------------------------------------------------------------------------
// The tree.

/// What the checker found in a tree: the violations of each rule and how much it saw.
#[derive(Default, Debug)]
struct Analysis {
    strays: Vec<String>,
    upward: Vec<String>,
    unresolved: Vec<String>,
    cycles: Vec<String>,
    long_files: Vec<String>,
    long_fns: Vec<String>,
    files: usize,
    /// Distinct imports between two modules (unit tests' included).
    edges: usize,
    functions: usize,
}

/// `src/a/b.rs` → `a::b`, `src/a/mod.rs` → `a`, `src/lib.rs` → the root.
fn module_of(rel: &str) -> ModPath {
    let rel = rel.strip_suffix(".rs").unwrap_or(rel);
    let mut parts: Vec<String> = rel.split('/').map(str::to_string).collect();
    if parts.last().is_some_and(|p| p == "mod") {
        parts.pop();
    }
    if parts == ["lib"] {
        parts.clear();
    }
    parts
}

fn layer_rank(module: &[String]) -> Option<usize> {
    LAYERS
        .iter()
        .position(|l| module.first().is_some_and(|m| m == l))
}

struct Root {
    names: BTreeMap<String, Option<ModPath>>,
    globs: Vec<ModPath>,
    macros: BTreeMap<String, Vec<ModPath>>,
}

/// The modules a path lands in: its longest prefix that is a file's module (else its layer),
/// with a name at the crate root resolved through lib.rs. Err: a root name lib.rs does not
/// give.
fn targets(
    known: &BTreeSet<ModPath>,
    root: &Root,
    path: &[String],
    depth: usize,
) -> Result<Vec<ModPath>, ()> {
    let Some(first) = path.first() else {
        return Ok(Vec::new());
    };
    if depth > 8 {
        return Err(());
    }
    let in_tree = layer_rank(path).is_some() || known.iter().any(|k| k.first() == Some(first));
    if in_tree {
        let m = (1..=path.len())
            .rev()
            .map(|k| path[..k].to_vec())
            .find(|p| known.contains(p))
            .unwrap_or_else(|| path[..1].to_vec());
        return Ok(vec![m]);
    }
    let macro_name = first.strip_suffix('!').unwrap_or(first);
    if let Some(body) = root.macros.get(macro_name).filter(|_| path.len() == 1) {
        let mut out = Vec::new();
        for p in body {
            out.extend(targets(known, root, p, depth + 1)?);
        }
        return Ok(out);
    }
    if first.ends_with('!') {
        return Ok(Vec::new()); // a macro of std or of a dependency
    }
    if let Some(to) = root.names.get(first) {
        let Some(to) = to else {
            return Ok(Vec::new()); // a dependency's item, re-exported
        };
        let mut p = to.clone();
        p.extend(path[1..].iter().cloned());
        return targets(known, root, &p, depth + 1);
    }
    if root.globs.is_empty() {
        return Err(());
    }
    let mut out = Vec::new();
    for g in &root.globs {
        let mut p = g.clone();
        p.extend(path.iter().cloned());
        out.extend(targets(known, root, &p, depth + 1)?);
    }
    Ok(out)
}

/// The checker: every rule over the files of `src/`, given as (path under `src/`, text).
fn analyse(files: &[(&str, &str)]) -> Analysis {
    let mut a = Analysis {
        files: files.len(),
        ..Analysis::default()
    };
    let read: Vec<(String, ModPath, FileInfo)> = files
        .iter()
        .map(|(rel, text)| {
            (
                format!("src/{rel}"),
                module_of(rel),
                read_file(&module_of(rel), text),
            )
        })
        .collect();
    let known: BTreeSet<ModPath> = read.iter().map(|(_, m, _)| m.clone()).collect();
    let lib = read.iter().find(|(f, _, _)| f == "src/lib.rs");
    let root = Root {
        names: lib.map(|l| l.2.root_names.clone()).unwrap_or_default(),
        globs: lib.map(|l| l.2.root_globs.clone()).unwrap_or_default(),
        macros: lib.map(|l| l.2.macros.clone()).unwrap_or_default(),
    };
    // Files declared `#[cfg(test)] mod x;` are unit tests as a whole.
    let test_files: BTreeSet<ModPath> = read
        .iter()
        .flat_map(|(_, m, i)| {
            i.test_children.iter().map(move |c| {
                let mut p = m.clone();
                p.push(c.clone());
                p
            })
        })
        .collect();
    let mut graph: BTreeMap<ModPath, BTreeSet<ModPath>> = BTreeMap::new();
    let mut edges: BTreeSet<(ModPath, ModPath)> = BTreeSet::new();
    for (file, module, info) in &read {
        let is_test_file = test_files.contains(module);
        let crate_root = module.is_empty() || file == "src/main.rs";
        if !crate_root && layer_rank(module).is_none() {
            a.strays.push(file.clone());
        }
        if file != "src/main.rs" {
            check_imports(
                &mut a,
                &known,
                &root,
                file,
                module,
                info,
                is_test_file,
                &mut graph,
                &mut edges,
            );
        }
        if is_test_file {
            continue;
        }
        if info.code_lines > MAX_FILE_LINES {
            a.long_files.push(format!(
                "{file}: {} lines besides its unit tests (at most {MAX_FILE_LINES})",
                info.code_lines
            ));
        }
        a.functions += info.fns.len();
        for f in info
            .fns
            .iter()
            .filter(|f| f.len > MAX_FN_LINES && !f.marked)
        {
            a.long_fns.push(format!(
                "{file}:{}: fn {} has {} lines (at most {MAX_FN_LINES})",
                f.line, f.name, f.len
            ));
        }
    }
    a.edges = edges.len();
    a.cycles = cycles(&graph);
    a
}

#[allow(clippy::too_many_arguments)]
fn check_imports(
    a: &mut Analysis,
    known: &BTreeSet<ModPath>,
    root: &Root,
    file: &str,
    module: &ModPath,
    info: &FileInfo,
    is_test_file: bool,
    graph: &mut BTreeMap<ModPath, BTreeSet<ModPath>>,
    edges: &mut BTreeSet<(ModPath, ModPath)>,
) {
    let own = layer_rank(module);
    let mut told = BTreeSet::new();
    if !module.is_empty() {
        graph.entry(module.clone()).or_default();
    }
    for r in &info.refs {
        let Ok(ts) = targets(known, root, &r.path, 0) else {
            if !module.is_empty() {
                a.unresolved.push(format!(
                    "{file}:{}: `{}` names nothing at the crate root that lib.rs gives (a layer, a `use` or a macro of lib.rs)",
                    r.line, r.written
                ));
            }
            continue;
        };
        for t in ts.into_iter().filter(|t| t != module && !t.is_empty()) {
            if module.is_empty() {
                continue; // lib.rs belongs to no layer
            }
            edges.insert((module.clone(), t.clone()));
            if !r.in_test && !is_test_file {
                graph.entry(module.clone()).or_default().insert(t.clone());
            }
            if let (Some(o), Some(to)) = (own, layer_rank(&t)) {
                if to > o && told.insert(to) {
                    a.upward.push(format!(
                        "{file}:{}: {} imports {} ({}) through `{}`, a higher layer",
                        r.line,
                        LAYERS[o],
                        t.join("::"),
                        LAYERS[to],
                        r.written
                    ));
                }
            }
        }
    }
}

/// Every import circle, one per strongly connected set of modules, as one concrete circle.
fn cycles(graph: &BTreeMap<ModPath, BTreeSet<ModPath>>) -> Vec<String> {
    let reach = |from: &ModPath| -> BTreeSet<ModPath> {
        let mut seen = BTreeSet::new();
        let mut todo = vec![from.clone()];
        while let Some(u) = todo.pop() {
            for v in graph.get(&u).into_iter().flatten() {
                if seen.insert(v.clone()) {
                    todo.push(v.clone());
                }
            }
        }
        seen
    };
    let mut done: BTreeSet<ModPath> = BTreeSet::new();
    let mut out = Vec::new();
    for u in graph.keys() {
        if done.contains(u) || !reach(u).contains(u) {
            continue;
        }
        // The shortest circle through u (breadth first), and u's whole component marked done.
        let mut prev: BTreeMap<ModPath, ModPath> = BTreeMap::new();
        let mut queue = std::collections::VecDeque::from([u.clone()]);
        'bfs: while let Some(x) = queue.pop_front() {
            for v in graph.get(&x).into_iter().flatten() {
                if v == u {
                    prev.insert(u.clone(), x.clone());
                    break 'bfs;
                }
                if !prev.contains_key(v) {
                    prev.insert(v.clone(), x.clone());
                    queue.push_back(v.clone());
                }
            }
        }
        let mut circle = vec![u.join("::")];
        let mut x = prev[u].clone();
        while &x != u {
            circle.push(x.join("::"));
            x = prev[&x].clone();
        }
        circle.push(u.join("::"));
        circle.reverse();
        out.push(circle.join(" -> "));
        for v in reach(u) {
            if reach(&v).contains(u) {
                done.insert(v);
            }
        }
    }
    out
}

/// Complaints when the checker saw too little of a tree to be believed.
fn too_little(a: &Analysis) -> Vec<String> {
    let mut bad = Vec::new();
    for (what, n, min) in [
        ("files", a.files, MIN_FILES),
        ("imports between modules", a.edges, MIN_EDGES),
        ("functions", a.functions, MIN_FUNCTIONS),
    ] {
        if n < min {
            bad.push(format!(
                "found {n} {what}, fewer than {min}: is the checker blind?"
            ));
        }
    }
    bad
}

// ---------------------------------------------------------------------------------------------
// The real tree.

fn crate_analysis() -> &'static Analysis {
    static A: OnceLock<Analysis> = OnceLock::new();
    A.get_or_init(|| {
        fn walk(dir: &Path, out: &mut Vec<std::path::PathBuf>) {
            for e in std::fs::read_dir(dir).unwrap() {
                let p = e.unwrap().path();
                if p.is_dir() {
                    walk(&p, out);
                } else if p.extension().is_some_and(|x| x == "rs") {
                    out.push(p);
                }
            }
        }
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
        let mut paths = Vec::new();
        walk(&root, &mut paths);
        paths.sort();
        let files: Vec<(String, String)> = paths
            .iter()
            .map(|p| {
                let rel = p
                    .strip_prefix(&root)
                    .unwrap()
                    .to_string_lossy()
                    .replace('\\', "/");
                (rel, std::fs::read_to_string(p).unwrap())
            })
            .collect();
        let pairs: Vec<(&str, &str)> = files
            .iter()
            .map(|(p, t)| (p.as_str(), t.as_str()))
            .collect();
        analyse(&pairs)
    })
}

fn assert_none(what: &str, bad: &[String]) {
    assert!(bad.is_empty(), "{what}:\n{}", bad.join("\n"));
}

#[test]
fn every_module_lives_in_a_layer_folder() {
    assert_none("files outside the layer folders", &crate_analysis().strays);
}

#[test]
fn no_import_goes_upward() {
    let a = crate_analysis();
    assert_none(
        "paths at the crate root lib.rs does not give",
        &a.unresolved,
    );
    assert_none("upward imports", &a.upward);
}

#[test]
fn no_import_circle() {
    assert_none("import circles", &crate_analysis().cycles);
}

#[test]
fn files_and_functions_stay_small() {
    let a = crate_analysis();
    let bad: Vec<String> = a.long_files.iter().chain(&a.long_fns).cloned().collect();
    assert_none("too long", &bad);
}

#[test]
fn the_checker_saw_the_whole_tree() {
    assert_none("the checker saw too little", &too_little(crate_analysis()));
}

// ---------------------------------------------------------------------------------------------
// The checker itself, on small trees made to break each rule: one test per way it went blind
// before (issue 25, item 8), and the forms it always had to catch.

/// A lib.rs that declares every layer, as the real one does.
const LIB: &str = "pub mod physics;\npub mod setup;\npub mod engine;\npub mod study;\n\
                   pub mod stats;\npub mod output;\npub mod runtime;\npub mod cli;\n";

fn only<'a>(what: &str, found: &'a [String]) -> &'a str {
    assert_eq!(found.len(), 1, "{what}: {found:#?}");
    &found[0]
}

#[test]
fn checker_finds_an_upward_import_in_every_form() {
    for text in [
        "use crate::cli::Backend;\n",
        "use crate::{physics::model, cli::args::{self, ConfigArgs}};\n",
        "use crate::cli::args as a;\n",
        "fn f() { let _ = crate::output::files::fmt_f(1.0); }\n",
        "use super::super::study::runner::ArmRecord;\n",
        "use crate::output;\nfn f() { output::files::fmt_f(1.0); }\n",
        "fn f() { let _ = crate :: output :: files :: fmt_f(1.0); }\n",
        "#[serde(with = \"crate::output::files\")]\nstruct S;\n",
        "macro_rules! m { () => { $crate::output::files::x() }; }\n",
    ] {
        let a = analyse(&[
            ("lib.rs", LIB),
            ("engine/gpu/mod.rs", text),
            ("cli/args.rs", ""),
            ("output/files.rs", ""),
            ("study/runner.rs", ""),
            ("physics/model.rs", ""),
        ]);
        assert!(
            only(text, &a.upward).starts_with("src/engine/gpu/mod.rs:"),
            "{text}"
        );
        assert!(a.unresolved.is_empty(), "{text}: {:?}", a.unresolved);
    }
    let ok = analyse(&[
        ("lib.rs", LIB),
        (
            "study/runner.rs",
            "use crate::engine::Engine; // crate::cli::x\n",
        ),
        ("engine/mod.rs", ""),
        ("cli/mod.rs", "use crate::runtime::stream;\n"),
        ("runtime/stream.rs", "use crate::output::store;\n"),
    ]);
    assert!(ok.upward.is_empty(), "{:?}", ok.upward);
}

#[test]
fn checker_puts_runtime_between_output_and_cli() {
    let a = analyse(&[
        ("lib.rs", LIB),
        ("output/store.rs", "use crate::runtime::stream::Writer;\n"),
        ("runtime/stream.rs", "use crate::cli::args::ConfigArgs;\n"),
        ("cli/args.rs", "use crate::runtime::stream::Writer;\n"),
    ]);
    assert_eq!(a.upward.len(), 2, "{:#?}", a.upward);
    assert!(a.upward[0].contains("output imports runtime::stream (runtime)"));
    assert!(a.upward[1].contains("runtime imports cli::args (cli)"));
    // A layer with no files at all is no error.
    let empty = analyse(&[("lib.rs", LIB), ("cli/mod.rs", "use crate::output::x;\n")]);
    assert!(empty.upward.is_empty() && empty.strays.is_empty());
}

#[test]
fn checker_resolves_the_crate_root_through_lib_rs() {
    let lib = format!(
        "{LIB}pub use output::Table;\npub use crate::cli::{{args::Flags as Options, self as command}};\n\
         pub use wgpu;\n#[macro_export]\nmacro_rules! usage {{\n    ($($a:tt)*) => {{\n        \
         return Err($crate::setup::config::ConfigError::Usage(format!($($a)*)).into())\n    }};\n}}\n"
    );
    let tree = |file: &'static str, text: &'static str| {
        analyse(&[
            ("lib.rs", lib.as_str()),
            (file, text),
            ("output/mod.rs", ""),
            ("cli/args.rs", ""),
            ("setup/config.rs", ""),
        ])
    };
    // A re-export of lib.rs is the layer it comes from.
    let a = tree("physics/a.rs", "fn f(_: crate::Table) {}\n");
    assert!(
        only("Table", &a.upward).contains("physics imports output (output) through `crate::Table`")
    );
    let a = tree("stats/a.rs", "use crate::Options;\n");
    assert!(only("Options", &a.upward).contains("stats imports cli::args (cli)"));
    let a = tree("output/a.rs", "use crate::command::Command;\n");
    assert!(only("command", &a.upward).contains("output imports cli (cli)"));
    // A root macro is the layer of what its body names: setup here.
    let a = tree("physics/a.rs", "fn f() -> R { crate::usage!(\"bad\") }\n");
    assert!(only("usage!", &a.upward).contains("physics imports setup::config (setup)"));
    let a = tree(
        "physics/a.rs",
        "use crate::usage;\nfn f() -> R { usage!(\"bad\") }\n",
    );
    assert!(!a.upward.is_empty(), "a bare call after `use crate::usage`");
    for ok in [
        "fn f() -> R { crate::usage!(\"bad\") }\n",
        "use crate::wgpu::Device;\n",
    ] {
        let a = tree("engine/a.rs", ok);
        assert!(
            a.upward.is_empty() && a.unresolved.is_empty(),
            "{ok}: {a:?}"
        );
    }
    // A root path lib.rs does not give is an error, not a pass.
    let a = tree("physics/a.rs", "use crate::Hidden;\n");
    assert!(only("Hidden", &a.unresolved).contains("`crate::Hidden`"));
    let a = tree("physics/mod.rs", "use super::Hidden;\n");
    assert!(only("super", &a.unresolved).contains("`super::Hidden`"));
}

#[test]
fn checker_reads_on_after_and_inside_unit_tests() {
    let text = "fn f() {}\n\
                #[cfg(test)]\n\
                mod tests {\n    use super::*;\n    use crate::cli::Args;\n}\n\
                fn g() { let _ = crate::output::files::x(); }\n";
    let a = analyse(&[("lib.rs", LIB), ("physics/a.rs", text)]);
    assert_eq!(a.upward.len(), 2, "{:#?}", a.upward);
    assert!(a.upward[0].starts_with("src/physics/a.rs:5: physics imports cli"));
    assert!(a.upward[1].starts_with("src/physics/a.rs:7: physics imports output"));
    // Code after the tests is in the import graph (a circle), the tests are not.
    let circle = analyse(&[
        (
            "stats/a.rs",
            "#[cfg(test)]\nmod tests {}\nuse super::b::x;\n",
        ),
        ("stats/b.rs", "use super::a::y;\n"),
    ]);
    assert_eq!(
        only("circle", &circle.cycles),
        "stats::a -> stats::b -> stats::a"
    );
    let test_only = analyse(&[
        (
            "stats/a.rs",
            "#[cfg(test)]\nmod tests {\n    use crate::stats::b::x;\n}\n",
        ),
        ("stats/b.rs", "use super::a::y;\n"),
    ]);
    assert!(test_only.cycles.is_empty(), "{:?}", test_only.cycles);
    // The tests do not count towards the file's lines, the code after them does, and a long
    // function after them is found.
    let body = "const X: u8 = 0;\n".repeat(MAX_FILE_LINES - 5);
    let tests = format!(
        "#[cfg(test)]\nmod tests {{\n{}}}\n",
        "    const Y: u8 = 0;\n".repeat(700)
    );
    let ok = analyse(&[("stats/a.rs", &format!("{body}{tests}"))]);
    assert!(ok.long_files.is_empty(), "{:?}", ok.long_files);
    let after = analyse(&[("stats/a.rs", &format!("{tests}{body}{body}"))]);
    assert!(only("after", &after.long_files).contains("1190 lines besides its unit tests"));
    let long_fn = format!(
        "fn late() {{\n{}}}\n",
        "    let _ = 1;\n".repeat(MAX_FN_LINES)
    );
    let a = analyse(&[("stats/a.rs", &format!("{tests}{long_fn}"))]);
    assert!(only("late", &a.long_fns).contains("fn late has 82 lines"));
}

#[test]
fn checker_measures_functions_whatever_their_qualifiers() {
    for head in [
        "fn f()",
        "pub fn f()",
        "pub(crate) fn f()",
        "pub(super) fn f()",
        "pub(in crate::stats) fn f()",
        "async fn f()",
        "pub async fn f()",
        "unsafe fn f()",
        "pub unsafe fn f()",
        "const fn f() -> u8",
        "pub const unsafe fn f() -> u8",
        "extern \"C\" fn f()",
        "pub unsafe extern \"C\" fn f()",
        "fn f<T: Fn(u8) -> u8>(g: T) -> impl Fn() -> u8\nwhere\n    T: Copy,",
        "fn f(x: [u8; 4]) -> fn(u8) -> u8",
    ] {
        // 80 lines is allowed, 81 is not; an `impl`'s method too.
        let body = "    let _ = 1;\n".repeat(MAX_FN_LINES - 1 - head.lines().count());
        let fits = format!("{head} {{\n{body}}}\n");
        assert!(
            analyse(&[("stats/a.rs", &fits)]).long_fns.is_empty(),
            "{head}"
        );
        let long = format!("impl S {{\n    {head} {{\n{body}        let _ = 2;\n    }}\n}}\n");
        let a = analyse(&[("stats/a.rs", &long)]);
        assert!(
            only(head, &a.long_fns).contains("fn f has 81 lines"),
            "{head}"
        );
    }
    // Declarations without a body, and fn pointer types, are no functions.
    let a = analyse(&[(
        "stats/a.rs",
        "trait T {\n    fn f(&self);\n}\ntype F = fn(u8) -> u8;\n",
    )]);
    assert_eq!(a.functions, 0);
}

#[test]
fn checker_knows_string_char_and_raw_string_literals() {
    for text in [
        "fn f() { let u = \"http://example.org\"; let _ = crate::cli::X; }\n",
        "fn f() { let q = '\"'; let _ = crate::cli::X; }\n",
        "fn f() { let q = '\\''; let s = \"a\\\"//\"; let _ = crate::cli::X; }\n",
        "fn f() { let r = r#\"a \" // b\"#; let _ = crate::cli::X; }\n",
        "fn f() { let r = br##\"\"# //\"##; let _ = crate::cli::X; }\n",
        "fn f<'a>(x: &'a str) { /* /* nested */ crate::stats */ let _ = crate::cli::X; }\n",
    ] {
        let a = analyse(&[("lib.rs", LIB), ("output/a.rs", text)]);
        assert!(
            only(text, &a.upward).contains("output imports cli"),
            "{text}"
        );
    }
    for text in [
        "fn f() { let s = \"crate::cli::X\"; }\n",
        "fn f() { let s = r#\"use crate::cli::X;\"#; }\n",
        "/// Unlike [`crate::cli::X`].\nfn f() {}\n",
        "fn f() { /* use crate::cli::X; */ }\n",
        "fn f() { let c = '{'; }\n",
    ] {
        let a = analyse(&[("lib.rs", LIB), ("output/a.rs", text)]);
        assert!(a.upward.is_empty(), "{text}: {:?}", a.upward);
    }
    // Braces in literals do not end a function early or late.
    let body = "    let _ = \"}\";\n".repeat(MAX_FN_LINES);
    let a = analyse(&[(
        "stats/a.rs",
        &format!("fn f() {{\n{body}}}\nfn g() {{ '{{'; }}\n"),
    )]);
    assert!(only("braces", &a.long_fns).contains("fn f has 82 lines"));
    assert_eq!(a.functions, 2);
}

#[test]
fn checker_counts_what_it_sees_and_refuses_to_see_nothing() {
    let a = analyse(&[
        ("lib.rs", LIB),
        ("physics/a.rs", "pub fn a() {}\n"),
        (
            "setup/b.rs",
            "use crate::physics::a::a;\npub fn b() { a() }\n",
        ),
        (
            "engine/c.rs",
            "use crate::{physics::a, setup::b};\nfn c() {}\nfn d() {}\n",
        ),
    ]);
    assert_eq!((a.files, a.edges, a.functions), (4, 3, 4));
    assert!(
        too_little(&a).len() == 3,
        "a small tree is too little for the real test"
    );
    let blind = analyse(&[]);
    assert_eq!(too_little(&blind).len(), 3);
    assert!(too_little(crate_analysis()).is_empty());
}

#[test]
fn checker_finds_a_circle_but_not_a_child_declaration() {
    let a = analyse(&[
        (
            "output/paper.rs",
            "use crate::output::paper_plots::write_plots;\n",
        ),
        ("output/paper_plots.rs", "use super::paper::dt_cases;\n"),
    ]);
    assert_eq!(
        only("circle", &a.cycles),
        "output::paper -> output::paper_plots -> output::paper"
    );
    for facade in [
        "mod band;\npub use band::{band_plot, band_plot_svg};\n",
        "mod band;\npub fn plot() { band::band_plot() }\n",
    ] {
        let a = analyse(&[
            ("output/plot/mod.rs", facade),
            ("output/plot/band.rs", "use super::Band;\n"),
        ]);
        assert_eq!(
            only(facade, &a.cycles),
            "output::plot -> output::plot::band -> output::plot"
        );
    }
    let ok = analyse(&[
        (
            "engine/mod.rs",
            "pub mod cpu;\nuse crate::engine::cpu as _c;\n",
        ),
        (
            "engine/cpu.rs",
            "use crate::physics::real::Real;\npub(in crate::engine) fn f() {}\n",
        ),
        ("physics/real.rs", ""),
    ]);
    assert!(ok.cycles.is_empty(), "{:?}", ok.cycles);
}

#[test]
fn checker_finds_long_functions_and_files_and_honours_the_template_mark() {
    let long_fn = format!("fn f() {{\n{}}}\n", "    let _ = 1;\n".repeat(MAX_FN_LINES));
    assert_eq!(analyse(&[("stats/a.rs", &long_fn)]).long_fns.len(), 1);
    let marked = format!("{TEMPLATE_MARK}\n#[allow(clippy::x)]\n{long_fn}");
    assert!(analyse(&[("stats/a.rs", &marked)]).long_fns.is_empty());
    let long_file = "const X: u8 = 0;\n".repeat(MAX_FILE_LINES + 1);
    assert_eq!(analyse(&[("stats/a.rs", &long_file)]).long_files.len(), 1);
    let tested = format!("fn g() {{}}\n#[cfg(test)]\nmod tests {{\n{long_file}}}\n");
    let a = analyse(&[("stats/a.rs", &tested)]);
    assert!(a.long_files.is_empty() && a.long_fns.is_empty());
    let strays = analyse(&[("lib.rs", ""), ("main.rs", ""), ("util/x.rs", "")]);
    assert_eq!(strays.strays, ["src/util/x.rs"]);
}
