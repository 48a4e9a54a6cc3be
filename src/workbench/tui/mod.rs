//! The workbench: a ratatui TUI over the worker thread. The UI thread owns the state, reads
//! terminal events, worker events and finished spectra (from its analysis thread), and redraws
//! at most 30 times a second, only when something changed. Rendering is a pure function of the
//! state.
//!
//! The state is the session in [`app`], with its panes ([`app::panes`]); [`keys`] binds keys
//! to what they do, in the pane that has the focus ([`Pane`], here, as the layout, the keys and
//! the session all name it).

pub mod analysis;
pub mod app;
pub mod keys;
pub mod terminal;

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::{Duration, Instant};

use crossbeam_channel::{Receiver, select, tick, unbounded};
use ratatui::Frame;
use ratatui::crossterm::event::{self, Event as TermEvent, KeyEventKind};
use ratatui::layout::{Constraint, Direction, Layout, Rect};
use ratatui::style::Style;
use ratatui::text::{Line, Span};
use ratatui::widgets::Paragraph;

use app::{App, Message, panes};

use crate::workbench::worker::{Command, Event, Worker};

/// The panes, in focus order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Pane {
    Imu,
    Spectrum,
    Map,
    Jog,
    History,
}

impl Pane {
    pub(crate) const ALL: [Pane; 5] = [
        Pane::Imu,
        Pane::Spectrum,
        Pane::Map,
        Pane::Jog,
        Pane::History,
    ];
    pub(crate) fn title(self) -> &'static str {
        match self {
            Pane::Imu => "IMU",
            Pane::Spectrum => "Spectrum",
            Pane::Map => "Map",
            Pane::Jog => "Jog",
            Pane::History => "History",
        }
    }
}

/// Below this the panes do not fit.
pub(crate) const MIN_SIZE: (u16, u16) = (80, 24);
/// From this size on all the panes show at once.
const GRID_SIZE: (u16, u16) = (120, 36);
/// The jog pane's rows over the history's when all show (its lines and its frame).
const JOG_ROWS: u16 = 13;

/// The pane strip's hint, from the binding table (once: the frame shows it every time).
static NEXT_PANE_HINT: std::sync::LazyLock<String> =
    std::sync::LazyLock::new(|| format!("  {}: next pane", keys::hint(keys::Action::NextPane)));

/// Draws the whole screen from the state.
pub fn render(app: &App, frame: &mut Frame) {
    let area = frame.area();
    if area.width < MIN_SIZE.0 || area.height < MIN_SIZE.1 {
        let msg = format!(
            "quell needs a terminal of at least {}×{}; this one is {}×{}. Enlarge it ({} quits; \
             no other key acts until then).{}",
            MIN_SIZE.0,
            MIN_SIZE.1,
            area.width,
            area.height,
            keys::hint(keys::Action::Quit),
            app.ask
                .as_ref()
                .map_or(String::new(), |a| format!(" {}", a.question))
        );
        frame.render_widget(
            Paragraph::new(msg).wrap(ratatui::widgets::Wrap { trim: true }),
            area,
        );
        return;
    }
    let status = Rect {
        y: area.y + area.height - 1,
        height: 1,
        ..area
    };
    let layout = layout(app, area);
    if let Some(strip) = layout.tabs {
        let tabs: Vec<Span> = Pane::ALL
            .iter()
            .flat_map(|p| {
                let style = if *p == app.view.focus {
                    Style::default().fg(app.theme.focus).add_modifier(
                        ratatui::style::Modifier::BOLD | ratatui::style::Modifier::REVERSED,
                    )
                } else {
                    Style::default().fg(app.theme.dim)
                };
                [
                    Span::styled(format!(" {} ", p.title()), style),
                    Span::raw(" "),
                ]
            })
            .chain([Span::styled(
                NEXT_PANE_HINT.as_str(),
                Style::default().fg(app.theme.dim),
            )])
            .collect();
        frame.render_widget(Paragraph::new(Line::from(tabs)), strip);
    }
    for &(pane, rect) in &layout.panes {
        draw_pane(app, frame, pane, rect);
    }
    panes::status::draw(app, frame, status);
    if app.view.help {
        panes::help::draw(app, frame, area);
    }
}

/// Where the panes go on a screen of `area` (the status bar's line excluded), and the tab
/// strip when one pane shows at a time: what is drawn, and what a mouse click lands on.
pub(crate) struct Screen {
    pub tabs: Option<Rect>,
    pub panes: Vec<(Pane, Rect)>,
}

#[allow(
    clippy::indexing_slicing,
    reason = "ratatui's Layout::split returns exactly as many areas as constraints given, and these index those"
)]
pub(crate) fn layout(app: &App, area: Rect) -> Screen {
    let body = Rect {
        height: area.height.saturating_sub(1),
        ..area
    };
    if app.view.maximized || area.width < GRID_SIZE.0 || area.height < GRID_SIZE.1 {
        // One pane at a time, with a strip naming them all.
        let parts = Layout::default()
            .direction(Direction::Vertical)
            .constraints([Constraint::Length(1), Constraint::Min(1)])
            .split(body);
        return Screen {
            tabs: Some(parts[0]),
            panes: vec![(app.view.focus, parts[1])],
        };
    }
    let halves = Layout::default()
        .direction(Direction::Vertical)
        .constraints([Constraint::Percentage(50), Constraint::Percentage(50)])
        .split(body);
    let top = split_h(halves[0], 60);
    let bottom = split_h(halves[1], 50);
    // The jog pane over the history: the jog pane needs a dozen lines, the rest lists.
    let right = Layout::default()
        .direction(Direction::Vertical)
        .constraints([Constraint::Length(JOG_ROWS), Constraint::Min(3)])
        .split(bottom[1]);
    Screen {
        tabs: None,
        panes: vec![
            (Pane::Imu, top[0]),
            (Pane::Spectrum, top[1]),
            (Pane::Map, bottom[0]),
            (Pane::Jog, right[0]),
            (Pane::History, right[1]),
        ],
    }
}

/// The pane whose tab in the strip covers column `x` (tabs are ` Title ` and a space).
pub(crate) fn tab_at(x: u16, strip: Rect) -> Option<Pane> {
    let mut left = strip.x;
    for p in Pane::ALL {
        let width = p.title().chars().count() as u16 + 2;
        if x >= left && x < left + width {
            return Some(p);
        }
        left += width + 1;
    }
    None
}

fn split_h(area: Rect, left_pct: u16) -> std::rc::Rc<[Rect]> {
    Layout::default()
        .direction(Direction::Horizontal)
        .constraints([
            Constraint::Percentage(left_pct),
            Constraint::Percentage(100 - left_pct),
        ])
        .split(area)
}

fn draw_pane(app: &App, frame: &mut Frame, pane: Pane, area: Rect) {
    match pane {
        Pane::Imu => panes::traces::draw(app, frame, area),
        Pane::Spectrum => panes::spectrum::draw(app, frame, area),
        Pane::Map => panes::heatmap::draw(app, frame, area),
        Pane::Jog => panes::jog::draw(app, frame, area),
        Pane::History => panes::history::draw(app, frame, area),
    }
}

/// Terminal events on a channel (crossterm's reader is blocking).
fn terminal_events(stop: Arc<AtomicBool>) -> Receiver<TermEvent> {
    let (tx, rx) = unbounded();
    let _ = std::thread::Builder::new()
        .name("quell-input".into())
        .spawn(move || {
            while !stop.load(Ordering::Relaxed) {
                match event::poll(Duration::from_millis(100)) {
                    Ok(true) => match event::read() {
                        Ok(ev) => {
                            if tx.send(ev).is_err() {
                                return;
                            }
                        }
                        Err(_) => return,
                    },
                    Ok(false) => {}
                    Err(_) => return,
                }
            }
        });
    rx
}

/// The signals that end the workbench (SIGHUP: a dropped SSH session). SIGINT only comes
/// from outside: in raw mode Ctrl-C is a key.
const ENDING_SIGNALS: [i32; 4] = [
    signal_hook::consts::SIGTERM,
    signal_hook::consts::SIGHUP,
    signal_hook::consts::SIGINT,
    signal_hook::consts::SIGQUIT,
];

/// How long a suspend waits for the worker to confirm the stop.
const SUSPEND_STOP_WAIT: Duration = Duration::from_secs(1);

/// Signal flags the event loop polls (the handlers only store).
struct Signals {
    /// The number of the ending signal that arrived last, or 0.
    ending: Arc<AtomicUsize>,
    suspend: Arc<AtomicBool>,
    resumed: Arc<AtomicBool>,
    ids: Vec<signal_hook::SigId>,
}

impl Signals {
    fn register() -> std::io::Result<Self> {
        let ending = Arc::new(AtomicUsize::new(0));
        let suspend = Arc::new(AtomicBool::new(false));
        let resumed = Arc::new(AtomicBool::new(false));
        let mut ids = Vec::new();
        for sig in ENDING_SIGNALS {
            ids.push(signal_hook::flag::register_usize(
                sig,
                ending.clone(),
                sig as usize,
            )?);
        }
        ids.push(signal_hook::flag::register(
            signal_hook::consts::SIGTSTP,
            suspend.clone(),
        )?);
        ids.push(signal_hook::flag::register(
            signal_hook::consts::SIGCONT,
            resumed.clone(),
        )?);
        Ok(Self {
            ending,
            suspend,
            resumed,
            ids,
        })
    }

    fn ending(&self) -> Option<i32> {
        match self.ending.load(Ordering::SeqCst) {
            0 => None,
            sig => Some(sig as i32),
        }
    }
}

impl Drop for Signals {
    fn drop(&mut self) {
        for id in self.ids.drain(..) {
            signal_hook::low_level::unregister(id);
        }
    }
}

/// How the session ended, when not by the user's quit (`closed`: the recording it closed).
fn ending_error(signal: Option<i32>, app: &App, closed: Option<&str>) -> Option<anyhow::Error> {
    let closed = match closed {
        Some(path) => format!("; the recording {path} was closed"),
        None => String::new(),
    };
    if let Some(sig) = signal {
        let name = signal_hook::low_level::signal_name(sig).unwrap_or("a signal");
        return Some(anyhow::anyhow!(
            "interrupted by {name}: the arm was stopped{closed}"
        ));
    }
    app.fault
        .as_ref()
        .map(|f| anyhow::anyhow!("the rig failed: {f}{closed}"))
}

/// Runs the workbench until the user quits or a signal (SIGTERM, SIGHUP from a dropped SSH
/// session, SIGINT, SIGQUIT) arrives; the arm is stopped, any recording closed and the
/// terminal restored either way (a panic and an abort restore the terminal too, see
/// [`terminal`]). Ctrl-Z and SIGTSTP stop the arm, give the terminal back and suspend; `fg`
/// brings the workbench back. A session ended by a signal or a rig fault is an error (exit 1).
pub fn run(
    mut app: App,
    mut worker: Worker,
    notes: &mut dyn FnMut() -> Vec<String>,
) -> anyhow::Result<()> {
    let signals = Signals::register()?;
    // No thread for the spectra (the system refused one): they are worked out inline, as
    // before, which only costs frames.
    let _ = app.analyse_off_thread();
    let mut terminal = terminal::enter()?;
    let stop_input = Arc::new(AtomicBool::new(false));
    let input = terminal_events(stop_input.clone());
    let frames = tick(Duration::from_millis(33));
    let mut last_draw = Instant::now() - Duration::from_secs(1);
    let mut last_key = Instant::now();
    let mut events = worker.events.clone();
    let mut worker_gone = false;
    if let Ok(size) = terminal.size() {
        app.view.screen = (size.width, size.height);
    }
    let mut analysed = app.analysis_results();
    let result = (|| -> std::io::Result<()> {
        loop {
            select! {
                recv(input) -> ev => match ev {
                    Ok(TermEvent::Key(k)) if k.kind == KeyEventKind::Press => {
                        app.key(k);
                        last_key = Instant::now();
                    }
                    Ok(TermEvent::Mouse(m)) => app.mouse(m),
                    Ok(TermEvent::Resize(w, h)) => {
                        app.view.screen = (w, h);
                        app.view.dirty = true;
                    }
                    Ok(_) => {}
                    Err(_) => app.quit = true,
                },
                recv(events) -> ev => match ev {
                    Ok(e) => app.event(e),
                    Err(_) => {
                        // The worker is gone (it panicked): nothing can stop the arm from here
                        // any more, so end the session.
                        worker_gone = true;
                        app.quit = true;
                        events = crossbeam_channel::never();
                    }
                },
                recv(analysed) -> done => match done {
                    Ok(done) => app.analysed(done),
                    // The thread is gone (it panicked): from now on the work is done inline,
                    // and a rolling spectrum it did not finish is asked again.
                    Err(_) => {
                        analysed = crossbeam_channel::never();
                        app.spectrum.rolling_asked = false;
                    }
                },
                recv(frames) -> _ => {},
            }
            // The rig's warnings and notes, where stderr would garble the screen.
            for note in notes() {
                app.message = Message::warning(note);
                app.view.dirty = true;
            }
            for command in app.outbox.drain(..) {
                if worker.commands.try_send(command).is_err() {
                    app.message = Message::warning("busy: the worker is not taking commands");
                }
            }
            if signals.ending().is_some() {
                app.quit = true;
            }
            if app.quit {
                return Ok(());
            }
            if std::mem::take(&mut app.suspend) | signals.suspend.swap(false, Ordering::SeqCst) {
                stop_for_suspend(&mut app, &worker);
                terminal::suspend(&mut terminal)?;
                signals.resumed.store(false, Ordering::SeqCst);
                app.message = Message::info("resumed (the arm was stopped before the suspend)");
                app.view.dirty = true;
                last_draw = Instant::now() - Duration::from_secs(1);
            }
            if signals.resumed.swap(false, Ordering::SeqCst) {
                // Continued after a stop we did not ask for (SIGSTOP): the shell may have reset
                // the terminal.
                terminal::resume(&mut terminal)?;
                app.view.dirty = true;
                last_draw = Instant::now() - Duration::from_secs(1);
            }
            // 30 frames a second while a job runs or the user types; the live traces alone
            // scroll one column a frame at 10 (a 10 s window is about a tenth of a second a
            // column), which keeps an idle workbench cheap on CPU and on the SSH link.
            let active = app.busy.is_some() || last_key.elapsed() < Duration::from_secs(2);
            let interval = Duration::from_millis(if active { 33 } else { 100 });
            if app.view.dirty && last_draw.elapsed() >= interval {
                terminal.draw(|f| render(&app, f))?;
                app.view.dirty = false;
                last_draw = Instant::now();
            }
        }
    })();
    // Say what is happening while the arm stops (a hardware move takes a tick or two).
    if result.is_ok() && !worker_gone {
        app.message = Message::info("stopping the arm…");
        let _ = terminal.draw(|f| render(&app, f));
    }
    let recording = app.rec.to.clone();
    let shutdown = worker.shutdown();
    stop_input.store(true, Ordering::SeqCst);
    terminal::leave();
    drop(terminal);
    result.map_err(|e| anyhow::Error::new(e).context("terminal"))?;
    let drained = shutdown.map_err(anyhow::Error::new)?;
    // What the worker said while closing (the recording's end, a last fault) still counts.
    let mut closing_errors = Vec::new();
    let mut closed = None;
    for event in drained {
        match &event {
            Event::Error(e) | Event::Fault(e) => closing_errors.push(e.to_string()),
            Event::Recording(None) => closed = recording.clone(),
            _ => {}
        }
        app.event(event);
    }
    if worker_gone {
        anyhow::bail!("the worker thread stopped unexpectedly; check the rig");
    }
    if let Some(e) = ending_error(signals.ending(), &app, closed.as_deref()) {
        return Err(e);
    }
    match closing_errors.pop() {
        Some(e) => Err(anyhow::anyhow!("while closing: {e}")),
        None => Ok(()),
    }
}

/// Before a suspend: stop the arm, and wait (briefly) for the worker to confirm it.
fn stop_for_suspend(app: &mut App, worker: &Worker) {
    if worker.commands.try_send(Command::Stop).is_err() {
        return;
    }
    let deadline = Instant::now() + SUSPEND_STOP_WAIT;
    while let Ok(e) = worker
        .events
        .recv_timeout(deadline.saturating_duration_since(Instant::now()))
    {
        let stopped = matches!(e, Event::Stopped);
        app.event(e);
        if stopped {
            return;
        }
    }
}

#[cfg(test)]
mod tests;
