//! Replay: a recording played back through the same events the live worker sends, so the
//! workbench fills its panes as it did live (traces, each move's spectrum, the survey's nodes
//! and map). Every residual window is analysed again from the recorded samples, bit for bit
//! what the live analysis saw. Nothing is sent to any arm.
#![allow(
    clippy::indexing_slicing,
    reason = "the speed index stays within SPEEDS, markers and samples are cut at cursors that only move within them"
)]

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use crossbeam_channel::{Receiver, RecvTimeoutError, SendTimeoutError, Sender, bounded};

use crate::analysis::Mode;
use crate::map::grid_points;
use crate::method::moves::{MoveRecord, measure_window};
use crate::method::survey::{NodeDone, map_of};
use crate::profile::Profile;
use crate::recording::Recording;
use crate::recording::episodes::{self, Episode, episodes};
use crate::shaping::Shaper;
use crate::workbench::worker::{
    Command, Event, Playback, ReplayStatus, Speed, Worker, WorkerError, outcome,
};

const SPEEDS: [Speed; 6] = [
    Speed::Times(1.0),
    Speed::Times(2.0),
    Speed::Times(4.0),
    Speed::Times(8.0),
    Speed::Times(16.0),
    Speed::Max,
];

/// Something the recording says happened, at the rig time it shows up live.
#[derive(Debug, Clone)]
enum Marker {
    Busy(String),
    /// A survey over this grid began.
    SurveyStart(Vec<Vec<f64>>),
    MoveDone {
        /// Where the move started, as its `MoveStart` says (`None` in a file that lost it).
        from_deg: Option<Vec<f64>>,
        to_deg: Vec<f64>,
        shaper: Option<Shaper>,
        /// The type the chain was designed as, where the recording tells it.
        kind: Option<crate::schedule::ShaperType>,
        window: [f64; 2],
        window_s: f64,
        /// How long the arm was watched past the window for its settling time, s.
        watched_s: f64,
        /// When the step started, s (the window's start for a file without it).
        step_s: f64,
    },
    Node {
        done: usize,
        total: usize,
        index: usize,
        pose_deg: Vec<f64>,
        from_deg: Vec<f64>,
        window: [f64; 2],
    },
    SurveyDone {
        axes: Vec<Vec<f64>>,
    },
    /// A survey stopped on the way, as the user saw it live.
    Stopped,
    /// Something in the recording that cannot be replayed as it was.
    Warning(String),
}

/// Whether a marker is a result the playback steps to (not a job's start).
fn is_result(m: &Marker) -> bool {
    !matches!(m, Marker::Busy(_) | Marker::SurveyStart(_))
}

/// The largest survey grid a replay rebuilds (a 100 × 100 grid; real ones have tens of nodes).
const MAX_SURVEY_NODES: usize = 10_000;

/// The markers of a recording, in time order.
fn markers(recording: &Recording) -> Vec<(f64, Marker)> {
    let mut out = Vec::new();
    for episode in episodes(recording) {
        match episode {
            Episode::Move(m) => move_markers(&m, &mut out),
            Episode::Survey(s) => survey_markers(&s, &mut out),
        }
    }
    // A time past the last sample (a window cut off, a bad number) is the end of the
    // recording: the playback reaches every marker, so it always finishes.
    let end = recording.samples.last().map_or(0.0, |s| s.t);
    for (at, _) in &mut out {
        if at.is_nan() || *at > end {
            *at = end;
        }
    }
    out.sort_by(|a, b| a.0.total_cmp(&b.0));
    out
}

/// A user's move: busy from its start, its result at the end of its window (and of the
/// watch past it, when the settling time needed one).
fn move_markers(m: &episodes::Move, out: &mut Vec<(f64, Marker)>) {
    if let Some(start) = &m.start {
        let what = if start.shaper.is_some() {
            "shaped"
        } else {
            "raw"
        };
        out.push((
            start.t,
            Marker::Busy(format!("{what} move to {}", pose(start.to_deg))),
        ));
    }
    let Some(end) = &m.end else { return };
    let window = [end.command_end_s, end.command_end_s + end.window_s];
    let watched_s = if end.watched_s.is_finite() {
        end.watched_s.clamp(0.0, crate::method::moves::MAX_WATCH_S)
    } else {
        0.0
    };
    let step_s = m
        .start
        .as_ref()
        .map(|s| s.t + crate::method::moves::LEAD_IN_S)
        .filter(|s| *s <= window[0])
        .unwrap_or(window[0]);
    out.push((
        window[1] + watched_s,
        Marker::MoveDone {
            from_deg: m.start.as_ref().map(|s| s.from_deg.to_vec()),
            to_deg: end.to_deg.to_vec(),
            shaper: m
                .start
                .as_ref()
                .and_then(|s| s.shaper)
                .and_then(|i| Shaper::new(i.to_vec()).ok()),
            kind: m
                .start
                .as_ref()
                .and_then(|s| s.shaper_type)
                .and_then(|k| k.parse().ok()),
            window,
            window_s: end.window_s,
            watched_s,
            step_s,
        },
    ));
}

/// A survey: busy from its start, each node on its grid as it was measured, the map once every
/// node is in, or the stop that cut it short. A survey without a grid (older files) or over
/// more nodes than a replay rebuilds is not replayed.
fn survey_markers(s: &episodes::Survey, out: &mut Vec<(f64, Marker)>) {
    let Some(grid_deg) = s.grid_deg else { return };
    // A grid from a file: its size is checked before its nodes are listed.
    let size = grid_deg
        .iter()
        .try_fold(1usize, |n, axis| n.checked_mul(axis.len()));
    if size.is_none_or(|n| n > MAX_SURVEY_NODES) {
        out.push((
            s.t,
            Marker::Warning(format!(
                "replay: a survey over more than {MAX_SURVEY_NODES} nodes is not rebuilt"
            )),
        ));
        return;
    }
    out.push((s.t, Marker::SurveyStart(grid_deg.to_vec())));
    out.push((s.t, Marker::Busy("survey".into())));
    let points = grid_points(grid_deg);
    let mut done = 0;
    for node in &s.nodes {
        let Some(index) = points.iter().position(|p| p == node.pose_deg) else {
            continue;
        };
        out.push((
            node.window_s[1],
            Marker::Node {
                done,
                total: points.len(),
                index,
                pose_deg: node.pose_deg.to_vec(),
                from_deg: node.from_deg.to_vec(),
                window: node.window_s,
            },
        ));
        done += 1;
    }
    if s.is_complete() {
        let last = s.nodes.last().map_or(s.t, |n| n.window_s[1]);
        out.push((
            last,
            Marker::SurveyDone {
                axes: grid_deg.to_vec(),
            },
        ));
    } else if let Some((t, false)) = s.ended {
        out.push((t, Marker::Stopped));
    }
}

/// A pose as the replay's messages and the report write it: `(45°, 45°)`.
pub(crate) fn pose(deg: &[f64]) -> String {
    let parts: Vec<String> = deg.iter().map(|d| format!("{d:.0}°")).collect();
    format!("({})", parts.join(", "))
}

/// Turns a recording's markers into the events the live session sent: each window analysed
/// again from its samples, the survey's map rebuilt from its nodes.
struct Rebuild {
    profile: Profile,
    sample_rate_hz: f64,
    /// Modes found at each node of the survey under way.
    found: Vec<Vec<Mode>>,
}

impl Rebuild {
    fn new(recording: &Recording, profile: Profile) -> Rebuild {
        Rebuild {
            sample_rate_hz: recording.sample_rate_hz().unwrap_or(profile.imu.rate_hz),
            profile,
            found: Vec::new(),
        }
    }

    /// What the live session sent when `marker` happened.
    fn events(&mut self, recording: &Recording, marker: Marker) -> Vec<Event> {
        let mut out = Vec::new();
        let analysis = self.profile.analysis_config();
        match marker {
            Marker::Busy(what) => out.push(Event::Busy(what)),
            Marker::SurveyStart(grid) => out.push(Event::SurveyStarted(grid)),
            Marker::Stopped => out.push(Event::Stopped),
            Marker::Warning(w) => out.push(Event::Error(WorkerError::Replay(w))),
            Marker::MoveDone {
                from_deg,
                to_deg,
                shaper,
                kind,
                window,
                window_s,
                watched_s,
                step_s,
            } => {
                let record = MoveRecord {
                    start_s: step_s,
                    command_end_s: window[0],
                    samples: recording.window(window[0], window[1]).to_vec(),
                };
                let to: Vec<f64> = to_deg.iter().map(|d| d.to_radians()).collect();
                let mut done = outcome(
                    &record,
                    &to,
                    (kind, shaper.as_ref()),
                    &self.profile,
                    self.sample_rate_hz,
                );
                // The window starts after the command: its first sample is not where the
                // move began.
                if let Some(from) = from_deg {
                    done.from_deg = from;
                }
                // The watch past the window, step by step as it ran live.
                let watch = recording.window(window[0], window[1] + watched_s);
                let steps = (watched_s / crate::method::moves::WATCH_STEP_S).round() as usize;
                if let Some((k, found)) = (1..=steps).find_map(|k| {
                    let watched = k as f64 * crate::method::moves::WATCH_STEP_S;
                    crate::method::moves::settle_in_watch(
                        watch,
                        &record,
                        window_s,
                        watched,
                        self.sample_rate_hz,
                        &analysis,
                    )
                    .map(|found| (watched, found))
                }) {
                    found.apply(&mut done.residual, k);
                }
                out.push(Event::MoveDone(Box::new(done)));
                out.push(Event::Idle);
            }
            Marker::Node {
                done,
                total,
                index,
                pose_deg,
                from_deg,
                window,
            } => {
                let samples = recording.window(window[0], window[1]);
                let found = measure_window(samples, self.sample_rate_hz, &analysis)
                    .0
                    .modes;
                if done == 0 {
                    self.found = vec![Vec::new(); total];
                }
                if let Some(slot) = self.found.get_mut(index) {
                    *slot = found.clone();
                }
                out.push(Event::SurveyNode(NodeDone {
                    done,
                    total,
                    index,
                    pose_deg,
                    from_deg,
                    found,
                    window_s: window,
                    lossy: None,
                }));
            }
            Marker::SurveyDone { axes } => {
                let found = std::mem::take(&mut self.found);
                if !crate::map::is_remeasure(&axes) {
                    match map_of(
                        &self.profile,
                        &axes,
                        &found,
                        self.sample_rate_hz,
                        "survey (replayed)".into(),
                    ) {
                        Ok(map) => out.push(Event::SurveyDone(Box::new(map))),
                        Err(e) => out.push(Event::Error(WorkerError::ReplaySurvey(e))),
                    }
                }
                out.push(Event::Idle);
            }
        }
        out
    }
}

/// Every result a recording holds (moves, survey nodes, maps, warnings), as the events the
/// live session sent, in order: what a replay shows, without the samples or the waiting.
pub fn results(recording: &Recording, profile: Profile) -> Vec<Event> {
    let mut rebuild = Rebuild::new(recording, profile);
    markers(recording)
        .into_iter()
        .flat_map(|(_, marker)| rebuild.events(recording, marker))
        .collect()
}

/// The player: the recording, where the playback is, and the survey it is rebuilding.
struct Player {
    recording: Recording,
    rebuild: Rebuild,
    markers: Vec<(f64, Marker)>,
    next_marker: usize,
    next_sample: usize,
    t: f64,
    speed: usize,
    paused: bool,
    events: Sender<Event>,
    /// Raised by the workbench's shutdown: stop at the next step, whatever is queued.
    stop: Arc<AtomicBool>,
}

impl Worker {
    /// Plays `recording` back to the workbench as if it ran live; moves are refused.
    pub fn spawn_replay(recording: Recording, profile: Profile) -> std::io::Result<Self> {
        let (commands, command_rx) = bounded(16);
        let (event_tx, events) = bounded(256);
        let rebuild = Rebuild::new(&recording, profile);
        let markers = markers(&recording);
        let t = recording.samples.first().map_or(0.0, |s| s.t);
        let stop = Arc::new(AtomicBool::new(false));
        let player = Player {
            recording,
            rebuild,
            markers,
            next_marker: 0,
            next_sample: 0,
            t,
            speed: 0,
            paused: false,
            events: event_tx,
            stop: stop.clone(),
        };
        let handle = std::thread::Builder::new()
            .name("quell-replay".into())
            .spawn(move || player.run(command_rx))?;
        Ok(Worker::from_thread(commands, events, stop, handle))
    }
}

/// Wall time between playback steps.
const TICK: Duration = Duration::from_millis(20);

/// Rig time per step at `Speed::Max`, s.
const MAX_STEP_S: f64 = 2.0;

impl Player {
    fn end_s(&self) -> f64 {
        self.recording.samples.last().map_or(0.0, |s| s.t)
    }

    fn finished(&self) -> bool {
        self.next_sample >= self.recording.samples.len() && self.next_marker >= self.markers.len()
    }

    fn status(&self) -> ReplayStatus {
        ReplayStatus {
            t: self.t.min(self.end_s()),
            end_s: self.end_s(),
            speed: SPEEDS[self.speed],
            paused: self.paused,
            finished: self.finished(),
        }
    }

    fn run(mut self, commands: Receiver<Command>) {
        let mut last_status = None;
        let mut last_tick = Instant::now();
        loop {
            if self.stopping() {
                return;
            }
            match commands.recv_timeout(TICK.saturating_sub(last_tick.elapsed())) {
                Ok(Command::Quit) | Err(RecvTimeoutError::Disconnected) => return,
                Ok(Command::Playback(p)) => self.playback(p),
                Ok(Command::Stop) => self.paused = true,
                // A replay records nothing: it has no map of its own to note.
                Ok(Command::NoteMap(_)) => {}
                Ok(Command::Record(_) | Command::RecordNew) => {
                    self.send(Event::Error(WorkerError::AlreadyRecording))
                }
                Ok(
                    Command::Move { .. }
                    | Command::Home { .. }
                    | Command::Measure { .. }
                    | Command::Survey(_),
                ) => self.send(Event::Error(WorkerError::NoArm)),
                Err(RecvTimeoutError::Timeout) => {
                    let wall = last_tick.elapsed().as_secs_f64();
                    last_tick = Instant::now();
                    if !self.paused {
                        let step = match SPEEDS[self.speed] {
                            Speed::Times(x) => wall * x,
                            Speed::Max => MAX_STEP_S,
                        };
                        if !self.play_to(self.t + step) {
                            return;
                        }
                    }
                }
            }
            let status = self.status();
            // A status the full channel refused is sent again at the next tick.
            if last_status.as_ref() != Some(&status)
                && self.events.try_send(Event::Replay(status.clone())).is_ok()
            {
                last_status = Some(status);
            }
        }
    }

    fn playback(&mut self, p: Playback) {
        match p {
            Playback::TogglePause => self.paused = !self.paused,
            Playback::Faster => self.speed = (self.speed + 1).min(SPEEDS.len() - 1),
            Playback::Slower => self.speed = self.speed.saturating_sub(1),
            Playback::Step => {
                self.paused = true;
                let next = self
                    .markers
                    .iter()
                    .skip(self.next_marker)
                    .find(|(_, m)| is_result(m))
                    .map_or(self.end_s(), |(at, _)| *at);
                self.play_to(next);
            }
            Playback::Back => {
                self.paused = true;
                // The results shown so far; back to the one before the last (the start when
                // there is none).
                let shown: Vec<f64> = self.markers[..self.next_marker]
                    .iter()
                    .filter(|(_, m)| is_result(m))
                    .map(|(at, _)| *at)
                    .collect();
                let to = match shown.as_slice() {
                    [.., before, _] => *before,
                    _ => self.start_s(),
                };
                self.rewind_to(to);
            }
            Playback::Restart => {
                self.paused = true;
                self.rewind_to(self.start_s());
            }
        }
    }

    fn start_s(&self) -> f64 {
        self.recording.samples.first().map_or(0.0, |s| s.t)
    }

    /// Forgets what was shown and plays again from the start to rig time `to`, at once.
    fn rewind_to(&mut self, to: f64) {
        self.rebuild.found.clear();
        self.next_marker = 0;
        self.next_sample = 0;
        self.t = self.start_s();
        if self.deliver(Event::ReplayRestart) {
            self.play_to(to);
        }
    }

    fn stopping(&self) -> bool {
        self.stop.load(Ordering::SeqCst)
    }

    /// Sends the samples and markers up to rig time `until`; false when the workbench is gone
    /// or shutting down.
    fn play_to(&mut self, until: f64) -> bool {
        loop {
            if self.stopping() {
                return false;
            }
            let marker_at = self.markers.get(self.next_marker).map(|(at, _)| *at);
            let stop = marker_at.filter(|at| *at <= until).unwrap_or(until);
            let samples = &self.recording.samples;
            let end =
                self.next_sample + samples[self.next_sample..].partition_point(|s| s.t <= stop);
            if end > self.next_sample {
                let batch = samples[self.next_sample..end].to_vec();
                self.next_sample = end;
                // Blocking: a replay drops nothing; the workbench drains every frame (and a
                // shutdown both drains and raises the flag that ends the wait).
                if !self.deliver(Event::Samples(batch)) {
                    return false;
                }
            }
            self.t = self.t.max(stop);
            match marker_at {
                Some(at) if at <= until => {
                    let (_, marker) = self.markers[self.next_marker].clone();
                    self.next_marker += 1;
                    self.emit(marker);
                }
                _ => return true,
            }
        }
    }

    fn emit(&mut self, marker: Marker) {
        for event in self.rebuild.events(&self.recording, marker) {
            self.send(event);
        }
    }

    fn send(&self, event: Event) {
        let _ = self.deliver(event);
    }

    /// Sends one event, waiting while the workbench is behind; false when it is gone or
    /// shutting down (the event is then dropped: nobody will read it).
    fn deliver(&self, event: Event) -> bool {
        let mut event = event;
        loop {
            match self.events.send_timeout(event, TICK) {
                Ok(()) => return true,
                Err(SendTimeoutError::Disconnected(_)) => return false,
                Err(SendTimeoutError::Timeout(_)) if self.stopping() => return false,
                Err(SendTimeoutError::Timeout(e)) => event = e,
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::method::moves::MoveSpec;
    use crate::recording::Recorder;
    use crate::rig::recorded::Recorded;
    use crate::rig::sim::SimRig;
    use crate::rig::{Pace, Rig};

    /// A raw move, a shaped one and a 2 × 2 survey, recorded.
    fn session(path: &std::path::Path) -> (Profile, Vec<crate::workbench::worker::MoveOutcome>) {
        let profile = Profile::resolve(Some("sim")).unwrap();
        let rig = SimRig::new(&profile, Pace::AsFastAsPossible).unwrap();
        let recorder = Recorder::create(path, "sim", &profile.source, rig.sample_rate_hz());
        let mut rig = Recorded::new(rig, Some(recorder.unwrap()));
        let shaper = crate::shaping::design::zv(2.0, 0.0).unwrap();
        let mut live = Vec::new();
        for shaper in [None, Some(shaper)] {
            let spec = MoveSpec {
                from: vec![0.0, 0.0],
                to: vec![0.5, 0.5],
                shaper: shaper.clone(),
                window_s: 2.0,
                control_rate_hz: 200.0,
                limits: None,
            };
            let record = crate::method::moves::execute(&mut rig, &spec).unwrap();
            let fs = rig.sample_rate_hz();
            live.push(outcome(
                &record,
                &spec.to,
                (None, shaper.as_ref()),
                &profile,
                fs,
            ));
        }
        // Raw to pose C: its settling time is watched past the window.
        let spec = MoveSpec {
            from: vec![0.0, 0.0],
            to: [75.0f64, 60.0].map(f64::to_radians).to_vec(),
            shaper: None,
            window_s: 4.0,
            control_rate_hz: 200.0,
            limits: None,
        };
        let analysis = profile.analysis_config();
        let m = crate::method::moves::execute_measured(
            &mut rig,
            &spec,
            &analysis,
            &mut crate::method::moves::Unwatched,
        )
        .unwrap();
        assert!(m.residual.settle_watched_s.is_some());
        let fs = rig.sample_rate_hz();
        let mut watched = outcome(&m.record, &spec.to, (None, None), &profile, fs);
        watched.residual = m.residual;
        live.push(watched);
        let grid = vec![vec![30.0, 60.0], vec![30.0, 60.0]];
        let plan = crate::method::survey::SurveyPlan::from_profile(&profile, Some(grid));
        crate::method::survey::run(&mut rig, &plan, |_| {}).unwrap();
        rig.finish().unwrap().unwrap();
        (profile, live)
    }

    #[test]
    fn a_replay_sends_what_the_live_session_showed() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("s.mcap");
        let (profile, live) = session(&path);
        let recording = Recording::read(&path).unwrap();
        let samples = recording.samples.len();
        let mut worker = Worker::spawn_replay(recording, profile.clone()).unwrap();
        worker
            .commands
            .send(Command::Playback(Playback::Faster))
            .unwrap();
        for _ in 0..SPEEDS.len() {
            worker
                .commands
                .send(Command::Playback(Playback::Faster))
                .unwrap();
        }
        worker
            .commands
            .send(Command::Move(Box::new(crate::method::plan::raw_to(
                &profile,
                &[0.1f64.to_degrees(), 0.1f64.to_degrees()],
            ))))
            .unwrap();
        let (mut moves, mut nodes, mut map, mut seen, mut refused) = (vec![], 0, None, 0, false);
        let deadline = Instant::now() + Duration::from_secs(60);
        while Instant::now() < deadline {
            match worker.events.recv_timeout(Duration::from_secs(5)) {
                Ok(Event::Samples(s)) => seen += s.len(),
                Ok(Event::MoveDone(m)) => moves.push(*m),
                Ok(Event::SurveyNode(_)) => nodes += 1,
                Ok(Event::SurveyDone(m)) => map = Some(*m),
                Ok(Event::Error(e)) => refused |= e.to_string().contains("not sent anywhere"),
                Ok(Event::Replay(s)) if s.finished => break,
                Ok(_) => {}
                Err(_) => break,
            }
        }
        worker.shutdown().unwrap();
        assert!(refused, "a move in a replay is refused");
        assert_eq!(seen, samples, "every sample, none dropped");
        assert_eq!(moves.len(), 3);
        for (replayed, live) in moves.iter().zip(&live) {
            assert_eq!(replayed.shaped, live.shaped);
            // Settling times count from the step, and a watch past the window replays too
            // (the recording rounds joint angles, which the tilt correction reads).
            assert_eq!(
                replayed.residual.settle_watched_s,
                live.residual.settle_watched_s
            );
            let (r, l) = (replayed.residual.settle_s, live.residual.settle_s);
            assert!(
                r.zip(l).map_or(r == l, |(r, l)| (r - l).abs() < 0.05),
                "replayed {r:?} s, live {l:?} s"
            );
            assert_eq!(replayed.residual.modes, live.residual.modes, "bit for bit");
            assert_eq!(replayed.window, live.window);
            assert_eq!(
                replayed.analysis.as_ref().map(|a| &a.spectrum.amplitude),
                live.analysis.as_ref().map(|a| &a.spectrum.amplitude)
            );
        }
        assert_eq!(nodes, 4);
        assert_eq!(map.expect("the survey's map").nodes().len(), 4);
    }

    #[test]
    fn a_shutdown_ends_a_replay_blocked_on_a_full_event_channel() {
        // The bundled survey at its own pace: a batch and a status every tick, thousands over
        // its length, more than the channel holds however loaded the machine (at 16× a loaded
        // machine's fewer, longer ticks could end the replay in fewer events than that).
        let file = concat!(env!("CARGO_MANIFEST_DIR"), "/recordings/survey-3x3.mcap");
        let recording = Recording::read(std::path::Path::new(file)).unwrap();
        let profile = Profile::resolve(Some("sim")).unwrap();
        let worker = Worker::spawn_replay(recording, profile).unwrap();
        crate::workbench::worker::tests::until_full(&worker);
        let drained =
            crate::workbench::worker::tests::shut_down_or_hang(worker).expect("a clean shutdown");
        assert!(drained.len() >= 256, "{}", drained.len());
    }

    #[test]
    fn step_goes_to_the_next_result_and_pauses() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("s.mcap");
        let (profile, _) = session(&path);
        let mut worker = Worker::spawn_replay(Recording::read(&path).unwrap(), profile).unwrap();
        worker
            .commands
            .send(Command::Playback(Playback::Step))
            .unwrap();
        let deadline = Instant::now() + Duration::from_secs(20);
        let mut done = None;
        while Instant::now() < deadline && done.is_none() {
            if let Ok(Event::MoveDone(m)) = worker.events.recv_timeout(Duration::from_secs(5)) {
                done = Some(m);
            }
        }
        assert!(
            done.is_some_and(|m| !m.shaped),
            "the raw move's result first"
        );
        let status = loop {
            match worker.events.recv_timeout(Duration::from_secs(5)) {
                Ok(Event::Replay(s)) => break s,
                Ok(_) => {}
                Err(e) => panic!("{e}"),
            }
        };
        assert!(status.paused && !status.finished, "{status:?}");
        worker.shutdown().unwrap();
    }

    #[test]
    fn back_and_restart_play_the_session_again_up_to_where_they_go() {
        use crate::workbench::theme::{Palette, Theme};
        use crate::workbench::tui::app::App;
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("s.mcap");
        let (profile, _) = session(&path);
        let mut worker =
            Worker::spawn_replay(Recording::read(&path).unwrap(), profile.clone()).unwrap();
        let theme = Theme::resolve(Some("dark"), Palette::Indexed256).unwrap();
        let mut app = App::new(profile, theme, "replay".into(), None);
        // Each command, then every event until the player says where it paused: a status
        // paused at a new time comes once the command's events are all sent.
        let mut paused_at: Option<f64> = None;
        let mut ask = |app: &mut App, p: Playback| {
            worker.commands.send(Command::Playback(p)).unwrap();
            let deadline = Instant::now() + Duration::from_secs(120);
            loop {
                assert!(Instant::now() < deadline, "no pause after {p:?}");
                let Ok(e) = worker.events.recv_timeout(Duration::from_secs(5)) else {
                    continue;
                };
                let done = matches!(&e, Event::Replay(s) if s.paused && paused_at != Some(s.t));
                if let (Event::Replay(s), true) = (&e, done) {
                    paused_at = Some(s.t);
                }
                app.event(e);
                if done {
                    return app.history.moves().count();
                }
            }
        };
        assert_eq!(ask(&mut app, Playback::Step), 1, "the raw move");
        assert_eq!(ask(&mut app, Playback::Step), 2, "and the shaped one");
        let reduction = app.history.moves().last().unwrap().reduction_pct;
        assert!(reduction.is_some_and(|r| r > 50.0), "{reduction:?}");
        assert_eq!(ask(&mut app, Playback::Back), 1, "back to the raw move");
        assert!(app.history.moves().all(|m| m.chain.is_none()));
        assert_eq!(ask(&mut app, Playback::Restart), 0, "back to the start");
        assert!(
            app.rec
                .replay
                .as_ref()
                .is_some_and(|r| r.paused && r.t < 1.0)
        );
        assert_eq!(ask(&mut app, Playback::Step), 1);
        assert_eq!(ask(&mut app, Playback::Step), 2, "played again, the same");
        assert_eq!(app.history.moves().last().unwrap().reduction_pct, reduction);
        worker.shutdown().unwrap();
    }

    #[test]
    fn a_replayed_surveys_nodes_show_their_spectra_as_they_are_reached() {
        use crate::workbench::theme::{Palette, Theme};
        use crate::workbench::tui::app::App;
        let path =
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("recordings/survey-3x3.mcap");
        let recording = Recording::read(&path).unwrap();
        let (name, toml) = recording.profile().unwrap();
        let profile = Profile::parse(toml, name).unwrap();
        let mut worker = Worker::spawn_replay(recording, profile.clone()).unwrap();
        let theme = Theme::resolve(Some("dark"), Palette::Indexed256).unwrap();
        let mut app = App::new(profile, theme, "replay".into(), None);
        let mut shown = Vec::new();
        for _ in 0..2 {
            worker
                .commands
                .send(Command::Playback(Playback::Step))
                .unwrap();
            let deadline = Instant::now() + Duration::from_secs(120);
            loop {
                assert!(Instant::now() < deadline, "no node");
                let Ok(e) = worker.events.recv_timeout(Duration::from_secs(5)) else {
                    continue;
                };
                let node = matches!(e, Event::SurveyNode(_));
                app.event(e);
                if node {
                    break;
                }
            }
            shown.push(app.spectrum.view.as_ref().and_then(|v| v.pose_deg.clone()));
        }
        // Its first two nodes, each one's window in the spectrum pane as it is reached.
        assert_eq!(shown, [Some(vec![0.0, 0.0]), Some(vec![0.0, 45.0])]);
        worker.shutdown().unwrap();
    }

    #[test]
    fn moves_after_a_stopped_survey_still_replay() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("s.mcap");
        let profile = Profile::resolve(Some("sim")).unwrap();
        let rig = SimRig::new(&profile, Pace::AsFastAsPossible).unwrap();
        let recorder = Recorder::create(&path, "sim", &profile.source, rig.sample_rate_hz());
        let mut rig = Recorded::new(rig, Some(recorder.unwrap()));
        let grid = vec![vec![30.0, 60.0], vec![30.0, 60.0]];
        let plan = crate::method::survey::SurveyPlan::from_profile(&profile, Some(grid));
        let mut seen = 0;
        let stopped = crate::method::survey::run_observed(&mut rig, &plan, |_| {}, &mut |s| {
            seen += s.len();
            seen < 3000 // 15 s at 200 Hz: stopped in the second node
        });
        assert!(matches!(
            stopped,
            Err(crate::method::moves::MoveError::Stopped)
        ));
        let spec = MoveSpec {
            from: vec![0.0, 0.0],
            to: vec![0.5, 0.5],
            shaper: None,
            window_s: 2.0,
            control_rate_hz: 200.0,
            limits: None,
        };
        crate::method::moves::execute(&mut rig, &spec).unwrap();
        rig.finish().unwrap().unwrap();
        let recording = Recording::read(&path).unwrap();
        let last = recording.windows().pop().unwrap();
        assert!((last.0[0] - 0.5f64.to_degrees()).abs() < 1e-6, "{last:?}");
        let markers = markers(&recording);
        assert!(markers.iter().any(|(_, m)| matches!(m, Marker::Stopped)));
        assert!(matches!(markers.last(), Some((_, Marker::MoveDone { .. }))));
    }
}

/// Any recording the reader can hand over (the file is outside input): the player and the
/// workbench fed by it never panic, whatever its events say.
#[cfg(test)]
mod proptests {
    use super::*;
    use crate::recording::RecordEvent;
    use crate::rig::Sample;
    use crate::shaping::Impulse;
    use proptest::prelude::*;

    /// Angles from a small set, so that nodes and grids meet often; and some bad ones.
    fn angle() -> impl Strategy<Value = f64> {
        prop_oneof![
            4 => prop::sample::select(vec![0.0, 30.0, 45.0, 60.0, 90.0]),
            1 => prop::sample::select(vec![f64::NAN, -1e300, 1e300, f64::INFINITY]),
        ]
    }

    fn pose() -> impl Strategy<Value = Vec<f64>> {
        prop::collection::vec(angle(), 0..4)
    }

    fn time() -> impl Strategy<Value = f64> {
        prop_oneof![
            8 => 0.0..20.0f64,
            1 => prop::sample::select(vec![f64::NAN, -5.0, 1e12, f64::INFINITY]),
        ]
    }

    fn event() -> impl Strategy<Value = RecordEvent> {
        let impulses = prop::collection::vec(
            (time(), -2.0..2.0f64).prop_map(|(t, a)| Impulse { t, a }),
            0..4,
        );
        prop_oneof![
            (time(), pose(), pose(), prop::option::of(impulses)).prop_map(
                |(t, from_deg, to_deg, shaper)| RecordEvent::MoveStart {
                    t,
                    from_deg,
                    to_deg,
                    shaper,
                    shaper_type: None,
                }
            ),
            (time(), pose(), time(), time()).prop_map(|(t, to_deg, command_end_s, window_s)| {
                RecordEvent::MoveEnd {
                    t,
                    to_deg,
                    command_end_s,
                    window_s,
                }
            }),
            (time(), prop::collection::vec(pose(), 0..4))
                .prop_map(|(t, grid_deg)| RecordEvent::SurveyStart { t, grid_deg }),
            (time(), any::<bool>())
                .prop_map(|(t, completed)| RecordEvent::SurveyEnd { t, completed }),
            (time(), pose(), time(), time()).prop_map(|(t, pose_deg, a, b)| {
                RecordEvent::SurveyNode {
                    t,
                    pose_deg,
                    modes: Vec::new(),
                    window_s: [a, b],
                }
            }),
        ]
    }

    fn recording() -> impl Strategy<Value = Recording> {
        let samples = prop::collection::vec(
            (
                0.001..0.05f64,
                prop::array::uniform3(-20.0..20.0f64),
                pose(),
                prop::array::uniform2(-1.0..1.0f64),
            ),
            0..600,
        );
        let events = prop::collection::vec(event(), 0..16);
        (samples, events, any::<bool>()).prop_map(|(steps, events, truth)| {
            let mut t = 0.0;
            let samples = steps
                .into_iter()
                .map(|(dt, accel, joints, tip)| {
                    t += dt;
                    Sample {
                        t,
                        accel,
                        commanded: joints.clone(),
                        joints,
                        tip: truth.then_some(tip),
                    }
                })
                .collect();
            Recording {
                samples,
                events,
                warning: None,
            }
        })
    }

    /// Plays `recording` to its end on this thread; every event the workbench would get.
    fn play(recording: Recording) -> Vec<Event> {
        let profile = Profile::resolve(Some("sim")).unwrap();
        let (events, received) = crossbeam_channel::unbounded();
        let mut player = Player {
            rebuild: Rebuild::new(&recording, profile),
            markers: markers(&recording),
            recording,
            next_marker: 0,
            next_sample: 0,
            t: 0.0,
            speed: 0,
            paused: false,
            events,
            stop: Arc::new(AtomicBool::new(false)),
        };
        player.playback(Playback::Step);
        player.play_to(f64::INFINITY);
        assert!(player.finished(), "a replay always reaches its end");
        drop(player);
        received.try_iter().collect()
    }

    const ODD_FIXTURE: &str = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/fixtures/tui/odd-events.mcap"
    );

    /// Writes the committed fixture `tests/fixtures/tui/odd-events.mcap`: a real recording
    /// (the sim profile, 12 s of a ringing arm) whose events are what a damaged or foreign
    /// file may say. Run by hand: `cargo test --lib -- --ignored write_the_odd_events_fixture`.
    #[test]
    #[ignore]
    fn write_the_odd_events_fixture() {
        let profile = Profile::resolve(Some("sim")).unwrap();
        let path = std::path::Path::new(ODD_FIXTURE);
        let mut r =
            crate::recording::Recorder::create(path, "sim", &profile.source, 200.0).unwrap();
        let samples: Vec<Sample> = (0..2400)
            .map(|i| {
                let t = f64::from(i) / 200.0;
                let ring = (-0.3 * t).exp() * (2.0 * std::f64::consts::PI * 1.9 * t).sin();
                Sample {
                    t,
                    accel: [ring, 0.1 * ring, 9.81],
                    joints: vec![0.5, 0.5],
                    commanded: vec![0.5, 0.5],
                    tip: Some([0.01 * ring, 0.0]),
                }
            })
            .collect();
        r.samples(&samples).unwrap();
        let axis: Vec<f64> = (0..1000).map(f64::from).collect();
        let events = [
            // A move to no pose at all, its window inside the samples.
            RecordEvent::MoveStart {
                t: 0.5,
                from_deg: vec![],
                to_deg: vec![],
                shaper: None,
                shaper_type: None,
            },
            RecordEvent::MoveEnd {
                t: 1.0,
                to_deg: vec![],
                command_end_s: 1.0,
                window_s: 2.0,
            },
            // A shaped move whose impulses are no shaper, ending far past the recording.
            RecordEvent::MoveStart {
                t: 3.0,
                from_deg: vec![0.0; 5],
                to_deg: vec![1e300, -1e300],
                shaper: Some(vec![Impulse { t: -1.0, a: 7.0 }]),
                shaper_type: None,
            },
            RecordEvent::MoveEnd {
                t: 3.5,
                to_deg: vec![1e300],
                command_end_s: 3.5,
                window_s: 1e12,
            },
            // A survey over 10¹² nodes, with a node of it, and its end.
            RecordEvent::SurveyStart {
                t: 4.0,
                grid_deg: vec![axis; 4],
            },
            RecordEvent::SurveyNode {
                t: 5.0,
                pose_deg: vec![1.0, 2.0, 3.0, 4.0],
                modes: vec![],
                window_s: [6.0, 4.0],
            },
            RecordEvent::SurveyEnd {
                t: 6.0,
                completed: true,
            },
            // A node outside any survey, and a survey with an empty axis.
            RecordEvent::SurveyNode {
                t: 7.0,
                pose_deg: vec![],
                modes: vec![],
                window_s: [7.0, 8.0],
            },
            RecordEvent::SurveyStart {
                t: 8.0,
                grid_deg: vec![vec![], vec![45.0]],
            },
            RecordEvent::SurveyNode {
                t: 9.0,
                pose_deg: vec![45.0],
                modes: vec![],
                window_s: [8.0, 10.0],
            },
            RecordEvent::SurveyEnd {
                t: 10.0,
                completed: false,
            },
        ];
        for e in &events {
            r.event(e, e.t()).unwrap();
        }
        r.finish().unwrap();
    }

    #[test]
    fn the_odd_events_fixture_replays_into_the_workbench() {
        let recording = Recording::read(std::path::Path::new(ODD_FIXTURE)).unwrap();
        assert_eq!(recording.warning, None);
        assert!(recording.events.len() > 10, "{}", recording.events.len());
        let profile = Profile::resolve(Some("sim")).unwrap();
        let theme = crate::workbench::theme::Theme::resolve(
            Some("dark"),
            crate::workbench::theme::Palette::Indexed256,
        )
        .unwrap();
        let mut app = crate::workbench::tui::app::App::new(profile, theme, "replay".into(), None);
        let events = play(recording);
        assert!(
            events
                .iter()
                .any(|e| matches!(e, Event::Error(w) if w.to_string().contains("not rebuilt"))),
            "the huge survey is said to be skipped"
        );
        assert!(events.iter().any(|e| matches!(e, Event::MoveDone(_))));
        for e in events {
            app.event(e);
        }
        let backend = ratatui::backend::TestBackend::new(160, 48);
        let mut terminal = ratatui::Terminal::new(backend).unwrap();
        terminal
            .draw(|f| crate::workbench::tui::render(&app, f))
            .unwrap();
    }

    #[test]
    fn a_huge_survey_grid_is_refused_not_listed() {
        // 1000⁴ nodes would be an allocation abort if listed.
        let axis: Vec<f64> = (0..1000).map(f64::from).collect();
        let recording = Recording {
            samples: Vec::new(),
            events: vec![RecordEvent::SurveyStart {
                t: 0.0,
                grid_deg: vec![axis; 4],
            }],
            warning: None,
        };
        let events = play(recording);
        assert!(
            events
                .iter()
                .any(|e| matches!(e, Event::Error(w) if w.to_string().contains("not rebuilt"))),
            "{events:?}"
        );
    }

    proptest! {
        #![proptest_config(crate::testing::proptest_cases(48))]

        #[test]
        fn any_recording_replays_into_the_workbench_without_a_panic(recording in recording()) {
            let profile = Profile::resolve(Some("sim")).unwrap();
            let theme = crate::workbench::theme::Theme::resolve(Some("dark"), crate::workbench::theme::Palette::Indexed256)
                .unwrap();
            let mut app = crate::workbench::tui::app::App::new(profile, theme, "replay".into(), None);
            for event in play(recording) {
                app.event(event);
            }
            for (w, h) in [(160, 48), (80, 24)] {
                let backend = ratatui::backend::TestBackend::new(w, h);
                let mut terminal = ratatui::Terminal::new(backend).unwrap();
                terminal.draw(|f| crate::workbench::tui::render(&app, f)).unwrap();
            }
        }
    }
}
