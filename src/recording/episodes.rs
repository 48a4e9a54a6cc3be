//! The one reading of a session's structure: which events make a user's move, which a survey
//! and its nodes. The residual windows of [`super::Recording::windows`], the replay's markers
//! and the survey a recording rebuilds all come from here, so they cannot disagree on where a
//! survey ends or which moves are its own steps.
//!
//! The rules, for files written by any version and damaged ones:
//! - a survey opens at its `SurveyStart` (closing one still open), or at a node outside any
//!   survey (files without `SurveyStart`: its grid is then unknown);
//! - it closes at its `SurveyEnd`, or once it holds as many nodes as its grid has;
//! - moves while a survey is open are its steps, not the user's moves;
//! - a `MoveStart` opens a move and its `MoveEnd` closes it (either can be missing in a damaged
//!   file); a `SettleWatch` belongs to the move just ended whose command ended when it says.

use super::{RecordEvent, Recording};
use crate::shaping::Impulse;

/// A move the user made (not a survey's step).
#[derive(Debug, Clone, PartialEq)]
pub struct Move<'a> {
    /// Its `MoveStart`; `None` in a file that lost it.
    pub start: Option<MoveStarted<'a>>,
    /// Its `MoveEnd`; `None` when the recording stops before it.
    pub end: Option<MoveEnded<'a>>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct MoveStarted<'a> {
    pub t: f64,
    pub from_deg: &'a [f64],
    pub to_deg: &'a [f64],
    /// The chain's impulses; `None`: a raw step.
    pub shaper: Option<&'a [Impulse]>,
    /// The type the chain was designed as, where the recording tells it.
    pub shaper_type: Option<&'a str>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct MoveEnded<'a> {
    pub to_deg: &'a [f64],
    pub command_end_s: f64,
    /// The residual window's length, s.
    pub window_s: f64,
    /// How long the arm was watched past the window for its settling time, s (0: not
    /// watched; as recorded, which may be damaged).
    pub watched_s: f64,
}

/// A survey: its grid (when recorded) and the nodes it measured.
#[derive(Debug, Clone, PartialEq)]
pub struct Survey<'a> {
    pub t: f64,
    /// One list of angles per joint; `None` for files without `SurveyStart`.
    pub grid_deg: Option<&'a [Vec<f64>]>,
    pub nodes: Vec<Node<'a>>,
    /// Its `SurveyEnd` (time, completed), when one closed it.
    pub ended: Option<(f64, bool)>,
}

/// One survey node and the residual window its modes came from.
#[derive(Debug, Clone, PartialEq)]
pub struct Node<'a> {
    pub pose_deg: &'a [f64],
    pub window_s: [f64; 2],
    /// Where the step to it started (the last `MoveStart`'s), degrees.
    pub from_deg: &'a [f64],
}

impl Survey<'_> {
    /// Nodes in its grid (saturating: a damaged grid of 40 axes overflows the product);
    /// `None` when the grid is unknown.
    pub(crate) fn grid_nodes(&self) -> Option<usize> {
        self.grid_deg.map(crate::map::node_count)
    }

    /// Whether it measured every node of its grid.
    pub(crate) fn is_complete(&self) -> bool {
        self.grid_nodes() == Some(self.nodes.len())
    }

    /// Whether it is the workbench's re-measurement of one node rather than a map (see
    /// [`crate::map::is_remeasure`]); for a file without a grid, whether it measured one node.
    pub(crate) fn is_remeasure(&self) -> bool {
        self.grid_deg
            .map_or(self.nodes.len() <= 1, crate::map::is_remeasure)
    }
}

/// A part of a session, in the order it happened.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Episode<'a> {
    Move(Move<'a>),
    Survey(Survey<'a>),
}

/// The session's moves and surveys, in order (see the module's rules).
pub(crate) fn episodes(recording: &Recording) -> Vec<Episode<'_>> {
    let mut out = Vec::new();
    let mut reading = Reading::default();
    for e in &recording.events {
        reading.take(e, &mut out);
    }
    reading.finish(&mut out);
    out
}

/// What is open while the events are read.
#[derive(Default)]
struct Reading<'a> {
    survey: Option<Survey<'a>>,
    /// The user's move started and not ended yet.
    moving: Option<MoveStarted<'a>>,
    /// Where the last step started, for the node it reached.
    from_deg: &'a [f64],
}

impl<'a> Reading<'a> {
    fn take(&mut self, e: &'a RecordEvent, out: &mut Vec<Episode<'a>>) {
        match e {
            RecordEvent::Profile { .. } | RecordEvent::Imu { .. } | RecordEvent::Map { .. } => {}
            RecordEvent::MoveStart {
                t,
                from_deg,
                to_deg,
                shaper,
                shaper_type,
            } => {
                self.from_deg = from_deg;
                if self.survey.is_none() {
                    self.end_move(out);
                    self.moving = Some(MoveStarted {
                        t: *t,
                        from_deg,
                        to_deg,
                        shaper: shaper.as_deref(),
                        shaper_type: shaper_type.as_deref(),
                    });
                }
            }
            RecordEvent::MoveEnd {
                to_deg,
                command_end_s,
                window_s,
                ..
            } => {
                if self.survey.is_none() {
                    out.push(Episode::Move(Move {
                        start: self.moving.take(),
                        end: Some(MoveEnded {
                            to_deg,
                            command_end_s: *command_end_s,
                            window_s: *window_s,
                            watched_s: 0.0,
                        }),
                    }));
                }
            }
            RecordEvent::SettleWatch {
                command_end_s,
                watched_s,
                ..
            } => {
                if let Some(Episode::Move(Move { end: Some(end), .. })) = out.last_mut()
                    && end.command_end_s == *command_end_s
                    && self.moving.is_none()
                    && self.survey.is_none()
                {
                    end.watched_s = *watched_s;
                }
            }
            RecordEvent::SurveyStart { t, grid_deg } => {
                self.end_move(out);
                self.end_survey(out);
                self.survey = Some(Survey {
                    t: *t,
                    grid_deg: Some(grid_deg),
                    nodes: Vec::new(),
                    ended: None,
                });
            }
            RecordEvent::SurveyEnd { t, completed } => {
                if let Some(survey) = self.survey.as_mut() {
                    survey.ended = Some((*t, *completed));
                }
                self.end_survey(out);
            }
            RecordEvent::SurveyNode {
                pose_deg, window_s, ..
            } => {
                self.end_move(out);
                let survey = self.survey.get_or_insert_with(|| Survey {
                    t: 0.0,
                    grid_deg: None,
                    nodes: Vec::new(),
                    ended: None,
                });
                survey.nodes.push(Node {
                    pose_deg,
                    window_s: *window_s,
                    from_deg: self.from_deg,
                });
                if survey.is_complete() {
                    self.end_survey(out);
                }
            }
        }
    }

    /// A move started and never ended (a damaged file) still happened.
    fn end_move(&mut self, out: &mut Vec<Episode<'a>>) {
        if let Some(start) = self.moving.take() {
            out.push(Episode::Move(Move {
                start: Some(start),
                end: None,
            }));
        }
    }

    fn end_survey(&mut self, out: &mut Vec<Episode<'a>>) {
        if let Some(survey) = self.survey.take() {
            out.push(Episode::Survey(survey));
        }
    }

    fn finish(mut self, out: &mut Vec<Episode<'a>>) {
        self.end_move(out);
        self.end_survey(out);
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::indexing_slicing, reason = "tests")]
    use super::*;

    fn start(t: f64, to: f64) -> RecordEvent {
        RecordEvent::MoveStart {
            t,
            from_deg: vec![0.0, 0.0],
            to_deg: vec![to, to],
            shaper: None,
            shaper_type: None,
        }
    }

    fn end(t: f64, to: f64) -> RecordEvent {
        RecordEvent::MoveEnd {
            t,
            to_deg: vec![to, to],
            command_end_s: t,
            window_s: 1.0,
        }
    }

    fn node(t: f64, pose: f64) -> RecordEvent {
        RecordEvent::SurveyNode {
            t,
            pose_deg: vec![pose, 0.0],
            modes: Vec::new(),
            window_s: [t - 1.0, t],
        }
    }

    fn read(events: Vec<RecordEvent>) -> Recording {
        Recording {
            events,
            ..Recording::default()
        }
    }

    fn kinds(r: &Recording) -> Vec<String> {
        episodes(r)
            .iter()
            .map(|e| match e {
                Episode::Move(m) => format!(
                    "move{}{}",
                    if m.start.is_some() { "" } else { " (no start)" },
                    if m.end.is_some() { "" } else { " (no end)" }
                ),
                Episode::Survey(s) => format!("survey of {}", s.nodes.len()),
            })
            .collect()
    }

    #[test]
    fn a_surveys_steps_are_not_the_users_moves() {
        let r = read(vec![
            start(0.0, 10.0),
            end(1.0, 10.0),
            RecordEvent::SurveyStart {
                t: 2.0,
                grid_deg: vec![vec![0.0, 30.0], vec![0.0]],
            },
            start(2.0, 0.0),
            end(3.0, 0.0),
            node(4.0, 0.0),
            start(4.0, 30.0),
            end(5.0, 30.0),
            node(6.0, 30.0),
            // The grid is done: the moves after it are the user's, SurveyEnd or not.
            start(7.0, 20.0),
            end(8.0, 20.0),
            RecordEvent::SurveyEnd {
                t: 8.5,
                completed: true,
            },
        ]);
        assert_eq!(kinds(&r), ["move", "survey of 2", "move"]);
        let Episode::Survey(s) = &episodes(&r)[1] else {
            panic!()
        };
        assert!(s.is_complete() && !s.is_remeasure());
        assert_eq!(s.nodes[1].from_deg, [0.0, 0.0]);
    }

    #[test]
    fn a_stopped_survey_ends_at_its_survey_end() {
        let r = read(vec![
            RecordEvent::SurveyStart {
                t: 0.0,
                grid_deg: vec![vec![0.0, 30.0, 60.0], vec![0.0]],
            },
            node(1.0, 0.0),
            RecordEvent::SurveyEnd {
                t: 1.5,
                completed: false,
            },
            start(2.0, 5.0),
            end(3.0, 5.0),
        ]);
        assert_eq!(kinds(&r), ["survey of 1", "move"]);
        let Episode::Survey(s) = &episodes(&r)[0] else {
            panic!()
        };
        assert_eq!(s.ended, Some((1.5, false)));
        assert!(!s.is_complete());
    }

    #[test]
    fn damaged_files_still_read_in_order() {
        let r = read(vec![
            start(0.0, 10.0),
            start(1.0, 20.0), // the first move's end was lost
            end(2.0, 20.0),
            end(3.0, 30.0), // and this one's start
            node(4.0, 0.0), // a node without SurveyStart (older files)
            node(5.0, 30.0),
            start(6.0, 40.0), // the recording stops mid-move
        ]);
        assert_eq!(
            kinds(&r),
            ["move (no end)", "move", "move (no start)", "survey of 2"]
        );
        // The grid of a file without one is unknown: the open survey takes the last move.
        let Episode::Survey(s) = &episodes(&r)[3] else {
            panic!()
        };
        assert_eq!(s.grid_nodes(), None);
    }

    #[test]
    fn a_watch_belongs_to_the_move_it_names() {
        let r = read(vec![
            start(0.0, 10.0),
            end(1.0, 10.0),
            RecordEvent::SettleWatch {
                t: 4.0,
                command_end_s: 1.0,
                watched_s: 2.0,
            },
            start(5.0, 20.0),
            end(6.0, 20.0),
            RecordEvent::SettleWatch {
                t: 9.0,
                command_end_s: 1.0, // names the first move, not this one
                watched_s: 3.0,
            },
        ]);
        let watched: Vec<f64> = episodes(&r)
            .iter()
            .map(|e| match e {
                Episode::Move(m) => m.end.as_ref().unwrap().watched_s,
                Episode::Survey(_) => f64::NAN,
            })
            .collect();
        assert_eq!(watched, [2.0, 0.0]);
    }
}
