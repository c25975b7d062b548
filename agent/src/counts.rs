//! Visit counts over the causal (subgoal) space and the count-based subgoal of eq. (13)
//! (section IV-C.2).
//!
//! The causal space is cut into axis-aligned cubic cells of edge `count_cell_size` (Table II:
//! 1); cell `k` along an axis covers `[k * size, (k + 1) * size)`. Counts are `f32` so that the
//! [`CountStaleness::Decay`] policy can scale them; recording adds exactly 1.
//!
//! # When phi_c changes
//! A representation update moves every state to a new place in the causal space, so counts
//! recorded under the old phi_c sit in the wrong cells. Two policies, picked by
//! `exploration.count_staleness`, are applied by [`VisitCounts::refresh`]:
//! - [`CountStaleness::ReEmbed`] (the default): clear the grid and re-record the re-embedded
//!   visited states of the learner's episode store. The counts are then exactly what the new
//!   phi_c would have counted on those states, so eq. (13) compares novelty in the space the
//!   high level now acts in. Its costs: one phi_c pass over the store every
//!   `update_every_episodes` episodes, and visits older than the store's window are forgotten.
//! - [`CountStaleness::Decay`]: keep the cells and multiply every count by `count_decay`. It is
//!   cheap and needs no stored states, but the surviving counts still describe the old map;
//!   it only shortens their memory. It exists for comparison and for runs without a store.

use std::collections::HashMap;

use csr_config::CountStaleness;
use rand::Rng;
use serde::{Deserialize, Serialize};

/// Counts below this after a decay are dropped, so the map does not grow without bound.
const NEGLIGIBLE_COUNT: f32 = 1e-3;

/// Index of a grid cell: one integer per causal dimension.
pub type Cell = Vec<i32>;

/// Visit counts of the cells of the causal space, plain data: what the learner broadcasts to
/// actors, what actors send back to be merged, and what a checkpoint keeps.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CountSnapshot {
    /// Causal dimension of every cell.
    pub dim: usize,
    /// Cell edge length.
    pub cell_size: f32,
    /// Every cell with a non-zero count, sorted by cell.
    pub cells: Vec<(Cell, f32)>,
}

/// A subgoal chosen by eq. (13).
#[derive(Debug, Clone, PartialEq)]
pub struct CountSubgoal {
    /// The least-visited cell within `d_g` (the `sg_{t,v}` of eq. 13 is its centre).
    pub cell: Cell,
    /// The absolute subgoal `sg_t = phi_c(s_t) + delta * (sg_{t,v} - phi_c(s_t))`.
    pub target: Vec<f32>,
    /// The same subgoal relative to the current state: `sg_t - phi_c(s_t)`, the form the
    /// high-level policy emits (relative subgoals). Not clipped to `hierarchy.subgoal_range`.
    pub offset: Vec<f32>,
}

/// The cell of edge `cell_size` that contains `z`: `floor(z / cell_size)` per coordinate (the
/// grid of the visit counts and of HESS's novelty and potential).
pub fn cell_of(z: &[f32], cell_size: f32) -> Cell {
    z.iter().map(|&x| (x / cell_size).floor() as i32).collect()
}

/// Scales `offset` down along its direction until every coordinate lies in `[-range, range]`
/// (`exploration.count_bound = "scale"`); an offset already inside is left as it is.
pub fn scale_into_box(offset: &mut [f32], range: f32) {
    let largest = offset.iter().fold(0.0f32, |m, a| m.max(a.abs()));
    if largest > range {
        let factor = range / largest;
        offset.iter_mut().for_each(|a| *a *= factor);
    }
}

/// The visit counter `C` of Algorithm 1: a sparse grid over the causal space.
#[derive(Debug, Clone, PartialEq)]
pub struct VisitCounts {
    dim: usize,
    cell_size: f32,
    counts: HashMap<Cell, f32>,
}

impl VisitCounts {
    /// An empty grid over a `dim`-dimensional causal space with cells of edge `cell_size`.
    pub fn new(dim: usize, cell_size: f32) -> Self {
        assert!(dim > 0, "the causal space needs at least one dimension");
        assert!(
            cell_size.is_finite() && cell_size > 0.0,
            "cell size must be > 0, got {cell_size}"
        );
        Self {
            dim,
            cell_size,
            counts: HashMap::new(),
        }
    }

    /// Causal dimension of the grid.
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// Edge length of a cell.
    pub fn cell_size(&self) -> f32 {
        self.cell_size
    }

    /// Number of cells with a non-zero count.
    pub fn len(&self) -> usize {
        self.counts.len()
    }

    /// Whether no cell has been visited.
    pub fn is_empty(&self) -> bool {
        self.counts.is_empty()
    }

    /// Sum of all counts.
    pub fn total(&self) -> f32 {
        self.counts.values().sum()
    }

    /// The cell that contains the point `z` (length `dim`).
    pub fn cell_of(&self, z: &[f32]) -> Cell {
        assert_eq!(z.len(), self.dim, "point of the wrong causal dimension");
        cell_of(z, self.cell_size)
    }

    /// The centre of a cell.
    pub fn centre(&self, cell: &[i32]) -> Vec<f32> {
        cell.iter()
            .map(|&k| (k as f32 + 0.5) * self.cell_size)
            .collect()
    }

    /// Counts one visit of the point `z = phi_c(s)` (Algorithm 1, line 12).
    pub fn record(&mut self, z: &[f32]) {
        *self.counts.entry(self.cell_of(z)).or_insert(0.0) += 1.0;
    }

    /// Counts one visit of each row of `rows` (`[n, dim]`, row-major).
    pub fn record_rows(&mut self, rows: &[f32]) {
        assert_eq!(
            rows.len() % self.dim,
            0,
            "rows of the wrong causal dimension"
        );
        for z in rows.chunks_exact(self.dim) {
            self.record(z);
        }
    }

    /// The visit count `n(z)` of the cell that contains `z`.
    pub fn count(&self, z: &[f32]) -> f32 {
        self.count_cell(&self.cell_of(z))
    }

    /// The visit count of a cell.
    pub fn count_cell(&self, cell: &[i32]) -> f32 {
        self.counts.get(cell).copied().unwrap_or(0.0)
    }

    /// Count-based subgoal of eq. (13) from the current `z = phi_c(s_t)`.
    ///
    /// Candidates are the cells whose centre lies strictly within `distance` (`d_g`) of `z`;
    /// `sg_{t,v}` is the centre of the least-visited one, and the subgoal is extended by
    /// `extension` (`delta`): `sg_t = z + delta * (sg_{t,v} - z)`. Ties (most candidates are
    /// often unvisited) are broken uniformly at random with `rng`, so the chosen direction is
    /// not biased towards one corner of the grid. The cell containing `z` is always a
    /// candidate when `distance` exceeds half a cell diagonal; if no centre is that close, the
    /// cell containing `z` is used.
    ///
    /// With `frontier`, only cells that are visited or next to a visited one are candidates
    /// (`exploration.count_candidates = "frontier"`), all of them where there is none.
    ///
    /// The candidate scan visits `(2 * d_g / cell_size + 2)^dim` cells: 484 for the paper's
    /// 2-d space, `d_g = 10`, cells of 1 (times 3^dim count lookups with `frontier`).
    pub fn select_subgoal(
        &self,
        z: &[f32],
        distance: f32,
        extension: f32,
        frontier: bool,
        rng: &mut impl Rng,
    ) -> CountSubgoal {
        let mut best = self.least_visited(z, distance, frontier);
        if best.is_empty() && frontier {
            best = self.least_visited(z, distance, false);
        }
        let chosen = if best.is_empty() {
            self.cell_of(z)
        } else {
            best.swap_remove(rng.random_range(0..best.len()))
        };
        // (13): sg_t = phi_c(s_t) + delta * (sg_{t,v} - phi_c(s_t))
        let offset: Vec<f32> = self
            .centre(&chosen)
            .iter()
            .zip(z)
            .map(|(c, x)| extension * (c - x))
            .collect();
        let target = z.iter().zip(&offset).map(|(x, o)| x + o).collect();
        CountSubgoal {
            cell: chosen,
            target,
            offset,
        }
    }

    /// The least-visited cells whose centre lies strictly within `distance` of `z` (with
    /// `frontier`, among those visited or next to a visited cell).
    fn least_visited(&self, z: &[f32], distance: f32, frontier: bool) -> Vec<Cell> {
        let lower = self.cell_of(&z.iter().map(|x| x - distance).collect::<Vec<_>>());
        let upper = self.cell_of(&z.iter().map(|x| x + distance).collect::<Vec<_>>());
        let mut best: Vec<Cell> = Vec::new();
        let mut best_count = f32::INFINITY;
        let mut cell = lower.clone();
        loop {
            let centre = self.centre(&cell);
            let d2: f32 = centre.iter().zip(z).map(|(c, x)| (c - x) * (c - x)).sum();
            if d2 < distance * distance && (!frontier || self.borders_visited(&cell)) {
                let n = self.count_cell(&cell);
                if n < best_count {
                    best_count = n;
                    best.clear();
                }
                if n == best_count {
                    best.push(cell.clone());
                }
            }
            if !advance(&mut cell, &lower, &upper) {
                break;
            }
        }
        best
    }

    /// Whether `cell` or one of its 3^dim - 1 neighbours has a count above 0.
    fn borders_visited(&self, cell: &[i32]) -> bool {
        let lower: Cell = cell.iter().map(|c| c - 1).collect();
        let upper: Cell = cell.iter().map(|c| c + 1).collect();
        let mut near = lower.clone();
        loop {
            if self.count_cell(&near) > 0.0 {
                return true;
            }
            if !advance(&mut near, &lower, &upper) {
                return false;
            }
        }
    }

    /// Adds every count of `other` (for example an actor's visits since the last broadcast).
    ///
    /// # Panics
    /// If the two grids differ in dimension or cell size.
    pub fn merge(&mut self, other: &CountSnapshot) {
        self.check_compatible(other);
        for (cell, n) in &other.cells {
            *self.counts.entry(cell.clone()).or_insert(0.0) += n;
        }
    }

    /// The counts as plain data, sorted by cell.
    pub fn snapshot(&self) -> CountSnapshot {
        let mut cells: Vec<(Cell, f32)> = self
            .counts
            .iter()
            .map(|(cell, &n)| (cell.clone(), n))
            .collect();
        cells.sort_by(|a, b| a.0.cmp(&b.0));
        CountSnapshot {
            dim: self.dim,
            cell_size: self.cell_size,
            cells,
        }
    }

    /// Rebuilds a grid from a [`snapshot`](Self::snapshot).
    pub fn restore(snapshot: &CountSnapshot) -> Self {
        let mut counts = Self::new(snapshot.dim, snapshot.cell_size);
        counts.merge(snapshot);
        counts
    }

    /// Clears the grid and records each row of `rows` (`[n, dim]`): the
    /// [`CountStaleness::ReEmbed`] policy, given the re-embedded visited states.
    pub fn rebuild(&mut self, rows: &[f32]) {
        self.counts.clear();
        self.record_rows(rows);
    }

    /// Multiplies every count by `factor` and drops the negligible ones: the
    /// [`CountStaleness::Decay`] policy.
    pub fn decay(&mut self, factor: f32) {
        self.counts.retain(|_, n| {
            *n *= factor;
            *n >= NEGLIGIBLE_COUNT
        });
    }

    /// Applies the configured policy after phi_c changed (see the module docs).
    /// `re_embed` gives the visited states of the store embedded by the new phi_c
    /// (`[n, dim]`); it is called only for [`CountStaleness::ReEmbed`].
    pub fn refresh(
        &mut self,
        policy: CountStaleness,
        count_decay: f32,
        re_embed: impl FnOnce() -> Vec<f32>,
    ) {
        match policy {
            CountStaleness::ReEmbed => self.rebuild(&re_embed()),
            CountStaleness::Decay => self.decay(count_decay),
        }
    }

    fn check_compatible(&self, other: &CountSnapshot) {
        assert_eq!(other.dim, self.dim, "count grids of different dimensions");
        assert_eq!(
            other.cell_size, self.cell_size,
            "count grids of different cell sizes"
        );
    }
}

/// Steps `cell` to the next cell of the box `[lower, upper]` (odometer order); false when the
/// box is exhausted.
fn advance(cell: &mut [i32], lower: &[i32], upper: &[i32]) -> bool {
    for axis in 0..cell.len() {
        if cell[axis] < upper[axis] {
            cell[axis] += 1;
            return true;
        }
        cell[axis] = lower[axis];
    }
    false
}
