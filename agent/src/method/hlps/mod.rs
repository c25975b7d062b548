//! HLPS: LESSON's slowness space read through a GP over each episode's recent states, whose
//! kernel is trained every `hlps.gp_every_episodes` with `phi` fixed
//! ([`crate::method::hlps::gp_smoothing`]); the actors run the kernel too.

pub mod gp_smoothing;

use csr_config::Config;
use csr_protocol::Bundle;
use gp_smoothing::{GpKernel, GpTrainer};

use super::{Method, MethodLearner, MethodRound, RoundTrigger, Shared};
use crate::AgentError;
use crate::device::Backend;
use crate::networks::{self, CAUSAL_ENCODER, HIGH_ACTOR, LOW_ACTOR, RND_PREDICTOR, RND_TARGET};
use crate::subgoal_space::SubgoalEncoder;
use crate::trainer::subgoal_learner::SubgoalRound;
use crate::trainer::{Learned, Mean, state_files};

/// HLPS: the shared machinery with LESSON's slowness space read through its GP kernel, which
/// its learner trains and its bundle carries to the actors.
pub(crate) struct Hlps;

/// Every network HLPS's bundle carries: the two-level ones and its GP kernel.
const IN_BUNDLE: [&str; 6] = [
    LOW_ACTOR,
    HIGH_ACTOR,
    CAUSAL_ENCODER,
    RND_PREDICTOR,
    RND_TARGET,
    networks::SUBGOAL_GP,
];

impl Method for Hlps {
    fn bundle_networks(&self) -> &'static [&'static str] {
        &IN_BUNDLE
    }

    fn learner(
        &self,
        config: &Config,
        _dim: usize,
        _backend: Backend,
        _seed: u64,
    ) -> Option<Box<dyn MethodLearner>> {
        Some(Box::new(new(config)))
    }

    /// `phi_c` read through the bundle's kernel (refused outside `hlps`'s bounds) over each
    /// state's `hlps.window` recent ones.
    fn subgoal_encoder(
        &self,
        config: &Config,
        bundle: &Bundle,
        phi: SubgoalEncoder,
    ) -> Result<SubgoalEncoder, AgentError> {
        let bytes = bundle.network(networks::SUBGOAL_GP).ok_or_else(|| {
            AgentError::Bundle(format!("it carries no network {:?}", networks::SUBGOAL_GP))
        })?;
        let kernel = GpKernel::from_bytes(bytes)?.within(&config.hlps)?;
        Ok(phi.with_smoothing(kernel, config.hlps.window))
    }

    fn reads_recent_states(&self) -> bool {
        true
    }
}

/// HLPS's kernel at its configured start and its optimiser.
fn new(config: &Config) -> GpTrainer {
    GpTrainer::new(&config.hlps)
}

impl MethodLearner for GpTrainer {
    fn saved_as(&self) -> (&'static str, Learned) {
        (state_files::SUBGOAL_GP, Learned::Yes)
    }

    /// Every `hlps.gp_every_episodes`, `hlps.gp_updates_per_round` Adam steps on the kernel's parameters, `phi`
    /// fixed, each on `hlps.gp_batch_size` slowness triplets of the store.
    fn train(
        &mut self,
        shared: Shared<'_>,
        when: RoundTrigger,
        round: &mut SubgoalRound,
    ) -> Result<MethodRound, AgentError> {
        let due = when
            .episodes
            .is_multiple_of(shared.config.hlps.gp_every_episodes);
        if !due || shared.store.is_empty() {
            return Ok(MethodRound::default());
        }
        let config = shared.config;
        let hlps = &config.hlps;
        let offset = config.hierarchy.subgoal_interval;
        let margin = config.representation.slowness_margin;
        let mut mean = Mean::default();
        for _ in 0..hlps.gp_updates_per_round {
            let Some(triplets) =
                shared
                    .store
                    .sample_slowness(hlps.gp_batch_size, offset, shared.rng)
            else {
                break;
            };
            // s_t, s_t+1, s_t again, s_t+H: the four stacks of HLPS's GP step
            let states = [
                &triplets.states[..],
                &triplets.next_states,
                &triplets.states,
                &triplets.far_states,
            ]
            .concat();
            let phi = shared.representation.encode_causal(&states)?;
            mean.add(self.step(&states, &phi, shared.obs_dim, margin)? as f32);
        }
        mean.push_to("gp_loss", &mut round.losses);
        let kernel = self.kernel();
        round.diagnostics.extend([
            ("gp_log_signal", kernel.log_signal),
            ("gp_log_length", kernel.log_length),
            ("gp_log_noise", kernel.log_noise),
        ]);
        Ok(MethodRound {
            ran: true,
            subgoal_map_changed: true,
        })
    }

    /// `phi_c` read through the kernel over each state's recent ones.
    fn subgoal_encoder(&self, phi: SubgoalEncoder) -> SubgoalEncoder {
        phi.with_smoothing(self.kernel(), self.window())
    }

    fn bundle_networks(&self) -> Result<Vec<(&'static str, Vec<u8>)>, AgentError> {
        Ok(vec![(networks::SUBGOAL_GP, self.kernel().to_bytes()?)])
    }

    #[cfg(test)]
    fn as_any(&self) -> &dyn std::any::Any {
        self
    }
}
