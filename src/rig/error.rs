//! What went wrong talking to a rig, as the engineer at the bench must tell it apart: a goal
//! refused (count, limits, finiteness), a profile that cannot drive the hardware, the servo bus
//! or its port, one servo's own complaint, the arm standing outside its limits, the IMU, a stop,
//! the simulator. Each keeps what caused it as its source; the messages quote their source too
//! (the workbench shows only the message).
use std::sync::Arc;

use thiserror::Error;

use super::dynamixel::BusError;
use super::dynamixel::control::{hardware_errors, model_name};
use super::imu::ImuError;

/// What went wrong talking to a rig.
#[derive(Debug, Clone, Error, PartialEq)]
pub enum RigError {
    #[error(
        "goal has {}, the rig has {}",
        crate::input::counted(*got, "joint angle"),
        crate::input::counted(*expected, "joint")
    )]
    JointCount { expected: usize, got: usize },
    #[error(
        "joint {joint} ({name}): {}° is outside its limits {min_deg:.1}°..{max_deg:.1}°",
        degrees(*value_deg)
    )]
    OutOfLimits {
        joint: usize,
        name: String,
        value_deg: f64,
        min_deg: f64,
        max_deg: f64,
    },
    #[error("joint {joint}: goal {value} is not a finite angle")]
    NotFinite { joint: usize, value: f64 },
    /// Stopped on request while it brought the arm to rest (it holds where it was).
    #[error("stopped")]
    Stopped,
    /// The profile asks for something the rig cannot do safely (bad input: exit 2).
    #[error("{0}")]
    Profile(String),
    /// A hardware session needs a servo port and none was given.
    #[error("profile '{profile}' names no [rig] port")]
    NoPort { profile: String },
    #[error("joint {joint} has no servo id in the profile")]
    NoServoId { joint: String },
    /// The servo bus's device file is not there (an unplugged adapter).
    #[error(
        "servo bus {port}: no such device (is the USB adapter plugged in? `quell emulate \
         --link {port}` makes a virtual one)"
    )]
    NoBusDevice { port: String },
    /// The servo bus's port itself failed (open, busy, gone, echoing); it names itself.
    #[error(transparent)]
    Port(BusError),
    /// A bus exchange with one servo failed; `who` names it, `hint` says what to check.
    #[error("{who}: {source}{hint}")]
    Bus {
        who: String,
        #[source]
        source: BusError,
        hint: &'static str,
    },
    /// A servo answered, and what it said is the trouble.
    #[error("servo {id} ({joint}): {problem}")]
    Servo {
        id: u8,
        joint: String,
        #[source]
        problem: ServoProblem,
    },
    /// Joints stand outside their limits at start-up: nothing was sent, torque is off. Each
    /// entry says which servo stands where.
    #[error(
        "{}. Nothing was sent to move it and torque is off: bring it inside by hand, or run \
         again with --recover to drive it slowly ({speed_deg_s:.1}°/s) to just inside its \
         nearest limit",
        astray.join("; ")
    )]
    StandsOutside {
        astray: Vec<String>,
        speed_deg_s: f64,
    },
    /// `--recover` did not bring the joints back inside in time; torque is off again.
    #[error(
        "--recover: not back inside the limits within {limit_s:.1} s: {} (blocked, or too weak \
         to lift it?); torque is off again",
        stuck.join(", ")
    )]
    RecoverFailed { limit_s: f64, stuck: Vec<String> },
    /// The gentle approach to a start pose did not arrive.
    #[error("the servos did not reach the start pose within {timeout_s} s")]
    NoArrival { timeout_s: f64 },
    #[error(transparent)]
    Imu(#[from] ImuError),
    /// The profile's IMU device file is not there; checked before the servos are opened.
    #[error(
        "{}; the servos were not touched",
        if *serial {
            format!(
                "IMU serial port {device}: no such device (is the bridge plugged in? `quell \
                 emulate --sim --imu-link {device}` makes a virtual one)"
            )
        } else {
            format!(
                "IMU i2c bus {device}: no such device (is i2c-dev loaded? `sudo modprobe i2c-dev`)"
            )
        }
    )]
    NoImuDevice { device: String, serial: bool },
    /// A signal stopped the hardware's stream; whether the hold goal went out.
    #[error(
        "stopped by {name}: {}",
        if *held { "holding where the arm is" } else { "the hold goal could not be sent" }
    )]
    StoppedBy { name: String, held: bool },
    /// A headless session refuses to go on after a signal.
    #[error("interrupted by {name}")]
    Interrupted { name: String },
    /// A headless session refuses to go on after its recording failed.
    #[error("the recording failed: no new move started")]
    RecordingFailed,
    #[error(transparent)]
    Simulation(#[from] SimFault),
}

impl RigError {
    /// Whether the rig failed (as opposed to refusing a goal, being stopped, or a bad profile).
    pub fn is_fault(&self) -> bool {
        !matches!(
            self,
            RigError::JointCount { .. }
                | RigError::OutOfLimits { .. }
                | RigError::NotFinite { .. }
                | RigError::Stopped
                | RigError::Profile(_)
        )
    }
}

/// What a servo said that stops the session.
#[derive(Debug, Clone, Error, PartialEq)]
pub enum ServoProblem {
    /// Its Hardware Error Status (the register's bits); it switched its torque off.
    #[error(
        "hardware error: {}; it has switched its torque off (reboot or power-cycle it)",
        hardware_errors(*status)
    )]
    Hardware { status: u8 },
    /// It raised its alert, and reading why failed.
    #[error("hardware error alert, and reading its Hardware Error Status failed: {0}")]
    HardwareUnread(#[source] BusError),
    /// No answer to the start-up ping.
    #[error(
        "missing: no answer to ping on {port} within {after_ms} ms (is it powered and cabled, \
         set to ID {id} and {baud} baud?)"
    )]
    Missing {
        port: String,
        id: u8,
        after_ms: u32,
        baud: u32,
    },
    /// The model the bus reports is not the profile's.
    #[error(
        "wrong model: the bus has {} ({found}), the profile says {name} ({expected})",
        model_name(*found)
    )]
    WrongModel {
        found: u16,
        name: String,
        expected: u16,
    },
    /// Its Bus Watchdog tripped while the arm moved: the control loop stalled.
    #[error(
        "its Bus Watchdog tripped: no goal for {gap_ms:.0} ms (the watchdog allows \
         {allowed_ms:.0} ms) while the arm was moving, so the servos stopped short; the control \
         loop stalled (an overloaded computer?)"
    )]
    WatchdogTripped { gap_ms: f64, allowed_ms: f64 },
}

/// The simulator's own failures.
#[derive(Debug, Clone, Error, PartialEq)]
pub enum SimFault {
    #[error("simulated arm: cannot advance to t = {until_s} s")]
    BadTime { until_s: f64 },
    /// The integration diverged (`why`: what is no longer physical); sticky.
    #[error(
        "simulated arm: the integration blew up at t = {t_s:.3} s ({why}): the profile's [sim] \
         physics are beyond what a {rate_hz:.0} Hz step resolves"
    )]
    BlewUp { t_s: f64, why: String, rate_hz: f64 },
}

/// A source error shared, so that the error holding it can be cloned (a rig repeats its first
/// fault, the worker sends it on) and compared (by its message: `io::Error` has no equality).
#[derive(Debug)]
pub struct Shared<E>(pub Arc<E>);

// By hand: a derived Clone would ask `E: Clone`, which `io::Error` is not.
impl<E> Clone for Shared<E> {
    fn clone(&self) -> Self {
        Self(Arc::clone(&self.0))
    }
}

impl<E> Shared<E> {
    pub fn new(e: E) -> Self {
        Self(Arc::new(e))
    }
}

impl<E: std::fmt::Display> PartialEq for Shared<E> {
    fn eq(&self, other: &Self) -> bool {
        self.0.to_string() == other.0.to_string()
    }
}

impl<E: std::fmt::Display> std::fmt::Display for Shared<E> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        self.0.fmt(f)
    }
}

impl<E: std::error::Error + 'static> std::error::Error for Shared<E> {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        self.0.source()
    }
}

/// An angle for a message: two decimals, or exponent form for absurd values (`1e308`, not
/// three hundred digits).
fn degrees(v: f64) -> String {
    if v.abs() < 1e6 {
        format!("{v:.2}")
    } else {
        format!("{v:e}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rig::imu::ChipProblem;
    use std::error::Error as _;

    #[test]
    fn a_bus_fault_keeps_the_bus_error_as_its_source() {
        let timeout = BusError::Timeout {
            id: 2,
            after_ms: 50,
        };
        let e = RigError::Bus {
            who: "servo 2 (elbow)".into(),
            source: timeout.clone(),
            hint: "; check its power",
        };
        assert_eq!(
            e.to_string(),
            "servo 2 (elbow): no response (timed out after 50 ms); check its power"
        );
        let source = e.source().and_then(|s| s.downcast_ref::<BusError>());
        assert_eq!(source, Some(&timeout));
        assert!(e.is_fault());
        assert!(!RigError::Stopped.is_fault());
    }

    #[test]
    fn an_imu_fault_keeps_the_os_error_and_a_clone_shares_it() {
        let e = RigError::from(ImuError::Chip {
            name: "MPU6050 on /dev/i2c-1 at 0x68".into(),
            problem: ChipProblem::Read {
                register: "FIFO_R_W",
                source: Shared::new(std::io::Error::other("remote I/O error")),
            },
        });
        assert_eq!(
            e.to_string(),
            "IMU MPU6050 on /dev/i2c-1 at 0x68: cannot read FIFO_R_W (remote I/O error)"
        );
        let mut root: &dyn std::error::Error = &e;
        while let Some(next) = root.source() {
            root = next;
        }
        let io = root.downcast_ref::<Shared<std::io::Error>>();
        assert_eq!(io.map(|s| s.0.kind()), Some(std::io::ErrorKind::Other));
        let copy = e.clone();
        assert_eq!(copy, e);
    }
}
