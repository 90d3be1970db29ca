//! Policy checkpoints: a safetensors file of named f32 arrays and a JSON manifest beside it.
//!
//! Layout (agreed with the backend-free inference, `inference.rs`):
//! - `policy.safetensors`: `actor.{i}.weight` (shape `[out, in]`) and `actor.{i}.bias`
//!   (`[out]`), `i = 0..L-1`, ReLU after every hidden layer and tanh after the last (actions
//!   in `[-1, 1]`): PyTorch's `nn.Sequential(Linear, ReLU, ..., Linear, Tanh)` state dict
//!   without the activation indices. Other networks sit under other prefixes (`critic.{j}.{i}.*`
//!   for the Q networks on `[obs, action]`, `sac.log_std.*` for SAC's log-std head,
//!   `prophet.actor.*` for PAC's prophet set). The header's metadata holds `format = "pt"`, as
//!   `safetensors.torch.save_file` writes it, so `safetensors.torch.load_file` reads the file.
//! - `policy.json`: [`PolicyManifest`], the dimensions, hidden widths, the environment's
//!   configuration, the algorithm, the seed and the training steps.
//!
//! Writing and reading need no libtorch; turning a learner into arrays needs the `train` feature.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use safetensors::{tensor::TensorView, Dtype, SafeTensors};
use serde::{Deserialize, Serialize};

/// File name of the weights inside a checkpoint directory.
pub const WEIGHTS_FILE: &str = "policy.safetensors";
/// File name of the manifest inside a checkpoint directory.
pub const MANIFEST_FILE: &str = "policy.json";

/// What a checkpoint's weights are and where they came from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PolicyManifest {
    pub observation_dim: usize,
    pub action_dim: usize,
    /// Hidden layer widths of the actor.
    pub hidden: Vec<usize>,
    /// The environment's configuration (the `EnvConfig` as JSON; `null` for environments
    /// without one).
    pub env: serde_json::Value,
    /// The learner, e.g. "td3" or "td3_pac".
    pub algo: String,
    pub seed: u64,
    /// Environment steps trained.
    pub steps: u64,
    /// The robot's kinematics (`None`: not recorded, as in checkpoints before session 6).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub robot: Option<crate::robot_signature::RobotSignature>,
}

/// One named f32 array, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct NamedArray {
    pub name: String,
    pub shape: Vec<usize>,
    pub data: Vec<f32>,
}

/// Why a checkpoint could not be written or read.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum CheckpointError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: not a valid safetensors file: {message}")]
    Safetensors { path: PathBuf, message: String },
    #[error("{path}: {source}")]
    Manifest {
        path: PathBuf,
        source: serde_json::Error,
    },
    #[error("{path}: tensor {name} is {dtype}, expected F32")]
    NotF32 {
        path: PathBuf,
        name: String,
        dtype: String,
    },
    #[error("array {name} has shape {shape:?} but {len} values")]
    ShapeMismatch {
        name: String,
        shape: Vec<usize>,
        len: usize,
    },
}

impl CheckpointError {
    pub fn kind(&self) -> &'static str {
        match self {
            CheckpointError::Io { .. } => "io",
            CheckpointError::Safetensors { .. } => "safetensors",
            CheckpointError::Manifest { .. } => "manifest",
            CheckpointError::NotF32 { .. } => "not_f32",
            CheckpointError::ShapeMismatch { .. } => "shape_mismatch",
        }
    }
}

fn io_error(path: &Path) -> impl FnOnce(std::io::Error) -> CheckpointError + '_ {
    move |source| CheckpointError::Io {
        path: path.to_owned(),
        source,
    }
}

/// Writes `dir/policy.safetensors` and `dir/policy.json` (creating `dir`).
pub fn write_checkpoint(
    dir: &Path,
    arrays: &[NamedArray],
    manifest: &PolicyManifest,
) -> Result<(), CheckpointError> {
    std::fs::create_dir_all(dir).map_err(io_error(dir))?;
    let bytes: Vec<Vec<u8>> = arrays
        .iter()
        .map(|a| {
            if a.shape.iter().product::<usize>() != a.data.len() {
                return Err(CheckpointError::ShapeMismatch {
                    name: a.name.clone(),
                    shape: a.shape.clone(),
                    len: a.data.len(),
                });
            }
            Ok(a.data.iter().flat_map(|v| v.to_le_bytes()).collect())
        })
        .collect::<Result<_, _>>()?;
    let weights = dir.join(WEIGHTS_FILE);
    let views = arrays
        .iter()
        .zip(&bytes)
        .map(|(a, b)| {
            TensorView::new(Dtype::F32, a.shape.clone(), b)
                .map(|v| (a.name.clone(), v))
                .map_err(|e| CheckpointError::Safetensors {
                    path: weights.clone(),
                    message: e.to_string(),
                })
        })
        .collect::<Result<Vec<_>, _>>()?;
    let metadata = HashMap::from([("format".to_owned(), "pt".to_owned())]);
    safetensors::serialize_to_file(views, Some(metadata), &weights).map_err(|e| {
        CheckpointError::Safetensors {
            path: weights.clone(),
            message: e.to_string(),
        }
    })?;
    let manifest_path = dir.join(MANIFEST_FILE);
    let json =
        serde_json::to_string_pretty(manifest).map_err(|source| CheckpointError::Manifest {
            path: manifest_path.clone(),
            source,
        })?;
    std::fs::write(&manifest_path, json + "\n").map_err(io_error(&manifest_path))
}

/// Every array of a safetensors file, sorted by name (f32 only).
pub fn read_arrays(path: &Path) -> Result<Vec<NamedArray>, CheckpointError> {
    let buffer = std::fs::read(path).map_err(io_error(path))?;
    let file = SafeTensors::deserialize(&buffer).map_err(|e| CheckpointError::Safetensors {
        path: path.to_owned(),
        message: e.to_string(),
    })?;
    let mut arrays = file
        .tensors()
        .into_iter()
        .map(|(name, view)| {
            if view.dtype() != Dtype::F32 {
                return Err(CheckpointError::NotF32 {
                    path: path.to_owned(),
                    name,
                    dtype: format!("{:?}", view.dtype()),
                });
            }
            let data = view
                .data()
                .chunks_exact(4)
                .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                .collect();
            Ok(NamedArray {
                name,
                shape: view.shape().to_vec(),
                data,
            })
        })
        .collect::<Result<Vec<_>, _>>()?;
    arrays.sort_by(|a, b| a.name.cmp(&b.name));
    Ok(arrays)
}

/// Reads `dir/policy.json`.
pub fn read_manifest(dir: &Path) -> Result<PolicyManifest, CheckpointError> {
    let path = dir.join(MANIFEST_FILE);
    let text = std::fs::read_to_string(&path).map_err(io_error(&path))?;
    serde_json::from_str(&text).map_err(|source| CheckpointError::Manifest { path, source })
}

/// A learner's parameters as arrays, by checkpoint name.
#[cfg(feature = "train")]
pub fn learner_arrays(learner: &dyn crate::algo::Learner) -> Vec<NamedArray> {
    learner
        .named_tensors()
        .into_iter()
        .map(|(name, t)| tensor_array(name, &t))
        .collect()
}

/// One tensor as a [`NamedArray`] (copied to f32, row-major).
#[cfg(feature = "train")]
pub fn tensor_array(name: String, t: &tch::Tensor) -> NamedArray {
    let shape = t.size().iter().map(|&d| d as usize).collect();
    let flat = t.detach().to_kind(tch::Kind::Float).contiguous().view([-1]);
    let data = Vec::<f32>::try_from(&flat).expect("a float tensor converts to Vec<f32>");
    NamedArray { name, shape, data }
}
