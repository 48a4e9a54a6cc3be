//! The simulated flexible arm: quell's default rig. The arm's equations of motion ([`crate::models::arm`]) are
//! integrated with RK4 at ≥ 1 kHz; each joint is driven by a servo model (a position loop with
//! the servo's speed limit, so a goal step is taken at full speed); an MPU6050 model ([`imu`])
//! samples the tip; the exact tip position is the truth channel (the paper's laser tracker).
#![allow(
    clippy::indexing_slicing,
    reason = "the simulated arm's 2-joint state: fixed [f64; 2] arrays indexed by joint"
)]

pub mod imu;

use std::time::{Duration, Instant};

use crate::models::arm::{Arm, LinkState};
use imu::ImuModel;

use super::{JointInfo, Pace, Rig, RigError, Sample, SimFault, check_goal};
use crate::profile::Profile;

/// Servo encoder resolution: 4096 counts per revolution.
const ENCODER_RAD: f64 = std::f64::consts::TAU / 4096.0;

/// A link wound this far from its servo has left the small-deflection model (the profile's
/// bounds keep the sag under 30°): the integration has blown up.
const DEFLECTION_MAX_RAD: f64 = std::f64::consts::PI;

/// Servo angles and link state: everything that evolves.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct State {
    pub q: [f64; 2],
    pub link: LinkState,
}

/// The simulated rig.
#[derive(Debug, Clone)]
pub struct SimRig {
    arm: Arm,
    servo_speed: [f64; 2],
    servo_gain: [f64; 2],
    joints: Vec<JointInfo>,
    state: State,
    goal: [f64; 2],
    /// Physics step, s, and physics steps per IMU sample.
    h: f64,
    substeps: u64,
    steps: u64,
    imu: ImuModel,
    imu_rate_hz: f64,
    /// Whether samples carry the true tip position (`[sim] truth`).
    truth: bool,
    /// Whether the profile gives the arm an IMU (without one, samples read zero).
    has_imu: bool,
    pace: Pace,
    /// Wall-clock instant that corresponds to rig time 0 (real-time pacing, from the first
    /// advance on).
    epoch: Option<Instant>,
    /// Why the integration stopped, once the state has blown up (until the arm is put
    /// somewhere new).
    diverged: Option<SimFault>,
}

impl SimRig {
    /// The simulated arm of `profile`, at rest at its home pose. `None` when the profile is not
    /// a simulator profile.
    pub fn new(profile: &Profile, pace: Pace) -> Option<Self> {
        let sim = profile.sim.as_ref()?;
        let imu_rate_hz = profile.imu.rate_hz;
        let substeps = (sim.min_step_hz / imu_rate_hz).ceil().max(1.0) as u64;
        let h = 1.0 / (imu_rate_hz * substeps as f64);
        let joints = JointInfo::of_profile(profile);
        let mut rig = Self {
            arm: sim.arm(),
            servo_speed: sim.servo_speed_dps.map(f64::to_radians),
            servo_gain: sim.servo_gain_per_s,
            joints,
            state: State::default(),
            goal: [0.0; 2],
            h,
            substeps,
            steps: 0,
            imu: ImuModel::new(&profile.imu, h),
            imu_rate_hz,
            truth: sim.truth,
            pace,
            epoch: None,
            diverged: None,
            has_imu: profile.has_imu(),
        };
        let home = profile.home_rad();
        rig.rest_at([home[0], home[1]]);
        Some(rig)
    }

    pub fn arm(&self) -> &Arm {
        &self.arm
    }

    pub fn state(&self) -> State {
        self.state
    }

    /// Puts the arm in any state (tests, experiments); the goal becomes the servo angles.
    pub(crate) fn set_state(&mut self, state: State) {
        self.state = state;
        self.goal = state.q;
        self.imu.reset();
        self.diverged = None;
    }

    fn rest_at(&mut self, q: [f64; 2]) {
        let theta = self.arm.equilibrium(q);
        self.set_state(State {
            q,
            link: LinkState {
                theta,
                omega: [0.0; 2],
            },
        });
        self.imu.rest_at(&q);
    }

    /// Why the state is no longer physical (not finite, or a link wound half a turn from its
    /// servo: an unstable integration grows there within a few steps), if it is not.
    fn blown_up(&self) -> Option<String> {
        let s = &self.state;
        let values = s.q.iter().chain(&s.link.theta).chain(&s.link.omega);
        if values.clone().any(|v| !v.is_finite()) {
            return Some("its state is no longer a number".into());
        }
        for i in 0..2 {
            let deflection = s.link.theta[i] - s.q[i];
            if deflection.abs() > DEFLECTION_MAX_RAD {
                return Some(format!(
                    "link {} is wound {:.0}° from its servo",
                    i + 1,
                    deflection.to_degrees()
                ));
            }
        }
        None
    }

    /// Servo velocity: the position loop, saturated at the speed limit.
    fn servo_velocity(&self, q: [f64; 2]) -> [f64; 2] {
        [0, 1].map(|i| {
            (self.servo_gain[i] * (self.goal[i] - q[i]))
                .clamp(-self.servo_speed[i], self.servo_speed[i])
        })
    }

    /// Time derivative of the state, and the link accelerations.
    fn derivative(&self, s: &State) -> (State, [f64; 2]) {
        let q_dot = self.servo_velocity(s.q);
        let alpha = self.arm.acceleration(&s.link, s.q, q_dot);
        (
            State {
                q: q_dot,
                link: LinkState {
                    theta: s.link.omega,
                    omega: alpha,
                },
            },
            alpha,
        )
    }

    /// One classical Runge–Kutta step of `h`.
    fn step(&mut self) {
        let h = self.h;
        let y = self.state;
        let (k1, _) = self.derivative(&y);
        let (k2, _) = self.derivative(&add(&y, &k1, h / 2.0));
        let (k3, _) = self.derivative(&add(&y, &k2, h / 2.0));
        let (k4, _) = self.derivative(&add(&y, &k3, h));
        let mut next = y;
        for i in 0..2 {
            next.q[i] += h / 6.0 * (k1.q[i] + 2.0 * k2.q[i] + 2.0 * k3.q[i] + k4.q[i]);
            next.link.theta[i] += h / 6.0
                * (k1.link.theta[i]
                    + 2.0 * k2.link.theta[i]
                    + 2.0 * k3.link.theta[i]
                    + k4.link.theta[i]);
            next.link.omega[i] += h / 6.0
                * (k1.link.omega[i]
                    + 2.0 * k2.link.omega[i]
                    + 2.0 * k3.link.omega[i]
                    + k4.link.omega[i]);
        }
        self.state = next;
        self.steps += 1;
        let (_, alpha) = self.derivative(&self.state);
        self.imu.filter(self.specific_force(alpha));
    }

    /// What an accelerometer on link 2 at the tip feels: acceleration minus gravity, in its
    /// frame (x along the link, y across it in the plane, z out of the plane).
    fn specific_force(&self, alpha: [f64; 2]) -> [f64; 3] {
        let a = self.arm.tip_acceleration(&self.state.link, alpha);
        let f = [a[0], a[1] + self.arm.gravity];
        let (s, c) = (self.state.link.theta[0] + self.state.link.theta[1]).sin_cos();
        [f[0] * c + f[1] * s, -f[0] * s + f[1] * c, 0.0]
    }

    fn sample(&mut self) -> Sample {
        let quantise = |a: f64| (a / ENCODER_RAD).round() * ENCODER_RAD;
        Sample {
            t: self.now(),
            accel: if self.has_imu {
                self.imu.read()
            } else {
                [0.0; 3]
            },
            joints: self.state.q.iter().map(|&q| quantise(q)).collect(),
            commanded: self.goal.to_vec(),
            tip: self.truth.then(|| self.arm.tip(self.state.link.theta)),
        }
    }
}

fn add(y: &State, k: &State, h: f64) -> State {
    let mut out = *y;
    for i in 0..2 {
        out.q[i] += h * k.q[i];
        out.link.theta[i] += h * k.link.theta[i];
        out.link.omega[i] += h * k.link.omega[i];
    }
    out
}

impl Rig for SimRig {
    fn describe(&self) -> String {
        "simulated flexible arm".into()
    }

    fn joints(&self) -> &[JointInfo] {
        &self.joints
    }

    fn sample_rate_hz(&self) -> f64 {
        self.imu_rate_hz
    }

    fn now(&self) -> f64 {
        self.steps as f64 * self.h
    }

    fn has_imu(&self) -> bool {
        self.has_imu
    }

    fn has_truth(&self) -> bool {
        self.truth
    }

    fn command(&mut self, goal: &[f64]) -> Result<(), RigError> {
        check_goal(&self.joints, goal)?;
        self.goal = [goal[0], goal[1]];
        Ok(())
    }

    fn advance(&mut self, until_s: f64, out: &mut Vec<Sample>) -> Result<(), RigError> {
        if self.pace == Pace::RealTime && self.epoch.is_none() {
            self.epoch = Some(Instant::now() - Duration::from_secs_f64(self.now()));
        }
        if let Some(fault) = &self.diverged {
            return Err(fault.clone().into());
        }
        if !until_s.is_finite() {
            return Err(SimFault::BadTime { until_s }.into());
        }
        let target = (until_s / self.h + 1e-9).floor() as u64;
        while self.steps < target {
            self.step();
            if let Some(why) = self.blown_up() {
                let fault = SimFault::BlewUp {
                    t_s: self.now(),
                    why,
                    rate_hz: 1.0 / self.h,
                };
                self.diverged = Some(fault.clone());
                return Err(fault.into());
            }
            if self.steps.is_multiple_of(self.substeps) {
                let s = self.sample();
                out.push(s);
            }
        }
        if let Some(epoch) = self.epoch {
            let due = epoch + Duration::from_secs_f64(self.now());
            if let Some(wait) = due.checked_duration_since(Instant::now()) {
                std::thread::sleep(wait);
            }
        }
        Ok(())
    }

    fn settle_at(
        &mut self,
        pose: &[f64],
        observer: &mut dyn FnMut(&[Sample]) -> bool,
    ) -> Result<(), RigError> {
        // The simulator starts there at rest: nothing to watch or stop.
        let _ = observer;
        check_goal(&self.joints, pose)?;
        self.rest_at([pose[0], pose[1]]);
        Ok(())
    }
}

#[cfg(test)]
mod tests;
