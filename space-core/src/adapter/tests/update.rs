//! The online update rules (LMS, NLMS, RLS), input rejection, rollback,
//! clipping, reset and the JSON state.

use super::*;

#[test]
fn lms_matches_paper_update_exactly() {
    let params = AdapterParams::default().check().unwrap();
    let w0 = Mat6::identity() * 1.5;
    let b0 = Vec6::new(0.0, 0.0, 0.01, 0.0, 0.0, 0.0);
    let mut a = ActionAdapter::new(w0, b0, params);
    let obs = Vec6::new(0.004, -0.001, 0.002, 0.01, 0.0, -0.003);
    let u = Vec6::new(0.01, 0.0, 0.01, 0.02, 0.0, 0.0);
    a.observe(&obs, &u);
    let e = w0 * obs + b0 - u;
    let w1 = w0 - 0.2 * e * obs.transpose();
    let b1 = b0 - 0.2 * e;
    assert!((a.w() - w1).abs().max() < 1e-16);
    assert!((a.b() - b1).abs().max() < 1e-16);
}

/// Drive the adapter on a linear plant Δp = A u + c and return the steps
/// it took to get the commanded-vs-needed bias within 10 %.
fn steps_to_track_bias_step(rule: UpdateRule) -> usize {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    // Plant: achieves half the command, then a payload adds a sag of
    // -1 cm per tick in z (c_z jumps from 0 to -0.01 * 0.5).
    let a_mat = Mat6::identity() * 0.5;
    let w_true = Mat6::identity() * 2.0;
    let params = AdapterParams {
        update: rule,
        ..Default::default()
    }
    .check()
    .unwrap();
    let mut ad = ActionAdapter::new(w_true, Vec6::zeros(), params);
    let c = Vec6::new(0.0, 0.0, -0.005, 0.0, 0.0, 0.0);
    // The bias that cancels the sag: b_z = -W c = 0.01.
    let b_needed = -(w_true * c)[2];
    for t in 0..2000 {
        let target = rand_vec6(&mut rng, 0.005, 0.01);
        let u = ad.command(&target);
        let obs = a_mat * u + c;
        ad.observe(&obs, &u);
        if (ad.b()[2] - b_needed).abs() < 0.1 * b_needed {
            return t + 1;
        }
    }
    usize::MAX
}

#[test]
fn lms_tracks_step_change_in_bias() {
    // Measured: LMS with μ = 0.2 gets b_z within 10 % of the new bias in
    // 11 steps (the bias channel contracts by ≈ (1 − μ) per step: 0.8^11 ≈ 0.09).
    let n = steps_to_track_bias_step(UpdateRule::Lms { mu: 0.2 });
    eprintln!("LMS: {n} steps");
    assert!((9..=14).contains(&n), "LMS took {n} steps");
    let n = steps_to_track_bias_step(UpdateRule::Nlms { mu: 0.2, eps: 0.0 });
    assert!((9..=14).contains(&n), "NLMS took {n} steps");
    let n = steps_to_track_bias_step(UpdateRule::rls(0.95));
    assert!(n <= 10, "RLS took {n} steps");
}

#[test]
fn rls_from_identity_converges_to_true_map() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let (w, b) = known_w_b(&mut rng);
    let a_mat = w.try_inverse().unwrap();
    let params = AdapterParams {
        update: UpdateRule::Rls {
            forgetting: 1.0,
            initial_covariance: 1e6,
            max_covariance_trace: 1e9,
        },
        ..Default::default()
    }
    .check()
    .unwrap();
    let mut ad = ActionAdapter::identity(params);
    for _ in 0..200 {
        let u = rand_vec6(&mut rng, 0.01, 0.02);
        let obs = a_mat * (u - b);
        ad.observe(&obs, &u);
    }
    assert!(
        (ad.w() - w).abs().max() < 1e-3,
        "{}",
        (ad.w() - w).abs().max()
    );
    assert!((ad.b() - b).abs().max() < 1e-5);
}

#[test]
fn reset_is_bit_identical() {
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let (w, b) = known_w_b(&mut rng);
    for rule in [
        UpdateRule::Lms { mu: 0.2 },
        UpdateRule::Nlms { mu: 0.5, eps: 1e-6 },
        UpdateRule::rls(0.99),
    ] {
        let params = AdapterParams {
            update: rule,
            ..Default::default()
        }
        .check()
        .unwrap();
        let mut ad = ActionAdapter::new(w, b, params);
        let fresh = ad.clone();
        for _ in 0..50 {
            let t = rand_vec6(&mut rng, 0.005, 0.01);
            let u = ad.command(&t);
            ad.observe(&(t * 0.7), &u);
        }
        assert_ne!(ad.w(), fresh.w());
        ad.reset();
        let bits = |m: &Mat6| m.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(ad.w()), bits(fresh.w()));
        assert_eq!(
            ad.b().iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
            fresh.b().iter().map(|v| v.to_bits()).collect::<Vec<_>>()
        );
        assert_eq!(ad, fresh);
    }
}

#[test]
fn non_finite_and_outliers_are_skipped_and_counted() {
    let params = AdapterParams::default().check().unwrap();
    let mut ad = ActionAdapter::identity(params);
    let u = Vec6::repeat(0.01);
    assert_eq!(
        ad.observe(&Vec6::repeat(f64::NAN), &u),
        ObserveOutcome::SkippedNonFinite
    );
    assert_eq!(
        ad.observe(&Vec6::zeros(), &Vec6::repeat(f64::NEG_INFINITY)),
        ObserveOutcome::SkippedNonFinite
    );
    assert_eq!(
        ad.observe(&Vec6::repeat(1e300), &u),
        ObserveOutcome::SkippedOutlier
    );
    assert_eq!(ad.stats().skipped_non_finite, 2);
    assert_eq!(ad.stats().skipped_outlier, 1);
    assert_eq!(ad.w(), &Mat6::identity());
    // Huge commands with a plausible observation are outliers too.
    for _ in 0..1000 {
        ad.observe(&Vec6::repeat(0.3), &Vec6::repeat(1e300));
    }
    assert_eq!(ad.stats().skipped_outlier, 1001);
    // Adversarial but accepted inputs (largest allowed norms, random
    // signs): W and b stay finite and bounded.
    let mut rng = ChaCha8Rng::seed_from_u64(13);
    for _ in 0..100_000 {
        let d = rand_vec6(&mut rng, 1.0, 1.0).normalize() * 0.999;
        let u = rand_vec6(&mut rng, 1.0, 1.0).normalize() * 0.999;
        ad.observe(&d, &u);
    }
    assert!(ad
        .w()
        .iter()
        .chain(ad.b().iter())
        .all(|v| v.is_finite() && v.abs() < 1e3));
    // An absurd starting map (e.g. a corrupt calibration) is never
    // updated into inf/NaN: the update is refused and counted.
    ad.set_initial(Mat6::identity() * 1e300, Vec6::zeros());
    assert_eq!(
        ad.observe(&Vec6::repeat(0.3), &Vec6::repeat(0.01)),
        ObserveOutcome::RolledBack
    );
    assert_eq!(ad.stats().rolled_back, 1);
    assert!(ad.w().iter().all(|v| v.is_finite()));
    // Non-finite target: zero command.
    assert_eq!(ad.command(&Vec6::repeat(f64::NAN)), Vec6::zeros());
}

/// The finiteness check after an update sums `W`'s columns and `b`: it
/// refuses non-finite results, and (by design) a map whose finite entries
/// are so large that their sum overflows; both leave `W` and `b` as they
/// were, bit for bit.
#[test]
fn an_update_into_absurd_magnitudes_is_rolled_back_bit_for_bit() {
    let params = AdapterParams::default().check().unwrap();
    let mut w0 = Mat6::identity();
    // column 5 holds two entries near f64::MAX; an observation without a
    // component along it keeps the error small
    w0[(0, 5)] = 1.7e308;
    w0[(1, 5)] = 1.7e308;
    let mut ad = ActionAdapter::new(w0, Vec6::zeros(), params);
    let o = Vec6::new(0.01, 0.0, 0.0, 0.0, 0.0, 0.0);
    let before = (*ad.w(), *ad.b());
    assert_eq!(ad.observe(&o, &(o * 0.9)), ObserveOutcome::RolledBack);
    assert_eq!(ad.stats().rolled_back, 1);
    let bits = |m: &Mat6| m.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(ad.w()), bits(&before.0));
    assert_eq!(ad.b(), &before.1);
    // an ordinary map updates
    let mut ad = ActionAdapter::identity(params);
    assert_eq!(ad.observe(&o, &(o * 0.9)), ObserveOutcome::Updated);
}

/// Found by the `adapter_update` fuzzer: RLS with a tiny (valid)
/// forgetting factor inflated `P` until one update's gain overflowed `W`
/// to -inf.
#[test]
fn rls_update_that_would_overflow_is_rolled_back() {
    let params = AdapterParams {
        update: UpdateRule::Rls {
            forgetting: 1e-250,
            initial_covariance: 1.0,
            max_covariance_trace: 1e300,
        },
        ..Default::default()
    }
    .check()
    .unwrap();
    let mut ad = ActionAdapter::identity(params);
    let mut rng = ChaCha8Rng::seed_from_u64(17);
    let mut rolled_back = false;
    for _ in 0..200 {
        let d = rand_vec6(&mut rng, 0.3, 0.3);
        let u = rand_vec6(&mut rng, 0.3, 0.3);
        rolled_back |= ad.observe(&d, &u) == ObserveOutcome::RolledBack;
        let all = ad.w().iter().chain(ad.b().iter()).chain(ad.p.iter());
        assert!(all.copied().all(f64::is_finite), "{}", ad.w());
    }
    assert!(
        rolled_back,
        "the test no longer reaches an overflowing update"
    );
    assert!(ad.stats().rolled_back > 0);
}

#[test]
fn diverging_learning_rate_is_refused() {
    for mu in [0.0, -0.1, 1.0, 5.0, f64::NAN] {
        let p = AdapterParams {
            update: UpdateRule::Lms { mu },
            ..Default::default()
        };
        let err = p.check().unwrap_err().to_string();
        assert!(err.contains("update.mu"), "{err}");
    }
    let p = AdapterParams {
        update: UpdateRule::rls(1.5),
        ..Default::default()
    };
    assert!(p.check().is_err());
}

#[test]
fn command_is_clipped_by_limits() {
    let params = AdapterParams::default().check().unwrap();
    let mut ad = ActionAdapter::new(Mat6::identity() * 10.0, Vec6::zeros(), params);
    let u = ad.command(&Vec6::new(0.05, 0.0, 0.0, 0.05, 0.0, 0.0));
    assert!((u[0] - 0.075).abs() < 1e-15);
    assert!((u[3] - 0.15).abs() < 1e-15);
    assert_eq!(ad.stats().clipped, 1);
    assert!(ad
        .set_limits(CommandLimits {
            lin_max: 0.0,
            ang_max: 1.0
        })
        .is_err());
    ad.set_limits_clamped(CommandLimits {
        lin_max: 100.0,
        ang_max: f64::NAN,
    });
    assert_eq!(ad.params().limits.lin_max, 10.0);
    assert_eq!(ad.params().limits.ang_max, 0.15);
}

#[test]
fn json_round_trip_and_file() {
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let (w, b) = known_w_b(&mut rng);
    let params = AdapterParams {
        update: UpdateRule::rls(0.98),
        ..Default::default()
    }
    .check()
    .unwrap();
    let mut ad = ActionAdapter::new(w, b, params);
    ad.observe(&Vec6::repeat(0.002), &Vec6::repeat(0.004));
    let back = ActionAdapter::from_json(&ad.to_json().unwrap()).unwrap();
    assert_eq!(back, ad);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("adapter.json");
    ad.save(&path).unwrap();
    assert_eq!(ActionAdapter::load(&path).unwrap(), ad);
    // invalid params in JSON are refused
    let bad = ad.to_json().unwrap().replace("0.98", "1.7");
    assert!(ActionAdapter::from_json(&bad).is_err());
    let missing = ActionAdapter::load(&dir.path().join("nope.json")).unwrap_err();
    assert!(missing.to_string().contains("nope.json"));
}

#[test]
fn frozen_keeps_the_other_validated_settings() {
    let v = AdapterParams {
        ridge: 1e-6,
        ..Default::default()
    }
    .check()
    .unwrap();
    let f = v.frozen();
    assert_eq!(f.get().update, UpdateRule::Frozen);
    assert_eq!(f.get().ridge, 1e-6);
    assert_eq!(
        f,
        AdapterParams {
            update: UpdateRule::Frozen,
            ..*v.get()
        }
        .check()
        .unwrap()
    );
}
