//! Recordings: every sample and event of a session in an MCAP file (JSON messages with JSON
//! schemas, one topic per stream), which Foxglove and the `mcap` tools open.
//!
//! Integrity: every message is inside an uncompressed chunk whose CRC covers it; a finished
//! recording ends with message indexes, a summary, the data section's CRC and the summary's.
//! The reader checks every CRC: a damaged chunk's messages are never used, and the warning says
//! how many messages and which seconds of session were lost; the chunks after it still read.
//! Crash safety: chunks are closed and written at least every 250 ms, so a `kill -9` loses at
//! most that, and the reader says where an unfinished file stops. Log times never run
//! backwards in file order. Recordings made before chunks (top-level messages) still read.
//!
//! Non-finite values (a NaN from a diverging simulation, say) cannot be JSON numbers: they are
//! written as `null` and read back as NaN, and the reader's warning counts the samples that
//! hold one. Refusing them would end the recording at the moment something odd happened, when
//! it matters most.

pub mod csv;
pub mod episodes;
mod reader;
mod writer;

use std::fs::File;
use std::path::{Path, PathBuf};
use std::time::Duration;

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::analysis::Mode;
use crate::shaping::Impulse;
use crate::vocabulary::Sample;

pub use writer::{CHUNK_BYTES, Recorder};

/// The first eight bytes of every MCAP file.
pub const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";

/// Whether `path` is an MCAP recording (by its first bytes; by its name when unreadable).
pub fn is_recording(path: &Path) -> bool {
    let mut start = [0u8; 8];
    match File::open(path).and_then(|mut f| std::io::Read::read_exact(&mut f, &mut start)) {
        Ok(()) => &start == MAGIC,
        Err(_) => path.extension().is_some_and(|e| e == "mcap"),
    }
}

/// Longest time data waits before it reaches the disk.
pub(crate) const FLUSH_EVERY: Duration = Duration::from_millis(250);

/// Something that happened, on the `/events` topic.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum RecordEvent {
    /// The profile the session ran with (TOML text), first in every recording.
    Profile {
        name: String,
        toml: String,
        /// The rig's IMU rate, Hz: what the analysis of a window used live.
        sample_rate_hz: f64,
    },
    MoveStart {
        t: f64,
        from_deg: Vec<f64>,
        to_deg: Vec<f64>,
        /// The chain's impulses, or `None` for a raw step.
        shaper: Option<Vec<Impulse>>,
        /// The shaper type the chain was designed as (`zvd`, `auto`, …), so that a replay
        /// under another profile names it right; missing in recordings made before it was
        /// told, and for a raw step.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        shaper_type: Option<String>,
    },
    /// The command ended at `command_end_s`; the residual window follows for `window_s`.
    MoveEnd {
        t: f64,
        to_deg: Vec<f64>,
        command_end_s: f64,
        window_s: f64,
    },
    /// The arm was watched `watched_s` past the residual window of the move whose command
    /// ended at `command_end_s`, for a settling time the window could not tell.
    SettleWatch {
        t: f64,
        command_end_s: f64,
        watched_s: f64,
    },
    /// A survey begins over this grid (one list of angles per joint).
    SurveyStart { t: f64, grid_deg: Vec<Vec<f64>> },
    /// The survey ended: all its nodes done, or stopped (or failed) on the way.
    SurveyEnd { t: f64, completed: bool },
    /// A survey node and the residual window its modes came from.
    SurveyNode {
        t: f64,
        pose_deg: Vec<f64>,
        modes: Vec<Mode>,
        window_s: [f64; 2],
    },
    /// What the live IMU stream had put up with by then (after each move on hardware).
    Imu {
        t: f64,
        health: crate::vocabulary::ImuHealth,
    },
    /// The frequency map the session's shaped moves were designed from, given to the run
    /// (`--map`; a survey's map is made again from its nodes), as its file's TOML.
    Map { t: f64, toml: String },
}

impl RecordEvent {
    /// Rig time of the event, s (0 for the profile, which comes first).
    pub fn t(&self) -> f64 {
        match self {
            RecordEvent::Profile { .. } => 0.0,
            RecordEvent::MoveStart { t, .. }
            | RecordEvent::MoveEnd { t, .. }
            | RecordEvent::SurveyStart { t, .. }
            | RecordEvent::SurveyEnd { t, .. }
            | RecordEvent::SurveyNode { t, .. }
            | RecordEvent::SettleWatch { t, .. }
            | RecordEvent::Imu { t, .. }
            | RecordEvent::Map { t, .. } => *t,
        }
    }
}

#[derive(Debug, Clone, Error)]
pub enum RecordingError {
    /// `message` ends with the operating system's cause ("No space left on device (os error
    /// 28)"): UIs that show only the top line still show it.
    #[error("cannot write the recording {}: {message}", path.display())]
    Write { path: PathBuf, message: String },
    #[error("cannot read the recording {}: {message}", path.display())]
    Read { path: PathBuf, message: String },
    #[error(
        "cannot record to {}: another process is recording to it (the file is locked)",
        path.display()
    )]
    Locked { path: PathBuf },
}

impl RecordingError {
    /// A write failure at `path`, with the root cause of `e` (wrappers such as the mcap
    /// crate's "I/O error" say less than the OS error under them).
    fn write(path: &Path, e: &dyn std::error::Error) -> Self {
        let mut root = e;
        while let Some(next) = root.source() {
            root = next;
        }
        RecordingError::Write {
            path: path.to_owned(),
            message: root.to_string(),
        }
    }
}

const TOPICS: [(&str, &str); 5] = [
    (
        "/imu",
        r#"{"type":"object","properties":{"t":{"type":"number"},"accel":{"type":"array","items":{"type":"number"}}}}"#,
    ),
    (
        "/joints",
        r#"{"type":"object","properties":{"t":{"type":"number"},"deg":{"type":"array","items":{"type":"number"}}}}"#,
    ),
    (
        "/command",
        r#"{"type":"object","properties":{"t":{"type":"number"},"deg":{"type":"array","items":{"type":"number"}}}}"#,
    ),
    (
        "/tip",
        r#"{"type":"object","properties":{"t":{"type":"number"},"mm":{"type":"array","items":{"type":"number"}}}}"#,
    ),
    (
        "/events",
        r#"{"type":"object","properties":{"kind":{"type":"string"}}}"#,
    ),
];

/// A recording read back.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Recording {
    pub samples: Vec<Sample>,
    pub events: Vec<RecordEvent>,
    /// What was damaged, lost, missing or odd, when anything was (see [`reader`]).
    pub warning: Option<String>,
}

impl Recording {
    /// Reads the recording at `path`; its first bytes must be the MCAP magic before the rest
    /// is read (a wrong path such as /dev/zero is refused, not read forever).
    pub fn read(path: &Path) -> Result<Recording, RecordingError> {
        use std::io::Read;
        let fail = |e: std::io::Error| RecordingError::Read {
            path: path.to_owned(),
            message: e.to_string(),
        };
        let mut file = File::open(path).map_err(fail)?;
        let mut bytes = Vec::new();
        (&mut file)
            .take(MAGIC.len() as u64)
            .read_to_end(&mut bytes)
            .map_err(fail)?;
        if bytes.as_slice() == MAGIC.as_slice() {
            file.read_to_end(&mut bytes).map_err(fail)?;
        }
        Self::parse(&bytes, path)
    }

    /// Reads every intact message of an MCAP recording; an error only when nothing in `bytes`
    /// is an MCAP recording.
    pub fn parse(bytes: &[u8], path: &Path) -> Result<Recording, RecordingError> {
        reader::parse(bytes, path)
    }

    /// Sample rate: as the rig reported it, or else from the median interval.
    pub fn sample_rate_hz(&self) -> Option<f64> {
        let recorded = self.events.iter().find_map(|e| match e {
            RecordEvent::Profile { sample_rate_hz, .. } => Some(*sample_rate_hz),
            _ => None,
        });
        if recorded.is_some() {
            return recorded;
        }
        let mut dt: Vec<f64> = self
            .samples
            .array_windows()
            .map(|[a, b]| b.t - a.t)
            .filter(|d| *d > 0.0)
            .collect();
        if dt.is_empty() {
            return None;
        }
        let mid = dt.len() / 2;
        Some(1.0 / *dt.select_nth_unstable_by(mid, f64::total_cmp).1)
    }

    /// The samples from `start_s` to `end_s` (inclusive), as the live residual window held them.
    pub fn window(&self, start_s: f64, end_s: f64) -> &[Sample] {
        let first = self.samples.partition_point(|s| s.t < start_s);
        let last = self.samples.partition_point(|s| s.t <= end_s + 1e-9);
        self.samples.get(first..last.max(first)).unwrap_or_default()
    }

    /// Every window of [`Recording::windows`] analysed, on every core: (pose, start, end,
    /// the samples it holds, its analysis). The same analysis as live, bit for bit.
    #[allow(
        clippy::indexing_slicing,
        reason = "accel is [f64; 3], indexed by the three axes"
    )]
    pub fn analyze_windows(
        &self,
        config: crate::analysis::AnalysisConfig,
        choice: crate::analysis::AxisChoice,
    ) -> Vec<AnalysedWindow> {
        let Some(fs) = self.sample_rate_hz() else {
            return Vec::new();
        };
        let windows = self.windows();
        on_every_core(
            &windows,
            1,
            || crate::analysis::Analyzer::new(config),
            |analyzer, (pose, start, end)| {
                let samples = self.window(*start, *end);
                let axes: [Vec<f64>; 3] =
                    [0, 1, 2].map(|c| samples.iter().map(|s| s.accel[c]).collect());
                let analysis = match analyzer.as_mut() {
                    Ok(a) => a.analyze_axes([&axes[0], &axes[1], &axes[2]], fs, choice),
                    Err(e) => Err(e.clone()),
                };
                AnalysedWindow {
                    pose_deg: pose.clone(),
                    start_s: *start,
                    end_s: samples.last().map_or(*start, |s| s.t),
                    samples: samples.len(),
                    sample_rate_hz: fs,
                    analysis,
                }
            },
        )
    }

    /// The map the run was given, as the last `Map` event holds it; `None` without one, or
    /// when it does not parse (a damaged file: the report then says no map was kept).
    pub fn map(&self) -> Option<crate::map::FrequencyMap> {
        self.events.iter().rev().find_map(|e| match e {
            RecordEvent::Map { toml, .. } => {
                crate::map::FrequencyMap::parse(toml, "the recording's map").ok()
            }
            _ => None,
        })
    }

    /// The recorded profile (name, TOML text).
    pub fn profile(&self) -> Option<(&str, &str)> {
        self.events.iter().find_map(|e| match e {
            RecordEvent::Profile { name, toml, .. } => Some((name.as_str(), toml.as_str())),
            _ => None,
        })
    }

    /// The residual windows of the recorded moves and survey nodes: (pose, start, end). A
    /// survey's own steps are left out: its nodes stand for them.
    pub fn windows(&self) -> Vec<(Vec<f64>, f64, f64)> {
        let mut out = Vec::new();
        for episode in episodes::episodes(self) {
            match episode {
                episodes::Episode::Move(m) => {
                    if let Some(end) = m.end {
                        let start = end.command_end_s;
                        out.push((end.to_deg.to_vec(), start, start + end.window_s));
                    }
                }
                episodes::Episode::Survey(s) => out.extend(
                    s.nodes
                        .iter()
                        .map(|n| (n.pose_deg.to_vec(), n.window_s[0], n.window_s[1])),
                ),
            }
        }
        out
    }
}

/// One recorded window, analysed.
#[derive(Debug)]
pub struct AnalysedWindow {
    pub pose_deg: Vec<f64>,
    pub start_s: f64,
    /// Time of its last sample, s.
    pub end_s: f64,
    pub samples: usize,
    pub sample_rate_hz: f64,
    /// Or why the window could not be analysed.
    pub analysis: Result<crate::analysis::WindowAnalysis, crate::analysis::AnalysisError>,
}

/// `f` over `items` in order, the items split into one run per core (of at least `min_run`),
/// each run with its own `state`.
fn on_every_core<T: Sync, S, U: Send>(
    items: &[T],
    min_run: usize,
    state: impl Fn() -> S + Sync,
    f: impl Fn(&mut S, &T) -> U + Sync,
) -> Vec<U> {
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let run = items.len().div_ceil(threads).max(min_run).max(1);
    let (state, f) = (&state, &f);
    std::thread::scope(|scope| {
        let parts: Vec<_> = items
            .chunks(run)
            .map(|part| {
                scope.spawn(move || {
                    let mut s = state();
                    part.iter().map(|item| f(&mut s, item)).collect::<Vec<_>>()
                })
            })
            .collect();
        parts
            .into_iter()
            // A part that panicked is a bug to see, not results to lose without a word.
            .flat_map(|p| {
                p.join()
                    .unwrap_or_else(|panic| std::panic::resume_unwind(panic))
            })
            .collect()
    })
}

/// A fresh recording name, `recordings/quell-YYYYMMDD-HHMMSS-mmm.mcap` (UTC, to the
/// millisecond), reserved by creating the file empty with `create_new`: two recordings never
/// get one name (a name taken, even by another process in the same millisecond, gets `-2`,
/// `-3`… after it). Should the directory be unwritable, the name is returned unreserved and
/// [`Recorder::create`] reports why.
pub fn default_path() -> PathBuf {
    default_path_in(
        Path::new("recordings"),
        std::time::SystemTime::now(),
        "mcap",
    )
}

/// A fresh name in `dir` as [`default_path`] makes them, ending in `.ext` (a report's `html`).
pub fn fresh_path(dir: &Path, ext: &str) -> PathBuf {
    default_path_in(dir, std::time::SystemTime::now(), ext)
}

fn default_path_in(dir: &Path, now: std::time::SystemTime, ext: &str) -> PathBuf {
    let stamp = humantime::format_rfc3339_millis(now).to_string();
    // 2026-12-15T14:45:52.123Z -> 20261215-144552-123
    let digits: String = stamp.chars().filter(char::is_ascii_digit).collect();
    let stamp = format!("{}-{}-{}", &digits[..8], &digits[8..14], &digits[14..]);
    let _ = std::fs::create_dir_all(dir);
    let mut path = dir.join(format!("quell-{stamp}.{ext}"));
    for n in 2..1000 {
        match std::fs::File::create_new(&path) {
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                path = dir.join(format!("quell-{stamp}-{n}.{ext}"));
            }
            _ => break,
        }
    }
    path
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::method::moves::{MoveSpec, execute};
    use crate::profile::Profile;
    use crate::rig::Pace;
    use crate::rig::sim::SimRig;

    fn record_a_move(path: &Path) -> Vec<Sample> {
        let p = Profile::resolve(Some("sim")).unwrap();
        let mut rig = SimRig::new(&p, Pace::AsFastAsPossible).unwrap();
        let spec = MoveSpec {
            from: vec![0.0, 0.0],
            to: vec![0.5, 0.5],
            shaper: None,
            window_s: 2.0,
            control_rate_hz: 200.0,
            limits: None,
        };
        let record = execute(&mut rig, &spec).unwrap();
        let mut r = Recorder::create(path, "sim", crate::profile::BUILTIN_SIM, 200.0).unwrap();
        r.event(
            &RecordEvent::MoveStart {
                t: record.start_s,
                from_deg: vec![0.0, 0.0],
                to_deg: vec![28.6, 28.6],
                shaper: None,
                shaper_type: None,
            },
            record.start_s,
        )
        .unwrap();
        for chunk in record.samples.chunks(50) {
            r.samples(chunk).unwrap();
            r.flush().unwrap();
        }
        r.event(
            &RecordEvent::MoveEnd {
                t: record.command_end_s,
                to_deg: vec![28.6, 28.6],
                command_end_s: record.command_end_s,
                window_s: 2.0,
            },
            record.command_end_s,
        )
        .unwrap();
        r.finish().unwrap();
        record.samples
    }

    #[test]
    fn a_recording_reads_back_what_was_written() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.mcap");
        let samples = record_a_move(&path);
        let back = Recording::read(&path).unwrap();
        assert_eq!(back.warning, None);
        assert_eq!(back.samples.len(), samples.len());
        for (a, b) in back.samples.iter().zip(&samples) {
            assert_eq!(a.t, b.t);
            assert_eq!(a.accel, b.accel, "IMU bit for bit");
            assert!(
                a.joints
                    .iter()
                    .zip(&b.joints)
                    .all(|(x, y)| (x - y).abs() < 1e-6),
                "joints to 0.0001°"
            );
            assert!(
                (a.tip.unwrap()[1] - b.tip.unwrap()[1]).abs() <= 0.5e-6,
                "tip to the micrometre"
            );
        }
        assert!(matches!(back.events[0], RecordEvent::Profile { .. }));
        assert_eq!(back.windows().len(), 1);
        assert!((back.sample_rate_hz().unwrap() - 200.0).abs() < 1e-6);
    }

    #[test]
    fn truncated_or_corrupted_recordings_read_up_to_the_damage() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.mcap");
        let samples = record_a_move(&path);
        let bytes = std::fs::read(&path).unwrap();
        let mut state = 0x1234_5678_9abc_def0u64;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        };
        for _ in 0..20 {
            let cut = (next() % bytes.len() as u64) as usize;
            if let Ok(r) = Recording::parse(&bytes[..cut], &path) {
                assert!(r.samples.len() <= samples.len());
                assert!(
                    r.samples
                        .iter()
                        .zip(&samples)
                        .all(|(a, b)| a.accel == b.accel),
                    "a prefix"
                );
            }
        }
        // Three quarters of the file: most of the samples, and a warning.
        let r = Recording::parse(&bytes[..bytes.len() * 3 / 4], &path).unwrap();
        assert!(
            r.samples.len() > samples.len() / 2,
            "{} of {}",
            r.samples.len(),
            samples.len()
        );
        for _ in 0..50 {
            let mut damaged = bytes.clone();
            for _ in 0..1 + next() % 8 {
                let i = (next() % damaged.len() as u64) as usize;
                damaged[i] ^= (next() % 255 + 1) as u8;
            }
            let _ = Recording::parse(&damaged, &path);
        }
        assert!(Recording::parse(b"not an mcap", &path).is_err());
    }

    /// The session in `bytes` as written, in file order: its samples and events (but the
    /// profile).
    fn session_of(bytes: &[u8]) -> (Recording, Vec<Result<Sample, RecordEvent>>) {
        let mut steps: Vec<Result<Sample, RecordEvent>> = Vec::new();
        let (mut joints, mut commanded) = (Vec::new(), Vec::new());
        let rad = |v: &serde_json::Value| -> Vec<f64> {
            v["deg"]
                .as_array()
                .unwrap()
                .iter()
                .map(|d| d.as_f64().unwrap().to_radians())
                .collect()
        };
        for m in mcap::MessageStream::new(bytes).unwrap() {
            let m = m.unwrap();
            let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
            let last = steps.iter_mut().rev().find_map(|s| s.as_mut().ok());
            match m.channel.topic.as_str() {
                "/imu" => steps.push(Ok(Sample {
                    t: v["t"].as_f64().unwrap(),
                    accel: serde_json::from_value(v["accel"].clone()).unwrap(),
                    joints: joints.clone(),
                    commanded: commanded.clone(),
                    tip: None,
                })),
                "/joints" => {
                    joints = rad(&v);
                    last.unwrap().joints.clone_from(&joints);
                }
                "/command" => {
                    commanded = rad(&v);
                    last.unwrap().commanded.clone_from(&commanded);
                }
                "/tip" => {
                    let mm: [f64; 2] = serde_json::from_value(v["mm"].clone()).unwrap();
                    last.unwrap().tip = Some(mm.map(|x| x * 1e-3));
                }
                "/events" => match serde_json::from_value(v).unwrap() {
                    RecordEvent::Profile { .. } => {}
                    e => steps.push(Err(e)),
                },
                other => panic!("topic {other}"),
            }
        }
        (Recording::parse(bytes, Path::new("old")).unwrap(), steps)
    }

    /// Rewrites the bundled recordings in the current format, the same session message for
    /// message: `cargo test --lib rewrite_the_bundled -- --ignored`.
    #[test]
    #[ignore = "rewrites recordings/*.mcap"]
    fn rewrite_the_bundled_recordings_in_the_current_format() {
        for name in ["survey-3x3", "moves-abc"] {
            let path = Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("recordings")
                .join(format!("{name}.mcap"));
            let (old, steps) = session_of(&std::fs::read(&path).unwrap());
            let Some(RecordEvent::Profile {
                name: profile,
                toml,
                sample_rate_hz,
            }) = old.events.first()
            else {
                panic!("no profile in {name}");
            };
            let fresh = path.with_extension("new");
            let mut r = Recorder::create(&fresh, profile, toml, *sample_rate_hz).unwrap();
            for step in &steps {
                match step {
                    Ok(s) => r.samples(std::slice::from_ref(s)).unwrap(),
                    Err(e) => r.event(e, e.t()).unwrap(),
                }
            }
            r.finish().unwrap();
            let new = Recording::read(&fresh).unwrap();
            assert_eq!(new.warning, None);
            assert_eq!(new.samples, old.samples, "{name}: the same samples");
            assert_eq!(new.events, old.events, "{name}: the same events");
            std::fs::rename(&fresh, &path).unwrap();
        }
    }

    #[test]
    fn default_names_are_to_the_millisecond_and_never_taken_twice() {
        let dir = tempfile::tempdir().unwrap();
        let now = std::time::UNIX_EPOCH + Duration::from_millis(1_797_259_552_123);
        let first = default_path_in(dir.path(), now, "mcap");
        let second = default_path_in(dir.path(), now, "mcap");
        let name = |p: &Path| p.file_name().unwrap().to_string_lossy().into_owned();
        assert_eq!(name(&first), "quell-20261214-144552-123.mcap");
        assert_eq!(name(&second), "quell-20261214-144552-123-2.mcap");
        assert!(first.exists() && second.exists(), "reserved");
        // A reserved name records like any other.
        Recorder::create(&second, "sim", "", 100.0)
            .unwrap()
            .finish()
            .unwrap();
        assert_eq!(Recording::read(&second).unwrap().warning, None);
    }

    #[test]
    fn log_times_run_forward_and_events_keep_their_own_time() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.mcap");
        record_a_move(&path);
        let bytes = std::fs::read(&path).unwrap();
        let mut last = 0;
        let mut move_end = None;
        for m in mcap::MessageStream::new(&bytes).unwrap() {
            let m = m.unwrap();
            assert!(m.log_time >= last, "{} after {last}", m.log_time);
            last = m.log_time;
            if m.data.starts_with(br#"{"kind":"move_end""#) {
                move_end = Some((m.log_time, m.publish_time));
            }
        }
        let (log, publish) = move_end.unwrap();
        assert!(
            publish < log,
            "move_end: logged after its window, published at its time"
        );
        let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
        assert!(summary.chunk_indexes.len() > 5, "chunks");
    }

    /// One recorded move (a chunk every 50 samples), its bytes and what they read as.
    fn recorded() -> &'static (Vec<u8>, Recording) {
        static ONE: std::sync::OnceLock<(Vec<u8>, Recording)> = std::sync::OnceLock::new();
        ONE.get_or_init(|| {
            let dir = tempfile::tempdir().unwrap();
            let path = dir.path().join("a.mcap");
            record_a_move(&path);
            let bytes = std::fs::read(&path).unwrap();
            let read = Recording::parse(&bytes, &path).unwrap();
            assert_eq!(read.warning, None);
            (bytes, read)
        })
    }

    /// Whether `part` is `whole` with items left out: nothing invented, altered or repeated.
    fn is_subsequence<T: PartialEq>(part: &[T], whole: &[T]) -> bool {
        is_subsequence_by(part, whole, |x, w| x == w)
    }

    fn is_subsequence_by<T>(part: &[T], whole: &[T], same: impl Fn(&T, &T) -> bool) -> bool {
        let mut rest = whole.iter();
        part.iter().all(|x| rest.any(|w| same(x, w)))
    }

    /// What reading `damaged` must give whatever the damage: no panic; samples and events that
    /// are the intact file's with some left out; and a warning (or an error) when the bytes
    /// differ at all.
    fn check_damaged(damaged: &[u8]) -> Result<Option<Recording>, String> {
        let (bytes, intact) = recorded();
        let Ok(r) = Recording::parse(damaged, Path::new("damaged.mcap")) else {
            return Ok(None);
        };
        // Where the damage took the records naming the truth, joint and command channels (the
        // first chunk's), the samples after it come without their tip, their joints or their
        // goals, and the warning says those messages were skipped: a loss, told, not an
        // alteration.
        let truth_unnamed = r
            .warning
            .as_deref()
            .is_some_and(|w| w.contains("on channels the file does not name"));
        let same = |x: &Sample, w: &Sample| {
            x == w
                || (truth_unnamed
                    && x.tip.is_none()
                    && (x.commanded.is_empty() || x.commanded == w.commanded)
                    && (x.joints.is_empty() || x.joints == w.joints)
                    && *x
                        == Sample {
                            tip: None,
                            commanded: x.commanded.clone(),
                            joints: x.joints.clone(),
                            ..w.clone()
                        })
        };
        if !is_subsequence_by(&r.samples, &intact.samples, same) {
            return Err("a sample invented, altered or repeated".into());
        }
        if !is_subsequence(&r.events, &intact.events) {
            return Err("an event invented, altered or repeated".into());
        }
        if damaged != bytes.as_slice() && r.warning.is_none() {
            return Err("damage without a warning".into());
        }
        let _ = r.windows();
        Ok(Some(r))
    }

    #[test]
    fn every_flipped_byte_is_reported_and_alters_nothing() {
        let (bytes, intact) = recorded();
        let (mut reported_loss, mut flips) = (0, 0);
        // About 1500 bytes spread through every record of the file (magic, header, chunks,
        // message indexes, data end, summary, footer), and the last 64 (the footer) each.
        let step = (bytes.len() / 1500) | 1;
        let every = (0..bytes.len()).step_by(step);
        for i in every.chain(bytes.len().saturating_sub(64)..bytes.len()) {
            let mut damaged = bytes.clone();
            damaged[i] ^= 0x5a;
            flips += 1;
            match check_damaged(&damaged) {
                Err(e) => panic!("byte {i} flipped: {e}"),
                Ok(Some(r)) if r.samples.len() < intact.samples.len() => reported_loss += 1,
                Ok(_) => {}
            }
        }
        assert!(reported_loss > flips / 2, "{reported_loss} of {flips}");
    }

    #[test]
    fn a_broken_channel_chunk_loses_the_joints_too_and_says_so() {
        let (bytes, intact) = recorded();
        // The case the property test found next: the first chunk broken in a cut file, so the
        // joints' channel goes unnamed as well as the truth's and the goals'.
        let mut damaged = bytes[..(0.984_884_951_966_171_1 * bytes.len() as f64) as usize].to_vec();
        let at = (0.024_306_011_853_669_183 * damaged.len() as f64) as usize;
        damaged[at] ^= 1;
        let r = check_damaged(&damaged).unwrap().unwrap();
        let warning = r.warning.clone().unwrap();
        assert!(
            warning.contains("on channels the file does not name"),
            "{warning}"
        );
        assert!(r.samples.len() <= intact.samples.len());
    }

    #[test]
    fn a_broken_first_chunk_in_a_cut_file_loses_the_truth_and_says_so() {
        let (bytes, intact) = recorded();
        // The case the property test once found.
        let mut damaged = bytes[..(0.985_531_474_900_451_9 * bytes.len() as f64) as usize].to_vec();
        let at = (0.009_747_689_347_729_22 * damaged.len() as f64) as usize;
        damaged[at] ^= 1;
        let r = check_damaged(&damaged).unwrap().unwrap();
        let warning = r.warning.clone().unwrap();
        assert!(warning.contains("fails its CRC"), "{warning}");
        assert!(r.samples.len() <= intact.samples.len());
        if warning.contains("on channels the file does not name") {
            assert!(r.samples.iter().all(|s| s.tip.is_none()), "{warning}");
        }
    }

    proptest::proptest! {
        #![proptest_config(crate::testing::proptest_cases(256))]

        /// Any mutation of a recording (bytes flipped, a stretch cut out or repeated, the end
        /// cut off) reads without a panic, never invents, alters or repeats a sample or an
        /// event, always warns, and where the file is only cut short reads exactly the samples
        /// before the cut. (Once found: the first chunk's CRC broken in a file cut before its
        /// summary, so the truth channel goes unnamed: `cut = 0.98553`, one flip `(0.00975,
        /// 1)`; see `check_damaged`.)
        #[test]
        fn mutated_recordings_never_panic_invent_or_go_unreported(
            cut in 0.0..=1.0f64,
            flips in proptest::collection::vec((0.0..1.0f64, 1u8..=255), 0..12),
            splice in proptest::option::of((0.0..1.0f64, 0.0..1.0f64, proptest::bool::ANY)),
        ) {
            let (bytes, intact) = recorded();
            let mut damaged = bytes[..(cut * bytes.len() as f64) as usize].to_vec();
            let prefix_only = flips.is_empty() && splice.is_none();
            for (at, x) in &flips {
                if !damaged.is_empty() {
                    let i = (at * damaged.len() as f64) as usize % damaged.len();
                    damaged[i] ^= x;
                }
            }
            if let Some((a, b, repeat)) = splice {
                let n = damaged.len();
                let (lo, hi) = ((a.min(b) * n as f64) as usize, (a.max(b) * n as f64) as usize);
                let stretch = damaged[lo..hi].to_vec();
                if repeat {
                    damaged.splice(hi..hi, stretch);
                } else {
                    damaged.drain(lo..hi);
                }
            }
            let read = check_damaged(&damaged);
            proptest::prop_assert!(read.is_ok(), "{:?}", read.err());
            if let (true, Ok(Some(r))) = (prefix_only, read) {
                proptest::prop_assert_eq!(&r.samples[..], &intact.samples[..r.samples.len()]);
            }
        }
    }
}
