//! HESS's exploration rule on an actor: with its probability, the lowest-scored of the
//! bundle's candidates in reach, pushed outward ([`super::active_exploration::choose`]).

use csr_protocol::SubgoalCandidates;
use rand::rngs::StdRng;

use super::active_exploration;
use crate::counts::scale_into_box;
use crate::exploration::{Exploration, Exploring};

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

impl Candidates {
    /// The agent's form of the candidates a bundle carries.
    pub fn from_wire(candidates: &SubgoalCandidates) -> Self {
        Self {
            points: candidates.points.clone(),
            scores: candidates.scores.clone(),
            probability: candidates.probability,
            push: candidates.push,
        }
    }
}

/// HESS: with its probability, the lowest-scored candidate within `hess.candidate_distance`,
/// pushed out and scaled into the subgoal bound's box.
pub struct CandidateExploration {
    candidates: Candidates,
    distance: f32,
    range: f32,
}

impl CandidateExploration {
    /// The rule over `candidates`, reaching `distance` from `phi(s)`, its subgoals scaled into
    /// the box of half-width `range`.
    pub fn new(candidates: Candidates, distance: f32, range: f32) -> Self {
        Self {
            candidates,
            distance,
            range,
        }
    }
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
