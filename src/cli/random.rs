//! `quell experiment --random N --seed S`: the random-move benchmark (see
//! `quell::method::benchmark`), raw against every schedule and shaper type.

use serde::Serialize;

use super::session::HeadlessRig;
use super::table::Table;
use super::{Failure, emit, json, move_failure};
use quell::map::FrequencyMap;
use quell::method::benchmark::{
    self, Learning, MoveResult, RandomMove, Summary, Variant, learn_first, random_moves, summarise,
};
use quell::method::experiment::{Bench, ExperimentError, Setup};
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
    /// With --learn-first.
    #[serde(skip_serializing_if = "Option::is_none")]
    learning: Option<Learning>,
}

/// The learning moves' seed, from the held-out one: other targets, the same for a seed.
fn learning_seed(seed: u64) -> u64 {
    seed ^ 0x5EED_1EA2
}

/// The moves for the profile's joints (two: the box is the paper's joint space).
pub(crate) fn moves_for(profile: &Profile, n: usize, seed: u64) -> Vec<RandomMove> {
    random_moves(&quell::rig::JointInfo::of_profile(profile), n, seed)
}

/// Runs the benchmark on `rig` with `map` (N moves, the seed, the learning moves first); the
/// finished moves are reported whatever stops it.
pub(crate) fn run(
    profile: &Profile,
    map: &FrequencyMap,
    policy: &Policy,
    rig: &mut HeadlessRig,
    (n, seed, learn): (usize, u64, Option<usize>),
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
    let mut bench = Bench {
        rig,
        policy,
        setup: &setup,
    };
    let work = benchmark::run(
        &mut bench,
        map,
        (&moves, &variants),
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
    .map_err(failure);
    let summary = summarise(&results, &variants);
    let mut learning = None;
    let work = match (work, learn) {
        (Ok(()), Some(m)) => {
            let default = Variant {
                schedule: policy.schedule,
                shaper: policy.kind,
                goal_steps: false,
            };
            let before = summary
                .iter()
                .find(|s| s.variant == default)
                .map_or(f64::NAN, |s| s.mean_reduction_pct);
            let learning_moves = moves_for(profile, m, learning_seed(seed));
            let mut learned = map.clone();
            learn_first(
                &mut bench,
                &mut learned,
                (&learning_moves, &results),
                before,
                &mut |i| progress.line(&format!("learning move {}/{m}", i + 1)),
            )
            .map(|l| learning = Some(l))
            .map_err(failure)
        }
        (work, _) => work,
    };
    let report = Report {
        seed,
        settle_band_mm: profile.analysis.settle_band_mm,
        summary,
        moves: results,
        learning,
    };
    emit(&if as_json {
        json(&report)?
    } else {
        render(&report)
    })?;
    work
}

fn failure(e: ExperimentError) -> Failure {
    match e {
        ExperimentError::Move(m) => move_failure(m),
        e @ ExperimentError::Schedule(_) => super::bad_input(e),
        other => Failure::Runtime(other.into()),
    }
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
    let learned = r
        .learning
        .as_ref()
        .and_then(|l| l.after.as_ref().map(|after| (l, after)))
        .map_or(String::new(), |(l, after)| {
            format!(
                "after {} learning moves (`move --learn`) on other random targets, {} {} on \
                 the same moves: mean {:.1} % (from {:.1} %), worst {:.1} %, median {:.1} %; \
                 the largest fall after one learning move {:.2} points\n",
                l.moves.len(),
                after.variant.schedule,
                after.variant.shaper,
                after.mean_reduction_pct,
                l.held_out_mean_pct.first().copied().unwrap_or(f64::NAN),
                after.worst_reduction_pct,
                after.median_reduction_pct,
                l.largest_drop_pts
            )
        });
    format!(
        "random moves (seed {}): residual reduction against the raw step (truth where the rig \
         has it, else the IMU)\n{}{learned}zv steps: the paper's ZV with its goals sent as steps (every \
         other row ramps them at the servos' full speed); T1 end: the mean period of the lowest \
         mode at the end pose; \
         move + settle: median time from the command's start until the tip stays within ±{} \
         mm\n",
        r.seed,
        t.render(),
        r.settle_band_mm
    )
}
