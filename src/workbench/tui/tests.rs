//! Rendered frames, snapshot-tested from deterministic state: a seeded simulator run.

use ratatui::Terminal;
use ratatui::backend::TestBackend;
use ratatui::crossterm::event::{KeyCode, KeyEvent, KeyModifiers};

use super::app::{App, Pane, Route};
use super::keys::{Action, Scope};
use super::render;
use crate::map::FrequencyMap;
use crate::method::moves::{MoveSpec, execute};
use crate::method::survey::{SurveyPlan, run};
use crate::profile::Profile;
use crate::rig::sim::SimRig;
use crate::rig::{Pace, Rig};
use crate::schedule::chain_for;
use crate::workbench::theme::{Palette, Theme};
use crate::workbench::worker::{Event, outcome};

fn profile() -> Profile {
    Profile::resolve(Some("sim")).unwrap()
}

fn app() -> App {
    let theme = Theme::resolve(Some("dark"), Palette::Indexed256).unwrap();
    App::new(profile(), theme, "simulated flexible arm".into(), None)
}

fn screen(app: &App, width: u16, height: u16) -> String {
    let mut terminal = Terminal::new(TestBackend::new(width, height)).unwrap();
    terminal.draw(|f| render(app, f)).unwrap();
    format!("{}", terminal.backend())
}

fn key(app: &mut App, code: KeyCode) {
    app.key(KeyEvent::new(code, KeyModifiers::NONE));
}

/// A 3 × 3 survey of the simulated arm (seeded: the same map every run).
fn map() -> FrequencyMap {
    let p = profile();
    let plan =
        SurveyPlan::from_profile(&p, Some(vec![vec![0.0, 45.0, 90.0], vec![0.0, 45.0, 90.0]]));
    let mut rig = SimRig::new(&p, Pace::AsFastAsPossible).unwrap();
    run(&mut rig, &plan, |_| {}).unwrap().map
}

/// Raw, then shaped (from the map) moves to pose A, fed to the app as the worker would.
fn after_moves(app: &mut App) {
    let p = profile();
    let mut rig = SimRig::new(&p, Pace::AsFastAsPossible).unwrap();
    let to: Vec<f64> = app.jog.target_deg.iter().map(|d| d.to_radians()).collect();
    let chain = app.doc.map.as_ref().map(|m| {
        chain_for(m, &[0.0, 0.0], &app.jog.target_deg, &app.policy())
            .unwrap()
            .shaper
    });
    for shaper in [None, chain] {
        let spec = MoveSpec {
            from: vec![0.0, 0.0],
            to: to.clone(),
            shaper: shaper.clone(),
            window_s: 4.0,
            control_rate_hz: p.control.rate_hz,
            limits: None,
        };
        let record = execute(&mut rig, &spec).unwrap();
        app.event(Event::Samples(record.samples.clone()));
        let kind = shaper.as_ref().map(|_| p.shaping.kind);
        let o = outcome(
            &record,
            &to,
            (kind, shaper.as_ref()),
            &p,
            rig.sample_rate_hz(),
        );
        app.event(Event::MoveDone(Box::new(o)));
        if shaper.is_none() && app.doc.map.is_none() {
            break;
        }
    }
}

#[test]
fn a_fresh_workbench() {
    let app = app();
    insta::assert_snapshot!("fresh_160x48", screen(&app, 160, 48));
    insta::assert_snapshot!("fresh_80x24", screen(&app, 80, 24));
}

#[test]
fn too_small_a_terminal_says_so() {
    let text = screen(&app(), 60, 20);
    assert!(
        text.contains("needs a terminal of at least 80×24; this one is 60×20"),
        "{text}"
    );
}

#[test]
fn the_help_overlay_lists_every_key() {
    let mut app = app();
    key(&mut app, KeyCode::Char('?'));
    let text = screen(&app, 160, 48);
    for (k, _) in super::keys::help_lines() {
        assert!(
            text.contains(k.split_whitespace().next().unwrap()),
            "{k} missing"
        );
    }
    // The overlay's rows are the table's listed entries, in its order, and nothing else.
    let rows: Vec<&str> = text.lines().collect();
    let title = rows
        .iter()
        .position(|r| r.contains("Help: keys"))
        .expect("the help overlay");
    let lines: Vec<_> = super::keys::help_lines().collect();
    for (i, (k, what)) in lines.iter().enumerate() {
        let shown = format!(" {k:<16}{what}");
        let row = rows[title + 1 + i];
        assert!(
            row.contains(&format!("│{shown}")),
            "row {i}: {row} is not {k}"
        );
    }
    // Then what the symbols and colours mean.
    assert!(
        rows[title + 2 + lines.len()].contains("Symbols and colours"),
        "{text}"
    );
    insta::assert_snapshot!("help_160x48", text);
    key(&mut app, KeyCode::Esc);
    assert!(!app.view.help);
}

#[test]
fn the_help_fits_80x24_and_scrolls_to_its_end() {
    let mut app = app();
    app.view.screen = (80, 24);
    key(&mut app, KeyCode::Char('?'));
    let top = screen(&app, 80, 24);
    assert!(top.contains("scroll: lines 1–20 of"), "{top}");
    insta::assert_snapshot!("help_80x24", top);
    // Every line of the overlay lies inside the screen, none cut by its frame.
    for row in top.lines().filter(|r| r.contains("│ ")) {
        assert!(row.trim_end_matches('"').ends_with('│'), "{row}");
    }
    // Page by page, every line of the help comes into view.
    let mut seen = top.clone();
    for _ in 0..5 {
        key(&mut app, KeyCode::PageDown);
        seen.push_str(&screen(&app, 80, 24));
    }
    for (k, _) in super::keys::help_lines() {
        assert!(seen.contains(&format!("│ {k:<16}")), "{k} never shown");
    }
    key(&mut app, KeyCode::End);
    let end = screen(&app, 80, 24);
    assert!(end.contains("status bar"), "{end}");
    insta::assert_snapshot!("help_80x24_end", end);
    // Past the end it stays at the end; one up and it moves; Home goes back to the top.
    key(&mut app, KeyCode::Down);
    assert_eq!(screen(&app, 80, 24), end);
    key(&mut app, KeyCode::Up);
    assert_ne!(screen(&app, 80, 24), end);
    key(&mut app, KeyCode::Home);
    assert_eq!(screen(&app, 80, 24), top);
}

#[test]
fn a_survey_in_progress() {
    let mut app = app();
    let p = profile();
    let plan = SurveyPlan::from_profile(&p, None);
    app.event(Event::Busy("survey".into()));
    let mut rig = SimRig::new(&p, Pace::AsFastAsPossible).unwrap();
    let mut events = Vec::new();
    let mut short = plan.clone();
    // The first two nodes of the 4 × 4 grid (row-major, joint 2 fastest).
    short.grid_deg = vec![vec![0.0], vec![0.0, 30.0]];
    run(&mut rig, &short, |n| events.push(n.clone())).unwrap();
    for mut n in events {
        n.total = 16;
        app.event(Event::SurveyNode(n));
    }
    app.view.focus = Pane::Map;
    insta::assert_snapshot!("survey_160x48", screen(&app, 160, 48));
}

#[test]
fn a_finished_map_and_a_jog_result() {
    let mut app = app();
    app.event(Event::SurveyDone(Box::new(map())));
    after_moves(&mut app);
    let text = screen(&app, 160, 48);
    assert!(text.contains("reduction at this target"), "{text}");
    insta::assert_snapshot!("jog_result_160x48", text);
    app.view.focus = Pane::Map;
    insta::assert_snapshot!("map_80x24", screen(&app, 80, 24));
    app.view.focus = Pane::Spectrum;
    insta::assert_snapshot!("spectrum_80x24", screen(&app, 80, 24));
    app.view.focus = Pane::Imu;
    insta::assert_snapshot!("imu_80x24", screen(&app, 80, 24));
    app.view.focus = Pane::Jog;
    insta::assert_snapshot!("jog_80x24", screen(&app, 80, 24));
}

#[test]
fn auto_shows_each_modes_choice_in_the_jog_pane() {
    let mut app = app();
    app.event(Event::SurveyDone(Box::new(map())));
    app.view.focus = Pane::Jog;
    // From ZVD (the default) through EI and MZV to auto.
    for _ in 0..3 {
        key(&mut app, KeyCode::Char('t'));
    }
    assert_eq!(app.jog.kind, crate::schedule::ShaperType::Auto);
    let text = screen(&app, 160, 48);
    assert!(text.contains("shaped (auto)"), "{text}");
    let chosen = text.lines().filter(|l| l.contains(" within ")).count();
    assert_eq!(chosen, 2, "a choice per mode: {text}");
}

#[test]
fn keys_do_what_the_help_says() {
    let mut app = app();
    key(&mut app, KeyCode::Char('c'));
    assert_eq!(app.jog.target_deg, vec![75.0, 60.0]);
    assert_eq!(app.view.focus, Pane::Jog);
    key(&mut app, KeyCode::Up);
    assert_eq!(app.jog.target_deg, vec![76.0, 60.0]);
    app.key(KeyEvent::new(KeyCode::Down, KeyModifiers::SHIFT));
    assert_eq!(app.jog.target_deg, vec![66.0, 60.0]);
    key(&mut app, KeyCode::Char('s'));
    assert!(!app.jog.shaped);
    key(&mut app, KeyCode::Enter);
    assert!(matches!(
        app.outbox.pop(),
        Some(crate::workbench::worker::Command::Move(p)) if p.spec.shaper.is_none()
    ));
    key(&mut app, KeyCode::Char('s'));
    key(&mut app, KeyCode::Enter);
    assert!(app.outbox.is_empty(), "no map, no shaped move");
    assert!(app.message.contains("no map yet"), "{}", app.message);
    key(&mut app, KeyCode::Char('t'));
    assert_eq!(
        app.jog.kind,
        crate::schedule::ShaperType::Fixed(crate::shaping::ShaperKind::Ei)
    );
    key(&mut app, KeyCode::Tab);
    assert_eq!(app.view.focus, Pane::History);
    key(&mut app, KeyCode::Tab);
    assert_eq!(app.view.focus, Pane::Imu);
    key(&mut app, KeyCode::Char('S'));
    assert!(matches!(
        app.outbox.pop(),
        Some(crate::workbench::worker::Command::Survey(_))
    ));
    key(&mut app, KeyCode::Char(' '));
    assert!(matches!(
        app.outbox.pop(),
        Some(crate::workbench::worker::Command::Stop)
    ));
    // The worker names the file when the recording starts: the key creates none.
    let before = std::fs::read_dir("recordings").map_or(0, |d| d.count());
    key(&mut app, KeyCode::Char('r'));
    assert!(matches!(
        app.outbox.pop(),
        Some(crate::workbench::worker::Command::RecordNew)
    ));
    assert_eq!(
        std::fs::read_dir("recordings").map_or(0, |d| d.count()),
        before
    );
    app.event(Event::Recording(Some("recordings/x.mcap".into())));
    assert!(app.rec.active && screen(&app, 160, 48).contains("● rec"));
    key(&mut app, KeyCode::Char('r'));
    assert!(matches!(
        app.outbox.pop(),
        Some(crate::workbench::worker::Command::Record(None))
    ));
    key(&mut app, KeyCode::Char('q'));
    assert!(app.quit);
}

/// The state in which a binding of `scope` acts (a pending question, the help overlay, a
/// replay, or the focused pane).
fn app_in(scope: Scope) -> App {
    let mut app = app();
    match scope {
        Scope::Question => {
            app.confirm_motion = true;
            key(&mut app, KeyCode::Char('h'));
            assert!(app.ask.is_some(), "h asks first on hardware");
        }
        Scope::Help => app.view.help = true,
        Scope::Replay => app.replaying(crate::workbench::worker::ReplayStatus {
            t: 0.0,
            end_s: 10.0,
            speed: crate::workbench::worker::Speed::Times(1.0),
            paused: false,
            finished: false,
        }),
        Scope::Pane(pane) => app.view.focus = pane,
        Scope::Always | Scope::Global => {}
    }
    app
}

#[test]
fn every_binding_dispatches_to_its_action() {
    for b in super::keys::bindings() {
        for &code in b.codes {
            let event = KeyEvent::new(code, b.needs);
            let expected = match b.scope {
                Scope::Pane(_) => Route::Pane(Some(b.action)),
                _ => Route::Act(b.action),
            };
            assert_eq!(app_in(b.scope).route(event), expected, "{code:?} in {b:?}");
            match b.scope {
                // Ahead of everything: a question, the help overlay, a replay, any pane.
                Scope::Always => {
                    for scope in [Scope::Question, Scope::Help, Scope::Replay] {
                        assert_eq!(app_in(scope).route(event), expected, "{code:?} {scope:?}");
                    }
                    let mut small = app();
                    small.view.screen = (40, 10);
                    assert_eq!(small.route(event), expected, "{code:?} too small");
                }
                // In every pane.
                Scope::Global => {
                    for pane in Pane::ALL {
                        let app = app_in(Scope::Pane(pane));
                        assert_eq!(app.route(event), expected, "{code:?} in {pane:?}");
                    }
                }
                _ => {}
            }
            // And the key does it: a question is answered, the overlay closed.
            let mut app = app_in(b.scope);
            app.key(event);
            match b.action {
                Action::Answer => assert!(app.ask.is_none()),
                Action::CloseHelp => assert!(!app.view.help),
                Action::Help => assert!(app.view.help),
                _ => {}
            }
        }
    }
}

#[test]
fn only_the_table_routes_keys() {
    let bound = |code: KeyCode| super::keys::bindings().any(|b| b.codes.contains(&code));
    for code in [
        KeyCode::Char('k'),
        KeyCode::Char('Q'),
        KeyCode::F(1),
        KeyCode::Insert,
    ] {
        assert!(!bound(code));
        for pane in Pane::ALL {
            assert_eq!(
                app_in(Scope::Pane(pane)).route(KeyEvent::from(code)),
                Route::Pane(None)
            );
        }
        assert_eq!(
            app_in(Scope::Help).route(KeyEvent::from(code)),
            Route::Nothing
        );
    }
    // A too-small terminal: only q and space act (the global Quit and Stop).
    let mut small = app();
    small.view.screen = (40, 10);
    for b in super::keys::bindings().filter(|b| b.scope == Scope::Global) {
        let route = small.route(KeyEvent::new(b.codes[0], b.needs));
        match b.action {
            Action::Quit | Action::Stop => assert_eq!(route, Route::Act(b.action)),
            _ => assert_eq!(route, Route::TooSmall, "{b:?}"),
        }
    }
}

#[test]
fn traces_take_samples_without_allocating() {
    let mut trace = super::app::Trace::new(100);
    for i in 0..1000 {
        let before = trace.since(f64::NEG_INFINITY).as_ptr();
        trace.push(i as f64, 0.0);
        if i > 200 {
            assert_eq!(
                before,
                trace.since(f64::NEG_INFINITY).as_ptr(),
                "moved at {i}"
            );
        }
    }
    assert!(trace.since(f64::NEG_INFINITY).len() <= 200);
}

#[test]
fn remeasuring_a_node_updates_only_that_node_and_picks_refine() {
    let mut app = app();
    let survey_map = map();
    app.event(Event::SurveyDone(Box::new(survey_map.clone())));
    app.view.focus = Pane::Map;
    key(&mut app, KeyCode::Right);
    key(&mut app, KeyCode::Up);
    assert_eq!(app.selected_node(), 4);
    key(&mut app, KeyCode::Enter);
    let Some(crate::workbench::worker::Command::Survey(plan)) = app.outbox.pop() else {
        panic!("no survey sent")
    };
    assert_eq!(plan.grid_deg, vec![vec![45.0], vec![45.0]]);
    let mut rig = SimRig::new(&profile(), Pace::AsFastAsPossible).unwrap();
    let one = run(&mut rig, &plan, |_| {}).unwrap().map;
    app.event(Event::SurveyDone(Box::new(one.clone())));
    let now = app.doc.map.as_ref().unwrap();
    assert_eq!(now.nodes().len(), 9);
    assert_eq!(now.node(4), one.node(0));
    assert_eq!(now.node(0), survey_map.node(0));

    // A pick: the cursor's frequency, refined, into mode 1 of the selected node.
    after_moves(&mut app);
    app.view.focus = Pane::Spectrum;
    key(&mut app, KeyCode::Enter);
    assert!(app.message.contains("set to"), "{}", app.message);
    let picked = app.doc.map.as_ref().unwrap().node(4)[0].unwrap();
    assert!((picked.freq_hz - 1.78).abs() < 0.05, "{picked:?}");
}

#[test]
fn the_rolling_spectrum_follows_the_live_samples() {
    let mut app = app();
    app.view.focus = Pane::Spectrum;
    key(&mut app, KeyCode::Char('w'));
    assert!(app.spectrum.rolling);
    let p = profile();
    let mut rig = SimRig::new(&p, Pace::AsFastAsPossible).unwrap();
    rig.command(&[0.6, 0.6]).unwrap();
    let mut samples = Vec::new();
    rig.advance(5.0, &mut samples).unwrap();
    app.event(Event::Samples(samples));
    let view = app.spectrum.view.as_ref().expect("a rolling spectrum");
    assert!(!view.modes.is_empty());
    let text = screen(&app, 160, 48);
    assert!(text.contains("Spectrum (rolling)"), "{text}");
}

#[test]
fn ctrl_z_suspends_from_anywhere_and_z_still_maximises() {
    let mut a = app();
    a.key(KeyEvent::new(KeyCode::Char('z'), KeyModifiers::CONTROL));
    assert!(a.suspend && !a.view.maximized && a.outbox.is_empty());
    a.suspend = false;
    key(&mut a, KeyCode::Char('?'));
    a.key(KeyEvent::new(KeyCode::Char('z'), KeyModifiers::CONTROL));
    assert!(a.suspend, "the help overlay does not swallow Ctrl-Z");
    key(&mut a, KeyCode::Esc);
    key(&mut a, KeyCode::Char('z'));
    assert!(a.view.maximized);
}

#[test]
fn a_rig_fault_is_kept_and_shown() {
    let mut a = app();
    let lost = crate::rig::RigError::Port(crate::rig::dynamixel::BusError::Io {
        port: "/dev/ttyUSB0".into(),
        detail: "the port is gone".into(),
    });
    a.event(Event::Fault(lost.into()));
    a.event(Event::Fault(
        crate::method::moves::MoveError::NoArrival(10.0).into(),
    ));
    assert_eq!(
        a.fault.as_deref(),
        Some("serial port /dev/ttyUSB0: the port is gone")
    );
    assert!(a.message.contains("the rig failed"), "{}", a.message);
}

/// A workbench on the bench profile (a hardware rig), with a map.
fn hardware_app() -> App {
    let theme = Theme::resolve(Some("dark"), Palette::Indexed256).unwrap();
    let bench = Profile::resolve(Some("bench")).unwrap();
    App::new(bench, theme, "bench".into(), Some(map()))
}

#[test]
fn on_hardware_h_s_m_and_a_node_measure_ask_first_and_only_y_goes() {
    let mut app = hardware_app();
    assert!(app.confirm_motion);
    for (k, says) in [
        ('h', "moves slowly to (0°, 0°)"),
        ('S', "visits 16 nodes over 0–90° × 0–90°"),
        ('m', "raw move to (45°, 45°)"),
    ] {
        key(&mut app, KeyCode::Char(k));
        assert!(app.outbox.is_empty(), "{k} moved unasked");
        let ask = app.ask.as_ref().expect("a question");
        assert!(ask.question.contains(says), "{k}: {}", ask.question);
        key(&mut app, KeyCode::Char('n'));
        assert!(app.outbox.is_empty() && app.ask.is_none());
        assert!(app.message.contains("cancelled"), "{}", app.message);
    }
    key(&mut app, KeyCode::Char('h'));
    // The question stays in the status bar whatever the worker says meanwhile.
    app.event(Event::Error(crate::workbench::worker::WorkerError::Busy));
    let shown = screen(&app, 160, 48);
    assert!(shown.contains("home: the arm moves slowly"), "{shown}");
    key(&mut app, KeyCode::Char('y'));
    assert!(matches!(
        app.outbox.as_slice(),
        [crate::workbench::worker::Command::Home { to }] if to == &vec![0.0, 0.0]
    ));
    app.outbox.clear();
    app.view.focus = Pane::Map;
    key(&mut app, KeyCode::Right);
    key(&mut app, KeyCode::Enter);
    assert!(app.outbox.is_empty() && app.survey.remeasuring.is_none());
    assert!(
        app.message.contains("measure node (45°, 0°)"),
        "{}",
        app.message
    );
    key(&mut app, KeyCode::Char('y'));
    assert_eq!(app.survey.remeasuring, Some(3));
    assert!(matches!(
        app.outbox.as_slice(),
        [crate::workbench::worker::Command::Survey(_)]
    ));
}

#[test]
fn h_on_the_simulator_homes_through_the_gentle_approach_not_a_step() {
    let mut app = app();
    key(&mut app, KeyCode::Char('h'));
    assert!(matches!(
        app.outbox.as_slice(),
        [crate::workbench::worker::Command::Home { .. }]
    ));
}

#[test]
fn keys_do_nothing_while_the_screen_is_too_small_to_draw() {
    let mut app = app();
    app.doc.map = Some(map());
    app.view.screen = (40, 10);
    for k in ['m', 'S', 'h', 'a'] {
        key(&mut app, KeyCode::Char(k));
    }
    key(&mut app, KeyCode::Enter);
    assert!(app.outbox.is_empty(), "{:?}", app.outbox);
    assert!(app.message.contains("too small"), "{}", app.message);
    // Space still stops, q still quits.
    key(&mut app, KeyCode::Char(' '));
    assert!(matches!(
        app.outbox.as_slice(),
        [crate::workbench::worker::Command::Stop]
    ));
    app.view.screen = (160, 48);
    key(&mut app, KeyCode::Char('m'));
    assert!(matches!(
        app.outbox.last(),
        Some(crate::workbench::worker::Command::Measure { .. })
    ));
}

#[test]
fn a_pick_lands_on_the_measured_node_is_saved_and_u_undoes_it() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("kept.toml");
    let mut app = app();
    app.doc.path = Some(path.clone());
    app.event(Event::SurveyDone(Box::new(map())));
    assert!(!app.doc.unsaved, "{}", app.message);
    let surveyed = FrequencyMap::load(&path).unwrap();
    // The move to pose A (45°, 45°: node 4) while node 0 stays selected.
    after_moves(&mut app);
    assert_eq!(app.selected_node(), 0);
    app.view.focus = Pane::Spectrum;
    let view = app.spectrum.view.as_mut().unwrap();
    view.cursor = view.points.partition_point(|p| p.0 < 1.7);
    key(&mut app, KeyCode::Enter);
    assert!(app.message.contains("node (45°, 45°)"), "{}", app.message);
    let picked = app.doc.map.as_ref().unwrap().node(4)[0].unwrap();
    assert_eq!(app.doc.map.as_ref().unwrap().node(0), surveyed.node(0));
    assert_ne!(Some(picked), surveyed.node(4)[0]);
    assert_eq!(FrequencyMap::load(&path).unwrap().node(4)[0], Some(picked));
    key(&mut app, KeyCode::Char('u'));
    assert_eq!(app.doc.map.as_ref().unwrap().node(4), surveyed.node(4));
    assert_eq!(FrequencyMap::load(&path).unwrap().node(4), surveyed.node(4));
}

#[test]
fn any_survey_node_window_opens_from_the_map_and_a_pick_there_lands_on_that_node() {
    let mut app = app();
    let p = profile();
    let plan =
        SurveyPlan::from_profile(&p, Some(vec![vec![0.0, 45.0, 90.0], vec![0.0, 45.0, 90.0]]));
    let mut rig = SimRig::new(&p, Pace::AsFastAsPossible).unwrap();
    // The worker's order: each node's samples, then the node.
    let events = std::cell::RefCell::new(Vec::new());
    let survey = crate::method::survey::run_observed(
        &mut rig,
        &plan,
        |n| events.borrow_mut().push(Event::SurveyNode(n.clone())),
        &mut |s| {
            events.borrow_mut().push(Event::Samples(s.to_vec()));
            true
        },
    )
    .unwrap();
    for e in events.into_inner() {
        app.event(e);
    }
    app.event(Event::SurveyDone(Box::new(survey.map.clone())));
    assert_eq!(app.heatmap.node_windows.len(), 9);
    app.view.focus = Pane::Map;
    key(&mut app, KeyCode::Right);
    key(&mut app, KeyCode::Right);
    key(&mut app, KeyCode::Up);
    key(&mut app, KeyCode::Char('o'));
    assert!(app.message.contains("node (90°, 45°)"), "{}", app.message);
    assert_eq!(app.view.focus, Pane::Spectrum);
    let view = app.spectrum.view.as_ref().unwrap();
    assert_eq!(view.pose_deg, Some(vec![90.0, 45.0]));
    // With node (0°, 0°) selected the pick still goes to the window's node, (90°, 45°):
    // row-major index 2 · 3 + 1 = 7.
    app.heatmap.cursor = vec![0, 0];
    key(&mut app, KeyCode::Char('1'));
    assert!(
        app.message.contains("mode 1 of node (90°, 45°)"),
        "{}",
        app.message
    );
    let map = app.doc.map.as_ref().unwrap();
    assert_eq!(app.node_at(&[90.0, 45.0]), Some(7));
    assert_eq!(map.node(0), survey.map.node(0));
    assert!(map.node(7)[0].is_some());
    // A node with no window in this session says so.
    let mut fresh = self::app();
    fresh.doc.map = Some(survey.map);
    fresh.view.focus = Pane::Map;
    key(&mut fresh, KeyCode::Char('o'));
    assert!(
        fresh.message.contains("no window of node (0°, 0°)"),
        "{}",
        fresh.message
    );
}

#[test]
fn a_survey_stopped_part_way_keeps_its_finished_nodes_and_u_undoes_that() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("kept.toml");
    let mut app = app();
    app.doc.path = Some(path.clone());
    let grid = app.profile.survey.grid_deg.clone();
    let total: usize = grid.iter().map(Vec::len).product();
    let found = |index: usize, done: usize| crate::method::survey::NodeDone {
        done,
        total,
        index,
        pose_deg: crate::map::grid_points(&grid)[index].clone(),
        from_deg: vec![0.0, 0.0],
        found: vec![crate::analysis::Mode {
            freq_hz: 1.5 + index as f64 * 0.01,
            damping: Some(0.02),
            amplitude: 1.0,
            snr_db: 30.0,
        }],
        window_s: [0.0, 0.0],
        lossy: None,
    };
    // Two nodes of the whole grid, then a stop: they make the map, saved.
    app.event(Event::SurveyNode(found(0, 0)));
    app.event(Event::SurveyNode(found(5, 1)));
    app.event(Event::Stopped);
    assert!(
        app.message.contains("the 2 finished nodes make the map"),
        "{}",
        app.message
    );
    let map = app.doc.map.as_ref().unwrap();
    assert!(map.node(0)[0].is_some() && map.node(5)[0].is_some());
    assert!(map.node(1)[0].is_none());
    assert!(!app.doc.unsaved);
    assert_eq!(FrequencyMap::load(&path).unwrap().nodes(), map.nodes());
    // Another survey stopped after one node: that node is replaced, the rest kept.
    let mut again = found(1, 0);
    again.found[0].freq_hz = 1.9;
    app.event(Event::SurveyNode(again));
    app.event(Event::Stopped);
    let map = app.doc.map.as_ref().unwrap();
    assert!((map.node(1)[0].unwrap().freq_hz - 1.9).abs() < 1e-9);
    assert!(map.node(0)[0].is_some() && map.node(5)[0].is_some());
    // Undoing a survey's nodes asks first.
    key(&mut app, KeyCode::Char('u'));
    assert!(app.ask.is_some(), "{}", app.message);
    key(&mut app, KeyCode::Char('y'));
    assert!(app.doc.map.as_ref().unwrap().node(1)[0].is_none());
    // A stop with no survey running changes nothing.
    let before = app.doc.map.clone();
    app.event(Event::Stopped);
    assert_eq!(app.doc.map, before);
}

#[test]
fn q_with_an_unsaved_map_asks_and_y_saves_first() {
    let dir = tempfile::tempdir().unwrap();
    let mut app = app();
    // Nowhere to save yet: the survey's map stays unsaved.
    app.event(Event::SurveyDone(Box::new(map())));
    assert!(app.doc.unsaved);
    key(&mut app, KeyCode::Char('q'));
    assert!(!app.quit);
    assert!(app.message.contains("unsaved changes"), "{}", app.message);
    key(&mut app, KeyCode::Esc);
    assert!(!app.quit && app.message.contains("cancelled"));
    let path = dir.path().join("map.toml");
    app.doc.path = Some(path.clone());
    key(&mut app, KeyCode::Char('q'));
    key(&mut app, KeyCode::Char('y'));
    assert!(app.quit && !app.doc.unsaved);
    assert!(FrequencyMap::load(&path).is_ok());
    // Saved: q quits at once.
    let mut saved = self::app();
    saved.doc.map = Some(map());
    key(&mut saved, KeyCode::Char('q'));
    assert!(saved.quit);
}

/// Keys are outside input: any sequence of them leaves the workbench whole, and never makes it
/// command a motion the keys did not ask for, or one outside the joint limits.
mod key_proptests {
    use super::*;
    use crate::workbench::worker::Command;
    use proptest::prelude::*;

    fn any_key() -> impl Strategy<Value = KeyEvent> {
        let code = prop_oneof![
            any::<char>().prop_map(KeyCode::Char),
            prop::sample::select(
                "qQ?zZsStTmMrRhHabcjwnfp.<>+-=12 \u{1a}\u{3}"
                    .chars()
                    .collect::<Vec<_>>()
            )
            .prop_map(KeyCode::Char),
            prop::sample::select(vec![
                KeyCode::Enter,
                KeyCode::Tab,
                KeyCode::BackTab,
                KeyCode::Esc,
                KeyCode::Left,
                KeyCode::Right,
                KeyCode::Up,
                KeyCode::Down,
                KeyCode::Backspace,
                KeyCode::F(5),
            ]),
        ];
        let modifiers = prop::sample::select(vec![
            KeyModifiers::NONE,
            KeyModifiers::SHIFT,
            KeyModifiers::CONTROL,
            KeyModifiers::ALT,
        ]);
        (code, modifiers).prop_map(|(c, m)| KeyEvent::new(c, m))
    }

    /// Keys that may ask for a motion (Enter in the jog or map pane, h, m, S, n).
    fn asks_for_motion(k: &KeyEvent) -> bool {
        matches!(
            k.code,
            KeyCode::Enter | KeyCode::Char('h' | 'm' | 'S' | 'n')
        )
    }

    proptest! {
        #![proptest_config(crate::testing::proptest_cases(64))]

        #[test]
        fn any_keys_leave_the_workbench_whole_and_move_nothing_unasked(
            keys in prop::collection::vec(any_key(), 0..80),
            with_map in any::<bool>(),
            size in (1u16..200, 1u16..60),
        ) {
            let mut app = app();
            if with_map {
                app.doc.map = Some(map_once().clone());
            }
            let profile = profile();
            let mut asked = 0;
            let mut motions = 0;
            for k in &keys {
                asked += usize::from(asks_for_motion(k));
                app.key(*k);
                for command in app.outbox.drain(..) {
                    let to = match command {
                        Command::Move(p) | Command::Measure { shaped: p, .. } => Some(p.spec.to),
                        Command::Home { to } => Some(to),
                        Command::Survey(_) => None,
                        _ => continue,
                    };
                    motions += 1;
                    if let Some(to) = to {
                        prop_assert_eq!(to.len(), profile.joints.len());
                        for (q, j) in to.iter().zip(&profile.joints) {
                            let deg = q.to_degrees();
                            prop_assert!(
                                deg >= j.min_deg - 1e-9 && deg <= j.max_deg + 1e-9,
                                "{} outside {}..{}", deg, j.min_deg, j.max_deg
                            );
                        }
                    }
                }
                app.quit = false;
                app.suspend = false;
            }
            prop_assert!(motions <= asked, "{} motions for {} keys asking", motions, asked);
            screen(&app, size.0, size.1);
        }
    }

    /// The 3 × 3 map, surveyed once for all cases.
    fn map_once() -> &'static FrequencyMap {
        static MAP: std::sync::OnceLock<FrequencyMap> = std::sync::OnceLock::new();
        MAP.get_or_init(map)
    }
}

#[test]
fn the_status_bar_shows_the_imu_streams_losses() {
    let mut app = hardware_app();
    let clean = crate::rig::imu::ImuHealth {
        received: 1178,
        ..Default::default()
    };
    app.event(Event::Imu(clean));
    assert!(screen(&app, 160, 48).contains("IMU 0 dropped 0 junk"));
    app.event(Event::Imu(crate::rig::imu::ImuHealth {
        dropped_samples: 29,
        garbage_lines: 3,
        ..clean
    }));
    assert!(screen(&app, 160, 48).contains("IMU 29 dropped 3 junk"));
    // A rig whose IMU cannot lose samples says nothing of it.
    assert!(!screen(&self::app(), 160, 48).contains("dropped"));
}

#[test]
fn a_question_stays_whole_beside_a_long_rig_name() {
    let mut app = hardware_app();
    app.rig_name = "Dynamixel bus on /tmp/hw/bus (2 servos), serial IMU bridge on /tmp/hw/imu \
                    at 115200 baud (counts)"
        .into();
    app.event(Event::Imu(crate::rig::imu::ImuHealth::default()));
    key(&mut app, KeyCode::Char('h'));
    let question = app
        .ask
        .as_ref()
        .expect("h asks on hardware")
        .question
        .clone();
    let bottom = screen(&app, 160, 48)
        .lines()
        .last()
        .unwrap_or_default()
        .to_string();
    assert!(bottom.contains(&question), "{bottom}");
}

#[test]
fn the_hints_name_the_keys_of_the_table() {
    use super::keys::{self, hint};
    use crate::workbench::worker::Playback;
    // Every action a hint names has a key, and a hint is that key as the help shows it.
    for b in keys::bindings() {
        assert_ne!(hint(b.action), "(unbound)", "{b:?}");
    }
    assert_eq!(hint(Action::Save), "Ctrl-S");
    assert_eq!(hint(Action::Stop), "space");
    assert_eq!(hint(Action::SendMove), "Enter");
    assert_eq!(hint(Action::CloseHelp), "Esc");
    assert_eq!(hint(Action::Playback(Playback::Faster)), ">");
    assert_eq!(
        keys::hints(&[Action::Pose(0), Action::Pose(1), Action::Pose(2)], "/"),
        "a/b/c"
    );
    assert!(
        app()
            .message
            .starts_with("ready: a/b/c pick a target, Enter moves")
    );
}

#[test]
fn spectra_worked_out_off_the_ui_thread_are_those_worked_out_inline() {
    let p = profile();
    let mut rig = SimRig::new(&p, Pace::AsFastAsPossible).unwrap();
    rig.command(&[0.6, 0.6]).unwrap();
    let mut samples = Vec::new();
    rig.advance(5.0, &mut samples).unwrap();
    let rolling = |threaded: bool| {
        let mut app = app();
        if threaded {
            app.analyse_off_thread().unwrap();
        }
        app.view.focus = Pane::Spectrum;
        key(&mut app, KeyCode::Char('w'));
        app.event(Event::Samples(samples.clone()));
        app
    };
    let inline = rolling(false);
    let mut threaded = rolling(true);
    assert!(
        threaded.spectrum.view.is_none(),
        "shown when the thread is done"
    );
    let wait = std::time::Duration::from_secs(60);
    let done = threaded.analysis_results().recv_timeout(wait).unwrap();
    threaded.analysed(done);
    let (a, b) = (
        inline.spectrum.view.unwrap(),
        threaded.spectrum.view.unwrap(),
    );
    assert_eq!((a.points, a.modes, a.cursor), (b.points, b.modes, b.cursor));
    // One that comes back after the pane stopped rolling is not shown.
    let mut late = rolling(true);
    key(&mut late, KeyCode::Char('w'));
    let done = late.analysis_results().recv_timeout(wait).unwrap();
    late.analysed(done);
    assert!(late.spectrum.view.is_none());
}

#[test]
fn the_jog_panes_chain_follows_the_map_the_target_and_the_shaper_type() {
    let fresh = |app: &App| {
        app.doc
            .map
            .as_ref()
            .ok_or(())
            .map(|m| chain_for(m, &app.pose_deg, &app.jog.target_deg, &app.policy()).unwrap())
    };
    let mut app = app();
    assert!(app.chain().is_err());
    // The map set from outside (as the tests and a replay do) is seen too.
    app.doc.map = Some(map());
    assert_eq!(app.chain().ok(), fresh(&app).ok());
    key(&mut app, KeyCode::Up);
    assert_eq!(app.chain().ok(), fresh(&app).ok());
    key(&mut app, KeyCode::Char('t'));
    let typed = app.chain().unwrap();
    assert_eq!(Some(&typed), fresh(&app).ok().as_ref());
    key(&mut app, KeyCode::Char('s'));
    assert_eq!(app.chain().unwrap(), typed, "raw or shaped, the same chain");
    app.doc.map = None;
    assert!(app.chain().is_err());
}

#[test]
fn l_makes_each_shaped_jog_move_a_learning_move_saved_into_the_map() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("kept.toml");
    let mut app = app();
    app.doc.path = Some(path.clone());
    app.event(Event::SurveyDone(Box::new(map())));
    key(&mut app, KeyCode::Char('l'));
    assert!(app.learning, "{}", app.message);
    assert!(screen(&app, 160, 48).contains("learning"));
    // Enter in the jog pane sends the move to pose A through the learning chain: each mode's
    // frequency probed by ±3 %.
    app.view.focus = Pane::Jog;
    key(&mut app, KeyCode::Char('a'));
    key(&mut app, KeyCode::Enter);
    let shaper = match app.outbox.pop() {
        Some(crate::workbench::worker::Command::Move(p)) if p.spec.shaper.is_some() => {
            p.spec.shaper.unwrap()
        }
        other => panic!("{other:?}"),
    };
    assert_ne!(Some(&shaper), app.chain().ok().map(|c| c.shaper).as_ref());
    // The worker's outcome of that move teaches the map, which is saved.
    let p = profile();
    let mut rig = SimRig::new(&p, Pace::AsFastAsPossible).unwrap();
    let to: Vec<f64> = app.jog.target_deg.iter().map(|d| d.to_radians()).collect();
    let spec = MoveSpec {
        from: vec![0.0, 0.0],
        to: to.clone(),
        shaper: Some(shaper.clone()),
        window_s: 4.0,
        control_rate_hz: p.control.rate_hz,
        limits: None,
    };
    let record = execute(&mut rig, &spec).unwrap();
    let o = outcome(
        &record,
        &to,
        (Some(p.shaping.kind), Some(&shaper)),
        &p,
        rig.sample_rate_hz(),
    );
    app.event(Event::MoveDone(Box::new(o)));
    assert!(
        app.message.contains("learned (1 learning moves)"),
        "{}",
        app.message
    );
    assert_eq!(app.doc.map.as_ref().unwrap().learned.moves, 1);
    let kept = FrequencyMap::load(&path).unwrap();
    assert_eq!(kept.learned.observations.len(), 1);
    assert!(
        kept.learned.observations[0]
            .score_mm
            .iter()
            .all(|s| *s > 0.0)
    );
    // Off again: the next move is the map's own chain, and teaches nothing.
    key(&mut app, KeyCode::Char('l'));
    assert!(!app.learning);
    key(&mut app, KeyCode::Enter);
    let o = outcome(
        &record,
        &to,
        (Some(p.shaping.kind), Some(&shaper)),
        &p,
        rig.sample_rate_hz(),
    );
    app.event(Event::MoveDone(Box::new(o)));
    assert_eq!(app.doc.map.as_ref().unwrap().learned.moves, 1);
}

#[test]
fn without_colour_the_axes_and_the_cursor_are_drawn_apart() {
    let theme = Theme::resolve(Some("mono"), Palette::Indexed256).unwrap();
    let mut app = App::new(profile(), theme, "simulated flexible arm".into(), None);
    app.doc.map = Some(map());
    after_moves(&mut app);
    let s = screen(&app, 160, 48);
    // x in Braille, y in dots, z in half blocks; the spectrum's cursor a bar.
    assert!(s.contains('•'), "{s}");
    assert!(s.contains('▀') || s.contains('▄'), "{s}");
    assert!(
        s.chars().any(|c| ('\u{2800}'..='\u{28FF}').contains(&c)),
        "{s}"
    );
    let colour = screen(&after(app_with_map()), 160, 48);
    assert!(!colour.contains('•'), "{colour}");
}

fn app_with_map() -> App {
    let mut app = app();
    app.doc.map = Some(map());
    app
}

fn after(mut app: App) -> App {
    after_moves(&mut app);
    app
}

/// The frame with its styles: the text, then one letter per cell naming its style, then what
/// each letter is (foreground / background / modifiers), so that a snapshot shows colours.
fn styled(app: &App, width: u16, height: u16) -> String {
    let mut terminal = Terminal::new(TestBackend::new(width, height)).unwrap();
    terminal.draw(|f| render(app, f)).unwrap();
    let buf = terminal.backend().buffer();
    let mut styles: Vec<String> = Vec::new();
    let mut text = String::new();
    let mut keys = String::new();
    const LETTERS: &str = ".abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789";
    for y in 0..height {
        for x in 0..width {
            let cell = &buf[(x, y)];
            text.push_str(cell.symbol());
            let style = format!("{:?}/{:?}/{:?}", cell.fg, cell.bg, cell.modifier);
            let at = styles.iter().position(|s| *s == style).unwrap_or_else(|| {
                styles.push(style);
                styles.len() - 1
            });
            keys.push(LETTERS.chars().nth(at).unwrap_or('#'));
        }
        text.push('\n');
        keys.push('\n');
    }
    let legend: Vec<String> = styles
        .iter()
        .enumerate()
        .map(|(i, s)| format!("{} {s}", LETTERS.chars().nth(i).unwrap_or('#')))
        .collect();
    format!("{text}\n{keys}\n{}\n", legend.join("\n"))
}

/// The profile's own 4 × 4 survey of the simulated arm (seeded).
fn map_4x4() -> FrequencyMap {
    static MAP: std::sync::LazyLock<FrequencyMap> = std::sync::LazyLock::new(|| {
        let p = profile();
        let mut rig = SimRig::new(&p, Pace::AsFastAsPossible).unwrap();
        run(&mut rig, &SurveyPlan::from_profile(&p, None), |_| {})
            .unwrap()
            .map
    });
    MAP.clone()
}

/// The map pane over the 4 × 4 map, with the arm home, the jog target at C and the node
/// (30°, 60°) selected.
fn heatmap_app(theme: &str, palette: Palette) -> App {
    let theme = Theme::resolve(Some(theme), palette).unwrap();
    let mut app = App::new(
        profile(),
        theme,
        "simulated flexible arm".into(),
        Some(map_4x4()),
    );
    app.view.focus = Pane::Map;
    app.heatmap.cursor = vec![1, 2];
    key(&mut app, KeyCode::Char('c'));
    app.view.focus = Pane::Map;
    app
}

#[test]
fn the_heatmap_draws_the_interpolated_map_with_every_pose_where_it_is() {
    let app = heatmap_app("dark", Palette::Indexed256);
    let big = screen(&app, 160, 48);
    insta::assert_snapshot!("heatmap_160x48", big);
    let small = screen(&app, 80, 24);
    insta::assert_snapshot!("heatmap_80x24", small);
    // A at (45°, 45°), half-way between the nodes at 30° and 60° on both joints: its row is
    // none of the nodes' (no `+` on it) and it sits mid-way between two node columns.
    let rows: Vec<&str> = small.lines().collect();
    let a_row = rows.iter().position(|l| l.contains('A')).unwrap();
    assert!(!rows[a_row].contains('+'), "{}", rows[a_row]);
    let col = |line: &str, c: char| line.chars().position(|x| x == c).unwrap();
    let a = col(rows[a_row], 'A');
    let nodes: Vec<usize> = rows[2]
        .chars()
        .enumerate()
        .filter(|x| x.1 == '+')
        .map(|x| x.0)
        .collect();
    assert_eq!(nodes.len(), 4, "{}", rows[2]);
    assert!(
        rows[a_row].contains('·'),
        "the path to C runs past A: {}",
        rows[a_row]
    );
    assert!(
        a.abs_diff((nodes[1] + nodes[2]) / 2) <= 1,
        "A at {a}, nodes at {nodes:?}"
    );
    // Half blocks: the surface, not a table.
    assert!(small.matches('▀').count() > 500, "{small}");
    // The selected node's readout, the joints' names and the colour bar's ends.
    assert!(small.contains("node (30°, 60°): "), "{small}");
    assert_eq!(
        small.matches('◆').count(),
        2,
        "the selected node and the legend: {small}"
    );
    assert!(small.contains("→ shoulder (joint 1, °)"), "{small}");
}

#[test]
fn every_theme_colours_the_heatmap_in_16_and_256_colours() {
    for theme in ["dark", "light", "high-contrast"] {
        for (palette, name) in [(Palette::Ansi16, "16"), (Palette::Indexed256, "256")] {
            let app = heatmap_app(theme, palette);
            insta::assert_snapshot!(format!("heatmap_{theme}_{name}"), styled(&app, 80, 24));
        }
    }
    let app = heatmap_app("mono", Palette::Indexed256);
    let mono = styled(&app, 80, 24);
    // No colour at all: values by shade.
    assert!(mono.contains('▒') || mono.contains('▓'), "{mono}");
    insta::assert_snapshot!("heatmap_mono", mono);
}

#[test]
fn a_survey_fills_the_heatmap_node_by_node() {
    let mut app = app();
    let p = profile();
    let plan = SurveyPlan::from_profile(&p, None);
    app.event(Event::Busy("survey".into()));
    let mut rig = SimRig::new(&p, Pace::AsFastAsPossible).unwrap();
    let mut short = plan.clone();
    short.grid_deg = vec![vec![0.0], vec![0.0, 30.0, 60.0, 90.0]];
    let mut events = Vec::new();
    run(&mut rig, &short, |n| events.push(n.clone())).unwrap();
    app.view.focus = Pane::Map;
    let mut blocks = Vec::new();
    for mut n in events {
        n.total = 16;
        app.event(Event::SurveyNode(n));
        let s = screen(&app, 80, 24);
        blocks.push(s.matches('▀').count() + s.matches('▄').count());
    }
    // Each node measured colours its own part of the pane, and only that.
    assert!(blocks.windows(2).all(|w| w[1] > w[0]), "{blocks:?}");
    assert!(blocks[0] > 0, "{blocks:?}");
}

#[test]
fn the_history_lists_raw_and_shaped_moves_with_the_reduction_and_shows_them_again() {
    let mut app = app_with_map();
    after_moves(&mut app);
    key(&mut app, KeyCode::Char('L'));
    assert_eq!((app.view.focus, app.view.maximized), (Pane::History, true));
    let small = screen(&app, 80, 24);
    insta::assert_snapshot!("history_80x24", small);
    let rows: Vec<&str> = small.lines().collect();
    let shaped = rows.iter().find(|l| l.contains(" zvd ")).unwrap();
    let raw = rows.iter().find(|l| l.contains(" raw ")).unwrap();
    assert!(shaped.contains('%') && !raw.contains('%'), "{small}");
    insta::assert_snapshot!("history_160x48", screen(&app, 160, 48));
    // The raw move (one down from the newest) shown again in the spectrum pane.
    key(&mut app, KeyCode::Down);
    key(&mut app, KeyCode::Enter);
    assert_eq!(app.view.focus, Pane::Spectrum);
    assert!(
        app.message
            .starts_with("raw move from (0°, 0°) to (45°, 45°)"),
        "{}",
        app.message
    );
    // The shaped move: its traces again over its raw move's, until Esc in the IMU pane.
    key(&mut app, KeyCode::Char('L'));
    key(&mut app, KeyCode::Up);
    key(&mut app, KeyCode::Enter);
    let recalled = app
        .traces
        .recalled
        .as_ref()
        .expect("the traces shown again");
    assert!(recalled.raw.is_some() && recalled.what.starts_with("zvd move"));
    app.view.focus = Pane::Imu;
    let text = screen(&app, 160, 48);
    assert!(
        text.contains("IMU: zvd move from (0°, 0°) to (45°, 45°)"),
        "{text}"
    );
    assert!(text.contains("│raw y") || text.contains("│raw x"), "{text}");
    insta::assert_snapshot!("imu_recalled_160x48", text);
    insta::assert_snapshot!("imu_recalled_80x24", screen(&app, 80, 24));
    key(&mut app, KeyCode::Esc);
    assert!(app.traces.recalled.is_none());
    // Every message kept: the moves' results are still there after others replaced them.
    key(&mut app, KeyCode::Char('L'));
    assert_eq!(app.view.focus, Pane::History);
    key(&mut app, KeyCode::Char('e'));
    let log = screen(&app, 80, 24);
    assert!(log.contains("raw move to (45°, 45°): residual"), "{log}");
    assert!(log.contains("shaped move to (45°, 45°): residual"), "{log}");
    key(&mut app, KeyCode::Char('L'));
    assert!(!app.view.maximized);
}

#[test]
fn the_status_bar_keeps_state_an_error_and_the_help_key_at_80_columns() {
    let theme = Theme::resolve(Some("dark"), Palette::Indexed256).unwrap();
    let long = "dynamixel on /dev/serial/by-id/usb-FTDI_USB__-__Serial_Converter_FT4TFJ8K-if00";
    let mut app = App::new(profile(), theme, long.into(), None);
    app.event(Event::Error(crate::workbench::worker::WorkerError::Busy));
    let text = screen(&app, 80, 24);
    let bar = text.lines().last().unwrap();
    assert!(bar.starts_with("\" idle error: busy"), "{bar}");
    assert!(bar.ends_with("? help \""), "{bar}");
    let wide = screen(&app, 120, 40);
    let bar = wide.lines().last().unwrap();
    assert!(bar.ends_with("? help  q quit \""), "{bar}");
    assert!(
        bar.contains("t 0.0 s  dynamixel on /dev/serial/by-id/usb-FTDI_USB__-__Seria…"),
        "the rig's name shortened: {bar}"
    );
}

#[test]
fn a_shaped_moves_spectrum_lies_over_the_raw_ones_with_the_chains_response() {
    let app = after(app_with_map());
    let view = app.spectrum.view.as_ref().unwrap();
    let compare = view
        .compare
        .as_ref()
        .expect("a shaped move's window is compared");
    let raw = compare
        .raw
        .as_ref()
        .expect("the raw move from the same start");
    assert_eq!(raw.len(), view.points.len());
    // The raw window rings more than the shaped one at the first mode, and the chain's
    // response is near zero there (ZVD's zero) and 1 at 0 Hz.
    let f1 = view.modes[0].freq_hz;
    let at =
        |pts: &[(f64, f64)], f: f64| pts[pts.partition_point(|p| p.0 < f).min(pts.len() - 1)].1;
    assert!(
        at(raw, f1) > 10.0 * at(&view.points, f1),
        "{} vs {}",
        at(raw, f1),
        at(&view.points, f1)
    );
    let h = &compare.response;
    assert!((h[0].1 - 1.0).abs() < 1e-9);
    assert!(at(h, f1) < 0.1, "|H({f1:.2})| = {}", at(h, f1));
    let mut app = app;
    app.view.focus = Pane::Spectrum;
    let text = screen(&app, 160, 48);
    assert!(
        text.contains("Spectrum (shaped over raw, |H|, dB)"),
        "{text}"
    );
    assert!(
        text.contains(&format!("▲{f1:.2}")),
        "the peak labelled on the plot: {text}"
    );
    insta::assert_snapshot!("spectrum_overlay_160x48", text);
    // x: the whole band, and back.
    assert!(text.contains("10 Hz"), "{text}");
    key(&mut app, KeyCode::Char('x'));
    assert!(screen(&app, 160, 48).contains("20 Hz"));
}

#[test]
fn the_traces_mark_each_move_and_scale_to_the_residual() {
    let mut app = after(app_with_map());
    app.view.focus = Pane::Imu;
    let text = screen(&app, 160, 48);
    let title = text.lines().next().unwrap();
    // The move's ±30 m/s² transient is clipped: the scale is the residual's.
    assert!(
        title.contains("residual about each axis's mean ("),
        "{title}"
    );
    assert!(title.contains("clipped)"), "{title}");
    // The legend names the marks of the raw and the shaped moves' starts and their ends.
    for name in ["raw", "shaped", "end"] {
        assert!(text.contains(&format!("│{name}")), "{name}: {text}");
    }
    insta::assert_snapshot!("imu_marks_160x48", text);
    key(&mut app, KeyCode::Char('g'));
    let whole = screen(&app, 160, 48);
    assert!(
        !whole.lines().next().unwrap().contains("clipped"),
        "{whole}"
    );
}

#[test]
fn the_focused_pane_names_its_own_keys_on_its_bottom_line() {
    let mut app = app_with_map();
    app.view.focus = Pane::Map;
    let text = screen(&app, 160, 48);
    let map_bottom = text
        .lines()
        .find(|l| l.contains("node  Enter/n measure  o spectrum  f mode  v layer"))
        .unwrap_or_else(|| panic!("{text}"));
    assert!(map_bottom.contains('└'), "{map_bottom}");
    assert_eq!(
        super::keys::pane_hints(Pane::Jog),
        "←/→ joint  ↑/↓ target  Enter move"
    );
    assert_eq!(
        super::keys::pane_hints(Pane::Imu),
        "j joints  g scale  +/=/- time span"
    );
}

fn click(app: &mut App, column: u16, row: u16) {
    use ratatui::crossterm::event::{MouseButton, MouseEvent, MouseEventKind};
    app.mouse(MouseEvent {
        kind: MouseEventKind::Down(MouseButton::Left),
        column,
        row,
        modifiers: KeyModifiers::NONE,
    });
}

#[test]
fn a_click_focuses_a_pane_selects_a_node_and_places_the_cursor() {
    let mut app = after(heatmap_app("dark", Palette::Indexed256));
    app.view.screen = (160, 48);
    app.view.focus = Pane::Jog;
    let text = screen(&app, 160, 48);
    // The node (60°, 30°): the third `+` on the map's 30° row.
    let lines: Vec<&str> = text.lines().collect();
    let (row, line) = lines
        .iter()
        .enumerate()
        .find(|(_, l)| l.contains("  30° +"))
        .unwrap();
    let col = line
        .trim_start_matches('"')
        .chars()
        .enumerate()
        .filter(|c| c.1 == '+')
        .nth(2)
        .unwrap()
        .0;
    click(&mut app, col as u16, row as u16);
    assert_eq!(app.view.focus, Pane::Map);
    assert_eq!(app.heatmap.cursor, vec![2, 1]);
    assert!(screen(&app, 160, 48).contains("node (60°, 30°): "));
    // The spectrum pane: a click half-way across its plot puts the cursor near 5 Hz (0–10).
    let areas = super::layout(&app, ratatui::layout::Rect::new(0, 0, 160, 48));
    let (_, spectrum) = *areas
        .panes
        .iter()
        .find(|(p, _)| *p == Pane::Spectrum)
        .unwrap();
    let plot_x0 = spectrum.x + 1 + 7;
    let plot_w = spectrum.width - 2 - 7;
    click(&mut app, plot_x0 + (plot_w - 1) / 2, spectrum.y + 5);
    assert_eq!(app.view.focus, Pane::Spectrum);
    let view = app.spectrum.view.as_ref().unwrap();
    let f = view.points[view.cursor].0;
    assert!((f - 5.0).abs() < 0.3, "{f} Hz");
    // At 80 × 24 the tabs: a click on "History" shows it.
    app.view.screen = (80, 24);
    let strip = screen(&app, 80, 24);
    let x = strip.lines().next().unwrap().find("History").unwrap() - 1;
    click(&mut app, x as u16, 0);
    assert_eq!(app.view.focus, Pane::History);
}

#[test]
fn a_survey_on_another_grid_is_drawn_on_its_own_grid() {
    let mut app = app();
    let p = profile();
    let grid = vec![vec![0.0, 45.0, 90.0], vec![0.0, 45.0, 90.0]];
    let plan = SurveyPlan::from_profile(&p, Some(grid.clone()));
    let mut rig = SimRig::new(&p, Pace::AsFastAsPossible).unwrap();
    let mut events = Vec::new();
    run(&mut rig, &plan, |n| events.push(n.clone())).unwrap();
    app.event(Event::SurveyStarted(grid));
    app.event(Event::Busy("survey".into()));
    for n in events.into_iter().take(4) {
        app.event(Event::SurveyNode(n));
    }
    app.view.focus = Pane::Map;
    let text = screen(&app, 80, 24);
    // The 3 × 3 grid's angles, not the profile's 4 × 4.
    assert!(text.contains("45°") && !text.contains("30°"), "{text}");
    assert!(text.contains("survey 4/9"), "{text}");
}

#[test]
fn w_twice_gives_the_last_moves_spectrum_back() {
    let mut app = after(app_with_map());
    app.view.focus = Pane::Spectrum;
    let before = app.spectrum.view.as_ref().unwrap().points.clone();
    key(&mut app, KeyCode::Char('w'));
    let p = profile();
    let mut rig = SimRig::new(&p, Pace::AsFastAsPossible).unwrap();
    rig.command(&[0.6, 0.6]).unwrap();
    let mut samples = Vec::new();
    rig.advance(5.0, &mut samples).unwrap();
    for s in &mut samples {
        s.t += app.now;
    }
    app.event(Event::Samples(samples));
    assert_ne!(
        app.spectrum.view.as_ref().unwrap().points,
        before,
        "rolling"
    );
    key(&mut app, KeyCode::Char('w'));
    assert_eq!(app.spectrum.view.as_ref().unwrap().points, before);
    assert!(
        app.message.contains("last residual window again"),
        "{}",
        app.message
    );
}

#[test]
fn every_pane_draws_at_every_size_without_panicking() {
    let mut app = after(heatmap_app("dark", Palette::Ansi16));
    for (w, h) in (80..=200)
        .step_by(13)
        .flat_map(|w| (24..=64).step_by(5).map(move |h| (w, h)))
    {
        for maximized in [false, true] {
            for pane in Pane::ALL {
                app.view.maximized = maximized;
                app.view.focus = pane;
                app.view.help = pane == Pane::History;
                let _ = screen(&app, w, h);
            }
        }
    }
}

#[test]
fn shift_r_writes_the_sessions_report_beside_its_recording() {
    let dir = tempfile::tempdir().unwrap();
    let mut app = app_with_map();
    app.jog.target_deg = vec![45.0, 45.0];
    after_moves(&mut app);
    let recording = dir.path().join("session.mcap");
    app.rec.to = Some(recording.display().to_string());
    key(&mut app, KeyCode::Char('R'));
    let page = dir.path().join("session.html");
    assert!(app.message.contains("report written to"), "{}", app.message);
    assert!(app.message.contains("session.html"), "{}", app.message);
    let html = std::fs::read_to_string(&page).unwrap();
    // The raw and the shaped move to A, the shaped one's reduction, the map's heatmaps and
    // the shaped move's figures over the raw one's.
    assert!(html.contains("<h2 id=\"table1\">") && html.contains("<td class=\"l\">A</td>"));
    assert!(html.contains("map-mode1-frequency") && html.contains("move-2-spectrum"));
    let reduction = app.history.moves().last().unwrap().reduction_pct.unwrap();
    assert!(html.contains(&format!("{reduction:.1} %")), "{reduction}");
    // Unwritable (its directory would be under a file): said, not panicked.
    let file = dir.path().join("a-file");
    std::fs::write(&file, "").unwrap();
    app.rec.to = Some(file.join("x.mcap").display().to_string());
    key(&mut app, KeyCode::Char('R'));
    assert!(
        app.message.starts_with("error: cannot write the report"),
        "{}",
        app.message
    );
}

#[test]
fn the_kept_spectrum_drawing_is_what_a_fresh_drawing_shows_after_every_key() {
    let mut app = after(app_with_map());
    let mut terminal = Terminal::new(TestBackend::new(160, 48)).unwrap();
    let mut check = |app: &App, what: &str| {
        terminal.draw(|f| render(app, f)).unwrap();
        let kept = terminal.backend().buffer().clone();
        app.spectrum.redraw();
        terminal.draw(|f| render(app, f)).unwrap();
        assert_eq!(&kept, terminal.backend().buffer(), "after {what}");
    };
    check(&app, "the move");
    // Focus on the spectrum, the cursor moved, the band switched, the rolling window and back,
    // the focus gone.
    while app.view.focus != Pane::Spectrum {
        key(&mut app, KeyCode::Tab);
        check(&app, "Tab");
    }
    for (code, what) in [
        (KeyCode::Right, "→"),
        (KeyCode::Right, "→"),
        (KeyCode::Left, "←"),
        (KeyCode::Char('x'), "x"),
        (KeyCode::Char('x'), "x again"),
        (KeyCode::Char('w'), "w"),
        (KeyCode::Char('w'), "w again"),
        (KeyCode::Char('z'), "z"),
        (KeyCode::Char('z'), "z again"),
        (KeyCode::Tab, "Tab away"),
    ] {
        key(&mut app, code);
        check(&app, what);
    }
    // A new move's window.
    after_moves(&mut app);
    check(&app, "another move");
}

/// The session after a raw and a shaped move to A, in `theme`.
fn themed(theme: &str, palette: Palette) -> App {
    let mut app = after(app_with_map());
    app.theme = Theme::resolve(Some(theme), palette).unwrap();
    app
}

#[test]
fn the_overlay_the_marked_traces_the_history_the_help_and_the_jog_pane_in_every_theme() {
    // 80 × 24: one pane at a time, each drawn whole.
    let mut app = after(app_with_map());
    app.view.focus = Pane::Spectrum;
    let text = screen(&app, 80, 24);
    assert!(text.contains("shaped over raw"), "{text}");
    insta::assert_snapshot!("spectrum_overlay_80x24", text);
    app.view.focus = Pane::Imu;
    let text = screen(&app, 80, 24);
    assert!(text.contains("│raw") && text.contains("│shaped"), "{text}");
    insta::assert_snapshot!("imu_marks_80x24", text);
    // Every theme in 16 and 256 colours, and mono: each view full screen, with its styles.
    type Show = fn(&mut App);
    let views: [(&str, Show); 5] = [
        ("spectrum", |a| {
            a.view.focus = Pane::Spectrum;
            key(a, KeyCode::Char('z'));
        }),
        ("imu", |a| {
            a.view.focus = Pane::Imu;
            key(a, KeyCode::Char('z'));
        }),
        ("history", |a| key(a, KeyCode::Char('L'))),
        ("help", |a| key(a, KeyCode::Char('?'))),
        ("jog", |a| {
            a.view.focus = Pane::Jog;
            key(a, KeyCode::Char('z'));
        }),
    ];
    let mut themes: Vec<(&str, Palette, &str)> = Vec::new();
    for theme in ["dark", "light", "high-contrast"] {
        themes.push((theme, Palette::Ansi16, "16"));
        themes.push((theme, Palette::Indexed256, "256"));
    }
    themes.push(("mono", Palette::Indexed256, "mono"));
    for (theme, palette, name) in themes {
        for (view, show) in views {
            let mut app = themed(theme, palette);
            show(&mut app);
            let snap = name.replace("mono", "");
            insta::assert_snapshot!(
                format!(
                    "{view}_{theme}{}{snap}",
                    if snap.is_empty() { "" } else { "_" }
                ),
                styled(&app, 80, 24)
            );
        }
    }
}

#[test]
fn going_back_in_a_replay_with_unsaved_map_edits_asks_to_save_them_first() {
    use crate::workbench::worker::{Command, Playback, ReplayStatus, Speed};
    let mut app = app_with_map();
    app.replaying(ReplayStatus {
        t: 5.0,
        end_s: 60.0,
        speed: Speed::Times(1.0),
        paused: true,
        finished: false,
    });
    app.doc.unsaved = true;
    for code in [KeyCode::Char(','), KeyCode::Char('0')] {
        key(&mut app, code);
        assert!(app.outbox.is_empty(), "nothing sent: {:?}", app.outbox);
        assert!(app.message.contains("unsaved edits"), "{}", app.message);
    }
    // Saved (or none), the playback goes back.
    app.doc.unsaved = false;
    key(&mut app, KeyCode::Char('0'));
    assert!(matches!(
        app.outbox.as_slice(),
        [Command::Playback(Playback::Restart)]
    ));
}

#[test]
fn on_hardware_a_raw_jog_step_asks_first_and_only_y_sends_it() {
    use crate::workbench::worker::Command;
    let mut app = hardware_app();
    assert_eq!(app.view.focus, Pane::Jog);
    key(&mut app, KeyCode::Char('a'));
    key(&mut app, KeyCode::Char('s'));
    assert!(!app.jog.shaped);
    key(&mut app, KeyCode::Enter);
    assert!(app.outbox.is_empty(), "a raw step went out unasked");
    let ask = app.ask.as_ref().expect("a question");
    assert!(
        ask.question
            .contains("raw step: the arm jumps at full speed from (0°, 0°) to (45°, 45°)"),
        "{}",
        ask.question
    );
    assert!(screen(&app, 80, 24).contains("raw step: the arm jumps"));
    key(&mut app, KeyCode::Char('n'));
    assert!(app.outbox.is_empty() && app.ask.is_none());
    assert!(app.message.contains("cancelled"), "{}", app.message);
    key(&mut app, KeyCode::Enter);
    key(&mut app, KeyCode::Char('y'));
    assert!(
        matches!(app.outbox.as_slice(), [Command::Move(p)] if p.spec.shaper.is_none() && p.spec.to.len() == 2),
        "{:?}",
        app.outbox
    );
    app.outbox.clear();
    // A shaped move goes out at once, as before.
    key(&mut app, KeyCode::Char('s'));
    key(&mut app, KeyCode::Enter);
    assert!(app.ask.is_none());
    assert!(matches!(
        app.outbox.as_slice(),
        [Command::Move(p)] if p.spec.shaper.is_some()
    ));
    // On the simulator a raw step goes out at once.
    let mut sim = self::app();
    key(&mut sim, KeyCode::Char('s'));
    key(&mut sim, KeyCode::Enter);
    assert!(sim.ask.is_none());
    assert!(matches!(
        sim.outbox.as_slice(),
        [Command::Move(p)] if p.spec.shaper.is_none()
    ));
}

#[test]
fn undoing_a_survey_asks_first_and_redo_brings_it_back() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("kept.toml");
    let mut app = app();
    app.doc.path = Some(path.clone());
    let surveyed = map();
    app.event(Event::SurveyDone(Box::new(surveyed.clone())));
    // A pick on top of the survey.
    after_moves(&mut app);
    app.view.focus = Pane::Spectrum;
    let view = app.spectrum.view.as_mut().unwrap();
    view.cursor = view.points.partition_point(|p| p.0 < 1.7);
    key(&mut app, KeyCode::Enter);
    assert!(app.message.contains("set to"), "{}", app.message);
    let picked = app.doc.map.clone().unwrap();
    // u undoes the pick at once.
    key(&mut app, KeyCode::Char('u'));
    assert!(app.ask.is_none(), "{}", app.message);
    assert_eq!(app.doc.map.as_ref().unwrap().nodes(), surveyed.nodes());
    // The next u would drop the survey: it asks, and n keeps it.
    key(&mut app, KeyCode::Char('u'));
    let ask = app.ask.as_ref().expect("undoing the survey asks");
    assert!(
        ask.question.contains("undo the survey (9 measured nodes)")
            && ask.question.contains("no map at all")
            && ask.question.contains("U redoes"),
        "{}",
        ask.question
    );
    key(&mut app, KeyCode::Char('n'));
    assert!(app.ask.is_none());
    assert!(app.message.contains("kept"), "{}", app.message);
    assert_eq!(app.doc.map.as_ref().unwrap().nodes(), surveyed.nodes());
    // Any other key keeps it too; y drops it.
    key(&mut app, KeyCode::Char('u'));
    key(&mut app, KeyCode::Esc);
    assert!(app.doc.map.is_some());
    key(&mut app, KeyCode::Char('u'));
    key(&mut app, KeyCode::Char('y'));
    assert!(app.doc.map.is_none(), "{}", app.message);
    assert!(app.message.contains("U redoes"), "{}", app.message);
    // U brings the survey back, saved, then the pick.
    key(&mut app, KeyCode::Char('U'));
    assert_eq!(app.doc.map.as_ref().unwrap().nodes(), surveyed.nodes());
    assert!(app.message.contains("redid the survey"), "{}", app.message);
    assert_eq!(FrequencyMap::load(&path).unwrap().nodes(), surveyed.nodes());
    key(&mut app, KeyCode::Char('U'));
    assert_eq!(app.doc.map.as_ref().unwrap().nodes(), picked.nodes());
    assert_eq!(FrequencyMap::load(&path).unwrap().nodes(), picked.nodes());
    key(&mut app, KeyCode::Char('U'));
    assert!(app.message.contains("nothing to redo"), "{}", app.message);
    // A new edit after an undo leaves nothing to redo.
    key(&mut app, KeyCode::Char('u'));
    app.view.focus = Pane::Spectrum;
    key(&mut app, KeyCode::Enter);
    key(&mut app, KeyCode::Char('U'));
    assert!(app.message.contains("nothing to redo"), "{}", app.message);
}

#[test]
fn a_pick_on_the_noise_asks_first_and_a_real_peak_goes_in_at_once() {
    let mut app = app();
    app.event(Event::SurveyDone(Box::new(map())));
    after_moves(&mut app);
    app.view.focus = Pane::Spectrum;
    let surveyed = app.doc.map.clone().unwrap();
    let at = |app: &mut App, f: f64| {
        let view = app.spectrum.view.as_mut().unwrap();
        view.cursor = view.points.partition_point(|p| p.0 < f);
    };
    // 9.5 Hz: nothing but the noise of the residual window.
    at(&mut app, 9.5);
    key(&mut app, KeyCode::Enter);
    let ask = app.ask.as_ref().expect("a pick on the noise asks");
    assert!(
        ask.question.contains("dB above the noise floor")
            && ask.question.contains("below 10 dB")
            && ask.question.contains("m/s²"),
        "{}",
        ask.question
    );
    assert_eq!(app.doc.map.as_ref().unwrap(), &surveyed, "nothing set yet");
    key(&mut app, KeyCode::Char('n'));
    assert!(app.message.contains("pick cancelled"), "{}", app.message);
    assert_eq!(app.doc.map.as_ref().unwrap(), &surveyed);
    // y sets it all the same.
    key(&mut app, KeyCode::Enter);
    key(&mut app, KeyCode::Char('y'));
    let noise = app.doc.map.as_ref().unwrap().node(4)[0].unwrap();
    assert!(noise.snr_db < 10.0 && noise.freq_hz > 8.0, "{noise:?}");
    key(&mut app, KeyCode::Char('u'));
    // The mode's peak at 1.78 Hz goes in at once.
    at(&mut app, 1.7);
    key(&mut app, KeyCode::Enter);
    assert!(app.ask.is_none(), "{}", app.message);
    assert!(
        app.message.contains("mode 1 of node (45°, 45°) set to"),
        "{}",
        app.message
    );
    let picked = app.doc.map.as_ref().unwrap().node(4)[0].unwrap();
    assert!(picked.snr_db > 20.0 && (picked.freq_hz - 1.78).abs() < 0.05);
}

#[test]
fn the_status_bar_gives_a_move_result_room_before_a_long_rig_name() {
    let mut app = app();
    app.rig_name = "Dynamixel bus on /dev/serial/by-id/usb-FTDI_USB__-__Serial_Converter_FT4TFJ8K-\
                    if00-port0 (2 servos), serial IMU bridge on /dev/ttyACM0 at 115200 baud"
        .into();
    app.event(Event::SurveyDone(Box::new(map())));
    after_moves(&mut app);
    let shaped = app.history.moves().last().unwrap().clone();
    let residual = format!("residual {:.1} mm", shaped.residual_mm.unwrap());
    let reduction = format!("{:.1} % reduction", shaped.reduction_pct.unwrap());
    for (w, h) in [(160, 48), (80, 24)] {
        let text = screen(&app, w, h);
        let bar = text.lines().last().unwrap();
        assert!(
            bar.contains(&format!(
                "shaped move to (45°, 45°): {residual}, {reduction}"
            )),
            "{w}×{h}: {bar}"
        );
        assert!(bar.contains("? help"), "{bar}");
    }
    // At 160 columns the whole result shows, and the rig's name what is left, cut.
    let wide = screen(&app, 160, 48);
    let bar = wide.lines().last().unwrap();
    assert!(bar.contains(app.message.text()), "{bar}");
    assert!(
        bar.contains(" Dynamixel bus on /dev/") && bar.contains('…'),
        "{bar}"
    );
    // A survey's progress and a fault's hint are not cut either.
    app.event(Event::Busy("survey".into()));
    app.message = crate::workbench::tui::app::Message::info(
        "survey node 12/16 at (60°, 90°): 1.845 Hz (ζ 0.017), 5.595 Hz (ζ 0.043)",
    );
    let bar = screen(&app, 80, 24).lines().last().unwrap().to_string();
    assert!(bar.contains("survey node 12/16 at (60°, 90°)"), "{bar}");
    app.event(Event::Idle);
    app.event(Event::Fault(
        crate::method::moves::MoveError::NoArrival(10.0).into(),
    ));
    let bar = screen(&app, 80, 24).lines().last().unwrap().to_string();
    assert!(bar.contains("the rig failed (q quits)"), "{bar}");
}

#[test]
fn after_a_rig_fault_the_state_reads_fault_not_idle() {
    let state = |app: &App| {
        screen(app, 160, 48)
            .lines()
            .last()
            .unwrap()
            .trim_start_matches('"')
            .split_whitespace()
            .next()
            .unwrap()
            .to_string()
    };
    let mut app = app();
    assert_eq!(state(&app), "idle");
    app.event(Event::Busy("move".into()));
    app.event(Event::Fault(
        crate::method::moves::MoveError::NoArrival(10.0).into(),
    ));
    // The worker says idle after a fault: the workbench does not.
    app.event(Event::Idle);
    assert_eq!(state(&app), "fault");
    // A message or a stop meanwhile does not clear it; a job shows while it runs.
    key(&mut app, KeyCode::Char('a'));
    app.event(Event::Stopped);
    assert_eq!(state(&app), "fault");
    app.event(Event::Busy("home".into()));
    assert_eq!(state(&app), "home");
    app.event(Event::Idle);
    assert_eq!(state(&app), "fault");
}

#[test]
fn a_map_from_a_survey_cut_short_shapes_with_a_caution() {
    let mut app = app();
    let grid = app.profile.survey.grid_deg.clone();
    let total: usize = grid.iter().map(Vec::len).product();
    let points = crate::map::grid_points(&grid);
    for (done, index) in [0, 1].into_iter().enumerate() {
        app.event(Event::SurveyNode(crate::method::survey::NodeDone {
            done,
            total,
            index,
            pose_deg: points[index].clone(),
            from_deg: vec![0.0, 0.0],
            found: vec![
                crate::analysis::Mode {
                    freq_hz: 1.8,
                    damping: Some(0.02),
                    amplitude: 1.0,
                    snr_db: 30.0,
                },
                crate::analysis::Mode {
                    freq_hz: 5.6,
                    damping: Some(0.04),
                    amplitude: 0.5,
                    snr_db: 25.0,
                },
            ],
            window_s: [0.0, 0.0],
            lossy: None,
        }));
    }
    app.event(Event::Stopped);
    assert!(app.doc.map.is_some(), "{}", app.message);
    app.view.focus = Pane::Jog;
    let caution = "map partial: 2/16 nodes — shaping from extrapolation";
    for (w, h) in [(160, 48), (80, 24)] {
        let text = screen(&app, w, h);
        assert!(text.contains(caution), "{w}×{h}: {text}");
    }
    // Pose A lies outside the two nodes measured, (0°, 0°) and (0°, 30°).
    assert!(
        app.map_caution()
            .unwrap()
            .contains("(the target lies outside the measured nodes)")
    );
    // Raw moves use no map: no caution.
    key(&mut app, KeyCode::Char('s'));
    assert!(!screen(&app, 160, 48).contains(caution));
    // A whole map, a target among its nodes: none either.
    let mut whole = self::app();
    whole.doc.map = Some(map());
    assert_eq!(whole.map_caution(), None);
    assert!(!screen(&whole, 160, 48).contains("caution"));
}

#[test]
fn on_hardware_a_survey_says_how_long_it_takes_before_it_starts() {
    let mut app = hardware_app();
    key(&mut app, KeyCode::Char('S'));
    assert!(app.outbox.is_empty(), "the survey started unasked");
    let question = &app.ask.as_ref().expect("a question").question;
    assert!(
        question.contains("about ") && question.contains("each waits for the arm to stop ringing"),
        "{question}"
    );
    // The figure is the library's estimate for this profile's grid.
    let plan = crate::method::survey::SurveyPlan::from_profile(&app.profile, None);
    let est = crate::method::survey::estimate(
        &plan,
        &crate::rig::JointInfo::of_profile(&app.profile),
        true,
    );
    assert!(
        question.contains(&format!("({:.0} s a node", est.per_node.total_s)),
        "{question}"
    );
    // The whole question fits a 160-column bar, its keys included (the help key gives way).
    let shown = screen(&app, 160, 48);
    assert!(shown.contains(question.as_str()), "{shown}");
    // The simulator's survey takes no wall time worth telling.
    let mut sim = app_with_map();
    key(&mut sim, KeyCode::Char('S'));
    assert!(!sim.message.contains("stop ringing"), "{}", sim.message);
}

#[test]
fn a_survey_nodes_wait_is_told_on_the_status_bar() {
    use crate::method::survey::{NodePhase, NodeStep};
    let mut app = hardware_app();
    app.event(Event::Busy("survey".into()));
    app.event(Event::SurveyPhase(NodePhase {
        done: 1,
        total: 16,
        pose_deg: vec![0.0, 30.0],
        step: NodeStep::Ringing {
            ringing_mps2: 0.27,
            target_mps2: 0.12,
        },
    }));
    let shown = screen(&app, 80, 24);
    assert!(
        shown.contains("survey · at node 2/16 (0°, 30°): arm ringing, IMU 0.27 → 0.12"),
        "{shown}"
    );
    app.event(Event::Idle);
    assert!(app.phase_text().is_none());
}

#[test]
fn a_recording_that_starts_is_told_the_map_the_moves_are_shaped_from() {
    let mut app = app_with_map();
    app.outbox.clear();
    app.event(Event::Recording(Some("recordings/x.mcap".into())));
    assert!(
        matches!(app.outbox.as_slice(), [crate::workbench::worker::Command::NoteMap(m)] if Some(&**m) == app.doc.map.as_ref()),
        "{:?}",
        app.outbox
    );
    // Without a map there is nothing to tell.
    let mut bare = self::app();
    bare.event(Event::Recording(Some("recordings/x.mcap".into())));
    assert!(bare.outbox.is_empty(), "{:?}", bare.outbox);
}
