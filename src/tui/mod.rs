//! The workbench: a ratatui TUI over the worker thread. The UI thread owns the state, reads
//! terminal events and worker events, and redraws at most 30 times a second, only when
//! something changed. Rendering is a pure function of the state.

pub mod app;
pub mod panes;

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use crossbeam_channel::{Receiver, select, tick, unbounded};
use ratatui::Frame;
use ratatui::crossterm::event::{self, Event as TermEvent, KeyEventKind};
use ratatui::layout::{Constraint, Direction, Layout, Rect};
use ratatui::style::Style;
use ratatui::text::{Line, Span};
use ratatui::widgets::Paragraph;

use app::{App, Pane};

use crate::worker::Worker;

/// Below this the panes do not fit.
pub const MIN_SIZE: (u16, u16) = (80, 24);
/// From this size on all four panes show at once.
const GRID_SIZE: (u16, u16) = (120, 36);

/// Draws the whole screen from the state.
pub fn render(app: &App, frame: &mut Frame) {
    let area = frame.area();
    if area.width < MIN_SIZE.0 || area.height < MIN_SIZE.1 {
        let msg = format!(
            "quell needs a terminal of at least {}×{}; this one is {}×{}. Enlarge it (q quits).",
            MIN_SIZE.0, MIN_SIZE.1, area.width, area.height
        );
        frame.render_widget(
            Paragraph::new(msg).wrap(ratatui::widgets::Wrap { trim: true }),
            area,
        );
        return;
    }
    let rows = Layout::default()
        .direction(Direction::Vertical)
        .constraints([Constraint::Min(1), Constraint::Length(1)])
        .split(area);
    let (body, status) = (rows[0], rows[1]);
    if app.maximized || area.width < GRID_SIZE.0 || area.height < GRID_SIZE.1 {
        // One pane at a time, with a strip naming them all.
        let parts = Layout::default()
            .direction(Direction::Vertical)
            .constraints([Constraint::Length(1), Constraint::Min(1)])
            .split(body);
        let tabs: Vec<Span> = Pane::ALL
            .iter()
            .flat_map(|p| {
                let style = if *p == app.focus {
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
                "  Tab: next pane",
                Style::default().fg(app.theme.dim),
            )])
            .collect();
        frame.render_widget(Paragraph::new(Line::from(tabs)), parts[0]);
        draw_pane(app, frame, app.focus, parts[1]);
    } else {
        let halves = Layout::default()
            .direction(Direction::Vertical)
            .constraints([Constraint::Percentage(50), Constraint::Percentage(50)])
            .split(body);
        let top = split_h(halves[0], 60);
        let bottom = split_h(halves[1], 50);
        draw_pane(app, frame, Pane::Imu, top[0]);
        draw_pane(app, frame, Pane::Spectrum, top[1]);
        draw_pane(app, frame, Pane::Map, bottom[0]);
        draw_pane(app, frame, Pane::Jog, bottom[1]);
    }
    panes::status::draw(app, frame, status);
    if app.help {
        panes::help::draw(app, frame, area);
    }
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

/// Runs the workbench until the user quits or a signal (SIGTERM, SIGHUP from a dropped SSH
/// session, SIGINT) arrives; the arm is stopped and the terminal restored either way (a panic
/// too: `ratatui::init` installs a restoring hook).
pub fn run(mut app: App, mut worker: Worker) -> std::io::Result<()> {
    let signalled = Arc::new(AtomicBool::new(false));
    for sig in [
        signal_hook::consts::SIGTERM,
        signal_hook::consts::SIGHUP,
        signal_hook::consts::SIGINT,
    ] {
        signal_hook::flag::register(sig, signalled.clone())?;
    }
    let mut terminal = ratatui::try_init()?;
    let stop_input = Arc::new(AtomicBool::new(false));
    let input = terminal_events(stop_input.clone());
    let frames = tick(Duration::from_millis(33));
    let mut last_draw = Instant::now() - Duration::from_secs(1);
    let mut last_key = Instant::now();
    let mut events = worker.events.clone();
    let result = (|| -> std::io::Result<()> {
        loop {
            select! {
                recv(input) -> ev => match ev {
                    Ok(TermEvent::Key(k)) if k.kind == KeyEventKind::Press => {
                        app.key(k);
                        last_key = Instant::now();
                    }
                    Ok(TermEvent::Resize(..)) => app.dirty = true,
                    Ok(_) => {}
                    Err(_) => app.quit = true,
                },
                recv(events) -> ev => match ev {
                    Ok(e) => app.event(e),
                    Err(_) => {
                        // The worker is gone: say so once, and stop listening to it.
                        app.message = "error: the worker stopped; quit and check the rig".into();
                        app.dirty = true;
                        events = crossbeam_channel::never();
                    }
                },
                recv(frames) -> _ => {},
            }
            for command in app.outbox.drain(..) {
                if worker.commands.try_send(command).is_err() {
                    app.message = "busy: the worker is not taking commands".into();
                }
            }
            if signalled.load(Ordering::Relaxed) {
                app.quit = true;
            }
            if app.quit {
                return Ok(());
            }
            // 30 frames a second while a job runs or the user types; the live traces alone
            // scroll one column a frame at 10 (a 10 s window is about a tenth of a second a
            // column), which keeps an idle workbench cheap on CPU and on the SSH link.
            let active = app.busy.is_some() || last_key.elapsed() < Duration::from_secs(2);
            let interval = Duration::from_millis(if active { 33 } else { 100 });
            if app.dirty && last_draw.elapsed() >= interval {
                terminal.draw(|f| render(&app, f))?;
                app.dirty = false;
                last_draw = Instant::now();
            }
        }
    })();
    worker.shutdown();
    stop_input.store(true, Ordering::Relaxed);
    ratatui::restore();
    result
}

#[cfg(test)]
mod tests;
