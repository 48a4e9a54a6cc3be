//! Recorded accelerometer samples and the CSV files they come in.
//!
//! Two layouts are read: Klipper's resonance-tool CSV (`#time,accel_x,accel_y,accel_z`, time in
//! seconds, acceleration in mm/s², which is what Klipper writes) and a plain `time,ax,ay,az`
//! header with acceleration in m/s². Columns are found by name, so extra columns (gyro, …) and
//! other orders are fine. Inside quell everything is m/s².
#![allow(
    clippy::indexing_slicing,
    reason = "CSV columns found by header name, lines by the index of the line that failed, times of a non-empty table"
)]

use std::fmt;
use std::path::{Path, PathBuf};
use std::str::FromStr;

use thiserror::Error;

/// A unit of acceleration in a file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AccelUnit {
    MetersPerSecond2,
    MillimetersPerSecond2,
    StandardGravity,
}

impl AccelUnit {
    /// Factor that turns a value in this unit into m/s².
    pub(crate) fn to_si(self) -> f64 {
        match self {
            Self::MetersPerSecond2 => 1.0,
            Self::MillimetersPerSecond2 => 1e-3,
            Self::StandardGravity => crate::analysis::synth::G,
        }
    }
}

impl FromStr for AccelUnit {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s
            .trim()
            .to_ascii_lowercase()
            .replace('^', "")
            .replace('²', "2")
            .as_str()
        {
            "m/s2" | "mps2" | "si" => Ok(Self::MetersPerSecond2),
            "mm/s2" | "mmps2" => Ok(Self::MillimetersPerSecond2),
            "g" => Ok(Self::StandardGravity),
            _ => Err(format!("unknown unit '{s}' (expected m/s2, mm/s2 or g)")),
        }
    }
}

impl fmt::Display for AccelUnit {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::MetersPerSecond2 => "m/s²",
            Self::MillimetersPerSecond2 => "mm/s²",
            Self::StandardGravity => "g",
        })
    }
}

/// Uniformly sampled three-axis acceleration, m/s².
#[derive(Debug, Clone, PartialEq)]
pub struct AccelRecord {
    /// Time of the first sample, s.
    pub start_s: f64,
    pub sample_rate_hz: f64,
    pub axes: [Vec<f64>; 3],
    /// Unit the file was read in.
    pub unit: AccelUnit,
    /// Gaps (intervals over 1.5 sample periods) that were bridged by linear interpolation.
    pub gaps: usize,
    /// Whether the timestamps were irregular enough that the record was resampled.
    pub resampled: bool,
}

impl AccelRecord {
    pub fn len(&self) -> usize {
        self.axes[0].len()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    pub fn end_s(&self) -> f64 {
        self.start_s + self.len().saturating_sub(1) as f64 / self.sample_rate_hz
    }

    pub fn axis_slices(&self) -> [&[f64]; 3] {
        [&self.axes[0], &self.axes[1], &self.axes[2]]
    }
}

/// What is wrong with a CSV file; every variant names the file, and the line where there is one.
#[derive(Debug, Error)]
pub enum CsvError {
    #[error("cannot read {}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{}: no samples (the file is empty or has only a header)", path.display())]
    Empty { path: PathBuf },
    #[error("{}:{line}: {message}", path.display())]
    Line {
        path: PathBuf,
        line: usize,
        message: String,
    },
    #[error("{}: {message}", path.display())]
    File { path: PathBuf, message: String },
}

/// Timestamps may jitter this much (fraction of a period) before the record is resampled.
const JITTER_TOLERANCE: f64 = 0.01;
/// Longest line, bytes: a sample line is a few dozen; more is not an accelerometer CSV.
pub(crate) const MAX_LINE_BYTES: usize = 4096;
/// Most samples read from a file, and most after resampling: one analysis window.
pub(crate) const MAX_SAMPLES: usize = crate::analysis::MAX_WINDOW_SAMPLES;

#[cfg(test)]
/// Reads an accelerometer CSV. `unit` overrides the unit implied by the header.
pub(crate) fn read_csv(path: &Path, unit: Option<AccelUnit>) -> Result<AccelRecord, CsvError> {
    let file = std::fs::File::open(path).map_err(|source| CsvError::Io {
        path: path.to_owned(),
        source,
    })?;
    read_csv_from(std::io::BufReader::new(file), path, unit)
}

#[cfg(test)]
/// Parses CSV text; `path` is only used in error messages.
pub(crate) fn parse_csv(
    text: &str,
    path: &Path,
    unit: Option<AccelUnit>,
) -> Result<AccelRecord, CsvError> {
    read_csv_from(text.as_bytes(), path, unit)
}

/// Which column holds what.
struct Columns {
    time: usize,
    axes: [usize; 3],
    count: usize,
    unit: AccelUnit,
}

fn header_columns(names: &[&str], path: &Path, line: usize) -> Result<Columns, CsvError> {
    let normal: Vec<String> = names
        .iter()
        .map(|n| n.trim().trim_start_matches('#').trim().to_ascii_lowercase())
        .collect();
    let find = |candidates: &[&str]| normal.iter().position(|n| candidates.contains(&n.as_str()));
    let missing = |what: &str| CsvError::Line {
        path: path.to_owned(),
        line,
        message: format!(
            "header has no {what} column (expected '#time,accel_x,accel_y,accel_z' or \
             'time,ax,ay,az'), found '{}'",
            names.join(",")
        ),
    };
    let time = find(&["time", "t", "time_s", "timestamp"]).ok_or_else(|| missing("time"))?;
    let mut axes = [0; 3];
    for (i, axis) in ["x", "y", "z"].iter().enumerate() {
        let names = [
            format!("accel_{axis}"),
            format!("a{axis}"),
            format!("acc_{axis}"),
            axis.to_string(),
        ];
        let refs: Vec<&str> = names.iter().map(String::as_str).collect();
        axes[i] = find(&refs).ok_or_else(|| missing(&format!("{axis} acceleration")))?;
    }
    let klipper = normal[axes[0]].starts_with("accel_");
    Ok(Columns {
        time,
        axes,
        count: names.len(),
        unit: if klipper {
            AccelUnit::MillimetersPerSecond2
        } else {
            AccelUnit::MetersPerSecond2
        },
    })
}

/// Reads the next line (without its end) into `buf`, at most [`MAX_LINE_BYTES`] of it; `false`
/// at the end of the input. A line that is too long, binary or not UTF-8 is an error message.
fn next_line(reader: &mut impl std::io::BufRead, buf: &mut Vec<u8>) -> Result<bool, String> {
    use std::io::{BufRead, Read};
    buf.clear();
    let read = reader
        .take(MAX_LINE_BYTES as u64 + 1)
        .read_until(b'\n', buf)
        .map_err(|e| format!("cannot read: {e}"))?;
    if read == 0 {
        return Ok(false);
    }
    if let Some(at) = buf.iter().position(|&b| b == 0) {
        return Err(format!(
            "a NUL byte at column {}: a binary file, not CSV",
            at + 1
        ));
    }
    if buf.last() == Some(&b'\n') {
        buf.pop();
    } else if buf.len() > MAX_LINE_BYTES {
        return Err(format!(
            "line longer than {MAX_LINE_BYTES} bytes (is it an accelerometer CSV?)"
        ));
    }
    if let Err(e) = std::str::from_utf8(buf) {
        return Err(format!(
            "not UTF-8 text (an invalid byte at column {})",
            e.valid_up_to() + 1
        ));
    }
    Ok(true)
}

/// Reads CSV from `reader` line by line, never holding more than one line of text, and at
/// most [`MAX_SAMPLES`] samples; `path` is only used in error messages.
pub fn read_csv_from(
    mut reader: impl std::io::BufRead,
    path: &Path,
    unit: Option<AccelUnit>,
) -> Result<AccelRecord, CsvError> {
    let mut columns: Option<Columns> = None;
    let mut times = Vec::new();
    let mut lines = Vec::new();
    let mut values: [Vec<f64>; 3] = Default::default();
    let line_error = |line: usize, message: String| CsvError::Line {
        path: path.to_owned(),
        line,
        message,
    };
    let mut buf = Vec::new();
    let mut line = 0;
    while next_line(&mut reader, &mut buf).map_err(|m| line_error(line + 1, m))? {
        line += 1;
        let text = std::str::from_utf8(&buf).expect("checked by next_line");
        // A byte order mark, as spreadsheet programs write, is not part of the header.
        let text = if line == 1 {
            text.trim_start_matches('\u{feff}')
        } else {
            text
        };
        let content = text.trim();
        if content.is_empty() {
            continue;
        }
        let fields: Vec<&str> = content.split(',').map(str::trim).collect();
        let numeric = fields.iter().all(|f| f.parse::<f64>().is_ok());
        if columns.is_none() {
            if !numeric {
                match header_columns(&fields, path, line) {
                    Ok(found) => columns = Some(found),
                    // A comment before the header.
                    Err(_) if content.starts_with('#') => {}
                    Err(e) => return Err(e),
                }
                continue;
            }
            // No header: time and three axes, in m/s².
            columns = Some(Columns {
                time: 0,
                axes: [1, 2, 3],
                count: 4,
                unit: AccelUnit::MetersPerSecond2,
            });
        }
        if content.starts_with('#') {
            continue; // a comment
        }
        let cols = columns.as_ref().expect("set above");
        if fields.len() < cols.count {
            return Err(line_error(
                line,
                format!("expected {} fields, found {}", cols.count, fields.len()),
            ));
        }
        if times.len() == MAX_SAMPLES {
            return Err(line_error(
                line,
                format!("more than {MAX_SAMPLES} samples: the most one analysis window takes"),
            ));
        }
        let number = |i: usize| -> Result<f64, CsvError> {
            fields[i]
                .parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| line_error(line, format!("'{}' is not a finite number", fields[i])))
        };
        let t = number(cols.time)?;
        if let Some(&previous) = times.last()
            && t <= previous
        {
            return Err(line_error(
                line,
                format!("time {t} s does not increase (previous sample at {previous} s)"),
            ));
        }
        times.push(t);
        lines.push(line);
        for (axis, &column) in values.iter_mut().zip(&cols.axes) {
            axis.push(number(column)?);
        }
    }
    let Some(cols) = columns else {
        return Err(CsvError::Empty {
            path: path.to_owned(),
        });
    };
    if times.len() < 2 {
        return Err(CsvError::Empty {
            path: path.to_owned(),
        });
    }
    let unit = unit.unwrap_or(cols.unit);
    for axis in values.iter_mut() {
        axis.iter_mut().for_each(|v| *v *= unit.to_si());
    }
    uniform(times, values, unit).map_err(|(sample, message)| match sample {
        Some(i) => line_error(lines[i], message),
        None => CsvError::File {
            path: path.to_owned(),
            message,
        },
    })
}

/// The value `frac` (0 to 1) of the way from `a` to `b`: how a gap is bridged, here and on
/// the live IMU path.
pub(crate) fn lerp(a: f64, b: f64, frac: f64) -> f64 {
    a + frac * (b - a)
}

/// Puts samples on a uniform time grid: as they are when the timestamps are regular, by linear
/// interpolation at the median period when they jitter or have gaps. The resampled length is
/// checked before anything is allocated; an error names the sample after the longest gap.
fn uniform(
    times: Vec<f64>,
    values: [Vec<f64>; 3],
    unit: AccelUnit,
) -> Result<AccelRecord, (Option<usize>, String)> {
    let mut periods: Vec<f64> = times.windows(2).map(|w| w[1] - w[0]).collect();
    let mid = periods.len() / 2;
    let period = *periods.select_nth_unstable_by(mid, f64::total_cmp).1;
    let gaps = times
        .windows(2)
        .filter(|w| w[1] - w[0] > 1.5 * period)
        .count();
    let regular = times
        .windows(2)
        .all(|w| ((w[1] - w[0]) - period).abs() <= JITTER_TOLERANCE * period);
    let start_s = times[0];
    let span = times[times.len() - 1] - start_s;
    if !(span.is_finite() && span > 0.0 && period > 0.0) {
        return Err((
            None,
            format!("the timestamps span {span} s: not a usable time base"),
        ));
    }
    if regular {
        return Ok(AccelRecord {
            start_s,
            // The mean period over the whole record is the most precise rate.
            sample_rate_hz: (times.len() - 1) as f64 / span,
            axes: values,
            unit,
            gaps: 0,
            resampled: false,
        });
    }
    let count = (span / period).floor() + 1.0;
    let limit = MAX_SAMPLES.min(50 * times.len()) as f64;
    if count > limit {
        let (after, gap) = times
            .windows(2)
            .map(|w| w[1] - w[0])
            .enumerate()
            .max_by(|a, b| a.1.total_cmp(&b.1))
            .expect("two samples or more");
        return Err((
            Some(after + 1),
            format!(
                "time {} s is {gap} s after the sample before: resampled at the median period of \
                 {period} s the record would hold {count:.0} samples, more than {limit:.0} \
                 (a far-away or garbled timestamp?)",
                times[after + 1]
            ),
        ));
    }
    let count = count as usize;
    let mut axes: [Vec<f64>; 3] = Default::default();
    let mut j = 0;
    for n in 0..count {
        let t = start_s + n as f64 * period;
        while j + 2 < times.len() && times[j + 1] < t {
            j += 1;
        }
        let frac = ((t - times[j]) / (times[j + 1] - times[j])).clamp(0.0, 1.0);
        for (out, v) in axes.iter_mut().zip(&values) {
            out.push(lerp(v[j], v[j + 1], frac));
        }
    }
    Ok(AccelRecord {
        start_s,
        sample_rate_hz: 1.0 / period,
        axes,
        unit,
        gaps,
        resampled: true,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<AccelRecord, CsvError> {
        parse_csv(text, Path::new("rec.csv"), None)
    }

    #[test]
    fn klipper_layout_is_mm_per_s2() {
        let r = parse(
            "#time,accel_x,accel_y,accel_z\n0.0,1000,0,-9806.65\n0.01,2000,0,0\n0.02,0,0,0\n",
        )
        .unwrap();
        assert_eq!(r.unit, AccelUnit::MillimetersPerSecond2);
        assert!((r.sample_rate_hz - 100.0).abs() < 1e-9);
        assert_eq!(r.axes[0], vec![1.0, 2.0, 0.0]);
        assert!((r.axes[2][0] + 9.80665).abs() < 1e-12);
    }

    #[test]
    fn plain_header_in_any_order_with_extra_columns() {
        let r = parse("ax,time,gx,ay,az\n1,0,9,2,3\n4,0.5,9,5,6\n").unwrap();
        assert_eq!(r.unit, AccelUnit::MetersPerSecond2);
        assert_eq!(r.axes, [vec![1.0, 4.0], vec![2.0, 5.0], vec![3.0, 6.0]]);
        assert_eq!(r.sample_rate_hz, 2.0);
    }

    #[test]
    fn unit_override_and_headerless() {
        let r = parse_csv(
            "0,1,0,0\n1,1,0,0\n",
            Path::new("x"),
            Some(AccelUnit::StandardGravity),
        );
        assert!((r.unwrap().axes[0][0] - 9.80665).abs() < 1e-12);
        assert_eq!(
            "mm/s^2".parse::<AccelUnit>(),
            Ok(AccelUnit::MillimetersPerSecond2)
        );
    }

    #[test]
    fn gaps_are_bridged() {
        let r = parse("time,ax,ay,az\n0,0,0,0\n1,1,0,0\n3,3,0,0\n4,4,0,0\n").unwrap();
        assert!(r.resampled);
        assert_eq!(r.gaps, 1);
        assert_eq!(r.axes[0], vec![0.0, 1.0, 2.0, 3.0, 4.0]);
    }

    #[test]
    fn errors_name_file_and_line() {
        let e = parse("time,ax,ay,az\n0,1,2,3\n0.1,1,x,3\n")
            .unwrap_err()
            .to_string();
        assert_eq!(e, "rec.csv:3: 'x' is not a finite number");
        let e = parse("time,ax,ay,az\n0,1,2,3\n0.1,1,2\n")
            .unwrap_err()
            .to_string();
        assert_eq!(e, "rec.csv:3: expected 4 fields, found 3");
        let e = parse("time,ax,ay,az\n0,1,2,3\n0,1,2,3\n")
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("rec.csv:3: time 0 s does not increase"),
            "{e}"
        );
        let e = parse("time,foo,bar\n").unwrap_err().to_string();
        assert!(
            e.starts_with("rec.csv:1: header has no x acceleration column"),
            "{e}"
        );
        assert!(matches!(parse(""), Err(CsvError::Empty { .. })));
        assert!(matches!(
            parse("#time,accel_x,accel_y,accel_z\n"),
            Err(CsvError::Empty { .. })
        ));
        let commented =
            parse("# from the bench\n#time,accel_x,accel_y,accel_z\n0,1,2,3\n1,1,2,3\n");
        assert_eq!(commented.unwrap().len(), 2);
        let e = parse("time,ax,ay,az\n0,nan,2,3\n1,1,2,3\n")
            .unwrap_err()
            .to_string();
        assert_eq!(e, "rec.csv:2: 'nan' is not a finite number");
    }

    #[test]
    fn a_byte_order_mark_and_crlf_line_ends_are_fine() {
        let r = parse("\u{feff}#time,accel_x,accel_y,accel_z\r\n0,1,2,3\r\n0.5,4,5,6\r\n").unwrap();
        assert_eq!(r.unit, AccelUnit::MillimetersPerSecond2);
        assert_eq!(r.len(), 2);
    }

    #[test]
    fn a_far_away_timestamp_is_named_before_anything_is_resampled() {
        // 16 MB of this resampled to 4.9·10⁷ samples before.
        let mut text = String::from("time,ax,ay,az\n");
        for n in 0..1000 {
            text += &format!(
                "{},0,0,1\n",
                n as f64 * 0.001 + if n % 3 == 0 { 1e-4 } else { 0.0 }
            );
        }
        text += "49000,0,0,1\n";
        let e = parse(&text).unwrap_err().to_string();
        assert!(e.starts_with("rec.csv:1002: time 49000 s is "), "{e}");
        assert!(e.contains("far-away"), "{e}");
    }

    #[test]
    fn endless_binary_and_long_lines_are_refused_at_their_line() {
        let e = read_csv(Path::new("/dev/zero"), None)
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("/dev/zero:1: "), "{e}");
        let long = format!("time,ax,ay,az\n0,1,2,{}\n", "3".repeat(MAX_LINE_BYTES));
        let e = parse(&long).unwrap_err().to_string();
        assert!(
            e.starts_with("rec.csv:2: line longer than 4096 bytes"),
            "{e}"
        );
        let e = read_csv_from(
            &b"time,ax,ay,az\n0,1,\xff,3\n"[..],
            Path::new("b.csv"),
            None,
        )
        .unwrap_err()
        .to_string();
        assert_eq!(e, "b.csv:2: not UTF-8 text (an invalid byte at column 5)");
        let e = read_csv_from(
            &b"time,ax,ay,az\n0,1\x002,3\n"[..],
            Path::new("b.csv"),
            None,
        )
        .unwrap_err()
        .to_string();
        assert!(e.starts_with("b.csv:2: a NUL byte at column 4"), "{e}");
    }

    proptest::proptest! {
        #![proptest_config(crate::testing::proptest_cases(300))]

        /// Arbitrary bytes: never a panic, and every error names the file (and a line within
        /// the input where it has one).
        #[test]
        fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(proptest::prelude::any::<u8>(), 0..600)) {
            check_located(&bytes);
        }

        /// Mutations of a valid file: each line replaced, cut or duplicated, numbers made huge.
        #[test]
        fn mutated_csv_never_panics(
            edits in proptest::collection::vec((0usize..40, 0usize..8), 1..6),
        ) {
            let mut lines: Vec<String> = std::iter::once("#time,accel_x,accel_y,accel_z".to_string())
                .chain((0..30).map(|n| format!("{},{},0,-9806", n as f64 * 0.005, n % 7)))
                .collect();
            for (at, how) in edits {
                let at = at % lines.len();
                let replacement = match how {
                    0 => String::new(),
                    1 => "1e308,1,2,3".into(),
                    2 => lines[at].replace(',', ""),
                    3 => format!("{},x", lines[at]),
                    4 => "\u{feff}time,ax".into(),
                    5 => "-1e-300,nan,inf,3".into(),
                    6 => lines[at].repeat(3),
                    _ => "# comment".into(),
                };
                lines[at] = replacement;
            }
            check_located(lines.join("\n").as_bytes());
        }
    }

    fn check_located(bytes: &[u8]) {
        let total_lines = bytes.split(|&b| b == b'\n').count();
        match read_csv_from(bytes, Path::new("p.csv"), None) {
            Ok(r) => assert!(r.len() >= 2 && r.len() <= MAX_SAMPLES && r.sample_rate_hz > 0.0),
            Err(CsvError::Line { line, .. }) => assert!((1..=total_lines).contains(&line)),
            Err(e) => assert!(e.to_string().starts_with("p.csv: "), "{e}"),
        }
    }
}
