//! `quell experiment --random N --seed S`: the random-move benchmark (see
//! `quell::method::benchmark`), raw against every schedule and shaper type.

use serde::Serialize;

use super::session::Session;
use super::table::Table;
use super::{Failure, emit, json, move_failure};
use quell::map::FrequencyMap;
use quell::method::benchmark::{
    MoveResult, RandomMove, Summary, Variant, random_moves, run_into, summarise,
};
use quell::method::experiment::{ExperimentError, Setup};
use quell::profile::Profile;
use quell::rig::Rig;
use quell::schedule::{Policy, Schedule, ShaperType};
use quell::shaping::ShaperKind;

/// The paper's design as it sent it (end-pose ZV, its goals as steps), then every schedule with
/// every shaper type on quell's full-speed ramp.
pub(crate) fn all_variants() -> Vec<Variant> {
    let kinds = [
        ShaperType::Fixed(ShaperKind::Zv),
        ShaperType::Fixed(ShaperKind::Mzv),
        ShaperType::Fixed(ShaperKind::Zvd),
        ShaperType::Fixed(ShaperKind::Ei),
        ShaperType::Auto,
    ];
    let papers = Variant {
        schedule: Schedule::EndPose,
        shaper: ShaperType::Fixed(ShaperKind::Zv),
        goal_steps: true,
    };
    std::iter::once(papers)
        .chain(
            [Schedule::EndPose, Schedule::Path]
                .into_iter()
                .flat_map(|schedule| {
                    kinds.into_iter().map(move |shaper| Variant {
                        schedule,
                        shaper,
                        goal_steps: false,
                    })
                }),
        )
        .collect()
}

#[derive(Debug, Serialize)]
struct Report {
    seed: u64,
    /// The band the settling times are taken in, mm.
    settle_band_mm: f64,
    summary: Vec<Summary>,
    moves: Vec<MoveResult>,
}

/// The moves for the profile's joints (two: the box is the paper's joint space).
pub(crate) fn moves_for(profile: &Profile, n: usize, seed: u64) -> Vec<RandomMove> {
    random_moves(&quell::rig::JointInfo::of_profile(profile), n, seed)
}

/// Runs the benchmark on `rig` with `map`; the finished moves are reported whatever stops it.
pub(crate) fn run(
    profile: &Profile,
    map: &FrequencyMap,
    policy: &Policy,
    rig: &mut Session,
    n: usize,
    seed: u64,
    as_json: bool,
) -> Result<(), Failure> {
    let setup = Setup {
        window_s: profile.analysis.window_s,
        control_rate_hz: profile.control.rate_hz,
        sample_rate_hz: rig.sample_rate_hz(),
        analysis: profile.analysis_config(),
    };
    let moves = moves_for(profile, n, seed);
    let variants = all_variants();
    let progress = super::progress::Progress::new("experiment");
    let mut results = Vec::new();
    let work = run_into(
        rig,
        map,
        policy,
        &setup,
        &moves,
        &variants,
        &mut results,
        &mut |i, r| {
            progress.line(&format!(
                "random move {}/{}: ({}) → ({})",
                i + 1,
                moves.len(),
                degrees(&r.motion.from_deg),
                degrees(&r.motion.to_deg)
            ))
        },
    )
    .map_err(|e| match e {
        ExperimentError::Move(m) => move_failure(m),
        e @ ExperimentError::Schedule(_) => super::bad_input(e),
        other => Failure::Runtime(other.into()),
    });
    let report = Report {
        seed,
        settle_band_mm: profile.analysis.settle_band_mm,
        summary: summarise(&results, &variants),
        moves: results,
    };
    emit(&if as_json {
        json(&report)?
    } else {
        render(&report)
    })?;
    work
}

fn degrees(deg: &[f64]) -> String {
    deg.iter()
        .map(|d| format!("{d:.1}°"))
        .collect::<Vec<_>>()
        .join(", ")
}

fn render(r: &Report) -> String {
    let mut t = Table::new([
        "schedule",
        "shaper",
        "moves",
        "mean",
        "worst",
        "median",
        "IMU mean",
        "penalty",
        "T1 end",
        "move + settle",
        "raw",
    ]);
    let cell = |v: f64, unit: &str| {
        if v.is_finite() {
            format!("{v:.1} {unit}")
        } else {
            "–".into()
        }
    };
    let settle = |v: Option<f64>| v.map_or("–".into(), |s| format!("{s:.1} s"));
    for s in &r.summary {
        t.row([
            s.variant.schedule.to_string(),
            if s.variant.goal_steps {
                format!("{} steps", s.variant.shaper)
            } else {
                s.variant.shaper.to_string()
            },
            s.moves.to_string(),
            cell(s.mean_reduction_pct, "%"),
            cell(s.worst_reduction_pct, "%"),
            cell(s.median_reduction_pct, "%"),
            cell(s.imu_mean_reduction_pct, "%"),
            format!("{:.3} s", s.mean_time_penalty_s),
            format!("{:.3} s", s.mean_end_period_s),
            settle(s.median_settle_s),
            settle(s.raw_median_settle_s),
        ]);
    }
    format!(
        "random moves (seed {}): residual reduction against the raw step (truth where the rig \
         has it, else the IMU)\n{}zv steps: the paper's ZV with its goals sent as steps (every \
         other row ramps them at the servos' full speed); T1 end: the mean period of the lowest \
         mode at the end pose; \
         move + settle: median time from the command's start until the tip stays within ±{} \
         mm\n",
        r.seed,
        t.render(),
        r.settle_band_mm
    )
}
