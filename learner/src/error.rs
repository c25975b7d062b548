//! The learner's error type.

/// What can stop the learner.
#[derive(Debug, thiserror::Error)]
pub enum LearnerError {
    /// Transport or wire-format failure.
    #[error(transparent)]
    Protocol(#[from] csr_protocol::ProtocolError),
    /// The task the config names could not be built.
    #[error(transparent)]
    Task(#[from] csr_tasks::TaskError),
    /// A network update or serialisation failed.
    #[error(transparent)]
    Agent(#[from] csr_agent::AgentError),
    /// A checkpoint could not be written.
    #[error(transparent)]
    Checkpoint(#[from] crate::checkpoint::CheckpointError),
    /// The checkpoint to resume from is missing, of another format, damaged, or does not fit
    /// its own config: bad input, nothing was started.
    #[error("cannot resume: {0}")]
    Resume(crate::checkpoint::CheckpointError),
    /// A loss went NaN or infinite in `rounds` rounds, each rolled back, with no good state
    /// between them (`learner.max_non_finite_rounds`): training stopped before the weights of
    /// the last were broadcast or checkpointed, so the last checkpoint holds good weights.
    #[error(
        "losses/{term} is {value} after {env_steps} env steps: {rounds} rounds in a row with a \
         non-finite loss (learner.max_non_finite_rounds), each rolled back: training stopped; \
         the last checkpoint (if any) holds good weights"
    )]
    NonFiniteLoss {
        /// The loss's metric name.
        term: &'static str,
        /// Its value.
        value: f32,
        /// Env steps taken when it happened.
        env_steps: u64,
        /// Rounds with a non-finite loss since the last good state.
        rounds: u32,
    },
    /// Metrics could not be written, or the async runtime could not start.
    #[error("i/o: {0}")]
    Io(#[from] std::io::Error),
}
