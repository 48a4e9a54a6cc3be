//! The paper's method end to end on the simulated arm: survey → map → scheduled shaping.
#![allow(clippy::unwrap_used, clippy::indexing_slicing)] // a test that panics fails, as it should

use quell::map::FrequencyMap;
use quell::method::experiment::{Bench, PAPER, Row, Setup, residual_mm, robustness, table};
use quell::method::survey::{SurveyPlan, run};
use quell::profile::Profile;
use quell::rig::sim::SimRig;
use quell::rig::{Pace, Rig};
use quell::schedule::{Policy, chain_of};
use quell::shaping::ShaperKind;
use std::sync::OnceLock;

fn profile() -> Profile {
    Profile::resolve(Some("sim")).unwrap()
}

fn rig() -> SimRig {
    SimRig::new(&profile(), Pace::AsFastAsPossible).unwrap()
}

/// The default survey, run once for all the tests here.
fn surveyed() -> &'static FrequencyMap {
    static MAP: OnceLock<FrequencyMap> = OnceLock::new();
    MAP.get_or_init(|| {
        let p = profile();
        let plan = SurveyPlan::from_profile(&p, None);
        let mut nodes = 0;
        let survey = run(&mut rig(), &plan, |_| nodes += 1).unwrap();
        assert_eq!(nodes, 16);
        survey.map
    })
}

fn setup() -> Setup {
    let p = profile();
    Setup {
        window_s: p.analysis.window_s,
        control_rate_hz: p.control.rate_hz,
        sample_rate_hz: p.imu.rate_hz,
        analysis: p.analysis_config(),
    }
}

#[test]
fn every_node_has_both_modes_and_they_are_ordered() {
    let map = surveyed();
    for node in map.nodes() {
        let f: Vec<f64> = node.iter().map(|m| m.unwrap().freq_hz).collect();
        assert!(f[0] < f[1], "{f:?}");
    }
}

#[test]
fn the_map_matches_the_true_modes_at_random_poses() {
    let map = surveyed();
    let rig = rig();
    let mut state = 0x9e37_79b9_7f4a_7c15u64;
    let mut uniform = || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state % 1_000_000) as f64 / 1_000_000.0 * 90.0
    };
    let mut worst = [0.0f64; 2];
    for _ in 0..50 {
        let pose = [uniform(), uniform()];
        let estimate = map.at(&pose, Some(0.0)).unwrap();
        let oracle = rig.arm().modes(pose.map(f64::to_radians));
        for k in 0..2 {
            let err = (estimate[k].unwrap().freq_hz / oracle[k].freq_hz - 1.0).abs();
            worst[k] = worst[k].max(err);
        }
    }
    eprintln!(
        "worst: {:.2} % / {:.2} %",
        100.0 * worst[0],
        100.0 * worst[1]
    );
    for (k, w) in worst.iter().enumerate() {
        assert!(*w < 0.03, "mode {}: worst {:.2} %", k + 1, 100.0 * w);
    }
}

/// Table I on `rig`.
fn table_of(rig: &mut SimRig, map: &FrequencyMap, policy: &Policy) -> Vec<Row> {
    let setup = setup();
    let mut bench = Bench {
        rig,
        policy,
        setup: &setup,
    };
    let mut rows = Vec::new();
    table(&mut bench, map, &mut rows, &mut |_| {}).unwrap();
    rows
}

#[test]
fn the_survey_costs_almost_nothing_against_the_oracle() {
    let map = surveyed();
    let policy = Policy::from_profile(&profile().shaping);
    let mut rig = rig();
    let rows = table_of(&mut rig, map, &policy);
    for (row, paper) in rows.iter().zip(PAPER) {
        let oracle = rig.arm().modes(paper.to_deg.map(f64::to_radians));
        let pairs: Vec<(f64, f64)> = oracle.iter().map(|m| (m.freq_hz, m.damping)).collect();
        let chain = chain_of(ShaperKind::Zv, &pairs, 0.05).unwrap();
        let shaped = residual_mm(&mut rig, &paper.to_deg, Some(chain), &setup()).unwrap();
        let oracle_pct = 100.0 * (1.0 - shaped / row.raw_mm.unwrap());
        assert!(
            row.reduction_pct.unwrap() > oracle_pct - 3.0,
            "{}: map {:.1} % vs oracle {oracle_pct:.1} %",
            row.name,
            row.reduction_pct.unwrap()
        );
    }
}

#[test]
fn robust_shapers_lose_fewer_points_to_a_wrong_frequency() {
    let map = surveyed();
    let policy = Policy::from_profile(&profile().shaping);
    let kinds = [ShaperKind::Zv, ShaperKind::Zvd, ShaperKind::Ei];
    let (mut rig, setup) = (rig(), setup());
    let mut bench = Bench {
        rig: &mut rig,
        policy: &policy,
        setup: &setup,
    };
    let mut sweep = Vec::new();
    let errors = [-15.0, 0.0, 15.0];
    robustness(&mut bench, map, (&kinds, &errors), &mut sweep, &mut |_| {}).unwrap();
    let at = |k: ShaperKind, e: f64| {
        sweep
            .iter()
            .find(|s| s.shaper == k && s.error_pct == e)
            .unwrap()
            .mean_reduction_pct
    };
    let loss = |k: ShaperKind| (at(k, 0.0) - at(k, -15.0)).max(at(k, 0.0) - at(k, 15.0));
    assert!(
        loss(ShaperKind::Zvd) < loss(ShaperKind::Zv),
        "ZVD {} vs ZV {}",
        loss(ShaperKind::Zvd),
        loss(ShaperKind::Zv)
    );
    assert!(
        loss(ShaperKind::Ei) < loss(ShaperKind::Zv),
        "EI {} vs ZV {}",
        loss(ShaperKind::Ei),
        loss(ShaperKind::Zv)
    );
}

#[test]
fn moves_outside_the_map_are_refused() {
    let map = surveyed();
    let policy = Policy::from_profile(&profile().shaping);
    assert!(
        quell::schedule::chain_at(map, &[95.0, 99.0], &policy).is_ok(),
        "within the margin"
    );
    let mut narrow = policy;
    narrow.margin_deg = Some(2.0);
    assert!(quell::schedule::chain_at(map, &[95.0, 99.0], &narrow).is_err());
    let _ = rig().now();
}

#[test]
fn refinement_beats_the_paper_at_every_pose_within_30_trials() {
    let mut map = surveyed().clone();
    let p = profile();
    let policy = Policy::from_profile(&p.shaping);
    let mut rig = rig();
    let mut rows = table_of(&mut rig, &map, &policy);
    let band = (p.analysis.band_hz[0], p.analysis.band_hz[1]);
    let setup = setup();
    let mut bench = Bench {
        rig: &mut rig,
        policy: &policy,
        setup: &setup,
    };
    quell::method::experiment::refine_rows(
        &mut bench,
        &mut map,
        (band, 30),
        &mut rows,
        &mut |_| {},
    )
    .unwrap();
    let mut sum = 0.0;
    for (row, paper) in rows.iter().zip(PAPER) {
        let refined = row.refined_reduction_pct.unwrap();
        assert!(row.trials.unwrap() <= 30);
        assert!(
            refined >= paper.reduction_pct,
            "{}: {refined:.1} % < the paper's {} %",
            row.name,
            paper.reduction_pct
        );
        assert!(
            refined > row.reduction_pct.unwrap(),
            "{}: refinement made it worse",
            row.name
        );
        sum += refined;
    }
    assert!(sum / 3.0 >= 95.0, "mean {:.1} %", sum / 3.0);
    assert_eq!(map.corrections.len(), 3);
    // The corrections live in the map file and come back from it.
    let back = FrequencyMap::parse(&map.to_toml(), "m.toml").unwrap();
    assert_eq!(back.corrections, map.corrections);
}

#[test]
fn a_recorded_survey_replayed_yields_the_live_map() {
    use quell::recording::{Recorder, Recording};
    use quell::rig::recorded::Recorded;
    let p = profile();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("survey.mcap");
    let recorder = Recorder::create(&path, &p.name, &p.source, p.imu.rate_hz).unwrap();
    let mut recorded = Recorded::new(rig(), Some(recorder));
    let grid = vec![vec![0.0, 45.0, 90.0], vec![0.0, 45.0, 90.0]];
    let live = run(
        &mut recorded,
        &SurveyPlan::from_profile(&p, Some(grid)),
        |_| {},
    )
    .unwrap();
    recorded.finish().unwrap().unwrap();
    let recording = Recording::read(&path).unwrap();
    assert_eq!(recording.warning, None);
    let replayed = quell::method::survey::from_recording(&recording, &p, "replay".into()).unwrap();
    assert_eq!(replayed.nodes_recorded, 9);
    assert_eq!(replayed.map.nodes(), live.map.nodes(), "bit for bit");
    assert_eq!(replayed.map.meta.axes_deg, live.map.meta.axes_deg);
    assert_eq!(replayed.map.meta.window_s, live.map.meta.window_s);
    // Cut short: the nodes before the cut, the rest missing, no panic.
    let bytes = std::fs::read(&path).unwrap();
    let cut = Recording::parse(&bytes[..bytes.len() / 2], &path).unwrap();
    assert!(cut.warning.is_some());
    let partial = quell::method::survey::from_recording(&cut, &p, "cut".into()).unwrap();
    assert!(
        (3..9).contains(&partial.nodes_recorded),
        "{}",
        partial.nodes_recorded
    );
    let kept = partial
        .map
        .nodes()
        .iter()
        .zip(live.map.nodes())
        .filter(|(a, b)| a == b)
        .count();
    assert!(kept >= partial.nodes_recorded, "{kept}");
}
