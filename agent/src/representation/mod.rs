//! The causal subgoal representation (sections IV-A and IV-B; appendix A.2-A.4): encoders
//! `phi_c`, `phi_nc`, decoder `d`, latent dynamics, and their training on `L_repr` (eq. 10).
//!
//! # One update round (Algorithm 1, line 18: every `update_every_episodes` episodes)
//! ```text
//! repr.begin_round(&store, &mut rng)?;          // phi_c,old snapshot; S_prio u S_start
//! for _ in 0..config.updates_per_round {
//!     let batch = repr.sample_batch(&store, &mut rng).expect("store not empty");
//!     let losses = repr.update(&batch)?;       // every term reported separately
//! }
//! ```
//! then broadcast [`Representation::causal_encoder_bytes`] to actors and refresh the visit
//! counts ([`crate::counts::VisitCounts::refresh`] with [`Representation::embed_visited`]).
//!
//! # Decisions where the paper is silent
//! - `phi_{c,old}` of eq. (9) is a frozen copy of `phi_c` taken by
//!   [`Representation::begin_round`], i.e. "before the network update" means before the round
//!   of `updates_per_round` gradient steps. A copy taken before every single step would make
//!   `L_stb` and its gradient identically zero. [`Representation::new`] takes the first one.
//! - The priority set `S_prio`: ranking every state of a store of up to 2,000 episodes by its
//!   own InfoNCE loss costs about as many encoder passes as the whole round. Instead
//!   `begin_round` draws [`PRIORITY_CANDIDATES`] anchors exactly as `L_nce` does (each with its
//!   own positives and negatives), computes each one's loss under the current `phi_c`, and
//!   keeps the `priority_fraction` (30%) with the lowest loss. `S_start` is every episode's
//!   first `H` states. With `stability_sampling = "union"`, `L_stb` draws `batch_size` states
//!   uniformly from the union (duplicates removed): then about 1,200 priority states stand
//!   against 40,000 start states and 87-97% of each batch are start states. With
//!   `"paper-proportions"` each draw comes from `S_prio` with the probability a priority set of
//!   `priority_fraction` of all stored states would have, `0.3 N / (0.3 N + |S_start|)`, and
//!   uniformly within the chosen set: the paper's batch composition, at the ranking cost of
//!   the sample.
//! - Disabled terms (coefficient 0, the ablations of Fig. 5) are not computed at all and are
//!   reported as `None`.
//! - `L_dyn` has stop-gradients on all its latent inputs and targets (eq. 5 as written), so
//!   only the reconstruction, contrastive and stability terms shape the encoders, unless
//!   `dyn_gradient = "through-inputs"` lets its inputs carry gradients into the encoders.
//!
//! `causal = false` (one undivided latent): [`CausalEncoder`] is then the single encoder of
//! `causal_dim + non_causal_dim` outputs, its first `causal_dim` outputs are the subgoal space
//! (`z_c` in every loss), the remaining ones play `z_nc` for the decoder and the dynamics, and
//! the dynamics have no mask.

mod dynamics;
mod encoder;

pub use dynamics::{DynamicsPrediction, LatentDynamics, TokenLinear};
pub use encoder::{CausalEncoder, Decoder, NonCausalEncoder};

use burn::module::Module;
use burn::optim::{GradientsParams, ModuleOptimizer};
use burn::tensor::{Device, Tensor};
use csr_config::{RepresentationConfig, StabilitySampling};
use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::adam::FusedAdam;
use crate::device::Backend;
use crate::episodes::{ContrastiveBatch, EpisodeStore, StateRef, TransitionBatch};
use crate::subgoal_space::{self, SubgoalEncoder};
use crate::{AgentError, loss, state, weights};
pub(crate) use encoder::{row_count, tensor};

/// Anchors ranked by their InfoNCE loss to pick the priority set of eq. (9).
pub const PRIORITY_CANDIDATES: usize = 4096;

/// Rows per encoder pass when embedding many states.
const EMBED_CHUNK: usize = 8192;

/// The latent of a batch of states.
#[derive(Debug, Clone)]
pub struct Latent {
    /// `z_c`, `[batch, causal_dim]`.
    pub z_c: Tensor<2>,
    /// `z_nc`, `[batch, non_causal_dim]`.
    pub z_nc: Tensor<2>,
}

/// Encoders and decoder: everything that the encoder optimiser (`encoder_lr`) trains.
#[derive(Module, Debug)]
pub struct Encoders {
    /// `phi_c` (the whole encoder without `causal`).
    pub causal: CausalEncoder,
    /// `phi_nc`; `None` without `causal`.
    pub non_causal: Option<NonCausalEncoder>,
    /// `d`.
    pub decoder: Decoder,
}

impl Encoders {
    /// `(z_c, z_nc)` of a batch of observations.
    ///
    /// # Shapes
    /// - `obs`: `[batch, obs_dim]`
    /// - output: `z_c`: `[batch, causal_dim]`, `z_nc`: `[batch, non_causal_dim]`
    pub fn encode(&self, obs: Tensor<2>) -> Latent {
        match &self.non_causal {
            Some(phi_nc) => Latent {
                z_c: self.causal.forward(obs.clone()),
                z_nc: phi_nc.forward(obs),
            },
            None => {
                let z = self.causal.forward_all(obs);
                let [_, width] = z.dims();
                let c = self.causal.causal_dim();
                Latent {
                    z_c: z.clone().narrow(1, 0, c),
                    z_nc: z.narrow(1, c, width - c),
                }
            }
        }
    }
}

/// The data of one gradient step on `L_repr`, row-major (see [`Representation::sample_batch`]).
#[derive(Debug, Clone, PartialEq)]
pub struct ReprBatch {
    /// Transitions for `L_rec` (4) and `L_dyn` (5).
    pub transitions: TransitionBatch,
    /// Anchors, positives and negatives for `L_nce` (7); `None` when the term is off.
    pub contrastive: Option<ContrastiveBatch>,
    /// States of `S_prio u S_start` for `L_stb` (9), `[n, obs_dim]`; empty when the term is off.
    pub stability_states: Vec<f32>,
}

/// What one [`Representation::update`] measured, each term before its coefficient; `None` for
/// a disabled term (`losses/<term>` metrics).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReprLosses {
    /// `L_rec`, eq. (4).
    pub reconstruction: Option<f32>,
    /// `L_dyn`, eq. (5).
    pub dynamics: Option<f32>,
    /// `L_nce`, eq. (7).
    pub nce: Option<f32>,
    /// `L_stb`, eq. (9).
    pub stability: Option<f32>,
    /// `L_repr`, eq. (10), with its coefficients.
    pub total: f32,
}

/// What [`Representation::state_bytes`] saves.
#[derive(Serialize, Deserialize)]
struct RepresentationState {
    encoders: Vec<u8>,
    dynamics: Vec<u8>,
    encoder_optim: Vec<u8>,
    dynamics_optim: Vec<u8>,
    updates: u64,
}

/// The state of the current update round.
#[derive(Debug)]
struct Round {
    /// `phi_{c,old}` of eq. (9), frozen, on the plain device.
    old_causal: CausalEncoder,
    /// Where `L_stb` draws its states from ([`StabilitySampling`]).
    stability: StabilitySets,
}

/// The states `L_stb` draws from in a round: from `first` with probability `first_share`,
/// else from `second`, uniformly within each.
#[derive(Debug, Default)]
struct StabilitySets {
    first: Vec<StateRef>,
    second: Vec<StateRef>,
    first_share: f64,
}

/// The share of `S_prio` in `S_prio u S_start` when `S_prio` holds `fraction` of all
/// `stored_states` (the paper's sizes): `fraction N / (fraction N + |S_start|)`.
fn paper_priority_share(stored_states: usize, start_states: usize, fraction: f32) -> f64 {
    let priority = f64::from(fraction) * stored_states as f64;
    let total = priority + start_states as f64;
    if total > 0.0 { priority / total } else { 0.0 }
}

impl StabilitySets {
    fn is_empty(&self) -> bool {
        self.first.is_empty() && self.second.is_empty()
    }

    fn draw(&self, rng: &mut impl Rng) -> StateRef {
        let from_first =
            self.second.is_empty() || (!self.first.is_empty() && rng.random_bool(self.first_share));
        let set = if from_first {
            &self.first
        } else {
            &self.second
        };
        set[rng.random_range(0..set.len())]
    }
}

/// The representation model and its training (see the module docs).
pub struct Representation {
    config: RepresentationConfig,
    /// `H`: the adjacency window of `L_nce` and the length of `S_start`.
    window: usize,
    obs_dim: usize,
    action_dim: usize,
    device: Device,
    encoders: Encoders,
    dynamics: LatentDynamics,
    encoder_optim: ModuleOptimizer,
    dynamics_optim: ModuleOptimizer,
    round: Round,
    updates: u64,
}

impl Representation {
    /// A fresh model for observations of `obs_dim` and actions of `action_dim` numbers, on
    /// `backend`'s autodiff device, seeded by `seed`. `window` is `hierarchy.subgoal_interval`.
    pub fn new(
        config: &RepresentationConfig,
        window: usize,
        obs_dim: usize,
        action_dim: usize,
        backend: Backend,
        seed: u64,
    ) -> Self {
        let device = backend.autodiff_device();
        device.seed(seed);
        let encoders = Encoders {
            causal: CausalEncoder::new(config, obs_dim, &device),
            non_causal: config
                .causal
                .then(|| NonCausalEncoder::new(config, obs_dim, &device)),
            decoder: Decoder::new(config, obs_dim, &device),
        };
        Self {
            window,
            obs_dim,
            action_dim,
            dynamics: LatentDynamics::new(config, action_dim, &device),
            encoder_optim: FusedAdam::default().init(),
            dynamics_optim: FusedAdam::default().init(),
            round: Round {
                old_causal: encoders.causal.valid(),
                stability: StabilitySets::default(),
            },
            encoders,
            config: config.clone(),
            device,
            updates: 0,
        }
    }

    /// The config it was built with.
    pub fn config(&self) -> &RepresentationConfig {
        &self.config
    }

    /// Gradient steps done so far.
    pub fn updates(&self) -> u64 {
        self.updates
    }

    /// The trained networks (read-only: tests, inspection).
    pub fn encoders(&self) -> &Encoders {
        &self.encoders
    }

    /// The latent dynamics model (read-only).
    pub fn dynamics(&self) -> &LatentDynamics {
        &self.dynamics
    }

    /// Starts an update round: snapshots `phi_{c,old}` and builds `S_prio u S_start` from
    /// `store` (see the module docs).
    ///
    /// # Errors
    /// [`AgentError::Shape`] when the store's rows do not fit the model.
    pub fn begin_round(
        &mut self,
        store: &EpisodeStore,
        rng: &mut impl Rng,
    ) -> Result<(), AgentError> {
        let old_causal = self.encoders.causal.valid();
        let mut stability = StabilitySets::default();
        if self.config.stb_coef > 0.0 {
            let start = store.start_states(self.window);
            let mut priority = Vec::new();
            if let Some(candidates) = store.sample_contrastive(
                PRIORITY_CANDIDATES,
                self.config.nce_positives,
                self.config.nce_negatives,
                self.window,
                rng,
            ) {
                let per_anchor = self
                    .nce_per_anchor(&old_causal, &candidates)?
                    .into_data()
                    .try_into_vec::<f32>()
                    .expect("f32 losses");
                let mut ranked: Vec<(f32, StateRef)> =
                    per_anchor.into_iter().zip(candidates.anchor_refs).collect();
                ranked.sort_by(|a, b| a.0.total_cmp(&b.0));
                let keep = (ranked.len() as f32 * self.config.priority_fraction).round() as usize;
                priority.extend(ranked.into_iter().take(keep).map(|(_, s)| s));
            }
            stability = match self.config.stability_sampling {
                StabilitySampling::Union => {
                    let mut union = [priority, start].concat();
                    union.sort_unstable();
                    union.dedup();
                    StabilitySets {
                        first: union,
                        second: Vec::new(),
                        first_share: 1.0,
                    }
                }
                StabilitySampling::PaperProportions => StabilitySets {
                    first_share: paper_priority_share(
                        store.num_transitions() + store.len(),
                        start.len(),
                        self.config.priority_fraction,
                    ),
                    first: priority,
                    second: start,
                },
            };
        }
        self.round = Round {
            old_causal,
            stability,
        };
        Ok(())
    }

    /// Draws the data of one gradient step from `store`: `batch_size` transitions, as many
    /// anchors with `nce_positives` / `nce_negatives` each, and as many states of the round's
    /// `S_prio u S_start`. `None` when the store is empty.
    pub fn sample_batch(&self, store: &EpisodeStore, rng: &mut impl Rng) -> Option<ReprBatch> {
        if store.is_empty() {
            return None;
        }
        let cfg = &self.config;
        let n = cfg.batch_size;
        let contrastive = (cfg.nce_coef > 0.0)
            .then(|| {
                store.sample_contrastive(n, cfg.nce_positives, cfg.nce_negatives, self.window, rng)
            })
            .flatten();
        let sets = &self.round.stability;
        let stability_states = if cfg.stb_coef > 0.0 && !sets.is_empty() {
            let picks: Vec<StateRef> = (0..n).map(|_| sets.draw(rng)).collect();
            store.rows(&picks)
        } else {
            Vec::new()
        };
        Some(ReprBatch {
            transitions: store.sample_transitions(n, rng),
            contrastive,
            stability_states,
        })
    }

    /// One Adam step on `L_repr` (eq. 10): the encoders and decoder with `encoder_lr`, the
    /// dynamics with `dynamics_lr`. Terms whose coefficient is 0, or whose data the batch
    /// lacks, are skipped.
    ///
    /// # Errors
    /// [`AgentError::Shape`] when the batch rows do not fit the model.
    pub fn update(&mut self, batch: &ReprBatch) -> Result<ReprLosses, AgentError> {
        let cfg = self.config.clone();
        let (od, ad) = (self.obs_dim, self.action_dim);
        let zero = || Tensor::<1>::zeros([1], &self.device);

        // ---- L_cau (6) = dyn_coef L_dyn (5) + c L_rec (4) ----
        let t = &batch.transitions;
        let mut reconstruction = None;
        let mut dynamics = None;
        let mut causal = zero();
        if cfg.rec_coef > 0.0 || cfg.dyn_coef > 0.0 {
            let n = row_count(&t.observations, od, "observation")?;
            check_rows(&t.next_observations, n, od, "next observation")?;
            check_rows(&t.actions, n, ad, "action")?;
            let obs = tensor(&t.observations, n, od, &self.device);
            let next_obs = tensor(&t.next_observations, n, od, &self.device);
            let latent = self.encoders.encode(obs.clone());
            let next_latent = self.encoders.encode(next_obs.clone());
            let rec = if cfg.rec_coef > 0.0 {
                let decoder = &self.encoders.decoder;
                let rec = loss::reconstruction_loss(
                    obs,
                    decoder.forward(latent.z_c.clone(), latent.z_nc.clone()),
                    next_obs,
                    decoder.forward(next_latent.z_c.clone(), next_latent.z_nc.clone()),
                );
                reconstruction = Some(rec.clone());
                rec
            } else {
                zero()
            };
            let dyn_ = if cfg.dyn_coef > 0.0 {
                let action = tensor(&t.actions, n, ad, &self.device);
                let d = loss::dynamics_loss(
                    &self.dynamics,
                    &latent,
                    action,
                    &next_latent,
                    cfg.dyn_gradient,
                );
                dynamics = Some(d.clone());
                d
            } else {
                zero()
            };
            causal = loss::causal_loss(dyn_, rec, cfg.dyn_coef, cfg.rec_coef);
        }

        // ---- L_nce (7)-(8) ----
        let nce = match &batch.contrastive {
            Some(c) if cfg.nce_coef > 0.0 => {
                Some(self.nce_per_anchor(&self.encoders.causal, c)?.mean())
            }
            _ => None,
        };

        // ---- L_stb (9) against phi_{c,old} ----
        let stability = if cfg.stb_coef > 0.0 && !batch.stability_states.is_empty() {
            let rows = row_count(&batch.stability_states, od, "stability state")?;
            let states = tensor(&batch.stability_states, rows, od, &self.device);
            let old = self.round.old_causal.forward(states.clone().inner());
            Some(loss::stability_loss(
                self.encoders.causal.forward(states),
                old.autodiff(),
            ))
        } else {
            None
        };

        // ---- L_repr (10), one step per optimiser ----
        if reconstruction.is_none() && dynamics.is_none() && nce.is_none() && stability.is_none() {
            return Ok(ReprLosses {
                reconstruction: None,
                dynamics: None,
                nce: None,
                stability: None,
                total: 0.0,
            });
        }
        let total = loss::representation_loss(
            causal,
            nce.clone().unwrap_or_else(zero),
            stability.clone().unwrap_or_else(zero),
            cfg.nce_coef,
            cfg.stb_coef,
        );
        let mut grads = total.backward();
        let encoder_grads = GradientsParams::from_module(&mut grads, &self.encoders);
        let dynamics_grads = GradientsParams::from_module(&mut grads, &self.dynamics);
        if !encoder_grads.is_empty() {
            self.encoders =
                self.encoder_optim
                    .step(cfg.encoder_lr, self.encoders.clone(), encoder_grads);
        }
        if !dynamics_grads.is_empty() {
            self.dynamics =
                self.dynamics_optim
                    .step(cfg.dynamics_lr, self.dynamics.clone(), dynamics_grads);
        }
        self.updates += 1;
        let value = |t: Option<Tensor<1>>| t.map(|t| t.into_scalar::<f32>());
        Ok(ReprLosses {
            reconstruction: value(reconstruction),
            dynamics: value(dynamics),
            nce: value(nce),
            stability: value(stability),
            total: total.into_scalar::<f32>(),
        })
    }

    /// `phi_c` of row-major observations, row-major `[rows, causal_dim]`, without gradients.
    pub fn encode_causal(&self, obs: &[f32]) -> Result<Vec<f32>, AgentError> {
        self.encoders.causal.valid().encode_rows(obs)
    }

    /// The subgoal-space coordinates of row-major observations ([`crate::subgoal_space`]):
    /// `phi_c(s)`, or the robot's xy with `subgoal_space = "xy"`.
    pub fn encode_subgoals(&self, obs: &[f32]) -> Result<Vec<f32>, AgentError> {
        self.subgoal_encoder().encode(obs)
    }

    /// A snapshot of [`Representation::encode_subgoals`] as it is now, detached from training.
    pub fn subgoal_encoder(&self) -> SubgoalEncoder {
        SubgoalEncoder::new(self.config.subgoal_space, self.encoders.causal.valid())
    }

    /// The subgoal-space coordinates of every visited state of `store`
    /// ([`EpisodeStore::visited_rows`]), for the [`crate::counts::VisitCounts::refresh`]
    /// re-embedding.
    pub fn embed_visited(&self, store: &EpisodeStore) -> Vec<f32> {
        let phi_c = self.encoders.causal.valid();
        store
            .visited_rows()
            .chunks(EMBED_CHUNK * self.obs_dim)
            .flat_map(|rows| {
                subgoal_space::encode(self.config.subgoal_space, &phi_c, rows)
                    .expect("store rows have obs_dim")
            })
            .collect()
    }

    /// `phi_c`'s weights, for [`CausalEncoder::from_bytes`] on actors.
    pub fn causal_encoder_bytes(&self) -> Result<Vec<u8>, AgentError> {
        self.encoders.causal.to_bytes()
    }

    /// Encoders, decoder and dynamics weights (checkpoints).
    pub fn to_bytes(&self) -> Result<(Vec<u8>, Vec<u8>), AgentError> {
        Ok((
            weights::to_bytes(&self.encoders.valid())?,
            weights::to_bytes(&self.dynamics.valid())?,
        ))
    }

    /// Everything [`Representation::load_state_bytes`] needs to go on training as this one
    /// would: the weights, both optimisers' states and the update count. A checkpoint is taken
    /// between update rounds, and each round begins by taking `phi_{c,old}` and the stability
    /// sets anew, so they are not saved.
    pub fn state_bytes(&self) -> Result<Vec<u8>, AgentError> {
        let (encoders, dynamics) = self.to_bytes()?;
        state::encode(&RepresentationState {
            encoders,
            dynamics,
            encoder_optim: state::optimizer_bytes(&self.encoder_optim)?,
            dynamics_optim: state::optimizer_bytes(&self.dynamics_optim)?,
            updates: self.updates,
        })
    }

    /// Loads what [`Representation::state_bytes`] wrote, from a model of the same config and
    /// shapes; the loaded `phi_c` becomes `phi_{c,old}`.
    pub fn load_state_bytes(&mut self, bytes: &[u8]) -> Result<(), AgentError> {
        let saved: RepresentationState = state::decode(bytes, "representation state")?;
        let mut encoders = self.encoders.valid();
        weights::load_bytes(&mut encoders, &saved.encoders)?;
        let mut dynamics = self.dynamics.valid();
        weights::load_bytes(&mut dynamics, &saved.dynamics)?;
        let fresh = || FusedAdam::default().init();
        self.encoder_optim = state::load_optimizer(fresh(), &saved.encoder_optim)?;
        self.dynamics_optim = state::load_optimizer(fresh(), &saved.dynamics_optim)?;
        self.round.old_causal = encoders.causal.clone();
        self.encoders = encoders.to_device(&self.device).train();
        self.dynamics = dynamics.to_device(&self.device).train();
        self.updates = saved.updates;
        Ok(())
    }

    /// Per-anchor `L_nce` of a contrastive batch under `phi_c` (eq. 7-8).
    ///
    /// # Shapes
    /// - output: `[anchors]`
    fn nce_per_anchor(
        &self,
        phi_c: &CausalEncoder,
        batch: &ContrastiveBatch,
    ) -> Result<Tensor<1>, AgentError> {
        let od = self.obs_dim;
        let n = row_count(&batch.anchors, od, "anchor")?;
        let (p, q) = (batch.num_positives, batch.num_negatives);
        check_rows(&batch.positives, n * p, od, "positive")?;
        check_rows(&batch.negatives, n * q, od, "negative")?;
        let device = phi_c.device();
        let c = phi_c.causal_dim();
        let encode = |rows: &[f32], count: usize| phi_c.forward(tensor(rows, count, od, &device));
        Ok(loss::nce_loss_per_anchor(
            encode(&batch.anchors, n),
            encode(&batch.positives, n * p).reshape([n, p, c]),
            encode(&batch.negatives, n * q).reshape([n, q, c]),
            self.config.nce_temperature,
            self.config.nce_offset,
        ))
    }
}

/// Checks that `data` holds `rows` rows of `width`.
fn check_rows(data: &[f32], rows: usize, width: usize, what: &str) -> Result<(), AgentError> {
    if data.len() != rows * width {
        return Err(AgentError::Shape(format!(
            "{} {what} numbers, expected {rows} rows of {width}",
            data.len()
        )));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand::rngs::StdRng;

    #[test]
    fn the_paper_proportions_by_hand() {
        // 2,000 episodes of 500 steps: 1,002,000 states, 40,000 start states, 30%.
        let share = paper_priority_share(1_002_000, 40_000, 0.3);
        assert!((share - 300_600.0 / 340_600.0).abs() < 1e-7, "{share}");
        assert_eq!(paper_priority_share(0, 0, 0.3), 0.0);
    }

    #[test]
    fn stability_draws_follow_the_share() {
        let state = |episode| StateRef { episode, step: 0 };
        let sets = StabilitySets {
            first: vec![state(1)],
            second: vec![state(2), state(3)],
            first_share: 0.75,
        };
        let mut rng = StdRng::seed_from_u64(0);
        let draws = 20_000;
        let first = (0..draws)
            .filter(|_| sets.draw(&mut rng) == state(1))
            .count();
        let share = first as f64 / draws as f64;
        assert!((share - 0.75).abs() < 0.02, "share {share}");
        let only_second = StabilitySets {
            first: Vec::new(),
            ..sets
        };
        assert!((0..100).all(|_| only_second.draw(&mut rng) != state(1)));
    }
}
