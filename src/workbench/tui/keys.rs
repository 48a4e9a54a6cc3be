//! The workbench's key bindings: one table that [`super::app::App::key`] dispatches from, the
//! help overlay is drawn from and the key hints on screen (titles, the status bar, messages)
//! name their keys from ([`hint`]), so that none of them can drift apart.

use ratatui::crossterm::event::{KeyCode, KeyEvent, KeyModifiers};

use super::Pane;
use crate::workbench::worker::Playback;

/// Where a binding acts. [`super::app::App::key`] tries them in this order: `Always`, then a
/// pending question, then (with the help overlay shown) `Help`, then `Replay` in a replay,
/// then `Global`, then the focused pane's.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Scope {
    /// Before anything else, even a question or a too-small terminal (raw mode turns the
    /// terminal's Ctrl-C and Ctrl-Z into keys).
    Always,
    /// While a question waits for y / n (any other key answers no).
    Question,
    /// While the help overlay is shown (other keys do nothing).
    Help,
    /// When the workbench plays a recording back.
    Replay,
    /// Whatever pane has the focus.
    Global,
    /// In the focused pane.
    Pane(Pane),
}

/// What a key does.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Action {
    Suspend,
    Interrupt,
    Save,
    Report,
    Answer,
    CloseHelp,
    HelpScroll,
    Playback(Playback),
    Quit,
    Undo,
    Redo,
    Help,
    NextPane,
    PreviousPane,
    Maximize,
    Stop,
    /// Jog target to the paper's pose A, B or C.
    Pose(usize),
    Home,
    ToggleShaped,
    ToggleLearn,
    NextShaper,
    Measure,
    Survey,
    Record,
    JogJoint,
    JogTarget,
    SendMove,
    SpectrumCursor,
    SpectrumZoom,
    /// Pick the peak under the cursor as this mode of the window's node.
    Pick(usize),
    /// Pick it as the mode the map shows.
    PickShown,
    RollingWindow,
    MapSelect,
    MapMeasure,
    OpenNodeWindow,
    MapMode,
    MapLayer,
    ShowJoints,
    LongerWindow,
    ShorterWindow,
    WholeScale,
    LiveTraces,
    /// The history full screen (or back).
    History,
    HistorySelect,
    HistoryOpen,
    HistoryLog,
}

/// Keys that do one thing where they act. A key matches whatever modifiers are held as long as
/// those in `needs` are (so Shift-↑ is ↑, which the action reads as ×10).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Binding {
    pub scope: Scope,
    pub codes: &'static [KeyCode],
    pub needs: KeyModifiers,
    pub action: Action,
}

/// One line of the help overlay and the bindings it describes (`listed: false`: not shown).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Entry {
    pub label: &'static str,
    pub help: &'static str,
    pub listed: bool,
    pub bindings: &'static [Binding],
}

const fn bind(scope: Scope, codes: &'static [KeyCode], action: Action) -> Binding {
    Binding {
        scope,
        codes,
        needs: KeyModifiers::NONE,
        action,
    }
}

const fn ctrl(codes: &'static [KeyCode], action: Action) -> Binding {
    Binding {
        scope: Scope::Always,
        codes,
        needs: KeyModifiers::CONTROL,
        action,
    }
}

const fn line(label: &'static str, help: &'static str, bindings: &'static [Binding]) -> Entry {
    Entry {
        label,
        help,
        listed: true,
        bindings,
    }
}

use KeyCode::{BackTab, Char, Down, Enter, Esc, Left, Right, Tab, Up};
use Pane::{Imu, Jog, Map, Spectrum};
use Scope::{Global, Help, Question, Replay};

/// Every binding, in the help overlay's order.
pub(crate) const TABLE: &[Entry] = &[
    line(
        "q",
        "quit (stops the arm first)",
        &[bind(Global, &[Char('q')], Action::Quit)],
    ),
    line(
        "?  Esc",
        "this help / close it (↑/↓, PgUp/PgDn scroll it)",
        &[
            bind(Global, &[Char('?')], Action::Help),
            bind(Help, &[Esc, Char('?'), Char('q')], Action::CloseHelp),
            bind(
                Help,
                &[
                    Up,
                    Down,
                    KeyCode::PageUp,
                    KeyCode::PageDown,
                    KeyCode::Home,
                    KeyCode::End,
                ],
                Action::HelpScroll,
            ),
        ],
    ),
    line(
        "Tab  Shift-Tab",
        "next / previous pane",
        &[
            bind(Global, &[Tab], Action::NextPane),
            bind(Global, &[BackTab], Action::PreviousPane),
        ],
    ),
    line(
        "z",
        "maximise the focused pane (or back)",
        &[bind(Global, &[Char('z')], Action::Maximize)],
    ),
    line(
        "L",
        "the history of moves, nodes and messages, full screen (or back)",
        &[bind(Global, &[Char('L')], Action::History)],
    ),
    line(
        "Ctrl-Z",
        "stop the arm and suspend (fg resumes)",
        &[ctrl(&[Char('z')], Action::Suspend)],
    ),
    Entry {
        label: "Ctrl-C",
        help: "stop the arm and quit at once",
        listed: false,
        bindings: &[ctrl(&[Char('c')], Action::Interrupt)],
    },
    line(
        "space",
        "stop: halt the move or survey, hold the arm",
        &[bind(Global, &[Char(' ')], Action::Stop)],
    ),
    line(
        "a  b  c",
        "jog target to pose A, B, C (and focus the jog pane)",
        &[
            bind(Global, &[Char('a')], Action::Pose(0)),
            bind(Global, &[Char('b')], Action::Pose(1)),
            bind(Global, &[Char('c')], Action::Pose(2)),
        ],
    ),
    line(
        "h",
        "home: the rig's gentle approach (slow, no step)",
        &[bind(Global, &[Char('h')], Action::Home)],
    ),
    line(
        "s",
        "shaped / raw moves",
        &[bind(Global, &[Char('s')], Action::ToggleShaped)],
    ),
    line(
        "l",
        "learn from each shaped move (probes its modes, saves the map)",
        &[bind(Global, &[Char('l')], Action::ToggleLearn)],
    ),
    line(
        "t",
        "shaper type: zv, zvd, ei, mzv",
        &[bind(Global, &[Char('t')], Action::NextShaper)],
    ),
    line(
        "m",
        "measure at the jog target: raw, then shaped, and the reduction",
        &[bind(Global, &[Char('m')], Action::Measure)],
    ),
    line(
        "S",
        "survey the whole grid (builds the map)",
        &[bind(Global, &[Char('S')], Action::Survey)],
    ),
    line(
        "Ctrl-S",
        "save the map (also done after every survey and edit)",
        &[ctrl(&[Char('s')], Action::Save)],
    ),
    line(
        "R",
        "write this session's report: one HTML page of the map, moves and spectra",
        &[bind(Global, &[Char('R')], Action::Report)],
    ),
    line(
        "u  U",
        "undo / redo a map edit (pick, re-measure, survey: undoing a survey asks first)",
        &[
            bind(Global, &[Char('u')], Action::Undo),
            bind(Global, &[Char('U')], Action::Redo),
        ],
    ),
    line(
        "y  n",
        "answer a question (hardware motion asks first)",
        &[bind(Question, &[Char('y'), Char('n')], Action::Answer)],
    ),
    line(
        "r",
        "record on / off",
        &[bind(Global, &[Char('r')], Action::Record)],
    ),
    line(
        "Jog: ←/→ ↑/↓",
        "choose a joint / change its target (Shift: ×10)",
        &[
            bind(Scope::Pane(Jog), &[Left, Right], Action::JogJoint),
            bind(Scope::Pane(Jog), &[Up, Down], Action::JogTarget),
        ],
    ),
    line(
        "Jog: Enter",
        "send the move",
        &[bind(Scope::Pane(Jog), &[Enter], Action::SendMove)],
    ),
    line(
        "Spectrum: ←/→",
        "move the cursor (Shift: faster)",
        &[bind(
            Scope::Pane(Spectrum),
            &[Left, Right],
            Action::SpectrumCursor,
        )],
    ),
    line(
        "Spectrum: Enter",
        "pick the peak as the shown mode of the window's node",
        &[bind(Scope::Pane(Spectrum), &[Enter], Action::PickShown)],
    ),
    line(
        "Spectrum: 1  2",
        "pick it as mode 1 / mode 2 of that node",
        &[
            bind(Scope::Pane(Spectrum), &[Char('1')], Action::Pick(0)),
            bind(Scope::Pane(Spectrum), &[Char('2')], Action::Pick(1)),
        ],
    ),
    line(
        "Spectrum: x",
        "0–10 Hz / the whole band",
        &[bind(
            Scope::Pane(Spectrum),
            &[Char('x')],
            Action::SpectrumZoom,
        )],
    ),
    line(
        "Spectrum: w",
        "last residual window / rolling window of live samples",
        &[bind(
            Scope::Pane(Spectrum),
            &[Char('w')],
            Action::RollingWindow,
        )],
    ),
    line(
        "Map: arrows",
        "select a node",
        &[bind(
            Scope::Pane(Map),
            &[Left, Right, Down, Up],
            Action::MapSelect,
        )],
    ),
    line(
        "Map: Enter  n",
        "(re)measure the selected node",
        &[bind(
            Scope::Pane(Map),
            &[Enter, Char('n')],
            Action::MapMeasure,
        )],
    ),
    line(
        "Map: o",
        "open the selected node's survey window in the spectrum",
        &[bind(Scope::Pane(Map), &[Char('o')], Action::OpenNodeWindow)],
    ),
    line(
        "Map: f",
        "show mode 1 / mode 2",
        &[bind(Scope::Pane(Map), &[Char('f')], Action::MapMode)],
    ),
    line(
        "Map: v",
        "layer: frequency, damping ζ, SNR, uncertainty",
        &[bind(Scope::Pane(Map), &[Char('v')], Action::MapLayer)],
    ),
    line(
        "History: ↑/↓",
        "select a move or node",
        &[bind(
            Scope::Pane(Pane::History),
            &[Up, Down],
            Action::HistorySelect,
        )],
    ),
    line(
        "History: Enter",
        "show the selected move's or node's spectrum again",
        &[bind(
            Scope::Pane(Pane::History),
            &[Enter],
            Action::HistoryOpen,
        )],
    ),
    line(
        "History: e",
        "the messages shown this session (errors, warnings) / the moves",
        &[bind(
            Scope::Pane(Pane::History),
            &[Char('e')],
            Action::HistoryLog,
        )],
    ),
    line(
        "IMU: j",
        "accelerations / joint angles",
        &[bind(Scope::Pane(Imu), &[Char('j')], Action::ShowJoints)],
    ),
    line(
        "IMU: g",
        "scale to the residual after the last move / to the whole window",
        &[bind(Scope::Pane(Imu), &[Char('g')], Action::WholeScale)],
    ),
    line(
        "IMU: Esc",
        "back to the live traces from a move the history shows again",
        &[bind(Scope::Pane(Imu), &[Esc], Action::LiveTraces)],
    ),
    line(
        "IMU: + -",
        "longer / shorter time window",
        &[
            bind(
                Scope::Pane(Imu),
                &[Char('+'), Char('=')],
                Action::LongerWindow,
            ),
            bind(Scope::Pane(Imu), &[Char('-')], Action::ShorterWindow),
        ],
    ),
    line(
        "Replay: p",
        "pause / play (space too)",
        &[bind(
            Replay,
            &[Char('p'), Char(' ')],
            Action::Playback(Playback::TogglePause),
        )],
    ),
    line(
        "Replay: .  ,",
        "to the next / back to the previous move result or survey node",
        &[
            bind(Replay, &[Char('.')], Action::Playback(Playback::Step)),
            bind(Replay, &[Char(',')], Action::Playback(Playback::Back)),
        ],
    ),
    line(
        "Replay: 0",
        "back to the start of the recording",
        &[bind(
            Replay,
            &[Char('0')],
            Action::Playback(Playback::Restart),
        )],
    ),
    line(
        "Replay: <  >",
        "slower / faster (1× … 16×, max)",
        &[
            bind(Replay, &[Char('<')], Action::Playback(Playback::Slower)),
            bind(Replay, &[Char('>')], Action::Playback(Playback::Faster)),
        ],
    ),
];

/// Every binding of the table, in its order.
pub(crate) fn bindings() -> impl Iterator<Item = &'static Binding> {
    TABLE.iter().flat_map(|e| e.bindings)
}

/// The help overlay's lines: each listed entry's keys and what they do.
pub(crate) fn help_lines() -> impl Iterator<Item = (&'static str, &'static str)> {
    TABLE.iter().filter(|e| e.listed).map(|e| (e.label, e.help))
}

/// The action `key` has where `scope` acts, if any (the first binding that matches).
pub fn lookup(scope: Scope, key: KeyEvent) -> Option<Action> {
    bindings()
        .find(|b| {
            b.scope == scope && b.codes.contains(&key.code) && key.modifiers.contains(b.needs)
        })
        .map(|b| b.action)
}

/// How a key is named on screen: `Enter`, `space`, `Ctrl-S`, `←`.
pub(crate) fn key_label(code: KeyCode, modifiers: KeyModifiers) -> String {
    let key = match code {
        Char(' ') => "space".to_string(),
        Char(c) => c.to_string(),
        Enter => "Enter".into(),
        Esc => "Esc".into(),
        Tab => "Tab".into(),
        BackTab => "Shift-Tab".into(),
        Left => "←".into(),
        Right => "→".into(),
        Up => "↑".into(),
        Down => "↓".into(),
        other => other.to_string(),
    };
    if modifiers.contains(KeyModifiers::CONTROL) {
        format!("Ctrl-{}", key.to_uppercase())
    } else {
        key
    }
}

/// The key that does `action`, named as on screen (the first of the first binding that does
/// it), for the hints in titles, messages and the status bar: rebinding it in [`TABLE`]
/// changes them too. `(unbound)` for an action no key does (a test keeps that from happening).
pub fn hint(action: Action) -> String {
    bindings()
        .find(|b| b.action == action)
        .and_then(|b| b.codes.first().map(|&c| key_label(c, b.needs)))
        .unwrap_or_else(|| "(unbound)".into())
}

/// The keys of several actions, as `a/b/c`.
pub(crate) fn hints(actions: &[Action], between: &str) -> String {
    actions
        .iter()
        .map(|&a| hint(a))
        .collect::<Vec<_>>()
        .join(between)
}

/// A pane-scope action in a word or two, for the focused pane's key-hint line.
fn short(action: Action) -> &'static str {
    match action {
        Action::JogJoint => "joint",
        Action::JogTarget => "target",
        Action::SendMove => "move",
        Action::SpectrumCursor => "cursor",
        Action::PickShown => "pick",
        Action::Pick(_) => "pick as mode",
        Action::RollingWindow => "rolling",
        Action::SpectrumZoom => "band",
        Action::MapSelect => "node",
        Action::MapMeasure => "measure",
        Action::OpenNodeWindow => "spectrum",
        Action::MapMode => "mode",
        Action::MapLayer => "layer",
        Action::ShowJoints => "joints",
        Action::LongerWindow | Action::ShorterWindow => "time span",
        Action::WholeScale => "scale",
        Action::HistorySelect => "select",
        Action::HistoryOpen => "show again",
        Action::HistoryLog => "messages",
        _ => "",
    }
}

/// The focused pane's own keys, as its frame's bottom line shows them:
/// `←/→ joint  ↑/↓ target  Enter move`.
pub(crate) fn pane_hints(pane: Pane) -> String {
    let mut parts: Vec<(String, &str)> = Vec::new();
    // A key without a short name (Esc back to the live traces) is named where it acts.
    for b in bindings().filter(|b| b.scope == Scope::Pane(pane) && !short(b.action).is_empty()) {
        let what = short(b.action);
        let keys = b
            .codes
            .iter()
            .map(|&c| key_label(c, b.needs))
            .collect::<Vec<_>>()
            .join("/");
        match parts.last_mut() {
            // Two bindings that read the same (+ and -) share one hint.
            Some((k, w)) if *w == what => {
                k.push('/');
                k.push_str(&keys);
            }
            _ => parts.push((keys, what)),
        }
    }
    parts
        .iter()
        .map(|(k, w)| format!("{k} {w}"))
        .collect::<Vec<_>>()
        .join("  ")
}
