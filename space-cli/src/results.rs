//! What `space reproduce` writes to `results.json` (and `space merge` reads
//! back): one [`Experiment`] per experiment with its table [`Row`]s, its
//! [`Claim`]s with their verdicts, its plots and every number by name.
//! `report.md` is rendered from these alone ([`crate::report`]).

use crate::engine::{EvalOutcome, Shard};
use crate::experiments::verdict::{Comparison, Verdict};
use crate::preset::Preset;
use serde::{Deserialize, Serialize};
use space_sim::tasks::rollout::{RolloutEnd, SuccessRate};

/// One line of an experiment's table: the paper's figure beside the
/// simulated one.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Row {
    /// The condition, in words.
    pub condition: String,
    /// The paper's figure ("" where the paper reports none).
    pub paper: String,
    /// The simulation's.
    pub sim: String,
}

/// One claim of the paper and its verdict in simulation, under the one
/// rule of [`crate::experiments::verdict`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(from = "ClaimRecord")]
pub struct Claim {
    /// The claim, in words.
    pub claim: String,
    /// The rule the verdict follows, with this claim's numbers.
    pub rule: String,
    /// What the simulation measured, in the rule's terms.
    pub measured: String,
    /// Whether it reproduced: `verdict` is `reproduced` (false for both
    /// "not reproduced" and "undecided at this size").
    pub reproduced: bool,
    /// The verdict: reproduced, not reproduced, or undecided at this size
    /// (a file written before it existed reads it from `reproduced`).
    pub verdict: Verdict,
    /// Its comparisons, each with its 95 % interval and verdict (none in a
    /// file written before they existed).
    pub intervals: Vec<Comparison>,
    /// For a claim that did not reproduce: one measured sentence on why
    /// (see `experiments::why`); `None` for a reproduced claim and in
    /// files written before it existed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub why: Option<String>,
}

/// A [`Claim`] as read back, from before the verdict existed or after.
#[derive(Deserialize)]
struct ClaimRecord {
    claim: String,
    rule: String,
    measured: String,
    reproduced: bool,
    #[serde(default)]
    verdict: Option<Verdict>,
    #[serde(default)]
    intervals: Vec<Comparison>,
    #[serde(default)]
    why: Option<String>,
}

impl From<ClaimRecord> for Claim {
    fn from(c: ClaimRecord) -> Self {
        let old = if c.reproduced {
            Verdict::Reproduced
        } else {
            Verdict::NotReproduced
        };
        Self {
            claim: c.claim,
            rule: c.rule,
            measured: c.measured,
            reproduced: c.reproduced,
            verdict: c.verdict.unwrap_or(old),
            intervals: c.intervals,
            why: c.why,
        }
    }
}

impl Claim {
    /// Every comparison's interval, `; `-separated (`-` for none).
    pub fn show_intervals(&self) -> String {
        if self.intervals.is_empty() {
            return "-".into();
        }
        self.intervals
            .iter()
            .map(Comparison::show)
            .collect::<Vec<_>>()
            .join("; ")
    }
}

/// The verdict counts of `claims`: `(reproduced, undecided, all)`.
pub fn tally<'a>(claims: impl IntoIterator<Item = &'a Claim>) -> (usize, usize, usize) {
    claims.into_iter().fold((0, 0, 0), |(ok, open, n), c| {
        (
            ok + usize::from(c.verdict == Verdict::Reproduced),
            open + usize::from(c.verdict == Verdict::Undecided),
            n + 1,
        )
    })
}

/// `N of M reproduced, K undecided at this size`, as the report and the
/// summary print it.
pub fn show_tally<'a>(claims: impl IntoIterator<Item = &'a Claim>) -> String {
    let (ok, open, n) = tally(claims);
    format!("{ok} of {n} reproduced, {open} undecided at this size")
}

/// One experiment's results.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Experiment {
    /// Its id (`replay`, `calib-traj`, …; see [`crate::experiments::TABLE`]).
    pub id: String,
    /// Its title.
    pub title: String,
    /// How it was run, in words.
    pub protocol: String,
    /// Its table, paper beside simulation.
    pub rows: Vec<Row>,
    /// Its claims with their verdicts.
    pub claims: Vec<Claim>,
    /// Plot files, relative to the output folder.
    pub plots: Vec<String>,
    /// Every number, by name.
    pub numbers: serde_json::Map<String, serde_json::Value>,
    /// Wall time of this invocation's share of the experiment, s.
    pub wall_s: f64,
    /// Where that wall time went (zeros in files written before it).
    #[serde(default)]
    pub stages: Stages,
    /// How the failed rollouts of each rollout condition ended (conditions
    /// without failures left out). Absent in files written before it.
    #[serde(default)]
    pub failures: Vec<FailurePhases>,
    /// The success of each condition that evaluates a policy where its
    /// training data was recorded (the learner's base success), by row
    /// label. Absent in files written before it.
    #[serde(default)]
    pub home: Vec<HomeRate>,
}

/// Where an experiment's wall time went, s. A dataset, checkpoint or
/// evaluation served from the cache costs (almost) nothing; the rest of
/// `wall_s` is the experiment's own measurements (replays, tracking runs,
/// trajectory calibrations) and its report.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Stages {
    /// Recording demonstrations with the scripted experts, s.
    pub record_s: f64,
    /// Training policies, s.
    pub train_s: f64,
    /// Rollout evaluations, each with its adapter calibration, s.
    pub eval_s: f64,
}

impl Stages {
    /// `self` plus `other`, stage by stage.
    pub fn plus(self, other: Stages) -> Stages {
        Stages {
            record_s: self.record_s + other.record_s,
            train_s: self.train_s + other.train_s,
            eval_s: self.eval_s + other.eval_s,
        }
    }

    /// "recording X s, training Y s, rollouts Z s, other W s" of a wall
    /// time `wall_s`.
    pub fn show(&self, wall_s: f64) -> String {
        let other = (wall_s - self.record_s - self.train_s - self.eval_s).max(0.0);
        format!(
            "recording {:.0} s, training {:.0} s, rollouts {:.0} s, other {:.0} s",
            self.record_s, self.train_s, self.eval_s, other
        )
    }
}

/// A policy's success where its training data was recorded.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct HomeRate {
    /// The condition's row label.
    pub condition: String,
    /// Its pooled success.
    pub rate: Pooled,
}

/// How the failed rollouts of one condition ended, read from their traces:
/// what a claim that does not reproduce can be explained by.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct FailurePhases {
    /// The condition's row label.
    pub condition: String,
    /// Rollouts, pooled over training seeds.
    pub rollouts: usize,
    /// Of them, failed.
    pub failures: usize,
    /// Failed by a fault (the arm, the policy or the adapter stopped).
    pub faults: usize,
    /// Timed out without the gripper target ever above 0.5.
    pub timed_out_never_closed: usize,
    /// Timed out after the gripper target went above 0.5.
    pub timed_out_after_closing: usize,
    /// Timed out, in outcomes that did not record the gripper (written
    /// before `RolloutOutcome::gripper_closed` existed, and untraced).
    #[serde(default)]
    pub timed_out_unknown: usize,
}

impl FailurePhases {
    /// Count the phases of `evals`' failed rollouts.
    pub fn of(condition: &str, evals: &[EvalOutcome]) -> Self {
        let mut f = Self {
            condition: condition.into(),
            rollouts: 0,
            failures: 0,
            faults: 0,
            timed_out_never_closed: 0,
            timed_out_after_closing: 0,
            timed_out_unknown: 0,
        };
        for o in evals.iter().flat_map(|e| &e.outcomes) {
            f.rollouts += 1;
            if o.success {
                continue;
            }
            f.failures += 1;
            let closed = o.gripper_closed.or_else(|| {
                (!o.gripper_trace.is_empty()).then(|| o.gripper_trace.iter().any(|&g| g > 0.5))
            });
            match (&o.end, closed) {
                (RolloutEnd::Fault { .. }, _) => f.faults += 1,
                (_, Some(true)) => f.timed_out_after_closing += 1,
                (_, Some(false)) => f.timed_out_never_closed += 1,
                (_, None) => f.timed_out_unknown += 1,
            }
        }
        f
    }

    /// One line: `SPACE: 16 of 20 failed: 12 timed out with the gripper
    /// never closed, 4 timed out after closing it, 0 by a fault` (and how
    /// many are unknown, if any).
    pub fn show(&self) -> String {
        let unknown = if self.timed_out_unknown > 0 {
            format!(", {} timed out unrecorded", self.timed_out_unknown)
        } else {
            String::new()
        };
        format!(
            "{}: {} of {} failed: {} timed out with the gripper never closed, {} timed out \
             after closing it, {} by a fault{unknown}",
            self.condition,
            self.failures,
            self.rollouts,
            self.timed_out_never_closed,
            self.timed_out_after_closing,
            self.faults
        )
    }
}

impl Experiment {
    /// An experiment with nothing measured yet.
    pub fn new(id: &str, title: &str, protocol: String) -> Self {
        Self {
            id: id.into(),
            title: title.into(),
            protocol,
            rows: vec![],
            claims: vec![],
            plots: vec![],
            numbers: Default::default(),
            wall_s: 0.0,
            stages: Stages::default(),
            failures: vec![],
            home: vec![],
        }
    }

    /// Record `value` under `key` in [`Experiment::numbers`].
    pub fn number(&mut self, key: &str, value: impl Serialize) {
        self.numbers
            .insert(key.into(), serde_json::to_value(value).unwrap_or_default());
    }
}

/// What `reproduce` writes to results.json.
#[derive(Debug, Serialize, Deserialize)]
pub struct ReproduceResults {
    /// The counts every experiment ran with.
    pub preset: Preset,
    /// The base seed of everything.
    pub seed: u64,
    /// Which shard of the experiments this is (`0/1`: all).
    pub shard: Shard,
    /// CPU, cores and OS.
    pub machine: String,
    /// The day of the run, `YYYY-MM-DD`.
    pub date: String,
    /// Wall time of this invocation, s.
    pub wall_s: f64,
    /// The experiments, in report order.
    pub experiments: Vec<Experiment>,
}

impl ReproduceResults {
    /// Every claim of every experiment, in report order.
    pub fn claims(&self) -> impl Iterator<Item = &Claim> {
        self.experiments.iter().flat_map(|e| &e.claims)
    }
}

/// Success pooled over training seeds, with the per-seed rates.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Pooled {
    /// All seeds' rollouts together.
    pub rate: SuccessRate,
    /// Each seed's success rate.
    pub per_seed: Vec<f64>,
    /// Median completion time of the successes, s.
    pub median_completion_s: Option<f64>,
}

impl Pooled {
    /// Pool one evaluation per training seed.
    pub fn of(evals: &[EvalOutcome]) -> Self {
        let all: Vec<_> = evals
            .iter()
            .flat_map(|e| e.outcomes.iter().cloned())
            .collect();
        Self {
            rate: SuccessRate::of(&all),
            per_seed: evals
                .iter()
                .map(|e| SuccessRate::of(&e.outcomes).rate)
                .collect(),
            median_completion_s: space_sim::tasks::rollout::median_completion_s(&all),
        }
    }

    /// The pooled success rate, %.
    pub fn pct(&self) -> f64 {
        100.0 * self.rate.rate
    }

    /// `60 % [39–78] of 20`, with the per-seed rates when there are several.
    pub fn show(&self) -> String {
        let r = &self.rate;
        let seeds = if self.per_seed.len() > 1 {
            format!(
                " (seeds {})",
                self.per_seed
                    .iter()
                    .map(|v| format!("{:.0}", 100.0 * v))
                    .collect::<Vec<_>>()
                    .join("/")
            )
        } else {
            String::new()
        };
        format!(
            "{:.0} % [{:.0}–{:.0}] of {}{seeds}",
            100.0 * r.rate,
            100.0 * r.ci_low,
            100.0 * r.ci_high,
            r.trials
        )
    }

    /// The median completion time as `12.4 s`, or `-` without successes.
    pub fn show_completion(&self) -> String {
        self.median_completion_s
            .map(|t| format!("{t:.1} s"))
            .unwrap_or_else(|| "-".into())
    }
}

/// The mean of `v` (NaN when empty).
pub fn mean(v: impl Iterator<Item = f64>) -> f64 {
    let (s, n) = v.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    if n == 0 {
        f64::NAN
    } else {
        s / n as f64
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// Stage times add up stage by stage, the rest of the wall time is
    /// "other" (never negative), and files without them read as zeros.
    #[test]
    fn stage_times_add_up_and_old_files_read_as_zero() {
        let a = Stages {
            record_s: 1.0,
            train_s: 2.0,
            eval_s: 3.0,
        };
        let b = a.plus(a);
        assert_eq!((b.record_s, b.train_s, b.eval_s), (2.0, 4.0, 6.0));
        assert_eq!(
            b.show(20.0),
            "recording 2 s, training 4 s, rollouts 6 s, other 8 s"
        );
        assert!(b.show(5.0).ends_with("other 0 s"));
        let mut e = serde_json::to_value(Experiment::new("x", "X", String::new())).unwrap();
        e.as_object_mut().unwrap().remove("stages");
        let back: Experiment = serde_json::from_value(e).unwrap();
        assert_eq!(back.stages, Stages::default());
    }

    /// Failed rollouts are counted by how they ended: a fault, a timeout
    /// with the gripper never closed, a timeout after closing it (or
    /// unknown, for outcomes recorded without the flag); the successes
    /// count only as rollouts.
    #[test]
    fn failure_phases_count_how_failed_rollouts_ended() {
        use space_sim::tasks::rollout::RolloutOutcome;
        let outcome = |success: bool, end: RolloutEnd, closes: Option<bool>| RolloutOutcome {
            layout: Some(0),
            seed: 0,
            success,
            completion_time_s: success.then_some(5.0),
            ticks: 10,
            end,
            tracking_error_mm: None,
            gripper_trace: vec![],
            bias_trace: vec![],
            path_trace: vec![],
            faults: vec![],
            stale_ticks: 0,
            gripper_closed: closes,
            scene_trace: None,
        };
        let eval = |outcomes| EvalOutcome {
            setting: crate::experiments::tests::fr3_setting(),
            calibration: None,
            indices: vec![0],
            outcomes,
        };
        let fault = RolloutEnd::Fault {
            reason: "adapter".into(),
        };
        let evals = [
            eval(vec![
                outcome(true, RolloutEnd::Success, Some(true)),
                outcome(false, RolloutEnd::TimeLimit, Some(false)),
                outcome(false, RolloutEnd::TimeLimit, Some(false)),
            ]),
            eval(vec![
                outcome(false, RolloutEnd::TimeLimit, Some(true)),
                outcome(false, fault, Some(true)),
            ]),
        ];
        let f = FailurePhases::of("SPACE", &evals);
        assert_eq!(
            (
                f.rollouts,
                f.failures,
                f.timed_out_never_closed,
                f.timed_out_after_closing,
                f.faults
            ),
            (5, 4, 2, 1, 1)
        );
        assert_eq!(
            f.show(),
            "SPACE: 4 of 5 failed: 2 timed out with the gripper never closed, 1 timed out after \
             closing it, 1 by a fault"
        );
        // an old outcome without the flag: a trace decides, else unknown
        let mut old = outcome(false, RolloutEnd::TimeLimit, None);
        let f = FailurePhases::of("old", &[eval(vec![old.clone()])]);
        assert_eq!((f.timed_out_unknown, f.timed_out_never_closed), (1, 0));
        assert!(
            f.show().ends_with(", 1 timed out unrecorded"),
            "{}",
            f.show()
        );
        old.gripper_trace = vec![0.0, 0.26, 0.9];
        let f = FailurePhases::of("old", &[eval(vec![old])]);
        assert_eq!((f.timed_out_unknown, f.timed_out_after_closing), (0, 1));
    }

    /// A pooled rate of `successes` in `trials` (synthetic numbers).
    pub(crate) fn pooled(successes: usize, trials: usize, completion: Option<f64>) -> Pooled {
        let rate = SuccessRate::new(successes, trials);
        Pooled {
            rate,
            per_seed: vec![rate.rate],
            median_completion_s: completion,
        }
    }

    #[test]
    fn pooled_rates_print_with_their_interval_and_seeds() {
        let p = pooled(12, 20, Some(9.96));
        assert_eq!(p.pct(), 60.0);
        assert!(p.show().starts_with("60 % ["), "{}", p.show());
        assert!(p.show().ends_with("] of 20"), "{}", p.show());
        assert_eq!(p.show_completion(), "10.0 s");
        let two = Pooled {
            per_seed: vec![0.5, 0.7],
            ..p
        };
        assert!(
            two.show().ends_with("of 20 (seeds 50/70)"),
            "{}",
            two.show()
        );
        assert_eq!(pooled(0, 2, None).show_completion(), "-");
        assert!(mean(std::iter::empty()).is_nan());
        assert_eq!(mean([1.0, 2.0].into_iter()), 1.5);
    }

    #[test]
    fn claims_read_back_with_their_verdict_and_old_files_from_reproduced() {
        let old = r#"{"claim": "c", "rule": "r", "measured": "m", "reproduced": true}"#;
        let c: Claim = serde_json::from_str(old).unwrap();
        assert_eq!(c.verdict, Verdict::Reproduced);
        assert!(c.intervals.is_empty());
        assert_eq!(c.why, None);
        let now = Claim {
            reproduced: false,
            verdict: Verdict::Undecided,
            why: Some("a − b: +0 pp [-28, +28]: …".into()),
            ..c
        };
        let text = serde_json::to_string(&now).unwrap();
        assert!(text.contains(r#""verdict":"undecided""#), "{text}");
        let back: Claim = serde_json::from_str(&text).unwrap();
        assert_eq!(back, now);
        let claims = [
            back.clone(),
            Claim {
                verdict: Verdict::Reproduced,
                ..back
            },
        ];
        assert_eq!(tally(&claims), (1, 1, 2));
        assert_eq!(
            show_tally(&claims),
            "1 of 2 reproduced, 1 undecided at this size"
        );
    }
}
