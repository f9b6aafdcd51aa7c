//! The saved adapter file (`file.rs`): format 2, the legacy format 1,
//! the set-up check and malformed files.

use super::*;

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
