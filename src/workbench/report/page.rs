//! The report's HTML: one page, its style inline, its figures inline SVG, no script and no
//! address outside the file.

use std::fmt::Write as _;

use serde_json::Value;

use super::figures::Figure;
use super::{MoveFigures, Session, raw_for};
use crate::method::experiment::{PAPER, START_DEG};
use crate::workbench::history::{MoveEntry, same_pose};
use crate::workbench::replay::pose;

/// Text for HTML: `<`, `>`, `&` and quotes escaped.
pub fn escape(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '&' => out.push_str("&amp;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            c => out.push(c),
        }
    }
    out
}

fn mm(v: Option<f64>) -> String {
    v.map_or("—".into(), |v| format!("{v:.1}"))
}

fn pct(v: Option<f64>) -> String {
    v.map_or("—".into(), |v| format!("{v:.1} %"))
}

const STYLE: &str = "\
body{font-family:system-ui,sans-serif;margin:0 auto;max-width:1320px;padding:0 24px 48px;color:#222;background:#fff}\
h1{margin:24px 0 4px}h2{margin-top:36px;border-bottom:1px solid #ddd;padding-bottom:4px}\
.meta{color:#555;margin:0 0 12px}nav a{margin-right:14px}\
table{border-collapse:collapse;margin:8px 0 16px;font-size:14px}\
th,td{border:1px solid #ddd;padding:4px 8px;text-align:right}th{background:#f4f4f4}\
td.l,th.l{text-align:left}.good{color:#17713a;font-weight:600}.bad{color:#b3261e;font-weight:600}\
.figs{display:flex;flex-wrap:wrap;gap:12px}figure{margin:0}\
figcaption{font-size:13px;color:#555;max-width:640px}svg{max-width:100%;height:auto}\
.wide{overflow-x:auto}.warn{background:#fff4e5;border:1px solid #f0c36d;padding:8px 12px}\
pre{background:#f7f7f7;padding:12px;overflow:auto;font-size:12px}";

/// The whole page.
pub(super) fn page(
    session: &Session,
    maps: &[Figure],
    moves: &[MoveFigures],
    drawable: usize,
    sweep: Option<&Figure>,
) -> String {
    let mut h = String::new();
    let title = format!("quell report: {}", session.source);
    let _ = write!(
        h,
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n\
         <meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n\
         <title>{}</title>\n<style>{STYLE}</style>\n</head>\n<body>\n",
        escape(&title)
    );
    let _ = writeln!(h, "<h1>{}</h1>", escape(&title));
    let _ = writeln!(
        h,
        "<p class=\"meta\">profile <b>{}</b> · quell {} · made {} · IMU at {:.0} Hz · {} moves, \
         {} survey nodes{}</p>",
        escape(&session.profile_name),
        env!("CARGO_PKG_VERSION"),
        escape(&session.created),
        session.sample_rate_hz,
        session.moves.len(),
        session.nodes,
        session.map.as_ref().map_or(String::new(), |m| format!(
            " · map from {}",
            escape(&m.meta.source)
        )),
    );
    h.push_str(
        "<nav><a href=\"#table1\">Table I</a><a href=\"#moves\">Moves</a><a href=\"#map\">Map</a>\
         <a href=\"#each\">Each move</a><a href=\"#experiment\">Experiment</a>\
         <a href=\"#profile\">Profile</a></nav>\n",
    );
    for w in &session.warnings {
        let _ = writeln!(h, "<p class=\"warn\">warning: {}</p>", escape(w));
    }
    h.push_str(
        "<p>Residuals are the tip's peak-to-peak displacement after the command ended, \
         estimated from the IMU alone (as on a real arm); the simulator's exact tip (truth) is \
         beside them where the recording has it. A reduction sets a shaped move against the \
         latest raw move with the same start and target.</p>\n",
    );
    table_one(&mut h, &session.moves, session.experiment.as_ref());
    let drawn: Vec<usize> = moves
        .iter()
        .flat_map(|f| std::iter::once(f.index).chain(f.raw))
        .collect();
    moves_table(&mut h, &session.moves, &drawn);
    map_section(&mut h, session, maps);
    each_move(&mut h, &session.moves, moves, drawable);
    experiment(&mut h, session.experiment.as_ref(), sweep);
    let _ = write!(
        h,
        "<h2 id=\"profile\">Profile</h2>\n<details><summary>{} (TOML)</summary><pre>{}</pre>\
         </details>\n</body>\n</html>\n",
        escape(&session.profile_name),
        escape(&session.profile_toml)
    );
    h
}

/// One row of Table I, ours.
struct Ours {
    raw_mm: Option<f64>,
    shaped_mm: Option<f64>,
    reduction_pct: Option<f64>,
    truth_reduction_pct: Option<f64>,
    shaper: String,
}

/// Ours at pose `p` from the session: the first shaped move from the experiment's start to
/// `p` that has a raw move before it (an experiment's Table I move; a robustness sweep's
/// moves come after it).
fn ours_in_session(moves: &[MoveEntry], p: &crate::method::experiment::PaperPose) -> Option<Ours> {
    let (i, j) = (0..moves.len()).find_map(|i| {
        let m = &moves[i];
        let fits = m.chain.is_some()
            && same_pose(&m.to_deg, &p.to_deg)
            && same_pose(&m.from_deg, &START_DEG);
        fits.then(|| raw_for(moves, i).map(|j| (i, j))).flatten()
    })?;
    let (m, r) = (&moves[i], &moves[j]);
    Some(Ours {
        raw_mm: r.residual_mm,
        shaped_mm: m.residual_mm,
        reduction_pct: m.reduction_pct,
        truth_reduction_pct: match (r.truth_mm, m.truth_mm) {
            (Some(r), Some(s)) if r > 0.0 => Some(100.0 * (1.0 - s / r)),
            _ => None,
        },
        shaper: m.shaper.clone(),
    })
}

/// Ours at pose `p` from `quell experiment --json`'s rows.
fn ours_in_experiment(doc: &Value, p: &crate::method::experiment::PaperPose) -> Option<Ours> {
    let row = doc
        .get("rows")?
        .as_array()?
        .iter()
        .find(|r| r.get("name").and_then(Value::as_str) == Some(p.name))?;
    let num = |k: &str| row.get(k).and_then(Value::as_f64);
    Some(Ours {
        raw_mm: num("imu_raw_mm"),
        shaped_mm: num("imu_shaped_mm"),
        reduction_pct: num("imu_reduction_pct"),
        truth_reduction_pct: num("reduction_pct"),
        shaper: doc
            .get("shaper")
            .and_then(Value::as_str)
            .unwrap_or("shaped")
            .to_string(),
    })
}

/// The paper's Table I beside ours: from the experiment's rows when they are given, else from
/// the session's moves.
fn table_one(h: &mut String, moves: &[MoveEntry], experiment: Option<&Value>) {
    h.push_str("<h2 id=\"table1\">Table I</h2>\n");
    let from_experiment =
        experiment.is_some_and(|e| PAPER.iter().any(|p| ours_in_experiment(e, p).is_some()));
    let rows: Vec<String> = PAPER
        .iter()
        .filter_map(|p| {
            let o = match experiment {
                Some(e) if from_experiment => ours_in_experiment(e, p),
                _ => ours_in_session(moves, p),
            }?;
            let better = o.reduction_pct.is_some_and(|v| v > p.reduction_pct);
            Some(format!(
                "<tr><td class=\"l\">{}</td><td>{}</td><td>{}</td><td>{}</td>\
                 <td class=\"{}\">{}</td><td>{}</td><td class=\"l\">{}</td>\
                 <td>{:.0} → {:.1}</td><td>{:.1} %</td></tr>\n",
                p.name,
                pose(&p.to_deg),
                mm(o.raw_mm),
                mm(o.shaped_mm),
                if better { "good" } else { "bad" },
                pct(o.reduction_pct),
                pct(o.truth_reduction_pct),
                escape(&o.shaper),
                p.raw_mm,
                p.shaped_mm,
                p.reduction_pct
            ))
        })
        .collect();
    if rows.is_empty() {
        h.push_str(
            "<p>No raw and shaped moves from (0°, 0°) to A, B or C in this session \
             (<code>quell experiment --record FILE</code> makes them).</p>\n",
        );
        return;
    }
    let _ = writeln!(
        h,
        "<p>From {}. Green: more removed than the paper.</p>",
        if from_experiment {
            "the experiment's rows"
        } else {
            "the first shaped move to each pose from (0°, 0°) and the raw move before it"
        }
    );
    h.push_str(
        "<table><tr><th class=\"l\">pose</th><th>target</th><th>raw (mm, IMU)</th>\
         <th>shaped (mm, IMU)</th><th>reduction (IMU)</th><th>reduction (truth)</th>\
         <th class=\"l\">shaper</th><th>paper: raw → shaped (mm)</th><th>paper: reduction</th>\
         </tr>\n",
    );
    rows.iter().for_each(|r| h.push_str(r));
    h.push_str("</table>\n");
}

/// The chain's size and delay: `9 impulses, 0.77 s`.
fn chain(m: &MoveEntry) -> String {
    m.chain.as_ref().map_or("—".into(), |c| {
        format!("{} impulses, {:.2} s", c.impulses().len(), c.duration())
    })
}

/// Every move of the session.
fn moves_table(h: &mut String, moves: &[MoveEntry], drawn: &[usize]) {
    h.push_str("<h2 id=\"moves\">Moves</h2>\n");
    if moves.is_empty() {
        h.push_str("<p>No moves in this session.</p>\n");
        return;
    }
    h.push_str(
        "<table><tr><th>#</th><th>t (s)</th><th>from</th><th>to</th><th class=\"l\">shaper</th>\
         <th class=\"l\">chain</th><th>residual (mm, IMU)</th><th>truth (mm)</th>\
         <th>settle (s)</th><th>reduction</th></tr>\n",
    );
    for (i, m) in moves.iter().enumerate() {
        let n = i + 1;
        let number = if drawn.contains(&i) {
            format!("<a href=\"#move-{n}\">{n}</a>")
        } else {
            n.to_string()
        };
        let _ = writeln!(
            h,
            "<tr><td>{number}</td><td>{:.1}</td><td>{}</td><td>{}</td>\
             <td class=\"l\">{}</td><td class=\"l\">{}</td><td>{}</td><td>{}</td><td>{}</td>\
             <td>{}</td></tr>",
            m.t_s,
            pose(&m.from_deg),
            pose(&m.to_deg),
            escape(&m.shaper),
            chain(m),
            mm(m.residual_mm),
            mm(m.truth_mm),
            m.settle_s.map_or("—".into(), |s| format!("{s:.2}")),
            pct(m.reduction_pct),
        );
    }
    h.push_str("</table>\n");
    let shaped: Vec<f64> = moves.iter().filter_map(|m| m.reduction_pct).collect();
    if !shaped.is_empty() {
        let mean = shaped.iter().sum::<f64>() / shaped.len() as f64;
        let worst = shaped.iter().copied().fold(f64::INFINITY, f64::min);
        let _ = writeln!(
            h,
            "<p>{} shaped moves set against their raw moves: mean reduction {mean:.1} %, \
             worst {worst:.1} %.</p>",
            shaped.len()
        );
    }
}

fn figure(h: &mut String, f: &Figure) {
    let _ = writeln!(
        h,
        "<figure id=\"{}\">{}<figcaption>{}</figcaption></figure>",
        escape(&f.name),
        f.svg.trim(),
        escape(&f.caption)
    );
}

/// Why the page shows no map, and how to give it one. Shaped moves without a survey were
/// designed from a map given to the run (`quell experiment --map`, `quell move --map`, or
/// `--freq`), which a recording does not keep: the page says so rather than that the session
/// had no map.
fn no_map(session: &Session) -> &'static str {
    if session.nodes == 0 && session.moves.iter().any(|m| m.chain.is_some()) {
        "<p>No map: the session made no survey; its shaped moves were designed from a map (or \
         frequencies) given to the run, which a recording does not keep: give that map with \
         <code>--map</code>.</p>\n"
    } else {
        "<p>No map: the session made no survey and none was given (<code>--map</code>).</p>\n"
    }
}

/// The map's heatmaps and its nodes.
fn map_section(h: &mut String, session: &Session, maps: &[Figure]) {
    h.push_str("<h2 id=\"map\">Frequency map</h2>\n");
    let Some(map) = &session.map else {
        h.push_str(no_map(session));
        return;
    };
    let _ = writeln!(
        h,
        "<p>{} over {} nodes ({} interpolation), from {}: the colours are the interpolated \
         values moves are shaped from; + marks a node, A, B and C the paper's poses.</p>",
        if map.meta.modes == 1 {
            "One mode".to_string()
        } else {
            format!("{} modes", map.meta.modes)
        },
        map.nodes().len(),
        format!("{:?}", map.meta.interpolation).to_lowercase(),
        escape(&map.meta.source)
    );
    h.push_str("<div class=\"figs\">\n");
    maps.iter().for_each(|f| figure(h, f));
    h.push_str("</div>\n<table><tr><th>node</th>");
    for k in 1..=map.meta.modes {
        let _ = write!(h, "<th>f{k} (Hz)</th><th>ζ{k}</th><th>SNR{k} (dB)</th>");
    }
    h.push_str("</tr>\n");
    let points = crate::map::grid_points(&map.meta.axes_deg);
    for (p, node) in points.iter().zip(map.nodes()) {
        let _ = write!(h, "<tr><td>{}</td>", pose(p));
        for k in 0..map.meta.modes {
            match node.get(k).and_then(Option::as_ref) {
                Some(m) => {
                    let _ = write!(
                        h,
                        "<td>{:.3}</td><td>{}</td><td>{:.0}</td>",
                        m.freq_hz,
                        m.damping.map_or("—".into(), |z| format!("{z:.4}")),
                        m.snr_db
                    );
                }
                None => h.push_str("<td>missing</td><td>—</td><td>—</td>"),
            }
        }
        h.push_str("</tr>\n");
    }
    h.push_str("</table>\n");
}

/// Each move's traces and spectra.
fn each_move(h: &mut String, moves: &[MoveEntry], figures: &[MoveFigures], drawable: usize) {
    h.push_str("<h2 id=\"each\">Each move</h2>\n");
    if figures.is_empty() {
        h.push_str("<p>No move with a residual window to draw.</p>\n");
    }
    if drawable > figures.len() {
        let _ = writeln!(
            h,
            "<p>The first {} of {drawable} moves with figures are drawn here, to keep the page \
             small; <code>--svg DIR</code> writes every one.</p>",
            figures.len()
        );
    }
    for f in figures {
        let m = &moves[f.index];
        let against = f.raw.map_or(String::new(), |j| {
            format!(
                " against raw move {}: {}",
                j + 1,
                pct(m.reduction_pct).replace('—', "no reduction known")
            )
        });
        let _ = writeln!(
            h,
            "<h3 id=\"move-{}\">Move {}: {} from {} to {}{}</h3>\n<div class=\"figs\">",
            f.index + 1,
            f.index + 1,
            escape(&m.shaper),
            pose(&m.from_deg),
            pose(&m.to_deg),
            against
        );
        figure(h, &f.traces);
        if let Some(s) = &f.spectrum {
            figure(h, s);
        }
        h.push_str("</div>\n");
        // A raw move's anchor for the moves table's link, where it is drawn with its pair.
        if let Some(j) = f.raw {
            let _ = writeln!(h, "<span id=\"move-{}\"></span>", j + 1);
        }
    }
}

/// A JSON value in a table cell.
fn cell(v: &Value) -> String {
    match v {
        Value::Null => "—".into(),
        Value::Bool(b) => b.to_string(),
        Value::Number(n) => match n.as_f64() {
            Some(x) if x.fract() != 0.0 => format!("{x:.3}"),
            Some(x) if x.abs() < 1e15 => format!("{x:.0}"),
            _ => n.to_string(),
        },
        Value::String(s) => escape(s),
        Value::Array(a) => a.iter().map(cell).collect::<Vec<_>>().join(", "),
        Value::Object(_) => "…".into(),
    }
}

/// `quell experiment --json`'s document: each list of records as a table, its robustness sweep
/// drawn.
fn experiment(h: &mut String, doc: Option<&Value>, sweep: Option<&Figure>) {
    h.push_str("<h2 id=\"experiment\">Experiment</h2>\n");
    let Some(Value::Object(doc)) = doc else {
        h.push_str(
            "<p>No experiment given (<code>quell experiment --json &gt; E.json</code>, then \
             <code>quell report … --experiment E.json</code>).</p>\n",
        );
        return;
    };
    let scalars: Vec<String> = doc
        .iter()
        .filter(|(_, v)| !v.is_array() && !v.is_object())
        .map(|(k, v)| format!("{} <b>{}</b>", escape(k), cell(v)))
        .collect();
    if !scalars.is_empty() {
        let _ = writeln!(h, "<p>{}</p>", scalars.join(" · "));
    }
    if let Some(f) = sweep {
        figure(h, f);
    }
    for (key, value) in doc {
        let Some(rows) = value.as_array() else {
            continue;
        };
        if random_moves(h, key, rows) {
            continue;
        }
        let records: Vec<&serde_json::Map<String, Value>> =
            rows.iter().filter_map(Value::as_object).collect();
        if records.is_empty() {
            continue;
        }
        let mut columns: Vec<&String> = Vec::new();
        for r in &records {
            for k in r.keys() {
                if !columns.contains(&k) {
                    columns.push(k);
                }
            }
        }
        let _ = write!(
            h,
            "<h3>{}</h3>\n<div class=\"wide\"><table><tr>",
            escape(key)
        );
        for c in &columns {
            let _ = write!(h, "<th>{}</th>", escape(c));
        }
        h.push_str("</tr>\n");
        for r in &records {
            h.push_str("<tr>");
            for c in &columns {
                let _ = write!(h, "<td>{}</td>", r.get(*c).map_or("".into(), cell));
            }
            h.push_str("</tr>\n");
        }
        h.push_str("</table></div>\n");
    }
}

/// A variant of `experiment --random`'s moves as a column head: `path zvd`, `end-pose zv
/// (steps)`.
fn variant(v: &Value) -> String {
    let text = |k: &str| v.get(k).and_then(Value::as_str).unwrap_or("");
    let steps = v.get("goal_steps").and_then(Value::as_bool) == Some(true);
    format!(
        "{} {}{}",
        text("schedule"),
        text("shaper"),
        if steps { " (steps)" } else { "" }
    )
}

/// `experiment --random`'s moves (each raw, then shaped by every variant): one row per move,
/// its IMU residual raw and each variant's, with the reduction. False for any other list.
fn random_moves(h: &mut String, key: &str, rows: &[Value]) -> bool {
    let shaped = |r: &Value| r.get("shaped").and_then(Value::as_array).cloned();
    let Some(first) = rows.first().and_then(shaped) else {
        return false;
    };
    let imu = |r: Option<&Value>| {
        r.and_then(|r| r.get("imu_tip_p2p_mm"))
            .and_then(Value::as_f64)
    };
    let _ = write!(
        h,
        "<h3>{} (IMU residual, mm, and reduction)</h3>\n<div class=\"wide\"><table><tr>\
         <th>#</th><th>from</th><th>to</th><th>raw</th>",
        escape(key)
    );
    for v in &first {
        let _ = write!(
            h,
            "<th>{}</th>",
            escape(&v.get("variant").map(variant).unwrap_or_default())
        );
    }
    h.push_str("</tr>\n");
    let degrees = |r: &Value, k: &str| -> String {
        let deg: Vec<f64> = r
            .get(k)
            .and_then(Value::as_array)
            .map(|a| a.iter().filter_map(Value::as_f64).collect())
            .unwrap_or_default();
        pose(&deg)
    };
    for (i, r) in rows.iter().enumerate() {
        let raw = imu(r.get("raw"));
        let _ = write!(
            h,
            "<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td>",
            i + 1,
            degrees(r, "from_deg"),
            degrees(r, "to_deg"),
            mm(raw)
        );
        for v in shaped(r).unwrap_or_default() {
            let s = imu(v.get("residual"));
            let reduction = match (raw, s) {
                (Some(r), Some(s)) if r > 0.0 => Some(100.0 * (1.0 - s / r)),
                _ => None,
            };
            let _ = write!(h, "<td>{} ({})</td>", mm(s), pct(reduction));
        }
        h.push_str("</tr>\n");
    }
    h.push_str("</table></div>\n");
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn text_is_escaped_for_html() {
        assert_eq!(
            escape("<b>\"A&B\"</b> it's"),
            "&lt;b&gt;&quot;A&amp;B&quot;&lt;/b&gt; it&#39;s"
        );
    }

    #[test]
    fn json_cells_read_as_numbers_text_and_dashes() {
        assert_eq!(cell(&serde_json::json!(null)), "—");
        assert_eq!(cell(&serde_json::json!(97.123_456)), "97.123");
        assert_eq!(cell(&serde_json::json!(30)), "30");
        assert_eq!(cell(&serde_json::json!([45.0, 45.5])), "45, 45.500");
        assert_eq!(cell(&serde_json::json!("<zv>")), "&lt;zv&gt;");
    }
}
