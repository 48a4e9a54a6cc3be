//! `quell serve`: one long-running process that owns the rig and shapes every motion other
//! software sends it (the drone's mission software, a ROS 2 bridge, a script), from the map,
//! within the profile's limits and the workbench's safety rules. The protocol is JSON lines on
//! stdin/stdout and on a Unix socket (see README, Operation).

mod clients;
mod protocol;
mod service;

use std::path::PathBuf;

use anyhow::anyhow;
use clap::{Args, ValueEnum};

use super::moves::load_map;
use super::output::Files;
use super::session::HeadlessRig;
use super::{Failure, bad_input, recording_path};
use quell::profile::{Profile, RigKind};
use quell::rig::Pace;

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum PaceArg {
    /// Rig time follows the wall clock (hardware always does).
    Real,
    /// The simulator as fast as it runs: for tests and what-ifs.
    Fast,
}

#[derive(Debug, Args)]
pub struct ServeArgs {
    /// Shape every motion from this frequency map (without it, motions are raw).
    #[arg(long, value_name = "MAP.toml")]
    map: Option<PathBuf>,
    /// Also listen on this Unix socket: each connection a client, one moving at a time.
    #[arg(long, value_name = "PATH")]
    socket: Option<PathBuf>,
    /// real (default) or fast (the simulator only).
    #[arg(long, value_enum, default_value = "real")]
    pace: PaceArg,
    /// Learn from every shaped move's IMU residual into --map (saved every --save-every
    /// learning moves, and at the end).
    #[arg(long, requires = "map")]
    learn: bool,
    /// With --learn: save the map after this many learning moves.
    #[arg(long, value_name = "N", default_value_t = 5, requires = "learn")]
    save_every: usize,
    /// Record the whole session (MCAP), replayable in the workbench.
    #[arg(long, value_name = "FILE.mcap")]
    record: Option<PathBuf>,
    /// Print the requests' JSON Schemas, one a line, and exit.
    #[arg(long)]
    schemas: bool,
}

pub fn run(
    args: &ServeArgs,
    profile_spec: Option<&str>,
    flags: &super::RigFlags,
) -> Result<(), Failure> {
    if args.schemas {
        for schema in protocol::request_schemas() {
            println!("{schema}");
        }
        return Ok(());
    }
    let profile = Profile::resolve(profile_spec).map_err(bad_input)?;
    let pace = match (args.pace, profile.rig.kind) {
        (PaceArg::Real, _) => Pace::RealTime,
        (PaceArg::Fast, RigKind::Sim) => Pace::AsFastAsPossible,
        (PaceArg::Fast, _) => {
            return Err(bad_input(anyhow!(
                "--pace fast runs the simulator only: profile '{}' drives hardware, in real time",
                profile.name
            )));
        }
    };
    if args.save_every == 0 {
        return Err(bad_input(anyhow!("--save-every: at least 1")));
    }
    // Everything that can be refused is refused before the rig is opened (on hardware,
    // opening it switches the torque on).
    let record = recording_path(args.record.as_deref());
    Files::new()
        .profile(profile_spec)
        .map("--map", args.map.as_deref(), args.learn)
        .recording("--record", record.as_deref())
        .check()?;
    if args.learn && !profile.has_imu() {
        return Err(bad_input(anyhow!(
            "--learn learns from the IMU, and this rig has none (profile '{}')",
            profile.name
        )));
    }
    let map = args
        .map
        .as_deref()
        .map(|p| load_map(p, &profile))
        .transpose()?;
    let (inbox_tx, inbox) = crossbeam_channel::bounded(1024);
    let socket = args
        .socket
        .as_deref()
        .map(|p| clients::Socket::listen(p, &inbox_tx))
        .transpose()
        .map_err(bad_input)?;
    let mut rig = HeadlessRig::open_paced(&profile, record.as_deref(), flags, pace)?;
    rig.note_map(map.as_ref());
    clients::stdio(&inbox_tx).map_err(|e| Failure::Runtime(e.into()))?;
    drop(inbox_tx);
    let cfg = service::Config {
        profile,
        map,
        map_path: args.map.clone(),
        learn_every: args.learn.then_some(args.save_every),
        pace,
        stdin_ends: socket.is_none(),
        socket: args.socket.clone(),
    };
    let outcome = service::Service::new(rig, cfg, inbox).run();
    drop(socket);
    let ending = outcome.rig.end();
    let kept = match outcome.end {
        service::End::Output => "the events since stdout stalled were not delivered",
        _ => "the service's events are above",
    };
    let work = match (outcome.failure, &outcome.end) {
        (Some(e), _) => Err(Failure::Runtime(e)),
        (None, service::End::Recording) => Err(Failure::Runtime(anyhow!(
            "the recording failed; the arm stopped after the motion in progress"
        ))),
        (None, service::End::Output) => Err(Failure::Runtime(anyhow!(
            "stdout is not read: its events would have grown without bound; the arm holds \
             where the motion in progress stopped"
        ))),
        (None, _) => Ok(()),
    };
    ending.conclude_service(work, kept)
}
