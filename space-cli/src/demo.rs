//! `space demo`: calibration → fit → executors on the scripted linear arm.

use crate::flags;
use crate::output::write_results;
use crate::rundir::OutArgs;
use anyhow::{Context, Result};
use clap::Args;
use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use serde::Serialize;
use space_core::adapter::{
    AdapterFile, AdapterProvenance, AdapterSetup, CalibrationRecord, FitRecord,
};
use space_core::calib::{run_calibration, CalibParams};
use space_core::dataset::{ControllerInfo, DatasetWriter, Episode, EpisodeMeta, Step};
use space_core::exec::{ExecMode, ExecParams, Execution, Executor};
use space_core::linear_arm::{GoalPolicy, LinearArm};
use space_core::{ActionAdapter, AdapterParams, Arm, CartesianDelta, Mat6, Pose, RangeSpec, Vec6};

/// Options of `space demo`.
#[derive(Debug, Args, Serialize)]
pub struct DemoArgs {
    /// Seed for the plant's coupling, the calibration motion and the goals.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    #[arg(long, default_value_t = 0.55,
          help = flags::help("Share of each command the arm achieves per tick", &ALPHA))]
    alpha: f64,
    #[arg(long, default_value_t = 1.5, help = flags::help("Payload sag in z per tick, mm", &SAG_MM))]
    sag_mm: f64,
    #[arg(long, default_value_t = 20, help = flags::help("Goals (rollouts) per executor", &GOALS))]
    goals: usize,
    #[arg(long, default_value_t = 20,
          help = flags::help("Ticks per rollout (the time limit)", &TICKS))]
    ticks: usize,
    #[command(flatten)]
    #[serde(skip)]
    out: OutArgs,
    /// Print the results as JSON on stdout.
    #[arg(long)]
    json: bool,
}

/// Valid shares of each command the arm achieves.
const ALPHA: RangeSpec<f64> = RangeSpec::new(0.0, 2.0).open_below();
/// Valid sags per tick, mm.
const SAG_MM: RangeSpec<f64> = RangeSpec::new(-20.0, 20.0).unit("mm");
/// Valid goal counts.
const GOALS: RangeSpec<usize> = RangeSpec::new(1, 1000);
/// Valid rollout lengths, ticks (each rollout's steps are reserved up front).
const TICKS: RangeSpec<usize> = RangeSpec::new(1, 1000);

#[derive(Debug, Serialize)]
struct ModeResult {
    mode: ExecMode,
    mean_pos_err_mm: f64,
    max_pos_err_mm: f64,
    mean_rot_err_deg: f64,
    success_rate: f64,
}

#[derive(Debug, Serialize)]
struct DemoResults {
    seed: u64,
    alpha: f64,
    sag_mm: f64,
    goals: usize,
    ticks: usize,
    success_rule: &'static str,
    calibration_pairs: usize,
    fit_rmse: [f64; 6],
    w0_diag: [f64; 6],
    b0: [f64; 6],
    modes: Vec<ModeResult>,
}

fn plant(seed: u64, alpha: f64, sag_mm: f64) -> (Mat6, Vec6) {
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    let a = Mat6::from_fn(|r, c| {
        let coupling: f64 = rng.random_range(-0.05..0.05);
        alpha * (if r == c { 1.0 } else { 0.0 } + coupling)
    });
    (a, Vec6::new(0.0, 0.0, -sag_mm * 1e-3, 0.0, 0.0, 0.0))
}

/// Run `space demo`.
pub fn run(args: &DemoArgs) -> Result<()> {
    flags::check("--alpha", &ALPHA, args.alpha)?;
    flags::check("--sag-mm", &SAG_MM, args.sag_mm)?;
    flags::check("--goals", &GOALS, args.goals)?;
    flags::check("--ticks", &TICKS, args.ticks)?;
    args.out.resolve("demo", args, &["json"])?;
    let (a, c) = plant(args.seed, args.alpha, args.sag_mm);

    // 1. Calibration: the paper's random motion, M × K = 10 × 50.
    let mut arm = LinearArm::new(a, c);
    let mut rng = rand::rngs::StdRng::seed_from_u64(args.seed);
    let calib = CalibParams::default();
    let data = run_calibration(&mut arm, &calib.check()?, 0.0, &mut rng, |arm, _| {
        arm.set_pose(LinearArm::home());
        Ok(())
    })?;
    let (adapter, fit) = ActionAdapter::calibrate(data.pairs(), AdapterParams::default().check()?)
        .context("calibration fit failed")?;
    let provenance = AdapterProvenance {
        calibrated_on: AdapterSetup {
            robot: "linear_arm".into(),
            unit: format!("alpha-{}-sag-{}mm", args.alpha, args.sag_mm),
            controller: "linear".into(),
            control_rate_hz: arm.control_rate_hz(),
        },
        calibration: CalibrationRecord {
            pattern: calib.pattern,
            trajectories: calib.trajectories,
            steps: calib.steps,
            seed: args.seed,
        },
        fit: FitRecord::of(&fit),
    };
    AdapterFile::new(adapter.clone(), Some(provenance))
        .save(&args.out.dir()?.join("adapter.json"))?;

    // 2. The same goals through each executor.
    let goals: Vec<CartesianDelta> = (0..args.goals)
        .map(|_| {
            CartesianDelta::new(
                Vector3::from_fn(|_, _| rng.random_range(-0.08..0.08)),
                Vector3::new(0.0, 0.0, rng.random_range(-0.2..0.2)),
            )
        })
        .collect();
    let mut writer = DatasetWriter::create(args.out.dir()?.join("rollouts.mcap"))?;
    let mut modes = Vec::new();
    for (k, mode) in [
        ExecMode::Command,
        ExecMode::Raw,
        ExecMode::Accumulate,
        ExecMode::Adapter,
    ]
    .into_iter()
    .enumerate()
    {
        let adapter = (mode == ExecMode::Adapter).then(|| adapter.clone());
        let first_id = (k * goals.len()) as u64;
        modes.push(run_mode(
            args,
            &mut arm,
            mode,
            adapter,
            &goals,
            first_id,
            &mut writer,
        )?);
    }
    writer.finish()?;

    let results = DemoResults {
        seed: args.seed,
        alpha: args.alpha,
        sag_mm: args.sag_mm,
        goals: args.goals,
        ticks: args.ticks,
        success_rule: "final TCP position within 5 mm of the goal",
        calibration_pairs: fit.pairs,
        fit_rmse: fit.rmse.into(),
        w0_diag: adapter.w0().diagonal().into(),
        b0: (*adapter.b0()).into(),
        modes,
    };
    if write_results(args.out.dir()?, &results, args.json)?.is_some() {
        print_summary(args, &results, fit.rmse.max())?;
    }
    Ok(())
}

/// The executors' goals: each starts at home, `args.ticks` ticks towards
/// one goal, recorded to `writer` as episodes `first_id`, `first_id + 1`, ….
fn run_mode(
    args: &DemoArgs,
    arm: &mut LinearArm,
    mode: ExecMode,
    adapter: Option<ActionAdapter>,
    goals: &[CartesianDelta],
    first_id: u64,
    writer: &mut DatasetWriter,
) -> Result<ModeResult> {
    let mut errs = Vec::new();
    let mut rot_errs = Vec::new();
    let mut exec = Executor::new(Execution::new(mode, adapter)?, ExecParams::default(), 16)?;
    for (k, g) in goals.iter().enumerate() {
        arm.set_pose(LinearArm::home());
        exec.reset();
        let start = arm.tcp_to_base();
        let goal: Pose = start.apply_delta(g);
        let mut policy = GoalPolicy {
            goal,
            max_step: [0.008, 0.02],
            horizon: 16,
            target: mode.required_target(),
        };
        let mut steps = Vec::with_capacity(args.ticks);
        let mut t_ns = 0;
        let mut pose = start;
        for _ in 0..args.ticks {
            let r = exec.tick(arm, &mut policy)?;
            steps.push(Step {
                timestamp_ns: t_ns,
                tcp_to_base: pose,
                gripper_width: r.arm.gripper_width,
                gripper_target: r.gripper,
                command: Some(r.arm.executed),
                joint_positions: Vec::new(),
                task_obs: goal.position.iter().copied().collect(),
            });
            t_ns = r.arm.timestamp_ns;
            pose = r.arm.tcp_to_base;
        }
        let err = (pose.position - goal.position).norm();
        errs.push(err);
        rot_errs.push(pose.rotation.angle_to(&goal.rotation));
        let meta = EpisodeMeta {
            episode_id: first_id + k as u64,
            robot: "linear_arm".into(),
            hardware_unit: format!("alpha-{}-sag-{}mm", args.alpha, args.sag_mm),
            controller: ControllerInfo {
                name: "linear".into(),
                ..Default::default()
            },
            control_rate_hz: arm.control_rate_hz(),
            task: "reach".into(),
            instruction: format!("reach the goal with the {mode:?} executor"),
            seed: args.seed,
            task_obs_names: vec!["goal_x".into(), "goal_y".into(), "goal_z".into()],
            success: Some(err < 5e-3),
            ..Default::default()
        };
        writer.write_episode(&Episode::new(meta, steps))?;
    }
    let n = errs.len() as f64;
    Ok(ModeResult {
        mode,
        mean_pos_err_mm: errs.iter().sum::<f64>() / n * 1e3,
        max_pos_err_mm: errs.iter().cloned().fold(0.0, f64::max) * 1e3,
        mean_rot_err_deg: rot_errs.iter().sum::<f64>() / n * 180.0 / std::f64::consts::PI,
        success_rate: errs.iter().filter(|e| **e < 5e-3).count() as f64 / n,
    })
}

/// The human-readable summary: the plant, the goals, one table row per
/// executor.
fn print_summary(args: &DemoArgs, results: &DemoResults, fit_rmse: f64) -> Result<()> {
    println!(
        "Linear arm: achieves {:.0} % of each command, sags {} mm per tick; calibrated on {} pairs (fit RMSE {:.2e} m).",
        args.alpha * 100.0,
        args.sag_mm,
        results.calibration_pairs,
        fit_rmse
    );
    println!(
        "{} goals up to 8 cm / 0.2 rad away, {} ticks each; success = {}.\n",
        args.goals, args.ticks, results.success_rule
    );
    println!(
        "| executor   | mean pos err (mm) | max pos err (mm) | mean rot err (deg) | success |"
    );
    println!(
        "|------------|-------------------|------------------|--------------------|---------|"
    );
    for m in &results.modes {
        println!(
            "| {:<10} | {:>17.2} | {:>16.2} | {:>18.2} | {:>6.0} % |",
            format!("{:?}", m.mode).to_lowercase(),
            m.mean_pos_err_mm,
            m.max_pos_err_mm,
            m.mean_rot_err_deg,
            m.success_rate * 100.0
        );
    }
    println!(
        "\nWrote {}/{{rollouts.mcap, adapter.json, results.json}}",
        args.out.dir()?.display()
    );
    Ok(())
}
