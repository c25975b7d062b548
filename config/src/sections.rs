//! The sections of a config file. Defaults are the paper's Table II values (AntMaze-U column of
//! Table III), or, where the paper is silent, the values of the baselines' public code
//! (`../shared/reference/tasks.md`, last section).

use serde::{Deserialize, Serialize};

/// `[task]`: which environment, and its variations.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TaskConfig {
    /// Task name as `csr tasks` lists it, e.g. `antmaze-u`.
    pub name: String,
    /// Extra N(0, 2^2) observation dimensions appended every step (paper section V-E uses 2).
    pub distractors: usize,
}

impl Default for TaskConfig {
    fn default() -> Self {
        Self {
            name: "antmaze-u".to_string(),
            distractors: 0,
        }
    }
}

/// `[hierarchy]`: the two-level structure.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct HierarchyConfig {
    /// High-level action interval H (Table II: 20). Also the adjacency window of L_nce and the
    /// length of the start set of L_stb.
    pub subgoal_interval: usize,
    /// Bound of the high-level action: each relative subgoal coordinate lies in
    /// [-subgoal_range, subgoal_range] of the causal space (Table II's distance limit d_g = 10).
    pub subgoal_range: f32,
    /// HIRO-style off-policy correction of stored high-level actions (off in the paper): at
    /// sample time each subgoal is replaced by the candidate under which the current low-level
    /// policy most likely took the segment's actions.
    pub off_policy_correction: bool,
    /// Candidate subgoals tried by the off-policy correction: the stored one, the achieved
    /// displacement `phi_c(s_{t+H}) - phi_c(s_t)`, and the rest drawn around the latter.
    pub correction_candidates: usize,
    /// Hindsight goals for the high level (not in the paper; 0 is off): each high-level
    /// transition is stored this many more times with its goal replaced by the robot's xy at
    /// the end of a segment at or after it (HER's "future" strategy, whose paper uses 4), with
    /// reward 1 and a terminal flag when the segment came within the task's success radius of
    /// that goal. Maze tasks only.
    pub hindsight_goals: usize,
    /// A constant subtracted from the reward of every high-level transition, real and
    /// hindsight copies alike (not in the paper; 0 is off). With 1 the high level's reward is
    /// HER's `-1 per decision, 0 on success` form; with success terminal this is the same
    /// ranking of policies as the paper's 0/1 reward (Q' = (Q - 1) / (1 - gamma)), but a
    /// critic initialised near 0 starts optimistic about every unvisited subgoal instead of
    /// pessimistic.
    pub segment_cost: f32,
    /// Whether the low-level policy and critics see the robot's xy (true: the paper). False
    /// zeroes the first two numbers of every state in their input, as HRAC's (`no_xy`) and
    /// HIGL's controllers do, so that a gait learnt near the start holds anywhere: the
    /// subgoal, relative to phi_c(s), still tells where to go. Maze tasks only.
    pub low_level_sees_xy: bool,
}

impl Default for HierarchyConfig {
    fn default() -> Self {
        Self {
            subgoal_interval: 20,
            subgoal_range: 10.0,
            off_policy_correction: false,
            correction_candidates: 10,
            hindsight_goals: 0,
            segment_cost: 0.0,
            low_level_sees_xy: true,
        }
    }
}

/// `[td3]`: TD3 at both levels (Table II; appendix A.1; HRAC's values where the paper is silent).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Td3Config {
    /// Learning rate of both levels' actors (Table II: 1e-4).
    pub actor_lr: f64,
    /// Learning rate of both levels' critics (Table II: 1e-3).
    pub critic_lr: f64,
    /// Discount factor gamma of the high level (Table II: 0.99, both levels).
    pub discount: f32,
    /// Discount factor gamma of the low level (Table II: 0.99; HRAC's and HIGL's controllers use
    /// 0.95, a horizon of about one subgoal interval of 20 steps).
    pub low_discount: f32,
    /// Polyak averaging factor of the target networks.
    pub tau: f32,
    /// Minibatch size of one update.
    pub batch_size: usize,
    /// Width of the two hidden layers of actors and critics (appendix A.1: 300).
    pub hidden: usize,
    /// Std of the target policy smoothing noise, in units of the action half-range.
    pub policy_noise: f32,
    /// Clip of the target policy smoothing noise, in units of the action half-range.
    pub noise_clip: f32,
    /// The actor and the targets are updated once every `policy_delay` critic updates.
    pub policy_delay: usize,
    /// Std of the low-level exploration noise, in units of the action half-range.
    pub low_exploration_noise: f32,
    /// Std of the high-level exploration noise, in units of `hierarchy.subgoal_range`.
    pub high_exploration_noise: f32,
    /// Capacity of the low-level replay buffer (transitions).
    pub low_buffer_size: usize,
    /// Capacity of the high-level replay buffer (transitions).
    pub high_buffer_size: usize,
    /// Low-level gradient updates per received environment step: the learner's rate limiter
    /// holds the run to this ratio (actors wait when they run ahead of it). 0 disables the
    /// limiter (and the updates).
    pub low_updates_per_step: f32,
    /// High-level gradient updates per received environment step (HRAC: one per 10 steps),
    /// kept exact over the run: fractions carry over from one round to the next.
    pub high_updates_per_step: f32,
    /// Environment steps with uniformly random actions before the policies act.
    pub warmup_steps: u64,
    /// Coefficient of `E[u^2]` in the high-level actor loss, `u` its pre-tanh outputs (not in
    /// the paper; 0 is plain TD3). A high-level actor whose subgoals have reached the bound
    /// sits on tanh's flat tail and gets no gradient from the critic any more.
    pub high_pre_tanh_penalty: f32,
    /// The high level's critic loss on its TD errors: `mse` (TD3, the paper) or `huber`
    /// (smooth L1 with delta 1, as HIRO's, HRAC's and HIGL's code).
    pub high_critic_loss: CriticLoss,
    /// The units of the high level's `policy_noise` and `noise_clip`: `bound` (fractions of
    /// `hierarchy.subgoal_range`, as the low level's are of its action range) or `absolute`
    /// (subgoal-space units, as HIGL's and HRAC's code: 0.2 and 0.5 for a bound of 10).
    pub high_target_noise: TargetNoise,
}

/// A critic's regression loss on its TD errors `d = Q - y` (`td3.high_critic_loss`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum CriticLoss {
    /// `d^2` (TD3).
    Mse,
    /// `d^2 / 2` where `|d| <= 1`, `|d| - 1/2` beyond (smooth L1): a large error pulls with a
    /// bounded gradient.
    Huber,
}

/// The units of target-policy smoothing noise (`td3.high_target_noise`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TargetNoise {
    /// Fractions of the action bound (TD3's normalised actions).
    Bound,
    /// The action space's own units, whatever its bound.
    Absolute,
}

impl Default for Td3Config {
    fn default() -> Self {
        Self {
            actor_lr: 1e-4,
            critic_lr: 1e-3,
            discount: 0.99,
            low_discount: 0.99,
            tau: 0.005,
            batch_size: 128,
            hidden: 300,
            policy_noise: 0.2,
            noise_clip: 0.5,
            policy_delay: 2,
            low_exploration_noise: 0.1,
            high_exploration_noise: 0.1,
            low_buffer_size: 200_000,
            high_buffer_size: 200_000,
            low_updates_per_step: 1.0,
            high_updates_per_step: 0.1,
            warmup_steps: 5_000,
            high_pre_tanh_penalty: 0.0,
            high_critic_loss: CriticLoss::Mse,
            high_target_noise: TargetNoise::Bound,
        }
    }
}

/// `[representation]`: the causal subgoal representation (section IV-A, IV-B).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RepresentationConfig {
    /// What the subgoal space is: `learned` (phi_c, the paper) or `xy` (the robot's x and y,
    /// the first two observation numbers of the maze tasks, with everything else unchanged: the
    /// representation still trains, but subgoals, low-level rewards, counts and RND live in xy).
    /// `xy` is a debugging switch: if the low level cannot reach xy subgoals, the fault is not
    /// in the representation.
    pub subgoal_space: SubgoalSpace,
    /// Split the latent space into z_c and z_nc with the factorisation of eq. (3). `false` is the
    /// ablation with one undivided latent (no causal mask; the subgoal space is its first
    /// `causal_dim` dimensions).
    pub causal: bool,
    /// Dimension of the causal part z_c, the subgoal space (Table II: 2).
    pub causal_dim: usize,
    /// Dimension of the non-causal part z_nc (Table III: 10, or 8 for HalfCheetahHurdle and
    /// Reacher).
    pub non_causal_dim: usize,
    /// Width of the two hidden layers of phi_c, phi_nc and the decoder (appendix A.2, A.4: 128).
    pub hidden: usize,
    /// Learning rate of the encoders and decoder (Table II: 1e-4).
    pub encoder_lr: f64,
    /// Learning rate of the latent dynamics model (Table II: 2e-4).
    pub dynamics_lr: f64,
    /// Coefficient of L_dyn (Table II: 1).
    pub dyn_coef: f32,
    /// Where L_dyn's gradients go: `detached` (eq. 5 as printed: stop-gradients on every
    /// latent, so L_dyn trains the dynamics model only and `dyn_coef` cannot move phi_c) or
    /// `through-inputs` (the inputs z_t carry gradients into the encoders, the targets z_{t+1}
    /// stay detached).
    pub dyn_gradient: DynamicsGradient,
    /// Coefficient c of L_rec in eq. (6) (Table II: 2). 0 disables the term.
    pub rec_coef: f32,
    /// Coefficient alpha of L_nce in eq. (10) (Table III: 5 on AntMaze-U, 0.1 or 1 elsewhere).
    pub nce_coef: f32,
    /// Offset epsilon added to negative similarities in eq. (7) (Table II: 0.1).
    pub nce_offset: f32,
    /// Temperature tau of eq. (7) (not given in the paper).
    pub nce_temperature: f32,
    /// Positive (adjacent, |j - k| < H) samples per anchor in L_nce.
    pub nce_positives: usize,
    /// Negative (non-adjacent) samples per anchor in L_nce.
    pub nce_negatives: usize,
    /// Where the anchors' negatives come from: 0 draws each one from the whole store; `P` > 0
    /// draws `P` states per batch from the store and each anchor's `nce_negatives` from them
    /// (redrawing states adjacent to it), so `phi_c` encodes `P` negatives per update instead
    /// of `batch_size * nce_negatives`. Each negative is a uniform non-adjacent state either
    /// way; with a pool the anchors of a batch share them, and one anchor's repeat more often
    /// (drawn with replacement from `P` states). Between `nce_negatives` and
    /// `batch_size * nce_negatives`.
    pub nce_negative_pool: usize,
    /// Coefficient beta of L_stb in eq. (10) (Table II: 0.1). 0 disables the term.
    pub stb_coef: f32,
    /// Coefficient of LESSON's slowness objective (not CSR's: `method = "lesson"` only; 0
    /// disables it): consecutive states close in the subgoal space, states H steps apart at
    /// least `slowness_margin` apart (mean squared difference per dimension).
    pub slowness_coef: f32,
    /// The margin of the slowness objective's hinge (LESSON's code: 1), which fixes the
    /// latent scale at about sqrt(2 margin) units per H steps.
    pub slowness_margin: f32,
    /// Fraction of buffer states with the lowest L_nce that form the priority set (paper: 30%).
    pub priority_fraction: f32,
    /// How L_stb draws from the priority set and the start set: `union` (uniform over both
    /// sets together; the priority set is ranked from a sample, so start states dominate) or
    /// `paper-proportions` (each draw from the priority set with the probability that a
    /// priority set of `priority_fraction` of all stored states would give), or `priority`
    /// (the priority set alone, HESS).
    pub stability_sampling: StabilitySampling,
    /// Update the representation every f episodes (Table II: 100); ignored when
    /// `update_every_steps` is above 0.
    pub update_every_episodes: u64,
    /// 0 (the paper): rounds every `update_every_episodes` episodes. Above 0: a round after
    /// each episode that passes a multiple of this many env steps, so that every run gets
    /// the same representation training per env step, whether its episodes end early at the
    /// goal or run to their time limit.
    pub update_every_steps: u64,
    /// Gradient steps of L_repr in one representation update round.
    pub updates_per_round: usize,
    /// Minibatch size of one representation gradient step.
    pub batch_size: usize,
    /// Attention heads of the latent dynamics block (appendix A.3: 4).
    pub dynamics_heads: usize,
    /// Embedding width per attention head (appendix A.3: 32).
    pub dynamics_head_dim: usize,
    /// Hidden width of the per-token embedding MLP (appendix A.3: 32).
    pub token_hidden: usize,
}

impl Default for RepresentationConfig {
    fn default() -> Self {
        Self {
            subgoal_space: SubgoalSpace::Learned,
            causal: true,
            causal_dim: 2,
            non_causal_dim: 10,
            hidden: 128,
            encoder_lr: 1e-4,
            dynamics_lr: 2e-4,
            dyn_coef: 1.0,
            dyn_gradient: DynamicsGradient::Detached,
            rec_coef: 2.0,
            nce_coef: 5.0,
            nce_offset: 0.1,
            nce_temperature: 1.0,
            nce_positives: 4,
            nce_negatives: 32,
            nce_negative_pool: 0,
            stb_coef: 0.1,
            slowness_coef: 0.0,
            slowness_margin: 1.0,
            priority_fraction: 0.3,
            stability_sampling: StabilitySampling::Union,
            update_every_episodes: 100,
            update_every_steps: 0,
            updates_per_round: 100,
            batch_size: 128,
            dynamics_heads: 4,
            dynamics_head_dim: 32,
            token_hidden: 32,
        }
    }
}

impl RepresentationConfig {
    /// The values `nce_negative_pool` may take besides 0: a pool at least as large as one
    /// anchor's negatives and at most as large as all of a batch's.
    pub fn negative_pool_range(&self) -> std::ops::RangeInclusive<usize> {
        self.nce_negatives..=self.batch_size.saturating_mul(self.nce_negatives)
    }

    /// Whether `pool` is a valid `nce_negative_pool` for these sizes: 0 or within
    /// [`Self::negative_pool_range`].
    pub fn accepts_negative_pool(&self, pool: usize) -> bool {
        pool == 0 || self.negative_pool_range().contains(&pool)
    }
}

/// Where the gradients of L_dyn go (`representation.dyn_gradient`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum DynamicsGradient {
    /// Stop-gradients on every latent input and target (eq. 5 as printed).
    Detached,
    /// Gradients into the encoders through the predicted side; targets detached.
    ThroughInputs,
}

/// How L_stb draws its states (`representation.stability_sampling`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum StabilitySampling {
    /// Uniformly over the union of the ranked priority sample and the start set.
    Union,
    /// Each draw from the priority set with the share a full-size priority set would have.
    PaperProportions,
    /// Uniformly over the ranked priority sample alone, no start set (HESS).
    Priority,
}

/// Which method a config trains (`method`, top level): what the bundle names, what the actors
/// check, what `csr plot curves` tells apart.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    /// CSR (the paper): the causal representation's terms, RND and counts.
    #[default]
    Csr,
    /// LESSON (Li et al., ICLR 2021) in this system's two-level TD3 agent: a subgoal space
    /// learned with the slowness objective alone, no causal model, no stability term, no
    /// exploration bonus.
    Lesson,
    /// HRAC (Zhang et al., NeurIPS 2020): the fixed xy subgoal space and an adjacency network
    /// whose distances (trained on which grid cells the robot went between in fewer than k
    /// steps) penalise the high level for subgoals that are not k-step reachable
    /// ([`AdjacencyConfig`]). No RND, no counts. HRAC's code also runs HIRO's off-policy
    /// correction: `hierarchy.off_policy_correction`, on in the shipped file.
    Hrac,
    /// HESS (Li et al., ICLR 2022): LESSON's slowness space plus the stability term on states
    /// ranked by their slowness loss, with a coefficient that rises on a schedule, and active
    /// exploration: with a probability that falls as training success rises, the high level
    /// aims at the explored cell of least novelty plus potential ([`HessConfig`]). No RND, no
    /// eq. (13) counts.
    Hess,
    /// HLPS (Wang et al., ICML 2024): LESSON's slowness space read through a Gaussian process
    /// whose Matérn-3/2 kernel works on distances between raw states: a state's subgoal
    /// coordinate is the GP's posterior mean at it given `phi` of itself and the states just
    /// before it in its episode ([`HlpsConfig`]). No stability term, no RND, no counts.
    Hlps,
    /// Flat, goal-conditioned SAC (Haarnoja et al., 2018): the non-hierarchical baseline, one
    /// policy from `(s, g)` to actions trained on the task's reward, exploring by its entropy
    /// alone ([`SacConfig`]). No subgoal, no representation, no RND, no counts.
    Sac,
}

impl Method {
    /// The method's name, as configs, bundles and plots write it.
    pub fn name(self) -> &'static str {
        match self {
            Method::Csr => "csr",
            Method::Lesson => "lesson",
            Method::Hrac => "hrac",
            Method::Hess => "hess",
            Method::Hlps => "hlps",
            Method::Sac => "sac",
        }
    }

    /// Whether the agent has two levels with subgoals between them (all but SAC).
    pub fn is_hierarchical(self) -> bool {
        self != Method::Sac
    }

    /// Whether the subgoal space is learned by the representation's update rounds (CSR,
    /// LESSON, HESS, HLPS); HRAC's is the fixed xy and the flat SAC has none: their learners run no
    /// representation round.
    pub fn learns_subgoal_space(self) -> bool {
        match self {
            Method::Csr | Method::Lesson | Method::Hess | Method::Hlps => true,
            Method::Hrac | Method::Sac => false,
        }
    }
}

/// `[adjacency]`: HRAC's adjacency network (`method = "hrac"` only; the section is ignored
/// otherwise). Defaults are HRAC's code (`main.py` of trzhang0116/HRAC) where it has the value.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AdjacencyConfig {
    /// Side of the grid cells of the subgoal space that the adjacency graph's nodes are (HRAC
    /// rounds xy to integers: 1).
    pub cell_size: f32,
    /// HRAC's k: two cells are adjacent when an episode went from one to the other in fewer
    /// than k steps (HRAC: `manager_propose_freq`, its subgoal interval c; 0 means H, the
    /// subgoal interval of `[hierarchy]`).
    pub k: usize,
    /// Margin below which adjacent cells' embeddings are pulled (HRAC: `r_margin_pos`, 1.0).
    pub margin_pos: f32,
    /// Margin above which non-adjacent cells' embeddings are pushed (HRAC: `r_margin_neg`,
    /// 1.2). The high level's penalty starts at the middle of the two (1.1, as HRAC's).
    pub margin_neg: f32,
    /// Weight of the adjacency penalty in the high-level actor's loss (HRAC:
    /// `goal_loss_coeff`, 20).
    pub loss_coef: f32,
    /// Width of the adjacency network's two hidden layers (HRAC: `r_hidden_dim`, 128).
    pub hidden: usize,
    /// Size of its embedding (HRAC: `r_embedding_dim`, 32).
    pub embedding_dim: usize,
    /// Its Adam learning rate (HRAC: `lr_r`, 2e-4).
    pub lr: f64,
    /// Pairs of cells per gradient step (HRAC: `r_batch_size`, 64).
    pub batch_size: usize,
    /// Train the adjacency network every this many episodes (HRAC: whenever its trajectory
    /// buffer holds 50,000 states, i.e. every 100 AntMaze episodes).
    pub update_every_episodes: u64,
    /// Gradient steps per round (HRAC: 25 epochs over every pair of explored cells; here
    /// pairs are drawn uniformly with replacement, so the cost of a round does not grow with
    /// the square of the explored area).
    pub updates_per_round: usize,
}

impl AdjacencyConfig {
    /// k in steps: `k`, or `subgoal_interval` where `k` is 0.
    pub fn k_steps(&self, subgoal_interval: usize) -> usize {
        if self.k == 0 {
            subgoal_interval
        } else {
            self.k
        }
    }
}

impl Default for AdjacencyConfig {
    fn default() -> Self {
        Self {
            cell_size: 1.0,
            k: 0,
            margin_pos: 1.0,
            margin_neg: 1.2,
            loss_coef: 20.0,
            hidden: 128,
            embedding_dim: 32,
            lr: 2e-4,
            batch_size: 64,
            update_every_episodes: 100,
            updates_per_round: 1_000,
        }
    }
}

/// `[hess]`: HESS's active exploration and stability schedule (`method = "hess"` only; the
/// section is ignored otherwise). Values from HESS's code (`algos/hier_sac.py` of
/// SiyuanLee/HESS); its latent lengths (grid 3.0, candidate radius 20, push 5) are scaled by
/// this task's subgoal bound over HESS's radius (10 / 20), and its schedules in episodes by
/// this config's representation interval over HESS's (20 / 100), so they fall after the same
/// number of representation rounds. The novelty grid is `exploration.count_cell_size`'s.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct HessConfig {
    /// Candidates farther than this from `phi(s)` are not considered (HESS: 20).
    pub candidate_distance: f32,
    /// Once potential counts, the chosen candidate is pushed this far further from `phi(s)`
    /// (HESS: `delta_r`, 5).
    pub push: f32,
    /// Weight of a cell's potential (its running sum of missed distances) in the score
    /// (HESS: `success_coeff`, 10).
    pub potential_coef: f32,
    /// Potential and the push count after this many episodes (HESS:
    /// `start_count_success`, 400); misses are recorded from the first exploring decision on.
    pub potential_after_episodes: u64,
    /// Discount of the future count that novelty is (HESS: gamma, 0.99).
    pub novelty_discount: f32,
    /// Novelty is recomputed from the episode store every this many episodes (HESS: 10).
    pub novelty_every_episodes: u64,
    /// `representation.stb_coef` becomes this after `late_stability_after_episodes` (HESS:
    /// 0.001 before, 0.1 after).
    pub late_stb_coef: f32,
    /// When the stability coefficient rises (HESS: 500 episodes).
    pub late_stability_after_episodes: u64,
    /// Training episodes whose success sets the exploration probability
    /// `p = 1 / (1 + exp(2x - 1))` (HESS: its evaluation interval, 50).
    pub success_window_episodes: usize,
}

impl Default for HessConfig {
    fn default() -> Self {
        Self {
            candidate_distance: 20.0,
            push: 5.0,
            potential_coef: 10.0,
            potential_after_episodes: 400,
            novelty_discount: 0.99,
            novelty_every_episodes: 10,
            late_stb_coef: 0.1,
            late_stability_after_episodes: 500,
            success_window_episodes: 50,
        }
    }
}

/// `[hlps]`: HLPS's Gaussian-process layer over the slowness space (`method = "hlps"` only;
/// the section is ignored otherwise). Defaults are HLPS's code (vi2enne/HLPS,
/// `arguments/arguments_hlps.py`) where it has the value; the kernel's three parameters are
/// logarithms, as there, each clamped to its range after every step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct HlpsConfig {
    /// States one subgoal coordinate reads: the state itself and the `window - 1` before it in
    /// its episode, the first state repeated before the start (HLPS: `time_window`, 3).
    pub window: usize,
    /// A GP round every this many episodes (HLPS: every 100th episode trains the GP instead
    /// of `phi`).
    pub gp_every_episodes: u64,
    /// Gradient steps on the kernel's parameters per GP round (HLPS: one per env step of
    /// that episode, 500 on its mazes).
    pub gp_updates_per_round: usize,
    /// Slowness triplets per GP step; the GP runs over all four states of each (HLPS: 100).
    pub gp_batch_size: usize,
    /// Adam's learning rate on the kernel's parameters (HLPS: `gplr`, 1e-5).
    pub gp_lr: f64,
    /// Initial log of the signal variance gamma^2 (HLPS: 1.0).
    pub log_signal: f32,
    /// Initial log of the length scale l, in raw-state distance (HLPS: 0.001).
    pub log_length: f32,
    /// Initial log of the noise variance sigma^2 (HLPS: -3.0).
    pub log_noise: f32,
    /// Clamp of `log_signal` after every step (HLPS: [-1, 1]).
    pub log_signal_range: [f32; 2],
    /// Clamp of `log_length` after every step (HLPS: [-1, 1]).
    pub log_length_range: [f32; 2],
    /// Clamp of `log_noise` after every step (HLPS: [-3, -1]).
    pub log_noise_range: [f32; 2],
}

impl Default for HlpsConfig {
    fn default() -> Self {
        Self {
            window: 3,
            gp_every_episodes: 100,
            gp_updates_per_round: 500,
            gp_batch_size: 100,
            gp_lr: 1e-5,
            log_signal: 1.0,
            log_length: 0.001,
            log_noise: -3.0,
            log_signal_range: [-1.0, 1.0],
            log_length_range: [-1.0, 1.0],
            log_noise_range: [-3.0, -1.0],
        }
    }
}

/// `[sac]`: the flat SAC agent (`method = "sac"` only; the section is ignored otherwise).
/// Defaults are the SAC paper's (Haarnoja et al., 2018, "Soft Actor-Critic Algorithms and
/// Applications", Table 1) where it gives the value.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SacConfig {
    /// Width of the two hidden layers of the actor and of each critic (256).
    pub hidden: usize,
    /// Learning rate of the actor (3e-4).
    pub actor_lr: f64,
    /// Learning rate of the critics (3e-4).
    pub critic_lr: f64,
    /// Learning rate of the entropy temperature's logarithm (3e-4).
    pub alpha_lr: f64,
    /// Discount factor gamma (0.99).
    pub discount: f32,
    /// Polyak coefficient of the target critics, every update (0.005).
    pub tau: f32,
    /// Transitions per gradient update (256).
    pub batch_size: usize,
    /// Replay capacity in transitions (1e6).
    pub buffer_size: usize,
    /// Gradient updates per env step (1).
    pub updates_per_step: f32,
    /// Env steps of uniformly random actions before the first update (10,000, as the SAC
    /// authors' code starts).
    pub warmup_steps: u64,
    /// The entropy temperature alpha at the start (1.0: cleanrl's `log_alpha = 0`).
    pub initial_alpha: f32,
    /// Whether alpha is tuned towards the target entropy (SAC v2), else held at
    /// `initial_alpha`.
    pub autotune: bool,
    /// The target entropy per action dimension (-1: the paper's `-dim(A)`).
    pub target_entropy_per_dim: f32,
}

impl Default for SacConfig {
    fn default() -> Self {
        Self {
            hidden: 256,
            actor_lr: 3e-4,
            critic_lr: 3e-4,
            alpha_lr: 3e-4,
            discount: 0.99,
            tau: 0.005,
            batch_size: 256,
            buffer_size: 1_000_000,
            updates_per_step: 1.0,
            warmup_steps: 10_000,
            initial_alpha: 1.0,
            autotune: true,
            target_entropy_per_dim: -1.0,
        }
    }
}

/// What the subgoal space is (`representation.subgoal_space`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SubgoalSpace {
    /// `phi_c(s)`, the learned causal representation (section IV-A).
    Learned,
    /// The robot's x and y: the first two numbers of every maze task's observation.
    Xy,
}

/// Which intrinsic reward the high level learns from (`exploration.intrinsic_reward`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum IntrinsicReward {
    /// The actor's r_int at collection time, summed into the stored high-level reward.
    Frozen,
    /// r_int of each sampled segment's states under the learner's current RND and subgoal space.
    Recomputed,
}

/// How a count-based subgoal beyond the subgoal bound is brought within it
/// (`exploration.count_bound`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum CountBound {
    /// Clip each coordinate to `[-subgoal_range, subgoal_range]`, like every subgoal.
    Clip,
    /// Scale the offset by `subgoal_range / max |offset_i|` when that is below 1: the same
    /// direction, on the box.
    Scale,
}

/// Which cells an eq. (13) proposal may pick (`exploration.count_candidates`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum CountCandidates {
    /// Every cell whose centre lies within d_g of phi_c(s_t) (eq. 13 as written). In a 2-d
    /// latent most of them are space no state maps to, so the least-visited one is close to
    /// a random direction.
    All,
    /// Only cells that are visited or next to a visited one (a frontier: the cell itself or
    /// one of its 3^dim - 1 neighbours has a count above 0); all of them where none is.
    Frontier,
}

/// How the count grid follows a representation update (phi_c moves the cells under the counts).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum CountStaleness {
    /// Rebuild the counts by re-embedding stored states with the new phi_c.
    ReEmbed,
    /// Keep the counts and multiply them by `count_decay` after each representation update.
    Decay,
}

/// `[exploration]`: hybrid exploration in the subgoal space (section IV-C).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ExplorationConfig {
    /// Add the RND intrinsic reward of eq. (11) to the external reward.
    pub rnd: bool,
    /// Learning rate of the RND predictor (Table II: 2e-4).
    pub rnd_lr: f64,
    /// Update the RND predictor every f_R episodes (Table II: 50).
    pub rnd_update_every_episodes: u64,
    /// Gradient steps of L_rnd (eq. 12) in one RND update round.
    pub rnd_updates_per_round: usize,
    /// Threshold r_max of the intrinsic reward (Table II: 0.8).
    pub intrinsic_reward_max: f32,
    /// Weight of r_int in the high-level reward `R = sum r + w * sum r_int` (the paper: 1).
    pub intrinsic_reward_scale: f32,
    /// Which r_int the high level learns from: `frozen` (the actor's value when the step was
    /// collected, kept in the replay for the whole run) or `recomputed` (each sampled segment's
    /// states scored by the learner's current predictor and subgoal space, so novelty that has
    /// worn off stops paying; the high-level replay then keeps every segment's states).
    pub intrinsic_reward: IntrinsicReward,
    /// Width of the two hidden layers of the RND networks (appendix A.5: 128).
    pub rnd_hidden: usize,
    /// Output dimension of the RND predictor and target.
    pub rnd_output_dim: usize,
    /// Select subgoals by visit counts (eq. 13) with probability `count_probability`.
    pub count: bool,
    /// Edge of a cell of the visit-count grid in the causal space (Table II: 1).
    pub count_cell_size: f32,
    /// Distance limit d_g of eq. (13) (Table II: 10).
    pub count_distance: f32,
    /// Scaling factor delta of eq. (13) (Table II: 3).
    pub count_extension: f32,
    /// Probability p of count-based subgoal selection (Table II: 0.3).
    pub count_probability: f32,
    /// How an eq. (13) proposal beyond `hierarchy.subgoal_range` is brought within it: `clip`
    /// each coordinate (bends its direction towards the box's corners), or `scale` the whole
    /// offset down to the box along its direction.
    pub count_bound: CountBound,
    /// Which cells within d_g an eq. (13) proposal picks from: `all` (the paper) or
    /// `frontier` (visited cells and their neighbours).
    pub count_candidates: CountCandidates,
    /// What happens to the counts when phi_c is updated.
    pub count_staleness: CountStaleness,
    /// Multiplier of every count after a representation update, for `count_staleness = "decay"`.
    pub count_decay: f32,
}

impl Default for ExplorationConfig {
    fn default() -> Self {
        Self {
            rnd: true,
            rnd_lr: 2e-4,
            rnd_update_every_episodes: 50,
            rnd_updates_per_round: 50,
            intrinsic_reward_max: 0.8,
            intrinsic_reward_scale: 1.0,
            intrinsic_reward: IntrinsicReward::Frozen,
            rnd_hidden: 128,
            rnd_output_dim: 16,
            count: true,
            count_cell_size: 1.0,
            count_distance: 10.0,
            count_extension: 3.0,
            count_probability: 0.3,
            count_bound: CountBound::Clip,
            count_candidates: CountCandidates::All,
            count_staleness: CountStaleness::ReEmbed,
            count_decay: 0.5,
        }
    }
}

/// `[learner]`: the learner process and the run as a whole.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LearnerConfig {
    /// Seed of the run; actor k seeds its episodes from `seed` and k.
    pub seed: u64,
    /// Stop after this many environment steps (all actors together); 0 means no limit.
    pub total_env_steps: u64,
    /// Rate limiter margin: how many environment steps actors may run ahead of the ratio before
    /// they are throttled (each may then finish the episode it started). It bounds the data in
    /// flight and so the policy lag: two episodes keeps two actors busy while the learner trains
    /// without letting them run far ahead of Algorithm 1's one-episode-then-update schedule.
    pub rate_margin_steps: u64,
    /// Evaluate every this many environment steps (paper: 50,000).
    pub eval_every_steps: u64,
    /// Episodes per evaluation (paper: 10), deterministic policy, fixed evaluation goal.
    pub eval_episodes: usize,
    /// How long an evaluation waits for the actors it asked before it is recorded with the
    /// episodes that came (or dropped, if none did). An actor that let it time out is not
    /// asked again until it answers or restarts, so a silent actor holds one evaluation only.
    pub eval_timeout_seconds: f64,
    /// Write a checkpoint every this many environment steps (and always on a clean stop).
    pub checkpoint_every_steps: u64,
    /// Also write one when this many minutes have passed since the last (0: by steps only), so
    /// that a slow run loses at most this much to a crash.
    pub checkpoint_every_minutes: f64,
    /// Keep the config and networks of every periodic checkpoint (a few MB each, no training
    /// state) in `snapshots/<env steps>/`, for evaluating and plotting the run's course.
    pub keep_network_snapshots: bool,
    /// Episodes kept in the store the representation samples from (L_nce, L_stb need episodes).
    pub episode_store_episodes: usize,
    /// Update rounds with a NaN or infinite loss the learner rolls back (to the last learned
    /// state that trained well, `agent/src/rollback.rs`) before it stops the run; the
    /// count starts again once a good state is renewed.
    pub max_non_finite_rounds: u32,
    /// Threads an update round runs on: 2 (the default) trains the high level, the
    /// representation and RND on a second thread beside the low-level TD3, whose batches a
    /// third samples ahead; 1 runs the same work in order on the calling thread, for debugging
    /// and profiling. Both give the same updates and the same weights.
    pub update_threads: usize,
}

impl Default for LearnerConfig {
    fn default() -> Self {
        Self {
            seed: 0,
            total_env_steps: 0,
            rate_margin_steps: 1_000,
            eval_every_steps: 50_000,
            eval_episodes: 10,
            eval_timeout_seconds: 300.0,
            checkpoint_every_steps: 100_000,
            checkpoint_every_minutes: 30.0,
            keep_network_snapshots: true,
            episode_store_episodes: 2_000,
            max_non_finite_rounds: 3,
            update_threads: 2,
        }
    }
}
