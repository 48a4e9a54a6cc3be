//! A session's history as data: every move made and survey node measured, oldest first, and
//! the one pairing that gives a shaped move its reduction against the raw move with its start
//! and target. The workbench's history pane lists it and a report reads it, so that the two
//! cannot pair a move differently.

use crate::analysis::WindowAnalysis;
use crate::workbench::worker::MoveOutcome;

/// Starts and targets match to this, degrees (an arm at rest reads within an encoder count or
/// two of its goal).
pub const SAME_POSE_DEG: f64 = 0.5;

/// A move the session made.
#[derive(Debug, Clone)]
pub struct MoveEntry {
    /// Rig time the move's command began, s.
    pub t_s: f64,
    pub from_deg: Vec<f64>,
    pub to_deg: Vec<f64>,
    /// `raw`, or the shaper type.
    pub shaper: String,
    /// Residual peak-to-peak by the IMU, mm.
    pub residual_mm: Option<f64>,
    /// The same by the simulator's truth, mm, where there is one.
    pub truth_mm: Option<f64>,
    pub settle_s: Option<f64>,
    /// Against the raw move with the same start and target ([`raw_at`]), %.
    pub reduction_pct: Option<f64>,
    /// The residual window and its analysis, to show again.
    pub window: [Vec<f64>; 3],
    pub analysis: Option<WindowAnalysis>,
    /// The chain the move was shaped with (`None`: raw).
    pub chain: Option<crate::shaping::Shaper>,
}

/// How a move is named: `raw`, or the shaper type it was planned with — not the jog pane's
/// type when its result arrives (`t` may have been pressed since), nor a replaying profile's
/// default; `shaped` for a recording made before recordings told the type.
pub fn label(outcome: &MoveOutcome) -> String {
    match (outcome.shaped, outcome.kind) {
        (false, _) => "raw".into(),
        (true, Some(kind)) => kind.to_string(),
        (true, None) => "shaped".into(),
    }
}

impl MoveEntry {
    /// A move's outcome as the history keeps it, named by the type it was planned with (see
    /// [`label`]); its reduction is the history's to give ([`push_move`]).
    pub fn of_outcome(outcome: &MoveOutcome) -> MoveEntry {
        let r = &outcome.residual;
        MoveEntry {
            t_s: outcome.start_s,
            from_deg: outcome.from_deg.clone(),
            to_deg: outcome.to_deg.clone(),
            shaper: label(outcome),
            residual_mm: r.imu_tip_p2p_mm,
            truth_mm: r.tip_p2p_mm,
            settle_s: r.settle_s,
            reduction_pct: None,
            window: outcome.window.clone(),
            analysis: outcome.analysis.clone(),
            chain: outcome.shaper.clone(),
        }
    }

    /// Whether this is a raw move from `m`'s start to its target: the move a shaped `m` is
    /// set against.
    pub fn is_raw_of(&self, m: &MoveEntry) -> bool {
        self.shaper == "raw"
            && same_pose(&self.from_deg, &m.from_deg)
            && same_pose(&self.to_deg, &m.to_deg)
    }
}

/// One line of the history.
#[derive(Debug, Clone)]
pub enum Entry {
    Move(Box<MoveEntry>),
    /// A survey node measured: its pose and what was found.
    Node {
        pose_deg: Vec<f64>,
        summary: String,
    },
}

/// Whether two poses are one, to [`SAME_POSE_DEG`].
pub fn same_pose(a: &[f64], b: &[f64]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| (x - y).abs() <= SAME_POSE_DEG)
}

/// A move done, kept after `entries` with its reduction against its raw partner (see
/// [`raw_at`]; a raw move has none). A raw move made after shaped moves with its start and
/// target that had no raw partner yet gives them their reduction. The reduction given (to this
/// move, or by a raw move to the latest shaped move it pairs with), if any.
pub fn push_move(entries: &mut Vec<Entry>, entry: MoveEntry) -> Option<f64> {
    entries.push(Entry::Move(Box::new(entry)));
    let reductions: Vec<(usize, Option<f64>)> = entries
        .iter()
        .enumerate()
        .filter_map(|(i, e)| match e {
            Entry::Move(m) if m.shaper != "raw" && m.reduction_pct.is_none() => {
                let pct = raw_at(entries, i, m).and_then(|raw| {
                    let (raw, shaped) = (raw.residual_mm?, m.residual_mm?);
                    (raw > 0.0).then(|| 100.0 * (1.0 - shaped / raw))
                });
                Some((i, pct))
            }
            _ => None,
        })
        .collect();
    let mut given = None;
    for (i, pct) in reductions {
        if let Some(Entry::Move(m)) = entries.get_mut(i) {
            m.reduction_pct = pct;
            given = pct.or(given);
        }
    }
    given
}

/// The moves of `entries`, oldest first.
pub fn moves(entries: &[Entry]) -> impl DoubleEndedIterator<Item = &MoveEntry> {
    entries.iter().filter_map(|e| match e {
        Entry::Move(m) => Some(m.as_ref()),
        Entry::Node { .. } => None,
    })
}

/// The raw move a shaped `m` at `at` in `entries` is set against: of the raw moves from its
/// start to its target, the latest made before it, else the first made after it (a shaped
/// move made first gets its reduction when its raw partner comes).
pub fn raw_at<'a>(entries: &'a [Entry], at: usize, m: &MoveEntry) -> Option<&'a MoveEntry> {
    fn raw<'a>(e: &'a Entry, m: &MoveEntry) -> Option<&'a MoveEntry> {
        match e {
            Entry::Move(r) if r.is_raw_of(m) => Some(r.as_ref()),
            _ => None,
        }
    }
    let (before, after) = entries.split_at(at.min(entries.len()));
    before
        .iter()
        .rev()
        .find_map(|e| raw(e, m))
        .or_else(|| after.iter().find_map(|e| raw(e, m)))
}
