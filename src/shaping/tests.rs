use proptest::prelude::*;

use super::design::{ei, mzv, zv, zv_k0, zvd};
use super::*;

const KINDS: [ShaperKind; 4] = ShaperKind::ALL;

fn build(kind: ShaperKind, f: f64, zeta: f64) -> Shaper {
    design(kind, f, Damping::Zeta(zeta)).unwrap()
}

#[test]
fn zv_is_the_papers_formula() {
    let s = zv_k0(2.0, 0.8).unwrap();
    let imp = s.impulses();
    assert_eq!(imp.len(), 2);
    assert!((imp[0].a - 1.0 / 1.8).abs() < 1e-15);
    assert!((imp[1].a - 0.8 / 1.8).abs() < 1e-15);
    assert_eq!(imp[0].t, 0.0);
    assert!((imp[1].t - 0.25).abs() < 1e-15);
}

#[test]
fn zv_nulls_its_mode() {
    for &(f, z) in &[
        (1.9, 0.0),
        (1.9, 0.02),
        (3.8, 0.04),
        (0.7, 0.3),
        (12.0, 0.08),
    ] {
        let s = zv(f, z).unwrap();
        assert!(s.residual_vibration(f, z) < 1e-9, "f {f} ζ {z}");
    }
}

#[test]
fn k0_form_and_zeta_form_agree() {
    for &(f, z) in &[(1.9, 0.02), (3.8, 0.05), (1.0, 0.2)] {
        let damped = f * (1.0f64 - z * z).sqrt();
        let a = zv(f, z).unwrap();
        let b = zv_k0(damped, k0_from_zeta(z)).unwrap();
        for (p, q) in a.impulses().iter().zip(b.impulses()) {
            assert!((p.t - q.t).abs() < 1e-12 && (p.a - q.a).abs() < 1e-12);
        }
        assert!((zeta_from_k0(k0_from_zeta(z)) - z).abs() < 1e-12);
        let via_design = design(ShaperKind::Zv, damped, Damping::K0(k0_from_zeta(z))).unwrap();
        assert_eq!(via_design, b);
    }
}

#[test]
fn k0_of_one_is_the_undamped_zv() {
    let s = zv_k0(1.9, 1.0).unwrap();
    assert_eq!(s, zv(1.9, 0.0).unwrap());
}

#[test]
fn every_kind_nulls_or_limits_its_mode() {
    for z in [0.0, 0.02, 0.08] {
        assert!(zvd(3.0, z).unwrap().residual_vibration(3.0, z) < 1e-9);
        assert!(mzv(3.0, z).unwrap().residual_vibration(3.0, z) < 1e-9);
        // EI lets the vibration rise to its tolerance near the design frequency, and no higher.
        let s = ei(3.0, z, 0.05).unwrap();
        let v = s.residual_vibration(3.0, z);
        assert!((0.045..=0.05 + 1e-9).contains(&v), "EI at ζ {z}: {v}");
        let top = (0..=400)
            .map(|k| s.residual_vibration(3.0 * (0.92 + 0.16 * k as f64 / 400.0), z))
            .fold(0.0, f64::max);
        assert!((top - 0.05).abs() < 1e-6, "EI hump at ζ {z}: {top}");
    }
}

#[test]
fn zvd_is_zv_squared() {
    let zv = zv(2.5, 0.03).unwrap();
    let zvd = zvd(2.5, 0.03).unwrap();
    let sq = zv.convolve(&zv);
    for (p, q) in zvd.impulses().iter().zip(sq.impulses()) {
        assert!((p.t - q.t).abs() < 1e-12 && (p.a - q.a).abs() < 1e-12);
    }
}

#[test]
fn chain_nulls_both_modes_and_durations_add() {
    let (f1, f2, z1, z2) = (1.9, 3.8, 0.02, 0.04);
    let a = zv(f1, z1).unwrap();
    let b = zv(f2, z2).unwrap();
    let chain = Shaper::chain([&a, &b]).unwrap();
    assert!(chain.residual_vibration(f1, z1) < 1e-9);
    assert!(chain.residual_vibration(f2, z2) < 1e-9);
    assert!((chain.duration() - (a.duration() + b.duration())).abs() < 1e-12);
    assert_eq!(chain.impulses().len(), 4);
}

#[test]
fn coincident_impulses_merge() {
    // ZV(f) * ZV(2f): impulses at 0, T/4, T/2, 3T/4 (none coincide); ZV(f) * ZV(f) has T/2 twice.
    let a = zv(2.0, 0.0).unwrap();
    let c = a.convolve(&a);
    assert_eq!(c.impulses().len(), 3);
    assert!((c.impulses()[1].a - 0.5).abs() < 1e-15);
}

#[test]
fn insensitivity_bands_widen_from_zv_to_ei() {
    let width = |s: Shaper| {
        let (lo, hi) = s.insensitivity_band(2.0, 0.02, 0.05).unwrap();
        assert!(lo < 2.0 && hi > 2.0);
        (hi - lo) / 2.0
    };
    let zv_w = width(zv(2.0, 0.02).unwrap());
    let mzv_w = width(mzv(2.0, 0.02).unwrap());
    let zvd_w = width(zvd(2.0, 0.02).unwrap());
    let ei_w = width(ei(2.0, 0.02, 0.05).unwrap());
    // Textbook values (undamped): ZV ±3 %, ZVD ±14 %, EI ±20 %: check the order and size.
    assert!((0.05..0.08).contains(&zv_w), "zv {zv_w}");
    assert!(
        zv_w < mzv_w && mzv_w < zvd_w && zvd_w < ei_w,
        "{zv_w} {mzv_w} {zvd_w} {ei_w}"
    );
    assert!((0.25..0.32).contains(&zvd_w), "zvd {zvd_w}");
    assert!((0.35..0.45).contains(&ei_w), "ei {ei_w}");
}

#[test]
fn no_band_when_the_shaper_misses() {
    let s = zv(2.0, 0.0).unwrap();
    assert_eq!(s.insensitivity_band(3.0, 0.0, 0.05), None);
}

#[test]
fn bad_parameters_are_errors() {
    assert_eq!(zv(0.0, 0.0), Err(ShaperError::FrequencyOutOfRange(0.0)));
    assert!(matches!(
        zv(-1.0, 0.0),
        Err(ShaperError::FrequencyOutOfRange(_))
    ));
    assert!(matches!(
        zv(f64::NAN, 0.0),
        Err(ShaperError::FrequencyOutOfRange(_))
    ));
    assert_eq!(zvd(1.0, 1.0), Err(ShaperError::DampingOutOfRange(1.0)));
    assert_eq!(
        ei(1.0, -0.1, 0.05),
        Err(ShaperError::DampingOutOfRange(-0.1))
    );
    assert_eq!(
        ei(1.0, 0.1, 1.5),
        Err(ShaperError::ToleranceOutOfRange(1.5))
    );
    assert_eq!(zv_k0(1.0, 0.0), Err(ShaperError::K0OutOfRange(0.0)));
    assert_eq!(zv_k0(1.0, 1.2), Err(ShaperError::K0OutOfRange(1.2)));
    assert!("zz".parse::<ShaperKind>().is_err());
    assert_eq!("ZVD".parse::<ShaperKind>(), Ok(ShaperKind::Zvd));
    assert_eq!(Shaper::new(vec![]), Err(ShaperError::Empty));
    assert!(matches!(
        Shaper::new(vec![Impulse { t: 0.0, a: 0.5 }, Impulse { t: 0.0, a: 0.5 }]),
        Err(ShaperError::BadTime { index: 1, .. })
    ));
    assert!(matches!(
        Shaper::new(vec![Impulse { t: 0.0, a: 0.5 }]),
        Err(ShaperError::NotUnitSum(_))
    ));
}

#[test]
fn quantities_outside_their_physical_bounds_are_refused() {
    // The attack report's values: each an abort (allocation) or a hang before.
    for f in [1e-6, 1e-300, 0.049, 500.1, f64::INFINITY] {
        assert_eq!(zv(f, 0.0), Err(ShaperError::FrequencyOutOfRange(f)));
    }
    assert!(zv(MIN_FREQ_HZ, 0.0).is_ok() && zv(MAX_FREQ_HZ, 0.0).is_ok());
    let almost_one = 0.999_999_999_999_999_9;
    assert_eq!(
        zv(1.0, almost_one),
        Err(ShaperError::DampingOutOfRange(almost_one))
    );
    assert!(zvd(1.0, MAX_ZETA).is_ok());
    assert_eq!(zv_k0(1.0, 0.01), Err(ShaperError::K0OutOfRange(0.01)));
    assert!(design(ShaperKind::Ei, 1.0, Damping::K0(MIN_K0)).is_ok());
    // The slowest, most damped shaper of every kind stays within the delay bound.
    for kind in KINDS {
        let s = design(kind, MIN_FREQ_HZ, Damping::Zeta(MAX_ZETA)).unwrap();
        assert!(s.duration() <= MAX_DURATION_S, "{kind}: {}", s.duration());
    }
}

#[test]
fn chains_are_bounded_before_they_are_convolved() {
    let one = zv(40.0, 0.0).unwrap();
    let eight = vec![&one; MAX_CHAIN_MODES];
    assert!(Shaper::chain(eight).is_ok());
    // 25 modes would be 2²⁵ impulses: refused by count, not by running out of memory.
    assert_eq!(
        Shaper::chain(vec![&one; 25]),
        Err(ShaperError::TooManyModes(25))
    );
    let slow = zvd(0.05, 0.0).unwrap(); // 20 s
    assert!(matches!(
        Shaper::chain([&slow, &slow]),
        Err(ShaperError::TooLong(d)) if (d - 40.0).abs() < 1e-9
    ));
    let late = vec![Impulse { t: 0.0, a: 0.5 }, Impulse { t: 1e6, a: 0.5 }];
    assert!(matches!(Shaper::new(late), Err(ShaperError::TooLong(_))));
    let many: Vec<Impulse> = (0..MAX_IMPULSES + 1)
        .map(|k| Impulse {
            t: k as f64 * 1e-3,
            a: 1.0 / (MAX_IMPULSES + 1) as f64,
        })
        .collect();
    assert!(matches!(
        Shaper::new(many),
        Err(ShaperError::TooManyImpulses(_))
    ));
}

#[test]
fn a_streaming_shaper_refuses_a_delay_it_cannot_hold() {
    let s = zvd(0.05, 0.0).unwrap(); // 20 s
    // control.rate_hz = 1e9 would have allocated 2·10¹⁰ samples.
    assert!(matches!(
        StreamingShaper::new(&s, 1e-9),
        Err(ShaperError::TooManySamples { .. })
    ));
    for dt in [0.0, -1e-3, f64::NAN, f64::INFINITY] {
        assert!(matches!(
            StreamingShaper::new(&s, dt),
            Err(ShaperError::BadSamplePeriod(_))
        ));
    }
    // The longest shaper at 10 kHz fits.
    let longest = Shaper::new(vec![
        Impulse { t: 0.0, a: 0.5 },
        Impulse {
            t: MAX_DURATION_S,
            a: 0.5,
        },
    ])
    .unwrap();
    let f = StreamingShaper::new(&longest, 1e-4).unwrap();
    assert_eq!(f.latency_samples(), 300_000);
}

#[test]
fn trapezoid_reaches_its_target_within_limits() {
    let tr = Trapezoid {
        t0: 1.0,
        from: 0.0,
        to: 1.0,
        v_max: 2.0,
        a_max: 8.0,
    };
    // 0.25 s accelerating, 0.25 s at cruise, 0.25 s decelerating.
    assert!((tr.duration() - 0.75).abs() < 1e-12);
    assert_eq!(tr.value(0.5), 0.0);
    assert_eq!(tr.value(2.0), 1.0);
    assert!((tr.value(1.375) - 0.5).abs() < 1e-12);
    let short = Trapezoid {
        t0: 0.0,
        from: 2.0,
        to: 1.5,
        v_max: 10.0,
        a_max: 2.0,
    };
    assert!((short.duration() - 1.0).abs() < 1e-12);
    assert!((short.value(short.duration() / 2.0) - 1.75).abs() < 1e-12);
}

#[test]
fn sampled_reference_interpolates_and_holds() {
    let s = Sampled {
        t0: 1.0,
        dt: 0.5,
        values: vec![0.0, 1.0, 3.0],
    };
    assert_eq!(s.value(0.0), 0.0);
    assert!((s.value(1.25) - 0.5).abs() < 1e-15);
    assert!((s.value(1.75) - 2.0).abs() < 1e-15);
    assert_eq!(s.value(9.0), 3.0);
}

#[test]
fn streaming_matches_exact_application() {
    let chain = Shaper::chain([&zv(1.9, 0.02).unwrap(), &ei(3.7, 0.04, 0.05).unwrap()]).unwrap();
    let dt = 1.0 / 333.0; // delays fall between samples
    let values: Vec<f64> = (0..2000)
        .map(|n| (n as f64 * 0.01).sin() + (n / 300) as f64)
        .collect();
    let reference = Sampled {
        t0: 0.0,
        dt,
        values: values.clone(),
    };
    let mut stream = StreamingShaper::new(&chain, dt).unwrap();
    for (n, &x) in values.iter().enumerate() {
        let y = stream.push(x);
        let exact = chain.apply(&reference, n as f64 * dt);
        assert!((y - exact).abs() < 1e-12, "sample {n}: {y} vs {exact}");
    }
    assert_eq!(
        stream.latency_samples(),
        (chain.duration() / dt).ceil() as usize
    );
}

#[test]
fn streaming_integer_delays_are_exact() {
    let s = zv_k0(2.5, 1.0).unwrap(); // T/2 = 0.2 s = 200 samples at 1 kHz
    let mut f = StreamingShaper::new(&s, 1e-3).unwrap();
    f.reset(0.0);
    let out: Vec<f64> = (0..400).map(|_| f.push(1.0)).collect();
    assert_eq!(out[0], 0.5);
    assert_eq!(out[199], 0.5);
    assert_eq!(out[200], 1.0);
}

proptest! {
    #![proptest_config(crate::testing::proptest_cases(100))]

    /// Retuned mid-stream, to a longer chain or a shorter one, the filter goes on as a fresh
    /// filter of the new chain fed the whole input would: the past it needs is kept.
    #[test]
    fn a_retuned_stream_shapes_on_as_the_new_chain_would_from_the_start(
        f1 in 0.5f64..20.0, f2 in 0.5f64..20.0, zeta in 0.0f64..0.2,
        inputs in proptest::collection::vec(-1.0f64..1.0, 1..200),
        later in proptest::collection::vec(-1.0f64..1.0, 1..2000),
    ) {
        let dt = 1e-3;
        let (first, second) = (zv(f1, zeta).unwrap(), zvd(f2, zeta).unwrap());
        let mut retuned = StreamingShaper::new(&first, dt).unwrap();
        let mut fresh = StreamingShaper::new(&second, dt).unwrap();
        for &x in &inputs {
            retuned.push(x);
            fresh.push(x);
        }
        // The retuned filter's history may be shorter than the inputs: what it forgot stands
        // at its oldest input, which only matches the fresh filter's past while it kept all.
        let kept = inputs.len() < (0.5 / f1 / dt) as usize + 2;
        retuned.retune(&second, dt).unwrap();
        for (n, &x) in later.iter().enumerate() {
            let (a, b) = (retuned.push(x), fresh.push(x));
            // Once the new chain reaches back no further than the retune, always.
            if kept || n > fresh.latency_samples() {
                proptest::prop_assert!((a - b).abs() < 1e-12, "sample {n}: {a} vs {b}");
            }
        }
    }
}

proptest! {
    #![proptest_config(crate::testing::proptest_cases(200))]

    #[test]
    fn shapers_have_unit_dc_gain_and_null_their_mode(
        f in 0.2f64..50.0, zeta in 0.0f64..0.3, kind_index in 0usize..4,
    ) {
        let kind = KINDS[kind_index];
        let s = build(kind, f, zeta);
        let sum: f64 = s.impulses().iter().map(|i| i.a).sum();
        prop_assert!((sum - 1.0).abs() < 1e-12);
        prop_assert!((s.response(0.0).norm() - 1.0).abs() < 1e-12);
        prop_assert!(s.impulses().windows(2).all(|w| w[0].t < w[1].t));
        prop_assert!(s.impulses()[0].t == 0.0);
        let v = s.residual_vibration(f, zeta);
        if kind == ShaperKind::Ei {
            prop_assert!(v <= 0.0500001);
        } else {
            prop_assert!(v < 1e-9, "{} left {}", kind, v);
        }
    }

    #[test]
    fn positive_shapers_preserve_a_step_without_overshoot(
        f1 in 0.5f64..10.0, f2 in 0.5f64..10.0, z in 0.0f64..0.2,
        k1 in 0usize..4, k2 in 0usize..4, from in -2.0f64..2.0, to in -2.0f64..2.0,
    ) {
        let chain = Shaper::chain([&build(KINDS[k1], f1, z), &build(KINDS[k2], f2, z)]).unwrap();
        prop_assert!(chain.is_positive());
        let step = Step { t0: 0.0, from, to };
        let (lo, hi) = (from.min(to), from.max(to));
        let end = chain.duration();
        for k in 0..=400 {
            let t = -0.1 + (end + 0.2) * k as f64 / 400.0;
            let v = chain.apply(&step, t);
            prop_assert!(v >= lo - 1e-12 && v <= hi + 1e-12);
        }
        prop_assert!((chain.apply(&step, end + 1e-6) - to).abs() < 1e-12);
        prop_assert!((chain.duration()
            - build(KINDS[k1], f1, z).duration() - build(KINDS[k2], f2, z).duration()).abs() < 1e-12);
    }

    #[test]
    fn chains_null_every_mode(f1 in 0.5f64..5.0, ratio in 1.3f64..4.0, z in 0.0f64..0.1) {
        let f2 = f1 * ratio;
        let chain = Shaper::chain([&zv(f1, z).unwrap(), &zv(f2, z).unwrap()]).unwrap();
        prop_assert!(chain.residual_vibration(f1, z) < 1e-9);
        prop_assert!(chain.residual_vibration(f2, z) < 1e-9);
    }

    #[test]
    fn streaming_matches_exact_for_any_shaper(
        f in 0.5f64..20.0, z in 0.0f64..0.2, kind_index in 0usize..4, rate in 50.0f64..2000.0,
    ) {
        let s = build(KINDS[kind_index], f, z);
        let dt = 1.0 / rate;
        let values: Vec<f64> = (0..500).map(|n| ((n * 7919) % 101) as f64 / 10.0).collect();
        let reference = Sampled { t0: 0.0, dt, values: values.clone() };
        let mut stream = StreamingShaper::new(&s, dt).unwrap();
        for (n, &x) in values.iter().enumerate() {
            let y = stream.push(x);
            prop_assert!((y - s.apply(&reference, n as f64 * dt)).abs() < 1e-9);
        }
    }
}
