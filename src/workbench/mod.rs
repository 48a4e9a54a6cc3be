//! The interactive application: the worker thread that owns the rig and the protocol it
//! speaks (`worker`), a recording played back through the same protocol (`replay`), the
//! terminal UI (`tui`) and its colours (`theme`), and the session's report (`report`). What
//! the UI and the report both show lives beside them, so that the report never reads the UI:
//! the session's moves and their pairing (`history`), a map's heatmap values (`raster`).

pub mod history;
pub mod raster;
pub mod replay;
pub mod report;
pub mod theme;
pub mod tui;
pub mod worker;
