//! The cache of `space reproduce` under `OUT/cache/`: every dataset,
//! checkpoint, evaluation and replay measurement is stored with the
//! configuration that made it and reused only when that configuration is
//! the same, so a killed run resumes where it stopped and a finished one
//! re-renders its report in seconds. Files are written atomically.
//!
//! | what | file | reused when |
//! |---|---|---|
//! | dataset | `data/KEY/episodes.mcap` + `config.json` | same [`RecordConfig`] (any thread count: [`dataset_key`]) |
//! | checkpoint | `models/KEY-sSEED/model/` + `config.json` | same sources and [`TrainConfig`] ([`model_key`]) |
//! | evaluation | `evals/KEY.json` | same checkpoint path and [`EvalSetting`] |
//! | measurement | `NAME.json` | the experiment's own key ([`Cache::load`]) |

use crate::engine::{self, EvalOutcome, EvalSetting, Shard, SimPolicy};
use crate::output::write_json;
use anyhow::Result;
use serde::{de::DeserializeOwned, Deserialize, Serialize};
use space_core::dataset::read_episodes;
use space_core::ActionTarget;
use space_policy::{Source as TrainSource, TrainConfig, Trainer};
use space_sim::tasks::record::{record, RecordConfig};
use std::path::{Path, PathBuf};

/// One training source of a cached checkpoint.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct SourceSpec {
    /// The dataset (`episodes.mcap`).
    pub dataset: PathBuf,
    /// Δp or command targets.
    pub target: ActionTarget,
    /// Zero the absolute TCP pose (proprio masking).
    pub mask: bool,
}

impl SourceSpec {
    /// `dataset` with `target` labels, proprio-masked when `mask`.
    pub fn new(dataset: &Path, target: ActionTarget, mask: bool) -> Self {
        Self {
            dataset: dataset.to_path_buf(),
            target,
            mask,
        }
    }
}

/// The cache folder of one output folder (see the [module docs](self)).
#[derive(Clone, Debug)]
pub struct Cache {
    dir: PathBuf,
    threads: usize,
}

/// A cached evaluation: the checkpoint it evaluated and its outcome (whose
/// setting is the rest of the key).
#[derive(Serialize, Deserialize)]
struct CachedEval {
    model: PathBuf,
    outcome: EvalOutcome,
}

/// What a dataset's cache entry is keyed by: its configuration without the
/// thread count (recording is deterministic for any count).
pub fn dataset_key(config: &RecordConfig) -> RecordConfig {
    RecordConfig {
        threads: 0,
        ..config.clone()
    }
}

/// What a checkpoint's cache entry is keyed by: its sources, the
/// training configuration (its shard count, `threads`, included: training
/// is bit-identical for a given count only) and the version of the rules
/// that choose the network inputs ([`space_policy::features::INPUT_RULES`]).
/// A dataset inside the cache folder `cache_dir` is named by its path
/// relative to it, so a cache that is moved or copied elsewhere still hits.
pub fn model_key(
    sources: &[SourceSpec],
    config: &TrainConfig,
    cache_dir: &Path,
) -> serde_json::Value {
    let sources: Vec<SourceSpec> = sources
        .iter()
        .map(|s| SourceSpec {
            dataset: within(cache_dir, &s.dataset).to_path_buf(),
            ..s.clone()
        })
        .collect();
    serde_json::json!({
        "sources": sources,
        "config": config,
        "input_rules": space_policy::features::INPUT_RULES,
    })
}

/// `path` relative to `dir` when it lies inside it, else `path`.
fn within<'a>(dir: &Path, path: &'a Path) -> &'a Path {
    path.strip_prefix(dir).unwrap_or(path)
}

/// Whether `cached` is the evaluation of `model` under `setting` (`model`
/// named relative to the cache folder `dir` when inside it, as stored).
fn eval_hit(cached: &CachedEval, dir: &Path, model: &Path, setting: &EvalSetting) -> Result<bool> {
    Ok(cached.model == within(dir, model)
        && serde_json::to_value(&cached.outcome.setting)? == serde_json::to_value(setting)?)
}

impl Cache {
    /// The cache of output folder `out` (`out/cache`); datasets are recorded
    /// with `threads` workers (models train on the caller's pool).
    pub fn new(out: &Path, threads: usize) -> Self {
        Self {
            dir: out.join("cache"),
            threads,
        }
    }

    /// The cache in folder `dir`; datasets are recorded with `threads`
    /// workers (models train on the caller's pool).
    pub fn in_dir(dir: &Path, threads: usize) -> Self {
        Self {
            dir: dir.to_path_buf(),
            threads,
        }
    }

    /// The cache folder.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// A measurement stored under `name` (e.g. `replay.json`), if any and
    /// readable as a `T`.
    pub fn load<T: DeserializeOwned>(&self, name: &str) -> Option<T> {
        let text = std::fs::read_to_string(self.dir.join(name)).ok()?;
        serde_json::from_str(&text).ok()
    }

    /// Store a measurement under `name`.
    pub fn store<T: Serialize>(&self, name: &str, value: &T) -> Result<()> {
        write_json(&self.dir.join(name), value)
    }

    /// Record (or reuse) the dataset `key`; `status` hears what is done.
    pub fn dataset(
        &self,
        key: &str,
        config: RecordConfig,
        status: &dyn Fn(&str),
    ) -> Result<PathBuf> {
        let dir = self.dir.join("data").join(key);
        let file = dir.join("episodes.mcap");
        let cfg = dir.join("config.json");
        let config = RecordConfig {
            threads: self.threads,
            ..config
        };
        let key_cfg = dataset_key(&config);
        if file.exists() && self.load_abs::<RecordConfig>(&cfg).as_ref() == Some(&key_cfg) {
            return Ok(file);
        }
        status(&format!("recording {key}"));
        let (episodes, stats) = record(&config)?;
        if episodes.len() < config.episodes {
            anyhow::bail!(
                "recording {key}: the expert succeeded on {} of {} attempts only",
                stats.succeeded,
                stats.attempted
            );
        }
        std::fs::create_dir_all(&dir)?;
        space_core::dataset::write_episodes(&file, &episodes)?;
        write_json(&cfg, &key_cfg)?;
        Ok(file)
    }

    /// Train (or reuse) the checkpoint `key` from `sources` with `config`.
    /// Its shards (`config.threads`) run on the rayon pool this is called
    /// in ([`Trainer::on_caller_pool`]), so trainings started together in
    /// one pool share its threads; the bits depend on the shard count, not
    /// on the pool's size.
    pub fn model(
        &self,
        key: &str,
        sources: &[SourceSpec],
        config: TrainConfig,
        status: &dyn Fn(&str),
    ) -> Result<PathBuf> {
        let seed = config.seed;
        let dir = self.dir.join("models").join(format!("{key}-s{seed}"));
        let model = dir.join("model");
        let cfg_path = dir.join("config.json");
        let key_json = model_key(sources, &config, &self.dir);
        if model.join("model.json").exists()
            && self.load_abs::<serde_json::Value>(&cfg_path).as_ref() == Some(&key_json)
        {
            return Ok(model);
        }
        status(&format!("training {key} (seed {seed})"));
        let mut train_sources = Vec::new();
        for s in sources {
            let eps = read_episodes(&s.dataset)?;
            let name = s
                .dataset
                .parent()
                .and_then(|p| p.file_name())
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default();
            train_sources.push(
                TrainSource::new(name, eps)
                    .with_target(s.target)
                    .with_proprio_mask(s.mask),
            );
        }
        let mut trainer = Trainer::new(config, train_sources)?.on_caller_pool();
        trainer.train()?;
        std::fs::create_dir_all(&dir)?;
        trainer.save_checkpoint(&model)?;
        write_json(&cfg_path, &key_json)?;
        Ok(model)
    }

    /// Evaluate (or reuse the evaluation of) `model` under `setting`, on
    /// `pool`'s workers.
    pub fn eval(
        &self,
        key: &str,
        model: &Path,
        setting: &EvalSetting,
        pool: &rayon::ThreadPool,
        status: &dyn Fn(&str),
    ) -> Result<EvalOutcome> {
        let name = format!("evals/{key}.json");
        if let Some(c) = self.load::<CachedEval>(&name) {
            if eval_hit(&c, &self.dir, model, setting)? {
                return Ok(c.outcome);
            }
        }
        status(&format!("evaluating {key}"));
        let policy = SimPolicy::load(model)?;
        let outcome =
            pool.install(|| engine::evaluate(setting, &policy, Shard::default(), &|| {}))?;
        self.store(
            &name,
            &CachedEval {
                model: within(&self.dir, model).to_path_buf(),
                outcome: outcome.clone(),
            },
        )?;
        Ok(outcome)
    }

    fn load_abs<T: DeserializeOwned>(&self, path: &Path) -> Option<T> {
        let text = std::fs::read_to_string(path).ok()?;
        serde_json::from_str(&text).ok()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use space_sim::tasks::record::Source;
    use space_sim::tasks::{TaskConfig, TaskKind};

    fn record_config(seed: u64, threads: usize) -> RecordConfig {
        RecordConfig {
            task: TaskConfig::new(TaskKind::PnpBox),
            source: Source::Fr3,
            episodes: 3,
            seed,
            threads,
            ..Default::default()
        }
    }

    #[test]
    fn a_dataset_key_ignores_the_thread_count_but_not_the_seed() {
        assert_eq!(
            dataset_key(&record_config(1, 2)),
            dataset_key(&record_config(1, 16))
        );
        assert_ne!(
            dataset_key(&record_config(1, 2)),
            dataset_key(&record_config(2, 2))
        );
    }

    #[test]
    fn a_model_key_changes_with_the_sources_and_the_training_budget() {
        let a = [SourceSpec::new(
            Path::new("d/x.mcap"),
            ActionTarget::StateDelta,
            false,
        )];
        let b = [SourceSpec::new(
            Path::new("d/x.mcap"),
            ActionTarget::Command,
            false,
        )];
        let c = [SourceSpec::new(
            Path::new("d/x.mcap"),
            ActionTarget::StateDelta,
            true,
        )];
        let cfg = TrainConfig::default();
        let longer = TrainConfig {
            epochs: cfg.epochs + 1,
            ..cfg.clone()
        };
        let key = |s: &[SourceSpec], c: &TrainConfig| model_key(s, c, Path::new("cache"));
        assert_eq!(key(&a, &cfg), key(&a, &cfg.clone()));
        assert_ne!(key(&a, &cfg), key(&b, &cfg));
        assert_ne!(key(&a, &cfg), key(&c, &cfg));
        assert_ne!(key(&a, &cfg), key(&a, &longer));
    }

    #[test]
    fn a_moved_cache_keeps_its_model_keys() {
        let cfg = TrainConfig::default();
        let src = |root: &str| {
            [SourceSpec::new(
                &Path::new(root).join("cache/data/fr3-stack/episodes.mcap"),
                ActionTarget::StateDelta,
                true,
            )]
        };
        let (a, b) = (Path::new("/tmp/one/cache"), Path::new("/srv/two/cache"));
        assert_eq!(
            model_key(&src("/tmp/one"), &cfg, a),
            model_key(&src("/srv/two"), &cfg, b)
        );
        // A dataset outside the cache keeps its whole path.
        let outside = [SourceSpec::new(
            Path::new("/data/fr3/episodes.mcap"),
            ActionTarget::StateDelta,
            false,
        )];
        let k = model_key(&outside, &cfg, a);
        assert_eq!(k["sources"][0]["dataset"], "/data/fr3/episodes.mcap");
        assert_ne!(
            model_key(&src("/tmp/one"), &cfg, a),
            model_key(&src("/tmp/one"), &cfg, b)
        );
    }

    #[test]
    fn measurements_round_trip_and_a_missing_or_foreign_file_is_a_miss() {
        let dir = tempfile::tempdir().unwrap();
        let cache = Cache::new(dir.path(), 1);
        assert_eq!(cache.dir(), dir.path().join("cache"));
        assert!(cache.load::<(usize, u64)>("x.json").is_none());
        cache.store("x.json", &(3usize, 7u64)).unwrap();
        assert_eq!(cache.load::<(usize, u64)>("x.json"), Some((3, 7)));
        assert!(cache.load::<Vec<String>>("x.json").is_none());
    }

    #[test]
    fn an_evaluation_is_reused_only_for_the_same_checkpoint_and_setting() {
        let dir = tempfile::tempdir().unwrap();
        let cache = Cache::new(dir.path(), 1);
        let setting = crate::experiments::tests::fr3_setting();
        let outcome = EvalOutcome {
            setting: setting.clone(),
            calibration: None,
            indices: vec![],
            outcomes: vec![],
        };
        let cached = CachedEval {
            model: "m/a".into(),
            outcome,
        };
        let here = Path::new("/x/cache");
        assert!(eval_hit(&cached, here, Path::new("m/a"), &setting).unwrap());
        assert!(!eval_hit(&cached, here, Path::new("m/b"), &setting).unwrap());
        let mut other = setting.clone();
        other.rollouts += 1;
        assert!(!eval_hit(&cached, here, Path::new("m/a"), &other).unwrap());
        // A model inside the cache is named relative to it, wherever it lies.
        assert!(eval_hit(&cached, here, Path::new("/x/cache/m/a"), &setting).unwrap());
        assert!(eval_hit(
            &cached,
            Path::new("/y/cache"),
            Path::new("/y/cache/m/a"),
            &setting
        )
        .unwrap());
        // A hit is served from the file, without loading any checkpoint.
        cache.store("evals/k.json", &cached).unwrap();
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap();
        let got = cache
            .eval("k", Path::new("m/a"), &setting, &pool, &|_| {
                panic!("no work")
            })
            .unwrap();
        assert_eq!(got.setting.rollouts, setting.rollouts);
    }
}
