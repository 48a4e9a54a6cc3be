use super::*;

fn with(replace: &str, by: &str) -> String {
    assert!(
        BUILTIN_SIM.contains(replace),
        "fixture: '{replace}' not in sim.toml"
    );
    BUILTIN_SIM.replacen(replace, by, 1)
}

fn error(text: &str) -> String {
    Profile::parse(text, "bad.toml").unwrap_err().to_string()
}

fn line_of(text: &str, needle: &str) -> usize {
    text.lines().position(|l| l.contains(needle)).unwrap() + 1
}

#[test]
fn every_shipped_profile_loads() {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/profiles");
    let mut count = 0;
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "toml") {
            Profile::load(&path).unwrap_or_else(|e| panic!("{e}"));
            count += 1;
        }
    }
    assert!(count >= 1);
    let builtin = Profile::resolve(None).unwrap();
    assert_eq!(builtin.name, "sim");
    assert_eq!(builtin.joints.len(), 2);
}

#[test]
fn syntax_and_type_errors_name_line_and_key() {
    let text = with(
        "rate_hz = 200            # goal",
        "rate_hz = \"fast\"  # goal",
    );
    let e = error(&text);
    let line = line_of(&text, "\"fast\"");
    assert!(
        e.starts_with(&format!("bad.toml:{line}: key 'control.rate_hz': ")),
        "{e}"
    );
    assert!(e.contains("invalid type"), "{e}");

    let text = with("tip_mass_kg = 0.03", "tip_mass = 0.03");
    let e = error(&text);
    assert!(
        e.starts_with(&format!("bad.toml:{}: ", line_of(&text, "tip_mass = "))),
        "{e}"
    );
    assert!(e.contains("unknown field `tip_mass`"), "{e}");

    let e = error("name = \"x\"\nrig = [\n");
    assert!(e.starts_with("bad.toml:"), "{e}");
}

#[test]
fn semantic_errors_name_line_and_key() {
    let cases = [
        (
            "range_g = 16",
            "range_g = 3",
            "imu.range_g",
            "must be 2, 4, 8 or 16",
        ),
        (
            "stiffness_nm_per_rad = [10.165, 0.9912]",
            "stiffness_nm_per_rad = [10.165, -1.0]",
            "sim.stiffness_nm_per_rad",
            "-1 N·m/rad is outside 0.001..=100000 N·m/rad",
        ),
        (
            "band_hz = [0.5, 20.0]",
            "band_hz = [0.5, 200.0]",
            "analysis.band_hz",
            "Nyquist",
        ),
        (
            "rate_hz = 200            # goal",
            "rate_hz = 0  # goal",
            "control.rate_hz",
            "0 Hz is outside 1..=2000 Hz",
        ),
    ];
    for (from, to, key, message) in cases {
        let text = with(from, to);
        let e = error(&text);
        let needle = to.lines().next().unwrap();
        let line = line_of(&text, needle);
        assert!(
            e.starts_with(&format!("bad.toml:{line}: key '{key}': ")),
            "{e}"
        );
        assert!(e.contains(message), "{e}");
    }
    // The second joint's home, outside its limits: the line inside the second [[joints]].
    let text = BUILTIN_SIM;
    let second = text.match_indices("home_deg = 0.0").nth(1).unwrap().0;
    let text = format!(
        "{}home_deg = 120.0{}",
        &text[..second],
        &text[second + 14..]
    );
    let e = error(&text);
    let line = line_of(&text, "home_deg = 120.0");
    assert!(
        e.starts_with(&format!("bad.toml:{line}: key 'joints.1.home_deg': ")),
        "{e}"
    );
    assert!(
        e.contains("joint 'elbow': home 120° is outside its limits"),
        "{e}"
    );
}

#[test]
fn names_and_paths_resolve() {
    assert!(matches!(
        Profile::resolve(Some("nonesuch")),
        Err(ProfileError::Unknown(_))
    ));
    let e = Profile::resolve(Some("/no/such/profile.toml"))
        .unwrap_err()
        .to_string();
    assert_eq!(e, "cannot read profile /no/such/profile.toml");
}

/// The paper's robot, exactly as issue 7 gives it: it must load as written.
const BENCH: &str = r#"name = "bench"
[rig]
kind = "dynamixel"
port = "/dev/ttyUSB0"
baud = 1000000
[[joints]]
name = "shoulder"
id = 1
model = "XH540-W270"
zero_raw = 2048
direction = 1
min_deg = 0.0
max_deg = 90.0
[[joints]]
name = "elbow"
id = 2
model = "XH430-W350"
zero_raw = 2048
direction = 1
min_deg = 0.0
max_deg = 90.0
[imu]
kind = "none"
[control]
rate_hz = 200
"#;

#[test]
fn the_hardware_profile_loads_with_safe_defaults() {
    let p = Profile::parse(BENCH, "bench.toml").unwrap();
    assert_eq!(p.rig.kind, RigKind::Dynamixel);
    assert_eq!(p.rig.port.as_deref(), Some("/dev/ttyUSB0"));
    assert_eq!(p.rig.on_exit, TorqueOnExit::Hold);
    assert_eq!(p.imu.kind, ImuKind::None);
    assert_eq!(p.joints[1].id, Some(2));
    assert_eq!(p.joints[0].home_deg, 0.0);
    let shipped = Profile::resolve(Some("bench")).unwrap();
    // The shipped one writes each joint's full speed out: the default.
    let mut named = shipped.joints.clone();
    for (i, j) in named.iter_mut().enumerate() {
        assert_eq!(j.speed_dps, Some(p.joint_speed_dps(i)));
        j.speed_dps = None;
    }
    assert_eq!(named, p.joints);
}

#[test]
fn hardware_errors_name_line_and_key() {
    let bench = |from: &str, to: &str| {
        assert!(BENCH.contains(from), "fixture: {from}");
        BENCH.replacen(from, to, 1)
    };
    let e = Profile::parse(&bench("id = 2\n", "id = 1\n"), "b.toml")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("key 'joints.1.id'") && e.contains("already joint 'shoulder'"),
        "{e}"
    );
    let e = Profile::parse(&bench("direction = 1\n", "direction = 2\n"), "b.toml")
        .unwrap_err()
        .to_string();
    assert!(e.contains("b.toml:11: key 'joints.0.direction'"), "{e}");
    let e = Profile::parse(&bench("port = \"/dev/ttyUSB0\"\n", ""), "b.toml")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("key 'rig.port'") && e.contains("needs a port"),
        "{e}"
    );
    let e = Profile::parse(&bench("kind = \"none\"", "kind = \"sim\""), "b.toml")
        .unwrap_err()
        .to_string();
    assert!(e.contains("key 'imu.kind'"), "{e}");
    let e = Profile::parse(&bench("kind = \"none\"", "kind = \"serial\""), "b.toml")
        .unwrap_err()
        .to_string();
    assert!(e.contains("key 'imu.port'"), "{e}");
}

/// One shipped line changed: the error is on that line, names the key and says the bound.
fn refused(from: &str, to: &str, key: &str, message: &str) {
    let text = with(from, to);
    let e = error(&text);
    let line = line_of(&text, to.lines().next().unwrap());
    assert!(
        e.starts_with(&format!("bad.toml:{line}: key '{key}': ")),
        "{from} → {to}: {e}"
    );
    assert!(e.contains(message), "{from} → {to}: {e}");
}

#[test]
fn every_quantity_has_a_physical_bound_with_its_unit() {
    let cases = [
        // What sizes an allocation or a loop.
        (
            "rate_hz = 200            # goal positions streamed to the servos",
            "rate_hz = 1e9",
            "control.rate_hz",
            "1e9 Hz is outside 1..=2000 Hz",
        ),
        (
            "rate_hz = 200            # goal positions streamed to the servos",
            "rate_hz = 1e-6",
            "control.rate_hz",
            "1e-6 Hz is outside 1..=2000 Hz",
        ),
        (
            "window_s = 4.0",
            "window_s = 1e9",
            "analysis.window_s",
            "1e9 s is outside 0.25..=120 s",
        ),
        (
            "modes = 2",
            "modes = 1000000000",
            "analysis.modes",
            "1000000000 modes is outside 1..=8 modes",
        ),
        (
            "min_step_hz = 1000.0",
            "min_step_hz = 1e12",
            "sim.min_step_hz",
            "1e12 Hz is outside 100..=100000 Hz",
        ),
        (
            "rate_hz = 200\n",
            "rate_hz = 1e-6\n",
            "imu.rate_hz",
            "1e-6 Hz is outside 10..=1000 Hz",
        ),
        (
            "grid_deg = [[0.0, 30.0, 60.0, 90.0], [0.0, 30.0, 60.0, 90.0]]",
            "grid_deg = [[0.0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18, 19, 20, 21, 22, 23, 24, 25, 26, 27, 28, 29, 30, 31, 32], [0.0]]",
            "survey.grid_deg",
            "axis 1 has 33 angles, not 1..=32",
        ),
        // The arm's physics.
        (
            "stiffness_nm_per_rad = [10.165, 0.9912]",
            "stiffness_nm_per_rad = [1e300, 0.9912]",
            "sim.stiffness_nm_per_rad",
            "1e300 N·m/rad is outside",
        ),
        (
            "link_lengths_m = [0.40, 0.20]",
            "link_lengths_m = [0.40, 1e300]",
            "sim.link_lengths_m",
            "1e300 m is outside 0.001..=10 m",
        ),
        (
            "window_s = 4.0",
            "link_lengths_m = [0.40, 0.0]\nwindow_s = 4.0",
            "analysis.link_lengths_m",
            "0 m is outside 0.001..=10 m",
        ),
        (
            "link_masses_kg = [0.25, 0.12]",
            "link_masses_kg = [1e300, 0.12]",
            "sim.link_masses_kg",
            "1e300 kg is outside 0.001..=100 kg",
        ),
        (
            "tip_mass_kg = 0.03",
            "tip_mass_kg = 1e300",
            "sim.tip_mass_kg",
            "kg is outside 0..=100 kg",
        ),
        (
            "damping_nms_per_rad = [0.0323, 0.00209]",
            "damping_nms_per_rad = [0.0323, -0.1]",
            "sim.damping_nms_per_rad",
            "outside 0..=1000 N·m·s/rad",
        ),
        (
            "gravity_mps2 = 9.80665",
            "gravity_mps2 = 98.0665",
            "sim.gravity_mps2",
            "98.0665 m/s² is outside 0..=20 m/s²",
        ),
        (
            "servo_speed_dps = [200.0, 200.0]",
            "servo_speed_dps = [200.0, 0.0]",
            "sim.servo_speed_dps",
            "0°/s is outside 1..=3600°/s",
        ),
        (
            "servo_gain_per_s = [60.0, 60.0]",
            "servo_gain_per_s = [6e4, 60.0]",
            "sim.servo_gain_per_s",
            "outside 1..=1000 1/s",
        ),
        // Springs too weak to hold the arm up, too stiff for the integrator's step.
        (
            "stiffness_nm_per_rad = [10.165, 0.9912]",
            "stiffness_nm_per_rad = [1.0, 0.9912]",
            "sim.stiffness_nm_per_rad",
            "joint 1's spring of 1 N·m/rad lets the arm sag",
        ),
        // Arrays of the wrong length.
        (
            "band_hz = [0.5, 20.0]",
            "band_hz = [0.5, 20.0, 40.0]",
            "analysis.band_hz",
            "invalid length 3, expected exactly 2 values",
        ),
        (
            "link_lengths_m = [0.40, 0.20]",
            "link_lengths_m = [0.40]",
            "sim.link_lengths_m",
            "invalid length 1, expected exactly 2 values",
        ),
        (
            "window_s = 4.0",
            "link_lengths_m = [0.40, 0.20, 0.1]\nwindow_s = 4.0",
            "analysis.link_lengths_m",
            "invalid length 3, expected exactly 2 values",
        ),
        (
            "bias_mps2 = [0.06, -0.04, 0.09]",
            "bias_mps2 = [0.06, -0.04, 0.09, 1]",
            "imu.bias_mps2",
            "expected exactly 3 values",
        ),
        // The rest of the sensor, the joints, the survey and the shaping.
        (
            "dlpf_hz = 44",
            "dlpf_hz = 1e6",
            "imu.dlpf_hz",
            "1e6 Hz is outside 5..=260 Hz",
        ),
        (
            "noise_ug_per_rthz = 400",
            "noise_ug_per_rthz = 1e9",
            "imu.noise_ug_per_rthz",
            "µg/√Hz",
        ),
        (
            "bias_mps2 = [0.06, -0.04, 0.09]",
            "bias_mps2 = [0.06, -40, 0.09]",
            "imu.bias_mps2",
            "-40 m/s² is outside",
        ),
        (
            "min_deg = -10.0",
            "min_deg = -1e9",
            "joints.0.min_deg",
            "-1e9° is outside -360..=360°",
        ),
        (
            "approach_deg = 20.0 ",
            "approach_deg = 1e9 ",
            "survey.approach_deg",
            "outside 15..=180°",
        ),
        (
            "probe_deg = 3.0 ",
            "probe_deg = 90.0 ",
            "survey.probe_deg",
            "90° is outside 0..=15°",
        ),
        (
            "map_margin_deg = 10.0",
            "map_margin_deg = 1e9",
            "shaping.map_margin_deg",
            "outside 0..=90°",
        ),
        (
            "name = \"sim\"",
            "name = \"\\u001b[2J\"",
            "name",
            "'\\x1b[2J' must be 1..=64 printable characters",
        ),
        (
            "name = \"elbow\"",
            "name = \"shoulder\" # again",
            "joints.1.name",
            "a second joint named 'shoulder'",
        ),
        (
            "name = \"elbow\"",
            "speed_dps = 0.0\nname = \"elbow\"",
            "joints.1.speed_dps",
            "0°/s is outside 1..=3600°/s",
        ),
    ];
    for (from, to, key, message) in cases {
        refused(from, to, key, message);
    }
    // Each spring within its bounds, but together too stiff for the integrator's step.
    let text = with(
        "stiffness_nm_per_rad = [10.165, 0.9912]",
        "stiffness_nm_per_rad = [10.165, 5e4]",
    );
    let e = error(&text);
    assert!(
        e.starts_with(&format!(
            "bad.toml:{}: key 'sim.min_step_hz': 1000 Hz is too slow for this arm: its stiffest \
             mode (up to 1174 Hz) needs at least 23479 Hz",
            line_of(&text, "min_step_hz")
        )),
        "{e}"
    );
    let text = with("min_step_hz = 1000.0", "min_step_hz = 30000.0");
    let text = text.replacen("[10.165, 0.9912]", "[10.165, 5e4]", 1);
    Profile::parse(&text, "stiff.toml").unwrap();
}

#[test]
fn a_missing_key_names_its_table_not_the_previous_one() {
    let text = with(
        "rate_hz = 200            # goal positions streamed to the servos\n",
        "",
    );
    let e = error(&text);
    assert_eq!(
        e,
        format!(
            "bad.toml:{}: [control] is missing key 'rate_hz'",
            line_of(&text, "[control]")
        )
    );
}

#[test]
fn a_hardware_profile_keeps_the_bus_registers_and_the_watchdog_in_range() {
    let bench = |from: &str, to: &str| {
        assert!(BENCH.contains(from), "fixture: {from}");
        let text = BENCH.replacen(from, to, 1);
        Profile::parse(&text, "b.toml").unwrap_err().to_string()
    };
    // The Bus Watchdog is fed once a tick: at 2 Hz a 100 ms watchdog trips every tick.
    let e = bench("rate_hz = 200\n", "rate_hz = 2\n");
    assert!(e.starts_with("b.toml:2: key 'rig.watchdog_ms': "), "{e}");
    assert!(
        e.contains("100 ms is less than 3 control ticks (500 ms each at control.rate_hz = 2 Hz)")
            && e.contains("at least 1500 ms"),
        "{e}"
    );
    let e = bench("rate_hz = 200\n", "rate_hz = 1\n");
    assert!(e.contains("raise control.rate_hz"), "{e}");
    assert!(bench("baud = 1000000\n", "baud = 12345\n").contains("key 'rig.baud': 12345 baud"));
    assert!(bench("baud = 1000000\n", "timeout_ms = 0\n").contains("key 'rig.timeout_ms': 0 ms"));
    assert!(
        bench("baud = 1000000\n", "watchdog_ms = 5000\n")
            .contains("key 'rig.watchdog_ms': 5000 ms is outside 20..=2540 ms")
    );
    assert!(
        bench(
            "direction = 1\n",
            "direction = 1\nprofile_velocity = 40000\n"
        )
        .contains("key 'joints.0.profile_velocity': 40000 is outside 0..=32767")
    );
    let e = bench("kind = \"none\"", "kind = \"i2c\"\ni2c_address = 0x42");
    assert!(
        e.contains("key 'imu.i2c_address'") && e.contains("0x42"),
        "{e}"
    );
    // A 100 ms watchdog is 20 ticks at 200 Hz: fine.
    Profile::parse(BENCH, "b.toml").unwrap();
}

#[test]
fn a_recordings_profile_is_held_to_the_same_bounds() {
    let origin = "recordings/x.mcap (profile 'sim')";
    let text = with("modes = 2", "modes = 1000000000");
    let e = Profile::parse(&text, origin).unwrap_err().to_string();
    assert!(
        e.starts_with(&format!(
            "{origin}:{}: key 'analysis.modes'",
            line_of(&text, "modes =")
        )),
        "{e}"
    );
    let huge = format!("{BUILTIN_SIM}\n#{}", "x".repeat(2 << 20));
    let e = Profile::parse(&huge, origin).unwrap_err().to_string();
    assert_eq!(
        e,
        format!("{origin}:1: larger than 1 MiB (is it the right file?)")
    );
}

#[test]
fn a_device_or_binary_file_is_refused_at_once() {
    let e = Profile::load(std::path::Path::new("/dev/zero")).unwrap_err();
    assert_eq!(
        format!("{:#}", anyhow::Error::from(e)),
        "cannot read profile /dev/zero: not a regular file (a device)"
    );
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("nul.toml");
    std::fs::write(&path, b"name = \"x\0\"\n").unwrap();
    let e = format!(
        "{:#}",
        anyhow::Error::from(Profile::load(&path).unwrap_err())
    );
    assert!(
        e.ends_with("a binary file, not text (a NUL byte at offset 9)"),
        "{e}"
    );
}

mod fuzz {
    use super::*;
    use crate::rig::sim::SimRig;
    use crate::rig::{Pace, Rig};
    use proptest::prelude::*;

    fn shipped() -> Vec<(String, String)> {
        let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/profiles");
        let mut files: Vec<_> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p.extension().is_some_and(|e| e == "toml"))
            .map(|p| {
                (
                    p.display().to_string(),
                    std::fs::read_to_string(&p).unwrap(),
                )
            })
            .collect();
        files.sort();
        files
    }

    /// A value to put on a line: numbers from tiny to absurd, strings, arrays, tables.
    fn value() -> impl Strategy<Value = String> {
        prop_oneof![
            any::<f64>().prop_map(|v| format!("{v:?}")),
            prop::sample::select(vec![
                "0",
                "-1",
                "1e300",
                "-1e300",
                "1e-300",
                "nan",
                "inf",
                "-inf",
                "1000000000",
                "9223372036854775807",
                "2",
                "1e9",
                "\"\"",
                "[]",
                "[1, 2, 3]",
                "[[1], []]",
                "{}",
                "true",
                "\"\\u001b[2J\"",
                "'''x'''",
            ])
            .prop_map(str::to_string),
            (0.0..5000.0f64).prop_map(|v| format!("{v}")),
            "[0-9a-z\"\\[\\], .=#-]{0,20}",
        ]
    }

    /// An error names the origin and a line of the file, and shows no control character.
    fn well_formed(e: &ProfileError, origin: &str, text: &str) -> Result<(), TestCaseError> {
        let shown = e.to_string();
        let ProfileError::Invalid(t) = e else {
            return Err(TestCaseError::fail(format!("not a file error: {shown}")));
        };
        prop_assert!(t.line >= 1 && t.line <= text.lines().count() + 1, "{shown}");
        prop_assert!(
            shown.starts_with(&format!("{origin}:{}: ", t.line)),
            "{shown}"
        );
        prop_assert!(!shown.chars().any(char::is_control), "{shown:?}");
        prop_assert!(shown.chars().count() < 600, "{shown}");
        Ok(())
    }

    /// A profile that loads gives a simulated arm that stays physical through a full-speed step
    /// and its residual.
    fn simulates(p: &Profile) -> Result<(), TestCaseError> {
        let Some(mut rig) = SimRig::new(p, Pace::AsFastAsPossible) else {
            return Ok(());
        };
        let goal: Vec<f64> = p.joints.iter().map(|j| j.max_deg.to_radians()).collect();
        rig.command(&goal).unwrap();
        let mut out = Vec::new();
        rig.advance(1.0, &mut out)
            .map_err(|e| TestCaseError::fail(format!("{e}")))?;
        prop_assert!(out.iter().all(|s| s.accel.iter().all(|a| a.is_finite())));
        Ok(())
    }

    proptest! {
        #![proptest_config(crate::testing::proptest_cases(200))]

        #[test]
        fn any_text_is_refused_cleanly(text in "(?s).{0,300}") {
            if let Err(e) = Profile::parse(&text, "any.toml") {
                well_formed(&e, "any.toml", &text)?;
            }
        }

        /// One line of a shipped profile set to anything, or dropped.
        #[test]
        fn a_mutated_shipped_profile_loads_or_says_where(
            file in any::<prop::sample::Index>(),
            line in any::<prop::sample::Index>(),
            new in value(),
            drop in prop::bool::weighted(0.1),
        ) {
            let files = shipped();
            let (origin, text) = &files[file.index(files.len())];
            let lines: Vec<&str> = text.lines().collect();
            let n = line.index(lines.len());
            let mut edited: Vec<String> = lines.iter().map(|l| l.to_string()).collect();
            if drop {
                edited.remove(n);
            } else if let Some((key, _)) = lines[n].split_once('=') {
                edited[n] = format!("{key}= {new}");
            } else {
                edited[n] = format!("{} {new}", lines[n]);
            }
            let edited = edited.join("\n") + "\n";
            match Profile::parse(&edited, origin) {
                Err(e) => well_formed(&e, origin, &edited)?,
                Ok(p) => simulates(&p)?,
            }
        }
    }

    proptest! {
        #![proptest_config(crate::testing::proptest_cases(48))]

        /// Any arm the bounds let through integrates without blowing up, even a full-speed step
        /// to the far limit; the springs and the step are drawn from the bounds' edge (sag at
        /// its limit, the least step rate allowed) to well inside.
        #[test]
        fn an_accepted_arm_stays_physical(
            lengths in prop::array::uniform2(-2.0..0.7f64),
            masses in prop::array::uniform2(-2.5..1.5f64),
            tip in -3.0..1.5f64,
            damping in prop::array::uniform2(-4.0..1.0f64),
            gain in prop::array::uniform2(0.0..2.5f64),
            slower in prop_oneof![Just(0.0), 0.0..1.5f64],
            stiffer in prop::array::uniform2(prop_oneof![Just(0.0), 0.0..3.0f64]),
            faster in prop_oneof![Just(0.0), 0.0..1.0f64],
        ) {
            let mut p = Profile::resolve(None).unwrap();
            let sim = p.sim.as_mut().unwrap();
            let exp = |e: [f64; 2]| e.map(|x| 10f64.powf(x));
            sim.link_lengths_m = exp(lengths);
            sim.link_masses_kg = exp(masses);
            sim.tip_mass_kg = 10f64.powf(tip);
            sim.damping_nms_per_rad = exp(damping);
            sim.servo_gain_per_s = exp(gain);
            // The stiffness that sags exactly 30°, times 10^stiffer.
            let sag = sim.arm().worst_sag_rad();
            for i in 0..2 {
                sim.stiffness_nm_per_rad[i] *=
                    sag[i] / std::f64::consts::FRAC_PI_6 * 10f64.powf(stiffer[i]) * (1.0 + 1e-12);
            }
            // The servo speed that winds a link 45° in a step or by spinning, over 10^slower.
            let arm = sim.arm();
            let mut per_unit: f64 = 0.0;
            for q1 in [-10.0, 0.0, 100.0f64] {
                for q2 in [-10.0, 0.0, 100.0f64] {
                    let wind = arm.step_wind_rad([q1.to_radians(), q2.to_radians()], [1.0, 1.0]);
                    per_unit = per_unit.max(wind.map_or(f64::INFINITY, |w| w[0].max(w[1])));
                }
            }
            let limit = std::f64::consts::FRAC_PI_4;
            let fastest_step = (limit / per_unit)
                .min((limit / arm.centrifugal_wind_rad(1.0)).sqrt())
                .to_degrees()
                * (1.0 - 1e-9);
            sim.servo_speed_dps = [fastest_step * 10f64.powf(-slower); 2];
            let fastest = sim.arm().fastest_rates();
            let needed = (20.0 * fastest.mode_hz)
                .max(2.0 * fastest.damper_per_s)
                .max(2.0 * sim.servo_gain_per_s[0].max(sim.servo_gain_per_s[1]));
            sim.min_step_hz = needed.max(100.0) * 10f64.powf(faster);
            match p.validate() {
                Ok(()) => simulates(&p)?,
                // Only the bounds of a single key may refuse it.
                Err((_, key, message)) => prop_assert!(
                    message.contains(" is outside "),
                    "{key}: {message}"
                ),
            }
        }
    }
}

#[test]
fn every_shipped_profile_is_compiled_in_and_loads() {
    for (name, text) in BUILTIN {
        let on_disk = std::fs::read_to_string(format!(
            "{}/profiles/{name}.toml",
            env!("CARGO_MANIFEST_DIR")
        ))
        .unwrap();
        assert_eq!(text, on_disk, "{name}");
        let p = Profile::parse(text, name).unwrap();
        assert_eq!(p.name, name);
    }
    assert!(matches!(locate("bench.toml"), Some(Location::File(_))));
    assert!(matches!(locate("a/b"), Some(Location::File(_))));
}

#[test]
fn a_joint_count_the_defaults_cannot_serve_is_told_first() {
    let one_joint = BENCH.replacen(
        "[[joints]]\nname = \"elbow\"\nid = 2\nmodel = \"XH430-W350\"\nzero_raw = 2048\ndirection = 1\nmin_deg = 0.0\nmax_deg = 90.0\n",
        "",
        1,
    );
    assert_ne!(one_joint, BENCH);
    let e = Profile::parse(&one_joint, "one.toml")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains(
            "the default survey grid is the paper's 4 × 4 over 2 joints, the profile lists 1"
        ),
        "{e}"
    );
    let given = one_joint + "[survey]\ngrid_deg = [[0.0, 45.0, 90.0]]\napproach_deg = 20.0\n";
    assert_eq!(Profile::parse(&given, "one.toml").unwrap().joints.len(), 1);
}

#[test]
fn a_joints_full_speed_is_its_own_else_the_simulated_servos_and_never_above_its_profile_velocity() {
    let sim = Profile::resolve(Some("sim")).unwrap();
    assert_eq!(sim.joint_speed_dps(0), 200.0);
    let slower = with(
        "servo_speed_dps = [200.0, 200.0]",
        "servo_speed_dps = [150.0, 120.0]",
    );
    let p = Profile::parse(&slower, "s.toml").unwrap();
    assert_eq!((p.joint_speed_dps(0), p.joint_speed_dps(1)), (150.0, 120.0));
    let own = with("name = \"elbow\"", "name = \"elbow\"\nspeed_dps = 90.0");
    assert_eq!(
        Profile::parse(&own, "s.toml").unwrap().joint_speed_dps(1),
        90.0
    );
    // Profile Velocity 50 is 50 × 0.229 rpm = 68.7 °/s.
    let capped = with(
        "name = \"elbow\"",
        "name = \"elbow\"\nprofile_velocity = 50",
    );
    let p = Profile::parse(&capped, "s.toml").unwrap();
    assert!(
        (p.joint_speed_dps(1) - 68.7).abs() < 1e-9,
        "{}",
        p.joint_speed_dps(1)
    );
    // A hardware profile without [sim] or its own: the X-series default.
    let mut bench = Profile::resolve(Some("bench")).unwrap();
    bench.joints[0].speed_dps = None;
    assert_eq!(
        bench.joint_speed_dps(0),
        crate::profile::DEFAULT_JOINT_SPEED_DPS
    );
}

#[test]
fn the_shaping_type_is_a_shaper_or_auto() {
    let shipped = "type = \"zvd\"";
    let p = Profile::parse(&with(shipped, "type = \"auto\""), "s.toml").unwrap();
    assert_eq!(p.shaping.kind, crate::schedule::ShaperType::Auto);
    let e = error(&with(shipped, "type = \"fast\""));
    assert!(
        e.contains("shaping.type") || e.contains("zv, zvd, ei, mzv or auto"),
        "{e}"
    );
}
