//! The recorder: a session written as it goes, in uncompressed MCAP chunks that each carry the
//! CRC of their records, closed every 250 ms (and every [`CHUNK_BYTES`]), with message indexes,
//! a summary and the data section's CRC when the recording finishes.

use std::collections::BTreeMap;
use std::fs::{File, OpenOptions};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::time::Instant;

use serde::Serialize;

use super::{FLUSH_EVERY, RecordEvent, RecordingError, TOPICS};
use crate::vocabulary::Sample;

/// Largest chunk the recorder lets grow before closing it, bytes of records. A damaged byte
/// costs its chunk: at 1 kHz this is about half a second of session.
pub const CHUNK_BYTES: usize = 64 << 10;

/// Bytes of an MCAP message record besides its data (opcode, length, channel, sequence, times).
const MESSAGE_OVERHEAD: usize = 1 + 8 + 2 + 4 + 8 + 8;

#[derive(Serialize)]
struct ImuMessage {
    t: f64,
    accel: [f64; 3],
}

#[derive(Serialize)]
struct AnglesMessage<'a> {
    t: f64,
    deg: &'a [f64],
}

#[derive(Serialize)]
struct TipMessage {
    t: f64,
    mm: [f64; 2],
}

/// Writes a recording as the session goes.
///
/// Errors: opening the file (a bad path, a file another process records to) fails
/// [`Recorder::create`] at once; a write failure (a full disk) is returned by the call that
/// meets it and by every call after, so the caller can finish its own work and report it.
pub struct Recorder {
    writer: mcap::Writer<BufWriter<File>>,
    channels: [u16; 5],
    sequence: u32,
    last_flush: Instant,
    path: PathBuf,
    /// The joint angles and goals last written in this chunk (degrees, rounded): they are
    /// written only when they change (servo encoders hold still while the arm rings), which
    /// halves the size, and again at the start of every chunk, so that a chunk lost to damage
    /// leaves the samples after it whole.
    last_joints: Option<Vec<f64>>,
    last_command: Option<Vec<f64>>,
    /// Bytes of records in the chunk being written.
    chunk_bytes: usize,
    /// Log time of the last message, ns: MCAP tools require log times in file order, so an
    /// event noted after the samples it spans is logged at their end (its own time is its
    /// publish time and in its payload).
    last_log_ns: u64,
    /// The first write failure, returned again by every later call.
    failed: Option<RecordingError>,
}

/// Joint angles as recorded: degrees to 0.0001° (the encoders resolve 0.088°).
fn recorded_deg(rad: &[f64]) -> Vec<f64> {
    rad.iter()
        .map(|r| (r.to_degrees() * 1e4).round() / 1e4)
        .collect()
}

/// Seconds of rig time as MCAP nanoseconds (negative and NaN as 0).
fn nanos(t: f64) -> u64 {
    (t.max(0.0) * 1e9) as u64
}

impl std::fmt::Debug for Recorder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Recorder")
            .field("path", &self.path)
            .finish_non_exhaustive()
    }
}

impl Recorder {
    /// Starts a recording at `path` with a copy of the profile. The file is locked for as long
    /// as the recording lasts: a second recorder on it is refused, and leaves it untouched.
    pub fn create(
        path: &Path,
        profile_name: &str,
        profile_toml: &str,
        sample_rate_hz: f64,
    ) -> Result<Self, RecordingError> {
        let fail = |e: &dyn std::error::Error| RecordingError::write(path, e);
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(|e| fail(&e))?;
        }
        // Opened without truncating: the lock comes first, so a refused second recorder
        // destroys nothing.
        let file = OpenOptions::new()
            .write(true)
            .create(true)
            .truncate(false)
            .open(path)
            .map_err(|e| fail(&e))?;
        match file.try_lock() {
            Ok(()) => {}
            Err(std::fs::TryLockError::WouldBlock) => {
                return Err(RecordingError::Locked {
                    path: path.to_owned(),
                });
            }
            // A file system without locks (some network mounts) still records.
            Err(std::fs::TryLockError::Error(e)) if e.kind() == std::io::ErrorKind::Unsupported => {
            }
            Err(std::fs::TryLockError::Error(e)) => return Err(fail(&e)),
        }
        if file.metadata().map_err(|e| fail(&e))?.is_file() {
            file.set_len(0).map_err(|e| fail(&e))?;
        }
        // Uncompressed chunks: a reader takes the messages in place, and checks each chunk's
        // CRC. Chunks are built in memory (`disable_seeking`) and written whole, so a crash
        // leaves no half-patched chunk header behind; the recorder closes them itself.
        let writer = mcap::WriteOptions::new()
            .use_chunks(true)
            .compression(None)
            .chunk_size(None)
            .disable_seeking(true)
            .profile("quell")
            .create(BufWriter::with_capacity(1 << 16, file))
            .map_err(|e| fail(&e))?;
        let mut recorder = Self {
            writer,
            channels: [0; 5],
            sequence: 0,
            last_flush: Instant::now(),
            path: path.to_owned(),
            last_joints: None,
            last_command: None,
            chunk_bytes: 0,
            last_log_ns: 0,
            failed: None,
        };
        // A write failure from here on (a full disk) is the session's to report when it ends.
        let _ = recorder.start(profile_name, profile_toml, sample_rate_hz);
        Ok(recorder)
    }

    /// The schemas, channels and profile, in a chunk of their own that reaches the disk at once.
    fn start(&mut self, name: &str, toml: &str, sample_rate_hz: f64) -> Result<(), RecordingError> {
        let mut channels = self.channels;
        for (slot, (topic, schema)) in channels.iter_mut().zip(TOPICS) {
            let name = topic.trim_start_matches('/');
            let schema_id = self
                .writer
                .add_schema(name, "jsonschema", schema.as_bytes());
            let schema_id = self.check(schema_id)?;
            let channel = self
                .writer
                .add_channel(schema_id, topic, "json", &BTreeMap::new());
            *slot = self.check(channel)?;
        }
        self.channels = channels;
        let profile = RecordEvent::Profile {
            name: name.into(),
            toml: toml.into(),
            sample_rate_hz,
        };
        self.put(4, 0.0, &profile)?;
        self.flush()
    }

    /// The path being recorded to.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// `result`, its error kept for every later call.
    fn check<T>(&mut self, result: mcap::McapResult<T>) -> Result<T, RecordingError> {
        result.map_err(|e| {
            let e = RecordingError::write(&self.path, &e);
            self.failed = Some(e.clone());
            e
        })
    }

    #[allow(
        clippy::indexing_slicing,
        reason = "topic is an index into TOPICS, which `channels` matches one to one; this file's callers pass 0..=4"
    )]
    fn put(&mut self, topic: usize, t: f64, value: &impl Serialize) -> Result<(), RecordingError> {
        if let Some(e) = &self.failed {
            return Err(e.clone());
        }
        let data = serde_json::to_vec(value).map_err(|e| RecordingError::write(&self.path, &e))?;
        self.sequence = self.sequence.wrapping_add(1);
        let publish_time = nanos(t);
        self.last_log_ns = self.last_log_ns.max(publish_time);
        let header = mcap::records::MessageHeader {
            channel_id: self.channels[topic],
            sequence: self.sequence,
            log_time: self.last_log_ns,
            publish_time,
        };
        self.chunk_bytes += MESSAGE_OVERHEAD + data.len();
        let written = self.writer.write_to_known_channel(&header, &data);
        self.check(written)
    }

    /// Records samples (and reaches the disk if the last flush is 250 ms old).
    pub fn samples(&mut self, samples: &[Sample]) -> Result<(), RecordingError> {
        for s in samples {
            if self.chunk_bytes >= CHUNK_BYTES {
                self.flush()?;
            }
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
                        deg: &joints,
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
                        deg: &command,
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
        if let Some(e) = &self.failed {
            return Err(e.clone());
        }
        self.last_flush = Instant::now();
        self.chunk_bytes = 0;
        self.last_joints = None;
        self.last_command = None;
        let flushed = self.writer.flush();
        self.check(flushed)
    }

    /// Writes the summary and closes the file; the first write failure of the recording, if
    /// any, instead.
    pub fn finish(mut self) -> Result<(), RecordingError> {
        if let Some(e) = self.failed.take() {
            return Err(e);
        }
        let finished = self.writer.finish().map(drop);
        self.check(finished)?;
        let path = self.path.clone();
        // The summary is in the buffer still: its write is the last that can fail.
        let Recorder { writer, .. } = self;
        writer
            .into_inner()
            .flush()
            .map_err(|e| RecordingError::write(&path, &e))
    }
}
