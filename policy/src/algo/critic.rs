//! Critics: one or two Q networks `Q(s, a) = MLP([s, a])` (TD3 and SAC use twins, DDPG one),
//! their targets and their optimiser.

use rand::Rng;
use tch::{nn, nn::OptimizerConfig, Device, Kind, Tensor};

use super::actor::layer_dims;
use crate::nn::{Mlp, OutputActivation, SoftUpdate};

/// A set of Q networks trained together (parameters `{j}.{i}.weight` for network `j`).
#[derive(Debug)]
pub struct Critics {
    pub vs: nn::VarStore,
    pub nets: Vec<Mlp>,
    target_vs: nn::VarStore,
    pub targets: Vec<Mlp>,
    sync: SoftUpdate,
    opt: nn::Optimizer,
}

/// One term of a critic loss: `weight * mean(mask * (Q(s, a) - value)^2)` for every Q network.
#[derive(Debug, Clone, Copy)]
pub struct CriticTarget<'a> {
    pub weight: f64,
    /// `[n, 1]`, without gradient.
    pub value: &'a Tensor,
    /// `[n, 1]` of 0/1, or `None` for every row.
    pub mask: Option<&'a Tensor>,
}

impl Critics {
    pub fn new<R: Rng + ?Sized>(
        count: usize,
        obs_dim: usize,
        action_dim: usize,
        hidden: &[usize],
        lr: f64,
        rng: &mut R,
    ) -> Critics {
        let dims = layer_dims(obs_dim + action_dim, hidden, 1);
        let vs = nn::VarStore::new(Device::Cpu);
        let nets = (0..count)
            .map(|j| Mlp::new(&(vs.root() / j), &dims, OutputActivation::Identity, rng))
            .collect();
        let target_vs = nn::VarStore::new(Device::Cpu);
        let targets = (0..count)
            .map(|j| {
                Mlp::new(
                    &(target_vs.root() / j),
                    &dims,
                    OutputActivation::Identity,
                    rng,
                )
            })
            .collect();
        let sync = SoftUpdate::new(&vs, &target_vs);
        let opt = nn::Adam::default()
            .build(&vs, lr)
            .expect("Adam builds over a CPU var store");
        Critics {
            vs,
            nets,
            target_vs,
            targets,
            sync,
            opt,
        }
    }

    /// Every online network's `Q(s, a)`, each `[n, 1]`.
    pub fn q_all(&self, obs: &Tensor, action: &Tensor) -> Vec<Tensor> {
        let x = Tensor::cat(&[obs, action], 1);
        self.nets.iter().map(|net| net.forward(&x)).collect()
    }

    /// The minimum over the online networks, `[n, 1]` (the single network's value for one).
    pub fn q_min(&self, obs: &Tensor, action: &Tensor) -> Tensor {
        min_of(self.q_all(obs, action))
    }

    /// The minimum over the target networks, `[n, 1]`.
    pub fn target_min(&self, obs: &Tensor, action: &Tensor) -> Tensor {
        let x = Tensor::cat(&[obs, action], 1);
        min_of(self.targets.iter().map(|net| net.forward(&x)).collect())
    }

    /// One gradient step on the sum over the networks and `targets` of each term's loss.
    /// Returns the loss.
    pub fn step(&mut self, obs: &Tensor, action: &Tensor, targets: &[CriticTarget<'_>]) -> f64 {
        let qs = self.q_all(obs, action);
        let mut loss = Tensor::zeros([], (Kind::Float, Device::Cpu));
        for q in &qs {
            for t in targets {
                let sq = (q - t.value).square();
                let sq = match t.mask {
                    Some(m) => sq * m,
                    None => sq,
                };
                // Not `+=`: tch's AddAssign adds in place, into a tensor the graph still needs.
                #[allow(clippy::assign_op_pattern)]
                {
                    loss = loss + sq.mean(Kind::Float) * t.weight;
                }
            }
        }
        self.opt.backward_step(&loss);
        loss.double_value(&[])
    }

    pub fn soft_update(&self, tau: f64) {
        self.sync.update(tau);
    }

    pub fn target_store(&self) -> &nn::VarStore {
        &self.target_vs
    }
}

fn min_of(mut qs: Vec<Tensor>) -> Tensor {
    let first = qs.remove(0);
    qs.iter().fold(first, |m, q| m.minimum(q))
}
