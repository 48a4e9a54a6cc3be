//! `quell` / `quell tui`: the workbench on the profile's rig, in real time.

use std::io::IsTerminal;
use std::path::PathBuf;

use anyhow::anyhow;
use clap::Args;

use super::moves::load_map;
use super::{Failure, USAGE, bad_input};
use quell::map::FrequencyMap;
use quell::map::store::profile_map_path;
use quell::profile::Profile;
use quell::recording::Recording;
use quell::rig::Pace;
use quell::workbench::theme::{Palette, Theme};
use quell::workbench::tui::app::{App, Message};
use quell::workbench::worker::Worker;

#[derive(Debug, Args)]
pub struct TuiArgs {
    /// Open the workbench with this frequency map, and keep it there (Ctrl-S, and after every
    /// survey and edit); a file not there yet is made by the first save. Default: the
    /// profile's last map, $XDG_DATA_HOME/quell/maps/PROFILE.toml.
    #[arg(long, value_name = "MAP.toml")]
    map: Option<PathBuf>,
    /// Start without a map (the first survey is then saved over the profile's last map).
    #[arg(long, conflicts_with = "map")]
    no_map: bool,
    /// Play a recording back in the workbench instead of driving a rig (its own profile unless
    /// --profile is given); moves are not sent anywhere.
    #[arg(long, value_name = "FILE.mcap", conflicts_with = "learn")]
    replay: Option<PathBuf>,
    /// Start with learning on (`l` toggles it): each shaped jog move probes the modes, and
    /// the map learns from its IMU residual (as `quell move --learn`).
    #[arg(long)]
    learn: bool,
}

pub fn run(
    args: &TuiArgs,
    profile: Option<&str>,
    theme: Option<&str>,
    flags: &super::RigFlags,
) -> Result<(), Failure> {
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
    let (map, map_path) = start_map(args, &profile, recording.is_some())?;
    // From the rig's opening on, its notes go to the status bar, not over the screen.
    super::notes::hold();
    let ran = workbench(profile, theme, recording, map, map_path, args.learn, flags);
    super::notes::release();
    ran
}

/// The workbench on the rig (or the replay), once everything it starts from is checked.
fn workbench(
    profile: Profile,
    theme: Theme,
    recording: Option<(&PathBuf, Recording)>,
    map: Option<FrequencyMap>,
    map_path: Option<PathBuf>,
    learn: bool,
    flags: &super::RigFlags,
) -> Result<(), Failure> {
    let map_warnings: Vec<String> = map
        .as_ref()
        .map(|m| m.warnings(&profile.name))
        .unwrap_or_default();
    let spawned = |e: std::io::Error| Failure::Runtime(e.into());
    let (app, worker) = match recording {
        None => {
            let rig = flags.open(&profile, Pace::RealTime)?;
            let name = rig.describe();
            let worker = Worker::spawn(rig, profile.clone()).map_err(spawned)?;
            let mut app = App::new(profile, theme, name, map);
            if let Some(path) = &map_path {
                let shown = path.display();
                app.message = match &app.doc.map {
                    Some(_) => {
                        Message::info(format!("map: {shown} (saved there after every change)"))
                    }
                    None => Message::info(format!(
                        "no map yet: S surveys, and the map is kept in {shown}"
                    )),
                };
            }
            if !map_warnings.is_empty() {
                app.message = Message::warning(format!("warning: {}", map_warnings.join("; ")));
            }
            app.doc.path = map_path;
            if learn {
                app.toggle_learning();
            }
            (app, worker)
        }
        Some((file, recording)) => {
            let status = quell::workbench::worker::ReplayStatus {
                t: 0.0,
                end_s: recording.samples.last().map_or(0.0, |s| s.t),
                speed: quell::workbench::worker::Speed::Times(1.0),
                paused: false,
                finished: false,
            };
            let warning = recording.warning.clone();
            let worker = Worker::spawn_replay(recording, profile.clone()).map_err(spawned)?;
            let name = format!("replay of {}", file.display());
            let mut app = App::new(profile, theme, name, map);
            app.doc.path = map_path;
            app.replaying(status);
            if let Some(w) = warning {
                app.message = Message::warning(format!("warning: {w}"));
            }
            (app, worker)
        }
    };
    quell::workbench::tui::run(app, worker, &mut super::notes::drain).map_err(Failure::Runtime)
}

/// The map the workbench starts with, and where it keeps it: `--map` (loaded when it exists),
/// else the profile's last map in the data directory (not loaded by a replay, which shows the
/// recording's own map, nor with `--no-map`).
fn start_map(
    args: &TuiArgs,
    profile: &Profile,
    replay: bool,
) -> Result<(Option<FrequencyMap>, Option<PathBuf>), Failure> {
    if let Some(path) = &args.map {
        let map = if replay || path.exists() {
            Some(load_map(path, profile)?)
        } else {
            None
        };
        return Ok((map, Some(path.clone())));
    }
    let path = profile_map_path(&profile.name);
    let load = !(args.no_map || replay);
    let map = match &path {
        Some(p) if load && p.exists() => Some(load_map(p, profile).map_err(|f| {
            bad_input(anyhow!(
                "{}\n(this is the workbench's saved map of profile {}: --no-map starts \
                 without it, --map FILE with another)",
                super::chained(f.error()),
                profile.name
            ))
        })?),
        _ => None,
    };
    Ok((map, path))
}
