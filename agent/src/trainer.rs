//! The learning side of Algorithm 1: everything the learner owns (both TD3 levels, the
//! representation, RND, the visit counts, the replay buffers, the episode store, the rate
//! limiter; or the flat SAC and its replay) and the per-episode update schedule (lines 16-22). No networking: the node feeds it
//! episodes and broadcasts what it returns.
//!
//! A method is one of two agents: two levels with subgoals between them (CSR, LESSON, HRAC:
//! `two_level`, itself the low level's `low_level` beside `subgoal_learner`), or the flat
//! SAC's one policy (`flat`). [`Trainer`] holds what both share (the rate limiter, the
//! counters, the bundle's stamp) and hands each call to its agent.

use crate::AgentError;
use crate::device::Backend;
use crate::networks;
use crate::state::Persisted;
use csr_config::Config;
use csr_protocol::{Bundle, NamedWeights, Shapes};
use serde::{Deserialize, Serialize};

use crate::assembly::Episode;
use crate::rate_limiter::{RateLimit, RateLimiter};

mod flat;
mod low_level;
pub(crate) mod subgoal_learner;
mod two_level;

use flat::FlatLearner;
use two_level::TwoLevel;

/// Losses and counts of one update round, for the metrics (`losses/...`).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RoundReport {
    /// Low-level TD3 updates run; for the flat agent, its SAC updates (the updates the rate
    /// limiter counts, either way).
    pub low_updates: u64,
    /// High-level TD3 updates run.
    pub high_updates: u64,
    /// `(key, value)` pairs: mean losses of the round.
    pub losses: Vec<(&'static str, f32)>,
    /// Whether the representation was updated this round.
    pub representation_updated: bool,
    /// Whether RND was updated this round.
    pub rnd_updated: bool,
    /// `(key, value)` pairs for `diagnostics/...`, every representation round
    /// ([`crate::diagnostics`]).
    pub diagnostics: Vec<(&'static str, f32)>,
    /// Maze tasks, every representation round: the training success of the round's episodes
    /// by their goal's distance from the start, in cells along the maze (nearest first), as
    /// `diagnostics/train_success_goal_<d>_cells` ([`crate::diagnostics::MazeProbe`]).
    pub success_by_goal_distance: Vec<(usize, f32)>,
}

impl RoundReport {
    /// Whether anything changed, so that a new bundle is due.
    pub fn changed_weights(&self) -> bool {
        self.low_updates + self.high_updates > 0 || self.representation_updated || self.rnd_updated
    }

    /// The first of the round's losses that is NaN or infinite: the networks it trained are
    /// no longer usable.
    pub fn non_finite_loss(&self) -> Option<(&'static str, f32)> {
        self.losses.iter().copied().find(|(_, v)| !v.is_finite())
    }
}

/// Stored states sampled for the phi_c-xy R^2 of each representation round.
const DIAGNOSTIC_STATES: usize = 4096;

/// How many high-level updates a round owes: `high_updates_per_step / low_updates_per_step`
/// of the low-level updates it runs, with the fraction left over carried to the next round, so
/// that over a run the high level gets exactly its share (short episodes included).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct HighLevelSchedule {
    carry: f64,
}

impl HighLevelSchedule {
    /// The high-level updates owed alongside `low_owed` low-level ones.
    pub fn owed(&mut self, low_owed: u64, td3: &csr_config::Td3Config) -> u64 {
        if td3.low_updates_per_step <= 0.0 {
            return 0;
        }
        let share = f64::from(td3.high_updates_per_step) / f64::from(td3.low_updates_per_step);
        self.carry += low_owed as f64 * share;
        // A hair of tolerance, so that 10 rounds of 0.1 make 1 despite rounding.
        let owed = (self.carry + 1e-9).floor();
        self.carry -= owed;
        owed as u64
    }
}

/// Where the run is at an update round, for the schedules of its periodic rounds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Progress {
    /// Episodes received.
    episodes: u64,
    /// Env steps received at the round before this one.
    steps_before: u64,
    /// Env steps received.
    steps: u64,
}

impl Progress {
    /// Whether a round counted in episodes (`every_episodes`) or, when `every_steps` > 0, in
    /// env steps is due: `episodes` is a multiple of `every_episodes`, or the env steps since
    /// the last round passed a multiple of `every_steps`.
    fn due(&self, every_episodes: u64, every_steps: u64) -> bool {
        match every_steps {
            0 => self.episodes.is_multiple_of(every_episodes),
            every => self.steps / every > self.steps_before / every,
        }
    }
}

/// Running mean of a loss over a round.
#[derive(Default)]
pub(crate) struct Mean(f64, u32);

impl Mean {
    pub(crate) fn add(&mut self, value: f32) {
        self.0 += f64::from(value);
        self.1 += 1;
    }

    pub(crate) fn push_to(&self, key: &'static str, out: &mut Vec<(&'static str, f32)>) {
        if self.1 > 0 {
            out.push((key, (self.0 / f64::from(self.1)) as f32));
        }
    }
}

/// The counters of a [`Trainer`] that its checkpoint keeps (first in its
/// [`state_files::LEARNER`], whichever the agent).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
struct Counters {
    episodes: u64,
    version: u64,
    env_steps: u64,
    updates: u64,
}

/// What a method trains: two levels with subgoals between them, or one flat policy.
enum Agent {
    TwoLevel(Box<TwoLevel>),
    Flat(Box<FlatLearner>),
}

/// The learner's whole state (see the module docs).
pub struct Trainer {
    config: Config,
    shapes: Shapes,
    agent: Agent,
    rate: RateLimiter,
    episodes: u64,
    version: u64,
    /// Env steps received at the last update round, for the schedules counted in env steps.
    steps_at_last_round: u64,
    /// Drawn when the trainer is built (a restored one draws a new one): the bundles'
    /// `learner_instance`.
    instance: u64,
}

impl Trainer {
    /// Fresh networks on `backend` and empty buffers for a run of `config` on a task of `shapes`.
    ///
    /// # Errors
    /// [`AgentError::Task`] when the config names no known task.
    pub fn new(config: &Config, shapes: Shapes, backend: Backend) -> Result<Self, AgentError> {
        let (agent, updates_per_env_step, warmup_steps) = if config.method.is_hierarchical() {
            let two_level = TwoLevel::new(config, &shapes, backend)?;
            let td3 = &config.td3;
            let agent = Agent::TwoLevel(Box::new(two_level));
            (agent, td3.low_updates_per_step, td3.warmup_steps)
        } else {
            let flat = FlatLearner::new(config, &shapes, backend);
            let sac = &config.sac;
            let agent = Agent::Flat(Box::new(flat));
            (agent, sac.updates_per_step, sac.warmup_steps)
        };
        let rate = RateLimiter::new(RateLimit {
            updates_per_env_step,
            margin_steps: config.learner.rate_margin_steps,
            warmup_steps,
        })
        .map_err(|e| AgentError::Shape(e.to_string()))?;
        Ok(Self {
            agent,
            rate,
            episodes: 0,
            version: 0,
            steps_at_last_round: 0,
            instance: rand::random(),
            shapes,
            config: config.clone(),
        })
    }

    /// The bytes each replay buffer of a run of `config` on `shapes` takes, with the key that
    /// sets its size: known before the buffers are made, so that a size the machine cannot
    /// hold is refused before anything starts.
    pub fn replay_bytes(config: &Config, shapes: &Shapes) -> Vec<(&'static str, u128)> {
        if config.method.is_hierarchical() {
            let (low, high) = two_level::replay_specs(config, shapes);
            vec![
                ("td3.low_buffer_size", low.bytes()),
                ("td3.high_buffer_size", high.bytes()),
            ]
        } else {
            vec![("sac.buffer_size", flat::replay_spec(config, shapes).bytes())]
        }
    }

    /// The run's config.
    pub fn config(&self) -> &Config {
        &self.config
    }

    /// The task and model shapes.
    pub fn shapes(&self) -> &Shapes {
        &self.shapes
    }

    /// Episodes received.
    pub fn episodes(&self) -> u64 {
        self.episodes
    }

    /// Env steps received.
    pub fn env_steps(&self) -> u64 {
        self.rate.env_steps()
    }

    /// The current policy version (0: the initial, untrained weights).
    pub fn version(&self) -> u64 {
        self.version
    }

    /// The rate limiter (credits for actors).
    pub fn rate(&self) -> &RateLimiter {
        &self.rate
    }

    /// Sizes of the low- and high-level replay buffers (the flat agent's one replay and 0).
    pub fn replay_sizes(&self) -> (usize, usize) {
        match &self.agent {
            Agent::TwoLevel(two) => (two.low.replay.len(), two.subgoals.replay.len()),
            Agent::Flat(flat) => (flat.replay_len(), 0),
        }
    }

    /// Stores a finished episode (Algorithm 1, lines 8, 12 and 14): both replay buffers, the
    /// representation's episode store, and the visit counts under the current `phi_c`; the
    /// flat agent's one replay.
    pub fn ingest(&mut self, episode: &Episode) -> Result<(), AgentError> {
        match &mut self.agent {
            Agent::TwoLevel(two) => two.ingest(episode, &self.config, &self.shapes)?,
            Agent::Flat(flat) => flat.ingest(episode),
        }
        self.rate.record_env_steps(episode.steps() as u64);
        self.episodes += 1;
        Ok(())
    }

    /// The updates due after an episode (Algorithm 1, lines 16-22): the TD3 updates the rate
    /// limiter owes (high level in proportion `high_updates_per_step / low_updates_per_step`,
    /// [`HighLevelSchedule`]), the representation every `f` episodes (then the counts follow
    /// `phi_c`), RND every `f_R` episodes; for the flat agent, the SAC updates owed. Bumps the
    /// version when any weight changed.
    ///
    /// With `learner.update_threads = 2` the low-level updates run on this thread (their
    /// batches sampled ahead on another) while the high level, the representation and RND run
    /// on a third; the two sides share no state, and hand over at the end of the round: the
    /// low level then relabels with the new `phi_c`, the correction asks the new low-level
    /// policy. With 1 thread the same work runs in order here, to the same weights.
    pub fn train_round(&mut self) -> Result<RoundReport, AgentError> {
        let owed = self.rate.updates_owed();
        let progress = Progress {
            episodes: self.episodes,
            steps_before: self.steps_at_last_round,
            steps: self.rate.env_steps(),
        };
        self.steps_at_last_round = progress.steps;
        let report = match &mut self.agent {
            Agent::TwoLevel(two) => two.train(owed, progress, &self.config)?,
            Agent::Flat(flat) => flat.train(owed, &self.config)?,
        };
        self.rate.record_updates(report.low_updates);
        if report.changed_weights() {
            self.version += 1;
        }
        Ok(report)
    }

    /// The weights and counts actors need, stamped with the current version.
    pub fn bundle(&self) -> Result<Bundle, AgentError> {
        let (counts, candidates) = match &self.agent {
            Agent::TwoLevel(two) => (two.counts(), two.candidates(self.episodes, &self.config)),
            // No counts, in a snapshot that is valid on the wire (as a checkpoint's bundle).
            Agent::Flat(_) => (
                csr_protocol::CountSnapshot {
                    cell_size: self.config.exploration.count_cell_size,
                    ..csr_protocol::CountSnapshot::default()
                },
                csr_protocol::SubgoalCandidates::default(),
            ),
        };
        Ok(Bundle {
            version: self.version,
            learner_instance: self.instance,
            shapes: self.shapes.clone(),
            method: self.config.method.name().into(),
            networks: NamedWeights::list(self.bundle_networks()?),
            counts,
            candidates,
        })
    }

    /// The networks actors run, by name, in [`crate::method::bundle_networks`]'s order: the one list of
    /// what a bundle carries (a checkpoint stores the same ones).
    fn bundle_networks(&self) -> Result<Vec<(&'static str, Vec<u8>)>, AgentError> {
        match &self.agent {
            Agent::TwoLevel(two) => two.bundle_networks(),
            Agent::Flat(flat) => flat.bundle_networks(),
        }
    }

    /// Every network's weights as `(file name, burnpack bytes)`, for a checkpoint: the
    /// bundle's networks and the learner's own (critics, representation, dynamics, and HRAC's
    /// adjacency network; the flat agent's critic).
    pub fn network_files(&self) -> Result<Vec<(String, Vec<u8>)>, AgentError> {
        let learner_only = match &self.agent {
            Agent::TwoLevel(two) => two.learner_networks()?,
            Agent::Flat(flat) => flat.learner_networks()?,
        };
        Ok(self
            .bundle_networks()?
            .into_iter()
            .chain(learner_only)
            .map(|(name, bytes)| (networks::file_name(name), bytes))
            .collect())
    }
}

/// What [`Trainer::roll_back`] returns to: the networks, targets, optimisers and update counts
/// of every part that trains, serialised (the part of [`Trainer::state_files`] that an update
/// round changes, without the replay, the episode store, the visit counts or the counters).
#[derive(Debug, Clone)]
pub struct LearnedState(Vec<(&'static str, Vec<u8>)>);

impl Trainer {
    /// The learned state as it is now ([`crate::rollback`]).
    pub fn learned_state(&self) -> Result<LearnedState, AgentError> {
        let files = match &self.agent {
            Agent::TwoLevel(two) => two.learned_files()?,
            Agent::Flat(flat) => flat.learned_files()?,
        };
        Ok(LearnedState(files))
    }

    /// Puts `state` back, keeping the data, the schedules and the counters, and bumps the
    /// version: the weights go out again as a new bundle.
    pub fn roll_back(&mut self, state: &LearnedState) -> Result<(), AgentError> {
        let mut file = |name: &'static str| {
            let found = state.0.iter().find(|(n, _)| *n == name);
            found.map(|(_, bytes)| bytes.clone()).unwrap_or_default()
        };
        match &mut self.agent {
            Agent::TwoLevel(two) => two.load_learned(&mut file),
            Agent::Flat(flat) => flat.load_learned(&mut file),
        }
        .map_err(|e| AgentError::CorruptState(e.to_string()))?;
        self.version += 1;
        Ok(())
    }
}

/// Why [`Trainer::restore`] could not use a checkpoint's training state.
#[derive(Debug, thiserror::Error)]
#[error("{file}: {cause}")]
pub struct RestoreError {
    /// The file of [`state_files`] at fault.
    pub file: &'static str,
    /// What was wrong with it.
    pub cause: AgentError,
}

impl Trainer {
    /// Everything beyond [`Trainer::network_files`] that training needs to go on exactly where
    /// it is, as `(file name of` [`state_files`]`, bytes)`: both TD3 levels, the
    /// representation and RND with their optimisers, targets and RNGs, both replay buffers, the
    /// episode store, the visit counts, the rate limiter's ledger, the high-level schedule, the
    /// trainer's RNG and its counters, and HRAC's adjacency network and graph; for the flat
    /// agent SAC, its replay, its RNG and the counters ([`Trainer::state_file_names`] lists
    /// the files of a method). Not saved: the subgoal statistics gathered since the last representation
    /// round (diagnostics only; they start again at a resume).
    pub fn state_files(&self) -> Result<Vec<(&'static str, Vec<u8>)>, AgentError> {
        let counters = Counters {
            episodes: self.episodes,
            version: self.version,
            env_steps: self.rate.env_steps(),
            updates: self.rate.updates(),
        };
        match &self.agent {
            Agent::TwoLevel(two) => two.state_files(counters),
            Agent::Flat(flat) => flat.state_files(counters),
        }
    }

    /// The names of [`Trainer::state_files`], in order: the saved parts of this trainer's
    /// method, then [`state_files::LEARNER`].
    pub fn state_file_names(&self) -> Vec<&'static str> {
        let parts = match &self.agent {
            Agent::TwoLevel(two) => two.parts().into_iter().map(|p| p.file).collect(),
            Agent::Flat(flat) => flat.parts().into_iter().map(|p| p.file).collect::<Vec<_>>(),
        };
        parts.into_iter().chain([state_files::LEARNER]).collect()
    }

    /// A trainer of `config` and `shapes` in the state that [`Trainer::state_files`] wrote;
    /// `file` gives the bytes of each of [`state_files`] by name.
    ///
    /// # Errors
    /// [`AgentError`] when the config names no known task; a [`RestoreError`] naming the
    /// file whose bytes do not decode or do not fit this config's shapes.
    pub fn restore(
        config: &Config,
        shapes: Shapes,
        backend: Backend,
        mut file: impl FnMut(&'static str) -> Vec<u8>,
    ) -> Result<Result<Self, RestoreError>, AgentError> {
        let mut trainer = Self::new(config, shapes, backend)?;
        let counters = match &mut trainer.agent {
            Agent::TwoLevel(two) => two.load_state(&mut file),
            Agent::Flat(flat) => flat.load_state(&mut file),
        };
        Ok(counters.map(|counters| {
            trainer.episodes = counters.episodes;
            trainer.version = counters.version;
            trainer.rate.record_env_steps(counters.env_steps);
            trainer.rate.record_updates(counters.updates);
            trainer.steps_at_last_round = counters.env_steps;
            trainer
        }))
    }
}

/// File names of the training state in a checkpoint folder (beside the networks of
/// [`Trainer::network_files`]).
pub mod state_files {
    /// The low level's TD3: networks, targets, optimisers, RNG, update count.
    pub const LOW_TD3: &str = "low_td3.state";
    /// The high level's TD3.
    pub const HIGH_TD3: &str = "high_td3.state";
    /// Encoders, decoder, dynamics and their optimisers.
    pub const REPRESENTATION: &str = "representation.state";
    /// RND's networks and the predictor's optimiser.
    pub const RND: &str = "rnd.state";
    /// The low-level replay buffer.
    pub const LOW_REPLAY: &str = "low_replay.bin";
    /// The high-level replay buffer.
    pub const HIGH_REPLAY: &str = "high_replay.bin";
    /// The representation's episode store.
    pub const EPISODE_STORE: &str = "episode_store.state";
    /// Counters, rate-limiter ledger, high-level schedule, RNG and visit counts (the flat
    /// SAC's: the counters and its batch-sampling RNG).
    pub const LEARNER: &str = "learner.state";
    /// HRAC's adjacency network, its optimiser and graph (`method = "hrac"` only).
    pub const ADJACENCY: &str = "adjacency.state";
    /// HESS's novelty, potential and recent successes (`method = "hess"` only).
    pub const ACTIVE_EXPLORATION: &str = "active_exploration.state";
    /// HLPS's GP kernel and its optimiser (`method = "hlps"` only).
    pub const SUBGOAL_GP: &str = "subgoal_gp.state";
    /// The flat SAC's networks, targets, temperature, optimisers, RNG and update count.
    pub const SAC: &str = "sac.state";
    /// The flat SAC's replay buffer.
    pub const FLAT_REPLAY: &str = "flat_replay.bin";
}

/// Whether an update round changes a saved part ([`Part`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Learned {
    /// Networks, targets, optimisers, update counts: what a rollback puts back.
    Yes,
    /// Data (replays, the episode store, exploration's tallies), kept by a rollback.
    No,
}

impl Learned {
    /// Both kinds: every part (a checkpoint, a resume).
    pub(crate) const EITHER: &[Learned] = &[Learned::Yes, Learned::No];
}

/// One part of a trainer's state that a checkpoint keeps as the file `file` ([`state_files`]).
pub(crate) struct Part<P> {
    /// Its file name in the checkpoint folder.
    pub(crate) file: &'static str,
    /// Whether a round changes it.
    pub(crate) learned: Learned,
    /// The part, borrowed to save or to load into.
    pub(crate) part: P,
}

impl<P> Part<P> {
    /// `part` as the file `file`, if the trainer has it.
    pub(crate) fn of(file: &'static str, learned: Learned, part: Option<P>) -> Option<Self> {
        part.map(|part| Self {
            file,
            learned,
            part,
        })
    }
}

/// The bytes of every part of `parts` whose [`Learned`] is in `which`, by file name.
pub(crate) fn save_parts(
    parts: Vec<Part<&dyn Persisted>>,
    which: &[Learned],
) -> Result<Vec<(&'static str, Vec<u8>)>, AgentError> {
    (parts.into_iter())
        .filter(|p| which.contains(&p.learned))
        .map(|p| Ok((p.file, p.part.state_bytes()?)))
        .collect()
}

/// Loads every part of `parts` whose [`Learned`] is in `which` from `file`.
pub(crate) fn load_parts(
    parts: Vec<Part<&mut dyn Persisted>>,
    which: &[Learned],
    file: &mut impl FnMut(&'static str) -> Vec<u8>,
) -> Result<(), RestoreError> {
    for p in parts.into_iter().filter(|p| which.contains(&p.learned)) {
        (p.part.load_state_bytes(&file(p.file))).map_err(|cause| RestoreError {
            file: p.file,
            cause,
        })?;
    }
    Ok(())
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    pub(crate) use crate::bench::small_run;
    use crate::method::hess::active_exploration::ActiveExploration;
    use crate::method::hlps::gp_smoothing::GpTrainer;
    use csr_config::{IntrinsicReward, Method};
    use csr_protocol::{HighLevelDecision, WireMessage};
    use rand::rngs::StdRng;
    use rand::{Rng, SeedableRng};
    use std::collections::HashMap;

    const STEPS: usize = 60;

    /// The files a two-level method's checkpoint holds, in order, with its `own` part.
    fn two_level_files(own: Option<&'static str>) -> Vec<&'static str> {
        use state_files::*;
        let parts = [
            LOW_TD3,
            HIGH_TD3,
            REPRESENTATION,
            RND,
            LOW_REPLAY,
            HIGH_REPLAY,
            EPISODE_STORE,
        ];
        parts.into_iter().chain(own).chain([LEARNER]).collect()
    }

    /// A trainer of `config` and `shapes` restored from `saved`'s state files.
    fn restored_from(saved: &Trainer, config: &Config, shapes: Shapes) -> Trainer {
        let state: HashMap<&str, Vec<u8>> = saved.state_files().unwrap().into_iter().collect();
        Trainer::restore(config, shapes, Backend::default(), |name| {
            state.get(name).cloned().unwrap_or_default()
        })
        .unwrap()
        .unwrap()
    }

    /// Feeds both trainers the same `episodes`, each round's report equal, then equal weights.
    fn assert_go_on_alike(
        saved: &mut Trainer,
        restored: &mut Trainer,
        episodes: impl Iterator<Item = Episode>,
    ) {
        for episode in episodes {
            saved.ingest(&episode).unwrap();
            restored.ingest(&episode).unwrap();
            assert_eq!(
                saved.train_round().unwrap(),
                restored.train_round().unwrap()
            );
        }
        assert!(saved.network_files().unwrap() == restored.network_files().unwrap());
    }

    /// The two levels of a hierarchical method's trainer.
    fn two_level(trainer: &Trainer) -> &TwoLevel {
        match &trainer.agent {
            Agent::TwoLevel(two) => two,
            Agent::Flat(_) => panic!("a flat trainer"),
        }
    }
    const H: usize = 20;

    /// A random-walk episode of a 4-d point (2-d action) with a decision every H steps.
    fn episode(id: u64) -> Episode {
        let mut rng = StdRng::seed_from_u64(id);
        let mut state = [0.0f32; 4];
        let mut observations = state.to_vec();
        let mut actions = Vec::new();
        for _ in 0..STEPS {
            let a: [f32; 2] = [rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)];
            state[0] += a[0];
            state[1] += a[1];
            observations.extend_from_slice(&state);
            actions.extend_from_slice(&a);
        }
        let high_level = (0..STEPS / H)
            .map(|k| HighLevelDecision {
                step: (k * H) as u32,
                action: vec![rng.random_range(-10.0..10.0), rng.random_range(-10.0..10.0)],
                by_count: false,
                candidate: Vec::new(),
            })
            .collect();
        Episode {
            actor_id: "test".into(),
            instance: 1,
            episode_id: id,
            chunk_index: 0,
            last: true,
            policy_version: 0,
            seed: id,
            first_step: 0,
            goal: vec![5.0, 5.0],
            observations,
            actions,
            rewards: vec![0.0; STEPS],
            intrinsic_rewards: vec![0.0; STEPS],
            subgoals: vec![0.0; 2 * STEPS],
            high_level,
            success: false,
            terminated: false,
            truncated: true,
        }
    }

    /// [`small_run`] in which every component trains within a few episodes: the
    /// representation and RND every 2.
    fn every_part_trains() -> (Config, Shapes) {
        let (mut config, shapes) = small_run();
        config.representation.update_every_episodes = 2;
        config.representation.updates_per_round = 2;
        config.representation.batch_size = 8;
        config.exploration.rnd_update_every_episodes = 2;
        config.exploration.rnd_updates_per_round = 2;
        (config, shapes)
    }

    #[test]
    fn high_level_updates_carry_their_fractions_over() {
        let td3 = csr_config::Td3Config {
            low_updates_per_step: 1.0,
            high_updates_per_step: 0.1,
            ..csr_config::Td3Config::default()
        };
        let mut schedule = HighLevelSchedule::default();
        // Rounds of 7 low-level updates: 0.7, 1.4, 2.1, 2.8, ... high-level updates due in all.
        let owed: Vec<u64> = (0..10).map(|_| schedule.owed(7, &td3)).collect();
        assert_eq!(owed, [0, 1, 1, 0, 1, 1, 0, 1, 1, 1]);
        assert_eq!(owed.iter().sum::<u64>(), 7, "70 low-level updates at 0.1");
        // Per-round rounding would have given round(0.7) = 1 every time: 10.
        let off = csr_config::Td3Config {
            low_updates_per_step: 0.0,
            ..td3
        };
        assert_eq!(schedule.owed(100, &off), 0);
    }

    #[test]
    fn periodic_rounds_are_due_by_episodes_or_by_the_env_steps_they_pass() {
        let at = |episodes, steps_before, steps| Progress {
            episodes,
            steps_before,
            steps,
        };
        // By episodes (every_steps 0): every third episode, whatever the steps.
        let due: Vec<bool> = (1..=6).map(|e| at(e, 0, 0).due(3, 0)).collect();
        assert_eq!(due, [false, false, true, false, false, true]);
        // By env steps, every 1000: a round after the episode that passes 1000, 2000, ...
        assert!(!at(1, 0, 999).due(3, 1000));
        assert!(
            at(2, 999, 1000).due(3, 1000),
            "reaching the multiple passes it"
        );
        assert!(
            !at(3, 1000, 1999).due(3, 1000),
            "episode 3 does not count here"
        );
        assert!(
            at(4, 1999, 3500).due(3, 1000),
            "one round for two multiples at once"
        );
        assert!(!at(5, 3500, 3999).due(3, 1000));
    }

    #[test]
    fn representation_rounds_counted_in_env_steps_follow_the_steps_and_survive_a_restore() {
        let (mut config, shapes) = every_part_trains();
        config.representation.update_every_episodes = 1_000_000;
        // Two of the test's episodes per round.
        config.representation.update_every_steps = 2 * STEPS as u64;
        let mut saved = Trainer::new(&config, shapes.clone(), Backend::default()).unwrap();
        let mut rounds = Vec::new();
        for id in 0..4 {
            saved.ingest(&episode(id)).unwrap();
            rounds.push(saved.train_round().unwrap().representation_updated);
        }
        assert_eq!(rounds, [false, true, false, true]);
        let mut restored = restored_from(&saved, &config, shapes);
        let mut after = Vec::new();
        for id in 4..6 {
            restored.ingest(&episode(id)).unwrap();
            after.push(restored.train_round().unwrap().representation_updated);
        }
        assert_eq!(after, [false, true], "the restored run's schedule goes on");
    }

    #[test]
    fn a_round_on_extreme_data_reports_its_non_finite_loss_and_rolls_back_to_the_weights_before_it()
    {
        // What the learner's intake refuses (finite but extreme states) reaches a trainer that
        // is handed it directly: its losses overflow, and the report says which.
        let (config, shapes) = small_run();
        let mut sane = Trainer::new(&config, shapes.clone(), Backend::default()).unwrap();
        let mut poisoned = Trainer::new(&config, shapes, Backend::default()).unwrap();
        for id in 0..3 {
            sane.ingest(&episode(id)).unwrap();
            let mut extreme = episode(id);
            extreme.observations.iter_mut().for_each(|v| *v = 3e38);
            poisoned.ingest(&extreme).unwrap();
        }
        assert_eq!(sane.train_round().unwrap().non_finite_loss(), None);
        let (before, good) = (poisoned.network_files().unwrap(), poisoned.learned_state());
        let report = poisoned.train_round().unwrap();
        assert!(report.low_updates > 0);
        let (term, value) = report.non_finite_loss().expect("a non-finite loss");
        assert!(!value.is_finite(), "{term} = {value}");
        // The learner's rollback (crate::rollback): every network as before the round, the
        // data kept, and a version of its own.
        assert!(poisoned.network_files().unwrap() != before);
        poisoned.roll_back(&good.unwrap()).unwrap();
        assert!(poisoned.network_files().unwrap() == before);
        assert_eq!(poisoned.version(), 2);
        assert_eq!(poisoned.env_steps(), sane.env_steps());
    }

    #[test]
    fn the_off_policy_correction_relabels_high_level_batches_when_on() {
        let (mut config, shapes) = small_run();
        config.hierarchy.off_policy_correction = true;
        let mut trainer = Trainer::new(&config, shapes, Backend::default()).unwrap();
        assert_eq!(
            two_level(&trainer).subgoals.replay.spec().extra_dim,
            1 + H * (4 + 2),
            "segments are kept"
        );
        for id in 0..5 {
            trainer.ingest(&episode(id)).unwrap();
        }
        let report = trainer.train_round().unwrap();
        assert!(report.high_updates > 0);
        let relabelled = report
            .losses
            .iter()
            .find(|(key, _)| *key == "high_relabelled_fraction")
            .expect("the correction ran")
            .1;
        // Random stored subgoals: the untrained policy's likelihood prefers some other candidate
        // for at least some rows.
        assert!((0.0..=1.0).contains(&relabelled) && relabelled > 0.0);

        config.hierarchy.off_policy_correction = false;
        let shapes = trainer.shapes().clone();
        let plain = Trainer::new(&config, shapes, Backend::default()).unwrap();
        assert_eq!(two_level(&plain).subgoals.replay.spec().extra_dim, 0);
    }

    #[test]
    fn two_update_threads_train_exactly_as_one() {
        // The correction and the recomputed intrinsic reward on: both read across the sides.
        let (mut config, shapes) = every_part_trains();
        config.exploration.intrinsic_reward = IntrinsicReward::Recomputed;
        config.hierarchy.off_policy_correction = true;
        config.learner.update_threads = 1;
        let one = Trainer::new(&config, shapes.clone(), Backend::default()).unwrap();
        // The same start (initial weights come from a device seed other tests share).
        let files: HashMap<&str, Vec<u8>> = one.state_files().unwrap().into_iter().collect();
        config.learner.update_threads = 2;
        let two = Trainer::restore(&config, shapes, Backend::default(), |name| {
            files[name].clone()
        })
        .unwrap()
        .unwrap();
        let mut trainers = [one, two];
        let mut low_updates = 0;
        for id in 0..6 {
            let [one, two] = &mut trainers;
            one.ingest(&episode(id)).unwrap();
            two.ingest(&episode(id)).unwrap();
            let report = one.train_round().unwrap();
            assert_eq!(
                report,
                two.train_round().unwrap(),
                "round after episode {id}"
            );
            low_updates += report.low_updates;
        }
        let [one, two] = &trainers;
        // One low-level update per env step (no warm-up), as the rate limiter owes.
        assert_eq!(low_updates, 6 * STEPS as u64);
        assert_eq!(two.rate().updates(), one.rate().updates());
        assert!(one.network_files().unwrap() == two.network_files().unwrap());
        assert!(one.bundle().unwrap().networks == two.bundle().unwrap().networks);
    }

    #[test]
    fn the_bundle_and_the_checkpoint_carry_the_named_networks_once_each() {
        let (config, shapes) = small_run();
        let trainer = Trainer::new(&config, shapes, Backend::default()).unwrap();
        let bundle = trainer.bundle().unwrap();
        assert_eq!(bundle.method, "csr");
        let names: Vec<&str> = bundle.networks.iter().map(|n| n.name.as_str()).collect();
        assert_eq!(names, networks::IN_BUNDLE, "what load_bundle reads back");
        bundle.validate(trainer.shapes()).unwrap();
        let files: Vec<String> = trainer
            .network_files()
            .unwrap()
            .into_iter()
            .map(|(name, _)| name)
            .collect();
        let expected: Vec<String> = networks::IN_BUNDLE
            .into_iter()
            .chain([
                networks::LOW_CRITIC,
                networks::HIGH_CRITIC,
                networks::REPRESENTATION,
                networks::DYNAMICS,
            ])
            .map(networks::file_name)
            .collect();
        assert_eq!(files, expected);
        // the names of the checkpoints written before networks had names
        assert!(files.contains(&"low_actor.bpk".to_string()));
        assert!(files.contains(&"causal_encoder.bpk".to_string()));
    }

    #[test]
    fn hrac_trains_its_adjacency_network_in_place_of_the_representation() {
        let (mut config, shapes) = every_part_trains();
        config.method = Method::Hrac;
        config.representation.subgoal_space = csr_config::SubgoalSpace::Xy;
        (config.exploration.rnd, config.exploration.count) = (false, false);
        config.hierarchy.off_policy_correction = true;
        config.adjacency.update_every_episodes = 2;
        config.adjacency.updates_per_round = 5;
        (config.adjacency.hidden, config.adjacency.embedding_dim) = (16, 8);
        let mut saved = Trainer::new(&config, shapes.clone(), Backend::default()).unwrap();
        let mut keys = Vec::new();
        for id in 0..4 {
            saved.ingest(&episode(id)).unwrap();
            let report = saved.train_round().unwrap();
            assert!(!report.representation_updated, "no representation round");
            keys.extend(report.losses.iter().map(|(key, _)| *key));
            keys.extend(report.diagnostics.iter().map(|(key, _)| *key));
        }
        for key in [
            "adjacency_loss",
            "high_adjacency_penalty",
            "adjacency_cells",
        ] {
            assert!(keys.contains(&key), "{key} in {keys:?}");
        }
        assert!(!keys.contains(&"repr_loss"));
        let graph = two_level(&saved)
            .subgoals
            .method_state::<crate::method::hrac::adjacency::Adjacency>()
            .unwrap()
            .graph();
        assert!(
            graph.cells() > 10 && graph.edges() > graph.cells(),
            "{graph:?}"
        );

        // Its checkpoint carries the network and the graph, and goes on exactly.
        let names: Vec<&str> = saved.state_files().unwrap().iter().map(|f| f.0).collect();
        assert_eq!(names, two_level_files(Some(state_files::ADJACENCY)));
        assert_eq!(names, saved.state_file_names());
        let files: Vec<String> = saved
            .network_files()
            .unwrap()
            .into_iter()
            .map(|f| f.0)
            .collect();
        assert!(files.contains(&networks::file_name(networks::ADJACENCY)));
        let mut restored = restored_from(&saved, &config, shapes);
        assert_go_on_alike(&mut saved, &mut restored, (4..6).map(episode));
    }

    /// [`every_part_trains`] as HESS: the slowness and stability terms alone, neither RND nor
    /// eq. (13)'s counts.
    fn hess_run() -> (Config, Shapes) {
        slowness_run(Method::Hess, 0.001)
    }

    /// [`every_part_trains`] as a method of LESSON's slowness space (`method`, with
    /// `stb_coef` for its stability term): neither CSR's terms nor RND nor eq. (13)'s counts.
    fn slowness_run(method: Method, stb_coef: f32) -> (Config, Shapes) {
        let (mut config, shapes) = every_part_trains();
        config.method = method;
        let r = &mut config.representation;
        (r.rec_coef, r.dyn_coef, r.nce_coef) = (0.0, 0.0, 0.0);
        (r.slowness_coef, r.stb_coef) = (1.0, stb_coef);
        (config.exploration.rnd, config.exploration.count) = (false, false);
        (config, shapes)
    }

    #[test]
    fn hess_scores_candidates_charges_missed_subgoals_and_its_checkpoint_goes_on_exactly() {
        let (mut config, shapes) = hess_run();
        config.representation.stability_sampling = csr_config::StabilitySampling::Priority;
        config.hess.novelty_every_episodes = 2;
        config.hess.potential_after_episodes = 3;
        config.hess.late_stability_after_episodes = 3;
        config.hess.success_window_episodes = 2;
        let mut saved = Trainer::new(&config, shapes.clone(), Backend::default()).unwrap();
        assert!(
            saved.bundle().unwrap().candidates.scores.is_empty(),
            "none yet"
        );
        let mut keys = Vec::new();
        for id in 0..4 {
            let mut explored = episode(id);
            // Every decision explored from the candidate (1, 1).
            for decision in &mut explored.high_level {
                (decision.by_count, decision.candidate) = (true, vec![1.0, 1.0]);
            }
            saved.ingest(&explored).unwrap();
            let report = saved.train_round().unwrap();
            keys.extend(report.losses.iter().map(|(key, _)| *key));
            keys.extend(report.diagnostics.iter().map(|(key, _)| *key));
            if id == 2 {
                // Episode 3: not yet after the thresholds of 3.
                let stb = two_level(&saved).subgoals.representation.config().stb_coef;
                assert_eq!(stb, 0.001, "the early coefficient at episode 3");
                assert_eq!(saved.bundle().unwrap().candidates.push, 0.0);
            }
        }
        for key in [
            "slowness_loss",
            "stb_loss",
            "hess_cells",
            "hess_probability",
        ] {
            assert!(keys.contains(&key), "{key} in {keys:?}");
        }
        assert!(!keys.contains(&"nce_loss"));
        let active = two_level(&saved)
            .subgoals
            .method_state::<ActiveExploration>()
            .unwrap();
        // Three decisions per episode, four episodes, each missing by some distance > 0.
        assert!(active.total_potential() > 0.0);
        let representation = two_level(&saved).subgoals.representation.config();
        assert_eq!(
            representation.stb_coef, 0.1,
            "the late coefficient after episode 3"
        );
        let candidates = saved.bundle().unwrap().candidates;
        assert_eq!(candidates.scores.len(), active.cells());
        assert_eq!(candidates.points.len(), 2 * active.cells());
        assert_eq!(
            candidates.push, config.hess.push,
            "the push after episode 3"
        );
        // No episode of the last two succeeded: the probability for x = 0.
        assert!((candidates.probability - 0.7311).abs() < 1e-4);
        saved.bundle().unwrap().validate(&shapes).unwrap();

        let names: Vec<&str> = saved.state_files().unwrap().iter().map(|f| f.0).collect();
        assert_eq!(
            names,
            two_level_files(Some(state_files::ACTIVE_EXPLORATION))
        );
        assert_eq!(names, saved.state_file_names());
        let mut restored = restored_from(&saved, &config, shapes);
        assert_eq!(
            two_level(&restored)
                .subgoals
                .method_state::<ActiveExploration>(),
            two_level(&saved)
                .subgoals
                .method_state::<ActiveExploration>()
        );
        assert_go_on_alike(&mut saved, &mut restored, (4..6).map(episode));
        assert_eq!(
            saved.bundle().unwrap().candidates,
            restored.bundle().unwrap().candidates
        );
    }

    #[test]
    fn hlps_trains_its_kernel_on_schedule_relabels_through_it_and_goes_on_exactly() {
        let (mut config, shapes) = slowness_run(Method::Hlps, 0.0);
        config.hlps.gp_every_episodes = 3;
        config.hlps.gp_updates_per_round = 4;
        config.hlps.gp_batch_size = 6;
        config.hlps.gp_lr = 0.01;
        let mut saved = Trainer::new(&config, shapes.clone(), Backend::default()).unwrap();
        let initial = crate::method::hlps::gp_smoothing::GpKernel::from_config(&config.hlps);
        let kernel = |trainer: &Trainer| {
            two_level(trainer)
                .subgoals
                .method_state::<GpTrainer>()
                .unwrap()
                .kernel()
        };
        for id in 0..4 {
            saved.ingest(&episode(id)).unwrap();
            let report = saved.train_round().unwrap();
            let gp_round = report.losses.iter().any(|(key, _)| *key == "gp_loss");
            assert_eq!(gp_round, id + 1 == 3, "a GP round after episode 3 only");
            if id < 2 {
                assert_eq!(kernel(&saved), initial, "no GP round before episode 3");
            }
        }
        let trained = kernel(&saved);
        assert_ne!(trained, initial, "four steps at lr 0.01 moved the kernel");
        // The low level relabels through the new kernel, and the bundle carries it.
        let two = two_level(&saved);
        let states = &episode(9).observations;
        assert_eq!(
            two.low.subgoals.encode_trajectory(states).unwrap(),
            two.subgoals
                .subgoal_encoder()
                .encode_trajectory(states)
                .unwrap(),
            "the low level's map is the trained one"
        );
        let before = two
            .subgoals
            .representation
            .subgoal_encoder()
            .with_smoothing(initial, config.hlps.window);
        assert_ne!(
            two.low.subgoals.encode_trajectory(states).unwrap(),
            before.encode_trajectory(states).unwrap(),
            "and not the initial kernel's"
        );
        let bundle = saved.bundle().unwrap();
        let names: Vec<&str> = bundle.networks.iter().map(|n| n.name.as_str()).collect();
        assert_eq!(names, crate::method::bundle_networks(Method::Hlps));
        let carried = bundle.network(networks::SUBGOAL_GP).unwrap();
        assert_eq!(
            crate::method::hlps::gp_smoothing::GpKernel::from_bytes(carried).unwrap(),
            trained
        );
        bundle.validate(&shapes).unwrap();

        let names: Vec<&str> = saved.state_files().unwrap().iter().map(|f| f.0).collect();
        assert_eq!(names, two_level_files(Some(state_files::SUBGOAL_GP)));
        assert_eq!(names, saved.state_file_names());
        let mut restored = restored_from(&saved, &config, shapes);
        assert_eq!(kernel(&restored), trained);
        // Episodes 5 and 6: a GP round at 6, from the restored Adam moments.
        assert_go_on_alike(&mut saved, &mut restored, (4..6).map(episode));
        assert_ne!(kernel(&saved), trained);
        assert_eq!(kernel(&saved), kernel(&restored));
    }

    #[test]
    fn hess_novelty_comes_from_each_stored_episodes_own_decision_points() {
        let (config, shapes) = hess_run();
        let mut trainer = Trainer::new(&config, shapes.clone(), Backend::default()).unwrap();
        // Two episodes of different lengths, so a wrong split of the one batched pass would
        // mix their states: 60 steps, then 45 (decision points at 20 and 40 in both).
        let mut short = episode(1);
        let steps = 45;
        short.observations.truncate((steps + 1) * 4);
        short.actions.truncate(steps * 2);
        short.rewards.truncate(steps);
        short.intrinsic_rewards.truncate(steps);
        short.subgoals.truncate(steps * 2);
        short.high_level.retain(|d| (d.step as usize) < steps);
        for episode in [episode(0), short] {
            trainer.ingest(&episode).unwrap();
            trainer.train_round().unwrap();
        }
        let two = two_level(&trainer);
        let upper = &two.subgoals;
        assert!(
            upper.representation.updates() > 0,
            "a representation round ran"
        );
        let mut expected = ActiveExploration::new(
            2,
            config.exploration.count_cell_size,
            config.hess.success_window_episodes,
        );
        let per_episode: Vec<Vec<f32>> = upper
            .store
            .episodes()
            .map(|e| {
                let states = e.observations.len() / 4;
                let rows: Vec<f32> = (H..states)
                    .step_by(H)
                    .flat_map(|t| e.observations[t * 4..(t + 1) * 4].to_vec())
                    .collect();
                upper.subgoal_encoder().encode(&rows).unwrap()
            })
            .collect();
        assert_eq!(per_episode.iter().map(Vec::len).collect::<Vec<_>>(), [6, 4]);
        expected.refresh_novelty(
            per_episode.iter().map(Vec::as_slice),
            &upper.counts,
            config.hess.novelty_discount,
        );
        let limit = csr_protocol::MAX_SUBGOAL_CANDIDATES;
        assert_eq!(
            upper
                .method_state::<ActiveExploration>()
                .unwrap()
                .candidates(None, limit),
            expected.candidates(None, limit)
        );
    }

    #[test]
    fn sac_trains_one_flat_policy_and_its_checkpoint_goes_on_exactly() {
        let (mut config, mut shapes) = small_run();
        config.method = Method::Sac;
        (config.exploration.rnd, config.exploration.count) = (false, false);
        (
            config.sac.hidden,
            config.sac.batch_size,
            config.sac.warmup_steps,
        ) = (16, 16, 0);
        shapes.subgoal_dim = config.subgoal_dim();
        assert_eq!(shapes.subgoal_dim, 0, "a flat agent sends no subgoals");
        let flat = |id| {
            let mut episode = episode(id);
            episode.subgoals.clear();
            episode.high_level.clear();
            episode.rewards[STEPS - 1] = 1.0;
            (episode.terminated, episode.truncated) = (true, false);
            episode
        };
        let mut saved = Trainer::new(&config, shapes.clone(), Backend::default()).unwrap();
        for id in 0..3 {
            saved.ingest(&flat(id)).unwrap();
            let report = saved.train_round().unwrap();
            assert_eq!(report.low_updates, STEPS as u64, "one update per env step");
            let keys: Vec<&str> = report.losses.iter().map(|(key, _)| *key).collect();
            for key in [
                "sac_critic_loss",
                "sac_actor_loss",
                "sac_alpha",
                "sac_entropy",
            ] {
                assert!(keys.contains(&key), "{key} in {keys:?}");
            }
        }
        assert_eq!(saved.replay_sizes(), (3 * STEPS, 0));
        assert_eq!(saved.version(), 3);
        let bundle = saved.bundle().unwrap();
        assert_eq!(bundle.method, "sac");
        let names: Vec<&str> = bundle.networks.iter().map(|n| n.name.as_str()).collect();
        assert_eq!(names, crate::method::bundle_networks(Method::Sac));
        bundle.validate(saved.shapes()).unwrap();
        let files: Vec<String> = saved
            .network_files()
            .unwrap()
            .into_iter()
            .map(|f| f.0)
            .collect();
        assert_eq!(files, ["sac_actor.bpk", "sac_critic.bpk"]);

        let names: Vec<&str> = saved.state_files().unwrap().iter().map(|f| f.0).collect();
        use state_files::*;
        assert_eq!(names, [SAC, FLAT_REPLAY, LEARNER]);
        assert_eq!(names, saved.state_file_names());
        let mut restored = restored_from(&saved, &config, shapes.clone());
        let counters = |t: &Trainer| (t.env_steps(), t.episodes(), t.version(), t.replay_sizes());
        assert_eq!(counters(&restored), counters(&saved));
        assert_go_on_alike(&mut saved, &mut restored, (3..5).map(flat));

        // A two-level method's state is not a flat one's.
        let (csr, csr_shapes) = small_run();
        let two_level = Trainer::new(&csr, csr_shapes, Backend::default()).unwrap();
        let theirs: HashMap<&str, Vec<u8>> = two_level.state_files().unwrap().into_iter().collect();
        let err = Trainer::restore(&config, shapes, Backend::default(), |name| {
            theirs.get(name).cloned().unwrap_or_default()
        })
        .unwrap()
        .err()
        .expect("refused");
        assert_eq!(err.file, state_files::SAC, "{err}");
    }

    #[test]
    fn a_restored_trainer_goes_on_exactly_as_the_saved_one() {
        let (config, shapes) = every_part_trains();
        let mut saved = Trainer::new(&config, shapes.clone(), Backend::default()).unwrap();
        for id in 0..4 {
            saved.ingest(&episode(id)).unwrap();
            saved.train_round().unwrap();
        }
        let files: HashMap<&str, Vec<u8>> = saved.state_files().unwrap().into_iter().collect();
        let names: Vec<&str> = saved.state_files().unwrap().iter().map(|f| f.0).collect();
        assert_eq!(names, two_level_files(None));
        assert_eq!(names, saved.state_file_names(), "one list of state files");
        let mut restored = Trainer::restore(&config, shapes.clone(), Backend::default(), |name| {
            files[name].clone()
        })
        .unwrap()
        .unwrap();
        let counters = |t: &Trainer| (t.env_steps(), t.episodes(), t.version(), t.replay_sizes());
        assert_eq!(counters(&restored), counters(&saved));
        assert_eq!(counters(&saved).0, 4 * STEPS as u64);
        for id in 4..8 {
            saved.ingest(&episode(id)).unwrap();
            restored.ingest(&episode(id)).unwrap();
            let (a, b) = (
                saved.train_round().unwrap(),
                restored.train_round().unwrap(),
            );
            assert_eq!(a, b, "round after episode {id}");
            assert!(a.low_updates > 0);
        }
        // Same weights and buffers (optimiser records are compared through the rounds above:
        // their byte order follows a hash map).
        assert!(saved.network_files().unwrap() == restored.network_files().unwrap());
        assert!(
            two_level(&saved).low.replay == two_level(&restored).low.replay
                && two_level(&saved).subgoals.replay == two_level(&restored).subgoals.replay
        );

        // Another trainer's state of other shapes is refused naming the file.
        let (mut wide, mut wide_shapes) = small_run();
        wide.td3.hidden = 32;
        wide_shapes.obs_dim = 4;
        let err = Trainer::restore(&wide, wide_shapes, Backend::default(), |name| {
            files[name].clone()
        })
        .unwrap()
        .err()
        .expect("refused");
        assert_eq!(err.file, state_files::LOW_TD3, "{err}");
    }
}
