//! HRAC: a fixed subgoal space (the robot's xy) and an adjacency network trained every
//! `adjacency.update_every_episodes` on the explored cells, whose distance beyond `k` steps
//! of `phi(s)` penalises the high level's subgoals.

pub mod adjacency;

use adjacency::Adjacency;
use csr_config::Config;

use super::{Method, MethodLearner, MethodRound, RoundTrigger, Shared};
use crate::AgentError;
use crate::assembly::Episode;
use crate::device::Backend;
use crate::td3::SubgoalActorTerm;
use crate::trainer::subgoal_learner::SubgoalRound;
use crate::trainer::{Learned, state_files};

/// HRAC: the shared machinery with the robot's xy as its subgoal space and its adjacency
/// network on the learner.
pub(crate) struct Hrac;

impl Method for Hrac {
    fn learner(
        &self,
        config: &Config,
        dim: usize,
        backend: Backend,
        seed: u64,
    ) -> Option<Box<dyn MethodLearner>> {
        Some(Box::new(new(config, dim, backend, seed)))
    }
}

/// HRAC's adjacency network and graph over a subgoal space of `dim` coordinates.
fn new(config: &Config, dim: usize, backend: Backend, seed: u64) -> Adjacency {
    let interval = config.hierarchy.subgoal_interval;
    Adjacency::new(&config.adjacency, dim, interval, backend, seed + 6)
}

impl MethodLearner for Adjacency {
    fn saved_as(&self) -> (&'static str, Learned) {
        (state_files::ADJACENCY, Learned::Yes)
    }

    fn add_episode(
        &mut self,
        _: &Episode,
        z: &[f32],
        _: usize,
        _: &Config,
    ) -> Result<(), AgentError> {
        Adjacency::add_episode(self, z)
    }

    /// Every `adjacency.update_every_episodes`, `adjacency.updates_per_round` steps on its loss
    /// over pairs of the explored cells.
    fn train(
        &mut self,
        shared: Shared<'_>,
        when: RoundTrigger,
        round: &mut SubgoalRound,
    ) -> Result<MethodRound, AgentError> {
        if !when
            .episodes
            .is_multiple_of(shared.config.adjacency.update_every_episodes)
        {
            return Ok(MethodRound::default());
        }
        if let Some(trained) = self.update(shared.rng)? {
            round.losses.push(("adjacency_loss", trained.loss));
            round
                .losses
                .push(("adjacency_adjacent_fraction", trained.adjacent_fraction));
        }
        let graph = self.graph();
        round.diagnostics.extend([
            ("adjacency_cells", graph.cells() as f32),
            ("adjacency_edges", graph.edges() as f32),
        ]);
        Ok(MethodRound {
            ran: true,
            subgoal_map_changed: false,
        })
    }

    /// Subgoals the network puts beyond `k` steps of `phi(s)` cost the actor, once it has
    /// been trained.
    fn actor_term(&self) -> Option<(&'static str, SubgoalActorTerm<'_>)> {
        let term: SubgoalActorTerm<'_> = Box::new(|z, subgoals| self.penalty(z, subgoals));
        self.trained().then_some(("high_adjacency_penalty", term))
    }

    fn learner_networks(&self) -> Result<Vec<(&'static str, Vec<u8>)>, AgentError> {
        Ok(vec![(crate::networks::ADJACENCY, self.network_bytes()?)])
    }

    #[cfg(test)]
    fn as_any(&self) -> &dyn std::any::Any {
        self
    }
}
