//! Tests of the action adapter: parameter ranges, the least-squares fit,
//! the update rules and the observe/adapt cycle.

use super::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal, Uniform};

fn rand_vec6(rng: &mut ChaCha8Rng, lin: f64, ang: f64) -> Vec6 {
    let n = Normal::new(0.0, 1.0).unwrap();
    let mut v = Vec6::zeros();
    for i in 0..6 {
        v[i] = n.sample(rng) * if i < 3 { lin } else { ang };
    }
    v
}

/// A well-conditioned "robot inverse": W = A⁻¹ for A near 0.5 I with coupling.
fn known_w_b(rng: &mut ChaCha8Rng) -> (Mat6, Vec6) {
    let u = Uniform::new(-0.3, 0.3).unwrap();
    let mut w = Mat6::identity() * 2.0;
    for r in 0..6 {
        for c in 0..6 {
            w[(r, c)] += u.sample(rng);
        }
    }
    let b = Vec6::new(0.001, -0.002, 0.01, 0.003, 0.0, -0.004);
    (w, b)
}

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

// ---- the saved file (file.rs) ----

fn provenance() -> AdapterProvenance {
    AdapterProvenance {
        calibrated_on: AdapterSetup {
            robot: "ur5".into(),
            unit: "ur5-unit-1".into(),
            controller: "ur5".into(),
            control_rate_hz: 15.0,
        },
        calibration: CalibrationRecord {
            pattern: crate::calib::CalibPattern::Circle,
            trajectories: 10,
            steps: 50,
            seed: 7,
        },
        fit: FitRecord {
            pairs: 500,
            rejected: 2,
            rms_residual: [1e-4, 2e-4, 3e-4, 1e-3, 2e-3, 3.5e-3],
            excitation: [1e-6, 2e-6, 3e-6, 1e-5, 2e-5, 3e-5],
        },
    }
}

fn all_bits(a: &ActionAdapter) -> Vec<u64> {
    a.w0.iter()
        .chain(a.b0.iter())
        .chain(a.w.iter())
        .chain(a.b.iter())
        .chain(a.p0.iter())
        .chain(a.p.iter())
        .map(|v| v.to_bits())
        .collect()
}

#[test]
fn format_2_round_trips_bit_for_bit() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    for update in [UpdateRule::Lms { mu: 0.2 }, UpdateRule::rls(0.97)] {
        let (w, b) = known_w_b(&mut rng);
        // Awkward values: the shortest round-trip decimal of each must come
        // back as the same bits.
        let w = w.map(|v| v * (1.0 + 1e-13) + 1e-300);
        let params = AdapterParams {
            update,
            ..Default::default()
        }
        .check()
        .unwrap();
        let fresh = ActionAdapter::new(w, b * std::f64::consts::PI, params);
        let mut updated = fresh.clone();
        for _ in 0..5 {
            let d = rand_vec6(&mut rng, 0.004, 0.01);
            let u = updated.command(&d);
            updated.observe(&(d * 0.9), &u);
        }
        for (what, a) in [("fresh", &fresh), ("updated", &updated)] {
            for prov in [None, Some(provenance())] {
                let file = AdapterFile::new(a.clone(), prov.clone());
                let json = file.to_json().unwrap();
                let back = AdapterFile::from_json(&json).unwrap();
                assert_eq!(all_bits(back.adapter()), all_bits(a), "{update:?} {what}");
                assert_eq!(back.adapter(), a, "{update:?} {what}");
                assert_eq!(back.provenance(), prov.as_ref());
                assert_eq!((back.format(), back.is_legacy()), (2, false));
                // Only an updated adapter writes its online state.
                assert_eq!(json.contains("\"online\""), what == "updated", "{json}");
            }
        }
    }
    // Through a file, with the provenance.
    let (w, b) = known_w_b(&mut rng);
    let a = ActionAdapter::new(w, b, AdapterParams::default().check().unwrap());
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("adapter.json");
    AdapterFile::new(a.clone(), Some(provenance()))
        .save(&path)
        .unwrap();
    let back = AdapterFile::load(&path).unwrap();
    assert_eq!(all_bits(back.adapter()), all_bits(&a));
    assert_eq!(back.provenance(), Some(&provenance()));
    assert_eq!(
        back.origin(),
        "calibrated on ur5 (ur5 controller) at 15 Hz, unit ur5-unit-1"
    );
}

#[test]
fn format_2_writes_w_row_major_and_says_so() {
    // Non-symmetric, every entry distinct: W[i][j] = 10 i + j + 0.5.
    let w = Mat6::from_fn(|r, c| 10.0 * r as f64 + c as f64 + 0.5);
    assert_ne!(w, w.transpose());
    let b = Vec6::new(0.1, 0.2, 0.3, 0.4, 0.5, 0.6);
    let a = ActionAdapter::new(w, b, AdapterParams::default().check().unwrap());
    let json: serde_json::Value = serde_json::from_str(&a.to_json().unwrap()).unwrap();
    assert_eq!(json["format"], 2);
    assert_eq!(json["w_shape"], serde_json::json!([6, 6]));
    let first: Vec<f64> = json["w"][0]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    let w_row0: Vec<f64> = w.row(0).iter().copied().collect();
    assert_eq!(first, w_row0);
    assert_eq!(first, [0.5, 1.5, 2.5, 3.5, 4.5, 5.5]);
    for r in 0..6 {
        for c in 0..6 {
            assert_eq!(json["w"][r][c].as_f64().unwrap(), w[(r, c)]);
        }
    }
    assert_eq!(json["b"][5].as_f64().unwrap(), 0.6);
    let conv = json["convention"].as_str().unwrap();
    assert!(conv.contains("row i = output command channel i"), "{conv}");
    assert_eq!(json["rotation"], "rotation_vector");
    assert_eq!(
        json["channels"][0],
        serde_json::json!({"name": "lin_x", "unit": "m"})
    );
    assert_eq!(
        json["channels"][5],
        serde_json::json!({"name": "rot_z", "unit": "rad"})
    );
    assert!(json["provenance"].is_null());
    // And read back the same way round: the command for a unit delta in
    // input channel j is column j of W.
    let back = ActionAdapter::from_json(&json.to_string()).unwrap();
    let e1 = Vec6::new(0.0, 1.0, 0.0, 0.0, 0.0, 0.0);
    assert_eq!(back.command_unclipped(&e1) - b, w.column(1));
    assert_eq!(back.w()[(0, 1)], 1.5);
}

#[test]
fn format_1_fixture_still_loads_as_legacy() {
    let dir =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/adapter-format1");
    let file = AdapterFile::load(&dir.join("adapter.json")).unwrap();
    assert!(file.is_legacy());
    assert_eq!(file.format(), 1);
    assert!(file.provenance().is_none());
    assert_eq!(file.origin(), "legacy, no provenance");
    let setup = AdapterSetup {
        robot: "ur5".into(),
        unit: "ur5-unit-1".into(),
        controller: "ur5".into(),
        control_rate_hz: 30.0,
    };
    assert_eq!(
        file.check_setup("adapter.json", &setup).unwrap(),
        SetupCheck::NoProvenance
    );
    // The flat column-major array is read the right way round: results.json
    // of the same run lists W0 row by row.
    let results: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("results.json")).unwrap()).unwrap();
    let a = file.adapter();
    for r in 0..6 {
        for c in 0..6 {
            assert_eq!(
                results["w0"][r][c].as_f64().unwrap().to_bits(),
                a.w0()[(r, c)].to_bits(),
                "W0[{r}][{c}]"
            );
        }
        assert_eq!(results["b0"][r].as_f64().unwrap(), a.b0()[r]);
    }
    assert!(a.w0()[(0, 1)] != a.w0()[(1, 0)]);
    assert_eq!(a.w(), a.w0());
    assert_eq!(a.params(), &AdapterParams::default());
    // Re-saved, it is a format-2 file with the same numbers.
    let again = AdapterFile::from_json(&file.to_json().unwrap()).unwrap();
    assert_eq!(again.format(), 2);
    assert_eq!(all_bits(again.adapter()), all_bits(a));
    assert_eq!(again.origin(), "no provenance");
}

#[test]
fn check_setup_refuses_another_robot_controller_or_rate() {
    let a = ActionAdapter::identity(AdapterParams::default().check().unwrap());
    let file = AdapterFile::new(a, Some(provenance()));
    let here = provenance().calibrated_on;
    assert_eq!(
        file.check_setup("a.json", &here).unwrap(),
        SetupCheck::Matches
    );
    let other_unit = AdapterSetup {
        unit: "ur5-unit-7".into(),
        ..here.clone()
    };
    assert_eq!(
        file.check_setup("a.json", &other_unit).unwrap(),
        SetupCheck::OtherUnit {
            recorded: "ur5-unit-1".into(),
            deployed: "ur5-unit-7".into()
        }
    );
    let fr3 = AdapterSetup {
        robot: "fr3".into(),
        unit: "fr3-unit-1".into(),
        controller: "droid".into(),
        control_rate_hz: 15.0,
    };
    let e = file.check_setup("out/adapter.json", &fr3).unwrap_err();
    assert!(matches!(e, Error::AdapterMismatch { .. }));
    assert_eq!(
        e.to_string(),
        "out/adapter.json was calibrated on ur5 (ur5 controller) at 15 Hz; \
         this run is fr3 (droid controller) at 15 Hz"
    );
    let fast = AdapterSetup {
        control_rate_hz: 30.0,
        ..here.clone()
    };
    let e = file.check_setup("a.json", &fast).unwrap_err().to_string();
    assert!(
        e.ends_with("this run is ur5 (ur5 controller) at 30 Hz"),
        "{e}"
    );
    let other_controller = AdapterSetup {
        controller: "osc".into(),
        ..here.clone()
    };
    assert!(file.check_setup("a.json", &other_controller).is_err());
    // A rate that differs only in the last bits is the same rate.
    let same = AdapterSetup {
        control_rate_hz: 15.0 * (1.0 + 1e-15),
        ..here
    };
    assert_eq!(
        file.check_setup("a.json", &same).unwrap(),
        SetupCheck::Matches
    );
}

#[test]
fn malformed_adapter_files_are_named_errors() {
    let a = ActionAdapter::identity(AdapterParams::default().check().unwrap());
    let good: serde_json::Value = serde_json::from_str(&a.to_json().unwrap()).unwrap();
    let edit = |f: &dyn Fn(&mut serde_json::Value)| {
        let mut v = good.clone();
        f(&mut v);
        AdapterFile::from_json(&v.to_string())
            .unwrap_err()
            .to_string()
    };
    let e = edit(&|v| v["format"] = 3.into());
    assert!(e.contains("unsupported adapter file format 3"), "{e}");
    let e = edit(&|v| v["w"][2] = serde_json::json!([1.0, 2.0]));
    assert!(e.contains("`w` must be 6 rows of 6"), "{e}");
    let e = edit(&|v| v["w_shape"] = serde_json::json!([36]));
    assert!(e.contains("adapter JSON"), "{e}");
    let e = edit(&|v| v["b"] = serde_json::json!([0.0]));
    assert!(e.contains("`b` must be 6 numbers"), "{e}");
    let e = edit(&|v| v["channels"][0]["unit"] = "mm".into());
    assert!(e.contains("lin_x (mm)"), "{e}");
    let e = edit(&|v| v["rotation"] = "euler_xyz".into());
    assert!(e.contains("rotation `euler_xyz`"), "{e}");
    let e = edit(&|v| v["params"]["update"]["mu"] = 1.5.into());
    assert!(e.contains("update.mu"), "{e}");
    let mut v = good.clone();
    v["b"][0] = 12345.5.into();
    let text = v.to_string().replace("12345.5", "1e309");
    let e = AdapterFile::from_json(&text).unwrap_err().to_string();
    assert!(e.contains("adapter JSON"), "{e}");
    // The path names the file on load.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("broken.json");
    let mut v = good.clone();
    v["format"] = 9.into();
    std::fs::write(&path, v.to_string()).unwrap();
    let e = AdapterFile::load(&path).unwrap_err().to_string();
    assert!(e.starts_with(&path.display().to_string()), "{e}");
}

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
