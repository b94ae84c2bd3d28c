//! A crate's module graph from its files' references, re-exports seen through, and its cycles.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use crate::references::{references, Module, Reference};
use crate::tokens::{tokenize, Tok};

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
pub struct Graph {
    pub edges: BTreeMap<(Module, Module), (Module, usize)>,
}

/// `#[macro_export]` macros are items of the crate root: `crate::record!` is the file that
/// defines `macro_rules! record`.
fn macro_files(sources: &[(Module, String)]) -> BTreeMap<String, Module> {
    let mut macros = BTreeMap::new();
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
    macros
}

pub fn graph(sources: &[(Module, String)]) -> Graph {
    let files: BTreeSet<Module> = sources.iter().map(|(m, _)| m.clone()).collect();
    let macros = macro_files(sources);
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
pub fn cycles(g: &Graph) -> Vec<Vec<Module>> {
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

pub fn name(m: &Module) -> String {
    if m.is_empty() {
        "crate".into()
    } else {
        m.join("::")
    }
}

pub fn report(g: &Graph, found: &[Vec<Module>]) -> String {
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

/// The source files under `src`, each with its module path (`mod.rs`, `lib.rs` and `main.rs` stand
/// for their folder).
pub fn sources_of(src: &Path) -> Vec<(Module, String)> {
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
