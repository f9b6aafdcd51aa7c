//! Resumable checkpoints: [`Trainer::save_checkpoint`] writes the model
//! files plus the trainer state (optimiser moments, sampler permutations,
//! cursors and RNG, history, data fingerprint); [`Trainer::resume`] reads
//! them back, checks them against the given sources and restores the state.

use std::path::Path;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::{History, TrainConfig, Trainer};
use crate::checkpoint::{self, Tensor, TRAINER_JSON, TRAINER_STATE};
use crate::data::Source;
use crate::mlp::Mlp;
use crate::Result;

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
struct RngState {
    seed_hex: String,
    stream: u64,
    word_pos: String,
}

impl RngState {
    fn of(rng: &ChaCha8Rng) -> Self {
        Self {
            seed_hex: rng.get_seed().iter().map(|b| format!("{b:02x}")).collect(),
            stream: rng.get_stream(),
            word_pos: rng.get_word_pos().to_string(),
        }
    }

    fn restore(&self) -> Option<ChaCha8Rng> {
        if self.seed_hex.len() != 64 {
            return None;
        }
        let mut seed = [0u8; 32];
        for (i, b) in seed.iter_mut().enumerate() {
            *b = u8::from_str_radix(self.seed_hex.get(2 * i..2 * i + 2)?, 16).ok()?;
        }
        let mut rng = ChaCha8Rng::from_seed(seed);
        rng.set_stream(self.stream);
        rng.set_word_pos(self.word_pos.parse().ok()?);
        Some(rng)
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub(super) struct SourceFingerprint {
    pub(super) name: String,
    pub(super) train_samples: usize,
    pub(super) val_samples: usize,
    pub(super) data_fnv1a64: String,
}

#[derive(Serialize, Deserialize)]
struct TrainerFile {
    format: String,
    format_version: u32,
    config: TrainConfig,
    step: u64,
    epoch: usize,
    adam_step: u64,
    rng: RngState,
    cursors: Vec<usize>,
    history: History,
    data: Vec<SourceFingerprint>,
    model_weights_fnv1a64: String,
    state_fnv1a64: String,
}

const TRAINER_FORMAT: &str = "space-policy-trainer";

impl Trainer {
    /// Write a resumable checkpoint into `dir`: the model files (loadable
    /// with [`MlpPolicy::load`](crate::MlpPolicy::load)) and the trainer state (see [`crate::checkpoint`]).
    pub fn save_checkpoint(&self, dir: impl AsRef<Path>) -> Result<()> {
        let dir = dir.as_ref();
        let model_hash = checkpoint::save_model(dir, &self.policy_meta(), &self.mlp)?;
        let spath = dir.join(TRAINER_STATE);
        let n = self.mlp.num_params();
        let mut tensors = vec![
            ("adam.m".to_string(), vec![n], Tensor::F32(&self.adam.m)),
            ("adam.v".to_string(), vec![n], Tensor::F32(&self.adam.v)),
        ];
        for (i, p) in self.perms.iter().enumerate() {
            tensors.push((format!("sampler.perm.{i}"), vec![p.len()], Tensor::U32(p)));
        }
        let mut md = std::collections::HashMap::new();
        md.insert(
            "space_policy_format".to_string(),
            TRAINER_FORMAT.to_string(),
        );
        let (bytes, state_hash) = checkpoint::to_safetensors(&tensors, md, &spath)?;
        checkpoint::write_atomic(&spath, &bytes)?;
        let file = TrainerFile {
            format: TRAINER_FORMAT.into(),
            format_version: checkpoint::FORMAT_VERSION,
            config: self.config.clone(),
            step: self.step,
            epoch: self.epoch,
            adam_step: self.adam.t,
            rng: RngState::of(&self.rng),
            cursors: self.cursors.clone(),
            history: self.history.clone(),
            data: self.fingerprint.clone(),
            model_weights_fnv1a64: model_hash,
            state_fnv1a64: state_hash,
        };
        let jpath = dir.join(TRAINER_JSON);
        let json = serde_json::to_vec_pretty(&file)
            .map_err(|e| checkpoint::corrupt(&jpath, e.to_string()))?;
        checkpoint::write_atomic(&jpath, &json)
    }

    /// Resume from a checkpoint written by [`Trainer::save_checkpoint`],
    /// with the same `sources` as the original run (checked against the
    /// recorded data fingerprint). Training then continues exactly as the
    /// uninterrupted run would have (bit-identical with the same thread count).
    pub fn resume(dir: impl AsRef<Path>, sources: Vec<Source>) -> Result<Self> {
        let dir = dir.as_ref();
        let jpath = dir.join(TRAINER_JSON);
        let spath = dir.join(TRAINER_STATE);
        let file = read_trainer_file(&jpath)?;
        let mut tr = Trainer::new(file.config.clone(), sources)?;
        tr.check_data(&file, &jpath)?;
        let mlp = tr.load_checked_model(dir, &file, &jpath)?;
        tr.restore_state(mlp.num_params(), &file, &spath, &jpath)?;
        if file.cursors.len() != tr.cursors.len()
            || file
                .cursors
                .iter()
                .zip(&tr.perms)
                .any(|(c, p)| *c > p.len())
        {
            return Err(checkpoint::corrupt(&jpath, "sampler cursors out of range"));
        }
        tr.rng = file
            .rng
            .restore()
            .ok_or_else(|| checkpoint::corrupt(&jpath, "bad sampler RNG state"))?;
        tr.mlp = mlp;
        tr.adam.t = file.adam_step;
        tr.cursors = file.cursors;
        tr.step = file.step;
        tr.epoch = file.epoch;
        tr.history = file.history;
        Ok(tr)
    }

    /// Check that the given sources give the data the checkpoint was
    /// trained on (number of sources and per-source fingerprint).
    fn check_data(&self, file: &TrainerFile, jpath: &Path) -> Result<()> {
        if self.fingerprint.len() != file.data.len() {
            return Err(checkpoint::mismatch(
                jpath,
                "number of sources",
                file.data.len(),
                self.fingerprint.len(),
            ));
        }
        for (now, then) in self.fingerprint.iter().zip(&file.data) {
            if now != then {
                return Err(checkpoint::mismatch(
                    jpath,
                    format!("training data of source `{}`", then.name),
                    format!("{then:?}"),
                    format!("{now:?}"),
                ));
            }
        }
        Ok(())
    }

    /// Load the checkpoint's model and check it against its recorded
    /// checksum, the network shape and the normalisers fitted on the sources.
    fn load_checked_model(&self, dir: &Path, file: &TrainerFile, jpath: &Path) -> Result<Mlp> {
        let (meta, mlp, hash) = checkpoint::load_model_with_hash(dir)?;
        let wpath = dir.join(checkpoint::MODEL_WEIGHTS);
        if hash != file.model_weights_fnv1a64 {
            return Err(checkpoint::mismatch(
                &wpath,
                format!("weights checksum recorded in {}", jpath.display()),
                &file.model_weights_fnv1a64,
                hash,
            ));
        }
        if mlp.config() != self.mlp.config() {
            return Err(checkpoint::mismatch(
                &wpath,
                "network shape",
                format!("{:?}", self.mlp.config()),
                format!("{:?}", mlp.config()),
            ));
        }
        if meta.obs_normalizer != self.obs_norm || meta.action_normalizer != self.act_norm {
            return Err(checkpoint::mismatch(
                &dir.join(checkpoint::MODEL_JSON),
                "normalisers",
                "those fitted on the given sources",
                "different statistics",
            ));
        }
        Ok(mlp)
    }

    /// Read the optimiser moments and sampler permutations (`n` parameters)
    /// into `self`, checking their shapes and recorded checksum.
    fn restore_state(
        &mut self,
        n: usize,
        file: &TrainerFile,
        spath: &Path,
        jpath: &Path,
    ) -> Result<()> {
        let sbytes = checkpoint::read(spath)?;
        let st = safetensors::SafeTensors::deserialize(&sbytes).map_err(|e| {
            checkpoint::corrupt(spath, format!("not a valid safetensors file: {e}"))
        })?;
        let mut all = Vec::new();
        let m = checkpoint::tensor_data(&st, spath, "adam.m", safetensors::Dtype::F32, &[n])?;
        let v = checkpoint::tensor_data(&st, spath, "adam.v", safetensors::Dtype::F32, &[n])?;
        all.extend_from_slice(m);
        all.extend_from_slice(v);
        checkpoint::read_f32(m, &mut self.adam.m);
        checkpoint::read_f32(v, &mut self.adam.v);
        for (i, p) in self.perms.iter_mut().enumerate() {
            let d = checkpoint::tensor_data(
                &st,
                spath,
                &format!("sampler.perm.{i}"),
                safetensors::Dtype::U32,
                &[p.len()],
            )?;
            all.extend_from_slice(d);
            let q = checkpoint::read_u32(d);
            if q.iter().any(|&x| x as usize >= q.len()) {
                return Err(checkpoint::corrupt(
                    spath,
                    format!("sampler.perm.{i} is not a permutation"),
                ));
            }
            *p = q;
        }
        let state_hash = checkpoint::fnv1a64(&all);
        if state_hash != file.state_fnv1a64 {
            return Err(checkpoint::mismatch(
                spath,
                format!("state checksum recorded in {}", jpath.display()),
                &file.state_fnv1a64,
                state_hash,
            ));
        }
        Ok(())
    }
}

/// Read the trainer metadata, checking its format and version first.
fn read_trainer_file(jpath: &Path) -> Result<TrainerFile> {
    let jbytes = checkpoint::read(jpath)?;
    let value: serde_json::Value = serde_json::from_slice(&jbytes)
        .map_err(|e| checkpoint::corrupt(jpath, format!("not valid JSON: {e}")))?;
    let format = value
        .get("format")
        .and_then(|v| v.as_str())
        .unwrap_or("<none>");
    if format != TRAINER_FORMAT {
        return Err(checkpoint::mismatch(
            jpath,
            "format",
            TRAINER_FORMAT,
            format,
        ));
    }
    let version = value
        .get("format_version")
        .and_then(|v| v.as_u64())
        .unwrap_or(0);
    if version != checkpoint::FORMAT_VERSION as u64 {
        return Err(checkpoint::mismatch(
            jpath,
            "format_version",
            checkpoint::FORMAT_VERSION,
            version,
        ));
    }
    let file: TrainerFile = serde_json::from_value(value)
        .map_err(|e| checkpoint::corrupt(jpath, format!("bad trainer metadata: {e}")))?;
    Ok(file)
}
