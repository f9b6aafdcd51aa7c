//! `space reproduce --smoke` (all thirteen experiments, seed 0, 2 worker
//! threads) gives exactly the numbers, claims and table rows of
//! `golden/reproduce-smoke.json` (made before the library refactor and
//! regenerated deliberately when issue 13 changed the simulator's physics
//! and when issue 14 changed the learner (gripper head, input features),
//! and when issue 15 gave every claim its verdict and 95 % intervals under
//! one rule; its `made_with` says so). Training's GEMM gives the same bits
//! with AVX-512, AVX2 or neither, but other arithmetic (libm's `sin`, `ln`
//! and `exp`, which glibc picks by CPU) is not promised to, so on a CPU with
//! other SIMD features only the experiments that train nothing are
//! compared (and the test says so).

use std::process::Command;

/// The experiments whose numbers come from the simulator alone.
const UNTRAINED: [&str; 2] = ["replay", "calib-traj"];

/// The CPU features that pick the SIMD builds, as the golden file records
/// them (`x86_64+avx2+avx512f+fma` on the machine that made it).
fn cpu_features() -> String {
    let mut tag = vec![std::env::consts::ARCH.to_string()];
    #[cfg(target_arch = "x86_64")]
    for (name, on) in [
        ("avx2", std::arch::is_x86_feature_detected!("avx2")),
        ("avx512f", std::arch::is_x86_feature_detected!("avx512f")),
        ("fma", std::arch::is_x86_feature_detected!("fma")),
    ] {
        if on {
            tag.push(name.into());
        }
    }
    tag.join("+")
}

#[test]
fn reproduce_smoke_matches_the_golden_file() {
    let golden: serde_json::Value =
        serde_json::from_str(include_str!("golden/reproduce-smoke.json")).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let threads = golden["threads"].as_u64().unwrap().to_string();
    let out = Command::new(env!("CARGO_BIN_EXE_space"))
        .args([
            "reproduce",
            "--smoke",
            "--seed",
            "0",
            "--threads",
            &threads,
            "--out",
        ])
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "stderr: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let now: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("results.json")).unwrap())
            .unwrap();
    assert_eq!(now["preset"]["name"], golden["preset"]);
    assert_eq!(now["seed"], golden["seed"]);

    let here = cpu_features();
    let same_cpu = golden["cpu_features"].as_str() == Some(here.as_str());
    if !same_cpu {
        eprintln!(
            "this CPU's features are {here}, the golden file's {}: trained policies may \
             differ with other SIMD builds, so only {UNTRAINED:?} are compared",
            golden["cpu_features"]
        );
    }
    let experiments = now["experiments"].as_array().unwrap();
    let want = golden["experiments"].as_array().unwrap();
    let ids = |v: &[serde_json::Value]| -> Vec<String> {
        v.iter()
            .map(|e| e["id"].as_str().unwrap().to_string())
            .collect()
    };
    assert_eq!(
        ids(experiments),
        ids(want),
        "the experiments, in report order"
    );
    let mut compared = 0;
    for (e, g) in experiments.iter().zip(want) {
        let id = e["id"].as_str().unwrap();
        if !same_cpu && !UNTRAINED.contains(&id) {
            continue;
        }
        for key in ["numbers", "claims", "rows"] {
            assert_eq!(
                e[key], g[key],
                "{id}: {key} differ from the golden file\n now: {}\n golden: {}",
                e[key], g[key]
            );
        }
        compared += 1;
    }
    assert!(compared >= UNTRAINED.len());
    // The report renders from these numbers.
    let report = std::fs::read_to_string(dir.path().join("report.md")).unwrap();
    for g in want {
        for row in g["rows"].as_array().unwrap() {
            let line = format!(
                "| {} | {} | {} |",
                row["condition"].as_str().unwrap(),
                row["paper"].as_str().unwrap(),
                row["sim"].as_str().unwrap()
            );
            if same_cpu {
                assert!(report.contains(&line), "report.md lacks `{line}`");
            }
        }
    }
}
