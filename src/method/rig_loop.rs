//! The one loop that owns a rig for a session of moves (the workbench's worker, `quell serve`,
//! `quell move`): it knows the goal the servos hold, makes a planned move
//! ([`crate::method::plan`]) by streaming its goals a tick at a time, hears a stop within a
//! tick (the residual window too), measures the window from the IMU, and on any end — done,
//! stopped or failed — leaves the arm holding a goal it knows.

use crate::analysis::{AnalysisConfig, WindowAnalysis};
use crate::method::moves::{self, MoveError, MoveRecord, Phase, Residual, Stream, measure_watched};
use crate::method::plan::Plan;
use crate::rig::{JointInfo, Rig, RigError, Sample};
use crate::schedule::{Schedule, ShaperType};
use crate::shaping::Shaper;

pub use crate::method::moves::{Observer, Phased, Samples, Unwatched};

/// How a move begins.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Start {
    /// Settled at the plan's start first (the rig's gentle approach), then at rest there for
    /// [`moves::LEAD_IN_S`]: `quell move` and the workbench, whose moves each stand alone.
    Settled,
    /// At once from the goal held, no settling and no lead-in: the service's motions, each
    /// beginning where the last one left the arm.
    Held,
}

/// A move made: what was asked beside what was measured.
#[derive(Debug, Clone)]
pub struct Outcome {
    /// The shaper type asked for (`None`: raw), as planned.
    pub kind: Option<ShaperType>,
    /// Where the map was read along the move, when it was.
    pub schedule: Option<Schedule>,
    /// The chain the move went through (`None`: raw).
    pub shaper: Option<Shaper>,
    pub record: MoveRecord,
    /// The residual window's measures (its quality typed among them) and its analysis (its
    /// spectrum); `None` when there was no window or no IMU to measure it with.
    pub measured: Option<(Residual, Option<WindowAnalysis>)>,
    /// What the live IMU stream had put up with by the move's end (rigs whose IMU can lose
    /// samples).
    pub imu: Option<crate::rig::imu::ImuHealth>,
}

impl Outcome {
    /// The residual, where it was measured.
    pub fn residual(&self) -> Option<&Residual> {
        self.measured.as_ref().map(|(r, _)| r)
    }

    /// Whether the residual window lost IMU samples (filled in): it then teaches nothing.
    pub fn lossy(&self) -> bool {
        self.residual()
            .and_then(|r| r.quality)
            .is_some_and(|q| q.is_lossy())
    }
}

/// Where the arm stood when the loop began.
#[derive(Debug, Clone, PartialEq)]
pub enum Standing {
    /// Inside its limits: this pose is now the goal held.
    Inside(Vec<f64>),
    /// A joint outside its limits: nothing is held or commanded unasked (driving it back in
    /// is the user's call).
    Outside {
        /// 1-based.
        joint: usize,
        name: String,
        at_rad: f64,
    },
    /// The rig gave no sample.
    Unknown,
}

/// A rig and the goal its servos hold.
pub struct RigLoop<R> {
    rig: R,
    /// The goal the servos hold, rad: what a stop keeps and where a held start begins. `None`
    /// until a motion when the arm stood outside its limits at start-up.
    held: Option<Vec<f64>>,
    /// The last sample seen.
    last: Option<Sample>,
    analysis: AnalysisConfig,
}

impl<R: Rig> RigLoop<R> {
    /// A loop over `rig`, measuring windows with `analysis`; nothing is held until
    /// [`RigLoop::stand`] or a motion.
    pub fn new(rig: R, analysis: AnalysisConfig) -> Self {
        Self {
            rig,
            held: None,
            last: None,
            analysis,
        }
    }

    pub fn rig(&self) -> &R {
        &self.rig
    }

    pub fn rig_mut(&mut self) -> &mut R {
        &mut self.rig
    }

    /// The loop's rig, the loop ended.
    pub fn into_rig(self) -> R {
        self.rig
    }

    /// The goal held, if any.
    pub fn held(&self) -> Option<&[f64]> {
        self.held.as_deref()
    }

    /// The last sample seen (by a motion, [`RigLoop::idle`] or [`RigLoop::stand`]).
    pub fn last(&self) -> Option<&Sample> {
        self.last.as_ref()
    }

    /// The joints as the rig describes them.
    pub fn joints(&self) -> &[JointInfo] {
        self.rig.joints()
    }

    /// Reads where the arm stands at start-up (one sample): held there when inside the limits.
    pub fn stand(&mut self) -> Result<Standing, RigError> {
        let mut samples = Vec::new();
        let until = self.rig.now() + 1.0 / self.rig.sample_rate_hz();
        self.rig.advance(until, &mut samples)?;
        let Some(last) = samples.pop() else {
            return Ok(Standing::Unknown);
        };
        let outside = last
            .joints
            .iter()
            .zip(self.rig.joints())
            .enumerate()
            .find(|(_, (q, j))| !j.contains(**q));
        let standing = match outside {
            Some((i, (q, j))) => Standing::Outside {
                joint: i + 1,
                name: j.name.clone(),
                at_rad: *q,
            },
            None => {
                self.held = Some(last.joints.clone());
                Standing::Inside(last.joints.clone())
            }
        };
        self.last = Some(last);
        Ok(standing)
    }

    /// Lets rig time flow to `until_s` while nothing runs (the IMU, the recording, the
    /// servos' watchdog); the samples are added to `out`.
    pub fn idle(&mut self, until_s: f64, out: &mut Vec<Sample>) -> Result<(), RigError> {
        let seen = out.len();
        let advanced = self.rig.advance(until_s, out);
        if let Some(s) = out.get(seen..).and_then(<[Sample]>::last) {
            self.last = Some(s.clone());
        }
        advanced
    }

    /// Commands the goal held again (a stop with nothing running); the goal, if there is one.
    pub fn hold(&mut self) -> Option<Vec<f64>> {
        let held = self.held.clone()?;
        let _ = self.rig.command(&held);
        Some(held)
    }

    /// Where a motion starts: the goal held, or where the arm was last seen.
    pub fn standing(&self) -> Option<Vec<f64>> {
        self.held
            .clone()
            .or_else(|| self.last.as_ref().map(|s| s.joints.clone()))
    }

    /// After a motion that did not finish: the goal is where the arm was last seen, commanded
    /// again (a stopped move commanded it already), where that is inside the limits.
    fn hold_seen(&mut self) {
        if let Some(seen) = self.last.as_ref().map(|s| s.joints.clone())
            && crate::rig::check_goal(self.rig.joints(), &seen).is_ok()
        {
            let _ = self.rig.command(&seen);
            self.held = Some(seen);
        }
    }

    /// Makes `plan`, begun as `start` says; its window measured where there is one and the
    /// rig has an IMU. On success the target is the goal held; otherwise the pose the arm was
    /// last seen at.
    pub fn run(
        &mut self,
        plan: &Plan,
        start: Start,
        observer: &mut dyn Observer,
    ) -> Result<Outcome, MoveError> {
        let stream = plan.stream(self.rig.joints());
        let outcome = stream.and_then(|s| self.run_stream(&s, start, observer));
        outcome.map(|o| Outcome {
            schedule: plan.schedule(),
            ..o
        })
    }

    /// [`RigLoop::run`] for goals already made (a trajectory's, shaped along its path).
    pub fn run_stream(
        &mut self,
        stream: &Stream,
        start: Start,
        observer: &mut dyn Observer,
    ) -> Result<Outcome, MoveError> {
        let made = self.stream(stream, start, observer).and_then(|record| {
            let window_s = stream.window_s;
            if window_s > 0.0 && self.rig.has_imu() {
                let analysis = self.analysis;
                let mut seeing = Seeing {
                    last: &mut self.last,
                    inner: observer,
                };
                let measured =
                    measure_watched(&mut self.rig, record, window_s, &analysis, &mut seeing)?;
                Ok((
                    measured.record,
                    Some((measured.residual, measured.analysis)),
                ))
            } else {
                Ok((record, None))
            }
        });
        match made {
            Ok((record, measured)) => {
                self.held = Some(stream.to.clone());
                Ok(Outcome {
                    kind: stream.kind,
                    schedule: None,
                    shaper: stream.shaper.clone(),
                    record,
                    measured,
                    imu: self.rig.imu_health(),
                })
            }
            Err(e) => {
                self.hold_seen();
                Err(e)
            }
        }
    }

    /// Streams the goals and waits for arrival and the window: the move's record.
    fn stream(
        &mut self,
        stream: &Stream,
        start: Start,
        observer: &mut dyn Observer,
    ) -> Result<MoveRecord, MoveError> {
        let mut seeing = Seeing {
            last: &mut self.last,
            inner: observer,
        };
        let rig = &mut self.rig;
        match start {
            Start::Held => moves::run_from_here(rig, stream, &mut seeing),
            Start::Settled => {
                stream.check(rig.joints())?;
                moves::run_settled(rig, stream, &mut seeing)
            }
        }
    }

    /// Home (`to`, rad) by the rig's gentle approach, never a full-speed step, then at rest
    /// there for `rest_s`; on success `to` is the goal held.
    pub fn home(
        &mut self,
        to: &[f64],
        rest_s: f64,
        observer: &mut dyn Observer,
    ) -> Result<(), MoveError> {
        let mut seeing = Seeing {
            last: &mut self.last,
            inner: observer,
        };
        let mut heard = |new: &[Sample]| seeing.samples(new);
        let settled = self.rig.settle_at(to, &mut heard).and_then(|()| {
            if rest_s <= 0.0 {
                return Ok(());
            }
            let mut samples = Vec::new();
            self.rig.command(to)?;
            self.rig.advance(self.rig.now() + rest_s, &mut samples)?;
            if heard(&samples) {
                Ok(())
            } else {
                Err(RigError::Stopped)
            }
        });
        match settled {
            Ok(()) => {
                self.held = Some(to.to_vec());
                Ok(())
            }
            Err(e) => {
                self.hold_seen();
                Err(MoveError::of_settling(e))
            }
        }
    }

    /// Sets the goal held (a survey or another motion that moved the arm outside the loop
    /// left it there).
    pub fn set_held(&mut self, held: Option<Vec<f64>>) {
        self.held = held;
    }
}

/// The front end's observer, the loop keeping the last sample it was shown.
struct Seeing<'a> {
    last: &'a mut Option<Sample>,
    inner: &'a mut dyn Observer,
}

impl Observer for Seeing<'_> {
    fn samples(&mut self, new: &[Sample]) -> bool {
        if let Some(s) = new.last() {
            *self.last = Some(s.clone());
        }
        self.inner.samples(new)
    }
    fn phase(&mut self, phase: Phase) {
        self.inner.phase(phase)
    }
}
