//! Recordings lose nothing silently and pass the standard tools (issue 11).
//!
//! One committed fixture per class of damage, under tests/fixtures/recording/, all made from
//! one intact recording by `write_the_fixtures` (ignored; run it to remake them):
//! - intact.mcap: a recorded move (many chunks), and the base of the others;
//! - flipped.mcap: one byte flipped inside a chunk's messages;
//! - cut-on-record.mcap: cut on a record boundary after a chunk, what `kill -9` leaves;
//! - cut-mid-record.mcap: cut inside a chunk (a write cut off);
//! - repeated-chunk.mcap: a chunk written twice;
//! - nan-samples.mcap: samples with NaN (from a diverging simulation, say);
//! - old-unchunked.mcap: the format before chunks (top-level messages, log times as the events
//!   had them), which must still read;
//! - no-header.mcap: the MCAP magic and then garbage.
#![allow(clippy::unwrap_used, clippy::indexing_slicing)] // a test that panics fails, as it should

use std::path::{Path, PathBuf};
use std::process::Command as StdCommand;

use assert_cmd::Command;

fn quell() -> Command {
    Command::cargo_bin("quell").unwrap()
}

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/recording")
        .join(name)
}

const BUNDLED: [&str; 2] = ["recordings/survey-3x3.mcap", "recordings/moves-abc.mcap"];

/// `quell export FILE`: exit status, stderr, and imu.csv's sample lines.
fn export(file: &Path) -> (i32, String, Vec<String>) {
    let dir = tempfile::tempdir().unwrap();
    let out = quell()
        .arg("export")
        .arg(file)
        .arg("--csv")
        .arg(dir.path())
        .timeout(std::time::Duration::from_secs(60))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr).to_string();
    let imu = std::fs::read_to_string(dir.path().join("imu.csv")).unwrap_or_default();
    let lines = imu.lines().skip(1).map(str::to_owned).collect();
    (out.status.code().unwrap_or(-1), stderr, lines)
}

/// Whether every line of `part` is in `whole`, in order (nothing invented or altered).
fn is_subsequence(part: &[String], whole: &[String]) -> bool {
    let mut rest = whole.iter();
    part.iter().all(|line| rest.any(|w| w == line))
}

/// Runs check_mcap.py on `files`; skips (prints why) where Python's `mcap` is missing, unless
/// CI is set.
fn python_check(files: &[&Path]) {
    let script = fixture("check_mcap.py");
    let out = StdCommand::new("python3").arg(&script).args(files).output();
    let missing = match &out {
        Err(e) => Some(format!("python3 cannot run: {e}")),
        Ok(o) if o.status.code() == Some(3) => Some(String::from_utf8_lossy(&o.stderr).into()),
        Ok(_) => None,
    };
    if let Some(why) = missing {
        assert!(
            std::env::var_os("CI").is_none(),
            "the MCAP check needs Python's mcap package (pip install mcap): {why}"
        );
        eprintln!("skipped: the MCAP check needs Python's mcap package (pip install mcap): {why}");
        return;
    }
    let out = out.unwrap();
    assert!(
        out.status.success(),
        "check_mcap.py: {}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn fresh_and_bundled_recordings_pass_the_python_mcap_reader() {
    let dir = tempfile::tempdir().unwrap();
    let moved = dir.path().join("move.mcap");
    let surveyed = dir.path().join("survey.mcap");
    quell()
        .args(["move", "--to", "10,10", "--window", "1", "--record"])
        .arg(&moved)
        .timeout(std::time::Duration::from_secs(120))
        .assert()
        .success();
    quell()
        .env("XDG_DATA_HOME", dir.path())
        .args(["survey", "--grid", "0,45;0,45", "--record"])
        .arg(&surveyed)
        .timeout(std::time::Duration::from_secs(300))
        .assert()
        .success();
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let bundled: Vec<PathBuf> = BUNDLED.iter().map(|b| root.join(b)).collect();
    let intact = fixture("intact.mcap");
    let mut files = vec![moved.as_path(), surveyed.as_path(), intact.as_path()];
    files.extend(bundled.iter().map(PathBuf::as_path));
    // The same in Rust (runs without Python): log times in file order, through the mcap crate.
    for file in &files {
        let bytes = std::fs::read(file).unwrap();
        let mut last = 0;
        for m in mcap::MessageStream::new(&bytes).unwrap() {
            let m = m.unwrap();
            assert!(m.log_time >= last, "{}: log time goes back", file.display());
            last = m.log_time;
        }
    }
    python_check(&files);
}

#[test]
fn the_python_check_fails_on_the_old_format_and_on_damage() {
    // A check that cannot fail proves nothing: the old format (no chunks, move_end stamped
    // back in time) and a flipped byte must fail it.
    let script = fixture("check_mcap.py");
    for name in ["old-unchunked.mcap", "flipped.mcap"] {
        let Ok(out) = StdCommand::new("python3")
            .arg(&script)
            .arg(fixture(name))
            .output()
        else {
            return python_check(&[]);
        };
        if out.status.code() == Some(3) {
            return python_check(&[&fixture(name)]);
        }
        assert_eq!(out.status.code(), Some(1), "{name}");
    }
}

#[test]
fn a_flipped_byte_loses_its_chunk_says_so_and_the_rest_reads() {
    let (_, _, intact) = export(&fixture("intact.mcap"));
    let (code, stderr, read) = export(&fixture("flipped.mcap"));
    assert_eq!(code, 0, "{stderr}");
    assert!(
        stderr.contains("warning:")
            && stderr.contains("flipped.mcap")
            && stderr.contains("messages lost")
            && stderr.contains("fails its CRC")
            && stderr.contains("s of session"),
        "{stderr}"
    );
    assert!(
        is_subsequence(&read, &intact),
        "no sample altered or invented"
    );
    assert!(read.len() < intact.len(), "the damaged chunk is not used");
    assert!(
        read.len() > intact.len() * 3 / 4,
        "the chunks after it read: {} of {}",
        read.len(),
        intact.len()
    );
    assert_eq!(read.last(), intact.last(), "read to the end");
}

#[test]
fn a_file_cut_by_a_kill_reads_what_is_whole_and_says_where_it_stops() {
    let (_, _, intact) = export(&fixture("intact.mcap"));
    for (name, how) in [
        ("cut-on-record.mcap", "on a record boundary"),
        ("cut-mid-record.mcap", "inside a record"),
    ] {
        let (code, stderr, read) = export(&fixture(name));
        assert_eq!(code, 0, "{stderr}");
        assert!(
            stderr.contains("incomplete") && stderr.contains(how) && stderr.contains("read to"),
            "{name}: {stderr}"
        );
        assert!(!read.is_empty() && read.len() < intact.len(), "{name}");
        assert_eq!(read, intact[..read.len()], "{name}: a prefix, unaltered");
    }
}

#[test]
fn a_repeated_chunk_is_skipped_not_read_twice() {
    let (_, _, intact) = export(&fixture("intact.mcap"));
    let (code, stderr, read) = export(&fixture("repeated-chunk.mcap"));
    assert_eq!(code, 0, "{stderr}");
    assert!(stderr.contains("repeats messages already read"), "{stderr}");
    assert_eq!(read, intact, "every sample once");
}

#[test]
fn nan_samples_read_back_as_nan_and_are_counted() {
    let (code, stderr, read) = export(&fixture("nan-samples.mcap"));
    assert_eq!(code, 0, "{stderr}");
    assert!(
        stderr.contains("6 messages hold non-finite numbers"),
        "five IMU samples and one joint message: {stderr}"
    );
    let (_, _, intact) = export(&fixture("intact.mcap"));
    assert_eq!(read.len(), intact.len(), "no sample dropped");
    assert_eq!(read.iter().filter(|l| l.contains("NaN")).count(), 5);
    // Analysing them fails or not, but never panics.
    let out = quell()
        .args(["analyze", "--json"])
        .arg(fixture("nan-samples.mcap"))
        .timeout(std::time::Duration::from_secs(60))
        .output()
        .unwrap();
    assert!(matches!(out.status.code(), Some(0..=2)), "{out:?}");
}

#[test]
fn recordings_from_before_chunks_still_read() {
    let (_, _, intact) = export(&fixture("intact.mcap"));
    let (code, stderr, read) = export(&fixture("old-unchunked.mcap"));
    assert_eq!(code, 0, "{stderr}");
    assert!(!stderr.contains("warning"), "{stderr}");
    assert_eq!(read, intact);
}

#[test]
fn garbage_after_the_magic_is_bad_input_naming_the_file() {
    let out = quell()
        .arg("analyze")
        .arg(fixture("no-header.mcap"))
        .timeout(std::time::Duration::from_secs(60))
        .assert()
        .code(2);
    let stderr = String::from_utf8_lossy(&out.get_output().stderr).to_string();
    assert!(
        stderr.contains("no-header.mcap") && stderr.contains("not an MCAP recording"),
        "{stderr}"
    );
    // An endless file is refused by its first bytes, not read forever.
    if Path::new("/dev/zero").exists() {
        let dir = tempfile::tempdir().unwrap();
        quell()
            .args(["export", "/dev/zero", "--csv"])
            .arg(dir.path())
            .timeout(std::time::Duration::from_secs(60))
            .assert()
            .code(2);
    }
}

#[test]
fn a_second_recorder_is_refused_at_once_and_leaves_the_file_alone() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("busy.mcap");
    std::fs::copy(fixture("intact.mcap"), &path).unwrap();
    let before = std::fs::read(&path).unwrap();
    // Another recorder holds the file (as `Recorder::create` does while it records).
    let holder = std::fs::File::open(&path).unwrap();
    holder.lock().unwrap();
    let out = quell()
        .args(["move", "--to", "10,10", "--window", "1", "--record"])
        .arg(&path)
        .timeout(std::time::Duration::from_secs(60))
        .assert()
        .code(1);
    let stderr = String::from_utf8_lossy(&out.get_output().stderr).to_string();
    assert!(
        stderr.contains("busy.mcap") && stderr.contains("another process is recording"),
        "{stderr}"
    );
    assert!(
        out.get_output().stdout.is_empty(),
        "no move report: nothing moved"
    );
    assert_eq!(std::fs::read(&path).unwrap(), before, "the file untouched");
    drop(holder);
    // Free again: the same command records.
    quell()
        .args(["move", "--to", "10,10", "--window", "1", "--record"])
        .arg(&path)
        .timeout(std::time::Duration::from_secs(60))
        .assert()
        .success();
}

#[test]
fn a_full_disk_names_the_file_and_the_os_cause() {
    if !Path::new("/dev/full").exists() {
        eprintln!("skipped: no /dev/full here");
        return;
    }
    // The recorder on a device that fails every write with ENOSPC (the CLI refuses /dev/full
    // as an output before anything runs; this is what a disk that fills mid-run gives it).
    let path = Path::new("/dev/full");
    let sample = quell::rig::Sample {
        t: 0.0,
        accel: [0.0, 0.0, 9.81],
        joints: vec![0.0, 0.0],
        commanded: vec![0.0, 0.0],
        tip: None,
    };
    let failed = quell::recording::Recorder::create(path, "sim", "name = \"sim\"", 200.0)
        .and_then(|mut r| {
            r.samples(&[sample])?;
            r.finish()
        })
        .unwrap_err()
        .to_string();
    assert!(
        failed.contains("/dev/full") && failed.contains("No space left on device (os error 28)"),
        "{failed}"
    );
    // Through the binary: refused before the move, naming why.
    let out = quell()
        .args([
            "move",
            "--to",
            "10,10",
            "--window",
            "1",
            "--record",
            "/dev/full",
        ])
        .timeout(std::time::Duration::from_secs(60))
        .assert()
        .code(2);
    let stderr = String::from_utf8_lossy(&out.get_output().stderr).to_string();
    assert!(
        stderr.contains("--record /dev/full: not a regular file"),
        "{stderr}"
    );
}

/// A real `kill -9` mid-recording: a move on the emulated servo bus (real time), killed once
/// two chunks of samples are on disk. What is on disk reads, with a warning that it stops.
#[test]
fn a_recording_killed_mid_move_reads_to_its_last_chunk() {
    use std::process::Stdio;
    use std::time::{Duration, Instant};
    let dir = tempfile::tempdir().unwrap();
    let link = dir.path().join("bus");
    let quell_bin = env!("CARGO_BIN_EXE_quell");
    let mut emulator = StdCommand::new(quell_bin)
        .arg("emulate")
        .arg("--link")
        .arg(&link)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let deadline = Instant::now() + Duration::from_secs(20);
    while !link.exists() && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(10));
    }
    let file = dir.path().join("killed.mcap");
    let mut mover = StdCommand::new(quell_bin)
        .args(["--profile", "bench", "--port"])
        .arg(&link)
        .args(["move", "--to", "10,10", "--window", "10", "--record"])
        .arg(&file)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    // The profile's chunk, then two of samples.
    let chunks = || {
        let bytes = std::fs::read(&file).unwrap_or_default();
        records(&bytes)
            .iter()
            .filter(|r| r.1 == CHUNK && r.2 <= bytes.len())
            .count()
    };
    while chunks() < 3 && Instant::now() < deadline && mover.try_wait().unwrap().is_none() {
        std::thread::sleep(Duration::from_millis(20));
    }
    let still_running = mover.try_wait().unwrap().is_none();
    let _ = mover.kill(); // SIGKILL
    let _ = mover.wait();
    let _ = emulator.kill();
    let _ = emulator.wait();
    assert!(still_running, "the move ended before the kill");
    assert!(chunks() >= 3, "no samples reached the disk in 20 s");
    let (code, stderr, read) = export(&file);
    assert_eq!(code, 0, "{stderr}");
    assert!(
        stderr.contains("incomplete") && stderr.contains("read to"),
        "{stderr}"
    );
    assert!(!read.is_empty(), "the samples on disk read");
}

// --- The fixtures, made from one recorded move ---

/// The records of an MCAP file: (offset, opcode, offset after).
fn records(bytes: &[u8]) -> Vec<(usize, u8, usize)> {
    let mut out = Vec::new();
    let mut at = 8;
    while at + 9 <= bytes.len() {
        let len = u64::from_le_bytes(bytes[at + 1..at + 9].try_into().unwrap()) as usize;
        out.push((at, bytes[at], at + 9 + len));
        at += 9 + len;
    }
    out
}

const CHUNK: u8 = 0x06;
const DATA_END: u8 = 0x0F;

/// The session the fixtures hold: a recorded raw move of the simulated arm, with a chunk
/// closed every 25 samples (as the 250 ms flush does at 100 Hz).
fn record_intact(path: &Path, nan: bool) {
    use quell::method::moves::{MoveSpec, execute};
    use quell::profile::Profile;
    use quell::recording::{RecordEvent, Recorder};
    use quell::rig::Pace;
    use quell::rig::sim::SimRig;
    let p = Profile::resolve(Some("sim")).unwrap();
    let mut rig = SimRig::new(&p, Pace::AsFastAsPossible).unwrap();
    let spec = MoveSpec {
        from: vec![0.0, 0.0],
        to: vec![0.2, 0.2],
        shaper: None,
        window_s: 1.0,
        control_rate_hz: 200.0,
        limits: None,
    };
    let mut record = execute(&mut rig, &spec).unwrap();
    if nan {
        for s in &mut record.samples[100..105] {
            s.accel[0] = f64::NAN;
        }
        record.samples[150].joints[1] = f64::INFINITY;
    }
    let mut r = Recorder::create(path, &p.name, &p.source, p.imu.rate_hz).unwrap();
    let start = RecordEvent::MoveStart {
        t: record.start_s,
        from_deg: vec![0.0, 0.0],
        to_deg: vec![11.4592, 11.4592],
        shaper: None,
        shaper_type: None,
    };
    r.event(&start, record.start_s).unwrap();
    for chunk in record.samples.chunks(25) {
        r.samples(chunk).unwrap();
        r.flush().unwrap();
    }
    let end = RecordEvent::MoveEnd {
        t: record.command_end_s,
        to_deg: vec![11.4592, 11.4592],
        command_end_s: record.command_end_s,
        window_s: 1.0,
    };
    r.event(&end, record.command_end_s).unwrap();
    r.finish().unwrap();
}

/// The session of `intact` in the format before chunks: top-level messages, each logged at
/// its own time (move_end back in time), as quell wrote them then.
fn unchunked(intact: &[u8]) -> Vec<u8> {
    let mut out = std::io::Cursor::new(Vec::new());
    let mut w = mcap::WriteOptions::new()
        .use_chunks(false)
        .profile("quell")
        .create(&mut out)
        .unwrap();
    let mut ids = std::collections::BTreeMap::new();
    for m in mcap::MessageStream::new(intact).unwrap() {
        let m = m.unwrap();
        let id = *ids.entry(m.channel.topic.clone()).or_insert_with(|| {
            let s = m.channel.schema.as_ref().unwrap();
            let schema = w.add_schema(&s.name, &s.encoding, &s.data).unwrap();
            w.add_channel(schema, &m.channel.topic, "json", &Default::default())
                .unwrap()
        });
        let header = mcap::records::MessageHeader {
            channel_id: id,
            sequence: m.sequence,
            log_time: m.publish_time,
            publish_time: m.publish_time,
        };
        w.write_to_known_channel(&header, &m.data).unwrap();
    }
    w.finish().unwrap();
    drop(w);
    out.into_inner()
}

#[test]
#[ignore = "remakes tests/fixtures/recording/*.mcap"]
fn write_the_fixtures() {
    let dir = fixture("");
    let intact_path = dir.join("intact.mcap");
    record_intact(&intact_path, false);
    record_intact(&dir.join("nan-samples.mcap"), true);
    let intact = std::fs::read(&intact_path).unwrap();
    let recs = records(&intact);
    let chunks: Vec<_> = recs.iter().filter(|r| r.1 == CHUNK).collect();
    assert!(chunks.len() > 10, "{} chunks", chunks.len());
    let write = |name: &str, bytes: &[u8]| std::fs::write(dir.join(name), bytes).unwrap();
    // A byte in the middle of the fourth chunk's records: inside a message.
    let mut flipped = intact.clone();
    let (at, _, end) = *chunks[3];
    flipped[(at + end) / 2] ^= 0x10;
    write("flipped.mcap", &flipped);
    // Everything up to the end of the chunk two thirds in (and its message indexes): what a
    // kill leaves between two flushes.
    let cut_chunk = chunks[chunks.len() * 2 / 3];
    let cut = recs
        .iter()
        .find(|r| r.0 > cut_chunk.0 && r.1 != 0x07)
        .unwrap()
        .0;
    write("cut-on-record.mcap", &intact[..cut]);
    let (at, _, end) = *chunks[chunks.len() / 2];
    write("cut-mid-record.mcap", &intact[..(at + end) / 2]);
    // The fifth chunk again, after itself.
    let (at, _, end) = *chunks[4];
    let mut repeated = intact[..end].to_vec();
    repeated.extend_from_slice(&intact[at..]);
    write("repeated-chunk.mcap", &repeated);
    write("old-unchunked.mcap", &unchunked(&intact));
    write("no-header.mcap", b"\x89MCAP0\r\n garbage, not a record");
    assert!(recs.iter().any(|r| r.1 == DATA_END));
}
