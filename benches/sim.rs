//! Speed target: one minute of arm time with the IMU at 1 kHz simulated in < 0.5 s (≥ 120×
//! real time).
#![allow(clippy::unwrap_used, clippy::indexing_slicing)] // a test that panics fails, as it should

use criterion::{Criterion, criterion_group, criterion_main};
use quell::profile::Profile;
use quell::rig::sim::SimRig;
use quell::rig::{Pace, Rig};

fn one_minute(c: &mut Criterion) {
    let mut profile = Profile::resolve(Some("sim")).unwrap();
    profile.imu.rate_hz = 1000.0;
    let mut group = c.benchmark_group("sim");
    group.sample_size(10);
    group.bench_function("60 s of arm time, IMU at 1 kHz, a move every 5 s", |b| {
        b.iter(|| {
            let mut rig = SimRig::new(&profile, Pace::AsFastAsPossible).unwrap();
            let mut samples = Vec::with_capacity(60_000);
            for k in 0..12 {
                let target = if k % 2 == 0 { [0.8, 0.6] } else { [0.2, 0.3] };
                rig.command(&target).unwrap();
                rig.advance(5.0 * (k + 1) as f64, &mut samples).unwrap();
            }
            assert_eq!(samples.len(), 60_000);
            samples
        })
    });
    group.finish();
}

criterion_group!(benches, one_minute);
criterion_main!(benches);
