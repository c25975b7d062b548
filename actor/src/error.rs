//! The actor's error type.

/// What can stop an actor.
#[derive(Debug, thiserror::Error)]
pub enum ActorError {
    /// Transport or wire-format failure.
    #[error(transparent)]
    Protocol(#[from] csr_protocol::ProtocolError),
    /// The run config sent by the learner is invalid.
    #[error(transparent)]
    Config(#[from] csr_config::ConfigError),
    /// The task could not be built or stepped.
    #[error(transparent)]
    Task(#[from] csr_tasks::TaskError),
    /// Weights of a bundle do not fit the networks.
    #[error(transparent)]
    Agent(#[from] csr_agent::AgentError),
    /// The async runtime could not start.
    #[error("cannot start the async runtime: {0}")]
    Runtime(#[from] std::io::Error),
}
