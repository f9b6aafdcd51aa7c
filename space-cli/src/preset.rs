//! The presets of `space reproduce`: how many demos, rollouts and training
//! seeds every experiment gets. Every experiment of a preset trains with the
//! one training configuration ([`Preset::train_config`]): the learner's
//! defaults, what `space train` does with no flags, for `quick` and `full`.

use crate::engine::ExecutorKind;
use serde::{Deserialize, Serialize};
use space_core::exec::{ExecMode, ExecParams};
use space_policy::TrainConfig;
use space_sim::tasks::TaskKind;

/// A reduced training budget (the smoke preset's: it checks plumbing, not
/// policies).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct TrainBudget {
    /// Training epochs.
    pub epochs: usize,
    /// Optimiser steps per epoch (batches of [`TrainConfig::default`]'s size).
    pub steps_per_epoch: usize,
}

/// Counts and budgets of a preset (recorded in `results.json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Preset {
    /// `quick`, `full` or `smoke`.
    pub name: String,
    /// Rollouts per condition.
    pub rollouts: usize,
    /// Rollouts per condition of the adapter ablation.
    pub ablation_rollouts: usize,
    /// Training seeds per policy (success rates are pooled over them).
    pub seeds: usize,
    /// `None`: train with the learner's defaults ([`TrainConfig::default`]:
    /// 100 epochs of one pass over the training samples each), as
    /// `space train` does; a budget only for the smoke preset.
    pub train_budget: Option<TrainBudget>,
    /// FR3 unit-1 pick-and-place demos (unit, rate, payload, Kp, raw,
    /// ablation and alternatives experiments).
    pub unit_demos: usize,
    /// FR3 demos per co-training task.
    pub cotrain_fr3: usize,
    /// UR5 demos per co-training task.
    pub cotrain_ur5: usize,
    /// The co-training tasks.
    pub cotrain_tasks: Vec<TaskKind>,
    /// UR5 sweep demos of the zero-shot experiment.
    pub zero_shot_ur5: usize,
    /// Hand-held gripper demos.
    pub hand: usize,
    /// FR3 demos co-trained with the hand-held ones.
    pub hand_fr3: usize,
    /// FR3 units in the many-unit fleet.
    pub fleet_units: usize,
    /// Fleet demos per many-unit task.
    pub fleet_demos: usize,
    /// The many-unit tasks.
    pub many_tasks: Vec<TaskKind>,
    /// Teleop episodes per replay condition.
    pub replay_episodes: usize,
    /// `None` (every preset): chunks executed 4 of 16, then re-planned, as
    /// in the paper. `Some(D)` (`space reproduce --ensemble-decay D`):
    /// temporal ensembling with decay D in every evaluation but delta
    /// accumulation's, a departure from the paper's protocol (left out of
    /// `results.json` when `None`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ensemble_decay: Option<f64>,
}

impl Preset {
    /// The default: fewer demos and rollouts, one training seed; under 10
    /// minutes on 2 cores (release build).
    pub fn quick() -> Self {
        Self {
            name: "quick".into(),
            rollouts: 20,
            ablation_rollouts: 20,
            seeds: 1,
            train_budget: None,
            unit_demos: 50,
            cotrain_fr3: 20,
            cotrain_ur5: 100,
            cotrain_tasks: vec![TaskKind::Stack],
            zero_shot_ur5: 250,
            hand: 150,
            hand_fr3: 10,
            fleet_units: 10,
            fleet_demos: 60,
            many_tasks: vec![TaskKind::MarkerToCup],
            replay_episodes: 5,
            ensemble_decay: None,
        }
    }

    /// A tiny preset for tests of the machinery; its numbers mean nothing.
    pub fn smoke() -> Self {
        Self {
            name: "smoke".into(),
            rollouts: 2,
            ablation_rollouts: 2,
            seeds: 1,
            train_budget: Some(TrainBudget {
                epochs: 2,
                steps_per_epoch: 2,
            }),
            unit_demos: 3,
            cotrain_fr3: 2,
            cotrain_ur5: 2,
            cotrain_tasks: vec![TaskKind::Stack],
            zero_shot_ur5: 2,
            hand: 2,
            hand_fr3: 2,
            fleet_units: 2,
            fleet_demos: 2,
            many_tasks: vec![TaskKind::MarkerToCup],
            replay_episodes: 1,
            ensemble_decay: None,
        }
    }

    /// The paper's counts: 50 rollouts per condition (20 for ablations),
    /// 3 training seeds, the paper's demo counts.
    pub fn full() -> Self {
        Self {
            name: "full".into(),
            rollouts: 50,
            ablation_rollouts: 20,
            seeds: 3,
            train_budget: None,
            unit_demos: 50,
            cotrain_fr3: 20,
            cotrain_ur5: 250,
            cotrain_tasks: vec![TaskKind::Stack, TaskKind::MarkerToCup, TaskKind::PnpBowl],
            zero_shot_ur5: 250,
            hand: 550,
            hand_fr3: 10,
            fleet_units: 20,
            fleet_demos: 200,
            many_tasks: vec![TaskKind::MarkerToCup, TaskKind::MarkerFromCup],
            replay_episodes: 10,
            ensemble_decay: None,
        }
    }

    /// The shards every batch of every experiment's training is cut into
    /// ([`TrainConfig::threads`]), whatever the machine's core count or
    /// `--threads`: the shard count fixes the arithmetic, so a run gives the
    /// same bits on 1, 2 or 64 cores. Two, the count the committed runs
    /// were made with, and `space train`'s default.
    pub const TRAIN_SHARDS: usize = 2;

    /// The one training configuration of every experiment, for training
    /// seed `seed`: [`TrainConfig::default`] with the seed, batches cut into
    /// [`Self::TRAIN_SHARDS`] shards (and the smoke budget, if any).
    pub fn train_config(&self, seed: u64) -> TrainConfig {
        let mut config = TrainConfig {
            seed,
            threads: Self::TRAIN_SHARDS,
            ..TrainConfig::default()
        };
        if let Some(b) = self.train_budget {
            config.epochs = b.epochs;
            config.steps_per_epoch = Some(b.steps_per_epoch);
        }
        config
    }

    /// A short description of the training budget, for the report.
    pub fn train_budget_text(&self) -> String {
        match self.train_budget {
            None => {
                let d = TrainConfig::default();
                format!(
                    "the learner's defaults: {} epochs of one pass over the training samples",
                    d.epochs
                )
            }
            Some(b) => format!("{} epochs × {} steps of 256", b.epochs, b.steps_per_epoch),
        }
    }

    /// How `executor` runs its chunks in this preset: 4 of 16 and re-plan,
    /// or temporal ensembling (never for delta accumulation, whose targets
    /// are anchored at each chunk's start).
    pub fn exec(&self, executor: ExecutorKind) -> ExecParams {
        ExecParams {
            ensemble_decay: self
                .ensemble_decay
                .filter(|_| executor.mode() != ExecMode::Accumulate),
            ..ExecParams::default()
        }
    }

    /// `rollouts` per condition instead of the preset's (the ablation's
    /// count is capped at it).
    pub fn with_rollouts(mut self, rollouts: usize) -> Self {
        self.rollouts = rollouts;
        self.ablation_rollouts = self.ablation_rollouts.min(rollouts);
        self
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn counts(p: &Preset) -> [usize; 11] {
        [
            p.rollouts,
            p.ablation_rollouts,
            p.seeds,
            p.unit_demos,
            p.cotrain_fr3,
            p.cotrain_ur5,
            p.zero_shot_ur5,
            p.hand,
            p.fleet_units,
            p.fleet_demos,
            p.replay_episodes,
        ]
    }

    #[test]
    fn presets_grow_from_smoke_to_quick_to_full_and_never_count_zero() {
        let (s, q, f) = (Preset::smoke(), Preset::quick(), Preset::full());
        assert_eq!([&*s.name, &*q.name, &*f.name], ["smoke", "quick", "full"]);
        for (small, large) in [(&s, &q), (&q, &f)] {
            for (a, b) in counts(small).iter().zip(counts(large)) {
                assert!(*a >= 1 && *a <= b, "{small:?} vs {large:?}");
            }
            assert!(small.cotrain_tasks.len() <= large.cotrain_tasks.len());
            assert!(small.many_tasks.len() <= large.many_tasks.len());
        }
        for p in [&s, &q, &f] {
            assert!(p.ablation_rollouts <= p.rollouts);
            assert!(!p.cotrain_tasks.is_empty() && !p.many_tasks.is_empty());
            assert!(p.hand_fr3 >= 1);
        }
    }

    #[test]
    fn the_full_preset_has_the_papers_counts() {
        let f = Preset::full();
        assert_eq!((f.rollouts, f.ablation_rollouts, f.seeds), (50, 20, 3));
        assert_eq!((f.cotrain_fr3, f.cotrain_ur5), (20, 250));
        assert_eq!(
            f.many_tasks,
            [TaskKind::MarkerToCup, TaskKind::MarkerFromCup]
        );
    }

    /// One training configuration serves every experiment: `quick` and
    /// `full` train exactly as `space train` does with no flag but the seed
    /// (checked against the CLI in `train::tests`), so the learner's
    /// measured base success applies; the two shards make the bits the same
    /// on any core count.
    #[test]
    fn quick_and_full_train_with_the_learners_defaults() {
        for p in [Preset::quick(), Preset::full()] {
            for seed in [0, 7] {
                let want = TrainConfig {
                    seed,
                    threads: 2,
                    ..TrainConfig::default()
                };
                assert_eq!(p.train_config(seed), want, "{}", p.name);
            }
        }
        let smoke = Preset::smoke().train_config(3);
        assert_eq!(
            (smoke.epochs, smoke.steps_per_epoch, smoke.seed),
            (2, Some(2), 3)
        );
    }

    #[test]
    fn fewer_rollouts_cap_the_ablation() {
        let p = Preset::full().with_rollouts(5);
        assert_eq!((p.rollouts, p.ablation_rollouts), (5, 5));
        let p = Preset::quick().with_rollouts(40);
        assert_eq!((p.rollouts, p.ablation_rollouts), (40, 20));
    }
}
