//! What the worker (or the replay in its place) reports as gone wrong: typed, so that the UI
//! can tell a failed rig from a refused request, and the cause stays at hand for a log.

use crate::method::moves::MoveError;
use crate::recording::RecordingError;
use crate::rig::RigError;

#[derive(Debug, Clone, thiserror::Error)]
pub enum WorkerError {
    /// The rig failed outside a job (idle streaming, start-up).
    #[error(transparent)]
    Rig(#[from] RigError),
    /// A move, a homing or a survey failed or was refused.
    #[error(transparent)]
    Move(#[from] MoveError),
    /// A recording could not start.
    #[error(transparent)]
    RecordingStart(RecordingError),
    /// Closing a recording failed.
    #[error("recording: {0}")]
    RecordingEnd(#[source] RecordingError),
    /// A write failed under a recording, which stopped.
    #[error("{0}; recording stopped")]
    RecordingStopped(#[source] RecordingError),
    /// At start-up a joint stands outside its limits: nothing is held until a move is sent.
    #[error(
        "joint {joint} ({name}) stands at {at_deg:.1}°, outside its limits \
         {min_deg:.1}°..{max_deg:.1}°: nothing is held or moved until you send a move"
    )]
    StandsOutside {
        joint: usize,
        name: String,
        at_deg: f64,
        min_deg: f64,
        max_deg: f64,
    },
    /// A command arrived while a job runs.
    #[error("busy: stop (space) first")]
    Busy,
    #[error("not a replay")]
    NotAReplay,
    #[error("replay: this is a recording already")]
    AlreadyRecording,
    #[error("replay: moves are not sent anywhere (no arm is connected)")]
    NoArm,
    /// What the replay could not rebuild from the recording (its own words).
    #[error("{0}")]
    Replay(String),
    /// The replayed survey's nodes did not make a map.
    #[error("replay: survey: {0}")]
    ReplaySurvey(#[source] crate::map::BuildError),
}
