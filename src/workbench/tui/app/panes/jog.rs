//! The jog pane: the target, raw or shaped, the chain the map gives there, the last result;
//! the state behind them and the pane's keys.

use std::cell::RefCell;
use std::sync::LazyLock;

use ratatui::Frame;
use ratatui::crossterm::event::{KeyCode, KeyEvent, KeyModifiers};
use ratatui::layout::Rect;
use ratatui::style::{Modifier, Style};
use ratatui::text::{Line, Span};
use ratatui::widgets::Paragraph;

use super::block;
use crate::map::FrequencyMap;
use crate::method::experiment::PAPER;
use crate::method::plan::{self, MoveRequest, Shaping};
use crate::profile::Profile;
use crate::schedule::{Policy, Scheduled};
use crate::workbench::tui::app::{App, Pane};
use crate::workbench::tui::keys::{self, Action};
use crate::workbench::worker::MoveOutcome;

/// The pane's key hints, from the binding table (once: the frame shows them every time).
static SHAPING_HINT: LazyLock<String> = LazyLock::new(|| {
    format!(
        "   {}: raw/shaped  {}: type",
        keys::hint(Action::ToggleShaped),
        keys::hint(Action::NextShaper)
    )
});
static KEYS_HINT: LazyLock<String> = LazyLock::new(|| {
    format!(
        "{}: move  {}: measure raw+shaped  {}: poses  {}: home",
        keys::hint(Action::SendMove),
        keys::hint(Action::Measure),
        keys::hints(&[Action::Pose(0), Action::Pose(1), Action::Pose(2)], "/"),
        keys::hint(Action::Home)
    )
});

/// In a replay moves are not sent anywhere: the keys that drive the playback instead (the jog
/// pane's hint, and the status line's when a replay starts).
pub(crate) static REPLAY_HINT: LazyLock<String> = LazyLock::new(|| {
    use crate::workbench::worker::Playback;
    format!(
        "replay: {} pause  {} next / previous result  {} start  {} speed  (moves are not \
         sent anywhere)",
        keys::hint(Action::Playback(Playback::TogglePause)),
        keys::hints(
            &[
                Action::Playback(Playback::Step),
                Action::Playback(Playback::Back)
            ],
            "/"
        ),
        keys::hint(Action::Playback(Playback::Restart)),
        keys::hints(
            &[
                Action::Playback(Playback::Slower),
                Action::Playback(Playback::Faster)
            ],
            "/"
        ),
    )
});

/// The jog pane's state.
#[derive(Debug)]
pub struct JogPane {
    pub target_deg: Vec<f64>,
    /// The joint the arrows change.
    pub joint: usize,
    pub shaped: bool,
    pub kind: crate::schedule::ShaperType,
    pub last_move: Option<MoveOutcome>,
    /// The last chain worked out and what it was worked out from: every frame shows it, and
    /// it only changes with the map, the target or the policy.
    chain: RefCell<Option<ChainMemo>>,
}

#[derive(Debug)]
struct ChainMemo {
    map: Option<FrequencyMap>,
    /// The start, to a tenth of a degree (the arm's pose jitters by an encoder count).
    from: Vec<i64>,
    target_deg: Vec<f64>,
    policy: Policy,
    chain: Result<Scheduled, String>,
}

/// A jog target for `profile` from a pose given in degrees (the paper's have two joints): one
/// value per joint, home where the pose has none, inside the limits.
pub(crate) fn target_for(profile: &Profile, deg: &[f64]) -> Vec<f64> {
    profile
        .joints
        .iter()
        .enumerate()
        .map(|(i, j)| {
            deg.get(i)
                .copied()
                .unwrap_or(j.home_deg)
                .clamp(j.min_deg, j.max_deg)
        })
        .collect()
}

impl JogPane {
    /// Shaped moves of the profile's shaper to the paper's pose A.
    pub fn new(profile: &Profile) -> Self {
        Self {
            target_deg: target_for(profile, &PAPER[0].to_deg),
            joint: 0,
            shaped: true,
            kind: profile.shaping.kind,
            last_move: None,
            chain: RefCell::new(None),
        }
    }

    /// The profile's shaping policy with the shaper type chosen here.
    pub fn policy(&self, profile: &Profile) -> Policy {
        plan::policy(profile, self.kind, None, false)
    }

    /// The move to the target as the pane sets it: raw, or shaped by the map with the type
    /// chosen here; `learn` shapes it to teach the map.
    pub fn request(&self, profile: &Profile, learn: bool) -> MoveRequest {
        MoveRequest {
            to_deg: self.target_deg.clone(),
            shaping: if self.shaped {
                Shaping::Map {
                    kind: self.kind,
                    schedule: None,
                    outside_map: false,
                }
            } else {
                Shaping::Raw
            },
            limits: None,
            window_s: profile.analysis.window_s,
            learn,
        }
    }

    /// The chain `map` gives for the move from `from_deg` to the target, or why there is
    /// none; worked out again only when the map, the start, the target or the policy (the
    /// profile's shaping, the type chosen) changed since the last time. Raw or shaped does not
    /// change it: the pane shows it either way.
    pub fn chain(
        &self,
        map: Option<&FrequencyMap>,
        profile: &Profile,
        from_deg: &[f64],
    ) -> Result<Scheduled, String> {
        let policy = self.policy(profile);
        let from: Vec<i64> = from_deg.iter().map(|d| (d * 10.0).round() as i64).collect();
        let mut memo = self.chain.borrow_mut();
        if let Some(m) = memo.as_ref().filter(|m| {
            m.policy == policy
                && m.from == from
                && m.target_deg == self.target_deg
                && m.map.as_ref() == map
        }) {
            return m.chain.clone();
        }
        let chain = match map {
            Some(map) => plan::chain(map, from_deg, &self.target_deg, &policy, false)
                .map_err(|e| e.to_string()),
            None => Err(format!(
                "no map yet: survey ({}) or start with --map",
                keys::hint(Action::Survey)
            )),
        };
        memo.insert(ChainMemo {
            map: map.cloned(),
            from,
            target_deg: self.target_deg.clone(),
            policy,
            chain,
        })
        .chain
        .clone()
    }

    /// A finished move: the last result, and its residual for the reduction.
    pub fn moved(&mut self, outcome: MoveOutcome) {
        self.last_move = Some(outcome);
    }

    /// The pane's own keys (`Scope::Pane(Pane::Jog)`; sending the move is the app's).
    pub(crate) fn act(&mut self, action: Action, key: KeyEvent, profile: &Profile) {
        match action {
            Action::JogJoint => match key.code {
                KeyCode::Left => self.joint = self.joint.saturating_sub(1),
                KeyCode::Right => {
                    self.joint = (self.joint + 1).min(self.target_deg.len().saturating_sub(1))
                }
                _ => {}
            },
            Action::JogTarget => {
                let shift = key.modifiers.contains(KeyModifiers::SHIFT);
                let step = if shift { 10.0 } else { 1.0 }
                    * if key.code == KeyCode::Up { 1.0 } else { -1.0 };
                if let (Some(j), Some(v)) = (
                    profile.joints.get(self.joint),
                    self.target_deg.get_mut(self.joint),
                ) {
                    *v = (*v + step).clamp(j.min_deg, j.max_deg);
                }
            }
            _ => {}
        }
    }
}

/// Where the move starts, how far each joint goes and how long it takes: the servos' travel
/// at full speed, and the chain's delay on top when shaped.
fn from_and_step(app: &App) -> String {
    let jog = &app.jog;
    let from: Vec<String> = app.pose_deg.iter().map(|v| format!("{v:.1}°")).collect();
    let step: Vec<String> = app
        .pose_deg
        .iter()
        .zip(&jog.target_deg)
        .map(|(a, b)| format!("{:+.1}°", b - a))
        .collect();
    let radians = |d: &[f64]| d.iter().map(|v| v.to_radians()).collect::<Vec<_>>();
    let travel_s = crate::method::motion::Motion::of_move(
        &radians(&app.pose_deg),
        &radians(&jog.target_deg),
        None,
        true,
        &crate::rig::JointInfo::of_profile(&app.profile),
    )
    .duration_s();
    let chain = match app.chain() {
        Ok(c) if jog.shaped => format!(" + {:.2} s shaping", c.shaper.duration()),
        _ => String::new(),
    };
    format!(
        "from {}  step {}  takes {travel_s:.2} s{chain}",
        from.join(" "),
        step.join(" ")
    )
}

pub fn draw(app: &App, frame: &mut Frame, area: Rect) {
    let jog = &app.jog;
    let dim = Style::default().fg(app.theme.dim);
    let text = Style::default().fg(app.theme.text);
    let mut target = vec![Span::styled("target ", dim)];
    for (i, (j, v)) in app.profile.joints.iter().zip(&jog.target_deg).enumerate() {
        let style = if i == jog.joint {
            Style::default()
                .fg(app.theme.focus)
                .add_modifier(Modifier::BOLD | Modifier::UNDERLINED)
        } else {
            text
        };
        target.push(Span::styled(format!("{} {v:.1}°", j.name), style));
        target.push(Span::raw("  "));
    }
    let mode = if jog.shaped {
        format!("shaped ({})", jog.kind)
    } else {
        "raw".into()
    };
    let mut lines = vec![];
    if app.rec.replay.is_some() {
        lines.push(Line::from(Span::styled(
            "replay: moves are not sent anywhere (no arm is connected)",
            Style::default()
                .fg(app.theme.warn)
                .add_modifier(Modifier::BOLD),
        )));
    }
    lines.extend([
        Line::from(target),
        Line::from(vec![
            Span::styled("move   ", dim),
            Span::styled(mode, text),
            Span::styled(SHAPING_HINT.as_str(), dim),
        ]),
        Line::from(Span::styled(from_and_step(app), dim)),
    ]);
    // Shaped from a map with few measured nodes, or beyond them: said before the chain.
    if let Some(caution) = app
        .map_caution()
        .filter(|_| jog.shaped && app.rec.replay.is_none())
    {
        lines.push(Line::from(Span::styled(
            caution,
            Style::default()
                .fg(app.theme.warn)
                .add_modifier(Modifier::BOLD),
        )));
    }
    // A raw step has no chain to list.
    match app.chain() {
        _ if !jog.shaped => {}
        Ok(c) => {
            for (k, m) in c.modes.iter().enumerate() {
                // Auto's choice and what it covers, in short (`quell move` has the reason).
                let auto = c.choices.get(k).map_or(String::new(), |a| {
                    format!(
                        "  {}: ±{:.1} % within {:.1} %{}",
                        a.kind,
                        a.need_pct,
                        a.tolerance_pct,
                        if a.covers { "" } else { " (widest)" }
                    )
                });
                lines.push(Line::from(Span::styled(
                    format!(
                        "mode {}  {:.3} Hz  ζ {:.3}  k0 {:.3}{}{auto}",
                        k + 1,
                        m.freq_hz,
                        m.zeta,
                        m.k0,
                        if m.corrected { "  (refined)" } else { "" }
                    ),
                    text,
                )));
            }
            let times: Vec<String> = c
                .shaper
                .impulses()
                .iter()
                .map(|i| format!("{:.3}", i.t))
                .collect();
            lines.push(Line::from(Span::styled(
                format!("impulses at {} s", times.join(" ")),
                dim,
            )));
            lines.push(Line::from(Span::styled(
                format!("time penalty {:.3} s", c.shaper.duration()),
                text,
            )));
        }
        Err(e) => lines.push(Line::from(Span::styled(
            e,
            Style::default().fg(app.theme.warn),
        ))),
    }
    if let Some(last) = &jog.last_move {
        let r = &last.residual;
        // From the IMU alone, as on a real arm; the truth beside it where the rig has one.
        let residual = match (r.imu_tip_p2p_mm, r.tip_p2p_mm) {
            (Some(imu), Some(truth)) => format!("{imu:.1} mm p-p (truth {truth:.1})"),
            (Some(imu), None) => format!("{imu:.1} mm p-p"),
            (None, _) => format!("– mm (IMU {:.2} m/s² p-p)", r.imu_p2p_mps2),
        };
        let settle = r.settle_s.map_or(String::new(), |s| {
            let approx = if r.settle_extrapolated { "~" } else { "" };
            format!(", settles {approx}{s:.1} s")
        });
        let quality = r
            .quality
            .filter(|q| q.is_lossy())
            .map_or(String::new(), |q| format!(" [{q}]"));
        lines.push(Line::from(vec![
            Span::styled("last   ", dim),
            Span::styled(
                format!(
                    "{} to ({}): {residual}{settle}{quality}",
                    if last.shaped { "shaped" } else { "raw" },
                    last.to_deg
                        .iter()
                        .map(|d| format!("{d:.0}°"))
                        .collect::<Vec<_>>()
                        .join(", "),
                ),
                text,
            ),
        ]));
    }
    if let Some((raw, shaped, pct)) = app.history.reduction_to(&jog.target_deg) {
        lines.push(Line::from(Span::styled(
            format!("reduction at this target: {raw:.1} → {shaped:.1} mm = {pct:.1} %"),
            Style::default()
                .fg(app.theme.ok)
                .add_modifier(Modifier::BOLD),
        )));
    }
    let hint = if app.rec.replay.is_some() {
        REPLAY_HINT.as_str()
    } else {
        KEYS_HINT.as_str()
    };
    lines.push(Line::from(Span::styled(hint, dim)));
    frame.render_widget(
        Paragraph::new(lines).block(block(app, Pane::Jog, "Jog".into())),
        area,
    );
}
