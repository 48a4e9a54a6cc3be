//! The command line: argument parsing, dispatch, exit status and error reporting.
//!
//! Exit status: 0 success, 1 a runtime failure, 2 bad usage or bad input. Errors go to stderr
//! as `error: …` with their cause chain.

mod analyze;
mod emulate;
mod experiment;
mod export;
mod moves;
mod notes;
mod output;
mod profiles;
mod progress;
mod random;
mod refine;
mod report;
mod serve;
mod session;
mod shaper;
mod sim;
mod survey;
mod table;
mod terminal;
mod tui;

use std::io::Write;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// quell: input shaping for flexible robot arms, tuned from measured vibration.
#[derive(Debug, Parser)]
#[command(name = "quell", version, about, long_about = None)]
pub struct Cli {
    /// Rig profile: a name (./profiles/NAME.toml, then $XDG_CONFIG_HOME/quell/profiles, then
    /// the built-in sim, bench, bench-sim; see `quell profiles`) or a path to a .toml.
    #[arg(long, global = true, value_name = "NAME|PATH")]
    profile: Option<String>,
    /// Workbench theme: dark (default), light, high-contrast, mono, or a path to a .toml.
    #[arg(long, global = true, value_name = "NAME|PATH")]
    theme: Option<String>,
    /// Serial port of the servo bus, instead of the profile's `[rig] port`.
    #[arg(long, global = true, value_name = "PATH")]
    port: Option<String>,
    /// Serial port of the IMU bridge, instead of the profile's `[imu] port`.
    #[arg(long, global = true, value_name = "PATH")]
    imu_port: Option<String>,
    /// Hardware: drive a joint that stands outside its limits slowly back inside at start-up
    /// (without it, quell refuses and leaves torque off).
    #[arg(long, global = true)]
    recover: bool,
    /// No progress lines on stderr (warnings and errors are still told).
    #[arg(long, global = true)]
    quiet: bool,
    #[command(flatten)]
    workbench: tui::TuiArgs,
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// The interactive workbench (what `quell` alone opens).
    Tui(tui::TuiArgs),
    /// Design a shaper (or a chain, one per frequency): impulses, time penalty, robustness.
    Shaper(shaper::ShaperArgs),
    /// Find the vibration modes (frequency, damping, amplitude) in a recording or an IMU CSV.
    Analyze(analyze::AnalyzeArgs),
    /// Write a recording's streams as CSV (the IMU in Klipper's layout).
    Export(export::ExportArgs),
    /// Make one raw or shaped step on the rig and measure its residual vibration.
    Move(moves::MoveArgs),
    /// Survey a grid of poses: a raw step into each, the modes there, the frequency map.
    Survey(survey::SurveyArgs),
    /// The paper's experiment: raw and shaped moves to poses A, B, C, beside its Table I.
    Experiment(experiment::ExperimentArgs),
    /// Tune one move's chain from IMU data (beyond the paper) and store it in the map.
    Refine(refine::RefineArgs),
    /// One self-contained HTML page (inline SVG) of a recording, a map or an experiment:
    /// heatmaps, Table I, every move's traces and spectra, the robustness sweep.
    Report(report::ReportArgs),
    /// The simulated arm itself: its true modes at a pose.
    Sim(sim::SimArgs),
    /// A shaping service other software drives: JSON lines on stdin/stdout (and a Unix
    /// socket); every move and trajectory it is sent is shaped from the map, within limits.
    Serve(serve::ServeArgs),
    /// The profiles `--profile NAME` finds: name, rig kind and where, in lookup order.
    Profiles(profiles::ProfilesArgs),
    /// A virtual Dynamixel bus on a pseudo-terminal: the profile's servos, for trying the
    /// hardware path (and testing it) without hardware.
    Emulate(emulate::EmulateArgs),
}

/// A failed command, classified by whose fault it is.
#[derive(Debug)]
pub enum Failure {
    /// Bad usage or bad input: exit 2.
    Input(anyhow::Error),
    /// Something failed while running: exit 1.
    Runtime(anyhow::Error),
}

impl Failure {
    fn code(&self) -> u8 {
        match self {
            Failure::Input(_) => 2,
            Failure::Runtime(_) => 1,
        }
    }

    fn error(&self) -> &anyhow::Error {
        match self {
            Failure::Input(e) | Failure::Runtime(e) => e,
        }
    }

    fn into_error(self) -> anyhow::Error {
        match self {
            Failure::Input(e) | Failure::Runtime(e) => e,
        }
    }
}

/// An error and its causes on one line, as `{:#}` prints them, except that a cause the text
/// before it already quotes is not repeated: the rig's errors quote the errors they keep as
/// their source ("IMU MPU6050 on …: cannot read FIFO_R_W (Remote I/O error (os error 121))").
pub(crate) fn chained(e: &anyhow::Error) -> String {
    let mut text = String::new();
    for cause in e.chain() {
        let part = cause.to_string();
        if text.is_empty() {
            text = part;
        } else if !text.contains(&part) {
            text.push_str(": ");
            text.push_str(&part);
        }
    }
    text
}

/// Marks an error as the input's fault.
pub(crate) fn bad_input(e: impl Into<anyhow::Error>) -> Failure {
    Failure::Input(e.into())
}

/// Writes a command's output; a closed pipe (`quell … | head`) is not an error.
pub(crate) fn emit(text: &str) -> Result<(), Failure> {
    let mut out = std::io::stdout().lock();
    match out.write_all(text.as_bytes()).and_then(|()| out.flush()) {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => Err(Failure::Runtime(
            anyhow::Error::new(e).context("cannot write to stdout"),
        )),
        _ => Ok(()),
    }
}

/// The first failure of several, the others told as warnings: a command that failed in more
/// than one way (the survey cut short, then the map unwritable) hides none of them.
pub(crate) fn first_failure(
    results: impl IntoIterator<Item = Result<(), Failure>>,
) -> Result<(), Failure> {
    let mut first = Ok(());
    for r in results {
        match (&first, r) {
            (Ok(()), Err(e)) => first = Err(e),
            (Err(_), Err(e)) => {
                let text = chained(e.error());
                eprintln!("warning: {}", terminal::message(&text));
            }
            (_, Ok(())) => {}
        }
    }
    first
}

/// Serialises a report as pretty JSON with a trailing newline.
pub(crate) fn json(value: &impl serde::Serialize) -> Result<String, Failure> {
    serde_json::to_string_pretty(value)
        .map(|s| s + "\n")
        .map_err(|e| Failure::Runtime(e.into()))
}

pub(crate) const USAGE: &str = "\
quell tunes input shapers for flexible robot arms from measured vibration.

`quell` alone opens the workbench in a terminal; everything it does also runs headless:

  quell shaper --type zv --freq 1.9,3.8 --damping 0.02     design a shaper chain
  quell shaper --type ei --freq 1.9 --bode 0.1:10:50         ... with its Bode magnitude
  quell analyze recording.csv --modes 2                     find modes in an IMU CSV
  quell move --to 45,45                                      a raw step on the simulated arm
  quell move --to 45,45 --freq 1.78,4.43 --damping 0.02      ... through a ZV chain
  quell survey --out map.toml                                the paper's 16-pose survey
  quell move --to 45,45 --map map.toml                        shaped from the map at the target
  quell experiment                                           the paper's Table I, and ours
  quell refine --to 75,60 --map map.toml                      tune one move from IMU data
  quell sim modes --at 45,60                                 the simulated arm's true modes
  quell --replay recordings/survey-3x3.mcap                  play a recording in the workbench
  quell survey --from-recording recordings/survey-3x3.mcap   its map, analysed again offline
  quell emulate --link /tmp/quell-bus                        a virtual Dynamixel bus, then:
  quell --profile bench --port /tmp/quell-bus move --to 30,30   the hardware path on it
  quell emulate --link /tmp/quell-bus                        a virtual servo bus to try:
  quell --profile bench --port /tmp/quell-bus move --to 10,10  ... the hardware path on it

Add --json to any command for a machine-readable report; quell help <command> for options.
";

/// Parses the command line, runs it and turns the outcome into an exit status.
pub fn main() -> ExitCode {
    let cli = Cli::parse();
    notes::install();
    let rig = RigFlags {
        port: cli.port.clone(),
        imu_port: cli.imu_port.clone(),
        recover: cli.recover,
    };
    progress::set_quiet(cli.quiet);
    let outcome = match cli.command {
        None => tui::run(
            &cli.workbench,
            cli.profile.as_deref(),
            cli.theme.as_deref(),
            &rig,
        ),
        Some(Command::Tui(args)) => {
            tui::run(&args, cli.profile.as_deref(), cli.theme.as_deref(), &rig)
        }
        Some(Command::Shaper(args)) => shaper::run(&args),
        Some(Command::Analyze(args)) => analyze::run(&args),
        Some(Command::Export(args)) => export::run(&args),
        Some(Command::Report(args)) => {
            report::run(&args, cli.profile.as_deref(), cli.theme.as_deref())
        }
        Some(Command::Move(args)) => moves::run(&args, cli.profile.as_deref(), &rig),
        Some(Command::Survey(args)) => survey::run_cli(&args, cli.profile.as_deref(), &rig),
        Some(Command::Experiment(args)) => experiment::run(&args, cli.profile.as_deref(), &rig),
        Some(Command::Refine(args)) => refine::run(&args, cli.profile.as_deref(), &rig),
        Some(Command::Sim(args)) => sim::run(&args, cli.profile.as_deref()),
        Some(Command::Serve(args)) => serve::run(&args, cli.profile.as_deref(), &rig),
        Some(Command::Profiles(args)) => profiles::run(&args),
        Some(Command::Emulate(args)) => emulate::run(&args, cli.profile.as_deref()),
    };
    match outcome {
        Ok(()) => ExitCode::SUCCESS,
        Err(failure) => {
            // Names and file contents quoted in errors come from outside: escaped and capped.
            let text = chained(failure.error());
            eprintln!("error: {}", terminal::message(&text));
            ExitCode::from(failure.code())
        }
    }
}

/// Refuses a measuring command (survey, experiment, refine) on a rig without an IMU before the
/// rig is opened: on hardware, opening it switches the torque on.
pub(crate) fn refuse_without_imu(profile: &quell::profile::Profile) -> Result<(), Failure> {
    if !profile.has_imu() {
        return Err(bad_input(quell::method::moves::MoveError::NoImu));
    }
    Ok(())
}

/// The global flags that decide how a command opens its rig (`--port`, `--imu-port`,
/// `--recover`), read once from the command line and passed to every command that opens one.
#[derive(Debug, Clone, Default)]
pub(crate) struct RigFlags {
    /// The servo bus, instead of the profile's `[rig] port`.
    port: Option<String>,
    /// The serial IMU bridge, instead of the profile's `[imu] port`.
    imu_port: Option<String>,
    /// A joint found outside its limits is driven back inside rather than refused.
    recover: bool,
}

impl RigFlags {
    /// The rig a profile describes (`quell::rig::open`), with these flags; `pace` applies to
    /// the simulator (hardware runs in real time). A profile the rig cannot run safely is bad
    /// input (exit 2); a device missing, silent or wrong is a runtime failure (exit 1).
    pub(crate) fn open(
        &self,
        profile: &quell::profile::Profile,
        pace: quell::rig::Pace,
    ) -> Result<Box<dyn quell::rig::Rig + Send>, Failure> {
        let with_imu_port = self.with_imu_port(profile)?;
        let profile = with_imu_port.as_ref().unwrap_or(profile);
        quell::rig::open::open(profile, self.options(pace)).map_err(|e| match e {
            quell::rig::RigError::Profile(_) => bad_input(e),
            e => Failure::Runtime(e.into()),
        })
    }

    /// The library's options for opening a rig at `pace`.
    fn options(&self, pace: quell::rig::Pace) -> quell::rig::open::Options<'_> {
        use quell::rig::dynamixel::servos::OutsideLimits;
        quell::rig::open::Options {
            pace,
            port: self.port.as_deref(),
            outside_limits: if self.recover {
                OutsideLimits::Recover
            } else {
                OutsideLimits::Refuse
            },
        }
    }

    /// The profile with `--imu-port` in place of its IMU port (`None`: no `--imu-port`, the
    /// profile as it is); refused where the profile has no serial IMU bridge to move.
    fn with_imu_port(
        &self,
        profile: &quell::profile::Profile,
    ) -> Result<Option<quell::profile::Profile>, Failure> {
        let Some(port) = &self.imu_port else {
            return Ok(None);
        };
        if profile.rig.kind != quell::profile::RigKind::Dynamixel
            || profile.imu.kind != quell::profile::ImuKind::Serial
        {
            return Err(bad_input(anyhow::anyhow!(
                "--imu-port names a serial IMU bridge, and profile '{}' has none (its \
                 [imu] kind is not \"serial\" on a dynamixel rig)",
                profile.name,
            )));
        }
        let mut changed = profile.clone();
        changed.imu.port = Some(port.clone());
        Ok(Some(changed))
    }
}

/// The file `--record` names (`-` or an empty value: the default name under `recordings/`).
pub(crate) fn recording_path(record: Option<&std::path::Path>) -> Option<std::path::PathBuf> {
    record.map(|path| {
        if path.as_os_str().is_empty() || path == std::path::Path::new("-") {
            quell::recording::default_path()
        } else {
            path.to_owned()
        }
    })
}

/// The rig a profile describes, opened with `flags`, recording to `record` where `--record`
/// asks for it (see [`recording_path`]).
pub(crate) fn open_recorded_rig(
    profile: &quell::profile::Profile,
    record: Option<&std::path::Path>,
    flags: &RigFlags,
    pace: quell::rig::Pace,
) -> Result<quell::rig::recorded::Recorded<Box<dyn quell::rig::Rig + Send>>, Failure> {
    let rig = flags.open(profile, pace)?;
    let recorder = match recording_path(record) {
        None => None,
        Some(path) => {
            let r = quell::recording::Recorder::create(
                &path,
                &profile.name,
                &profile.source,
                rig.sample_rate_hz(),
            )
            .map_err(|e| Failure::Runtime(e.into()))?;
            eprintln!(
                "recording to {}",
                terminal::shown(&path.display().to_string())
            );
            Some(r)
        }
    };
    Ok(quell::rig::recorded::Recorded::new(rig, recorder))
}

/// Closes a command's recording; a write failure on the way, or in closing, is the command's
/// failure (exit 1). Call it once the command's outputs are written: the recording's failure
/// must not cost them.
pub(crate) fn finish_recording<R: quell::rig::Rig>(
    rig: &mut quell::rig::recorded::Recorded<R>,
) -> Result<(), Failure> {
    rig.close().map_err(|e| Failure::Runtime(e.into()))
}

/// The profile to read a recording with: the one recorded in it, unless `--profile` names one
/// (or the file has none).
pub(crate) fn recorded_profile(
    file: &std::path::Path,
    recording: &quell::recording::Recording,
    spec: Option<&str>,
) -> Result<quell::profile::Profile, Failure> {
    match (spec, recording.profile()) {
        (None, Some((name, toml))) => {
            let origin = format!("{} (profile '{name}')", file.display());
            quell::profile::Profile::parse(toml, &origin).map_err(bad_input)
        }
        (spec, _) => quell::profile::Profile::resolve(spec).map_err(bad_input),
    }
}

/// A failed move: the request's fault (exit 2) or the rig's (exit 1).
pub(crate) fn move_failure(e: quell::method::moves::MoveError) -> Failure {
    if e.is_bad_input() {
        bad_input(e)
    } else {
        Failure::Runtime(e.into())
    }
}

/// Parses `LO:HI` (a frequency band in Hz).
pub(crate) fn parse_band(s: &str) -> Result<(f64, f64), String> {
    let parts: Vec<&str> = s.split(':').collect();
    let [lo, hi] = parts.as_slice() else {
        return Err(format!("expected LO:HI in Hz, got '{s}'"));
    };
    let number = |v: &str| {
        v.trim()
            .parse::<f64>()
            .map_err(|_| format!("'{v}' is not a number"))
    };
    let (lo, hi) = (number(lo)?, number(hi)?);
    if !(lo.is_finite() && hi.is_finite() && lo > 0.0 && hi > lo) {
        return Err(format!("band {lo}:{hi} must satisfy 0 < LO < HI"));
    }
    Ok((lo, hi))
}

/// Joint angles in degrees, written `J1,J2[,…]`.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Pose(pub Vec<f64>);

impl std::str::FromStr for Pose {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        parse_angles(s).map(Pose)
    }
}

/// Characters of a command-line value an error quotes (the rest is counted).
const SHOWN_VALUE_CHARS: usize = 40;

/// A comma-separated list of angles in degrees.
pub(crate) fn parse_angles(s: &str) -> Result<Vec<f64>, String> {
    s.split(',')
        .map(|v| {
            match v.trim().parse::<f64>() {
                Ok(x) if x.is_finite() => Ok(x),
                // 1e309, or 309 digits: a number, but beyond any angle.
                Ok(x) if x.is_infinite() => Err(format!(
                    "'{}' is too large to be an angle in degrees",
                    quell::input::escaped(v.trim(), SHOWN_VALUE_CHARS)
                )),
                _ => Err(format!(
                    "'{}' is not an angle in degrees",
                    quell::input::escaped(v, SHOWN_VALUE_CHARS)
                )),
            }
        })
        .collect()
}

impl Pose {
    pub fn radians(&self) -> Vec<f64> {
        self.0.iter().map(|d| d.to_radians()).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn a_cause_the_message_quotes_is_printed_once() {
        let lost = quell::rig::RigError::Bus {
            who: "servo 2 (elbow)".into(),
            source: quell::rig::dynamixel::BusError::Timeout {
                id: 2,
                after_ms: 50,
            },
            hint: "",
        };
        let e = anyhow::Error::new(lost).context("survey");
        assert_eq!(
            chained(&e),
            "survey: servo 2 (elbow): no response (timed out after 50 ms)"
        );
        // A cause the message does not quote is told, as `{:#}` does.
        let e = anyhow::Error::new(std::io::Error::other("disk full")).context("cannot write");
        assert_eq!(chained(&e), format!("{e:#}"));
    }

    #[test]
    fn the_command_line_is_well_formed() {
        use clap::CommandFactory;
        super::Cli::command().debug_assert();
    }

    #[test]
    fn negative_lists_are_values_not_flags() {
        let cli = Cli::try_parse_from(["quell", "move", "--to", "-5,5", "--from", "-5,0"]).unwrap();
        let Some(Command::Move(_)) = cli.command else {
            panic!("not a move");
        };
        assert!(Cli::try_parse_from(["quell", "move", "--to", "5,5", "--window", "-1"]).is_ok());
        assert!(Cli::try_parse_from(["quell", "refine", "--to", "-5,5", "--map", "m"]).is_ok());
    }

    /// Pieces of command lines: flags, numbers, lists, separators and junk.
    fn word() -> impl Strategy<Value = String> {
        prop_oneof![
            prop::sample::select(vec![
                "move",
                "survey",
                "experiment",
                "refine",
                "--to",
                "--from",
                "--window",
                "--freq",
                "--damping",
                "--k0",
                "--grid",
                "--out",
                "--record",
                "--map",
                "--json",
                "--trials",
                "--",
                "-",
                "-5",
                "-1,-2",
                "5,5",
                "0,30;0,30",
                "--profile",
                "nan",
                "inf",
            ])
            .prop_map(String::from),
            "[-0-9.,;:eE ]{0,12}",
            any::<String>(),
        ]
    }

    proptest! {
        #![proptest_config(crate::testing::proptest_cases(128))]

        #[test]
        fn angle_lists_parse_exactly_or_not_at_all(
            values in proptest::collection::vec(-1e6f64..1e6, 1..6),
            junk in any::<String>(),
        ) {
            let text = values.iter().map(|v| format!(" {v} ")).collect::<Vec<_>>().join(",");
            prop_assert_eq!(parse_angles(&text).unwrap(), values);
            // Anything else: a value or a message, never a panic or a non-finite angle.
            if let Ok(v) = parse_angles(&junk) {
                prop_assert!(v.iter().all(|x| x.is_finite()));
            }
        }

        #[test]
        fn bands_are_ordered_and_positive(text in "[-0-9.:eEnaif ]{0,16}", any_text in any::<String>()) {
            for t in [text, any_text] {
                if let Ok((lo, hi)) = parse_band(&t) {
                    prop_assert!(lo.is_finite() && hi.is_finite() && 0.0 < lo && lo < hi);
                }
            }
        }

        /// No command line makes the parser panic.
        #[test]
        fn the_parser_never_panics(words in proptest::collection::vec(word(), 0..8)) {
            let _ = Cli::try_parse_from(std::iter::once("quell".to_string()).chain(words));
        }
    }
}
