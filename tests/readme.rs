//! README stays a map a newcomer can follow: its contents list links every section, its first
//! screen gives the two commands and the hardware path, its Layout names what `src/` holds
//! (and only what is there), and the request schemas it shows are the ones `quell serve
//! --schemas` prints.
#![allow(clippy::unwrap_used, clippy::indexing_slicing)] // a test that panics fails, as it should

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use assert_cmd::Command;
use serde_json::Value;

const README: &str = include_str!("../README.md");

/// The root of the repository.
fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// The text of the `## NAME` section, up to the next `## `.
fn section(name: &str) -> &'static str {
    README
        .split(&format!("\n## {name}\n"))
        .nth(1)
        .and_then(|s| s.split("\n## ").next())
        .unwrap_or_else(|| panic!("README has a section '## {name}'"))
}

/// What README writes between backticks in `text`.
fn quoted(text: &str) -> impl Iterator<Item = &str> {
    text.split('`').skip(1).step_by(2)
}

/// `tests/fixtures/{a,b}/` as `tests/fixtures/a/` and `tests/fixtures/b/`.
fn expanded(path: &str) -> Vec<String> {
    match (path.find('{'), path.find('}')) {
        (Some(open), Some(close)) if open < close => path[open + 1..close]
            .split(',')
            .map(|alt| format!("{}{alt}{}", &path[..open], &path[close + 1..]))
            .collect(),
        _ => vec![path.to_string()],
    }
}

/// The folders of the repository a path in Layout may start from.
const ROOTS: &[&str] = &[
    "src/",
    "tests/",
    "benches/",
    "profiles/",
    "recordings/",
    "themes/",
];

/// Does `name` (a file, or a folder ending in `/`) lie somewhere under `dir`?
fn lies_under(dir: &Path, name: &str) -> bool {
    let name = name.trim_end_matches('/');
    if dir.join(name).exists() {
        return true;
    }
    std::fs::read_dir(dir)
        .into_iter()
        .flatten()
        .flatten()
        .any(|e| e.path().is_dir() && lies_under(&e.path(), name))
}

/// A heading's anchor, as GitHub makes it: lower case, spaces as hyphens, punctuation out.
fn anchor(heading: &str) -> String {
    heading
        .to_lowercase()
        .chars()
        .filter_map(|c| match c {
            ' ' => Some('-'),
            '-' | '_' => Some(c),
            c if c.is_alphanumeric() => Some(c),
            _ => None,
        })
        .collect()
}

#[test]
fn layout_names_only_what_is_there() {
    let mut missing = Vec::new();
    // One item of the list (or paragraph) at a time: a bare name such as `hardware.rs` lies
    // under a folder the item named before it.
    for item in section("Layout")
        .split("\n- ")
        .flat_map(|i| i.split("\n\n"))
    {
        let mut folders: Vec<String> = Vec::new();
        for path in quoted(item).flat_map(expanded) {
            let looks_like_path = path.ends_with('/') || path.ends_with(".rs");
            if ROOTS.iter().any(|r| path.starts_with(r)) {
                if !root().join(&path).exists() {
                    missing.push(path.clone());
                }
                if path.starts_with("src/") && path.ends_with('/') {
                    folders.push(path);
                }
            } else if looks_like_path
                && !path.contains(' ')
                && !folders.iter().any(|f| lies_under(&root().join(f), &path))
                && !root().join(&path).exists()
            {
                missing.push(format!("{path} (under {folders:?})"));
            }
        }
    }
    assert!(
        missing.is_empty(),
        "README's Layout names {missing:?}, not in the tree"
    );
}

#[test]
fn layout_names_every_part_of_src() {
    let named: BTreeSet<&str> = quoted(section("Layout")).collect();
    let mut unnamed = Vec::new();
    for entry in std::fs::read_dir(root().join("src")).unwrap() {
        let entry = entry.unwrap();
        let name = entry.file_name().to_string_lossy().into_owned();
        let path = if entry.path().is_dir() {
            format!("src/{name}/")
        } else {
            format!("src/{name}")
        };
        if !named.contains(path.as_str()) {
            unnamed.push(path);
        }
    }
    unnamed.sort();
    assert!(
        unnamed.is_empty(),
        "README's Layout does not name {unnamed:?}"
    );
}

/// README's lines outside its fenced code blocks (where a shell comment starts with `#` too).
fn prose() -> impl Iterator<Item = &'static str> {
    let mut fenced = false;
    README.lines().filter(move |l| {
        if l.starts_with("```") {
            fenced = !fenced;
            return false;
        }
        !fenced
    })
}

/// Where each `[label]: #anchor` line sends its label.
fn references() -> BTreeMap<&'static str, &'static str> {
    prose()
        .filter_map(|l| l.strip_prefix('[')?.split_once("]: #"))
        .collect()
}

/// The anchors the **Contents** list links to: `[label](#anchor)`, or `[label]` whose
/// reference is at the end.
fn contents_links() -> Vec<String> {
    let contents = README
        .split("\n**Contents**\n")
        .nth(1)
        .and_then(|s| s.split("\n\n").next())
        .expect("README has a **Contents** list");
    let references = references();
    let mut links = Vec::new();
    for piece in contents.split('[').skip(1) {
        let Some((label, after)) = piece.split_once(']') else {
            continue;
        };
        let anchor = match after.strip_prefix("(#") {
            Some(inline) => inline.split(')').next().unwrap(),
            None => references
                .get(label)
                .unwrap_or_else(|| panic!("[{label}] has a reference")),
        };
        links.push(anchor.to_string());
    }
    links
}

#[test]
fn the_contents_link_every_section_and_only_sections() {
    let headings: Vec<&str> = prose()
        .filter_map(|l| l.strip_prefix("### ").or_else(|| l.strip_prefix("## ")))
        .collect();
    let anchors: BTreeSet<String> = headings.iter().map(|h| anchor(h)).collect();
    assert_eq!(anchors.len(), headings.len(), "no two headings alike");
    let linked: BTreeSet<String> = contents_links().into_iter().collect();
    for link in &linked {
        assert!(anchors.contains(link), "#{link} is no heading");
    }
    for heading in &headings {
        assert!(
            linked.contains(&anchor(heading)),
            "the contents link '{heading}'"
        );
    }
}

#[test]
fn the_first_screen_gives_the_two_commands_and_the_hardware_path() {
    let screen: Vec<&str> = README.lines().take(40).collect();
    let has = |what: &str| screen.iter().any(|l| l.contains(what));
    // `cargo test` alone on its line: the command CI runs (`.ci/run`).
    assert!(screen.contains(&"cargo run --release"));
    assert!(screen.contains(&"cargo test"));
    for what in [
        "quell emulate --link /tmp/quell-bus --sim --imu-link /tmp/quell-imu",
        "quell --profile bench-sim move",
        "quell --profile bench move",
        "read [Hardware]",
    ] {
        assert!(has(what), "the first 40 lines give {what}");
    }
}

/// The ```json blocks of README's **Requests** paragraph, as values.
fn readme_request_schemas() -> Vec<Value> {
    let requests = section("Operation: `quell serve`")
        .split("\n**Requests**")
        .nth(1)
        .and_then(|s| s.split("\n**Trajectories.**").next())
        .unwrap();
    requests
        .split("```json\n")
        .skip(1)
        .map(|block| serde_json::from_str(block.split("```").next().unwrap()).unwrap())
        .collect()
}

#[test]
fn serve_prints_the_request_schemas_readme_shows() {
    let out = Command::cargo_bin("quell")
        .unwrap()
        .args(["serve", "--schemas"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{out:?}");
    let printed: Vec<Value> = String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    // As values: README lays them out for reading.
    assert!(
        printed == readme_request_schemas(),
        "quell serve --schemas printed {printed:#?}"
    );
}
