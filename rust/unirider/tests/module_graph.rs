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
//! The checker is a tokenizer (`module_graph/tokens.rs`) plus a `use`-tree parser
//! (`module_graph/references.rs`) and the graph over them (`module_graph/graph.rs`), not a Rust
//! parser: `checker_*` below pins what it must find and what it must not.

#[path = "module_graph/graph.rs"]
mod graph;
#[path = "module_graph/references.rs"]
mod references;
#[path = "module_graph/tokens.rs"]
mod tokens;

use std::path::Path;

use graph::{cycles, graph, name, report, sources_of, Graph};
use references::Module;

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
    assert!(edge("env::task::rules", "control::trim_lqr"), "an inline crate:: path");
}
