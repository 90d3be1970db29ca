//! Backend-free inference: a trained actor's forward pass in plain Rust (f32), no libtorch, so
//! that the planner and the service run policies without the `train` feature.
//!
//! # Checkpoint layout (agreed with the learners, `checkpoint.rs`)
//! A safetensors file with f32 tensors `actor.{i}.weight` (shape `[out, in]`, PyTorch's
//! `nn.Linear` layout) and `actor.{i}.bias` (`[out]`), `i = 0..L-1`; ReLU after every hidden
//! layer, tanh after the last (actions in [-1, 1]). Beside it, `policy.json` with
//! `observation_dim`, `action_dim`, `hidden`, `env` (the [`EnvConfig`] as JSON, or null),
//! `algo`, `seed`, `steps`. An optional `actor.prior.weight` `P` (`[action_dim,
//! observation_dim]`) with `actor.prior.speed` `k` (`[1]`) is the fixed action prior
//! (`crate::prior`): `atanh(k u / max(1, |u|_inf))`, `u = P s`, is added to the last layer's
//! output before the tanh. Other networks in the same file (`critic.`, `prophet.actor.`, ...)
//! are ignored unless their prefix is asked for ([`Actor::from_safetensors`]).
//!
//! # Performance
//! Each layer keeps its weights transposed in blocks of [`BLOCK`] outputs (`[out/BLOCK][in]
//! [BLOCK]`, zero-padded), so the inner loop is `acc[k] += x_i * w[i][k]` over a fixed-size
//! array: independent lanes the compiler turns into SIMD multiply-adds with the accumulators in
//! registers, and contiguous weight loads. Sums run over the inputs in order, starting from the
//! bias. The forward pass is compiled twice ([`multiversion`]): for the baseline target (SSE2
//! on x86-64; any other architecture) and for x86-64 with AVX2 and FMA, where the sums are fused
//! multiply-adds (one rounding per term instead of two, same order); the build is chosen at run
//! time on the first call, so one binary runs on any x86-64 and uses AVX2/FMA where present.
//! See docs/PERFORMANCE.md for the measured time of a 64-256-256-6 actor.

use std::path::{Path, PathBuf};

use multiversion::multiversion;
use multiversion::target::match_target;
use safetensors::{Dtype, SafeTensors};
use serde::Deserialize;

use crate::env::EnvConfig;

/// Outputs computed together by one pass over a layer's inputs.
pub const BLOCK: usize = 32;

/// Name of the weights file inside a checkpoint directory.
pub const WEIGHTS_FILE: &str = "policy.safetensors";
/// Name of the manifest beside it.
pub const MANIFEST_FILE: &str = "policy.json";

/// Why an actor could not be loaded or built.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum InferenceError {
    #[error("{path}: {message}")]
    Io { path: PathBuf, message: String },
    #[error("{path}: not a valid safetensors file: {message}")]
    Safetensors { path: PathBuf, message: String },
    #[error("{path}: {message}")]
    Manifest { path: PathBuf, message: String },
    #[error("no tensor {name} (an actor needs {prefix}0.weight and {prefix}0.bias at least)")]
    MissingTensor { name: String, prefix: String },
    #[error("tensor {name} is {dtype}, expected F32")]
    NotF32 { name: String, dtype: String },
    #[error("tensor {name} has shape {got:?}, expected {expected}")]
    Shape {
        name: String,
        got: Vec<usize>,
        expected: String,
    },
    #[error("tensor {name} holds a non-finite value at {index}")]
    NotFinite { name: String, index: usize },
    #[error("the manifest says {what} = {manifest}, the weights say {weights}")]
    ManifestMismatch {
        what: &'static str,
        manifest: String,
        weights: String,
    },
}

impl InferenceError {
    /// A short machine-readable name of the error kind.
    pub fn kind(&self) -> &'static str {
        match self {
            InferenceError::Io { .. } => "io",
            InferenceError::Safetensors { .. } => "safetensors",
            InferenceError::Manifest { .. } => "manifest",
            InferenceError::MissingTensor { .. } => "missing_tensor",
            InferenceError::NotF32 { .. } => "not_f32",
            InferenceError::Shape { .. } => "shape",
            InferenceError::NotFinite { .. } => "not_finite",
            InferenceError::ManifestMismatch { .. } => "manifest_mismatch",
        }
    }
}

/// One fully connected layer, `y = W x + b`, stored blocked and transposed (module doc).
#[derive(Debug, Clone, PartialEq)]
pub struct Dense {
    inputs: usize,
    outputs: usize,
    /// `[outputs.div_ceil(BLOCK)][inputs][BLOCK]`, zero-padded.
    weights: Vec<f32>,
    /// `[outputs.div_ceil(BLOCK) * BLOCK]`, zero-padded.
    bias: Vec<f32>,
}

impl Dense {
    /// A layer from PyTorch's layout: `weight` row-major `[outputs][inputs]`, `bias` `[outputs]`.
    ///
    /// # Panics
    /// When the lengths do not match `inputs` and `outputs`.
    pub fn from_rows(inputs: usize, outputs: usize, weight: &[f32], bias: &[f32]) -> Self {
        assert_eq!(weight.len(), inputs * outputs, "weight length");
        assert_eq!(bias.len(), outputs, "bias length");
        let blocks = outputs.div_ceil(BLOCK);
        let mut weights = vec![0.0; blocks * inputs * BLOCK];
        let mut padded = vec![0.0; blocks * BLOCK];
        for o in 0..outputs {
            let (blk, k) = (o / BLOCK, o % BLOCK);
            for i in 0..inputs {
                weights[(blk * inputs + i) * BLOCK + k] = weight[o * inputs + i];
            }
            padded[o] = bias[o];
        }
        Dense {
            inputs,
            outputs,
            weights,
            bias: padded,
        }
    }

    pub fn inputs(&self) -> usize {
        self.inputs
    }

    pub fn outputs(&self) -> usize {
        self.outputs
    }

    /// `y = W x + b` (`x.len() == inputs`, `y.len() == outputs`), portable build (the
    /// baseline target's instructions; SSE2 on x86-64).
    pub fn forward(&self, x: &[f32], y: &mut [f32]) {
        self.forward_kernel::<false>(x, y);
    }

    /// The kernel of [`forward`](Self::forward). `FUSED` sums with `f32::mul_add` (one
    /// rounding per term instead of two): only instantiated where FMA instructions are
    /// enabled, elsewhere `mul_add` would be a slow library call. Inlined into each
    /// multiversioned caller so that it is compiled with that caller's target features.
    #[inline(always)]
    fn forward_kernel<const FUSED: bool>(&self, x: &[f32], y: &mut [f32]) {
        assert_eq!(x.len(), self.inputs, "layer input length");
        assert_eq!(y.len(), self.outputs, "layer output length");
        let block_len = self.inputs * BLOCK;
        for (blk, (w, b)) in self
            .weights
            .chunks_exact(block_len)
            .zip(self.bias.chunks_exact(BLOCK))
            .enumerate()
        {
            let mut acc = [[0.0f32; LANES]; BLOCK / LANES];
            for (a, b) in acc.iter_mut().zip(b.chunks_exact(LANES)) {
                a.copy_from_slice(b);
            }
            if FUSED {
                for (&xi, row) in x.iter().zip(w.chunks_exact(BLOCK)) {
                    mul_add_row(&mut acc, xi, row);
                }
            } else {
                for (&xi, row) in x.iter().zip(w.chunks_exact(BLOCK)) {
                    for (a, r) in acc.iter_mut().zip(row.chunks_exact(LANES)) {
                        let r: &[f32; LANES] = r.try_into().expect("LANES-sized chunk");
                        for l in 0..LANES {
                            a[l] += xi * r[l];
                        }
                    }
                }
            }
            let acc = acc.as_flattened();
            let start = blk * BLOCK;
            let n = BLOCK.min(self.outputs - start);
            y[start..start + n].copy_from_slice(&acc[..n]);
        }
    }
}

/// Floats of one 256-bit register: the accumulators are kept as `BLOCK / LANES` such arrays
/// (which LLVM keeps as whole registers; a flat `[f32; BLOCK]` was split unevenly).
const LANES: usize = 8;
const _: () = assert!(BLOCK.is_multiple_of(LANES));

/// `acc += x * row` with fused multiply-adds (`row.len() == BLOCK`).
#[inline(always)]
fn mul_add_row(acc: &mut [[f32; LANES]; BLOCK / LANES], x: f32, row: &[f32]) {
    for (a, r) in acc.iter_mut().zip(row.chunks_exact(LANES)) {
        let r: &[f32; LANES] = r.try_into().expect("LANES-sized chunk");
        for l in 0..LANES {
            a[l] = x.mul_add(r[l], a[l]);
        }
    }
}

/// The whole forward pass (module doc), compiled once per target: with AVX2 and FMA (fused
/// multiply-adds) on x86-64 CPUs that have them, chosen at run time on the first call, and
/// for the baseline target otherwise (any x86-64, any other architecture).
#[multiversion(targets("x86_64+avx2+fma"))]
fn forward_dispatched(
    layers: &[Dense],
    prior: Option<&Prior>,
    observation: &[f32],
    action: &mut [f32],
    scratch: &mut Scratch,
) {
    match_target! {
        "x86_64+avx2+fma" => forward_layers::<true>(layers, prior, observation, action, scratch),
        _ => forward_layers::<false>(layers, prior, observation, action, scratch),
    }
}

/// The layers in turn, ReLU between them; the prior's skip from the observation added to the
/// last layer's output; tanh.
#[inline(always)]
fn forward_layers<const FUSED: bool>(
    layers: &[Dense],
    prior: Option<&Prior>,
    observation: &[f32],
    action: &mut [f32],
    scratch: &mut Scratch,
) {
    let n = layers.len();
    let Scratch { a, b, c } = scratch;
    a.clear();
    a.extend_from_slice(observation);
    for (i, layer) in layers.iter().enumerate() {
        b.clear();
        b.resize(layer.outputs, 0.0);
        layer.forward_kernel::<FUSED>(a, b);
        if i + 1 < n {
            for v in b.iter_mut() {
                *v = v.max(0.0);
            }
        } else {
            if let Some(prior) = prior {
                c.clear();
                c.resize(prior.weight.outputs, 0.0);
                prior.weight.forward_kernel::<FUSED>(observation, c);
                let scale = c.iter().fold(1.0f32, |m, u| m.max(u.abs()));
                for (v, u) in b.iter_mut().zip(c.iter()) {
                    *v += (prior.speed * *u / scale).atanh();
                }
            }
            for v in b.iter_mut() {
                *v = v.tanh();
            }
        }
        std::mem::swap(a, b);
    }
    action.copy_from_slice(a);
}

/// Buffers of one forward pass (two of the widest layer's width, one of the action's).
#[derive(Debug, Clone, Default)]
pub struct Scratch {
    a: Vec<f32>,
    b: Vec<f32>,
    c: Vec<f32>,
}

/// A deterministic MLP actor: ReLU hidden layers, tanh output, and optionally the fixed action
/// prior's skip from the observation to the output (`crate::prior`): `tanh(MLP(s) + prior(s))`.
#[derive(Debug, Clone, PartialEq)]
pub struct Actor {
    layers: Vec<Dense>,
    prior: Option<Prior>,
}

/// The action prior of an actor: `atanh(speed u / max(1, |u|_inf))`, `u = weight s`, added
/// before the output tanh.
#[derive(Debug, Clone, PartialEq)]
pub struct Prior {
    /// `[action_dim, observation_dim]`, zero bias.
    pub weight: Dense,
    /// In (0, 1): the prior's action at full speed (largest component).
    pub speed: f32,
}

/// What `policy.json` says about a checkpoint (unknown fields are kept out, not rejected, so
/// that the learners may add more).
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct ActorManifest {
    pub observation_dim: usize,
    pub action_dim: usize,
    pub hidden: Vec<usize>,
    /// The environment the actor was trained in (observation layout and scales, action
    /// scale); `None` when the manifest has none.
    #[serde(default)]
    pub env: Option<EnvConfig>,
    #[serde(default)]
    pub algo: String,
    #[serde(default)]
    pub seed: u64,
    #[serde(default)]
    pub steps: u64,
    /// The robot the actor was trained on; `None` when the manifest does not say.
    #[serde(default)]
    pub robot: Option<crate::robot_signature::RobotSignature>,
}

impl Actor {
    /// An actor of the given layers.
    ///
    /// # Panics
    /// When there is no layer or consecutive widths disagree.
    pub fn new(layers: Vec<Dense>) -> Self {
        assert!(!layers.is_empty(), "an actor needs at least one layer");
        for w in layers.windows(2) {
            assert_eq!(w[0].outputs, w[1].inputs, "consecutive layer widths");
        }
        Actor {
            layers,
            prior: None,
        }
    }

    /// This actor with the action prior `p`.
    ///
    /// # Panics
    /// When `p`'s dimensions are not the actor's or its speed is not in (0, 1).
    pub fn with_prior(mut self, p: Prior) -> Self {
        assert_eq!(p.weight.inputs, self.observation_dim(), "prior inputs");
        assert_eq!(p.weight.outputs, self.action_dim(), "prior outputs");
        assert!(p.speed > 0.0 && p.speed < 1.0, "prior speed in (0, 1)");
        self.prior = Some(p);
        self
    }

    /// Whether the actor has an action prior.
    pub fn has_prior(&self) -> bool {
        self.prior.is_some()
    }

    pub fn observation_dim(&self) -> usize {
        self.layers[0].inputs
    }

    pub fn action_dim(&self) -> usize {
        self.layers.last().expect("non-empty").outputs
    }

    /// Hidden widths.
    pub fn hidden(&self) -> Vec<usize> {
        self.layers[..self.layers.len() - 1]
            .iter()
            .map(|l| l.outputs)
            .collect()
    }

    pub fn layers(&self) -> &[Dense] {
        &self.layers
    }

    /// The action for `observation` into `action` (each in [-1, 1]), with caller-kept buffers.
    /// Uses the fastest build of the forward pass this CPU runs (chosen on the first call):
    /// AVX2 with fused multiply-adds where available, so results may differ from
    /// [`act_portable_with`](Self::act_portable_with) in the last bits.
    pub fn act_with(&self, observation: &[f32], action: &mut [f32], scratch: &mut Scratch) {
        assert_eq!(action.len(), self.action_dim(), "action length");
        forward_dispatched(
            &self.layers,
            self.prior.as_ref(),
            observation,
            action,
            scratch,
        );
    }

    /// [`act_with`](Self::act_with) in the portable build only (separate multiply and add,
    /// baseline target instructions), whatever the CPU: the reference the dispatched build is
    /// checked against.
    pub fn act_portable_with(
        &self,
        observation: &[f32],
        action: &mut [f32],
        scratch: &mut Scratch,
    ) {
        assert_eq!(action.len(), self.action_dim(), "action length");
        forward_layers::<false>(
            &self.layers,
            self.prior.as_ref(),
            observation,
            action,
            scratch,
        );
    }

    /// The action for `observation` (allocates; see [`act_with`](Self::act_with)).
    pub fn act(&self, observation: &[f32]) -> Vec<f32> {
        let mut action = vec![0.0; self.action_dim()];
        self.act_with(observation, &mut action, &mut Scratch::default());
        action
    }

    /// The actor under `prefix` (e.g. `"actor."`, `"prophet.actor."`) of safetensors bytes:
    /// `{prefix}{i}.weight` `[out, in]` and `{prefix}{i}.bias` `[out]` for i = 0, 1, ... while
    /// present. Checks dtypes, shapes, the chain of widths and finiteness.
    pub fn from_safetensors(
        bytes: &[u8],
        prefix: &str,
        path: &Path,
    ) -> Result<Self, InferenceError> {
        let file = SafeTensors::deserialize(bytes).map_err(|e| InferenceError::Safetensors {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        /// A tensor's shape and values.
        type Tensor = (Vec<usize>, Vec<f32>);
        let read = |name: &str| -> Result<Option<Tensor>, InferenceError> {
            let view = match file.tensor(name) {
                Ok(v) => v,
                Err(_) => return Ok(None),
            };
            if view.dtype() != Dtype::F32 {
                return Err(InferenceError::NotF32 {
                    name: name.to_string(),
                    dtype: format!("{:?}", view.dtype()),
                });
            }
            let data: Vec<f32> = view
                .data()
                .chunks_exact(4)
                .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                .collect();
            if let Some(index) = data.iter().position(|v| !v.is_finite()) {
                return Err(InferenceError::NotFinite {
                    name: name.to_string(),
                    index,
                });
            }
            Ok(Some((view.shape().to_vec(), data)))
        };
        let mut layers: Vec<Dense> = Vec::new();
        for i in 0.. {
            let wname = format!("{prefix}{i}.weight");
            let bname = format!("{prefix}{i}.bias");
            let Some((wshape, w)) = read(&wname)? else {
                if i == 0 {
                    return Err(InferenceError::MissingTensor {
                        name: wname,
                        prefix: prefix.to_string(),
                    });
                }
                break;
            };
            if wshape.len() != 2 {
                return Err(InferenceError::Shape {
                    name: wname,
                    got: wshape,
                    expected: "[out, in]".into(),
                });
            }
            let (outputs, inputs) = (wshape[0], wshape[1]);
            if let Some(prev) = layers.last() {
                if prev.outputs != inputs {
                    return Err(InferenceError::Shape {
                        name: wname,
                        got: wshape,
                        expected: format!("[_, {}] (the previous layer's outputs)", prev.outputs),
                    });
                }
            }
            let Some((bshape, b)) = read(&bname)? else {
                return Err(InferenceError::MissingTensor {
                    name: bname,
                    prefix: prefix.to_string(),
                });
            };
            if bshape != [outputs] {
                return Err(InferenceError::Shape {
                    name: bname,
                    got: bshape,
                    expected: format!("[{outputs}]"),
                });
            }
            layers.push(Dense::from_rows(inputs, outputs, &w, &b));
        }
        let mut actor = Actor::new(layers);
        let pname = format!("{prefix}prior.weight");
        if let Some((pshape, p)) = read(&pname)? {
            let expected = [actor.action_dim(), actor.observation_dim()];
            if pshape != expected {
                return Err(InferenceError::Shape {
                    name: pname,
                    got: pshape,
                    expected: format!("{expected:?}"),
                });
            }
            let lname = format!("{prefix}prior.speed");
            let Some((lshape, speed)) = read(&lname)? else {
                return Err(InferenceError::MissingTensor {
                    name: lname,
                    prefix: prefix.to_string(),
                });
            };
            if lshape != [1] || !(speed[0] > 0.0 && speed[0] < 1.0) {
                return Err(InferenceError::Shape {
                    name: lname,
                    got: lshape,
                    expected: "[1], in (0, 1)".into(),
                });
            }
            let zero = vec![0.0f32; expected[0]];
            actor = actor.with_prior(Prior {
                weight: Dense::from_rows(expected[1], expected[0], &p, &zero),
                speed: speed[0],
            });
        }
        Ok(actor)
    }

    /// Loads the actor (`actor.` prefix) of a checkpoint and its manifest. `path` is the
    /// checkpoint directory (holding `policy.safetensors` and `policy.json`) or the
    /// safetensors file itself (with `policy.json` beside it). The manifest's dimensions must
    /// match the weights.
    pub fn load(path: &Path) -> Result<(Actor, ActorManifest), InferenceError> {
        let weights = if path.is_dir() {
            path.join(WEIGHTS_FILE)
        } else {
            path.to_path_buf()
        };
        let manifest_path = weights
            .parent()
            .map(|p| p.join(MANIFEST_FILE))
            .unwrap_or_else(|| PathBuf::from(MANIFEST_FILE));
        let bytes = std::fs::read(&weights).map_err(|e| InferenceError::Io {
            path: weights.clone(),
            message: e.to_string(),
        })?;
        let text = std::fs::read_to_string(&manifest_path).map_err(|e| InferenceError::Io {
            path: manifest_path.clone(),
            message: e.to_string(),
        })?;
        Self::from_checkpoint(&bytes, &weights, &text, &manifest_path)
    }

    /// [`Actor::load`] of a checkpoint already in memory: the safetensors bytes and the
    /// manifest's text, with the paths errors name them by.
    pub fn from_checkpoint(
        bytes: &[u8],
        weights: &Path,
        text: &str,
        manifest_path: &Path,
    ) -> Result<(Actor, ActorManifest), InferenceError> {
        let actor = Actor::from_safetensors(bytes, "actor.", weights)?;
        let manifest: ActorManifest =
            serde_json::from_str(text).map_err(|e| InferenceError::Manifest {
                path: manifest_path.to_path_buf(),
                message: e.to_string(),
            })?;
        let check = |what: &'static str, m: String, w: String| {
            if m == w {
                Ok(())
            } else {
                Err(InferenceError::ManifestMismatch {
                    what,
                    manifest: m,
                    weights: w,
                })
            }
        };
        check(
            "observation_dim",
            manifest.observation_dim.to_string(),
            actor.observation_dim().to_string(),
        )?;
        check(
            "action_dim",
            manifest.action_dim.to_string(),
            actor.action_dim().to_string(),
        )?;
        check(
            "hidden",
            format!("{:?}", manifest.hidden),
            format!("{:?}", actor.hidden()),
        )?;
        Ok((actor, manifest))
    }
}
