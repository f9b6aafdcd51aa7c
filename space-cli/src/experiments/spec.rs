//! The vocabulary of the experiment table ([`super::TABLE`]): what a
//! condition is ([`Condition`]), what the paper reports for it
//! ([`PaperFigure`]), and what a claim tests ([`ClaimSpec`], [`Test`]) with
//! its pass rule, judged on the simulated numbers.
//!
//! Texts in the table are templates: `{t}` is the task of a per-task
//! condition, `{paper}` / `{half}` the paper's number a claim is judged
//! against (and half of it), `{min}`, `{max}`, `{tolerance}`, `{factor}`
//! a test's own thresholds, and `{ID}` the paper's number for condition
//! `ID`. `{NAME:.1}` prints one decimal, `{NAME}` the shortest exact form.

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
        }
    }

    /// With a bar labelled `label` in colour `group`.
    pub const fn bar(mut self, label: &'static str, group: usize) -> Self {
        self.bar = Some((label, group));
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

/// Where the paper's number a claim is judged against comes from.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Paper {
    /// The test needs none.
    None,
    /// The test's conditions' figures: a gap is SPACE's figure minus the
    /// baseline's (or the gap SPACE's figure states); a drop is the
    /// reference's figure minus the other's (or the loss the other's
    /// states); a ratio is the ratio of the two tracking errors.
    Figures,
    /// The figure of this condition.
    Of(&'static str),
    /// Stated with the claim (the paper gives it in words only).
    Stated(f64),
    /// Stated with the claim, per task.
    PerTask(&'static [(TaskKind, f64)]),
}

/// What a claim tests: its pass rule on the simulated numbers. Condition
/// ids may contain `{t}`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Test {
    /// SPACE − baseline success ≥ ½ × the paper's gap.
    Gap {
        /// SPACE's condition.
        space: &'static str,
        /// The baseline's.
        base: &'static str,
    },
    /// `from` − `to` success ≥ ½ × the paper's drop.
    Drop {
        /// The reference condition.
        from: &'static str,
        /// The condition that loses.
        to: &'static str,
    },
    /// `to`'s success ≥ `from`'s − `tolerance` pp.
    Kept {
        /// The reference condition.
        from: &'static str,
        /// The condition that keeps it.
        to: &'static str,
        /// Allowed loss, pp.
        tolerance: f64,
    },
    /// `to`'s median completion ≤ `factor` × `from`'s.
    Faster {
        /// The reference condition.
        from: &'static str,
        /// The faster one.
        to: &'static str,
        /// Largest ratio of the completion times.
        factor: f64,
    },
    /// `raw` succeeds at most `max` % and ≥ `min` pp below `adapter`.
    Fails {
        /// The failing condition.
        raw: &'static str,
        /// The reference.
        adapter: &'static str,
        /// Largest success, %.
        max: f64,
        /// Smallest gap below the reference, pp.
        min: f64,
    },
    /// `a`'s success > `b`'s.
    Above {
        /// The better one.
        a: &'static str,
        /// The other.
        b: &'static str,
    },
    /// `best`'s tracking error is below every one of `others`.
    Lowest {
        /// The best.
        best: &'static str,
        /// The others.
        others: &'static [&'static str],
    },
    /// `num`'s tracking error ≥ `min` × `den`'s.
    Ratio {
        /// The larger error.
        num: &'static str,
        /// The smaller.
        den: &'static str,
        /// Smallest ratio.
        min: f64,
    },
    /// `worse`'s error ≥ `min` × `than`'s and ≥ `min` × `adapter`'s.
    Worse {
        /// The condition that tracks worse.
        worse: &'static str,
        /// Its reference.
        than: &'static str,
        /// The adapter's condition.
        adapter: &'static str,
        /// Smallest ratio.
        min: f64,
    },
    /// `of`'s value > 0.
    Positive {
        /// The condition.
        of: &'static str,
    },
}

/// Whether a claim is judged once per task or on the averages over the tasks.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Over {
    /// Once (or once per task, for per-task conditions).
    Each,
    /// On each condition's average over the tasks.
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
    /// Where the paper's number comes from.
    pub paper: Paper,
    /// Per task or on averages.
    pub over: Over,
}

/// The standard rule of a gap claim.
pub const GAP_RULE: &str = "SPACE − baseline ≥ ½ × the paper's gap ({half:.0} pp)";

impl ClaimSpec {
    /// "SPACE beats the baseline": reproduced when the simulated gap is at
    /// least half the paper's, read from the two conditions' figures.
    pub const fn gap(claim: &'static str, space: &'static str, base: &'static str) -> Self {
        Self {
            claim,
            rule: GAP_RULE,
            test: Test::Gap { space, base },
            paper: Paper::Figures,
            over: Over::Each,
        }
    }

    /// A claim with its own rule, the paper's number from the figures.
    pub const fn new(claim: &'static str, rule: &'static str, test: Test) -> Self {
        Self {
            claim,
            rule,
            test,
            paper: Paper::Figures,
            over: Over::Each,
        }
    }

    /// With the paper's number from `paper`.
    pub const fn paper(mut self, paper: Paper) -> Self {
        self.paper = paper;
        self
    }

    /// Judged on the averages over the tasks.
    pub const fn averaged(mut self) -> Self {
        self.over = Over::Average;
        self
    }

    /// The conditions it reads (ids as in the table).
    pub fn conditions(&self) -> Vec<&'static str> {
        let mut ids = match self.test {
            Test::Gap { space, base } => vec![space, base],
            Test::Drop { from, to }
            | Test::Kept { from, to, .. }
            | Test::Faster { from, to, .. } => vec![from, to],
            Test::Fails { raw, adapter, .. } => vec![raw, adapter],
            Test::Above { a, b } => vec![a, b],
            Test::Lowest { best, others } => std::iter::once(best)
                .chain(others.iter().copied())
                .collect(),
            Test::Ratio { num, den, .. } => vec![num, den],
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

    /// The test's own thresholds, by placeholder name.
    fn params(&self) -> Vec<(&'static str, f64)> {
        match self.test {
            Test::Kept { tolerance, .. } => vec![("tolerance", tolerance)],
            Test::Faster { factor, .. } => vec![("factor", factor)],
            Test::Fails { max, min, .. } => vec![("max", max), ("min", min)],
            Test::Ratio { min, .. } | Test::Worse { min, .. } => vec![("min", min)],
            _ => vec![],
        }
    }
}

/// A condition's simulated figures, as the claims read them.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Measurement {
    /// The pooled success of its rollouts.
    pub rate: Option<Pooled>,
    /// Its measured value (a tracking error in mm, a bias in mm, a gap in pp).
    pub value: Option<f64>,
}

impl Measurement {
    /// A success measurement.
    pub fn rate(p: Pooled) -> Self {
        Self {
            rate: Some(p),
            value: None,
        }
    }

    /// A value measurement.
    pub fn value(v: f64) -> Self {
        Self {
            rate: None,
            value: Some(v),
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

/// What a test reads: success (%), completion (s) and values of the
/// conditions by their table id (a reading for one task replaces `{t}`; one
/// for the averages averages over the tasks).
pub(crate) trait Reading {
    /// Success of `id`, %.
    fn pct(&self, id: &str) -> Result<f64>;
    /// Median completion of `id`, s.
    fn completion(&self, id: &str) -> Result<Option<f64>>;
    /// The measured value of `id`.
    fn value(&self, id: &str) -> Result<f64>;
}

impl Test {
    /// The measured text and the verdict, with `paper` the paper's number
    /// the rule is judged against (for gaps and drops).
    pub(crate) fn judge(&self, r: &dyn Reading, paper: Option<f64>) -> Result<(String, bool)> {
        let half = || {
            paper
                .map(|p| p / 2.0)
                .context("the rule needs the paper's number")
        };
        Ok(match *self {
            Test::Gap { space, base } => {
                let (s, b) = (r.pct(space)?, r.pct(base)?);
                let gap = s - b;
                (
                    format!("{gap:+.0} pp ({s:.0} % vs {b:.0} %)"),
                    gap >= half()?,
                )
            }
            Test::Drop { from, to } => {
                let (a, b) = (r.pct(from)?, r.pct(to)?);
                (format!("{a:.0} % → {b:.0} %"), a - b >= half()?)
            }
            Test::Kept {
                from,
                to,
                tolerance,
            } => {
                let (a, b) = (r.pct(from)?, r.pct(to)?);
                (format!("{a:.0} % → {b:.0} %"), b >= a - tolerance)
            }
            Test::Faster { from, to, factor } => match (r.completion(from)?, r.completion(to)?) {
                (Some(a), Some(b)) => (format!("{a:.1} s → {b:.1} s"), b <= factor * a),
                _ => ("no successes".into(), false),
            },
            Test::Fails {
                raw,
                adapter,
                max,
                min,
            } => {
                let (a, b) = (r.pct(raw)?, r.pct(adapter)?);
                (format!("{a:.0} % vs {b:.0} %"), a <= max && b - a >= min)
            }
            Test::Above { a, b } => {
                let (x, y) = (r.pct(a)?, r.pct(b)?);
                (format!("{x:.0} % vs {y:.0} %"), x > y)
            }
            Test::Lowest { best, others } => {
                let e = r.value(best)?;
                let rest = others
                    .iter()
                    .map(|o| r.value(o))
                    .collect::<Result<Vec<_>>>()?;
                let all: Vec<String> = std::iter::once(e)
                    .chain(rest.iter().copied())
                    .map(|v| format!("{v:.1}"))
                    .collect();
                (
                    format!("{} mm", all.join(" / ")),
                    rest.iter().all(|&o| e < o),
                )
            }
            Test::Ratio { num, den, min } => {
                let ratio = r.value(num)? / r.value(den)?;
                (format!("{ratio:.1}×"), ratio >= min)
            }
            Test::Worse {
                worse,
                than,
                adapter,
                min,
            } => {
                let w = r.value(worse)?;
                let (grow, gain) = (w / r.value(than)?, w / r.value(adapter)?);
                (
                    format!("{grow:.1}× unit 1's, {gain:.1}× the adapter's"),
                    grow >= min && gain >= min,
                )
            }
            Test::Positive { of } => {
                let v = r.value(of)?;
                (format!("{v:+.2} mm"), v > 0.0)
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

/// The paper's number `spec` is judged against, from the experiment's
/// figures (`figure(id)`: the paper's figure of condition `id`).
pub(crate) fn paper_number(
    spec: &ClaimSpec,
    task: Option<TaskKind>,
    figure: &dyn Fn(&str) -> Result<PaperFigure>,
) -> Result<Option<f64>> {
    let need = |v: Option<f64>, what: &str| {
        v.map(Some)
            .with_context(|| format!("`{}`: no paper figure for {what}", spec.claim))
    };
    match spec.paper {
        Paper::None => Ok(None),
        Paper::Stated(v) => Ok(Some(v)),
        Paper::PerTask(table) => {
            let t = task.context("a per-task paper number needs a task")?;
            need(
                table.iter().find(|(k, _)| *k == t).map(|(_, v)| *v),
                t.name(),
            )
        }
        Paper::Of(id) => need(figure(id)?.numbers().first().copied(), id),
        Paper::Figures => match spec.test {
            Test::Gap { space, base } => {
                let (s, b) = (figure(space)?, figure(base)?);
                match (s.gap(), s.success(), b.success()) {
                    (Some(g), _, _) => Ok(Some(g)),
                    (None, Some(s), Some(b)) => Ok(Some(s - b)),
                    _ => need(None, space),
                }
            }
            Test::Drop { from, to } => {
                let (a, b) = (figure(from)?, figure(to)?);
                match (b.loss(), a.success(), b.success()) {
                    (Some(l), _, _) => Ok(Some(l)),
                    (None, Some(a), Some(b)) => Ok(Some(a - b)),
                    _ => need(None, to),
                }
            }
            Test::Worse { worse, than, .. } => {
                let (a, b) = (figure(worse)?.mm(), figure(than)?.mm());
                need(a.zip(b).map(|(a, b)| a / b), worse)
            }
            _ => Ok(None),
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
    let paper = paper_number(spec, task, figure)?;
    let params = spec.params();
    let lookup = |name: &str| -> Option<Fill> {
        match name {
            "t" => task.map(|t| Fill::Text(t.name().into())),
            "paper" => paper.map(Fill::Num),
            "half" => paper.map(|p| Fill::Num(p / 2.0)),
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
    let (measured, reproduced) = spec.test.judge(reading, paper)?;
    Ok(Claim {
        claim: fill(spec.claim, &lookup)?,
        rule: fill(spec.rule, &lookup)?,
        measured,
        reproduced,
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
