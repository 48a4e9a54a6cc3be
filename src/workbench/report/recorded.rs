//! A recording's session, read from the replay's results ([`crate::workbench::replay::results`]:
//! the events the live workbench got, each residual window analysed again from the recorded
//! samples), the way the workbench takes them: its moves paired by the history's one rule
//! ([`crate::workbench::history`]), its survey nodes, and the map its surveys made (a survey
//! cut short keeps its finished nodes by the survey's one rule,
//! [`crate::method::survey::keep_finished`]).

use super::Session;
use crate::map::FrequencyMap;
use crate::method::survey::{FinishedNodes, Kept, keep_finished};
use crate::profile::Profile;
use crate::recording::Recording;
use crate::workbench::history::{self, Entry, MoveEntry};
use crate::workbench::worker::{Event, MoveOutcome};

impl Session {
    /// The session `recording` holds, as the workbench replays it; `given`, when there is
    /// one, is the map shown (`--map`), whatever the recording's surveys made.
    pub fn of_recording(
        source: String,
        recording: &Recording,
        profile: &Profile,
        given: Option<FrequencyMap>,
    ) -> Session {
        let mut read = Reading::new(profile);
        for event in crate::workbench::replay::results(recording, profile.clone()) {
            read.event(event);
        }
        // The map asked for, else the survey's, else the one the run was given and recorded.
        let map = given.or(read.map).or_else(|| recording.map());
        let mut session = Session::new(source, profile, map);
        session.moves = history::moves(&read.entries).cloned().collect();
        session.nodes = read.entries.len() - session.moves.len();
        session.sample_rate_hz = recording.sample_rate_hz().unwrap_or(profile.imu.rate_hz);
        session.warnings = recording.warning.iter().cloned().collect();
        session.warnings.extend(read.warnings);
        session
    }
}

/// What the results have made so far.
struct Reading<'a> {
    profile: &'a Profile,
    /// Every move and survey node, oldest first.
    entries: Vec<Entry>,
    map: Option<FrequencyMap>,
    /// The nodes the survey under way has finished, and its grid.
    nodes: FinishedNodes,
    warnings: Vec<String>,
}

impl<'a> Reading<'a> {
    fn new(profile: &'a Profile) -> Self {
        Reading {
            profile,
            entries: Vec::new(),
            map: None,
            nodes: FinishedNodes::default(),
            warnings: Vec::new(),
        }
    }

    fn event(&mut self, event: Event) {
        match event {
            Event::MoveDone(outcome) => self.moved(&outcome),
            Event::MeasureDone { raw, shaped } => {
                self.moved(&raw);
                self.moved(&shaped);
            }
            Event::SurveyStarted(grid) => self.nodes.grid = Some(grid),
            Event::SurveyNode(n) => {
                self.entries.push(Entry::Node {
                    pose_deg: n.pose_deg.clone(),
                    summary: n.summary(),
                });
                self.nodes.node(&n);
            }
            Event::SurveyDone(map) => {
                self.nodes.found.clear();
                self.map = Some(*map);
            }
            Event::Stopped | Event::Fault(_) => self.keep_finished_nodes(),
            Event::Error(e) => self.warnings.push(e.to_string()),
            _ => {}
        }
    }

    fn moved(&mut self, outcome: &MoveOutcome) {
        let entry = MoveEntry::of_outcome(outcome);
        history::push_move(&mut self.entries, entry);
    }

    /// A survey stopped part way: its finished nodes kept as the workbench keeps them.
    fn keep_finished_nodes(&mut self) {
        let found = std::mem::take(&mut self.nodes.found);
        let grid = self.nodes.grid_or(&self.profile.survey.grid_deg);
        let kept = keep_finished(
            self.profile,
            self.map.as_ref(),
            grid,
            &found,
            self.profile.imu.rate_hz,
            "survey (replayed)",
        );
        // What keeps nothing (the finished nodes make no map, or not this map's) the
        // workbench only says in its message line, which a report has none of.
        if let Some(Ok(Kept::New(map) | Kept::Replaced(map))) = kept {
            self.map = Some(map);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::recording::RecordEvent;
    use crate::workbench::theme::{Palette, Theme};
    use crate::workbench::tui::app::App;

    fn recording(path: &str) -> (Recording, Profile) {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(path);
        let recording = Recording::read(&path).unwrap();
        let (name, toml) = recording.profile().unwrap();
        let profile = Profile::parse(toml, name).unwrap();
        (recording, profile)
    }

    /// survey-3x3 stopped after its fourth node, as a stop live would have recorded it.
    fn stopped_survey() -> (Recording, Profile) {
        let (mut r, profile) = recording("recordings/survey-3x3.mcap");
        let mut nodes = 0;
        let mut stopped_at = None;
        r.events.retain_mut(|e| match e {
            RecordEvent::SurveyNode { t, .. } if nodes == 4 => {
                stopped_at.get_or_insert(*t);
                false
            }
            RecordEvent::SurveyNode { .. } => {
                nodes += 1;
                true
            }
            RecordEvent::SurveyEnd { t, completed } => {
                *t = stopped_at.unwrap_or(*t);
                *completed = false;
                true
            }
            _ => true,
        });
        (r, profile)
    }

    /// The session the report read before, through a workbench fed the same results.
    fn through_a_workbench(recording: &Recording, profile: &Profile) -> App {
        let theme = Theme::resolve(Some("dark"), Palette::Indexed256).unwrap();
        let mut app = App::new(profile.clone(), theme, String::new(), None);
        for event in crate::workbench::replay::results(recording, profile.clone()) {
            app.event(event);
        }
        app
    }

    /// The report reads a recording as the workbench replays it: the same moves (paired the
    /// same, every shaped one named `shaped`), survey nodes and map.
    #[test]
    fn a_recording_reads_as_the_workbench_replays_it() {
        let cases = [
            recording("recordings/moves-abc.mcap"),
            recording("recordings/survey-3x3.mcap"),
            recording("tests/fixtures/recording/cut-survey.mcap"),
            stopped_survey(),
        ];
        for (r, profile) in &cases {
            let session = Session::of_recording("r".into(), r, profile, None);
            let app = through_a_workbench(r, profile);
            let mut moves: Vec<MoveEntry> = app.history.moves().cloned().collect();
            for m in moves.iter_mut().filter(|m| m.chain.is_some()) {
                m.shaper = "shaped".into();
            }
            assert_eq!(format!("{:?}", session.moves), format!("{moves:?}"));
            assert_eq!(session.nodes, app.session(String::new()).nodes);
            let nodes = |m: &Option<FrequencyMap>| m.as_ref().map(|m| m.nodes().to_vec());
            assert_eq!(nodes(&session.map), nodes(&app.doc.map));
        }
        let (moves, survey, _, stopped) = (&cases[0], &cases[1], &cases[2], &cases[3]);
        let of = |(r, p): &(Recording, Profile)| Session::of_recording("r".into(), r, p, None);
        assert_eq!(of(moves).moves.len(), 6);
        assert!(of(moves).moves.iter().any(|m| m.reduction_pct.is_some()));
        assert_eq!((of(survey).nodes, of(stopped).nodes), (9, 4));
        let cut = of(stopped).map.unwrap();
        assert_eq!(
            cut.meta.source,
            "survey (replayed), cut short after 4 of 9 nodes"
        );
        assert_eq!(
            cut.nodes()
                .iter()
                .filter(|n| n.iter().any(Option::is_some))
                .count(),
            4
        );
        // A map given is the one shown.
        let given = of(survey).map;
        let (r, p) = moves;
        assert_eq!(
            Session::of_recording("r".into(), r, p, given.clone()).map,
            given
        );
    }
}
