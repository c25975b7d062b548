//! HIRO's off-policy correction of high-level actions (Nachum et al., 2018, section 3.3), an
//! option of this system (`hierarchy.off_policy_correction`, off in the CSR paper).
//!
//! A stored high-level transition says "at `s_t` the high level chose subgoal `g`", but the
//! low-level policy that then acted has changed since. At sample time the stored `g` is replaced
//! by the candidate `g~` under which the *current* low-level policy `mu_lo` most likely produced
//! the segment's actions `a_t .. a_{t+k-1}`:
//!
//! ```text
//! g~ = argmax_g  -1/2 sum_{i<k} || (a_{t+i} - mu_lo([s_{t+i} | sg_i(g)])) / scale ||^2
//! sg_i(g) = g + phi_c(s_t) - phi_c(s_{t+i})        (the subgoal transition, unrolled)
//! ```
//!
//! The candidates are the stored `g`, the achieved displacement `d = phi_c(s_{t+k}) - phi_c(s_t)`,
//! and `candidates - 2` draws from `N(d, (range / 2)^2)`, all clipped to `[-range, range]`, as in
//! HIRO. `phi_c` is the learner's current causal encoder, so relabelled subgoals live in the
//! subgoal space the low level is trained in now.
//!
//! To do this the high-level replay keeps, per transition, the segment it covers in its `extra`
//! column, laid out by [`Segment`] ([`crate::segment`]).

use crate::AgentError;
use crate::subgoal_space;
use crate::td3::ActionBounds;
use rand::Rng;
use rand_distr::{Distribution, Normal};

use crate::replay::Batch;
use crate::segment::Segment;
use crate::transitions::states_of;

/// Relabels sampled high-level batches (see the module docs).
#[derive(Debug)]
pub struct OffPolicyCorrection {
    segment: Segment,
    candidates: usize,
    range: f32,
    low_bounds: ActionBounds,
    /// `hierarchy.low_level_sees_xy`: the low level's inputs as its policy was trained on them.
    low_sees_xy: bool,
}

impl OffPolicyCorrection {
    /// A correction trying `candidates` (>= 2) subgoals within `[-range, range]`, for low-level
    /// actions within `low_bounds` (by a policy that sees the robot's xy when `low_sees_xy`).
    pub fn new(
        segment: Segment,
        candidates: usize,
        range: f32,
        low_bounds: ActionBounds,
        low_sees_xy: bool,
    ) -> Self {
        assert!(candidates >= 2, "the stored subgoal and the displacement");
        Self {
            segment,
            candidates,
            range,
            low_bounds,
            low_sees_xy,
        }
    }

    /// The segment layout the high-level replay stores.
    pub fn segment(&self) -> &Segment {
        &self.segment
    }

    /// Replaces each row's `action` of `batch` (sampled from a high-level replay whose `extra`
    /// is [`Segment`]-packed; obs rows `[s | goal]`) by its most likely candidate subgoal.
    /// `phi_c` maps rows of states to rows of causal coordinates; `low_policy` maps rows of
    /// `[s | sg]` to low-level actions in environment units. Returns how many rows changed.
    pub fn relabel(
        &self,
        batch: &mut Batch,
        phi_c: impl Fn(&[f32]) -> Result<Vec<f32>, AgentError>,
        low_policy: impl Fn(&[f32]) -> Result<Vec<f32>, AgentError>,
        rng: &mut impl Rng,
    ) -> Result<usize, AgentError> {
        let Segment {
            interval: h,
            obs_dim: od,
            action_dim: ad,
        } = self.segment;
        let (rows, c) = (batch.len(), self.candidates);
        if rows == 0 {
            return Ok(0);
        }
        let sd = batch.action.len() / rows; // subgoal dimension
        let high_obs_dim = batch.obs.len() / rows;
        let width = self.segment.width();
        let z_start = phi_c(&states_of(&batch.obs, high_obs_dim, od))?;
        let z_end = phi_c(&states_of(&batch.next_obs, high_obs_dim, od))?;
        let segment_states: Vec<f32> = batch
            .extra
            .chunks(width)
            .flat_map(|packed| self.segment.unpack(packed).1)
            .copied()
            .collect();
        let z_segment = phi_c(&segment_states)?;

        // Candidates per row: stored, displacement, draws around the displacement.
        let spread = Normal::new(0.0, self.range / 2.0).expect("a positive range");
        let mut candidates = Vec::with_capacity(rows * c * sd);
        for row in 0..rows {
            let displacement: Vec<f32> = (0..sd)
                .map(|d| z_end[row * sd + d] - z_start[row * sd + d])
                .collect();
            candidates.extend_from_slice(&batch.action[row * sd..(row + 1) * sd]);
            candidates.extend(
                displacement
                    .iter()
                    .map(|v| v.clamp(-self.range, self.range)),
            );
            for _ in 2..c {
                candidates.extend(
                    displacement
                        .iter()
                        .map(|v| (v + spread.sample(rng)).clamp(-self.range, self.range)),
                );
            }
        }

        // Low-level inputs [s_{t+i} | sg_i(g)] for every row, candidate and step.
        let mut inputs = Vec::with_capacity(rows * c * h * (od + sd));
        for row in 0..rows {
            let (_, states, _) = self.segment.unpack(&batch.extra[row * width..][..width]);
            for cand in 0..c {
                let g = &candidates[(row * c + cand) * sd..][..sd];
                for i in 0..h {
                    inputs.extend_from_slice(&states[i * od..(i + 1) * od]);
                    // The candidate stepped from the segment's start to its i-th state.
                    let z_i = &z_segment[(row * h + i) * sd..][..sd];
                    let at = inputs.len();
                    inputs.extend_from_slice(g);
                    subgoal_space::advance(&mut inputs[at..], &z_start[row * sd..][..sd], z_i);
                }
            }
        }
        subgoal_space::low_level_view(&mut inputs, od + sd, self.low_sees_xy);
        let predicted = low_policy(&inputs)?;

        let mut changed = 0;
        for row in 0..rows {
            let (k, _, actions) = self.segment.unpack(&batch.extra[row * width..][..width]);
            let log_likelihood = |cand: usize| -> f32 {
                let base = (row * c + cand) * h * ad;
                let squared: f32 = (0..k * ad)
                    .map(|j| {
                        let scale = self.low_bounds.scale[j % ad];
                        ((actions[j] - predicted[base + j]) / scale).powi(2)
                    })
                    .sum();
                -0.5 * squared
            };
            // The stored subgoal wins ties, so an unchanged policy keeps it.
            let scores: Vec<f32> = (0..c).map(log_likelihood).collect();
            let best = (1..c).fold(0, |best, cand| {
                if scores[cand] > scores[best] {
                    cand
                } else {
                    best
                }
            });
            if best != 0 {
                let src = &candidates[(row * c + best) * sd..][..sd];
                batch.action[row * sd..(row + 1) * sd].copy_from_slice(src);
                changed += 1;
            }
        }
        Ok(changed)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::replay::{ReplayBuffer, ReplaySpec, Transition};
    use rand::SeedableRng;
    use rand::rngs::StdRng;

    const SEGMENT: Segment = Segment {
        interval: 4,
        obs_dim: 2,
        action_dim: 2,
    };

    /// phi_c is the identity on 2-d states.
    fn identity(rows: &[f32]) -> Result<Vec<f32>, AgentError> {
        Ok(rows.to_vec())
    }

    /// A low-level policy that heads for its subgoal: a = clip(sg / 10).
    fn seek(inputs: &[f32]) -> Result<Vec<f32>, AgentError> {
        Ok(inputs
            .chunks(4)
            .flat_map(|row| [row[2] / 10.0, row[3] / 10.0])
            .map(|a| a.clamp(-1.0, 1.0))
            .collect())
    }

    /// A high-level replay holding one segment from (0, 0) along `path` (k = path.len() - 1
    /// steps), whose actions `seek` took under `true_subgoal`, stored with `stored_subgoal`.
    fn replay_with(path: &[[f32; 2]], true_subgoal: [f32; 2], stored_subgoal: [f32; 2]) -> Batch {
        let k = path.len() - 1;
        let states: Vec<f32> = path[..k].iter().flatten().copied().collect();
        let actions: Vec<f32> = path[..k]
            .iter()
            .flat_map(|s| {
                let sg = [
                    true_subgoal[0] + path[0][0] - s[0],
                    true_subgoal[1] + path[0][1] - s[1],
                ];
                seek(&[s[0], s[1], sg[0], sg[1]]).unwrap()
            })
            .collect();
        let mut extra = Vec::new();
        SEGMENT.pack(&states, &actions, &mut extra);
        let spec = ReplaySpec {
            obs_dim: 4,
            action_dim: 2,
            extra_dim: SEGMENT.width(),
            capacity: 4,
        };
        let mut replay = ReplayBuffer::new(spec);
        let goal = [9.0, 9.0];
        let with_goal = |s: [f32; 2]| [s[0], s[1], goal[0], goal[1]];
        replay.push(&Transition {
            obs: &with_goal(path[0]),
            action: &stored_subgoal,
            reward: 0.0,
            next_obs: &with_goal(path[k]),
            done: false,
            extra: &extra,
        });
        let mut batch = Batch::new(&spec);
        replay.gather_into(&[0], &mut batch);
        batch
    }

    fn correction(candidates: usize) -> OffPolicyCorrection {
        OffPolicyCorrection::new(
            SEGMENT,
            candidates,
            10.0,
            ActionBounds::symmetric(2, 1.0),
            true,
        )
    }

    #[test]
    fn packing_pads_short_segments_and_unpacks_them() {
        let mut packed = Vec::new();
        SEGMENT.pack(&[1.0, 2.0, 3.0, 4.0], &[0.1, 0.2, 0.3, 0.4], &mut packed);
        assert_eq!(packed.len(), SEGMENT.width());
        let (k, states, actions) = SEGMENT.unpack(&packed);
        assert_eq!(k, 2);
        assert_eq!(states, &[1.0, 2.0, 3.0, 4.0, 0.0, 0.0, 0.0, 0.0]);
        assert_eq!(actions, &[0.1, 0.2, 0.3, 0.4, 0.0, 0.0, 0.0, 0.0]);
    }

    #[test]
    fn a_stale_subgoal_is_replaced_by_the_one_the_actions_reveal() {
        // The low level went right 1 per step under subgoal (4, 0) = the displacement; the
        // replay says it was told (-5, 7).
        let path = [[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [3.0, 0.0], [4.0, 0.0]];
        let mut batch = replay_with(&path, [4.0, 0.0], [-5.0, 7.0]);
        let changed = correction(2)
            .relabel(&mut batch, identity, seek, &mut StdRng::seed_from_u64(0))
            .unwrap();
        assert_eq!(changed, 1);
        assert_eq!(batch.action, vec![4.0, 0.0]);
    }

    #[test]
    fn the_stored_subgoal_stays_when_it_explains_the_actions_best() {
        // Stored (6, 1) is the truth; the displacement (4, 0) and the draws explain less.
        let path = [[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [3.0, 0.0], [4.0, 0.0]];
        let mut batch = replay_with(&path, [6.0, 1.0], [6.0, 1.0]);
        let changed = correction(10)
            .relabel(&mut batch, identity, seek, &mut StdRng::seed_from_u64(0))
            .unwrap();
        assert_eq!(changed, 0);
        assert_eq!(batch.action, vec![6.0, 1.0]);
    }

    #[test]
    fn only_the_segments_own_steps_count() {
        // A 2-step segment (padded to 4): the padding's zero actions must not pull the choice
        // towards a zero subgoal.
        // Counting the padding, the stored (0, 1) would score -0.10 against the truth's -0.16.
        let path = [[0.0, 0.0], [0.0, 2.0], [0.0, 4.0]];
        let mut batch = replay_with(&path, [0.0, 4.0], [0.0, 1.0]);
        correction(2)
            .relabel(&mut batch, identity, seek, &mut StdRng::seed_from_u64(0))
            .unwrap();
        assert_eq!(batch.action, vec![0.0, 4.0]);
    }
}
