//! `quell` / `quell tui`: the workbench on the profile's rig, in real time.

use std::io::IsTerminal;
use std::path::PathBuf;

use anyhow::anyhow;
use clap::Args;

use super::moves::load_map;
use super::{Failure, USAGE, bad_input};
use crate::profile::Profile;
use crate::recording::Recording;
use crate::rig::Pace;
use crate::theme::{Palette, Theme};
use crate::tui::app::App;
use crate::worker::Worker;

#[derive(Debug, Args)]
pub struct TuiArgs {
    /// Open the workbench with this frequency map (otherwise survey with S).
    #[arg(long, value_name = "MAP.toml")]
    map: Option<PathBuf>,
    /// Play a recording back in the workbench instead of driving a rig (its own profile unless
    /// --profile is given); moves are not sent anywhere.
    #[arg(long, value_name = "FILE.mcap")]
    replay: Option<PathBuf>,
}

pub fn run(args: &TuiArgs, profile: Option<&str>, theme: Option<&str>) -> Result<(), Failure> {
    if !std::io::stdout().is_terminal() {
        eprint!("{USAGE}");
        return Err(bad_input(anyhow!(
            "the workbench needs a terminal; use a subcommand above"
        )));
    }
    let theme = Theme::resolve(theme, Palette::detect()).map_err(|e| bad_input(anyhow!(e)))?;
    let recording = match &args.replay {
        Some(file) => Some((file, Recording::read(file).map_err(bad_input)?)),
        None => None,
    };
    let profile = match &recording {
        Some((file, r)) => super::recorded_profile(file, r, profile)?,
        None => Profile::resolve(profile).map_err(bad_input)?,
    };
    // The map before the rig: a bad map must not leave hardware switched on.
    let map = args
        .map
        .as_ref()
        .map(|p| load_map(p, &profile))
        .transpose()?;
    let map_warnings: Vec<String> = map
        .as_ref()
        .map(|m| m.warnings(&profile.name))
        .unwrap_or_default();
    let spawned = |e: std::io::Error| Failure::Runtime(e.into());
    let (app, worker) = match recording {
        None => {
            let rig = super::open_rig_paced(&profile, Pace::RealTime)?;
            let name = rig.describe();
            let worker = Worker::spawn(rig, profile.clone()).map_err(spawned)?;
            let mut app = App::new(profile, theme, name, map);
            if !map_warnings.is_empty() {
                app.message = format!("warning: {}", map_warnings.join("; "));
            }
            (app, worker)
        }
        Some((file, recording)) => {
            let status = crate::replay::ReplayStatus {
                t: 0.0,
                end_s: recording.samples.last().map_or(0.0, |s| s.t),
                speed: crate::replay::Speed::Times(1.0),
                paused: false,
                finished: false,
            };
            let warning = recording.warning.clone();
            let worker = Worker::spawn_replay(recording, profile.clone()).map_err(spawned)?;
            let name = format!("replay of {}", file.display());
            let mut app = App::new(profile, theme, name, map);
            app.replaying(status);
            if let Some(w) = warning {
                app.message = format!("warning: {w}");
            }
            (app, worker)
        }
    };
    crate::tui::run(app, worker).map_err(Failure::Runtime)
}
