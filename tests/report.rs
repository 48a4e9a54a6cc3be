//! `quell report` as a user runs it: on the bundled recordings and on a fresh experiment, the
//! page's figures checked against the experiment's own figures, and the page opened in a real
//! browser (headless Chromium) and its screenshot read back.
#![allow(clippy::unwrap_used, clippy::indexing_slicing)] // a test that panics fails, as it should

mod zvd_support;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const QUELL: &str = env!("CARGO_BIN_EXE_quell");

fn bundled(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("recordings")
        .join(name)
}

fn quell(args: &[&str]) -> Output {
    Command::new(QUELL).args(args).output().unwrap()
}

/// Exit 2, every one of `needles` in the error.
fn refused(out: &Output, needles: &[&str]) {
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    for n in needles {
        assert!(stderr.contains(n), "expected '{n}' in: {stderr}");
    }
}

fn ok(out: Output) -> Output {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// The numbers in the cells of the Table I row of pose `name`.
fn table_one_row(html: &str, name: &str) -> Vec<f64> {
    let table = &html[html.find("id=\"table1\"").unwrap()..html.find("id=\"moves\"").unwrap()];
    let row = table
        .split("<tr>")
        .find(|r| r.starts_with(&format!("<td class=\"l\">{name}</td>")))
        .unwrap_or_else(|| panic!("no Table I row for {name}: {table}"));
    row.split("<td")
        .skip(2)
        .filter_map(|c| {
            let text = c.split_once('>')?.1.split('<').next()?;
            text.trim_end_matches(" %").parse().ok()
        })
        .collect()
}

/// A 3 × 3 survey of the simulated arm, its map written to `map`.
fn survey_3x3(map: &str) {
    ok(quell(&[
        "survey",
        "--grid",
        "0,45,90;0,45,90",
        "--out",
        map,
        "--quiet",
    ]));
}

/// Every `<svg …>` closed, no address outside the file, no script.
fn self_contained(html: &str) {
    assert_eq!(html.matches("<svg").count(), html.matches("</svg>").count());
    for outside in ["src=", "<script", "<link", "url(", "href=\"http"] {
        assert!(
            !html.contains(outside),
            "the page refers outside: {outside}"
        );
    }
}

#[test]
fn the_bundled_moves_make_a_page_with_table_one_and_each_moves_figures() {
    let dir = tempfile::tempdir().unwrap();
    let (page, svg) = (dir.path().join("moves.html"), dir.path().join("svg"));
    let out = ok(quell(&[
        "report",
        bundled("moves-abc.mcap").to_str().unwrap(),
        "--out",
        page.to_str().unwrap(),
        "--svg",
        svg.to_str().unwrap(),
    ]));
    assert!(String::from_utf8_lossy(&out.stderr).contains("6 moves"));
    let html = std::fs::read_to_string(&page).unwrap();
    assert!(html.len() < 2 << 20, "{} bytes", html.len());
    self_contained(&html);
    // A, B, C: raw and shaped residuals (IMU), the reduction between them, the truth's.
    for name in ["A", "B", "C"] {
        let cells = table_one_row(&html, name);
        let (raw, shaped, reduction) = (cells[0], cells[1], cells[2]);
        assert!(raw > shaped && shaped > 0.0, "{name}: {cells:?}");
        assert!(
            (reduction - 100.0 * (1.0 - shaped / raw)).abs() < 0.2,
            "{name}: {cells:?}"
        );
    }
    // Each shaped move's traces and spectra, drawn over its raw move's, inline and as files.
    for k in [2, 4, 6] {
        for kind in ["traces", "spectrum"] {
            let name = format!("move-{k}-{kind}");
            assert!(html.contains(&format!("<figure id=\"{name}\">")), "{name}");
            let file = std::fs::read_to_string(svg.join(format!("{name}.svg"))).unwrap();
            assert!(file.starts_with("<svg") && file.trim_end().ends_with("</svg>"));
        }
    }
    assert!(html.contains("|H(f)| of the chain") && html.contains("raw, 636.6 mm"));
    // No map in this recording, and the page says how to get one.
    assert!(html.contains("No map"));
}

#[test]
fn the_bundled_survey_makes_a_page_with_the_maps_heatmaps() {
    let dir = tempfile::tempdir().unwrap();
    let page = dir.path().join("survey.html");
    ok(quell(&[
        "report",
        bundled("survey-3x3.mcap").to_str().unwrap(),
        "--out",
        page.to_str().unwrap(),
    ]));
    let html = std::fs::read_to_string(&page).unwrap();
    assert!(html.len() < 2 << 20, "{} bytes", html.len());
    self_contained(&html);
    for layer in [
        "map-mode1-frequency",
        "map-mode2-frequency",
        "map-mode1-damping",
    ] {
        assert!(
            html.contains(&format!("<figure id=\"{layer}\">")),
            "{layer}"
        );
    }
    // The nine nodes of its 3 × 3 grid, each with two modes.
    let nodes = html.split("<tr><td>(").count() - 1;
    assert_eq!(nodes, 9, "the node table");
    assert!(html.contains("9 survey nodes") && html.contains("(45°, 45°)"));
}

#[test]
fn an_experiments_recording_reports_the_reductions_the_experiment_measured() {
    let dir = tempfile::tempdir().unwrap();
    let path = |name: &str| dir.path().join(name).to_str().unwrap().to_string();
    survey_3x3(&path("map.toml"));
    let out = ok(quell(&[
        "experiment",
        "--map",
        &path("map.toml"),
        "--record",
        &path("exp.mcap"),
        "--json",
        "--quiet",
    ]));
    std::fs::write(path("exp.json"), &out.stdout).unwrap();
    let measured: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    // From the recording alone (analysed again, as a replay does) …
    ok(quell(&[
        "report",
        &path("exp.mcap"),
        "--map",
        &path("map.toml"),
        "--out",
        &path("alone.html"),
    ]));
    // … and with the experiment's own document.
    ok(quell(&[
        "report",
        &path("exp.mcap"),
        "--experiment",
        &path("exp.json"),
        "--out",
        &path("with.html"),
    ]));
    let alone = std::fs::read_to_string(path("alone.html")).unwrap();
    let with = std::fs::read_to_string(path("with.html")).unwrap();
    for (i, name) in ["A", "B", "C"].iter().enumerate() {
        let row = &measured["rows"][i];
        let imu = row["imu_reduction_pct"].as_f64().unwrap();
        let truth = row["reduction_pct"].as_f64().unwrap();
        for html in [&alone, &with] {
            let cells = table_one_row(html, name);
            assert!((cells[2] - imu).abs() < 0.06, "{name}: {cells:?} vs {imu}");
            assert!(
                (cells[3] - truth).abs() < 0.06,
                "{name}: {cells:?} vs {truth}"
            );
        }
    }
    // The experiment's rows are its own table on the page.
    assert!(with.contains("<h3>rows</h3>") && with.contains("imu_reduction_pct"));
    assert!(alone.contains("No experiment given") && alone.contains("map-mode1-frequency"));
    // Without --map, the map the experiment was given is the recording's own: not "No map".
    assert!(!with.contains("No map"), "the recorded map");
    assert!(with.contains("map-mode1-frequency"));
}

#[test]
fn a_random_experiments_moves_are_a_table_of_every_variant() {
    let dir = tempfile::tempdir().unwrap();
    let path = |name: &str| dir.path().join(name).to_str().unwrap().to_string();
    survey_3x3(&path("map.toml"));
    let out = ok(quell(&[
        "experiment",
        "--map",
        &path("map.toml"),
        "--random",
        "1",
        "--json",
        "--quiet",
    ]));
    std::fs::write(path("random.json"), &out.stdout).unwrap();
    let doc: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    ok(quell(&[
        "report",
        "--experiment",
        &path("random.json"),
        "--map",
        &path("map.toml"),
        "--out",
        &path("random.html"),
    ]));
    let html = std::fs::read_to_string(path("random.html")).unwrap();
    self_contained(&html);
    // One row, a column per variant, each with the reduction the document's figures give.
    let table = &html[html.find("<h3>moves (IMU residual").unwrap()..];
    let table = &table[..table.find("</table>").unwrap()];
    assert!(table.contains("<th>path zvd</th>") && table.contains("end-pose zv (steps)"));
    let m = &doc["moves"][0];
    let raw = m["raw"]["imu_tip_p2p_mm"].as_f64().unwrap();
    for v in m["shaped"].as_array().unwrap() {
        let s = v["residual"]["imu_tip_p2p_mm"].as_f64().unwrap();
        let cell = format!("<td>{s:.1} ({:.1} %)</td>", 100.0 * (1.0 - s / raw));
        assert!(table.contains(&cell), "{cell} in {table}");
    }
    // And the summary, as the document has it.
    assert!(html.contains("<h3>summary</h3>") && html.contains("mean_reduction_pct"));
}

#[test]
fn a_report_refuses_bad_input_and_names_it() {
    let dir = tempfile::tempdir().unwrap();
    let page = dir.path().join("r.html");
    let page = page.to_str().unwrap();
    let out = quell(&["report", "--out", page]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("nothing to report"));
    let junk = dir.path().join("e.json");
    std::fs::write(&junk, "{ not json").unwrap();
    let out = quell(&[
        "report",
        "--experiment",
        junk.to_str().unwrap(),
        "--out",
        page,
    ]);
    refused(&out, &["e.json", "experiment"]);
    // JSON of the wrong shape: an object that is no experiment's, its tables not tables.
    for (text, why) in [
        (r#"{"a": 1}"#, "no settle_band_mm"),
        (r#"{"settle_band_mm": 1}"#, "none of its tables"),
        (
            r#"{"settle_band_mm": 1, "rows": 3}"#,
            "rows is not an array",
        ),
        (
            r#"{"settle_band_mm": 1, "moves": [1]}"#,
            "moves[0] is not an object",
        ),
        ("[1, 2]", "expected a JSON object"),
    ] {
        std::fs::write(&junk, text).unwrap();
        let out = quell(&[
            "report",
            "--experiment",
            junk.to_str().unwrap(),
            "--out",
            page,
        ]);
        refused(&out, &[why, "not quell experiment --json's output"]);
    }
    // --svg names a directory: a file there is refused before any work.
    let file = dir.path().join("figures");
    std::fs::write(&file, "x").unwrap();
    let map = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/cli/map.toml");
    let out = quell(&[
        "report",
        "--map",
        map,
        "--svg",
        file.to_str().unwrap(),
        "--out",
        page,
    ]);
    refused(&out, &["--svg names a directory"]);
    assert_eq!(std::fs::read_to_string(&file).unwrap(), "x");
    let out = quell(&["report", "/nonexistent/r.mcap", "--out", page]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("/nonexistent/r.mcap"));
    assert!(!Path::new(page).exists(), "nothing written on a refusal");
}

/// A screenshot: its width and its pixels (RGB).
struct Shot {
    width: u32,
    pixels: Vec<[u8; 3]>,
}

impl Shot {
    /// Pixels within 40 (per channel) of `rgb`.
    fn near(&self, rgb: [u8; 3]) -> usize {
        self.pixels
            .iter()
            .filter(|p| (0..3).all(|c| p[c].abs_diff(rgb[c]) <= 40))
            .count()
    }
}

/// Renders `page` in headless Chromium at 1360 px wide; `None` where Chromium is missing
/// (outside CI, which installs it).
fn screenshot(page: &Path, height: u32) -> Option<Shot> {
    let chromium = ["chromium", "chromium-browser", "google-chrome"]
        .into_iter()
        .find(|c| {
            Command::new(c)
                .arg("--version")
                .output()
                .is_ok_and(|o| o.status.success())
        });
    let Some(chromium) = chromium else {
        assert!(
            std::env::var_os("CI").is_none(),
            "chromium is missing on CI: .ci/run installs it"
        );
        eprintln!("skipped: chromium is not installed");
        return None;
    };
    let dir = tempfile::tempdir().unwrap();
    let shot = page.with_extension("png");
    let out = Command::new(chromium)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--hide-scrollbars",
        ])
        .arg(format!("--user-data-dir={}", dir.path().display()))
        .arg(format!("--window-size=1360,{height}"))
        .arg(format!("--screenshot={}", shot.display()))
        .arg(format!("file://{}", page.display()))
        .output()
        .unwrap();
    assert!(shot.exists(), "{}", String::from_utf8_lossy(&out.stderr));
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&shot).unwrap()));
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    let step = info.color_type.samples();
    assert!(step >= 3, "a colour screenshot");
    let pixels = buf[..info.buffer_size()]
        .chunks(step)
        .map(|p| [p[0], p[1], p[2]])
        .collect();
    Some(Shot {
        width: info.width,
        pixels,
    })
}

#[test]
fn the_pages_render_in_a_real_browser() {
    let dir = tempfile::tempdir().unwrap();
    // The moves: the raw trace's orange and the shaped trace's blue are drawn.
    let moves = dir.path().join("moves.html");
    ok(quell(&[
        "report",
        bundled("moves-abc.mcap").to_str().unwrap(),
        "--out",
        moves.to_str().unwrap(),
    ]));
    let Some(shot) = screenshot(&moves, 2400) else {
        return;
    };
    assert_eq!(shot.width, 1360);
    let (raw, shaped) = (shot.near([0xd6, 0x4f, 0x2a]), shot.near([0x1f, 0x6f, 0xc9]));
    eprintln!("moves page: raw {raw} px, shaped {shaped} px");
    assert!(
        raw > 2000 && shaped > 2000,
        "raw {raw} px, shaped {shaped} px"
    );
    // The survey: its heatmaps fill with the scale's colours (its deep blue and its red).
    let survey = dir.path().join("survey.html");
    ok(quell(&[
        "report",
        bundled("survey-3x3.mcap").to_str().unwrap(),
        "--out",
        survey.to_str().unwrap(),
    ]));
    let shot = screenshot(&survey, 1600).unwrap();
    let (blue, red) = (shot.near([0x00, 0x00, 0xd7]), shot.near([0xd7, 0x00, 0x00]));
    eprintln!("survey page: blue {blue} px, red {red} px");
    assert!(blue > 5000 && red > 1000, "blue {blue} px, red {red} px");
}

/// The shaper cell of the moves table's row `n` (1-based).
fn moves_shaper(html: &str, n: usize) -> String {
    let table = &html[html.find("id=\"moves\"").unwrap()..html.find("id=\"map\"").unwrap()];
    let row = table
        .split("<tr>")
        .find(|r| r.contains(&format!("href=\"#move-{n}\"")))
        .unwrap_or_else(|| panic!("no row {n}: {table}"));
    let cell = row.split("<td class=\"l\">").nth(1).unwrap();
    cell.split('<').next().unwrap().to_string()
}

#[test]
fn a_zvd_move_reported_under_a_zv_profile_is_listed_as_zvd() {
    let dir = tempfile::tempdir().unwrap();
    let at = |name: &str| dir.path().join(name).to_string_lossy().into_owned();
    // Reported under a profile whose default is ZV: the move is still the ZVD move it was.
    let (recording, zv) = zvd_support::zvd_recording_and_zv_profile(dir.path());
    ok(quell(&[
        "report",
        &recording,
        "--profile",
        &zv,
        "--out",
        &at("zvd.html"),
        "--quiet",
    ]));
    let html = std::fs::read_to_string(at("zvd.html")).unwrap();
    assert_eq!(moves_shaper(&html, 1), "zvd");
    // A recording made before recordings told the type says only that it was shaped.
    let old = bundled("moves-abc.mcap");
    ok(quell(&[
        "report",
        &old.to_string_lossy(),
        "--out",
        &at("old.html"),
        "--quiet",
    ]));
    let html = std::fs::read_to_string(at("old.html")).unwrap();
    let labels: Vec<String> = (1..=6).map(|n| moves_shaper(&html, n)).collect();
    assert!(
        labels.iter().all(|l| l == "raw" || l == "shaped"),
        "{labels:?}"
    );
    assert!(labels.iter().any(|l| l == "shaped"), "{labels:?}");
}
