//! The Rig: where samples come from and where joint goals go. The simulator and the hardware
//! implement one interface (and [`recorded::Recorded`] wraps either to record its session), so
//! everything above them (moves, surveys, the service, the TUI) works on any of them. A
//! recording's replay is no rig: the workbench plays it back as the worker's events
//! (`workbench::replay`), and nothing is sent to an arm.

pub mod dynamixel;
mod error;
pub mod hardware;
pub mod imu;
pub mod open;
pub mod port_lock;
pub mod realtime;
pub mod recorded;
pub mod sim;

pub use crate::vocabulary::Sample;
pub use error::{RigError, ServoProblem, Shared, SimFault};

/// A joint as the rig reports it.
#[derive(Debug, Clone, PartialEq)]
pub struct JointInfo {
    pub name: String,
    pub min_rad: f64,
    pub max_rad: f64,
    pub home_rad: f64,
    /// Full speed, rad/s ([`crate::profile::Profile::joint_speed_dps`]).
    pub speed_rad_s: f64,
}

impl JointInfo {
    /// The joints a profile describes.
    pub fn of_profile(profile: &crate::profile::Profile) -> Vec<JointInfo> {
        profile
            .joints
            .iter()
            .enumerate()
            .map(|(i, j)| JointInfo {
                name: j.name.clone(),
                min_rad: j.min_deg.to_radians(),
                max_rad: j.max_deg.to_radians(),
                home_rad: j.home_deg.to_radians(),
                speed_rad_s: profile.joint_speed_dps(i).to_radians(),
            })
            .collect()
    }

    pub fn contains(&self, angle: f64) -> bool {
        (self.min_rad..=self.max_rad).contains(&angle)
    }
}

/// How the rig's clock relates to the wall clock.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Pace {
    /// As fast as the computer can (headless commands, tests); results are identical.
    #[default]
    AsFastAsPossible,
    /// Rig time follows the wall clock (the TUI).
    RealTime,
}

/// The one interface to the simulator or the hardware (or either, recorded).
pub trait Rig {
    /// A short description ("simulated arm", a port name, a file).
    fn describe(&self) -> String;
    fn joints(&self) -> &[JointInfo];
    /// IMU sample rate, Hz.
    fn sample_rate_hz(&self) -> f64;
    /// Rig time now, s.
    fn now(&self) -> f64;
    /// Whether samples carry the true tip position.
    fn has_truth(&self) -> bool;
    /// Sets the joint goals (rad); they hold until the next call. Refuses a goal outside the
    /// limits (nothing is sent).
    fn command(&mut self, goal: &[f64]) -> Result<(), RigError>;
    /// Lets rig time run to `until_s`, appending every sample taken on the way.
    fn advance(&mut self, until_s: f64, out: &mut Vec<Sample>) -> Result<(), RigError>;
    /// Brings the arm to rest at `pose` (rad): the simulator starts there at rest, hardware
    /// moves there gently and waits for the ringing to die, showing `observer` the samples on
    /// the way; when it returns false the arm holds where it is and the call ends in
    /// [`RigError::Stopped`].
    fn settle_at(
        &mut self,
        pose: &[f64],
        observer: &mut dyn FnMut(&[Sample]) -> bool,
    ) -> Result<(), RigError>;
    /// Hears what the layers above are doing (a move starts, a survey node is done), for a
    /// rig that records the session; the others ignore it.
    fn note(&mut self, _event: &crate::recording::RecordEvent) {}
    /// Whether samples carry IMU readings; without an IMU (`[imu] kind = "none"`) their
    /// acceleration is zero and must not be analysed.
    fn has_imu(&self) -> bool {
        true
    }
    /// How well goals were streamed in real time, where the rig streams them (hardware).
    fn control_stats(&self) -> Option<ControlStats> {
        None
    }
    /// What the live IMU stream has put up with so far (lines received, dropped, garbled,
    /// filled in), where the rig reads one (hardware); for a status bar and reports.
    fn imu_health(&self) -> Option<imu::ImuHealth> {
        None
    }
    /// How many samples timed within `from_s..=to_s` were filled in for ones the IMU never
    /// delivered; `None` where the rig's samples are all real (the simulator, a replay).
    fn imu_filled_between(&self, _from_s: f64, _to_s: f64) -> Option<usize> {
        None
    }
}

/// A boxed rig is a rig (the worker and the CLI hold them boxed).
impl<R: Rig + ?Sized> Rig for Box<R> {
    fn describe(&self) -> String {
        (**self).describe()
    }
    fn joints(&self) -> &[JointInfo] {
        (**self).joints()
    }
    fn sample_rate_hz(&self) -> f64 {
        (**self).sample_rate_hz()
    }
    fn now(&self) -> f64 {
        (**self).now()
    }
    fn has_truth(&self) -> bool {
        (**self).has_truth()
    }
    fn command(&mut self, goal: &[f64]) -> Result<(), RigError> {
        (**self).command(goal)
    }
    fn advance(&mut self, until_s: f64, out: &mut Vec<Sample>) -> Result<(), RigError> {
        (**self).advance(until_s, out)
    }
    fn settle_at(
        &mut self,
        pose: &[f64],
        observer: &mut dyn FnMut(&[Sample]) -> bool,
    ) -> Result<(), RigError> {
        (**self).settle_at(pose, observer)
    }
    fn note(&mut self, event: &crate::recording::RecordEvent) {
        (**self).note(event)
    }
    fn has_imu(&self) -> bool {
        (**self).has_imu()
    }
    fn control_stats(&self) -> Option<ControlStats> {
        (**self).control_stats()
    }
    fn imu_health(&self) -> Option<imu::ImuHealth> {
        (**self).imu_health()
    }
    fn imu_filled_between(&self, from_s: f64, to_s: f64) -> Option<usize> {
        (**self).imu_filled_between(from_s, to_s)
    }
}

/// Timing of the goal stream: when each Sync Write actually left versus its ideal tick.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct ControlStats {
    /// Writes per second achieved over the session.
    pub rate_hz: f64,
    /// Median and 99th percentile of the lateness of a write behind its tick, ms.
    pub jitter_p50_ms: f64,
    pub jitter_p99_ms: f64,
    /// Reads of the servos that had to be asked twice (a lost or garbled status packet).
    pub bus_retries: u64,
}

/// Checks a goal against the joints: count, finiteness and limits.
pub fn check_goal(joints: &[JointInfo], goal: &[f64]) -> Result<(), RigError> {
    if goal.len() != joints.len() {
        return Err(RigError::JointCount {
            expected: joints.len(),
            got: goal.len(),
        });
    }
    for (i, (j, &g)) in joints.iter().zip(goal).enumerate() {
        if !g.is_finite() {
            return Err(RigError::NotFinite {
                joint: i + 1,
                value: g,
            });
        }
        // A hair of slack: goals converted from degrees land exactly on a limit.
        if !(j.min_rad - 1e-9..=j.max_rad + 1e-9).contains(&g) {
            return Err(RigError::OutOfLimits {
                joint: i + 1,
                name: j.name.clone(),
                value_deg: g.to_degrees(),
                min_deg: j.min_rad.to_degrees(),
                max_deg: j.max_rad.to_degrees(),
            });
        }
    }
    Ok(())
}
