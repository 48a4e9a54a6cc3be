//! The serial IMU bridge end to end: a profile names a pseudo-terminal, the test plays the
//! microcontroller on its master side, `rig::imu::open` reads the slave like a real port.
#![allow(clippy::unwrap_used, clippy::indexing_slicing)] // a test that panics fails, as it should
#![cfg(unix)]

mod hardware_support;

use std::io::Write;
use std::time::{Duration, Instant};

use hardware_support::pty;
use quell::profile::Profile;
use quell::rig::imu::{self, ImuReading, ImuSource};

const G: f64 = 9.80665;

fn profile(imu_table: &str) -> Profile {
    let bench =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/profiles/bench.toml"))
            .unwrap();
    assert!(
        bench.contains("[imu]\nkind = \"none\"\n"),
        "fixture: bench.toml's [imu]"
    );
    let text = bench.replace("[imu]\nkind = \"none\"\n", imu_table);
    Profile::parse(&text, "imu_serial.toml").unwrap_or_else(|e| panic!("{e}"))
}

fn poll_until(
    source: &mut dyn ImuSource,
    out: &mut Vec<ImuReading>,
    count: usize,
) -> Result<(), String> {
    let deadline = Instant::now() + Duration::from_secs(5);
    while out.len() < count {
        source.poll(out).map_err(|e| e.to_string())?;
        if Instant::now() > deadline {
            return Err(format!("only {} of {count} readings arrived", out.len()));
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    Ok(())
}

#[test]
fn a_bridge_streams_through_a_pty() {
    let (mut master, slave, path) = pty();
    let profile = profile(&format!(
        "[imu]\nkind = \"serial\"\nport = \"{path}\"\nrate_hz = 200\nrange_g = 16\n"
    ));
    let start = Instant::now();
    let mut source = imu::open(&profile, start)
        .unwrap()
        .expect("kind = serial opens a source");
    drop(slave); // the source holds its own fd now (and has put the line in raw mode)
    assert!(source.describe().contains(&path), "{}", source.describe());
    assert_eq!(source.rate_hz(), 200.0);

    // 2 s of a 200 Hz bridge whose counter wraps 0.5 s in, written in 50 ms bursts in real
    // time; sample 150 is lost in transit, a few lines are noise.
    let t0 = u32::MAX - 500_000;
    let stamp = |k: u32| t0.wrapping_add(k * 5000);
    let mut out = Vec::new();
    let mut written_at = Vec::new();
    let mut expected = Vec::new();
    for burst in 0..40u32 {
        let mut text = String::new();
        if burst == 0 {
            text += "# bridge v1, 200 Hz\r\n\r\n";
        }
        if burst == 7 {
            text += "garbage after a reset\n12,34\n";
        }
        for k in burst * 10..burst * 10 + 10 {
            // Filled in (linearly, on the device's grid) when 151 arrives.
            expected.push(k);
            if k == 150 {
                continue;
            }
            let line = format!("{},{},{},2048\r\n", stamp(k), k, -(k as i32));
            text += &line;
        }
        // Real time: burst b holds samples up to 50 ms × (b + 1) after the first.
        let due = start + Duration::from_millis(50 * u64::from(burst + 1));
        std::thread::sleep(due.saturating_duration_since(Instant::now()));
        // A line cut across two writes.
        let (a, b) = text.split_at(text.len() - 7);
        master.write_all(a.as_bytes()).unwrap();
        master.flush().unwrap();
        std::thread::sleep(Duration::from_millis(2));
        master.write_all(b.as_bytes()).unwrap();
        written_at.push(start.elapsed().as_secs_f64());
        source.poll(&mut out).unwrap();
    }
    poll_until(source.as_mut(), &mut out, expected.len()).unwrap();
    assert_eq!(out.len(), expected.len());

    let scale = 16.0 * G / 32768.0;
    for (r, &k) in out.iter().zip(&expected) {
        let want = [f64::from(k) * scale, -f64::from(k) * scale, G];
        assert!(
            r.accel.iter().zip(want).all(|(a, b)| (a - b).abs() < 1e-9),
            "sample {k}: {:?}, not {want:?}",
            r.accel
        );
        assert_eq!(r.filled, k == 150, "sample {k}");
    }
    // Evenly spaced by the device's clock, the lost sample filled in. In the
    // first bursts the offset is still settling on the least-delayed arrival (times hold
    // still rather than run back), so spacing is checked after the first 0.1 s.
    let mut spacing_errors: Vec<f64> = out
        .windows(2)
        .zip(expected.windows(2))
        .skip(20)
        .map(|(w, k)| (w[1].t - w[0].t - 0.005 * f64::from(k[1] - k[0])).abs())
        .collect();
    assert!(out.windows(2).all(|w| w[1].t >= w[0].t));
    spacing_errors.sort_by(f64::total_cmp);
    let median_spacing = spacing_errors[spacing_errors.len() / 2];
    let worst_spacing = *spacing_errors.last().unwrap();
    // Steadily the device's own spacing; a step where the fit first takes in the drift (or on
    // a loaded machine) stays well inside half a period.
    assert!(
        median_spacing < 5e-5,
        "spacing typically off by {median_spacing} s"
    );
    assert!(worst_spacing < 2.5e-3, "spacing off by {worst_spacing} s");
    // On the session clock: the newest sample of each burst within a few ms of its write.
    let last = out.last().unwrap().t;
    let written = *written_at.last().unwrap();
    assert!(
        (last - written).abs() < 0.02,
        "last sample at {last} s, written at {written} s"
    );
    let health = source.health();
    eprintln!(
        "pty bridge: {} readings, spacing error median {:.1} µs, worst {:.1} µs, last {:.2} ms \
         from its write, {:?}",
        out.len(),
        median_spacing * 1e6,
        worst_spacing * 1e6,
        (last - written) * 1e3,
        health
    );
    assert_eq!(health.garbage_lines, 2);
    assert_eq!(health.dropped_samples, 1);
    assert_eq!(health.resampled, 1);
    assert_eq!(health.received, expected.len() as u64 - 1);
    assert_eq!(health.overflows, 0);

    // The device goes away: the next polls fail, naming the port.
    drop(master);
    let mut more = Vec::new();
    let err = match poll_until(source.as_mut(), &mut more, usize::MAX) {
        Err(e) if e.starts_with("only") => panic!("the vanished port was not noticed"),
        Err(e) => e,
        Ok(()) => unreachable!("poll_until never reaches usize::MAX readings"),
    };
    assert!(
        err.starts_with(&format!("IMU serial port {path}: ")),
        "{err}"
    );
    eprintln!("vanished: {err}");
    assert!(source.poll(&mut more).is_err(), "a failure stays");
}

#[test]
fn a_missing_port_is_named() {
    let profile = profile("[imu]\nkind = \"serial\"\nport = \"/dev/quell-no-such-tty\"\n");
    let err = imu::open(&profile, Instant::now())
        .err()
        .unwrap()
        .to_string();
    assert_eq!(
        err,
        "IMU serial port /dev/quell-no-such-tty: cannot open (No such file or directory)"
    );
}

#[test]
fn kinds_dispatch() {
    let none = profile("[imu]\nkind = \"none\"\n");
    assert!(imu::open(&none, Instant::now()).unwrap().is_none());
    // A sim IMU on a hardware rig is refused by the profile already; open refuses it too.
    let mut sim = none.clone();
    sim.imu.kind = quell::profile::ImuKind::Sim;
    let err = imu::open(&sim, Instant::now()).err().unwrap().to_string();
    assert!(err.contains("simulated rig"), "{err}");
}
