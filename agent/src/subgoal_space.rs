//! Where subgoals live (`representation.subgoal_space`): the learned causal representation
//! `phi_c` (the paper), or the robot's x and y (a debugging switch).
//!
//! Every coordinate the hierarchy computes with (the subgoal transition, the low-level reward,
//! the visit counts, RND's input) comes from [`encode`], on the learner and on actors alike.

use csr_config::SubgoalSpace;

use crate::AgentError;
use crate::representation::{CausalEncoder, row_count};

/// The subgoal-space coordinates of row-major observations: `phi_c(s)` for
/// [`SubgoalSpace::Learned`], the first two numbers of each row for [`SubgoalSpace::Xy`].
/// Row-major `[rows, dim]` either way.
pub fn encode(
    space: SubgoalSpace,
    phi_c: &CausalEncoder,
    obs: &[f32],
) -> Result<Vec<f32>, AgentError> {
    match space {
        SubgoalSpace::Learned => phi_c.encode_rows(obs),
        SubgoalSpace::Xy => xy_rows(obs, phi_c.obs_dim()),
    }
}

/// [`encode`] with its space and a copy of `phi_c` bundled: a snapshot of the map from
/// observations to subgoal coordinates that can live on another thread than the
/// representation that made it (the learner's low level relabels its rewards with one between
/// representation rounds).
#[derive(Debug, Clone)]
pub struct SubgoalEncoder {
    space: SubgoalSpace,
    phi_c: CausalEncoder,
}

impl SubgoalEncoder {
    /// The map of `space` with `phi_c` (used for [`SubgoalSpace::Learned`] only).
    pub fn new(space: SubgoalSpace, phi_c: CausalEncoder) -> Self {
        Self { space, phi_c }
    }

    /// The subgoal-space coordinates of row-major observations, row-major `[rows, dim]`.
    pub fn encode(&self, obs: &[f32]) -> Result<Vec<f32>, AgentError> {
        encode(self.space, &self.phi_c, obs)
    }
}

/// The subgoal transition of Algorithm 1, line 10, in place on one subgoal:
/// `sg_{t+1} = sg_t + z_t - z_{t+1}`, with `z = phi(s)` in the subgoal space. A relative
/// subgoal keeps pointing at the same target `z_t + sg_t` while the robot moves; applied over
/// several steps it telescopes to `sg_0 + z_0 - z_k`. Actors, the learner's relabelling and
/// HIRO's correction all step subgoals with this function.
///
/// # Panics
/// When the three slices differ in length (a caller's shape bug).
pub fn advance(subgoal: &mut [f32], z: &[f32], z_next: &[f32]) {
    assert!(
        subgoal.len() == z.len() && z.len() == z_next.len(),
        "subgoal transition of {} numbers with z of {} and z' of {}",
        subgoal.len(),
        z.len(),
        z_next.len()
    );
    for ((sg, now), next) in subgoal.iter_mut().zip(z).zip(z_next) {
        *sg += now - next;
    }
}

/// The low-level reward for arriving with `next_subgoal` still to go (the paper's
/// `-||sg_{t+1}||_2`, i.e. minus the distance left to the target).
pub fn low_level_reward(next_subgoal: &[f32]) -> f32 {
    -next_subgoal.iter().map(|x| x * x).sum::<f32>().sqrt()
}

/// The first two numbers of each `obs_dim`-wide row: the robot's xy in every maze task.
pub fn xy_rows(obs: &[f32], obs_dim: usize) -> Result<Vec<f32>, AgentError> {
    if obs_dim < 2 {
        return Err(AgentError::Shape(format!(
            "xy subgoals need observations of at least 2 numbers, got {obs_dim}"
        )));
    }
    row_count(obs, obs_dim, "observation")?;
    Ok(obs
        .chunks_exact(obs_dim)
        .flat_map(|row| [row[0], row[1]])
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_subgoal_keeps_its_target_and_its_reward_is_the_distance_left() {
        // Target z + sg = (4, 3); the robot moves from z = (1, 2) to (2, 4).
        let mut sg = [3.0, 1.0];
        advance(&mut sg, &[1.0, 2.0], &[2.0, 4.0]);
        assert_eq!(sg, [2.0, -1.0]);
        assert_eq!([2.0 + sg[0], 4.0 + sg[1]], [4.0, 3.0], "the same target");
        assert_eq!(low_level_reward(&[3.0, -4.0]), -5.0);
        assert_eq!(low_level_reward(&[0.0, 0.0]), 0.0);
    }

    #[test]
    #[should_panic(expected = "subgoal transition")]
    fn a_subgoal_of_another_width_than_z_is_a_bug() {
        advance(&mut [0.0; 2], &[0.0; 3], &[0.0; 3]);
    }

    #[test]
    fn xy_takes_the_first_two_numbers_of_each_row() {
        let obs = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0];
        assert_eq!(xy_rows(&obs, 3).unwrap(), vec![1.0, 2.0, 4.0, 5.0]);
        assert!(xy_rows(&obs, 4).is_err(), "a partial row is refused");
        assert!(xy_rows(&[1.0], 1).is_err(), "one number is no xy");
    }
}
