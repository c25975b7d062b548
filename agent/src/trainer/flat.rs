//! The flat SAC agent's learner (`method = "sac"`): one replay of `([s | g], a, r, [s' | g],
//! done)` transitions with the task's own reward ([`push_flat`]), and the SAC updates the rate
//! limiter owes after every episode. No subgoal, no representation, no exploration bonus.

use crate::AgentError;
use crate::device::Backend;
use crate::method::sac::{Sac, SacSpec};
use crate::networks;
use crate::state::{self, Persisted, RngState, TrainingRng};
use crate::td3::Batch as SacBatch;
use csr_config::Config;
use csr_protocol::Shapes;
use rand::SeedableRng;
use serde::{Deserialize, Serialize};

use super::{
    Counters, Learned, Mean, Part, RestoreError, RoundReport, load_parts, save_parts, state_files,
};
use crate::assembly::Episode;
use crate::replay::{Batch, ReplayBuffer, ReplaySpec};
use crate::transitions::push_flat;

/// SAC, its replay and the RNG that draws its batches.
pub(super) struct FlatLearner {
    sac: Sac,
    replay: ReplayBuffer,
    batch: Batch,
    rng: TrainingRng,
}

impl FlatLearner {
    /// Fresh networks on `backend` and an empty replay for a run of `config` on `shapes`.
    pub(super) fn new(config: &Config, shapes: &Shapes, backend: Backend) -> Self {
        let seed = config.learner.seed;
        let spec = replay_spec(config, shapes);
        let sac_spec = SacSpec {
            obs_dim: spec.obs_dim,
            hidden: config.sac.hidden,
            action_dim: spec.action_dim,
        };
        Self {
            sac: Sac::new(sac_spec, &config.sac, backend, seed),
            batch: Batch::new(&spec),
            replay: ReplayBuffer::new(spec),
            rng: TrainingRng::seed_from_u64(seed + 5),
        }
    }

    /// Transitions in the replay.
    pub(super) fn replay_len(&self) -> usize {
        self.replay.len()
    }

    /// Stores a finished episode's transitions.
    pub(super) fn ingest(&mut self, episode: &Episode) {
        push_flat(episode, &mut self.replay);
    }

    /// `owed` SAC updates on uniformly sampled batches (none while the replay is empty).
    pub(super) fn train(&mut self, owed: u64, config: &Config) -> Result<RoundReport, AgentError> {
        let updates = if self.replay.is_empty() { 0 } else { owed };
        let mut means: [Mean; 6] = Default::default();
        for _ in 0..updates {
            self.replay
                .sample_into(config.sac.batch_size, &mut self.rng, &mut self.batch)
                .map_err(|e| AgentError::Shape(e.to_string()))?;
            let b = &self.batch;
            let losses = self.sac.update(&SacBatch {
                obs: &b.obs,
                action: &b.action,
                reward: &b.reward,
                next_obs: &b.next_obs,
                done: &b.done,
            })?;
            means[0].add(losses.critic_loss);
            means[1].add(losses.actor_loss);
            losses.alpha_loss.into_iter().for_each(|l| means[2].add(l));
            means[3].add(losses.alpha);
            means[4].add(losses.entropy);
            means[5].add(losses.q_mean);
        }
        let mut losses = Vec::new();
        let keys = [
            "sac_critic_loss",
            "sac_actor_loss",
            "sac_alpha_loss",
            "sac_alpha",
            "sac_entropy",
            "sac_q_values",
        ];
        for (mean, key) in means.iter().zip(keys) {
            mean.push_to(key, &mut losses);
        }
        Ok(RoundReport {
            low_updates: updates,
            losses,
            ..RoundReport::default()
        })
    }

    /// The networks actors run, by name ([`crate::method::bundle_networks`]).
    pub(super) fn bundle_networks(&self) -> Result<Vec<(&'static str, Vec<u8>)>, AgentError> {
        Ok(vec![(networks::SAC_ACTOR, self.sac.actor_bytes()?)])
    }

    /// The learner's own networks: the twin critic.
    pub(super) fn learner_networks(&self) -> Result<Vec<(&'static str, Vec<u8>)>, AgentError> {
        Ok(vec![(networks::SAC_CRITIC, self.sac.critic_bytes()?)])
    }

    /// Every saved part but [`state_files::LEARNER`]: SAC (networks, targets, temperature,
    /// optimisers: what a round changes) and the replay.
    pub(super) fn parts(&self) -> Vec<Part<&dyn Persisted>> {
        vec![
            Part {
                file: state_files::SAC,
                learned: Learned::Yes,
                part: &self.sac,
            },
            Part {
                file: state_files::FLAT_REPLAY,
                learned: Learned::No,
                part: &self.replay,
            },
        ]
    }

    /// [`FlatLearner::parts`], to load into.
    fn parts_mut(&mut self) -> Vec<Part<&mut dyn Persisted>> {
        vec![
            Part {
                file: state_files::SAC,
                learned: Learned::Yes,
                part: &mut self.sac,
            },
            Part {
                file: state_files::FLAT_REPLAY,
                learned: Learned::No,
                part: &mut self.replay,
            },
        ]
    }

    /// Every part's file of [`super::Trainer::state_files`], then the trainer's `counters`
    /// and the RNG in [`state_files::LEARNER`].
    pub(super) fn state_files(
        &self,
        counters: Counters,
    ) -> Result<Vec<(&'static str, Vec<u8>)>, AgentError> {
        let learner = state::encode(&FlatState {
            counters,
            rng: RngState::of(&self.rng),
        })?;
        let mut files = save_parts(self.parts(), Learned::EITHER)?;
        files.push((state_files::LEARNER, learner));
        Ok(files)
    }

    /// What a round changes besides the data (what [`FlatLearner::load_learned`] puts back).
    pub(super) fn learned_files(&self) -> Result<Vec<(&'static str, Vec<u8>)>, AgentError> {
        save_parts(self.parts(), &[Learned::Yes])
    }

    /// Loads what [`FlatLearner::learned_files`] wrote.
    pub(super) fn load_learned(
        &mut self,
        file: &mut impl FnMut(&'static str) -> Vec<u8>,
    ) -> Result<(), RestoreError> {
        load_parts(self.parts_mut(), &[Learned::Yes], file)
    }

    /// Loads what [`FlatLearner::state_files`] wrote; returns the trainer's counters.
    pub(super) fn load_state(
        &mut self,
        file: &mut impl FnMut(&'static str) -> Vec<u8>,
    ) -> Result<Counters, RestoreError> {
        load_parts(self.parts_mut(), Learned::EITHER, file)?;
        let saved: FlatState = state::decode(&file(state_files::LEARNER), "learner state")
            .map_err(|cause| RestoreError {
                file: state_files::LEARNER,
                cause,
            })?;
        self.rng = saved.rng.restore();
        Ok(saved.counters)
    }
}

/// What the flat trainer keeps in [`state_files::LEARNER`].
#[derive(Serialize, Deserialize)]
struct FlatState {
    counters: Counters,
    /// The batch sampling.
    rng: RngState,
}
/// The flat agent's one replay for a run of `config` on `shapes`.
pub(super) fn replay_spec(config: &Config, shapes: &Shapes) -> ReplaySpec {
    ReplaySpec {
        obs_dim: shapes.obs_dim + shapes.goal_dim,
        action_dim: shapes.action_dim,
        extra_dim: 0,
        capacity: config.sac.buffer_size,
    }
}
