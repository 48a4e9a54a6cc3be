//! No module cycle at any level: in every folder of `src/` (`src/` itself included), the sibling
//! modules (a file `x.rs` or a folder `x/`; a folder's `mod.rs`, and `lib.rs`/`main.rs` at the
//! root, are the folder itself, not a sibling) form no cycle. A sibling `a` depends on a sibling
//! `b` when code in `a` names `b` by a path: `crate::…` (and `quell::…` from the binary),
//! `super::…` or `self::…` resolved from the module the path is written in, and the paths of
//! `use` groups (`use crate::method::{moves, trajectory::X}`, `use super::{a, b}`). A cycle fails
//! here, naming the folder, the modules and a `file:line` on each edge.
//!
//! What counts, and why:
//! - Files are read as Rust tokens (`proc-macro2`'s lexer), so comments, doc comments and string
//!   literals never count: an intra-doc link like [`crate::method::trajectory`] makes no
//!   compile-time dependency.
//! - Test code does not count: any item under `#[cfg(test)]` (a `mod tests { … }`, a test
//!   helper) and every file such an item declares (`#[cfg(test)] mod tests;` → `tests.rs`).
//! - An edge is a path that spells the sibling's name: what a `use` alias or a glob
//!   (`use super::*`) brings in, and re-exports, are not followed.
#![allow(clippy::unwrap_used, clippy::indexing_slicing)] // a test that panics fails, as it should

use proc_macro2::{Delimiter, Spacing, TokenStream, TokenTree};
use std::collections::{BTreeMap, BTreeSet};
use std::fmt;
use std::path::{Path, PathBuf};

/// A module's path from the crate root, e.g. `["workbench", "report"]`; the root is empty.
type ModPath = Vec<String>;

/// Where an edge is made: a file (relative to `src/`) and a line.
#[derive(Clone, Debug)]
struct Site {
    file: PathBuf,
    line: usize,
}

/// One folder's sibling graph: module → the siblings it names, each with the first site naming it.
type Graph = BTreeMap<String, BTreeMap<String, Site>>;

/// A path named in code: the module path it resolves to, and the line it starts on.
struct Mention {
    to: ModPath,
    line: usize,
}

/// What one file says outside test code: the paths it names, and the child modules it declares
/// test-only (`#[cfg(test)] mod tests;`).
#[derive(Default)]
struct Scan {
    mentions: Vec<Mention>,
    test_only: Vec<ModPath>,
}

/// The words a path can start from the crate root with: `crate` (also `$crate` in a macro) and
/// the library's name (the package's, which has no `-`), how the binary (`main.rs`, `cli/`)
/// names the library's modules.
const ROOTS: [&str; 2] = ["crate", env!("CARGO_PKG_NAME")];

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            rust_files(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

/// The module a file defines: `a/b.rs` and `a/b/mod.rs` are `a::b`; `lib.rs`/`main.rs` the root.
fn module_of(relative: &Path) -> ModPath {
    let mut path: ModPath = relative
        .with_extension("")
        .components()
        .map(|c| c.as_os_str().to_string_lossy().into_owned())
        .collect();
    let root_file = path.len() == 1 && (path[0] == "lib" || path[0] == "main");
    if root_file || path.last().is_some_and(|last| last == "mod") {
        path.pop();
    }
    path
}

fn is_punct(token: Option<&TokenTree>, ch: char) -> bool {
    matches!(token, Some(TokenTree::Punct(p)) if p.as_char() == ch)
}

/// A `::` starts at `i`.
fn is_path_sep(tokens: &[TokenTree], i: usize) -> bool {
    matches!(tokens.get(i), Some(TokenTree::Punct(p)) if p.as_char() == ':' && p.spacing() == Spacing::Joint)
        && is_punct(tokens.get(i + 1), ':')
}

fn ident(token: Option<&TokenTree>) -> Option<String> {
    match token {
        Some(TokenTree::Ident(i)) => Some(i.to_string()),
        _ => None,
    }
}

fn brace(token: Option<&TokenTree>) -> Option<Vec<TokenTree>> {
    match token {
        Some(TokenTree::Group(g)) if g.delimiter() == Delimiter::Brace => {
            Some(g.stream().into_iter().collect())
        }
        _ => None,
    }
}

fn line_of(token: &TokenTree) -> usize {
    token.span().start().line
}

/// `#[cfg(test)]` (`Some(false)`) or `#![cfg(test)]` (`Some(true)`, the whole module) at `i`,
/// with the number of tokens it takes.
fn cfg_test_at(tokens: &[TokenTree], i: usize) -> Option<(bool, usize)> {
    if !is_punct(tokens.get(i), '#') {
        return None;
    }
    let inner = is_punct(tokens.get(i + 1), '!');
    let at = i + 1 + usize::from(inner);
    match tokens.get(at) {
        Some(TokenTree::Group(g)) if g.delimiter() == Delimiter::Bracket => {
            let text: String = g.stream().to_string().split_whitespace().collect();
            (text == "cfg(test)").then_some((inner, at + 1 - i))
        }
        _ => None,
    }
}

/// The end of the item (or field, or statement) that starts at `start`: after its first `;` or
/// `,`, or after its first `{…}` body.
fn item_end(tokens: &[TokenTree], start: usize) -> usize {
    let mut j = start;
    while let Some(token) = tokens.get(j) {
        j += 1;
        match token {
            TokenTree::Punct(p) if p.as_char() == ';' || p.as_char() == ',' => break,
            TokenTree::Group(g) if g.delimiter() == Delimiter::Brace => break,
            _ => {}
        }
    }
    j
}

impl Scan {
    fn of(code: &str, module: &ModPath) -> Scan {
        let tokens: Vec<TokenTree> = code.parse::<TokenStream>().unwrap().into_iter().collect();
        let mut scan = Scan::default();
        scan.tokens(&tokens, module);
        scan
    }

    fn tokens(&mut self, tokens: &[TokenTree], module: &ModPath) {
        let mut i = 0;
        while i < tokens.len() {
            if let Some((inner, len)) = cfg_test_at(tokens, i) {
                if inner {
                    return;
                }
                let end = item_end(tokens, i + len);
                self.note_test_module(&tokens[i + len..end], module);
                i = end;
            } else if let (Some(true), Some(name), Some(body)) = (
                ident(tokens.get(i)).map(|w| w == "mod"),
                ident(tokens.get(i + 1)),
                brace(tokens.get(i + 2)),
            ) {
                let mut inline = module.clone();
                inline.push(name);
                self.tokens(&body, &inline);
                i += 3;
            } else if let Some(next) = self.path(tokens, i, module) {
                i = next;
            } else {
                if let TokenTree::Group(g) = &tokens[i] {
                    let inside: Vec<TokenTree> = g.stream().into_iter().collect();
                    self.tokens(&inside, module);
                }
                i += 1;
            }
        }
    }

    /// A skipped test-only item that declares a file module (`mod tests;`): that file is test code.
    fn note_test_module(&mut self, item: &[TokenTree], module: &ModPath) {
        for (k, token) in item.iter().enumerate() {
            if let (Some("mod"), Some(name), true) = (
                ident(Some(token)).as_deref(),
                ident(item.get(k + 1)),
                is_punct(item.get(k + 2), ';'),
            ) {
                let mut child = module.clone();
                child.push(name);
                self.test_only.push(child);
            }
        }
    }

    /// A path that starts at `i` from `crate`, the library's name, `self` or `super`: its
    /// mentions recorded, the index after it. Not a path's later segment (`a::self`).
    fn path(&mut self, tokens: &[TokenTree], i: usize, module: &ModPath) -> Option<usize> {
        let word = ident(tokens.get(i))?;
        let mut at = if ROOTS.contains(&word.as_str()) {
            ModPath::new()
        } else if word == "self" {
            module.clone()
        } else if word == "super" {
            module[..module.len().saturating_sub(1)].to_vec()
        } else {
            return None;
        };
        let later_segment =
            i >= 3 && is_path_sep(tokens, i - 2) && ident(tokens.get(i - 3)).is_some();
        if later_segment || !is_path_sep(tokens, i + 1) {
            return None;
        }
        let line = line_of(&tokens[i]);
        Some(self.rest_of_path(tokens, i + 1, &mut at, line))
    }

    /// From a `::` at `i`, the path's segments onto `at` (`super` goes up), then a `use` group
    /// if one ends it; records what it names and returns the index after it.
    fn rest_of_path(
        &mut self,
        tokens: &[TokenTree],
        mut i: usize,
        at: &mut ModPath,
        line: usize,
    ) -> usize {
        while is_path_sep(tokens, i) {
            if let Some(segment) = ident(tokens.get(i + 2)) {
                match segment.as_str() {
                    "super" => drop(at.pop()),
                    "self" => {}
                    _ => at.push(segment),
                }
                i += 3;
            } else if let Some(group) = brace(tokens.get(i + 2)) {
                self.use_group(&group, at);
                return i + 3;
            } else {
                break; // `::*` (a glob, not followed) or `::<…>` (a turbofish)
            }
        }
        self.mentions.push(Mention {
            to: at.clone(),
            line,
        });
        i
    }

    /// The trees of a `use` group, each relative to the `prefix` before the `{`.
    fn use_group(&mut self, group: &[TokenTree], prefix: &ModPath) {
        for tree in group.split(|t| is_punct(Some(t), ',')) {
            let Some(first) = tree.first() else { continue };
            match ident(Some(first)).as_deref() {
                Some("self") => self.mentions.push(Mention {
                    to: prefix.clone(),
                    line: line_of(first),
                }),
                Some(name) => {
                    let mut at = prefix.clone();
                    at.push(name.to_string());
                    self.rest_of_path(tree, 1, &mut at, line_of(first));
                }
                None => {
                    if let Some(nested) = brace(Some(first)) {
                        self.use_group(&nested, prefix);
                    }
                }
            }
        }
    }
}

/// Every folder's sibling graph (folder → graph), from the Rust files under `src`.
fn graphs(src: &Path) -> BTreeMap<ModPath, Graph> {
    let mut files = Vec::new();
    rust_files(src, &mut files);
    files.sort(); // the first site of an edge, the same on every file system
    let mut scans = Vec::new();
    let mut test_only = Vec::new();
    let mut modules = BTreeSet::new();
    for file in files {
        let relative = file.strip_prefix(src).unwrap().to_path_buf();
        let module = module_of(&relative);
        for k in 1..=module.len() {
            modules.insert(module[..k].to_vec());
        }
        let scan = Scan::of(&std::fs::read_to_string(&file).unwrap(), &module);
        test_only.extend(scan.test_only.iter().cloned());
        scans.push((relative, module, scan.mentions));
    }
    let mut graphs: BTreeMap<ModPath, Graph> = BTreeMap::new();
    for (file, from, mentions) in scans {
        if test_only.iter().any(|t| from.starts_with(t)) {
            continue;
        }
        for Mention { to, line } in mentions {
            // The two meet in the folder of their common prefix; deeper they are in different
            // folders, higher they are in the same sibling.
            let k = from.iter().zip(&to).take_while(|(a, b)| a == b).count();
            if k < from.len() && k < to.len() && modules.contains(&to[..=k]) {
                let site = Site {
                    file: file.clone(),
                    line,
                };
                graphs
                    .entry(from[..k].to_vec())
                    .or_default()
                    .entry(from[k].clone())
                    .or_default()
                    .entry(to[k].clone())
                    .or_insert(site);
            }
        }
    }
    graphs
}

/// Strongly connected components of more than one module (Tarjan).
fn components(edges: &Graph) -> Vec<BTreeSet<String>> {
    struct State<'a> {
        edges: &'a Graph,
        index: BTreeMap<&'a str, usize>,
        low: BTreeMap<&'a str, usize>,
        stack: Vec<&'a str>,
        found: Vec<BTreeSet<String>>,
    }
    fn visit<'a>(s: &mut State<'a>, v: &'a str) {
        let i = s.index.len();
        s.index.insert(v, i);
        s.low.insert(v, i);
        s.stack.push(v);
        for w in s.edges.get(v).into_iter().flat_map(BTreeMap::keys) {
            let w = w.as_str();
            if !s.index.contains_key(w) {
                visit(s, w);
                let lw = s.low[w];
                let lv = s.low.get_mut(v).unwrap();
                *lv = (*lv).min(lw);
            } else if s.stack.contains(&w) {
                let iw = s.index[w];
                let lv = s.low.get_mut(v).unwrap();
                *lv = (*lv).min(iw);
            }
        }
        if s.low[v] == s.index[v] {
            let mut component = BTreeSet::new();
            while let Some(w) = s.stack.pop() {
                component.insert(w.to_string());
                if w == v {
                    break;
                }
            }
            if component.len() > 1 {
                s.found.push(component);
            }
        }
    }
    let mut s = State {
        edges,
        index: BTreeMap::new(),
        low: BTreeMap::new(),
        stack: Vec::new(),
        found: Vec::new(),
    };
    for v in edges.keys() {
        if !s.index.contains_key(v.as_str()) {
            visit(&mut s, v);
        }
    }
    s.found
}

/// Siblings of one folder that depend on each other, with the edges between them.
#[derive(Debug)]
struct Cycle {
    folder: ModPath,
    modules: BTreeSet<String>,
    edges: Vec<(String, String, Site)>,
}

impl fmt::Display for Cycle {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let folder: String = self.folder.iter().map(|m| format!("{m}/")).collect();
        let modules: Vec<&str> = self.modules.iter().map(String::as_str).collect();
        write!(f, "cycle in src/{folder}: {}", modules.join(", "))?;
        for (a, b, site) in &self.edges {
            write!(
                f,
                "\n  {a} -> {b} (src/{}:{})",
                site.file.display(),
                site.line
            )?;
        }
        Ok(())
    }
}

/// Every cycle among the siblings of any folder under `src`.
fn cycles(src: &Path) -> Vec<Cycle> {
    let mut found = Vec::new();
    for (folder, graph) in graphs(src) {
        for modules in components(&graph) {
            let edges = modules
                .iter()
                .flat_map(|a| graph[a].iter().map(move |(b, site)| (a, b, site)))
                .filter(|(_, b, _)| modules.contains(*b))
                .map(|(a, b, site)| (a.clone(), b.clone(), site.clone()))
                .collect();
            found.push(Cycle {
                folder: folder.clone(),
                modules,
                edges,
            });
        }
    }
    found
}

#[test]
fn no_sibling_modules_form_a_cycle_at_any_level() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let report: Vec<String> = cycles(&src).iter().map(Cycle::to_string).collect();
    assert!(report.is_empty(), "{}", report.join("\n"));
}

/// A fixture `src/` in a temporary folder: `(path, code)` for each file.
fn fixture(files: &[(&str, &str)]) -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    for (path, code) in files {
        let path = dir.path().join(path);
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(path, code).unwrap();
    }
    dir
}

/// The cycles in a fixture, as (folder, modules) in `a::b` form.
fn found(files: &[(&str, &str)]) -> Vec<(String, Vec<String>)> {
    let dir = fixture(files);
    cycles(dir.path())
        .into_iter()
        .map(|c| (c.folder.join("::"), c.modules.into_iter().collect()))
        .collect()
}

fn cycle(folder: &str, modules: &[&str]) -> Vec<(String, Vec<String>)> {
    vec![(
        folder.to_string(),
        modules.iter().map(|m| m.to_string()).collect(),
    )]
}

#[test]
fn a_top_level_cycle_is_found() {
    let files = [
        ("lib.rs", "mod a;\nmod b;\nmod c;\n"),
        ("a.rs", "use crate::b::B;\n"),
        ("b.rs", "pub fn f() { crate::a::g() }\n"),
        (
            "c/mod.rs",
            "use crate::a::A;\n#[cfg(test)]\nmod tests { use crate::c; }\n",
        ),
    ];
    assert_eq!(found(&files), cycle("", &["a", "b"]));
    // The binary names the library by its name.
    let mut by_name = files;
    by_name[1] = ("a.rs", "use quell::b::B;\n");
    assert_eq!(found(&by_name), cycle("", &["a", "b"]));
}

/// Two modules of one folder naming each other by `crate::` paths; the report names the folder,
/// the modules and each edge's file and line.
#[test]
fn a_nested_cycle_by_crate_paths_is_found() {
    let files = [
        ("lib.rs", "mod x;\n"),
        ("x/mod.rs", "mod p;\nmod q;\npub use q::Q;\n"),
        ("x/p.rs", "//! p.\n\nuse crate::x::q::Q;\n"),
        (
            "x/q/mod.rs",
            "pub struct Q;\nfn f() {\n    let _ = crate::x::p::g();\n}\n",
        ),
    ];
    assert_eq!(found(&files), cycle("x", &["p", "q"]));
    let dir = fixture(&files);
    let report = cycles(dir.path())[0].to_string();
    let expected = "cycle in src/x/: p, q\n  p -> q (src/x/p.rs:3)\n  q -> p (src/x/q/mod.rs:3)";
    assert_eq!(report, expected);
}

/// `super::` resolves from the module it is written in: a file, a `mod.rs`, an inline module.
#[test]
fn a_nested_cycle_by_super_paths_is_found() {
    let files = [
        ("lib.rs", "mod x;\n"),
        ("x/mod.rs", "mod p;\nmod q;\n"),
        (
            "x/p.rs",
            "mod inner { fn f() { super::super::q::deep::g() } }\n",
        ),
        ("x/q/mod.rs", "mod deep;\n"),
        ("x/q/deep.rs", "pub fn g() { super::super::p::h() }\n"),
    ];
    assert_eq!(found(&files), cycle("x", &["p", "q"]));
    // One `super` fewer from `q/deep.rs` names `q`'s own child: no cycle.
    let mut acyclic = files;
    acyclic[4] = ("x/q/deep.rs", "pub fn g() { super::p::h() }\n");
    assert_eq!(found(&acyclic), vec![]);
}

/// A module named inside a `use` group (nested, or as `self`) is an edge like any path.
#[test]
fn a_cycle_through_use_groups_is_found() {
    let files = [
        ("lib.rs", "mod x;\n"),
        ("x/mod.rs", "mod p;\nmod q;\nmod r;\n"),
        ("x/p.rs", "use crate::{x::{r::R, q::{self as other}}, y};\n"),
        ("x/q.rs", "use super::{r, p::P};\n"),
        ("x/r.rs", "pub struct R;\n"),
    ];
    assert_eq!(found(&files), cycle("x", &["p", "q"]));
}

/// Comments (intra-doc links included), string literals and test code name no dependency.
#[test]
fn a_mention_in_a_comment_a_string_or_a_test_is_no_edge() {
    let files = [
        ("lib.rs", "mod a;\nmod b;\n"),
        ("a.rs", "use crate::b::B;\n"),
        (
            "b.rs",
            concat!(
                "//! Made for [`crate::a`].\n",
                "/// See [`crate::a::A`] and [`super::a`].\n",
                "pub struct B; // crate::a::A\n",
                "/* crate::a /* nested */ crate::a */\n",
                "pub fn name() -> &'static str { r#\"crate::a\"# }\n",
                "pub fn brace() -> char { '{' }\n",
                "pub fn named() -> &'static str { \"super::a::f\" }\n",
                "#[cfg(test)]\nfn helper() { crate::a::f() }\n",
                "#[cfg(test)]\nmod tests;\n",
                "#[cfg(test)]\nmod tests_inline { use crate::a; }\n",
            ),
        ),
        ("b/tests.rs", "use crate::a::A;\n"),
    ];
    assert_eq!(found(&files), vec![]);
}
