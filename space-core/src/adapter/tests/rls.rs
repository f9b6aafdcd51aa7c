//! RLS started from the calibration fit: equivalence with the batch fit,
//! forgetting, determinism and the starting covariance.

use super::*;

/// RLS parameters with forgetting factor `lambda` and a covariance bound
/// high enough never to act in these tests.
fn rls_params(lambda: f64) -> ValidAdapterParams {
    AdapterParams {
        update: UpdateRule::Rls {
            forgetting: lambda,
            initial_covariance: 1.0,
            max_covariance_trace: 1e12,
        },
        ..Default::default()
    }
    .check()
    .unwrap()
}

/// `n` pairs `(Δp, u = W Δp + b + noise)` of the map `(w, b)`, command noise
/// of standard deviation `noise` (m / rad).
fn pairs_of(rng: &mut ChaCha8Rng, w: &Mat6, b: &Vec6, n: usize, noise: f64) -> Vec<(Vec6, Vec6)> {
    (0..n)
        .map(|_| {
            let d = rand_vec6(rng, 0.005, 0.01);
            let u = w * d + b + rand_vec6(rng, noise, noise);
            (d, u)
        })
        .collect()
}

#[test]
fn rls_without_forgetting_from_the_fit_is_the_batch_least_squares_fit() {
    // Closed form: RLS with λ = 1 started from the fit of the first pairs
    // (P0 = their information inverse) gives, after the rest, the ordinary
    // least-squares fit of all of them. Noisy pairs, so the fit is not the
    // true map and the agreement is not trivial. Epsilon: 1e-9 on W entries
    // (≈ 2) and b (≈ 1e-2): two algebraically equal solutions of a problem
    // whose condition number is ≈ 1e4 (deltas ≈ 5e-3 against the intercept's
    // 1), in f64.
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    let (w, b) = known_w_b(&mut rng);
    let pairs = pairs_of(&mut rng, &w, &b, 500, 1e-4);
    let (calib, online) = pairs.split_at(200);
    let (mut ad, _) =
        ActionAdapter::calibrate(calib.iter().map(|(d, u)| (d, u)), rls_params(1.0)).unwrap();
    for (d, u) in online {
        assert_eq!(ad.observe(d, u), ObserveOutcome::Updated);
    }
    let (batch, _) =
        ActionAdapter::calibrate(pairs.iter().map(|(d, u)| (d, u)), rls_params(1.0)).unwrap();
    let err_w = (ad.w() - batch.w0()).abs().max();
    let err_b = (ad.b() - batch.b0()).abs().max();
    assert!(err_w < 1e-9, "W differs from the batch fit by {err_w}");
    assert!(err_b < 1e-9, "b differs from the batch fit by {err_b}");
    // And the batch fit is not the true map (the noise shows).
    assert!((batch.w0() - w).abs().max() > 1e-4);
}

#[test]
fn rls_without_forgetting_on_noiseless_data_converges_to_the_exact_map() {
    // A stale start (the fit of another map), then noiseless pairs of the
    // true one. Closed form with λ = 1: Θ_n = (Θ0 I0 + Σ u xᵀ)(I0 + Σ x xᵀ)⁻¹,
    // I0 the calibration information; its error against the true map is
    // (Θ0 − Θ) I0 (I0 + Σ x xᵀ)⁻¹, which shrinks as 1 / n: with the new
    // pairs drawn like the 200 calibration ones, ≈ (Θ0 − Θ) · 200 / (200 + n).
    // After 20 000 updates: ≈ 1 % of the start's error; allowed 1.5 %.
    let mut rng = ChaCha8Rng::seed_from_u64(22);
    let (w_old, b) = known_w_b(&mut rng);
    let (w, _) = known_w_b(&mut rng);
    let b_old = b * 3.0;
    let calib = pairs_of(&mut rng, &w_old, &b_old, 200, 0.0);
    let (mut ad, _) =
        ActionAdapter::calibrate(calib.iter().map(|(d, u)| (d, u)), rls_params(1.0)).unwrap();
    let start = (ad.w() - w).abs().max();
    let start_b = (ad.b() - b).abs().max();
    assert!(start > 0.1, "{start}");
    for (d, u) in pairs_of(&mut rng, &w, &b, 20_000, 0.0) {
        ad.observe(&d, &u);
    }
    let err_w = (ad.w() - w).abs().max();
    let err_b = (ad.b() - b).abs().max();
    assert!(err_w < 0.015 * start, "W error {err_w} (start {start})");
    assert!(err_b < 0.015 * start_b, "b error {err_b} (start {start_b})");
    // ... and keeps converging: the error after 20 000 more is about half.
    for (d, u) in pairs_of(&mut rng, &w, &b, 20_000, 0.0) {
        ad.observe(&d, &u);
    }
    let later = (ad.w() - w).abs().max();
    assert!(later < 0.7 * err_w, "{later} vs {err_w}");
}

/// Updates RLS with forgetting `lambda`, started from a 500-pair fit of a
/// plant, needs to get `b_z` within 10 % of the bias a new payload needs
/// (the first within `limit`, else `None`).
fn rls_steps_to_track_payload(lambda: f64, limit: usize) -> Option<usize> {
    let mut rng = ChaCha8Rng::seed_from_u64(23);
    let (w, b) = known_w_b(&mut rng);
    let calib = pairs_of(&mut rng, &w, &b, 500, 1e-5);
    let (mut ad, _) =
        ActionAdapter::calibrate(calib.iter().map(|(d, u)| (d, u)), rls_params(lambda)).unwrap();
    // The payload: the arm now sags 5 mm per tick in z, so the command that
    // achieves Δp is W (Δp − sag) + b, i.e. b' = b − W sag.
    let sag = Vec6::new(0.0, 0.0, -0.005, 0.0, 0.0, 0.0);
    let b_needed = b - w * sag;
    let a_mat = w.try_inverse().unwrap();
    for t in 0..limit {
        let target = rand_vec6(&mut rng, 0.005, 0.01);
        let u = ad.command(&target);
        let obs = a_mat * (u - b) + sag;
        ad.observe(&obs, &u);
        if (ad.b()[2] - b_needed[2]).abs() < 0.1 * (b_needed[2] - b[2]).abs() {
            return Some(t + 1);
        }
    }
    None
}

#[test]
fn rls_with_forgetting_tracks_a_step_change_faster_than_without() {
    // λ = 1 weighs the 500 calibration pairs like the new ones: after n
    // updates the bias has moved n / (500 + n) of the way, 90 % only after
    // ≈ 4500 updates. With λ < 1 the old pairs weigh 500 λⁿ against the new
    // ones' (1 − λⁿ) / (1 − λ): 90 % after ≈ 58 updates for λ = 0.9 and
    // ≈ 380 for λ = 0.99.
    let fast = rls_steps_to_track_payload(0.9, 1000).expect("λ = 0.9 never tracked");
    let default =
        rls_steps_to_track_payload(DEFAULT_RLS_FORGETTING, 1000).expect("λ = 0.99 never tracked");
    assert!(rls_steps_to_track_payload(1.0, 1000).is_none());
    assert!((40..100).contains(&fast), "λ = 0.9 took {fast} updates");
    assert!(
        (250..600).contains(&default),
        "λ = 0.99 took {default} updates"
    );
}

#[test]
fn rls_from_the_fit_gives_the_same_bits_for_the_same_inputs() {
    // Same calibration, same observations: the same bits (W, b, P and
    // their starting values).
    let run = || {
        let mut rng = ChaCha8Rng::seed_from_u64(24);
        let (w, b) = known_w_b(&mut rng);
        let calib = pairs_of(&mut rng, &w, &b, 300, 1e-4);
        let (mut ad, _) = ActionAdapter::calibrate(
            calib.iter().map(|(d, u)| (d, u)),
            AdapterParams {
                update: UpdateRule::rls_default(),
                ..Default::default()
            }
            .check()
            .unwrap(),
        )
        .unwrap();
        for (d, u) in pairs_of(&mut rng, &(w * 1.1), &b, 400, 1e-4) {
            ad.observe(&d, &u);
        }
        ad
    };
    let (a, b) = (run(), run());
    assert_eq!(all_bits(&a), all_bits(&b));
    assert_eq!(a.stats().updates, 400);
    // The forgetting moved it away from the calibration.
    assert_ne!(a.w(), a.w0());
}

#[test]
fn rls_starts_from_the_fits_information_bounded_by_the_trace_limit() {
    let mut rng = ChaCha8Rng::seed_from_u64(25);
    let (w, b) = known_w_b(&mut rng);
    let calib = pairs_of(&mut rng, &w, &b, 300, 1e-4);
    let mut ls = LeastSquares::new();
    for (d, u) in &calib {
        ls.push(d, u);
    }
    let fit = ls.fit(0.0).unwrap();
    let a = ActionAdapter::from_fit(&fit, rls_params(0.99));
    assert_eq!(a.p0, fit.information_inverse);
    // The information inverse times the information is the identity.
    let mut info = Mat7::zeros();
    for (d, _) in &calib {
        let x = Vec7::from([d[0], d[1], d[2], d[3], d[4], d[5], 1.0]);
        info += x * x.transpose();
    }
    let id = a.p0 * info;
    assert!((id - Mat7::identity()).abs().max() < 1e-8, "{id}");
    // A trace bound below the information inverse's trace scales it down.
    let tr = fit.information_inverse.trace();
    let capped = AdapterParams {
        update: UpdateRule::Rls {
            forgetting: 0.99,
            initial_covariance: 1.0,
            max_covariance_trace: tr / 4.0,
        },
        ..Default::default()
    }
    .check()
    .unwrap();
    let a = ActionAdapter::from_fit(&fit, capped);
    assert!((a.p0.trace() - tr / 4.0).abs() < 1e-9 * tr);
    // The forgetting factor is validated: (0, 1].
    for bad in [0.0, -0.5, 1.0 + 1e-12, f64::NAN, f64::INFINITY] {
        let p = AdapterParams {
            update: UpdateRule::rls(bad),
            ..Default::default()
        };
        let err = p.check().unwrap_err().to_string();
        assert!(err.contains("update.forgetting"), "{bad}: {err}");
    }
    assert!(AdapterParams {
        update: UpdateRule::rls(1.0),
        ..Default::default()
    }
    .check()
    .is_ok());
}
