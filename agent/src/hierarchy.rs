//! The low-level TD3 batch, relabelled with the current representation (section III-A).
//!
//! The low-level replay keeps raw states `s_t, s_{t+1}` and the subgoal `sg_t` the actor saw.
//! At sample time, with the learner's current `phi_c` (HLPS: read through its GP over each
//! state and the ones before it, [`crate::method::hlps::gp_smoothing`]):
//!
//! ```text
//! sg_{t+1} = sg_t + phi_c(s_t) - phi_c(s_{t+1})            (subgoal transition)
//! r_t      = -|| phi_c(s_t) + sg_t - phi_c(s_{t+1}) ||_2  = -|| sg_{t+1} ||_2
//! obs      = [s_t | sg_t],   next_obs = [s_{t+1} | sg_{t+1}]
//! ```
//!
//! With `hierarchy.low_level_sees_xy = false` the robot's xy in `s_t` and `s_{t+1}` of the
//! TD3 inputs is 0 ([`subgoal_space::low_level_view`]); the relabelling reads the whole states.

use crate::AgentError;
use crate::subgoal_space::{self, SubgoalEncoder};
use crate::td3::Batch as Td3Batch;
use rand::Rng;

use crate::replay::{Batch, ReplayBuffer, ReplaySpec, concat_rows};

/// A reusable low-level minibatch: the raw sample and the TD3 inputs built from it.
pub struct LowLevelBatch {
    raw: Batch,
    subgoal_dim: usize,
    /// `hierarchy.low_level_sees_xy` ([`subgoal_space::low_level_view`]).
    sees_xy: bool,
    next_subgoal: Vec<f32>,
    obs: Vec<f32>,
    next_obs: Vec<f32>,
    /// HLPS: each row's states from `window - 1` before `s_t` to `s_{t+1}`.
    sequences: Vec<f32>,
}

impl LowLevelBatch {
    /// An empty batch for a low-level replay of `spec` (`extra_dim` = subgoal dimension),
    /// whose TD3 inputs hide the robot's xy unless `sees_xy`.
    pub fn new(spec: &ReplaySpec, sees_xy: bool) -> Self {
        Self {
            raw: Batch::new(spec),
            subgoal_dim: spec.extra_dim,
            sees_xy,
            next_subgoal: Vec::new(),
            obs: Vec::new(),
            next_obs: Vec::new(),
            sequences: Vec::new(),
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
        let (z, z_next) = self.encode(replay, subgoals)?;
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
        for rows in [&mut self.obs, &mut self.next_obs] {
            subgoal_space::low_level_view(rows, obs_dim + k, self.sees_xy);
        }
        Ok(())
    }

    /// `z_t` and `z_{t+1}` of the sampled rows. Where a coordinate reads the states before it
    /// (HLPS), each row's sequence `s_{t-w+1} .. s_t, s_{t+1}` is gathered from the replay
    /// ([`ReplayBuffer::states_before`]) and encoded in one pass.
    fn encode(
        &mut self,
        replay: &ReplayBuffer,
        subgoals: &SubgoalEncoder,
    ) -> Result<(Vec<f32>, Vec<f32>), AgentError> {
        let window = subgoals.window();
        if window == 1 {
            return Ok((
                subgoals.encode(&self.raw.obs)?,
                subgoals.encode(&self.raw.next_obs)?,
            ));
        }
        let obs_dim = replay.spec().obs_dim;
        let len = window + 1;
        self.sequences.clear();
        for (row, &slot) in self.raw.indices.iter().enumerate() {
            replay.states_before(slot, window - 1, &mut self.sequences);
            let rows = row * obs_dim..(row + 1) * obs_dim;
            self.sequences
                .extend_from_slice(&self.raw.obs[rows.clone()]);
            self.sequences.extend_from_slice(&self.raw.next_obs[rows]);
        }
        // only z_t and z_{t+1} of each sequence: its last two positions
        let both = subgoals.encode_sequences(&self.sequences, len, window - 1)?;
        let k = self.subgoal_dim;
        let (mut z, mut z_next) = (Vec::with_capacity(both.len() / 2), Vec::new());
        for pair in both.chunks(2 * k) {
            z.extend_from_slice(&pair[..k]);
            z_next.extend_from_slice(&pair[k..]);
        }
        Ok((z, z_next))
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
    use crate::device::Backend;
    use crate::replay::{ReplaySpec, Transition};
    use crate::representation::Representation;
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
        let mut batch = LowLevelBatch::new(&spec, true);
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

        // Without xy (`hierarchy.low_level_sees_xy = false`) the inputs lose the first two
        // numbers of each state, and the rewards and subgoals, read from the whole states,
        // stay as they were.
        let mut hidden = LowLevelBatch::new(&spec, false);
        hidden.sample(&replay, &subgoals, 3, &mut rng).unwrap();
        let td3 = hidden.td3();
        for row in 0..3 {
            assert!((td3.reward[row] + 5f32.sqrt()).abs() < 1e-6);
            assert_eq!(&td3.obs[row * 5..][..5], &[0.0, 0.0, 7.0, 3.0, 1.0]);
            assert_eq!(&td3.next_obs[row * 5..][..5], &[0.0, 0.0, 7.0, 2.0, -1.0]);
        }
    }

    #[test]
    fn hlps_relabels_with_each_states_window_from_the_replay() {
        // One episode of five xy states pushed in order; with the GP over windows of 3, the
        // relabelled reward of every sampled row must be the one the episode's whole
        // trajectory gives: -||sg_t + z_t - z_{t+1}||, z = encode_trajectory(episode).
        use crate::method::hlps::gp_smoothing::GpKernel;
        let config = RepresentationConfig {
            subgoal_space: SubgoalSpace::Xy,
            ..RepresentationConfig::default()
        };
        let representation = Representation::new(&config, 20, 3, 1, Backend::Flex, 0);
        let kernel = GpKernel {
            log_signal: 1.0,
            log_length: 0.0,
            log_noise: -2.0,
        };
        let subgoals = representation.subgoal_encoder().with_smoothing(kernel, 3);
        let states: Vec<f32> = (0..6)
            .flat_map(|t| [t as f32 * 0.5, (t as f32 * 0.7).cos(), 1.0])
            .collect();
        let z = subgoals.encode_trajectory(&states).unwrap();
        let spec = ReplaySpec {
            obs_dim: 3,
            action_dim: 1,
            extra_dim: 2,
            capacity: 16,
        };
        let mut replay = ReplayBuffer::new(spec);
        for t in 0..5 {
            replay.push(&Transition {
                obs: &states[t * 3..(t + 1) * 3],
                action: &[0.0],
                reward: 0.0,
                next_obs: &states[(t + 1) * 3..(t + 2) * 3],
                done: false,
                extra: &[t as f32, 1.0],
            });
        }
        let mut batch = LowLevelBatch::new(&spec, true);
        let mut rng = StdRng::seed_from_u64(3);
        batch.sample(&replay, &subgoals, 32, &mut rng).unwrap();
        let td3 = batch.td3();
        let mut seen = [false; 5];
        for (row, &slot) in batch.raw.indices.iter().enumerate() {
            let t = slot;
            seen[t] = true;
            let next: Vec<f32> = (0..2)
                .map(|d| [t as f32, 1.0][d] + z[t * 2 + d] - z[(t + 1) * 2 + d])
                .collect();
            let expected = -(next[0] * next[0] + next[1] * next[1]).sqrt();
            assert!(
                (td3.reward[row] - expected).abs() < 1e-5,
                "step {t}: {} against {expected}",
                td3.reward[row]
            );
            for (got, want) in td3.next_obs[row * 5 + 3..][..2].iter().zip(&next) {
                assert!((got - want).abs() < 1e-5, "sg_t+1 {got} against {want}");
            }
        }
        assert!(seen.iter().all(|&s| s), "every step sampled: {seen:?}");
    }
}
