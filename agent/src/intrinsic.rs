//! The high level's intrinsic reward recomputed at sample time
//! (`exploration.intrinsic_reward = "recomputed"`).
//!
//! A frozen r_int is the actor's novelty of a state when it was collected; it stays in the
//! high-level replay for the whole run, so the saturated novelty of the first episodes (RND
//! and phi_c untrained) keeps paying long after it has worn off. Recomputed, each sampled
//! transition's reward is
//!
//! ```text
//! R = sum_{i<k} r_{t+i}  +  w * sum_{i=1..k} r_int(s_{t+i})      (eq. 11 summed over the segment)
//! ```
//!
//! with the external part as stored and `r_int` from the learner's current RND predictor and
//! subgoal space, over the segment's visited states `s_{t+1} .. s_{t+k}` (the packed states
//! `s_{t+1} .. s_{t+k-1}` and the transition's next state).

use crate::AgentError;

use crate::replay::Batch;
use crate::segment::Segment;

/// Adds `weight * sum r_int` of each row's segment to `batch.reward` (rows sampled from a
/// high-level replay whose `extra` is [`Segment`]-packed and whose rewards are external only;
/// obs rows `[s | goal]`). `encode` maps rows of states to subgoal-space rows, `novelty` maps
/// those to one r_int each. Returns the mean added per row.
pub fn add_recomputed(
    batch: &mut Batch,
    segment: &Segment,
    weight: f32,
    encode: impl Fn(&[f32]) -> Result<Vec<f32>, AgentError>,
    novelty: impl Fn(&[f32]) -> Result<Vec<f32>, AgentError>,
) -> Result<f32, AgentError> {
    let rows = batch.len();
    if rows == 0 {
        return Ok(0.0);
    }
    let od = segment.obs_dim;
    let width = segment.width();
    let high_obs_dim = batch.next_obs.len() / rows;
    let mut visited = Vec::new();
    let mut lengths = Vec::with_capacity(rows);
    for row in 0..rows {
        let (k, states, _) = segment.unpack(&batch.extra[row * width..][..width]);
        visited.extend_from_slice(&states[od..k * od]);
        visited.extend_from_slice(&batch.next_obs[row * high_obs_dim..][..od]);
        lengths.push(k);
    }
    let r_int = novelty(&encode(&visited)?)?;
    let mut offset = 0;
    let mut added = 0.0;
    for (reward, k) in batch.reward.iter_mut().zip(lengths) {
        let bonus = weight * r_int[offset..offset + k].iter().sum::<f32>();
        *reward += bonus;
        added += bonus;
        offset += k;
    }
    Ok(added / rows as f32)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::replay::{ReplayBuffer, ReplaySpec, Transition};
    use rand::SeedableRng;
    use rand::rngs::StdRng;

    #[test]
    fn recomputed_novelty_sums_the_segments_visited_states_by_hand() {
        // 1-d states, H = 3, goal of 1 number. One transition: s_t = 1, segment states 1, 2
        // (k = 2), next state 5, external reward 1. encode doubles, novelty is z / 10, so
        // r_int(s_{t+1} = 2) = 0.4 and r_int(s_{t+2} = 5) = 1.0; weight 0.5 adds 0.7.
        let segment = Segment {
            interval: 3,
            obs_dim: 1,
            action_dim: 1,
        };
        let mut replay = ReplayBuffer::new(ReplaySpec {
            obs_dim: 2,
            action_dim: 1,
            extra_dim: segment.width(),
            capacity: 4,
        });
        let mut extra = Vec::new();
        segment.pack(&[1.0, 2.0], &[0.1, 0.2], &mut extra);
        replay.push(&Transition {
            obs: &[1.0, 9.0],
            action: &[0.0],
            reward: 1.0,
            next_obs: &[5.0, 9.0],
            done: false,
            extra: &extra,
        });
        let mut batch = Batch::new(replay.spec());
        replay
            .sample_into(2, &mut StdRng::seed_from_u64(0), &mut batch)
            .unwrap();
        let double = |rows: &[f32]| Ok(rows.iter().map(|x| 2.0 * x).collect());
        let tenth = |rows: &[f32]| Ok(rows.iter().map(|z| z / 10.0).collect());
        let added = add_recomputed(&mut batch, &segment, 0.5, double, tenth).unwrap();
        assert!((added - 0.7).abs() < 1e-6);
        for reward in &batch.reward {
            assert!((reward - 1.7).abs() < 1e-6, "reward {reward}");
        }
    }
}
