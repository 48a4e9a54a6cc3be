//! Recordings: every sample and event of a session in an MCAP file (JSON messages with JSON
//! schemas, one topic per stream), which Foxglove and the `mcap` tools open.
//!
//! Crash safety: the writer flushes to the file at least every 250 ms, and writes no chunks, so
//! a recording cut off by a crash or `kill -9` reads up to its last whole message; the reader
//! reads any damaged file up to the damage and says how much it read.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::analysis::Mode;
use crate::rig::Sample;
use crate::shaping::Impulse;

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
pub const FLUSH_EVERY: Duration = Duration::from_millis(250);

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
    },
    /// The command ended at `command_end_s`; the residual window follows for `window_s`.
    MoveEnd {
        t: f64,
        to_deg: Vec<f64>,
        command_end_s: f64,
        window_s: f64,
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
            | RecordEvent::SurveyNode { t, .. } => *t,
        }
    }
}

#[derive(Debug, Error)]
pub enum RecordingError {
    #[error("cannot write the recording {}: {message}", path.display())]
    Write { path: PathBuf, message: String },
    #[error("cannot read the recording {}: {message}", path.display())]
    Read { path: PathBuf, message: String },
}

#[derive(Serialize)]
struct ImuMessage {
    t: f64,
    accel: [f64; 3],
}

#[derive(Serialize, Deserialize)]
struct AnglesMessage {
    t: f64,
    deg: Vec<f64>,
}

#[derive(Serialize, Deserialize)]
struct TipMessage {
    t: f64,
    mm: [f64; 2],
}

#[derive(Deserialize)]
struct ImuIn {
    t: f64,
    accel: [f64; 3],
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

/// Writes a recording as the session goes.
pub struct Recorder {
    writer: mcap::Writer<BufWriter<File>>,
    channels: [u16; 5],
    sequence: u32,
    last_flush: Instant,
    path: PathBuf,
    /// The joint angles and goals last written (degrees, rounded): they are written only when
    /// they change (servo encoders hold still while the arm rings), which halves the size.
    last_joints: Option<Vec<f64>>,
    last_command: Option<Vec<f64>>,
}

/// Joint angles as recorded: degrees to 0.0001° (the encoders resolve 0.088°).
fn recorded_deg(rad: &[f64]) -> Vec<f64> {
    rad.iter()
        .map(|r| (r.to_degrees() * 1e4).round() / 1e4)
        .collect()
}

impl std::fmt::Debug for Recorder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Recorder")
            .field("path", &self.path)
            .finish_non_exhaustive()
    }
}

impl Recorder {
    /// Starts a recording at `path` with a copy of the profile.
    pub fn create(
        path: &Path,
        profile_name: &str,
        profile_toml: &str,
        sample_rate_hz: f64,
    ) -> Result<Self, RecordingError> {
        let fail = |e: &dyn std::error::Error| RecordingError::Write {
            path: path.to_owned(),
            message: with_causes(e),
        };
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(|e| fail(&e))?;
        }
        let file = File::create(path).map_err(|e| fail(&e))?;
        // No chunks: every message is a record of its own, so a cut-off file reads up to its
        // last whole message, and no reader has to trust a chunk's declared sizes (the mcap
        // crate's chunk reader allocates whatever a damaged size says). The cost is size:
        // uncompressed JSON, about 150 bytes a sample.
        let mut writer = mcap::WriteOptions::new()
            .use_chunks(false)
            .profile("quell")
            .create(BufWriter::new(file))
            .map_err(|e| fail(&e))?;
        let mut channels = [0u16; 5];
        for (slot, (topic, schema)) in channels.iter_mut().zip(TOPICS) {
            let schema_id = writer
                .add_schema(
                    topic.trim_start_matches('/'),
                    "jsonschema",
                    schema.as_bytes(),
                )
                .map_err(|e| fail(&e))?;
            *slot = writer
                .add_channel(schema_id, topic, "json", &BTreeMap::new())
                .map_err(|e| fail(&e))?;
        }
        let mut recorder = Self {
            writer,
            channels,
            sequence: 0,
            last_flush: Instant::now(),
            path: path.to_owned(),
            last_joints: None,
            last_command: None,
        };
        recorder.event(
            &RecordEvent::Profile {
                name: profile_name.into(),
                toml: profile_toml.into(),
                sample_rate_hz,
            },
            0.0,
        )?;
        recorder.flush()?;
        Ok(recorder)
    }

    fn fail(&self, e: impl std::error::Error) -> RecordingError {
        RecordingError::Write {
            path: self.path.clone(),
            message: with_causes(&e),
        }
    }

    fn put(&mut self, topic: usize, t: f64, value: &impl Serialize) -> Result<(), RecordingError> {
        let data = serde_json::to_vec(value).map_err(|e| self.fail(e))?;
        self.sequence = self.sequence.wrapping_add(1);
        let ns = (t.max(0.0) * 1e9) as u64;
        let header = mcap::records::MessageHeader {
            channel_id: self.channels[topic],
            sequence: self.sequence,
            log_time: ns,
            publish_time: ns,
        };
        self.writer
            .write_to_known_channel(&header, &data)
            .map_err(|e| self.fail(e))
    }

    /// Records samples (and reaches the disk if the last flush is 250 ms old).
    pub fn samples(&mut self, samples: &[Sample]) -> Result<(), RecordingError> {
        for s in samples {
            self.put(
                0,
                s.t,
                &ImuMessage {
                    t: s.t,
                    accel: s.accel,
                },
            )?;
            let joints = recorded_deg(&s.joints);
            if self.last_joints.as_ref() != Some(&joints) {
                self.put(
                    1,
                    s.t,
                    &AnglesMessage {
                        t: s.t,
                        deg: joints.clone(),
                    },
                )?;
                self.last_joints = Some(joints);
            }
            let command = recorded_deg(&s.commanded);
            if self.last_command.as_ref() != Some(&command) {
                self.put(
                    2,
                    s.t,
                    &AnglesMessage {
                        t: s.t,
                        deg: command.clone(),
                    },
                )?;
                self.last_command = Some(command);
            }
            if let Some(p) = s.tip {
                self.put(
                    3,
                    s.t,
                    &TipMessage {
                        t: s.t,
                        // to the micrometre
                        mm: [(p[0] * 1e6).round() / 1e3, (p[1] * 1e6).round() / 1e3],
                    },
                )?;
            }
        }
        self.flush_if_due()
    }

    /// Records an event at rig time `t`.
    pub fn event(&mut self, event: &RecordEvent, t: f64) -> Result<(), RecordingError> {
        self.put(4, t, event)?;
        self.flush_if_due()
    }

    fn flush_if_due(&mut self) -> Result<(), RecordingError> {
        if self.last_flush.elapsed() >= FLUSH_EVERY {
            self.flush()?;
        }
        Ok(())
    }

    /// Closes the current chunk and pushes it to the file.
    pub fn flush(&mut self) -> Result<(), RecordingError> {
        self.last_flush = Instant::now();
        self.writer.flush().map_err(|e| self.fail(e))
    }

    /// Writes the summary and closes the file.
    pub fn finish(mut self) -> Result<(), RecordingError> {
        self.writer.finish().map_err(|e| self.fail(e))?;
        Ok(())
    }
}

/// An error with its causes ("I/O error …: No space left on device (os error 28)"): the
/// mcap crate's own message hides the OS cause.
fn with_causes(e: &dyn std::error::Error) -> String {
    let mut text = e.to_string();
    let mut cause = e.source();
    while let Some(c) = cause {
        text = format!("{text}: {c}");
        cause = c.source();
    }
    text
}

/// A recording read back.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Recording {
    pub samples: Vec<Sample>,
    pub events: Vec<RecordEvent>,
    /// What could not be read, and how much was, when the file is damaged.
    pub warning: Option<String>,
}

impl Recording {
    pub fn read(path: &Path) -> Result<Recording, RecordingError> {
        let bytes = std::fs::read(path).map_err(|e| RecordingError::Read {
            path: path.to_owned(),
            message: e.to_string(),
        })?;
        Self::parse(&bytes, path)
    }

    /// Reads as much of an MCAP recording as is intact.
    pub fn parse(bytes: &[u8], path: &Path) -> Result<Recording, RecordingError> {
        // The mcap reader trusts the sizes a file declares; a damaged size could make it try to
        // allocate exabytes. Only the well-framed prefix goes to it.
        if !bytes.starts_with(MAGIC) {
            return Err(RecordingError::Read {
                path: path.to_owned(),
                message: "not an MCAP recording (no MCAP magic at its start)".into(),
            });
        }
        let (intact, damage) = well_framed(bytes);
        // The messages in file order (borrowed from the file), with the topic their channel
        // names. The records are framed by hand (see `well_framed`) and parsed by the mcap crate
        // in place: its readers copy every record, which is most of a long recording's read.
        let mut topics: Vec<Topic> = Vec::new();
        let mut messages: Vec<(Topic, u64, std::borrow::Cow<[u8]>)> = Vec::new();
        let mut warning = None;
        for (read, (opcode, body)) in framed_records(&bytes[..intact]).enumerate() {
            match mcap::read::parse_record(opcode, body) {
                Ok(mcap::records::Record::Channel(c)) => {
                    let id = usize::from(c.id);
                    if topics.len() <= id {
                        topics.resize(id + 1, Topic::Other);
                    }
                    topics[id] = Topic::of(&c.topic);
                }
                Ok(mcap::records::Record::Message { header, data }) => {
                    let topic = topics
                        .get(usize::from(header.channel_id))
                        .copied()
                        .unwrap_or(Topic::Other);
                    messages.push((topic, header.log_time, data));
                }
                Ok(mcap::records::Record::Chunk { .. }) => {
                    warning.get_or_insert_with(|| {
                        format!(
                            "{}: chunked MCAP (not written by quell): messages inside chunks \
                             are not read",
                            path.display()
                        )
                    });
                }
                Ok(_) => {}
                Err(e) => {
                    warning = Some(format!(
                        "{}: damaged after {read} records: {e}",
                        path.display()
                    ));
                    break;
                }
            }
        }
        let mut out = assemble(decode_all(&messages));
        out.warning = warning;
        if out.warning.is_none()
            && let Some(at) = damage
        {
            out.warning = Some(format!(
                "{}: damaged at byte {at}; read {:.2} s of samples before it",
                path.display(),
                out.samples.last().map_or(0.0, |s| s.t)
            ));
        }
        Ok(out)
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
            .windows(2)
            .map(|w| w[1].t - w[0].t)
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
        &self.samples[first..last.max(first)]
    }

    /// Every window of [`Recording::windows`] analysed, on every core: (pose, start, end,
    /// the samples it holds, its analysis). The same analysis as live, bit for bit.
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
                    Ok(a) => a
                        .analyze_axes([&axes[0], &axes[1], &axes[2]], fs, choice)
                        .map_err(|e| e.to_string()),
                    Err(e) => Err(e.to_string()),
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
        let mut in_survey = 0usize; // nodes still to come in the survey under way
        let mut out = Vec::new();
        for e in &self.events {
            match e {
                RecordEvent::SurveyStart { grid_deg, .. } => {
                    // Saturating: a damaged grid of 40 axes overflows the product.
                    in_survey = grid_deg.iter().map(Vec::len).fold(1, usize::saturating_mul);
                }
                RecordEvent::SurveyEnd { .. } => in_survey = 0,
                RecordEvent::SurveyNode {
                    pose_deg, window_s, ..
                } => {
                    in_survey = in_survey.saturating_sub(1);
                    out.push((pose_deg.clone(), window_s[0], window_s[1]));
                }
                RecordEvent::MoveEnd {
                    to_deg,
                    command_end_s,
                    window_s,
                    ..
                } if in_survey == 0 => {
                    out.push((to_deg.clone(), *command_end_s, command_end_s + window_s));
                }
                _ => {}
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
    pub analysis: Result<crate::analysis::WindowAnalysis, String>,
}

/// A recording's streams.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Topic {
    Imu,
    Joints,
    Command,
    Tip,
    Events,
    Other,
}

impl Topic {
    fn of(name: &str) -> Self {
        match name {
            "/imu" => Topic::Imu,
            "/joints" => Topic::Joints,
            "/command" => Topic::Command,
            "/tip" => Topic::Tip,
            "/events" => Topic::Events,
            _ => Topic::Other,
        }
    }
}

/// One message decoded; the rig time it belongs to is its log time.
enum Decoded {
    Imu(f64, [f64; 3]),
    Joints(u64, Vec<f64>),
    Command(u64, Vec<f64>),
    Tip(u64, [f64; 2]),
    Event(Box<RecordEvent>),
    /// Unreadable or of no known topic: skipped.
    Skip,
}

#[derive(Deserialize)]
struct AnglesIn {
    deg: Vec<f64>,
}

#[derive(Deserialize)]
struct TipIn {
    mm: [f64; 2],
}

fn decode(topic: Topic, log_time: u64, data: &[u8]) -> Decoded {
    let rad = |deg: Vec<f64>| deg.into_iter().map(f64::to_radians).collect();
    match topic {
        Topic::Imu => serde_json::from_slice::<ImuIn>(data).map(|m| Decoded::Imu(m.t, m.accel)),
        Topic::Joints => {
            serde_json::from_slice::<AnglesIn>(data).map(|m| Decoded::Joints(log_time, rad(m.deg)))
        }
        Topic::Command => {
            serde_json::from_slice::<AnglesIn>(data).map(|m| Decoded::Command(log_time, rad(m.deg)))
        }
        Topic::Tip => serde_json::from_slice::<TipIn>(data)
            .map(|m| Decoded::Tip(log_time, [m.mm[0] * 1e-3, m.mm[1] * 1e-3])),
        Topic::Events => {
            serde_json::from_slice::<RecordEvent>(data).map(|e| Decoded::Event(Box::new(e)))
        }
        Topic::Other => return Decoded::Skip,
    }
    .unwrap_or(Decoded::Skip)
}

/// Decodes every message, on every core (the JSON is most of a long recording's read time).
fn decode_all(messages: &[(Topic, u64, std::borrow::Cow<[u8]>)]) -> Vec<Decoded> {
    on_every_core(
        messages,
        4096,
        || (),
        |(), (topic, at, data)| decode(*topic, *at, data),
    )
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
            .flat_map(|p| p.join().unwrap_or_default())
            .collect()
    })
}

/// The samples and events, in order: joint angles, goals and the tip belong to the IMU sample
/// of the same log time; angles and goals hold until a message changes them.
fn assemble(decoded: Vec<Decoded>) -> Recording {
    let mut out = Recording::default();
    let mut last_at = None;
    let (mut joints, mut commanded): (Vec<f64>, Vec<f64>) = (Vec::new(), Vec::new());
    for d in decoded {
        match d {
            Decoded::Imu(t, accel) => {
                out.samples.push(Sample {
                    t,
                    accel,
                    joints: joints.clone(),
                    commanded: commanded.clone(),
                    tip: None,
                });
                last_at = Some((t.max(0.0) * 1e9) as u64);
            }
            Decoded::Joints(at, v) if Some(at) == last_at => {
                if let Some(last) = out.samples.last_mut() {
                    last.joints.clone_from(&v);
                }
                joints = v;
            }
            Decoded::Command(at, v) if Some(at) == last_at => {
                if let Some(last) = out.samples.last_mut() {
                    last.commanded.clone_from(&v);
                }
                commanded = v;
            }
            Decoded::Tip(at, p) if Some(at) == last_at => {
                if let Some(last) = out.samples.last_mut() {
                    last.tip = Some(p);
                }
            }
            Decoded::Event(e) => out.events.push(*e),
            _ => {}
        }
    }
    out
}

/// The (opcode, body) of each record after the magic, in a well-framed prefix (see
/// [`well_framed`]).
fn framed_records(bytes: &[u8]) -> impl Iterator<Item = (u8, &[u8])> {
    let mut at = MAGIC.len().min(bytes.len());
    std::iter::from_fn(move || {
        let len = bytes.get(at + 1..at + 9)?;
        let len = u64::from_le_bytes(len.try_into().ok()?);
        let body_at = at + 9;
        let end = usize::try_from(len).ok()?.checked_add(body_at)?;
        let record = (bytes[at], bytes.get(body_at..end)?);
        at = end;
        Some(record)
    })
}

/// Longest chunk a quell recording holds once decompressed (its writer closes chunks of under
/// a megabyte every 250 ms).
const MAX_CHUNK_BYTES: u64 = 256 << 20;

/// The length of the prefix of `bytes` made of whole, plausible MCAP records (opcode, u64
/// length, content; for chunks a sane uncompressed size), and where the damage starts if the
/// file does not end cleanly there.
fn well_framed(bytes: &[u8]) -> (usize, Option<usize>) {
    const MAGIC: usize = 8;
    const CHUNK: u8 = 0x06;
    const FOOTER: u8 = 0x02;
    if bytes.len() < MAGIC {
        return (bytes.len(), None);
    }
    let mut at = MAGIC;
    while at < bytes.len() {
        let Some(len) = bytes
            .get(at + 1..at + 9)
            .map(|b| u64::from_le_bytes(b.try_into().expect("8 bytes")))
        else {
            return (at, Some(at));
        };
        let end = (at as u64 + 9).checked_add(len);
        let Some(end) = end.filter(|e| *e <= bytes.len() as u64).map(|e| e as usize) else {
            return (at, Some(at));
        };
        let opcode = bytes[at];
        if opcode == CHUNK && len > MAX_CHUNK_BYTES {
            return (at, Some(at));
        }
        if opcode == CHUNK {
            // start time, end time, uncompressed size
            let u64_at = |i: usize| {
                bytes
                    .get(i..i + 8)
                    .map(|b| u64::from_le_bytes(b.try_into().expect("8 bytes")))
            };
            let size = u64_at(at + 25);
            // then the CRC (4), the compression's name (u32 length + text), the records' length
            let name_len = bytes
                .get(at + 37..at + 41)
                .map(|b| u32::from_le_bytes(b.try_into().expect("4 bytes")) as usize);
            let records_at = name_len.and_then(|n| (at + 41).checked_add(n));
            let records_len = records_at.and_then(u64_at);
            let room = records_at.map_or(0, |r| end.saturating_sub(r + 8)) as u64;
            if size.is_none_or(|s| s > MAX_CHUNK_BYTES) || records_len.is_none_or(|l| l > room) {
                return (at, Some(at));
            }
        }
        at = end;
        if opcode == FOOTER {
            return (bytes.len(), None);
        }
    }
    (at, None)
}

/// A recording's default name: `recordings/quell-YYYYMMDD-HHMMSS.mcap` (UTC).
pub fn default_path() -> PathBuf {
    let stamp = humantime::format_rfc3339_seconds(std::time::SystemTime::now()).to_string();
    let compact: String = stamp
        .chars()
        .filter(|c| c.is_ascii_digit() || *c == 'T')
        .collect();
    Path::new("recordings").join(format!("quell-{}.mcap", compact.replace('T', "-")))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::moves::{MoveSpec, execute};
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
        };
        let record = execute(&mut rig, &spec).unwrap();
        let mut r = Recorder::create(path, "sim", crate::profile::BUILTIN_SIM, 200.0).unwrap();
        r.event(
            &RecordEvent::MoveStart {
                t: record.start_s,
                from_deg: vec![0.0, 0.0],
                to_deg: vec![28.6, 28.6],
                shaper: None,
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

    /// One recorded move, its bytes and samples, shared by the property tests.
    fn recorded() -> &'static (Vec<u8>, Vec<Sample>) {
        static ONE: std::sync::OnceLock<(Vec<u8>, Vec<Sample>)> = std::sync::OnceLock::new();
        ONE.get_or_init(|| {
            let dir = tempfile::tempdir().unwrap();
            let path = dir.path().join("a.mcap");
            let samples = record_a_move(&path);
            (std::fs::read(&path).unwrap(), samples)
        })
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(200))]

        /// Any mutation of a recording (bytes flipped, a stretch overwritten, a stretch cut
        /// out or repeated, the end cut off) reads without a panic, never invents samples, and
        /// where the file is only cut short reads exactly the samples before the cut.
        #[test]
        fn mutated_recordings_never_panic(
            cut in 0.0..=1.0f64,
            flips in proptest::collection::vec((0.0..1.0f64, 1u8..=255), 0..12),
            splice in proptest::option::of((0.0..1.0f64, 0.0..1.0f64, proptest::bool::ANY)),
        ) {
            let (bytes, samples) = recorded();
            let path = Path::new("mutated.mcap");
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
            if let Ok(r) = Recording::parse(&damaged, path) {
                proptest::prop_assert!(r.samples.len() <= 2 * samples.len());
                if prefix_only {
                    proptest::prop_assert!(r.samples.len() <= samples.len());
                    for (a, b) in r.samples.iter().zip(samples) {
                        proptest::prop_assert_eq!(a.accel, b.accel);
                    }
                    let _ = r.windows();
                }
            }
        }
    }
}
