//! No module cycles in either crate: data flows one way (`src/lib.rs`).
//!
//! The graph has one node per source file of `unirider` (`src/`) and of the binding
//! `unirider-py` (`../unirider-py/src/`): a file is a module, and its inline `mod` blocks (the
//! tests included) count as the file. An edge is every reference of a file to another module of
//! its crate: `use crate::…`, `use super::…`, `use self::…`, a `use child::…` of a child module,
//! and the same paths written inline (`crate::error::check_finite(…)`, `split_lqr::SplitLqr::new`
//! in the parent). Comments and string literals do not count; `mod` declarations are no edges.
//! One exception: a `pub use` of a module's own descendant (a parent re-exporting its children) is
//! no edge, and a path through such a re-export resolves to the child that defines the item, so
//! that a re-export can neither hide a cycle nor make one up.
//!
//! The checker is a tokenizer plus a `use`-tree parser, not a Rust parser: `checker_*` below pins
//! what it must find and what it must not.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// A module's path from its crate root: `[]` is `lib.rs`, `["control", "trim"]` is
/// `control/trim.rs`.
type Module = Vec<String>;

#[derive(Clone, Debug, PartialEq)]
enum Tok {
    Ident(String),
    /// `::`
    Sep,
    Open,
    Close,
    Semi,
    Comma,
    Star,
    Other(char),
}

fn is_ident_start(c: char) -> bool {
    c.is_alphabetic() || c == '_'
}

fn is_ident_char(c: char) -> bool {
    c.is_alphanumeric() || c == '_'
}

/// Skips a (raw) string literal whose opening quote is at `chars[i]` preceded by `hashes`
/// `#`s (raw when `raw`); returns the index after it.
fn skip_string(chars: &[char], mut i: usize, raw: bool, hashes: usize) -> usize {
    i += 1;
    while i < chars.len() {
        match chars[i] {
            '\\' if !raw => i += 2,
            '"' if (0..hashes).all(|k| chars.get(i + 1 + k) == Some(&'#')) => return i + 1 + hashes,
            _ => i += 1,
        }
    }
    i
}

/// Tokens with their line numbers; comments, strings, char literals and numbers dropped.
fn tokenize(src: &str) -> Vec<(Tok, usize)> {
    let chars: Vec<char> = src.chars().collect();
    let mut out = Vec::new();
    let (mut i, mut line) = (0, 1);
    let lines = |from: usize, to: usize| chars[from..to.min(chars.len())].iter().filter(|&&c| c == '\n').count();
    while i < chars.len() {
        let c = chars[i];
        let next = chars.get(i + 1).copied();
        let start = i;
        if c == '\n' {
            line += 1;
            i += 1;
        } else if c.is_whitespace() {
            i += 1;
        } else if c == '/' && next == Some('/') {
            while i < chars.len() && chars[i] != '\n' {
                i += 1;
            }
        } else if c == '/' && next == Some('*') {
            let mut depth = 0;
            while i < chars.len() {
                if chars[i] == '/' && chars.get(i + 1) == Some(&'*') {
                    depth += 1;
                    i += 2;
                } else if chars[i] == '*' && chars.get(i + 1) == Some(&'/') {
                    depth -= 1;
                    i += 2;
                    if depth == 0 {
                        break;
                    }
                } else {
                    i += 1;
                }
            }
            line += lines(start, i);
        } else if c == '"' {
            i = skip_string(&chars, i, false, 0);
            line += lines(start, i);
        } else if c == '\'' {
            // A char literal ('a', '\n', '\u{1F600}') or a lifetime / label ('a, 'static).
            if next == Some('\\') {
                i += 2;
                while i < chars.len() && chars[i] != '\'' {
                    i += 1;
                }
                i += 1;
            } else if chars.get(i + 2) == Some(&'\'') {
                i += 3;
            } else {
                i += 1;
            }
        } else if is_ident_start(c) {
            // Raw and byte strings (r"…", r#"…"#, b"…", br"…"), byte chars (b'x'), raw idents.
            let mut j = i;
            if chars[j] == 'b' && matches!(chars.get(j + 1), Some('"') | Some('\'') | Some('r')) {
                j += 1;
            }
            let raw = chars[j] == 'r' && matches!(chars.get(j + 1), Some('"') | Some('#'));
            if raw {
                let mut k = j + 1;
                while chars.get(k) == Some(&'#') {
                    k += 1;
                }
                if chars.get(k) == Some(&'"') {
                    i = skip_string(&chars, k, true, k - j - 1);
                    line += lines(start, i);
                    continue;
                }
                if k == j + 2 && chars.get(k).is_some_and(|&c| is_ident_start(c)) {
                    i = k; // r#ident: the identifier itself follows
                    continue;
                }
            }
            if j > i && chars[j] == '"' {
                i = skip_string(&chars, j, false, 0);
                line += lines(start, i);
                continue;
            }
            if j > i && chars[j] == '\'' {
                i = j; // b'x': handled as a char literal next round
                continue;
            }
            while i < chars.len() && is_ident_char(chars[i]) {
                i += 1;
            }
            out.push((Tok::Ident(chars[start..i].iter().collect()), line));
        } else if c.is_ascii_digit() {
            while i < chars.len() && (is_ident_char(chars[i]) || (chars[i] == '.' && chars.get(i + 1) != Some(&'.'))) {
                i += 1;
            }
        } else if c == ':' && next == Some(':') {
            out.push((Tok::Sep, line));
            i += 2;
        } else {
            let t = match c {
                '{' => Tok::Open,
                '}' => Tok::Close,
                ';' => Tok::Semi,
                ',' => Tok::Comma,
                '*' => Tok::Star,
                other => Tok::Other(other),
            };
            out.push((t, line));
            i += 1;
        }
    }
    out
}

/// One imported or referenced path, as written, in the module `at` (file + inline modules).
#[derive(Clone, Debug)]
struct Reference {
    at: Module,
    segments: Vec<String>,
    /// The name it is known by here (`as` alias or last segment), for `use` items.
    name: Option<String>,
    /// A `pub use` (a candidate re-export).
    public_use: bool,
    line: usize,
}

fn ident(t: Option<&(Tok, usize)>) -> Option<&str> {
    match t {
        Some((Tok::Ident(s), _)) => Some(s),
        _ => None,
    }
}

/// Parses one use tree at `toks[*i]` with the segments `prefix` before it.
fn use_tree(toks: &[(Tok, usize)], i: &mut usize, prefix: Vec<String>, out: &mut Vec<(Vec<String>, Option<String>)>) {
    let mut segs = prefix;
    loop {
        match toks.get(*i).map(|t| &t.0) {
            Some(Tok::Ident(s)) => {
                segs.push(s.clone());
                *i += 1;
                if toks.get(*i).map(|t| &t.0) == Some(&Tok::Sep) {
                    *i += 1;
                    continue;
                }
                break;
            }
            Some(Tok::Sep) => *i += 1,
            Some(Tok::Open) => {
                *i += 1;
                while *i < toks.len() && toks[*i].0 != Tok::Close {
                    use_tree(toks, i, segs.clone(), out);
                    if toks.get(*i).map(|t| &t.0) == Some(&Tok::Comma) {
                        *i += 1;
                    }
                }
                *i += 1;
                return;
            }
            Some(Tok::Star) => {
                *i += 1;
                out.push((segs, None));
                return;
            }
            _ => return,
        }
    }
    let mut name = None;
    if ident(toks.get(*i)) == Some("as") {
        name = ident(toks.get(*i + 1)).map(str::to_owned);
        *i += 2;
    }
    if segs.last().map(String::as_str) == Some("self") {
        segs.pop();
    }
    let name = name.or_else(|| segs.last().cloned());
    out.push((segs, name));
}

/// Whether the tokens just before `toks[i]` (a `use`) are a `pub` visibility.
fn is_public(toks: &[(Tok, usize)], i: usize) -> bool {
    match i.checked_sub(1).map(|k| &toks[k].0) {
        Some(Tok::Ident(s)) => s == "pub",
        Some(Tok::Other(')')) => {
            let open = (0..i - 1).rev().find(|&k| toks[k].0 == Tok::Other('('));
            open.is_some_and(|k| k > 0 && ident(toks.get(k - 1)) == Some("pub"))
        }
        _ => false,
    }
}

/// Every module reference of one file whose module is `file` (`known`: the module files, for
/// paths relative to the current module).
fn references(file: &Module, src: &str, known: &BTreeSet<Module>) -> Vec<Reference> {
    let toks = tokenize(src);
    let mut out = Vec::new();
    let mut inline: Vec<(String, usize)> = Vec::new();
    let mut depth = 0usize;
    let mut i = 0;
    let current = |inline: &[(String, usize)]| -> Module {
        let mut m = file.clone();
        m.extend(inline.iter().map(|(n, _)| n.clone()));
        m
    };
    while i < toks.len() {
        match &toks[i].0 {
            Tok::Open => depth += 1,
            Tok::Close => {
                if inline.last().is_some_and(|(_, d)| *d == depth) {
                    inline.pop();
                }
                depth = depth.saturating_sub(1);
            }
            Tok::Ident(kw) if kw == "mod" => {
                if let (Some(name), Some((Tok::Open, _))) = (ident(toks.get(i + 1)), toks.get(i + 2)) {
                    inline.push((name.to_owned(), depth + 1));
                    depth += 1;
                    i += 3;
                    continue;
                }
            }
            Tok::Ident(kw) if kw == "use" => {
                let public_use = is_public(&toks, i);
                let line = toks[i].1;
                let mut j = i + 1;
                let mut items = Vec::new();
                use_tree(&toks, &mut j, Vec::new(), &mut items);
                for (segments, name) in items {
                    out.push(Reference {
                        at: current(&inline),
                        segments,
                        name,
                        public_use,
                        line,
                    });
                }
                while j < toks.len() && toks[j].0 != Tok::Semi {
                    j += 1;
                }
                i = j + 1;
                continue;
            }
            Tok::Ident(first) if toks.get(i + 1).map(|t| &t.0) == Some(&Tok::Sep) => {
                let after_sep = i > 0 && toks[i - 1].0 == Tok::Sep;
                let here = current(&inline);
                let relative_child = {
                    let mut m = here.clone();
                    m.push(first.clone());
                    known.contains(&m)
                };
                if !after_sep && (matches!(first.as_str(), "crate" | "super" | "self") || relative_child) {
                    let line = toks[i].1;
                    let mut segments = vec![first.clone()];
                    let mut j = i + 1;
                    while toks.get(j).map(|t| &t.0) == Some(&Tok::Sep) {
                        match ident(toks.get(j + 1)) {
                            Some(s) => segments.push(s.to_owned()),
                            None => break,
                        }
                        j += 2;
                    }
                    out.push(Reference {
                        at: here,
                        segments,
                        name: None,
                        public_use: false,
                        line,
                    });
                    i = j;
                    continue;
                }
            }
            _ => {}
        }
        i += 1;
    }
    out
}

/// The absolute segments of a path written in module `at`, or None for another crate's path.
fn absolute(at: &Module, segments: &[String], known: &BTreeSet<Module>) -> Option<Vec<String>> {
    let mut base = at.clone();
    let mut rest = segments;
    match rest.first().map(String::as_str) {
        Some("crate") => {
            base.clear();
            rest = &rest[1..];
        }
        Some("self") => rest = &rest[1..],
        Some("super") => {
            while rest.first().map(String::as_str) == Some("super") {
                base.pop()?;
                rest = &rest[1..];
            }
        }
        Some(first) => {
            let mut child = at.clone();
            child.push(first.to_owned());
            if !known.contains(&child) {
                return None; // std::, unirider:: from the binding, a local name
            }
        }
        None => return None,
    }
    base.extend(rest.iter().cloned());
    Some(base)
}

/// The longest prefix of `path` that is a module file.
fn file_of(path: &[String], files: &BTreeSet<Module>) -> Module {
    (0..=path.len())
        .rev()
        .map(|n| path[..n].to_vec())
        .find(|m| files.contains(m))
        .unwrap_or_default()
}

/// What a crate's files reference: edges (from, to) with the line of the first reference.
#[derive(Debug, Default)]
struct Graph {
    edges: BTreeMap<(Module, Module), (Module, usize)>,
}

fn graph(sources: &[(Module, String)]) -> Graph {
    let files: BTreeSet<Module> = sources.iter().map(|(m, _)| m.clone()).collect();
    // `#[macro_export]` macros are items of the crate root: `crate::record!` is the file that
    // defines `macro_rules! record`.
    let mut macros: BTreeMap<String, Module> = BTreeMap::new();
    for (m, src) in sources {
        let toks = tokenize(src);
        for w in toks.windows(3) {
            if let (Tok::Ident(kw), Tok::Other('!'), Tok::Ident(name)) = (&w[0].0, &w[1].0, &w[2].0) {
                if kw == "macro_rules" {
                    macros.insert(name.clone(), m.clone());
                }
            }
        }
    }
    let refs: Vec<(Module, Reference)> = sources
        .iter()
        .flat_map(|(m, src)| references(m, src, &files).into_iter().map(move |r| (m.clone(), r)))
        .collect();
    // Re-exports: (module, name) → the absolute path it stands for.
    let mut reexports: BTreeMap<(Module, String), Vec<String>> = BTreeMap::new();
    for (file, r) in &refs {
        if let (true, Some(name), Some(abs)) = (r.public_use, &r.name, absolute(&r.at, &r.segments, &files)) {
            reexports.insert((file.clone(), name.clone()), abs);
        }
    }
    let resolve = |abs: &[String]| -> Module {
        let mut path = abs.to_vec();
        for _ in 0..32 {
            let m = file_of(&path, &files);
            if let (true, Some(defined)) = (m.is_empty(), path.first().and_then(|n| macros.get(n))) {
                return defined.clone();
            }
            match path
                .get(m.len())
                .and_then(|name| reexports.get(&(m.clone(), name.clone())))
            {
                Some(target) if target.as_slice() != path.as_slice() => {
                    let mut next = target.clone();
                    next.extend(path[m.len() + 1..].iter().cloned());
                    path = next;
                }
                _ => return m,
            }
        }
        file_of(&path, &files)
    };
    let mut g = Graph::default();
    for (file, r) in &refs {
        let Some(abs) = absolute(&r.at, &r.segments, &files) else {
            continue;
        };
        let target = resolve(&abs);
        // A parent's `pub use` of its own descendants is a re-export, not a dependency.
        if r.public_use && target.len() > file.len() && target.starts_with(file) {
            continue;
        }
        if &target != file {
            g.edges
                .entry((file.clone(), target))
                .or_insert_with(|| (file.clone(), r.line));
        }
    }
    g
}

/// The cycles of a graph: its strongly connected components of more than one module.
fn cycles(g: &Graph) -> Vec<Vec<Module>> {
    let nodes: BTreeSet<&Module> = g.edges.keys().flat_map(|(a, b)| [a, b]).collect();
    let succ = |n: &Module| -> Vec<&Module> { g.edges.keys().filter(|(a, _)| a == n).map(|(_, b)| b).collect() };
    // Reachability sets: the graphs have a few dozen nodes.
    let reach = |from: &Module| -> BTreeSet<Module> {
        let mut seen = BTreeSet::new();
        let mut stack = vec![from.clone()];
        while let Some(n) = stack.pop() {
            for s in succ(&n) {
                if seen.insert(s.clone()) {
                    stack.push(s.clone());
                }
            }
        }
        seen
    };
    let reachable: BTreeMap<&Module, BTreeSet<Module>> = nodes.iter().map(|&n| (n, reach(n))).collect();
    let mut done = BTreeSet::new();
    let mut out = Vec::new();
    for &n in &nodes {
        if done.contains(n) || !reachable[n].contains(n) {
            continue;
        }
        let scc: Vec<Module> = nodes
            .iter()
            .filter(|&&m| reachable[n].contains(m) && reachable[m].contains(n))
            .map(|&m| m.clone())
            .collect();
        done.extend(scc.iter().cloned());
        out.push(scc);
    }
    out
}

fn name(m: &Module) -> String {
    if m.is_empty() {
        "crate".into()
    } else {
        m.join("::")
    }
}

fn report(g: &Graph, found: &[Vec<Module>]) -> String {
    let mut s = String::new();
    for scc in found {
        s += &format!("cycle among {}:\n", scc.iter().map(name).collect::<Vec<_>>().join(", "));
        for ((a, b), (_, line)) in &g.edges {
            if scc.contains(a) && scc.contains(b) {
                s += &format!("  {} -> {} (line {line})\n", name(a), name(b));
            }
        }
    }
    s
}

fn sources_of(src: &Path) -> Vec<(Module, String)> {
    fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
        for entry in std::fs::read_dir(dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display())) {
            let path = entry.unwrap().path();
            if path.is_dir() {
                walk(&path, out);
            } else if path.extension().is_some_and(|e| e == "rs") {
                out.push(path);
            }
        }
    }
    let mut files = Vec::new();
    walk(src, &mut files);
    files.sort();
    files
        .into_iter()
        .map(|path| {
            let rel = path.strip_prefix(src).unwrap();
            let mut module: Module = rel
                .parent()
                .map(|p| p.iter().map(|c| c.to_string_lossy().into_owned()).collect())
                .unwrap_or_default();
            let stem = rel.file_stem().unwrap().to_string_lossy().into_owned();
            if !(stem == "mod" || (module.is_empty() && (stem == "lib" || stem == "main"))) {
                module.push(stem);
            }
            let text = std::fs::read_to_string(&path).unwrap();
            (module, text)
        })
        .collect()
}

fn assert_acyclic(src: &Path) {
    let sources = sources_of(src);
    assert!(sources.len() > 3, "{}: too few sources found", src.display());
    let g = graph(&sources);
    assert!(!g.edges.is_empty(), "{}: no references found", src.display());
    let found = cycles(&g);
    assert!(
        found.is_empty(),
        "module cycles in {}:\n{}",
        src.display(),
        report(&g, &found)
    );
}

#[test]
fn the_core_has_no_module_cycles() {
    assert_acyclic(&Path::new(env!("CARGO_MANIFEST_DIR")).join("src"));
}

/// The core's groups, bottom first: a module may name its own group and those below it, never
/// one above (`src/lib.rs`). The crate root is the face and re-exports from every group.
const LAYERS: [&[&str]; 6] = [
    &["error", "named", "schema", "interrupt"],
    &["physics"],
    &["simd"],
    &["control"],
    &["simulate"],
    &["env"],
];

fn layer(m: &Module) -> Option<usize> {
    let top = m.first()?;
    LAYERS.iter().position(|group| group.contains(&top.as_str()))
}

/// The references that run back up the layers, as "from -> to (line)".
fn arrows_up(g: &Graph) -> Vec<String> {
    g.edges
        .iter()
        .filter(|((from, to), _)| !from.is_empty() && layer(to) > layer(from))
        .map(|((from, to), (_, line))| format!("{} -> {} (line {line})", name(from), name(to)))
        .collect()
}

#[test]
fn the_cores_arrows_point_down_only() {
    let sources = sources_of(&Path::new(env!("CARGO_MANIFEST_DIR")).join("src"));
    let unplaced: Vec<String> = sources
        .iter()
        .filter(|(m, _)| !m.is_empty() && layer(m).is_none())
        .map(|(m, _)| name(m))
        .collect();
    assert!(unplaced.is_empty(), "modules in no layer of LAYERS: {unplaced:?}");
    let up = arrows_up(&graph(&sources));
    assert!(up.is_empty(), "references back up the layers:\n  {}", up.join("\n  "));
}

#[test]
fn checker_finds_an_arrow_back_up() {
    let g = synthetic(&[
        ("", "pub mod physics; pub mod control; pub use control::C;"),
        ("physics", "pub mod pedals;"),
        ("physics::pedals", "use crate::control::C;"),
        ("control", "use crate::physics::pedals; pub struct C;"),
    ]);
    assert_eq!(arrows_up(&g), ["physics::pedals -> control (line 1)"]);
}

#[test]
fn the_binding_has_no_module_cycles() {
    assert_acyclic(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../unirider-py/src"));
}

// --- the checker itself -----------------------------------------------------------------------

fn synthetic(files: &[(&str, &str)]) -> Graph {
    let sources: Vec<(Module, String)> = files
        .iter()
        .map(|(m, s)| {
            let module = if m.is_empty() {
                Vec::new()
            } else {
                m.split("::").map(str::to_owned).collect()
            };
            (module, s.to_string())
        })
        .collect();
    graph(&sources)
}

fn has_cycle(files: &[(&str, &str)]) -> bool {
    !cycles(&synthetic(files)).is_empty()
}

#[test]
fn checker_finds_a_two_module_cycle() {
    assert!(has_cycle(&[
        ("", "pub mod a; pub mod b;"),
        ("a", "use crate::b::B; pub struct A;"),
        ("b", "use crate::a::{self, A};"),
    ]));
    // Inline paths count, so do test modules.
    assert!(has_cycle(&[
        ("", "pub mod a; pub mod b;"),
        ("a", "fn f() { crate::b::g() }"),
        (
            "b",
            "pub fn g() {}\n#[cfg(test)]\nmod tests {\n    use super::*;\n    use crate::a::f;\n}"
        ),
    ]));
    // A longer ring, through super:: and a child path written in its parent.
    assert!(has_cycle(&[
        ("", "pub mod p; pub mod q;"),
        ("p", "pub mod c; pub trait T {}\nfn make() { c::C::new() }"),
        ("p::c", "use super::T; use crate::q::Q;"),
        ("q", "use crate::p::T;"),
    ]));
}

#[test]
fn checker_sees_through_re_exports() {
    // A parent re-exporting its children, used by them through `super::`, is no cycle.
    assert!(!has_cycle(&[
        ("", "pub mod p;"),
        ("p", "pub mod c; pub mod d; pub use c::C; pub use d::{D as Dee};"),
        ("p::c", "use super::Dee;"),
        ("p::d", "pub struct D;"),
    ]));
    // But a path through a re-export reaches the child that defines the item.
    assert!(has_cycle(&[
        ("", "pub mod p; pub mod x;"),
        ("p", "pub mod c; pub use c::Thing;"),
        ("p::c", "use crate::x::X; pub struct Thing;"),
        ("x", "use crate::p::Thing; pub struct X;"),
    ]));
    // Exported macros belong to the file that defines them, not to the crate root.
    assert!(has_cycle(&[
        ("", "pub mod a; pub mod b;"),
        ("a", "#[macro_export]\nmacro_rules! make { () => {} }\nuse crate::b::B;"),
        ("b", "crate::make!(); pub struct B;"),
    ]));
    // The crate root's re-exports too.
    assert!(has_cycle(&[
        ("", "pub mod a; pub mod b; pub use a::A;"),
        ("a", "use crate::b::B; pub struct A;"),
        ("b", "use crate::A; pub struct B;"),
    ]));
}

#[test]
fn checker_ignores_what_is_not_code() {
    assert!(!has_cycle(&[
        ("", "pub mod a; pub mod b;"),
        ("a", "use crate::b::B; pub struct A;"),
        (
            "b",
            "// use crate::a::A;\n/* crate::a::A /* nested */ crate::a::A */\n/// [`crate::a`]\n\
             const S: &str = \"crate::a::A\"; const R: &str = r#\"use crate::a;\"#;\n\
             fn f<'a>(x: &'a str) -> char { let _ = b'\\''; '\"' }\npub struct B;\n\
             use std::collections::BTreeMap; use unirider::a::A;",
        ),
    ]));
}

#[test]
fn checker_reads_this_crate() {
    let g = graph(&sources_of(&Path::new(env!("CARGO_MANIFEST_DIR")).join("src")));
    let edge = |a: &str, b: &str| {
        let m = |s: &str| s.split("::").map(str::to_owned).collect::<Module>();
        g.edges.contains_key(&(m(a), m(b)))
    };
    // A sample of references the sources are known to make, one of each form.
    assert!(edge("physics::model", "physics::dynamics"), "use crate::…");
    assert!(edge("control::split_lqr", "control"), "use super::…");
    assert!(edge("control::trim_lqr", "control::riccati"), "use super::child");
    assert!(edge("env::task", "control::trim_lqr"), "an inline crate:: path");
}
