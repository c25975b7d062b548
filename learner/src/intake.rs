//! What the learner accepts of an episode chunk beyond the wire format's own checks
//! ([`csr_protocol::WireMessage::validate`]: lengths, finiteness, ids, the sender's key).
//!
//! Everything an actor sends is untrusted. A chunk is refused, counted in
//! `transport/rejected_messages` and logged, never ingested, when:
//!
//! - its actor has not been admitted (no hello yet, or it left):
//!   [`RejectReason::Unannounced`];
//! - it does not come after the last chunk taken from its actor instance in
//!   `(episode_id, chunk_index)` order, e.g. the same episode published twice:
//!   [`RejectReason::Duplicate`]; a new instance (a restarted actor, which says hello again)
//!   starts a new order;
//! - it holds a value no task can produce ([`Limits`]): [`RejectReason::Implausible`]. Finite
//!   but extreme numbers (`3e38`) pass the finiteness check and would turn every loss into NaN
//!   within seconds.

use csr_config::Config;
use csr_protocol::{EpisodeChunk, RejectReason};
use csr_tasks::TaskSpec;

/// Slack on the subgoal bound for the rounding of the actor's `tanh * range`.
const BOUND_SLACK: f32 = 1e-3;

/// The values a chunk of this run may hold.
#[derive(Debug, Clone, PartialEq)]
pub struct Limits {
    /// `|s_i|` and `|g_i|` at most this ([`TaskSpec::observation_bound`]).
    pub observation_bound: f32,
    /// Each step's external reward within this range ([`TaskSpec::reward_range`]).
    pub reward_range: (f32, f32),
    /// Each step's RND bonus within `[0, intrinsic_max]` (`exploration.intrinsic_reward_max`).
    pub intrinsic_max: f32,
    /// `|a_i|` of every high-level decision at most this (`hierarchy.subgoal_range`).
    pub subgoal_bound: f32,
    /// `|a_i|` of every low-level (or flat) action at most this: the task's `[-1, 1]` and its
    /// [`csr_tasks::ACTION_TOLERANCE`].
    pub action_bound: f32,
    /// The steps of an episode ([`TaskSpec::max_episode_steps`]): no chunk reaches past them.
    pub max_episode_steps: usize,
}

impl Limits {
    /// The limits of a run of `config` on the task `spec` describes.
    pub fn new(config: &Config, spec: &TaskSpec) -> Self {
        Self {
            observation_bound: spec.observation_bound as f32,
            reward_range: (spec.reward_range.0 as f32, spec.reward_range.1 as f32),
            intrinsic_max: config.exploration.intrinsic_reward_max,
            subgoal_bound: config.hierarchy.subgoal_range,
            action_bound: 1.0 + csr_tasks::ACTION_TOLERANCE,
            max_episode_steps: spec.max_episode_steps,
        }
    }

    /// `Err` names the first field of `chunk` with an impossible value.
    pub fn check(&self, chunk: &EpisodeChunk) -> Result<(), String> {
        let beyond =
            |field: &str, values: &[f32], bound: f32| match values.iter().find(|v| v.abs() > bound)
            {
                Some(v) => Err(format!("{field} holds {v:?}, beyond the bound {bound}")),
                None => Ok(()),
            };
        let outside = |field: &str, values: &[f32], (lo, hi): (f32, f32)| match values
            .iter()
            .find(|v| !(lo..=hi).contains(*v))
        {
            Some(v) => Err(format!("{field} holds {v:?}, outside [{lo}, {hi}]")),
            None => Ok(()),
        };
        let end = chunk.first_step as usize + chunk.steps();
        if end > self.max_episode_steps {
            return Err(format!(
                "steps {}..{end} reach past the task's {} steps of an episode",
                chunk.first_step, self.max_episode_steps
            ));
        }
        beyond("observations", &chunk.observations, self.observation_bound)?;
        beyond("actions", &chunk.actions, self.action_bound)?;
        // The running subgoal z_s + sg - z_t between decisions: the bound on sg plus two points
        // of phi, for which the observation bound is a generous ceiling (as for candidates).
        let running = self.subgoal_bound + 2.0 * self.observation_bound;
        beyond("subgoals", &chunk.subgoals, running)?;
        beyond("goal", &chunk.goal, self.observation_bound)?;
        outside("rewards", &chunk.rewards, self.reward_range)?;
        outside(
            "intrinsic_rewards",
            &chunk.intrinsic_rewards,
            (0.0, self.intrinsic_max),
        )?;
        let bound = self.subgoal_bound * (1.0 + BOUND_SLACK);
        for decision in &chunk.high_level {
            beyond("high_level action", &decision.action, bound)?;
            // A point of the subgoal space (HESS: one of the learner's candidates), which only
            // an exploring decision has; the observation bound is a generous ceiling for phi.
            if !decision.by_count && !decision.candidate.is_empty() {
                return Err("a high_level candidate on a decision of pi_h".to_string());
            }
            beyond(
                "high_level candidate",
                &decision.candidate,
                self.observation_bound,
            )?;
        }
        Ok(())
    }
}

/// The position of the last chunk taken from one actor instance.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ChunkOrder {
    last: Option<(u64, u32)>,
}

impl ChunkOrder {
    /// Takes `chunk`'s position if it comes after the last one taken; `false` (and no change)
    /// for a repeat or an older chunk.
    pub fn advance(&mut self, chunk: &EpisodeChunk) -> bool {
        let position = (chunk.episode_id, chunk.chunk_index);
        if self.last.is_some_and(|last| position <= last) {
            return false;
        }
        self.last = Some(position);
        true
    }
}

/// Why the intake refused a chunk: the counter it goes to and the log line.
#[derive(Debug, Clone, PartialEq)]
pub struct Refusal {
    /// The counter in `transport/rejected_messages`.
    pub reason: RejectReason,
    /// What was wrong, for the log.
    pub detail: String,
}

#[cfg(test)]
mod tests {
    use super::*;
    use csr_protocol::HighLevelDecision;

    fn limits() -> Limits {
        Limits {
            observation_bound: 100.0,
            reward_range: (0.0, 1.0),
            intrinsic_max: 0.8,
            subgoal_bound: 10.0,
            action_bound: 1.0,
            max_episode_steps: 500,
        }
    }

    fn chunk() -> EpisodeChunk {
        EpisodeChunk {
            actor_id: "a".into(),
            instance: 1,
            episode_id: 0,
            chunk_index: 0,
            last: false,
            policy_version: 0,
            seed: 0,
            first_step: 0,
            goal: vec![0.0, 8.0],
            observations: vec![1.0, -99.0, 3.0, 4.0],
            actions: vec![0.5],
            rewards: vec![1.0],
            intrinsic_rewards: vec![0.8],
            subgoals: vec![30.0, 0.0],
            high_level: vec![HighLevelDecision {
                step: 0,
                action: vec![10.0, -10.0],
                by_count: false,
                candidate: Vec::new(),
            }],
            success: true,
            terminated: false,
            truncated: false,
        }
    }

    #[test]
    fn values_at_the_limits_pass_and_beyond_them_are_named() {
        // Every value of `chunk()` sits on or inside a limit; the running subgoal (30) moves
        // with phi_c between decisions, so only its sum with two points of phi is bounded.
        limits().check(&chunk()).unwrap();
        let mut last_step = chunk();
        last_step.first_step = 499;
        limits().check(&last_step).unwrap();
        type Edit = fn(&mut EpisodeChunk);
        let cases: [(Edit, &str); 12] = [
            (|c| c.actions[0] = 3e38, "actions holds 3e38"),
            (|c| c.actions[0] = -1.01, "actions holds -1.01"),
            (
                |c| c.subgoals[1] = -3e38,
                "subgoals holds -3e38, beyond the bound 210",
            ),
            (
                |c| c.first_step = 500,
                "steps 500..501 reach past the task's 500 steps",
            ),
            (|c| c.observations[2] = 3e38, "observations holds 3e38"),
            (|c| c.goal[1] = -101.0, "goal holds -101.0"),
            (|c| c.rewards[0] = 1.5, "rewards holds 1.5, outside [0, 1]"),
            (|c| c.rewards[0] = -0.1, "rewards holds -0.1"),
            (
                |c| c.intrinsic_rewards[0] = 0.9,
                "intrinsic_rewards holds 0.9",
            ),
            (
                |c| c.high_level[0].action[1] = -10.5,
                "high_level action holds -10.5",
            ),
            (
                |c| {
                    c.high_level[0].by_count = true;
                    c.high_level[0].candidate = vec![0.0, 101.0];
                },
                "high_level candidate holds 101.0",
            ),
            (
                |c| c.high_level[0].candidate = vec![0.0, 1.0],
                "a high_level candidate on a decision of pi_h",
            ),
        ];
        for (edit, expected) in cases {
            let mut bad = chunk();
            edit(&mut bad);
            let err = limits().check(&bad).unwrap_err();
            assert!(err.starts_with(expected), "{err} (expected {expected})");
        }
    }

    #[test]
    fn chunk_order_refuses_repeats_and_older_chunks() {
        let at = |episode_id, chunk_index| EpisodeChunk {
            episode_id,
            chunk_index,
            ..chunk()
        };
        let mut order = ChunkOrder::default();
        assert!(order.advance(&at(0, 0)));
        assert!(order.advance(&at(0, 1)));
        assert!(!order.advance(&at(0, 1)), "a repeat");
        assert!(!order.advance(&at(0, 0)), "an older chunk");
        assert!(order.advance(&at(1, 0)), "the next episode");
        assert!(!order.advance(&at(0, 5)), "an older episode");
        assert!(
            order.advance(&at(3, 0)),
            "a gap is the assembler's business"
        );
    }
}
