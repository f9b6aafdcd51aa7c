//! Runs a trained Δp policy on the `sweep` evaluation layouts with one of its
//! inputs or outputs altered, to find out what a cross-robot failure depends
//! on (docs/learner.md, "Why the UR5-only policy fails on the FR3"):
//!
//! ```text
//! cargo run --release -p space-cli --example input_probe -- MODEL ROBOT MODE ROLLOUTS
//! ```
//!
//! `MODE` may join several with `+`. `ROBOT` is `fr3` (unit 1, DROID) or `ur5` (unit 1); the adapter is
//! calibrated there as `space reproduce` does (calibration seed 77, rollout
//! seeds from 100 000). `MODE`:
//! - `none`: the policy as trained;
//! - `zero-vel` / `zero-ang`: the last-tick TCP motion input (all of it / its
//!   angular part) read as zero;
//! - `ideal-vel` / `ideal-ang`: that input replaced by the motion the policy
//!   asked for on the last executed tick (what an arm that tracks every
//!   prediction exactly would have reported);
//! - `uniform-scale`: every action of a chunk scaled down uniformly (linear
//!   and angular parts by one factor) so that the command the calibrated
//!   fit (W0, b0; not the online-updated map) gives stays inside the
//!   per-tick limits, instead of the limits clipping each part;
//! - `wide-limits`: the arm's and the adapter's per-tick angular command
//!   limit raised from 0.15 to 0.45 rad (a counterfactual: the robot's
//!   interface accepting faster turns);
//! - `level-tcp`: the measured TCP orientation read with its roll and pitch
//!   away from straight down removed (the heading kept), so the relative
//!   rotations show no wrist tilt.
//!
//! Prints the success count and, per rollout, the adapter's counters.

use anyhow::{bail, Context, Result};
use space_cli::engine::{prepare, ExecutorKind, SimPolicy};
use space_cli::experiments::rollout_setting;
use space_core::exec::{Execution, Executor};
use space_core::{Action, ActionAdapter, ActionTarget, AdapterParams, Policy, RotationConvention};
use space_sim::tasks::rollout::{rollout, RolloutOptions};
use space_sim::tasks::{Task, TaskKind, TaskObs};
use space_sim::{AnyTaskEnv, HardwareUnit, RobotKind};

const MODES: [&str; 8] = [
    "none",
    "zero-vel",
    "zero-ang",
    "ideal-vel",
    "ideal-ang",
    "uniform-scale",
    "wide-limits",
    "level-tcp",
];

#[derive(Clone)]
struct Probe {
    inner: SimPolicy,
    mode: String,
    /// The motion asked for on the last executed tick of the last chunk.
    last: [f64; 6],
    execute: usize,
    adapter: ActionAdapter,
    limits: (f64, f64),
}

impl Policy<TaskObs> for Probe {
    fn horizon(&self) -> usize {
        self.inner.horizon()
    }
    fn target(&self) -> ActionTarget {
        self.inner.target()
    }
    fn rotation_convention(&self) -> RotationConvention {
        self.inner.rotation_convention()
    }
    fn act(&mut self, obs: &TaskObs, chunk: &mut [Action]) -> space_core::Result<()> {
        let mut o = *obs;
        let first = o.tcp_delta.norm() == 0.0;
        let has = |m: &str| self.mode.split('+').any(|x| x == m);
        if has("level-tcp") {
            let down = -nalgebra::Vector3::z();
            let z = o.tcp.rotation * nalgebra::Vector3::z();
            if let Some(fix) = nalgebra::UnitQuaternion::rotation_between(&z, &down) {
                o.tcp.rotation = fix * o.tcp.rotation;
            }
        }
        if has("zero-vel") {
            o.tcp_delta.fill(0.0);
        }
        if has("zero-ang") {
            o.tcp_delta.fixed_rows_mut::<3>(3).fill(0.0);
        }
        if has("ideal-vel") && !first {
            (0..6).for_each(|i| o.tcp_delta[i] = self.last[i]);
        }
        if has("ideal-ang") && !first {
            (3..6).for_each(|i| o.tcp_delta[i] = self.last[i]);
        }
        self.inner.act(&o, chunk)?;
        if has("uniform-scale") {
            for a in chunk.iter_mut() {
                let c = self.adapter.command_unclipped(&a.motion);
                let s = (self.limits.0 / c.fixed_rows::<3>(0).norm())
                    .min(self.limits.1 / c.fixed_rows::<3>(3).norm())
                    .min(1.0);
                a.motion *= s;
            }
        }
        if std::env::var_os("PROBE_LOG").is_some() {
            let mut flat = [0.0; TaskObs::DIM];
            o.write(&mut flat);
            let v: Vec<String> = flat
                .iter()
                .chain(chunk[0].motion.iter())
                .map(|x| format!("{x:.5}"))
                .collect();
            eprintln!("OBS,{}", v.join(","));
        }
        let a = &chunk[self.execute - 1];
        (0..6).for_each(|i| self.last[i] = a.motion[i]);
        Ok(())
    }
}

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [model, robot, mode, rollouts] = args.as_slice() else {
        bail!(
            "usage: input_probe MODEL fr3|ur5 MODE ROLLOUTS (MODE: {})",
            MODES.join(", ")
        );
    };
    if let Some(bad) = mode.split('+').find(|m| !MODES.contains(m)) {
        bail!(
            "unknown mode {bad}: one of {} (join several with +)",
            MODES.join(", ")
        );
    }
    let rollouts: usize = rollouts.parse().context("ROLLOUTS must be a count")?;
    let (robot, unit) = match robot.as_str() {
        "fr3" => (RobotKind::Fr3, HardwareUnit::fr3_unit_1()),
        "ur5" => (RobotKind::Ur5, HardwareUnit::ur5_unit_1()),
        other => bail!("unknown robot {other}: fr3 or ur5"),
    };
    // the reproduction's setting for the zero-shot rollouts (run seed 0)
    let mut setting = rollout_setting(
        robot,
        unit,
        TaskKind::Sweep,
        ExecutorKind::Adapter,
        rollouts,
        0,
    );
    let mut params = AdapterParams::default();
    if mode.split('+').any(|m| m == "wide-limits") {
        setting.arm.config.limits.ang_max = 0.45;
        params.limits.ang_max = 0.45;
        setting.adapter = params.check()?;
    }
    let prepared = prepare(&setting)?;
    let adapter = prepared
        .adapter
        .clone()
        .context("the adapter executor calibrates")?;
    let limits = params.limits;
    let task = Task::new(setting.task.clone())?;
    let mut env = AnyTaskEnv::on(setting.robot, task.clone(), &prepared.arm)?;
    let inner = SimPolicy::load(std::path::Path::new(model))?;
    let horizon = inner.horizon();
    let mut policy = Probe {
        inner,
        mode: mode.clone(),
        last: [0.0; 6],
        execute: setting.exec.execute,
        adapter: adapter.clone(),
        limits: (limits.lin_max, limits.ang_max),
    };
    let execution = Execution::new(setting.executor.mode(), Some(adapter))?;
    let mut exec = Executor::new(execution, setting.exec, horizon)?;
    let w0: Vec<String> = (0..6)
        .map(|k| format!("{:.2}", exec.adapter().map_or(0.0, |a| a.w0()[(k, k)])))
        .collect();
    println!("calibrated W0 diagonal: {}", w0.join(" "));
    let mut ok = 0;
    for i in 0..rollouts {
        let layout = setting.layouts.layout(&task, i, setting.seed);
        let o = rollout(
            &mut env,
            &mut exec,
            &mut policy,
            layout,
            RolloutOptions::default(),
        )?;
        ok += usize::from(o.success);
        if let Some(a) = exec.adapter() {
            let s = a.stats();
            println!(
                "rollout {i}: {}, {} of {} commands clipped",
                if o.success { "success" } else { "failure" },
                s.clipped,
                s.updates
            );
        }
    }
    println!("{} {mode}: {ok}/{rollouts}", robot.name());
    Ok(())
}
