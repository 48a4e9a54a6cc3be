//! IMU-only measures on the simulator: the tip displacement and settling time estimated from
//! the accelerometer alone, against the simulator's truth channel, and the real-arm path
//! (`[sim] truth = false`) through the binary.
#![allow(clippy::unwrap_used, clippy::indexing_slicing)] // a test that panics fails, as it should

use quell::method::moves::{MoveSpec, Phase, Residual, execute, execute_measured, measure};
use quell::profile::Profile;
use quell::rig::sim::SimRig;
use quell::rig::{Pace, Rig};
use quell::shaping::Shaper;
use quell::shaping::design::zvd;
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
                .map(|m| zvd(m.freq_hz, m.damping).unwrap())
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
        limits: None,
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

/// Twenty random moves on the simulator (ten pose pairs, each raw and oracle-ZVD-shaped): the
/// IMU's estimate of the tip's peak-to-peak within 15 % of the truth's (median), and every
/// shaped move settles sooner than its raw one.
#[test]
fn imu_displacement_matches_the_truth_over_random_moves() {
    let profile = Profile::resolve(Some("sim")).unwrap();
    let mut rig = SimRig::new(&profile, Pace::AsFastAsPossible).unwrap();
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(12);
    let mut errors = Vec::new();
    let mut compared = 0;
    for _ in 0..10 {
        let mut pose = || [rng.random_range(0.0..90.0), rng.random_range(0.0..90.0)];
        let (from, to) = (pose(), pose());
        let raw = measured(&mut rig, &profile, from, to, false);
        let shaped = measured(&mut rig, &profile, from, to, true);
        for r in [&raw, &shaped] {
            let (imu, truth) = (r.imu_tip_p2p_mm.unwrap(), r.tip_p2p_mm.unwrap());
            errors.push((imu / truth - 1.0).abs());
        }
        if let (Some(r), Some(s)) = (raw.settle_s, shaped.settle_s) {
            assert!(
                s < r,
                "{from:?} → {to:?}: shaped settles in {s} s, raw in {r} s"
            );
            compared += 1;
        }
    }
    assert!(
        compared >= 8,
        "only {compared} pairs had both settling times"
    );
    let m = median(errors.clone());
    eprintln!("median |imu/truth − 1| = {m}");
    assert!(m < 0.15, "median |imu/truth − 1| = {m}: {errors:?}");
}

/// A small shaped residual settles inside the window: the IMU's time agrees with the truth's.
#[test]
fn a_settling_inside_the_window_agrees_with_the_truth() {
    let profile = Profile::resolve(Some("sim")).unwrap();
    let mut rig = SimRig::new(&profile, Pace::AsFastAsPossible).unwrap();
    let r = measured(&mut rig, &profile, [63.8, 57.7], [67.1, 46.9], true);
    let (imu, truth) = (r.settle_s.unwrap(), r.settle_truth_s.unwrap());
    assert!(!r.settle_extrapolated);
    assert!((imu - truth).abs() < 0.15, "IMU {imu} s vs truth {truth} s");
}

fn quell() -> assert_cmd::Command {
    assert_cmd::Command::cargo_bin("quell").unwrap()
}

fn json_of(args: &[&str]) -> serde_json::Value {
    let out = quell().args(args).arg("--json").assert().success();
    serde_json::from_slice(&out.get_output().stdout).unwrap()
}

const NO_TRUTH: &str = "tests/fixtures/imu12/sim-notruth.toml";

/// A surveyed map of `profile` in `dir`.
fn surveyed(dir: &tempfile::TempDir, profile: &str) -> String {
    let map = dir.path().join("map.toml").display().to_string();
    quell()
        .args(["survey", "--profile", profile, "--out", &map])
        .assert()
        .success();
    map
}

/// Table I on the simulator: the IMU's reductions within 2 points of the truth's at A, B and C,
/// and at every pose the shaped move settles sooner than the raw one (raw C's settling is
/// watched past its window: its second mode does not decay within it).
#[test]
fn experiment_reductions_from_the_imu_match_the_truth() {
    let dir = tempfile::tempdir().unwrap();
    let map = surveyed(&dir, "sim");
    let v = json_of(&["experiment", "--map", &map]);
    assert_eq!(v["settle_band_mm"], 2.0);
    let mut settle_compared = 0;
    for r in v["rows"].as_array().unwrap() {
        let imu = r["imu_reduction_pct"].as_f64().unwrap();
        let truth = r["reduction_pct"].as_f64().unwrap();
        assert!(
            (imu - truth).abs() < 2.0,
            "{}: IMU {imu} % vs truth {truth} %",
            r["name"]
        );
        let (raw, shaped) = (
            r["imu_raw_mm"].as_f64().unwrap(),
            r["imu_shaped_mm"].as_f64().unwrap(),
        );
        assert!((imu - 100.0 * (1.0 - shaped / raw)).abs() < 1e-9);
        if let (Some(raw), Some(shaped)) =
            (r["raw_settle_s"].as_f64(), r["shaped_settle_s"].as_f64())
        {
            assert!(shaped < raw, "{r}");
            settle_compared += 1;
        }
        assert!(r["shaped_settle_s"].as_f64().is_some(), "{r}");
    }
    assert_eq!(settle_compared, 3);
}

/// Raw C's window (4 s) holds a mode that does not decay in it (the 2:1 internal resonance of
/// a large swing): the arm is watched past the window, and the settling time found agrees with
/// the truth's from a window long enough to see the tip settle.
#[test]
fn a_settling_the_window_cannot_tell_is_watched_for() {
    let profile = Profile::resolve(Some("sim")).unwrap();
    let raw_c = |window_s: f64| {
        let mut rig = SimRig::new(&profile, Pace::AsFastAsPossible).unwrap();
        let spec = MoveSpec {
            from: vec![0.0, 0.0],
            to: [75.0f64, 60.0].map(f64::to_radians).to_vec(),
            shaper: None,
            window_s,
            control_rate_hz: profile.control.rate_hz,
            limits: None,
        };
        let mut phases = Vec::new();
        let m = execute_measured(
            &mut rig,
            &spec,
            &profile.analysis_config(),
            &mut quell::method::moves::Phased(|_: &[quell::rig::Sample]| true, |p| phases.push(p)),
        )
        .unwrap();
        (m.residual, phases)
    };
    let (short, phases) = raw_c(profile.analysis.window_s);
    let (long, _) = raw_c(60.0);
    let watched = short.settle_watched_s.expect("watched past the window");
    assert!(watched > 0.0 && watched <= quell::method::moves::MAX_WATCH_S);
    assert!(
        matches!(phases.last(), Some(Phase::Watching { .. })),
        "{phases:?}"
    );
    let (imu, truth) = (short.settle_s.unwrap(), long.settle_truth_s.unwrap());
    assert!(
        (imu / truth - 1.0).abs() < 0.2,
        "IMU {imu} s (watched {watched} s) vs truth {truth} s"
    );
    // A window that tells its settling time is not watched.
    assert_eq!(long.settle_watched_s, None);
}

/// `[sim] truth = false`: the real arm's path. The survey, `move`, `experiment` and `refine`
/// run and report the IMU's figures; the truth's are null, and nothing exits 1.
#[test]
fn without_truth_every_command_reports_from_the_imu() {
    let dir = tempfile::tempdir().unwrap();
    let map = surveyed(&dir, NO_TRUTH);
    let moved = json_of(&["move", "--profile", NO_TRUTH, "--to", "45,45"]);
    let residual = &moved["residual"];
    assert!(residual["tip_p2p_mm"].is_null(), "{residual}");
    assert!(residual["settle_truth_s"].is_null());
    assert!(residual["imu_tip_p2p_mm"].as_f64().unwrap() > 100.0);
    assert!(residual["settle_s"].as_f64().unwrap() > 4.0);
    assert_eq!(residual["settle_extrapolated"], true);

    let v = json_of(&["experiment", "--profile", NO_TRUTH, "--map", &map]);
    let rows = v["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 3);
    for r in rows {
        for key in ["raw_mm", "shaped_mm", "reduction_pct"] {
            assert!(r[key].is_null(), "{key}: {r}");
        }
        assert!(r["imu_reduction_pct"].as_f64().unwrap() > 60.0, "{r}");
        assert!(r["imu_shaped_mm"].as_f64().unwrap() < r["imu_raw_mm"].as_f64().unwrap());
    }
    let text = quell()
        .args(["experiment", "--profile", NO_TRUTH, "--map", &map])
        .assert()
        .success();
    let text = String::from_utf8_lossy(&text.get_output().stdout).to_string();
    assert!(
        text.contains("IMU raw") && !text.contains("truth raw"),
        "{text}"
    );

    let refined = json_of(&[
        "refine",
        "--profile",
        NO_TRUTH,
        "--map",
        &map,
        "--to",
        "45,45",
        "--trials",
        "4",
    ]);
    assert!(refined["tip_before_mm"].is_null(), "{refined}");
    let (before, after) = (
        refined["imu_before_mm"].as_f64().unwrap(),
        refined["imu_after_mm"].as_f64().unwrap(),
    );
    assert!(after <= before, "{refined}");
    assert!(refined["settle_after_s"].as_f64().is_some());
}

/// `[analysis] settle_band_mm` is bounded, and a wider band settles sooner.
#[test]
fn the_settling_band_is_checked_and_used() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string("profiles/sim.toml").unwrap();
    let with_band = |band: &str| {
        let path = dir.path().join(format!("band-{band}.toml"));
        std::fs::write(
            &path,
            text.replace(
                "window_s = 4.0",
                &format!("window_s = 4.0\nsettle_band_mm = {band}"),
            ),
        )
        .unwrap();
        path.display().to_string()
    };
    let out = quell()
        .args(["move", "--profile", &with_band("-1"), "--to", "10,10"])
        .assert()
        .code(2);
    let stderr = String::from_utf8_lossy(&out.get_output().stderr).to_string();
    assert!(stderr.contains("settle_band_mm"), "{stderr}");
    let settle = |band: &str| {
        json_of(&["move", "--profile", &with_band(band), "--to", "30,30"])["residual"]["settle_s"]
            .as_f64()
            .unwrap()
    };
    assert!(settle("20") < settle("2"));
}

/// The workbench's `m` on a rig without truth: the raw and shaped results are kept from the
/// IMU's estimate, and the reduction shows.
#[test]
fn the_workbench_reduction_comes_from_the_imu_without_truth() {
    use quell::method::survey::{SurveyPlan, run};
    use quell::workbench::theme::{Palette, Theme};
    use quell::workbench::tui::app::App;
    use quell::workbench::worker::{Event, outcome};

    let p = Profile::load(std::path::Path::new(NO_TRUTH)).unwrap();
    let plan =
        SurveyPlan::from_profile(&p, Some(vec![vec![0.0, 45.0, 90.0], vec![0.0, 45.0, 90.0]]));
    let mut rig = SimRig::new(&p, Pace::AsFastAsPossible).unwrap();
    assert!(!rig.has_truth());
    let map = run(&mut rig, &plan, |_| {}).unwrap().map;
    let theme = Theme::resolve(Some("dark"), Palette::Indexed256).unwrap();
    let mut app = App::new(p.clone(), theme, rig.describe(), Some(map));
    app.jog.target_deg = vec![45.0, 45.0];
    let to: Vec<f64> = app.jog.target_deg.iter().map(|d| d.to_radians()).collect();
    let chain = quell::schedule::chain_at(
        app.doc.map.as_ref().unwrap(),
        &app.jog.target_deg,
        &app.policy(),
    )
    .unwrap()
    .shaper;
    for shaper in [None, Some(chain)] {
        let spec = MoveSpec {
            from: vec![0.0, 0.0],
            to: to.clone(),
            shaper: shaper.clone(),
            window_s: p.analysis.window_s,
            control_rate_hz: p.control.rate_hz,
            limits: None,
        };
        let record = execute(&mut rig, &spec).unwrap();
        let kind = shaper.as_ref().map(|_| p.shaping.kind);
        let o = outcome(
            &record,
            &to,
            (kind, shaper.as_ref()),
            &p,
            rig.sample_rate_hz(),
        );
        assert!(o.residual.tip_p2p_mm.is_none());
        app.event(Event::MoveDone(Box::new(o)));
    }
    let (raw, shaped, pct) = app
        .history
        .reduction_to(&app.jog.target_deg)
        .expect("a reduction from the IMU alone");
    assert!(
        raw > 300.0 && shaped < 0.2 * raw && pct > 80.0,
        "{raw} → {shaped}: {pct} %"
    );
}
