//! IMU-only measures on the simulator: the tip displacement and settling time estimated from
//! the accelerometer alone, against the simulator's truth channel, and the real-arm path
//! (`[sim] truth = false`) through the binary.

use quell::moves::{MoveSpec, Residual, execute, measure};
use quell::profile::Profile;
use quell::rig::sim::SimRig;
use quell::rig::{Pace, Rig};
use quell::shaping::Shaper;
use quell::shaping::design::zv;
use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};

/// A raw or oracle-ZV-shaped move between poses in degrees, measured.
fn measured(
    rig: &mut SimRig,
    profile: &Profile,
    from: [f64; 2],
    to: [f64; 2],
    shaped: bool,
) -> Residual {
    let to_rad = to.map(f64::to_radians);
    let shaper = shaped.then(|| {
        Shaper::chain(
            &rig.arm()
                .modes(to_rad)
                .iter()
                .map(|m| zv(m.freq_hz, m.damping).unwrap())
                .collect::<Vec<_>>(),
        )
        .unwrap()
    });
    let spec = MoveSpec {
        from: from.map(f64::to_radians).to_vec(),
        to: to_rad.to_vec(),
        shaper,
        window_s: profile.analysis.window_s,
        control_rate_hz: profile.control.rate_hz,
    };
    let record = execute(rig, &spec).unwrap();
    let rate = rig.sample_rate_hz();
    measure(&record, 0.0, rate, &profile.analysis_config())
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

#[test]
fn imu_displacement_matches_the_truth_over_random_moves() {
    let profile = Profile::resolve(Some("sim")).unwrap();
    let mut rig = SimRig::new(&profile, Pace::AsFastAsPossible).unwrap();
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(12);
    let mut errors = Vec::new();
    let mut settled_sooner = 0;
    for _ in 0..10 {
        let mut pose = || [rng.random_range(0.0..90.0), rng.random_range(0.0..90.0)];
        let (from, to) = (pose(), pose());
        let raw = measured(&mut rig, &profile, from, to, false);
        let shaped = measured(&mut rig, &profile, from, to, true);
        for r in [&raw, &shaped] {
            let (imu, truth) = (r.imu_tip_p2p_mm.unwrap(), r.tip_p2p_mm.unwrap());
            eprintln!(
                "{from:?} → {to:?}: imu {imu:.2} truth {truth:.2} settle {:?} truth {:?} ext {}",
                r.settle_s, r.settle_truth_s, r.settle_extrapolated
            );
            errors.push((imu / truth - 1.0).abs());
        }
        if shaped.settle_s.unwrap() < raw.settle_s.unwrap() {
            settled_sooner += 1;
        }
    }
    let m = median(errors.clone());
    eprintln!("median {m}");
    assert!(m < 0.15, "median |imu/truth − 1| = {m}: {errors:?}");
    assert_eq!(settled_sooner, 10);
}
