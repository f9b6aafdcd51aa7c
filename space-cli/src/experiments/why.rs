//! One measured sentence on why a claim did not reproduce
//! ([`crate::results::Claim::why`]): which of its comparisons fell short and
//! how (below what the rule asks, or an interval too wide to decide), then
//! what was measured on each condition it reads and on the conditions that
//! explain it ([`super::ClaimSpec::explained_by`], e.g. a cross-robot
//! claim's in-domain controls): the success rate beside the paper's, how the
//! failed rollouts ended, what the adapter's calibration found the arm to
//! achieve per command, the Δp policy's tracking error and the gains a
//! gain search chose. Everything in it is read from the measurements; no
//! text is written per claim.

use super::spec::{expand, fill, ClaimSpec, ExperimentSpec, How};
use super::verdict::Verdict;
use super::Measured;
use crate::engine::EvalOutcome;
use crate::results::{mean, Claim, FailurePhases, Row};
use anyhow::Result;
use space_sim::tasks::TaskKind;

/// The sentence for `claim` (rendered from `spec` on `task`, `None` for a
/// claim pooled over the tasks), with `rows` the experiment's table; `None`
/// when it reproduced.
pub(crate) fn why(
    experiment: &ExperimentSpec,
    spec: &ClaimSpec,
    task: Option<TaskKind>,
    claim: &Claim,
    rows: &[Row],
    m: &Measured,
) -> Result<Option<String>> {
    if claim.verdict == Verdict::Reproduced {
        return Ok(None);
    }
    let mut parts: Vec<String> = claim
        .intervals
        .iter()
        .filter_map(|c| c.shortfall())
        .collect();
    let mut seen = Vec::new();
    for id in spec
        .conditions()
        .into_iter()
        .chain(spec.explained_by.iter().copied())
    {
        let Some(c) = experiment.condition(id) else {
            continue;
        };
        // a condition pooled over the tasks is shown task by task
        let tasks: Vec<Option<TaskKind>> = if id.contains("{t}") && task.is_none() {
            m.tasks.iter().map(|&t| Some(t)).collect()
        } else {
            vec![task]
        };
        for t in tasks {
            let key = expand(id, t);
            if seen.contains(&key) {
                continue;
            }
            seen.push(key.clone());
            let label = fill(c.label, &|n| m.var(n, t))?;
            let Some(row) = rows.iter().find(|r| r.condition == label) else {
                continue;
            };
            let paper = if row.paper.is_empty() {
                String::new()
            } else {
                format!(" (paper {})", row.paper)
            };
            let mut text = format!("{label} {}{paper}", row.sim);
            if let (How::Rollouts { .. }, Some(evals)) = (c.how, m.evals.get(&key)) {
                text.push_str(&rollout_facts(&label, evals));
            }
            parts.push(text);
        }
    }
    Ok(Some(format!("{}.", parts.join("; "))))
}

/// What the rollouts of one condition show beyond their success rate: how
/// the failures ended, α from the adapter's calibration, the tracking error
/// and the chosen gains (each only where measured).
fn rollout_facts(label: &str, evals: &[EvalOutcome]) -> String {
    let mut facts = Vec::new();
    let f = FailurePhases::of(label, evals);
    if f.failures > 0 {
        let mut how = Vec::new();
        for (n, what) in [
            (
                f.timed_out_never_closed,
                "timed out with the gripper never closed",
            ),
            (f.timed_out_after_closing, "timed out after closing it"),
            (f.faults, "stopped by a fault"),
            (f.timed_out_unknown, "timed out (gripper unrecorded)"),
        ] {
            if n > 0 {
                how.push(format!("{n} {what}"));
            }
        }
        let failures = if f.failures == 1 {
            "failure"
        } else {
            "failures"
        };
        facts.push(format!(
            "of its {} {failures} {}",
            f.failures,
            how.join(", ")
        ));
    }
    // W0 maps a wanted Δp to the command that achieves it, so the arm
    // achieves 1 / W0_ii of a command along axis i
    let alphas: Vec<f64> = evals
        .iter()
        .filter_map(|e| e.calibration.as_ref())
        .flat_map(|c| c.w0_diag[..3].iter().map(|w| 1.0 / w))
        .filter(|a| a.is_finite())
        .collect();
    if !alphas.is_empty() {
        facts.push(format!(
            "the calibration found the arm achieving {:.2} of each commanded translation \
             (1 / diag W0, mean)",
            mean(alphas.iter().copied())
        ));
    }
    let mut gains: Vec<String> = Vec::new();
    for (kp, kd) in evals
        .iter()
        .filter_map(|e| e.calibration.as_ref()?.chosen_gains)
    {
        let g = format!("Kp × {kp}, Kd × {kd}");
        if !gains.contains(&g) {
            gains.push(g);
        }
    }
    if !gains.is_empty() {
        facts.push(format!("the gain search chose {}", gains.join(" / ")));
    }
    let tracking: Vec<f64> = evals
        .iter()
        .flat_map(|e| &e.outcomes)
        .filter_map(|o| o.tracking_error_mm)
        .collect();
    if !tracking.is_empty() {
        facts.push(format!(
            "Δp tracked to {:.2} mm per tick",
            mean(tracking.iter().copied())
        ));
    }
    if facts.is_empty() {
        String::new()
    } else {
        format!(" ({})", facts.join("; "))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::CalibSummary;
    use crate::experiments::spec::{render_claim, Measurement};
    use crate::experiments::{by_id, ForTask};
    use crate::results::Pooled;
    use anyhow::Context;
    use space_sim::tasks::rollout::{RolloutEnd, RolloutOutcome};

    /// `n` rollouts of which `ok` succeed, then `never` time out before
    /// closing the gripper and the rest after closing it; a calibration
    /// with diag W0 = `w` if given.
    fn eval(n: usize, ok: usize, never: usize, w: Option<f64>) -> EvalOutcome {
        let outcomes = (0..n)
            .map(|i| RolloutOutcome {
                layout: Some(i),
                seed: i as u64,
                success: i < ok,
                completion_time_s: (i < ok).then_some(5.0),
                ticks: 10,
                end: if i < ok {
                    RolloutEnd::Success
                } else {
                    RolloutEnd::TimeLimit
                },
                tracking_error_mm: w.map(|_| 1.25),
                gripper_trace: vec![],
                bias_trace: vec![],
                path_trace: vec![],
                faults: vec![],
                stale_ticks: 0,
                gripper_closed: Some(i < ok || i >= ok + never),
                scene_trace: None,
            })
            .collect();
        EvalOutcome {
            setting: crate::experiments::tests::fr3_setting(),
            calibration: w.map(|w| CalibSummary {
                w0_diag: [w; 6],
                b0: [0.0; 6],
                gain_search: vec![],
                chosen_gains: None,
            }),
            indices: (0..n).collect(),
            outcomes,
        }
    }

    /// The zero-shot claim on made-up rollouts: SPACE 4 of 20 on the FR3
    /// (10 failures before the grasp, 6 after it, the arm achieving half of
    /// each command), commands 0 of 20, SPACE on the UR5 7 of 20.
    fn zero_shot(space_ok: usize) -> Claim {
        let e = by_id("zero-shot").unwrap();
        let mut m = Measured::new(String::new());
        let mut rows = Vec::new();
        for (id, label, ev) in [
            ("space", "SPACE", eval(20, space_ok, 10, Some(2.0))),
            ("command", "commands", eval(20, 0, 20, None)),
            (
                "ur5_space",
                "in-domain control: SPACE on the UR5",
                eval(20, 7, 13, Some(1.0)),
            ),
            (
                "ur5_command",
                "in-domain control: commands on the UR5",
                eval(20, 20, 0, None),
            ),
        ] {
            let evals = vec![ev];
            let p = Pooled::of(&evals);
            rows.push(Row {
                condition: label.into(),
                paper: e.condition(id).unwrap().paper.to_string(),
                sim: format!("{:.0} %", p.pct()),
            });
            m.values.insert(id.into(), Measurement::rate(p));
            m.evals.insert(id.into(), evals);
        }
        let figure = |id: &str| e.condition(id).map(|c| c.paper).context("no condition");
        let reading = ForTask { m: &m, task: None };
        let mut c = render_claim(&e.claims[0], None, &reading, &figure).unwrap();
        c.why = why(e, &e.claims[0], None, &c, &rows, &m).unwrap();
        c
    }

    #[test]
    fn a_failed_claim_says_how_it_fell_short_and_what_its_conditions_measured() {
        let c = zero_shot(4);
        assert_eq!(c.verdict, Verdict::NotReproduced);
        let why = c.why.unwrap();
        for part in [
            "space − command: +20 pp",
            "the whole interval is below the +46 pp the rule asks",
            "SPACE 20 % (paper 92 %) (of its 16 failures 10 timed out with the gripper never \
             closed, 6 timed out after closing it; the calibration found the arm achieving 0.50 \
             of each commanded translation (1 / diag W0, mean); Δp tracked to 1.25 mm per tick)",
            "commands 0 % (paper 0 %) (of its 20 failures 20 timed out with the gripper never closed)",
            "; in-domain control: SPACE on the UR5 35 % (of its 13 failures",
            "achieving 1.00 of each",
            "; in-domain control: commands on the UR5 100 %.",
        ] {
            assert!(why.contains(part), "`{part}` not in: {why}");
        }
    }

    #[test]
    fn a_reproduced_claim_has_no_why() {
        let c = zero_shot(19);
        assert_eq!(c.verdict, Verdict::Reproduced);
        assert_eq!(c.why, None);
    }
}
