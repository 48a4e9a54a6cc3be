//! The whole chain on the simulated arm: oracle-tuned ZV shaping through the move executor.
#![allow(clippy::unwrap_used, clippy::indexing_slicing)] // a test that panics fails, as it should

use quell::analysis::AnalysisConfig;
use quell::method::moves::{MoveSpec, execute, measure};
use quell::profile::Profile;
use quell::rig::sim::SimRig;
use quell::rig::{Pace, Rig};
use quell::shaping::Shaper;
use quell::shaping::design::zv;

/// The oracle's chain at `to_deg`: one shaper per true mode, designed by `design`.
fn oracle_chain(
    rig: &SimRig,
    to_deg: [f64; 2],
    design: fn(f64, f64) -> Result<Shaper, quell::shaping::ShaperError>,
) -> Shaper {
    let modes = rig.arm().modes(to_deg.map(f64::to_radians));
    let shapers: Vec<Shaper> = modes
        .iter()
        .map(|m| design(m.freq_hz, m.damping).unwrap())
        .collect();
    Shaper::chain(&shapers).unwrap()
}

/// The tip residual (mm, by the truth) of one move between poses in degrees.
fn tip_residual(
    rig: &mut SimRig,
    profile: &Profile,
    (from, to): ([f64; 2], [f64; 2]),
    shaper: Option<Shaper>,
    limits: Option<quell::method::motion::Limits>,
) -> f64 {
    let spec = MoveSpec {
        from: from.map(f64::to_radians).to_vec(),
        to: to.map(f64::to_radians).to_vec(),
        shaper,
        window_s: 4.0,
        control_rate_hz: profile.control.rate_hz,
        limits,
    };
    let record = execute(rig, &spec).unwrap();
    let rate = rig.sample_rate_hz();
    measure(&record, 0.0, rate, &AnalysisConfig::default())
        .tip_p2p_mm
        .unwrap()
}

/// Raw and oracle-ZV-shaped tip residuals (mm) of a move between poses in degrees.
fn raw_and_shaped(from: [f64; 2], to: [f64; 2]) -> (f64, f64) {
    let profile = Profile::resolve(Some("sim")).unwrap();
    let mut rig = SimRig::new(&profile, Pace::AsFastAsPossible).unwrap();
    let chain = oracle_chain(&rig, to, zv);
    (
        tip_residual(&mut rig, &profile, (from, to), None, None),
        tip_residual(&mut rig, &profile, (from, to), Some(chain), None),
    )
}

const POSES: [(&str, [f64; 2]); 3] = [
    ("A", [45.0, 45.0]),
    ("B", [15.0, 15.0]),
    ("C", [75.0, 60.0]),
];

#[test]
fn small_moves_are_the_linear_regime_where_zv_is_exact() {
    for (name, to) in POSES {
        let (raw, shaped) = raw_and_shaped([to[0] - 2.0, to[1] - 2.0], to);
        assert!(raw > 1.0, "{name}: a 2° step still rings ({raw:.2} mm)");
        assert!(shaped < 0.03 * raw, "{name}: {shaped:.3} of {raw:.2} mm");
    }
}

#[test]
fn the_papers_moves_keep_their_nonlinearity() {
    for (name, to) in POSES {
        let (raw, shaped) = raw_and_shaped([0.0, 0.0], to);
        let reduction = 1.0 - shaped / raw;
        assert!(raw > 100.0, "{name}: raw residual {raw:.0} mm");
        assert!(
            (0.60..0.99).contains(&reduction),
            "{name}: {:.1} % ({raw:.0} → {shaped:.1} mm)",
            100.0 * reduction
        );
    }
}

/// A shaped step is commanded as a ramp at the servos' full speed: a goal step would saturate
/// them, and each of the chain's sub-steps would be smeared over its own travel time instead
/// of adding up. On a long joint-1 sweep the ramp leaves well under half the residual of the
/// same chain on goal steps (a near-instant trapezoid, as the chain's staircase was sent).
#[test]
fn a_long_shaped_sweep_is_ramped_so_that_the_servos_stay_linear() {
    use quell::method::motion::Limits;
    use quell::shaping::design::zvd;
    let profile = Profile::resolve(Some("sim")).unwrap();
    let mut rig = SimRig::new(&profile, Pace::AsFastAsPossible).unwrap();
    let sweep = ([8.7f64, 12.1], [82.8f64, 30.9]);
    let chain = oracle_chain(&rig, sweep.1, zvd);
    let ramped = tip_residual(&mut rig, &profile, sweep, Some(chain.clone()), None);
    let steps = Limits::from_deg(3600.0, 1.0e6).unwrap();
    let stepped = tip_residual(&mut rig, &profile, sweep, Some(chain), Some(steps));
    println!("74° sweep, end-pose ZVD: {ramped:.1} mm ramped, {stepped:.1} mm on goal steps");
    assert!(ramped < 0.5 * stepped, "{ramped:.1} vs {stepped:.1} mm");
}
