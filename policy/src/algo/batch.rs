//! A replay [`Batch`] as tensors, every per-row scalar as a `[n, 1]` column.

use tch::Tensor;

use crate::memory::Batch;

/// The tensors of one mini-batch.
#[derive(Debug)]
pub struct BatchTensors {
    /// `[n, obs_dim]`.
    pub obs: Tensor,
    /// `[n, action_dim]`.
    pub action: Tensor,
    /// `[n, 1]`.
    pub reward: Tensor,
    /// `[n, obs_dim]`.
    pub next_obs: Tensor,
    /// `[n, 1]`, 1 where the transition terminated (no bootstrapping).
    pub terminated: Tensor,
    /// `[n, 1]`, 1 where the TCP reached the goal (`d_t`).
    pub reached: Tensor,
    pub len: usize,
}

impl BatchTensors {
    pub fn from_batch(batch: &Batch) -> BatchTensors {
        let n = batch.len as i64;
        let rows = |v: &[f32], cols: usize| Tensor::from_slice(v).view([n, cols as i64]);
        BatchTensors {
            obs: rows(&batch.obs, batch.obs_dim),
            action: rows(&batch.action, batch.action_dim),
            reward: rows(&batch.reward, 1),
            next_obs: rows(&batch.next_obs, batch.obs_dim),
            terminated: rows(&batch.terminated, 1),
            reached: rows(&batch.reached, 1),
            len: batch.len,
        }
    }
}
