//! The vocabulary of the experiment table ([`super::TABLE`]): what a
//! condition is ([`Condition`]), what the paper reports for it
//! ([`PaperFigure`]), and what a claim tests ([`ClaimSpec`], [`Test`]) with
//! its comparisons, each judged on the simulated numbers by the one rule
//! of [`super::verdict`].
//!
//! Texts in the table are templates: `{t}` is the task of a per-task
//! condition, `{paper}` / `{half}` the paper's number a claim is judged
//! against (and half of it), `{needed}` what the rule asks of the
//! comparison (half the paper's gap, or the square root of the paper's
//! ratio), `{paper2}` / `{needed2}` the same for a claim's second
//! comparison, `{tolerance}` and `{much}` a test's own numbers, and `{ID}`
//! the paper's number for condition `ID`. `{NAME:.1}` prints one decimal,
//! `{NAME}` the shortest exact form.

use super::verdict::{Comparison, Verdict};
use crate::engine::ExecutorKind;
use crate::results::{Claim, Pooled};
use anyhow::{Context, Result};
use space_sim::tasks::TaskKind;
use std::fmt;

/// What the paper reports for a condition, as the report prints it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PaperFigure {
    /// The paper reports nothing for it (an empty cell).
    None,
    /// A success rate, %: `98 %`.
    Success(f64),
    /// A tracking error, mm: `6.3 mm`.
    Mm(f64),
    /// A range of tracking errors, mm: `116–170 mm`.
    MmRange(f64, f64),
    /// A tracking error (mm) and a success rate (%): `14.6 mm / 94 %`.
    MmAndSuccess(f64, f64),
    /// A gap, percentage points: `+30 pp`.
    Gap(f64),
    /// SPACE's gap over the command baseline, pp: `+50 pp over commands`.
    GapOverCommands(f64),
    /// A loss, percentage points: `−48 pp`.
    Loss(f64),
    /// A median completion time, s: `completion 12.4 s`.
    Completion(f64),
    /// Success kept, and a median completion time (s):
    /// `success kept, completion 8.1 s`.
    KeptWithCompletion(f64),
    /// Words only: `rises`.
    Words(&'static str),
}

impl PaperFigure {
    /// The success rate it states, %.
    pub fn success(&self) -> Option<f64> {
        match *self {
            Self::Success(v) | Self::MmAndSuccess(_, v) => Some(v),
            _ => None,
        }
    }

    /// The tracking error it states, mm.
    pub fn mm(&self) -> Option<f64> {
        match *self {
            Self::Mm(v) | Self::MmAndSuccess(v, _) => Some(v),
            _ => None,
        }
    }

    /// The gap over a baseline it states, pp.
    pub fn gap(&self) -> Option<f64> {
        match *self {
            Self::Gap(v) | Self::GapOverCommands(v) => Some(v),
            _ => None,
        }
    }

    /// The median completion time it states, s.
    pub fn completion(&self) -> Option<f64> {
        match *self {
            Self::Completion(v) | Self::KeptWithCompletion(v) => Some(v),
            _ => None,
        }
    }

    /// The loss it states, pp.
    pub fn loss(&self) -> Option<f64> {
        match *self {
            Self::Loss(v) => Some(v),
            _ => None,
        }
    }

    /// Its numbers, in the order printed.
    pub fn numbers(&self) -> Vec<f64> {
        match *self {
            Self::None | Self::Words(_) => vec![],
            Self::MmRange(a, b) | Self::MmAndSuccess(a, b) => vec![a, b],
            Self::Success(v)
            | Self::Mm(v)
            | Self::Gap(v)
            | Self::GapOverCommands(v)
            | Self::Loss(v)
            | Self::Completion(v)
            | Self::KeptWithCompletion(v) => vec![v],
        }
    }
}

impl fmt::Display for PaperFigure {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Self::None => Ok(()),
            Self::Success(v) => write!(f, "{v} %"),
            Self::Mm(v) => write!(f, "{v} mm"),
            Self::MmRange(a, b) => write!(f, "{a}–{b} mm"),
            Self::MmAndSuccess(m, s) => write!(f, "{m} mm / {s} %"),
            Self::Gap(v) => write!(f, "+{v} pp"),
            Self::GapOverCommands(v) => write!(f, "+{v} pp over commands"),
            Self::Loss(v) => write!(f, "−{v} pp"),
            Self::Completion(s) => write!(f, "completion {s} s"),
            Self::KeptWithCompletion(s) => write!(f, "success kept, completion {s} s"),
            Self::Words(w) => f.write_str(w),
        }
    }
}

/// Which trained policy a condition rolls out.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Trained {
    /// The Δp policy of the experiment's data.
    Delta,
    /// The command policy of the same data.
    Command,
    /// The Δp policy of the FR3 data alone (co-training's baseline).
    Fr3Only,
    /// The Δp policy of the cross-robot source's data alone (the UR5 data
    /// of co-training), masked as in the experiment: the in-domain
    /// control, deployed on that source's robot.
    SourceOnly,
    /// The command policy of the same data: the command baseline's
    /// in-domain control.
    SourceOnlyCommand,
}

/// Which unit of the deployed robot a policy runs on.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Unit {
    /// Unit 1 (where the data was recorded; the robot's default unit).
    One,
    /// Unit 2 (unseen; the FR3 only).
    Two,
}

/// The robot a condition deploys its policy on.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Robot {
    /// The FR3 (the paper's target robot).
    Fr3,
    /// The UR5 (the cross-robot rows' source robot: their in-domain
    /// controls).
    Ur5,
}

/// How a condition deploys the policy: on the robot and unit, at the rate
/// and gains, with the object mass, rollout count and adapter handling
/// given.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Deploy {
    /// The robot.
    pub robot: Robot,
    /// Its unit.
    pub unit: Unit,
    /// Control rate, Hz.
    pub rate_hz: f64,
    /// Proportional-gain scale (damping held).
    pub kp_scale: f64,
    /// Mass of the task's object, kg (`None`: the task's).
    pub object_mass_kg: Option<f64>,
    /// Record the adapter-bias traces.
    pub trace: bool,
    /// Run the preset's ablation rollout count instead of its rollouts.
    pub ablation_rollouts: bool,
    /// Keep the adapter across the rollouts (sequential).
    pub continuous: bool,
}

impl Deploy {
    /// FR3 unit 1 at 15 Hz with its own gains and the task's object.
    pub const UNIT_1: Self = Self {
        robot: Robot::Fr3,
        unit: Unit::One,
        rate_hz: 15.0,
        kp_scale: 1.0,
        object_mass_kg: None,
        trace: false,
        ablation_rollouts: false,
        continuous: false,
    };
    /// [`Deploy::UNIT_1`] on unit 2.
    pub const UNIT_2: Self = Self {
        unit: Unit::Two,
        ..Self::UNIT_1
    };
    /// [`Deploy::UNIT_1`] on UR5 unit 1 (where the UR5 data was recorded).
    pub const UR5: Self = Self {
        robot: Robot::Ur5,
        ..Self::UNIT_1
    };

    /// At `hz`.
    pub const fn rate(mut self, hz: f64) -> Self {
        self.rate_hz = hz;
        self
    }

    /// With the proportional gains scaled by `scale`.
    pub const fn kp(mut self, scale: f64) -> Self {
        self.kp_scale = scale;
        self
    }

    /// With an object of `kg`.
    pub const fn object_mass(mut self, kg: f64) -> Self {
        self.object_mass_kg = Some(kg);
        self
    }

    /// Recording the adapter-bias traces.
    pub const fn traced(mut self) -> Self {
        self.trace = true;
        self
    }

    /// With the ablation rollout count.
    pub const fn ablation(mut self) -> Self {
        self.ablation_rollouts = true;
        self
    }

    /// Keeping the adapter across rollouts.
    pub const fn continuous(mut self) -> Self {
        self.continuous = true;
        self
    }
}

/// How a condition's simulated figure is printed in its row.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Show {
    /// The pooled success rate ([`Pooled::show`]).
    Rate,
    /// The success rate and the median completion time.
    RateAndCompletion,
    /// A tracking error (mm, measured by the experiment) and the success rate.
    MmAndRate,
    /// A tracking error, mm.
    Mm,
    /// A signed length, mm, two decimals.
    SignedMm,
    /// A gap, pp.
    Pp,
}

/// How a condition is measured.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum How {
    /// Rollouts of a trained policy: its pooled success is the number
    /// stored under the condition's id.
    Rollouts {
        /// The policy.
        policy: Trained,
        /// Its executor.
        executor: ExecutorKind,
        /// Where and how it runs.
        deploy: Deploy,
        /// The evaluation's cache key (`{t}`: the task); conditions of
        /// different experiments with the same key and setting share it.
        cache: &'static str,
    },
    /// Measured by the experiment's own code (tracking errors, the
    /// adapter bias) or derived from other conditions (averages).
    Measured,
}

/// One condition of an experiment: one row of its table (and one bar of
/// its plot).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Condition {
    /// What claims call it, and its key in `numbers` (`{t}`: the task, for
    /// the conditions repeated per task).
    pub id: &'static str,
    /// Its row's label (`{t}` and the experiment's own placeholders).
    pub label: &'static str,
    /// What the paper reports for it.
    pub paper: PaperFigure,
    /// How it is measured.
    pub how: How,
    /// How its simulated figure is printed.
    pub show: Show,
    /// Its bar in the experiment's plot, if any: label and colour group
    /// ([`SPACE`], [`BASELINE`], [`OTHER`]).
    pub bar: Option<(&'static str, usize)>,
    /// Whether it evaluates a policy where its training data was recorded
    /// (robot, unit, rate and gains): the learner's base success, which the
    /// report lists before the experiments ([`Condition::home`]).
    pub home: bool,
}

/// Bar colour of SPACE / the adapter.
pub const SPACE: usize = 0;
/// Bar colour of a baseline.
pub const BASELINE: usize = 1;
/// Bar colour of anything else.
pub const OTHER: usize = 2;

impl Condition {
    /// Rollouts of `policy` through `executor` on `deploy`, cached as
    /// `cache`, printed as a success rate.
    pub const fn rollouts(
        id: &'static str,
        label: &'static str,
        paper: PaperFigure,
        policy: Trained,
        executor: ExecutorKind,
        deploy: Deploy,
        cache: &'static str,
    ) -> Self {
        Self {
            id,
            label,
            paper,
            how: How::Rollouts {
                policy,
                executor,
                deploy,
                cache,
            },
            show: Show::Rate,
            bar: None,
            home: false,
        }
    }

    /// A figure the experiment's code measures, printed as `show`.
    pub const fn measured(
        id: &'static str,
        label: &'static str,
        paper: PaperFigure,
        show: Show,
    ) -> Self {
        Self {
            id,
            label,
            paper,
            how: How::Measured,
            show,
            bar: None,
            home: false,
        }
    }

    /// With a bar labelled `label` in colour `group`.
    pub const fn bar(mut self, label: &'static str, group: usize) -> Self {
        self.bar = Some((label, group));
        self
    }

    /// Marked as the policy evaluated where its data was recorded: its
    /// success is the learner's base success, against which every gap of
    /// the experiment is read.
    pub const fn home(mut self) -> Self {
        self.home = true;
        self
    }

    /// Printed as `show`.
    pub const fn show(mut self, show: Show) -> Self {
        self.show = show;
        self
    }

    /// Whether it is repeated for each of the experiment's tasks.
    pub fn per_task(&self) -> bool {
        self.id.contains("{t}")
    }
}

/// Where the paper's numbers a claim is judged against come from (one per
/// comparison of its test).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Paper {
    /// The test needs none (a kept success: its tolerance is the number).
    None,
    /// The test's conditions' figures: a gap is SPACE's figure minus the
    /// baseline's (or the gap SPACE's figure states); a drop is the
    /// reference's figure minus the other's (or the loss the other's
    /// states); a ratio is the ratio of the two tracking errors (or
    /// completion times); for an ordering, one ratio per other condition.
    Figures,
    /// The figure of this condition.
    Of(&'static str),
    /// Stated with the claim (the paper gives it in words only; the table
    /// says why it is this number). For an ordering, used for every
    /// comparison.
    Stated(f64),
    /// Stated with the claim, per task.
    PerTask(&'static [(TaskKind, f64)]),
}

/// What a claim tests, each judged by the one rule of
/// [`super::verdict`] ([`super::verdict::RULE`]) against the paper's
/// numbers ([`Paper`]). Condition ids may contain `{t}`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Test {
    /// SPACE's success above the baseline's by the paper's gap: the gap
    /// rule on SPACE − baseline (pooled successes of each).
    Gap {
        /// SPACE's condition.
        space: &'static str,
        /// The baseline's.
        base: &'static str,
    },
    /// `from`'s success above `to`'s by the paper's drop: the gap rule on
    /// `from` − `to`.
    Drop {
        /// The reference condition.
        from: &'static str,
        /// The condition that loses.
        to: &'static str,
    },
    /// `to`'s success kept within `tolerance` pp of `from`'s: reproduced
    /// when the interval of `to` − `from` lies above −`tolerance`, not
    /// reproduced when it lies below, undecided otherwise.
    Kept {
        /// The reference condition.
        from: &'static str,
        /// The condition that keeps it.
        to: &'static str,
        /// Allowed loss, pp (the paper says "kept" in words only).
        tolerance: f64,
    },
    /// `to` finishes faster than `from`: the ratio rule on the mean
    /// completion times of their successes, `from` / `to`.
    Faster {
        /// The reference condition.
        from: &'static str,
        /// The faster one.
        to: &'static str,
    },
    /// `best`'s error below each of `others`': the ratio rule on each
    /// `other` / `best` (mean per-sample errors).
    Lowest {
        /// The best.
        best: &'static str,
        /// The others.
        others: &'static [&'static str],
    },
    /// `num`'s error above `den`'s: the ratio rule on `num` / `den`.
    Ratio {
        /// The larger error.
        num: &'static str,
        /// The smaller.
        den: &'static str,
    },
    /// `worse`'s error above `than`'s (by the paper's ratio) and above
    /// `adapter`'s (by `much`): the ratio rule on both.
    Worse {
        /// The condition that tracks worse.
        worse: &'static str,
        /// Its reference.
        than: &'static str,
        /// The adapter's condition.
        adapter: &'static str,
        /// The ratio `worse` / `adapter` is judged against (the paper
        /// gives that comparison in words only).
        much: f64,
    },
    /// `of`'s per-sample values have a mean above the paper's (stated)
    /// size: the rule on their mean.
    Positive {
        /// The condition.
        of: &'static str,
    },
}

impl Test {
    /// Whether its comparisons are ratios (half the paper's size is the
    /// square root of the paper's ratio) rather than differences.
    pub fn on_ratios(&self) -> bool {
        matches!(
            self,
            Test::Faster { .. } | Test::Lowest { .. } | Test::Ratio { .. } | Test::Worse { .. }
        )
    }

    /// How many paper numbers it is judged against.
    pub fn comparisons(&self) -> usize {
        match self {
            Test::Kept { .. } => 0,
            Test::Lowest { others, .. } => others.len(),
            Test::Worse { .. } => 2,
            _ => 1,
        }
    }

    /// What the rule asks of a comparison against the paper's `paper`:
    /// half of it (the square root of a ratio).
    pub fn needed(&self, paper: f64) -> f64 {
        if self.on_ratios() {
            paper.sqrt()
        } else {
            paper / 2.0
        }
    }
}

/// Whether a claim is judged once per task or on the averages over the tasks.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Over {
    /// Once (or once per task, for per-task conditions).
    Each,
    /// On each condition's success pooled over the tasks (the average
    /// rate, the tasks having the same rollout count).
    Average,
}

/// One claim of the paper: its words, its rule and its test.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ClaimSpec {
    /// The claim (a template, see the [module docs](self)).
    pub claim: &'static str,
    /// The rule in words (a template).
    pub rule: &'static str,
    /// The test.
    pub test: Test,
    /// Where the paper's numbers come from.
    pub paper: Paper,
    /// Per task or on averages.
    pub over: Over,
    /// Further conditions whose measurements explain the claim when it does
    /// not reproduce (the in-domain controls of a cross-robot claim); see
    /// `super::why`.
    pub explained_by: &'static [&'static str],
}

/// The standard rule of a gap claim.
pub const GAP_RULE: &str =
    "SPACE − baseline ≥ ½ × the paper's gap ({half:.0} pp), 95 % interval above 0";

impl ClaimSpec {
    /// "SPACE beats the baseline": the gap rule on the two conditions,
    /// the paper's gap read from their figures.
    pub const fn gap(claim: &'static str, space: &'static str, base: &'static str) -> Self {
        Self {
            claim,
            rule: GAP_RULE,
            test: Test::Gap { space, base },
            paper: Paper::Figures,
            over: Over::Each,
            explained_by: &[],
        }
    }

    /// A claim with its own rule text, the paper's numbers from the figures.
    pub const fn new(claim: &'static str, rule: &'static str, test: Test) -> Self {
        Self {
            claim,
            rule,
            test,
            paper: Paper::Figures,
            over: Over::Each,
            explained_by: &[],
        }
    }

    /// With the paper's numbers from `paper`.
    pub const fn paper(mut self, paper: Paper) -> Self {
        self.paper = paper;
        self
    }

    /// Judged on the averages over the tasks.
    pub const fn averaged(mut self) -> Self {
        self.over = Over::Average;
        self
    }

    /// Explained, when it does not reproduce, by conditions `ids` too.
    pub const fn explained_by(mut self, ids: &'static [&'static str]) -> Self {
        self.explained_by = ids;
        self
    }

    /// The conditions it reads (ids as in the table).
    pub fn conditions(&self) -> Vec<&'static str> {
        let mut ids = match self.test {
            Test::Gap { space, base } => vec![space, base],
            Test::Drop { from, to } | Test::Kept { from, to, .. } | Test::Faster { from, to } => {
                vec![from, to]
            }
            Test::Lowest { best, others } => std::iter::once(best)
                .chain(others.iter().copied())
                .collect(),
            Test::Ratio { num, den } => vec![num, den],
            Test::Worse {
                worse,
                than,
                adapter,
                ..
            } => vec![worse, than, adapter],
            Test::Positive { of } => vec![of],
        };
        if let Paper::Of(id) = self.paper {
            ids.push(id);
        }
        ids
    }

    /// The test's own numbers, by placeholder name.
    fn params(&self) -> Vec<(&'static str, f64)> {
        match self.test {
            Test::Kept { tolerance, .. } => vec![("tolerance", tolerance)],
            Test::Worse { much, .. } => vec![("much", much)],
            _ => vec![],
        }
    }
}

/// A condition's simulated figures, as the claims read them.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Measurement {
    /// The pooled success of its rollouts.
    pub rate: Option<Pooled>,
    /// Its measured value (a tracking error in mm, a bias in mm, a gap in
    /// pp): the mean of `samples` where it has them.
    pub value: Option<f64>,
    /// The per-sample values its value is the mean of (per-episode
    /// tracking errors, per-rollout bias rises), which the rule's
    /// intervals read; empty for a derived value.
    pub samples: Vec<f64>,
}

impl Measurement {
    /// A success measurement.
    pub fn rate(p: Pooled) -> Self {
        Self {
            rate: Some(p),
            ..Default::default()
        }
    }

    /// A value measurement.
    pub fn value(v: f64) -> Self {
        Self {
            value: Some(v),
            ..Default::default()
        }
    }

    /// The row's simulated text.
    pub fn show(&self, how: Show) -> Result<String> {
        let rate = || self.rate.as_ref().context("no success rate measured");
        let value = || self.value.context("no value measured");
        Ok(match how {
            Show::Rate => rate()?.show(),
            Show::RateAndCompletion => {
                let r = rate()?;
                format!("{}, completion {}", r.show(), r.show_completion())
            }
            Show::MmAndRate => format!("{:.1} mm / {}", value()?, rate()?.show()),
            Show::Mm => format!("{:.1} mm", value()?),
            Show::SignedMm => format!("{:+.2} mm", value()?),
            Show::Pp => format!("{:+.0} pp", value()?),
        })
    }
}

/// What a test reads, by condition table id (a reading for one task
/// replaces `{t}`; one for the averages pools over the tasks).
pub(crate) trait Reading {
    /// Successes and trials of `id`, pooled over training seeds.
    fn counts(&self, id: &str) -> Result<(usize, usize)>;
    /// Completion times of `id`'s successful rollouts, s.
    fn completions(&self, id: &str) -> Result<Vec<f64>>;
    /// The per-sample measured values of `id`.
    fn samples(&self, id: &str) -> Result<Vec<f64>>;
}

/// Success of `(successes, trials)`, % (0 for no trials).
fn pct((s, n): (usize, usize)) -> f64 {
    if n == 0 {
        0.0
    } else {
        100.0 * s as f64 / n as f64
    }
}

impl Test {
    /// The measured text and the comparisons (each with its interval and
    /// verdict under the one rule), with `paper` the paper's numbers, one
    /// per comparison ([`paper_numbers`]).
    pub(crate) fn judge(
        &self,
        r: &dyn Reading,
        paper: &[f64],
    ) -> Result<(String, Vec<Comparison>)> {
        let p = |k: usize| {
            paper
                .get(k)
                .copied()
                .context("the rule needs the paper's number")
        };
        let mean = |v: &[f64]| crate::results::mean(v.iter().copied());
        Ok(match *self {
            Test::Gap { space, base } => {
                let (s, b) = (r.counts(space)?, r.counts(base)?);
                let c = Comparison::gap(format!("{space} − {base}"), s, b, p(0)? / 2.0);
                let (s, b) = (pct(s), pct(b));
                (format!("{:+.0} pp ({s:.0} % vs {b:.0} %)", s - b), vec![c])
            }
            Test::Drop { from, to } => {
                let (a, b) = (r.counts(from)?, r.counts(to)?);
                let c = Comparison::gap(format!("{from} − {to}"), a, b, p(0)? / 2.0);
                (format!("{:.0} % → {:.0} %", pct(a), pct(b)), vec![c])
            }
            Test::Kept {
                from,
                to,
                tolerance,
            } => {
                let (a, b) = (r.counts(from)?, r.counts(to)?);
                let c = Comparison::kept(format!("{to} − {from}"), b, a, tolerance);
                (format!("{:.0} % → {:.0} %", pct(a), pct(b)), vec![c])
            }
            Test::Faster { from, to } => {
                let (a, b) = (r.completions(from)?, r.completions(to)?);
                let c = Comparison::ratio(format!("{from} / {to}"), &a, &b, p(0)?);
                let text = if a.is_empty() || b.is_empty() {
                    "no successes".into()
                } else {
                    format!("mean {:.1} s → {:.1} s", mean(&a), mean(&b))
                };
                (text, vec![c])
            }
            Test::Lowest { best, others } => {
                let e = r.samples(best)?;
                let mut all = vec![format!("{:.1}", mean(&e))];
                let mut cs = Vec::new();
                for (k, o) in others.iter().enumerate() {
                    let v = r.samples(o)?;
                    all.push(format!("{:.1}", mean(&v)));
                    cs.push(Comparison::ratio(format!("{o} / {best}"), &v, &e, p(k)?));
                }
                (format!("{} mm", all.join(" / ")), cs)
            }
            Test::Ratio { num, den } => {
                let (a, b) = (r.samples(num)?, r.samples(den)?);
                let c = Comparison::ratio(format!("{num} / {den}"), &a, &b, p(0)?);
                (format!("{:.1}×", mean(&a) / mean(&b)), vec![c])
            }
            Test::Worse {
                worse,
                than,
                adapter,
                ..
            } => {
                let w = r.samples(worse)?;
                let (t, a) = (r.samples(than)?, r.samples(adapter)?);
                let grow = Comparison::ratio(format!("{worse} / {than}"), &w, &t, p(0)?);
                let gain = Comparison::ratio(format!("{worse} / {adapter}"), &w, &a, p(1)?);
                (
                    format!(
                        "{:.1}× unit 1's, {:.1}× the adapter's",
                        mean(&w) / mean(&t),
                        mean(&w) / mean(&a)
                    ),
                    vec![grow, gain],
                )
            }
            Test::Positive { of } => {
                let v = r.samples(of)?;
                let c = Comparison::mean_mm(of.to_string(), &v, p(0)? / 2.0);
                (format!("{:+.2} mm", c.estimate), vec![c])
            }
        })
    }
}

/// A placeholder's value.
pub(crate) enum Fill {
    /// A number (printed shortest, or with the asked decimals).
    Num(f64),
    /// Text.
    Text(String),
}

/// Fill the `{NAME}` / `{NAME:.N}` placeholders of `template` from `lookup`;
/// an unknown name is an error (a bug in the table).
pub(crate) fn fill(template: &str, lookup: &dyn Fn(&str) -> Option<Fill>) -> Result<String> {
    let mut out = String::with_capacity(template.len());
    let mut rest = template;
    while let Some(open) = rest.find('{') {
        out.push_str(&rest[..open]);
        let close = rest[open..]
            .find('}')
            .with_context(|| format!("unclosed placeholder in `{template}`"))?;
        let inner = &rest[open + 1..open + close];
        let (name, decimals) = match inner.split_once(":.") {
            Some((n, d)) => (
                n,
                Some(
                    d.parse::<usize>()
                        .with_context(|| format!("bad precision in `{template}`"))?,
                ),
            ),
            None => (inner, None),
        };
        match lookup(name).with_context(|| format!("unknown `{{{name}}}` in `{template}`"))? {
            Fill::Num(v) => match decimals {
                Some(d) => out.push_str(&format!("{v:.d$}")),
                None => out.push_str(&v.to_string()),
            },
            Fill::Text(t) => out.push_str(&t),
        }
        rest = &rest[open + close + 1..];
    }
    out.push_str(rest);
    Ok(out)
}

/// Condition id `id` for `task` (`{t}` replaced).
pub(crate) fn expand(id: &str, task: Option<TaskKind>) -> String {
    match task {
        Some(t) => id.replace("{t}", t.name()),
        None => id.to_string(),
    }
}

/// The paper's numbers `spec` is judged against, one per comparison of
/// its test, from the experiment's figures (`figure(id)`: the paper's
/// figure of condition `id`).
pub(crate) fn paper_numbers(
    spec: &ClaimSpec,
    task: Option<TaskKind>,
    figure: &dyn Fn(&str) -> Result<PaperFigure>,
) -> Result<Vec<f64>> {
    let need = |v: Option<f64>, what: &str| {
        v.with_context(|| format!("`{}`: no paper figure for {what}", spec.claim))
    };
    let mm = |id: &str| -> Result<f64> { need(figure(id)?.mm(), id) };
    let one = |v: f64| -> Vec<f64> {
        let mut all = vec![v; spec.test.comparisons().max(1)];
        if let Test::Worse { much, .. } = spec.test {
            all[1] = much;
        }
        all
    };
    match spec.paper {
        Paper::None => Ok(vec![]),
        Paper::Stated(v) => Ok(one(v)),
        Paper::PerTask(table) => {
            let t = task.context("a per-task paper number needs a task")?;
            let v = need(
                table.iter().find(|(k, _)| *k == t).map(|(_, v)| *v),
                t.name(),
            )?;
            Ok(one(v))
        }
        Paper::Of(id) => Ok(one(need(figure(id)?.numbers().first().copied(), id)?)),
        Paper::Figures => match spec.test {
            Test::Gap { space, base } => {
                let (s, b) = (figure(space)?, figure(base)?);
                let v = match (s.gap(), s.success(), b.success()) {
                    (Some(g), _, _) => Some(g),
                    (None, Some(s), Some(b)) => Some(s - b),
                    _ => None,
                };
                Ok(one(need(v, space)?))
            }
            Test::Drop { from, to } => {
                let (a, b) = (figure(from)?, figure(to)?);
                let v = match (b.loss(), a.success(), b.success()) {
                    (Some(l), _, _) => Some(l),
                    (None, Some(a), Some(b)) => Some(a - b),
                    _ => None,
                };
                Ok(one(need(v, to)?))
            }
            Test::Faster { from, to } => {
                let (a, b) = (figure(from)?.completion(), figure(to)?.completion());
                Ok(one(need(a.zip(b).map(|(a, b)| a / b), to)?))
            }
            Test::Lowest { best, others } => {
                let b = mm(best)?;
                others.iter().map(|o| Ok(mm(o)? / b)).collect()
            }
            Test::Ratio { num, den } => Ok(one(mm(num)? / mm(den)?)),
            Test::Worse { worse, than, .. } => Ok(one(mm(worse)? / mm(than)?)),
            Test::Kept { .. } => Ok(vec![]),
            Test::Positive { of } => need(None, of).map(one),
        },
    }
}

/// Render `spec` as a [`Claim`] for `task` (or the averages), reading the
/// simulated numbers from `reading` and the paper's from `figure`.
pub(crate) fn render_claim(
    spec: &ClaimSpec,
    task: Option<TaskKind>,
    reading: &dyn Reading,
    figure: &dyn Fn(&str) -> Result<PaperFigure>,
) -> Result<Claim> {
    let paper = paper_numbers(spec, task, figure)?;
    let params = spec.params();
    let lookup = |name: &str| -> Option<Fill> {
        let nth = |k: usize| paper.get(k).copied();
        match name {
            "t" => task.map(|t| Fill::Text(t.name().into())),
            "paper" => nth(0).map(Fill::Num),
            "paper2" => nth(1).map(Fill::Num),
            "half" => nth(0).map(|p| Fill::Num(p / 2.0)),
            "needed" => nth(0).map(|p| Fill::Num(spec.test.needed(p))),
            "needed2" => nth(1).map(|p| Fill::Num(spec.test.needed(p))),
            _ => params
                .iter()
                .find(|(n, _)| *n == name)
                .map(|(_, v)| Fill::Num(*v))
                .or_else(|| {
                    let f = figure(name).ok()?;
                    f.numbers().first().map(|v| Fill::Num(*v))
                }),
        }
    };
    let (measured, mut intervals) = spec.test.judge(reading, &paper)?;
    for c in &mut intervals {
        c.what = expand(&c.what, task);
        if c.what.contains("{t}") {
            c.what = format!("{} (pooled over the tasks)", c.what.replace("{t}_", ""));
        }
    }
    let verdict = Verdict::all(intervals.iter().map(|c| c.verdict));
    Ok(Claim {
        claim: fill(spec.claim, &lookup)?,
        rule: fill(spec.rule, &lookup)?,
        measured,
        reproduced: verdict == Verdict::Reproduced,
        verdict,
        intervals,
        why: None,
    })
}

/// One experiment of the paper: its conditions and its claims.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ExperimentSpec {
    /// Its id on the command line (`--only`) and in results.
    pub id: &'static str,
    /// Its title in the report.
    pub title: &'static str,
    /// Its conditions, in table order (the per-task ones are repeated for
    /// each task, task by task, before the others).
    pub conditions: &'static [Condition],
    /// Its claims, in report order.
    pub claims: &'static [ClaimSpec],
    /// Whether it plots its conditions' success rates (`plots/ID.svg`).
    pub success_plot: bool,
}

impl ExperimentSpec {
    /// The condition `id` (as written in the table).
    pub fn condition(&self, id: &str) -> Option<&'static Condition> {
        self.conditions.iter().find(|c| c.id == id)
    }
}
