//! Checkpoints: weights in safetensors, everything else in JSON beside them.
//!
//! A checkpoint is a directory:
//!
//! | file | what |
//! |---|---|
//! | [`MODEL_WEIGHTS`] `model.safetensors` | the network, `F32`, tensors named as in the equivalent `torch.nn.Sequential` (`net.0.weight` `[out, in]`, …) |
//! | [`MODEL_JSON`] `model.json` | format version, [`PolicyMeta`] (network shape, horizon, target, rotation convention, feature layout, input layout with the dropped features, gripper head, normalisers, training metadata), `feature_names` (the network inputs, in input order), `observation_feature_names` (the full layout callers write) and a checksum of the weights |
//! | [`TRAINER_STATE`] `trainer.safetensors` | resume only: Adam's moments (`adam.m`, `adam.v`) and each source's sampling permutation (`sampler.perm.{i}`, `U32`) |
//! | [`TRAINER_JSON`] `trainer.json` | resume only: the training config, step and epoch, Adam's step count, the sampler's RNG state and cursors, the history, a fingerprint of the training data, checksums of both weight files |
//!
//! Every file is written to a temporary file in the same directory, synced
//! and renamed over the target, so a file is either the old or the new one.
//! Each JSON file, written after its safetensors file, carries the checksum
//! (FNV-1a 64) of that file's tensor data, so a crash between the two
//! renames, or files from two different runs, are reported as a mismatch
//! naming the file instead of loading silently.
//!
//! Loading from PyTorch:
//!
//! ```text
//! from safetensors.torch import load_file
//! net = torch.nn.Sequential(torch.nn.Linear(32, 256), torch.nn.ReLU(), ..., torch.nn.Linear(256, 112))
//! net.load_state_dict(load_file("model.safetensors"))
//! ```

use std::collections::HashMap;
use std::fs;
use std::path::{Path, PathBuf};

use safetensors::tensor::{Dtype, TensorView};
use safetensors::SafeTensors;
use serde::{Deserialize, Serialize};

use crate::mlp::Mlp;
use crate::policy::PolicyMeta;
use crate::{Error, Result};

/// File name of the network weights.
pub const MODEL_WEIGHTS: &str = "model.safetensors";
/// File name of the model metadata.
pub const MODEL_JSON: &str = "model.json";
/// File name of the trainer's tensor state.
pub const TRAINER_STATE: &str = "trainer.safetensors";
/// File name of the trainer's metadata.
pub const TRAINER_JSON: &str = "trainer.json";
/// Format name written into `model.json`.
pub const MODEL_FORMAT: &str = "space-policy-mlp";
/// Format version written into `model.json` and `trainer.json`. Version 2
/// records the input layout and the gripper head; `model.json` files of
/// version 1 still load (every feature in, regressed gripper), `trainer.json`
/// files must be of this version.
pub const FORMAT_VERSION: u32 = 2;
/// Oldest `model.json` format version that loads.
pub const MIN_MODEL_FORMAT_VERSION: u32 = 1;

#[derive(Serialize, Deserialize)]
struct ModelFile {
    format: String,
    format_version: u32,
    weights_file: String,
    weights_fnv1a64: String,
    num_params: usize,
    /// The network inputs' names, in input order (version 1: the full layout).
    #[serde(default)]
    feature_names: Vec<String>,
    /// The full observation layout's names (what callers write).
    #[serde(default)]
    observation_feature_names: Vec<String>,
    #[serde(flatten)]
    meta: PolicyMeta,
}

/// FNV-1a 64 of `bytes`, as 16 hex digits.
pub(crate) fn fnv1a64(bytes: &[u8]) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in bytes {
        h ^= *b as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    format!("{h:016x}")
}

pub(crate) fn f32_bytes(x: &[f32]) -> Vec<u8> {
    x.iter().flat_map(|v| v.to_le_bytes()).collect()
}

pub(crate) fn u32_bytes(x: &[u32]) -> Vec<u8> {
    x.iter().flat_map(|v| v.to_le_bytes()).collect()
}

/// Write `bytes` to `path` atomically: [`space_core::util::write_atomic`]
/// (a temporary file unique per call, sync, rename, directory sync).
pub(crate) fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    space_core::util::write_atomic(path, bytes).map_err(|e| match e {
        space_core::Error::Io { path, source } => Error::Io { path, source },
        other => other.into(),
    })
}

pub(crate) fn read(path: &Path) -> Result<Vec<u8>> {
    fs::read(path).map_err(|e| Error::io(path, e))
}

pub(crate) fn corrupt(path: &Path, reason: impl Into<String>) -> Error {
    Error::CorruptCheckpoint {
        path: path.to_path_buf(),
        reason: reason.into(),
    }
}

pub(crate) fn mismatch(
    path: &Path,
    what: impl Into<String>,
    expected: impl ToString,
    found: impl ToString,
) -> Error {
    Error::CheckpointMismatch {
        path: path.to_path_buf(),
        what: what.into(),
        expected: expected.to_string(),
        found: found.to_string(),
    }
}

/// A named tensor to serialise.
pub(crate) enum Tensor<'a> {
    F32(&'a [f32]),
    U32(&'a [u32]),
}

/// Serialise tensors (name, shape, data) to safetensors bytes; returns the
/// bytes and the checksum of the concatenated tensor data (in the given order).
pub(crate) fn to_safetensors(
    tensors: &[(String, Vec<usize>, Tensor<'_>)],
    metadata: HashMap<String, String>,
    path: &Path,
) -> Result<(Vec<u8>, String)> {
    let data: Vec<Vec<u8>> = tensors
        .iter()
        .map(|(_, _, t)| match t {
            Tensor::F32(x) => f32_bytes(x),
            Tensor::U32(x) => u32_bytes(x),
        })
        .collect();
    let all: Vec<u8> = data.iter().flatten().copied().collect();
    let views = tensors
        .iter()
        .zip(&data)
        .map(|((name, shape, t), d)| {
            let dt = match t {
                Tensor::F32(_) => Dtype::F32,
                Tensor::U32(_) => Dtype::U32,
            };
            TensorView::new(dt, shape.clone(), d)
                .map(|v| (name.clone(), v))
                .map_err(|e| corrupt(path, format!("tensor {name}: {e}")))
        })
        .collect::<Result<Vec<_>>>()?;
    let bytes =
        safetensors::serialize(views, Some(metadata)).map_err(|e| corrupt(path, e.to_string()))?;
    let bytes = with_sorted_metadata(&bytes).map_err(|e| corrupt(path, e))?;
    Ok((bytes, fnv1a64(&all)))
}

/// The same safetensors file with its `__metadata__` entries in key order.
/// `safetensors::serialize` writes them in a `HashMap`'s order, which
/// changes from run to run, so two runs with the same seed would write the
/// same tensors into files that differ; with the keys sorted the file's
/// bytes are a function of its contents. The tensor entries (already
/// sorted by `serialize`) and the data keep their order and offsets.
fn with_sorted_metadata(bytes: &[u8]) -> std::result::Result<Vec<u8>, String> {
    use serde_json::{Map, Value};
    const N_LEN: usize = 8;
    let short = || "shorter than its header length says".to_string();
    let n = u64::from_le_bytes(bytes.get(..N_LEN).ok_or_else(short)?.try_into().unwrap());
    let end = usize::try_from(n)
        .ok()
        .and_then(|n| n.checked_add(N_LEN))
        .filter(|&e| e <= bytes.len())
        .ok_or_else(short)?;
    let mut header: Map<String, Value> =
        serde_json::from_slice(&bytes[N_LEN..end]).map_err(|e| e.to_string())?;
    let mut out = Map::new();
    if let Some(Value::Object(md)) = header.remove("__metadata__") {
        let sorted: std::collections::BTreeMap<String, Value> = md.into_iter().collect();
        out.insert(
            "__metadata__".into(),
            Value::Object(sorted.into_iter().collect()),
        );
    }
    out.extend(header);
    let mut head = serde_json::to_vec(&out).map_err(|e| e.to_string())?;
    head.resize(head.len().next_multiple_of(N_LEN), b' ');
    let mut file = Vec::with_capacity(N_LEN + head.len() + bytes.len() - end);
    file.extend_from_slice(&(head.len() as u64).to_le_bytes());
    file.extend_from_slice(&head);
    file.extend_from_slice(&bytes[end..]);
    Ok(file)
}

/// Read one tensor of a parsed safetensors file, checking dtype and shape.
pub(crate) fn tensor_data<'a>(
    st: &SafeTensors<'a>,
    path: &Path,
    name: &str,
    dtype: Dtype,
    shape: &[usize],
) -> Result<&'a [u8]> {
    let t = st.tensor(name).map_err(|_| {
        mismatch(
            path,
            "tensors",
            format!("a tensor named `{name}`"),
            format!("names {:?}", sorted_names(st)),
        )
    })?;
    if t.dtype() != dtype {
        return Err(mismatch(
            path,
            format!("dtype of `{name}`"),
            format!("{dtype:?}"),
            format!("{:?}", t.dtype()),
        ));
    }
    if t.shape() != shape {
        return Err(mismatch(
            path,
            format!("shape of `{name}`"),
            format!("{shape:?}"),
            format!("{:?}", t.shape()),
        ));
    }
    Ok(t.data())
}

fn sorted_names(st: &SafeTensors<'_>) -> Vec<String> {
    let mut v: Vec<String> = st.names().into_iter().map(String::from).collect();
    v.sort();
    v
}

pub(crate) fn read_f32(bytes: &[u8], out: &mut [f32]) {
    for (o, c) in out.iter_mut().zip(bytes.chunks_exact(4)) {
        *o = f32::from_le_bytes([c[0], c[1], c[2], c[3]]);
    }
}

pub(crate) fn read_u32(bytes: &[u8]) -> Vec<u32> {
    bytes
        .chunks_exact(4)
        .map(|c| u32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect()
}

pub(crate) fn model_paths(dir: &Path) -> (PathBuf, PathBuf) {
    (dir.join(MODEL_WEIGHTS), dir.join(MODEL_JSON))
}

/// Write the model files; returns the weights checksum.
pub(crate) fn save_model(dir: &Path, meta: &PolicyMeta, mlp: &Mlp) -> Result<String> {
    fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let (wpath, jpath) = model_paths(dir);
    let tensors: Vec<_> = mlp
        .tensors()
        .iter()
        .map(|t| {
            (
                t.name.clone(),
                t.shape.clone(),
                Tensor::F32(&mlp.params()[t.range()]),
            )
        })
        .collect();
    let mut md = HashMap::new();
    md.insert("format".to_string(), "pt".to_string());
    md.insert("space_policy_format".to_string(), MODEL_FORMAT.to_string());
    md.insert(
        "space_policy_format_version".to_string(),
        FORMAT_VERSION.to_string(),
    );
    md.insert("architecture".to_string(), architecture(meta));
    let (bytes, hash) = to_safetensors(&tensors, md, &wpath)?;
    write_atomic(&wpath, &bytes)?;
    let file = ModelFile {
        format: MODEL_FORMAT.into(),
        format_version: FORMAT_VERSION,
        weights_file: MODEL_WEIGHTS.into(),
        weights_fnv1a64: hash.clone(),
        num_params: mlp.num_params(),
        feature_names: meta.input_names(),
        observation_feature_names: meta.features.names(),
        meta: meta.clone(),
    };
    let json = serde_json::to_vec_pretty(&file).map_err(|e| corrupt(&jpath, e.to_string()))?;
    write_atomic(&jpath, &json)?;
    Ok(hash)
}

fn architecture(meta: &PolicyMeta) -> String {
    let c = &meta.mlp;
    let mut parts = Vec::new();
    let mut n_in = c.input_dim;
    for &n in &c.hidden {
        parts.push(format!("Linear({n_in}, {n})"));
        if c.layer_norm {
            parts.push(format!("LayerNorm({n})"));
        }
        parts.push(c.activation.torch_name().to_string());
        n_in = n;
    }
    parts.push(format!("Linear({n_in}, {})", c.output_dim));
    format!("Sequential({})", parts.join(", "))
}

/// Read the model files; returns the metadata, the network and the weights checksum.
pub(crate) fn load_model_with_hash(dir: &Path) -> Result<(PolicyMeta, Mlp, String)> {
    let (wpath, jpath) = model_paths(dir);
    let jbytes = read(&jpath)?;
    let value: serde_json::Value = serde_json::from_slice(&jbytes)
        .map_err(|e| corrupt(&jpath, format!("not valid JSON: {e}")))?;
    let format = value
        .get("format")
        .and_then(|v| v.as_str())
        .unwrap_or("<none>");
    if format != MODEL_FORMAT {
        return Err(mismatch(&jpath, "format", MODEL_FORMAT, format));
    }
    let version = value
        .get("format_version")
        .and_then(|v| v.as_u64())
        .unwrap_or(0);
    if !(MIN_MODEL_FORMAT_VERSION as u64..=FORMAT_VERSION as u64).contains(&version) {
        return Err(mismatch(
            &jpath,
            "format_version",
            format!("{MIN_MODEL_FORMAT_VERSION} to {FORMAT_VERSION}"),
            version,
        ));
    }
    let file: ModelFile = serde_json::from_value(value)
        .map_err(|e| corrupt(&jpath, format!("bad model metadata: {e}")))?;
    file.meta
        .validate()
        .map_err(|e| corrupt(&jpath, e.to_string()))?;
    let mut mlp = Mlp::zeros(file.meta.mlp.clone()).map_err(|e| corrupt(&jpath, e.to_string()))?;
    if file.num_params != mlp.num_params() {
        return Err(mismatch(
            &jpath,
            "num_params",
            mlp.num_params(),
            file.num_params,
        ));
    }
    let wbytes = read(&wpath)?;
    let st = SafeTensors::deserialize(&wbytes)
        .map_err(|e| corrupt(&wpath, format!("not a valid safetensors file: {e}")))?;
    if st.len() != mlp.tensors().len() {
        return Err(mismatch(
            &wpath,
            "tensor count",
            mlp.tensors().len(),
            format!("{} ({:?})", st.len(), sorted_names(&st)),
        ));
    }
    let mut all = Vec::with_capacity(mlp.num_params() * 4);
    for t in mlp.tensors().to_vec() {
        let data = tensor_data(&st, &wpath, &t.name, Dtype::F32, &t.shape)?;
        all.extend_from_slice(data);
        read_f32(data, &mut mlp.params_mut()[t.range()]);
    }
    let hash = fnv1a64(&all);
    if hash != file.weights_fnv1a64 {
        return Err(mismatch(
            &wpath,
            format!("weights checksum recorded in {}", jpath.display()),
            &file.weights_fnv1a64,
            &hash,
        ));
    }
    if !mlp.params().iter().all(|v| v.is_finite()) {
        return Err(corrupt(&wpath, "non-finite weights"));
    }
    Ok((file.meta, mlp, hash))
}

/// Read the model files.
pub(crate) fn load_model(dir: &Path) -> Result<(PolicyMeta, Mlp)> {
    load_model_with_hash(dir).map(|(m, n, _)| (m, n))
}
