//! One episode of the hierarchical agent (Algorithm 1, lines 4-15), or of the flat SAC, with no
//! networking: the actor process publishes what it returns, and `csr eval` runs it in
//! evaluation mode.

use crate::subgoal_space::{self, SubgoalTrack};
use csr_config::Config;
use csr_protocol::{EpisodeChunk, HighLevelDecision};
use csr_tasks::{Step, Task, TaskError};
use rand::Rng;
use rand::rngs::StdRng;
use rand_distr::{Distribution, Normal, StandardNormal};

use crate::policies::{FlatPolicy, Policies, TwoLevelPolicies};

/// How an episode is run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Mode {
    /// Training: exploration noise at both levels, the method's exploration rule with its
    /// probability (CSR: count-based subgoals with p; HESS: its candidates), RND intrinsic
    /// rewards, visit counting (the flat SAC: actions drawn from its Gaussian);
    /// uniformly random actions while the policies are untrained (bundle version 0, the
    /// learner's warm-up).
    Train,
    /// Evaluation: deterministic policies, no exploration, nothing recorded; the paper's
    /// protocol with `high_level_noise` 0. Above 0 the high level's subgoals get Gaussian noise
    /// of that fraction of `subgoal_range` (as `td3.high_exploration_noise` in training) and
    /// nothing else changes: a diagnostic of whether the deterministic high level is stuck
    /// where a noisy one is not (`csr eval --high-level-noise`).
    Eval {
        /// Standard deviation of the subgoal noise, as a fraction of `subgoal_range`.
        high_level_noise: f32,
    },
}

/// What an episode came to.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Outcome {
    /// Steps taken.
    pub steps: usize,
    /// Sum of external rewards.
    pub external_return: f32,
    /// Sum of intrinsic rewards.
    pub intrinsic_return: f32,
    /// Whether the goal was reached.
    pub success: bool,
}

/// The parts of an episode's identity that go into every chunk.
#[derive(Debug, Clone)]
pub struct EpisodeLabel {
    /// The actor running it.
    pub actor_id: String,
    /// The actor's instance ([`csr_protocol::Hello::instance`]) when it began.
    pub instance: u64,
    /// Per-actor episode counter.
    pub episode_id: u64,
    /// Seed of the environment reset.
    pub seed: u64,
}

/// The steps of the episode not yet handed out as a chunk.
struct ChunkBuffer {
    label: EpisodeLabel,
    policy_version: u64,
    goal: Vec<f32>,
    next_index: u32,
    first_step: u32,
    observations: Vec<f32>,
    actions: Vec<f32>,
    rewards: Vec<f32>,
    intrinsic_rewards: Vec<f32>,
    subgoals: Vec<f32>,
    high_level: Vec<HighLevelDecision>,
    success: bool,
}

impl ChunkBuffer {
    /// An empty buffer for the episode `label` towards `goal`, from its first state `obs`.
    fn new(label: EpisodeLabel, policy_version: u64, goal: &[f32], obs: &[f32]) -> Self {
        Self {
            policy_version,
            goal: goal.to_vec(),
            next_index: 0,
            first_step: 0,
            observations: obs.to_vec(),
            actions: Vec::new(),
            rewards: Vec::new(),
            intrinsic_rewards: Vec::new(),
            subgoals: Vec::new(),
            high_level: Vec::new(),
            success: false,
            label,
        }
    }

    /// Records one step: `action` taken under `subgoal` (empty for the flat agent) led to
    /// `step`; adds it to `outcome` too.
    fn record(
        &mut self,
        step: &Step,
        action: &[f32],
        intrinsic: f32,
        subgoal: &[f32],
        outcome: &mut Outcome,
    ) {
        outcome.steps += 1;
        outcome.external_return += step.reward;
        outcome.intrinsic_return += intrinsic;
        outcome.success |= step.info.success;
        self.observations.extend_from_slice(&step.obs);
        self.actions.extend_from_slice(action);
        self.rewards.push(step.reward);
        self.intrinsic_rewards.push(intrinsic);
        self.subgoals.extend_from_slice(subgoal);
        self.success = outcome.success;
    }

    /// Hands out the buffered steps as a chunk; `obs` (the last `s_{t+1}`) opens the next one.
    fn take(&mut self, obs: &[f32], last: bool, terminated: bool) -> EpisodeChunk {
        let steps = self.rewards.len() as u32;
        let chunk = EpisodeChunk {
            actor_id: self.label.actor_id.clone(),
            instance: self.label.instance,
            episode_id: self.label.episode_id,
            chunk_index: self.next_index,
            last,
            policy_version: self.policy_version,
            seed: self.label.seed,
            first_step: self.first_step,
            goal: self.goal.clone(),
            observations: std::mem::replace(&mut self.observations, obs.to_vec()),
            actions: std::mem::take(&mut self.actions),
            rewards: std::mem::take(&mut self.rewards),
            intrinsic_rewards: std::mem::take(&mut self.intrinsic_rewards),
            subgoals: std::mem::take(&mut self.subgoals),
            high_level: std::mem::take(&mut self.high_level),
            success: self.success,
            terminated: last && terminated,
            truncated: last && !terminated,
        };
        self.next_index += 1;
        self.first_step += steps;
        chunk
    }
}

/// Runs one episode of `task` towards `goal` and returns its outcome. Every `chunk_steps` steps
/// (and at the end) the steps so far are handed to `publish` as an [`EpisodeChunk`]: the actor
/// publishes training episodes, and `csr eval --trace` writes evaluation episodes out.
#[allow(clippy::too_many_arguments)]
pub fn run_episode(
    task: &mut Task,
    policies: &mut Policies,
    config: &Config,
    mode: Mode,
    label: EpisodeLabel,
    goal: &[f32],
    chunk_steps: usize,
    rng: &mut StdRng,
    publish: &mut dyn FnMut(EpisodeChunk),
) -> Result<Outcome, TaskError> {
    let episode = Episode {
        mode,
        goal,
        chunk_steps,
    };
    match policies {
        Policies::TwoLevel(policies) => {
            run_two_level(task, policies, config, episode, label, rng, publish)
        }
        Policies::Flat(policy) => run_flat(task, policy, episode, label, rng, publish),
    }
}

/// What [`run_episode`] was asked for, as both kinds of agent run it.
#[derive(Clone, Copy)]
struct Episode<'a> {
    mode: Mode,
    goal: &'a [f32],
    chunk_steps: usize,
}

/// One episode of the flat SAC: `a ~ pi(s, g)` (uniformly random while the policy is
/// untrained), `tanh(mu(s, g))` in evaluation.
fn run_flat(
    task: &mut Task,
    policy: &mut FlatPolicy,
    episode: Episode<'_>,
    label: EpisodeLabel,
    rng: &mut StdRng,
    publish: &mut dyn FnMut(EpisodeChunk),
) -> Result<Outcome, TaskError> {
    let train = episode.mode == Mode::Train;
    let random = train && policy.version() == 0;
    let action_dim = task.spec().action_dim;
    let mut obs = task.reset(label.seed);
    task.set_goal(episode.goal)?;
    let mut outcome = Outcome::default();
    let mut chunk = ChunkBuffer::new(label, policy.version(), episode.goal, &obs);
    loop {
        let action: Vec<f32> = if random {
            (0..action_dim)
                .map(|_| rng.random_range(-1.0..=1.0))
                .collect()
        } else if train {
            let eps: Vec<f32> = (0..action_dim)
                .map(|_| rng.sample(StandardNormal))
                .collect();
            policy.action(&obs, episode.goal, Some(&eps))
        } else {
            policy.action(&obs, episode.goal, None)
        };
        let step = task.step(&action)?;
        chunk.record(&step, &action, 0.0, &[], &mut outcome);
        obs = step.obs;
        let done = step.terminated || step.truncated;
        if done || chunk.rewards.len() >= episode.chunk_steps {
            publish(chunk.take(&obs, done, step.terminated));
        }
        if done {
            return Ok(outcome);
        }
    }
}

/// One episode of a two-level method (Algorithm 1, lines 4-15).
fn run_two_level(
    task: &mut Task,
    policies: &mut TwoLevelPolicies,
    config: &Config,
    episode: Episode<'_>,
    label: EpisodeLabel,
    rng: &mut StdRng,
    publish: &mut dyn FnMut(EpisodeChunk),
) -> Result<Outcome, TaskError> {
    let Episode {
        mode,
        goal,
        chunk_steps,
    } = episode;
    let interval = config.hierarchy.subgoal_interval;
    let range = config.hierarchy.subgoal_range;
    let exploration = &config.exploration;
    let train = mode == Mode::Train;
    let random = train && policies.version() == 0;
    let low_noise = Normal::new(0.0, config.td3.low_exploration_noise).expect("validated std");
    let high_noise_fraction = match mode {
        Mode::Train => config.td3.high_exploration_noise,
        Mode::Eval { high_level_noise } => high_level_noise,
    };
    let high_noise = Normal::new(0.0, high_noise_fraction * range).expect("validated std");

    let mut obs = task.reset(label.seed);
    task.set_goal(goal)?;
    let mut track = SubgoalTrack::default();
    let mut z = policies.encode_next(&mut track, &obs);
    let mut subgoal = vec![0.0; z.len()];
    let mut outcome = Outcome::default();
    let mut chunk = ChunkBuffer::new(label, policies.version(), goal, &obs);

    for t in 0.. {
        if t % interval == 0 {
            // Algorithm 1, line 7: the method's exploration rule with its probability (CSR:
            // eq. (13)'s count-based subgoal with p), else pi_h.
            let explores = train
                && policies
                    .exploration_probability()
                    .is_some_and(|p| rng.random::<f32>() < p);
            let explored = if random || !explores {
                None
            } else {
                policies.explore(&z, rng)
            };
            let by_count = explored.is_some();
            let mut candidate = Vec::new();
            subgoal = if random {
                (0..z.len())
                    .map(|_| rng.random_range(-range..=range))
                    .collect()
            } else if let Some(exploring) = explored {
                candidate = exploring.candidate;
                exploring.offset
            } else {
                let mut action = policies.high_action(&obs, goal);
                if high_noise_fraction > 0.0 {
                    action.iter_mut().for_each(|a| *a += high_noise.sample(rng));
                }
                action
            };
            subgoal.iter_mut().for_each(|a| *a = a.clamp(-range, range));
            chunk.high_level.push(HighLevelDecision {
                step: t as u32,
                action: subgoal.clone(),
                by_count,
                candidate,
            });
        }
        // Line 12: the low-level action, executed.
        let mut action = if random {
            (0..task.spec().action_dim)
                .map(|_| rng.random_range(-1.0..=1.0))
                .collect()
        } else {
            policies.low_action(&obs, &subgoal)
        };
        if train && !random {
            action
                .iter_mut()
                .for_each(|a| *a = (*a + low_noise.sample(rng)).clamp(-1.0, 1.0));
        }
        let step = task.step(&action)?;
        let z_next = policies.encode_next(&mut track, &step.obs);
        // Lines 12-13: count phi_c(s_{t+1}); its RND novelty joins the reward.
        let intrinsic = if train {
            policies.record_visit(&z_next);
            if exploration.rnd {
                policies.intrinsic_reward(&z_next)
            } else {
                0.0
            }
        } else {
            0.0
        };
        chunk.record(&step, &action, intrinsic, &subgoal, &mut outcome);

        // Line 10, for the next step: sg_{t+1} = sg_t + phi_c(s_t) - phi_c(s_{t+1}).
        subgoal_space::advance(&mut subgoal, &z, &z_next);
        obs = step.obs;
        z = z_next;
        let done = step.terminated || step.truncated;
        if done || chunk.rewards.len() >= chunk_steps {
            publish(chunk.take(&obs, done, step.terminated));
        }
        if done {
            break;
        }
    }
    Ok(outcome)
}
