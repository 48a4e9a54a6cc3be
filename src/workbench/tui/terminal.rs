//! The terminal's modes on every way in and out: raw mode and the alternate screen on entry;
//! the user's modes back on a quit, a signal, a panic, an abort (an allocation failure, a stack
//! overflow) and a suspend (Ctrl-Z, SIGTSTP), and raw mode again on resume (SIGCONT).
//!
//! An abort does not unwind: no drop or panic hook runs. The SIGABRT handler restores the
//! terminal itself, with async-signal-safe calls only (write(2), tcsetattr(3) with the modes
//! saved at start), then dies of the signal as it would have.

use std::io::{self, IsTerminal};
use std::sync::OnceLock;
use std::sync::atomic::{AtomicI32, Ordering};

use ratatui::DefaultTerminal;
use ratatui::crossterm::cursor::{Hide, Show};
use ratatui::crossterm::execute;
use ratatui::crossterm::terminal::{
    EnterAlternateScreen, LeaveAlternateScreen, disable_raw_mode, enable_raw_mode,
};

/// Stop reporting the mouse, leave the alternate screen, show the cursor (what `leave` does,
/// as bytes for the handler).
const LEAVE_SEQUENCE: &[u8] = b"\x1b[?1000l\x1b[?1006l\x1b[?1049l\x1b[?25h";
/// Report mouse buttons and the wheel (not every motion: that would flood an SSH link), in
/// SGR encoding; Shift-drag still selects text in most terminals.
const MOUSE_ON: &[u8] = b"\x1b[?1000h\x1b[?1006h";
const MOUSE_OFF: &[u8] = b"\x1b[?1000l\x1b[?1006l";

/// Writes terminal control bytes to stdout.
fn emit(bytes: &[u8]) -> io::Result<()> {
    use std::io::Write;
    let mut out = io::stdout();
    out.write_all(bytes)?;
    out.flush()
}

/// The terminal's modes before raw mode, for the abort handler.
static SAVED_MODES: OnceLock<libc::termios> = OnceLock::new();
/// The descriptor those modes belong to (crossterm's: stdin when it is a terminal).
static TTY_FD: AtomicI32 = AtomicI32::new(-1);
static HOOKS: OnceLock<()> = OnceLock::new();

/// Raw mode, the alternate screen and a hidden cursor; the restoring hooks installed once.
pub(crate) fn enter() -> io::Result<DefaultTerminal> {
    save_modes();
    HOOKS.get_or_init(install_hooks);
    let entered = enable_raw_mode()
        .and_then(|()| execute!(io::stdout(), EnterAlternateScreen, Hide))
        .and_then(|()| emit(MOUSE_ON))
        .and_then(|()| {
            ratatui::Terminal::new(ratatui::backend::CrosstermBackend::new(io::stdout()))
        });
    if entered.is_err() {
        // Half way in is no way to leave the user's terminal.
        leave();
    }
    entered
}

/// The user's terminal back: cooked mode, the main screen, the cursor. Safe to call twice.
pub fn leave() {
    let _ = emit(MOUSE_OFF);
    let _ = disable_raw_mode();
    let _ = execute!(io::stdout(), LeaveAlternateScreen, Show);
}

/// Back into the workbench after a stop (SIGCONT): the shell may have reset the modes and
/// drawn on the screen, so raw mode, the alternate screen and a full redraw.
pub(crate) fn resume(terminal: &mut DefaultTerminal) -> io::Result<()> {
    // crossterm keeps "raw already" state: leave first so that enable really applies it.
    let _ = disable_raw_mode();
    enable_raw_mode()?;
    execute!(io::stdout(), EnterAlternateScreen, Hide)?;
    emit(MOUSE_ON)?;
    terminal.clear()
}

/// Ctrl-Z: the user's terminal back, then stop as SIGTSTP would; returns once continued.
pub(crate) fn suspend(terminal: &mut DefaultTerminal) -> io::Result<()> {
    leave();
    // SIGTSTP's default action, now that its handler (the flag) has run: SIGSTOP.
    signal_hook::low_level::emulate_default_handler(signal_hook::consts::SIGTSTP)?;
    resume(terminal)
}

fn save_modes() {
    let fd = if io::stdin().is_terminal() {
        libc::STDIN_FILENO
    } else {
        libc::STDOUT_FILENO
    };
    if let Some(modes) = crate::sys::terminal_modes(fd) {
        TTY_FD.store(fd, Ordering::SeqCst);
        let _ = SAVED_MODES.set(modes);
    }
}

fn install_hooks() {
    // A panic anywhere (the UI or the worker thread): the terminal first, then the message.
    let previous = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        leave();
        previous(info);
    }));
    // An abort skips the panic hook: the terminal is put back from the signal handler.
    let _ = crate::sys::restore_terminal_on_abort(LEAVE_SEQUENCE, &TTY_FD, &SAVED_MODES);
}
