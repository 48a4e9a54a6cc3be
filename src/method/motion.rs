//! How a move travels: the paper's full-speed step, or as users command moves, with velocity
//! and acceleration limits (`--vmax`, `--amax`): a trapezoidal velocity profile, the joints
//! synchronised so that they arrive together, shaped the same way (the chain is applied to the
//! profile, as to the step).
//!
//! A shaped step is commanded as a ramp at the joints' full speed ([`Motion::of_move`]): a
//! servo asked for a goal step moves at its full speed, so it takes a step of size a in a / v
//! seconds, and a shaper's sub-steps (each a share of the travel) would each be smeared over a
//! different time and no longer cancel: the superposition shaping relies on breaks, most on
//! long moves (on the simulated arm a 74° sweep kept 14 % of its raw ringing under MZV, 4 %
//! with the ramp). A ramp at full speed costs no more than the raw step's own travel time, and
//! a chain of positive impulses summing to 1 never makes it faster, so the servos follow the
//! shaped goals linearly.
//!
//! A profile's own timing also filters: its velocity is a rectangle of the acceleration time
//! convolved with one of the acceleration plus cruise time, so an undamped mode at f is left
//! with |sinc(f·t_acc) · sinc(f·(t_acc + t_cruise))| of a step's vibration, which is zero
//! where f is a multiple of 1/t_acc or 1/(t_acc + t_cruise): a profile timed so places a zero
//! on that mode itself ([`Motion::vibration_ratio`]).

use crate::rig::JointInfo;
use crate::shaping::{Reference, Trapezoid};

/// The largest limits accepted, deg/s and deg/s²: beyond them a servo is at full speed anyway
/// (an XH540 turns at about 300 °/s unloaded).
pub(crate) const MAX_VMAX_DEG_S: f64 = 3600.0;
pub(crate) const MAX_AMAX_DEG_S2: f64 = 1.0e6;
/// The smallest limits accepted, deg/s and deg/s²: a tenth of a degree a second is slower than
/// a servo's own slowest profile (0.229 rpm, 1.37 °/s, on the X series) and still crosses a
/// joint's range within a move's longest time ([`crate::method::trajectory::MAX_DURATION_S`]).
/// Below them a profile's time overflows what a goal stream can hold.
pub(crate) const MIN_VMAX_DEG_S: f64 = 0.1;
pub(crate) const MIN_AMAX_DEG_S2: f64 = 0.1;

/// Velocity and acceleration limits of a move, per joint, rad/s and rad/s².
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Limits {
    pub vmax_rad_s: f64,
    pub amax_rad_s2: f64,
}

impl Limits {
    /// From degrees, checked: both finite and within the bounds; errors name the command
    /// line's flags.
    pub fn from_deg(vmax_deg_s: f64, amax_deg_s2: f64) -> Result<Self, String> {
        Self::from_deg_named(vmax_deg_s, amax_deg_s2, ["--vmax", "--amax"])
    }

    /// [`Limits::from_deg`], errors naming the two quantities as `names` say (a request's
    /// fields, say).
    pub fn from_deg_named(
        vmax_deg_s: f64,
        amax_deg_s2: f64,
        names: [&str; 2],
    ) -> Result<Self, String> {
        let [vname, aname] = names;
        for (name, v, min, max, unit) in [
            (vname, vmax_deg_s, MIN_VMAX_DEG_S, MAX_VMAX_DEG_S, "°/s"),
            (aname, amax_deg_s2, MIN_AMAX_DEG_S2, MAX_AMAX_DEG_S2, "°/s²"),
        ] {
            if !(v >= min && v <= max) {
                return Err(format!(
                    "{name} must be within {min}–{max} {unit}, got {}",
                    crate::shaping::show(v)
                ));
            }
        }
        Ok(Self {
            vmax_rad_s: vmax_deg_s.to_radians(),
            amax_rad_s2: amax_deg_s2.to_radians(),
        })
    }
}

/// The fraction of the way a move has gone, over time from its start.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Motion {
    /// All of it at once (the servos then travel at full speed).
    Step,
    /// A trapezoid from 0 to 1: the joint that travels furthest at the limits, the others
    /// scaled to arrive with it.
    Limited(Trapezoid),
    /// From 0 to 1 at a constant rate over `duration_s`: the slowest joint (travel over full
    /// speed) at its full speed, the others scaled to arrive with it.
    Ramp { duration_s: f64 },
}

impl Motion {
    /// How a move from `from` to `to` (rad) on `joints` travels: within `limits` when given;
    /// else a shaped step as a ramp at the joints' full speed (see the module's note), and a
    /// raw step as a step (the servos then take it at their full speed themselves).
    pub fn of_move(
        from: &[f64],
        to: &[f64],
        limits: Option<Limits>,
        shaped: bool,
        joints: &[JointInfo],
    ) -> Self {
        if limits.is_some() || !shaped {
            return Self::new(from, to, limits);
        }
        let duration_s = from
            .iter()
            .zip(to)
            .zip(joints)
            .filter(|(_, j)| j.speed_rad_s > 0.0)
            .map(|((a, b), j)| (b - a).abs() / j.speed_rad_s)
            .fold(0.0, f64::max);
        if duration_s > 0.0 {
            Motion::Ramp { duration_s }
        } else {
            Motion::Step
        }
    }

    /// The motion from `from` to `to` (rad) under `limits` (a step without).
    pub fn new(from: &[f64], to: &[f64], limits: Option<Limits>) -> Self {
        let travel = from
            .iter()
            .zip(to)
            .map(|(a, b)| (b - a).abs())
            .fold(0.0, f64::max);
        match limits {
            Some(l) if travel > 0.0 => Motion::Limited(Trapezoid {
                t0: 0.0,
                from: 0.0,
                to: 1.0,
                v_max: l.vmax_rad_s / travel,
                a_max: l.amax_rad_s2 / travel,
            }),
            _ => Motion::Step,
        }
    }

    /// The fraction of the way at `t` s from the start (1 from the start on for a step).
    pub(crate) fn fraction(&self, t: f64) -> f64 {
        match self {
            Motion::Step => 1.0,
            Motion::Limited(p) => p.value(t),
            Motion::Ramp { duration_s } => (t / duration_s).clamp(0.0, 1.0),
        }
    }

    /// How long the commanded profile lasts, s (0 for a step).
    pub fn duration_s(&self) -> f64 {
        match self {
            Motion::Step => 0.0,
            Motion::Limited(p) => p.duration(),
            Motion::Ramp { duration_s } => *duration_s,
        }
    }

    /// The share of a step's vibration an undamped mode at `freq_hz` is left with by the
    /// profile alone (1 for a step; 0 on one of the profile's own zeros).
    pub fn vibration_ratio(&self, freq_hz: f64) -> f64 {
        match self {
            Motion::Step => 1.0,
            Motion::Limited(p) => {
                let (t_acc, t_cruise, _) = p.phases();
                sinc(freq_hz * t_acc) * sinc(freq_hz * (t_acc + t_cruise))
            }
            Motion::Ramp { duration_s } => sinc(freq_hz * duration_s),
        }
    }
}

/// |sin(πx) / (πx)|.
fn sinc(x: f64) -> f64 {
    let px = std::f64::consts::PI * x;
    if px.abs() < 1e-9 {
        1.0
    } else {
        (px.sin() / px).abs()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_joints_arrive_together_within_the_limits() {
        let l = Limits::from_deg(90.0, 360.0).unwrap();
        let (from, to) = ([0.0, 0.0], [90f64.to_radians(), 30f64.to_radians()]);
        let m = Motion::new(&from, &to, Some(l));
        // 90° at 90 °/s and 360 °/s²: 0.25 s up, 0.75 s cruise, 0.25 s down.
        assert!((m.duration_s() - 1.25).abs() < 1e-12, "{}", m.duration_s());
        assert_eq!(m.fraction(0.0), 0.0);
        assert!((m.fraction(1.25) - 1.0).abs() < 1e-12);
        let dt = 1e-3;
        let fastest = (0..1250)
            .map(|k| (m.fraction((k + 1) as f64 * dt) - m.fraction(k as f64 * dt)) / dt)
            .fold(0.0, f64::max);
        // The long joint at its limit, the short one at a third of it.
        assert!((fastest * 90.0 - 90.0).abs() < 0.5, "{}", fastest * 90.0);
    }

    #[test]
    fn a_profile_timed_on_a_mode_leaves_it_still() {
        let l = Limits::from_deg(90.0, 360.0).unwrap();
        let m = Motion::new(&[0.0], &[90f64.to_radians()], Some(l));
        // t_acc = 0.25 s: zeros at 4, 8 Hz; t_acc + t_cruise = 1 s: zeros at 1, 2, 3 Hz.
        for f in [1.0, 2.0, 4.0, 8.0] {
            assert!(
                m.vibration_ratio(f) < 1e-12,
                "{f} Hz: {}",
                m.vibration_ratio(f)
            );
        }
        assert!(m.vibration_ratio(1.5) > 0.01);
        assert_eq!(Motion::Step.vibration_ratio(1.0), 1.0);
    }

    fn joints(speeds_deg_s: [f64; 2]) -> Vec<JointInfo> {
        speeds_deg_s
            .iter()
            .map(|v| JointInfo {
                name: "j".into(),
                min_rad: -1.0,
                max_rad: 2.0,
                home_rad: 0.0,
                speed_rad_s: v.to_radians(),
            })
            .collect()
    }

    #[test]
    fn a_shaped_step_is_a_ramp_at_the_slowest_joints_full_speed() {
        let j = joints([100.0, 200.0]);
        let (from, to) = ([0.0, 0.0], [50f64.to_radians(), 80f64.to_radians()]);
        // Joint 1 needs 0.5 s at 100 °/s, joint 2 0.4 s at 200 °/s: both take 0.5 s.
        let ramp = Motion::of_move(&from, &to, None, true, &j);
        assert!((ramp.duration_s() - 0.5).abs() < 1e-12, "{ramp:?}");
        assert!((ramp.fraction(0.25) - 0.5).abs() < 1e-12);
        assert_eq!(ramp.fraction(0.6), 1.0);
        // Its own zeros: multiples of 1 / 0.5 s.
        assert!(ramp.vibration_ratio(2.0) < 1e-12);
        // A raw step stays a step (the servos take it at full speed themselves), limits win,
        // and a move that goes nowhere is a step.
        assert_eq!(Motion::of_move(&from, &to, None, false, &j), Motion::Step);
        let l = Limits::from_deg(10.0, 100.0).unwrap();
        assert!(matches!(
            Motion::of_move(&from, &to, Some(l), true, &j),
            Motion::Limited(_)
        ));
        assert_eq!(Motion::of_move(&from, &from, None, true, &j), Motion::Step);
    }

    #[test]
    fn limits_out_of_bounds_are_refused() {
        for (v, a) in [
            (0.0, 10.0),
            (10.0, -1.0),
            (f64::NAN, 1.0),
            (1e9, 1.0),
            (1e-300, 1e-300),
            (1e-5, 1e-5),
            (0.099, 10.0),
            (10.0, 0.099),
        ] {
            assert!(Limits::from_deg(v, a).is_err(), "{v} {a}");
        }
        assert!(Limits::from_deg(0.1, 0.1).is_ok());
        let e = Limits::from_deg_named(1e-300, 1.0, ["vmax_dps", "amax_dps2"]).unwrap_err();
        assert!(e.starts_with("vmax_dps must be within 0.1"), "{e}");
    }
}
