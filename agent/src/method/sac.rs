//! Soft actor-critic (Haarnoja et al., 2018, "Soft Actor-Critic Algorithms and Applications"):
//! the flat, non-hierarchical baseline (`method = "sac"`), one goal-conditioned policy from
//! `[s | g]` to actions in [-1, 1] trained on the task's reward.
//!
//! [`Sac::update`] reads top to bottom like cleanrl's `sac_continuous_action.py`: batch ->
//! soft targets -> critic loss -> step -> actor loss -> step -> temperature -> Polyak. Unlike
//! cleanrl the actor and the temperature step on every update, as the SAC paper's Algorithm 1
//! does. [`SacPolicy`] is the inference-only actor that actor processes run per step; the
//! losses are in [`crate::loss`] (`squashed_gaussian_log_prob`, `temperature_loss`).

use super::Method;
use crate::networks;

/// The flat SAC baseline: one policy, no subgoals; the trainer's flat agent learns it.
pub(crate) struct FlatSac;

/// Every network the flat SAC's bundle carries.
const IN_BUNDLE: [&str; 1] = [networks::SAC_ACTOR];

impl Method for FlatSac {
    fn bundle_networks(&self) -> &'static [&'static str] {
        &IN_BUNDLE
    }
}

use burn::module::{Module, Param};
use burn::nn::{Linear, LinearConfig};
use burn::optim::{GradientsParams, ModuleOptimizer};
use burn::tensor::activation::relu;
use burn::tensor::{Device, Tensor, TensorData};
use csr_config::SacConfig;
use rand::{Rng, SeedableRng};
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

use crate::adam::FusedAdam;
use crate::device::Backend;
use crate::nn::{Mlp, MlpConfig, polyak_update};
use crate::representation::row_count;
use crate::state::{self, Persisted, RngState, TrainingRng};
use crate::td3::{Batch, TwinCritic};
use crate::{AgentError, loss, weights};

/// Bounds of the policy's log standard deviation (cleanrl's `LOG_STD_MIN`, `LOG_STD_MAX`).
const LOG_STD_RANGE: (f32, f32) = (-5.0, 2.0);

/// Sizes of a SAC policy: what both the learner and the actors know from the config and the
/// task, so that only weights travel.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SacSpec {
    /// Observation size: the task's state and goal, `[s | g]`.
    pub obs_dim: usize,
    /// Width of both hidden layers (`sac.hidden`).
    pub hidden: usize,
    /// Action size; actions lie in [-1, 1].
    pub action_dim: usize,
}

/// The squashed Gaussian policy `a = tanh(mu(s) + sigma(s) eps)`: two hidden layers of ReLU,
/// then a mean head and a log-standard-deviation head (squashed into [`LOG_STD_RANGE`]).
#[derive(Module, Debug)]
pub struct GaussianActor {
    /// obs -> hidden -> hidden (ReLU after both).
    pub trunk: Mlp,
    /// hidden -> mean of `u`.
    pub mean: Linear,
    /// hidden -> log standard deviation of `u`, before squashing.
    pub log_std: Linear,
}

impl GaussianActor {
    /// A fresh actor of `spec`'s sizes.
    pub fn new(spec: SacSpec, device: &Device) -> Self {
        let hidden = spec.hidden;
        Self {
            trunk: MlpConfig::new(spec.obs_dim, vec![hidden], hidden).init(device),
            mean: LinearConfig::new(hidden, spec.action_dim).init(device),
            log_std: LinearConfig::new(hidden, spec.action_dim).init(device),
        }
    }

    /// The mean and log standard deviation of `u` for a batch.
    ///
    /// # Shapes
    /// - `obs`: `[batch, obs_dim]`
    /// - outputs: `[batch, action_dim]` each; the log std within [`LOG_STD_RANGE`]
    pub fn forward(&self, obs: Tensor<2>) -> (Tensor<2>, Tensor<2>) {
        let h = relu(self.trunk.forward(obs));
        let (low, high) = LOG_STD_RANGE;
        // cleanrl: tanh, then affinely into [low, high], so the bound passes a gradient.
        let log_std = (self.log_std.forward(h.clone()).tanh() + 1.0) * (0.5 * (high - low)) + low;
        (self.mean.forward(h), log_std)
    }

    /// Reparameterised actions `tanh(mu + exp(log_std) eps)` and their `log pi(a|s)`.
    ///
    /// # Shapes
    /// - `obs`: `[batch, obs_dim]`, `eps`: `[batch, action_dim]` standard normal
    /// - outputs: `[batch, action_dim]` in (-1, 1), and `[batch, 1]`
    pub fn sample(&self, obs: Tensor<2>, eps: Tensor<2>) -> (Tensor<2>, Tensor<2>) {
        let (mean, log_std) = self.forward(obs);
        let action = (mean + log_std.clone().exp() * eps.clone()).tanh();
        let log_prob = loss::squashed_gaussian_log_prob(eps, log_std, action.clone());
        (action, log_prob)
    }
}

/// SAC's entropy temperature, learned as `log alpha` (a module, so that the optimiser and the
/// checkpoint treat it as every other parameter).
#[derive(Module, Debug)]
pub struct Temperature {
    /// `[1]`: `log alpha`.
    pub log_alpha: Param<Tensor<1>>,
}

impl Temperature {
    fn new(alpha: f32, device: &Device) -> Self {
        let value = Tensor::from_data(TensorData::new(vec![alpha.ln()], [1]), device);
        Self {
            log_alpha: Param::from_tensor(value),
        }
    }

    fn alpha(&self) -> f32 {
        self.log_alpha.val().exp().into_scalar::<f32>()
    }
}

/// What one [`Sac::update`] measured.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SacLosses {
    /// `mse(Q1, y) + mse(Q2, y)`.
    pub critic_loss: f32,
    /// `E[alpha log pi(a|s) - min_i Q_i(s, a)]`, `a ~ pi(s)`.
    pub actor_loss: f32,
    /// The temperature's loss, where it is tuned.
    pub alpha_loss: Option<f32>,
    /// alpha used in this update's targets and actor loss.
    pub alpha: f32,
    /// The policy's entropy estimate `-E[log pi(a|s)]` on the batch.
    pub entropy: f32,
    /// Mean of Q1 over the batch.
    pub q_mean: f32,
}

/// A SAC learner: the actor, twin critics and their targets, the temperature, their Adam
/// optimisers, and the RNG that draws the reparameterisation noise.
pub struct Sac {
    spec: SacSpec,
    config: SacConfig,
    device: Device,
    actor: GaussianActor,
    critic: TwinCritic,
    critic_target: TwinCritic,
    temperature: Temperature,
    actor_optim: ModuleOptimizer,
    critic_optim: ModuleOptimizer,
    alpha_optim: ModuleOptimizer,
    target_entropy: f32,
    /// A one-unit actor that holds the actor's slot while the optimiser steps it, so that the
    /// optimiser has the only handle to the weights and updates them without copying them.
    stand_in: GaussianActor,
    rng: TrainingRng,
    updates: u64,
}

impl Sac {
    /// A fresh learner of `spec`'s sizes on `backend`'s autodiff device, seeded by `seed`.
    pub fn new(spec: SacSpec, config: &SacConfig, backend: Backend, seed: u64) -> Self {
        let device = backend.autodiff_device();
        device.seed(seed);
        let actor = GaussianActor::new(spec, &device);
        let critic = TwinCritic::new(spec.obs_dim, spec.hidden, spec.action_dim, &device);
        let tiny = SacSpec {
            obs_dim: 1,
            hidden: 1,
            action_dim: 1,
        };
        Self {
            stand_in: GaussianActor::new(tiny, &device),
            critic_target: critic.valid(),
            actor,
            critic,
            temperature: Temperature::new(config.initial_alpha, &device),
            actor_optim: FusedAdam::default().init(),
            critic_optim: FusedAdam::default().init(),
            alpha_optim: FusedAdam::default().init(),
            target_entropy: config.target_entropy_per_dim * spec.action_dim as f32,
            spec,
            config: config.clone(),
            device,
            rng: TrainingRng::seed_from_u64(seed),
            updates: 0,
        }
    }

    /// The policy's sizes (what [`SacPolicy::from_bytes`] needs).
    pub fn spec(&self) -> SacSpec {
        self.spec
    }

    /// Gradient updates done so far.
    pub fn updates(&self) -> u64 {
        self.updates
    }

    /// The current temperature alpha.
    pub fn alpha(&self) -> f32 {
        self.temperature.alpha()
    }

    /// One SAC update of the critics, the actor and (when `sac.autotune`) the temperature.
    pub fn update(&mut self, batch: &Batch<'_>) -> Result<SacLosses, AgentError> {
        let (od, ad, n) = (self.spec.obs_dim, self.spec.action_dim, batch.len());
        batch.check(od, ad)?;
        let cfg = self.config.clone();
        let alpha = self.temperature.alpha();

        // ---- batch -> tensors (actions are already in [-1, 1]) ----
        let obs = self.tensor(batch.obs, n, od);
        let next_obs = self.tensor(batch.next_obs, n, od).inner();
        let action = self.tensor(batch.action, n, ad);
        let reward = self.tensor(batch.reward, n, 1).inner();
        let not_done = (self.tensor(batch.done, n, 1).inner() - 1.0) * -1.0;

        // ---- soft targets (eqs. 3, 5): y = r + gamma (1 - d) (min_i Q'_i(s', a') - alpha log pi(a'|s')) ----
        let eps_next = self.noise(n, ad).inner();
        let (next_action, next_log_prob) = self.actor.valid().sample(next_obs.clone(), eps_next);
        let (q1_next, q2_next) = self.critic_target.forward(next_obs, next_action);
        let soft_next = q1_next.min_pair(q2_next) - next_log_prob * alpha;
        let y = (reward + not_done * soft_next * cfg.discount).autodiff();

        // ---- critic loss and step ----
        let (q1, q2) = self.critic.forward(obs.clone(), action);
        let q_mean = q1.clone().mean();
        let critic_loss = (q1 - y.clone()).square().mean() + (q2 - y).square().mean();
        let grads = GradientsParams::from_grads(critic_loss.backward(), &self.critic);
        let critic = std::mem::replace(&mut self.critic, self.critic_target.clone());
        self.critic = self.critic_optim.step(cfg.critic_lr, critic, grads);

        // ---- actor (eq. 7, reparameterised): E[alpha log pi(a|s) - min_i Q_i(s, a)] ----
        let eps = self.noise(n, ad);
        let (pi_action, log_prob) = self.actor.sample(obs.clone(), eps);
        let frozen = self.critic.valid(); // constants here: no critic weight grads
        let (q1_pi, q2_pi) = frozen.forward(obs, pi_action);
        let actor_loss = (log_prob.clone() * alpha - q1_pi.min_pair(q2_pi)).mean();
        let grads = GradientsParams::from_grads(actor_loss.backward(), &self.actor);
        let actor = std::mem::replace(&mut self.actor, self.stand_in.clone());
        self.actor = self.actor_optim.step(cfg.actor_lr, actor, grads);

        // ---- temperature (eq. 18) ----
        let entropy = -scalar(log_prob.clone().mean());
        let alpha_loss = if cfg.autotune {
            let loss = loss::temperature_loss(
                self.temperature.log_alpha.val(),
                log_prob,
                self.target_entropy,
            );
            let grads = GradientsParams::from_grads(loss.backward(), &self.temperature);
            let temperature =
                std::mem::replace(&mut self.temperature, Temperature::new(1.0, &self.device));
            self.temperature = self.alpha_optim.step(cfg.alpha_lr, temperature, grads);
            Some(scalar(loss))
        } else {
            None
        };

        // ---- Polyak targets, every update ----
        self.critic_target = polyak_update(self.critic_target.clone(), &self.critic, cfg.tau);
        self.updates += 1;
        Ok(SacLosses {
            critic_loss: scalar(critic_loss),
            actor_loss: scalar(actor_loss),
            alpha_loss,
            alpha,
            entropy,
            q_mean: scalar(q_mean),
        })
    }

    /// The actor's weights as bytes for [`SacPolicy::from_bytes`] (broadcast to actors).
    pub fn actor_bytes(&self) -> Result<Vec<u8>, AgentError> {
        weights::to_bytes(&self.actor.valid())
    }

    /// The critics' weights as bytes (checkpoints).
    pub fn critic_bytes(&self) -> Result<Vec<u8>, AgentError> {
        weights::to_bytes(&self.critic.valid())
    }
}

impl Persisted for Sac {
    /// Everything [`Sac::load_state_bytes`] needs to go on training exactly as this one would:
    /// the networks, the target critics, the temperature, the three optimisers' states, the
    /// noise RNG and the update count.
    fn state_bytes(&self) -> Result<Vec<u8>, AgentError> {
        state::encode(&SacState {
            actor: self.actor_bytes()?,
            critic: self.critic_bytes()?,
            critic_target: weights::to_bytes(&self.critic_target)?,
            temperature: weights::to_bytes(&self.temperature.valid())?,
            actor_optim: state::optimizer_bytes(&self.actor_optim)?,
            critic_optim: state::optimizer_bytes(&self.critic_optim)?,
            alpha_optim: state::optimizer_bytes(&self.alpha_optim)?,
            rng: RngState::of(&self.rng),
            updates: self.updates,
        })
    }

    /// Loads what [`Sac::state_bytes`] wrote, from a `Sac` of the same sizes.
    fn load_state_bytes(&mut self, bytes: &[u8]) -> Result<(), AgentError> {
        let saved: SacState = state::decode(bytes, "SAC state")?;
        let actor = weights::with_bytes(self.actor.valid(), &saved.actor)?;
        let critic = weights::with_bytes(self.critic.valid(), &saved.critic)?;
        let critic_target = weights::with_bytes(self.critic_target.clone(), &saved.critic_target)?;
        let temperature = weights::with_bytes(self.temperature.valid(), &saved.temperature)?;
        let fresh = || FusedAdam::default().init();
        self.actor_optim = state::load_optimizer(fresh(), &saved.actor_optim)?;
        self.critic_optim = state::load_optimizer(fresh(), &saved.critic_optim)?;
        self.alpha_optim = state::load_optimizer(fresh(), &saved.alpha_optim)?;
        self.actor = actor.to_device(&self.device).train();
        self.critic = critic.to_device(&self.device).train();
        self.critic_target = critic_target;
        self.temperature = temperature.to_device(&self.device).train();
        self.rng = saved.rng.restore();
        self.updates = saved.updates;
        Ok(())
    }
}

impl Sac {
    /// `[rows, cols]` standard normal noise from the learner's RNG, on the autodiff device.
    fn noise(&mut self, rows: usize, cols: usize) -> Tensor<2> {
        let eps: Vec<f32> = (0..rows * cols)
            .map(|_| self.rng.sample(StandardNormal))
            .collect();
        self.tensor(&eps, rows, cols)
    }

    /// `[rows, cols]` tensor on the autodiff device from a row-major slice.
    fn tensor(&self, data: &[f32], rows: usize, cols: usize) -> Tensor<2> {
        Tensor::from_data(TensorData::new(data.to_vec(), [rows, cols]), &self.device)
    }
}

/// What [`Sac::state_bytes`] saves.
#[derive(Serialize, Deserialize)]
struct SacState {
    actor: Vec<u8>,
    critic: Vec<u8>,
    critic_target: Vec<u8>,
    temperature: Vec<u8>,
    actor_optim: Vec<u8>,
    critic_optim: Vec<u8>,
    alpha_optim: Vec<u8>,
    rng: RngState,
    updates: u64,
}

/// The policy for acting: the actor network alone, without autodiff or optimisers.
#[derive(Debug)]
pub struct SacPolicy {
    spec: SacSpec,
    actor: GaussianActor,
    device: Device,
}

impl SacPolicy {
    /// The policy whose actor weights are `bytes` ([`Sac::actor_bytes`]), on `backend`.
    ///
    /// # Errors
    /// [`AgentError::ArchitectureMismatch`] when the bytes are of another shape than `spec`.
    pub fn from_bytes(spec: SacSpec, bytes: &[u8], backend: Backend) -> Result<Self, AgentError> {
        let device = backend.device();
        let mut actor = GaussianActor::new(spec, &device);
        weights::load_bytes(&mut actor, bytes)?;
        Ok(Self {
            spec,
            actor,
            device,
        })
    }

    /// The action for one observation `[s | g]`: `tanh(mu)` where `eps` is `None` (evaluation),
    /// else `tanh(mu + sigma eps)` for the given standard-normal draw (`action_dim` numbers).
    pub fn act(&self, obs: &[f32], eps: Option<&[f32]>) -> Result<Vec<f32>, AgentError> {
        let rows = row_count(obs, self.spec.obs_dim, "observation")?;
        if rows != 1 || eps.is_some_and(|e| e.len() != self.spec.action_dim) {
            return Err(AgentError::Shape(format!(
                "one observation of {} numbers and {} noise numbers expected",
                self.spec.obs_dim, self.spec.action_dim
            )));
        }
        let x = Tensor::from_data(
            TensorData::new(obs.to_vec(), [1, self.spec.obs_dim]),
            &self.device,
        );
        let (mean, log_std) = self.actor.forward(x);
        let u = match eps {
            None => mean,
            Some(eps) => {
                let eps = Tensor::from_data(
                    TensorData::new(eps.to_vec(), [1, self.spec.action_dim]),
                    &self.device,
                );
                mean + log_std.exp() * eps
            }
        };
        Ok(u.tanh()
            .into_data()
            .try_to_vec::<f32>()
            .expect("f32 actions"))
    }
}

fn scalar(t: Tensor<1>) -> f32 {
    t.into_scalar::<f32>()
}
