//! Where subgoals live (`representation.subgoal_space`): the learned causal representation
//! `phi_c` (the paper), or the robot's x and y (a debugging switch).
//!
//! Every coordinate the hierarchy computes with (the subgoal transition, the low-level reward,
//! the visit counts, RND's input) comes from a [`SubgoalEncoder`] (an actor's through a
//! [`SubgoalTrack`]), on the learner and on actors alike; [`encode`] is its per-state map
//! before HLPS's GP.

use csr_config::SubgoalSpace;

use crate::AgentError;
use crate::method::hlps::gp_smoothing::GpKernel;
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

/// [`encode`] with its space and a copy of `phi_c` bundled, and HLPS's GP over the states
/// before each one where the method has it: the map from states to subgoal coordinates, one
/// snapshot that can live on another thread than the representation that made it (the
/// learner's low level relabels its rewards with one between representation rounds) or on an
/// actor.
///
/// Without the GP a state's coordinate is a function of the state alone (`window() == 1`).
/// With it the coordinate of a state reads the `window - 1` states before it in its episode,
/// so the map takes sequences of consecutive states ([`SubgoalEncoder::encode_sequences`],
/// [`SubgoalEncoder::encode_trajectory`], [`SubgoalTrack`] on an actor).
#[derive(Debug, Clone)]
pub struct SubgoalEncoder {
    space: SubgoalSpace,
    phi_c: CausalEncoder,
    smoothing: Option<(GpKernel, usize)>,
}

impl SubgoalEncoder {
    /// The map of `space` with `phi_c` (used for [`SubgoalSpace::Learned`] only).
    pub fn new(space: SubgoalSpace, phi_c: CausalEncoder) -> Self {
        Self {
            space,
            phi_c,
            smoothing: None,
        }
    }

    /// This map read through HLPS's GP of `kernel` over windows of `window` states
    /// ([`crate::method::hlps::gp_smoothing`]).
    pub fn with_smoothing(self, kernel: GpKernel, window: usize) -> Self {
        Self {
            smoothing: Some((kernel, window.max(1))),
            ..self
        }
    }

    /// How many states, the newest last, one coordinate reads (1: the state alone).
    pub fn window(&self) -> usize {
        self.smoothing.map_or(1, |(_, window)| window)
    }

    /// The width of one state.
    pub fn obs_dim(&self) -> usize {
        self.phi_c.obs_dim()
    }

    /// The subgoal-space coordinates of row-major states taken one by one, row-major `[rows,
    /// dim]`. Refused where a coordinate reads the states before it (HLPS): there the callers
    /// have sequences.
    pub fn encode(&self, obs: &[f32]) -> Result<Vec<f32>, AgentError> {
        if self.window() > 1 {
            return Err(AgentError::Shape(format!(
                "a subgoal coordinate here reads the {} states up to it: encode sequences",
                self.window()
            )));
        }
        self.encode_sequences(obs, 1, 0)
    }

    /// `encode` without the GP: `phi_c(s)` or the xy of each row.
    fn unsmoothed(&self, obs: &[f32]) -> Result<Vec<f32>, AgentError> {
        encode(self.space, &self.phi_c, obs)
    }

    /// The coordinates of positions `from..len` of sequences of `len` consecutive states of
    /// one episode each (`states` row-major `[sequences, len, obs_dim]`), row-major
    /// `[sequences, len - from, dim]`. With the GP each position reads the `window - 1` before
    /// it within its sequence, the sequence's first state standing in before its start (so a
    /// sequence should begin `window - 1` states before the first position that matters, or
    /// at its episode's start).
    pub fn encode_sequences(
        &self,
        states: &[f32],
        len: usize,
        from: usize,
    ) -> Result<Vec<f32>, AgentError> {
        let rows = row_count(states, self.obs_dim(), "observation")?;
        if len == 0 || rows % len != 0 || from >= len {
            return Err(AgentError::Shape(format!(
                "{rows} states are no whole sequences of {len} with positions from {from}"
            )));
        }
        let phi = self.unsmoothed(states)?;
        match self.smoothing {
            Some((kernel, window)) => {
                kernel.smooth_sequences(states, &phi, len, from, self.obs_dim(), window)
            }
            None if from == 0 => Ok(phi),
            None => {
                let per_state = phi.len() / rows;
                Ok(phi
                    .chunks(len * per_state)
                    .flat_map(|sequence| sequence[from * per_state..].iter().copied())
                    .collect())
            }
        }
    }

    /// The coordinates of one episode's consecutive states from its start (row-major), each
    /// reading the ones before it as [`SubgoalEncoder::encode_sequences`] does.
    pub fn encode_trajectory(&self, obs: &[f32]) -> Result<Vec<f32>, AgentError> {
        let rows = row_count(obs, self.obs_dim(), "observation")?;
        if rows == 0 {
            return Ok(Vec::new());
        }
        self.encode_sequences(obs, rows, 0)
    }
}

/// The coordinates of one episode's states as they come, on an actor: the same numbers as
/// [`SubgoalEncoder::encode_trajectory`] of the episode so far, each state's `phi` computed
/// once.
#[derive(Debug, Default)]
pub struct SubgoalTrack {
    states: Vec<f32>,
    phi: Vec<f32>,
}

impl SubgoalTrack {
    /// The coordinate of `obs`, the next state of the episode (the first after [`Self::reset`]
    /// or construction).
    pub fn push(&mut self, encoder: &SubgoalEncoder, obs: &[f32]) -> Result<Vec<f32>, AgentError> {
        let Some((kernel, window)) = encoder.smoothing else {
            return encoder.encode(obs);
        };
        let phi = encoder.unsmoothed(obs)?;
        let (od, dim) = (obs.len(), phi.len());
        if self.states.is_empty() {
            // the first state stands in for the ones before the start
            for _ in 1..window {
                self.states.extend_from_slice(obs);
                self.phi.extend_from_slice(&phi);
            }
        } else {
            self.states.drain(..od);
            self.phi.drain(..dim);
        }
        self.states.extend_from_slice(obs);
        self.phi.extend_from_slice(&phi);
        let mean = kernel.posterior_mean(&self.states, &self.phi, od)?;
        Ok(mean[(window - 1) * dim..].to_vec())
    }

    /// Forgets the episode: the next state pushed is a first one.
    pub fn reset(&mut self) {
        self.states.clear();
        self.phi.clear();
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

/// The low level's view of its inputs: with `sees_xy` false (`hierarchy.low_level_sees_xy`),
/// the first two numbers of each `width`-wide row, the robot's xy in every maze task, set to
/// 0; rows unchanged otherwise. Every low-level input goes through here, the actor's and the
/// learner's batches alike.
pub fn low_level_view(rows: &mut [f32], width: usize, sees_xy: bool) {
    if sees_xy {
        return;
    }
    for row in rows.chunks_exact_mut(width) {
        row[..2].fill(0.0);
    }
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
    fn the_low_level_view_hides_only_the_first_two_numbers_of_each_row() {
        let mut rows = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0];
        low_level_view(&mut rows, 4, true);
        assert_eq!(rows, [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0]);
        low_level_view(&mut rows, 4, false);
        assert_eq!(rows, [0.0, 0.0, 3.0, 4.0, 0.0, 0.0, 7.0, 8.0]);
    }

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

    fn xy_encoder() -> SubgoalEncoder {
        let config = csr_config::RepresentationConfig::default();
        let device = crate::device::Backend::Flex.device();
        SubgoalEncoder::new(SubgoalSpace::Xy, CausalEncoder::new(&config, 3, &device))
    }

    #[test]
    fn a_track_gives_the_trajectorys_coordinates_state_by_state() {
        let kernel = GpKernel {
            log_signal: 1.0,
            log_length: 0.0,
            log_noise: -2.0,
        };
        let episode: Vec<f32> = (0..6)
            .flat_map(|t| [t as f32 * 0.4, (t as f32).sin(), 9.0])
            .collect();
        for encoder in [
            xy_encoder(),
            xy_encoder().with_smoothing(kernel, 1),
            xy_encoder().with_smoothing(kernel, 3),
        ] {
            let whole = encoder.encode_trajectory(&episode).unwrap();
            if encoder.window() == 1 {
                assert_eq!(encoder.encode(&episode).unwrap(), whole, "one state alone");
            }
            let mut track = SubgoalTrack::default();
            let mut one_by_one = Vec::new();
            for state in episode.chunks(3) {
                one_by_one.extend(track.push(&encoder, state).unwrap());
            }
            assert_eq!(one_by_one, whole, "window {}", encoder.window());
            track.reset();
            assert_eq!(
                track.push(&encoder, &episode[6..9]).unwrap(),
                encoder.encode_trajectory(&episode[6..9]).unwrap(),
                "a reset starts afresh"
            );
        }
        let plain = xy_encoder().encode_trajectory(&episode).unwrap();
        let smoothed = xy_encoder()
            .with_smoothing(kernel, 3)
            .encode_trajectory(&episode)
            .unwrap();
        assert_eq!(plain, xy_rows(&episode, 3).unwrap());
        assert_ne!(plain, smoothed, "the GP moves the coordinates");
        assert!(
            xy_encoder()
                .with_smoothing(kernel, 3)
                .encode(&episode)
                .is_err(),
            "states taken alone are refused where a coordinate reads the ones before"
        );
    }

    #[test]
    fn xy_takes_the_first_two_numbers_of_each_row() {
        let obs = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0];
        assert_eq!(xy_rows(&obs, 3).unwrap(), vec![1.0, 2.0, 4.0, 5.0]);
        assert!(xy_rows(&obs, 4).is_err(), "a partial row is refused");
        assert!(xy_rows(&[1.0], 1).is_err(), "one number is no xy");
    }
}
