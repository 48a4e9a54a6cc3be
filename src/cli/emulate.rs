//! `quell emulate`: the virtual Dynamixel bus, until SIGTERM or Ctrl-C.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use anyhow::{Context, anyhow};
use clap::Args;

use super::{Failure, bad_input};
use quell::emulate::coupled::{ImuFaults, SimCoupling};
use quell::emulate::fault::Fault;
use quell::emulate::{Emulator, servos_of};
use quell::profile::Profile;

#[derive(Debug, Args)]
pub struct EmulateArgs {
    /// Where the virtual port appears: a symlink to the pseudo-terminal (give it as --port).
    #[arg(long, value_name = "PATH")]
    link: PathBuf,
    /// Inject a fault: silent:ID (stops answering), crc:ID (corrupt CRC), hwerror:ID
    /// (hardware error, alert bit) or glitch:ID (one garbled status packet, then healthy),
    /// optionally @SECONDS after start. Repeatable.
    #[arg(long, value_name = "KIND:ID[@S]")]
    fault: Vec<Fault>,
    /// Write one JSON line per Sync Write (and per write, trip and fault) to this file.
    #[arg(long, value_name = "FILE")]
    log: Option<PathBuf>,
    /// Couple the servos to the built-in simulated flexible arm: its dynamics move them.
    #[arg(long)]
    sim: bool,
    /// With --sim: stream the simulated IMU as serial-bridge lines (raw counts) on a second
    /// virtual port, a symlink at PATH (the profile's [imu] port).
    #[arg(long, value_name = "PATH", requires = "sim")]
    imu_link: Option<PathBuf>,
    /// With --imu-link: the bridge streams for S seconds before its link appears; what nobody
    /// reads is queued up to S seconds old, as a bridge that was streaming before quell started.
    #[arg(long, value_name = "S", requires = "imu_link", default_value_t = 0.0)]
    imu_backlog_s: f64,
    /// With --imu-link: lose each IMU line with probability P (0 to 1, seeded: runs repeat).
    #[arg(long, value_name = "P", requires = "imu_link", default_value_t = 0.0)]
    imu_drop: f64,
    /// With --imu-link: from S seconds after start, the sensor is stuck: every line repeats the
    /// reading it had then (timestamps still advance), as a frozen sensor or a bridge that
    /// repeats its last value.
    #[arg(long, value_name = "S", requires = "imu_link")]
    imu_stuck: Option<f64>,
    /// Start servo ID standing at raw position RAW instead of its home (e.g. outside its joint
    /// limits, as an arm left bent by hand). Repeatable.
    #[arg(long, value_name = "ID:RAW", conflicts_with = "sim")]
    present: Vec<StartPosition>,
    /// Echo every byte quell sends back to it before any reply, as an RS-485 adapter with local
    /// echo, a loopback or a miswired half-duplex link does.
    #[arg(long)]
    echo: bool,
}

/// `--present ID:RAW`.
#[derive(Debug, Clone, Copy)]
struct StartPosition {
    id: u8,
    raw: i32,
}

impl std::str::FromStr for StartPosition {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let (id, raw) = s
            .split_once(':')
            .ok_or_else(|| format!("expected ID:RAW, got '{s}'"))?;
        let id = id
            .trim()
            .parse()
            .ok()
            .filter(|&id: &u8| id <= 252)
            .ok_or_else(|| format!("'{id}' is not a servo ID (0-252)"))?;
        let raw = raw
            .trim()
            .parse()
            .map_err(|_| format!("'{raw}' is not a raw position (counts)"))?;
        Ok(Self { id, raw })
    }
}

pub fn run(args: &EmulateArgs, profile: Option<&str>) -> Result<(), Failure> {
    // The servos of the paper's robot unless told otherwise.
    let profile = Profile::resolve(Some(profile.unwrap_or("bench"))).map_err(bad_input)?;
    let mut servos =
        servos_of(&profile).map_err(|e| bad_input(anyhow!("profile '{}': {e}", profile.name)))?;
    for p in &args.present {
        let servo = servos.iter_mut().find(|s| s.id() == p.id).ok_or_else(|| {
            bad_input(anyhow!(
                "--present: no servo with ID {} in profile '{}'",
                p.id,
                profile.name
            ))
        })?;
        servo.stand_at(p.raw);
    }
    for f in &args.fault {
        if !servos.iter().any(|s| s.id() == f.id) {
            return Err(bad_input(anyhow!(
                "--fault: no servo with ID {} in profile '{}'",
                f.id,
                profile.name
            )));
        }
    }
    // The link claimed first: a second emulator on a served link must leave everything alone.
    // It is made only when serving starts, so that a client never finds a bus that is not
    // answering yet.
    let (pty, mut link) = quell::emulate::claim(&args.link)
        .with_context(|| format!("virtual bus at {}", args.link.display()))
        .map_err(Failure::Runtime)?;
    let log = match &args.log {
        Some(path) => Some(Box::new(std::io::BufWriter::new(
            std::fs::File::create(path)
                .with_context(|| format!("cannot create the log {}", path.display()))
                .map_err(Failure::Runtime)?,
        )) as Box<dyn std::io::Write + Send>),
        None => None,
    };
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [
        signal_hook::consts::SIGTERM,
        signal_hook::consts::SIGINT,
        signal_hook::consts::SIGHUP,
    ] {
        signal_hook::flag::register(sig, stop.clone())
            .map_err(|e| Failure::Runtime(anyhow!("cannot handle signal {sig}: {e}")))?;
    }
    let ids: Vec<String> = servos
        .iter()
        .map(|s| {
            format!(
                "{} ({})",
                s.id(),
                quell::rig::dynamixel::control::model_name(s.model())
            )
        })
        .collect();
    let mut emulator = Emulator::new(servos, args.fault.clone(), log)
        .with_echo(args.echo)
        .with_baud(profile.rig.baud);
    if args.sim {
        emulator = emulator.with_sim(coupling(args, &profile)?);
    }
    eprintln!(
        "emulating servos {} on {}{} (Ctrl-C to stop)",
        ids.join(", "),
        args.link.display(),
        describe_sim(args)
    );
    let served = link
        .point_to(pty.slave_path())
        .and_then(|()| emulator.serve(&pty, &stop))
        .with_context(|| format!("virtual bus at {}", args.link.display()))
        .map_err(Failure::Runtime);
    if args.imu_link.is_some() {
        eprintln!(
            "IMU lines dropped (nobody reading): {}; lost on purpose (--imu-drop): {}",
            emulator.imu_dropped(),
            emulator.imu_lost()
        );
    }
    served
}

/// The simulated arm under the profile's servos, and its IMU pty if asked for.
fn coupling(args: &EmulateArgs, profile: &Profile) -> Result<SimCoupling, Failure> {
    let sim = Profile::resolve(Some("sim")).map_err(bad_input)?;
    let faults = ImuFaults {
        backlog_s: args.imu_backlog_s,
        drop: args.imu_drop,
        stuck_from_s: args.imu_stuck,
    };
    if let Some(s) = args.imu_stuck
        && !(s.is_finite() && s >= 0.0)
    {
        return Err(bad_input(anyhow!("--imu-stuck: {s} must be 0 s or more")));
    }
    for (name, value, ok) in [
        (
            "--imu-backlog-s",
            faults.backlog_s,
            (0.0..=60.0).contains(&faults.backlog_s),
        ),
        ("--imu-drop", faults.drop, (0.0..1.0).contains(&faults.drop)),
    ] {
        if !ok {
            return Err(bad_input(anyhow!(
                "{name}: {value} is out of range ({})",
                if name == "--imu-drop" {
                    "0 to below 1"
                } else {
                    "0 to 60 s"
                }
            )));
        }
    }
    SimCoupling::new(profile, &sim, args.imu_link.as_deref(), faults)
        .map_err(|e| Failure::Runtime(anyhow!("--sim: {e}")))
}

fn describe_sim(args: &EmulateArgs) -> String {
    match (&args.imu_link, args.sim) {
        (Some(imu), _) => format!(", moved by the simulated arm, its IMU on {}", imu.display()),
        (None, true) => ", moved by the simulated arm".into(),
        (None, false) => String::new(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    proptest::proptest! {
        #![proptest_config(crate::testing::proptest_cases(256))]
        /// `--present` from the command line: parsed or refused, never a panic.
        #[test]
        fn any_present_text_parses_or_is_refused(text in ".{0,30}") {
            if let Ok(p) = text.parse::<StartPosition>() {
                proptest::prop_assert!(p.id <= 252);
            }
        }

        #[test]
        fn written_start_positions_read_back(id in 0u8..=252, raw in proptest::num::i32::ANY) {
            let p: StartPosition = format!("{id}:{raw}").parse().unwrap();
            proptest::prop_assert_eq!((p.id, p.raw), (id, raw));
        }
    }
}
