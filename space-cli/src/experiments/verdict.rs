//! The one rule every claim of the table is judged by ([`RULE`], in words;
//! [`decide`], in code), and the 95 % intervals it reads: the difference
//! of two success proportions ([`newcombe`]), the ratio of two mean errors
//! or times ([`log_ratio_of_means`]) and a mean of paired differences
//! ([`mean_interval`]).
//!
//! Everything here is closed form: no resampling, so no random numbers
//! and no seed; the same numbers give the same verdict on every machine.

use serde::{Deserialize, Deserializer, Serialize};
use std::fmt;

/// The standard normal quantile of a two-sided 95 % interval (the value
/// the Wilson intervals of the rows use too).
pub const Z_95: f64 = 1.96;

/// The rule, once, in words (the report prints it above the claims).
pub const RULE: &str = "Every claim is judged by one rule. A claim compares conditions in the \
paper's direction: a gap or a drop in success is the difference of the two success proportions, \
each pooled over training seeds (all rollouts together), with Newcombe's hybrid Wilson-score 95 % \
interval; an ordering or a ratio of tracking errors or completion times is the ratio of the two \
means, with a 95 % interval from the normal approximation of its logarithm (delta method, \
samples taken as independent); a rise is the mean of the per-rollout rises with its normal 95 % \
interval. A claim is **reproduced** when the simulated effect has the paper's sign, is at least \
half the paper's size (half the gap in pp; for a ratio, half on the log scale, i.e. at least the \
square root of the paper's ratio) and its interval excludes no effect (0 pp, ratio 1); **not \
reproduced** when the data rule that out: the interval's bound in the paper's direction stays \
below half the paper's size (an interval wholly on the wrong side of zero included); otherwise it \
is **undecided at this size**: the rollouts or episodes are too few to tell, which is neither a \
reproduction nor a failure. A claim that success is *kept* within a tolerance is reproduced when \
the interval of the change lies above −tolerance and not reproduced when it lies below. A claim \
the paper makes in words only is judged against the number its table entry states (0 for a plain \
ordering). A claim with several comparisons is reproduced when all are and not reproduced when \
any is.";

/// A claim's verdict under [`RULE`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum Verdict {
    /// The effect reaches half the paper's size and its interval excludes
    /// no effect.
    #[serde(rename = "reproduced")]
    Reproduced,
    /// The interval's bound in the paper's direction stays below half the
    /// paper's size.
    #[serde(rename = "not reproduced")]
    NotReproduced,
    /// Neither: the sample is too small to tell.
    #[default]
    #[serde(rename = "undecided")]
    Undecided,
}

impl Verdict {
    /// How the report and the summary say it.
    pub fn text(self) -> &'static str {
        match self {
            Self::Reproduced => "reproduced",
            Self::NotReproduced => "not reproduced",
            Self::Undecided => "undecided at this size",
        }
    }

    /// The verdict of a claim made of several comparisons: reproduced when
    /// all are, not reproduced when any is, undecided otherwise (and for
    /// none).
    pub fn all(verdicts: impl IntoIterator<Item = Verdict>) -> Verdict {
        let mut any = false;
        let mut all_reproduced = true;
        for v in verdicts {
            any = true;
            match v {
                Self::NotReproduced => return Self::NotReproduced,
                Self::Undecided => all_reproduced = false,
                Self::Reproduced => {}
            }
        }
        if any && all_reproduced {
            Self::Reproduced
        } else {
            Self::Undecided
        }
    }
}

impl fmt::Display for Verdict {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.text())
    }
}

/// A point estimate with its 95 % interval, in the units of the
/// comparison (non-finite bounds: no interval at this size).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Interval {
    /// The point estimate.
    pub estimate: f64,
    /// Lower bound.
    pub low: f64,
    /// Upper bound.
    pub high: f64,
}

impl Interval {
    /// No interval: the sample cannot bound the effect (an estimate of NaN
    /// when it has none either).
    pub fn unbounded(estimate: f64) -> Self {
        Self {
            estimate,
            low: f64::NEG_INFINITY,
            high: f64::INFINITY,
        }
    }

    /// Every number mapped by `f` (increasing: bounds stay in order).
    pub fn map(self, f: impl Fn(f64) -> f64) -> Self {
        Self {
            estimate: f(self.estimate),
            low: f(self.low),
            high: f(self.high),
        }
    }
}

/// `x` rounded to `decimals`, with −0 made 0 (so `{:+.0}` of −0.3 prints
/// `+0`, not `-0`).
fn round_to(x: f64, decimals: i32) -> f64 {
    let k = 10f64.powi(decimals);
    (x * k).round() / k + 0.0
}

/// The three-way rule on an effect measured in the paper's direction
/// (positive: the paper's sign) with `needed` half the paper's size on
/// the same scale (0 for a plain ordering): reproduced when the estimate
/// reaches `needed` and the interval lies above zero, not reproduced when
/// the interval's upper bound stays below `needed`, undecided otherwise
/// (a NaN estimate or bound included).
pub fn decide(effect: Interval, needed: f64) -> Verdict {
    if effect.estimate >= needed && effect.low > 0.0 {
        Verdict::Reproduced
    } else if effect.high < needed {
        Verdict::NotReproduced
    } else {
        Verdict::Undecided
    }
}

/// The Wilson score 95 % interval of `successes` in `trials`: `(low,
/// high)`, `(0, 1)` for no trials.
pub fn wilson(successes: usize, trials: usize) -> (f64, f64) {
    if trials == 0 {
        return (0.0, 1.0);
    }
    let n = trials as f64;
    let p = successes as f64 / n;
    let z2 = Z_95 * Z_95;
    let centre = (p + z2 / (2.0 * n)) / (1.0 + z2 / n);
    let half = Z_95 / (1.0 + z2 / n) * (p * (1.0 - p) / n + z2 / (4.0 * n * n)).sqrt();
    ((centre - half).max(0.0), (centre + half).min(1.0))
}

/// The difference of two proportions, `a` − `b` (each `(successes,
/// trials)`), with Newcombe's hybrid score interval (his method 10: the
/// two Wilson intervals combined in quadrature), as fractions in [−1, 1].
/// A side with no trials has proportion 0 and the Wilson interval (0, 1).
pub fn newcombe(a: (usize, usize), b: (usize, usize)) -> Interval {
    let p = |(s, n): (usize, usize)| if n == 0 { 0.0 } else { s as f64 / n as f64 };
    let (pa, pb) = (p(a), p(b));
    let (la, ua) = wilson(a.0, a.1);
    let (lb, ub) = wilson(b.0, b.1);
    let d = pa - pb;
    Interval {
        estimate: d,
        low: d - ((pa - la).powi(2) + (ub - pb).powi(2)).sqrt(),
        high: d + ((ua - pa).powi(2) + (pb - lb).powi(2)).sqrt(),
    }
}

/// Mean and sample variance (n − 1) of `x`.
fn mean_var(x: &[f64]) -> (f64, f64) {
    let n = x.len() as f64;
    let m = x.iter().sum::<f64>() / n;
    let v = x.iter().map(|v| (v - m).powi(2)).sum::<f64>() / (n - 1.0);
    (m, v)
}

/// `ln(mean(a) / mean(b))` with its 95 % interval from the delta method
/// (`var ln m ≈ s² / (n m²)`, the two samples taken as independent).
/// Unbounded when a side has fewer than two samples, and with a NaN
/// estimate when a mean is not positive (or a sample is empty).
pub fn log_ratio_of_means(a: &[f64], b: &[f64]) -> Interval {
    let finite = |x: &[f64]| x.iter().all(|v| v.is_finite());
    if a.is_empty() || b.is_empty() || !finite(a) || !finite(b) {
        return Interval::unbounded(f64::NAN);
    }
    let (ma, va) = mean_var(a);
    let (mb, vb) = mean_var(b);
    if ma <= 0.0 || mb <= 0.0 {
        return Interval::unbounded(f64::NAN);
    }
    let estimate = (ma / mb).ln();
    if a.len() < 2 || b.len() < 2 {
        return Interval::unbounded(estimate);
    }
    let se = (va / (a.len() as f64 * ma * ma) + vb / (b.len() as f64 * mb * mb)).sqrt();
    Interval {
        estimate,
        low: estimate - Z_95 * se,
        high: estimate + Z_95 * se,
    }
}

/// The mean of `x` with its normal 95 % interval (`± z s / √n`); the
/// non-finite values are left out; unbounded below two values (NaN
/// estimate for none).
pub fn mean_interval(x: &[f64]) -> Interval {
    let x: Vec<f64> = x.iter().copied().filter(|v| v.is_finite()).collect();
    if x.is_empty() {
        return Interval::unbounded(f64::NAN);
    }
    let (m, v) = mean_var(&x);
    if x.len() < 2 {
        return Interval::unbounded(m);
    }
    let half = Z_95 * (v / x.len() as f64).sqrt();
    Interval {
        estimate: m,
        low: m - half,
        high: m + half,
    }
}

/// What a comparison's numbers measure.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Scale {
    /// A difference of success rates, percentage points.
    #[serde(rename = "pp")]
    Pp,
    /// A ratio of two means (errors or times), ×.
    #[serde(rename = "ratio")]
    Ratio,
    /// A mean difference, mm.
    #[serde(rename = "mm")]
    Mm,
}

/// Reads a number written as `null` (non-finite) back as NaN.
fn nan_if_null<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

/// One comparison of a claim, judged by [`decide`]: the effect in the
/// paper's direction with its 95 % interval and the size it had to reach,
/// on its [`Scale`] (ratios as ratios, not logarithms). Non-finite numbers
/// (no interval at this size) are written as `null`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Comparison {
    /// What is compared, by condition id (`space − command`,
    /// `circle / random`).
    pub what: String,
    /// The scale of the numbers.
    pub scale: Scale,
    /// The simulated effect.
    #[serde(deserialize_with = "nan_if_null")]
    pub estimate: f64,
    /// Lower bound of its 95 % interval.
    #[serde(deserialize_with = "nan_if_null")]
    pub low: f64,
    /// Upper bound of its 95 % interval.
    #[serde(deserialize_with = "nan_if_null")]
    pub high: f64,
    /// What the rule asks of it: half the paper's size (the square root
    /// of the paper's ratio; the tolerance's negative for a kept success).
    #[serde(deserialize_with = "nan_if_null")]
    pub needed: f64,
    /// Its verdict.
    pub verdict: Verdict,
}

impl Comparison {
    /// A difference of success proportions `a` − `b` (each `(successes,
    /// trials)`) in the paper's direction, needing `needed_pp`.
    pub fn gap(what: String, a: (usize, usize), b: (usize, usize), needed_pp: f64) -> Self {
        let d = newcombe(a, b).map(|v| 100.0 * v);
        Self::judged(what, Scale::Pp, d, needed_pp, decide(d, needed_pp))
    }

    /// A success kept: the change `to` − `from` may not fall below
    /// −`tolerance_pp` (the gap rule on the change shifted by the
    /// tolerance, needing 0).
    pub fn kept(what: String, to: (usize, usize), from: (usize, usize), tolerance_pp: f64) -> Self {
        let d = newcombe(to, from).map(|v| 100.0 * v);
        let verdict = decide(d.map(|v| v + tolerance_pp), 0.0);
        Self::judged(what, Scale::Pp, d, -tolerance_pp, verdict)
    }

    /// The ratio of the means of `a` and `b` (`a` the larger in the
    /// paper), needing half of `paper_ratio` on the log scale.
    pub fn ratio(what: String, a: &[f64], b: &[f64], paper_ratio: f64) -> Self {
        let needed_ln = 0.5 * paper_ratio.ln();
        let l = log_ratio_of_means(a, b);
        let verdict = decide(l, needed_ln);
        Self::judged(
            what,
            Scale::Ratio,
            l.map(f64::exp),
            needed_ln.exp(),
            verdict,
        )
    }

    /// The mean of the differences `x` (mm), needing `needed_mm`.
    pub fn mean_mm(what: String, x: &[f64], needed_mm: f64) -> Self {
        let m = mean_interval(x);
        Self::judged(what, Scale::Mm, m, needed_mm, decide(m, needed_mm))
    }

    fn judged(what: String, scale: Scale, i: Interval, needed: f64, verdict: Verdict) -> Self {
        Self {
            what,
            scale,
            estimate: i.estimate,
            low: i.low,
            high: i.high,
            needed,
            verdict,
        }
    }

    /// Why this comparison did not reproduce, in words: for `not
    /// reproduced`, that its interval stays below what the rule asks; for
    /// `undecided`, which of the rule's two bounds the interval straddles
    /// (no effect, or the half-size asked). `None` when it reproduced.
    pub fn shortfall(&self) -> Option<String> {
        let show = self.show();
        let (stated, _) = show.split_once(", needs").unwrap_or((&show, ""));
        let (none, needed) = match self.scale {
            Scale::Pp => ("0 pp".to_string(), format!("{:+.0} pp", self.needed)),
            Scale::Ratio => ("1×".to_string(), format!("{:.2}×", self.needed)),
            Scale::Mm => ("0 mm".to_string(), format!("{:+.2} mm", self.needed)),
        };
        let bounded = self.low.is_finite() && self.high.is_finite();
        Some(match self.verdict {
            Verdict::Reproduced => return None,
            Verdict::NotReproduced => {
                format!("{stated}: the whole interval is below the {needed} the rule asks")
            }
            Verdict::Undecided if !bounded => {
                format!("{stated}: too few samples for an interval")
            }
            Verdict::Undecided if self.estimate >= self.needed => format!(
                "{stated}: the estimate reaches the {needed} asked but the interval also holds {none}, \
                 so this sample size cannot decide"
            ),
            Verdict::Undecided => format!(
                "{stated}: the estimate is short of the {needed} asked but the interval reaches it, \
                 so this sample size cannot decide"
            ),
        })
    }

    /// `space − command: +50 pp [+21, +70], needs ≥ +46`.
    pub fn show(&self) -> String {
        let bounded = self.low.is_finite() && self.high.is_finite();
        let (low, high) = (self.low, self.high);
        let (num, interval, needed) = match self.scale {
            Scale::Pp => (
                format!("{:+.0} pp", self.estimate),
                format!("[{:+.0}, {:+.0}]", round_to(low, 0), round_to(high, 0)),
                format!("{:+.0} pp", self.needed),
            ),
            Scale::Ratio => (
                format!("{:.2}×", self.estimate),
                format!("[{:.2}, {:.2}]", low, high),
                format!("{:.2}×", self.needed),
            ),
            Scale::Mm => (
                format!("{:+.2} mm", self.estimate),
                format!("[{:+.2}, {:+.2}]", round_to(low, 2), round_to(high, 2)),
                format!("{:+.2} mm", self.needed),
            ),
        };
        let interval = if bounded {
            interval
        } else {
            "[no interval at this size]".into()
        };
        format!("{}: {num} {interval}, needs ≥ {needed}", self.what)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const EPS: f64 = 1e-4;

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < EPS
    }

    #[test]
    fn wilson_matches_hand_computed_values_and_the_rows_intervals() {
        // 0 of 10: centre = (0 + 1.9208/10) / 1.38416 = 0.138770,
        // half = 1.96 / 1.38416 × √(0.0096040) = 0.138770.
        let (l, h) = wilson(0, 10);
        assert!(close(l, 0.0) && close(h, 0.277540), "{l} {h}");
        let (l, h) = wilson(10, 10);
        assert!(close(l, 0.722460) && close(h, 1.0), "{l} {h}");
        assert_eq!(wilson(0, 0), (0.0, 1.0));
        for (s, n) in [(0, 5), (3, 7), (12, 20), (20, 20), (45, 50)] {
            let r = space_sim::tasks::rollout::SuccessRate::new(s, n);
            let (l, h) = wilson(s, n);
            assert!(close(l, r.ci_low) && close(h, r.ci_high), "{s}/{n}");
        }
    }

    #[test]
    fn newcombe_matches_his_published_examples() {
        // Newcombe (1998), Statistics in Medicine 17:873, table II, method 10.
        let cases = [
            ((56, 70), (48, 80), 0.2, 0.0524, 0.3339),
            ((9, 10), (3, 10), 0.6, 0.1705, 0.8090),
            ((5, 56), (0, 29), 0.0893, -0.0381, 0.1926),
        ];
        for (a, b, d, l, h) in cases {
            let i = newcombe(a, b);
            assert!((i.estimate - d).abs() < 1e-3, "{a:?} {b:?}: {i:?}");
            assert!((i.low - l).abs() < 1e-3, "{a:?} {b:?}: {i:?}");
            assert!((i.high - h).abs() < 1e-3, "{a:?} {b:?}: {i:?}");
        }
        // 0 of 10 both: ± the Wilson upper bound, 0.277540.
        let i = newcombe((0, 10), (0, 10));
        assert!(close(i.low, -0.277540) && close(i.high, 0.277540), "{i:?}");
        // 20 of 20 vs 0 of 20: 1 − √(2 × (1 − 0.838875)²) = 0.772128.
        let i = newcombe((20, 20), (0, 20));
        assert!(close(i.low, 0.772128) && close(i.high, 1.0), "{i:?}");
    }

    #[test]
    fn the_log_ratio_and_the_mean_follow_the_delta_method_and_the_normal_interval() {
        // Means 20 and 10, sample variances 200 and 50, n = 2 each:
        // se = √(200 / (2 × 400) + 50 / (2 × 100)) = √0.5, × 1.96 = 1.385929.
        let i = log_ratio_of_means(&[10.0, 30.0], &[5.0, 15.0]);
        assert!(close(i.estimate, 2f64.ln()), "{i:?}");
        assert!(close(i.low, 2f64.ln() - 1.385929), "{i:?}");
        assert!(close(i.high, 2f64.ln() + 1.385929), "{i:?}");
        let one = log_ratio_of_means(&[10.0], &[5.0, 15.0]);
        assert!(close(one.estimate, 0.0) && one.low.is_infinite() && one.high.is_infinite());
        assert!(log_ratio_of_means(&[], &[1.0]).estimate.is_nan());
        assert!(log_ratio_of_means(&[0.0, 0.0], &[1.0, 2.0])
            .estimate
            .is_nan());
        // Mean 2, s² = 1, n = 3: ± 1.96 / √3 = 1.131607.
        let m = mean_interval(&[1.0, 2.0, 3.0, f64::NAN]);
        assert!(
            close(m.estimate, 2.0) && close(m.low, 2.0 - 1.131607),
            "{m:?}"
        );
        assert!(mean_interval(&[]).estimate.is_nan());
        assert!(mean_interval(&[4.0]).high.is_infinite());
    }

    #[test]
    fn every_verdict_is_reachable_and_the_arms_do_not_overlap() {
        let i = |estimate, low, high| Interval {
            estimate,
            low,
            high,
        };
        assert_eq!(decide(i(50.0, 20.0, 70.0), 40.0), Verdict::Reproduced);
        assert_eq!(decide(i(50.0, -5.0, 80.0), 40.0), Verdict::Undecided);
        assert_eq!(decide(i(30.0, 10.0, 60.0), 40.0), Verdict::Undecided);
        assert_eq!(decide(i(10.0, 2.0, 30.0), 40.0), Verdict::NotReproduced);
        assert_eq!(decide(i(-30.0, -50.0, -10.0), 0.0), Verdict::NotReproduced);
        assert_eq!(
            decide(i(f64::NAN, f64::NAN, f64::NAN), 0.0),
            Verdict::Undecided
        );
        assert_eq!(decide(Interval::unbounded(9.0), 1.0), Verdict::Undecided);

        // On pooled counts: 20/20 vs 0/20 against a 92 pp paper gap …
        let gap = |a, b, paper: f64| Comparison::gap("a − b".into(), a, b, paper / 2.0).verdict;
        assert_eq!(gap((20, 20), (0, 20), 92.0), Verdict::Reproduced);
        // … 1 of 1 vs 0 of 1 cannot tell …
        assert_eq!(gap((1, 1), (0, 1), 92.0), Verdict::Undecided);
        // … and 10/20 vs 10/20 rules half of 92 out.
        assert_eq!(gap((10, 20), (10, 20), 92.0), Verdict::NotReproduced);
        // The wrong sign is not a reproduction, even of a plain ordering.
        assert_eq!(gap((0, 20), (20, 20), 0.0), Verdict::NotReproduced);

        let kept = |to, from| Comparison::kept("to − from".into(), to, from, 15.0).verdict;
        // 20 of 20 twice cannot show a loss under 15 pp (the Wilson bound
        // of 20/20 is 83.9 %); 50 of 50 twice can (92.9 %).
        assert_eq!(kept((20, 20), (20, 20)), Verdict::Undecided);
        assert_eq!(kept((50, 50), (50, 50)), Verdict::Reproduced);
        assert_eq!(kept((8, 10), (10, 10)), Verdict::Undecided);
        assert_eq!(kept((4, 20), (20, 20)), Verdict::NotReproduced);

        let a = [140.0, 150.0, 160.0, 145.0, 155.0];
        let b = [18.0, 20.0, 22.0, 19.0, 21.0];
        let ratio = |a: &[f64], b: &[f64]| Comparison::ratio("a / b".into(), a, b, 7.0).verdict;
        assert_eq!(ratio(&a, &b), Verdict::Reproduced);
        assert_eq!(ratio(&b, &a), Verdict::NotReproduced);
        assert_eq!(ratio(&a[..1], &b), Verdict::Undecided);

        let rise = |x: &[f64]| Comparison::mean_mm("rise".into(), x, 0.0).verdict;
        assert_eq!(rise(&[9.0, 10.0, 11.0]), Verdict::Reproduced);
        assert_eq!(rise(&[-9.0, -10.0, -11.0]), Verdict::NotReproduced);
        assert_eq!(rise(&[-5.0, 10.0]), Verdict::Undecided);
    }

    #[test]
    fn several_comparisons_need_all_to_reproduce_and_one_to_fail() {
        use Verdict::*;
        assert_eq!(Verdict::all([Reproduced, Reproduced]), Reproduced);
        assert_eq!(Verdict::all([Reproduced, Undecided]), Undecided);
        assert_eq!(Verdict::all([Undecided, NotReproduced]), NotReproduced);
        assert_eq!(Verdict::all([]), Undecided);
        assert_eq!(Undecided.to_string(), "undecided at this size");
    }

    #[test]
    fn a_shortfall_says_which_bound_the_interval_misses() {
        assert_eq!(round_to(-0.3, 0).to_string(), "0");
        assert_eq!(format!("{:+.0}", round_to(-0.3, 0)), "+0");
        let ok = Comparison::gap("a − b".into(), (20, 20), (0, 20), 46.0);
        assert_eq!(ok.shortfall(), None);
        let short = Comparison::gap("a − b".into(), (10, 20), (10, 20), 46.0);
        assert_eq!(short.verdict, Verdict::NotReproduced);
        assert_eq!(
            short.shortfall().unwrap(),
            "a − b: +0 pp [-28, +28]: the whole interval is below the +46 pp the rule asks"
        );
        // 14 vs 6 of 20: +40 pp, short of the 46 asked, interval reaching it
        let open = Comparison::gap("a − b".into(), (14, 20), (6, 20), 46.0);
        assert_eq!(open.verdict, Verdict::Undecided);
        assert!(open
            .shortfall()
            .unwrap()
            .contains("short of the +46 pp asked"));
        // 3 vs 1 of 5 against 20 pp: +40 pp, but the interval holds 0
        let wide = Comparison::gap("a − b".into(), (3, 5), (1, 5), 20.0);
        assert_eq!(wide.verdict, Verdict::Undecided, "{wide:?}");
        assert!(wide.shortfall().unwrap().contains("also holds 0 pp"));
    }

    #[test]
    fn comparisons_print_their_interval_and_read_back_from_json() {
        let c = Comparison::gap("space − command".into(), (20, 20), (0, 20), 46.0);
        assert_eq!(
            c.show(),
            "space − command: +100 pp [+77, +100], needs ≥ +46 pp"
        );
        let back: Comparison = serde_json::from_str(&serde_json::to_string(&c).unwrap()).unwrap();
        assert_eq!(back, c);
        let none = Comparison::ratio("a / b".into(), &[1.0], &[], 7.0);
        assert!(
            none.show().contains("no interval at this size"),
            "{}",
            none.show()
        );
        let json = serde_json::to_string(&none).unwrap();
        assert!(json.contains("\"estimate\":null"), "{json}");
        let back: Comparison = serde_json::from_str(&json).unwrap();
        assert!(back.estimate.is_nan() && back.verdict == Verdict::Undecided);
    }

    mod props {
        use super::super::*;
        use proptest::prelude::*;

        proptest! {
            #[test]
            fn the_interval_holds_the_estimate_within_minus_one_to_one(
                na in 0usize..60, nb in 0usize..60, fa in 0.0f64..=1.0, fb in 0.0f64..=1.0,
            ) {
                let a = ((fa * na as f64).round() as usize, na);
                let b = ((fb * nb as f64).round() as usize, nb);
                let i = newcombe(a, b);
                prop_assert!(i.low <= i.estimate + 1e-12 && i.estimate <= i.high + 1e-12, "{i:?}");
                prop_assert!(i.low >= -1.0 - 1e-12 && i.high <= 1.0 + 1e-12, "{i:?}");
            }
        }
    }
}
