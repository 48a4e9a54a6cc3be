//! `quell serve` driven as the mission software would: JSON lines over stdin and over its
//! socket, on the simulator (fast and in real time) and on the whole hardware path.
#![allow(clippy::unwrap_used, clippy::indexing_slicing)] // a test that panics fails, as it should

mod hardware_support;
mod serve_support;

use std::path::Path;
use std::time::Duration;

use serde_json::{Value, json};
use serve_support::{Client, Conn, Served, quell_move, survey};

/// The paper's poses, as `experiment` names them.
const POSES: [(&str, [f64; 2]); 3] = [
    ("A", [45.0, 45.0]),
    ("B", [15.0, 15.0]),
    ("C", [75.0, 60.0]),
];

fn map_in(dir: &Path) -> String {
    let map = dir.join("map.toml");
    survey(&[], &map);
    map.to_string_lossy().into_owned()
}

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("a number: {v}"))
}

/// Asserts that `v` is an `error` event with `code`.
fn assert_error(v: &Value, code: &str) {
    assert_eq!(
        (&v["event"], &v["code"]),
        (&json!("error"), &json!(code)),
        "{v}"
    );
}

/// Relative difference of two residuals.
fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / a.abs().max(b.abs()).max(1e-12)
}

/// A home, then a move, to each of A, B, C, all sent at once (they run in order): each
/// move's `done`.
fn homed_moves(conn: &mut dyn Conn) -> Vec<Value> {
    for (name, [j1, j2]) in POSES {
        conn.send(&format!(r#"{{"id": "home {name}", "home": true}}"#));
        conn.send(&format!(
            r#"{{"id": "{name}", "move": {{"to_deg": [{j1}, {j2}]}}}}"#
        ));
    }
    POSES
        .iter()
        .map(|(name, _)| {
            let home = conn.events().outcome(&format!("home {name}"));
            assert_eq!(home["event"], "done", "{home}");
            let done = conn.events().outcome(name);
            assert_eq!(done["event"], "done", "{done}");
            done
        })
        .collect()
}

#[test]
fn served_moves_to_a_b_c_after_a_home_are_the_moves_quell_move_makes() {
    let dir = tempfile::tempdir().unwrap();
    let map = map_in(dir.path());
    let cli: Vec<Value> = POSES
        .iter()
        .map(|(_, [j1, j2])| quell_move(&[], &["--to", &format!("{j1},{j2}"), "--map", &map]))
        .collect();

    let mut over_stdin = Served::start(&[], &["--pace", "fast", "--map", &map]);
    let by_stdin = homed_moves(&mut over_stdin);
    over_stdin.close_stdin();
    let shutdown = over_stdin.events.until(|v| v["event"] == "shutdown");
    assert_eq!(shutdown["reason"], "end of input", "{shutdown}");
    assert_eq!(over_stdin.wait(), Some(0));

    let socket = dir.path().join("quell.sock");
    let socket_arg = socket.to_string_lossy().into_owned();
    let _service = Served::start(
        &[],
        &["--pace", "fast", "--map", &map, "--socket", &socket_arg],
    );
    let mut client = Client::connect(&socket);
    assert_eq!(client.ready["client"], 1, "{}", client.ready);
    let by_socket = homed_moves(&mut client);

    for (((name, _), c), (s, k)) in POSES.iter().zip(&cli).zip(by_stdin.iter().zip(&by_socket)) {
        for (how, served) in [("stdin", s), ("socket", k)] {
            assert_eq!(served["from_deg"], json!([0.0, 0.0]), "{served}");
            // The same chain, impulse for impulse, and the same motion.
            assert_eq!(
                served["shaper"]["impulses"], c["shaper"]["impulses"],
                "{name} over {how}"
            );
            let (sr, cr) = (&served["residual"], &c["residual"]);
            println!(
                "pose {name} over {how}: IMU {} / {} mm, settles {} / {} s; truth {} / {} mm \
                 (served / quell move)",
                sr["imu_tip_p2p_mm"],
                cr["imu_tip_p2p_mm"],
                sr["settle_s"],
                cr["settle_s"],
                sr["tip_p2p_mm"],
                cr["tip_p2p_mm"]
            );
            // Measured by the IMU alone, and by the simulator's truth.
            for key in ["imu_tip_p2p_mm", "settle_s", "tip_p2p_mm", "settle_truth_s"] {
                match (sr[key].as_f64(), cr[key].as_f64()) {
                    (Some(a), Some(b)) => {
                        let apart = rel(a, b);
                        assert!(
                            apart < 0.01,
                            "pose {name} over {how}: {key} {:.2} % apart: {sr} / {cr}",
                            100.0 * apart
                        );
                    }
                    (a, b) => assert_eq!(a, b, "pose {name} over {how}: {key}: {sr} / {cr}"),
                }
            }
            assert_eq!(
                sr["modes"].as_array().map(Vec::len),
                cr["modes"].as_array().map(Vec::len)
            );
            assert!(sr["imu_p2p_mps2"].as_f64().is_some(), "{sr}");
            assert!(f(&served["latency_ms"]) >= 0.0, "{served}");
        }
    }
}

#[test]
fn a_timed_trajectory_through_three_poses_is_followed_and_its_residual_reported() {
    let dir = tempfile::tempdir().unwrap();
    let map = map_in(dir.path());
    let mut s = Served::start(&[], &["--pace", "fast", "--map", &map]);
    // Through (30°, 20°), (60°, 50°) and on to C, pausing at each as a pick-and-place would.
    let points = r#"[{"t_s": 2, "pos_deg": [30, 20]}, {"t_s": 3, "pos_deg": [30, 20]},
        {"t_s": 5, "pos_deg": [60, 50]}, {"t_s": 6, "pos_deg": [60, 50]},
        {"t_s": 7.5, "pos_deg": [75, 60]}]"#
        .replace('\n', " ");
    let mut run = |id: &str, shaper: &str| {
        s.send(&format!(r#"{{"id": "home {id}", "home": true}}"#));
        s.send(&format!(
            r#"{{"id": "{id}", "trajectory": {{"points": {points}{shaper}}}}}"#
        ));
        s.events.outcome(id)
    };
    let shaped = run("shaped", "");
    let raw = run("raw", r#", "shaper": "none""#);
    for done in [&shaped, &raw] {
        assert_eq!(done["event"], "done", "{done}");
        assert_eq!(done["kind"], "trajectory", "{done}");
        assert_eq!(done["to_deg"], json!([75.0, 60.0]), "{done}");
        let waypoints = done["waypoints"].as_array().unwrap();
        assert_eq!(waypoints.len(), 5, "{done}");
        for w in waypoints {
            assert!(f(&w["closest_deg"]) < 0.5, "the arm passes {w}");
        }
        assert!(f(&done["residual"]["imu_tip_p2p_mm"]) > 0.0, "{done}");
    }
    let (shaped_mm, raw_mm) = (
        f(&shaped["residual"]["imu_tip_p2p_mm"]),
        f(&raw["residual"]["imu_tip_p2p_mm"]),
    );
    println!(
        "trajectory to C: IMU residual {shaped_mm:.2} mm shaped along its path, {raw_mm:.2} mm \
         raw ({:.1} % less); truth {:.2} / {:.2} mm",
        100.0 * (1.0 - shaped_mm / raw_mm),
        f(&shaped["residual"]["tip_p2p_mm"]),
        f(&raw["residual"]["tip_p2p_mm"]),
    );
    assert!(shaped_mm < 0.5 * raw_mm, "{shaped} / {raw}");
    assert!(
        shaped["shaper"]["end_impulses"].as_array().unwrap().len() > 1,
        "{shaped}"
    );
    // Too fast for the servos: refused, or stretched where asked.
    s.send(r#"{"id": "fast", "trajectory": {"points": [{"t_s": 0.1, "pos_deg": [10, 10]}]}}"#);
    let fast = s.events.outcome("fast");
    assert_error(&fast, "limits");
    assert!(
        fast["message"].as_str().unwrap().contains("scale_time"),
        "{fast}"
    );
    s.send(
        r#"{"id": "scaled", "trajectory": {"points": [{"t_s": 0.1, "pos_deg": [10, 10]}], "scale_time": true, "measure": false}}"#,
    );
    let scaled = s.events.outcome("scaled");
    assert_eq!(scaled["event"], "done", "{scaled}");
    assert!(f(&scaled["time_scale"]) > 2.0, "{scaled}");
    assert!(scaled.get("residual").is_none(), "{scaled}");
}

#[test]
fn refused_requests_move_nothing_and_the_service_answers_the_next() {
    let dir = tempfile::tempdir().unwrap();
    let socket = dir.path().join("quell.sock");
    let socket_arg = socket.to_string_lossy().into_owned();
    let mut s = Served::start(&[], &["--socket", &socket_arg]);
    let mut other = Client::connect(&socket);
    let refusals = [
        (
            r#"{"id": "m", "move": {"to_deg": [10, "#,
            "bad_json",
            Value::Null,
            "not JSON",
        ),
        (
            r#"{"id": "u", "move": {"to_deg": [10, 10], "sped": 3}}"#,
            "bad_request",
            json!("u"),
            "unknown field `sped`",
        ),
        (
            r#"{"id": "w", "wave": true}"#,
            "bad_request",
            json!("w"),
            "unknown field `wave`",
        ),
        (
            r#"{"id": "o", "move": {"to_deg": [120, 10]}}"#,
            "limits",
            json!("o"),
            "outside",
        ),
        (
            r#"{"id": "n", "move": {"to_deg": [10]}}"#,
            "bad_request",
            json!("n"),
            "joint",
        ),
        (
            r#"{"id": "z", "move": {"to_deg": [10, 10], "shaper": "zv"}}"#,
            "no_map",
            json!("z"),
            "map",
        ),
    ];
    for (line, code, id, says) in refusals {
        s.send(line);
        let e = s.events.until(|v| v["event"] == "error");
        assert_eq!((&e["code"], &e["id"]), (&json!(code), &id), "{line}: {e}");
        assert!(e["message"].as_str().unwrap().contains(says), "{line}: {e}");
    }
    s.send(r#"{"id": "s1", "status": true}"#);
    let status = s.events.about("status", "s1");
    assert_eq!(status["motions"], 0, "nothing moved: {status}");
    assert_eq!(status["goal_deg"], json!([0.0, 0.0]), "{status}");
    assert_eq!(status["busy"], false, "{status}");

    // A move, and another client's while it runs: busy, and nothing of it moves.
    s.send(r#"{"id": "m1", "move": {"to_deg": [20, 20], "measure": false}}"#);
    s.events.about("accepted", "m1");
    other.send(r#"{"id": "theirs", "move": {"to_deg": [5, 5]}}"#);
    let busy = other.events.outcome("theirs");
    assert_error(&busy, "busy");
    other.send(r#"{"id": "s2", "status": true}"#);
    let status = other.events.about("status", "s2");
    assert_eq!(status["owner"], 0, "{status}");
    let done = s.events.outcome("m1");
    assert_eq!(done["event"], "done", "{done}");
    // Once it is done, the other client's move is taken.
    other.send(r#"{"id": "theirs again", "move": {"to_deg": [5, 5], "measure": false}}"#);
    let done = other.events.outcome("theirs again");
    assert_eq!(done["event"], "done", "{done}");
    assert_eq!(done["from_deg"], json!([20.0, 20.0]), "{done}");
}

#[test]
fn a_stop_mid_move_holds_at_the_tick_it_is_heard() {
    let dir = tempfile::tempdir().unwrap();
    let record = dir.path().join("stop.mcap");
    let record_arg = record.to_string_lossy().into_owned();
    let mut s = Served::start(&[], &["--record", &record_arg]);
    // A slow move: 60° at 20 °/s.
    s.send(r#"{"id": "slow", "move": {"to_deg": [60, 60], "vmax_dps": 20, "amax_dps2": 100}}"#);
    s.events.about("accepted", "slow");
    std::thread::sleep(Duration::from_millis(800));
    s.send(r#"{"id": "halt", "stop": true}"#);
    let stopped = s.events.outcome("halt");
    assert_eq!(stopped["event"], "stopped", "{stopped}");
    assert_eq!(stopped["interrupted"], "slow", "{stopped}");
    let moved = s.events.outcome("slow");
    assert_error(&moved, "stopped");
    let held: Vec<f64> = stopped["held_deg"]
        .as_array()
        .unwrap()
        .iter()
        .map(f)
        .collect();
    assert!(
        held[0] > 1.0 && held[0] < 59.0,
        "stopped mid-move: {stopped}"
    );
    println!(
        "stop heard {:.3} ms after its line was read",
        f(&stopped["latency_ms"])
    );
    std::thread::sleep(Duration::from_millis(500));
    s.send(r#"{"id": "after", "status": true}"#);
    let status = s.events.about("status", "after");
    let goal: Vec<f64> = status["goal_deg"]
        .as_array()
        .unwrap()
        .iter()
        .map(f)
        .collect();
    assert_eq!(goal, held, "{status}");
    s.close_stdin();
    assert_eq!(s.wait(), Some(0));

    // In the recording: the goal changes up to the tick the stop was heard, never after.
    let csv = dir.path().join("csv");
    let out = std::process::Command::new(serve_support::QUELL)
        .args(["export", &record_arg, "--csv"])
        .arg(&csv)
        .output()
        .unwrap();
    assert!(out.status.success(), "{out:?}");
    let heard = f(&stopped["t_s"]);
    let text = std::fs::read_to_string(csv.join("command.csv")).unwrap();
    let rows: Vec<Vec<f64>> = text
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|x| x.parse().unwrap()).collect())
        .collect();
    let before: Vec<&Vec<f64>> = rows.iter().filter(|r| r[0] < heard - 0.1).collect();
    let after: Vec<&Vec<f64>> = rows
        .iter()
        .filter(|r| r[0] > heard + 0.005 + 1e-9)
        .collect();
    assert!(
        before.len() > 50 && after.len() > 50,
        "{} / {}",
        before.len(),
        after.len()
    );
    let last = &before[before.len() - 1];
    assert!(
        last[1] > before[0][1],
        "the goal was moving before the stop"
    );
    for r in &after {
        for j in 1..3 {
            assert!(
                (r[j] - held[j - 1]).abs() < 1e-3,
                "held after the stop: {r:?}, {held:?}"
            );
        }
    }
}

#[test]
fn sigterm_mid_move_stops_holds_and_tells_every_client() {
    let dir = tempfile::tempdir().unwrap();
    let socket = dir.path().join("quell.sock");
    let socket_arg = socket.to_string_lossy().into_owned();
    let mut s = Served::start(&[], &["--socket", &socket_arg]);
    let mut watcher = Client::connect(&socket);
    s.send(r#"{"id": "long", "move": {"to_deg": [60, 60], "vmax_dps": 20, "amax_dps2": 100}}"#);
    s.events.about("accepted", "long");
    std::thread::sleep(Duration::from_millis(600));
    s.signal(libc::SIGTERM);
    let moved = s.events.outcome("long");
    assert_error(&moved, "stopped");
    assert!(
        moved["message"].as_str().unwrap().contains("SIGTERM"),
        "{moved}"
    );
    for events in [&mut s.events, &mut watcher.events] {
        let down = events.until(|v| v["event"] == "shutdown");
        assert_eq!(down["reason"], "SIGTERM", "{down}");
        let held = f(&down["held_deg"][0]);
        assert!(held > 1.0 && held < 59.0, "held mid-move: {down}");
    }
    assert_eq!(s.wait(), Some(0));
    assert!(!socket.exists(), "the socket is removed");
}

#[test]
fn a_second_service_on_the_same_socket_is_refused_and_nothing_moves() {
    let dir = tempfile::tempdir().unwrap();
    let socket = dir.path().join("quell.sock");
    let socket_arg = socket.to_string_lossy().into_owned();
    let _first = Served::start(&[], &["--pace", "fast", "--socket", &socket_arg]);
    let _client = Client::connect(&socket);
    let out = std::process::Command::new(serve_support::QUELL)
        .args(["serve", "--pace", "fast", "--socket", &socket_arg])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2), "{out:?}");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("another service is listening"), "{stderr}");
    // Neither a file that is no socket.
    let file = dir.path().join("notes.txt");
    std::fs::write(&file, "keep me").unwrap();
    let out = std::process::Command::new(serve_support::QUELL)
        .args(["serve", "--pace", "fast", "--socket"])
        .arg(&file)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2), "{out:?}");
    assert_eq!(std::fs::read_to_string(&file).unwrap(), "keep me");
}

/// Whether a tool the test needs is there; under CI it must be (`.ci/run` installs it).
fn have(what: &str, check: &mut std::process::Command) -> bool {
    let there = check.output().is_ok_and(|o| o.status.success());
    if !there {
        assert!(
            std::env::var_os("CI").is_none(),
            "{what} is missing under CI"
        );
        eprintln!("skipped: {what} is not installed");
    }
    there
}

#[test]
fn the_python_client_runs_a_b_c_and_a_trajectory_with_every_event_as_readme_says() {
    let mut check = std::process::Command::new("python3");
    check.args(["-c", "import jsonschema"]);
    if !have("python3 with jsonschema", &mut check) {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let map = map_in(dir.path());
    let out = std::process::Command::new("python3")
        .args([
            "tests/serve_client.py",
            "--quell",
            serve_support::QUELL,
            "--map",
            &map,
        ])
        .args(["--schemas", "README.md"])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{out:?}");
    let lines: Vec<Value> = stdout
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    println!("{stdout}");
    for (line, pose) in lines.iter().zip(["A", "B", "C"]) {
        assert_eq!(line["pose"], pose, "{line}");
        assert!(line["impulses"].as_u64().unwrap() > 1, "shaped: {line}");
    }
    assert!(
        lines[3]["closest_deg"]
            .as_array()
            .unwrap()
            .iter()
            .all(|d| f(d) < 1.0),
        "{}",
        lines[3]
    );
    assert_eq!(lines[4]["goal_deg"], json!([75.0, 60.0]), "{}", lines[4]);
    assert!(
        lines[5]["refused"].as_str().unwrap().starts_with("limits:"),
        "{}",
        lines[5]
    );
    let checked = lines[6]["schemas"].as_array().unwrap();
    for event in [
        "ready", "accepted", "progress", "done", "status", "error", "shutdown",
    ] {
        assert!(
            checked.contains(&json!(event)),
            "README has a schema for {event}"
        );
    }
}

#[test]
fn the_shell_example_moves_the_arm_through_socat() {
    let mut check = std::process::Command::new("socat");
    check.arg("-V");
    if !have("socat", &mut check) {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let socket = dir.path().join("quell.sock");
    let socket_arg = socket.to_string_lossy().into_owned();
    let _service = Served::start(&[], &["--pace", "fast", "--socket", &socket_arg]);
    let mut socat = std::process::Command::new("socat")
        .args(["-t", "30", "-", &format!("UNIX-CONNECT:{socket_arg}")])
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    use std::io::{BufRead, Write};
    let mut stdin = socat.stdin.take().unwrap();
    stdin
        .write_all(b"{\"id\": \"a\", \"move\": {\"to_deg\": [45, 45]}}\n")
        .unwrap();
    let reader = std::io::BufReader::new(socat.stdout.take().unwrap());
    let mut events = Vec::new();
    for line in reader.lines() {
        let v: Value = serde_json::from_str(&line.unwrap()).unwrap();
        let done = v["event"] == "done";
        events.push(v);
        if done {
            break;
        }
    }
    drop(stdin);
    let _ = socat.wait();
    let names: Vec<&str> = events
        .iter()
        .map(|e| e["event"].as_str().unwrap())
        .collect();
    assert_eq!(names.first(), Some(&"ready"), "{names:?}");
    assert_eq!(names.get(1), Some(&"accepted"), "{names:?}");
    assert!(names.contains(&"progress"), "{names:?}");
    assert_eq!(events.last().unwrap()["to_deg"], json!([45.0, 45.0]));
}

/// Raw Goal Position counts of bench-sim's joints (zero 2048, direction +1) to degrees.
fn counts_deg(raw: i64) -> f64 {
    (raw - 2048) as f64 * 360.0 / 4096.0
}

#[test]
fn on_the_hardware_path_served_goals_stay_in_the_limits_and_sigterm_holds() {
    use hardware_support::{Emulator, goal_stream, lock, patient};
    let _bus = lock();
    let dir = tempfile::tempdir().unwrap();
    let map = map_in(dir.path());
    let emu = Emulator::coupled(&[]);
    let profile_arg = emu.bench_sim(patient).to_string_lossy().into_owned();

    let mut s = Served::start(&["--profile", &profile_arg], &["--map", &map]);
    // A shaped move to A (the servos' limits are 0–90°), a trajectory, then a long move that
    // SIGTERM interrupts.
    s.send(r#"{"id": "a", "move": {"to_deg": [45, 45], "measure": false}}"#);
    let a = s.events.outcome("a");
    assert_eq!(a["event"], "done", "{a}");
    assert!(a["shaper"]["impulses"].as_array().unwrap().len() > 1, "{a}");
    assert!(a["control"]["rate_hz"].as_f64().unwrap() > 100.0, "{a}");
    s.send(r#"{"id": "t", "trajectory": {"points": [{"t_s": 1.0, "pos_deg": [60, 30]}, {"t_s": 2.0, "pos_deg": [89, 5]}], "measure": false}}"#);
    let t = s.events.outcome("t");
    assert_eq!(t["event"], "done", "{t}");
    s.send(r#"{"id": "long", "move": {"to_deg": [5, 85], "vmax_dps": 15, "amax_dps2": 100}}"#);
    s.events.about("accepted", "long");
    std::thread::sleep(Duration::from_millis(1500));
    s.signal(libc::SIGTERM);
    let long = s.events.outcome("long");
    assert_error(&long, "stopped");
    let down = s.events.until(|v| v["event"] == "shutdown");
    assert_eq!(down["reason"], "SIGTERM", "{down}");
    assert_eq!(s.wait(), Some(0));

    let goals = goal_stream(&emu);
    assert!(goals.len() > 400, "{} goals", goals.len());
    let (lo, hi) = goals
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), g| {
            let (a, b) = (counts_deg(g.1), counts_deg(g.2));
            (lo.min(a).min(b), hi.max(a).max(b))
        });
    println!("{} goals on the bus, {lo:.2}°–{hi:.2}°", goals.len());
    assert!(lo >= 0.0 && hi <= 90.0, "goals within 0–90°: {lo}–{hi}");
    assert!(hi > 88.0, "the trajectory reached 89°: {hi}");
    // Held mid-move: the last goal sent lies between the start and the target, and the
    // watchdog was disarmed with the torque left on.
    let last = goals.last().unwrap();
    let (j1, j2) = (counts_deg(last.1), counts_deg(last.2));
    assert!(
        j1 > 6.0 && j1 < 88.0 && j2 > 6.0 && j2 < 84.0,
        "held mid-move at ({j1}, {j2})"
    );
    let writes = emu.events("write");
    let armed = writes
        .iter()
        .filter(|w| w["address"] == 98 && w["value"].as_i64() > Some(0));
    assert!(
        armed.count() >= 2,
        "the Bus Watchdog was armed on both servos"
    );
    let w = writes.last().unwrap();
    assert_eq!(
        (w["address"].as_i64(), w["value"].as_i64()),
        (Some(98), Some(0)),
        "{w}"
    );
    assert!(!writes.iter().rev().take(2).any(|w| w["address"] == 64));
}

/// The `[learned]` table's move count in a map file (none before the first save).
fn learned_moves(map: &str) -> i64 {
    let text = std::fs::read_to_string(map).unwrap();
    let table: toml::Table = text.parse().unwrap();
    table
        .get("learned")
        .map_or(0, |l| l["moves"].as_integer().unwrap())
}

#[test]
fn learning_in_operation_saves_every_n_moves_and_at_the_end_and_the_session_is_recorded() {
    let dir = tempfile::tempdir().unwrap();
    let map = map_in(dir.path());
    let record = dir
        .path()
        .join("served.mcap")
        .to_string_lossy()
        .into_owned();
    let mut s = Served::start(
        &[],
        &[
            "--pace",
            "fast",
            "--map",
            &map,
            "--learn",
            "--save-every",
            "2",
            "--record",
            &record,
        ],
    );
    let mut saved = Vec::new();
    for (i, to) in ["[45, 45]", "[20, 70]", "[70, 20]"].iter().enumerate() {
        s.send(&format!(r#"{{"id": "{i}", "move": {{"to_deg": {to}}}}}"#));
        let done = s.events.outcome(&i.to_string());
        assert_eq!(done["event"], "done", "{done}");
        assert_eq!(done["learning"]["moves"], json!(i + 1), "{done}");
        saved.push(done["learning"]["saved"].as_bool().unwrap());
        // Saved after the second learning move, not before.
        assert_eq!(
            learned_moves(&map),
            if i == 0 { 0 } else { 2 },
            "after move {i}"
        );
    }
    assert_eq!(saved, [false, true, false]);
    s.close_stdin();
    let down = s.events.until(|v| v["event"] == "shutdown");
    assert_eq!(down["moves"], 3, "{down}");
    assert_eq!(s.wait(), Some(0));
    assert_eq!(learned_moves(&map), 3, "the last move saved at the end");

    // The recording reads back as the session's three moves, each with its window.
    let out = std::process::Command::new(serve_support::QUELL)
        .args(["analyze", &record, "--json"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{out:?}");
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    println!("{v}");
    let poses: Vec<&Value> = v["windows"]
        .as_array()
        .unwrap()
        .iter()
        .map(|w| &w["pose_deg"])
        .collect();
    assert_eq!(
        poses,
        [
            &json!([45.0, 45.0]),
            &json!([20.0, 70.0]),
            &json!([70.0, 20.0])
        ],
        "{v}"
    );
}

#[test]
fn end_of_input_cancels_what_waits_and_says_so() {
    // In real time, a slow first move is still running when the end of input is heard.
    let mut s = Served::start(&[], &[]);
    s.send(r#"{"id": "1", "move": {"to_deg": [45, 45], "vmax_dps": 20, "amax_dps2": 100, "shaper": "none"}}"#);
    s.send(r#"{"id": "2", "move": {"to_deg": [20, 70], "shaper": "none"}}"#);
    s.events.about("accepted", "2");
    s.close_stdin();
    let events = s.events.drain(Duration::from_secs(5));
    assert_eq!(s.wait(), Some(0));
    let last = |id: &str| events.iter().rfind(|e| e["id"] == id).unwrap();
    assert_error(last("1"), "stopped");
    assert_error(last("2"), "cancelled");
    assert_eq!(events.last().unwrap()["event"], "shutdown");
}

#[test]
fn learning_without_an_imu_is_refused_before_the_rig_opens() {
    let dir = tempfile::tempdir().unwrap();
    let map = map_in(dir.path());
    // The paper's bench as shipped: servos on /dev/ttyUSB0, no IMU. The refusal comes before
    // the port is tried (on a real bench, before the torque is switched on).
    let bench = std::fs::read_to_string("profiles/bench.toml").unwrap();
    assert!(
        bench.contains("[imu]\nkind = \"none\"\n"),
        "bench has no IMU"
    );
    let record = dir.path().join("never.mcap");
    let out = std::process::Command::new(serve_support::QUELL)
        .args(["--profile", "bench", "--port", "/nonexistent/tty"])
        .args(["serve", "--learn", "--map", &map, "--record"])
        .arg(&record)
        .stdin(std::process::Stdio::null())
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("--learn learns from the IMU, and this rig has none"),
        "{stderr}"
    );
    assert!(out.stdout.is_empty(), "no ready: nothing was opened");
    assert!(!record.exists(), "no recording was started");
}

/// The peak resident memory of a process, KiB.
fn peak_kib(pid: u32) -> u64 {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap();
    let line = status.lines().find(|l| l.starts_with("VmHWM:")).unwrap();
    line.split_whitespace().nth(1).unwrap().parse().unwrap()
}

#[test]
fn an_overlong_line_is_refused_without_being_kept_and_the_next_is_answered() {
    let mut s = Served::start(&[], &["--pace", "fast"]);
    // 100 MiB on one line: over the 16 MiB cap, and skipped a buffer at a time.
    let line = format!("{{\"id\": \"big\", \"x\": \"{}\"}}", "a".repeat(100 << 20));
    s.send(&line);
    drop(line);
    let refused = s.events.until(|v| v["event"] == "error");
    assert_eq!(refused["code"], "bad_json", "{refused}");
    assert!(
        refused["message"].as_str().unwrap().contains("at most"),
        "{refused}"
    );
    s.send(r#"{"id": "next", "status": true}"#);
    let status = s.events.about("status", "next");
    assert_eq!(status["busy"], false, "{status}");
    let peak = peak_kib(s.child.id());
    println!("peak resident memory {peak} KiB after a 100 MiB line");
    assert!(peak < 64 << 10, "the line was not kept whole: {peak} KiB");
}

#[test]
fn a_dense_trajectory_reports_how_closely_the_arm_passed_each_of_its_points() {
    let dir = tempfile::tempdir().unwrap();
    let map = map_in(dir.path());
    let mut s = Served::start(&[], &["--pace", "fast", "--map", &map]);
    s.send(r#"{"id": "start", "move": {"to_deg": [45, 45], "measure": false}}"#);
    assert_eq!(s.events.outcome("start")["event"], "done");
    // A slow sine on both joints, a point every 5 ms for 20 s (as a ROS planner sends them).
    let n = 4000;
    let points: Vec<Value> = (1..=n)
        .map(|i| {
            let phase = std::f64::consts::TAU * f64::from(i) / f64::from(n);
            json!({"t_s": 20.0 * f64::from(i) / f64::from(n),
                   "pos_deg": [45.0 + 20.0 * phase.sin(), 45.0 - 20.0 * phase.sin()]})
        })
        .collect();
    let request = json!({"id": "dense", "trajectory": {"points": points, "measure": false}});
    s.send(&request.to_string());
    let done = s.events.outcome("dense");
    assert_eq!(done["event"], "done", "{}", done["message"]);
    let waypoints = done["waypoints"].as_array().unwrap();
    assert_eq!(waypoints.len(), n as usize);
    let worst = waypoints
        .iter()
        .map(|w| f(&w["closest_deg"]))
        .fold(0.0, f64::max);
    println!("{n} points: the arm passed each within {worst:.3}°");
    assert!(worst < 0.5, "{worst}°");
    for w in waypoints {
        // Each near its own time: after it (the shaper's delay), not at another pass.
        let late = f(&w["closest_at_s"]) - f(&w["t_s"]);
        assert!((-0.1..2.0).contains(&late), "{w}");
    }
}

/// The first event about request `id`.
fn first_about(events: &mut serve_support::Events, id: &str) -> Value {
    events.until(|v| v["id"] == id)
}

/// The goal the service holds, after a status.
fn goal_held(s: &mut Served, probe: &str) -> Value {
    s.send(&format!(r#"{{"id": "{probe}", "status": true}}"#));
    let status = s.events.about("status", probe);
    assert_eq!(status["busy"], false, "{status}");
    status["goal_deg"].clone()
}

#[test]
fn a_request_with_a_key_given_twice_is_refused_and_moves_nothing() {
    let mut s = Served::start(&[], &["--pace", "fast"]);
    for (id, line, key) in [
        (
            "twice",
            r#"{"id": "twice", "move": {"to_deg": [10, 10], "to_deg": [90, 90], "measure": false}}"#,
            "move.to_deg",
        ),
        (
            "two moves",
            r#"{"id": "two moves", "move": {"to_deg": [10, 10], "measure": false}, "move": {"to_deg": [90, 90], "measure": false}}"#,
            "move",
        ),
    ] {
        s.send(line);
        let e = first_about(&mut s.events, id);
        assert_error(&e, "bad_request");
        assert!(
            e["message"]
                .as_str()
                .unwrap()
                .contains(&format!("duplicate key `{key}`")),
            "{e}"
        );
    }
    assert_eq!(
        goal_held(&mut s, "after"),
        json!([0.0, 0.0]),
        "nothing moved"
    );
}

#[test]
fn a_huge_id_a_number_out_of_range_and_a_byte_order_mark_are_answered_clearly() {
    let mut s = Served::start(&[], &["--pace", "fast"]);
    // An id of 15 MiB: refused, without being echoed.
    s.send(&format!(
        r#"{{"id": "{}", "status": true}}"#,
        "i".repeat(15 << 20)
    ));
    let e = s.events.until(|v| v["event"] == "error");
    assert_error(&e, "bad_request");
    assert!(e.get("id").is_none(), "the id is not echoed");
    assert!(e.to_string().len() < 200, "{e}");
    assert!(
        e["message"].as_str().unwrap().contains("at most 256 bytes"),
        "{e}"
    );
    for line in [
        r#"{"id": "inf", "move": {"to_deg": [1e309, 0]}}"#.to_string(),
        format!(
            r#"{{"id": "digits", "move": {{"to_deg": [{}, 0]}}}}"#,
            "9".repeat(309)
        ),
    ] {
        s.send(&line);
        let e = s.events.until(|v| v["event"] == "error");
        assert_error(&e, "bad_request");
        let message = e["message"].as_str().unwrap();
        assert!(
            message.contains("out of range") && message.contains("1.8e308"),
            "{e}"
        );
    }
    // A line that starts with a byte order mark is read as if it had none.
    s.send("\u{feff}{\"id\": \"bom\", \"status\": true}");
    let status = first_about(&mut s.events, "bom");
    assert_eq!(status["event"], "status", "{status}");
    assert_eq!(status["motions"], 0, "{status}");
}

#[test]
fn a_motion_that_cannot_run_is_refused_in_place_of_accepted() {
    // In real time, so that a motion is certainly running while the next are refused.
    let mut s = Served::start(&[], &[]);
    let pid = s.child.id();
    let refusals = [
        (
            r#"{"id": "crawl", "move": {"to_deg": [10, 10], "vmax_dps": 1e-5, "amax_dps2": 100}}"#,
            "vmax_dps must be within 0.1",
        ),
        (
            r#"{"id": "tiny", "move": {"to_deg": [10, 10], "vmax_dps": 1e-5, "amax_dps2": 1e-5}}"#,
            "vmax_dps must be within 0.1",
        ),
        (
            r#"{"id": "long", "move": {"to_deg": [90, 90], "vmax_dps": 0.1, "amax_dps2": 100}}"#,
            "at most 600 s (raise vmax_dps or amax_dps2)",
        ),
        (
            r#"{"id": "alone", "move": {"to_deg": [90, 90], "vmax_dps": 10}}"#,
            "vmax_dps and amax_dps2 go together",
        ),
    ];
    for (line, says) in refusals {
        s.send(line);
        let id = line.split('"').nth(3).unwrap();
        let e = first_about(&mut s.events, id);
        assert_error(&e, "bad_request");
        assert!(e["message"].as_str().unwrap().contains(says), "{e}");
    }
    assert_eq!(
        goal_held(&mut s, "idle"),
        json!([0.0, 0.0]),
        "nothing moved"
    );
    // Behind a running move, the same: refused at once, before the running move is done.
    s.send(r#"{"id": "m1", "move": {"to_deg": [60, 60], "vmax_dps": 60, "amax_dps2": 200, "measure": false, "shaper": "none"}}"#);
    s.events.about("accepted", "m1");
    s.send(
        r#"{"id": "queued long", "move": {"to_deg": [0, 0], "vmax_dps": 0.1, "amax_dps2": 100}}"#,
    );
    let e = first_about(&mut s.events, "queued long");
    assert_error(&e, "bad_request");
    assert!(e["message"].as_str().unwrap().contains("600 s"), "{e}");
    // A trajectory queued behind it starts where the move leaves the arm.
    s.send(r#"{"id": "then", "trajectory": {"points": [{"t_s": 0, "pos_deg": [60, 60]}, {"t_s": 1, "pos_deg": [50, 50]}], "measure": false, "shaper": "none"}}"#);
    let then = first_about(&mut s.events, "then");
    assert_eq!(then["event"], "accepted", "{then}");
    assert_eq!(then["ahead"], 1, "{then}");
    let done = s.events.outcome("m1");
    assert_eq!(done["event"], "done", "{done}");
    let seen_before: Vec<&Value> = s
        .events
        .seen
        .iter()
        .take_while(|v| v["id"] != "m1" || v["event"] != "done")
        .collect();
    assert!(
        seen_before.iter().any(|v| v["id"] == "queued long"),
        "refused while m1 ran"
    );
    let then = s.events.outcome("then");
    assert_eq!(then["event"], "done", "{then}");
    assert_eq!(then["from_deg"], json!([60.0, 60.0]), "{then}");
    let peak = peak_kib(pid);
    println!("peak resident memory {peak} KiB");
    assert!(peak < 64 << 10, "no huge stream was made: {peak} KiB");
}

/// A process's resident memory now and at its peak, KiB (`None` once it is gone).
fn rss_kib(pid: u32) -> Option<(u64, u64)> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let field = |name: &str| -> Option<u64> {
        let line = status.lines().find(|l| l.starts_with(name))?;
        line.split_whitespace().nth(1)?.parse().ok()
    };
    Some((field("VmRSS:")?, field("VmHWM:")?))
}

#[test]
fn a_client_that_never_reads_is_dropped_and_the_service_stays_small() {
    use std::io::{Read, Write};
    let dir = tempfile::tempdir().unwrap();
    let socket = dir.path().join("quell.sock");
    let socket_arg = socket.to_string_lossy().into_owned();
    let mut s = Served::start(&[], &["--pace", "fast", "--socket", &socket_arg]);
    let pid = s.child.id();
    // It asks and asks, and reads nothing: first 300 statuses with an id of 1 MiB (which an
    // answer would echo: 300 MiB of answers, were they taken), then statuses with the longest
    // id (about 900 bytes an answer).
    let mut silent = std::os::unix::net::UnixStream::connect(&socket).unwrap();
    let flood = {
        let mut silent = silent.try_clone().unwrap();
        std::thread::spawn(move || {
            let small = format!(r#"{{"id": "{}", "status": true}}"#, "s".repeat(256)) + "\n";
            let big = format!(r#"{{"id": "{}", "status": true}}"#, "b".repeat(1 << 20)) + "\n";
            let mut sent = 0usize;
            for i in 0..30_000 {
                let line = if i < 300 { &big } else { &small };
                if silent.write_all(line.as_bytes()).is_err() {
                    break;
                }
                sent += 1;
            }
            sent
        })
    };
    let started = std::time::Instant::now();
    let mut peak_rss = 0;
    while !flood.is_finished() {
        if let Some((rss, _)) = rss_kib(pid) {
            peak_rss = peak_rss.max(rss);
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let sent = flood.join().unwrap();
    let (_, hwm) = rss_kib(pid).expect("the service is alive");
    println!(
        "a client that never reads: {sent} requests in {:.1} s, service RSS at most {peak_rss} \
         KiB (peak {hwm} KiB)",
        started.elapsed().as_secs_f64()
    );
    assert!(hwm < 256 << 10, "the service stays small: {hwm} KiB");
    assert!(sent < 30_000, "its requests stopped being heard: {sent}");
    // It is told why, after what it had not read, and its connection ends.
    silent
        .set_read_timeout(Some(Duration::from_secs(30)))
        .unwrap();
    let mut got = Vec::new();
    silent.read_to_end(&mut got).unwrap();
    let text = String::from_utf8_lossy(&got);
    let last: Value = serde_json::from_str(text.lines().last().unwrap()).unwrap();
    assert_error(&last, "slow_client");
    assert!(
        s.stderr().contains("client 1 does not read its events"),
        "{}",
        s.stderr()
    );
    // The others are answered as before.
    let mut other = Client::connect(&socket);
    other.send(r#"{"id": "still", "status": true}"#);
    let status = other.events.about("status", "still");
    assert_eq!(status["busy"], false, "{status}");
    s.send(r#"{"id": "m", "move": {"to_deg": [20, 20], "measure": false}}"#);
    assert_eq!(s.events.outcome("m")["event"], "done");
}

#[test]
fn a_stdout_nobody_reads_ends_the_service_instead_of_growing() {
    use std::io::Write;
    let mut child = std::process::Command::new(serve_support::QUELL)
        .args(["serve", "--pace", "fast"])
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let pid = child.id();
    let _unread = child.stdout.take();
    let stderr = serve_support::keep_stderr(child.stderr.take().unwrap());
    let mut stdin = child.stdin.take().unwrap();
    std::thread::spawn(move || {
        let line = format!(r#"{{"id": "{}", "status": true}}"#, "s".repeat(256)) + "\n";
        for _ in 0..100_000 {
            if stdin.write_all(line.as_bytes()).is_err() {
                return;
            }
        }
        // Stdin stays open: the end of input is not what ends it.
        std::thread::sleep(Duration::from_secs(120));
    });
    let deadline = std::time::Instant::now() + Duration::from_secs(60);
    let mut hwm = 0;
    let code = loop {
        if let Some(status) = child.try_wait().unwrap() {
            break status.code();
        }
        if let Some((_, h)) = rss_kib(pid) {
            hwm = hwm.max(h);
        }
        if std::time::Instant::now() > deadline {
            let _ = child.kill();
            let _ = child.wait();
            panic!("the service went on with its stdout unread (peak {hwm} KiB)");
        }
        std::thread::sleep(Duration::from_millis(10));
    };
    println!("stdout unread: the service ended, its peak resident memory {hwm} KiB");
    assert_eq!(code, Some(1), "{}", stderr.lock().unwrap());
    assert!(
        stderr.lock().unwrap().contains("stdout is not read"),
        "{}",
        stderr.lock().unwrap()
    );
    assert!(hwm < 256 << 10, "{hwm} KiB");
}

/// Whether this process runs as root (it then can try a connection as another user).
fn root() -> bool {
    let status = std::fs::read_to_string("/proc/self/status").unwrap();
    status
        .lines()
        .find(|l| l.starts_with("Uid:"))
        .is_some_and(|l| l.split_whitespace().nth(1) == Some("0"))
}

/// Connects to `path` as user nobody: "connected", or the error's name (EACCES, …).
fn connect_as_nobody(path: &Path) -> String {
    let script = "import socket, sys, errno\n\
                  s = socket.socket(socket.AF_UNIX)\n\
                  try:\n    s.connect(sys.argv[1]); print('connected')\n\
                  except OSError as e:\n    print(errno.errorcode.get(e.errno, e))\n";
    let out = std::process::Command::new("setpriv")
        .args(["--reuid=65534", "--regid=65534", "--clear-groups"])
        .args(["/usr/bin/python3", "-c", script])
        .arg(path)
        .output()
        .unwrap();
    assert!(out.status.success(), "{out:?}");
    String::from_utf8_lossy(&out.stdout).trim().to_string()
}

#[test]
fn the_socket_is_its_owners_alone_whatever_the_umask() {
    use std::os::unix::fs::PermissionsExt;
    let dir = tempfile::tempdir().unwrap();
    // Others may reach the directory: only the socket's own mode keeps them out.
    std::fs::set_permissions(dir.path(), std::fs::Permissions::from_mode(0o755)).unwrap();
    let socket = dir.path().join("quell.sock");
    let mut command = std::process::Command::new("sh");
    command
        .arg("-c")
        .arg("umask 000; exec \"$0\" serve --pace fast --socket \"$1\"")
        .arg(serve_support::QUELL)
        .arg(&socket);
    let _service = Served::spawn(command);
    let mode = std::fs::metadata(&socket).unwrap().permissions().mode() & 0o777;
    assert_eq!(mode, 0o600, "{mode:o}");
    let left: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(
        left,
        [std::ffi::OsString::from("quell.sock")],
        "nothing else is left"
    );
    let mut check = std::process::Command::new("setpriv");
    check.arg("--version");
    if !root() || !have("setpriv", &mut check) {
        eprintln!("skipped the connection as another user: not root, or no setpriv");
        return;
    }
    // As another user: a socket anyone may write to is reached, this one is not.
    let open = dir.path().join("open.sock");
    let _listener = std::os::unix::net::UnixListener::bind(&open).unwrap();
    std::fs::set_permissions(&open, std::fs::Permissions::from_mode(0o666)).unwrap();
    assert_eq!(connect_as_nobody(&open), "connected");
    assert_eq!(connect_as_nobody(&socket), "EACCES");
}

#[test]
fn a_listener_that_takes_no_connection_is_refused_within_seconds() {
    use std::io::{BufRead, BufReader};
    let dir = tempfile::tempdir().unwrap();
    let socket = dir.path().join("full.sock");
    // A listener with a backlog of 0, its queue filled, that accepts nothing.
    let script = "import socket, sys\n\
                  l = socket.socket(socket.AF_UNIX); l.bind(sys.argv[1]); l.listen(0)\n\
                  held = []\n\
                  while True:\n    c = socket.socket(socket.AF_UNIX); c.setblocking(False)\n    \
                  try:\n        c.connect(sys.argv[1]); held.append(c)\n    \
                  except BlockingIOError:\n        break\n\
                  print('full', len(held), flush=True)\n\
                  sys.stdin.read()\n";
    let mut listener = std::process::Command::new("python3")
        .args(["-c", script])
        .arg(&socket)
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let mut said = String::new();
    BufReader::new(listener.stdout.take().unwrap())
        .read_line(&mut said)
        .unwrap();
    assert!(said.starts_with("full"), "{said}");
    let started = std::time::Instant::now();
    let mut serve = std::process::Command::new(serve_support::QUELL)
        .args(["serve", "--pace", "fast", "--socket"])
        .arg(&socket)
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let code = loop {
        if let Some(status) = serve.try_wait().unwrap() {
            break status.code();
        }
        if started.elapsed() > Duration::from_secs(20) {
            let _ = serve.kill();
            let _ = serve.wait();
            let _ = listener.kill();
            panic!("quell serve hung on a listener that takes no connection");
        }
        std::thread::sleep(Duration::from_millis(10));
    };
    let took = started.elapsed();
    let out = serve.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    println!(
        "refused a full listener's path in {:.0} ms: {stderr}",
        took.as_secs_f64() * 1e3
    );
    drop(listener.stdin.take());
    let _ = listener.wait();
    assert_eq!(code, Some(2), "{stderr}");
    assert!(stderr.contains("does not take a connection"), "{stderr}");
    assert!(stderr.contains("full.sock"), "{stderr}");
    assert!(out.stdout.is_empty(), "nothing was opened: {out:?}");
    assert!(took < Duration::from_secs(5), "{took:?}");
}

#[test]
fn two_stops_sent_together_are_each_answered() {
    let mut s = Served::start(&[], &["--pace", "fast"]);
    s.send(r#"{"id": "s1", "stop": true}"#);
    s.send(r#"{"id": "s2", "stop": true}"#);
    for id in ["s1", "s2"] {
        let stopped = s.events.outcome(id);
        assert_eq!(stopped["event"], "stopped", "{stopped}");
        assert_eq!(stopped["held_deg"], json!([0.0, 0.0]), "{stopped}");
    }
}

#[test]
fn a_stop_cancels_what_waited_before_it_not_what_came_after() {
    // Real pace: the slow first move (60° at 20 °/s, over 3 s) is still running or waiting when
    // the stop is read, whatever the machine's load, so m1 is always waiting behind it. (At
    // `--pace fast` a short move could finish before the stop was read, and `done` was right.)
    let mut s = Served::start(&[], &[]);
    // One write: a slow move, a move, a stop, a move. The stop ends the first two; the last runs.
    s.send(concat!(
        r#"{"id": "m0", "move": {"to_deg": [60, 60], "vmax_dps": 20, "amax_dps2": 100, "measure": false}}"#,
        "\n",
        r#"{"id": "m1", "move": {"to_deg": [30, 30], "measure": false}}"#,
        "\n",
        r#"{"id": "s", "stop": true}"#,
        "\n",
        r#"{"id": "m2", "move": {"to_deg": [10, 20], "measure": false}}"#,
    ));
    let running = s.events.outcome("m0");
    assert!(
        running["code"] == "cancelled" || running["code"] == "stopped",
        "{running}"
    );
    let waiting = s.events.outcome("m1");
    assert_eq!(waiting["code"], "cancelled", "{waiting}");
    assert_eq!(s.events.outcome("s")["event"], "stopped");
    let second = s.events.outcome("m2");
    assert_eq!(second["event"], "done", "{second}");
}
