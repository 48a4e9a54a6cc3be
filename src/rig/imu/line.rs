//! The serial bridge's line format, `t_us,ax,ay,az[,gx,gy,gz]`, and a reader that turns an
//! arbitrary byte stream (any chunking, any garbage) into readings with bounded memory.
#![allow(
    clippy::indexing_slicing,
    reason = "a line's fields and byte offsets come from position() and split on the same line, so every index is inside it"
)]

use crate::profile::ImuUnits;

/// Standard gravity, m/s² per g.
pub use crate::vocabulary::STANDARD_GRAVITY;

/// Longest line kept, bytes without the newline; a longer one is garbage. A bridge line with
/// gyro fields is under 60 bytes, so this only catches a stream that lost its newlines.
pub(crate) const MAX_LINE: usize = 256;

/// One parsed bridge line.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct BridgeSample {
    /// The device's microsecond counter, low 32 bits (it may wrap).
    pub t_us: u32,
    /// m/s².
    pub accel: [f64; 3],
}

/// How to read the acceleration fields.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct LineFormat {
    pub units: ImuUnits,
    /// Full-scale range, ±g: a count of ±32768 is this many g.
    pub range_g: f64,
}

impl LineFormat {
    /// m/s² per count.
    fn count_scale(&self) -> f64 {
        crate::models::mpu6050::mps2_per_count(self.range_g)
    }
}

/// What one line was.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum LineKind {
    Sample(BridgeSample),
    /// Empty or whitespace only.
    Blank,
    /// Starts with `#` (a sketch's banner or status).
    Comment,
    Garbage,
}

/// Classifies one line (without its `\n`; a trailing `\r` and surrounding spaces are allowed).
pub(crate) fn parse_line(line: &[u8], format: &LineFormat) -> LineKind {
    let Ok(text) = std::str::from_utf8(line) else {
        return LineKind::Garbage;
    };
    let text = text.trim();
    if text.is_empty() {
        return LineKind::Blank;
    }
    if text.starts_with('#') {
        return LineKind::Comment;
    }
    match parse_fields(text, format) {
        Some(sample) => LineKind::Sample(sample),
        None => LineKind::Garbage,
    }
}

fn parse_fields(text: &str, format: &LineFormat) -> Option<BridgeSample> {
    let mut fields = [""; 7];
    let mut n = 0;
    for field in text.split(',') {
        *fields.get_mut(n)? = field.trim();
        n += 1;
    }
    if n != 4 && n != 7 {
        return None;
    }
    // Any unsigned counter width is accepted; only its low 32 bits matter (the clock unwraps).
    let t_us = fields[0].parse::<u64>().ok()? as u32;
    let mut accel = [0.0; 3];
    for (a, field) in accel.iter_mut().zip(&fields[1..4]) {
        *a = match format.units {
            ImuUnits::Counts => f64::from(field.parse::<i16>().ok()?) * format.count_scale(),
            ImuUnits::Mps2 => finite(field)?,
        };
    }
    // Gyro is not used, but a line whose gyro fields are corrupt is not trusted either.
    for field in &fields[4..n] {
        finite(field)?;
    }
    Some(BridgeSample { t_us, accel })
}

fn finite(field: &str) -> Option<f64> {
    field.parse::<f64>().ok().filter(|v| v.is_finite())
}

/// What the reader has seen so far.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub(crate) struct LineCounts {
    pub samples: u64,
    pub garbage: u64,
    pub comments: u64,
    pub blanks: u64,
}

impl LineCounts {
    #[cfg(test)]
    /// Every line classified so far (an overlong line counts once).
    pub fn total(&self) -> u64 {
        self.samples + self.garbage + self.comments + self.blanks
    }
}

/// Splits a byte stream into lines and parses them; keeps at most [`MAX_LINE`] bytes.
#[derive(Debug, Clone)]
pub(crate) struct LineReader {
    format: LineFormat,
    pending: Vec<u8>,
    /// Inside an overlong line (already counted as garbage): drop bytes up to the next `\n`.
    skipping: bool,
    counts: LineCounts,
    /// Bytes fed so far.
    bytes: u64,
    /// The start of the last garbage line (at most [`GARBAGE_SAMPLE`] bytes), for messages.
    last_garbage: Vec<u8>,
}

/// Bytes of a garbage line kept to show in a message.
pub(crate) const GARBAGE_SAMPLE: usize = 32;

impl LineReader {
    pub fn new(format: LineFormat) -> Self {
        Self {
            format,
            pending: Vec::with_capacity(MAX_LINE),
            skipping: false,
            counts: LineCounts::default(),
            bytes: 0,
            last_garbage: Vec::new(),
        }
    }

    pub fn counts(&self) -> LineCounts {
        self.counts
    }

    /// Bytes fed so far, lines or not.
    pub fn bytes(&self) -> u64 {
        self.bytes
    }

    /// The first bytes of the last garbage line, escaped for a message (`\xff`, `\r`…).
    pub(crate) fn last_garbage(&self) -> Option<String> {
        (self.counts.garbage > 0).then(|| self.last_garbage.escape_ascii().to_string())
    }

    /// Skips everything up to the first newline: the port's start may be the tail of a line.
    pub(crate) fn skipping_first_line(mut self) -> Self {
        self.skipping = true;
        self
    }

    /// Feeds bytes as they arrived; appends the samples of every line they complete.
    pub(crate) fn feed(&mut self, mut bytes: &[u8], out: &mut Vec<BridgeSample>) {
        self.bytes += bytes.len() as u64;
        while !bytes.is_empty() {
            let (chunk, complete) = match bytes.iter().position(|&b| b == b'\n') {
                Some(i) => (&bytes[..i], Some(i + 1)),
                None => (bytes, None),
            };
            if !self.skipping {
                if self.pending.len() + chunk.len() > MAX_LINE {
                    self.counts.garbage += 1;
                    self.last_garbage = self
                        .pending
                        .iter()
                        .chain(chunk)
                        .take(GARBAGE_SAMPLE)
                        .copied()
                        .collect();
                    self.pending.clear();
                    self.skipping = true;
                } else {
                    self.pending.extend_from_slice(chunk);
                }
            }
            let Some(rest) = complete else { break };
            if !self.skipping {
                self.finish_line(out);
            }
            self.skipping = false;
            bytes = &bytes[rest..];
        }
    }

    fn finish_line(&mut self, out: &mut Vec<BridgeSample>) {
        match parse_line(&self.pending, &self.format) {
            LineKind::Sample(s) => {
                self.counts.samples += 1;
                out.push(s);
            }
            LineKind::Blank => self.counts.blanks += 1,
            LineKind::Comment => self.counts.comments += 1,
            LineKind::Garbage => {
                self.counts.garbage += 1;
                self.last_garbage = self.pending.iter().take(GARBAGE_SAMPLE).copied().collect();
            }
        }
        self.pending.clear();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const COUNTS_16G: LineFormat = LineFormat {
        units: ImuUnits::Counts,
        range_g: 16.0,
    };
    const MPS2: LineFormat = LineFormat {
        units: ImuUnits::Mps2,
        range_g: 16.0,
    };

    fn sample(line: &str, format: &LineFormat) -> BridgeSample {
        match parse_line(line.as_bytes(), format) {
            LineKind::Sample(s) => s,
            other => panic!("{line:?} parsed as {other:?}"),
        }
    }

    fn read_all(chunks: &[&[u8]], format: LineFormat) -> (Vec<BridgeSample>, LineCounts) {
        let mut reader = LineReader::new(format);
        let mut out = Vec::new();
        for chunk in chunks {
            reader.feed(chunk, &mut out);
        }
        (out, reader.counts())
    }

    #[test]
    fn counts_are_scaled_by_the_range() {
        let s = sample("1000,2048,-2048,0", &COUNTS_16G);
        assert_eq!(s.t_us, 1000);
        // 2048 counts at ±16 g is 1 g.
        assert!((s.accel[0] - STANDARD_GRAVITY).abs() < 1e-12);
        assert!((s.accel[1] + STANDARD_GRAVITY).abs() < 1e-12);
        assert_eq!(s.accel[2], 0.0);
        let two_g = LineFormat {
            range_g: 2.0,
            ..COUNTS_16G
        };
        let s = sample("5,16384,32767,-32768", &two_g);
        assert!((s.accel[0] - STANDARD_GRAVITY).abs() < 1e-12);
        assert!((s.accel[2] + 2.0 * STANDARD_GRAVITY).abs() < 1e-12);
    }

    #[test]
    fn mps2_lines_with_gyro_spaces_and_crlf() {
        let s = sample("  4294967295 , 0.5,-9.81 ,1e-3, 1,2,3.5 \r", &MPS2);
        assert_eq!(s.t_us, u32::MAX);
        assert_eq!(s.accel, [0.5, -9.81, 1e-3]);
        // A 64-bit counter keeps its low 32 bits.
        assert_eq!(sample("4294967296,0,0,0", &MPS2).t_us, 0);
    }

    #[test]
    fn garbage_is_recognised() {
        for line in [
            "1,2,3",                // too few fields
            "1,2,3,4,5",            // neither 4 nor 7
            "1,2,3,4,5,6,7,8",      // too many
            "-1,0,0,0",             // negative time
            "1.5,0,0,0",            // fractional time
            "1,32768,0,0",          // outside i16
            "1,-32769,0,0",         // outside i16
            "1,1.0,0,0",            // counts are integers
            "1,x,0,0",              // not a number
            "1,0,0,",               // empty field
            "t_us,ax,ay,az",        // a header without '#'
            "1,0,0,0,0,0,nan",      // corrupt gyro
            "1 2,0,0,0",            // space inside a number
            "\u{feff}1,0,0,0\u{0}", // stray bytes
        ] {
            assert_eq!(
                parse_line(line.as_bytes(), &COUNTS_16G),
                LineKind::Garbage,
                "{line:?}"
            );
        }
        for line in ["1,nan,0,0", "1,inf,0,0", "1,0,-infinity,0", "1,0,0,1e400"] {
            assert_eq!(
                parse_line(line.as_bytes(), &MPS2),
                LineKind::Garbage,
                "{line:?}"
            );
        }
        assert_eq!(parse_line(b"1,\xff,0,0", &MPS2), LineKind::Garbage);
        assert_eq!(parse_line(b"  # MPU6050 ready", &MPS2), LineKind::Comment);
        assert_eq!(parse_line(b" \t\r", &MPS2), LineKind::Blank);
    }

    #[test]
    fn lines_split_across_reads_are_joined() {
        let (out, counts) = read_all(&[b"10,1,2", b",3\r\n20,4,5,6\n3", b"0,7,8,9", b"\n"], MPS2);
        assert_eq!(counts.samples, 3);
        assert_eq!(counts.garbage, 0);
        let t: Vec<u32> = out.iter().map(|s| s.t_us).collect();
        assert_eq!(t, [10, 20, 30]);
        assert_eq!(out[2].accel, [7.0, 8.0, 9.0]);
    }

    #[test]
    fn an_unterminated_line_waits_for_its_newline() {
        let mut reader = LineReader::new(MPS2);
        let mut out = Vec::new();
        reader.feed(b"10,1,2,3", &mut out);
        assert!(out.is_empty());
        assert_eq!(reader.counts().total(), 0);
        reader.feed(b"\n", &mut out);
        assert_eq!(out.len(), 1);
    }

    #[test]
    fn comments_and_blanks_are_not_garbage() {
        let (out, counts) = read_all(&[b"# hello\n\n\r\n  \n1,0,0,0\nbad\n"], COUNTS_16G);
        assert_eq!(out.len(), 1);
        assert_eq!(
            counts,
            LineCounts {
                samples: 1,
                garbage: 1,
                comments: 1,
                blanks: 3
            }
        );
    }

    #[test]
    fn overlong_lines_are_one_garbage_and_memory_stays_bounded() {
        let mut reader = LineReader::new(MPS2);
        let mut out = Vec::new();
        // 10 kB without a newline, in small pieces, then a newline and a good line.
        for _ in 0..1000 {
            reader.feed(b"1234567890", &mut out);
            assert!(reader.pending.len() <= MAX_LINE);
        }
        reader.feed(b"\n5,1,2,3\n", &mut out);
        assert_eq!(reader.counts().garbage, 1);
        assert_eq!(out, [sample("5,1,2,3", &MPS2)]);
        // Exactly MAX_LINE bytes is still a line (spaces pad a valid one).
        let mut long = vec![b' '; MAX_LINE - 7];
        long.extend_from_slice(b"6,1,2,3\n");
        reader.feed(&long, &mut out);
        assert_eq!(out.len(), 2);
        let mut longer = vec![b' '; MAX_LINE - 6];
        longer.extend_from_slice(b"7,1,2,3\n");
        reader.feed(&longer, &mut out);
        assert_eq!(out.len(), 2);
        assert_eq!(reader.counts().garbage, 2);
    }
}

#[cfg(test)]
mod proptests {
    use super::*;
    use proptest::prelude::*;

    const FORMAT: LineFormat = LineFormat {
        units: ImuUnits::Counts,
        range_g: 8.0,
    };

    /// Feeds `bytes` cut at `cuts` (positions, any order, any repeats).
    fn feed_in_pieces(bytes: &[u8], cuts: &[usize]) -> (Vec<BridgeSample>, LineCounts) {
        let mut cuts: Vec<usize> = cuts.iter().map(|c| c % (bytes.len() + 1)).collect();
        cuts.push(0);
        cuts.push(bytes.len());
        cuts.sort_unstable();
        let mut reader = LineReader::new(FORMAT);
        let mut out = Vec::new();
        for w in cuts.windows(2) {
            reader.feed(&bytes[w[0]..w[1]], &mut out);
            assert!(reader.pending.len() <= MAX_LINE);
        }
        (out, reader.counts())
    }

    /// A bridge line: time, three counts, maybe gyro, with spaces and CR here and there.
    fn valid_line() -> impl Strategy<Value = (String, u32, [i16; 3])> {
        (
            any::<u32>(),
            any::<[i16; 3]>(),
            proptest::option::of(any::<[i16; 3]>()),
            any::<bool>(),
            any::<bool>(),
        )
            .prop_map(|(t, a, gyro, spaced, crlf)| {
                let sep = if spaced { " , " } else { "," };
                let mut line = format!("{t}{sep}{}{sep}{}{sep}{}", a[0], a[1], a[2]);
                if let Some(g) = gyro {
                    line += &format!("{sep}{}{sep}{}{sep}{}", g[0], g[1], g[2]);
                }
                if crlf {
                    line.push('\r');
                }
                (line, t, a)
            })
    }

    /// A line that cannot parse: it starts with a letter (so is neither blank nor a comment nor
    /// a number), then anything but a newline, possibly far past MAX_LINE.
    fn garbage_line() -> impl Strategy<Value = Vec<u8>> {
        proptest::collection::vec(
            any::<u8>().prop_filter("no newline", |&b| b != b'\n'),
            0..600,
        )
        .prop_map(|mut bytes| {
            bytes.insert(0, b'x');
            bytes
        })
    }

    proptest! {
        #![proptest_config(crate::testing::proptest_cases(300))]

        #[test]
        fn arbitrary_bytes_never_panic_and_chunking_does_not_matter(
            bytes in proptest::collection::vec(any::<u8>(), 0..2000),
            cuts in proptest::collection::vec(any::<usize>(), 0..40),
        ) {
            let (whole, whole_counts) = feed_in_pieces(&bytes, &[]);
            let (pieces, piece_counts) = feed_in_pieces(&bytes, &cuts);
            prop_assert_eq!(&whole, &pieces);
            prop_assert_eq!(whole_counts, piece_counts);
            prop_assert_eq!(whole_counts.samples, whole.len() as u64);
            // Every newline ends exactly one line; an unterminated overlong tail is counted too.
            let newlines = bytes.iter().filter(|&&b| b == b'\n').count() as u64;
            let tail = bytes.len() - bytes.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1);
            prop_assert_eq!(whole_counts.total(), newlines + u64::from(tail > MAX_LINE));
        }

        #[test]
        fn valid_lines_survive_among_garbage(
            lines in proptest::collection::vec(
                prop_oneof![valid_line().prop_map(Ok), garbage_line().prop_map(Err)],
                0..60,
            ),
            cuts in proptest::collection::vec(any::<usize>(), 0..40),
        ) {
            let mut stream = Vec::new();
            let mut expected = Vec::new();
            let mut garbage = 0;
            for line in &lines {
                match line {
                    Ok((text, t, a)) => {
                        stream.extend_from_slice(text.as_bytes());
                        expected.push((*t, *a));
                    }
                    Err(bytes) => {
                        stream.extend_from_slice(bytes);
                        garbage += 1;
                    }
                }
                stream.push(b'\n');
            }
            let (out, counts) = feed_in_pieces(&stream, &cuts);
            // The message about a garbage stream shows the start of its last garbage line.
            let mut reader = LineReader::new(FORMAT);
            reader.feed(&stream, &mut Vec::new());
            let last = lines.iter().rev().find_map(|l| l.as_ref().err());
            let shown = last.map(|b| b[..b.len().min(GARBAGE_SAMPLE)].escape_ascii().to_string());
            prop_assert_eq!(reader.last_garbage(), shown);
            prop_assert_eq!(reader.bytes(), stream.len() as u64);
            prop_assert_eq!(counts.garbage, garbage);
            prop_assert_eq!(counts.samples, expected.len() as u64);
            prop_assert_eq!(counts.total(), lines.len() as u64);
            let scale = FORMAT.count_scale();
            for (s, (t, a)) in out.iter().zip(&expected) {
                prop_assert_eq!(s.t_us, *t);
                for (got, count) in s.accel.iter().zip(a) {
                    prop_assert_eq!(*got, f64::from(*count) * scale);
                }
            }
        }

        #[test]
        fn a_mutated_stream_never_loses_untouched_lines(
            lines in proptest::collection::vec(valid_line(), 1..40),
            flips in proptest::collection::vec((any::<usize>(), any::<u8>()), 0..10),
            cuts in proptest::collection::vec(any::<usize>(), 0..20),
        ) {
            let mut stream = Vec::new();
            let mut spans = Vec::new();
            for (text, _, _) in &lines {
                let start = stream.len();
                stream.extend_from_slice(text.as_bytes());
                stream.push(b'\n');
                spans.push(start..stream.len());
            }
            let mut touched = vec![false; lines.len()];
            for &(at, byte) in &flips {
                let at = at % stream.len();
                if stream[at] != byte {
                    stream[at] = byte;
                    // A changed byte may merge or split its line with a neighbour's.
                    let i = spans.iter().position(|s| s.contains(&at)).unwrap();
                    let neighbours = i.saturating_sub(1)..(i + 2).min(lines.len());
                    touched[neighbours].fill(true);
                }
            }
            let (out, counts) = feed_in_pieces(&stream, &cuts);
            prop_assert!(counts.total() <= lines.len() as u64 + flips.len() as u64);
            for (i, (_, t, _)) in lines.iter().enumerate() {
                if !touched[i] {
                    prop_assert!(out.iter().any(|s| s.t_us == *t), "line {} lost", i);
                }
            }
        }
    }
}
