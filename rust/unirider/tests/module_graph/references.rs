//! What one file references: a parser of `use` trees and of paths written inline, over the
//! tokens, that knows a file's inline `mod` blocks.

use std::collections::BTreeSet;

use crate::tokens::{tokenize, Tok};

/// A module's path from its crate root: `[]` is `lib.rs`, `["control", "trim"]` is
/// `control/trim.rs`.
pub type Module = Vec<String>;

/// One imported or referenced path, as written, in the module `at` (file + inline modules).
#[derive(Clone, Debug)]
pub struct Reference {
    pub at: Module,
    pub segments: Vec<String>,
    /// The name it is known by here (`as` alias or last segment), for `use` items.
    pub name: Option<String>,
    /// A `pub use` (a candidate re-export).
    pub public_use: bool,
    pub line: usize,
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
pub fn references(file: &Module, src: &str, known: &BTreeSet<Module>) -> Vec<Reference> {
    let toks = tokenize(src);
    let mut out = Vec::new();
    // The inline `mod` blocks open here, each with the brace depth inside it.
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
                i = use_item(&toks, i, &current(&inline), &mut out);
                continue;
            }
            Tok::Ident(_) if toks.get(i + 1).map(|t| &t.0) == Some(&Tok::Sep) => {
                if let Some((reference, after)) = inline_path(&toks, i, &current(&inline), known) {
                    out.push(reference);
                    i = after;
                    continue;
                }
            }
            _ => {}
        }
        i += 1;
    }
    out
}

/// The `use` item at `toks[i]`, in module `at`: a reference per path of its tree. Returns the
/// index after its `;`.
fn use_item(toks: &[(Tok, usize)], i: usize, at: &Module, out: &mut Vec<Reference>) -> usize {
    let public_use = is_public(toks, i);
    let line = toks[i].1;
    let mut j = i + 1;
    let mut items = Vec::new();
    use_tree(toks, &mut j, Vec::new(), &mut items);
    for (segments, name) in items {
        out.push(Reference {
            at: at.clone(),
            segments,
            name,
            public_use,
            line,
        });
    }
    while j < toks.len() && toks[j].0 != Tok::Semi {
        j += 1;
    }
    j + 1
}

/// The path written inline from `toks[i]` in module `here` (`crate::…`, `super::…`, `self::…`
/// or a child module's `child::…`; not the tail of a longer path), and the index after it;
/// None where no such path starts there.
fn inline_path(toks: &[(Tok, usize)], i: usize, here: &Module, known: &BTreeSet<Module>) -> Option<(Reference, usize)> {
    let first = ident(toks.get(i))?;
    let after_sep = i > 0 && toks[i - 1].0 == Tok::Sep;
    let relative_child = {
        let mut m = here.clone();
        m.push(first.to_owned());
        known.contains(&m)
    };
    if after_sep || !(matches!(first, "crate" | "super" | "self") || relative_child) {
        return None;
    }
    let mut segments = vec![first.to_owned()];
    let mut j = i + 1;
    while toks.get(j).map(|t| &t.0) == Some(&Tok::Sep) {
        match ident(toks.get(j + 1)) {
            Some(s) => segments.push(s.to_owned()),
            None => break,
        }
        j += 2;
    }
    let reference = Reference {
        at: here.clone(),
        segments,
        name: None,
        public_use: false,
        line: toks[i].1,
    };
    Some((reference, j))
}
