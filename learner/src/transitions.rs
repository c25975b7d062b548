//! Turns a whole [`Episode`] into the transitions of the two replay buffers (Algorithm 1,
//! lines 8 and 14).
//!
//! - Low level: `(s_t, a_t, s_{t+1})` with `extra = sg_t`, all raw. The reward
//!   `-||phi_c(s_t) + sg_t - phi_c(s_{t+1})||` and the next subgoal
//!   `sg_{t+1} = sg_t + phi_c(s_t) - phi_c(s_{t+1})` depend on the representation, which keeps
//!   changing, so both are computed with the current `phi_c` when a batch is sampled
//!   ([`crate::hierarchy`]). Low-level transitions are never terminal.
//! - High level: one transition per decision: `([s_t | g], subgoal, R, [s_{t+k} | g], done)`
//!   where the segment runs to the next decision (k = H, or fewer at the episode's end),
//!   `R = sum of the segment's external plus intrinsic rewards` (section III-A; Eq. 11 adds
//!   `r_int` to the external reward), and `done` marks the segment that reached the goal.
//!   With the off-policy correction on, `extra` holds the segment's low-level states and
//!   actions ([`Segment`]).

use crate::assembly::Episode;
use crate::off_policy_correction::Segment;
use crate::replay::{ReplayBuffer, Transition};

/// Pushes every low-level step of `episode` into `low` (spec: obs `obs_dim`, action
/// `action_dim`, extra `subgoal_dim`).
pub fn push_low_level(episode: &Episode, low: &mut ReplayBuffer) {
    let spec = *low.spec();
    let (obs_dim, action_dim, subgoal_dim) = (spec.obs_dim, spec.action_dim, spec.extra_dim);
    for t in 0..episode.steps() {
        low.push(&Transition {
            obs: &episode.observations[t * obs_dim..(t + 1) * obs_dim],
            action: &episode.actions[t * action_dim..(t + 1) * action_dim],
            reward: 0.0, // relabelled at sample time
            next_obs: &episode.observations[(t + 1) * obs_dim..(t + 2) * obs_dim],
            done: false,
            extra: &episode.subgoals[t * subgoal_dim..(t + 1) * subgoal_dim],
        });
    }
}

/// Pushes one transition per high-level decision of `episode` into `high` (spec: obs
/// `obs_dim + goal_dim`, action `subgoal_dim`, extra `segment.width()` or none). Returns the
/// number pushed. A segment longer than H (decisions further apart than the actor's interval)
/// keeps its first H steps in `extra`.
pub fn push_high_level(
    episode: &Episode,
    obs_dim: usize,
    segment: Option<&Segment>,
    high: &mut ReplayBuffer,
) -> usize {
    let steps = episode.steps();
    let action_dim = episode.actions.len() / steps.max(1);
    let mut extra = Vec::new();
    let goal = &episode.goal;
    let state_goal = |t: usize| {
        let mut row = episode.observations[t * obs_dim..(t + 1) * obs_dim].to_vec();
        row.extend_from_slice(goal);
        row
    };
    let decisions = &episode.high_level;
    for (k, decision) in decisions.iter().enumerate() {
        let start = decision.step as usize;
        let end = decisions
            .get(k + 1)
            .map_or(steps, |next| next.step as usize);
        let reward: f32 = (start..end)
            .map(|t| episode.rewards[t] + episode.intrinsic_rewards[t])
            .sum();
        let reached = (start..end).any(|t| episode.rewards[t] > 0.0);
        if let Some(segment) = segment {
            let last = end.min(start + segment.interval);
            segment.pack(
                &episode.observations[start * obs_dim..last * obs_dim],
                &episode.actions[start * action_dim..last * action_dim],
                &mut extra,
            );
        }
        high.push(&Transition {
            obs: &state_goal(start),
            action: &decision.action,
            reward,
            next_obs: &state_goal(end),
            done: reached && episode.terminated,
            extra: &extra,
        });
    }
    decisions.len()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::replay::ReplaySpec;
    use csr_protocol::HighLevelDecision;

    /// A 5-step episode with obs_dim 1 (s_t = t), action_dim 1, subgoal_dim 2, H = 2,
    /// reaching the goal on its last step.
    fn episode() -> Episode {
        let decision = |step: u32| HighLevelDecision {
            step,
            action: vec![step as f32, 0.0],
            by_count: false,
        };
        Episode {
            actor_id: "a".into(),
            episode_id: 0,
            chunk_index: 0,
            last: true,
            policy_version: 0,
            seed: 0,
            first_step: 0,
            goal: vec![7.0, 8.0],
            observations: (0..=5).map(|t| t as f32).collect(),
            actions: vec![0.1, 0.2, 0.3, 0.4, 0.5],
            rewards: vec![0.0, 0.0, 0.0, 0.0, 1.0],
            intrinsic_rewards: vec![0.5; 5],
            subgoals: (0..10).map(|i| i as f32).collect(),
            high_level: vec![decision(0), decision(2), decision(4)],
            success: true,
            terminated: true,
            truncated: false,
        }
    }

    #[test]
    fn low_level_transitions_keep_raw_states_and_subgoals() {
        let mut low = ReplayBuffer::new(ReplaySpec {
            obs_dim: 1,
            action_dim: 1,
            extra_dim: 2,
            capacity: 10,
        });
        push_low_level(&episode(), &mut low);
        assert_eq!(low.len(), 5);
        let t3 = low.get(3).unwrap();
        assert_eq!(
            (t3.obs, t3.next_obs, t3.action),
            (&[3.0][..], &[4.0][..], &[0.4][..])
        );
        assert_eq!(t3.extra, &[6.0, 7.0]);
        assert!(!t3.done);
    }

    #[test]
    fn high_level_transitions_sum_segment_rewards_and_end_at_success() {
        let mut high = ReplayBuffer::new(ReplaySpec {
            obs_dim: 3,
            action_dim: 2,
            extra_dim: 0,
            capacity: 10,
        });
        assert_eq!(push_high_level(&episode(), 1, None, &mut high), 3);
        let first = high.get(0).unwrap();
        assert_eq!(first.obs, &[0.0, 7.0, 8.0]);
        assert_eq!(first.next_obs, &[2.0, 7.0, 8.0]);
        assert_eq!(first.reward, 1.0); // two steps of intrinsic 0.5
        assert!(!first.done);
        let last = high.get(2).unwrap();
        assert_eq!(last.action, &[4.0, 0.0]);
        assert_eq!(last.next_obs, &[5.0, 7.0, 8.0]);
        assert_eq!(last.reward, 1.5);
        assert!(last.done);
    }

    #[test]
    fn high_level_transitions_carry_their_segments_for_the_correction() {
        let segment = Segment {
            interval: 2,
            obs_dim: 1,
            action_dim: 1,
        };
        let mut high = ReplayBuffer::new(ReplaySpec {
            obs_dim: 3,
            action_dim: 2,
            extra_dim: segment.width(),
            capacity: 10,
        });
        push_high_level(&episode(), 1, Some(&segment), &mut high);
        // [k | s_t, s_t+1 | a_t, a_t+1]; the last segment has one step, padded.
        assert_eq!(high.get(1).unwrap().extra, &[2.0, 2.0, 3.0, 0.3, 0.4]);
        assert_eq!(high.get(2).unwrap().extra, &[1.0, 4.0, 0.0, 0.5, 0.0]);
    }
}
