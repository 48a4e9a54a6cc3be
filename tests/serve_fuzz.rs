//! `quell serve` fed random and mutated request lines, end to end: one process a case (the
//! simulator, `--pace fast`), every line written at once, then the end of input. It must stay
//! alive to the end, answer every line with exactly one event about it, settle every motion it
//! accepted once, and never command a goal outside the joints' limits (read back from the
//! session's recording). Bounded: 4 cases of 150 lines, well under a minute.
#![allow(clippy::unwrap_used, clippy::indexing_slicing)] // a test that panics fails, as it should

mod hardware_support;
mod serve_support;

use std::io::Write;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use proptest::prelude::*;
use serde_json::{Value, json};
use serve_support::{Events, QUELL};

/// The joints' limits of the sim profile, degrees.
const LIMITS_DEG: (f64, f64) = (-10.0, 100.0);

/// An angle, mostly within the limits, sometimes outside or absurd.
fn angle() -> impl Strategy<Value = Value> {
    prop_oneof![
        8 => (-5.0..95.0f64).prop_map(|a| json!((a * 10.0).round() / 10.0)),
        1 => (-1e3..1e3f64).prop_map(|a| json!(a)),
        1 => prop::sample::select(vec![json!(-10.0), json!(100.0), json!(100.001), json!(1e308), json!("45"), Value::Null]),
    ]
}

/// A speed or acceleration limit: mostly within `lo..hi`, sometimes below the least one taken.
fn speed(lo: f64, hi: f64) -> impl Strategy<Value = f64> {
    prop_oneof![9 => lo..hi, 1 => 1e-6..0.1f64]
}

fn pose() -> impl Strategy<Value = Value> {
    prop_oneof![
        8 => (angle(), angle()).prop_map(|(a, b)| json!([a, b])),
        1 => prop::collection::vec(angle(), 0..4).prop_map(Value::Array),
    ]
}

fn id() -> impl Strategy<Value = Option<Value>> {
    prop_oneof![
        3 => Just(None),
        3 => (0u32..1000).prop_map(|n| Some(json!(n))),
        3 => "[a-z]{1,8}".prop_map(|s| Some(json!(s))),
        1 => prop::sample::select(vec![json!([1]), json!({}), json!(null), json!("x".repeat(300))]).prop_map(Some),
    ]
}

/// A request, as a mission's software would send one, or close to it.
fn request() -> impl Strategy<Value = Value> {
    let motion = prop_oneof![
        (
            pose(),
            any::<bool>(),
            prop::option::of((speed(5.0, 400.0), speed(20.0, 5000.0)))
        )
            .prop_map(|(to, measure, limits)| {
                let mut m = json!({"to_deg": to, "measure": measure});
                if let Some((v, a)) = limits {
                    m["vmax_dps"] = json!(v);
                    m["amax_dps2"] = json!(a);
                }
                json!({"move": m})
            }),
        (
            prop::collection::vec((0.0..2.0f64, pose()), 0..4),
            any::<bool>()
        )
            .prop_map(|(points, scale)| {
                let mut t = 0.0;
                let points: Vec<Value> = points
                    .into_iter()
                    .map(|(dt, p)| {
                        t += dt;
                        json!({"t_s": t, "pos_deg": p})
                    })
                    .collect();
                json!({"trajectory": {"points": points, "scale_time": scale, "measure": false}})
            }),
        Just(json!({"home": true})),
    ];
    let other = prop_oneof![
        Just(json!({"stop": true})),
        Just(json!({"status": true})),
        Just(json!({"shaping": "on"})),
        Just(json!({"shaping": "off"})),
        Just(json!({"move": {"to_deg": [10, 10], "shaper": "zv"}})),
        Just(json!({"home": false})),
        Just(json!({"jump": true})),
        Just(json!([1, 2])),
    ];
    (prop_oneof![3 => motion, 2 => other], id()).prop_map(|(mut r, id)| {
        if let (Some(id), Value::Object(o)) = (id, &mut r) {
            o.insert("id".into(), id);
        }
        r
    })
}

/// A line: a request as it is, mutated as text, or noise.
fn line() -> impl Strategy<Value = Vec<u8>> {
    let mutated = (
        request(),
        0..6u8,
        any::<prop::sample::Index>(),
        prop::sample::select(vec![
            "{",
            "}",
            "[",
            "]",
            ",",
            ":",
            "\"",
            "1e309",
            "-",
            "\u{feff}",
            "\\u0000",
            "null",
            "\"to_deg\": [1, 1], ",
            "\"move\": {}, ",
            "\"id\": 1, ",
        ]),
    )
        .prop_map(|(r, how, at, token)| {
            let text = r.to_string();
            let i = at.index(text.len() + 1);
            let i = (0..=i)
                .rev()
                .find(|&i| text.is_char_boundary(i))
                .unwrap_or(0);
            match how {
                0..=2 => text,
                3 => text[..i].to_string(),
                4 => format!("{}{token}{}", &text[..i], &text[i..]),
                _ => format!("\u{feff}{text}"),
            }
            .into_bytes()
        });
    let noise = prop_oneof![
        prop::collection::vec(any::<u8>(), 1..60),
        ".{1,60}".prop_map(String::into_bytes),
    ];
    prop_oneof![6 => mutated, 1 => noise].prop_map(|mut bytes| {
        bytes.retain(|&b| b != b'\n');
        bytes
    })
}

/// Lines written at once.
const BURST: usize = 10;

/// The id prefix of the test's own status requests.
const PROBE: &str = "__probe ";

fn is_probe(e: &Value) -> bool {
    e["id"].as_str().is_some_and(|id| id.starts_with(PROBE))
}

/// Whether the service answers a line (it skips one that is blank, as the reader does).
fn answered(line: &[u8]) -> bool {
    let mut line = line;
    while let [rest @ .., b'\r'] = line {
        line = rest;
    }
    let line = line.strip_prefix(b"\xEF\xBB\xBF").unwrap_or(line);
    !line.iter().all(u8::is_ascii_whitespace)
}

/// The commanded goals of a recording, degrees: command.csv's joint columns.
fn goals(record: &std::path::Path, dir: &std::path::Path) -> Vec<Vec<f64>> {
    let csv = dir.join("csv");
    let out = Command::new(QUELL)
        .arg("export")
        .arg(record)
        .arg("--csv")
        .arg(&csv)
        .output()
        .unwrap();
    assert!(out.status.success(), "{out:?}");
    let text = std::fs::read_to_string(csv.join("command.csv")).unwrap();
    text.lines()
        .skip(1)
        .map(|l| l.split(',').skip(1).map(|x| x.parse().unwrap()).collect())
        .collect()
}

/// A child process killed and waited for on drop, however the case ends.
struct Reaped(std::process::Child);

impl Drop for Reaped {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn serve_lines(lines: &[Vec<u8>]) -> Result<(), TestCaseError> {
    let dir = tempfile::tempdir().unwrap();
    let record = dir.path().join("fuzz.mcap");
    let mut served = Reaped(
        Command::new(QUELL)
            .args(["serve", "--pace", "fast", "--record"])
            .arg(&record)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .unwrap(),
    );
    let child = &mut served.0;
    let mut events = Events::of(child.stdout.take().unwrap());
    let mut stdin = child.stdin.take().unwrap();
    let ready = events.until(|v| v["event"] == "ready");
    // A burst of lines at a time, then until the service is idle: the motions accepted run (a
    // stop drops every motion waiting when it is heard, those of its burst after it too; the
    // end of input would stop the one running). The probes are left out of the counts.
    let deadline = Instant::now() + Duration::from_secs(60);
    let mut probes = 0;
    for burst in lines.chunks(BURST) {
        for l in burst {
            stdin.write_all(l).unwrap();
            stdin.write_all(b"\n").unwrap();
        }
        loop {
            probes += 1;
            let probe = format!("{PROBE}{probes}");
            writeln!(stdin, r#"{{"id": "{probe}", "status": true}}"#).unwrap();
            let status = events.until(|v| v["id"] == probe.as_str());
            if status["busy"] == false && status["queued"] == 0 {
                break;
            }
            if Instant::now() > deadline {
                return Err(TestCaseError::fail(format!("still busy: {status}")));
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }
    drop(stdin);
    let code = loop {
        if let Some(status) = child.try_wait().unwrap() {
            break status.code();
        }
        if Instant::now() > deadline {
            return Err(TestCaseError::fail("the service did not end"));
        }
        std::thread::sleep(Duration::from_millis(10));
    };
    let got = events.drain(Duration::from_millis(200));
    prop_assert_eq!(code, Some(0), "it ended well: {:?}", got.last());
    prop_assert_eq!(
        got.last().map(|v| v["event"].clone()),
        Some(json!("shutdown"))
    );
    // What answers a line at once, what answers a stop, and what settles an accepted motion.
    let (mut answers, mut stops, mut accepted, mut settled) = (0, 0, 0, 0);
    // Every event read (`seen` keeps them all, those drained included).
    for e in events.seen.iter().filter(|e| !is_probe(e)) {
        let kind = e["event"].as_str().unwrap_or("");
        match (kind, e["code"].as_str(), e["kind"].as_str()) {
            ("accepted", ..) => {
                accepted += 1;
                answers += 1;
            }
            ("status", ..) | ("done", _, Some("shaping")) => answers += 1,
            ("done", ..) | ("error", Some("stopped" | "cancelled"), _) => settled += 1,
            ("stopped", ..) => stops += 1,
            ("error", Some("fault"), _) => return Err(TestCaseError::fail(format!("{e}"))),
            ("error", ..) => answers += 1,
            ("ready" | "progress" | "shutdown", ..) => {}
            _ => return Err(TestCaseError::fail(format!("an event not in README: {e}"))),
        }
        let text = e.to_string();
        prop_assert!(text.len() < 64 << 10, "{} bytes", text.len());
    }
    let expected = lines.iter().filter(|l| answered(l)).count();
    prop_assert_eq!(answers + stops, expected, "one event a line");
    prop_assert_eq!(settled, accepted, "every accepted motion settled once");
    // Every goal commanded within the limits, from the ready's joints.
    let (lo, hi) = LIMITS_DEG;
    for j in ready["joints"].as_array().unwrap() {
        prop_assert_eq!(
            (j["min_deg"].as_f64(), j["max_deg"].as_f64()),
            (Some(lo), Some(hi))
        );
    }
    let goals = goals(&record, dir.path());
    for g in &goals {
        for q in g {
            prop_assert!(
                *q >= lo - 1e-9 && *q <= hi + 1e-9,
                "a goal outside: {:?}",
                g
            );
        }
    }
    let done = events
        .seen
        .iter()
        .filter(|e| e["event"] == "done" && e["kind"] != "shaping")
        .count();
    println!(
        "{} lines: {answers} answered at once, {stops} stops, {accepted} motions accepted, \
         {done} done, {} goals commanded",
        lines.len(),
        goals.len()
    );
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 4,
        max_shrink_iters: 8,
        failure_persistence: Some(Box::new(
            proptest::test_runner::FileFailurePersistence::Direct(
                "tests/proptest-regressions/serve_fuzz.txt",
            ),
        )),
        ..ProptestConfig::default()
    })]

    #[test]
    fn random_and_mutated_lines_are_each_answered_and_nothing_leaves_the_limits(
        lines in prop::collection::vec(line(), 150),
    ) {
        serve_lines(&lines)?;
    }
}
