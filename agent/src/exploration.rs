//! How a two-level method's high level explores on an actor (issue 14's exploration seam):
//! at a training decision it asks its method's [`Exploration`] rule with the rule's
//! probability, and `pi_h` otherwise.
//!
//! - [`CountExploration`]: CSR's count-based subgoal of eq. (13) (section IV-C.2), over the
//!   visit counts of the bundle, which the actor also adds its own visits to.
//! - [`crate::method::hess::CandidateExploration`]: HESS's lowest-scored candidate in reach,
//!   pushed outward, from the scored candidates of the bundle.
//! - [`NoExploration`]: LESSON's and HRAC's high level, which explores by its action noise
//!   alone.
//!
//! What each rule needs from the learner comes in the bundle; the run's method builds its rule
//! from it (its `exploration` hook in [`crate::method`], [`by_counts`] by default).

use csr_config::{Config, CountBound, CountCandidates};
use csr_protocol::Bundle;
use rand::rngs::StdRng;

use crate::counts::{CountSnapshot, VisitCounts, scale_into_box};

/// A subgoal the exploration rule chose instead of `pi_h`.
#[derive(Debug, Clone, PartialEq)]
pub struct Exploring {
    /// Relative to `z = phi(s)`; the rollout still clamps it to the subgoal bound.
    pub offset: Vec<f32>,
    /// The candidate it aims from (HESS), empty for rules without one.
    pub candidate: Vec<f32>,
}

/// A high level's exploration rule on an actor.
pub trait Exploration: Send {
    /// The probability that a training decision explores; `None` when the rule has nothing
    /// to explore with (the rollout then draws no random number for it).
    fn probability(&self) -> Option<f32>;

    /// The rule's subgoal at `z = phi(s)`; `None` when it has none to offer there (then
    /// `pi_h` decides).
    fn propose(&self, z: &[f32], rng: &mut StdRng) -> Option<Exploring>;

    /// Takes note of a visit of `z` during a training episode (Algorithm 1, line 12).
    fn record_visit(&mut self, _z: &[f32]) {}
}

/// The shared rule of a two-level method: eq. (13) over the bundle's visit counts where
/// `exploration.count` is on, else none (the default of a method's `exploration` hook, [`crate::method`]).
pub fn by_counts(config: &Config, bundle: &Bundle) -> Box<dyn Exploration> {
    let exploration = &config.exploration;
    if !exploration.count {
        return Box::new(NoExploration);
    }
    let counts = counts_from_wire(&bundle.counts, bundle.shapes.subgoal_dim);
    Box::new(CountExploration {
        counts: VisitCounts::restore(&counts),
        probability: exploration.count_probability,
        distance: exploration.count_distance,
        extension: exploration.count_extension,
        frontier: exploration.count_candidates == CountCandidates::Frontier,
        scale_into: (exploration.count_bound == CountBound::Scale)
            .then_some(config.hierarchy.subgoal_range),
    })
}

/// The agent's form of the visit counts a bundle carries.
fn counts_from_wire(snapshot: &csr_protocol::CountSnapshot, dim: usize) -> CountSnapshot {
    CountSnapshot {
        dim,
        cell_size: snapshot.cell_size,
        cells: snapshot
            .coords
            .chunks_exact(dim)
            .zip(&snapshot.counts)
            .map(|(cell, &n)| (cell.to_vec(), n))
            .collect(),
    }
}

/// Eq. (13): with probability `p`, the least-visited cell within `d_g`, extended by `delta`.
pub struct CountExploration {
    counts: VisitCounts,
    probability: f32,
    distance: f32,
    extension: f32,
    /// `count_candidates = "frontier"`: only visited cells and their neighbours.
    frontier: bool,
    /// `count_bound = "scale"`: the box the offset is scaled into.
    scale_into: Option<f32>,
}

impl Exploration for CountExploration {
    fn probability(&self) -> Option<f32> {
        Some(self.probability)
    }

    fn propose(&self, z: &[f32], rng: &mut StdRng) -> Option<Exploring> {
        let mut offset = self
            .counts
            .select_subgoal(z, self.distance, self.extension, self.frontier, rng)
            .offset;
        if let Some(range) = self.scale_into {
            scale_into_box(&mut offset, range);
        }
        Some(Exploring {
            offset,
            candidate: Vec::new(),
        })
    }

    fn record_visit(&mut self, z: &[f32]) {
        self.counts.record(z);
    }
}

/// No rule: the high level explores by its action noise alone.
pub struct NoExploration;

impl Exploration for NoExploration {
    fn probability(&self) -> Option<f32> {
        None
    }

    fn propose(&self, _z: &[f32], _rng: &mut StdRng) -> Option<Exploring> {
        None
    }
}
