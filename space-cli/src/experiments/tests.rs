//! The table checked against the paper and against itself, and the pass
//! rules judged on synthetic numbers.

use super::spec::{
    paper_number, render_claim, ClaimSpec, How, Measurement, PaperFigure, Reading, Test,
};
use super::*;
use crate::results::tests::pooled;
use space_core::ActionTarget;
use std::collections::{BTreeMap, BTreeSet};

/// An evaluation setting of the table (FR3 unit 1, adapter, pick-and-place).
pub(crate) fn fr3_setting() -> EvalSetting {
    let dir = tempfile::tempdir().unwrap();
    let r = Runner::new(dir.path(), Preset::smoke(), 0, Some(1)).unwrap();
    let c = by_id("unit").unwrap().condition("unit1_space").unwrap();
    r.setting(c, TaskKind::PnpBox).unwrap()
}

#[test]
fn experiments_are_in_report_order_with_unique_ids() {
    let ids: Vec<&str> = ids().collect();
    assert_eq!(
        ids,
        [
            "replay",
            "calib-traj",
            "cotrain",
            "zero-shot",
            "hand",
            "unit",
            "many-units",
            "rate",
            "payload",
            "kp",
            "raw",
            "ablation",
            "alternatives"
        ]
    );
    for e in &TABLE {
        let mut seen = BTreeSet::new();
        for c in e.conditions {
            assert!(seen.insert(c.id), "{}: condition {} twice", e.id, c.id);
            assert!(!c.label.is_empty(), "{}: {}", e.id, c.id);
        }
        assert!(!e.claims.is_empty(), "{} has no claim", e.id);
        assert!(!e.title.is_empty());
    }
    assert!(by_id("everything").is_none());
}

#[test]
fn every_claim_reads_conditions_of_its_experiment() {
    for e in &TABLE {
        for claim in e.claims {
            for id in claim.conditions() {
                assert!(
                    e.condition(id).is_some(),
                    "{}: `{}` reads `{id}`, which is not a condition",
                    e.id,
                    claim.claim
                );
            }
        }
    }
}

#[test]
fn rollout_conditions_name_their_cache_key_and_shared_keys_mean_one_setting() {
    let dir = tempfile::tempdir().unwrap();
    let r = Runner::new(dir.path(), Preset::quick(), 0, Some(1)).unwrap();
    let mut by_key: BTreeMap<&str, (String, &str)> = BTreeMap::new();
    for e in &TABLE {
        for c in e.conditions {
            let How::Rollouts { cache, .. } = c.how else {
                continue;
            };
            assert!(!cache.is_empty(), "{}: {}", e.id, c.id);
            assert_eq!(c.per_task(), cache.contains("{t}"), "{}: {}", e.id, c.id);
            let task = if e.id == "zero-shot" {
                TaskKind::Sweep
            } else {
                TaskKind::PnpBox
            };
            let setting = serde_json::to_string(&r.setting(c, task).unwrap()).unwrap();
            if let Some((other, first)) = by_key.insert(cache, (setting.clone(), e.id)) {
                assert_eq!(
                    other, setting,
                    "cache key {cache} of {} and {first} names two settings",
                    e.id
                );
            }
        }
    }
    // The unit-1 SPACE and command evaluations are shared by unit, rate and raw.
    assert_eq!(by_key["unit1-space"].1, "raw");
}

/// Synthetic (success %, completion s, value) by expanded condition id,
/// read for one task.
struct Numbers(BTreeMap<String, (f64, Option<f64>, f64)>, Option<TaskKind>);

impl Numbers {
    fn get(&self, id: &str) -> anyhow::Result<(f64, Option<f64>, f64)> {
        let id = expand(id, self.1);
        self.0
            .get(&id)
            .copied()
            .with_context(|| format!("no condition {id}"))
    }
}

impl Reading for Numbers {
    fn pct(&self, id: &str) -> anyhow::Result<f64> {
        Ok(self.get(id)?.0)
    }
    fn completion(&self, id: &str) -> anyhow::Result<Option<f64>> {
        Ok(self.get(id)?.1)
    }
    fn value(&self, id: &str) -> anyhow::Result<f64> {
        Ok(self.get(id)?.2)
    }
}

fn numbers(v: &[(&str, f64, Option<f64>, f64)]) -> Numbers {
    let map = v.iter().map(|&(id, p, c, x)| (id.to_string(), (p, c, x)));
    Numbers(map.collect(), None)
}

fn judge(test: Test, n: &Numbers, paper: Option<f64>) -> (String, bool) {
    test.judge(n, paper).unwrap()
}

#[test]
fn verdict_rules_on_synthetic_numbers() {
    let n = numbers(&[
        ("a", 60.0, Some(12.0), 5.0),
        ("b", 10.0, Some(10.0), 15.0),
        ("c", 55.0, None, 16.0),
        ("z", 0.0, None, f64::NAN),
    ]);
    let gap = Test::Gap {
        space: "a",
        base: "b",
    };
    assert_eq!(
        judge(gap, &n, Some(92.0)),
        ("+50 pp (60 % vs 10 %)".into(), true)
    );
    assert!(!judge(gap, &n, Some(101.0)).1, "50 < ½ × 101");
    assert!(gap.judge(&n, None).is_err(), "a gap needs the paper's");
    let drop = Test::Drop { from: "a", to: "b" };
    assert_eq!(judge(drop, &n, Some(80.0)), ("60 % → 10 %".into(), true));
    assert!(!judge(drop, &n, Some(120.0)).1);
    let kept = |tolerance| Test::Kept {
        from: "a",
        to: "c",
        tolerance,
    };
    assert!(judge(kept(15.0), &n, None).1, "55 ≥ 60 − 15");
    assert!(!judge(kept(4.0), &n, None).1);
    let faster = |from, to| Test::Faster {
        from,
        to,
        factor: 0.85,
    };
    assert_eq!(
        judge(faster("a", "b"), &n, None),
        ("12.0 s → 10.0 s".into(), true)
    );
    assert!(!judge(faster("b", "a"), &n, None).1);
    assert_eq!(
        judge(faster("a", "c"), &n, None),
        ("no successes".into(), false)
    );
    let fails = |raw, adapter| Test::Fails {
        raw,
        adapter,
        max: 20.0,
        min: 30.0,
    };
    assert_eq!(
        judge(fails("b", "a"), &n, None),
        ("10 % vs 60 %".into(), true)
    );
    assert!(!judge(fails("b", "b"), &n, None).1, "not below the adapter");
    assert!(!judge(fails("c", "a"), &n, None).1, "55 % is no failure");
    assert!(judge(Test::Above { a: "a", b: "c" }, &n, None).1);
    assert!(
        !judge(Test::Above { a: "a", b: "a" }, &n, None).1,
        "strictly"
    );
    let lowest = Test::Lowest {
        best: "a",
        others: &["b", "c"],
    };
    assert_eq!(
        judge(lowest, &n, None),
        ("5.0 / 15.0 / 16.0 mm".into(), true)
    );
    assert!(
        !judge(
            Test::Lowest {
                best: "b",
                others: &["a"]
            },
            &n,
            None
        )
        .1
    );
    let ratio = Test::Ratio {
        num: "b",
        den: "a",
        min: 3.0,
    };
    assert_eq!(judge(ratio, &n, None), ("3.0×".into(), true));
    let worse = Test::Worse {
        worse: "c",
        than: "a",
        adapter: "b",
        min: 2.0,
    };
    assert_eq!(
        judge(worse, &n, None),
        ("3.2× unit 1's, 1.1× the adapter's".into(), false)
    );
    assert_eq!(
        judge(Test::Positive { of: "a" }, &n, None),
        ("+5.00 mm".into(), true)
    );
    assert!(
        !judge(Test::Positive { of: "z" }, &n, None).1,
        "NaN is not a rise"
    );
}

/// A claim of `experiment` as the report renders it, on synthetic numbers.
fn rendered(experiment: &str, claim: usize, task: Option<TaskKind>) -> crate::results::Claim {
    let e = by_id(experiment).unwrap();
    let mut values = BTreeMap::new();
    for c in e.conditions {
        for t in [task, Some(TaskKind::Stack)] {
            values.insert(expand(c.id, t), (50.0, Some(10.0), 5.0));
        }
    }
    let figure = |id: &str| e.condition(id).map(|c| c.paper).context("no condition");
    let averages = matches!(e.claims[claim].over, spec::Over::Average);
    let task = if averages { None } else { task };
    render_claim(&e.claims[claim], task, &Numbers(values, task), &figure).unwrap()
}

#[test]
fn claims_quote_the_papers_numbers_from_the_conditions() {
    let rule = |e, k, t| rendered(e, k, t).rule;
    let claim = |e, k, t| rendered(e, k, t).claim;
    // Gaps from the conditions' figures: 92 − 0, 84 − 18, 96 − 15, 94 − 45.
    assert_eq!(
        rule("zero-shot", 0, None),
        "SPACE − baseline ≥ ½ × the paper's gap (46 pp)"
    );
    assert_eq!(
        rule("unit", 1, None),
        "SPACE − baseline ≥ ½ × the paper's gap (33 pp)"
    );
    assert_eq!(
        rule("ablation", 0, None),
        "SPACE − baseline ≥ ½ × the paper's gap (40 pp)"
    );
    assert_eq!(
        rule("alternatives", 1, None),
        "SPACE − baseline ≥ ½ × the paper's gap (24 pp)"
    );
    assert_eq!(
        rule("kp", 0, None),
        "SPACE − baseline ≥ ½ × the paper's gap (35 pp)"
    );
    // A stated gap, a stated loss, a drop between two figures.
    assert_eq!(
        claim("hand", 0, None),
        "hand-held data helps through SPACE (+50 %)"
    );
    assert_eq!(
        rule("hand", 0, None),
        "SPACE − baseline ≥ ½ × the paper's gap (25 pp)"
    );
    assert_eq!(
        claim("rate", 2, None),
        "commands lose success at 30 Hz (−48 %)"
    );
    assert_eq!(
        rule("rate", 2, None),
        "15 Hz − 30 Hz command success ≥ 24 pp"
    );
    assert_eq!(
        rule("unit", 0, None),
        "unit-1 − unit-2 command success ≥ 40 pp (½ of the paper's 80)"
    );
    // Figures quoted in words, per task, and ratios of figures.
    assert_eq!(
        claim("rate", 1, None),
        "SPACE finishes faster at 30 Hz (12.4 s → 8.1 s)"
    );
    assert_eq!(
        claim("alternatives", 2, None),
        "the adapter tracks best (14.6 vs 29.9 vs 40.1 mm)"
    );
    let fleet = |t| claim("many-units", 0, Some(t));
    assert_eq!(
        fleet(TaskKind::MarkerToCup),
        "marker-to-cup: SPACE +80 % over commands on fleet data"
    );
    assert_eq!(
        fleet(TaskKind::MarkerFromCup),
        "marker-from-cup: SPACE +84 % over commands on fleet data"
    );
    assert_eq!(
        claim("cotrain", 0, None),
        "SPACE co-training beats command co-training (+30 % average)"
    );
    assert_eq!(rule("cotrain", 0, None), "average gap ≥ 15 pp");
    assert_eq!(
        rule("replay", 0, None),
        "commands' error ≥ 3 × the adapter's (paper: ≈ 7×)"
    );
    assert_eq!(
        rule("replay", 1, None),
        "unit-2 command error ≥ 2 × unit-1's (paper 5.2×) and ≥ 2 × the adapter's"
    );
    assert_eq!(
        rule("raw", 0, None),
        "raw success ≤ 20 % and ≥ 30 pp below the adapter's"
    );
    assert_eq!(
        rule("rate", 1, None),
        "median completion at 30 Hz ≤ 0.85 × at 15 Hz"
    );
}

#[test]
fn no_paper_number_is_written_into_a_claim_outside_the_table() {
    // Numbers a template may spell out: the protocol's own (units 1 and 2,
    // 15 and 30 Hz, Kp × 0.5 / 1.5, 530 g, b_z 1–3 s and 0.5 s, > 0);
    // everything the paper measured comes from a placeholder.
    let allowed = ["0", "0.5", "1", "1.5", "2", "3", "15", "30", "530"];
    for e in &TABLE {
        for c in e.claims {
            for text in [c.claim, c.rule] {
                let mut plain = String::new();
                let mut depth = 0;
                for ch in text.chars() {
                    match ch {
                        '{' => depth += 1,
                        '}' => depth -= 1,
                        _ if depth == 0 => plain.push(ch),
                        _ => {}
                    }
                }
                // Runs of digits that are not part of a name (UR5, FR3, W0).
                for word in plain.split(|ch: char| !(ch.is_alphanumeric() || ch == '.')) {
                    let num = word.trim_matches('.');
                    if num.chars().all(|ch| ch.is_ascii_digit() || ch == '.') && !num.is_empty() {
                        assert!(allowed.contains(&num), "{}: `{num}` in `{text}`", e.id);
                    }
                }
            }
        }
    }
}

#[test]
fn every_claim_renders_for_every_task_of_the_full_preset() {
    let full = Preset::full();
    for e in &TABLE {
        let tasks = match e.id {
            "cotrain" => full.cotrain_tasks.clone(),
            "many-units" => full.many_tasks.clone(),
            _ => vec![],
        };
        let figure = |id: &str| e.condition(id).map(|c| c.paper).context("no condition");
        for claim in e.claims {
            for task in tasks
                .iter()
                .map(|&t| Some(t))
                .chain(tasks.is_empty().then_some(None))
            {
                let mut values = BTreeMap::new();
                for c in e.conditions {
                    for &t in &tasks {
                        values.insert(expand(c.id, Some(t)), (50.0, Some(10.0), 5.0));
                    }
                    values.insert(c.id.to_string(), (50.0, Some(10.0), 5.0));
                }
                let task = if claim.over == spec::Over::Average {
                    None
                } else {
                    task
                };
                let c = render_claim(claim, task, &Numbers(values, task), &figure)
                    .unwrap_or_else(|err| panic!("{}: `{}`: {err:#}", e.id, claim.claim));
                assert!(!c.claim.contains('{') && !c.rule.contains('{'), "{c:?}");
            }
        }
    }
}

#[test]
fn paper_figures_print_as_the_paper_states_them() {
    use PaperFigure::*;
    let cases = [
        (Success(98.0), "98 %"),
        (Mm(6.39), "6.39 mm"),
        (MmRange(116.0, 170.0), "116–170 mm"),
        (MmAndSuccess(14.6, 94.0), "14.6 mm / 94 %"),
        (Gap(30.0), "+30 pp"),
        (GapOverCommands(50.0), "+50 pp over commands"),
        (Loss(48.0), "−48 pp"),
        (Completion(12.4), "completion 12.4 s"),
        (KeptWithCompletion(8.1), "success kept, completion 8.1 s"),
        (Words("rises"), "rises"),
        (PaperFigure::None, ""),
    ];
    for (f, text) in cases {
        assert_eq!(f.to_string(), text);
    }
    assert_eq!(MmAndSuccess(14.6, 94.0).success(), Some(94.0));
    assert_eq!(MmAndSuccess(14.6, 94.0).mm(), Some(14.6));
}

#[test]
fn a_claim_without_its_papers_number_is_an_error_not_a_verdict() {
    let claim = ClaimSpec::gap("x", "a", "b");
    let figure = |_: &str| Ok(PaperFigure::None);
    assert!(paper_number(&claim, None, &figure).is_err());
    let per_task = claim.paper(spec::Paper::PerTask(&[(TaskKind::Stack, 10.0)]));
    assert_eq!(
        paper_number(&per_task, Some(TaskKind::Stack), &figure).unwrap(),
        Some(10.0)
    );
    assert!(paper_number(&per_task, Some(TaskKind::Sweep), &figure).is_err());
}

#[test]
fn rows_show_the_simulated_figure_as_the_condition_asks() {
    let m = Measurement {
        rate: Some(pooled(1, 2, Some(7.3))),
        value: Some(-12.4),
    };
    assert!(m
        .show(spec::Show::RateAndCompletion)
        .unwrap()
        .ends_with(", completion 7.3 s"));
    assert!(m
        .show(spec::Show::MmAndRate)
        .unwrap()
        .starts_with("-12.4 mm / 50 % ["));
    assert_eq!(m.show(spec::Show::SignedMm).unwrap(), "-12.40 mm");
    assert_eq!(m.show(spec::Show::Pp).unwrap(), "-12 pp");
    assert!(Measurement::value(1.0).show(spec::Show::Rate).is_err());
}

#[test]
fn every_cross_robot_row_has_its_in_domain_control_on_the_ur5() {
    use super::spec::Robot;
    use crate::engine::ExecutorKind;
    let dir = tempfile::tempdir().unwrap();
    let r = Runner::new(dir.path(), Preset::smoke(), 0, Some(1)).unwrap();
    // (experiment, cross-robot row, its control, the control's policy and executor)
    let controls = [
        (
            "zero-shot",
            "space",
            "ur5_space",
            Trained::Delta,
            ExecutorKind::Adapter,
        ),
        (
            "zero-shot",
            "command",
            "ur5_command",
            Trained::Command,
            ExecutorKind::Command,
        ),
        (
            "cotrain",
            "{t}_space",
            "{t}_ur5_space",
            Trained::SourceOnly,
            ExecutorKind::Adapter,
        ),
        (
            "cotrain",
            "{t}_command",
            "{t}_ur5_command",
            Trained::SourceOnlyCommand,
            ExecutorKind::Command,
        ),
    ];
    for (e, row, control, policy, executor) in controls {
        let spec = by_id(e).unwrap();
        let (row, c) = (
            spec.condition(row).unwrap(),
            spec.condition(control).unwrap(),
        );
        let How::Rollouts {
            policy: p,
            executor: x,
            deploy,
            ..
        } = c.how
        else {
            panic!("{e}: {control} has no rollouts");
        };
        assert_eq!(
            (p, x, deploy.robot),
            (policy, executor, Robot::Ur5),
            "{e}: {control}"
        );
        // Shown in the table and the plot, no paper figure, no claim of its own.
        assert_eq!(c.paper, PaperFigure::None, "{e}: {control}");
        assert!(c.bar.is_some(), "{e}: {control} has no bar");
        assert!(spec
            .claims
            .iter()
            .all(|claim| !claim.conditions().contains(&c.id)));
        // Deployed on UR5 unit 1 like the row on the FR3: same rate, gains,
        // rollouts and seeds.
        let task = if e == "zero-shot" {
            TaskKind::Sweep
        } else {
            TaskKind::Stack
        };
        let (on_fr3, on_ur5) = (r.setting(row, task).unwrap(), r.setting(c, task).unwrap());
        assert_eq!(on_fr3.robot, RobotKind::Fr3);
        assert_eq!(on_ur5.robot, RobotKind::Ur5);
        assert_eq!(on_ur5.arm.unit, Some(HardwareUnit::ur5_unit_1()));
        assert_eq!(
            on_ur5.arm.config.control_rate_hz,
            on_fr3.arm.config.control_rate_hz
        );
        assert_eq!(
            (on_ur5.rollouts, on_ur5.seed, on_ur5.calib_seed),
            (on_fr3.rollouts, on_fr3.seed, on_fr3.calib_seed)
        );
    }
    // The UR5 has one unit.
    let c = Condition::rollouts(
        "x",
        "x",
        PaperFigure::None,
        Trained::Delta,
        crate::engine::ExecutorKind::Adapter,
        spec::Deploy {
            unit: Unit::Two,
            ..spec::Deploy::UR5
        },
        "x",
    );
    let err = r.setting(&c, TaskKind::Sweep).unwrap_err().to_string();
    assert!(err.contains("UR5 has no unit 2"), "{err}");
}

#[test]
fn every_cross_embodiment_source_is_masked_the_same_way() {
    let p = Path::new("data.mcap");
    // Masked: the absolute TCP pose is an embodiment flag.
    const { assert!(CROSS_EMBODIMENT_MASK) };
    assert_eq!(cross_delta(p).mask, CROSS_EMBODIMENT_MASK);
    assert_eq!(cross_command(p).mask, CROSS_EMBODIMENT_MASK);
    assert_eq!(cross_delta(p).target, ActionTarget::StateDelta);
    assert_eq!(cross_command(p).target, ActionTarget::Command);
}

#[test]
fn the_ablation_has_the_offline_rls_row_beyond_the_paper() {
    use crate::engine::ExecutorKind;
    let spec = by_id("ablation").unwrap();
    let ids: Vec<&str> = spec.conditions.iter().map(|c| c.id).collect();
    let k = ids.iter().position(|&id| id == "offline_rls").unwrap();
    assert_eq!(ids[k - 1], "online_continuous", "beside online continuous");
    let c = &spec.conditions[k];
    assert_eq!(c.paper, PaperFigure::None);
    let How::Rollouts {
        executor, deploy, ..
    } = c.how
    else {
        panic!("offline_rls has no rollouts");
    };
    assert_eq!(executor, ExecutorKind::AdapterRls);
    assert!(
        !deploy.continuous,
        "reset per rollout, like offline + online"
    );
    assert_eq!(
        deploy,
        spec.condition("offline_online")
            .map(|c| match c.how {
                How::Rollouts { deploy, .. } => deploy,
                How::Measured => unreachable!(),
            })
            .unwrap()
    );
}
