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
//! counts ([`crate::counts::VisitCounts::refresh`] with [`EpisodeStore::embed_visited`]).
//!
//! # Decisions where the paper is silent
//! - `phi_{c,old}` of eq. (9) is a frozen copy of `phi_c` taken by
//!   [`Representation::begin_round`], i.e. "before the network update" means before the round
//!   of `updates_per_round` gradient steps. A copy taken before every single step would make
//!   `L_stb` and its gradient identically zero. [`Representation::new`] takes the first one.
//! - The priority set `S_prio`: ranking every state of a store of up to 2,000 episodes by its
//!   own InfoNCE loss costs about as many encoder passes as the whole round. Instead
//!   `begin_round` draws [`PRIORITY_CANDIDATES`] anchors as `L_nce` does, each with its own
//!   positives and negatives (never from a pool, which 4,096 anchors would rank against one
//!   common set), computes each one's loss under the current `phi_c`, and keeps the
//!   `priority_fraction` (30%) with the lowest loss. `S_start` is every episode's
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
mod stack;

pub use dynamics::{DynamicsPrediction, LatentDynamics, TokenLinear};
pub use encoder::{CausalEncoder, Decoder, NonCausalEncoder};

use burn::module::Module;
use burn::optim::{GradientsParams, ModuleOptimizer};
use burn::tensor::{Device, Int, Tensor, TensorData};
use csr_config::{RepresentationConfig, StabilitySampling};
use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::adam::FusedAdam;
use crate::device::Backend;
use crate::episodes::{ContrastiveBatch, EpisodeStore, SlownessBatch, StateRef, TransitionBatch};
use crate::state::Persisted;
use crate::subgoal_space::SubgoalEncoder;
use crate::{AgentError, loss, state, weights};
pub(crate) use encoder::{row_count, tensor};
use stack::{Block, RowStack};

/// Anchors ranked by their InfoNCE loss to pick the priority set of eq. (9).
pub const PRIORITY_CANDIDATES: usize = 4096;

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
        self.latent(self.causal.forward_all(obs.clone()), obs)
    }

    /// The latent of `obs` whose `phi_c` network output ([`CausalEncoder::forward_all`]) is
    /// `phi_c_output`: `z_nc` from `phi_nc`, or from the rest of that output without `causal`.
    fn latent(&self, phi_c_output: Tensor<2>, obs: Tensor<2>) -> Latent {
        let c = self.causal.causal_dim();
        match &self.non_causal {
            Some(phi_nc) => Latent {
                z_c: phi_c_output,
                z_nc: phi_nc.forward(obs),
            },
            None => {
                let [_, width] = phi_c_output.dims();
                Latent {
                    z_c: phi_c_output.clone().narrow(1, 0, c),
                    z_nc: phi_c_output.narrow(1, c, width - c),
                }
            }
        }
    }
}

impl Latent {
    /// The latent of the rows of `block`.
    fn rows(&self, block: &Block) -> Latent {
        Latent {
            z_c: stack::rows(&self.z_c, block),
            z_nc: stack::rows(&self.z_nc, block),
        }
    }
}

/// Where a contrastive batch's anchors, positives and negatives lie in a [`RowStack`].
struct ContrastiveBlocks {
    anchors: Block,
    positives: Block,
    negatives: Block,
    /// Each anchor's negatives as rows of the `negatives` block, anchor-major; `None` where
    /// they are that block's rows in order (each negative its own draw).
    negative_rows: Option<Vec<u32>>,
}

impl ContrastiveBlocks {
    /// Checks `batch`'s shapes and stacks its rows.
    fn push(
        stack: &mut RowStack,
        batch: &ContrastiveBatch,
        obs_dim: usize,
    ) -> Result<Self, AgentError> {
        let n = row_count(&batch.anchors, obs_dim, "anchor")?;
        check_rows(
            &batch.positives,
            n * batch.num_positives,
            obs_dim,
            "positive",
        )?;
        let drawn = row_count(&batch.negatives, obs_dim, "negative")?;
        if batch.negative_rows.len() != n * batch.num_negatives
            || batch.negative_rows.iter().any(|&row| row as usize >= drawn)
        {
            return Err(AgentError::Shape(format!(
                "{} negative rows, expected {} rows below {drawn}",
                batch.negative_rows.len(),
                n * batch.num_negatives
            )));
        }
        let in_order = drawn == batch.negative_rows.len()
            && (0..).zip(&batch.negative_rows).all(|(i, &row)| row == i);
        Ok(Self {
            anchors: stack.push(&batch.anchors),
            positives: stack.push(&batch.positives),
            negatives: stack.push(&batch.negatives),
            negative_rows: (!in_order).then(|| batch.negative_rows.clone()),
        })
    }

    /// Per-anchor `L_nce` (eq. 7-8) from the stacked `z_c`.
    ///
    /// # Shapes
    /// - `z_c`: `[stacked rows, causal_dim]`
    /// - output: `[anchors]`
    fn nce_per_anchor(&self, z_c: &Tensor<2>, config: &RepresentationConfig) -> Tensor<1> {
        let (n, c) = (self.anchors.len(), config.causal_dim);
        let drawn = stack::rows(z_c, &self.negatives);
        let negatives = match &self.negative_rows {
            None => drawn,
            Some(rows) => {
                let rows: Vec<i64> = rows.iter().map(|&row| row.into()).collect();
                let len = rows.len();
                drawn.select(
                    0,
                    Tensor::<1, Int>::from_data(TensorData::new(rows, [len]), &z_c.device()),
                )
            }
        };
        let k = negatives.dims()[0] / n;
        let negatives = negatives.reshape([n, k, c]);
        let positives = stack::rows(z_c, &self.positives).reshape([n, self.positives.len() / n, c]);
        loss::nce_loss_per_anchor(
            stack::rows(z_c, &self.anchors),
            positives,
            negatives,
            config.nce_temperature,
            config.nce_offset,
        )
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
    /// Triples for LESSON's slowness objective; `None` when the term is off.
    pub slowness: Option<SlownessBatch>,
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
    /// LESSON's slowness objective ([`loss::slowness_loss`]; `method = "lesson"` only).
    pub slowness: Option<f32>,
    /// `L_repr`, eq. (10), with its coefficients, plus the slowness term with its own.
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
            let mut ranked = self.ranked_for_priority(&old_causal, store, rng)?;
            ranked.sort_by(|a, b| a.0.total_cmp(&b.0));
            let keep = (ranked.len() as f32 * self.config.priority_fraction).round() as usize;
            let priority: Vec<StateRef> = ranked.into_iter().take(keep).map(|(_, s)| s).collect();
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
                StabilitySampling::Priority => StabilitySets {
                    first: priority,
                    second: Vec::new(),
                    first_share: 1.0,
                },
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

    /// [`PRIORITY_CANDIDATES`] states of `store`, each with the loss that ranks it for
    /// `S_prio` under `phi_c`: its InfoNCE loss (eq. 7, CSR), or with `L_nce` off its slowness
    /// loss (HESS, which stabilises the states its triplet loss has learned).
    fn ranked_for_priority(
        &self,
        phi_c: &CausalEncoder,
        store: &EpisodeStore,
        rng: &mut impl Rng,
    ) -> Result<Vec<(f32, StateRef)>, AgentError> {
        let losses = |tensor: Tensor<1>| {
            tensor
                .into_data()
                .try_into_vec::<f32>()
                .expect("f32 losses")
        };
        let cfg = &self.config;
        if cfg.nce_coef == 0.0 && cfg.slowness_coef > 0.0 {
            let Some(batch) = store.sample_slowness(PRIORITY_CANDIDATES, self.window, rng) else {
                return Ok(Vec::new());
            };
            let mut stack = RowStack::new(self.obs_dim);
            let [now, next, far] =
                [&batch.states, &batch.next_states, &batch.far_states].map(|rows| stack.push(rows));
            let z_c = phi_c.forward(stack.into_tensor(&phi_c.device()));
            let z = |block: &Block| stack::rows(&z_c, block);
            let per_sample =
                loss::slowness_loss_per_sample(z(&now), z(&next), z(&far), cfg.slowness_margin);
            return Ok(losses(per_sample).into_iter().zip(batch.starts).collect());
        }
        let Some(candidates) = store.sample_contrastive(
            PRIORITY_CANDIDATES,
            cfg.nce_positives,
            cfg.nce_negatives,
            0,
            self.window,
            rng,
        ) else {
            return Ok(Vec::new());
        };
        let per_anchor = losses(self.nce_per_anchor(phi_c, &candidates)?);
        Ok(per_anchor.into_iter().zip(candidates.anchor_refs).collect())
    }

    /// Sets the stability coefficient (`stb_coef`) of the updates from now on (HESS's schedule).
    pub fn set_stb_coef(&mut self, coef: f32) {
        self.config.stb_coef = coef;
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
                store.sample_contrastive(
                    n,
                    cfg.nce_positives,
                    cfg.nce_negatives,
                    cfg.nce_negative_pool,
                    self.window,
                    rng,
                )
            })
            .flatten();
        let sets = &self.round.stability;
        let stability_states = if cfg.stb_coef > 0.0 && !sets.is_empty() {
            let picks: Vec<StateRef> = (0..n).map(|_| sets.draw(rng)).collect();
            store.rows(&picks)
        } else {
            Vec::new()
        };
        let slowness = (cfg.slowness_coef > 0.0)
            .then(|| store.sample_slowness(n, self.window, rng))
            .flatten();
        Some(ReprBatch {
            transitions: store.sample_transitions(n, rng),
            contrastive,
            stability_states,
            slowness,
        })
    }

    /// One Adam step on `L_repr` (eq. 10): the encoders and decoder with `encoder_lr`, the
    /// dynamics with `dynamics_lr`. Terms whose coefficient is 0, or whose data the batch
    /// lacks, are skipped. Every state any term reads goes through `phi_c` in one pass.
    ///
    /// # Errors
    /// [`AgentError::Shape`] when the batch rows do not fit the model.
    pub fn update(&mut self, batch: &ReprBatch) -> Result<ReprLosses, AgentError> {
        let cfg = self.config.clone();
        let (od, ad) = (self.obs_dim, self.action_dim);
        let zero = || Tensor::<1>::zeros([1], &self.device);

        // ---- the states of every term, stacked for one phi_c pass ----
        let mut stack = RowStack::new(od);
        let t = &batch.transitions;
        let transitions = if cfg.rec_coef > 0.0 || cfg.dyn_coef > 0.0 {
            let n = row_count(&t.observations, od, "observation")?;
            check_rows(&t.next_observations, n, od, "next observation")?;
            check_rows(&t.actions, n, ad, "action")?;
            // s_t and s_{t+1} adjacent, so that phi_nc and d also take them in one pass
            Some((
                stack.push(&t.observations),
                stack.push(&t.next_observations),
            ))
        } else {
            None
        };
        let contrastive = match &batch.contrastive {
            Some(c) if cfg.nce_coef > 0.0 => Some(ContrastiveBlocks::push(&mut stack, c, od)?),
            _ => None,
        };
        let stability_block = if cfg.stb_coef > 0.0 && !batch.stability_states.is_empty() {
            row_count(&batch.stability_states, od, "stability state")?;
            Some(stack.push(&batch.stability_states))
        } else {
            None
        };
        let slowness_blocks = match &batch.slowness {
            Some(b) if cfg.slowness_coef > 0.0 => {
                let n = row_count(&b.states, od, "slowness state")?;
                check_rows(&b.next_states, n, od, "slowness next state")?;
                check_rows(&b.far_states, n, od, "slowness far state")?;
                Some([
                    stack.push(&b.states),
                    stack.push(&b.next_states),
                    stack.push(&b.far_states),
                ])
            }
            _ => None,
        };
        if stack.rows() == 0 {
            return Ok(ReprLosses {
                reconstruction: None,
                dynamics: None,
                nce: None,
                stability: None,
                slowness: None,
                total: 0.0,
            });
        }
        let states = stack.into_tensor(&self.device);
        let phi_c_output = self.encoders.causal.forward_all(states.clone());
        let z_c = phi_c_output.clone().narrow(1, 0, cfg.causal_dim);

        // ---- L_cau (6) = dyn_coef L_dyn (5) + c L_rec (4) ----
        let mut reconstruction = None;
        let mut dynamics = None;
        let mut causal = zero();
        if let Some((obs_block, next_block)) = transitions {
            let both = obs_block.start..next_block.end;
            let latents = self.encoders.latent(
                stack::rows(&phi_c_output, &both),
                stack::rows(&states, &both),
            );
            let n = obs_block.len();
            let (now, next) = (0..n, n..2 * n);
            let (latent, next_latent) = (latents.rows(&now), latents.rows(&next));
            let rec = if cfg.rec_coef > 0.0 {
                let decoded = self
                    .encoders
                    .decoder
                    .forward(latents.z_c.clone(), latents.z_nc.clone());
                let rec = loss::reconstruction_loss(
                    stack::rows(&states, &obs_block),
                    stack::rows(&decoded, &now),
                    stack::rows(&states, &next_block),
                    stack::rows(&decoded, &next),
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
        let nce = contrastive.map(|blocks| blocks.nce_per_anchor(&z_c, &cfg).mean());

        // ---- L_stb (9) against phi_{c,old} ----
        let stability = stability_block.map(|block| {
            let old = self
                .round
                .old_causal
                .forward(stack::rows(&states, &block).inner());
            loss::stability_loss(stack::rows(&z_c, &block), old.autodiff())
        });

        // ---- LESSON's slowness objective (method = "lesson" only) ----
        let slowness = slowness_blocks.map(|[now, next, far]| {
            let z = |block: &Block| stack::rows(&z_c, block);
            loss::slowness_loss(z(&now), z(&next), z(&far), cfg.slowness_margin)
        });

        // ---- L_repr (10), one step per optimiser ----
        let total = loss::representation_loss(
            causal,
            nce.clone().unwrap_or_else(zero),
            stability.clone().unwrap_or_else(zero),
            cfg.nce_coef,
            cfg.stb_coef,
        ) + slowness
            .clone()
            .unwrap_or_else(zero)
            .mul_scalar(cfg.slowness_coef);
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
            slowness: value(slowness),
            total: total.into_scalar::<f32>(),
        })
    }

    /// `phi_c` of row-major observations, row-major `[rows, causal_dim]`, without gradients.
    pub fn encode_causal(&self, obs: &[f32]) -> Result<Vec<f32>, AgentError> {
        self.encoders.causal.valid().encode_rows(obs)
    }

    /// The representation's map from states to subgoal coordinates as it is now, detached
    /// from training ([`crate::subgoal_space`]): `phi_c(s)`, or the robot's xy with
    /// `subgoal_space = "xy"`. HLPS reads it through a GP that lives beside the representation
    /// (the learner's `SubgoalLearner::subgoal_encoder` adds it), so HLPS's coordinates never
    /// come from here alone.
    pub fn subgoal_encoder(&self) -> SubgoalEncoder {
        SubgoalEncoder::new(self.config.subgoal_space, self.encoders.causal.valid())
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
}

impl Persisted for Representation {
    /// Everything [`Representation::load_state_bytes`] needs to go on training as this one
    /// would: the weights, both optimisers' states and the update count. A checkpoint is taken
    /// between update rounds, and each round begins by taking `phi_{c,old}` and the stability
    /// sets anew, so they are not saved.
    fn state_bytes(&self) -> Result<Vec<u8>, AgentError> {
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
    fn load_state_bytes(&mut self, bytes: &[u8]) -> Result<(), AgentError> {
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
}

impl Representation {
    /// Per-anchor `L_nce` of a contrastive batch under `phi_c` (eq. 7-8), in one pass.
    ///
    /// # Shapes
    /// - output: `[anchors]`
    fn nce_per_anchor(
        &self,
        phi_c: &CausalEncoder,
        batch: &ContrastiveBatch,
    ) -> Result<Tensor<1>, AgentError> {
        let mut stack = RowStack::new(self.obs_dim);
        let blocks = ContrastiveBlocks::push(&mut stack, batch, self.obs_dim)?;
        let z_c = phi_c.forward(stack.into_tensor(&phi_c.device()));
        Ok(blocks.nce_per_anchor(&z_c, &self.config))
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
