//! What the desk checks before a motion is accepted: who owns the arm, the queue's room, and
//! the motion itself planned from where the motions before it leave the arm (a move through
//! the library's [`quell::method::plan`], a trajectory checked and shaped along its path).

use super::*;

impl Desk {
    /// Whether a motion may wait its turn: nothing else owns the arm, the rig works, and its
    /// goals can be made from where the motions before it leave the arm (within the limits,
    /// the speeds, the map's margin and a stream's length): they are its plan.
    pub(super) fn admit(
        &self,
        client: usize,
        ask: &Ask,
    ) -> Result<Option<Plan>, (&'static str, String)> {
        if let Some(owner) = self.owner.filter(|&o| o != client) {
            let what = self
                .running
                .as_ref()
                .and_then(|r| r.id.as_ref())
                .map_or(String::new(), |id| format!(" ({id})"));
            return Err((
                "busy",
                format!(
                    "the arm is moving for client {owner}{what}: wait for its done, or stop it"
                ),
            ));
        }
        if self.queue.len() >= MAX_QUEUE {
            return Err(("busy", format!("{MAX_QUEUE} motions are waiting already")));
        }
        if let Some(why) = &self.fault {
            return Err(("fault", why.clone()));
        }
        if let Some(end) = &self.end {
            return Err(("busy", format!("the service is ending ({})", end.reason())));
        }
        let from = self.expected_start();
        // Behind a running motion too, checked without its goals (see `plan_move`).
        self.plan(ask, &from).map_err(|f| match f {
            Failed::Refused(code, why) => (code, why),
            Failed::Stopped | Failed::Fault(_) => ("bad_request", "refused".into()),
        })
    }

    /// A motion's goals from `from` (rad); `None` for a home (the rig's own approach).
    pub(super) fn plan(&self, ask: &Ask, from: &[f64]) -> Result<Option<Plan>, Failed> {
        match ask {
            Ask::Move(m) => self.plan_move(m, from).map(Some),
            Ask::Trajectory(t) => self.plan_trajectory(t, from).map(Some),
            _ => Ok(None),
        }
    }

    /// A move request as the move to make from `from` (rad), every quantity checked. Its
    /// goals are made as it runs: a move queued behind a running one is checked as the
    /// control loop runs, and its goals (up to 1.2 M) would stall it. A chain of positive
    /// impulses keeps every goal between the start and the target, both checked, so only the
    /// stream's length is left to check; the goals of other chains are made and checked here.
    fn plan_move(&self, m: &MoveRequest, from: &[f64]) -> Result<Plan, Failed> {
        check_target(&self.joints, &m.to_deg)?;
        let kind = self.shaper_kind(m.shaper.as_deref())?;
        let limits = self.limits(m)?;
        if let Some(l) = limits {
            let to: Vec<f64> = m.to_deg.iter().map(|d| d.to_radians()).collect();
            let duration_s = Motion::new(from, &to, Some(l)).duration_s();
            if duration_s.is_nan() || duration_s > MAX_STREAM_S {
                return Err(Failed::Refused(
                    "bad_request",
                    format!(
                        "at vmax_dps {} and amax_dps2 {} the move would last {duration_s:.1} s: \
                         at most {MAX_STREAM_S} s (raise vmax_dps or amax_dps2)",
                        m.vmax_dps.unwrap_or_default(),
                        m.amax_dps2.unwrap_or_default()
                    ),
                ));
            }
        }
        let request = plan::MoveRequest {
            to_deg: m.to_deg.clone(),
            shaping: match kind {
                None => Shaping::Raw,
                Some(kind) => Shaping::Map {
                    kind,
                    schedule: m.schedule,
                    outside_map: false,
                },
            },
            limits,
            window_s: if m.measure.unwrap_or(true) {
                self.cfg.profile.analysis.window_s
            } else {
                0.0
            },
            learn: self.cfg.learn_every.is_some() && self.has_imu,
        };
        let from = StartPose::from_rad(from);
        let planned = plan::plan(
            &self.cfg.profile,
            &self.joints,
            self.cfg.map.as_ref(),
            &from,
            &request,
        )
        .map_err(plan_refused)?;
        if !planned.stays_between() {
            planned.check_goals(&self.joints).map_err(refused)?;
        }
        Ok(Plan::Move(Box::new(planned)))
    }

    /// A move's `vmax_dps` and `amax_dps2`, checked.
    fn limits(&self, m: &MoveRequest) -> Result<Option<Limits>, Failed> {
        match (m.vmax_dps, m.amax_dps2) {
            (None, None) => Ok(None),
            (Some(v), Some(a)) => {
                let limits = Limits::from_deg_named(v, a, ["vmax_dps", "amax_dps2"])
                    .map_err(|e| Failed::Refused("bad_request", e))?;
                let fastest = self
                    .joints
                    .iter()
                    .map(|j| j.speed_rad_s.to_degrees())
                    .fold(f64::INFINITY, f64::min);
                if v > fastest {
                    return Err(Failed::Refused(
                        "limits",
                        format!("vmax_dps {v} is over the joints' speed, {fastest:.1} °/s"),
                    ));
                }
                Ok(Some(limits))
            }
            _ => Err(Failed::Refused(
                "bad_request",
                "vmax_dps and amax_dps2 go together".into(),
            )),
        }
    }

    fn plan_trajectory(&self, t: &TrajectoryRequest, from: &[f64]) -> Result<Plan, Failed> {
        let profile = &self.cfg.profile;
        let dt = 1.0 / profile.control.rate_hz;
        let (trajectory, scale) = self.trajectory(t, from)?;
        let kind = self.shaper_kind(t.shaper.as_deref())?;
        let window_s = if t.measure.unwrap_or(true) {
            profile.analysis.window_s
        } else {
            0.0
        };
        let stream = match kind {
            None => trajectory.stream(dt, window_s, &self.joints, None),
            Some(kind) => {
                let map = self.cfg.map.as_ref().ok_or_else(no_map)?;
                let policy = plan::policy(profile, kind, Some(Schedule::EndPose), false);
                let mut chain = |pose: &[f64]| {
                    let deg = degrees(pose);
                    plan::chain(map, &deg, &deg, &policy, false)
                        .map(|s| s.shaper)
                        .map_err(|e| e.to_string())
                };
                trajectory.stream(dt, window_s, &self.joints, Some(&mut chain))
            }
        }
        .map_err(trajectory_refused)?;
        Ok(Plan::Trajectory {
            stream,
            trajectory,
            scale,
            kind,
        })
    }

    /// Where the motions waiting leave the arm: where the next one starts.
    fn expected_start(&self) -> Vec<f64> {
        let end_of = |ask: &Ask| match ask {
            Ask::Move(m) => Some(m.to_deg.iter().map(|d| d.to_radians()).collect()),
            Ask::Trajectory(t) => t
                .points
                .last()
                .map(|p| p.pos_deg.iter().map(|d| d.to_radians()).collect()),
            Ask::Home => Some(self.home()),
            _ => None,
        };
        self.queue
            .iter()
            .rev()
            .find_map(|j| end_of(&j.ask))
            .or_else(|| self.running.as_ref().and_then(|r| r.ends.clone()))
            .unwrap_or_else(|| self.standing())
    }

    /// The goal held, or where the arm stands when none is (or home, before any sample).
    pub(super) fn standing(&self) -> Vec<f64> {
        self.goal
            .clone()
            .or_else(|| self.last.as_ref().map(|s| s.joints.clone()))
            .unwrap_or_else(|| self.home())
    }

    /// The profile's home pose, rad.
    pub(super) fn home(&self) -> Vec<f64> {
        let deg = self.cfg.profile.home_deg();
        deg.iter().map(|d| d.to_radians()).collect()
    }

    /// A trajectory request as a checked trajectory from `from`, stretched where it asks to
    /// be; and the stretch.
    fn trajectory(&self, t: &TrajectoryRequest, from: &[f64]) -> Result<(Trajectory, f64), Failed> {
        let dt = 1.0 / self.cfg.profile.control.rate_hz;
        let rad = |v: &[f64]| v.iter().map(|d| d.to_radians()).collect::<Vec<_>>();
        let points = t
            .points
            .iter()
            .map(|p| Point {
                t_s: p.t_s,
                pos: rad(&p.pos_deg),
                vel: p.vel_dps.as_deref().map(rad),
            })
            .collect();
        let trajectory = Trajectory::new(from, points, &self.joints).map_err(trajectory_refused)?;
        if t.scale_time == Some(true) {
            let ratio = trajectory.speed_ratio(&self.joints, dt);
            if ratio <= 1.0 {
                return Ok((trajectory, 1.0));
            }
            // A hair over the ratio: the stretched one passes the check it failed.
            let scale = ratio * (1.0 + 1e-3);
            let scaled = trajectory.scaled(scale).map_err(trajectory_refused)?;
            return Ok((scaled, scale));
        }
        trajectory
            .check_speed(&self.joints, dt)
            .map_err(trajectory_refused)?;
        Ok((trajectory, 1.0))
    }

    /// The shaper a motion asks for (`None`: raw): its own, else the profile's where shaping
    /// is on.
    fn shaper_kind(&self, asked: Option<&str>) -> Result<Option<ShaperType>, Failed> {
        match asked.map(str::trim) {
            Some("none") => Ok(None),
            Some(name) => {
                let kind = name
                    .parse::<ShaperType>()
                    .map_err(|e| Failed::Refused("bad_request", format!("shaper: {e}")))?;
                if self.cfg.map.is_none() {
                    return Err(no_map());
                }
                Ok(Some(kind))
            }
            None => Ok(self.shaping.then_some(self.cfg.profile.shaping.kind)),
        }
    }
}
