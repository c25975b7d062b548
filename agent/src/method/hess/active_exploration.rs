//! HESS's active exploration (Li et al., "Active Hierarchical Exploration with Stable Subgoal
//! Representation Learning", ICLR 2022; `method = "hess"`), as its code
//! (`algos/hier_sac.py` of SiyuanLee/HESS) computes it.
//!
//! The learner keeps, per cell of a grid over the subgoal space:
//! - **novelty**: the mean *future count* of the stored states that fall in the cell. For the
//!   states an episode reaches at its high-level decision points, `z_H, z_2H, ...`, with `n_k`
//!   the visit count of `z_kH`'s cell, the future count is `N_k = n_k + gamma N_{k+1}` (0 past
//!   the end); a cell's novelty is `(sum of its N + 1) / (number of its states + 1)`.
//!   A low novelty is a cell whose visits lead on to rarely visited places.
//! - **potential**: the running sum, over every subgoal aimed at from one of the cell's
//!   candidates, of the distance `||target - phi(s_{t+H})||` it was missed by. A high
//!   potential marks a cell that exploration has aimed at and not reached.
//!
//! It broadcasts one candidate point per cell (a stored state's `phi`) with the score
//! `novelty + potential_coef * potential` ([`ActiveExploration::candidates`]), and the
//! probability `p = 1 / (1 + exp(2x - 1))` of exploring at a decision, where `x` is the
//! training success of recent episodes (1 before there are enough of them). An exploring actor aims at the lowest-scored candidate
//! within `candidate_distance` of `phi(s)`, pushed `push` further out ([`choose`]).

use std::collections::{BTreeMap, VecDeque};

use serde::{Deserialize, Serialize};

use crate::AgentError;
use crate::counts::{Cell, VisitCounts};
use crate::state::Persisted;

/// The chosen exploration subgoal of [`choose`].
#[derive(Debug, Clone, PartialEq)]
pub struct Aim {
    /// The candidate point it aims from (before the push).
    pub candidate: Vec<f32>,
    /// The subgoal relative to `z`: `candidate + push * (candidate - z) / ||candidate - z|| - z`.
    pub offset: Vec<f32>,
}

/// The lowest-scored of the row-major `points` (`dim` numbers each) within `distance` of `z`,
/// pushed `push` further from `z`; `None` when no point is that near. Ties go to the first.
pub fn choose(points: &[f32], scores: &[f32], z: &[f32], distance: f32, push: f32) -> Option<Aim> {
    let dim = z.len();
    let best = points
        .chunks_exact(dim)
        .zip(scores)
        .filter(|(point, _)| euclidean(point, z) < distance)
        .min_by(|a, b| a.1.total_cmp(b.1))?
        .0;
    let gap = euclidean(best, z);
    let stretch = if gap > 0.0 { (gap + push) / gap } else { 1.0 };
    Some(Aim {
        candidate: best.to_vec(),
        offset: best.iter().zip(z).map(|(c, z)| (c - z) * stretch).collect(),
    })
}

fn euclidean(a: &[f32], b: &[f32]) -> f32 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y) * (x - y))
        .sum::<f32>()
        .sqrt()
}

/// `p = 1 / (1 + exp(2x - 1))` of HESS's code (`exp(1 - x) / (exp(1 - x) + exp(x))`): 0.73 at
/// training success `x` = 0, 0.5 at 0.5, 0.27 at 1.
pub fn exploration_probability(success: f32) -> f32 {
    1.0 / (1.0 + (2.0 * success - 1.0).exp())
}

/// The learner's side of HESS's exploration: novelty, potential and recent successes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ActiveExploration {
    dim: usize,
    cell_size: f32,
    window: usize,
    /// Per cell: its novelty and one stored state's `phi` in it, from the last refresh.
    novelty: BTreeMap<Cell, (f32, Vec<f32>)>,
    /// Per cell: the sum of the distances subgoals aimed from it were missed by.
    potential: BTreeMap<Cell, f32>,
    /// Success of the last `window` training episodes, oldest first.
    successes: VecDeque<bool>,
}

impl ActiveExploration {
    /// Nothing measured yet, on the grid of `cell_size` over a `dim`-dimensional subgoal space,
    /// with the success of the last `window` episodes setting the probability.
    pub fn new(dim: usize, cell_size: f32, window: usize) -> Self {
        Self {
            dim,
            cell_size,
            window,
            novelty: BTreeMap::new(),
            potential: BTreeMap::new(),
            successes: VecDeque::new(),
        }
    }

    fn cell_of(&self, z: &[f32]) -> Cell {
        crate::counts::cell_of(z, self.cell_size)
    }

    /// Recomputes every cell's novelty from `episodes` (each the row-major `phi` of one
    /// episode's states at its high-level decision points, in order) and `counts` (the visit
    /// counts under the same `phi`), with the future count's `discount`.
    pub fn refresh_novelty<'a>(
        &mut self,
        episodes: impl IntoIterator<Item = &'a [f32]>,
        counts: &VisitCounts,
        discount: f32,
    ) {
        let mut sums: BTreeMap<Cell, (f32, u32, Vec<f32>)> = BTreeMap::new();
        for rows in episodes {
            let mut future = 0.0;
            for z in rows.chunks_exact(self.dim).rev() {
                future = counts.count(z) + discount * future;
                let entry = sums
                    .entry(self.cell_of(z))
                    .or_insert_with(|| (0.0, 0, z.to_vec()));
                entry.0 += future;
                entry.1 += 1;
            }
        }
        self.novelty = sums
            .into_iter()
            .map(|(cell, (sum, n, point))| (cell, ((sum + 1.0) / (n as f32 + 1.0), point)))
            .collect();
    }

    /// Charges `missed` (how far the subgoal aimed from `candidate` was missed by) to the cell
    /// of `candidate`.
    pub fn record_miss(&mut self, candidate: &[f32], missed: f32) {
        *self.potential.entry(self.cell_of(candidate)).or_insert(0.0) += missed;
    }

    /// The cells a refresh gave a novelty (the candidates' count).
    pub fn cells(&self) -> usize {
        self.novelty.len()
    }

    /// The sum of all cells' potential.
    pub fn total_potential(&self) -> f32 {
        self.potential.values().sum()
    }

    /// The state of [`Self::state_bytes`], refused unless it is over `dim` dimensions with
    /// cells of `cell_size`; its success window becomes `window` (the last ones kept).
    pub fn from_state_bytes(
        bytes: &[u8],
        dim: usize,
        cell_size: f32,
        window: usize,
    ) -> Result<Self, crate::AgentError> {
        let mut state: Self = crate::state::decode(bytes, "active exploration state")?;
        state.window = window;
        while state.successes.len() > window {
            state.successes.pop_front();
        }
        let cells_fit = state
            .novelty
            .iter()
            .all(|(cell, (_, point))| cell.len() == dim && point.len() == dim)
            && state.potential.keys().all(|cell| cell.len() == dim);
        if (state.dim, state.cell_size) != (dim, cell_size) || !cells_fit {
            return Err(crate::AgentError::CorruptState(format!(
                "active exploration over {} dimensions with cells of {}, expected {dim} and \
                 {cell_size}",
                state.dim, state.cell_size
            )));
        }
        Ok(state)
    }

    /// Records a training episode's outcome for [`Self::probability`].
    pub fn record_outcome(&mut self, success: bool) {
        self.successes.push_back(success);
        while self.successes.len() > self.window {
            self.successes.pop_front();
        }
    }

    /// The probability of exploring at a high-level decision: 1 until `window` episodes are
    /// recorded (HESS's `count_prob` starts at 1 and is first set after its first evaluation
    /// interval), then [`exploration_probability`] of their success rate.
    pub fn probability(&self) -> f32 {
        if self.successes.len() < self.window {
            return 1.0;
        }
        let x = self.successes.iter().filter(|&&s| s).count() as f32 / self.window as f32;
        exploration_probability(x)
    }

    /// One candidate per cell of the last refresh, row-major, sorted by cell, with its score
    /// `novelty + potential_coef * potential` (`potential_coef` `None`: novelty alone); at
    /// most `limit`: where there are more, the `limit` lowest-scored, sorted by score.
    pub fn candidates(&self, potential_coef: Option<f32>, limit: usize) -> (Vec<f32>, Vec<f32>) {
        let mut scored: Vec<(f32, &Vec<f32>)> = self
            .novelty
            .iter()
            .map(|(cell, (novelty, point))| {
                let potential = self.potential.get(cell).copied().unwrap_or(0.0);
                (
                    novelty + potential_coef.map_or(0.0, |c| c * potential),
                    point,
                )
            })
            .collect();
        if scored.len() > limit {
            // Stable, so equal scores keep their cell order.
            scored.sort_by(|a, b| a.0.total_cmp(&b.0));
            scored.truncate(limit);
        }
        let points = scored.iter().flat_map(|(_, p)| p.iter().copied()).collect();
        (points, scored.into_iter().map(|(s, _)| s).collect())
    }
}

impl Persisted for ActiveExploration {
    /// Its state as bytes (checkpoints; deterministic: maps in cell order).
    fn state_bytes(&self) -> Result<Vec<u8>, AgentError> {
        crate::state::encode(self)
    }

    /// Puts back what [`Persisted::state_bytes`] wrote, refused unless it fits this one's
    /// shapes (as [`ActiveExploration::from_state_bytes`]).
    fn load_state_bytes(&mut self, bytes: &[u8]) -> Result<(), AgentError> {
        *self = Self::from_state_bytes(bytes, self.dim, self.cell_size, self.window)?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn novelty_is_the_mean_discounted_future_count_of_a_cells_states() {
        // Cells of size 1; counts: cell (0,0) 3 visits, (1,0) 1, (2,0) none.
        let mut counts = VisitCounts::new(2, 1.0);
        counts.record_rows(&[0.5, 0.5, 0.2, 0.1, 0.9, 0.9, 1.5, 0.5]);
        let mut active = ActiveExploration::new(2, 1.0, 50);
        // One episode through (0,0), (1,0), (2,0): future counts from the end, gamma 0.5:
        // N_2 = 0, N_1 = 1 + 0.5 * 0 = 1, N_0 = 3 + 0.5 * 1 = 3.5.
        let episode = [0.1, 0.1, 1.2, 0.3, 2.5, 0.5];
        active.refresh_novelty([&episode[..]], &counts, 0.5);
        let (points, scores) = active.candidates(None, 10);
        assert_eq!(points, vec![0.1, 0.1, 1.2, 0.3, 2.5, 0.5], "sorted by cell");
        // (sum + 1) / (n + 1) with n = 1 state per cell.
        assert_eq!(scores, vec![(3.5 + 1.0) / 2.0, (1.0 + 1.0) / 2.0, 0.5]);
        // Over the limit, the lowest scores stay.
        let (points, scores) = active.candidates(None, 2);
        assert_eq!((points, scores), (vec![2.5, 0.5, 1.2, 0.3], vec![0.5, 1.0]));
    }

    #[test]
    fn potential_adds_the_missed_distances_to_the_candidates_cell() {
        let counts = VisitCounts::new(2, 1.0);
        let mut active = ActiveExploration::new(2, 1.0, 50);
        active.refresh_novelty([&[0.5f32, 0.5, 3.5, 0.5][..]], &counts, 0.9);
        active.record_miss(&[3.2, 0.7], 2.0);
        active.record_miss(&[3.9, 0.1], 1.5);
        active.record_miss(&[9.0, 9.0], 4.0); // a cell with no candidate: kept, not listed
        let (_, novelty_only) = active.candidates(None, 10);
        assert_eq!(novelty_only, vec![0.5, 0.5]);
        let (_, scored) = active.candidates(Some(10.0), 10);
        assert_eq!(scored, vec![0.5, 0.5 + 10.0 * 3.5]);
    }

    #[test]
    fn the_lowest_score_within_reach_is_chosen_and_pushed_outward() {
        let points = [3.0, 4.0, 1.0, 0.0, 30.0, 0.0];
        let scores = [1.0, 2.0, 0.0];
        // (30, 0) scores lowest but lies beyond 10 of the origin.
        let aim = choose(&points, &scores, &[0.0, 0.0], 10.0, 5.0).unwrap();
        assert_eq!(aim.candidate, vec![3.0, 4.0]);
        // 5 away, pushed 5 further along the same direction: (6, 8).
        assert_eq!(aim.offset, vec![6.0, 8.0]);
        let unpushed = choose(&points, &scores, &[1.0, 1.0], 10.0, 0.0).unwrap();
        assert_eq!(unpushed.offset, vec![2.0, 3.0], "relative to z");
        assert_eq!(choose(&points, &scores, &[100.0, 0.0], 10.0, 5.0), None);
    }

    #[test]
    fn the_probability_falls_as_recent_training_success_rises() {
        let mut active = ActiveExploration::new(2, 1.0, 4);
        assert_eq!(active.probability(), 1.0, "before a whole window");
        for success in [false, false, false] {
            active.record_outcome(success);
        }
        assert_eq!(active.probability(), 1.0, "three of four");
        active.record_outcome(false);
        assert!((active.probability() - 0.7311).abs() < 1e-4, "x = 0");
        for success in [true, true, true, true] {
            active.record_outcome(success);
        }
        // Only the last 4 count: x = 1.
        assert!((active.probability() - 0.2689).abs() < 1e-4);
        assert!((exploration_probability(0.5) - 0.5).abs() < 1e-6);
        // A restored state takes the window it is given.
        let bytes = active.state_bytes().unwrap();
        let restored = ActiveExploration::from_state_bytes(&bytes, 2, 1.0, 8).unwrap();
        assert_eq!(restored.probability(), 1.0, "4 of a window of 8");
        assert!(ActiveExploration::from_state_bytes(&bytes, 3, 1.0, 4).is_err());
    }
}
