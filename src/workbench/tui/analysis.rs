//! The spectrum work the panes ask for (a window's spectrum, a peak pick's refinement), off the
//! UI thread: a spectrum of a few thousand samples takes longer than a frame, and the rolling
//! spectrum asks for one four times a second.
//!
//! Why a thread of its own and not the worker: the worker runs the arm and must not wait on an
//! FFT, and the windows are the UI's (its traces, its node windows). Why [`Analysis::Inline`]
//! too: an [`super::app::App`] driven directly (the tests, the benches, the replay checks)
//! sees each result at once, the same as before; only [`super::run`] starts the thread.

use crossbeam_channel::{Receiver, Sender, never, unbounded};

use crate::analysis::{AnalysisConfig, Analyzer, AxisChoice, Mode, WindowAnalysis};

/// What the spectrum pane will do with a window's spectrum.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Purpose {
    /// The rolling window of the live samples.
    Rolling,
    /// A survey node's window, as it arrives.
    Node,
    /// A node's window opened from the map pane.
    Open,
}

/// A piece of analysis asked for.
#[derive(Debug, Clone)]
pub enum SpectrumJob {
    /// The spectrum of a window of IMU axes measured at `pose_deg` (`None`: the live one), with
    /// its ticket (see [`super::app::panes::spectrum::SpectrumPane::ticket`]).
    Window {
        ticket: u64,
        purpose: Purpose,
        window: [Vec<f64>; 3],
        pose_deg: Option<Vec<f64>>,
    },
    /// A peak pick at `f_hz` on one axis of the window shown (measured at `pose_deg`),
    /// refined, for mode `mode`.
    Pick {
        mode: usize,
        f_hz: f64,
        axis: Vec<f64>,
        fs: f64,
        pose_deg: Option<Vec<f64>>,
    },
}

/// A finished job: what it was asked with, and what it found.
#[derive(Debug, Clone)]
pub enum Done {
    Window {
        ticket: u64,
        purpose: Purpose,
        window: [Vec<f64>; 3],
        pose_deg: Option<Vec<f64>>,
        analysis: Result<Box<WindowAnalysis>, String>,
    },
    Pick {
        mode: usize,
        f_hz: f64,
        pose_deg: Option<Vec<f64>>,
        /// The refined peak, if there is one near the pick.
        found: Option<Mode>,
    },
}

/// Does the jobs: the same code inline and on the thread.
#[derive(Debug, Clone, Copy)]
pub struct Analyst {
    pub config: AnalysisConfig,
    /// The IMU's rate, for the windows.
    pub rate_hz: f64,
}

impl Analyst {
    /// The profile's analysis, on windows of its IMU.
    pub fn of(profile: &crate::profile::Profile) -> Self {
        Self {
            config: profile.analysis_config(),
            rate_hz: profile.imu.rate_hz,
        }
    }

    pub fn run(&self, job: SpectrumJob) -> Done {
        match job {
            SpectrumJob::Window {
                ticket,
                purpose,
                window,
                pose_deg,
            } => {
                let analysis = Analyzer::new(self.config)
                    .and_then(|mut a| {
                        a.analyze_axes(
                            [&window[0], &window[1], &window[2]],
                            self.rate_hz,
                            AxisChoice::Auto,
                        )
                    })
                    .map(Box::new)
                    .map_err(|e| e.to_string());
                Done::Window {
                    ticket,
                    purpose,
                    window,
                    pose_deg,
                    analysis,
                }
            }
            SpectrumJob::Pick {
                mode,
                f_hz,
                axis,
                fs,
                pose_deg,
            } => Done::Pick {
                mode,
                f_hz,
                pose_deg,
                found: Analyzer::new(self.config)
                    .and_then(|mut a| a.analyze_at(&axis, fs, &[f_hz], 0.5))
                    .ok()
                    .and_then(|w| w.modes.first().copied()),
            },
        }
    }
}

/// Where the jobs run.
#[derive(Debug)]
pub enum Analysis {
    /// On the caller's thread: the result is there when [`Analysis::ask`] returns.
    Inline(Analyst),
    /// On a thread of its own; the results come back on `results`.
    Thread {
        analyst: Analyst,
        requests: Sender<SpectrumJob>,
        results: Receiver<Done>,
    },
}

impl Analysis {
    /// A thread doing `analyst`'s jobs, in order; it ends when this is dropped.
    pub fn spawn(analyst: Analyst) -> std::io::Result<Self> {
        let (requests, jobs) = unbounded::<SpectrumJob>();
        let (done, results) = unbounded();
        std::thread::Builder::new()
            .name("quell-analysis".into())
            .spawn(move || {
                for job in jobs {
                    if done.send(analyst.run(job)).is_err() {
                        return;
                    }
                }
            })?;
        Ok(Self::Thread {
            analyst,
            requests,
            results,
        })
    }

    /// Asks for a job: its result at once when inline, else `None` (it comes on
    /// [`Analysis::results`]). A thread that is gone leaves the work to this one.
    pub fn ask(&self, job: SpectrumJob) -> Option<Done> {
        match self {
            Self::Inline(analyst) => Some(analyst.run(job)),
            Self::Thread {
                analyst, requests, ..
            } => match requests.send(job) {
                Ok(()) => None,
                Err(back) => Some(analyst.run(back.0)),
            },
        }
    }

    /// Where the thread's results arrive (never, inline).
    pub fn results(&self) -> Receiver<Done> {
        match self {
            Self::Inline(_) => never(),
            Self::Thread { results, .. } => results.clone(),
        }
    }
}
