//! The interactive application: the worker thread that owns the rig and the protocol it
//! speaks (`worker`), a recording played back through the same protocol (`replay`), the
//! terminal UI (`tui`) and its colours (`theme`).

pub mod replay;
pub mod report;
pub mod theme;
pub mod tui;
pub mod worker;
