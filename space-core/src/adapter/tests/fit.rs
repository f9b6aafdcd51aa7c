//! The least-squares fit of `W0, b0` from calibration pairs.

use super::*;

#[test]
fn fit_recovers_known_map_from_noisy_pairs() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let (w, b) = known_w_b(&mut rng);
    let mut ls = LeastSquares::new();
    for _ in 0..500 {
        let d = rand_vec6(&mut rng, 0.005, 0.01);
        // command noise 1e-5 (m / rad)
        let u = w * d + b + rand_vec6(&mut rng, 1e-5, 1e-5);
        ls.push(&d, &u);
    }
    let fit = ls.fit(0.0).unwrap();
    // Tolerance: with σ_u = 1e-5, σ_Δp = 5e-3 / 1e-2 and 500 pairs the
    // standard error of a W entry is ≈ σ_u / (σ_Δp √n) ≤ 1e-4; allow 10×.
    let err_w = (fit.w - w).abs().max();
    let err_b = (fit.b - b).abs().max();
    assert!(err_w < 1e-3, "W error {err_w}");
    assert!(err_b < 1e-5, "b error {err_b}");
    assert_eq!(fit.pairs, 500);
    assert!(
        fit.rmse.max() < 2e-5 && fit.rmse.min() > 5e-6,
        "{}",
        fit.rmse
    );
}

#[test]
fn fit_exact_data_is_exact() {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let (w, b) = known_w_b(&mut rng);
    let pairs: Vec<(Vec6, Vec6)> = (0..100)
        .map(|_| {
            let d = rand_vec6(&mut rng, 0.005, 0.01);
            (d, w * d + b)
        })
        .collect();
    let params = AdapterParams::default().check().unwrap();
    let (a, fit) = ActionAdapter::calibrate(pairs.iter().map(|(d, u)| (d, u)), params).unwrap();
    assert!((a.w() - w).abs().max() < 1e-9);
    assert!((a.b() - b).abs().max() < 1e-11);
    // The residual comes from the co-moments, whose cancellation floor is
    // ≈ sqrt(ε · var(u)) ≈ 1e-10 here.
    assert!(fit.rmse.max() < 1e-8, "{}", fit.rmse);
}

#[test]
fn fit_rejects_non_finite_with_count() {
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let (w, b) = known_w_b(&mut rng);
    let mut ls = LeastSquares::new();
    for i in 0..60 {
        let mut d = rand_vec6(&mut rng, 0.005, 0.01);
        let u = w * d + b;
        if i % 10 == 0 {
            d[2] = f64::NAN;
        }
        if i % 10 == 1 {
            d[4] = f64::INFINITY;
        }
        ls.push(&d, &u);
    }
    assert_eq!(ls.rejected(), 12);
    let fit = ls.fit(0.0).unwrap();
    assert_eq!(fit.rejected, 12);
    assert!((fit.w - w).abs().max() < 1e-9);
}

#[test]
fn fit_too_few_pairs() {
    let mut ls = LeastSquares::new();
    for _ in 0..6 {
        ls.push(&Vec6::repeat(0.001), &Vec6::repeat(0.002));
    }
    ls.push(&Vec6::repeat(f64::NAN), &Vec6::zeros());
    match ls.fit(0.0) {
        Err(Error::TooFewPairs {
            needed,
            got,
            rejected,
        }) => {
            assert_eq!((needed, got, rejected), (7, 6, 1));
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn fit_names_unexcited_directions() {
    // Only linear x and angular z move.
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let mut ls = LeastSquares::new();
    for _ in 0..100 {
        let mut d = Vec6::zeros();
        d[0] = rng.random_range(-0.01..0.01);
        d[5] = rng.random_range(-0.02..0.02);
        ls.push(&d, &(d * 2.0));
    }
    let err = ls.fit(0.0).unwrap_err();
    let msg = err.to_string();
    match err {
        Error::RankDeficient {
            rank,
            pairs,
            unexcited,
        } => {
            assert_eq!(rank, 2);
            assert_eq!(pairs, 100);
            // The unexcited directions are the y, z, rx, ry axes.
            assert_eq!(unexcited.matches('[').count(), 4);
        }
        other => panic!("{other:?}"),
    }
    assert!(msg.contains("only 2 of 6"), "{msg}");
    // With a ridge term it fits and leaves unexcited columns at zero.
    let fit = ls.fit(1e-9).unwrap();
    assert!((fit.w[(0, 0)] - 2.0).abs() < 1e-2);
    assert!(fit.w[(1, 1)].abs() < 1e-9);
}

/// Found by the `adapter_update` fuzzer: a subnormal ridge term (valid:
/// finite and >= 0) on unexcited data gave `1 / (ridge · n) = inf` and a
/// NaN `W`, returned as a successful fit.
#[test]
fn fit_that_overflows_is_an_error() {
    let mut ls = LeastSquares::new();
    for _ in 0..35 {
        ls.push(&Vec6::zeros(), &Vec6::zeros());
    }
    let ridge = f64::from_bits(0x100); // ≈ 1.3e-321
    assert!(matches!(ls.fit(ridge), Err(Error::NonFinite { .. })));
    // A normal ridge still fits such data (to W = 0).
    assert_eq!(ls.fit(1e-9).unwrap().w, Mat6::zeros());
    // Huge (finite) pairs: an error or a finite fit, never a non-finite one.
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    for (lin, gain) in [
        (1e-150, 1e300),
        (1e150, 1e150),
        (1e-300, 1e10),
        (1.0, 1e308),
    ] {
        let mut ls = LeastSquares::new();
        for _ in 0..20 {
            let d = rand_vec6(&mut rng, lin, lin);
            ls.push(&d, &(d * gain));
        }
        if let Ok(fit) = ls.fit(0.0) {
            let all = fit
                .w
                .iter()
                .chain(fit.b.iter())
                .chain(fit.information_inverse.iter());
            assert!(all.copied().all(f64::is_finite), "{lin} {gain}: {}", fit.w);
        }
    }
}

#[test]
fn fit_all_zero_and_duplicated_rows() {
    let mut ls = LeastSquares::new();
    for _ in 0..50 {
        ls.push(&Vec6::zeros(), &Vec6::zeros());
    }
    assert!(matches!(
        ls.fit(0.0),
        Err(Error::RankDeficient { rank: 0, .. })
    ));
    let mut ls = LeastSquares::new();
    let d = Vec6::new(0.001, 0.002, 0.0, 0.0, 0.01, 0.0);
    for _ in 0..50 {
        ls.push(&d, &d);
    }
    assert!(matches!(
        ls.fit(0.0),
        Err(Error::RankDeficient { rank: 0, .. })
    ));
}
