//! The adapter taken apart: a Δp policy without it (`raw`), its offline
//! and online parts alone (`ablation`), and the alternatives to it, gain
//! tuning and delta accumulation (`alternatives`, with their tracking
//! errors on replayed teleop episodes).

use super::{ExperimentSpec, Measured, Runner};
use crate::engine::{self, EvalSetting};
use crate::results::mean;
use crate::teleop::{record_teleop_episodes, replay_on};
use anyhow::{Context, Result};
use rand::SeedableRng;
use space_core::calib::CalibParams;
use space_core::dataset::Episode;
use space_core::{ActionAdapter, AdapterParams, Arm, CartesianDelta, Pose, UpdateRule, Vec6};
use space_sim::robots::{ArmSpec, PlantKind};
use space_sim::tasks::TaskKind;
use space_sim::{AnyArm, HardwareUnit, RobotKind};

pub(super) fn raw(r: &Runner, spec: &ExperimentSpec) -> Result<Measured> {
    r.on_unit_policies(
        spec,
        "The unit-1 Δp policy (pnp-box), its predicted deltas sent as commands on FR3 unit 1."
            .into(),
    )
}

pub(super) fn ablation(r: &Runner, spec: &ExperimentSpec) -> Result<Measured> {
    let n = r.preset().ablation_rollouts;
    let lambda = space_core::adapter::DEFAULT_RLS_FORGETTING;
    let mut m = r.on_unit_policies(
        spec,
        format!(
            "Unit-1 Δp policy on FR3 unit 2, {n} rollouts each: offline + online (calibrated W0, \
         b0, LMS), offline only (no update), online only (W = I, b = 0, reset per rollout), \
         online continuous (online only, never reset across the {n} sequential rollouts). \
         Beyond the paper: offline + RLS (calibrated W0, b0, then recursive least squares \
         with forgetting factor λ = {lambda} from the calibration's information matrix, reset \
         per rollout)."
        ),
    )?;
    m.vars = vec![("lambda", lambda)];
    Ok(m)
}

pub(super) fn alternatives(r: &Runner, spec: &ExperimentSpec) -> Result<Measured> {
    let mut m = r.on_unit_policies(
        spec,
        "Unit-1 Δp policy on FR3 unit 2. Gain tuning: Kp × {2,4,6,8} × Kd × {1,2,3,4} searched \
         for the lowest error of the calibration motion's deltas sent raw, then the Δp policy run \
         raw on the best gains. Delta accumulation: chunk target p_t ⊕ Σ Δ over the executed 4. \
         Tracking error: teleop episodes from unit 1 replayed on unit 2 by each method."
            .into(),
    )?;
    let gain_tuned = spec
        .condition("gain_tuned")
        .context("the table has no gain-tuning condition")?;
    let track = tracking(r, &r.setting(gain_tuned, TaskKind::PnpBox)?)?;
    let avg = |v: &[f64]| mean(v.iter().copied());
    m.set_samples("adapter", track.adapter_mm.clone());
    m.set_samples("gain_tuned", track.tuned_mm.clone());
    m.set_samples("accumulate", track.accumulate_mm.clone());
    m.vars = vec![("kp", track.chosen.0), ("kd", track.chosen.1)];
    m.number(
        "tracking_mm_adapter_tuned_accumulate",
        (
            avg(&track.adapter_mm),
            avg(&track.tuned_mm),
            avg(&track.accumulate_mm),
        ),
    );
    m.number(
        "tracking_per_episode_mm_adapter_tuned_accumulate",
        (&track.adapter_mm, &track.tuned_mm, &track.accumulate_mm),
    );
    m.number("gain_tuning_choice", track.chosen);
    Ok(m)
}

/// The per-episode tracking errors (mm) of teleop episodes from unit 1
/// replayed on the gain-tuning setting's arm (unit 2) by each method, and
/// the gains gain tuning chose (cached).
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
struct Tracking {
    /// Δp through the adapter.
    adapter_mm: Vec<f64>,
    /// Δp sent raw on the tuned gains.
    tuned_mm: Vec<f64>,
    /// Delta accumulation.
    accumulate_mm: Vec<f64>,
    /// The gains gain tuning chose, (Kp, Kd) scales.
    chosen: (f64, f64),
}

fn tracking(r: &Runner, gain_tuned: &EvalSetting) -> Result<Tracking> {
    let name = "alternatives-tracking.json";
    let n = r.preset().replay_episodes;
    let cached = r
        .cache()
        .load::<(usize, u64, Tracking)>(name)
        .filter(|c| c.0 == n && c.1 == r.seed());
    if let Some(c) = cached {
        return Ok(c.2);
    }
    r.status("tracking error of the alternatives");
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(r.seed().wrapping_add(2));
    let eps = record_teleop_episodes(
        RobotKind::Fr3,
        &HardwareUnit::fr3_unit_1(),
        PlantKind::Rapier,
        n,
        5,
        r.seed(),
        &mut rng,
        &|| {},
    )?;
    let spec = gain_tuned.arm.clone();
    let (res, _, _) = replay_on(
        RobotKind::Fr3,
        &spec,
        &eps,
        &CalibParams::default(),
        &mut rng,
        &|| {},
    )?;
    let adapter_mm: Vec<f64> = res.iter().map(|r| r.deltas_adapter.mean_pos_mm).collect();
    let engine::Prepared {
        arm: tuned,
        calibration: summary,
        ..
    } = engine::prepare(gain_tuned)?;
    let chosen = summary.and_then(|s| s.chosen_gains).unwrap_or((1.0, 1.0));
    let tuned_mm = replay_raw(&tuned, &eps)?;
    let mut arm = AnyArm::new(RobotKind::Fr3, &spec)?;
    let mut errs = vec![];
    for ep in &eps {
        arm.reset_home()?;
        errs.push(replay_accumulate(&mut arm, ep, 4)?);
    }
    let t = Tracking {
        adapter_mm,
        tuned_mm,
        accumulate_mm: errs,
        chosen,
    };
    r.cache().store(name, &(n, r.seed(), &t))?;
    Ok(t)
}

/// The tracking error (mm) of each of `eps`' deltas sent raw (a frozen
/// identity adapter) on the FR3 `spec`.
fn replay_raw(spec: &ArmSpec, eps: &[Episode]) -> Result<Vec<f64>> {
    let mut arm = AnyArm::new(RobotKind::Fr3, spec)?;
    let mut errs = vec![];
    for ep in eps {
        arm.reset_home()?;
        let frozen = AdapterParams {
            update: UpdateRule::Frozen,
            ..Default::default()
        };
        let d = space_sim::replay::replay_deltas(
            &mut arm,
            ep,
            &mut ActionAdapter::identity(frozen.check()?),
        )?;
        errs.push(d.mean_pos_mm);
    }
    Ok(errs)
}

/// Replay `ep`'s deltas in chunks of `n` by delta accumulation on `arm`:
/// the mean tracking error, mm.
fn replay_accumulate<A: Arm>(arm: &mut A, ep: &Episode, n: usize) -> Result<f64> {
    let mut poses = vec![arm.tcp_to_base()];
    let mut anchor = arm.tcp_to_base();
    let mut acc = Vec6::zeros();
    for t in 0..ep.steps.len().saturating_sub(1) {
        if t % n == 0 {
            anchor = arm.tcp_to_base();
            acc = Vec6::zeros();
        }
        acc += ep.steps[t]
            .tcp_to_base
            .delta_to(&ep.steps[t + 1].tcp_to_base)
            .to_rotvec6();
        let target = anchor.apply_delta(&CartesianDelta::new(
            acc.fixed_rows::<3>(0).into(),
            acc.fixed_rows::<3>(3).into(),
        ));
        let u = arm.tcp_to_base().delta_to(&target).to_rotvec6();
        poses.push(arm.step(&u, ep.steps[t].gripper_target)?.tcp_to_base);
    }
    let rec: Vec<Pose> = ep.poses().copied().collect();
    Ok(space_sim::replay::tracking_error(&rec, &poses).mean_pos_mm)
}
