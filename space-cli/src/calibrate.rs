//! `space calibrate`: run the calibration motion on a simulated robot and
//! save the fitted Action Adapter.

use crate::flags::{self, typed};
use crate::output::{spinner, write_results};
use crate::rundir::OutArgs;
use crate::sim::{adapter_setup, RobotArgs};
use anyhow::{Context, Result};
use clap::Args;
use rand::SeedableRng;
use serde::Serialize;
use space_core::adapter::{AdapterFile, AdapterProvenance, CalibrationRecord, FitRecord};
use space_core::calib::{run_calibration, CalibParams, CalibPattern};
use space_core::{ActionAdapter, AdapterParams};
use space_sim::AnyArm;
use std::time::Instant;

/// Options of `space calibrate`.
#[derive(Debug, Args, Serialize)]
pub struct CalibrateArgs {
    #[command(flatten)]
    robot: RobotArgs,
    /// Calibration motion: random (the paper's), circle or square.
    #[arg(long, default_value_t = CalibPattern::Random,
          value_parser = typed::<CalibPattern>(CalibPattern::NAMES))]
    pattern: CalibPattern,
    #[arg(long, default_value_t = CalibParams::default().trajectories,
          help = flags::help("Trajectories M", &CalibParams::TRAJECTORIES))]
    trajectories: usize,
    #[arg(long, default_value_t = CalibParams::default().steps,
          help = format!("{}; M × K in {}",
                         flags::help("Ticks per trajectory K", &CalibParams::STEPS),
                         CalibParams::PAIRS))]
    steps: usize,
    /// Seed of the calibration motion and the sensor noise.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    #[command(flatten)]
    #[serde(skip)]
    out: OutArgs,
    /// Print the results as JSON on stdout.
    #[arg(long)]
    json: bool,
}

#[derive(Debug, Serialize)]
struct CalibrateResults<'a> {
    args: &'a CalibrateArgs,
    pairs: usize,
    rejected: usize,
    fit_rmse: [f64; 6],
    excitation: [f64; 6],
    w0: Vec<[f64; 6]>,
    b0: [f64; 6],
    wall_s: f64,
}

/// Run `space calibrate`.
pub fn run(args: &CalibrateArgs) -> Result<()> {
    let (robot, spec) = args.robot.spec(args.seed)?;
    let params = CalibParams {
        pattern: args.pattern,
        trajectories: args.trajectories,
        steps: args.steps,
        ..Default::default()
    }
    .check()
    .map_err(|e| {
        flags::usage(
            e,
            &[
                ("trajectories", "--trajectories"),
                ("steps", "--steps"),
                ("pairs", "--trajectories × --steps"),
            ],
        )
    })?;
    args.out.resolve("calibrate", args, &["json"])?;
    let t0 = Instant::now();
    let pb = spinner(args.trajectories as u64, "calibrating");
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(args.seed);
    let mut arm = AnyArm::new(robot, &spec)?;
    let data = run_calibration(&mut arm, &params, 0.0, &mut rng, |arm, m| {
        pb.set_position(m as u64);
        arm.reset_home()
            .map_err(|e| space_core::Error::arm_fault("the reset to home", e))
    })?;
    pb.finish_and_clear();
    let (adapter, fit) = ActionAdapter::calibrate(data.pairs(), AdapterParams::default().check()?)
        .context("the calibration fit failed")?;
    let provenance = AdapterProvenance {
        calibrated_on: adapter_setup(robot, &spec),
        calibration: CalibrationRecord {
            pattern: args.pattern,
            trajectories: args.trajectories,
            steps: args.steps,
            seed: args.seed,
        },
        fit: FitRecord::of(&fit),
    };
    AdapterFile::new(adapter.clone(), Some(provenance))
        .save(&args.out.dir()?.join("adapter.json"))?;
    let results = CalibrateResults {
        args,
        pairs: fit.pairs,
        rejected: fit.rejected,
        fit_rmse: fit.rmse.into(),
        excitation: fit.excitation.into(),
        w0: (0..6)
            .map(|r| std::array::from_fn(|c| adapter.w0()[(r, c)]))
            .collect(),
        b0: (*adapter.b0()).into(),
        wall_s: t0.elapsed().as_secs_f64(),
    };
    if write_results(args.out.dir()?, &results, args.json)?.is_some() {
        let d = adapter.w0().diagonal();
        println!(
            "Calibrated {} ({}) on {} pairs in {:.1} s.",
            args.robot.robot,
            spec.unit
                .as_ref()
                .map(|u| u.name.as_str())
                .unwrap_or("unit 1"),
            fit.pairs,
            results.wall_s
        );
        println!(
            "diag(W0) = [{:.2}, {:.2}, {:.2}, {:.2}, {:.2}, {:.2}]  (≈ 1/α per axis)",
            d[0], d[1], d[2], d[3], d[4], d[5]
        );
        let b = adapter.b0();
        println!(
            "b0 = [{:.4}, {:.4}, {:.4}] m, [{:.4}, {:.4}, {:.4}] rad; fit RMSE {:.2e} m / {:.2e} rad",
            b[0], b[1], b[2], b[3], b[4], b[5],
            fit.rmse.fixed_rows::<3>(0).max(),
            fit.rmse.fixed_rows::<3>(3).max()
        );
        println!(
            "Wrote {}/{{adapter.json, results.json}}",
            args.out.dir()?.display()
        );
    }
    Ok(())
}
