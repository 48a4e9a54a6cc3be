//! Accuracy table: quell's analysis against the plain highest-bin estimate (unpadded,
//! unwindowed FFT; damping from the half-power bandwidth) on the synthetic two-mode decays of
//! the test suite, over many noise seeds. Run with `cargo bench --bench accuracy`.
#![allow(clippy::unwrap_used, clippy::indexing_slicing)] // a test that panics fails, as it should

use quell::analysis::synth::{
    ACCURACY_DURATIONS, ACCURACY_RATES, ACCURACY_ZETAS, FreeDecay, accuracy_cases,
};
use quell::analysis::{AnalysisConfig, Analyzer, Mode, baseline_estimate};

const SEEDS: u64 = 10;

/// Worst relative errors (%) over a group of cases: f1, f2, ζ1, ζ2; and missed detections.
#[derive(Default, Clone, Copy)]
struct Worst {
    err: [f64; 4],
    missed: usize,
    runs: usize,
}

impl Worst {
    fn add(&mut self, case: &FreeDecay, modes: &[Mode]) {
        self.runs += 1;
        if modes.len() != 2 {
            self.missed += 1;
            return;
        }
        for (k, (m, truth)) in modes.iter().zip(&case.modes).enumerate() {
            let f = 100.0 * (m.freq_hz / truth.freq_hz - 1.0).abs();
            let z = m
                .damping
                .map_or(f64::INFINITY, |z| 100.0 * (z / truth.zeta - 1.0).abs());
            self.err[k] = self.err[k].max(f);
            self.err[2 + k] = self.err[2 + k].max(z);
        }
    }
}

/// "ours | plain" for one error column; a method that found nothing shows a dash.
fn cell(ours: &Worst, plain: &Worst, k: usize) -> String {
    let show = |w: &Worst, digits: usize| {
        if w.missed == w.runs {
            format!("{:>6}", "–")
        } else {
            format!("{:>6.digits$}", w.err[k])
        }
    };
    format!("{} | {}", show(ours, 2), show(plain, 1))
}

fn main() {
    let mut analyzer = Analyzer::new(AnalysisConfig::default()).unwrap();
    let groups = ACCURACY_ZETAS.len() * ACCURACY_DURATIONS.len();
    let mut ours = vec![Worst::default(); groups];
    let mut plain = vec![Worst::default(); groups];
    for seed in 0..SEEDS {
        for (index, case) in accuracy_cases(seed).iter().enumerate() {
            let group = index / ACCURACY_RATES.len();
            let x = case.samples();
            let fs = case.sample_rate_hz;
            ours[group].add(case, &analyzer.analyze(&x, fs).unwrap().modes);
            plain[group].add(case, &baseline_estimate(&x, fs, (0.5, 20.0), 2));
        }
    }
    println!(
        "worst relative error (%) over {} rates × {SEEDS} noise seeds; ours | plain highest-bin",
        ACCURACY_RATES.len()
    );
    println!(
        "{:<11} {:>4}  {:^15}  {:^15}  {:^15}  {:^15}  missed",
        "ζ1/ζ2", "T(s)", "f1 1.9 Hz", "f2 3.8 Hz", "ζ1", "ζ2"
    );
    for (g, (o, p)) in ours.iter().zip(&plain).enumerate() {
        let (z1, z2) = ACCURACY_ZETAS[g / ACCURACY_DURATIONS.len()];
        let secs = ACCURACY_DURATIONS[g % ACCURACY_DURATIONS.len()];
        println!(
            "{:<11} {secs:>4.0}  {}  {}  {}  {}  {}/{} | {}/{}",
            format!("{z1:.2}/{z2:.2}"),
            cell(o, p, 0),
            cell(o, p, 1),
            cell(o, p, 2),
            cell(o, p, 3),
            o.missed,
            o.runs,
            p.missed,
            p.runs
        );
    }
}
