//! The hardware path is safe at start-up and owns its ports (issue 11): a joint standing
//! outside its limits, two processes on one bus, a bus that echoes, a watchdog shorter than the
//! control period, an IMU bridge that is silent or sends garbage. Each runs `quell` against
//! `quell emulate` on a pty and checks the exit status, the message and, in the emulator's
//! log, what reached the servos.
#![allow(clippy::unwrap_used, clippy::indexing_slicing)] // a test that panics fails, as it should
#![cfg(unix)]

mod hardware_support;

use std::fs::File;
use std::io::Write;
use std::process::Stdio;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use hardware_support::*;
use serde_json::Value;

/// Raw Goal Position limits of the bench profile's joints (0°..90°, zero at 2048).
const BENCH_RAW: std::ops::RangeInclusive<i64> = 2048..=3072;

fn fixture(name: &str) -> String {
    format!(
        "{}/tests/fixtures/hardware/{name}",
        env!("CARGO_MANIFEST_DIR")
    )
}

/// The bench servos with a patient status timeout and watchdog (a loaded machine answers late).
fn patient() -> String {
    fixture("bench-patient.toml")
}

/// Every goal quell sent, (servo id, raw): single writes to Goal Position (116), accepted or
/// refused by the servo, and every Sync Write of it.
fn every_goal(emu: &Emulator) -> Vec<(i64, i64)> {
    let mut goals = Vec::new();
    for v in emu.log() {
        if v["address"] != 116 {
            continue;
        }
        match v["event"].as_str() {
            Some("write" | "write_refused") => goals.push((
                v["id"].as_i64().unwrap(),
                // Logged unsigned; Goal Position is signed.
                i64::from(v["value"].as_i64().unwrap() as u32 as i32),
            )),
            Some("sync_write") => {
                for (id, raw) in v["goals"].as_object().unwrap() {
                    goals.push((id.parse().unwrap(), raw.as_i64().unwrap()));
                }
            }
            _ => {}
        }
    }
    goals
}

fn torque_on_writes(emu: &Emulator) -> Vec<Value> {
    let mut sent = emu.events("write");
    sent.extend(emu.events("write_refused"));
    sent.into_iter()
        .filter(|w| w["address"] == 64 && w["value"] == 1)
        .collect()
}

fn error_line(stderr: &str) -> &str {
    stderr
        .lines()
        .find(|l| l.starts_with("error: "))
        .unwrap_or_else(|| panic!("no error line in {stderr}"))
}

#[test]
fn a_servo_outside_its_limits_is_refused_with_torque_off_and_nothing_sent() {
    let _serial = lock();
    // Raw 1820 is -20° on a joint limited to 0°..90°, as an arm left bent by hand.
    let emu = Emulator::start(&["--present", "1:1820"]);
    let out = emu
        .quell(&patient(), &["move", "--to", "10,10"])
        .assert()
        .code(1);
    let stderr = stderr_of(&out);
    println!("outside the limits: {stderr}");
    let error = error_line(&stderr);
    for needle in [
        "servo 1 (shoulder) stands at -20.0° (raw 1820), outside its limits 0.0°..90.0°",
        "torque is off",
        "by hand",
        "--recover",
    ] {
        assert!(error.contains(needle), "expected '{needle}' in {stderr}");
    }
    assert!(
        !error.contains("elbow"),
        "the elbow stands inside: {stderr}"
    );
    assert!(
        every_goal(&emu).is_empty(),
        "no goal may be sent: {:?}",
        emu.log()
    );
    assert!(
        torque_on_writes(&emu).is_empty(),
        "torque switched on unasked"
    );
}

#[test]
fn recover_brings_it_back_slowly_and_every_goal_stays_inside() {
    let _serial = lock();
    let emu = Emulator::start(&["--present", "1:1820", "--present", "2:3300"]);
    let started = Instant::now();
    let out = emu
        .quell(
            &patient(),
            &["--recover", "move", "--to", "10,10", "--window", "0.3"],
        )
        .assert()
        .success();
    let took = started.elapsed().as_secs_f64();
    let stderr = stderr_of(&out);
    println!("--recover ({took:.1} s): {stderr}");
    assert!(
        stderr.contains("servo 1 (shoulder) stands at -20.0° (raw 1820)")
            && stderr.contains("bringing it to 0.5°"),
        "{stderr}"
    );
    assert!(
        stderr.contains("servo 2 (elbow) stands at 110.0° (raw 3300)"),
        "{stderr}"
    );
    let goals = every_goal(&emu);
    assert!(!goals.is_empty());
    for &(id, raw) in &goals {
        assert!(
            BENCH_RAW.contains(&raw),
            "servo {id}: goal {raw} outside the limits"
        );
    }
    // The approach is slow: Profile Velocity 4 (about 5.5°/s) before torque goes on.
    let writes = emu.events("write");
    let first_torque = writes
        .iter()
        .position(|w| w["id"] == 1 && w["address"] == 64 && w["value"] == 1)
        .unwrap();
    let slow = writes[..first_torque]
        .iter()
        .rev()
        .find(|w| w["id"] == 1 && w["address"] == 112)
        .unwrap();
    assert_eq!(slow["value"], 4, "{slow}");
    // 20.5° at about 5.5°/s, then the move: the approach took its time.
    assert!(took > 3.0, "the approach took only {took:.1} s");
    // The move itself arrived where asked.
    let last = *goal_stream(&emu).last().unwrap();
    assert_eq!((last.1, last.2), (2048 + 114, 2048 + 114));
}

#[test]
fn a_second_process_on_the_bus_is_refused_at_once_and_the_first_completes() {
    let _serial = lock();
    let emu = Emulator::start(&[]);
    let mut first = std::process::Command::new(QUELL)
        .args(["--profile", &patient(), "--port", &emu.link()])
        .args(["move", "--to", "10,10", "--window", "3"])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Wait until the first streams goals.
    let deadline = Instant::now() + Duration::from_secs(10);
    while goal_stream(&emu).is_empty() {
        if let Ok(Some(_)) = first.try_wait() {
            let out = first.wait_with_output().unwrap();
            panic!(
                "the first move ended before it streamed: {}",
                String::from_utf8_lossy(&out.stderr)
            );
        }
        assert!(Instant::now() < deadline, "the first move never streamed");
        std::thread::sleep(Duration::from_millis(20));
    }
    let log_before = emu.log().len();
    let started = Instant::now();
    let second = emu
        .quell(&patient(), &["move", "--to", "20,20"])
        .timeout(Duration::from_secs(10))
        .assert()
        .code(1);
    let refused_in = started.elapsed().as_secs_f64();
    let stderr = stderr_of(&second);
    println!("second process ({refused_in:.2} s): {stderr}");
    let error = error_line(&stderr);
    assert!(
        error.contains(&format!(
            "servo bus {}: in use by pid {}",
            emu.link(),
            first.id()
        )),
        "{stderr}"
    );
    assert!(
        error.contains("quell"),
        "the holder's command line: {stderr}"
    );
    assert!(refused_in < 2.0, "refused only after {refused_in:.2} s");
    let out = wait_with_timeout(first, Duration::from_secs(30));
    let first_stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success(),
        "the first move failed: {first_stderr}"
    );
    // The second sent nothing: no torque write, no goal but the first's own stream (10°).
    let log = emu.log();
    assert!(
        log[log_before..].iter().all(|v| !matches!(
            v["event"].as_str(),
            Some("write" | "write_refused")
        ) || v["address"] != 64),
        "a torque write reached the servos during the first move"
    );
    assert!(
        goal_stream(&emu)
            .iter()
            .all(|&(_, a, b)| a <= 2048 + 114 && b <= 2048 + 114),
        "a goal toward 20° reached the servos"
    );
    assert!(emu.events("watchdog_trip").is_empty());
}

#[test]
fn an_echoing_bus_is_named_not_a_panic() {
    let _serial = lock();
    let emu = Emulator::start(&["--echo"]);
    let out = emu
        .quell(&patient(), &["move", "--to", "10,10"])
        .assert()
        .code(1);
    let stderr = stderr_of(&out);
    println!("echo: {stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert!(
        error_line(&stderr).contains(&format!(
            "servo bus {}: the bus echoes what quell sends (an RS-485 adapter with local echo, \
             a loopback, or a miswired half-duplex link)",
            emu.link()
        )),
        "{stderr}"
    );
    assert!(
        emu.events("write").is_empty() && emu.events("write_refused").is_empty(),
        "nothing may be written"
    );
    assert!(every_goal(&emu).is_empty());
}

#[test]
fn a_watchdog_shorter_than_three_control_periods_is_refused_before_the_bus_is_touched() {
    let _serial = lock();
    let emu = Emulator::start(&[]);
    let out = emu
        .quell(
            &fixture("watchdog-vs-rate.toml"),
            &["move", "--to", "10,10"],
        )
        .assert()
        .code(2);
    let stderr = stderr_of(&out);
    println!("watchdog vs rate: {stderr}");
    let error = error_line(&stderr);
    for needle in [
        "watchdog-vs-rate.toml:8: key 'rig.watchdog_ms': 100 ms is less than 3 control ticks",
        "control.rate_hz = 2 Hz",
        "at least 1500 ms",
    ] {
        assert!(error.contains(needle), "expected '{needle}' in {stderr}");
    }
    assert!(
        emu.log().is_empty(),
        "refused before the servos are touched"
    );
}

#[test]
fn a_watchdog_trip_while_the_arm_moves_is_a_failure() {
    use quell::rig::Rig;
    let _serial = lock();
    let emu = Emulator::start(&[]);
    let profile = quell::profile::Profile::resolve(Some("bench")).unwrap();
    let mut rig = quell::rig::hardware::HardwareRig::open(&profile, Some(&emu.link())).unwrap();
    let mut samples = Vec::new();
    rig.command(&[80f64.to_radians(), 0.0]).unwrap();
    rig.advance(rig.now() + 0.05, &mut samples).unwrap();
    // The stream stalls for longer than the 100 ms watchdog while the shoulder travels.
    std::thread::sleep(Duration::from_millis(300));
    let deadline = Instant::now() + Duration::from_secs(2);
    while emu.events("watchdog_trip").is_empty() {
        assert!(Instant::now() < deadline, "the watchdog did not trip");
        std::thread::sleep(Duration::from_millis(10));
    }
    let err = rig.advance(rig.now() + 0.1, &mut samples).unwrap_err();
    let message = err.to_string();
    println!("trip mid-motion: {message}");
    assert!(message.contains("Bus Watchdog tripped"), "{message}");
    assert!(message.contains("while the arm was moving"), "{message}");
}

/// Plays a bridge on `master` at 100 Hz until `stop`: `line(k)` is the k-th line (None: stay
/// silent from then on).
fn bridge(
    mut master: File,
    stop: Arc<AtomicBool>,
    line: impl Fn(u64) -> Option<Vec<u8>> + Send + 'static,
) -> std::thread::JoinHandle<()> {
    std::thread::spawn(move || {
        let mut k = 0;
        while !stop.load(Ordering::Relaxed) {
            if let Some(bytes) = line(k) {
                let _ = master.write_all(&bytes);
            }
            k += 1;
            std::thread::sleep(Duration::from_millis(10));
        }
    })
}

/// `quell move` on the bench servos with the IMU bridge on `imu_port`: exit 1 within a few
/// seconds, an error naming the port; returns the error line and the time taken.
fn move_with_imu(emu: &Emulator, imu_port: &str) -> (String, f64) {
    let text = std::fs::read_to_string(fixture("imu-bridge.toml")).unwrap();
    let profile = emu.path("imu-bridge.toml");
    std::fs::write(&profile, text.replace("IMU_PORT", imu_port)).unwrap();
    let started = Instant::now();
    let out = emu
        .quell(
            profile.to_str().unwrap(),
            &["move", "--to", "10,10", "--window", "1"],
        )
        .assert()
        .code(1);
    let took = started.elapsed().as_secs_f64();
    let stderr = stderr_of(&out);
    assert!(!stderr.contains("did not reach the target"), "{stderr}");
    let error = error_line(&stderr).to_string();
    assert!(
        error.contains(&format!("serial IMU bridge on {imu_port}")),
        "{stderr}"
    );
    (error, took)
}

#[test]
fn a_silent_imu_bridge_fails_the_move_within_seconds_naming_it() {
    let _serial = lock();
    let emu = Emulator::start(&[]);
    let (_master, _slave, path) = pty();
    let (error, took) = move_with_imu(&emu, &path);
    println!("silent IMU ({took:.1} s): {error}");
    assert!(error.contains("no reading within 2.5 s"), "{error}");
    assert!(error.contains("it sent nothing"), "{error}");
    assert!(took < 8.0, "took {took:.1} s");
}

#[test]
fn a_garbage_imu_bridge_fails_the_move_showing_what_it_sent() {
    let _serial = lock();
    let emu = Emulator::start(&[]);
    let (master, _slave, path) = pty();
    let stop = Arc::new(AtomicBool::new(false));
    let player = bridge(master, stop.clone(), |_| {
        Some(b"\xff\xfeACC?,1,2\r\n".to_vec())
    });
    let (error, took) = move_with_imu(&emu, &path);
    stop.store(true, Ordering::Relaxed);
    player.join().unwrap();
    println!("garbage IMU ({took:.1} s): {error}");
    assert!(error.contains("lines that are not readings"), "{error}");
    assert!(
        error.contains(r#"(the last began "\xff\xfeACC?,1,2\r")"#),
        "{error}"
    );
    assert!(took < 8.0, "took {took:.1} s");
}

#[test]
fn an_imu_bridge_that_stops_mid_session_fails_within_a_second_or_two() {
    let _serial = lock();
    let emu = Emulator::start(&[]);
    let (master, _slave, path) = pty();
    let stop = Arc::new(AtomicBool::new(false));
    // 1 g on z at 100 Hz for 1.5 s (counts at ±2 g), then nothing.
    let player = bridge(master, stop.clone(), |k| {
        (k < 150).then(|| format!("{},0,0,16384\n", 1_000_000 + k * 10_000).into_bytes())
    });
    let (error, took) = move_with_imu(&emu, &path);
    stop.store(true, Ordering::Relaxed);
    player.join().unwrap();
    println!("IMU stopped ({took:.1} s): {error}");
    assert!(error.contains("no reading for 1."), "{error}");
    assert!(error.contains("it sent nothing"), "{error}");
    assert!(took < 8.0, "took {took:.1} s");
}

#[test]
fn the_imu_port_is_opened_exclusively_too() {
    let (_master, _slave, path) = pty();
    let text = std::fs::read_to_string(fixture("imu-bridge.toml")).unwrap();
    let profile = quell::profile::Profile::parse(&text.replace("IMU_PORT", &path), "imu.toml")
        .unwrap_or_else(|e| panic!("{e}"));
    let start = Instant::now();
    let first = quell::rig::imu::open(&profile, start).unwrap();
    assert!(first.is_some());
    // A second opener (here this very process: a lock is per open file) is refused.
    let Err(e) = quell::rig::imu::open(&profile, start) else {
        panic!("the IMU port was opened twice");
    };
    let message = e.to_string();
    println!("second IMU open: {message}");
    assert!(
        message.contains(&format!("IMU serial port {path}: in use by")),
        "{message}"
    );
    drop(first);
    assert!(
        quell::rig::imu::open(&profile, start).is_ok(),
        "closing frees it"
    );
}

#[test]
fn two_or_three_sigterms_during_a_hardware_survey_keep_its_nodes_and_hold_the_arm() {
    let _serial = lock();
    // `timeout` signals quell and then its process group: two (or more) SIGTERMs 1 ms apart.
    for n in [2, 3] {
        let emu = Emulator::coupled(&[]);
        let profile = emu.bench_sim(hardware_support::patient);
        let profile = profile.to_string_lossy().into_owned();
        let map = emu.path("map.toml");
        let mut child = std::process::Command::new(QUELL)
            .args(["--profile", &profile, "--port", &emu.link()])
            .args(["survey", "--grid", "20,30,40;20", "--json", "--out"])
            .arg(&map)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let mut stderr = std::io::BufReader::new(child.stderr.take().unwrap());
        let mut seen = String::new();
        let started = Instant::now();
        while !seen.contains("survey: node 1/3") {
            let read = std::io::BufRead::read_line(&mut stderr, &mut seen).unwrap();
            assert!(read > 0, "it ended first: {seen}");
            assert!(started.elapsed() < Duration::from_secs(300), "{seen}");
        }
        for k in 0..n {
            if k > 0 {
                std::thread::sleep(Duration::from_millis(1));
            }
            let _ = quell::sys::signal(child.id(), libc::SIGTERM);
        }
        let rest = std::thread::spawn(move || {
            let mut rest = String::new();
            let _ = std::io::Read::read_to_string(&mut stderr, &mut rest);
            rest
        });
        let out = wait_with_timeout(child, Duration::from_secs(30));
        let stderr = seen + &rest.join().unwrap();
        assert_eq!(out.status.code(), Some(1), "{n} signals: {stderr}");
        assert!(
            stderr.contains("quell: another signal: still stopping in order"),
            "{n} signals: {stderr}"
        );
        assert!(
            error_line(&stderr).contains("interrupted by SIGTERM")
                && error_line(&stderr).contains("the map of the finished nodes is in"),
            "{n} signals: {stderr}"
        );
        // The finished node is in the map, the others missing.
        let map = quell::map::FrequencyMap::load(&map).expect("a whole, valid map");
        let measured = map.nodes().iter().filter(|m| m.iter().any(Option::is_some));
        assert_eq!((measured.count(), map.nodes().len()), (1, 3), "{n} signals");
        let report: Value = serde_json::from_slice(&out.stdout).unwrap();
        assert_eq!(report["complete"], false, "{n} signals");
        // The arm was held and let go in order: the watchdog never tripped, and no goal
        // after the stop went anywhere new (the last goals equal each other).
        assert!(emu.events("watchdog_trip").is_empty(), "{:?}", emu.log());
        let goals = goal_stream(&emu);
        let tail: Vec<_> = goals.iter().rev().take(3).map(|g| (g.1, g.2)).collect();
        assert!(tail.windows(2).all(|w| w[0] == w[1]), "{tail:?}");
    }
}

#[test]
fn the_slowest_limits_move_slowly_on_the_hardware_path_and_slower_ones_are_refused() {
    let _serial = lock();
    let emu = Emulator::coupled(&[]);
    let profile = emu.bench_sim(hardware_support::patient);
    let profile = profile.to_string_lossy().into_owned();
    // 1e-300 °/s ran as a full-speed step (one Sync Write 90° away): refused before the bus.
    for v in ["1e-300", "1e-5", "0.099"] {
        let out = emu
            .quell(
                &profile,
                &["move", "--to", "80,80", "--vmax", v, "--amax", v],
            )
            .assert()
            .code(2);
        let stderr = stderr_of(&out);
        assert!(
            stderr.contains("--vmax must be within 0.1–3600 °/s"),
            "{v}: {stderr}"
        );
    }
    assert!(goal_stream(&emu).is_empty(), "nothing was streamed");
    // The slowest accepted: 1° at 0.1 °/s, about 11 s; every tick's goal is within a count
    // (0.088°) of the one before.
    let out = emu
        .quell(
            &profile,
            &[
                "move", "--from", "10,10", "--to", "11,10", "--vmax", "0.1", "--amax", "0.1",
                "--window", "1", "--json",
            ],
        )
        .timeout(Duration::from_secs(120))
        .assert()
        .success();
    let report: Value = serde_json::from_slice(&out.get_output().stdout).unwrap();
    let took = report["command_end_s"].as_f64().unwrap();
    assert!((10.0..13.0).contains(&took), "{report}");
    let raw_10 = 2048 + 10 * 4096 / 360;
    let slow: Vec<i64> = goal_stream(&emu)
        .iter()
        .map(|g| g.1)
        .filter(|&raw| raw > raw_10)
        .collect();
    assert!(slow.len() > 1000, "{} goals past 10°", slow.len());
    let biggest = slow.windows(2).map(|w| (w[1] - w[0]).abs()).max().unwrap();
    assert!(biggest <= 1, "a goal jumped {biggest} counts");
}
