//! A move as a value. Every front end (`quell move`'s flags, the service's JSON, the jog pane)
//! builds a [`MoveRequest`]; [`plan`] turns it into the move to make from the pose held, and is
//! with [`policy`] and [`chain`] the only place a move's policy and chain are assembled; the
//! [`crate::method::rig_loop::RigLoop`] makes it and gives back what was asked beside what was
//! measured. A new capability of every move is written here once.

use thiserror::Error;

use crate::map::FrequencyMap;
use crate::method::motion::{Limits, Motion};
use crate::method::moves::{MoveError, MoveSpec, Stream, stream_ticks};
use crate::profile::Profile;
use crate::rig::{JointInfo, check_goal};
use crate::schedule::{
    Policy, Schedule, ScheduleError, Scheduled, ShaperType, chain_of_dampings, chain_probed,
};
use crate::shaping::design::EI_DEFAULT_TOLERANCE;
use crate::shaping::{Damping, Shaper, ShaperKind};

/// How a move is shaped.
#[derive(Debug, Clone, PartialEq)]
pub enum Shaping {
    /// A raw step.
    Raw,
    /// The chain the frequency map gives for the move (the paper's method).
    Map {
        kind: ShaperType,
        /// Where along the move the map is read; `None`: the profile's.
        schedule: Option<Schedule>,
        /// Let the map extrapolate however far the target lies outside its grid.
        outside_map: bool,
    },
    /// One shaper of `kind` per given mode (frequency, damping), chained: no map.
    Modes {
        kind: ShaperKind,
        modes: Vec<(f64, Damping)>,
    },
}

/// What a front end asks of one move.
#[derive(Debug, Clone, PartialEq)]
pub struct MoveRequest {
    /// The target, one angle a joint, degrees.
    pub to_deg: Vec<f64>,
    pub shaping: Shaping,
    /// A trapezoidal profile at these limits instead of a step.
    pub limits: Option<Limits>,
    /// The residual window measured after the command, s (0: not measured).
    pub window_s: f64,
    /// Shape with what the map learned and a probe, so that the move can teach it.
    pub learn: bool,
}

/// Where a move starts, in radians (what the servos hold) and in degrees (where the map is
/// read): each front end has one of them as its own and the other from it, so both travel.
#[derive(Debug, Clone, PartialEq)]
pub struct StartPose {
    pub rad: Vec<f64>,
    pub deg: Vec<f64>,
}

impl StartPose {
    /// A pose the user gave in degrees.
    pub fn from_deg(deg: &[f64]) -> Self {
        Self {
            rad: deg.iter().map(|d| d.to_radians()).collect(),
            deg: deg.to_vec(),
        }
    }

    /// A pose held in radians, in degrees to a micro-degree (60° → rad → deg is 59.99…).
    pub fn from_rad(rad: &[f64]) -> Self {
        Self {
            rad: rad.to_vec(),
            deg: rad
                .iter()
                .map(|r| (r.to_degrees() * 1e6).round() / 1e6)
                .collect(),
        }
    }
}

/// Why a move cannot be planned: nothing has moved.
#[derive(Debug, Error, PartialEq)]
pub enum PlanError {
    /// The start, the target, the window, the rate or the command's length.
    #[error(transparent)]
    Move(#[from] MoveError),
    #[error("shaping from the map needs a map")]
    NoMap,
    /// The map gives no chain for the move (outside it, no mode, a design out of bounds).
    #[error("{0}")]
    Map(ScheduleError),
    /// The given modes make no chain.
    #[error("{0}")]
    Modes(ScheduleError),
}

/// A move ready to make: what was asked, and what it was made into.
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    pub request: MoveRequest,
    /// The shaper type asked for (`None`: raw), carried to the outcome, the recording and the
    /// history as it was when the move was planned.
    pub kind: Option<ShaperType>,
    /// The move for the rig: start, target, chain, window, rate, limits.
    pub spec: MoveSpec,
    /// The policy the map was read by and the chain it gave (`None` without a map).
    pub scheduled: Option<(Scheduled, Policy)>,
    /// How the command travels.
    pub motion: Motion,
}

/// The policy a move's chain is read from the map by: the profile's `[shaping]`, with the type
/// and schedule asked, and no margin when the map may extrapolate.
pub fn policy(
    profile: &Profile,
    kind: ShaperType,
    schedule: Option<Schedule>,
    outside_map: bool,
) -> Policy {
    let mut policy = Policy::from_profile(&profile.shaping)
        .with_kind(Some(kind))
        .with_schedule(schedule);
    if outside_map {
        policy.margin_deg = None;
    }
    policy
}

/// The chain the map gives for a move from `from_deg` to `to_deg`; with `learn`, shaped by
/// what the map learned and this move's probe ([`crate::map::learned`]), so that it teaches.
pub fn chain(
    map: &FrequencyMap,
    from_deg: &[f64],
    to_deg: &[f64],
    policy: &Policy,
    learn: bool,
) -> Result<Scheduled, ScheduleError> {
    let probe: Vec<f64> = if learn {
        (0..map.meta.modes).map(|k| map.learned.probe(k)).collect()
    } else {
        Vec::new()
    };
    chain_probed(map, from_deg, to_deg, policy, &probe)
}

/// The move `request` asks for from `from`, every quantity checked before anything moves:
/// the start and target against `joints`, the chain, the window, the rate and how long the
/// command streams (its goals are made by [`Plan::stream`]).
pub fn plan(
    profile: &Profile,
    joints: &[JointInfo],
    map: Option<&FrequencyMap>,
    from: &StartPose,
    request: &MoveRequest,
) -> Result<Plan, PlanError> {
    check_goal(joints, &from.rad).map_err(MoveError::BadStart)?;
    let to: Vec<f64> = request.to_deg.iter().map(|d| d.to_radians()).collect();
    check_goal(joints, &to).map_err(MoveError::BadTarget)?;
    let (kind, scheduled, shaper): (_, _, Option<Shaper>) = match &request.shaping {
        Shaping::Raw => (None, None, None),
        Shaping::Map {
            kind,
            schedule,
            outside_map,
        } => {
            let map = map.ok_or(PlanError::NoMap)?;
            let policy = policy(profile, *kind, *schedule, *outside_map);
            let scheduled = chain(map, &from.deg, &request.to_deg, &policy, request.learn)
                .map_err(PlanError::Map)?;
            let shaper = scheduled.shaper.clone();
            (Some(*kind), Some((scheduled, policy)), Some(shaper))
        }
        Shaping::Modes { kind, modes } => {
            let shaper =
                chain_of_dampings(*kind, modes, EI_DEFAULT_TOLERANCE).map_err(PlanError::Modes)?;
            (Some((*kind).into()), None, Some(shaper))
        }
    };
    let spec = MoveSpec {
        from: from.rad.clone(),
        to,
        shaper,
        window_s: request.window_s,
        control_rate_hz: profile.control.rate_hz,
        limits: request.limits,
    };
    spec.check()?;
    let shaped = spec.shaper.as_ref().is_some_and(|s| s.impulses().len() > 1);
    let motion = Motion::of_move(&spec.from, &spec.to, spec.limits, shaped, joints);
    stream_ticks(motion.duration_s(), 1.0 / spec.control_rate_hz)?;
    Ok(Plan {
        request: request.clone(),
        kind,
        spec,
        scheduled,
        motion,
    })
}

impl Plan {
    /// The goals of the command, one a control tick; the rig loop checks each against the
    /// joints before the first is sent.
    pub fn stream(&self, joints: &[JointInfo]) -> Result<Stream, MoveError> {
        Ok(Stream::of_move(&self.spec, joints)?.typed(self.kind))
    }

    /// Whether every goal of the command lies within `joints`' limits (made and dropped: for a
    /// move checked before its turn whose chain may overshoot, see [`Plan::stays_between`]).
    pub fn check_goals(&self, joints: &[JointInfo]) -> Result<(), MoveError> {
        self.stream(joints)?.check(joints)
    }

    /// The same move from another start (the pose the rig holds, where the plan was made
    /// from what the user saw): the chain stays the one planned.
    pub fn starting_at(mut self, from_rad: &[f64]) -> Self {
        self.spec.from = from_rad.to_vec();
        self
    }

    /// The schedule the map was read by, when it was.
    pub fn schedule(&self) -> Option<Schedule> {
        self.scheduled.as_ref().map(|(_, p)| p.schedule)
    }

    /// Whether the chain's every impulse is positive: the goals then stay between the start
    /// and the target, both checked, so a plan's goals need not be made to be checked.
    pub fn stays_between(&self) -> bool {
        self.spec
            .shaper
            .as_ref()
            .is_none_or(|s| s.impulses().iter().all(|i| i.a >= 0.0))
    }
}

/// A raw step from home to `to_deg` on `profile`'s arm, for tests.
#[cfg(test)]
pub(crate) fn raw_to(profile: &Profile, to_deg: &[f64]) -> Plan {
    let request = MoveRequest {
        to_deg: to_deg.to_vec(),
        shaping: Shaping::Raw,
        limits: None,
        window_s: profile.analysis.window_s,
        learn: false,
    };
    let joints = JointInfo::of_profile(profile);
    let home = StartPose::from_deg(&profile.home_deg());
    #[allow(clippy::expect_used, reason = "tests")]
    plan(profile, &joints, None, &home, &request).expect("a raw step inside the limits")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sim() -> Profile {
        Profile::resolve(None).expect("the built-in profile")
    }

    fn survey_map(profile: &Profile) -> FrequencyMap {
        let plan = crate::method::survey::SurveyPlan::from_profile(profile, None);
        let mut rig = crate::rig::sim::SimRig::new(profile, crate::rig::Pace::AsFastAsPossible)
            .expect("the simulated arm");
        crate::method::survey::run(&mut rig, &plan, |_| {})
            .expect("a survey")
            .map
    }

    #[test]
    fn a_raw_request_plans_a_step_and_a_shaped_one_the_maps_chain() {
        let profile = sim();
        let joints = JointInfo::of_profile(&profile);
        let map = survey_map(&profile);
        let from = StartPose::from_deg(&[0.0, 0.0]);
        let mut request = MoveRequest {
            to_deg: vec![45.0, 45.0],
            shaping: Shaping::Raw,
            limits: None,
            window_s: 4.0,
            learn: false,
        };
        let raw = plan(&profile, &joints, Some(&map), &from, &request).expect("a raw plan");
        assert_eq!(raw.kind, None);
        assert!(raw.spec.shaper.is_none());
        request.shaping = Shaping::Map {
            kind: ShaperKind::Zvd.into(),
            schedule: Some(Schedule::EndPose),
            outside_map: false,
        };
        let shaped = plan(&profile, &joints, Some(&map), &from, &request).expect("a shaped plan");
        assert_eq!(shaped.kind, Some(ShaperKind::Zvd.into()));
        let policy = policy(
            &profile,
            ShaperKind::Zvd.into(),
            Some(Schedule::EndPose),
            false,
        );
        let expected = chain(&map, &[0.0, 0.0], &[45.0, 45.0], &policy, false).expect("a chain");
        assert_eq!(shaped.spec.shaper.as_ref(), Some(&expected.shaper));
        assert_eq!(shaped.schedule(), Some(Schedule::EndPose));
        assert_eq!(
            plan(&profile, &joints, None, &from, &request),
            Err(PlanError::NoMap)
        );
    }

    #[test]
    fn a_target_outside_the_limits_is_refused_before_anything_is_made() {
        let profile = sim();
        let joints = JointInfo::of_profile(&profile);
        let request = MoveRequest {
            to_deg: vec![400.0, 0.0],
            shaping: Shaping::Raw,
            limits: None,
            window_s: 4.0,
            learn: false,
        };
        let refused = plan(
            &profile,
            &joints,
            None,
            &StartPose::from_deg(&[0.0, 0.0]),
            &request,
        );
        assert!(
            matches!(refused, Err(PlanError::Move(MoveError::BadTarget(_)))),
            "{refused:?}"
        );
    }
}
