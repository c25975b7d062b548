//! Everything of an update round but the low-level TD3 (Algorithm 1, lines 17-22): the
//! high-level TD3, the representation every `f` episodes (then the visit counts follow
//! `phi_c`) and RND every `f_R` episodes, with the replay and episode store they sample; then
//! the method's own round, where it has one ([`crate::method`]).
//!
//! None of it touches the low level's state, so it can run on a thread of its own beside the
//! low-level updates ([`super::Trainer::train_round`]). The one thing it reads of the low level,
//! its policy for HIRO's correction, is a copy taken at the end of the previous round.

use crate::AgentError;
use crate::counts::VisitCounts;
use crate::device::flush_denormals;
use crate::episodes::EpisodeStore;
use crate::representation::Representation;
use crate::rnd::Rnd;
use crate::state::TrainingRng;
use crate::subgoal_space::SubgoalEncoder;
use crate::td3::{Batch as Td3Batch, PolicyNet, Td3};
use csr_config::Config;

use super::{DIAGNOSTIC_STATES, Mean};
use crate::diagnostics::{MazeProbe, SubgoalStats, affine_r2};
use crate::intrinsic;
use crate::method::{MethodLearner, RoundTrigger, Shared};
use crate::off_policy_correction::OffPolicyCorrection;
use crate::replay::{Batch, ReplayBuffer};
use crate::segment::Segment;
use crate::transitions::{Hindsight, states_of};

/// What a round asks of the [`SubgoalLearner`].
#[derive(Debug, Clone, Copy)]
pub(super) struct SubgoalWork {
    pub(super) high_updates: u64,
    pub(super) representation: bool,
    pub(super) rnd: bool,
    /// The episodes received so far, for the method's own schedule.
    pub(super) episodes: u64,
    /// The stability coefficient of this round's representation updates, where the method
    /// schedules it ([`MethodLearner::stability_coef`]).
    pub(super) stability_coef: Option<f32>,
}

/// What it did: the round report's share.
#[derive(Debug, Default)]
pub(crate) struct SubgoalRound {
    pub(crate) high_updates: u64,
    pub(crate) losses: Vec<(&'static str, f32)>,
    pub(crate) diagnostics: Vec<(&'static str, f32)>,
    /// Training success by the goal's distance from the start ([`MazeProbe::drain_into`]).
    pub(crate) success_by_goal_distance: Vec<(usize, f32)>,
    pub(crate) representation_updated: bool,
    pub(crate) rnd_updated: bool,
    /// The map from states to subgoal coordinates changed: the representation's round or the
    /// method's.
    pub(crate) subgoal_map_changed: bool,
}

/// The high level, the representation and RND, with what they learn from.
pub(super) struct SubgoalLearner {
    pub(super) obs_dim: usize,
    pub(super) td3: Td3,
    pub(super) replay: ReplayBuffer,
    pub(super) batch: Batch,
    pub(super) representation: Representation,
    pub(super) rnd: Rnd,
    pub(super) counts: VisitCounts,
    /// What the method adds (HRAC's adjacency, HESS's active exploration, HLPS's GP); none
    /// for CSR and LESSON.
    pub(super) method: Option<Box<dyn MethodLearner>>,
    pub(super) store: EpisodeStore,
    /// The segment layout the high-level replay keeps, when the correction or the recomputed
    /// intrinsic reward needs it.
    pub(super) segment: Option<Segment>,
    /// Whether the high level's r_int is recomputed at sample time ([`crate::intrinsic`]).
    pub(super) recompute_intrinsic: bool,
    /// HIRO's relabelling of high-level actions, when `hierarchy.off_policy_correction` is on,
    /// with the low-level policy it asks (a copy as of the end of the last round).
    pub(super) correction: Option<(OffPolicyCorrection, PolicyNet)>,
    /// Hindsight goals for the high level, when `hierarchy.hindsight_goals` > 0.
    pub(super) hindsight: Option<Hindsight>,
    /// How the subgoals of the episodes since the last representation round fared.
    pub(super) subgoal_stats: SubgoalStats,
    /// The maze's own diagnostics (maze tasks, whose observations start with the robot's xy):
    /// `phi_c` over a grid of every free cell, where the training episodes went.
    pub(super) maze_probe: Option<MazeProbe>,
    pub(super) rng: TrainingRng,
}

impl SubgoalLearner {
    /// Runs `work` in Algorithm 1's order: high-level updates, the representation round, the
    /// RND round, then the method's own, with the settings of `config` (the run's).
    pub(super) fn train(
        &mut self,
        work: SubgoalWork,
        config: &Config,
    ) -> Result<SubgoalRound, AgentError> {
        flush_denormals(true);
        let mut round = SubgoalRound::default();
        if work.high_updates > 0 && !self.replay.is_empty() {
            self.update_high_level(work.high_updates, config, &mut round)?;
        }
        if let Some(coef) = work.stability_coef {
            self.representation.set_stb_coef(coef);
        }
        if work.representation && !self.store.is_empty() {
            self.update_representation(config, &mut round)?;
        }
        if work.rnd && config.exploration.rnd && !self.store.is_empty() {
            self.update_rnd(config, &mut round)?;
        }
        if let Some(method) = &mut self.method {
            let shared = Shared {
                config,
                obs_dim: self.obs_dim,
                store: &self.store,
                representation: &self.representation,
                counts: &self.counts,
                rng: &mut self.rng,
            };
            let when = RoundTrigger {
                episodes: work.episodes,
                representation_updated: round.representation_updated,
            };
            let done = method.train(shared, when, &mut round)?;
            round.subgoal_map_changed |= done.subgoal_map_changed;
            // A fixed subgoal space has no representation round to report the episodes at.
            if done.ran && !config.method.learns_subgoal_space() {
                self.drain_episode_stats(&mut round);
            }
        }
        Ok(round)
    }

    /// The map from states to subgoal coordinates as it is now: `phi_c` of the
    /// representation, through the method's own map where it has one (HLPS's GP).
    pub(super) fn subgoal_encoder(&self) -> SubgoalEncoder {
        let phi = self.representation.subgoal_encoder();
        match &self.method {
            Some(method) => method.subgoal_encoder(phi),
            None => phi,
        }
    }

    /// The method's own state as a `T`, for a test to look inside.
    #[cfg(test)]
    pub(super) fn method_state<T: 'static>(&self) -> Option<&T> {
        self.method.as_ref()?.as_any().downcast_ref()
    }

    /// Line 17: `updates` high-level TD3 updates, each batch's intrinsic reward recomputed and
    /// its subgoals corrected where those switches are on.
    fn update_high_level(
        &mut self,
        updates: u64,
        config: &Config,
        round: &mut SubgoalRound,
    ) -> Result<(), AgentError> {
        let batch_size = config.td3.batch_size;
        let (mut critic, mut actor, mut q) = (Mean::default(), Mean::default(), Mean::default());
        let (mut intrinsic, mut actor_term) = (Mean::default(), Mean::default());
        let method_term = self.method.as_ref().and_then(|method| method.actor_term());
        let mut relabelled = 0;
        // The representation does not change during these updates.
        let encoder = self.subgoal_encoder();
        for _ in 0..updates {
            self.replay
                .sample_into(batch_size, &mut self.rng, &mut self.batch)
                .expect("the buffer is not empty");
            if let (true, Some(segment)) = (self.recompute_intrinsic, &self.segment) {
                let rnd = &self.rnd;
                intrinsic.add(intrinsic::add_recomputed(
                    &mut self.batch,
                    segment,
                    config.exploration.intrinsic_reward_scale,
                    |states| encoder.encode(states),
                    |z| rnd.intrinsic_reward(z),
                )?);
            }
            if let Some((correction, low_policy)) = &self.correction {
                relabelled += correction.relabel(
                    &mut self.batch,
                    |states| encoder.encode(states),
                    |inputs| low_policy.act(inputs),
                    &mut self.rng,
                )?;
            }
            let b = &self.batch;
            let batch = Td3Batch {
                obs: &b.obs,
                action: &b.action,
                reward: &b.reward,
                next_obs: &b.next_obs,
                done: &b.done,
            };
            let losses = match &method_term {
                Some((_, method_term)) => {
                    let (encoder, obs_dim) = (&encoder, self.obs_dim);
                    let term = |subgoals| {
                        let width = b.obs.len() / b.reward.len();
                        let states = states_of(&b.obs, width, obs_dim);
                        method_term(&encoder.encode(&states)?, subgoals)
                    };
                    self.td3.update_with_actor_term(&batch, Some(&term))?
                }
                None => self.td3.update(&batch)?,
            };
            losses
                .actor_term
                .into_iter()
                .for_each(|v| actor_term.add(v));
            critic.add(losses.critic_loss);
            q.add(losses.q_mean);
            losses.actor_loss.into_iter().for_each(|l| actor.add(l));
        }
        round.high_updates = updates;
        if self.correction.is_some() {
            let share = relabelled as f32 / (updates as usize * batch_size) as f32;
            round.losses.push(("high_relabelled_fraction", share));
        }
        intrinsic.push_to("high_recomputed_intrinsic", &mut round.losses);
        if let Some((key, _)) = &method_term {
            actor_term.push_to(key, &mut round.losses);
        }
        critic.push_to("high_critic_loss", &mut round.losses);
        actor.push_to("high_actor_loss", &mut round.losses);
        q.push_to("high_q_values", &mut round.losses);
        Ok(())
    }

    /// Line 18: `updates_per_round` steps on `L_repr` (eq. 10), then the counts follow phi_c.
    fn update_representation(
        &mut self,
        config: &Config,
        round: &mut SubgoalRound,
    ) -> Result<(), AgentError> {
        self.representation
            .begin_round(&self.store, &mut self.rng)?;
        let mut terms: [Mean; 6] = Default::default();
        for _ in 0..config.representation.updates_per_round {
            let Some(batch) = self.representation.sample_batch(&self.store, &mut self.rng) else {
                break;
            };
            let losses = self.representation.update(&batch)?;
            let values = [
                losses.reconstruction,
                losses.dynamics,
                losses.nce,
                losses.stability,
                losses.slowness,
                Some(losses.total),
            ];
            for (mean, value) in terms.iter_mut().zip(values) {
                value.into_iter().for_each(|v| mean.add(v));
            }
        }
        for (mean, key) in terms.iter().zip([
            "rec_loss",
            "dyn_loss",
            "nce_loss",
            "stb_loss",
            "slowness_loss",
            "repr_loss",
        ]) {
            mean.push_to(key, &mut round.losses);
        }
        let exploration = &config.exploration;
        let (encoder, store) = (self.subgoal_encoder(), &self.store);
        self.counts
            .refresh(exploration.count_staleness, exploration.count_decay, || {
                store.embed_visited(&encoder)
            });
        (round.representation_updated, round.subgoal_map_changed) = (true, true);
        self.drain_episode_stats(round);
        if let Some(probe) = &self.maze_probe {
            let states = self
                .store
                .sample_transitions(DIAGNOSTIC_STATES, &mut self.rng)
                .observations;
            let z = self.representation.encode_causal(&states)?;
            let xy = crate::subgoal_space::xy_rows(&states, self.obs_dim)?;
            let dim = config.representation.causal_dim;
            let grid_z = self.representation.encode_causal(probe.grid_states())?;
            for (term, r2) in [
                ("phi_to_xy_r2", affine_r2(&z, dim, &xy, 2)),
                ("xy_to_phi_r2", affine_r2(&xy, 2, &z, dim)),
                ("grid_phi_to_xy_r2", probe.grid_r2(&grid_z, dim)),
            ] {
                r2.into_iter()
                    .for_each(|r2| round.diagnostics.push((term, r2 as f32)));
            }
        }
        Ok(())
    }

    /// The statistics of the episodes since the last drain, into the round's diagnostics.
    fn drain_episode_stats(&mut self, round: &mut SubgoalRound) {
        self.subgoal_stats.drain_into(&mut round.diagnostics);
        if let Some(probe) = &mut self.maze_probe {
            probe.drain_into(&mut round.diagnostics, &mut round.success_by_goal_distance);
        }
    }

    /// Line 21: `rnd_updates_per_round` steps on `L_rnd` (eq. 12) over stored states.
    fn update_rnd(&mut self, config: &Config, round: &mut SubgoalRound) -> Result<(), AgentError> {
        let mut mean = Mean::default();
        let batch_size = config.representation.batch_size;
        let encoder = self.subgoal_encoder();
        for _ in 0..config.exploration.rnd_updates_per_round {
            let states = self.store.sample_transitions(batch_size, &mut self.rng);
            let z = encoder.encode(&states.next_observations)?;
            mean.add(self.rnd.update(&z)?);
        }
        mean.push_to("rnd_loss", &mut round.losses);
        round.rnd_updated = true;
        Ok(())
    }
}
