//! A method's part of the two-level learner: CSR and LESSON are the shared machinery alone
//! (the representation's objective is their difference, set by the config's coefficients);
//! HRAC, HESS and HLPS each add one [`MethodLearner`]: its state, what an episode tells it,
//! its own round, and what it puts into the high level's actor loss, the subgoal map, a
//! bundle and a checkpoint (its `learner` hook builds it).

#[cfg(test)]
use std::any::Any;

use crate::AgentError;
use crate::counts::VisitCounts;
use crate::episodes::EpisodeStore;
use crate::representation::Representation;
use crate::state::{Persisted, TrainingRng};
use crate::subgoal_space::SubgoalEncoder;
use crate::td3::SubgoalActorTerm;
use csr_config::Config;

use crate::assembly::Episode;
use crate::trainer::Learned;
use crate::trainer::subgoal_learner::SubgoalRound;

/// What a method adds to the two-level learner. Each hook's default is "nothing", so a
/// method implements the ones it uses.
pub(crate) trait MethodLearner: Persisted + Send {
    /// Its file in a checkpoint ([`crate::trainer::state_files`]), and whether an update round changes
    /// it or only the data does.
    fn saved_as(&self) -> (&'static str, Learned);

    /// A finished episode, with `z`, the subgoal coordinates of each of its states
    /// (row-major `[T + 1, dim]`).
    fn add_episode(
        &mut self,
        _episode: &Episode,
        _z: &[f32],
        _dim: usize,
        _config: &Config,
    ) -> Result<(), AgentError> {
        Ok(())
    }

    /// Called at the end of every subgoal-side round (after the representation's and RND's):
    /// its own round, where `when` (the episodes so far, whether `phi` changed) makes it due.
    fn train(
        &mut self,
        shared: Shared<'_>,
        when: RoundTrigger,
        round: &mut SubgoalRound,
    ) -> Result<MethodRound, AgentError>;

    /// The representation's stability coefficient after `episodes` episodes, where the method
    /// schedules it.
    fn stability_coef(&self, _episodes: u64, _config: &Config) -> Option<f32> {
        None
    }

    /// A term for the high level's actor loss when it has one now, with the `losses/` key
    /// its mean is reported under.
    fn actor_term(&self) -> Option<(&'static str, SubgoalActorTerm<'_>)> {
        None
    }

    /// The map from states to subgoal coordinates, given `phi_c`'s.
    fn subgoal_encoder(&self, phi: SubgoalEncoder) -> SubgoalEncoder {
        phi
    }

    /// Networks the actors run besides the shared ones, by name, after them in a bundle.
    fn bundle_networks(&self) -> Result<Vec<(&'static str, Vec<u8>)>, AgentError> {
        Ok(Vec::new())
    }

    /// Networks only the learner runs, by name, after the shared ones.
    fn learner_networks(&self) -> Result<Vec<(&'static str, Vec<u8>)>, AgentError> {
        Ok(Vec::new())
    }

    /// The scored subgoal candidates a bundle carries after `episodes` episodes.
    fn candidates(&self, _episodes: u64, _config: &Config) -> csr_protocol::SubgoalCandidates {
        csr_protocol::SubgoalCandidates::default()
    }

    /// Itself, for a test to look inside.
    #[cfg(test)]
    fn as_any(&self) -> &dyn Any;
}

/// What a method's round reads of the shared learner.
pub(crate) struct Shared<'a> {
    pub(crate) config: &'a Config,
    pub(crate) obs_dim: usize,
    pub(crate) store: &'a EpisodeStore,
    pub(crate) representation: &'a Representation,
    pub(crate) counts: &'a VisitCounts,
    pub(crate) rng: &'a mut TrainingRng,
}

/// What might make a method's round run.
#[derive(Debug, Clone, Copy)]
pub(crate) struct RoundTrigger {
    /// The episodes received so far, this round's included.
    pub(crate) episodes: u64,
    /// This round trained the representation (`phi` changed).
    pub(crate) representation_updated: bool,
}

/// What a method's round did.
#[derive(Debug, Default, Clone, Copy)]
pub(crate) struct MethodRound {
    /// It ran (and, for a method whose subgoal space is fixed, takes the representation
    /// round's place in reporting the episodes' subgoal statistics).
    pub(crate) ran: bool,
    /// It changed the map from states to subgoal coordinates, which the low level must then
    /// be handed again.
    pub(crate) subgoal_map_changed: bool,
}
