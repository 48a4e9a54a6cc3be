//! Every committed bad input, run through the binary (issue 13): one file per bad case under
//! tests/fixtures/{profiles,maps,themes,recording}/, and beside them one manifest, `bad.toml`,
//! saying for each case how quell is run on it, the exit status it must give and what its
//! stderr must say (for a TOML file: the file, the line and the key). Whatever the case, quell
//! must not panic, abort, hang or print a raw control character.
//!
//! `cargo test --test bad_inputs -- --nocapture` prints each case's first line of stderr.
#![allow(clippy::unwrap_used, clippy::indexing_slicing)] // a test that panics fails, as it should

use std::path::Path;
use std::time::{Duration, Instant};

use serde::Deserialize;

/// The folders with a manifest.
const FOLDERS: [&str; 4] = ["profiles", "maps", "themes", "recording"];
const MANIFEST: &str = "bad.toml";
/// One case may take this long; it is killed (and fails) after it.
const CASE_TIMEOUT: Duration = Duration::from_secs(20);

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Manifest {
    /// How quell is run on a case, unless the case says otherwise.
    args: Vec<String>,
    /// Run on a pseudo-terminal (under `script`): what it shows is checked as its stderr.
    #[serde(default)]
    tty: bool,
    /// Files in the folder that are not bad cases (other tests use them).
    #[serde(default)]
    elsewhere: Vec<String>,
    #[serde(rename = "case")]
    cases: Vec<Case>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Case {
    file: String,
    /// What is wrong with it.
    #[serde(default)]
    why: String,
    #[serde(default)]
    args: Option<Vec<String>>,
    exit: i32,
    /// Substrings stderr must contain.
    stderr: Vec<String>,
}

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn load(folder: &str) -> Manifest {
    let path = root().join("tests/fixtures").join(folder).join(MANIFEST);
    let text = std::fs::read_to_string(&path)
        .unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()));
    toml::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// Whether `script` (util-linux) can give quell a terminal; on CI it must.
fn have_script() -> bool {
    let ok = std::process::Command::new("script")
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success());
    assert!(
        ok || std::env::var_os("CI").is_none(),
        "script (util-linux) is missing on CI"
    );
    ok
}

/// A shell word for `script -c`.
fn sh_quote(s: &str) -> String {
    format!("'{}'", s.replace('\'', r"'\''"))
}

struct Ran {
    code: Option<i32>,
    stdout: String,
    stderr: String,
}

/// Runs quell with `args` from the crate's root, its data and config directories in `home`.
fn run(args: &[String], tty: bool, home: &Path) -> Ran {
    let mut cmd = if tty {
        let line = std::iter::once(sh_quote(env!("CARGO_BIN_EXE_quell")))
            .chain(args.iter().map(|a| sh_quote(a)))
            .collect::<Vec<_>>()
            .join(" ");
        let mut c = assert_cmd::Command::new("script");
        c.args(["-qec", &line, "/dev/null"]);
        c
    } else {
        let mut c = assert_cmd::Command::cargo_bin("quell").unwrap();
        c.args(args);
        c
    };
    let out = cmd
        .current_dir(root())
        .env("XDG_DATA_HOME", home.join("data"))
        .env("XDG_CONFIG_HOME", home.join("config"))
        .env("HOME", home)
        .env_remove("NO_COLOR")
        .timeout(CASE_TIMEOUT)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    if tty {
        // script puts what the terminal showed, stdout and stderr alike, on its stdout.
        Ran {
            code: out.status.code(),
            stdout: String::new(),
            stderr: stdout.replace("\r\n", "\n") + &stderr,
        }
    } else {
        Ran {
            code: out.status.code(),
            stdout,
            stderr,
        }
    }
}

/// What is wrong with the way quell answered `case`, if anything.
fn check(case: &Case, file: &str, ran: &Ran) -> Vec<String> {
    let mut wrong = Vec::new();
    match ran.code {
        None => wrong.push(format!(
            "no exit status: killed after {CASE_TIMEOUT:?} (a hang?) or by a signal"
        )),
        Some(101) => wrong.push("exit 101: a panic".into()),
        Some(134) => wrong.push("exit 134: an abort".into()),
        Some(c) if c != case.exit => wrong.push(format!("exit {c}, want {}", case.exit)),
        Some(_) => {}
    }
    if ran.stderr.contains("panicked") {
        wrong.push("stderr tells of a panic".into());
    }
    for want in &case.stderr {
        let want = want.replace("{file}", file);
        if !ran.stderr.contains(&want) {
            wrong.push(format!("stderr lacks {want:?}"));
        }
    }
    if let Some(c) = ran
        .stderr
        .chars()
        .find(|&c| c.is_control() && !matches!(c, '\n' | '\t'))
    {
        wrong.push(format!("stderr holds a raw control character {c:?}"));
    }
    if case.exit == 2 && !ran.stdout.is_empty() {
        wrong.push(format!("refused, yet a report on stdout: {:?}", ran.stdout));
    }
    wrong
}

#[test]
fn every_bad_input_fixture_gets_its_error() {
    let started = Instant::now();
    let script = have_script();
    let mut failures = Vec::new();
    let mut ran_cases = 0;
    for folder in FOLDERS {
        let manifest = load(folder);
        let dir = root().join("tests/fixtures").join(folder);
        // Every file here is a case or is named as used elsewhere; every case's file is here.
        let named: Vec<&str> = manifest
            .cases
            .iter()
            .map(|c| c.file.as_str())
            .chain(manifest.elsewhere.iter().map(String::as_str))
            .collect();
        for entry in std::fs::read_dir(&dir).unwrap() {
            let name = entry.unwrap().file_name().to_string_lossy().into_owned();
            if name != MANIFEST && !named.contains(&name.as_str()) {
                failures.push(format!(
                    "{folder}/{name}: in no case of {MANIFEST} nor in its `elsewhere`"
                ));
            }
        }
        for name in &named {
            if !dir.join(name).is_file() {
                failures.push(format!("{folder}/{name}: named in {MANIFEST} but missing"));
            }
        }
        if manifest.tty && !script {
            eprintln!("skipped {folder}: script (util-linux) is not installed");
            continue;
        }
        for case in &manifest.cases {
            let file = format!("tests/fixtures/{folder}/{}", case.file);
            let tmp = tempfile::tempdir().unwrap();
            let home = tempfile::tempdir().unwrap();
            let args: Vec<String> = case
                .args
                .as_ref()
                .unwrap_or(&manifest.args)
                .iter()
                .map(|a| {
                    a.replace("{file}", &file)
                        .replace("{tmp}", &tmp.path().display().to_string())
                })
                .collect();
            let ran = run(&args, manifest.tty, home.path());
            ran_cases += 1;
            let first = ran.stderr.lines().find(|l| !l.trim().is_empty());
            println!(
                "{folder}/{} [{}] exit {}: {}",
                case.file,
                args.join(" "),
                ran.code.map_or("none".into(), |c| c.to_string()),
                first.unwrap_or("(no stderr)")
            );
            for w in check(case, &file, &ran) {
                failures.push(format!(
                    "{folder}/{} ({}): {w}\n    quell {}\n    stderr: {}",
                    case.file,
                    case.why,
                    args.join(" "),
                    ran.stderr.trim_end().replace('\n', "\n            ")
                ));
            }
        }
    }
    println!(
        "{ran_cases} cases in {:.1} s",
        started.elapsed().as_secs_f64()
    );
    assert!(
        failures.is_empty(),
        "{} failures:\n{}",
        failures.len(),
        failures.join("\n")
    );
}

/// The manifests themselves: no case twice, every case says what it checks.
#[test]
fn every_manifest_case_is_unique_and_checks_something() {
    for folder in FOLDERS {
        let manifest = load(folder);
        let mut seen = std::collections::BTreeSet::new();
        for case in &manifest.cases {
            let args = case.args.as_ref().unwrap_or(&manifest.args);
            assert!(
                seen.insert((case.file.clone(), args.clone())),
                "{folder}/{}: the same case twice",
                case.file
            );
            assert!(
                !case.stderr.is_empty() && case.stderr.iter().all(|s| !s.trim().is_empty()),
                "{folder}/{}: nothing to look for in stderr",
                case.file
            );
            assert!(!case.why.is_empty(), "{folder}/{}: no `why`", case.file);
            assert!(
                args.iter().any(|a| a.contains("{file}")),
                "{folder}/{}: its args do not name {{file}}",
                case.file
            );
        }
        for name in &manifest.elsewhere {
            assert!(
                !manifest.cases.iter().any(|c| &c.file == name),
                "{folder}/{name}: both a case and elsewhere"
            );
        }
    }
}
