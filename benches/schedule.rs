//! Speed targets of the path-aware schedule: designing a move's chain along its path under
//! 50 µs (beside the paper's end-pose design), and applying it in the control loop under 5 µs
//! a tick (one streaming-shaper step per joint).
#![allow(clippy::unwrap_used, clippy::indexing_slicing)] // a test that panics fails, as it should

use criterion::{Criterion, criterion_group, criterion_main};
use quell::map::FrequencyMap;
use quell::method::survey::{SurveyPlan, run};
use quell::profile::Profile;
use quell::rig::Pace;
use quell::rig::sim::SimRig;
use quell::schedule::{Policy, Schedule, ShaperType, chain_for};
use quell::shaping::{ShaperKind, StreamingShaper};
use std::hint::black_box;

/// The default survey's map of the simulated arm, as a user has it.
fn surveyed() -> FrequencyMap {
    let profile = Profile::resolve(Some("sim")).unwrap();
    let mut rig = SimRig::new(&profile, Pace::AsFastAsPossible).unwrap();
    run(&mut rig, &SurveyPlan::from_profile(&profile, None), |_| {})
        .unwrap()
        .map
}

fn design(c: &mut Criterion) {
    let map = surveyed();
    let profile = Profile::resolve(Some("sim")).unwrap();
    let (from, to) = ([8.7, 12.1], [82.8, 30.9]);
    for kind in [
        ShaperType::Fixed(ShaperKind::Zv),
        ShaperType::Fixed(ShaperKind::Zvd),
        ShaperType::Auto,
    ] {
        for schedule in [Schedule::EndPose, Schedule::Path] {
            let policy = Policy::from_profile(&profile.shaping)
                .with_kind(Some(kind))
                .with_schedule(Some(schedule));
            c.bench_function(&format!("design a {kind} chain ({schedule})"), |b| {
                b.iter(|| chain_for(&map, black_box(&from), black_box(&to), &policy).unwrap())
            });
        }
    }
}

fn apply(c: &mut Criterion) {
    let map = surveyed();
    let profile = Profile::resolve(Some("sim")).unwrap();
    let policy = Policy::from_profile(&profile.shaping).with_kind(Some(ShaperKind::Zvd.into()));
    let chain = chain_for(&map, &[8.7, 12.1], &[82.8, 30.9], &policy)
        .unwrap()
        .shaper;
    let dt = 1.0 / profile.control.rate_hz;
    let mut joints: Vec<StreamingShaper> = (0..2)
        .map(|_| StreamingShaper::new(&chain, dt).unwrap())
        .collect();
    let mut k = 0u64;
    c.bench_function(
        "one control tick through the path-aware ZVD chain (2 joints)",
        |b| {
            b.iter(|| {
                k += 1;
                let goal = ((k / 400) % 2) as f64;
                joints
                    .iter_mut()
                    .map(|f| f.push(black_box(goal)))
                    .sum::<f64>()
            })
        },
    );
}

criterion_group!(benches, design, apply);
criterion_main!(benches);
