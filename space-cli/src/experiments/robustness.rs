//! The unit-1 policies under changed conditions: a faster control rate
//! (`rate`), a heavier object (`payload`, with the adapter's bias trace
//! around the grasp) and scaled controller gains (`kp`).

use super::{ExperimentSpec, Measured, Runner};
use crate::results::mean;
use anyhow::{Context, Result};
use space_sim::tasks::TaskKind;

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
    let space = spec
        .condition("space")
        .context("the table has no SPACE payload condition")?;
    let hz = r
        .setting(space, TaskKind::PnpBox)?
        .arm
        .config
        .control_rate_hz;
    let (rises, trace) = bias_around_grasp(m.evals.get("space").map_or(&[][..], |e| e), hz);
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

/// Ticks in `s` seconds at `hz`, rounded (at least 1).
fn ticks(s: f64, hz: f64) -> usize {
    ((s * hz).round() as usize).max(1)
}

/// The adapter's b_z around the grasp (the first tick with a gripper
/// target above 0.5) over the traced rollouts, run at `hz` (the deployed
/// control rate: one trace entry per tick): each rollout's rise, mm (its
/// mean 1–3 s after the grasp − its mean in the 0.5 s before; rollouts
/// without both windows left out), and the mean trace from 2 s before to
/// 4 s after, `(s from the grasp, mm)`.
fn bias_around_grasp(evals: &[crate::engine::EvalOutcome], hz: f64) -> (Vec<f64>, Vec<(f64, f64)>) {
    let (before, after) = (ticks(2.0, hz), ticks(4.0, hz));
    let (pre_ticks, post_from, post_to) = (ticks(0.5, hz), ticks(1.0, hz), ticks(3.0, hz));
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
        let pre = bz(g.saturating_sub(pre_ticks)..g);
        let post = bz(g + post_from..(g + post_to).min(o.bias_trace.len()));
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
        let (rises, trace) = super::bias_around_grasp(&[], 15.0);
        assert!(rises.is_empty());
        assert!(trace.is_empty());
    }

    #[test]
    fn the_bias_windows_follow_the_control_rate() {
        // 15 Hz: 0.5 s before is 8 ticks (7.5 rounded), 1–3 s after is
        // ticks 15..45; 30 Hz: 15 ticks and 30..90.
        let setting = crate::experiments::tests::fr3_setting();
        let outcome = |hz: f64| {
            let mut s = setting.clone();
            s.arm.config.control_rate_hz = hz;
            let n = (10.0 * hz) as usize;
            let grasp = (3.0 * hz) as usize;
            // b_z = 1 mm before the grasp, 3 mm from 1 s after it.
            let o = space_sim::tasks::rollout::RolloutOutcome {
                layout: Some(0),
                seed: 0,
                success: true,
                completion_time_s: Some(10.0),
                ticks: n as u64,
                end: space_sim::tasks::rollout::RolloutEnd::Success,
                tracking_error_mm: None,
                gripper_trace: (0..n).map(|k| if k >= grasp { 1.0 } else { 0.0 }).collect(),
                bias_trace: (0..n)
                    .map(|k| {
                        let bz = if k >= grasp + hz as usize { 3e-3 } else { 1e-3 };
                        [0.0, 0.0, bz, 0.0, 0.0, 0.0]
                    })
                    .collect(),
                path_trace: vec![],
                faults: vec![],
                stale_ticks: 0,
                gripper_closed: Some(true),
                scene_trace: None,
            };
            crate::engine::EvalOutcome {
                setting: s,
                calibration: None,
                indices: vec![0],
                outcomes: vec![o],
            }
        };
        for hz in [15.0, 30.0] {
            let (rises, trace) = super::bias_around_grasp(&[outcome(hz)], hz);
            assert_eq!(rises.len(), 1);
            assert!(
                (rises[0] - 2.0).abs() < 1e-9,
                "{hz} Hz: rise {} mm",
                rises[0]
            );
            // The trace spans −2 s to 4 s in ticks of 1 / hz.
            let (first, last) = (trace[0].0, trace[trace.len() - 1].0);
            assert!((first + 2.0).abs() < 1e-9, "{hz} Hz: {first}");
            assert!((last - (4.0 - 1.0 / hz)).abs() < 1e-9, "{hz} Hz: {last}");
            assert_eq!(trace.len(), (6.0 * hz) as usize);
        }
    }
}
