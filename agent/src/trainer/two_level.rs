//! The two levels of a hierarchical method (CSR, LESSON, HRAC, HESS, HLPS): the low level's TD3 with its
//! replay ([`LowLevelLearner`]) and everything of the subgoals ([`SubgoalLearner`]: the high
//! level, the subgoal space, exploration), their per-episode update round, their networks and
//! their share of a checkpoint.

use crate::AgentError;
use crate::counts::{CountSnapshot, VisitCounts};
use crate::device::Backend;
use crate::episodes::{Episode as StoredEpisode, EpisodeStore};
use crate::networks;
use crate::representation::Representation;
use crate::rnd::Rnd;
use crate::state::{self, Persisted, RngState, TrainingRng};
use crate::td3::{ActionBounds, PolicyNet, Td3};
use csr_config::{Config, IntrinsicReward};
use csr_protocol::Shapes;
use csr_tasks::TaskName;
use rand::SeedableRng;
use serde::{Deserialize, Serialize};

use super::low_level::LowLevelLearner;
use super::subgoal_learner::{SubgoalLearner, SubgoalWork};
use super::{
    Counters, HighLevelSchedule, Learned, Part, Progress, RestoreError, RoundReport, load_parts,
    save_parts, state_files,
};
use crate::assembly::Episode;
use crate::diagnostics::{GRID_POINTS_PER_CELL, GoalTally, MazeProbe, SubgoalStats};
use crate::method;
use crate::off_policy_correction::OffPolicyCorrection;
use crate::replay::{Batch, ReplayBuffer, ReplaySpec};
use crate::segment::Segment;
use crate::transitions::{HighLevelRule, Hindsight, push_high_level, push_low_level};

/// The one list of the two-level trainer's saved parts, in the order a checkpoint writes
/// them (`saved_parts!(two)` borrows them, `saved_parts!(two, mut)` to load into), the
/// method's own part last where it has one.
macro_rules! saved_parts {
    ($two:expr $(, $mut:tt)?) => {{
        use state_files::*;
        let two = $two;
        let (low, subgoals) = (& $($mut)? two.low, & $($mut)? two.subgoals);
        [
            Part::of(LOW_TD3, Learned::Yes, Some(& $($mut)? low.td3 as & $($mut)? dyn Persisted)),
            Part::of(HIGH_TD3, Learned::Yes, Some(& $($mut)? subgoals.td3 as _)),
            Part::of(REPRESENTATION, Learned::Yes, Some(& $($mut)? subgoals.representation as _)),
            Part::of(RND, Learned::Yes, Some(& $($mut)? subgoals.rnd as _)),
            Part::of(LOW_REPLAY, Learned::No, Some(& $($mut)? low.replay as _)),
            Part::of(HIGH_REPLAY, Learned::No, Some(& $($mut)? subgoals.replay as _)),
            Part::of(EPISODE_STORE, Learned::No, Some(& $($mut)? subgoals.store as _)),
            match & $($mut)? subgoals.method {
                Some(method) => {
                    let (file, learned) = method.saved_as();
                    Part::of(file, learned, Some(& $($mut)? **method as _))
                }
                None => None,
            },
        ]
        .into_iter()
        .flatten()
        .collect()
    }};
}

/// Both levels and what they learn from.
pub(super) struct TwoLevel {
    /// The low-level TD3, its replay and the `phi_c` snapshot its rewards are relabelled with.
    pub(super) low: LowLevelLearner,
    /// The high-level TD3, the representation, RND, the counts and the episode store.
    pub(super) subgoals: SubgoalLearner,
    pub(super) high_schedule: HighLevelSchedule,
}

impl TwoLevel {
    /// Fresh networks on `backend` and empty buffers for a run of `config` on a task of `shapes`.
    pub(super) fn new(
        config: &Config,
        shapes: &Shapes,
        backend: Backend,
    ) -> Result<Self, AgentError> {
        let seed = config.learner.seed;
        let (obs, act, goal, sub) = (
            shapes.obs_dim,
            shapes.action_dim,
            shapes.goal_dim,
            shapes.subgoal_dim,
        );
        let range = config.hierarchy.subgoal_range;
        let low_bounds = ActionBounds::symmetric(act, 1.0);
        let (recompute_intrinsic, segment) = high_level_segment(config, shapes);
        let (low_spec, high_spec) = replay_specs(config, shapes);
        let hindsight = match config.hierarchy.hindsight_goals {
            0 => None,
            copies => {
                let spec = csr_tasks::spec_of(&config.task)?;
                Some(Hindsight {
                    copies,
                    success_radius: spec.success_radius as f32,
                })
            }
        };
        let low_td3 = Td3::new(obs + sub, low_bounds.clone(), &config.td3, backend, seed)
            .with_discount(config.td3.low_discount);
        let correction = match segment.filter(|_| config.hierarchy.off_policy_correction) {
            Some(segment) => {
                let candidates = config.hierarchy.correction_candidates;
                let sees_xy = config.hierarchy.low_level_sees_xy;
                let correction =
                    OffPolicyCorrection::new(segment, candidates, range, low_bounds, sees_xy);
                Some((correction, low_policy_copy(&low_td3)?))
            }
            None => None,
        };
        let maze_probe = match config.task.name.parse::<TaskName>() {
            Ok(task) if task.maze().is_some() => {
                let mut task = csr_tasks::from_config(&config.task)?;
                // A run's shapes are its task's; a test's made-up ones get no probe.
                MazeProbe::new(&mut task, GRID_POINTS_PER_CELL)
                    .filter(|probe| probe.obs_dim() == obs)
            }
            _ => None,
        };
        let representation = Representation::new(
            &config.representation,
            config.hierarchy.subgoal_interval,
            obs,
            act,
            backend,
            seed + 2,
        );
        let subgoals = SubgoalLearner {
            obs_dim: obs,
            td3: Td3::new(
                obs + goal,
                ActionBounds::symmetric(sub, range),
                &config.td3,
                backend,
                seed + 1,
            )
            .with_pre_tanh_penalty(config.td3.high_pre_tanh_penalty)
            .with_critic_targets(config.td3.high_critic_loss, config.td3.high_target_noise),
            batch: Batch::new(&high_spec),
            replay: ReplayBuffer::new(high_spec),
            representation,
            rnd: Rnd::new(&config.exploration, sub, backend, seed + 3),
            counts: VisitCounts::new(sub, config.exploration.count_cell_size),
            method: method::of(config.method).learner(config, sub, backend, seed),
            store: EpisodeStore::new(obs, act, config.learner.episode_store_episodes),
            segment,
            recompute_intrinsic,
            correction,
            hindsight,
            subgoal_stats: SubgoalStats::default(),
            maze_probe,
            rng: TrainingRng::seed_from_u64(seed + 4),
        };
        Ok(Self {
            low: LowLevelLearner {
                td3: low_td3,
                replay: ReplayBuffer::new(low_spec),
                subgoals: subgoals.subgoal_encoder(),
                rng: TrainingRng::seed_from_u64(seed + 5),
                sees_xy: config.hierarchy.low_level_sees_xy,
            },
            subgoals,
            high_schedule: HighLevelSchedule::default(),
        })
    }

    /// Stores a finished episode (Algorithm 1, lines 8, 12 and 14): both replay buffers, the
    /// representation's episode store, and the visit counts under the current `phi_c`.
    pub(super) fn ingest(
        &mut self,
        episode: &Episode,
        config: &Config,
        shapes: &Shapes,
    ) -> Result<(), AgentError> {
        push_low_level(episode, &mut self.low.replay);
        let upper = &mut self.subgoals;
        let intrinsic_weight = if upper.recompute_intrinsic {
            0.0
        } else {
            config.exploration.intrinsic_reward_scale
        };
        let rule = HighLevelRule {
            obs_dim: shapes.obs_dim,
            segment: upper.segment.as_ref(),
            intrinsic_weight,
            hindsight: upper.hindsight,
            segment_cost: config.hierarchy.segment_cost,
        };
        push_high_level(episode, &rule, &mut upper.rng, &mut upper.replay);
        let z = upper
            .subgoal_encoder()
            .encode_trajectory(&episode.observations)?;
        let dim = shapes.subgoal_dim;
        upper.counts.record_rows(&z[dim..]);
        if let Some(method) = &mut upper.method {
            method.add_episode(episode, &z, dim, config)?;
        }
        upper
            .subgoal_stats
            .add_episode(episode, &z, dim, config.hierarchy.subgoal_range);
        if let Some(probe) = &mut upper.maze_probe {
            probe.add_episode(episode);
        }
        upper.store.push(StoredEpisode {
            observations: episode.observations.clone(),
            actions: episode.actions.clone(),
        });
        Ok(())
    }

    /// The update round after an episode ([`super::Trainer::train_round`]): `owed` low-level
    /// updates and the high level's share, the representation, RND and the method's own round
    /// when `progress` (episodes and env steps received so far) says they are due.
    pub(super) fn train(
        &mut self,
        owed: u64,
        progress: Progress,
        config: &Config,
    ) -> Result<RoundReport, AgentError> {
        let td3 = &config.td3;
        let episodes = progress.episodes;
        let r = &config.representation;
        let work = SubgoalWork {
            high_updates: self.high_schedule.owed(owed, td3),
            representation: config.method.learns_subgoal_space()
                && progress.due(r.update_every_episodes, r.update_every_steps),
            rnd: episodes.is_multiple_of(config.exploration.rnd_update_every_episodes),
            episodes,
            stability_coef: (self.subgoals.method.as_ref())
                .and_then(|method| method.stability_coef(episodes, config)),
        };
        let batch_size = td3.batch_size;
        let low_updates = if self.low.replay.is_empty() { 0 } else { owed };
        let (low, upper) = (&mut self.low, &mut self.subgoals);
        let (low_losses, round) = if config.learner.update_threads > 1 {
            std::thread::scope(|scope| {
                let upper = scope.spawn(|| upper.train(work, config));
                let low_losses = low.train(low_updates, batch_size, true);
                let round = upper
                    .join()
                    .unwrap_or_else(|panic| std::panic::resume_unwind(panic));
                (low_losses, round)
            })
        } else {
            (
                low.train(low_updates, batch_size, false),
                upper.train(work, config),
            )
        };
        let (mut losses, round) = (low_losses?, round?);
        losses.extend(round.losses);
        // The hand-over: what the next round's two sides see of each other.
        if round.subgoal_map_changed {
            self.low.subgoals = self.subgoals.subgoal_encoder();
        }
        if let Some((_, low_policy)) = &mut self.subgoals.correction
            && low_updates > 0
        {
            low_policy.load(&self.low.td3.actor_bytes()?)?;
        }
        Ok(RoundReport {
            low_updates,
            high_updates: round.high_updates,
            losses,
            representation_updated: round.representation_updated,
            rnd_updated: round.rnd_updated,
            diagnostics: round.diagnostics,
            success_by_goal_distance: round.success_by_goal_distance,
        })
    }

    /// The networks actors run, by name, in [`method::bundle_networks`]'s order: the one list of
    /// what a bundle carries (a checkpoint stores the same ones).
    pub(super) fn bundle_networks(&self) -> Result<Vec<(&'static str, Vec<u8>)>, AgentError> {
        let subgoals = &self.subgoals;
        let mut bundle = vec![
            (networks::LOW_ACTOR, self.low.td3.actor_bytes()?),
            (networks::HIGH_ACTOR, subgoals.td3.actor_bytes()?),
            (
                networks::CAUSAL_ENCODER,
                subgoals.representation.causal_encoder_bytes()?,
            ),
            (networks::RND_PREDICTOR, subgoals.rnd.predictor_bytes()?),
            (networks::RND_TARGET, subgoals.rnd.target_bytes()?),
        ];
        if let Some(method) = &subgoals.method {
            bundle.extend(method.bundle_networks()?);
        }
        Ok(bundle)
    }

    /// The visit counts, in their wire form.
    pub(super) fn counts(&self) -> csr_protocol::CountSnapshot {
        counts_to_wire(&self.subgoals.counts.snapshot())
    }

    /// The method's scored subgoal candidates after `episodes` episodes (HESS's; none for
    /// the other methods).
    pub(super) fn candidates(
        &self,
        episodes: u64,
        config: &Config,
    ) -> csr_protocol::SubgoalCandidates {
        match &self.subgoals.method {
            Some(method) => method.candidates(episodes, config),
            None => csr_protocol::SubgoalCandidates::default(),
        }
    }

    /// The learner's own networks (critics, representation, dynamics, then the method's, as
    /// HRAC's adjacency network), by name.
    pub(super) fn learner_networks(&self) -> Result<Vec<(&'static str, Vec<u8>)>, AgentError> {
        let (encoders, dynamics) = self.subgoals.representation.to_bytes()?;
        let mut learner_only = vec![
            (networks::LOW_CRITIC, self.low.td3.critic_bytes()?),
            (networks::HIGH_CRITIC, self.subgoals.td3.critic_bytes()?),
            (networks::REPRESENTATION, encoders),
            (networks::DYNAMICS, dynamics),
        ];
        if let Some(method) = &self.subgoals.method {
            learner_only.extend(method.learner_networks()?);
        }
        Ok(learner_only)
    }

    /// Every saved part but [`state_files::LEARNER`], by file name, with whether an update
    /// round changes it ([`Learned::Yes`]: the networks, targets, optimisers and update counts
    /// that a round with a non-finite loss is rolled back to) or only the data does.
    pub(super) fn parts(&self) -> Vec<Part<&dyn Persisted>> {
        saved_parts!(self)
    }

    /// [`TwoLevel::parts`], to load into.
    fn parts_mut(&mut self) -> Vec<Part<&mut dyn Persisted>> {
        saved_parts!(self, mut)
    }

    /// The bytes of every [`Learned::Yes`] part: what [`TwoLevel::load_learned`] puts back.
    pub(super) fn learned_files(&self) -> Result<Vec<(&'static str, Vec<u8>)>, AgentError> {
        save_parts(self.parts(), &[Learned::Yes])
    }

    /// Both levels' share of [`super::Trainer::state_files`]: every part of
    /// [`TwoLevel::parts`], then the trainer's `counters`, the schedule, the RNGs and the
    /// visit counts in [`state_files::LEARNER`].
    pub(super) fn state_files(
        &self,
        counters: Counters,
    ) -> Result<Vec<(&'static str, Vec<u8>)>, AgentError> {
        let learner = state::encode(&LearnerState {
            counters,
            high_schedule: self.high_schedule,
            rng: RngState::of(&self.subgoals.rng),
            low_rng: RngState::of(&self.low.rng),
            counts: self.subgoals.counts.snapshot(),
            subgoal_stats: self.subgoals.subgoal_stats.clone(),
            goal_tally: self.subgoals.maze_probe.as_ref().map(|p| p.tally().clone()),
        })?;
        let mut files = save_parts(self.parts(), Learned::EITHER)?;
        files.push((state_files::LEARNER, learner));
        Ok(files)
    }

    /// Loads the parts of `which` from `file`, then hands each side what it keeps of the
    /// other (the low level's subgoal encoder, the correction's copy of the low policy).
    fn load_parts(
        &mut self,
        which: &[Learned],
        file: &mut impl FnMut(&'static str) -> Vec<u8>,
    ) -> Result<(), RestoreError> {
        load_parts(self.parts_mut(), which, file)?;
        self.low.subgoals = self.subgoals.subgoal_encoder();
        if let Some((_, low_policy)) = &mut self.subgoals.correction {
            *low_policy = low_policy_copy(&self.low.td3).map_err(|cause| RestoreError {
                file: state_files::LOW_TD3,
                cause,
            })?;
        }
        Ok(())
    }

    /// Loads what [`TwoLevel::learned_files`] wrote.
    pub(super) fn load_learned(
        &mut self,
        file: &mut impl FnMut(&'static str) -> Vec<u8>,
    ) -> Result<(), RestoreError> {
        self.load_parts(&[Learned::Yes], file)
    }

    /// Loads what [`TwoLevel::state_files`] wrote; returns the trainer's counters.
    pub(super) fn load_state(
        &mut self,
        file: &mut impl FnMut(&'static str) -> Vec<u8>,
    ) -> Result<Counters, RestoreError> {
        self.load_parts(Learned::EITHER, file)?;
        let at = |cause: AgentError| RestoreError {
            file: state_files::LEARNER,
            cause,
        };
        let saved: LearnerState =
            state::decode(&file(state_files::LEARNER), "learner state").map_err(at)?;
        let (dim, cell_size) = (self.subgoals.counts.dim(), self.subgoals.counts.cell_size());
        let cells_fit = saved.counts.cells.iter().all(|(cell, _)| cell.len() == dim);
        if (saved.counts.dim, saved.counts.cell_size) != (dim, cell_size) || !cells_fit {
            return Err(at(AgentError::CorruptState(format!(
                "visit counts over {} dimensions with cells of {}, expected {dim} and {cell_size}",
                saved.counts.dim, saved.counts.cell_size
            ))));
        }
        self.high_schedule = saved.high_schedule;
        self.subgoals.rng = saved.rng.restore();
        self.low.rng = saved.low_rng.restore();
        self.subgoals.counts = VisitCounts::new(dim, cell_size);
        self.subgoals.counts.merge(&saved.counts);
        self.subgoals.subgoal_stats = saved.subgoal_stats;
        if let (Some(probe), Some(tally)) = (&mut self.subgoals.maze_probe, saved.goal_tally) {
            probe.restore_tally(tally);
        }
        Ok(saved.counters)
    }
}

/// Whether the high level's r_int is recomputed at sample time, and the segment layout its
/// replay then keeps (also for HIRO's correction).
fn high_level_segment(config: &Config, shapes: &Shapes) -> (bool, Option<Segment>) {
    let exploration = &config.exploration;
    let recompute_intrinsic =
        exploration.rnd && exploration.intrinsic_reward == IntrinsicReward::Recomputed;
    let segment =
        (config.hierarchy.off_policy_correction || recompute_intrinsic).then_some(Segment {
            interval: config.hierarchy.subgoal_interval,
            obs_dim: shapes.obs_dim,
            action_dim: shapes.action_dim,
        });
    (recompute_intrinsic, segment)
}

/// The low- and high-level replays of a run of `config` on `shapes`.
pub(super) fn replay_specs(config: &Config, shapes: &Shapes) -> (ReplaySpec, ReplaySpec) {
    let low = ReplaySpec {
        obs_dim: shapes.obs_dim,
        action_dim: shapes.action_dim,
        extra_dim: shapes.subgoal_dim,
        capacity: config.td3.low_buffer_size,
    };
    let high = ReplaySpec {
        obs_dim: shapes.obs_dim + shapes.goal_dim,
        action_dim: shapes.subgoal_dim,
        extra_dim: high_level_segment(config, shapes)
            .1
            .map_or(0, |s| s.width()),
        capacity: config.td3.high_buffer_size,
    };
    (low, high)
}

/// What a two-level trainer keeps in [`state_files::LEARNER`]: the counters and the small
/// state of the trainer itself.
#[derive(Serialize, Deserialize)]
struct LearnerState {
    /// bincode writes a nested struct as its fields in order: the same bytes as the four
    /// numbers this file held before the flat agent, so older checkpoints load.
    counters: Counters,
    high_schedule: HighLevelSchedule,
    /// The high level's, the representation's and RND's sampling.
    rng: RngState,
    /// The low level's batch sampling.
    low_rng: RngState,
    /// Sorted by cell, so equal counts give equal bytes.
    counts: CountSnapshot,
    /// The episode statistics since the last representation round, which its diagnostics
    /// report: without them a resumed run's first round would report only the episodes after
    /// the stop (checkpoint format 3).
    subgoal_stats: SubgoalStats,
    goal_tally: Option<GoalTally>,
}

/// A copy of `td3`'s current policy, for HIRO's correction on the other thread.
fn low_policy_copy(td3: &Td3) -> Result<PolicyNet, AgentError> {
    PolicyNet::from_bytes(td3.spec().clone(), &td3.actor_bytes()?, td3.backend())
}

/// The wire form of the visit counts (the actors' `counts_from_wire` is the inverse).
fn counts_to_wire(snapshot: &crate::counts::CountSnapshot) -> csr_protocol::CountSnapshot {
    csr_protocol::CountSnapshot {
        cell_size: snapshot.cell_size,
        coords: snapshot
            .cells
            .iter()
            .flat_map(|(cell, _)| cell.iter().copied())
            .collect(),
        counts: snapshot.cells.iter().map(|(_, n)| *n).collect(),
    }
}
