//! A rig that records the session as it passes through: every sample `advance` returns and
//! every event the layers above [`note`](super::Rig::note) go to an MCAP recording. Moves,
//! surveys, the experiment and the workbench record the same way, whatever runs them.

use super::{JointInfo, Rig, RigError, Sample};
use crate::recording::{RecordEvent, Recorder, RecordingError};

/// `inner`, recording while a recorder is set. A write failure ends the recording (kept for
/// [`Recorded::take_error`]) and never the arm's motion.
pub struct Recorded<R: Rig> {
    inner: R,
    recorder: Option<Recorder>,
    error: Option<RecordingError>,
}

impl<R: Rig> Recorded<R> {
    pub fn new(inner: R, recorder: Option<Recorder>) -> Self {
        Self {
            inner,
            recorder,
            error: None,
        }
    }

    pub fn is_recording(&self) -> bool {
        self.recorder.is_some()
    }

    /// Starts recording into `recorder`, ending the recording in progress (returned closed).
    pub fn start(&mut self, recorder: Recorder) -> Option<Result<(), RecordingError>> {
        let previous = self.finish();
        self.recorder = Some(recorder);
        previous
    }

    /// Ends the recording in progress, if any, and closes its file.
    pub fn finish(&mut self) -> Option<Result<(), RecordingError>> {
        self.recorder.take().map(Recorder::finish)
    }

    /// Ends the recording: `Ok` if every sample and event reached the file and it closed with
    /// its summary, else the first write failure (naming the file, with the OS cause). Call it
    /// after the command's own outputs (report, map) are written, so a full disk under the
    /// recording costs only the recording.
    pub fn close(&mut self) -> Result<(), RecordingError> {
        if let Some(e) = self.take_error() {
            self.recorder = None;
            return Err(e);
        }
        self.finish().unwrap_or(Ok(()))
    }

    /// The write failure that ended the last recording, once.
    pub(crate) fn take_error(&mut self) -> Option<RecordingError> {
        self.error.take()
    }

    fn write(&mut self, write: impl FnOnce(&mut Recorder) -> Result<(), RecordingError>) {
        if let Some(r) = self.recorder.as_mut()
            && let Err(e) = write(r)
        {
            self.recorder = None;
            self.error = Some(e);
        }
    }
}

impl<R: Rig> Rig for Recorded<R> {
    fn describe(&self) -> String {
        self.inner.describe()
    }
    fn joints(&self) -> &[JointInfo] {
        self.inner.joints()
    }
    fn sample_rate_hz(&self) -> f64 {
        self.inner.sample_rate_hz()
    }
    fn now(&self) -> f64 {
        self.inner.now()
    }
    fn has_truth(&self) -> bool {
        self.inner.has_truth()
    }
    fn command(&mut self, goal: &[f64]) -> Result<(), RigError> {
        self.inner.command(goal)
    }
    fn advance(&mut self, until_s: f64, out: &mut Vec<Sample>) -> Result<(), RigError> {
        let seen = out.len();
        let result = self.inner.advance(until_s, out);
        self.write(|r| r.samples(out.get(seen..).unwrap_or_default()));
        result
    }
    fn settle_at(
        &mut self,
        pose: &[f64],
        observer: &mut dyn FnMut(&[Sample]) -> bool,
    ) -> Result<(), RigError> {
        self.inner.settle_at(pose, observer)
    }
    fn note(&mut self, event: &RecordEvent) {
        self.write(|r| r.event(event, event.t()));
        self.inner.note(event);
        // After each move, the IMU's counts so far: a recording shows what its stream lost.
        if let (RecordEvent::MoveEnd { t, .. }, Some(health)) = (event, self.inner.imu_health()) {
            let imu = RecordEvent::Imu { t: *t, health };
            self.write(|r| r.event(&imu, *t));
        }
    }
    fn has_imu(&self) -> bool {
        self.inner.has_imu()
    }
    fn control_stats(&self) -> Option<super::ControlStats> {
        self.inner.control_stats()
    }
    fn imu_health(&self) -> Option<super::imu::ImuHealth> {
        self.inner.imu_health()
    }
    fn imu_filled_between(&self, from_s: f64, to_s: f64) -> Option<usize> {
        self.inner.imu_filled_between(from_s, to_s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::method::moves::{MoveSpec, execute};
    use crate::profile::Profile;
    use crate::rig::Pace;
    use crate::rig::sim::SimRig;

    /// A full disk (/dev/full fails every write with ENOSPC) costs the recording only: the
    /// move runs to its end, and `close` then names the file and the OS cause.
    #[test]
    fn a_full_disk_ends_the_recording_not_the_move() {
        let full = std::path::Path::new("/dev/full");
        if !full.exists() {
            return;
        }
        let p = Profile::resolve(Some("sim")).unwrap();
        let sim = SimRig::new(&p, Pace::AsFastAsPossible).unwrap();
        let recorder = Recorder::create(full, "sim", &p.source, p.imu.rate_hz).unwrap();
        let mut rig = Recorded::new(sim, Some(recorder));
        let spec = MoveSpec {
            from: vec![0.0, 0.0],
            to: vec![0.2, 0.2],
            shaper: None,
            window_s: 1.0,
            control_rate_hz: 200.0,
            limits: None,
        };
        let record = execute(&mut rig, &spec).unwrap();
        assert!(record.samples.len() > 100, "the move and its window");
        let e = rig.close().unwrap_err().to_string();
        assert_eq!(
            e,
            "cannot write the recording /dev/full: No space left on device (os error 28)"
        );
        assert!(rig.close().is_ok(), "reported once");
    }
}
