//! TD3 (Fujimoto et al., 2018) for both levels of the hierarchy: twin critics, target policy
//! smoothing, delayed actor updates, Polyak-averaged targets.
//!
//! [`Td3`] is generic over the observation size and the [`ActionBounds`]; the hierarchy glue
//! (subgoals, intrinsic rewards) lives with the learner. [`Td3::update`] reads top to bottom like
//! cleanrl's `td3_continuous_action.py`: batch -> targets -> critic loss -> step -> delayed actor
//! -> Polyak. [`PolicyNet`] is the inference-only actor that actor processes run per step.

mod networks;
mod policy;

pub use networks::{ActionBounds, Actor, TwinCritic};
pub use policy::{PolicyNet, PolicySpec};

use burn::module::Module;
use burn::optim::{GradientsParams, ModuleOptimizer};
use burn::tensor::{Device, Tensor, TensorData};
use csr_config::{CriticLoss, TargetNoise, Td3Config};
use rand::{Rng, SeedableRng};
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

use crate::adam::FusedAdam;
use crate::nn::polyak_update;
use crate::state::{self, Persisted, RngState, TrainingRng};
use crate::{AgentError, loss, weights};

/// One minibatch of transitions, row-major f32 slices as the learner's replay stores them.
/// Actions are in environment units (they are normalised with the [`ActionBounds`] inside).
#[derive(Debug, Clone, Copy)]
pub struct Batch<'a> {
    /// `[batch, obs_dim]`
    pub obs: &'a [f32],
    /// `[batch, action_dim]`, environment units.
    pub action: &'a [f32],
    /// `[batch]`
    pub reward: &'a [f32],
    /// `[batch, obs_dim]`
    pub next_obs: &'a [f32],
    /// `[batch]`: 1.0 where the episode terminated at this transition (no bootstrap), else 0.0.
    /// Time-limit truncations are 0.0.
    pub done: &'a [f32],
}

impl Batch<'_> {
    /// Number of transitions.
    pub fn len(&self) -> usize {
        self.reward.len()
    }

    /// Whether the batch holds no transition.
    pub fn is_empty(&self) -> bool {
        self.reward.is_empty()
    }

    pub(crate) fn check(&self, obs_dim: usize, action_dim: usize) -> Result<(), AgentError> {
        let n = self.len();
        let fields = [
            ("obs", self.obs.len(), n * obs_dim),
            ("action", self.action.len(), n * action_dim),
            ("next_obs", self.next_obs.len(), n * obs_dim),
            ("done", self.done.len(), n),
        ];
        for (name, found, expected) in fields {
            if found != expected {
                return Err(AgentError::Shape(format!(
                    "batch.{name} has {found} numbers, expected {expected} ({n} rows)"
                )));
            }
        }
        Ok(())
    }
}

/// An extra term of the actor's loss ([`Td3::update_with_actor_term`]): from the actor's
/// actions in environment units to a one-element loss tensor.
pub type ActorTerm<'a> = &'a dyn Fn(Tensor<2>) -> Result<Tensor<1>, AgentError>;

/// An [`ActorTerm`] before its batch is known: `term(z, actions)` of the batch's states in the
/// subgoal space (row-major) and the actor's actions (HRAC's adjacency penalty).
pub type SubgoalActorTerm<'a> =
    Box<dyn Fn(&[f32], Tensor<2>) -> Result<Tensor<1>, AgentError> + 'a>;

/// What one [`Td3::update`] measured (cleanrl's `losses/*` metrics).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Td3Losses {
    /// `L(Q1, y) + L(Q2, y)`, L the critic regression ([`crate::loss::critic_regression`]:
    /// the mean squared error, or Huber's).
    pub critic_loss: f32,
    /// `-mean(Q1(s, mu(s)))` plus any extra term ([`Td3::update_with_actor_term`]), on the
    /// updates that also step the actor.
    pub actor_loss: Option<f32>,
    /// The extra term of the actor loss alone, where one was given and the actor stepped.
    pub actor_term: Option<f32>,
    /// Mean of Q1 over the batch (`losses/qf1_values`).
    pub q_mean: f32,
}

/// A TD3 learner: actor, twin critics, their targets and Adam optimisers.
pub struct Td3 {
    spec: PolicySpec,
    config: Td3Config,
    device: Device,
    actor: Actor,
    critic: TwinCritic,
    actor_target: Actor,
    critic_target: TwinCritic,
    actor_optim: ModuleOptimizer,
    critic_optim: ModuleOptimizer,
    /// Action scale and offset as `[1, action_dim]` rows (constants, built once).
    action_scale: Tensor<2>,
    action_offset: Tensor<2>,
    rng: TrainingRng,
    updates: u64,
    /// Coefficient of `E[u^2]` in the actor loss, `u` the pre-tanh actions (0: plain TD3).
    pre_tanh_penalty: f32,
    /// The critics' loss on their TD errors.
    critic_loss: CriticLoss,
    /// The units of `policy_noise` and `noise_clip`.
    target_noise: TargetNoise,
    backend: crate::device::Backend,
}

impl Td3 {
    /// A fresh learner for observations of `obs_dim` numbers and actions within `bounds`, on
    /// `backend`'s autodiff device; networks and noise are seeded by `seed`.
    pub fn new(
        obs_dim: usize,
        bounds: ActionBounds,
        config: &Td3Config,
        backend: crate::device::Backend,
        seed: u64,
    ) -> Self {
        let spec = PolicySpec {
            obs_dim,
            hidden: config.hidden,
            bounds,
        };
        let device = backend.autodiff_device();
        device.seed(seed);
        let act_dim = spec.bounds.dim();
        let actor = Actor::new(obs_dim, config.hidden, act_dim, &device);
        let critic = TwinCritic::new(obs_dim, config.hidden, act_dim, &device);
        let row = |v: &[f32]| Tensor::from_data(TensorData::new(v.to_vec(), [1, act_dim]), &device);
        Self {
            actor_target: actor.valid(),
            critic_target: critic.valid(),
            actor,
            critic,
            actor_optim: FusedAdam::default().init(),
            critic_optim: FusedAdam::default().init(),
            action_scale: row(&spec.bounds.scale),
            action_offset: row(&spec.bounds.offset),
            spec,
            config: config.clone(),
            device,
            rng: TrainingRng::seed_from_u64(seed),
            updates: 0,
            pre_tanh_penalty: 0.0,
            critic_loss: CriticLoss::Mse,
            target_noise: TargetNoise::Bound,
            backend,
        }
    }

    /// The same learner with `penalty * E[u^2]` added to the actor loss, `u` the actor's
    /// pre-tanh outputs (`td3.high_pre_tanh_penalty` for the high level). A saturated tanh
    /// passes no gradient, so an actor that has pushed its actions onto the bound stays there
    /// whatever the critic says; the penalty's gradient `2 penalty u` does not vanish.
    pub fn with_pre_tanh_penalty(mut self, penalty: f32) -> Self {
        self.pre_tanh_penalty = penalty;
        self
    }

    /// The same learner with its critics regressed by `loss` ([`loss::critic_regression`])
    /// and its target-policy smoothing noise in `units` (`td3.high_critic_loss` and
    /// `td3.high_target_noise` for the high level; TD3's `mse` and `bound` otherwise).
    pub fn with_critic_targets(mut self, loss: CriticLoss, units: TargetNoise) -> Self {
        (self.critic_loss, self.target_noise) = (loss, units);
        self
    }

    /// The same learner with discount factor `gamma` in its targets in place of
    /// `config.discount` (`td3.low_discount` for the low level).
    pub fn with_discount(mut self, gamma: f32) -> Self {
        self.config.discount = gamma;
        self
    }

    /// Sizes and bounds of the policy (what [`PolicyNet::from_bytes`] needs).
    pub fn spec(&self) -> &PolicySpec {
        &self.spec
    }

    /// The backend the networks train on.
    pub fn backend(&self) -> crate::device::Backend {
        self.backend
    }

    /// Gradient updates done so far.
    pub fn updates(&self) -> u64 {
        self.updates
    }

    /// The deterministic action for one observation, environment units (no exploration noise).
    pub fn act(&self, obs: &[f32]) -> Result<Vec<f32>, AgentError> {
        self.act_batch(obs)
    }

    /// Deterministic actions for `obs.len() / obs_dim` observations, row-major, environment units.
    pub fn act_batch(&self, obs: &[f32]) -> Result<Vec<f32>, AgentError> {
        let rows = self.spec.rows(obs)?;
        let x = self.tensor(obs, rows, self.spec.obs_dim).inner();
        let a = self.actor.valid().forward(x) * self.action_scale.clone().inner()
            + self.action_offset.clone().inner();
        Ok(a.into_data().try_to_vec::<f32>().expect("f32 actions"))
    }

    /// One TD3 gradient update: critics every call, actor and targets every
    /// `config.policy_delay` calls.
    pub fn update(&mut self, batch: &Batch<'_>) -> Result<Td3Losses, AgentError> {
        self.update_with_actor_term(batch, None)
    }

    /// [`Td3::update`] with `actor_term(actions)` added to the actor's loss, `actions` the
    /// actor's `[batch, action_dim]` outputs for the batch's observations in environment units
    /// (HRAC's adjacency penalty on the high level's subgoals).
    pub fn update_with_actor_term(
        &mut self,
        batch: &Batch<'_>,
        actor_term: Option<ActorTerm<'_>>,
    ) -> Result<Td3Losses, AgentError> {
        let (od, ad, n) = (self.spec.obs_dim, self.spec.bounds.dim(), batch.len());
        batch.check(od, ad)?;
        let noise = self.smoothing_noise(n);
        let cfg = &self.config;

        // ---- batch -> tensors (actions to normalised units) ----
        let obs = self.tensor(batch.obs, n, od);
        let next_obs = self.tensor(batch.next_obs, n, od).inner();
        let action = (self.tensor(batch.action, n, ad) - self.action_offset.clone())
            / self.action_scale.clone();
        let reward = self.tensor(batch.reward, n, 1).inner();
        let not_done = (self.tensor(batch.done, n, 1).inner() - 1.0) * -1.0;

        // ---- targets: y = r + gamma (1 - d) min_i Q'_i(s', clip(mu'(s') + clip(eps))) ----
        let noise = self.tensor(&noise, n, ad).inner();
        let next_action = (self.actor_target.forward(next_obs.clone()) + noise).clamp(-1.0, 1.0);
        let (q1_next, q2_next) = self.critic_target.forward(next_obs, next_action);
        let min_qf_next_target = q1_next.min_pair(q2_next);
        let y = (reward + not_done * min_qf_next_target * cfg.discount).autodiff();

        // ---- critic loss and step ----
        let (q1, q2) = self.critic.forward(obs.clone(), action);
        let q_mean = q1.clone().mean();
        let critic_loss = loss::critic_regression(q1, y.clone(), self.critic_loss)
            + loss::critic_regression(q2, y, self.critic_loss);
        let grads = GradientsParams::from_grads(critic_loss.backward(), &self.critic);
        let critic = take_module(&mut self.critic, &self.critic_target);
        self.critic = self.critic_optim.step(cfg.critic_lr, critic, grads);

        // ---- delayed actor step and Polyak targets ----
        self.updates += 1;
        let (mut actor_loss, mut actor_term_value) = (None, None);
        if self.updates.is_multiple_of(cfg.policy_delay as u64) {
            let frozen = self.critic.valid(); // constants here: no critic weight grads
            let pre_tanh = self.actor.pre_tanh(obs.clone());
            let mu = pre_tanh.clone().tanh();
            let mut loss = -frozen.q1(obs, mu.clone()).mean();
            if self.pre_tanh_penalty > 0.0 {
                // lambda E[u^2]: keeps the actor off tanh's flat tails (the bound).
                loss = loss + pre_tanh.square().mean() * self.pre_tanh_penalty;
            }
            if let Some(term) = actor_term {
                let actions = mu * self.action_scale.clone() + self.action_offset.clone();
                let term = term(actions)?;
                actor_term_value = Some(scalar(term.clone()));
                loss = loss + term;
            }
            let grads = GradientsParams::from_grads(loss.backward(), &self.actor);
            let actor = take_module(&mut self.actor, &self.actor_target);
            self.actor = self.actor_optim.step(cfg.actor_lr, actor, grads);
            actor_loss = Some(scalar(loss));
            self.actor_target = polyak_update(self.actor_target.clone(), &self.actor, cfg.tau);
            self.critic_target = polyak_update(self.critic_target.clone(), &self.critic, cfg.tau);
        }
        Ok(Td3Losses {
            critic_loss: scalar(critic_loss),
            actor_loss,
            actor_term: actor_term_value,
            q_mean: scalar(q_mean),
        })
    }

    /// Target-policy smoothing noise for `rows` actions, row-major, in normalised units:
    /// `clip(N(0, policy_noise^2), -noise_clip, noise_clip)`, both in units of the bound or,
    /// with [`TargetNoise::Absolute`], of the action space (divided by each half-range).
    fn smoothing_noise(&mut self, rows: usize) -> Vec<f32> {
        let (cfg, scale) = (&self.config, &self.spec.bounds.scale);
        let mut noise = Vec::with_capacity(rows * scale.len());
        for _ in 0..rows {
            for half_range in scale {
                let e: f32 = self.rng.sample(StandardNormal);
                let e = (e * cfg.policy_noise).clamp(-cfg.noise_clip, cfg.noise_clip);
                noise.push(match self.target_noise {
                    TargetNoise::Bound => e,
                    TargetNoise::Absolute => e / half_range,
                });
            }
        }
        noise
    }

    /// The actor's weights as bytes for [`PolicyNet::from_bytes`] (broadcast to actors).
    pub fn actor_bytes(&self) -> Result<Vec<u8>, AgentError> {
        weights::to_bytes(&self.actor.valid())
    }

    /// The critics' weights as bytes (checkpoints).
    pub fn critic_bytes(&self) -> Result<Vec<u8>, AgentError> {
        weights::to_bytes(&self.critic.valid())
    }
}

impl Persisted for Td3 {
    /// Everything [`Td3::load_state_bytes`] needs to go on training exactly as this one would:
    /// the four networks, both optimisers' states, the noise RNG and the update count.
    fn state_bytes(&self) -> Result<Vec<u8>, AgentError> {
        state::encode(&Td3State {
            actor: self.actor_bytes()?,
            critic: self.critic_bytes()?,
            actor_target: weights::to_bytes(&self.actor_target)?,
            critic_target: weights::to_bytes(&self.critic_target)?,
            actor_optim: state::optimizer_bytes(&self.actor_optim)?,
            critic_optim: state::optimizer_bytes(&self.critic_optim)?,
            rng: RngState::of(&self.rng),
            updates: self.updates,
        })
    }

    /// Loads what [`Td3::state_bytes`] wrote, from a `Td3` of the same shapes.
    fn load_state_bytes(&mut self, bytes: &[u8]) -> Result<(), AgentError> {
        let saved: Td3State = state::decode(bytes, "TD3 state")?;
        let actor = weights::with_bytes(self.actor.valid(), &saved.actor)?;
        let critic = weights::with_bytes(self.critic.valid(), &saved.critic)?;
        let actor_target = weights::with_bytes(self.actor_target.clone(), &saved.actor_target)?;
        let critic_target = weights::with_bytes(self.critic_target.clone(), &saved.critic_target)?;
        let fresh = || FusedAdam::default().init();
        self.actor_optim = state::load_optimizer(fresh(), &saved.actor_optim)?;
        self.critic_optim = state::load_optimizer(fresh(), &saved.critic_optim)?;
        self.actor = actor.to_device(&self.device).train();
        self.critic = critic.to_device(&self.device).train();
        self.actor_target = actor_target;
        self.critic_target = critic_target;
        self.rng = saved.rng.restore();
        self.updates = saved.updates;
        Ok(())
    }
}

impl Td3 {
    /// `[rows, cols]` tensor on the autodiff device from a row-major slice.
    fn tensor(&self, data: &[f32], rows: usize, cols: usize) -> Tensor<2> {
        Tensor::from_data(TensorData::new(data.to_vec(), [rows, cols]), &self.device)
    }
}

/// What [`Td3::state_bytes`] saves.
#[derive(Serialize, Deserialize)]
struct Td3State {
    actor: Vec<u8>,
    critic: Vec<u8>,
    actor_target: Vec<u8>,
    critic_target: Vec<u8>,
    actor_optim: Vec<u8>,
    critic_optim: Vec<u8>,
    rng: RngState,
    updates: u64,
}

/// Moves `module` out of its slot, leaving a cheap stand-in (`stand_in`'s shared weights) until
/// the caller puts the stepped module back. The optimiser then holds the only handle to the
/// weights and updates them without copying them first.
fn take_module<M: Module>(module: &mut M, stand_in: &M) -> M {
    std::mem::replace(module, stand_in.clone())
}

fn scalar(t: Tensor<1>) -> f32 {
    t.into_scalar::<f32>()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn absolute_smoothing_noise_is_the_bound_units_noise_over_the_half_range() {
        let config = Td3Config {
            hidden: 8,
            ..Td3Config::default()
        };
        let bounds = ActionBounds::symmetric(2, 10.0);
        let td3 = || {
            Td3::new(
                3,
                bounds.clone(),
                &config,
                crate::device::Backend::default(),
                7,
            )
        };
        let mut bound = td3();
        let mut absolute = td3().with_critic_targets(CriticLoss::Mse, TargetNoise::Absolute);
        let (bound, absolute) = (bound.smoothing_noise(500), absolute.smoothing_noise(500));
        let largest = |v: &[f32]| v.iter().fold(0.0_f32, |m, e| m.max(e.abs()));
        // policy_noise 0.2 clipped at 0.5: of the bound (5 in action units), or 0.5 itself
        assert!(largest(&bound) <= 0.5 && largest(&bound) > 0.45);
        assert!(largest(&absolute) <= 0.05 && largest(&absolute) > 0.045);
        for (b, a) in bound.iter().zip(&absolute) {
            assert!((a * 10.0 - b).abs() < 1e-6);
        }
    }
}
