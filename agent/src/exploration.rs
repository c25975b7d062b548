//! How a two-level method's high level explores on an actor (issue 14's exploration seam):
//! at a training decision it asks its method's [`Exploration`] rule with the rule's
//! probability, and `pi_h` otherwise.
//!
//! - [`CountExploration`]: CSR's count-based subgoal of eq. (13) (section IV-C.2), over the
//!   visit counts of the bundle, which the actor also adds its own visits to.
//! - [`CandidateExploration`]: HESS's lowest-scored candidate in reach, pushed outward
//!   ([`crate::active_exploration`]), from the scored candidates of the bundle.
//! - [`NoExploration`]: LESSON's and HRAC's high level, which explores by its action noise
//!   alone.
//!
//! What each rule needs from the learner comes in the bundle; [`for_method`] builds the run's
//! rule from it, the one place that maps a config to its rule.

use csr_config::{Config, CountBound, CountCandidates};
use rand::rngs::StdRng;

use crate::active_exploration;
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

/// The exploration rule of `config`'s method, with what the learner sent for it: the visit
/// counts (CSR with `exploration.count` on) or the scored candidates (HESS).
pub fn for_method(
    config: &Config,
    counts: &CountSnapshot,
    candidates: Candidates,
) -> Box<dyn Exploration> {
    let exploration = &config.exploration;
    if exploration.count {
        Box::new(CountExploration {
            counts: VisitCounts::restore(counts),
            probability: exploration.count_probability,
            distance: exploration.count_distance,
            extension: exploration.count_extension,
            frontier: exploration.count_candidates == CountCandidates::Frontier,
            scale_into: (exploration.count_bound == CountBound::Scale)
                .then_some(config.hierarchy.subgoal_range),
        })
    } else if config.method == csr_config::Method::Hess {
        Box::new(CandidateExploration {
            candidates,
            distance: config.hess.candidate_distance,
            range: config.hierarchy.subgoal_range,
        })
    } else {
        Box::new(NoExploration)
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

/// HESS's scored candidates as a bundle carries them.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Candidates {
    /// Row-major points of the subgoal space.
    pub points: Vec<f32>,
    /// One score per point, lower first.
    pub scores: Vec<f32>,
    /// The probability of exploring at a decision.
    pub probability: f32,
    /// How much further out than the candidate the subgoal aims.
    pub push: f32,
}

/// HESS: with its probability, the lowest-scored candidate within `hess.candidate_distance`,
/// pushed out and scaled into the subgoal bound's box.
pub struct CandidateExploration {
    candidates: Candidates,
    distance: f32,
    range: f32,
}

impl Exploration for CandidateExploration {
    fn probability(&self) -> Option<f32> {
        (!self.candidates.scores.is_empty()).then_some(self.candidates.probability)
    }

    fn propose(&self, z: &[f32], _rng: &mut StdRng) -> Option<Exploring> {
        let c = &self.candidates;
        let aim = active_exploration::choose(&c.points, &c.scores, z, self.distance, c.push)?;
        let mut offset = aim.offset;
        scale_into_box(&mut offset, self.range);
        Some(Exploring {
            offset,
            candidate: aim.candidate,
        })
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

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn config(text: &str) -> Config {
        Config::from_toml_str(&format!("version = 1\n{text}"), "test.toml").unwrap()
    }

    #[test]
    fn each_method_gets_its_own_rule() {
        let counts = CountSnapshot {
            dim: 2,
            cell_size: 1.0,
            cells: vec![(vec![0, 0], 5.0)],
        };
        let mut rng = StdRng::seed_from_u64(0);
        // CSR: eq. (13) with its p, every proposal a subgoal away from the visited cell.
        let mut csr = for_method(&config(""), &counts, Candidates::default());
        assert_eq!(csr.probability(), Some(0.3));
        let proposal = csr.propose(&[0.5, 0.5], &mut rng).unwrap();
        assert!(proposal.candidate.is_empty());
        assert!(proposal.offset.iter().any(|a| a.abs() > 0.5));
        csr.record_visit(&[3.5, 3.5]);

        // LESSON: none.
        let lesson = config(
            "method = \"lesson\"\n[representation]\nrec_coef = 0.0\ndyn_coef = 0.0\n\
             nce_coef = 0.0\nstb_coef = 0.0\nslowness_coef = 1.0\n[exploration]\nrnd = false\n\
             count = false\n",
        );
        let none = for_method(&lesson, &counts, Candidates::default());
        assert_eq!(none.probability(), None);
        assert_eq!(none.propose(&[0.0, 0.0], &mut rng), None);

        // HESS: the candidates' own probability once there are candidates, scaled into the box.
        let mut hess = lesson.clone();
        hess.method = csr_config::Method::Hess;
        let candidates = Candidates {
            points: vec![6.0, 8.0],
            scores: vec![0.0],
            probability: 0.6,
            push: 5.0,
        };
        let rule = for_method(&hess, &counts, candidates.clone());
        assert_eq!(rule.probability(), Some(0.6));
        let aim = rule.propose(&[0.0, 0.0], &mut rng).unwrap();
        assert_eq!(aim.candidate, vec![6.0, 8.0]);
        // (6, 8) is 10 away, pushed to 15: (9, 12), scaled into [-10, 10]: (7.5, 10).
        assert_eq!(aim.offset, vec![7.5, 10.0]);
        let empty = for_method(&hess, &counts, Candidates::default());
        assert_eq!(empty.probability(), None, "no candidates yet: no exploring");
    }
}
