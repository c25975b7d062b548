//! Random network distillation in the subgoal space (section IV-C.1; appendix A.5).
//!
//! A predictor `psi_pre` learns to match a frozen, randomly initialised target `psi_tar` on
//! `z_c = phi_c(s)`; the remaining error is the novelty of `s`. Both are MLPs with two hidden
//! layers of `rnd_hidden` (128) and ReLU. The target is never updated: it lives on the plain
//! device without gradients and is not seen by the optimiser.
//!
//! The learner trains the predictor every `rnd_update_every_episodes` episodes
//! ([`Rnd::update`], `rnd_updates_per_round` steps on `z_c` of states drawn from its store) and
//! broadcasts [`Rnd::predictor_bytes`]; the target is sent once ([`Rnd::target_bytes`]). An
//! actor builds its own [`Rnd`], loads both, and calls [`Rnd::intrinsic_reward`] every step.
//! Note that the RND inputs move whenever `phi_c` is updated, which changes the novelty of
//! states the predictor had learnt.

use burn::module::Module;
use burn::optim::{GradientsParams, ModuleOptimizer};
use burn::tensor::Device;
use csr_config::ExplorationConfig;

use crate::adam::FusedAdam;
use crate::device::Backend;
use crate::nn::{Mlp, MlpConfig};
use crate::representation::{row_count, tensor};
use crate::state::Persisted;
use crate::{AgentError, loss, state, weights};
use serde::{Deserialize, Serialize};

/// RND predictor and frozen target with the predictor's optimiser.
pub struct Rnd {
    /// `psi_pre`, trained, on the autodiff device.
    predictor: Mlp,
    /// `psi_pre` as a plain-device copy for inference, refreshed after every change.
    predictor_inference: Mlp,
    /// `psi_tar`, frozen, on the plain device.
    target: Mlp,
    optim: ModuleOptimizer,
    lr: f64,
    r_max: f32,
    causal_dim: usize,
    device: Device,
}

impl Rnd {
    /// Fresh networks for a `causal_dim`-dimensional subgoal space on `backend`, seeded by
    /// `seed` (the target's weights come from the seed: broadcast them once).
    pub fn new(config: &ExplorationConfig, causal_dim: usize, backend: Backend, seed: u64) -> Self {
        let device = backend.autodiff_device();
        device.seed(seed);
        let net = MlpConfig::new(
            causal_dim,
            vec![config.rnd_hidden; 2],
            config.rnd_output_dim,
        );
        let predictor = net.init(&device);
        let target = net.init(&backend.device()).no_grad();
        Self {
            predictor_inference: predictor.valid(),
            predictor,
            target,
            optim: FusedAdam::default().init(),
            lr: config.rnd_lr,
            r_max: config.intrinsic_reward_max,
            causal_dim,
            device,
        }
    }

    /// Intrinsic reward of eq. (11), `min(r_max, ||psi_pre(z) - psi_tar(z)||^2)`, for each
    /// row of `z_c` (row-major `[rows, causal_dim]`).
    pub fn intrinsic_reward(&self, z_c: &[f32]) -> Result<Vec<f32>, AgentError> {
        let rows = row_count(z_c, self.causal_dim, "z_c")?;
        let z = tensor(z_c, rows, self.causal_dim, &self.target_device());
        let reward = loss::intrinsic_reward(
            self.predictor_inference.forward(z.clone()),
            self.target.forward(z),
            self.r_max,
        );
        Ok(reward
            .into_data()
            .try_into_vec::<f32>()
            .expect("f32 rewards"))
    }

    /// One Adam step of the predictor on `L_rnd`, eq. (12), over the rows of `z_c`; returns
    /// the loss before the step.
    pub fn update(&mut self, z_c: &[f32]) -> Result<f32, AgentError> {
        let rows = row_count(z_c, self.causal_dim, "z_c")?;
        let z = tensor(z_c, rows, self.causal_dim, &self.device);
        let target = self.target.forward(z.clone().inner()).autodiff();
        let rnd_loss = loss::rnd_loss(self.predictor.forward(z), target);
        let grads = GradientsParams::from_grads(rnd_loss.backward(), &self.predictor);
        self.predictor = self.optim.step(self.lr, self.predictor.clone(), grads);
        self.predictor_inference = self.predictor.valid();
        Ok(rnd_loss.into_scalar::<f32>())
    }

    /// The predictor's weights (broadcast after every RND round).
    pub fn predictor_bytes(&self) -> Result<Vec<u8>, AgentError> {
        weights::to_bytes(&self.predictor_inference)
    }

    /// The target's weights (broadcast once; they never change).
    pub fn target_bytes(&self) -> Result<Vec<u8>, AgentError> {
        weights::to_bytes(&self.target)
    }

    /// Loads predictor weights written by [`Rnd::predictor_bytes`]; optimiser state is kept.
    pub fn load_predictor(&mut self, bytes: &[u8]) -> Result<(), AgentError> {
        let mut predictor = self.predictor_inference.clone();
        weights::load_bytes(&mut predictor, bytes)?;
        self.predictor = predictor.clone().to_device(&self.device).train();
        self.predictor_inference = predictor;
        Ok(())
    }

    /// Loads target weights written by [`Rnd::target_bytes`].
    pub fn load_target(&mut self, bytes: &[u8]) -> Result<(), AgentError> {
        weights::load_bytes(&mut self.target, bytes)
    }
}

impl Persisted for Rnd {
    /// Everything [`Rnd::load_state_bytes`] needs to go on training as this one would: both
    /// networks and the predictor's optimiser state.
    fn state_bytes(&self) -> Result<Vec<u8>, AgentError> {
        state::encode(&RndState {
            predictor: self.predictor_bytes()?,
            target: self.target_bytes()?,
            optim: state::optimizer_bytes(&self.optim)?,
        })
    }

    /// Loads what [`Rnd::state_bytes`] wrote, from an `Rnd` of the same config.
    fn load_state_bytes(&mut self, bytes: &[u8]) -> Result<(), AgentError> {
        let saved: RndState = state::decode(bytes, "RND state")?;
        self.load_predictor(&saved.predictor)?;
        self.load_target(&saved.target)?;
        self.optim = state::load_optimizer(FusedAdam::default().init(), &saved.optim)?;
        Ok(())
    }
}

impl Rnd {
    fn target_device(&self) -> Device {
        self.target.layers[0].weight.device()
    }
}

/// What [`Rnd::state_bytes`] saves.
#[derive(Serialize, Deserialize)]
struct RndState {
    predictor: Vec<u8>,
    target: Vec<u8>,
    optim: Vec<u8>,
}
