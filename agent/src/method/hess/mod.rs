//! HESS: LESSON's slowness space with a stability term on a schedule, and active exploration:
//! the novelty of the explored cells (refreshed every `hess.novelty_every_episodes` and after
//! each representation round), the potential of missed subgoals, and the scored candidates
//! the actors explore toward.

pub mod active_exploration;
mod exploration;

pub use exploration::{CandidateExploration, Candidates};

use active_exploration::ActiveExploration;
use csr_config::Config;
use csr_protocol::Bundle;

use super::{Method, MethodLearner, MethodRound, RoundTrigger, Shared};
use crate::AgentError;
use crate::assembly::Episode;
use crate::device::Backend;
use crate::diagnostics::distance_left;
use crate::exploration::Exploration;
use crate::trainer::subgoal_learner::SubgoalRound;
use crate::trainer::{Learned, state_files};

/// Rows per encoder pass of the novelty refresh.
const NOVELTY_CHUNK: usize = 8192;

/// HESS: the shared machinery with LESSON's slowness space, a stability schedule, and active
/// exploration: its learner scores candidates, its actors explore toward them.
pub(crate) struct Hess;

impl Method for Hess {
    fn learner(
        &self,
        config: &Config,
        dim: usize,
        _backend: Backend,
        _seed: u64,
    ) -> Option<Box<dyn MethodLearner>> {
        Some(Box::new(new(config, dim)))
    }

    /// The lowest-scored of the bundle's candidates within `hess.candidate_distance`.
    fn exploration(&self, config: &Config, bundle: &Bundle) -> Box<dyn Exploration> {
        Box::new(CandidateExploration::new(
            Candidates::from_wire(&bundle.candidates),
            config.hess.candidate_distance,
            config.hierarchy.subgoal_range,
        ))
    }
}

/// HESS's novelty, potential and exploration probability over a subgoal space of `dim`
/// coordinates.
fn new(config: &Config, dim: usize) -> ActiveExploration {
    let e = &config.exploration;
    ActiveExploration::new(dim, e.count_cell_size, config.hess.success_window_episodes)
}

impl MethodLearner for ActiveExploration {
    fn saved_as(&self) -> (&'static str, Learned) {
        (state_files::ACTIVE_EXPLORATION, Learned::No)
    }

    /// The episode's outcome, and each exploring decision charged the distance its subgoal
    /// was missed by.
    fn add_episode(
        &mut self,
        episode: &Episode,
        z: &[f32],
        dim: usize,
        config: &Config,
    ) -> Result<(), AgentError> {
        self.record_outcome(episode.success);
        record_misses(self, episode, z, dim, config.hierarchy.subgoal_interval);
        Ok(())
    }

    /// The novelty refresh every `hess.novelty_every_episodes` and after a representation
    /// round too (so that candidates and `phi` come from one map), from the first
    /// representation round on.
    fn train(
        &mut self,
        shared: Shared<'_>,
        when: RoundTrigger,
        round: &mut SubgoalRound,
    ) -> Result<MethodRound, AgentError> {
        let every = shared.config.hess.novelty_every_episodes;
        let refresh = when.episodes.is_multiple_of(every) || when.representation_updated;
        if !refresh || shared.representation.updates() == 0 {
            return Ok(MethodRound::default());
        }
        if !refresh_novelty(self, &shared)? {
            return Ok(MethodRound::default());
        }
        round.diagnostics.extend([
            ("hess_cells", self.cells() as f32),
            ("hess_probability", self.probability()),
            ("hess_potential", self.total_potential()),
        ]);
        Ok(MethodRound {
            ran: true,
            subgoal_map_changed: false,
        })
    }

    /// `representation.stb_coef` until `hess.late_stability_after_episodes`, then
    /// `hess.late_stb_coef`.
    fn stability_coef(&self, episodes: u64, config: &Config) -> Option<f32> {
        let hess = &config.hess;
        Some(if episodes > hess.late_stability_after_episodes {
            hess.late_stb_coef
        } else {
            config.representation.stb_coef
        })
    }

    /// The potential and the push count after `hess.potential_after_episodes` (at most
    /// [`csr_protocol::MAX_SUBGOAL_CANDIDATES`], the lowest-scored, so a bundle stays valid).
    fn candidates(&self, episodes: u64, config: &Config) -> csr_protocol::SubgoalCandidates {
        let hess = &config.hess;
        let late = episodes > hess.potential_after_episodes;
        let (points, scores) = ActiveExploration::candidates(
            self,
            late.then_some(hess.potential_coef),
            csr_protocol::MAX_SUBGOAL_CANDIDATES,
        );
        csr_protocol::SubgoalCandidates {
            points,
            scores,
            probability: self.probability(),
            push: if late { hess.push } else { 0.0 },
        }
    }

    #[cfg(test)]
    fn as_any(&self) -> &dyn std::any::Any {
        self
    }
}

/// The novelty of every cell from the stored episodes' states at their high-level decision
/// points `s_H, s_2H, ...` under the current `phi` (as HESS's exploration starts after its
/// first `phi` round). False when no stored episode has a decision point after its start yet.
fn refresh_novelty(
    active: &mut ActiveExploration,
    shared: &Shared<'_>,
) -> Result<bool, AgentError> {
    let config = shared.config;
    let (interval, obs_dim) = (config.hierarchy.subgoal_interval, shared.obs_dim);
    let store = shared.store;
    let (mut rows, mut ends) = (Vec::new(), Vec::with_capacity(store.len()));
    for episode in store.episodes() {
        let states = episode.observations.len() / obs_dim;
        for t in (interval..states).step_by(interval) {
            rows.extend_from_slice(&episode.observations[t * obs_dim..(t + 1) * obs_dim]);
        }
        ends.push(rows.len() / obs_dim);
    }
    if rows.is_empty() {
        return Ok(false);
    }
    // A few large passes over all of them (as many rows as the visit counts' re-embedding
    // takes at once), then each episode's rows. HESS reads `phi` as it is.
    let dim = config.subgoal_dim();
    let encoder = shared.representation.subgoal_encoder();
    let mut z = Vec::with_capacity(rows.len() / obs_dim * dim);
    for chunk in rows.chunks(NOVELTY_CHUNK * obs_dim) {
        z.extend(encoder.encode(chunk)?);
    }
    let mut start = 0;
    let per_episode = ends.into_iter().map(|end| {
        let episode = &z[start * dim..end * dim];
        start = end;
        episode
    });
    active.refresh_novelty(per_episode, shared.counts, config.hess.novelty_discount);
    Ok(true)
}

/// Charges each exploring decision of `episode` (one with a candidate) the distance
/// `||phi(s_t) + sg_t - phi(s_{t+H})||` its subgoal was missed by, `H` steps later or at the
/// episode's end, to its candidate's cell. `z` is `phi` of every state of the episode,
/// row-major `[T + 1, dim]`.
fn record_misses(
    active: &mut ActiveExploration,
    episode: &Episode,
    z: &[f32],
    dim: usize,
    interval: usize,
) {
    let steps = episode.steps();
    for decision in episode.high_level.iter() {
        if decision.candidate.is_empty() {
            continue;
        }
        let t = decision.step as usize;
        let end = (t + interval).min(steps);
        let missed = distance_left(z, dim, t, end, &decision.action);
        active.record_miss(&decision.candidate, missed);
    }
}
