//! The low-level TD3 batch, relabelled with the current representation (section III-A).
//!
//! The low-level replay keeps raw states `s_t, s_{t+1}` and the subgoal `sg_t` the actor saw.
//! At sample time, with the learner's current `phi_c`:
//!
//! ```text
//! sg_{t+1} = sg_t + phi_c(s_t) - phi_c(s_{t+1})            (subgoal transition)
//! r_t      = -|| phi_c(s_t) + sg_t - phi_c(s_{t+1}) ||_2  = -|| sg_{t+1} ||_2
//! obs      = [s_t | sg_t],   next_obs = [s_{t+1} | sg_{t+1}]
//! ```

use csr_agent::AgentError;
use csr_agent::subgoal_space::{self, SubgoalEncoder};
use csr_agent::td3::Batch as Td3Batch;
use rand::Rng;

use crate::replay::{Batch, ReplayBuffer, ReplaySpec, concat_rows};

/// A reusable low-level minibatch: the raw sample and the TD3 inputs built from it.
pub struct LowLevelBatch {
    raw: Batch,
    subgoal_dim: usize,
    next_subgoal: Vec<f32>,
    obs: Vec<f32>,
    next_obs: Vec<f32>,
}

impl LowLevelBatch {
    /// An empty batch for a low-level replay of `spec` (`extra_dim` = subgoal dimension).
    pub fn new(spec: &ReplaySpec) -> Self {
        Self {
            raw: Batch::new(spec),
            subgoal_dim: spec.extra_dim,
            next_subgoal: Vec::new(),
            obs: Vec::new(),
            next_obs: Vec::new(),
        }
    }

    /// Samples `size` transitions from `replay` and relabels them with `subgoals` (the
    /// learner's current `phi_c`, see the module docs).
    pub fn sample(
        &mut self,
        replay: &ReplayBuffer,
        subgoals: &SubgoalEncoder,
        size: usize,
        rng: &mut impl Rng,
    ) -> Result<(), AgentError> {
        replay
            .sample_into(size, rng, &mut self.raw)
            .map_err(|e| AgentError::Shape(e.to_string()))?;
        let obs_dim = replay.spec().obs_dim;
        let z = subgoals.encode(&self.raw.obs)?;
        let z_next = subgoals.encode(&self.raw.next_obs)?;
        let k = self.subgoal_dim;
        self.next_subgoal.clear();
        self.next_subgoal.extend_from_slice(&self.raw.extra);
        for (row, reward) in self.raw.reward.iter_mut().enumerate() {
            let rows = row * k..(row + 1) * k;
            let next = &mut self.next_subgoal[rows.clone()];
            subgoal_space::advance(next, &z[rows.clone()], &z_next[rows]);
            *reward = subgoal_space::low_level_reward(next);
        }
        concat_rows(&self.raw.obs, obs_dim, &self.raw.extra, k, &mut self.obs);
        concat_rows(
            &self.raw.next_obs,
            obs_dim,
            &self.next_subgoal,
            k,
            &mut self.next_obs,
        );
        Ok(())
    }

    /// The sampled batch as TD3 sees it.
    pub fn td3(&self) -> Td3Batch<'_> {
        Td3Batch {
            obs: &self.obs,
            action: &self.raw.action,
            reward: &self.raw.reward,
            next_obs: &self.next_obs,
            done: &self.raw.done,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::replay::{ReplaySpec, Transition};
    use csr_agent::device::Backend;
    use csr_agent::representation::Representation;
    use csr_config::{RepresentationConfig, SubgoalSpace};
    use rand::SeedableRng;
    use rand::rngs::StdRng;

    #[test]
    fn low_level_rewards_and_next_subgoals_by_hand() {
        // The xy subgoal space makes phi_c(s) = s[..2], so every number can be written down.
        // s_t = (1, 2, 7), s_{t+1} = (2, 4, 7), sg_t = (3, 1):
        // sg_{t+1} = sg_t + z_t - z_{t+1} = (3 + 1 - 2, 1 + 2 - 4) = (2, -1),
        // r_t = -||(2, -1)|| = -sqrt(5).
        let config = RepresentationConfig {
            subgoal_space: SubgoalSpace::Xy,
            ..RepresentationConfig::default()
        };
        let representation = Representation::new(&config, 20, 3, 1, Backend::Flex, 0);
        let spec = ReplaySpec {
            obs_dim: 3,
            action_dim: 1,
            extra_dim: 2,
            capacity: 4,
        };
        let mut replay = ReplayBuffer::new(spec);
        replay.push(&Transition {
            obs: &[1.0, 2.0, 7.0],
            action: &[0.5],
            reward: 0.0,
            next_obs: &[2.0, 4.0, 7.0],
            done: false,
            extra: &[3.0, 1.0],
        });
        let mut batch = LowLevelBatch::new(&spec);
        let mut rng = StdRng::seed_from_u64(0);
        let subgoals = representation.subgoal_encoder();
        batch.sample(&replay, &subgoals, 3, &mut rng).unwrap();
        let td3 = batch.td3();
        assert_eq!(td3.reward.len(), 3);
        for row in 0..3 {
            assert!((td3.reward[row] + 5f32.sqrt()).abs() < 1e-6);
            assert_eq!(&td3.obs[row * 5..][..5], &[1.0, 2.0, 7.0, 3.0, 1.0]);
            assert_eq!(&td3.next_obs[row * 5..][..5], &[2.0, 4.0, 7.0, 2.0, -1.0]);
            assert_eq!(td3.action[row], 0.5);
            assert_eq!(td3.done[row], 0.0, "low-level transitions never end");
        }
    }
}
