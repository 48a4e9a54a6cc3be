//! Speed targets: a full 160 × 48 frame with live traces, a shaped move's spectrum over the
//! raw one with the chain's |H(f)|, and the heatmap of a 4 × 4 map rendered in < 1 ms, both
//! as live traces redraw it (the spectrum's drawing kept) and after a move (drawn afresh); the heatmap's cells sampled afresh (after a map edit) in a
//! few ms at most; the state update per IMU sample allocation-free (see the Trace test) and
//! cheap.
#![allow(clippy::unwrap_used, clippy::indexing_slicing)] // a test that panics fails, as it should

use criterion::{Criterion, criterion_group, criterion_main};
use quell::method::moves::{MoveSpec, execute};
use quell::method::survey::{SurveyPlan, run};
use quell::profile::Profile;
use quell::rig::sim::SimRig;
use quell::rig::{Pace, Rig};
use quell::schedule::chain_for;
use quell::workbench::raster::{self, Layer, Source};
use quell::workbench::theme::{Palette, Theme};
use quell::workbench::tui::app::App;
use quell::workbench::tui::render;
use quell::workbench::worker::{Event, outcome};
use ratatui::Terminal;
use ratatui::backend::TestBackend;
use std::hint::black_box;

fn workbench() -> (App, Vec<quell::rig::Sample>) {
    let profile = Profile::resolve(Some("sim")).unwrap();
    let theme = Theme::resolve(Some("dark"), Palette::TrueColor).unwrap();
    let mut rig = SimRig::new(&profile, Pace::AsFastAsPossible).unwrap();
    let map = run(&mut rig, &SurveyPlan::from_profile(&profile, None), |_| {})
        .unwrap()
        .map;
    let mut app = App::new(
        profile.clone(),
        theme,
        "simulated flexible arm".into(),
        Some(map),
    );
    let to = vec![0.8, 0.8];
    let spec = MoveSpec {
        from: vec![0.0, 0.0],
        to: to.clone(),
        shaper: None,
        window_s: 8.0,
        control_rate_hz: 200.0,
        limits: None,
    };
    let record = execute(&mut rig, &spec).unwrap();
    app.event(Event::Samples(record.samples.clone()));
    app.event(Event::MoveDone(Box::new(outcome(
        &record,
        &to,
        (None, None),
        &profile,
        rig.sample_rate_hz(),
    ))));
    // The same move shaped: the spectrum pane draws it over the raw one with |H(f)|.
    let to_deg: Vec<f64> = to.iter().map(|r: &f64| r.to_degrees()).collect();
    let chain = chain_for(
        app.doc.map.as_ref().unwrap(),
        &[0.0, 0.0],
        &to_deg,
        &app.policy(),
    )
    .unwrap()
    .shaper;
    let mut back = SimRig::new(&profile, Pace::AsFastAsPossible).unwrap();
    let shaped = MoveSpec {
        shaper: Some(chain.clone()),
        ..spec
    };
    let record = execute(&mut back, &shaped).unwrap();
    for s in &record.samples {
        let mut s = s.clone();
        s.t += app.now;
        app.sample(&s);
    }
    app.event(Event::MoveDone(Box::new(outcome(
        &record,
        &to,
        (Some(profile.shaping.kind), Some(&chain)),
        &profile,
        back.sample_rate_hz(),
    ))));
    assert!(app.spectrum.view.as_ref().unwrap().compare.is_some());
    (app, record.samples)
}

fn frame(c: &mut Criterion) {
    let (app, samples) = workbench();
    let mut terminal = Terminal::new(TestBackend::new(160, 48)).unwrap();
    c.bench_function(
        "render a 160x48 frame (10 s of traces, the shaped spectrum over the raw one, the heatmap)",
        |b| {
            b.iter(|| {
                terminal.draw(|f| render(black_box(&app), f)).unwrap();
            })
        },
    );
    // The frame after a move, when the spectrum pane draws its new view afresh.
    c.bench_function(
        "render a 160x48 frame, the spectrum drawn afresh (as after a move)",
        |b| {
            b.iter(|| {
                app.spectrum.redraw();
                terminal.draw(|f| render(black_box(&app), f)).unwrap();
            })
        },
    );
    // The map pane's plot at 160 × 48 (72 × 15 cells), sampled afresh as after a map edit.
    let map = app.doc.map.clone().unwrap();
    let axes: [&[f64]; 2] = [&map.meta.axes_deg[0], &map.meta.axes_deg[1]];
    let grid = raster::Frame::of(axes, 72, 15);
    for layer in [Layer::Frequency, Layer::Uncertainty] {
        c.bench_function(&format!("sample the heatmap's cells ({layer:?})"), |b| {
            b.iter(|| raster::sample(Source::Map(black_box(&map)), axes, &grid, layer, 0))
        });
    }
    let (mut app, _) = workbench();
    c.bench_function("state update per IMU sample", |b| {
        let mut i = 0;
        b.iter(|| {
            let mut s = samples[i % samples.len()].clone();
            s.t += i as f64;
            app.sample(black_box(&s));
            i += 1;
        })
    });
}

criterion_group!(benches, frame);
criterion_main!(benches);
