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
    /// A loss went NaN or infinite: training stopped before the weights were broadcast or
    /// checkpointed, so the last checkpoint is the last good state.
    #[error(
        "losses/{term} is {value} after {env_steps} env steps: training stopped; the last \
         checkpoint (if any) holds the last good weights"
    )]
    NonFiniteLoss {
        /// The loss's metric name.
        term: &'static str,
        /// Its value.
        value: f32,
        /// Env steps taken when it happened.
        env_steps: u64,
    },
    /// Metrics could not be written, or the async runtime could not start.
    #[error("i/o: {0}")]
    Io(#[from] std::io::Error),
}
