//! Closed-loop model selection for `space train --val-every N --val-rollouts R`
//! (robomimic's practice): every N epochs, and after the last, the weights
//! being trained roll out R times on the task's validation layouts
//! ([`space_sim::tasks::Task::validation_layout`], never an evaluation
//! layout); the success rate goes into the epoch's history record beside
//! the losses, and the best checkpoint so far is kept in `OUT/model-best`
//! beside the last in `OUT/model`.
//!
//! # Where the rollouts run
//!
//! Where `space eval` would run the policy with no flags but these, taken
//! from the metadata of the first source's first episode: its task, robot
//! (a hand-held source: the FR3), hardware unit (a unit that is not a
//! preset, e.g. a fleet unit: the robot's unit 1), controller and control
//! rate; gain scale, payload and object mass at their defaults; the
//! executor from the policy's target (the adapter for Δp, commands for a
//! command policy). The adapter is calibrated once per run (on the first
//! validation), as `space eval` calibrates it; rollout `i` runs on
//! validation layout `i` with seed `i`, the same rollouts at every
//! validation, on every core.
//!
//! # The best checkpoint
//!
//! [`SELECTION_RULE`]: the highest validation success rate; ties go to the
//! lower validation loss (an epoch without one loses), then to the later
//! epoch. `OUT/model-best` holds the model files of that epoch and
//! [`SELECTION_JSON`] naming it. A validation also saves the resumable
//! checkpoint in `OUT/model` before it updates `OUT/model-best`, so the
//! history in the checkpoint always knows the best epoch: a resumed run
//! takes its best-so-far from there, and a kill between the two saves is
//! repaired on resume (the checkpoint then holds the best epoch's weights).

use crate::engine::{self, EvalSetting, LayoutSet, Prepared, Shard, SimPolicy};
use crate::usage;
use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};
use space_core::dataset::EpisodeMeta;
use space_core::range::{CONTROL_RATE_HZ, DEFAULT_CONTROL_RATE_HZ};
use space_policy::{EpochRecord, History, MlpPolicy, Trainer, ValSuccess};
use space_sim::controller::ControllerKind;
use space_sim::robots::RobotKind;
use space_sim::tasks::rollout::SuccessRate;
use space_sim::tasks::TaskKind;
use space_sim::unit::UnitPreset;
use std::cmp::Ordering;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// How the best checkpoint is chosen (also written to results.json).
pub const SELECTION_RULE: &str =
    "highest validation success rate; ties: lower validation loss, then the later epoch";

/// The folder of the best checkpoint, inside `space train`'s `--out`.
pub const MODEL_BEST: &str = "model-best";

/// The file in [`MODEL_BEST`] that names the epoch it holds ([`Best`]).
pub const SELECTION_JSON: &str = "selection.json";

/// The seed of validation rollout 0 (rollout `i` uses seed `i`).
pub const VALIDATION_SEED: u64 = 0;

/// The epoch a best checkpoint comes from, and its scores.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Best {
    /// Its index in the history (0-based).
    pub epoch: usize,
    /// Epochs trained when it was validated (`epoch + 1`).
    pub epochs_trained: usize,
    /// Its validation success.
    pub val_success: ValSuccess,
    /// Its validation loss.
    pub val_loss: Option<f64>,
}

impl Best {
    /// The record's scores, when it was validated in closed loop.
    pub fn of(rec: &EpochRecord) -> Option<Self> {
        Some(Self {
            epoch: rec.epoch,
            epochs_trained: rec.epoch + 1,
            val_success: rec.val_success?,
            val_loss: rec.val_loss,
        })
    }

    /// `a` against `b` by [`SELECTION_RULE`] (`Greater`: `a` is better).
    pub fn rank(a: &Best, b: &Best) -> Ordering {
        let (sa, sb) = (&a.val_success, &b.val_success);
        // Rates compared exactly: sa.successes / sa.trials vs sb's.
        let rate = (sa.successes * sb.trials).cmp(&(sb.successes * sa.trials));
        // Lower loss is better; no loss is worst.
        let loss = match (a.val_loss, b.val_loss) {
            (Some(x), Some(y)) => y.total_cmp(&x),
            (Some(_), None) => Ordering::Greater,
            (None, Some(_)) => Ordering::Less,
            (None, None) => Ordering::Equal,
        };
        rate.then(loss).then(a.epoch.cmp(&b.epoch))
    }

    /// The best validated epoch of `history` by [`SELECTION_RULE`].
    pub fn in_history(history: &History) -> Option<Self> {
        history
            .epochs
            .iter()
            .filter_map(Best::of)
            .max_by(Best::rank)
    }
}

/// What results.json says about the validation rollouts.
#[derive(Clone, Debug, Serialize)]
pub(crate) struct ValidationInfo {
    /// `--val-every`.
    pub(crate) every: usize,
    /// `--val-rollouts`.
    pub(crate) rollouts: usize,
    /// The task.
    pub(crate) task: String,
    /// The robot model.
    pub(crate) robot: String,
    /// The hardware unit.
    pub(crate) unit: String,
    /// The controller.
    pub(crate) controller: String,
    /// The control rate, Hz.
    pub(crate) rate_hz: f64,
    /// The executor.
    pub(crate) executor: String,
    /// The `space eval` flags giving the same setting (which runs on the
    /// evaluation layouts instead).
    pub(crate) eval_flags: String,
    /// Where the metadata could not be followed, and what was used instead.
    pub(crate) notes: Vec<String>,
    /// The full setting.
    pub(crate) setting: EvalSetting,
    /// What the calibration gave (adapter executors), once it ran.
    pub(crate) calibration: Option<engine::CalibSummary>,
    /// Wall time of the calibration, s.
    pub(crate) calibration_s: f64,
    /// Wall time of every validation together (calibration included), s.
    pub(crate) seconds: f64,
}

/// The `space eval` flags for the deployment the metadata `meta` names
/// (see the module docs), `rollouts` rollouts from seed
/// [`VALIDATION_SEED`], with notes where the metadata could not be followed.
fn deployment(meta: &EpisodeMeta, rollouts: usize) -> (Vec<String>, Vec<String>) {
    let mut notes = Vec::new();
    let robot = match meta.robot.parse::<RobotKind>() {
        Ok(r) => r,
        Err(_) => {
            notes.push(format!(
                "the first source was recorded by `{}`: validating on the FR3",
                meta.robot
            ));
            RobotKind::Fr3
        }
    };
    let unit = match meta.hardware_unit.parse::<UnitPreset>() {
        Ok(u) if u.fits(robot) => u,
        _ => {
            let u = robot.default_unit();
            if robot.name() == meta.robot {
                notes.push(format!(
                    "unit `{}` is not a unit preset: validating on {u}",
                    meta.hardware_unit
                ));
            }
            u
        }
    };
    let controller = match ControllerKind::from_info_name(&meta.controller.name) {
        Some(c) if robot.supports(c) => c,
        _ => {
            let c = robot.default_controller();
            if robot.name() == meta.robot {
                notes.push(format!(
                    "controller `{}` is not one of the {robot}'s: validating with {c}",
                    meta.controller.name
                ));
            }
            c
        }
    };
    let rate = if CONTROL_RATE_HZ.contains(meta.control_rate_hz) {
        meta.control_rate_hz
    } else {
        notes.push(format!(
            "control rate {} Hz is not usable: validating at {DEFAULT_CONTROL_RATE_HZ} Hz",
            meta.control_rate_hz
        ));
        DEFAULT_CONTROL_RATE_HZ
    };
    let flags = [
        "--robot",
        robot.name(),
        "--unit",
        unit.name(),
        "--controller",
        controller.name(),
        "--rate-hz",
        &rate.to_string(),
        "--rollouts",
        &rollouts.to_string(),
        "--seed",
        &VALIDATION_SEED.to_string(),
    ]
    .map(String::from)
    .to_vec();
    (flags, notes)
}

/// Rolls the weights being trained out on the validation layouts.
pub(crate) struct Validator {
    info: ValidationInfo,
    prepared: Option<Prepared>,
    pool: rayon::ThreadPool,
}

impl Validator {
    /// The validation of a run whose first source's first episode has the
    /// metadata `meta`, training `policy` (its target and chunk length
    /// choose the executor; its weights do not matter). Usage errors for a
    /// task that is not the simulator's or a policy that does not read the
    /// simulator's task observations. Nothing is rolled out yet.
    pub(crate) fn new(
        meta: &EpisodeMeta,
        policy: MlpPolicy,
        every: usize,
        rollouts: usize,
    ) -> Result<Self> {
        let Ok(task) = meta.task.parse::<TaskKind>() else {
            usage!(
                "--val-every: the first source's task `{}` is not a simulated task ({})",
                meta.task,
                TaskKind::NAMES.join(", ")
            );
        };
        let Ok(policy) = SimPolicy::new(policy) else {
            usage!("--val-every: the training data's observations are not the simulator's task observations, so the policy cannot be rolled out");
        };
        let (flags, notes) = deployment(meta, rollouts);
        let mut setting = crate::eval::setting_for(&flags, &policy, task)?;
        setting.layouts = LayoutSet::Validation;
        let robot = setting.robot;
        let info = ValidationInfo {
            every,
            rollouts,
            task: task.name().into(),
            robot: robot.name().into(),
            unit: setting
                .arm
                .unit
                .as_ref()
                .map_or_else(|| robot.default_unit().name().into(), |u| u.name.clone()),
            controller: setting
                .arm
                .controller
                .unwrap_or(robot.default_controller())
                .name()
                .into(),
            rate_hz: setting.arm.config.control_rate_hz,
            executor: setting.executor.name().into(),
            eval_flags: format!("--task {task} {}", flags.join(" ")),
            notes,
            setting,
            calibration: None,
            calibration_s: 0.0,
            seconds: 0.0,
        };
        Ok(Self {
            info,
            prepared: None,
            pool: crate::eval::thread_pool(None)?,
        })
    }

    /// What results.json says about the validation.
    pub(crate) fn info(&self) -> &ValidationInfo {
        &self.info
    }

    /// Roll `policy` out on the validation layouts (calibrating first, on
    /// the first call): its success rate with the Wilson 95 % interval.
    pub(crate) fn run(&mut self, policy: MlpPolicy) -> Result<ValSuccess> {
        let t0 = Instant::now();
        let policy = SimPolicy::new(policy)?;
        let setting = &self.info.setting;
        let prepared = match &mut self.prepared {
            Some(p) => p,
            None => {
                let p = self
                    .pool
                    .install(|| engine::prepare(setting))
                    .context("cannot calibrate for the validation rollouts")?;
                self.info.calibration = p.calibration.clone();
                self.info.calibration_s = t0.elapsed().as_secs_f64();
                self.prepared.insert(p)
            }
        };
        let outcome = self.pool.install(|| {
            engine::evaluate_prepared(setting, prepared, &policy, Shard::default(), &|| {})
        })?;
        let r = SuccessRate::of(&outcome.outcomes);
        let seconds = t0.elapsed().as_secs_f64();
        self.info.seconds += seconds;
        Ok(ValSuccess {
            successes: r.successes,
            trials: r.trials,
            rate: r.rate,
            ci_low: r.ci_low,
            ci_high: r.ci_high,
            seconds,
        })
    }
}

/// Keeps the best checkpoint in `OUT/model-best` (see the module docs).
pub(crate) struct BestKeeper {
    dir: PathBuf,
    best: Option<Best>,
}

impl BestKeeper {
    /// For a run from scratch: an earlier run's `OUT/model-best` is removed.
    pub(crate) fn fresh(out: &Path) -> Result<Self> {
        let dir = out.join(MODEL_BEST);
        if dir.exists() {
            std::fs::remove_dir_all(&dir)
                .with_context(|| format!("cannot remove the old {}", dir.display()))?;
        }
        Ok(Self { dir, best: None })
    }

    /// For a resumed run: the best so far is the best validated epoch of
    /// the resumed history. When `OUT/model-best` does not hold it and it
    /// is the checkpoint's own last epoch (the run was killed between the
    /// two saves), the checkpoint's weights are saved there now; any other
    /// disagreement is reported on stderr and `OUT/model-best` is kept as
    /// the best so far (or, missing, replaced by the next validation).
    pub(crate) fn resumed(out: &Path, trainer: &Trainer) -> Result<Self> {
        let dir = out.join(MODEL_BEST);
        let saved: Option<Best> = std::fs::read_to_string(dir.join(SELECTION_JSON))
            .ok()
            .and_then(|t| serde_json::from_str(&t).ok());
        let history = trainer.history();
        let mut keeper = Self {
            dir,
            best: saved.clone(),
        };
        let Some(best) = Best::in_history(history) else {
            if saved.is_some() {
                eprintln!(
                    "{} names an epoch the resumed history has not validated: removing it",
                    keeper.dir.display()
                );
                return Self::fresh(out);
            }
            return Ok(keeper);
        };
        let last = history.epochs.last().map(|e| e.epoch);
        match saved {
            Some(s) if s.epoch == best.epoch => {}
            _ if last == Some(best.epoch) => {
                eprintln!(
                    "saving the best checkpoint (epoch {}) to {}: the last run stopped before it did",
                    best.epochs_trained,
                    keeper.dir.display()
                );
                keeper.save(trainer, best)?;
            }
            Some(s) => eprintln!(
                "{} holds epoch {}, not the history's best ({}): keeping it as the best so far",
                keeper.dir.display(),
                s.epochs_trained,
                best.epochs_trained
            ),
            None => eprintln!(
                "{} is missing: the best epoch so far ({}) is lost; the next validation replaces it",
                keeper.dir.display(),
                best.epochs_trained
            ),
        }
        Ok(keeper)
    }

    /// The best so far.
    pub(crate) fn best(&self) -> Option<&Best> {
        self.best.as_ref()
    }

    /// Its folder.
    pub(crate) fn dir(&self) -> &Path {
        &self.dir
    }

    /// After the trainer's last epoch was validated (and checkpointed):
    /// save its weights as the best when they are, by [`SELECTION_RULE`].
    /// Returns whether they were.
    pub(crate) fn offer(&mut self, trainer: &Trainer) -> Result<bool> {
        let Some(new) = trainer.history().epochs.last().and_then(Best::of) else {
            return Ok(false);
        };
        if self
            .best
            .as_ref()
            .is_some_and(|b| Best::rank(&new, b) != Ordering::Greater)
        {
            return Ok(false);
        }
        self.save(trainer, new)?;
        Ok(true)
    }

    fn save(&mut self, trainer: &Trainer, best: Best) -> Result<()> {
        trainer.policy().save(&self.dir).with_context(|| {
            format!("cannot save the best checkpoint to {}", self.dir.display())
        })?;
        crate::output::write_json(&self.dir.join(SELECTION_JSON), &best)?;
        self.best = Some(best);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn best(epoch: usize, successes: usize, trials: usize, val_loss: Option<f64>) -> Best {
        let r = SuccessRate::new(successes, trials);
        Best {
            epoch,
            epochs_trained: epoch + 1,
            val_success: ValSuccess {
                successes,
                trials,
                rate: r.rate,
                ci_low: r.ci_low,
                ci_high: r.ci_high,
                seconds: 0.0,
            },
            val_loss,
        }
    }

    #[test]
    fn the_rule_prefers_success_then_lower_loss_then_later_epochs() {
        use Ordering::*;
        let r = |a: &Best, b: &Best| Best::rank(a, b);
        // Success first, whatever the loss and epoch; rates exactly.
        assert_eq!(
            r(&best(1, 6, 10, Some(0.9)), &best(9, 5, 10, Some(0.1))),
            Greater
        );
        assert_eq!(
            r(&best(1, 3, 5, Some(0.2)), &best(2, 6, 10, Some(0.2))),
            Less
        );
        // Then the lower validation loss; none loses.
        assert_eq!(
            r(&best(1, 5, 10, Some(0.1)), &best(9, 5, 10, Some(0.2))),
            Greater
        );
        assert_eq!(r(&best(9, 5, 10, None), &best(1, 5, 10, Some(0.2))), Less);
        // Then the later epoch.
        assert_eq!(
            r(&best(9, 5, 10, Some(0.2)), &best(1, 5, 10, Some(0.2))),
            Greater
        );
        assert_eq!(r(&best(3, 5, 10, None), &best(3, 5, 10, None)), Equal);
    }

    fn score(successes: usize) -> ValSuccess {
        best(0, successes, 4, None).val_success
    }

    fn weights(dir: &Path) -> Vec<u32> {
        let p = MlpPolicy::load(dir).unwrap();
        p.mlp().params().iter().map(|v| v.to_bits()).collect()
    }

    fn saved_epoch(out: &Path) -> usize {
        let text = std::fs::read_to_string(out.join(MODEL_BEST).join(SELECTION_JSON)).unwrap();
        serde_json::from_str::<Best>(&text).unwrap().epoch
    }

    /// The keeper on a small trainer (toy data: no rollouts needed, the
    /// scores are set by hand): only a better epoch replaces the best, a
    /// resume repairs a kill between the checkpoint and the best's save, and
    /// a fresh run removes an old best.
    #[test]
    fn the_best_checkpoint_follows_the_rule_and_survives_a_resume() {
        use space_policy::toy::{reach_episodes, ToyConfig};
        use space_policy::{ModelConfig, Source, TrainConfig};
        let eps = reach_episodes(&ToyConfig {
            episodes: 4,
            steps: 12,
            ..ToyConfig::default()
        });
        let sources = || vec![Source::new("arm", eps.clone())];
        let config = TrainConfig {
            model: ModelConfig {
                hidden: vec![16],
                ..ModelConfig::default()
            },
            epochs: 6,
            batch_size: 16,
            ..TrainConfig::default()
        };
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path();
        let model = out.join("model");
        let best_dir = out.join(MODEL_BEST);
        let mut tr = Trainer::new(config, sources()).unwrap();
        let mut keeper = BestKeeper::fresh(out).unwrap();
        // Epoch 0: 2/4, the first validation is the best.
        tr.train_epoch().unwrap();
        tr.set_val_success(score(2)).unwrap();
        tr.save_checkpoint(&model).unwrap();
        assert!(keeper.offer(&tr).unwrap());
        assert_eq!(saved_epoch(out), 0);
        let w0 = weights(&best_dir);
        // Epoch 1: 1/4 is worse; epoch 2 is not validated.
        tr.train_epoch().unwrap();
        tr.set_val_success(score(1)).unwrap();
        assert!(!keeper.offer(&tr).unwrap());
        tr.train_epoch().unwrap();
        assert!(!keeper.offer(&tr).unwrap());
        assert_eq!((saved_epoch(out), weights(&best_dir)), (0, w0.clone()));
        // Epoch 3: 3/4, checkpointed, then "killed" before model-best is saved.
        tr.train_epoch().unwrap();
        tr.set_val_success(score(3)).unwrap();
        tr.save_checkpoint(&model).unwrap();
        let w3 = weights(&model);
        drop(tr);
        let tr = Trainer::resume(&model, sources()).unwrap();
        let keeper = BestKeeper::resumed(out, &tr).unwrap();
        assert_eq!(keeper.best().map(|b| b.epoch), Some(3));
        assert_eq!((saved_epoch(out), weights(&best_dir)), (3, w3.clone()));
        assert_ne!(w3, w0);
        // A resume that finds model-best in order keeps it as it is.
        let keeper = BestKeeper::resumed(out, &tr).unwrap();
        assert_eq!(keeper.best().map(|b| b.epoch), Some(3));
        // A run from scratch removes the old best.
        let keeper = BestKeeper::fresh(out).unwrap();
        assert!(keeper.best().is_none() && !best_dir.exists());
        // So does a resume whose history validated nothing.
        let mut plain = Trainer::new(tr.config().clone(), sources()).unwrap();
        plain.train_epoch().unwrap();
        let mut k = BestKeeper::fresh(out).unwrap();
        let mut scored = Trainer::resume(&model, sources()).unwrap();
        scored.train_epoch().unwrap();
        scored.set_val_success(score(4)).unwrap();
        assert!(k.offer(&scored).unwrap());
        assert!(best_dir.exists());
        let k = BestKeeper::resumed(out, &plain).unwrap();
        assert!(k.best().is_none() && !best_dir.exists());
    }

    #[test]
    fn metadata_names_the_deployment_and_odd_metadata_falls_back() {
        let meta = EpisodeMeta {
            robot: "ur5".into(),
            hardware_unit: "ur5-unit-1".into(),
            controller: space_core::dataset::ControllerInfo {
                name: ControllerKind::Ur5.info_name().into(),
                ..Default::default()
            },
            control_rate_hz: 30.0,
            task: "stack".into(),
            ..Default::default()
        };
        let (flags, notes) = deployment(&meta, 7);
        assert_eq!(
            flags.join(" "),
            "--robot ur5 --unit ur5-unit-1 --controller ur5 --rate-hz 30 --rollouts 7 --seed 0"
        );
        assert!(notes.is_empty(), "{notes:?}");
        let hand = EpisodeMeta {
            robot: "hand_held_gripper".into(),
            hardware_unit: "hand".into(),
            control_rate_hz: 15.0,
            ..meta.clone()
        };
        let (flags, notes) = deployment(&hand, 2);
        assert!(
            flags
                .join(" ")
                .starts_with("--robot fr3 --unit fr3-unit-1 --controller droid --rate-hz 15 "),
            "{flags:?}"
        );
        assert_eq!(notes.len(), 1, "{notes:?}");
        let fleet = EpisodeMeta {
            robot: "fr3".into(),
            hardware_unit: "fr3-fleet-3".into(),
            controller: space_core::dataset::ControllerInfo {
                name: ControllerKind::Osc.info_name().into(),
                ..Default::default()
            },
            control_rate_hz: 0.0,
            ..meta
        };
        let (flags, notes) = deployment(&fleet, 2);
        assert!(
            flags
                .join(" ")
                .starts_with("--robot fr3 --unit fr3-unit-1 --controller osc --rate-hz 15 "),
            "{flags:?}"
        );
        assert_eq!(notes.len(), 2, "{notes:?}");
    }
}
