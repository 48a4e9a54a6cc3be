//! `quell sim`: the simulated arm's own view of itself (the oracle).

use anyhow::anyhow;
use clap::{Args, Subcommand};
use serde::Serialize;

use super::table::Table;
use super::{Failure, Pose, bad_input, emit, json};
use quell::models::arm::LinearMode;
use quell::profile::Profile;
use quell::rig::check_goal;
use quell::rig::sim::SimRig;
use quell::rig::{Pace, Rig};

#[derive(Debug, Args)]
pub struct SimArgs {
    #[command(subcommand)]
    command: SimCommand,
}

#[derive(Debug, Subcommand)]
enum SimCommand {
    /// The model's true modes at a pose, from its linearised equations (not from a simulation).
    Modes(ModesArgs),
}

#[derive(Debug, Args)]
struct ModesArgs {
    /// Joint angles in degrees, J1,J2 (the angles the servos hold).
    #[arg(long, allow_negative_numbers = true)]
    at: Pose,
    /// Print one JSON document instead of a table.
    #[arg(long)]
    json: bool,
}

#[derive(Debug, Serialize)]
struct ModesReport {
    pose_deg: Vec<f64>,
    /// Where the links actually rest: the pose with the gravity sag.
    sagged_deg: Vec<f64>,
    modes: Vec<LinearMode>,
}

#[allow(
    clippy::indexing_slicing,
    reason = "the simulated arm has two joints, and check_goal has checked the pose gives one angle per joint"
)]
pub fn run(args: &SimArgs, profile: Option<&str>) -> Result<(), Failure> {
    let profile = Profile::resolve(profile).map_err(bad_input)?;
    let rig = SimRig::new(&profile, Pace::AsFastAsPossible).ok_or_else(|| {
        bad_input(anyhow!(
            "profile '{}' is not a simulator profile",
            profile.name
        ))
    })?;
    match &args.command {
        SimCommand::Modes(m) => {
            let pose = m.at.radians();
            check_goal(rig.joints(), &pose).map_err(|e| bad_input(anyhow!("--at: {e}")))?;
            let q = [pose[0], pose[1]];
            let report = ModesReport {
                pose_deg: m.at.0.clone(),
                sagged_deg: rig
                    .arm()
                    .equilibrium(q)
                    .iter()
                    .map(|t| t.to_degrees())
                    .collect(),
                modes: rig.arm().modes(q),
            };
            emit(&if m.json {
                json(&report)?
            } else {
                render(&report)
            })
        }
    }
}

#[allow(
    clippy::indexing_slicing,
    reason = "a report of the two-joint simulated arm: two pose and two sag angles"
)]
fn render(r: &ModesReport) -> String {
    let out = format!(
        "modes at ({:.1}°, {:.1}°); the links sag to ({:.2}°, {:.2}°)\n",
        r.pose_deg[0], r.pose_deg[1], r.sagged_deg[0], r.sagged_deg[1]
    );
    let mut t = Table::new(["mode", "freq (Hz)", "damping ζ"]);
    for (i, m) in r.modes.iter().enumerate() {
        t.row([
            (i + 1).to_string(),
            format!("{:.4}", m.freq_hz),
            format!("{:.4}", m.damping),
        ]);
    }
    out + &t.render()
}
