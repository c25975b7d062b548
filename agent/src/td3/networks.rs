//! The TD3 networks (appendix A.1): an actor and twin critics, each two hidden layers of
//! `hidden` units with ReLU, built from [`Mlp`].
//!
//! Both networks work in *normalised* action units: the actor's tanh output lies in [-1, 1] per
//! dimension and the critics take actions in the same units. [`ActionBounds`] maps between these
//! and the environment's units, so one network shape serves the low level (joint torques) and the
//! high level (relative subgoals of range `hierarchy.subgoal_range`).

use burn::module::Module;
use burn::tensor::{Device, Tensor};

use crate::nn::{Mlp, MlpConfig};

/// Per-dimension affine map from normalised actions in [-1, 1] to environment actions:
/// `action = offset + scale * normalised`.
#[derive(Debug, Clone, PartialEq)]
pub struct ActionBounds {
    /// Half-range of each dimension (positive).
    pub scale: Vec<f32>,
    /// Centre of each dimension.
    pub offset: Vec<f32>,
}

impl ActionBounds {
    /// `[-range, range]` in every one of `dim` dimensions (e.g. the high level's subgoals).
    pub fn symmetric(dim: usize, range: f32) -> Self {
        Self {
            scale: vec![range; dim],
            offset: vec![0.0; dim],
        }
    }

    /// `[low[i], high[i]]` per dimension (e.g. an environment's actuator control range).
    pub fn from_low_high(low: &[f32], high: &[f32]) -> Self {
        Self {
            scale: low.iter().zip(high).map(|(l, h)| (h - l) / 2.0).collect(),
            offset: low.iter().zip(high).map(|(l, h)| (h + l) / 2.0).collect(),
        }
    }

    /// Number of action dimensions.
    pub fn dim(&self) -> usize {
        self.scale.len()
    }

    /// Environment units to normalised units, in place (any number of rows).
    pub fn normalise(&self, actions: &mut [f32]) {
        let d = self.dim();
        for (i, a) in actions.iter_mut().enumerate() {
            *a = (*a - self.offset[i % d]) / self.scale[i % d];
        }
    }

    /// Normalised units to environment units, in place (any number of rows).
    pub fn denormalise(&self, actions: &mut [f32]) {
        let d = self.dim();
        for (i, a) in actions.iter_mut().enumerate() {
            *a = self.offset[i % d] + self.scale[i % d] * *a;
        }
    }
}

/// The deterministic policy mu(s): `tanh(Mlp(s))`, in normalised action units.
#[derive(Module, Debug)]
pub struct Actor {
    /// obs -> hidden -> hidden -> action.
    pub net: Mlp,
}

impl Actor {
    /// An actor for `obs_dim` inputs and `action_dim` outputs, two hidden layers of `hidden`.
    pub fn new(obs_dim: usize, hidden: usize, action_dim: usize, device: &Device) -> Self {
        Self {
            net: MlpConfig::new(obs_dim, vec![hidden, hidden], action_dim).init(device),
        }
    }

    /// Normalised actions of a batch of observations.
    ///
    /// # Shapes
    /// - `obs`: `[batch, obs_dim]`
    /// - output: `[batch, action_dim]`, each entry in [-1, 1]
    pub fn forward(&self, obs: Tensor<2>) -> Tensor<2> {
        self.net.forward(obs).tanh()
    }

    /// The pre-activations `u` of `mu(s) = tanh(u)`: what saturates when the actor pushes its
    /// actions onto the bound, where tanh's gradient vanishes.
    ///
    /// # Shapes
    /// - `obs`: `[batch, obs_dim]`
    /// - output: `[batch, action_dim]`
    pub fn pre_tanh(&self, obs: Tensor<2>) -> Tensor<2> {
        self.net.forward(obs)
    }
}

/// Twin critics Q1, Q2 of `(obs, normalised action)`, both evaluated by one call.
#[derive(Module, Debug)]
pub struct TwinCritic {
    /// Q1: obs ++ action -> hidden -> hidden -> 1.
    pub q1: Mlp,
    /// Q2: same shape, independent weights.
    pub q2: Mlp,
}

impl TwinCritic {
    /// Twin critics for `obs_dim + action_dim` inputs, two hidden layers of `hidden`.
    pub fn new(obs_dim: usize, hidden: usize, action_dim: usize, device: &Device) -> Self {
        let config = MlpConfig::new(obs_dim + action_dim, vec![hidden, hidden], 1);
        Self {
            q1: config.init(device),
            q2: config.init(device),
        }
    }

    /// Both Q values.
    ///
    /// # Shapes
    /// - `obs`: `[batch, obs_dim]`, `action`: `[batch, action_dim]` (normalised)
    /// - output: `(q1, q2)`, each `[batch, 1]`
    pub fn forward(&self, obs: Tensor<2>, action: Tensor<2>) -> (Tensor<2>, Tensor<2>) {
        let x = Tensor::cat(vec![obs, action], 1);
        (self.q1.forward(x.clone()), self.q2.forward(x))
    }

    /// Q1 only (the actor's objective in TD3).
    ///
    /// # Shapes
    /// - `obs`: `[batch, obs_dim]`, `action`: `[batch, action_dim]` (normalised)
    /// - output: `[batch, 1]`
    pub fn q1(&self, obs: Tensor<2>, action: Tensor<2>) -> Tensor<2> {
        self.q1.forward(Tensor::cat(vec![obs, action], 1))
    }
}
