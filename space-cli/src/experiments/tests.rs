//! The table checked against the paper and against itself, and every test
//! judged by the one rule on synthetic numbers.

use super::spec::{
    paper_numbers, render_claim, ClaimSpec, How, Measurement, PaperFigure, Reading, Test,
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
fn every_claim_reads_and_is_explained_by_conditions_of_its_experiment() {
    for e in &TABLE {
        for claim in e.claims {
            for &id in claim.conditions().iter().chain(claim.explained_by) {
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

/// A synthetic condition: pooled (successes, trials), the completion times
/// of its successes (s) and its per-sample values.
#[derive(Clone, Debug, Default)]
struct Syn {
    counts: (usize, usize),
    completions: Vec<f64>,
    samples: Vec<f64>,
}

/// Synthetic conditions by expanded condition id, read for one task.
struct Numbers(BTreeMap<String, Syn>, Option<TaskKind>);

impl Numbers {
    fn get(&self, id: &str) -> anyhow::Result<&Syn> {
        let id = expand(id, self.1);
        self.0
            .get(&id)
            .with_context(|| format!("no condition {id}"))
    }
}

impl Reading for Numbers {
    fn counts(&self, id: &str) -> anyhow::Result<(usize, usize)> {
        Ok(self.get(id)?.counts)
    }
    fn completions(&self, id: &str) -> anyhow::Result<Vec<f64>> {
        Ok(self.get(id)?.completions.clone())
    }
    fn samples(&self, id: &str) -> anyhow::Result<Vec<f64>> {
        Ok(self.get(id)?.samples.clone())
    }
}

/// Conditions with counts only.
fn rates(v: &[(&str, usize, usize)]) -> Numbers {
    let map = v.iter().map(|&(id, s, n)| {
        (
            id.to_string(),
            Syn {
                counts: (s, n),
                ..Default::default()
            },
        )
    });
    Numbers(map.collect(), None)
}

/// Conditions with samples (and the same values as completion times).
fn samples(v: &[(&str, &[f64])]) -> Numbers {
    let map = v.iter().map(|&(id, x)| {
        (
            id.to_string(),
            Syn {
                counts: (x.len(), x.len()),
                completions: x.to_vec(),
                samples: x.to_vec(),
            },
        )
    });
    Numbers(map.collect(), None)
}

/// The measured text and the claim's verdict.
fn judge(test: Test, n: &Numbers, paper: &[f64]) -> (String, Verdict) {
    let (text, cs) = test.judge(n, paper).unwrap();
    (text, Verdict::all(cs.iter().map(|c| c.verdict)))
}

use super::verdict::Verdict::{self, NotReproduced, Reproduced, Undecided};

#[test]
fn every_test_reaches_every_verdict_on_synthetic_numbers() {
    // Success counts, pooled: 20/20, 0/20, 1/1, 0/1, 10/20, 17/20.
    let n = rates(&[
        ("all", 20, 20),
        ("none", 0, 20),
        ("two", 1, 1),
        ("zero", 0, 1),
        ("half", 10, 20),
        ("most", 17, 20),
        ("fifty", 50, 50),
    ]);
    let gap = |space, base| Test::Gap { space, base };
    assert_eq!(
        judge(gap("all", "none"), &n, &[92.0]),
        ("+100 pp (100 % vs 0 %)".into(), Reproduced)
    );
    assert_eq!(judge(gap("two", "zero"), &n, &[92.0]).1, Undecided);
    assert_eq!(judge(gap("half", "half"), &n, &[92.0]).1, NotReproduced);
    assert_eq!(
        judge(gap("none", "all"), &n, &[0.0]).1,
        NotReproduced,
        "the wrong sign"
    );
    assert!(
        gap("all", "none").judge(&n, &[]).is_err(),
        "a gap needs the paper's"
    );
    let drop = |from, to| Test::Drop { from, to };
    assert_eq!(
        judge(drop("all", "half"), &n, &[80.0]),
        ("100 % → 50 %".into(), Reproduced)
    );
    assert_eq!(judge(drop("two", "zero"), &n, &[80.0]).1, Undecided);
    assert_eq!(judge(drop("half", "half"), &n, &[80.0]).1, NotReproduced);
    let kept = |to| Test::Kept {
        from: "all",
        to,
        tolerance: 15.0,
    };
    let kept_50 = Test::Kept {
        from: "fifty",
        to: "fifty",
        tolerance: 15.0,
    };
    assert_eq!(judge(kept_50, &n, &[]).1, Reproduced);
    assert_eq!(judge(kept("all"), &n, &[]).1, Undecided, "20 each: too few");
    assert_eq!(judge(kept("most"), &n, &[]).1, Undecided, "−15 pp, 20 each");
    assert_eq!(judge(kept("half"), &n, &[]).1, NotReproduced);

    // Errors and times per sample.
    let big: &[f64] = &[140.0, 150.0, 160.0, 145.0, 155.0];
    let small: &[f64] = &[18.0, 20.0, 22.0, 19.0, 21.0];
    let near: &[f64] = &[19.0, 21.0, 23.0, 20.0, 22.0];
    let e = samples(&[
        ("big", big),
        ("small", small),
        ("near", near),
        ("one", &[150.0]),
        ("empty", &[]),
    ]);
    let ratio = |num, den| Test::Ratio { num, den };
    assert_eq!(
        judge(ratio("big", "small"), &e, &[7.0]),
        ("7.5×".into(), Reproduced)
    );
    assert_eq!(judge(ratio("one", "small"), &e, &[7.0]).1, Undecided);
    assert_eq!(judge(ratio("near", "small"), &e, &[7.0]).1, NotReproduced);
    let faster = |from, to| Test::Faster { from, to };
    assert_eq!(
        judge(faster("big", "small"), &e, &[1.53]),
        ("mean 150.0 s → 20.0 s".into(), Reproduced)
    );
    assert_eq!(judge(faster("small", "big"), &e, &[1.53]).1, NotReproduced);
    assert_eq!(
        judge(faster("big", "empty"), &e, &[1.53]),
        ("no successes".into(), Undecided)
    );
    let lowest = |best, others| Test::Lowest { best, others };
    assert_eq!(
        judge(lowest("small", &["big", "near"]), &e, &[7.0, 1.0]),
        ("20.0 / 150.0 / 21.0 mm".into(), Undecided),
        "near / small: 1.05× cannot be told from 1"
    );
    assert_eq!(
        judge(lowest("small", &["big", "near"]), &e, &[7.0, 4.0]).1,
        NotReproduced
    );
    assert_eq!(judge(lowest("small", &["big"]), &e, &[7.0]).1, Reproduced);
    let worse = Test::Worse {
        worse: "big",
        than: "small",
        adapter: "near",
        much: 4.0,
    };
    assert_eq!(
        judge(worse, &e, &[5.2, 4.0]),
        ("7.5× unit 1's, 7.1× the adapter's".into(), Reproduced)
    );
    let worse_one = Test::Worse {
        worse: "one",
        than: "small",
        adapter: "near",
        much: 4.0,
    };
    assert_eq!(judge(worse_one, &e, &[5.2, 4.0]).1, Undecided);

    let rise = samples(&[
        ("up", &[9.0, 10.0, 11.0]),
        ("down", &[-9.0, -10.0, -11.0]),
        ("noise", &[-5.0, 10.0]),
        ("none", &[]),
    ]);
    let positive = |of| Test::Positive { of };
    assert_eq!(
        judge(positive("up"), &rise, &[0.0]),
        ("+10.00 mm".into(), Reproduced)
    );
    assert_eq!(judge(positive("down"), &rise, &[0.0]).1, NotReproduced);
    assert_eq!(judge(positive("noise"), &rise, &[0.0]).1, Undecided);
    assert_eq!(
        judge(positive("none"), &rise, &[0.0]),
        ("NaN mm".into(), Undecided),
        "no rise measured is no verdict"
    );
}

/// A claim of `experiment` as the report renders it, on synthetic numbers.
fn rendered(experiment: &str, claim: usize, task: Option<TaskKind>) -> crate::results::Claim {
    let e = by_id(experiment).unwrap();
    let mut values = BTreeMap::new();
    for c in e.conditions {
        for t in [task, Some(TaskKind::Stack)] {
            values.insert(expand(c.id, t), synthetic());
        }
    }
    let figure = |id: &str| e.condition(id).map(|c| c.paper).context("no condition");
    let averages = matches!(e.claims[claim].over, spec::Over::Average);
    let task = if averages { None } else { task };
    render_claim(&e.claims[claim], task, &Numbers(values, task), &figure).unwrap()
}

/// The synthetic numbers of every condition in the rendering tests.
fn synthetic() -> Syn {
    Syn {
        counts: (10, 20),
        completions: vec![10.0, 11.0],
        samples: vec![5.0, 6.0],
    }
}

#[test]
fn claims_quote_the_papers_numbers_from_the_conditions() {
    let rule = |e, k, t| rendered(e, k, t).rule;
    let claim = |e, k, t| rendered(e, k, t).claim;
    let gap = |half: &str| {
        format!("SPACE − baseline ≥ ½ × the paper's gap ({half} pp), 95 % interval above 0")
    };
    // Gaps from the conditions' figures: 92 − 0, 84 − 18, 96 − 15, 94 − 45.
    assert_eq!(rule("zero-shot", 0, None), gap("46"));
    assert_eq!(rule("unit", 1, None), gap("33"));
    assert_eq!(rule("ablation", 0, None), gap("40"));
    assert_eq!(rule("alternatives", 1, None), gap("24"));
    assert_eq!(rule("kp", 0, None), gap("35"));
    // A gap between two figures with its own words: 30 − 0.
    assert_eq!(
        rule("ablation", 2, None),
        "continuous − online only ≥ ½ × the paper's gap (15 pp), 95 % interval above 0"
    );
    // A stated gap, a stated loss, a drop between two figures.
    assert_eq!(
        claim("hand", 0, None),
        "hand-held data helps through SPACE (+50 %)"
    );
    assert_eq!(rule("hand", 0, None), gap("25"));
    assert_eq!(
        claim("rate", 2, None),
        "commands lose success at 30 Hz (−48 %)"
    );
    assert_eq!(
        rule("rate", 2, None),
        "15 Hz − 30 Hz command success ≥ 24 pp, 95 % interval above 0"
    );
    assert_eq!(
        rule("unit", 0, None),
        "unit-1 − unit-2 command success ≥ 40 pp (½ of the paper's 80), 95 % interval above 0"
    );
    // Figures quoted in words, per task, and ratios of figures.
    assert_eq!(
        claim("rate", 1, None),
        "SPACE finishes faster at 30 Hz (12.4 s → 8.1 s)"
    );
    assert_eq!(
        rule("rate", 1, None),
        "15 Hz / 30 Hz mean completion ≥ √ of the paper's 1.53× (1.24×), 95 % interval above 1"
    );
    assert_eq!(
        claim("alternatives", 2, None),
        "the adapter tracks best (14.6 vs 29.9 vs 40.1 mm)"
    );
    assert_eq!(
        rule("alternatives", 2, None),
        "gain tuning's / the adapter's error ≥ √ of the paper's 2.05× (1.43×) and \
         accumulation's ≥ √ of its 2.75× (1.66×), 95 % intervals above 1"
    );
    assert_eq!(
        rule("calib-traj", 0, None),
        "circle / random error ≥ √ of the paper's 10.5× (3.2×) and square / random ≥ √ of \
         its 22.5× (4.7×), 95 % intervals above 1"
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
    assert_eq!(
        rule("cotrain", 0, None),
        "gap pooled over the tasks ≥ 15 pp, 95 % interval above 0"
    );
    assert_eq!(
        rule("replay", 0, None),
        "commands' / the adapter's mean error ≥ √ of the paper's ≈ 7× (2.6×), 95 % interval above 1"
    );
    assert_eq!(
        rule("replay", 1, None),
        "unit-2 / unit-1 command error ≥ √ of the paper's 5.2× (2.3×) and unit-2 command / \
         adapter error ≥ √4 (2×), 95 % intervals above 1"
    );
    assert_eq!(
        rule("raw", 0, None),
        "adapter − raw success ≥ ½ × 60 pp (30 pp), 95 % interval above 0"
    );
    assert_eq!(
        rule("rate", 0, None),
        "30 Hz − 15 Hz SPACE success: 95 % interval above −15 pp"
    );
}

#[test]
fn rendered_claims_carry_their_verdict_and_intervals() {
    // 10/20 vs 10/20: no gap, so half of the paper's 92 pp is ruled out.
    let c = rendered("zero-shot", 0, None);
    assert_eq!(c.verdict, Verdict::NotReproduced);
    assert!(!c.reproduced);
    assert_eq!(c.intervals.len(), 1);
    assert_eq!(c.intervals[0].what, "space − command");
    assert!(c.intervals[0].low < 0.0 && c.intervals[0].high > 0.0);
    assert_eq!(c.intervals[0].needed, 46.0);
    // Two samples of 5 and 6 mm each: the ratio 1 cannot reach √10.5 …
    let c = rendered("calib-traj", 0, None);
    assert_eq!(c.intervals.len(), 2);
    assert_eq!(c.verdict, Verdict::NotReproduced, "{c:?}");
    // … and "kept" holds only within the interval: 10/20 vs 10/20 is
    // within −15 pp at the point but not across the interval.
    let c = rendered("rate", 0, None);
    assert_eq!(c.verdict, Verdict::Undecided, "{c:?}");
    assert_eq!(c.intervals[0].needed, -15.0);
    // The verdict and the intervals go to results.json.
    let json = serde_json::to_value(&c).unwrap();
    assert_eq!(json["verdict"], "undecided");
    assert_eq!(json["reproduced"], false);
    assert!(json["intervals"][0]["low"].is_number());
}
#[test]
fn no_paper_number_is_written_into_a_claim_outside_the_table() {
    // Numbers a template may spell out: the protocol's own (units 1 and 2,
    // 15 and 30 Hz, Kp × 0.5 / 1.5, 530 g, b_z 1–3 s and 0.5 s, > 0);
    // everything the paper measured comes from a placeholder.
    // The rule's own: 95 % intervals, ½ and √ of the paper's size.
    let allowed = ["0", "0.5", "1", "1.5", "2", "3", "15", "30", "95", "530"];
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
                        values.insert(expand(c.id, Some(t)), synthetic());
                    }
                    values.insert(c.id.to_string(), synthetic());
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
    assert!(paper_numbers(&claim, None, &figure).is_err());
    let per_task = claim.paper(spec::Paper::PerTask(&[(TaskKind::Stack, 10.0)]));
    assert_eq!(
        paper_numbers(&per_task, Some(TaskKind::Stack), &figure).unwrap(),
        [10.0]
    );
    assert!(paper_numbers(&per_task, Some(TaskKind::Sweep), &figure).is_err());
    // An ordering takes one number per comparison; a stated one serves all.
    let lowest = ClaimSpec::new(
        "x",
        "y",
        Test::Lowest {
            best: "a",
            others: &["b", "c"],
        },
    );
    assert!(paper_numbers(&lowest, None, &figure).is_err());
    assert_eq!(
        paper_numbers(&lowest.paper(spec::Paper::Stated(1.0)), None, &figure).unwrap(),
        [1.0, 1.0]
    );
}

#[test]
fn rows_show_the_simulated_figure_as_the_condition_asks() {
    let m = Measurement {
        rate: Some(pooled(1, 2, Some(7.3))),
        value: Some(-12.4),
        samples: vec![],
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
fn every_policy_that_meets_another_embodiment_reads_relative_poses_only() {
    use super::transfer::{cotrain_plan, hand_plan, zero_shot_plan};
    let (fr3, ur5, hand) = (
        Path::new("fr3.mcap"),
        Path::new("ur5.mcap"),
        Path::new("hand.mcap"),
    );
    const { assert!(CROSS_EMBODIMENT_MASK) };
    let plans = [
        cotrain_plan("stack", fr3, ur5),
        zero_shot_plan(ur5),
        hand_plan(hand, fr3),
    ];
    let mut checked = 0;
    for (what, name, sources) in plans.iter().flatten() {
        let on_fr3_only = sources.iter().all(|s| s.dataset == fr3);
        // A policy trained on the FR3 alone runs on the FR3: unmasked.
        // Every other (another embodiment's data, or a mixture) is masked
        // in every source, so it is masked at inference too.
        let want = !on_fr3_only;
        for s in sources {
            assert_eq!(s.mask, want, "{name} ({what:?}): {}", s.dataset.display());
        }
        checked += 1;
    }
    assert_eq!(checked, 9);
    // The mixtures hold both embodiments, the FR3's source masked as well.
    let cotrain = &plans[0][0].2;
    assert_eq!(cotrain.len(), 2);
    assert!(cotrain
        .iter()
        .all(|s| s.mask && s.target == ActionTarget::StateDelta));
    assert!(plans[0][1]
        .2
        .iter()
        .all(|s| s.target == ActionTarget::Command));
    assert_eq!(plans[0][2].0, Trained::Fr3Only);
    assert!(!plans[0][2].2[0].mask);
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

/// One physics configuration serves every experiment: each rollout
/// condition's setting is the one shared base (rapier plant, the run's
/// seeded arm configuration, the robot's own controller and gains, default
/// executor, calibration and adapter parameters, no faults, the evaluation
/// layouts) changed only in what its `Deploy` declares (robot and unit,
/// rate, Kp scale, object mass, traces, rollout count, continuity) and its
/// executor.
#[test]
fn every_rollout_condition_deploys_on_the_one_shared_configuration() {
    use crate::engine::LayoutSet;
    use space_sim::arm::SimArmConfig;
    use space_sim::robots::{ArmSpec, PlantKind};
    let dir = tempfile::tempdir().unwrap();
    let seed = 3;
    let r = Runner::new(dir.path(), Preset::quick(), seed, Some(1)).unwrap();
    let mut n = 0;
    for e in &TABLE {
        for c in e.conditions {
            let How::Rollouts {
                executor, deploy, ..
            } = c.how
            else {
                continue;
            };
            let s = r.setting(c, TaskKind::PnpBox).unwrap();
            let base = ArmSpec {
                plant: PlantKind::Rapier,
                config: SimArmConfig {
                    control_rate_hz: deploy.rate_hz,
                    ..SimArmConfig::seeded(seed)
                },
                unit: s.arm.unit.clone(),
                kp_scale: deploy.kp_scale,
                ..Default::default()
            };
            let what = format!("{}: {}", e.id, c.id);
            assert_eq!(
                serde_json::to_value(&s.arm).unwrap(),
                serde_json::to_value(&base).unwrap(),
                "{what}"
            );
            assert_eq!(s.executor, executor, "{what}");
            assert_eq!(s.exec, ExecParams::default(), "{what}");
            assert_eq!(s.exec, r.preset().exec(executor), "{what}");
            assert_eq!(s.calib, ValidCalibParams::default(), "{what}");
            assert_eq!(s.adapter, ValidAdapterParams::default(), "{what}");
            assert!(s.faults.is_empty(), "{what}");
            assert_eq!(s.layouts, LayoutSet::Evaluation, "{what}");
            assert_eq!(s.task.object_mass, deploy.object_mass_kg, "{what}");
            assert_eq!(s.adapter_file, None, "{what}");
            n += 1;
        }
    }
    assert!(n > 30, "{n} rollout conditions");
}

/// `space reproduce --ensemble-decay D` changes how every evaluation runs
/// its chunks, and nothing else: delta accumulation keeps the paper's 4 of
/// 16 (its targets are anchored at each chunk's start).
#[test]
fn an_ensembling_preset_ensembles_every_executor_but_accumulation() {
    use crate::engine::ExecutorKind;
    let dir = tempfile::tempdir().unwrap();
    let plain = Runner::new(dir.path(), Preset::quick(), 3, Some(1)).unwrap();
    let preset = Preset {
        ensemble_decay: Some(0.01),
        ..Preset::quick()
    };
    let ens = Runner::new(dir.path(), preset, 3, Some(1)).unwrap();
    let (mut accumulate, mut other) = (0, 0);
    for e in &TABLE {
        for c in e.conditions {
            let How::Rollouts { executor, .. } = c.how else {
                continue;
            };
            let (a, b) = (
                plain.setting(c, TaskKind::PnpBox).unwrap(),
                ens.setting(c, TaskKind::PnpBox).unwrap(),
            );
            let expected = if executor == ExecutorKind::Accumulate {
                accumulate += 1;
                None
            } else {
                other += 1;
                Some(0.01)
            };
            assert_eq!(b.exec.ensemble_decay, expected, "{}: {}", e.id, c.id);
            assert_eq!(b.exec.execute, a.exec.execute);
            let mut b = serde_json::to_value(&b).unwrap();
            b["exec"] = serde_json::to_value(a.exec).unwrap();
            assert_eq!(b, serde_json::to_value(&a).unwrap(), "{}: {}", e.id, c.id);
        }
    }
    assert!(
        accumulate >= 1 && other >= 20,
        "{accumulate} accumulation, {other} other conditions"
    );
}
