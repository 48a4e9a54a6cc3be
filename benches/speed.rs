//! Speed targets: one 4096-sample window analysed (peaks and damping included) under 1 ms, and
//! the streaming shaper over 1 M samples under 10 ms.
#![allow(clippy::unwrap_used, clippy::indexing_slicing)] // a test that panics fails, as it should

use criterion::{Criterion, criterion_group, criterion_main};
use quell::analysis::synth::{FreeDecay, G};
use quell::analysis::{AnalysisConfig, Analyzer, AxisChoice};
use quell::shaping::{Damping, Shaper, ShaperKind, StreamingShaper, design};
use std::hint::black_box;

fn window_4096() -> FreeDecay {
    FreeDecay::two_mode((0.02, 0.04), 1000.0, 4.096, 1)
}

fn analysis(c: &mut Criterion) {
    let case = window_4096();
    let x = case.samples();
    assert_eq!(x.len(), 4096);
    let mut analyzer = Analyzer::new(AnalysisConfig::default()).unwrap();
    assert_eq!(analyzer.analyze(&x, 1000.0).unwrap().modes.len(), 2);
    c.bench_function("analyze 4096-sample window (one axis)", |b| {
        b.iter(|| analyzer.analyze(black_box(&x), 1000.0).unwrap())
    });
    let quiet = FreeDecay {
        modes: vec![],
        offset: G,
        ..case.clone()
    }
    .samples();
    c.bench_function("analyze 4096-sample window (three axes, auto)", |b| {
        b.iter(|| {
            analyzer
                .analyze_axes([&quiet, black_box(&x), &quiet], 1000.0, AxisChoice::Auto)
                .unwrap()
        })
    });
}

fn streaming(c: &mut Criterion) {
    let chain = Shaper::chain(&[
        design(ShaperKind::Zv, 1.9, Damping::Zeta(0.02)).unwrap(),
        design(ShaperKind::Zv, 3.8, Damping::Zeta(0.04)).unwrap(),
    ])
    .unwrap();
    let input: Vec<f64> = (0..1_000_000).map(|n| ((n / 5000) % 2) as f64).collect();
    c.bench_function("streaming ZV·ZV chain over 1M samples at 1 kHz", |b| {
        b.iter(|| {
            let mut filter = StreamingShaper::new(&chain, 1e-3).unwrap();
            let mut sum = 0.0;
            for &x in black_box(&input) {
                sum += filter.push(x);
            }
            sum
        })
    });
}

criterion_group!(benches, analysis, streaming);
criterion_main!(benches);
