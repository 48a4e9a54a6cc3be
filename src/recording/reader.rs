//! The reader: every record framed here, its body parsed by the mcap crate where that is safe
//! on damaged bytes, each chunk's CRC checked before its messages are used, the data section's
//! and the summary's CRCs checked when the file has them.
//!
//! Why the framing is ours: the crate's readers (`read::LinearReader`, `sans_io::LinearReader`,
//! which has the CRC and record-length options) yield a record without its offset in the file
//! and copy each into a buffer of their own, and after a damaged length they cannot go on: a
//! bad length or data-section CRC is returned again on every call. Going on at the next intact
//! chunk needs the offsets, and the messages here stay borrowed from the file's bytes. A chunk's
//! header is parsed here too: the crate's (binrw) reserves the compression name's declared
//! length before reading it, up to 4 GiB for a damaged one, and resyncing tries it at every
//! candidate offset.
//!
//! What it does with damage: a chunk that fails its checks is skipped whole, and the reader
//! finds the next intact chunk (a record that frames, parses and passes its CRC) and goes on.
//! Messages carry consecutive sequence numbers (the recorder numbers every message): a chunk
//! that goes back (a stretch repeated) is skipped, and a gap counts the messages lost. After a
//! loss the joint angles and goals are unknown until the next chunk states them (the recorder
//! repeats them at the start of every chunk), so no sample carries values from before a gap.
//! Everything skipped, lost, missing or odd goes into one warning.
#![allow(
    clippy::indexing_slicing,
    reason = "record parsing: each offset follows a frame() or length check on the same bytes (summary and CRC ranges lie before the footer found in them); property tests feed it arbitrary bytes and it never panics"
)]

use std::fmt::Write as _;
use std::path::Path;

use mcap::records::{Record, op};
use serde::Deserialize;

use super::{MAGIC, RecordEvent, Recording, RecordingError, on_every_core};
use crate::vocabulary::Sample;

/// Bytes of a record's opcode and length.
const RECORD_HEAD: usize = 9;

/// A record at `at`: its opcode, body, and the offset after it; `None` if it does not fit.
fn frame(bytes: &[u8], at: usize) -> Option<(u8, &[u8], usize)> {
    let opcode = *bytes.get(at)?;
    let len = u64::from_le_bytes(bytes.get(at + 1..at + RECORD_HEAD)?.try_into().ok()?);
    let start = at + RECORD_HEAD;
    let end = start.checked_add(usize::try_from(len).ok()?)?;
    Some((opcode, bytes.get(start..end)?, end))
}

fn u64_at(b: &[u8], at: usize) -> Option<u64> {
    Some(u64::from_le_bytes(b.get(at..at + 8)?.try_into().ok()?))
}

fn u32_at(b: &[u8], at: usize) -> Option<u32> {
    Some(u32::from_le_bytes(b.get(at..at + 4)?.try_into().ok()?))
}

/// A chunk record's body, parsed in place.
struct Chunk<'a> {
    uncompressed_size: u64,
    crc: u32,
    compression: &'a [u8],
    records: &'a [u8],
}

impl<'a> Chunk<'a> {
    /// start time, end time, uncompressed size, CRC, compression (u32 length + name), records
    /// (u64 length + bytes), and nothing after.
    fn parse(body: &'a [u8]) -> Option<Self> {
        let uncompressed_size = u64_at(body, 16)?;
        let crc = u32_at(body, 24)?;
        let name_len = usize::try_from(u32_at(body, 28)?).ok()?;
        let compression = body.get(32..32usize.checked_add(name_len)?)?;
        let records_at = 32 + name_len;
        let records_len = usize::try_from(u64_at(body, records_at)?).ok()?;
        let records = body.get(records_at + 8..(records_at + 8).checked_add(records_len)?)?;
        (records_at + 8 + records_len == body.len()).then_some(Chunk {
            uncompressed_size,
            crc,
            compression,
            records,
        })
    }

    /// Why its records cannot be trusted, if they cannot; `verified` when a CRC over the
    /// whole data section covered them already.
    fn fault_unless(&self, verified: bool) -> Option<String> {
        if !self.compression.is_empty() {
            return Some(format!(
                "is compressed ({}), which quell does not read",
                String::from_utf8_lossy(self.compression)
            ));
        }
        if self.uncompressed_size != self.records.len() as u64 {
            return Some("declares a wrong size".into());
        }
        (!verified && self.crc != 0 && crc32fast::hash(self.records) != self.crc)
            .then(|| "fails its CRC".into())
    }
}

/// The offset of the data end record, if the file ends with a footer and the data section's
/// CRC checks: every byte before it (every chunk) is then verified in one pass.
fn verified_data_end(bytes: &[u8]) -> Option<usize> {
    const FOOTER_RECORD: usize = RECORD_HEAD + 20;
    const DATA_END_RECORD: usize = RECORD_HEAD + 4;
    let footer_at = bytes.len().checked_sub(MAGIC.len() + FOOTER_RECORD)?;
    let (opcode, body, _) = frame(bytes, footer_at)?;
    if opcode != op::FOOTER || !bytes.ends_with(MAGIC) {
        return None;
    }
    let summary_start = usize::try_from(footer(body)?.summary_start).ok()?;
    let data_end_at = match summary_start {
        0 => footer_at,
        s => s,
    }
    .checked_sub(DATA_END_RECORD)?;
    let (opcode, body, _) = frame(bytes, data_end_at)?;
    let crc = data_section_crc(body)?;
    (opcode == op::DATA_END && crc != 0 && crc32fast::hash(&bytes[..data_end_at]) == crc)
        .then_some(data_end_at)
}

/// The chunk at `at` if it is whole and passes its checks.
fn intact_chunk(bytes: &[u8], at: usize) -> Option<(Chunk<'_>, usize)> {
    let (opcode, body, end) = frame(bytes, at)?;
    let chunk = (opcode == op::CHUNK).then(|| Chunk::parse(body))??;
    chunk.fault_unless(false).is_none().then_some((chunk, end))
}

/// The first intact chunk at or after `from`.
fn next_intact_chunk(bytes: &[u8], from: usize) -> Option<usize> {
    let tail = bytes.get(from..)?;
    tail.iter()
        .enumerate()
        .filter(|(_, b)| **b == op::CHUNK)
        .map(|(i, _)| from + i)
        .find(|at| intact_chunk(bytes, *at).is_some())
}

/// One message in file order, or a point where messages were lost.
enum Item<'a> {
    Message {
        channel: u16,
        log_ns: u64,
        data: &'a [u8],
    },
    Gap,
}

/// Messages lost in one place.
struct Loss {
    at_byte: usize,
    cause: String,
    /// Log times of the messages read on either side, ns.
    after_ns: Option<u64>,
    before_ns: Option<u64>,
    /// Messages missing there, by their sequence numbers (known once a message follows).
    messages: Option<u64>,
}

/// Why a chunk's messages are not used.
enum ChunkFault {
    Damaged(String),
    /// Its messages go back in sequence: a stretch of the file repeated.
    OutOfOrder,
}

/// Where the reader is in the file.
#[derive(PartialEq)]
enum Section {
    Data,
    Summary,
}

struct Scan<'a> {
    bytes: &'a [u8],
    /// Topic of each channel id, as the channel records name them.
    topics: Vec<Option<Topic>>,
    items: Vec<Item<'a>>,
    last_seq: Option<u32>,
    last_log_ns: Option<u64>,
    losses: Vec<Loss>,
    /// A loss waiting for the next message to say how much it cost.
    open_loss: Option<usize>,
    notes: Vec<String>,
    /// Whether the data are in chunks (quell's recordings since chunks) or top-level messages
    /// (before): the first data record says.
    chunked: Option<bool>,
    stray_records: usize,
    /// Bytes before this offset passed the data section's CRC.
    verified_to: usize,
    /// Top-level messages that go back in sequence (a stretch repeated).
    repeated: usize,
}

/// A message record's header fields: channel, sequence, log time; and its data. Read here,
/// not by `mcap::parse_record`: its binrw parse takes some 70 ns a message (measured with the
/// dependencies optimised), against a few for these three reads, on a serial scan of up to
/// millions of messages.
fn message(body: &[u8]) -> Option<(u16, u32, u64, &[u8])> {
    let channel = u16::from_le_bytes(body.get(0..2)?.try_into().ok()?);
    let sequence = u32_at(body, 2)?;
    let log_ns = u64_at(body, 6)?;
    Some((channel, sequence, log_ns, body.get(22..)?))
}

/// A footer record's fields.
fn footer(body: &[u8]) -> Option<mcap::records::Footer> {
    match mcap::parse_record(op::FOOTER, body).ok()? {
        Record::Footer(footer) => Some(footer),
        _ => None,
    }
}

/// A data end record's CRC of the data section (0: none).
fn data_section_crc(body: &[u8]) -> Option<u32> {
    match mcap::parse_record(op::DATA_END, body).ok()? {
        Record::DataEnd(end) => Some(end.data_section_crc),
        _ => None,
    }
}

impl<'a> Scan<'a> {
    fn new(bytes: &'a [u8]) -> Self {
        Scan {
            bytes,
            topics: Vec::new(),
            items: Vec::new(),
            last_seq: None,
            last_log_ns: None,
            losses: Vec::new(),
            open_loss: None,
            notes: Vec::new(),
            chunked: None,
            stray_records: 0,
            verified_to: verified_data_end(bytes).unwrap_or(0),
            repeated: 0,
        }
    }

    fn lose(&mut self, at_byte: usize, cause: String) {
        if self.open_loss.is_none() {
            self.items.push(Item::Gap);
            self.losses.push(Loss {
                at_byte,
                cause,
                after_ns: self.last_log_ns,
                before_ns: None,
                messages: None,
            });
            self.open_loss = Some(self.losses.len() - 1);
        }
    }

    fn channel(&mut self, body: &[u8], replace: bool) {
        if let Ok(Record::Channel(c)) = mcap::parse_record(op::CHANNEL, body) {
            let id = usize::from(c.id);
            if self.topics.len() <= id {
                self.topics.resize(id + 1, None);
            }
            if replace || self.topics[id].is_none() {
                self.topics[id] = Some(Topic::of(&c.topic));
            }
        }
    }

    /// Whether a message numbered `seq` may follow the last one read; counts a gap.
    fn in_sequence(&mut self, seq: u32, log_ns: u64, at_byte: usize) -> bool {
        let step = self.last_seq.map_or(1, |last| seq.wrapping_sub(last));
        if step == 0 || step > u32::MAX / 2 {
            return false;
        }
        if step > 1 {
            self.lose(at_byte, "messages are missing".into());
        }
        if let Some(i) = self.open_loss.take() {
            let loss = &mut self.losses[i];
            loss.before_ns = Some(log_ns);
            loss.messages = self.last_seq.map(|_| u64::from(step - 1));
        }
        true
    }

    /// A top-level message (recordings from before chunks).
    fn top_level_message(&mut self, body: &'a [u8], at_byte: usize) {
        let Some((channel, seq, log_ns, data)) = message(body) else {
            self.lose(at_byte, "a message record is damaged".into());
            return;
        };
        if self.in_sequence(seq, log_ns, at_byte) {
            self.last_seq = Some(seq);
            self.last_log_ns = Some(log_ns);
            self.items.push(Item::Message {
                channel,
                log_ns,
                data,
            });
        } else {
            self.repeated += 1;
        }
    }

    /// The messages of an intact chunk, unless its records do not frame or it goes back in
    /// sequence (then the reason).
    fn chunk(&mut self, chunk: &Chunk<'a>, at_byte: usize) -> Result<(), ChunkFault> {
        use ChunkFault::Damaged;
        let records = chunk.records;
        let mut messages = Vec::new();
        let mut channels = Vec::new();
        let mut at = 0;
        while at < records.len() {
            let (opcode, body, end) =
                frame(records, at).ok_or(Damaged("has records that do not frame".into()))?;
            match opcode {
                op::MESSAGE => {
                    messages.push(message(body).ok_or(Damaged("holds a damaged message".into()))?)
                }
                op::CHANNEL => channels.push(body),
                op::SCHEMA => {}
                _ => return Err(Damaged(format!("holds a record of type {opcode:#04x}"))),
            }
            at = end;
        }
        if let Some((_, seq, log_ns, _)) = messages.first()
            && !self.in_sequence(*seq, *log_ns, at_byte)
        {
            return Err(ChunkFault::OutOfOrder);
        }
        for body in channels {
            self.channel(body, true);
        }
        if let Some((_, seq, log_ns, _)) = messages.last() {
            self.last_seq = Some(*seq);
            self.last_log_ns = Some(*log_ns);
        }
        self.items.extend(
            messages
                .into_iter()
                .map(|(channel, _, log_ns, data)| Item::Message {
                    channel,
                    log_ns,
                    data,
                }),
        );
        Ok(())
    }

    /// Reads the records from `at` (after the header) to the footer or the end; the offset
    /// where the file stops when it is incomplete.
    fn records(&mut self, mut at: usize) -> Option<usize> {
        let bytes = self.bytes;
        let mut section = Section::Data;
        while at < bytes.len() {
            let Some((opcode, body, end)) = frame(bytes, at) else {
                if section == Section::Data
                    && let Some(next) = next_intact_chunk(bytes, at + 1)
                {
                    self.lose(at, "records are damaged".into());
                    at = next;
                    continue;
                }
                return Some(at);
            };
            match (opcode, &section) {
                (op::CHUNK, Section::Data) => {
                    self.chunked.get_or_insert(true);
                    let read = match Chunk::parse(body) {
                        None => Err(ChunkFault::Damaged("is damaged".into())),
                        Some(chunk) => match chunk.fault_unless(end <= self.verified_to) {
                            Some(fault) => Err(ChunkFault::Damaged(fault)),
                            None => self.chunk(&chunk, at),
                        },
                    };
                    if let Err(ChunkFault::OutOfOrder) = read {
                        self.notes.push(format!(
                            "a chunk at byte {at} repeats messages already read (or is out of \
                             order): skipped"
                        ));
                    } else if let Err(ChunkFault::Damaged(why)) = read {
                        self.lose(at, format!("a chunk {why}"));
                        // Its declared length may be damaged too: go on at the next intact
                        // chunk inside it, if any.
                        if let Some(next) = next_intact_chunk(bytes, at + 1).filter(|n| *n < end) {
                            at = next;
                            continue;
                        }
                    }
                }
                (op::MESSAGE, Section::Data) if self.chunked != Some(true) => {
                    self.chunked = Some(false);
                    self.top_level_message(body, at);
                }
                (op::CHANNEL, Section::Data) if self.chunked != Some(true) => {
                    self.chunked = Some(false);
                    self.channel(body, true);
                }
                (op::SCHEMA, Section::Data) if self.chunked != Some(true) => {
                    self.chunked = Some(false);
                }
                (op::MESSAGE_INDEX | op::ATTACHMENT | op::METADATA, Section::Data) => {}
                (op::DATA_END, Section::Data) => {
                    let expected = data_section_crc(body).unwrap_or(0);
                    let verified = at == self.verified_to;
                    if !verified && expected != 0 && crc32fast::hash(&bytes[..at]) != expected {
                        self.notes.push("its data section fails its CRC".into());
                    }
                    section = Section::Summary;
                }
                (op::CHANNEL, Section::Summary) => self.channel(body, false),
                (op::FOOTER, _) => {
                    self.footer(body, at, end, section == Section::Summary);
                    return None;
                }
                (_, Section::Summary) if opcode != op::DATA_END => {}
                _ => self.stray_records += 1,
            }
            at = end;
        }
        Some(at)
    }

    /// Checks the summary's CRC and the closing magic.
    fn footer(&mut self, body: &[u8], at: usize, end: usize, after_data_end: bool) {
        if !after_data_end {
            self.notes.push("it has no data end record".into());
        }
        let Some(mcap::records::Footer {
            summary_start: start,
            summary_crc: crc,
            ..
        }) = footer(body)
        else {
            self.notes.push("its footer is damaged".into());
            return;
        };
        let covered = usize::try_from(start)
            .ok()
            .filter(|s| *s > 0 && *s <= at)
            .map(|s| &self.bytes[s..at + RECORD_HEAD + 16]);
        match covered {
            Some(summary) if crc != 0 && crc32fast::hash(summary) != crc => {
                self.notes.push("its summary fails its CRC".into());
            }
            None if start != 0 => self.notes.push("its footer is damaged".into()),
            _ => {}
        }
        if &self.bytes[end..] != MAGIC.as_slice() {
            self.notes.push(format!(
                "it does not end with the MCAP magic right after its footer ({} bytes follow)",
                self.bytes.len() - end
            ));
        }
    }
}

fn seconds(ns: u64) -> f64 {
    ns as f64 * 1e-9
}

/// Reads every intact message of `bytes` (see the module's comment).
pub(super) fn parse(bytes: &[u8], path: &Path) -> Result<Recording, RecordingError> {
    let refuse = |why: &str| RecordingError::Read {
        path: path.to_owned(),
        message: format!("not an MCAP recording ({why})"),
    };
    if !bytes.starts_with(MAGIC) {
        return Err(refuse("no MCAP magic at its start"));
    }
    let header = frame(bytes, MAGIC.len())
        .filter(|(opcode, _, _)| *opcode == op::HEADER)
        .filter(|(_, body, _)| mcap::parse_record(op::HEADER, body).is_ok());
    let Some((_, _, after_header)) = header else {
        return Err(refuse("no header record after the magic"));
    };
    let mut scan = Scan::new(bytes);
    let stops_at = scan.records(after_header);
    let topics = std::mem::take(&mut scan.topics);
    let decoded = on_every_core(&scan.items, 4096, || (), |(), item| decode(item, &topics));
    let (mut out, faults) = assemble(decoded);
    let mut problems = Vec::new();
    if !scan.losses.is_empty() {
        problems.push(describe_losses(&scan.losses));
    }
    if scan.stray_records > 0 {
        problems.push(format!(
            "{} records where none belong were skipped",
            scan.stray_records
        ));
    }
    if scan.repeated > 0 {
        problems.push(format!(
            "{} messages repeat ones already read (or are out of order): skipped",
            scan.repeated
        ));
    }
    problems.append(&mut scan.notes);
    problems.extend(faults.describe());
    if let Some(at) = stops_at {
        let how = if at == bytes.len() {
            "on a record boundary"
        } else {
            "inside a record (damaged or cut short)"
        };
        let read_to = scan.last_log_ns.map_or(0.0, seconds);
        problems.push(format!(
            "it is incomplete: it stops at byte {at} {how}, with no summary or footer (the \
             recording did not finish: a crash or kill?); read to {read_to:.2} s of session"
        ));
    }
    if !problems.is_empty() {
        out.warning = Some(format!("{}: {}", path.display(), problems.join("; ")));
    }
    Ok(out)
}

/// The losses in one sentence: how many messages, which seconds, where and why.
fn describe_losses(losses: &[Loss]) -> String {
    let known: u64 = losses.iter().filter_map(|l| l.messages).sum();
    let unknown = losses.iter().any(|l| l.messages.is_none());
    let mut text = format!(
        "damaged: {}{known} messages lost in {} place{}",
        if unknown { "at least " } else { "" },
        losses.len(),
        if losses.len() == 1 { "" } else { "s" }
    );
    for loss in losses.iter().take(3) {
        let from = loss.after_ns.map_or(0.0, seconds);
        let _ = match loss.before_ns {
            Some(to) => write!(text, " ({from:.3}–{:.3} s of session", seconds(to)),
            None => write!(text, " (from {from:.3} s of session to the end"),
        };
        let _ = write!(text, ", at byte {}: {})", loss.at_byte, loss.cause);
    }
    if losses.len() > 3 {
        let _ = write!(text, " and {} more", losses.len() - 3);
    }
    text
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

    fn name(self) -> &'static str {
        match self {
            Topic::Imu => "/imu",
            Topic::Joints => "/joints",
            Topic::Command => "/command",
            Topic::Tip => "/tip",
            Topic::Events => "/events",
            Topic::Other => "other",
        }
    }
}

/// One message decoded. Numbers are `Option`s: JSON has no NaN, so a non-finite value was
/// written as `null`; it reads back as NaN and is counted (`nulls`).
enum Decoded {
    Imu {
        log_ns: u64,
        t: f64,
        accel: [f64; 3],
        nulls: bool,
    },
    Joints(u64, Vec<f64>, bool),
    Command(u64, Vec<f64>, bool),
    Tip(u64, [f64; 2], bool),
    Event(Box<RecordEvent>),
    Gap,
    /// On a quell topic, but not what quell writes there.
    Unreadable(Topic, String),
    /// On a channel no channel record names.
    UnknownChannel,
    /// On a topic quell does not read.
    Other,
}

#[derive(Deserialize)]
struct ImuIn {
    t: Option<f64>,
    accel: [Option<f64>; 3],
}

#[derive(Deserialize)]
struct AnglesIn {
    deg: Vec<Option<f64>>,
}

#[derive(Deserialize)]
struct TipIn {
    mm: [Option<f64>; 2],
}

fn or_nan(v: Option<f64>) -> f64 {
    v.unwrap_or(f64::NAN)
}

fn decode(item: &Item, topics: &[Option<Topic>]) -> Decoded {
    let &Item::Message {
        channel,
        log_ns,
        data,
    } = item
    else {
        return Decoded::Gap;
    };
    let Some(topic) = topics.get(usize::from(channel)).copied().flatten() else {
        return Decoded::UnknownChannel;
    };
    let angles = |deg: Vec<Option<f64>>| {
        let nulls = deg.iter().any(Option::is_none);
        let rad = deg.into_iter().map(|d| or_nan(d).to_radians()).collect();
        (rad, nulls)
    };
    let decoded = match topic {
        Topic::Imu => serde_json::from_slice::<ImuIn>(data).map(|m| Decoded::Imu {
            log_ns,
            t: or_nan(m.t),
            accel: m.accel.map(or_nan),
            nulls: m.t.is_none() || m.accel.iter().any(Option::is_none),
        }),
        Topic::Joints => serde_json::from_slice::<AnglesIn>(data).map(|m| {
            let (rad, nulls) = angles(m.deg);
            Decoded::Joints(log_ns, rad, nulls)
        }),
        Topic::Command => serde_json::from_slice::<AnglesIn>(data).map(|m| {
            let (rad, nulls) = angles(m.deg);
            Decoded::Command(log_ns, rad, nulls)
        }),
        Topic::Tip => serde_json::from_slice::<TipIn>(data).map(|m| {
            let nulls = m.mm.iter().any(Option::is_none);
            Decoded::Tip(log_ns, m.mm.map(|v| or_nan(v) * 1e-3), nulls)
        }),
        Topic::Events => {
            serde_json::from_slice::<RecordEvent>(data).map(|e| Decoded::Event(Box::new(e)))
        }
        Topic::Other => return Decoded::Other,
    };
    decoded.unwrap_or_else(|e| Decoded::Unreadable(topic, e.to_string()))
}

/// What the messages held that is not a clean sample or event.
#[derive(Default)]
struct Faults {
    /// Messages with a non-finite number (`null`), read as NaN.
    nulls: usize,
    unreadable: usize,
    first_unreadable: Option<String>,
    unknown_channel: usize,
    /// Joint angles, goals or tips whose sample was not read (lost with its chunk).
    orphans: usize,
}

impl Faults {
    fn describe(&self) -> Vec<String> {
        let mut out = Vec::new();
        if self.nulls > 0 {
            out.push(format!(
                "{} {} non-finite numbers (written as null), read as NaN",
                crate::input::counted(self.nulls, "message"),
                if self.nulls == 1 { "holds" } else { "hold" }
            ));
        }
        if self.unreadable > 0 {
            out.push(format!(
                "{} could not be decoded and {} skipped (first: {})",
                crate::input::counted(self.unreadable, "message"),
                if self.unreadable == 1 { "was" } else { "were" },
                self.first_unreadable.as_deref().unwrap_or("?")
            ));
        }
        if self.unknown_channel > 0 {
            out.push(format!(
                "{} messages on channels the file does not name were skipped",
                self.unknown_channel
            ));
        }
        if self.orphans > 0 {
            out.push(format!(
                "{} joint, goal or tip messages without their IMU sample were skipped",
                self.orphans
            ));
        }
        out
    }
}

/// The samples and events, in order: joint angles, goals and the tip belong to the IMU sample
/// of the same log time; angles and goals hold until a message changes them, or a gap makes
/// them unknown (empty).
fn assemble(decoded: Vec<Decoded>) -> (Recording, Faults) {
    let mut out = Recording::default();
    let mut faults = Faults::default();
    let mut last_at = None;
    let (mut joints, mut commanded): (Vec<f64>, Vec<f64>) = (Vec::new(), Vec::new());
    for d in decoded {
        let nulls = match &d {
            Decoded::Imu { nulls, .. }
            | Decoded::Joints(.., nulls)
            | Decoded::Command(.., nulls)
            | Decoded::Tip(.., nulls) => *nulls,
            _ => false,
        };
        faults.nulls += usize::from(nulls);
        match d {
            Decoded::Imu {
                log_ns, t, accel, ..
            } => {
                out.samples.push(Sample {
                    t,
                    accel,
                    joints: joints.clone(),
                    commanded: commanded.clone(),
                    tip: None,
                });
                last_at = Some(log_ns);
            }
            Decoded::Joints(at, v, _) if Some(at) == last_at => {
                if let Some(last) = out.samples.last_mut() {
                    last.joints.clone_from(&v);
                }
                joints = v;
            }
            Decoded::Command(at, v, _) if Some(at) == last_at => {
                if let Some(last) = out.samples.last_mut() {
                    last.commanded.clone_from(&v);
                }
                commanded = v;
            }
            Decoded::Tip(at, p, _) if Some(at) == last_at => {
                if let Some(last) = out.samples.last_mut() {
                    last.tip = Some(p);
                }
            }
            Decoded::Joints(..) | Decoded::Command(..) | Decoded::Tip(..) => faults.orphans += 1,
            Decoded::Event(e) => out.events.push(*e),
            Decoded::Gap => {
                last_at = None;
                joints.clear();
                commanded.clear();
            }
            Decoded::Unreadable(topic, e) => {
                faults.unreadable += 1;
                faults
                    .first_unreadable
                    .get_or_insert_with(|| format!("{}: {e}", topic.name()));
            }
            Decoded::UnknownChannel => faults.unknown_channel += 1,
            Decoded::Other => {}
        }
    }
    (out, faults)
}
