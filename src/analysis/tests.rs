use super::synth::{FreeDecay, G, MPU6050_NOISE_DENSITY, SynthMode, accuracy_cases};
use super::*;

fn relative(estimate: f64, truth: f64) -> f64 {
    (estimate - truth).abs() / truth
}

#[test]
fn two_mode_accuracy_meets_the_bar() {
    let mut analyzer = Analyzer::new(AnalysisConfig::default()).unwrap();
    let mut failures = Vec::new();
    for case in (0..2).flat_map(accuracy_cases) {
        let x = case.samples();
        let result = analyzer.analyze(&x, case.sample_rate_hz).unwrap();
        let label = format!(
            "{:.0} Hz {:.0} s ζ {:.2}/{:.2}",
            case.sample_rate_hz, case.duration_s, case.modes[0].zeta, case.modes[1].zeta
        );
        if result.modes.len() != 2 {
            failures.push(format!("{label}: found {} modes", result.modes.len()));
            continue;
        }
        if case.duration_s < 3.0 {
            continue; // reported by the bench's table; the bar is for records of 3 s and more
        }
        for (mode, truth) in result.modes.iter().zip(&case.modes) {
            let f_err = relative(mode.freq_hz, truth.freq_hz);
            let z_err = mode
                .damping
                .map_or(f64::INFINITY, |z| relative(z, truth.zeta));
            if f_err > 0.005 || z_err > 0.25 {
                failures.push(format!(
                    "{label}: mode {:.1} Hz: f {:.4} (err {:.3} %), ζ {:?} (err {:.1} %)",
                    truth.freq_hz,
                    mode.freq_hz,
                    100.0 * f_err,
                    mode.damping,
                    100.0 * z_err
                ));
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn amplitude_and_snr_are_physical() {
    let case = FreeDecay::two_mode((0.02, 0.04), 500.0, 4.0, 7);
    let mut analyzer = Analyzer::new(AnalysisConfig::default()).unwrap();
    let result = analyzer.analyze(&case.samples(), 500.0).unwrap();
    assert!(
        (result.modes[0].amplitude - 2.0).abs() < 0.04,
        "{:?}",
        result.modes
    );
    assert!((result.modes[1].amplitude - 1.0).abs() < 0.04);
    assert!(result.modes.iter().all(|m| m.snr_db > 20.0));
}

#[test]
fn pure_noise_has_no_modes() {
    let mut analyzer = Analyzer::new(AnalysisConfig::default()).unwrap();
    for seed in 0..20 {
        let noise = FreeDecay {
            modes: vec![],
            ..FreeDecay::two_mode((0.0, 0.0), 500.0, 4.0, seed)
        };
        let result = analyzer.analyze(&noise.samples(), 500.0).unwrap();
        assert!(result.modes.is_empty(), "seed {seed}: {:?}", result.modes);
    }
}

#[test]
fn strongest_modes_come_first_in_selection_and_sorted_by_frequency() {
    let mut case = FreeDecay::two_mode((0.02, 0.02), 500.0, 4.0, 3);
    case.modes.push(SynthMode {
        freq_hz: 7.5,
        zeta: 0.02,
        amplitude: 4.0,
        phase: 0.0,
    });
    let x = case.samples();
    let config = AnalysisConfig {
        max_modes: 2,
        ..AnalysisConfig::default()
    };
    let result = Analyzer::new(config).unwrap().analyze(&x, 500.0).unwrap();
    let freqs: Vec<f64> = result
        .modes
        .iter()
        .map(|m| (m.freq_hz * 10.0).round() / 10.0)
        .collect();
    assert_eq!(freqs, vec![1.9, 7.5]); // By tip displacement (a/ω²): 1.9 Hz at 2 m/s², then 7.5 Hz at 8 m/s²; 3.8 Hz at 1 m/s² moves least
    let all = Analyzer::new(AnalysisConfig {
        max_modes: 5,
        ..config
    })
    .unwrap()
    .analyze(&x, 500.0);
    assert_eq!(all.unwrap().modes.len(), 3);
}

#[test]
fn auto_axis_picks_the_ringing_one() {
    let ring = FreeDecay::two_mode((0.02, 0.04), 200.0, 4.0, 1).samples();
    let quiet = |offset: f64, seed| {
        FreeDecay {
            modes: vec![],
            offset,
            ..FreeDecay::two_mode((0.0, 0.0), 200.0, 4.0, seed)
        }
        .samples()
    };
    let (x, z) = (quiet(0.0, 2), quiet(G, 3));
    let mut analyzer = Analyzer::new(AnalysisConfig::default()).unwrap();
    let result = analyzer
        .analyze_axes([&x, &ring, &z], 200.0, AxisChoice::Auto)
        .unwrap();
    assert_eq!(result.axis, Some(Axis::Y));
    assert_eq!(result.modes.len(), 2);
    let fixed = analyzer.analyze_axes([&x, &ring, &z], 200.0, AxisChoice::Fixed(Axis::Z));
    assert!(fixed.unwrap().modes.is_empty());
}

#[test]
fn manual_picks_are_refined_by_the_same_code() {
    let case = FreeDecay::two_mode((0.02, 0.04), 500.0, 4.0, 11);
    let x = case.samples();
    let mut analyzer = Analyzer::new(AnalysisConfig::default()).unwrap();
    let auto = analyzer.analyze(&x, 500.0).unwrap();
    let manual = analyzer.analyze_at(&x, 500.0, &[3.6, 2.1], 0.5).unwrap();
    assert_eq!(auto.modes.len(), manual.modes.len());
    for (a, m) in auto.modes.iter().zip(&manual.modes) {
        assert!(relative(a.freq_hz, m.freq_hz) < 1e-9);
        assert!(relative(a.damping.unwrap(), m.damping.unwrap()) < 1e-6);
    }
    let single = analyzer.analyze_at(&x, 500.0, &[1.8], 0.5).unwrap();
    assert_eq!(single.modes.len(), 1);
    assert!(relative(single.modes[0].freq_hz, 1.9) < 0.005);
}

#[test]
fn sub_bin_refinement_beats_the_bin_spacing() {
    // One clean mode between bins: the refined FFT peak alone is far better than a bin.
    let case = FreeDecay {
        modes: vec![SynthMode {
            freq_hz: 2.13,
            zeta: 0.01,
            amplitude: 1.0,
            phase: 0.0,
        }],
        ..FreeDecay::two_mode((0.0, 0.0), 250.0, 4.0, 5)
    };
    let x = detrend(&case.samples());
    let spectrum = SpectrumEngine::default().amplitude(&x, 250.0, 4, true);
    let floor = peaks::noise_floor(&spectrum, (0.5, 20.0));
    let criteria = PeakCriteria {
        band: (0.5, 20.0),
        max_peaks: 1,
        min_snr_db: 12.0,
        min_prominence_db: 6.0,
        min_separation_hz: 0.25,
        record_s: 4.0,
    };
    let peak = peaks::find_peaks(&spectrum, floor, &criteria)[0];
    let damped = 2.13 * (1.0f64 - 0.01 * 0.01).sqrt();
    assert!(
        (peak.freq_hz - damped).abs() < 0.25 / 20.0,
        "{}",
        peak.freq_hz
    );
}

#[test]
fn bad_windows_are_errors_not_panics() {
    let mut analyzer = Analyzer::new(AnalysisConfig::default()).unwrap();
    assert_eq!(
        analyzer.analyze(&[0.0; 8], 100.0),
        Err(AnalysisError::TooFewSamples(8))
    );
    assert!(matches!(
        analyzer.analyze(&[0.0; 100], 100.0),
        Err(AnalysisError::TooShort { .. })
    ));
    assert!(matches!(
        analyzer.analyze(&[0.0; 400], 30.0),
        Err(AnalysisError::AboveNyquist { .. })
    ));
    let mut x = vec![0.0; 400];
    x[17] = f64::NAN;
    assert_eq!(
        analyzer.analyze(&x, 100.0),
        Err(AnalysisError::NonFinite(17))
    );
    assert_eq!(
        analyzer.analyze(&[0.0; 400], 0.0),
        Err(AnalysisError::BadSampleRate(0.0))
    );
    assert!(
        Analyzer::new(AnalysisConfig {
            band: (5.0, 1.0),
            ..Default::default()
        })
        .is_err()
    );
    assert_eq!(
        analyzer.analyze(&vec![0.0; MAX_WINDOW_SAMPLES + 1], 100.0),
        Err(AnalysisError::TooManySamples(MAX_WINDOW_SAMPLES + 1))
    );
    for (modes, pad) in [(0, 4), (MAX_MODES + 1, 4), (2, 0), (2, 1 << 20)] {
        assert!(
            Analyzer::new(AnalysisConfig {
                max_modes: modes,
                pad_factor: pad,
                ..Default::default()
            })
            .is_err(),
            "{modes} modes, pad {pad}"
        );
    }
    assert!(
        Analyzer::new(AnalysisConfig {
            band: (1e-6, 20.0),
            ..Default::default()
        })
        .is_err()
    );
}

#[test]
fn a_stuck_accelerometer_has_no_modes_and_says_so() {
    let mut analyzer = Analyzer::new(AnalysisConfig::default()).unwrap();
    // Gravity on one axis, nothing on the others: every sample the same.
    let g = vec![G; 4000];
    let zero = vec![0.0; 4000];
    assert_eq!(analyzer.analyze(&g, 1000.0), Err(AnalysisError::Constant));
    assert_eq!(
        analyzer.analyze_axes([&zero, &zero, &g], 1000.0, AxisChoice::Auto),
        Err(AnalysisError::Stuck)
    );
    assert_eq!(
        analyzer.analyze_axes([&zero, &zero, &g], 1000.0, AxisChoice::Fixed(Axis::Y)),
        Err(AnalysisError::ConstantAxis(Axis::Y))
    );
    // Toggling by one count of a ±2 g MPU6050 is still stuck.
    let lsb = 4.0 * G / 65536.0;
    let toggling: Vec<f64> = (0..4000)
        .map(|i| G + lsb * f64::from(u8::from(i % 7 == 0)))
        .collect();
    assert_eq!(
        analyzer.analyze(&toggling, 1000.0),
        Err(AnalysisError::Constant)
    );
    // A slow drift is detrended away; what is left is round-off, which is no mode (it stood
    // 60–80 dB over a floor of round-off before).
    let drift: Vec<f64> = (0..4000).map(|i| G + 1e-6 * i as f64).collect();
    let result = analyzer.analyze(&drift, 1000.0).unwrap();
    assert!(result.modes.is_empty(), "{:?}", result.modes);
    // One live axis among stuck ones is the one analysed.
    let live = FreeDecay::two_mode((0.02, 0.04), 1000.0, 4.0, 3).samples();
    let n = live.len();
    let result = analyzer
        .analyze_axes([&g[..n], &live, &zero[..n]], 1000.0, AxisChoice::Auto)
        .unwrap();
    assert_eq!(result.axis, Some(Axis::Y));
    assert_eq!(result.modes.len(), 2);
}

#[test]
fn noise_density_is_mpu6050_level() {
    // σ per sample at 1 kHz: 400 µg/√Hz · √500 Hz ≈ 0.088 m/s².
    let quiet = FreeDecay {
        modes: vec![],
        ..FreeDecay::two_mode((0.0, 0.0), 1000.0, 10.0, 9)
    };
    let x = detrend(&quiet.samples());
    let sigma = (x.iter().map(|v| v * v).sum::<f64>() / x.len() as f64).sqrt();
    let expected = MPU6050_NOISE_DENSITY * 500f64.sqrt();
    assert!(relative(sigma, expected) < 0.05, "{sigma} vs {expected}");
}
