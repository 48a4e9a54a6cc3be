//! The headless commands, run as a user runs them: the real binary, real files.
#![allow(clippy::unwrap_used, clippy::indexing_slicing)] // a test that panics fails, as it should

use std::io::Write;
use std::path::Path;

use assert_cmd::Command;
use quell::analysis::synth::{FreeDecay, G};
use serde_json::Value;

fn quell() -> Command {
    Command::cargo_bin("quell").unwrap()
}

fn json_of(args: &[&str]) -> Value {
    let out = quell().args(args).arg("--json").assert().success();
    serde_json::from_slice(&out.get_output().stdout).unwrap()
}

/// Runs and expects exit 2 with one `error:` line on stderr containing `needle`.
fn fails_with(args: &[&str], needle: &str) {
    let out = quell().args(args).assert().code(2);
    let stderr = String::from_utf8_lossy(&out.get_output().stderr).to_string();
    assert!(stderr.starts_with("error: "), "stderr: {stderr}");
    assert!(stderr.contains(needle), "expected '{needle}' in: {stderr}");
}

fn write(dir: &Path, name: &str, text: &str) -> String {
    let path = dir.join(name);
    std::fs::File::create(&path)
        .unwrap()
        .write_all(text.as_bytes())
        .unwrap();
    path.to_string_lossy().into_owned()
}

#[test]
fn without_a_terminal_the_workbench_points_at_the_subcommands() {
    let out = quell().assert().code(2);
    let text = String::from_utf8_lossy(&out.get_output().stderr).to_string();
    assert!(
        text.contains("quell shaper") && text.contains("quell analyze"),
        "{text}"
    );
    assert!(
        text.contains("error: the workbench needs a terminal"),
        "{text}"
    );
}

#[test]
fn shaper_reports_impulses_duration_band_and_bode() {
    let v = json_of(&[
        "shaper", "--type", "zv", "--freq", "2", "--k0", "1", "--bode", "0:4:5",
    ]);
    assert_eq!(v["type"], "zv");
    let impulses = v["impulses"].as_array().unwrap();
    assert_eq!(impulses.len(), 2);
    assert_eq!(impulses[1]["t_s"].as_f64(), Some(0.25));
    assert_eq!(impulses[0]["a"].as_f64(), Some(0.5));
    assert_eq!(v["duration_s"].as_f64(), Some(0.25));
    let band = &v["insensitivity_band"][0];
    assert!(band["lo_hz"].as_f64().unwrap() < 2.0 && band["hi_hz"].as_f64().unwrap() > 2.0);
    let bode = v["bode"].as_array().unwrap();
    assert_eq!(bode.len(), 5);
    assert_eq!(bode[0]["mag"].as_f64(), Some(1.0));
    assert!(bode[2]["mag"].as_f64().unwrap() < 1e-12); // f = 2 Hz is nulled
}

#[test]
fn shaper_chain_and_both_damping_forms() {
    let v = json_of(&[
        "shaper",
        "--type",
        "zvd",
        "--freq",
        "1.9,3.8",
        "--damping",
        "0.02",
    ]);
    // 3 × 3 impulses, two pairs of which coincide because 3.8 Hz is exactly twice 1.9 Hz.
    assert_eq!(v["impulses"].as_array().unwrap().len(), 7);
    let single = |f: &str| {
        json_of(&["shaper", "--type", "zvd", "--freq", f, "--damping", "0.02"])["duration_s"]
            .as_f64()
            .unwrap()
    };
    let total = v["duration_s"].as_f64().unwrap();
    assert!((total - single("1.9") - single("3.8")).abs() < 1e-12);
    // ZV from (f_d, k0) equals ZV from (f_n, ζ).
    let zeta: f64 = 0.05;
    let k0 = (-zeta * std::f64::consts::PI / (1.0 - zeta * zeta).sqrt()).exp();
    let fd = 3.0 * (1.0 - zeta * zeta).sqrt();
    let a = json_of(&["shaper", "--freq", "3", "--damping", "0.05"]);
    let b = json_of(&["shaper", "--freq", &fd.to_string(), "--k0", &k0.to_string()]);
    for (p, q) in a["impulses"]
        .as_array()
        .unwrap()
        .iter()
        .zip(b["impulses"].as_array().unwrap())
    {
        assert!((p["t_s"].as_f64().unwrap() - q["t_s"].as_f64().unwrap()).abs() < 1e-12);
        assert!((p["a"].as_f64().unwrap() - q["a"].as_f64().unwrap()).abs() < 1e-12);
    }
}

#[test]
fn shaper_table_is_readable() {
    let out = quell()
        .args(["shaper", "--type", "mzv", "--freq", "1.9"])
        .assert()
        .success();
    let text = String::from_utf8_lossy(&out.get_output().stdout).to_string();
    assert!(text.contains("MZV shaper for 1.9000 Hz"), "{text}");
    assert!(text.contains("time penalty: 0.3947 s"), "{text}");
    assert!(text.contains("insensitivity band"), "{text}");
}

#[test]
fn shaper_bad_input_exits_2() {
    fails_with(
        &["shaper", "--type", "xyz", "--freq", "1"],
        "unknown shaper type 'xyz'",
    );
    fails_with(
        &["shaper", "--freq", "-1"],
        "frequency must be within 0.05–500 Hz",
    );
    fails_with(
        &["shaper", "--freq", "0"],
        "frequency must be within 0.05–500 Hz",
    );
    fails_with(
        &["shaper", "--freq", "2", "--damping", "1"],
        "damping ratio must be within 0–0.7",
    );
    fails_with(
        &["shaper", "--freq", "2", "--damping", "-0.1"],
        "damping ratio must be within 0–0.7",
    );
    fails_with(
        &["shaper", "--freq", "1,2", "--damping", "0.1,0.1,0.1"],
        "3 values for 2",
    );
    fails_with(
        &["shaper", "--freq", "2", "--k0", "1.5"],
        "k0 must be within 0.05–1",
    );
    fails_with(
        &["shaper", "--freq", "2", "--bode", "5:1:10"],
        "FMIN < FMAX",
    );
    fails_with(&["shaper", "--freq", "abc"], "invalid value 'abc'");
    fails_with(&["shaper"], "--freq");
}

fn klipper_csv(case: &FreeDecay) -> String {
    let ring = case.samples();
    let quiet = FreeDecay {
        modes: vec![],
        offset: G,
        ..case.clone()
    }
    .samples();
    let mut text = String::from("#time,accel_x,accel_y,accel_z\n");
    for (i, (r, q)) in ring.iter().zip(&quiet).enumerate() {
        let t = i as f64 / case.sample_rate_hz;
        text += &format!(
            "{t:.6},{:.3},{:.3},{:.3}\n",
            1e3 * q * 0.01,
            1e3 * r,
            1e3 * q
        );
    }
    text
}

#[test]
fn analyze_finds_both_modes_in_a_klipper_csv() {
    let dir = tempfile::tempdir().unwrap();
    let case = FreeDecay::two_mode((0.02, 0.04), 400.0, 4.0, 42);
    let path = write(dir.path(), "decay.csv", &klipper_csv(&case));
    let v = json_of(&["analyze", &path, "--modes", "2"]);
    let window = &v["windows"][0];
    assert_eq!(window["axis"], "y");
    assert_eq!(window["start_s"].as_f64(), Some(0.0));
    assert!((window["end_s"].as_f64().unwrap() - 3.9975).abs() < 1e-9);
    let modes = window["modes"].as_array().unwrap();
    assert_eq!(modes.len(), 2);
    for (m, truth) in modes.iter().zip(&case.modes) {
        let f = m["freq_hz"].as_f64().unwrap();
        let z = m["damping"].as_f64().unwrap();
        assert!((f / truth.freq_hz - 1.0).abs() < 0.005, "{m}");
        assert!((z / truth.zeta - 1.0).abs() < 0.25, "{m}");
        // mm/s² in the file, m/s² in the report.
        assert!(
            (m["amplitude"].as_f64().unwrap() / truth.amplitude - 1.0).abs() < 0.1,
            "{m}"
        );
        assert!(m["snr_db"].as_f64().unwrap() > 20.0);
    }
}

#[test]
fn analyze_reads_plain_csv_and_the_bundled_recording() {
    let dir = tempfile::tempdir().unwrap();
    let case = FreeDecay::two_mode((0.03, 0.03), 200.0, 3.0, 1);
    let mut text = String::from("time,ax,ay,az\n");
    for (i, v) in case.samples().iter().enumerate() {
        text += &format!("{},{v},0,{G}\n", i as f64 / 200.0);
    }
    let path = write(dir.path(), "plain.csv", &text);
    let v = json_of(&["analyze", &path, "--axis", "x"]);
    assert_eq!(v["windows"][0]["modes"].as_array().unwrap().len(), 2);

    let bundled = concat!(env!("CARGO_MANIFEST_DIR"), "/recordings/two-mode-decay.csv");
    let v = json_of(&["analyze", bundled]);
    let modes = v["windows"][0]["modes"].as_array().unwrap();
    assert!((modes[0]["freq_hz"].as_f64().unwrap() - 1.9).abs() < 0.0095);
    assert!((modes[1]["freq_hz"].as_f64().unwrap() - 3.8).abs() < 0.019);
}

#[test]
fn analyze_table_names_the_axis_and_modes() {
    let bundled = concat!(env!("CARGO_MANIFEST_DIR"), "/recordings/two-mode-decay.csv");
    let out = quell().args(["analyze", bundled]).assert().success();
    let text = String::from_utf8_lossy(&out.get_output().stdout).to_string();
    assert!(text.contains("axis y (most energy)"), "{text}");
    assert!(
        text.contains("freq (Hz)") && text.contains("damping ζ"),
        "{text}"
    );
    assert_eq!(text.lines().count(), 4, "{text}");
}

#[test]
fn analyze_bad_input_exits_2_naming_file_and_line() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let empty = write(d, "empty.csv", "");
    fails_with(&["analyze", &empty], "empty.csv: no samples");
    let header_only = write(d, "header.csv", "#time,accel_x,accel_y,accel_z\n");
    fails_with(&["analyze", &header_only], "header.csv: no samples");
    let bad = write(d, "bad.csv", "time,ax,ay,az\n0,1,2,3\n0.01,1,2,oops\n");
    fails_with(
        &["analyze", &bad],
        "bad.csv:3: 'oops' is not a finite number",
    );
    let short = write(
        d,
        "short.csv",
        &klipper_csv(&FreeDecay::two_mode((0.02, 0.02), 100.0, 1.0, 3)),
    );
    fails_with(
        &["analyze", &short],
        "too short to resolve the band's low edge of 0.5 Hz",
    );
    let slow = write(
        d,
        "slow.csv",
        &klipper_csv(&FreeDecay::two_mode((0.02, 0.02), 30.0, 4.0, 3)),
    );
    fails_with(&["analyze", &slow], "only resolves up to 15.0 Hz");
    fails_with(
        &["analyze", "/no/such/file.csv"],
        "cannot read /no/such/file.csv",
    );
    let good = write(
        d,
        "good.csv",
        &klipper_csv(&FreeDecay::two_mode((0.02, 0.02), 100.0, 4.0, 3)),
    );
    fails_with(&["analyze", &good, "--band", "3:1"], "0 < LO < HI");
    fails_with(&["analyze", &good, "--axis", "w"], "unknown axis 'w'");
}

#[test]
fn garbage_files_never_panic() {
    let dir = tempfile::tempdir().unwrap();
    let mut state = 0x2545_f491_4f6c_dd1du64;
    for i in 0..30 {
        let bytes: Vec<u8> = (0..200 + 37 * i)
            .map(|_| {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                // Mostly CSV-ish characters, so some lines get far into the parser.
                {
                    let alphabet = b"0123456789.,-e\n#timeaxyz";
                    alphabet[(state % alphabet.len() as u64) as usize]
                }
            })
            .collect();
        let path = dir.path().join(format!("g{i}.csv"));
        std::fs::write(&path, bytes).unwrap();
        let code = quell()
            .arg("analyze")
            .arg(&path)
            .assert()
            .get_output()
            .status
            .code();
        assert!(matches!(code, Some(0) | Some(2)), "file {i}: exit {code:?}");
    }
}

#[test]
fn sim_modes_is_the_oracle() {
    let v = json_of(&["sim", "modes", "--at", "45,60"]);
    assert_eq!(v["pose_deg"], serde_json::json!([45.0, 60.0]));
    let modes = v["modes"].as_array().unwrap();
    assert_eq!(modes.len(), 2);
    let f: Vec<f64> = modes
        .iter()
        .map(|m| m["freq_hz"].as_f64().unwrap())
        .collect();
    assert!(
        (f[0] / 1.9 - 1.0).abs() < 0.05 && (f[1] / 3.8 - 1.0).abs() < 0.05,
        "{f:?}"
    );
    for m in modes {
        assert!((0.01..0.05).contains(&m["damping"].as_f64().unwrap()));
    }
    fails_with(&["sim", "modes", "--at", "45,200"], "outside its limits");
    fails_with(&["sim", "modes", "--at", "45,x"], "'x' is not an angle");
}

#[test]
fn move_raw_then_shaped_by_the_oracle() {
    let raw = json_of(&["move", "--to", "45,45"]);
    assert_eq!(raw["shaper"], Value::Null);
    assert_eq!(raw["from_deg"], serde_json::json!([0.0, 0.0]));
    let raw_mm = raw["residual"]["tip_p2p_mm"].as_f64().unwrap();
    assert!(raw_mm > 100.0, "{raw}");
    assert!(raw["command_end_s"].as_f64().unwrap() > 0.2);
    assert!(raw["residual"]["window_s"].as_f64().unwrap() > 3.9);
    assert!(raw["residual"]["imu_p2p_mps2"].as_f64().unwrap() > 1.0);
    assert_eq!(raw["residual"]["modes"].as_array().unwrap().len(), 2);
    assert!(raw["sim_speed_x"].as_f64().unwrap() > 1.0);

    let oracle = json_of(&["sim", "modes", "--at", "45,45"]);
    let list = |key: &str| {
        oracle["modes"]
            .as_array()
            .unwrap()
            .iter()
            .map(|m| m[key].as_f64().unwrap().to_string())
            .collect::<Vec<_>>()
            .join(",")
    };
    let shaped = json_of(&[
        "move",
        "--to",
        "45,45",
        "--freq",
        &list("freq_hz"),
        "--damping",
        &list("damping"),
    ]);
    assert_eq!(shaped["shaper"]["type"], "zv");
    assert_eq!(shaped["shaper"]["impulses"].as_array().unwrap().len(), 4);
    let shaped_mm = shaped["residual"]["tip_p2p_mm"].as_f64().unwrap();
    assert!(shaped_mm < 0.4 * raw_mm, "{shaped_mm} vs {raw_mm}");
}

#[test]
fn a_move_with_velocity_and_acceleration_limits_is_a_shaped_trapezoid() {
    let oracle = json_of(&["sim", "modes", "--at", "75,60"]);
    let freqs: Vec<String> = oracle["modes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| m["freq_hz"].as_f64().unwrap().to_string())
        .collect();
    let limited = ["--to", "75,60", "--vmax", "90", "--amax", "360"];
    let step = json_of(&["move", "--to", "75,60"]);
    let raw = json_of(&[&["move"][..], &limited].concat());
    let out = quell()
        .args(
            [
                &["move"][..],
                &limited,
                &["--freq", &freqs.join(","), "--json"],
            ]
            .concat(),
        )
        .assert()
        .success();
    let shaped: Value = serde_json::from_slice(&out.get_output().stdout).unwrap();
    let mm = |v: &Value| v["residual"]["tip_p2p_mm"].as_f64().unwrap();
    // 75° at 90 °/s and 360 °/s²: 0.25 s up, 0.58 s at speed, 0.25 s down.
    let motion = &shaped["motion"];
    assert_eq!(motion["kind"], "trapezoid", "{motion}");
    assert!(
        (motion["duration_s"].as_f64().unwrap() - 1.0833).abs() < 1e-3,
        "{motion}"
    );
    // Without limits a shaped step is a ramp at the servos' full speed (75° at 200 °/s), and a
    // raw step is the servos' own.
    let ramped = json_of(&["move", "--to", "75,60", "--freq", &freqs.join(",")]);
    assert_eq!(ramped["motion"]["kind"], "ramp", "{ramped}");
    assert!(
        (ramped["motion"]["duration_s"].as_f64().unwrap() - 0.375).abs() < 1e-9,
        "{ramped}"
    );
    assert!(step.get("motion").is_none(), "{step}");
    assert!(raw["command_end_s"].as_f64().unwrap() > 1.0, "{raw}");
    // The profile itself rings less than a full-speed step, and shaping it rings less again.
    assert!(mm(&raw) < 0.6 * mm(&step), "{} vs {}", mm(&raw), mm(&step));
    assert!(
        mm(&shaped) < 0.5 * mm(&raw),
        "{} vs {}",
        mm(&shaped),
        mm(&raw)
    );
    // Its timing sits near the elbow mode (t_acc + t_cruise = 0.83 s: zeros at 1.2, 2.4,
    // 3.6 Hz), and the report says so.
    let ratios: Vec<f64> = motion["profile_vibration"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v["ratio"].as_f64().unwrap())
        .collect();
    assert_eq!(ratios.len(), freqs.len());
    let stderr = String::from_utf8_lossy(&out.get_output().stderr).to_string();
    assert_eq!(
        ratios.iter().any(|r| *r < 0.1),
        stderr.contains("the profile's own timing places a zero near mode"),
        "{ratios:?} {stderr}"
    );
    fails_with(
        &["move", "--to", "5,5", "--vmax", "0", "--amax", "10"],
        "--vmax must be within 0.1–3600 °/s, got 0",
    );
    let out = quell()
        .args(["move", "--to", "5,5", "--vmax", "10"])
        .assert()
        .code(2);
    assert!(String::from_utf8_lossy(&out.get_output().stderr).contains("--amax"));
}

#[test]
fn move_refuses_bad_requests_with_exit_2() {
    fails_with(
        &["move", "--to", "120,0"],
        "joint 1 (shoulder): 120.00° is outside its limits",
    );
    fails_with(
        &["move", "--to", "45"],
        "goal has 1 joint angle, the rig has 2 joints",
    );
    fails_with(
        &["move", "--to", "45,45", "--shaper", "zv"],
        "needs the modes: --freq F1[,F2…] or --map",
    );
    fails_with(
        &["move", "--to", "45,45", "--shaper", "magic", "--freq", "2"],
        "unknown shaper type",
    );
    fails_with(
        &["move", "--to", "45,45", "--shaper", "none", "--freq", "2"],
        "--shaper is none",
    );
    fails_with(
        &["move", "--to", "45,45", "--freq", "2", "--damping", "2"],
        "damping ratio",
    );
    fails_with(&["move", "--to", "45,45", "--window", "0"], "--window");
    fails_with(
        &["move", "--to", "45,45", "--profile", "nonesuch"],
        "unknown profile 'nonesuch'",
    );
    let dir = tempfile::tempdir().unwrap();
    let bad = write(
        dir.path(),
        "bad.toml",
        "name = \"x\"\nrig = \"sim\"\ncontrol = 5\n",
    );
    fails_with(&["move", "--to", "45,45", "--profile", &bad], "bad.toml:3");
}

#[test]
fn move_table_is_readable() {
    let out = quell().args(["move", "--to", "15,15"]).assert().success();
    let text = String::from_utf8_lossy(&out.get_output().stdout).to_string();
    assert!(
        text.starts_with("simulated flexible arm: (0.0°, 0.0°) → (15.0°, 15.0°), raw step"),
        "{text}"
    );
    assert!(text.contains("mm peak-to-peak"), "{text}");
}

#[test]
fn survey_writes_a_map_that_moves_use() {
    let dir = tempfile::tempdir().unwrap();
    let map = dir.path().join("map.toml");
    let map = map.to_str().unwrap();
    let out = quell()
        .args([
            "survey",
            "--grid",
            "0,45,90;0,45,90",
            "--out",
            map,
            "--json",
        ])
        .assert()
        .success();
    let stderr = String::from_utf8_lossy(&out.get_output().stderr).to_string();
    assert!(stderr.contains("survey: node 9/9"), "{stderr}");
    let v: Value = serde_json::from_slice(&out.get_output().stdout).unwrap();
    let nodes = v["nodes"].as_array().unwrap();
    assert_eq!(nodes.len(), 9);
    assert_eq!(nodes[1]["pose_deg"], serde_json::json!([0.0, 45.0]));
    for n in nodes {
        let modes = n["modes"].as_array().unwrap();
        assert_eq!(modes.len(), 2);
        for m in modes {
            assert!(m["freq_hz"].as_f64().unwrap() > 0.5, "{n}");
            assert!(m.get("snr_db").is_some() && m.get("amplitude").is_some());
        }
    }
    // 9 nodes, each a 3° probe (that finds both modes: no 20° step) with 0.2 s lead-in and a
    // 4 s window, then its ringing stopped and a shaped move on. (Speed is measured in release
    // builds, not asserted here.)
    assert!(v["sim_time_s"].as_f64().unwrap() > 9.0 * 4.2);
    assert!(v["wall_time_s"].as_f64().unwrap() > 0.0);

    let shaped = json_of(&["move", "--to", "45,45", "--map", map]);
    assert_eq!(shaped["shaper"]["type"], "zvd");
    assert_eq!(shaped["shaper"]["modes"].as_array().unwrap().len(), 2);
    assert_eq!(shaped["shaper"]["schedule"], "path");
    // Auto: each mode's type, what it covers and why.
    let auto = json_of(&["move", "--to", "45,45", "--map", map, "--shaper", "auto"]);
    assert_eq!(auto["shaper"]["type"], "auto");
    let choices = auto["shaper"]["auto"].as_array().unwrap();
    assert_eq!(choices.len(), 2, "{auto}");
    for (c, m) in choices
        .iter()
        .zip(auto["shaper"]["modes"].as_array().unwrap())
    {
        assert_eq!(c["kind"], m["kind"], "{c}");
        assert!(["zv", "mzv", "zvd", "ei"].contains(&c["kind"].as_str().unwrap()));
        assert!(c["reason"].as_str().unwrap().contains("within"), "{c}");
        assert_eq!(c["path_followed"], true);
    }
    fails_with(
        &["move", "--to", "45,45", "--freq", "2", "--shaper", "auto"],
        "--shaper auto needs --map",
    );
    let picked = json_of(&[
        "shaper", "--type", "auto", "--freq", "1.9,3.8", "--within", "2,10",
    ]);
    let kinds: Vec<&str> = picked["auto"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["kind"].as_str().unwrap())
        .collect();
    assert_eq!(kinds, ["zv", "zvd"], "{picked}");
    fails_with(
        &["shaper", "--type", "zv", "--freq", "2", "--within", "5"],
        "--within is for --type auto",
    );
    // Random moves: the paper's design as it sent it first, then every schedule and type.
    let bench = json_of(&["experiment", "--map", map, "--random", "2", "--seed", "5"]);
    let summary = bench["summary"].as_array().unwrap();
    assert_eq!(summary.len(), 11, "{bench}");
    let first = &summary[0]["variant"];
    assert_eq!(
        (&first["schedule"], &first["shaper"], &first["goal_steps"]),
        (
            &Value::from("end-pose"),
            &Value::from("zv"),
            &Value::from(true)
        )
    );
    for s in summary {
        assert_eq!(s["moves"], 2, "{s}");
        let period = s["mean_end_period_s"].as_f64().unwrap();
        assert!((0.2..1.0).contains(&period), "{s}");
        assert!(s["mean_reduction_pct"].as_f64().unwrap() > 50.0, "{s}");
    }
    let moves = bench["moves"].as_array().unwrap();
    assert_eq!(moves.len(), 2);
    assert!(
        moves
            .iter()
            .all(|m| m["shaped"].as_array().unwrap().len() == 11)
    );
    // Learning: each --learn move is shaped with a probe on each mode, scored from the IMU and
    // saved into the map file; the map keeps working for every move, and learning from the
    // held-out benchmark's default shaping is reported move by move.
    let learning_map = dir.path().join("learning.toml");
    std::fs::copy(map, &learning_map).unwrap();
    let learning_map = learning_map.to_str().unwrap();
    for (i, to) in ["60,30", "20,70"].iter().enumerate() {
        let taught = json_of(&["move", "--to", to, "--map", learning_map, "--learn"]);
        let l = &taught["learning"];
        assert_eq!(l["moves"], i + 1, "{taught}");
        for f in l["shaped_factor"].as_array().unwrap() {
            let probe = (f.as_f64().unwrap().ln()).abs();
            assert!((probe - 0.03).abs() < 1e-9, "{l}");
        }
        assert!(l["score_mm"][0].as_f64().unwrap() > 0.0, "{l}");
    }
    let text = std::fs::read_to_string(learning_map).unwrap();
    assert!(
        text.contains("[learned]") && text.contains("moves = 2"),
        "{text}"
    );
    assert_eq!(text.matches("[[learned.observations]]").count(), 2);
    let after = json_of(&["move", "--to", "45,45", "--map", learning_map]);
    assert!(after.get("learning").is_none());
    fails_with(
        &[
            "move", "--to", "45,45", "--map", map, "--shaper", "none", "--learn",
        ],
        "--shaper is none",
    );
    fails_with(&["move", "--to", "45,45", "--learn"], "--map");
    // The bench has no IMU: refused before its servo port is tried (exit 2, not the missing
    // port's 1).
    fails_with(
        &[
            "--profile",
            "bench",
            "--port",
            "/nonexistent/tty",
            "move",
            "--to",
            "45,45",
            "--map",
            map,
            "--learn",
        ],
        "--learn scores the move from the IMU, and this rig has none (profile 'bench')",
    );
    let learnt = json_of(&[
        "experiment",
        "--map",
        map,
        "--random",
        "2",
        "--seed",
        "5",
        "--learn-first",
        "3",
    ]);
    let l = &learnt["learning"];
    assert_eq!(l["moves"].as_array().unwrap().len(), 3, "{l}");
    let curve = l["held_out_mean_pct"].as_array().unwrap();
    assert_eq!(curve.len(), 4, "{l}");
    assert_eq!(curve[0], summary[8]["mean_reduction_pct"], "{l}");
    assert!(l["largest_drop_pts"].as_f64().unwrap() >= 0.0);
    assert_eq!(l["after"]["moves"], 2);
    // The map given is not changed by the experiment's learning.
    assert!(!std::fs::read_to_string(map).unwrap().contains("[learned]"));
    // How sure the 3 × 3 map is at the target: each mode's leave-one-out error, a few %.
    for u in shaped["shaper"]["map_uncertainty_pct"].as_array().unwrap() {
        let u = u.as_f64().unwrap();
        assert!(u > 0.0 && u < 50.0, "{shaped}");
    }
    let raw = json_of(&["move", "--to", "45,45"]);
    let ratio = shaped["residual"]["tip_p2p_mm"].as_f64().unwrap()
        / raw["residual"]["tip_p2p_mm"].as_f64().unwrap();
    assert!(
        ratio < 0.2,
        "map-shaped move left {:.0} % of the raw residual",
        100.0 * ratio
    );
    let ei = json_of(&["move", "--to", "45,45", "--map", map, "--shaper", "ei"]);
    assert_eq!(ei["shaper"]["impulses"].as_array().unwrap().len(), 9);

    fails_with(
        &[
            "move",
            "--to",
            "95,95",
            "--map",
            map,
            "--profile",
            &narrow_margin(dir.path()),
        ],
        "outside the map",
    );
    fails_with(
        &["move", "--to", "45,45", "--map", "/no/map.toml"],
        "cannot read map /no/map.toml",
    );
    let bad = write(dir.path(), "bad.toml", "[map]\nprofile = 1\n");
    fails_with(
        &["move", "--to", "45,45", "--map", &bad],
        "bad.toml:2: key 'map.profile'",
    );
}

/// The sim profile with a map margin of 0°.
fn narrow_margin(dir: &Path) -> String {
    let text = quell::profile::BUILTIN_SIM.replace("map_margin_deg = 10.0", "map_margin_deg = 0.0");
    write(dir, "narrow.toml", &text)
}

#[test]
fn survey_and_experiment_refuse_bad_input() {
    fails_with(&["survey", "--grid", "0,30;0,x"], "'x' is not an angle");
    fails_with(
        &["survey", "--grid", "0,30,60"],
        "--grid has 1 axes, the rig has 2 joints",
    );
    fails_with(
        &["survey", "--grid", "0,130;0,30"],
        "outside joint 'shoulder'",
    );
    fails_with(&["survey", "--grid", "30,0;0,30"], "must increase");
    fails_with(&["experiment", "--map", "/no/map.toml"], "cannot read map");
}

#[test]
fn experiment_prints_table_one_beside_the_papers() {
    let v = json_of(&["experiment"]);
    assert_eq!(v["shaper"], "zvd");
    let rows = v["rows"].as_array().unwrap();
    let names: Vec<&str> = rows.iter().map(|r| r["name"].as_str().unwrap()).collect();
    assert_eq!(names, ["A", "B", "C"]);
    assert_eq!(rows[2]["to_deg"], serde_json::json!([75.0, 60.0]));
    for r in rows {
        let (raw, shaped) = (
            r["raw_mm"].as_f64().unwrap(),
            r["shaped_mm"].as_f64().unwrap(),
        );
        let pct = r["reduction_pct"].as_f64().unwrap();
        assert!((pct - 100.0 * (1.0 - shaped / raw)).abs() < 1e-9);
        assert!(pct > 60.0, "{r}");
        assert!(r["time_penalty_s"].as_f64().unwrap() > 0.3);
    }
    let out = quell().args(["experiment"]).assert().success();
    let text = String::from_utf8_lossy(&out.get_output().stdout).to_string();
    assert!(
        text.contains("paper raw") && text.contains("90.2 %") && text.contains("83.3 %"),
        "{text}"
    );
}

#[test]
fn refine_stores_a_correction_in_the_map() {
    let dir = tempfile::tempdir().unwrap();
    let map = dir.path().join("map.toml");
    let map = map.to_str().unwrap();
    quell()
        .args(["survey", "--grid", "0,45,90;0,45,90", "--out", map])
        .assert()
        .success();
    let out = dir.path().join("refined.toml");
    let out = out.to_str().unwrap();
    let v = json_of(&[
        "refine", "--to", "45,45", "--map", map, "--out", out, "--trials", "6",
    ]);
    assert_eq!(v["trials"].as_u64(), Some(6));
    assert!(v["score_after_mm"].as_f64().unwrap() <= v["score_before_mm"].as_f64().unwrap());
    assert_eq!(v["freq_factor"].as_array().unwrap().len(), 2);
    let text = std::fs::read_to_string(out).unwrap();
    assert!(
        text.contains("[[corrections]]") && text.contains("pose_deg = [45.0, 45.0]"),
        "{text}"
    );
    assert!(
        !std::fs::read_to_string(map)
            .unwrap()
            .contains("[[corrections]]")
    );
    let shaped = json_of(&["move", "--to", "45,45", "--map", out]);
    assert!(shaped["shaper"]["modes"][0]["corrected"].as_bool().unwrap());
    for trials in ["1", "501", "1000000"] {
        fails_with(
            &["refine", "--to", "45,45", "--map", map, "--trials", trials],
            "--trials must be within 3–500",
        );
    }
}

#[test]
fn a_recorded_move_replays_to_the_same_analysis() {
    let dir = tempfile::tempdir().unwrap();
    let rec = dir.path().join("move.mcap");
    let rec = rec.to_str().unwrap();
    let live = json_of(&["move", "--to", "45,45", "--record", rec]);
    let replay = json_of(&["analyze", rec]);
    let window = &replay["windows"][0];
    assert_eq!(window["pose_deg"], serde_json::json!([45.0, 45.0]));
    // Bit for bit: the same samples, the same code.
    assert_eq!(window["modes"], live["residual"]["modes"], "{window}");

    let csv = dir.path().join("csv");
    quell()
        .args(["export", rec, "--csv", csv.to_str().unwrap()])
        .assert()
        .success();
    let imu = std::fs::read_to_string(csv.join("imu.csv")).unwrap();
    assert!(imu.starts_with("#time,accel_x,accel_y,accel_z\n"));
    let events = std::fs::read_to_string(csv.join("events.jsonl")).unwrap();
    assert!(
        events.contains("\"kind\":\"profile\"") && events.contains("\"kind\":\"move_end\""),
        "{events}"
    );
    let back = json_of(&["analyze", csv.join("imu.csv").to_str().unwrap()]);
    assert_eq!(back["windows"][0]["modes"].as_array().unwrap().len(), 2);

    // A recording cut short still reads, with a warning; garbage is an error.
    let bytes = std::fs::read(rec).unwrap();
    let cut = dir.path().join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let out = quell()
        .args([
            "export",
            cut.to_str().unwrap(),
            "--csv",
            csv.to_str().unwrap(),
        ])
        .assert()
        .success();
    let stderr = String::from_utf8_lossy(&out.get_output().stderr).to_string();
    assert!(
        stderr.contains("warning:") && stderr.contains("damaged"),
        "{stderr}"
    );
    let junk = write(dir.path(), "junk.mcap", "\u{89}MCAP0\r\n garbage");
    quell().args(["analyze", &junk]).assert().code(2);
}

const BUNDLED_SURVEY: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/recordings/survey-3x3.mcap");
const BUNDLED_MOVES: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/recordings/moves-abc.mcap");

#[test]
fn the_bundled_survey_rebuilds_its_map_offline() {
    let dir = tempfile::tempdir().unwrap();
    let map = dir.path().join("map.toml");
    let map = map.to_str().unwrap();
    let report = json_of(&["survey", "--from-recording", BUNDLED_SURVEY, "--out", map]);
    let nodes = report["nodes"].as_array().unwrap();
    assert_eq!(nodes.len(), 9);
    for n in nodes {
        let modes = n["modes"].as_array().unwrap();
        assert!(modes.iter().all(|m| m["freq_hz"].as_f64().is_some()), "{n}");
    }
    assert!(report["sim_time_s"].as_f64().unwrap() > 60.0);
    let text = std::fs::read_to_string(map).unwrap();
    assert!(text.contains("survey replayed from"), "{text}");
    // The rebuilt map shapes moves.
    let shaped = json_of(&["move", "--to", "45,45", "--map", map]);
    assert!(shaped["residual"]["tip_p2p_mm"].as_f64().unwrap() < 100.0);
    // A recording with no survey in it says so.
    let out = quell()
        .args(["survey", "--from-recording", BUNDLED_MOVES])
        .assert()
        .code(2);
    let stderr = String::from_utf8_lossy(&out.get_output().stderr).to_string();
    assert!(stderr.contains("no survey"), "{stderr}");
}

#[test]
fn the_bundled_moves_analyse_one_window_per_move() {
    let report = json_of(&["analyze", BUNDLED_MOVES]);
    let windows = report["windows"].as_array().unwrap();
    assert_eq!(windows.len(), 6, "raw and shaped to A, B, C");
    let poses: Vec<_> = windows.iter().map(|w| w["pose_deg"].clone()).collect();
    assert_eq!(poses[0], serde_json::json!([45.0, 45.0]));
    assert_eq!(poses[5], serde_json::json!([75.0, 60.0]));
}
