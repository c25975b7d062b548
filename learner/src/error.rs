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
    /// Metrics could not be written, or the async runtime could not start.
    #[error("i/o: {0}")]
    Io(#[from] std::io::Error),
}
