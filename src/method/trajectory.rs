//! A timed joint trajectory (as a ROS `JointTrajectory` carries one: positions, optionally
//! velocities, at times from its start), checked against the joints, sampled at the control
//! rate and shaped along its path: each tick's chain is the one the map gives at the pose the
//! reference holds then, so the delays follow the modes as the arm moves (a time-varying
//! shaper, [`StreamingShaper::retune`]), and they are the end pose's once it arrives.
#![allow(
    clippy::indexing_slicing,
    reason = "per joint and point: lengths checked in Trajectory::new"
)]

use thiserror::Error;

use crate::method::moves::Stream;
use crate::rig::{JointInfo, RigError, check_goal};
use crate::shaping::{Shaper, StreamingShaper};

/// Longest trajectory taken, s: its goals are computed (and checked) before the first is sent.
pub const MAX_DURATION_S: f64 = 600.0;
/// Most points taken.
pub const MAX_POINTS: usize = 100_000;
/// The chain is designed again once the reference has moved this far from where it last was,
/// rad (half a degree: the map's modes change by far less than its uncertainty over it).
const RETUNE_RAD: f64 = 0.5 * std::f64::consts::PI / 180.0;
/// A first point at t = 0 must be this close to the goal the arm holds, rad.
const START_TOLERANCE_RAD: f64 = 0.5 * std::f64::consts::PI / 180.0;
/// Slack on the joints' speed: a trajectory planned exactly at it passes.
const SPEED_SLACK: f64 = 1e-6;

/// The chain at a pose (rad), or why there is none.
pub type ChainAt<'a> = dyn FnMut(&[f64]) -> Result<Shaper, String> + 'a;

/// One point: where the joints are to be (rad), and how fast (rad/s, where given), `t_s`
/// after the trajectory's start.
#[derive(Debug, Clone, PartialEq)]
pub struct Point {
    pub t_s: f64,
    pub pos: Vec<f64>,
    pub vel: Option<Vec<f64>>,
}

#[derive(Debug, Clone, Error, PartialEq)]
pub enum TrajectoryError {
    #[error("a trajectory needs at least one point")]
    Empty,
    #[error("{got} points: at most {MAX_POINTS}")]
    TooMany { got: usize },
    #[error("point {index}: t_s {t_s} is not after the point before it")]
    NotIncreasing { index: usize, t_s: f64 },
    #[error("point {index}: t_s {t_s} is not a time from the start (finite, at least 0)")]
    BadTime { index: usize, t_s: f64 },
    #[error("it lasts {duration_s:.1} s: at most {MAX_DURATION_S} s")]
    TooLong { duration_s: f64 },
    /// Its goal stream would be longer than a stream holds (a long one at a high rate).
    #[error("{0}")]
    Stream(String),
    #[error("point {index}: {source}")]
    Goal { index: usize, source: RigError },
    #[error("point {index}: {what} has {got} joints, the arm {expected}")]
    JointCount {
        index: usize,
        what: &'static str,
        got: usize,
        expected: usize,
    },
    #[error("point {index}: a velocity is not a number")]
    BadVelocity { index: usize },
    #[error(
        "point 0 at t_s 0 is at {at_deg:?}°, but the arm holds {hold_deg:?}°: a trajectory \
         starts where the arm is (leave t_s 0 out to start from there)"
    )]
    StartsElsewhere {
        at_deg: Vec<f64>,
        hold_deg: Vec<f64>,
    },
    #[error(
        "joint {joint} would move at {speed_dps:.1} °/s near t = {t_s:.2} s, over its \
         {limit_dps:.1} °/s (ask for \"scale_time\": true to slow the whole trajectory down)"
    )]
    TooFast {
        joint: usize,
        speed_dps: f64,
        limit_dps: f64,
        t_s: f64,
    },
    #[error("its path leaves the limits near t = {t_s:.2} s: {source}")]
    PathOutside { t_s: f64, source: RigError },
    #[error("shaping it near t = {t_s:.2} s: {why}")]
    Shaping { t_s: f64, why: String },
}

/// A trajectory from the goal the arm holds (its implicit point at t = 0), through its points.
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    /// The start (t = 0, at rest) and the points, in time order.
    points: Vec<Point>,
}

impl Trajectory {
    /// Checks `points` against the joints and starts them from `hold` (rad): a first point
    /// at t = 0 must be where the arm holds; otherwise the arm starts from there at rest. With
    /// velocities at every point the path between them is a cubic (Hermite) one, else linear.
    pub fn new(
        hold: &[f64],
        points: Vec<Point>,
        joints: &[JointInfo],
    ) -> Result<Self, TrajectoryError> {
        if points.is_empty() {
            return Err(TrajectoryError::Empty);
        }
        if points.len() > MAX_POINTS {
            return Err(TrajectoryError::TooMany { got: points.len() });
        }
        let n = joints.len();
        let mut last_t = None;
        for (index, p) in points.iter().enumerate() {
            if !(p.t_s.is_finite() && p.t_s >= 0.0) {
                return Err(TrajectoryError::BadTime { index, t_s: p.t_s });
            }
            if last_t.is_some_and(|t| p.t_s <= t) {
                return Err(TrajectoryError::NotIncreasing { index, t_s: p.t_s });
            }
            last_t = Some(p.t_s);
            if p.pos.len() != n {
                return Err(TrajectoryError::JointCount {
                    index,
                    what: "pos_deg",
                    got: p.pos.len(),
                    expected: n,
                });
            }
            check_goal(joints, &p.pos).map_err(|source| TrajectoryError::Goal { index, source })?;
            if let Some(v) = &p.vel {
                if v.len() != n {
                    return Err(TrajectoryError::JointCount {
                        index,
                        what: "vel_dps",
                        got: v.len(),
                        expected: n,
                    });
                }
                if v.iter().any(|x| !x.is_finite()) {
                    return Err(TrajectoryError::BadVelocity { index });
                }
            }
        }
        let duration_s = last_t.unwrap_or(0.0);
        if duration_s > MAX_DURATION_S {
            return Err(TrajectoryError::TooLong { duration_s });
        }
        let mut all = Vec::with_capacity(points.len() + 1);
        let first = &points[0];
        if first.t_s == 0.0 {
            let off = first
                .pos
                .iter()
                .zip(hold)
                .any(|(a, b)| (a - b).abs() > START_TOLERANCE_RAD);
            if off {
                let deg = |v: &[f64]| {
                    v.iter()
                        .map(|x| (x.to_degrees() * 100.0).round() / 100.0)
                        .collect()
                };
                return Err(TrajectoryError::StartsElsewhere {
                    at_deg: deg(&first.pos),
                    hold_deg: deg(hold),
                });
            }
        } else {
            all.push(Point {
                t_s: 0.0,
                pos: hold.to_vec(),
                vel: first.vel.as_ref().map(|_| vec![0.0; n]),
            });
        }
        all.extend(points);
        // Cubic only where every point gives its velocities.
        if all.iter().any(|p| p.vel.is_none()) {
            for p in &mut all {
                p.vel = None;
            }
        }
        Ok(Self { points: all })
    }

    pub fn duration_s(&self) -> f64 {
        self.points.last().map_or(0.0, |p| p.t_s)
    }

    /// The last point's pose, rad.
    pub fn end(&self) -> &[f64] {
        self.points.last().map_or(&[], |p| &p.pos)
    }

    /// The points (the start included), for reports.
    pub fn points(&self) -> &[Point] {
        &self.points
    }

    /// The reference pose at `t` (rad): held at the start before 0 and at the end after it.
    pub fn at(&self, t: f64) -> Vec<f64> {
        let i = self.points.partition_point(|p| p.t_s <= t);
        if i == 0 {
            return self.points[0].pos.clone();
        }
        if i >= self.points.len() {
            return self.end().to_vec();
        }
        let (a, b) = (&self.points[i - 1], &self.points[i]);
        let h = b.t_s - a.t_s;
        let s = (t - a.t_s) / h;
        match (&a.vel, &b.vel) {
            (Some(va), Some(vb)) => {
                let (s2, s3) = (s * s, s * s * s);
                let (h00, h10, h01, h11) = (
                    2.0 * s3 - 3.0 * s2 + 1.0,
                    s3 - 2.0 * s2 + s,
                    -2.0 * s3 + 3.0 * s2,
                    s3 - s2,
                );
                (0..a.pos.len())
                    .map(|j| h00 * a.pos[j] + h10 * h * va[j] + h01 * b.pos[j] + h11 * h * vb[j])
                    .collect()
            }
            _ => a
                .pos
                .iter()
                .zip(&b.pos)
                .map(|(x, y)| x + s * (y - x))
                .collect(),
        }
    }

    /// The reference sampled every `dt` from 0 to its end (both included), made as it is
    /// read: [`crate::method::moves::stream_ticks`] bounds its length.
    fn sampled(&self, dt: f64) -> impl Iterator<Item = Vec<f64>> + '_ {
        let ticks = crate::method::moves::stream_ticks(self.duration_s(), dt).unwrap_or(0);
        (0..=ticks).map(move |k| self.at(k as f64 * dt))
    }

    /// How far over the joints' speed the trajectory goes, sampled at `dt`: the factor its
    /// times must be stretched by to keep within it (≤ 1: it does already).
    pub fn speed_ratio(&self, joints: &[JointInfo], dt: f64) -> f64 {
        self.fastest(joints, dt).map_or(0.0, |f| f.ratio)
    }

    fn fastest(&self, joints: &[JointInfo], dt: f64) -> Option<Fastest> {
        let mut samples = self.sampled(dt);
        let mut before = samples.next()?;
        let mut fastest: Option<Fastest> = None;
        for (k, pose) in samples.enumerate() {
            let pair = [std::mem::replace(&mut before, pose), before.clone()];
            for (j, joint) in joints.iter().enumerate() {
                let speed = (pair[1][j] - pair[0][j]).abs() / dt;
                let ratio = speed / joint.speed_rad_s;
                if fastest.as_ref().is_none_or(|f| ratio > f.ratio) {
                    fastest = Some(Fastest {
                        ratio,
                        joint: j,
                        speed_rad_s: speed,
                        t_s: k as f64 * dt,
                    });
                }
            }
        }
        fastest
    }

    /// Refuses a trajectory faster than the joints, sampled at `dt`.
    pub fn check_speed(&self, joints: &[JointInfo], dt: f64) -> Result<(), TrajectoryError> {
        match self.fastest(joints, dt) {
            Some(f) if f.ratio > 1.0 + SPEED_SLACK => Err(TrajectoryError::TooFast {
                joint: f.joint + 1,
                speed_dps: f.speed_rad_s.to_degrees(),
                limit_dps: joints[f.joint].speed_rad_s.to_degrees(),
                t_s: f.t_s,
            }),
            _ => Ok(()),
        }
    }

    /// The same path with every time (and so every speed) stretched by `factor`; refused when
    /// that makes it longer than [`MAX_DURATION_S`].
    pub fn scaled(&self, factor: f64) -> Result<Self, TrajectoryError> {
        let duration_s = self.duration_s() * factor;
        // NaN (a NaN factor) is refused too.
        if !(0.0..=MAX_DURATION_S).contains(&duration_s) {
            return Err(TrajectoryError::TooLong { duration_s });
        }
        Ok(Self {
            points: self
                .points
                .iter()
                .map(|p| Point {
                    t_s: p.t_s * factor,
                    pos: p.pos.clone(),
                    vel: p
                        .vel
                        .as_ref()
                        .map(|v| v.iter().map(|x| x / factor).collect()),
                })
                .collect(),
        })
    }

    /// The goals to stream every `dt`, shaped along the path: `chain_at` gives the chain at a
    /// pose (rad; `None` for a raw trajectory), designed again as the reference moves. Every
    /// goal, the spline's overshoot included, is checked against the joints here, before any
    /// is sent.
    pub fn stream(
        &self,
        dt: f64,
        window_s: f64,
        joints: &[JointInfo],
        mut chain_at: Option<&mut ChainAt<'_>>,
    ) -> Result<Stream, TrajectoryError> {
        let ticks = crate::method::moves::stream_ticks(self.duration_s(), dt)
            .map_err(|e| TrajectoryError::Stream(e.to_string()))?;
        let start = &self.points[0].pos;
        let shaping = |t_s: f64| move |why: String| TrajectoryError::Shaping { t_s, why };
        let mut chain = match chain_at.as_mut() {
            Some(f) => f(start).map_err(shaping(0.0))?,
            None => Shaper::identity(),
        };
        let bad = |t_s: f64| {
            move |e: crate::shaping::ShaperError| TrajectoryError::Shaping {
                t_s,
                why: e.to_string(),
            }
        };
        let mut filters: Vec<StreamingShaper> = start
            .iter()
            .map(|&x| {
                let mut f = StreamingShaper::new(&chain, dt).map_err(bad(0.0))?;
                f.reset(x);
                Ok(f)
            })
            .collect::<Result<_, TrajectoryError>>()?;
        let mut tuned_at = start.clone();
        let mut goals = Vec::with_capacity(ticks + filters[0].latency_samples() + 2);
        let mut push = |pose: &[f64], filters: &mut Vec<StreamingShaper>, t_s: f64| {
            let goal: Vec<f64> = filters
                .iter_mut()
                .zip(pose)
                .map(|(f, &x)| f.push(x))
                .collect();
            check_goal(joints, &goal)
                .map_err(|source| TrajectoryError::PathOutside { t_s, source })?;
            goals.push(goal);
            Ok::<(), TrajectoryError>(())
        };
        for (k, pose) in self.sampled(dt).enumerate() {
            let pose = &pose;
            let t_s = k as f64 * dt;
            check_goal(joints, pose)
                .map_err(|source| TrajectoryError::PathOutside { t_s, source })?;
            let moved = pose
                .iter()
                .zip(&tuned_at)
                .any(|(a, b)| (a - b).abs() > RETUNE_RAD);
            if let Some(f) = chain_at.as_mut().filter(|_| moved) {
                chain = f(pose).map_err(shaping(t_s))?;
                for filter in &mut filters {
                    filter.retune(&chain, dt).map_err(bad(t_s))?;
                }
                tuned_at = pose.clone();
            }
            push(pose, &mut filters, t_s)?;
        }
        // The end pose's own chain, then until every impulse has arrived.
        let end = self.end().to_vec();
        if let Some(f) = chain_at.as_mut() {
            chain = f(&end).map_err(shaping(self.duration_s()))?;
            for filter in &mut filters {
                filter.retune(&chain, dt).map_err(bad(self.duration_s()))?;
            }
        }
        let tail = filters[0].latency_samples() + 1;
        for _ in 0..tail {
            push(&end, &mut filters, self.duration_s())?;
        }
        Ok(Stream {
            from: start.clone(),
            to: end,
            goals,
            dt,
            shaper: chain_at.is_some().then_some(chain),
            window_s,
            kind: None,
        })
    }
}

struct Fastest {
    ratio: f64,
    joint: usize,
    speed_rad_s: f64,
    t_s: f64,
}

#[cfg(test)]
mod tests {
    use super::*;

    fn joints() -> Vec<JointInfo> {
        (0..2)
            .map(|i| JointInfo {
                name: format!("j{i}"),
                min_rad: (-10.0f64).to_radians(),
                max_rad: 100.0f64.to_radians(),
                home_rad: 0.0,
                speed_rad_s: 60.0f64.to_radians(),
            })
            .collect()
    }

    fn point(t_s: f64, deg: [f64; 2]) -> Point {
        Point {
            t_s,
            pos: deg.iter().map(|d| d.to_radians()).collect(),
            vel: None,
        }
    }

    #[test]
    fn a_linear_trajectory_passes_its_points_at_their_times_and_starts_where_the_arm_holds() {
        let t = Trajectory::new(
            &[0.0, 0.0],
            vec![point(1.0, [30.0, 0.0]), point(2.0, [30.0, 30.0])],
            &joints(),
        )
        .unwrap();
        assert_eq!(t.points().len(), 3);
        let deg = |v: Vec<f64>| v.iter().map(|x| x.to_degrees()).collect::<Vec<_>>();
        assert!((deg(t.at(0.5))[0] - 15.0).abs() < 1e-9);
        assert!((deg(t.at(1.0))[0] - 30.0).abs() < 1e-9);
        assert!((deg(t.at(1.5))[1] - 15.0).abs() < 1e-9);
        assert!((deg(t.at(9.0))[1] - 30.0).abs() < 1e-9);
        assert!(t.check_speed(&joints(), 0.005).is_ok(), "30 °/s under 60");
    }

    #[test]
    fn what_a_trajectory_refuses_names_the_point_and_why() {
        let j = joints();
        let hold = [0.0, 0.0];
        let err = |pts: Vec<Point>| Trajectory::new(&hold, pts, &j).unwrap_err();
        assert_eq!(err(vec![]), TrajectoryError::Empty);
        assert!(matches!(
            err(vec![point(1.0, [1.0, 1.0]), point(1.0, [2.0, 2.0])]),
            TrajectoryError::NotIncreasing { index: 1, .. }
        ));
        assert!(matches!(
            err(vec![point(1.0, [200.0, 1.0])]),
            TrajectoryError::Goal { index: 0, .. }
        ));
        assert!(matches!(
            err(vec![point(0.0, [20.0, 0.0])]),
            TrajectoryError::StartsElsewhere { .. }
        ));
        assert!(matches!(
            err(vec![point(f64::NAN, [1.0, 0.0])]),
            TrajectoryError::BadTime { index: 0, .. }
        ));
        let fast = Trajectory::new(&hold, vec![point(0.5, [90.0, 0.0])], &j).unwrap();
        let e = fast.check_speed(&j, 0.005).unwrap_err();
        assert!(
            matches!(e, TrajectoryError::TooFast { joint: 1, speed_dps, .. } if (speed_dps - 180.0).abs() < 1e-6),
            "{e}"
        );
        let ratio = fast.speed_ratio(&j, 0.005);
        assert!((ratio - 3.0).abs() < 1e-6);
        assert!(fast.scaled(ratio).unwrap().check_speed(&j, 0.005).is_ok());
        // Stretched past the longest trajectory: refused, not streamed for hours.
        assert!(matches!(
            fast.scaled(1e4),
            Err(TrajectoryError::TooLong { duration_s }) if duration_s == 5000.0
        ));
    }

    #[test]
    fn no_goal_stream_outgrows_its_bound() {
        let j = joints();
        let hold = [0.0, 0.0];
        // 600 s at 10 kHz would be 6 M goals: refused before any is made.
        let long = Trajectory::new(&hold, vec![point(600.0, [10.0, 0.0])], &j).unwrap();
        let e = long.stream(1e-4, 0.0, &j, None).unwrap_err();
        assert!(matches!(e, TrajectoryError::Stream(_)), "{e}");
        assert!(long.stream(1.0 / 200.0, 0.0, &j, None).is_ok());
        // The slowest limits a move takes: 0.1 °/s over 90° is 900 s, refused; over 10°, 100 s.
        let slow = crate::method::motion::Limits::from_deg(0.1, 0.1).unwrap();
        let spec = |to_deg: f64| crate::method::moves::MoveSpec {
            from: vec![0.0, 0.0],
            to: vec![to_deg.to_radians(), 0.0],
            shaper: None,
            window_s: 0.0,
            control_rate_hz: 200.0,
            limits: Some(slow),
        };
        let e = Stream::of_move(&spec(90.0), &j).unwrap_err();
        assert!(e.to_string().contains("at most 600 s"), "{e}");
        let s = Stream::of_move(&spec(10.0), &j).unwrap();
        assert!(
            s.duration_s() > 100.0 && s.duration_s() < 102.0,
            "{}",
            s.duration_s()
        );
        let steps = s.goals.windows(2).map(|w| (w[1][0] - w[0][0]).abs());
        let fastest = steps.fold(0.0, f64::max) * 200.0;
        assert!(
            fastest.to_degrees() <= 0.1 + 1e-9,
            "{}",
            fastest.to_degrees()
        );
    }

    #[test]
    fn a_shaped_trajectory_ends_exactly_at_its_last_point_and_its_goals_stay_in_the_limits() {
        let j = joints();
        let t = Trajectory::new(
            &[0.0, 0.0],
            vec![
                point(1.0, [30.0, 0.0]),
                point(2.0, [30.0, 30.0]),
                point(3.0, [0.0, 60.0]),
            ],
            &j,
        )
        .unwrap();
        let mut designs = 0;
        let mut chain = |pose: &[f64]| {
            designs += 1;
            // A mode that rises with joint 2, as the arm's does.
            crate::shaping::design::zvd(1.5 + pose[1], 0.02).map_err(|e| e.to_string())
        };
        let dt = 0.005;
        let s = t.stream(dt, 1.0, &j, Some(&mut chain)).unwrap();
        assert!(
            designs > 10,
            "the chain follows the path ({designs} designs)"
        );
        let last = s.goals.last().unwrap();
        for (g, e) in last.iter().zip(t.end()) {
            assert!((g - e).abs() < 1e-12, "ends at the target");
        }
        for g in &s.goals {
            check_goal(&j, g).unwrap();
        }
        // Raw, the goals are the reference itself.
        let raw = t.stream(dt, 1.0, &j, None).unwrap();
        assert!((raw.goals[200][0] - t.at(1.0)[0]).abs() < 1e-12);
    }
}
