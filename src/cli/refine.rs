//! `quell refine`: tune one move's chain from IMU data and store it in the map.

use std::path::PathBuf;

use anyhow::anyhow;
use clap::Args;
use serde::Serialize;

use super::moves::{load_map, refuse_outside_limits};
use super::output::{Files, write_map, write_map_back};
use super::session::HeadlessRig;
use super::terminal::shown;
use super::{Failure, Pose, bad_input, emit, first_failure, json};
use quell::method::refine::RefineError;
use quell::method::refine::{RefineSetup, refine};
use quell::profile::Profile;
use quell::rig::Rig;
use quell::schedule::{ChainMode, Policy};
use quell::shaping::ShaperKind;

#[derive(Debug, Args)]
pub struct RefineArgs {
    /// Target joint angles in degrees, J1,J2.
    #[arg(long, allow_hyphen_values = true)]
    to: Pose,
    /// Start joint angles in degrees (default: the profile's home).
    #[arg(long, allow_hyphen_values = true)]
    from: Option<Pose>,
    /// The frequency map the search starts from; the correction is stored in it.
    #[arg(long, value_name = "MAP.toml")]
    map: PathBuf,
    /// Where to write the corrected map (default: back into --map).
    #[arg(long, value_name = "MAP.toml")]
    out: Option<PathBuf>,
    /// Shaped moves the search may make.
    #[arg(long, default_value_t = 30)]
    trials: usize,
    /// Shaper type (default: the profile's).
    #[arg(long)]
    shaper: Option<ShaperKind>,
    /// Print one JSON document instead of a summary.
    #[arg(long)]
    json: bool,
}

#[derive(Debug, Serialize)]
struct Report {
    from_deg: Vec<f64>,
    to_deg: Vec<f64>,
    trials: usize,
    score_before_mm: f64,
    score_after_mm: f64,
    freq_factor: Vec<f64>,
    k0: Vec<f64>,
    modes: Vec<ChainMode>,
    /// Tip residual before and after, where the rig has a truth channel (not used to search).
    tip_before_mm: Option<f64>,
    tip_after_mm: Option<f64>,
    /// The tip residual before and after from the IMU alone (any rig), and the settling times.
    imu_before_mm: Option<f64>,
    imu_after_mm: Option<f64>,
    settle_before_s: Option<f64>,
    settle_after_s: Option<f64>,
    /// Trials whose IMU window lost samples (each made again once).
    lossy_trials: usize,
    /// Where the corrected map was written (none when writing it failed).
    map: Option<String>,
}

pub fn run(
    args: &RefineArgs,
    profile_spec: Option<&str>,
    flags: &super::RigFlags,
) -> Result<(), Failure> {
    let profile = Profile::resolve(profile_spec).map_err(bad_input)?;
    let most = quell::method::refine::MAX_TRIALS;
    if !(3..=most).contains(&args.trials) {
        return Err(bad_input(anyhow!(
            "--trials must be within 3–{most} (each is a shaped move on the arm), got {}",
            args.trials
        )));
    }
    // The corrected map goes back into --map unless --out says where: that one input may be
    // the output (it is read whole first, and replaced only by a complete map).
    let out = args.out.clone().unwrap_or_else(|| args.map.clone());
    let files = Files::new().profile(profile_spec);
    match &args.out {
        Some(out) => files.output("--out", Some(out)),
        None => files.read_back("--map", Some(&args.map)),
    }
    .check()?;
    super::refuse_without_imu(&profile)?;
    let mut map = load_map(&args.map, &profile)?;
    let policy = Policy::from_profile(&profile.shaping).with_kind(args.shaper.map(Into::into));
    let from_deg = args
        .from
        .as_ref()
        .map_or_else(|| profile.home_deg(), |p| p.0.clone());
    // What the search would refuse, refused before the rig is opened.
    refuse_outside_limits(&profile, &from_deg, &args.to.0)?;
    quell::method::plan::chain(&map, &args.to.0, &args.to.0, &policy, false)
        .map_err(|e| bad_input(anyhow!("{}: {e}", shown(&args.map.display().to_string()))))?;
    let mut rig = HeadlessRig::open(&profile, None, flags)?;
    let setup = RefineSetup {
        window_s: profile.analysis.window_s,
        control_rate_hz: profile.control.rate_hz,
        sample_rate_hz: rig.sample_rate_hz(),
        band: (profile.analysis.band_hz[0], profile.analysis.band_hz[1]),
        max_trials: args.trials,
        analysis: profile.analysis_config(),
    };
    let progress = super::progress::Progress::new("refine");
    let refined = refine(
        &mut rig,
        &map,
        &policy,
        &from_deg,
        &args.to.0,
        &setup,
        &mut |t| progress.line(&trial_line(t)),
    );
    let ending = rig.end();
    let refined = match refined {
        Ok(r) => r,
        Err(e) => {
            let e = match e {
                RefineError::Move(m) => super::move_failure(m),
                other => bad_input(other),
            };
            let kept = format!(
                "the refinement was not finished; {} was left as it was",
                shown(&out.display().to_string())
            );
            return ending.conclude(Err(e), &kept);
        }
    };
    let c = refined.correction.clone();
    map.set_correction(refined.correction);
    let written = match &args.out {
        Some(out) => write_map("--out", out, &map),
        None => write_map_back("--map", &out, &map),
    };
    let report = Report {
        from_deg,
        to_deg: args.to.0.clone(),
        trials: c.trials,
        score_before_mm: c.score_before_mm,
        score_after_mm: c.score_after_mm,
        freq_factor: c.freq_factor,
        k0: c.k0,
        modes: refined.modes,
        tip_before_mm: refined.tip_before_mm,
        tip_after_mm: refined.tip_after_mm,
        imu_before_mm: refined.imu_before_mm,
        imu_after_mm: refined.imu_after_mm,
        settle_before_s: refined.settle_before_s,
        settle_after_s: refined.settle_after_s,
        lossy_trials: refined.lossy_trials,
        map: written.is_ok().then(|| out.display().to_string()),
    };
    let emitted = emit(&if args.json {
        json(&report)?
    } else {
        render(&report)
    });
    ending.conclude(
        first_failure([written, emitted]),
        "the refinement's report is above",
    )
}

/// A trial's progress line: `trial k/N: IMU score S mm, best B mm`.
pub(crate) fn trial_line(t: &quell::method::refine::Trial) -> String {
    format!(
        "trial {}/{}: IMU score {:.2} mm, best {:.2} mm",
        t.trial, t.of, t.score_mm, t.best_mm
    )
}

#[allow(
    clippy::indexing_slicing,
    reason = "freq_factor holds one factor per mode of the result, the modes listed"
)]
fn render(r: &Report) -> String {
    let mut out = format!(
        "refined ({}) → ({}) in {} shaped moves: IMU score {:.2} → {:.2} mm",
        r.from_deg
            .iter()
            .map(|d| format!("{d:.0}°"))
            .collect::<Vec<_>>()
            .join(", "),
        r.to_deg
            .iter()
            .map(|d| format!("{d:.0}°"))
            .collect::<Vec<_>>()
            .join(", "),
        r.trials,
        r.score_before_mm,
        r.score_after_mm
    );
    if let (Some(a), Some(b)) = (r.imu_before_mm, r.imu_after_mm) {
        out += &format!("; tip (IMU) {a:.1} → {b:.1} mm");
    }
    if let (Some(a), Some(b)) = (r.tip_before_mm, r.tip_after_mm) {
        out += &format!(" (truth {a:.1} → {b:.1} mm)");
    }
    if let (Some(a), Some(b)) = (r.settle_before_s, r.settle_after_s) {
        out += &format!("; settles in {a:.1} → {b:.1} s");
    }
    out += "\n";
    if r.lossy_trials > 0 {
        out += &format!(
            "warning: {} trial(s) lost IMU samples and were made again\n",
            r.lossy_trials
        );
    }
    for (k, m) in r.modes.iter().enumerate() {
        out += &format!(
            "  mode {}: {:.4} Hz (×{:.4} of the map), k0 {:.3}\n",
            k + 1,
            m.freq_hz,
            r.freq_factor[k],
            m.k0
        );
    }
    match &r.map {
        Some(path) => out + &format!("correction stored in {}\n", shown(path)),
        None => out + "correction not stored: the map could not be written\n",
    }
}
