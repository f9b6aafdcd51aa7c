//! Data from one embodiment deployed on another: UR5 + FR3 co-training
//! (`cotrain`), UR5-only data (`zero-shot`), hand-held gripper data
//! (`hand`), another unit of the same robot (`unit`) and fleet data
//! (`many-units`).

use super::spec::Trained::{self, Command, Delta, Fr3Only, SourceOnly, SourceOnlyCommand};
use super::{command, cross_command, cross_delta, delta, ExperimentSpec, Measured, Runner};
use crate::cache::SourceSpec;
use anyhow::Result;
use space_sim::tasks::record::{Fleet, Source};
use space_sim::tasks::TaskKind;
use std::path::Path;

/// One policy to train: what it is, its cache name, its sources.
pub(super) type Plan = (Trained, String, Vec<SourceSpec>);

pub(super) fn cotrain(r: &Runner, spec: &ExperimentSpec) -> Result<Measured> {
    let p = r.preset();
    let mut m = Measured::new(format!(
        "Per task: {} FR3 + {} UR5 demos. SPACE: Δp from both, balanced 50/50, proprio \
         masked for both sources and at inference (the paper masks the UR5 only; with \
         object poses for observations that makes the zeros an embodiment flag), deployed \
         through the adapter on FR3 unit 1. Baselines: command co-training (same data and \
         masking), FR3-only Δp + adapter ({} demos, unmasked). In-domain controls: the \
         same policy types trained on the {} UR5 demos alone (masked as in co-training) and \
         run on the UR5 (Δp through an adapter calibrated there), so a transfer failure shows \
         apart from a learner failure.",
        p.cotrain_fr3, p.cotrain_ur5, p.cotrain_fr3, p.cotrain_ur5
    ));
    m.tasks = p.cotrain_tasks.clone();
    for (k, &task) in p.cotrain_tasks.iter().enumerate() {
        let t = task.name();
        let seed = |base: u64| base + k as u64 * 10_000;
        let fr3 = r.dataset(
            &format!("fr3-{t}"),
            r.record_config(task, Source::Fr3, p.cotrain_fr3, seed(1000)),
        )?;
        let ur5 = r.dataset(
            &format!("ur5-{t}"),
            r.record_config(task, Source::Ur5, p.cotrain_ur5, seed(2000)),
        )?;
        let models = r.train(&cotrain_plan(t, &fr3, &ur5))?;
        r.evaluate(spec, task, &models, &mut m)?;
    }
    let gap = m.average_pct("{t}_space")? - m.average_pct("{t}_command")?;
    m.set_value("average", gap);
    Ok(m)
}

/// The policies `cotrain` trains for task `t` from its FR3 and UR5 demos.
pub(super) fn cotrain_plan(t: &str, fr3: &Path, ur5: &Path) -> Vec<Plan> {
    vec![
        (
            Delta,
            format!("cotrain-{t}-delta"),
            vec![cross_delta(fr3), cross_delta(ur5)],
        ),
        (
            Command,
            format!("cotrain-{t}-command"),
            vec![cross_command(fr3), cross_command(ur5)],
        ),
        (
            Fr3Only,
            format!("fr3only-{t}-delta"),
            vec![delta(fr3, false)],
        ),
        (
            SourceOnly,
            format!("ur5only-{t}-delta"),
            vec![cross_delta(ur5)],
        ),
        (
            SourceOnlyCommand,
            format!("ur5only-{t}-command"),
            vec![cross_command(ur5)],
        ),
    ]
}

pub(super) fn zero_shot(r: &Runner, spec: &ExperimentSpec) -> Result<Measured> {
    let p = r.preset();
    let mut m = Measured::new(format!(
        "{} UR5 demos of sweep, proprio masked (as every cross-robot source); Δp and command \
         policies deployed on FR3 unit 1 (SPACE through the adapter calibrated there). \
         In-domain controls: the same two policies run on the UR5 itself (Δp through an \
         adapter calibrated there), so a transfer failure shows apart from a learner failure.",
        p.zero_shot_ur5
    ));
    let ur5 = r.dataset(
        "ur5-sweep",
        r.record_config(TaskKind::Sweep, Source::Ur5, p.zero_shot_ur5, 3000),
    )?;
    let models = r.train(&zero_shot_plan(&ur5))?;
    r.evaluate(spec, TaskKind::Sweep, &models, &mut m)?;
    Ok(m)
}

/// The policies `zero-shot` trains from its UR5 demos.
pub(super) fn zero_shot_plan(ur5: &Path) -> Vec<Plan> {
    vec![
        (Delta, "zeroshot-delta".into(), vec![cross_delta(ur5)]),
        (Command, "zeroshot-command".into(), vec![cross_command(ur5)]),
    ]
}

pub(super) fn hand(r: &Runner, spec: &ExperimentSpec) -> Result<Measured> {
    let p = r.preset();
    let task = TaskKind::PnpBox;
    let mut m = Measured::new(format!(
        "{} hand-held + {} FR3 demos, proprio masked for all sources; SPACE: Δp from both \
         through the adapter; baseline: FR3 commands + hand Δp as command targets.",
        p.hand, p.hand_fr3
    ));
    let hand = r.dataset(
        "hand-pnp-box",
        r.record_config(task, Source::HandHeld, p.hand, 4000),
    )?;
    let fr3 = r.dataset(
        "fr3-hand-pnp-box",
        r.record_config(task, Source::Fr3, p.hand_fr3, 5000),
    )?;
    let models = r.train(&hand_plan(&hand, &fr3))?;
    r.evaluate(spec, task, &models, &mut m)?;
    Ok(m)
}

/// The policies `hand` trains from its hand-held and FR3 demos (the
/// command baseline takes the hand's Δp as command targets).
pub(super) fn hand_plan(hand: &Path, fr3: &Path) -> Vec<Plan> {
    vec![
        (
            Delta,
            "hand-delta".into(),
            vec![cross_delta(fr3), cross_delta(hand)],
        ),
        (
            Command,
            "hand-command".into(),
            vec![cross_command(fr3), cross_delta(hand)],
        ),
    ]
}

pub(super) fn unit(r: &Runner, spec: &ExperimentSpec) -> Result<Measured> {
    let protocol = format!(
        "{} demos on FR3 unit 1; evaluated on unit 1 (seen) and unit 2 (unseen), the adapter \
         calibrated on each.",
        r.preset().unit_demos
    );
    r.on_unit_policies(spec, protocol)
}

pub(super) fn many_units(r: &Runner, spec: &ExperimentSpec) -> Result<Measured> {
    let p = r.preset();
    let mut m = Measured::new(format!(
        "{} demos per task from a seeded fleet of {} FR3 units (spread 0.3 around unit 1); \
         deployed on FR3 unit 2, which is outside the fleet.",
        p.fleet_demos, p.fleet_units
    ));
    m.tasks = p.many_tasks.clone();
    for (k, &task) in p.many_tasks.iter().enumerate() {
        let t = task.name();
        let mut cfg = r.record_config(task, Source::Fr3, p.fleet_demos, 6000 + k as u64 * 10_000);
        cfg.fleet = Some(Fleet {
            units: p.fleet_units,
            spread: 0.3,
            seed: r.seed().wrapping_add(11),
        });
        let data = r.dataset(&format!("fleet-{t}"), cfg)?;
        let models = r.train(&[
            (Delta, format!("fleet-{t}-delta"), vec![delta(&data, false)]),
            (
                Command,
                format!("fleet-{t}-command"),
                vec![command(&data, false)],
            ),
        ])?;
        r.evaluate(spec, task, &models, &mut m)?;
    }
    Ok(m)
}
