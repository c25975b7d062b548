//! Turns a whole [`Episode`] into the transitions of the two replay buffers (Algorithm 1,
//! lines 8 and 14), or of the flat SAC's one ([`push_flat`]).
//!
//! - Low level: `(s_t, a_t, s_{t+1})` with `extra = sg_t`, all raw. The reward
//!   `-||phi_c(s_t) + sg_t - phi_c(s_{t+1})||` and the next subgoal
//!   `sg_{t+1} = sg_t + phi_c(s_t) - phi_c(s_{t+1})` depend on the representation, which keeps
//!   changing, so both are computed with the current `phi_c` when a batch is sampled
//!   ([`crate::hierarchy`]). Low-level transitions are never terminal.
//! - High level: one transition per decision: `([s_t | g], subgoal, R, [s_{t+k} | g], done)`
//!   where the segment runs to the next decision (k = H, or fewer at the episode's end),
//!   `R = sum of the segment's external rewards + w * sum of its intrinsic rewards` (section
//!   III-A; eq. 11 adds `r_int` to the external reward; `w` is
//!   `exploration.intrinsic_reward_scale`, or 0 when r_int is recomputed at sample time,
//!   [`crate::intrinsic`]) less `hierarchy.segment_cost` (0 in the paper), and `done` marks
//!   the segment that reached the goal. With the off-policy correction or the recomputed
//!   r_int on, `extra` holds the segment's low-level states and actions ([`Segment`]).

use crate::assembly::Episode;
use crate::segment::Segment;
use rand::Rng;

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

/// Pushes every step of `episode` into the flat agent's `replay` (spec: obs
/// `obs_dim + goal_dim`, action `action_dim`, no extra) as `([s_t | g], a_t, r_t, [s_{t+1} | g],
/// done)`: the task's reward, `done` on the last step of an episode that reached the goal
/// (time-limit truncations bootstrap).
pub fn push_flat(episode: &Episode, replay: &mut ReplayBuffer) {
    let spec = *replay.spec();
    let action_dim = spec.action_dim;
    let obs_dim = spec.obs_dim - episode.goal.len();
    let with_goal = |t: usize| {
        let mut row = episode.observations[t * obs_dim..(t + 1) * obs_dim].to_vec();
        row.extend_from_slice(&episode.goal);
        row
    };
    let steps = episode.steps();
    let mut obs = with_goal(0);
    for t in 0..steps {
        let next_obs = with_goal(t + 1);
        replay.push(&Transition {
            obs: &obs,
            action: &episode.actions[t * action_dim..(t + 1) * action_dim],
            reward: episode.rewards[t],
            next_obs: &next_obs,
            done: episode.terminated && t + 1 == steps,
            extra: &[],
        });
        obs = next_obs;
    }
}

/// The states `s` of high-level observation rows `[s | g]` (row-major, `obs_dim` numbers of
/// each `row_width`-wide row), for encoding them into the subgoal space.
pub fn states_of(rows: &[f32], row_width: usize, obs_dim: usize) -> Vec<f32> {
    rows.chunks_exact(row_width)
        .flat_map(|row| &row[..obs_dim])
        .copied()
        .collect()
}

/// How [`push_high_level`] turns an episode's segments into high-level transitions.
#[derive(Debug, Clone, Copy)]
pub struct HighLevelRule<'a> {
    /// Width of a low-level state (the high level observes `[s | goal]`).
    pub obs_dim: usize,
    /// The segment layout to keep in `extra`, if the replay keeps segments.
    pub segment: Option<&'a Segment>,
    /// Weight of the episode's recorded intrinsic rewards in the reward (0 when they are
    /// recomputed at sample time).
    pub intrinsic_weight: f32,
    /// Extra copies with hindsight goals, if on.
    pub hindsight: Option<Hindsight>,
    /// Subtracted from every pushed transition's reward (`hierarchy.segment_cost`).
    pub segment_cost: f32,
}

/// Hindsight goals for the high level (HER's "future" strategy; `hierarchy.hindsight_goals`):
/// each transition is pushed `copies` more times with its goal replaced by the robot's xy (the
/// first two state numbers) at the end of a segment drawn uniformly from it and the ones after
/// it. Such a copy's external reward is 1, and it is terminal, when a state the segment reached
/// lies within `success_radius` of that goal; else 0.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hindsight {
    /// Relabelled copies per transition.
    pub copies: usize,
    /// The task's success radius.
    pub success_radius: f32,
}

/// Pushes one transition per high-level decision of `episode` into `high` (spec: obs
/// `obs_dim + goal_dim`, action `subgoal_dim`, extra `segment.width()` or none), plus the
/// hindsight copies of `rule`. Returns the number pushed. A segment longer than H (decisions
/// further apart than the actor's interval) keeps its first H steps in `extra`.
pub fn push_high_level(
    episode: &Episode,
    rule: &HighLevelRule<'_>,
    rng: &mut impl Rng,
    high: &mut ReplayBuffer,
) -> usize {
    let obs_dim = rule.obs_dim;
    let steps = episode.steps();
    let action_dim = episode.actions.len() / steps.max(1);
    let state = |t: usize| &episode.observations[t * obs_dim..(t + 1) * obs_dim];
    let state_goal = |t: usize, goal: &[f32]| [state(t), goal].concat();
    let decisions = &episode.high_level;
    let ends: Vec<usize> = (0..decisions.len())
        .map(|k| {
            decisions
                .get(k + 1)
                .map_or(steps, |next| next.step as usize)
        })
        .collect();
    let mut extra = Vec::new();
    let mut pushed = 0;
    for (k, decision) in decisions.iter().enumerate() {
        let (start, end) = (decision.step as usize, ends[k]);
        let intrinsic: f32 = episode.intrinsic_rewards[start..end].iter().sum();
        let intrinsic = rule.intrinsic_weight * intrinsic;
        let external: f32 = episode.rewards[start..end].iter().sum();
        let reached = episode.rewards[start..end].iter().any(|&r| r > 0.0);
        if let Some(segment) = rule.segment {
            let last = end.min(start + segment.interval);
            segment.pack(
                &episode.observations[start * obs_dim..last * obs_dim],
                &episode.actions[start * action_dim..last * action_dim],
                &mut extra,
            );
        }
        let mut push = |goal: &[f32], external: f32, done: bool| {
            high.push(&Transition {
                obs: &state_goal(start, goal),
                action: &decision.action,
                reward: external + intrinsic - rule.segment_cost,
                next_obs: &state_goal(end, goal),
                done,
                extra: &extra,
            });
        };
        push(&episode.goal, external, reached && episode.terminated);
        pushed += 1;
        let Some(hindsight) = rule.hindsight else {
            continue;
        };
        for _ in 0..hindsight.copies {
            let later = ends[rng.random_range(k..decisions.len())];
            let goal = &state(later)[..2];
            let reached = (start + 1..=end).any(|t| {
                let xy = &state(t)[..2];
                let d2 = (xy[0] - goal[0]).powi(2) + (xy[1] - goal[1]).powi(2);
                d2.sqrt() <= hindsight.success_radius
            });
            push(goal, f32::from(u8::from(reached)), reached);
            pushed += 1;
        }
    }
    pushed
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::replay::ReplaySpec;
    use csr_protocol::HighLevelDecision;

    fn rule(segment: Option<&Segment>, intrinsic_weight: f32) -> HighLevelRule<'_> {
        HighLevelRule {
            obs_dim: 1,
            segment,
            intrinsic_weight,
            hindsight: None,
            segment_cost: 0.0,
        }
    }

    fn rng() -> rand::rngs::StdRng {
        rand::SeedableRng::seed_from_u64(0)
    }

    /// A 5-step episode with obs_dim 1 (s_t = t), action_dim 1, subgoal_dim 2, H = 2,
    /// reaching the goal on its last step.
    fn episode() -> Episode {
        let decision = |step: u32| HighLevelDecision {
            step,
            action: vec![step as f32, 0.0],
            by_count: false,
            candidate: Vec::new(),
        };
        Episode {
            actor_id: "a".into(),
            instance: 1,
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
    fn flat_transitions_carry_the_goal_the_reward_and_the_terminal_step() {
        let spec = ReplaySpec {
            obs_dim: 3,
            action_dim: 1,
            extra_dim: 0,
            capacity: 16,
        };
        let mut replay = ReplayBuffer::new(spec);
        push_flat(&episode(), &mut replay);
        assert_eq!(replay.len(), 5);
        for t in 0..5 {
            let row = replay.get(t).unwrap();
            assert_eq!(row.obs, [t as f32, 7.0, 8.0]);
            assert_eq!(row.next_obs, [t as f32 + 1.0, 7.0, 8.0]);
            assert_eq!(row.action, [episode().actions[t]]);
            assert_eq!(row.reward, if t == 4 { 1.0 } else { 0.0 });
            assert_eq!(row.done, t == 4, "only the step that reached the goal");
        }
        // A truncated episode bootstraps on its last step too.
        let truncated = Episode {
            terminated: false,
            truncated: true,
            ..episode()
        };
        let mut replay = ReplayBuffer::new(spec);
        push_flat(&truncated, &mut replay);
        assert!((0..5).all(|t| !replay.get(t).unwrap().done));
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
        assert_eq!(
            push_high_level(&episode(), &rule(None, 1.0), &mut rng(), &mut high),
            3
        );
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

        // Weighted intrinsic rewards: 1 + 0.2 * 0.5 on the last segment, 0 for the recomputed.
        for (weight, expected) in [(0.2, 1.1), (0.0, 1.0)] {
            let mut high = ReplayBuffer::new(*high.spec());
            push_high_level(&episode(), &rule(None, weight), &mut rng(), &mut high);
            assert!((high.get(2).unwrap().reward - expected).abs() < 1e-6);
            assert_eq!(high.get(0).unwrap().reward, 2.0 * weight * 0.5);
        }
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
        push_high_level(
            &episode(),
            &rule(Some(&segment), 1.0),
            &mut rng(),
            &mut high,
        );
        // [k | s_t, s_t+1 | a_t, a_t+1]; the last segment has one step, padded.
        assert_eq!(high.get(1).unwrap().extra, &[2.0, 2.0, 3.0, 0.3, 0.4]);
        assert_eq!(high.get(2).unwrap().extra, &[1.0, 4.0, 0.0, 0.5, 0.0]);
    }

    #[test]
    fn hindsight_copies_take_a_later_segments_xy_as_goal_by_hand() {
        // 2-d states walking right: s_t = (t, 0); decisions at 0 and 2 of a 4-step episode
        // that failed its goal (9, 9). Segment 0 reaches s_1, s_2; segment 1 reaches s_3, s_4.
        let mut episode = episode();
        episode.observations = (0..=4).flat_map(|t| [t as f32, 0.0]).collect();
        episode.actions = vec![0.0; 4];
        episode.rewards = vec![0.0; 4];
        episode.intrinsic_rewards = vec![0.0; 4];
        episode.goal = vec![9.0, 9.0];
        episode.high_level.truncate(2);
        episode.terminated = false;
        // The segment cost comes off real and hindsight copies alike.
        for cost in [0.0, 1.0] {
            let mut high = ReplayBuffer::new(ReplaySpec {
                obs_dim: 4,
                action_dim: 2,
                extra_dim: 0,
                capacity: 100,
            });
            let rule = HighLevelRule {
                obs_dim: 2,
                segment: None,
                intrinsic_weight: 1.0,
                hindsight: Some(Hindsight {
                    copies: 20,
                    success_radius: 0.5,
                }),
                segment_cost: cost,
            };
            assert_eq!(push_high_level(&episode, &rule, &mut rng(), &mut high), 42);
            let mut goals_of_first = std::collections::BTreeSet::new();
            for i in 0..high.len() {
                let t = high.get(i).unwrap();
                let goal = (t.obs[2], t.obs[3]);
                assert_eq!(goal, (t.next_obs[2], t.next_obs[3]));
                if goal == (9.0, 9.0) {
                    assert_eq!(
                        (t.reward, t.done),
                        (-cost, false),
                        "the real goal was missed"
                    );
                    continue;
                }
                // Goals are segment ends: (2, 0) or (4, 0), never before the segment.
                let first = t.obs[0] == 0.0;
                if first {
                    goals_of_first.insert(goal.0 as i32);
                } else {
                    assert_eq!(goal, (4.0, 0.0), "segment 1 only sees its own end");
                }
                // Reached when the goal is this segment's end: (2, 0) for segment 0, (4, 0) for 1.
                let own_end = if first { 2.0 } else { 4.0 };
                let reached = goal.0 == own_end;
                let reward = f32::from(u8::from(reached)) - cost;
                assert_eq!((t.reward, t.done), (reward, reached));
            }
            assert_eq!(
                goals_of_first.into_iter().collect::<Vec<_>>(),
                [2, 4],
                "segment 0 draws from both ends"
            );
        }
    }
}
