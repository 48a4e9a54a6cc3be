use super::*;
use crate::analysis::{AnalysisConfig, Analyzer, AxisChoice};
use crate::profile::Profile;

fn profile() -> Profile {
    Profile::parse(crate::profile::BUILTIN_SIM, "sim").unwrap()
}

fn rig_with(edit: impl FnOnce(&mut Profile)) -> SimRig {
    let mut p = profile();
    edit(&mut p);
    SimRig::new(&p, Pace::AsFastAsPossible).unwrap()
}

fn deg(a: f64, b: f64) -> [f64; 2] {
    [a.to_radians(), b.to_radians()]
}

#[test]
fn energy_is_conserved_without_damping_or_input() {
    let mut rig = rig_with(|p| p.sim.as_mut().unwrap().damping_nms_per_rad = [0.0, 0.0]);
    let q = deg(45.0, 60.0);
    let rest = rig.arm().equilibrium(q);
    let e_rest = rig.arm().energy(
        &LinkState {
            theta: rest,
            omega: [0.0; 2],
        },
        q,
    );
    let start = LinkState {
        theta: [rest[0] + 0.05, rest[1] - 0.1],
        omega: [0.0, 0.3],
    };
    rig.set_state(State { q, link: start });
    let e0 = rig.arm().energy(&start, q);
    let oscillation = e0 - e_rest;
    assert!(oscillation > 0.0);
    let mut samples = Vec::new();
    let mut worst: f64 = 0.0;
    for k in 1..=600 {
        rig.advance(k as f64 * 0.1, &mut samples).unwrap();
        let s = rig.state();
        assert_eq!(s.q, q, "servos hold");
        worst = worst.max((rig.arm().energy(&s.link, q) - e0).abs());
    }
    assert!(rig.now() >= 60.0 - 1e-9);
    // Relative to the energy of the vibration itself (gravity's zero is arbitrary).
    assert!(
        worst / oscillation < 1e-3,
        "energy drift {:.2e}",
        worst / oscillation
    );
}

#[test]
fn free_vibration_has_the_oracles_frequencies_and_damping() {
    for (a, b) in [(45.0, 60.0), (15.0, 15.0), (80.0, 20.0)] {
        let mut rig = rig_with(|_| {});
        let q = deg(a, b);
        let rest = rig.arm().equilibrium(q);
        let kick = LinkState {
            theta: [rest[0] + 1e-3, rest[1] + 2e-3],
            omega: [0.0; 2],
        };
        rig.set_state(State { q, link: kick });
        let mut samples = Vec::new();
        rig.advance(8.0, &mut samples).unwrap();
        let x: Vec<f64> = samples.iter().map(|s| s.tip.unwrap()[0]).collect();
        let y: Vec<f64> = samples.iter().map(|s| s.tip.unwrap()[1]).collect();
        let oracle = rig.arm().modes(q);
        for axis in [&x, &y] {
            let found = Analyzer::new(AnalysisConfig::default())
                .unwrap()
                .analyze_axes([axis, axis, axis], 200.0, AxisChoice::Auto)
                .unwrap()
                .modes;
            // Tip coordinates are nonlinear in the angles: harmonics 60 dB down are physics,
            // not modes. Check what stands within 40 dB of the strongest.
            let strongest = found.iter().map(|m| m.amplitude).fold(0.0, f64::max);
            for m in found.iter().filter(|m| m.amplitude > 0.01 * strongest) {
                let truth = oracle
                    .iter()
                    .min_by(|p, q| {
                        (p.freq_hz - m.freq_hz)
                            .abs()
                            .total_cmp(&(q.freq_hz - m.freq_hz).abs())
                    })
                    .unwrap();
                let err = (m.freq_hz / truth.freq_hz - 1.0).abs();
                assert!(err < 0.005, "({a}, {b}): {m:?} vs {truth:?}");
                let z_err = (m.damping.unwrap() / truth.damping - 1.0).abs();
                assert!(z_err < 0.05, "({a}, {b}): {m:?} vs {truth:?}");
            }
            assert!(!found.is_empty());
        }
    }
}

#[test]
fn modes_at_the_papers_pose_and_across_the_workspace() {
    let rig = rig_with(|_| {});
    let arm = rig.arm();
    let m = arm.modes(deg(45.0, 60.0));
    assert!((m[0].freq_hz / 1.9 - 1.0).abs() < 0.05, "{m:?}");
    assert!((m[1].freq_hz / 3.8 - 1.0).abs() < 0.05, "{m:?}");
    let grid: Vec<f64> = (0..=18).map(|i| 5.0 * i as f64).collect();
    let at = |a: f64, b: f64| arm.modes(deg(a, b));
    for mode in 0..2 {
        let values: Vec<f64> = grid
            .iter()
            .flat_map(|&a| grid.iter().map(move |&b| (a, b)))
            .map(|(a, b)| at(a, b)[mode].freq_hz)
            .collect();
        let (lo, hi) = values
            .iter()
            .fold((f64::MAX, 0.0f64), |(l, h), &v| (l.min(v), h.max(v)));
        let mean = values.iter().sum::<f64>() / values.len() as f64;
        assert!(
            (hi - lo) / 2.0 / mean >= 0.15,
            "mode {mode}: {lo:.3}–{hi:.3} Hz"
        );
        // Both joints matter: moving either one alone changes the frequency.
        let spread = |f: &dyn Fn(f64) -> f64| {
            let v: Vec<f64> = grid.iter().map(|&x| f(x)).collect();
            let (lo, hi) = v
                .iter()
                .fold((f64::MAX, 0.0f64), |(l, h), &x| (l.min(x), h.max(x)));
            hi / lo - 1.0
        };
        let along_j1 = grid
            .iter()
            .map(|&b| spread(&|a| at(a, b)[mode].freq_hz))
            .fold(0.0, f64::max);
        let along_j2 = grid
            .iter()
            .map(|&a| spread(&|b| at(a, b)[mode].freq_hz))
            .fold(0.0, f64::max);
        assert!(
            along_j1 > 0.05 && along_j2 > 0.05,
            "mode {mode}: {along_j1} {along_j2}"
        );
        // Not bilinear: a 4 × 4 grid interpolates with a small, real error.
        let nodes = [0.0, 30.0, 60.0, 90.0];
        let mut worst: f64 = 0.0;
        for &a in &grid {
            for &b in &grid {
                let i = ((a / 30.0) as usize).min(2);
                let j = ((b / 30.0) as usize).min(2);
                let (u, v) = ((a - nodes[i]) / 30.0, (b - nodes[j]) / 30.0);
                let f = |ii: usize, jj: usize| at(nodes[ii], nodes[jj])[mode].freq_hz;
                let bilinear = (1.0 - u) * (1.0 - v) * f(i, j)
                    + u * (1.0 - v) * f(i + 1, j)
                    + (1.0 - u) * v * f(i, j + 1)
                    + u * v * f(i + 1, j + 1);
                worst = worst.max((bilinear / at(a, b)[mode].freq_hz - 1.0).abs());
            }
        }
        assert!(
            worst > 0.002 && worst < 0.05,
            "mode {mode}: bilinear error {worst}"
        );
    }
    for &a in &grid {
        for &b in &grid {
            for m in at(a, b) {
                assert!((0.01..=0.05).contains(&m.damping), "({a}, {b}): {m:?}");
            }
        }
    }
}

#[test]
fn a_raw_step_rings_for_many_seconds() {
    let mut rig = rig_with(|_| {});
    let mut samples = Vec::new();
    rig.command(&deg(45.0, 45.0)).unwrap();
    rig.advance(20.0, &mut samples).unwrap();
    let p2p = |from: f64, to: f64| {
        let w: Vec<f64> = samples
            .iter()
            .filter(|s| s.t >= from && s.t < to)
            .map(|s| s.tip.unwrap()[1])
            .collect();
        let (lo, hi) = w
            .iter()
            .fold((f64::MAX, f64::MIN), |(l, h), &v| (l.min(v), h.max(v)));
        (hi - lo) * 1e3
    };
    let first = p2p(1.0, 5.0);
    assert!((10.0..1000.0).contains(&first), "first residual {first} mm");
    let later = p2p(9.0, 13.0);
    assert!(later > 0.1 * first, "after 8 s: {later} mm of {first} mm");
}

#[test]
fn the_links_sag_under_gravity() {
    let rig = rig_with(|_| {});
    let sag = rig.arm().equilibrium(deg(0.0, 0.0));
    assert!(
        sag[0] < -0.05,
        "link 1 sags by a tenth of a radian or so: {sag:?}"
    );
    let no_gravity = rig_with(|p| p.sim.as_mut().unwrap().gravity_mps2 = 0.0);
    assert_eq!(
        no_gravity.arm().equilibrium(deg(30.0, 30.0)),
        deg(30.0, 30.0)
    );
}

#[test]
fn the_imu_at_rest_feels_gravity_in_its_own_frame() {
    let mut rig = rig_with(|_| {});
    let mut samples = Vec::new();
    rig.advance(2.0, &mut samples).unwrap();
    assert_eq!(samples.len(), 400);
    let mean = |c: usize| samples.iter().map(|s| s.accel[c]).sum::<f64>() / samples.len() as f64;
    let (x, y, z) = (mean(0), mean(1), mean(2));
    let bias = profile().imu.bias_mps2;
    let g = ((x - bias[0]).powi(2) + (y - bias[1]).powi(2)).sqrt();
    assert!((g - 9.80665).abs() < 0.02, "|g| = {g}");
    assert!((z - bias[2]).abs() < 0.02, "z = {z}");
    // Link 2 sags below the horizontal, so gravity has a component along it.
    let theta = rig.state().link.theta;
    let expected_x = 9.80665 * (theta[0] + theta[1]).sin();
    assert!((x - bias[0] - expected_x).abs() < 0.02);
    // 16-bit quantisation at ±16 g.
    let lsb = 2.0 * 16.0 * 9.80665 / 65536.0;
    for s in &samples {
        assert!(((s.accel[0] / lsb) - (s.accel[0] / lsb).round()).abs() < 1e-6);
    }
}

#[test]
fn same_seed_same_samples_whatever_the_pace() {
    let run = |pace: Pace| {
        let mut rig = SimRig::new(&profile(), pace).unwrap();
        let mut samples = Vec::new();
        rig.advance(0.05, &mut samples).unwrap();
        rig.command(&deg(10.0, 5.0)).unwrap();
        rig.advance(0.3, &mut samples).unwrap();
        samples
    };
    let fast = run(Pace::AsFastAsPossible);
    assert_eq!(fast, run(Pace::AsFastAsPossible));
    let wall = std::time::Instant::now();
    assert_eq!(fast, run(Pace::RealTime));
    assert!(
        wall.elapsed().as_secs_f64() >= 0.29,
        "real time takes real time"
    );
    let other = SimRig::new(
        &Profile {
            imu: crate::profile::Imu {
                seed: 2,
                ..profile().imu
            },
            ..profile()
        },
        Pace::AsFastAsPossible,
    );
    let mut samples = Vec::new();
    other.unwrap().advance(0.05, &mut samples).unwrap();
    assert_ne!(samples[..10], fast[..10], "another seed, other noise");
}

#[test]
fn goals_outside_the_limits_are_refused() {
    let mut rig = rig_with(|_| {});
    assert!(matches!(
        rig.command(&deg(120.0, 0.0)),
        Err(RigError::OutOfLimits { joint: 1, .. })
    ));
    assert!(matches!(
        rig.command(&[0.0]),
        Err(RigError::JointCount {
            expected: 2,
            got: 1
        })
    ));
    assert!(matches!(
        rig.command(&[f64::NAN, 0.0]),
        Err(RigError::NotFinite { joint: 1, .. })
    ));
    assert!(rig.settle_at(&deg(0.0, 101.0), &mut |_| true).is_err());
}

/// Physics no profile may have (the bounds refuse it): the integration blows up, and the rig
/// says so instead of sampling NaN, for this advance and every later one, until the arm is put
/// somewhere new.
#[test]
fn a_blown_up_integration_fails_the_move_instead_of_reporting_nonsense() {
    let mut rig = rig_with(|p| {
        let sim = p.sim.as_mut().unwrap();
        sim.stiffness_nm_per_rad = [1e300, 1e300];
    });
    let spec = crate::method::moves::MoveSpec {
        from: deg(0.0, 0.0).to_vec(),
        to: deg(30.0, 30.0).to_vec(),
        shaper: None,
        window_s: 2.0,
        control_rate_hz: 200.0,
        limits: None,
    };
    let e = crate::method::moves::execute(&mut rig, &spec).unwrap_err();
    assert!(!e.is_bad_input(), "{e}");
    let shown = e.to_string();
    assert!(
        shown.starts_with("simulated arm: the integration blew up at t = ")
            && shown.contains("beyond what a 1000 Hz step resolves"),
        "{shown}"
    );
    let mut out = Vec::new();
    let again = rig.advance(rig.now() + 1.0, &mut out).unwrap_err();
    assert_eq!(again.to_string(), shown);
    assert!(out.iter().all(|s| s.accel.iter().all(|a| a.is_finite())));

    // A link wound half a turn from its servo has left the model too.
    let mut rig = rig_with(|_| {});
    let q = deg(45.0, 45.0);
    rig.set_state(State {
        q,
        link: LinkState {
            theta: [q[0], q[1] + 3.5],
            omega: [0.0; 2],
        },
    });
    let e = rig.advance(0.1, &mut out).unwrap_err().to_string();
    assert!(e.contains("link 2 is wound 2"), "{e}");
    rig.settle_at(&q, &mut |_| true).unwrap();
    rig.advance(rig.now() + 0.1, &mut out).unwrap();
}

#[test]
fn an_endless_advance_is_refused() {
    let mut rig = rig_with(|_| {});
    let mut out = Vec::new();
    for t in [f64::INFINITY, f64::NAN] {
        assert!(rig.advance(t, &mut out).is_err());
    }
    assert!(out.is_empty());
}

#[test]
fn the_shipped_arm_stays_well_inside_its_bounds() {
    let p = profile();
    let arm = p.sim.as_ref().unwrap().arm();
    // Against the modes it actually has (1.9 and 3.8 Hz at 45°, 60°).
    let fastest = arm.fastest_rates();
    assert!(
        fastest.mode_hz > 3.8 && fastest.mode_hz < 50.0,
        "{fastest:?}"
    );
    let sag = arm.worst_sag_rad().map(f64::to_degrees);
    assert!(
        sag[0] > 5.0 && sag[0] < 10.0 && sag[1] > 8.0 && sag[1] < 12.0,
        "{sag:?}"
    );
    let speed = [200f64.to_radians(); 2];
    let wind = arm.step_wind_rad(deg(45.0, 60.0), speed).unwrap();
    assert!(wind.iter().all(|w| w.to_degrees() < 45.0), "{wind:?}");
    // A raw full-speed step winds the links less than the bound says.
    let mut rig = rig_with(|_| {});
    rig.settle_at(&deg(0.0, 0.0), &mut |_| true).unwrap();
    rig.command(&deg(90.0, 90.0)).unwrap();
    let mut out = Vec::new();
    let mut worst: f64 = 0.0;
    for k in 1..=300 {
        rig.advance(k as f64 * 0.01, &mut out).unwrap();
        let s = rig.state();
        for i in 0..2 {
            worst = worst.max((s.link.theta[i] - s.q[i]).abs());
        }
    }
    assert!(
        worst.to_degrees() < 45.0,
        "wound {:.1}°",
        worst.to_degrees()
    );
}
