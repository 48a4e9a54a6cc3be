//! The hardware path end to end: `quell emulate` serves a virtual Dynamixel bus on a pty, and
//! `quell --profile bench --port <link>` drives it like the real robot.
//!
//! The tests run one at a time (a shared lock): they measure real-time behaviour on shared
//! machines. Every command has a timeout, and the emulator is stopped by a guard.
#![allow(clippy::unwrap_used, clippy::indexing_slicing)] // a test that panics fails, as it should

mod hardware_support;

use std::time::{Duration, Instant};

use assert_cmd::Command;
use hardware_support::*;
use serde_json::Value;

#[test]
fn the_emulator_stops_on_sigterm_and_removes_its_link() {
    let _serial = lock();
    let mut emu = Emulator::start(&[]);
    let link = emu.path("bus");
    let _ = quell::sys::signal(emu.child.id(), libc::SIGTERM);
    let deadline = Instant::now() + Duration::from_secs(3);
    let status = loop {
        if let Some(status) = emu.child.try_wait().unwrap() {
            break status;
        }
        assert!(Instant::now() < deadline, "the emulator ignored SIGTERM");
        std::thread::sleep(Duration::from_millis(10));
    };
    assert!(status.success(), "{status}");
    assert!(
        std::fs::symlink_metadata(&link).is_err(),
        "the link is left behind"
    );
}

#[test]
fn start_up_pings_checks_models_configures_and_arms_the_watchdog() {
    let _serial = lock();
    let emu = Emulator::start(&[]);
    let out = emu
        .quell(
            "bench",
            &["move", "--to", "10,10", "--window", "0.3", "--json"],
        )
        .assert()
        .success();
    let report: Value = serde_json::from_slice(&out.get_output().stdout).unwrap();
    assert!(
        report["rig"].as_str().unwrap().contains(&emu.link()),
        "{report}"
    );
    // A pty is no USB adapter: no latency_timer to warn about.
    assert!(
        !stderr_of(&out).contains("latency_timer"),
        "{}",
        stderr_of(&out)
    );
    assert!(
        report["residual"].is_null(),
        "no IMU, no analysis: {report}"
    );
    let writes = emu.events("write");
    for id in [1, 2] {
        let wrote = |address: i64, value: i64| {
            writes
                .iter()
                .any(|w| w["id"] == id && w["address"] == address && w["value"] == value)
        };
        assert!(wrote(11, 3), "servo {id}: operating mode position");
        assert!(wrote(9, 0), "servo {id}: return delay 0");
        assert!(wrote(64, 1), "servo {id}: torque on");
        assert!(wrote(98, 5), "servo {id}: watchdog armed at 100 ms");
    }
    // Torque on comes after the configuration, the watchdog after torque.
    let order: Vec<i64> = writes
        .iter()
        .filter(|w| w["id"] == 1)
        .map(|w| w["address"].as_i64().unwrap())
        .collect();
    let pos = |a: i64| order.iter().position(|&x| x == a).unwrap();
    assert!(pos(11) < order.iter().rposition(|&x| x == 64).unwrap());
    assert!(emu.events("watchdog_trip").is_empty());
    // The move arrived: the last goals are 10° = 114 counts past zero.
    let last = *goal_stream(&emu).last().unwrap();
    assert_eq!((last.1, last.2), (2048 + 114, 2048 + 114));
}

/// A shaped step is streamed as a ramp at the joints' full speed (200 °/s on the bench: 1° a
/// tick) through the shaper: ZV's first half of the travel, a rest at half way, the second
/// half a half period (0.25 s at 2 Hz) after the first, never faster than the servo goes.
#[test]
fn a_zv_move_streams_a_full_speed_ramp_through_the_zv_shaper() {
    let _serial = lock();
    let emu = Emulator::start(&[]);
    emu.quell(
        "bench",
        &[
            "move",
            "--to",
            "20,10",
            "--freq",
            "2",
            "--damping",
            "0",
            "--window",
            "0.3",
        ],
    )
    .assert()
    .success();
    let stream = goal_stream(&emu);
    let (zero, full) = ((2048, 2048), (2048 + 228, 2048 + 114));
    let half = (2048 + 114, 2048 + 57);
    let counts_per_deg = 4096.0 / 360.0;
    let fastest = stream
        .windows(2)
        .map(|w| (w[1].1 - w[0].1).abs().max((w[1].2 - w[0].2).abs()))
        .max()
        .unwrap();
    assert!(
        (fastest as f64) <= (200.0 * TICK_S * counts_per_deg).ceil(),
        "{fastest} counts in a tick: {stream:?}"
    );
    for g in [zero, half, full] {
        assert!(stream.iter().any(|s| (s.1, s.2) == g), "{g:?}: {stream:?}");
    }
    let leaves = |g: (i64, i64)| {
        let at = stream.iter().position(|s| (s.1, s.2) == g).unwrap();
        stream[at..].iter().find(|s| (s.1, s.2) != g).unwrap().0
    };
    let delay = leaves(half) - leaves(zero);
    println!("ZV on a ramp: half the travel, the rest {delay:.4} s later");
    assert!(
        (delay - 0.25).abs() <= 2.0 * TICK_S,
        "second half {delay} s after the first"
    );
    assert_eq!(stream.last().map(|s| (s.1, s.2)), Some(full));
}

#[test]
fn a_target_outside_the_limits_is_refused_with_nothing_sent() {
    let _serial = lock();
    let emu = Emulator::start(&[]);
    let out = emu
        .quell("bench", &["move", "--to", "120,0"])
        .assert()
        .code(2);
    let stderr = stderr_of(&out);
    assert!(stderr.contains("outside its limits"), "{stderr}");
    assert!(goal_stream(&emu).is_empty(), "no goal may be sent");
    assert!(
        emu.log().is_empty(),
        "refused before the servos are touched"
    );
}

/// A fault injected 1.5 s into the emulator's life, mid-move: exit 1 within 2 s of it, an
/// error naming the servo.
fn fault_mid_move(fault: &str, needle: &str) {
    let _serial = lock();
    let at = 1.5;
    let emu = Emulator::start(&["--fault", &format!("{fault}@{at}")]);
    let out = emu
        .quell("bench", &["move", "--to", "10,10", "--window", "6"])
        .assert()
        .code(1);
    let after_fault = emu.started.elapsed().as_secs_f64() - at;
    let stderr = stderr_of(&out);
    println!("{fault}: {stderr}");
    let error = stderr
        .lines()
        .find(|l| l.starts_with("error: "))
        .unwrap_or_else(|| panic!("no error line in {stderr}"));
    assert!(error.contains(needle), "expected '{needle}' in {stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert!(
        after_fault < 2.0,
        "{fault}: took {after_fault:.2} s after the fault"
    );
}

#[test]
fn a_silent_servo_stops_the_move_naming_it() {
    fault_mid_move(
        "silent:2",
        "servo 2 (elbow): no response (timed out after 34 ms)",
    );
}

#[test]
fn a_corrupt_status_packet_stops_the_move_naming_the_servo() {
    fault_mid_move(
        "crc:1",
        "servo 1 (shoulder): corrupt status packet (CRC mismatch",
    );
}

#[test]
fn one_garbled_status_packet_is_asked_for_again_and_the_move_goes_on() {
    let _serial = lock();
    let emu = Emulator::start(&["--fault", "glitch:2@1.0"]);
    let out = emu
        .quell(
            "bench",
            &["move", "--to", "30,20", "--window", "3", "--json"],
        )
        .assert()
        .success();
    let report: Value = serde_json::from_slice(&out.get_output().stdout).unwrap();
    let retries = report["control"]["bus_retries"].as_u64().unwrap();
    assert!(retries >= 1, "{}", report["control"]);
    // The glitch came while goals streamed, and they streamed on after it.
    let glitch_t = emu.events("fault")[0]["t"].as_f64().unwrap();
    let goals = goal_stream(&emu);
    assert!(goals.iter().any(|g| g.0 > glitch_t + 0.5), "{goals:?}");
}

#[test]
fn a_hardware_error_is_read_and_decoded() {
    fault_mid_move(
        "hwerror:2",
        "servo 2 (elbow): hardware error: overload (status 0x20)",
    );
}

#[test]
fn a_vanished_port_stops_the_move() {
    let _serial = lock();
    let mut emu = Emulator::start(&[]);
    let child = emu.long_move_in_background();
    std::thread::sleep(Duration::from_millis(1500));
    let _ = emu.child.kill(); // the adapter is unplugged
    let gone = Instant::now();
    let out = wait_with_timeout(child, Duration::from_secs(5));
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(gone.elapsed() < Duration::from_secs(2), "{stderr}");
    println!("vanished port: {stderr}");
    // Killed between packets, the port fails; killed mid-read, the answer times out first.
    assert!(
        stderr.contains("error: serial port") || stderr.contains("no response"),
        "{stderr}"
    );
    assert!(!stderr.contains("panicked"), "{stderr}");
}

#[test]
fn a_fault_at_start_up_is_named_too() {
    let _serial = lock();
    let emu = Emulator::start(&["--fault", "hwerror:1"]);
    let out = emu
        .quell("bench", &["move", "--to", "10,10"])
        .assert()
        .code(1);
    let stderr = stderr_of(&out);
    assert!(
        stderr.contains("servo 1 (shoulder): hardware error"),
        "{stderr}"
    );
    assert!(goal_stream(&emu).is_empty());
}

#[test]
fn a_wrong_model_is_named_with_both_models() {
    let _serial = lock();
    let emu = Emulator::start(&[]);
    let profile = bench_with(
        &emu,
        "wrong.toml",
        "model = \"XH430-W350\"",
        "model = \"XM430-W350\"",
        0,
    );
    let out = emu
        .quell(&profile, &["move", "--to", "10,10"])
        .assert()
        .code(1);
    let stderr = stderr_of(&out);
    assert!(
        stderr.contains("servo 2 (elbow): wrong model: the bus has XH430-W350 (1000), the profile says XM430-W350 (1020)"),
        "{stderr}"
    );
    assert!(goal_stream(&emu).is_empty());
}

#[test]
fn a_missing_id_is_named() {
    let _serial = lock();
    let emu = Emulator::start(&[]);
    let profile = bench_with(&emu, "missing.toml", "id = 2", "id = 3", 0);
    let out = emu
        .quell(&profile, &["move", "--to", "10,10"])
        .assert()
        .code(1);
    let stderr = stderr_of(&out);
    assert!(
        stderr.contains("servo 3 (elbow): missing: no answer to ping"),
        "{stderr}"
    );
}

#[test]
fn a_missing_port_says_which() {
    let _serial = lock();
    let out = Command::new(QUELL)
        .args([
            "--profile",
            "bench",
            "--port",
            "/nonexistent/ttyUSB9",
            "move",
            "--to",
            "10,10",
        ])
        .timeout(Duration::from_secs(10))
        .assert()
        .code(1);
    let stderr = stderr_of(&out);
    assert!(
        stderr.contains("/nonexistent/ttyUSB9: no such device"),
        "{stderr}"
    );
}

#[test]
fn the_control_stats_are_in_the_json() {
    let _serial = lock();
    let emu = Emulator::start(&[]);
    let out = emu
        .quell(
            "bench",
            &["move", "--to", "30,20", "--window", "1", "--json"],
        )
        .assert()
        .success();
    let report: Value = serde_json::from_slice(&out.get_output().stdout).unwrap();
    let c = &report["control"];
    let (rate, p50, p99) = (
        c["rate_hz"].as_f64().unwrap(),
        c["jitter_p50_ms"].as_f64().unwrap(),
        c["jitter_p99_ms"].as_f64().unwrap(),
    );
    println!("control on the virtual bus: {rate:.1} Hz, jitter p50 {p50:.3} ms, p99 {p99:.3} ms");
    // Shared machines: only sanity, not the 1 ms target.
    assert!((150.0..=201.0).contains(&rate), "{c}");
    assert!(0.0 <= p50 && p50 <= p99 && p99 < 1000.0, "{c}");
    assert!(c["bus_retries"].as_u64().is_some(), "{c}");
    assert!(report.get("sim_speed_x").is_none(), "{report}");
}

#[test]
fn the_simulator_reports_no_control_stats() {
    let out = Command::new(QUELL)
        .args(["move", "--to", "10,10", "--window", "1", "--json"])
        .timeout(Duration::from_secs(60))
        .assert()
        .success();
    let report: Value = serde_json::from_slice(&out.get_output().stdout).unwrap();
    assert!(report.get("control").is_none(), "{report}");
    assert!(report["residual"].is_object(), "{report}");
}

#[test]
fn sigterm_stops_streaming_and_holds() {
    let _serial = lock();
    let emu = Emulator::start(&[]);
    let child = emu.long_move_in_background();
    std::thread::sleep(Duration::from_millis(1500));
    let _ = quell::sys::signal(child.id(), libc::SIGTERM);
    let out = wait_with_timeout(child, Duration::from_secs(5));
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("stopped by SIGTERM: holding"), "{stderr}");
    // Hold: the watchdog is disarmed, torque stays on.
    let writes = emu.events("write");
    let last = writes.last().unwrap();
    assert_eq!(
        (last["address"].as_i64(), last["value"].as_i64()),
        (Some(98), Some(0))
    );
    assert!(!writes.iter().rev().take(2).any(|w| w["address"] == 64));
}

#[test]
fn release_on_exit_switches_torque_off() {
    let _serial = lock();
    let emu = Emulator::start(&[]);
    let profile = bench_with(
        &emu,
        "release.toml",
        "baud = 1000000",
        "baud = 1000000\non_exit = \"release\"",
        0,
    );
    emu.quell(&profile, &["move", "--to", "5,5", "--window", "0.2"])
        .assert()
        .success();
    let writes = emu.events("write");
    for id in [1, 2] {
        let last = writes.iter().rev().find(|w| w["id"] == id).unwrap();
        assert_eq!(
            (last["address"].as_i64(), last["value"].as_i64()),
            (Some(64), Some(0))
        );
    }
}

#[test]
fn streaming_resumes_after_a_pause_that_tripped_the_watchdog() {
    use quell::rig::Rig;
    let _serial = lock();
    let emu = Emulator::start(&[]);
    let profile = quell::profile::Profile::resolve(Some("bench")).unwrap();
    let mut rig = quell::rig::hardware::HardwareRig::open(&profile, Some(&emu.link())).unwrap();
    let mut samples = Vec::new();
    rig.advance(rig.now() + 0.1, &mut samples).unwrap();
    // Longer than the 100 ms watchdog: the emulated servos stop and lock their goals.
    std::thread::sleep(Duration::from_millis(300));
    let deadline = Instant::now() + Duration::from_secs(2);
    while emu.events("watchdog_trip").len() < 2 {
        assert!(Instant::now() < deadline, "the watchdog did not trip");
        std::thread::sleep(Duration::from_millis(10));
    }
    let goal = [5f64.to_radians(), 5f64.to_radians()];
    rig.command(&goal).unwrap();
    rig.advance(rig.now() + 0.5, &mut samples).unwrap();
    let last = samples.last().unwrap();
    for (q, g) in last.joints.iter().zip(&goal) {
        assert!((q - g).abs() < 0.2f64.to_radians(), "{:?}", last.joints);
    }
    let stats = rig.control_stats().unwrap();
    assert!(stats.rate_hz > 0.0, "{stats:?}");
}

#[test]
fn a_survey_without_an_imu_is_refused() {
    let _serial = lock();
    let emu = Emulator::start(&[]);
    let out = emu
        .quell("bench", &["survey", "--grid", "10,20;10,20"])
        .assert()
        .code(2);
    let stderr = String::from_utf8_lossy(&out.get_output().stderr).to_string();
    assert!(stderr.contains("no IMU"), "{stderr}");
}

#[test]
fn a_raw_step_on_the_coupled_simulator_shows_the_sim_arms_modes() {
    let _serial = lock();
    let emu = Emulator::coupled(&[]);
    let profile = emu.bench_sim(|t| t).to_string_lossy().into_owned();
    let started = Instant::now();
    let out = emu
        .quell(&profile, &["move", "--to", "30,30", "--json"])
        .assert()
        .success();
    let took = started.elapsed().as_secs_f64();
    let report: Value = serde_json::from_slice(&out.get_output().stdout).unwrap();
    let oracle = Command::new(QUELL)
        .args(["sim", "modes", "--at", "30,30", "--json"])
        .timeout(Duration::from_secs(30))
        .assert()
        .success();
    let oracle: Value = serde_json::from_slice(&oracle.get_output().stdout).unwrap();
    let freqs = |modes: &Value| -> Vec<f64> {
        modes
            .as_array()
            .unwrap()
            .iter()
            .map(|m| m["freq_hz"].as_f64().unwrap())
            .collect()
    };
    let (found, expected) = (freqs(&report["residual"]["modes"]), freqs(&oracle["modes"]));
    let p2p = report["residual"]["imu_p2p_mps2"].as_f64().unwrap();
    let c = &report["control"];
    println!(
        "coupled sim over the ptys: modes {found:.3?} Hz (sim oracle {expected:.3?}), IMU p2p \
         {p2p:.1} m/s², control {:.1} Hz, jitter p50 {:.3} ms, p99 {:.3} ms, move took {took:.1} s",
        c["rate_hz"].as_f64().unwrap(),
        c["jitter_p50_ms"].as_f64().unwrap(),
        c["jitter_p99_ms"].as_f64().unwrap(),
    );
    for f in &expected {
        assert!(
            found.iter().any(|g| (g - f).abs() <= 0.05 * f),
            "no mode near {f:.3} Hz in {found:?}: {report}"
        );
    }
    // A raw 30° step on both joints leaves several g of residual at the tip.
    assert!(p2p > 20.0, "{report}");
    assert!(
        (150.0..=201.0).contains(&c["rate_hz"].as_f64().unwrap()),
        "{c}"
    );
    assert!(c["jitter_p99_ms"].as_f64().unwrap() < 1000.0, "{c}");
    // No trip while the goals streamed. After the last goal the move's window is analysed
    // before quell disarms the watchdog on exit, and in a debug build under CI that can take
    // longer than the 100 ms watchdog: the trip then is the watchdog doing its job (the servos
    // hold; the next tick clears and re-arms it, see `HardwareRig::tick`), as the bus log of
    // a failed run showed (last goal at 5.92 s, trip at 6.02 s, disarmed at 6.04 s).
    let last_goal = goal_stream(&emu)
        .last()
        .map_or(f64::INFINITY, |&(t, _, _)| t);
    let trips: Vec<Value> = emu
        .events("watchdog_trip")
        .into_iter()
        .filter(|e| e["t"].as_f64().unwrap() <= last_goal)
        .collect();
    assert!(
        trips.is_empty(),
        "watchdog tripped while streaming: {trips:?}; last events: {:?}; {c}",
        {
            let log = emu.log();
            log[log.len().saturating_sub(12)..].to_vec()
        }
    );
    assert!(took < 15.0, "the move took {took:.1} s");
}

#[test]
fn the_imu_port_can_be_given_on_the_command_line() {
    let _serial = lock();
    let emu = Emulator::coupled(&[]);
    let imu = emu.path("imu").to_string_lossy().into_owned();
    // The profile's bridge is elsewhere (another machine's port): --imu-port names this one.
    let profile = emu.bench_sim(|t| t.replace(&format!("{imu:?}"), "\"/nonexistent/imu\""));
    let profile = profile.to_string_lossy().into_owned();
    let out = emu
        .quell(&profile, &["move", "--to", "10,10", "--window", "1"])
        .assert()
        .failure();
    let stderr = String::from_utf8_lossy(&out.get_output().stderr).to_string();
    assert!(stderr.contains("/nonexistent/imu"), "{stderr}");
    let out = emu
        .quell(
            &profile,
            &[
                "--imu-port",
                &imu,
                "move",
                "--to",
                "10,10",
                "--window",
                "1",
                "--json",
            ],
        )
        .assert()
        .success();
    let report: Value = serde_json::from_slice(&out.get_output().stdout).unwrap();
    assert!(
        report["imu"]["received"].as_u64().unwrap() > 100,
        "{report}"
    );
    // On a rig without a serial bridge it is refused, naming the profile.
    let out = Command::new(QUELL)
        .args(["--imu-port", &imu, "move", "--to", "10,10"])
        .timeout(Duration::from_secs(30))
        .assert()
        .code(2);
    let stderr = String::from_utf8_lossy(&out.get_output().stderr).to_string();
    assert!(
        stderr.contains("--imu-port") && stderr.contains("'sim'"),
        "{stderr}"
    );
}
