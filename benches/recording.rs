//! Recording targets: analysing a 10-minute recording (IMU at 1 kHz) takes < 1 s, and
//! recording adds < 5 % CPU to a live session.
//!
//! - "analyze": read a 10-minute, 1 kHz recording of the simulated arm with a move every 10 s
//!   and analyse every move's residual window, as `quell analyze FILE.mcap` does.
//! - "session": 10 s of a session at 1 kHz on the simulated arm, without and with recording;
//!   the difference over the 10 s of real time it stands for is the CPU recording adds.
#![allow(clippy::unwrap_used, clippy::indexing_slicing)] // a test that panics fails, as it should

use criterion::{Criterion, criterion_group, criterion_main};
use quell::analysis::AxisChoice;
use quell::method::moves::{MoveSpec, execute};
use quell::profile::Profile;
use quell::recording::{Recorder, Recording};
use quell::rig::recorded::Recorded;
use quell::rig::sim::SimRig;
use quell::rig::{Pace, Rig};

fn profile_at_1khz() -> Profile {
    let mut profile = Profile::resolve(Some("sim")).unwrap();
    profile.imu.rate_hz = 1000.0;
    profile
}

/// A move every 10 s for `minutes`, recorded to `path`.
fn record_session(path: &std::path::Path, minutes: usize) {
    let profile = profile_at_1khz();
    let rig = SimRig::new(&profile, Pace::AsFastAsPossible).unwrap();
    let recorder = Recorder::create(path, "sim", &profile.source, 1000.0).unwrap();
    let mut rig = Recorded::new(rig, Some(recorder));
    let (a, b) = (vec![0.3, 0.4], vec![1.0, 0.9]);
    let mut k = 0;
    while rig.now() < minutes as f64 * 60.0 {
        k += 1;
        let (from, to) = if k % 2 == 0 { (&a, &b) } else { (&b, &a) };
        let spec = MoveSpec {
            from: from.clone(),
            to: to.clone(),
            shaper: None,
            window_s: 8.0,
            control_rate_hz: 200.0,
            limits: None,
        };
        execute(&mut rig, &spec).unwrap();
    }
    rig.finish().unwrap().unwrap();
}

fn analyze(c: &mut Criterion) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("ten-minutes.mcap");
    record_session(&path, 10);
    let size = std::fs::metadata(&path).unwrap().len();
    let profile = profile_at_1khz();
    let config = profile.analysis_config();
    let check = Recording::read(&path).unwrap();
    let span = check.samples.last().unwrap().t - check.samples[0].t;
    eprintln!(
        "recording: {:.0} s at 1 kHz, {} samples, {} windows, {:.1} MB",
        span,
        check.samples.len(),
        check.windows().len(),
        size as f64 / 1e6
    );
    let mut group = c.benchmark_group("recording");
    group.sample_size(10);
    group.bench_function("read a 10-minute 1 kHz recording", |b| {
        b.iter(|| Recording::read(&path).unwrap().samples.len())
    });
    group.bench_function(
        "analyze a 10-minute 1 kHz recording (read + every window)",
        |b| {
            b.iter(|| {
                let recording = Recording::read(&path).unwrap();
                let windows = recording.analyze_windows(config, AxisChoice::Auto);
                let modes: usize = windows
                    .iter()
                    .map(|w| w.analysis.as_ref().map_or(0, |a| a.modes.len()))
                    .sum();
                assert!(modes >= windows.len());
                modes
            })
        },
    );
    group.finish();
}

/// 10 s of session at 1 kHz: the arm moving and ringing, optionally recorded.
fn session(profile: &Profile, path: Option<&std::path::Path>) -> usize {
    let rig = SimRig::new(profile, Pace::AsFastAsPossible).unwrap();
    let recorder = path.map(|p| Recorder::create(p, "sim", &profile.source, 1000.0).unwrap());
    let mut rig = Recorded::new(rig, recorder);
    let mut samples = Vec::with_capacity(10_000);
    rig.command(&[0.8, 0.6]).unwrap();
    // The worker's pace: 20 ms of rig time at a time.
    for k in 1..=500 {
        rig.advance(k as f64 * 0.02, &mut samples).unwrap();
    }
    rig.finish();
    samples.len()
}

fn overhead(c: &mut Criterion) {
    let profile = profile_at_1khz();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("session.mcap");
    let mut group = c.benchmark_group("session");
    group.sample_size(10);
    group.bench_function("10 s at 1 kHz, not recorded", |b| {
        b.iter(|| session(&profile, None))
    });
    group.bench_function("10 s at 1 kHz, recorded", |b| {
        b.iter(|| session(&profile, Some(&path)))
    });
    group.finish();
}

criterion_group!(benches, analyze, overhead);
criterion_main!(benches);
