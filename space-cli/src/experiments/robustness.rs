//! The unit-1 policies under changed conditions: a faster control rate
//! (`rate`), a heavier object (`payload`, with the adapter's bias trace
//! around the grasp) and scaled controller gains (`kp`).

use super::{ExperimentSpec, Measured, Runner};
use crate::results::mean;
use anyhow::Result;

pub(super) fn rate(r: &Runner, spec: &ExperimentSpec) -> Result<Measured> {
    r.on_unit_policies(
        spec,
        "Unit-1 policies (trained at 15 Hz) run at 30 Hz; the adapter recalibrated at 30 Hz."
            .into(),
    )
}

pub(super) fn kp(r: &Runner, spec: &ExperimentSpec) -> Result<Measured> {
    r.on_unit_policies(
        spec,
        "Unit-1 policies with the controller's proportional gains scaled (damping held); the \
         adapter recalibrated at the deployed gains."
            .into(),
    )
}

pub(super) fn payload(r: &Runner, spec: &ExperimentSpec) -> Result<Measured> {
    let mut m = r.on_unit_policies(
        spec,
        "Unit-1 policies (trained with the 90 g box) on a 530 g box; the adapter calibrated with \
         an empty gripper, the online update does the rest. Bias trace: adapter b_z per tick, \
         averaged over the SPACE rollouts, aligned at the grasp (first tick with gripper target \
         > 0.5)."
            .into(),
    )?;
    let (rises, trace) = bias_around_grasp(m.evals.get("space").map_or(&[][..], |e| e));
    m.set_samples("bias_z_rise_mm", rises.clone());
    m.number("bias_z_rise_mm", mean(rises.iter().copied()));
    m.number("bias_z_rise_per_rollout_mm", &rises);
    m.number("bias_z_trace_s_mm", &trace);
    let plot = "plots/payload-bias.svg";
    crate::plot::lines(
        &r.out().join(plot),
        "Adapter bias b_z around the grasp (530 g box)",
        "time from grasp, s",
        "b_z, mm",
        &[("mean b_z over SPACE rollouts".into(), trace)],
    )?;
    m.plots.push(plot.into());
    Ok(m)
}

/// The adapter's b_z around the grasp (the first tick with a gripper
/// target above 0.5) over the traced rollouts at 15 Hz: each rollout's
/// rise, mm (its mean 1–3 s after the grasp − its mean in the 0.5 s
/// before; rollouts without both windows left out), and the mean trace
/// from 2 s before to 4 s after, `(s from the grasp, mm)`.
fn bias_around_grasp(evals: &[crate::engine::EvalOutcome]) -> (Vec<f64>, Vec<(f64, f64)>) {
    let hz = 15.0;
    let (before, after) = (hz as usize * 2, hz as usize * 4);
    let mut sum = vec![0.0; before + after];
    let mut cnt = vec![0usize; before + after];
    let mut rises = vec![];
    for o in evals.iter().flat_map(|e| &e.outcomes) {
        let Some(g) = o.gripper_trace.iter().position(|&g| g > 0.5) else {
            continue;
        };
        for (k, b) in o.bias_trace.iter().enumerate() {
            let off = k as i64 - g as i64 + before as i64;
            if (0..(before + after) as i64).contains(&off) {
                sum[off as usize] += b[2];
                cnt[off as usize] += 1;
            }
        }
        let bz = |r: std::ops::Range<usize>| {
            mean(o.bias_trace.get(r).unwrap_or(&[]).iter().map(|b| b[2]))
        };
        let pre = bz(g.saturating_sub(8)..g);
        let post = bz(g + 15..(g + 45).min(o.bias_trace.len()));
        if pre.is_finite() && post.is_finite() {
            rises.push(1e3 * (post - pre));
        }
    }
    let trace: Vec<(f64, f64)> = (0..before + after)
        .filter(|&k| cnt[k] > 0)
        .map(|k| {
            (
                (k as f64 - before as f64) / hz,
                1e3 * sum[k] / cnt[k] as f64,
            )
        })
        .collect();
    (rises, trace)
}

#[cfg(test)]
mod tests {
    #[test]
    fn no_traced_grasp_gives_no_trace_and_no_rise() {
        let (rises, trace) = super::bias_around_grasp(&[]);
        assert!(rises.is_empty());
        assert!(trace.is_empty());
    }
}
