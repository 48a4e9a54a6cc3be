//! The map as the session keeps it: the node selected, a survey cut short, every edit onto the
//! undo stack and saved, undo (asked first when it would drop a survey) and redo.

use super::*;
use crate::method::survey::Kept;

impl App {
    /// A survey stopped or failed part way: its finished nodes become the map when there is
    /// none, or replace those nodes of the map when it has the survey's grid (an edit, which
    /// `u` undoes); nothing is ever dropped silently.
    pub(super) fn keep_finished_nodes(&mut self) {
        let found = std::mem::take(&mut self.survey.nodes.found);
        let grid = self.survey_grid().to_vec();
        let what = format!("workbench survey on the {}", self.rig_name);
        let rate = self.profile.imu.rate_hz;
        let kept = crate::method::survey::keep_finished(
            &self.profile,
            self.doc.map.as_ref(),
            &grid,
            &found,
            rate,
            &what,
        );
        let done = found.iter().filter(|f| f.is_some()).count();
        let (map, kept) = match kept {
            None => return,
            Some(Err(e)) => {
                self.message = Message::warning(format!("{}; {e}", self.message));
                return;
            }
            Some(Ok(Kept::New(map))) => {
                self.heatmap.cursor = vec![0; grid.len()];
                let kept = format!("the {done} finished nodes make the map (the others missing)");
                (map, kept)
            }
            Some(Ok(Kept::Replaced(map))) => (
                map,
                format!("the {done} finished nodes replace theirs in the map"),
            ),
        };
        let before = self.doc.map.replace(map);
        self.message = Message::info(format!("{}; {kept}", self.message));
        self.edited(before, Edit::Survey { nodes: done });
    }

    /// The pose of the selected map node, degrees.
    pub(crate) fn selected_pose(&self) -> Option<Vec<f64>> {
        self.heatmap
            .cursor
            .iter()
            .zip(self.axes())
            .map(|(&i, a)| a.get(i).copied())
            .collect()
    }

    /// Row-major index of the map node at `pose_deg` (to a hundredth of a degree), if any.
    pub(crate) fn node_at(&self, pose_deg: &[f64]) -> Option<usize> {
        let axes = &self.doc.map.as_ref()?.meta.axes_deg;
        if axes.len() != pose_deg.len() {
            return None;
        }
        axes.iter().zip(pose_deg).try_fold(0, |index, (a, p)| {
            let i = a.iter().position(|v| (v - p).abs() < 0.01)?;
            Some(index * a.len() + i)
        })
    }

    /// After a map edit: `before` goes on the undo stack (and what was undone before can no
    /// longer be redone), and the map is saved (not in a replay, whose maps must not
    /// overwrite the kept one unasked: Ctrl-S saves there).
    pub(super) fn edited(&mut self, before: Option<FrequencyMap>, edit: Edit) {
        push_bounded(&mut self.doc.undo, Step { map: before, edit });
        self.doc.redo.clear();
        self.doc.unsaved = true;
        if self.rec.replay.is_none() {
            self.autosave();
        }
        self.note_map();
    }

    /// Tells the recording running (if any) the map as it now is: its report and replay then
    /// know what the moves after the edit were shaped from.
    pub(super) fn note_map(&mut self) {
        if let (true, Some(map)) = (self.rec.active, &self.doc.map) {
            self.outbox.push(Command::NoteMap(Box::new(map.clone())));
        }
    }

    /// Saves and says so after the current message (or why not).
    pub(super) fn autosave(&mut self) {
        match self.save() {
            Ok(path) => self.message = Message::info(format!("{}; saved to {path}", self.message)),
            Err(e) => self.message = Message::error(format!("{}; error: {e}", self.message)),
        }
    }

    /// Writes the map to `map_path` (atomically); the path written, or why not.
    pub fn save(&mut self) -> Result<String, String> {
        let Some(map) = &self.doc.map else {
            return Err("no map to save yet".into());
        };
        let Some(path) = &self.doc.path else {
            return Err(
                "nowhere to save the map (no data directory: set XDG_DATA_HOME or \
                 HOME, or start with --map FILE)"
                    .into(),
            );
        };
        let shown = path.display().to_string();
        map.save(path).map_err(|e| {
            format!(
                "cannot save the map to {shown}: {e} ({} retries)",
                keys::hint(Action::Save)
            )
        })?;
        self.doc.unsaved = false;
        Ok(shown)
    }

    /// The session as it stands, for its report: its moves, its survey nodes, its map, its
    /// profile.
    pub fn session(&self, source: String) -> crate::workbench::report::Session {
        let mut session =
            crate::workbench::report::Session::new(source, &self.profile, self.doc.map.clone());
        session.moves = self.history.moves().cloned().collect();
        session.nodes = self
            .history
            .entries
            .iter()
            .filter(|e| matches!(e, crate::workbench::history::Entry::Node { .. }))
            .count();
        session
    }

    /// `R`: the session's report, beside the recording running (its name with `.html`) or as a
    /// fresh name in [`App::reports_dir`]; where it was written.
    pub fn write_report(&mut self) -> Result<String, String> {
        let path = match &self.rec.to {
            Some(p) => std::path::PathBuf::from(p).with_extension("html"),
            None => crate::recording::fresh_path(&self.rec.reports_dir, "html"),
        };
        let source = match (&self.rec.replay, &self.rec.to) {
            (Some(_), _) => self.rig_name.clone(),
            (None, Some(p)) => format!("workbench session recorded to {p}"),
            (None, None) => format!("workbench session on {}", self.rig_name),
        };
        let session = self.session(source);
        let scale = crate::workbench::report::figures::HeatScale::of_theme(&self.theme);
        let report =
            crate::workbench::report::build(&session, &scale).map_err(|e| e.to_string())?;
        let shown = path.display().to_string();
        crate::workbench::report::write(&path, &report.html)
            .map_err(|e| format!("cannot write the report {shown}: {e}"))?;
        Ok(shown)
    }

    /// `u`: back to the map before the last edit. An undo that would drop a survey's nodes
    /// (minutes to hours of arm time) or the whole map asks first (y / n).
    pub(super) fn undo(&mut self) {
        let Some(step) = self.doc.undo.last() else {
            self.message = Message::info("nothing to undo");
            return;
        };
        let drops_survey = matches!(step.edit, Edit::Survey { .. });
        if !(drops_survey || step.map.is_none()) {
            self.undo_now();
            return;
        }
        let back_to = match &step.map {
            Some(_) => "the map before it",
            None => "no map at all",
        };
        self.message = Message::info(format!(
            "undo {}? the map goes back to {back_to} ({} redoes it): y: undo, any other key: \
             keep it",
            step.edit.what(),
            keys::hint(Action::Redo)
        ));
        self.ask = Some(Ask {
            question: self.message.to_string(),
            then: Then::Undo,
        });
    }

    /// The undo itself: the map before the last edit, the map now kept for `U`.
    pub(super) fn undo_now(&mut self) {
        let Some(edit) = step_across(&mut self.doc.undo, &mut self.doc.redo, &mut self.doc.map)
        else {
            self.message = Message::info("nothing to undo");
            return;
        };
        let redo = keys::hint(Action::Redo);
        self.message = Message::info(match (&self.doc.map, edit) {
            (Some(_), Edit::Survey { .. }) => {
                format!(
                    "undid {}: the map before it is back ({redo} redoes)",
                    edit.what()
                )
            }
            (Some(_), _) => format!("undid the last map edit ({}; {redo} redoes)", edit.what()),
            (None, _) => format!(
                "undid {}: no map now (the saved file keeps the last map; {redo} redoes)",
                edit.what()
            ),
        });
        self.after_undo_or_redo();
    }

    /// `U`: the map an undo went back from, again.
    pub(super) fn redo(&mut self) {
        let Some(edit) = step_across(&mut self.doc.redo, &mut self.doc.undo, &mut self.doc.map)
        else {
            self.message = Message::info("nothing to redo");
            return;
        };
        self.message = Message::info(format!("redid {}", edit.what()));
        self.after_undo_or_redo();
    }

    /// The map changed by an undo or redo: the cursor fits its grid, and it is saved (a map
    /// gone is not: the saved file keeps the last one).
    fn after_undo_or_redo(&mut self) {
        self.note_map();
        if let Some(m) = &self.doc.map {
            self.heatmap.cursor.resize(m.meta.axes_deg.len(), 0);
        }
        let has_map = self.doc.map.is_some();
        self.doc.unsaved = has_map;
        if has_map && self.rec.replay.is_none() {
            self.autosave();
        }
    }

    /// Why a move shaped from the map now, to the jog target, stands on little: a map with
    /// nodes no survey measured (one stopped part way: the rest are filled in from the few
    /// measured), or a target outside the measured nodes, where the map extrapolates. `None`
    /// when the target lies among measured nodes of a whole map, or there is no map.
    pub(crate) fn map_caution(&self) -> Option<String> {
        let map = self.doc.map.as_ref()?;
        let points = crate::map::grid_points(&map.meta.axes_deg);
        let measured: Vec<&Vec<f64>> = points
            .iter()
            .zip(map.nodes())
            .filter(|(_, modes)| modes.iter().any(Option::is_some))
            .map(|(p, _)| p)
            .collect();
        let target = &self.jog.target_deg;
        let outside = target.len() != map.meta.axes_deg.len()
            || target.iter().enumerate().any(|(j, &v)| {
                let (lo, hi) = measured
                    .iter()
                    .filter_map(|p| p.get(j))
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &x| {
                        (lo.min(x), hi.max(x))
                    });
                !(lo - 0.01..=hi + 0.01).contains(&v)
            });
        let beyond = if outside {
            " (the target lies outside the measured nodes)"
        } else {
            ""
        };
        if measured.len() < points.len() {
            Some(format!(
                "caution: map partial: {}/{} nodes — shaping from extrapolation{beyond}",
                measured.len(),
                points.len()
            ))
        } else if outside {
            Some(
                "caution: the target lies outside the map's nodes — shaping from \
                  extrapolation"
                    .into(),
            )
        } else {
            None
        }
    }

    /// Row-major index of the map node under the cursor.
    pub(crate) fn selected_node(&self) -> usize {
        let axes = self.axes();
        self.heatmap
            .cursor
            .iter()
            .zip(axes)
            .fold(0, |index, (&i, a)| index * a.len() + i)
    }

    /// The grid of the map shown (or of the profile's survey when there is no map yet).
    pub fn axes(&self) -> &[Vec<f64>] {
        axes_of(self.doc.map.as_ref(), &self.profile)
    }
}

/// The grid of `map`, or of `profile`'s survey without one (a free function, so that the map
/// pane can change its cursor while it borrows the grid).
pub(super) fn axes_of<'a>(map: Option<&'a FrequencyMap>, profile: &'a Profile) -> &'a [Vec<f64>] {
    map.map_or(&profile.survey.grid_deg, |m| &m.meta.axes_deg)
}

/// Pushes onto an undo or redo stack, dropping its oldest step beyond [`UNDO_DEPTH`].
/// Takes the last step off `from`, puts its map in place and the map it replaced on `to`
/// (an undo, or a redo): the edit it was, or `None` when `from` is empty.
fn step_across(
    from: &mut Vec<Step>,
    to: &mut Vec<Step>,
    map: &mut Option<FrequencyMap>,
) -> Option<Edit> {
    let step = from.pop()?;
    let before = std::mem::replace(map, step.map);
    push_bounded(
        to,
        Step {
            map: before,
            edit: step.edit,
        },
    );
    Some(step.edit)
}

fn push_bounded(stack: &mut Vec<Step>, step: Step) {
    if stack.len() == UNDO_DEPTH {
        stack.remove(0);
    }
    stack.push(step);
}
