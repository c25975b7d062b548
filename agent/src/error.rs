//! The error type of this crate.

/// Errors of the agent crate.
#[derive(Debug, thiserror::Error)]
pub enum AgentError {
    /// Weight bytes that belong to another architecture (or are no weights at all).
    #[error("weights of architecture {found} cannot be loaded into {expected}")]
    ArchitectureMismatch {
        /// The architecture the receiver has.
        expected: String,
        /// The architecture the bytes describe.
        found: String,
    },
    /// Weight bytes that could not be decoded.
    #[error("corrupt weight bytes: {0}")]
    CorruptWeights(String),
    /// Weights that load but give NaN or infinite outputs (a diverged or forged network).
    #[error("{network} gives a non-finite output on a probe input")]
    NonFinite {
        /// Which network.
        network: &'static str,
    },
    /// Saved training state (optimiser records, counters, buffers) that could not be decoded
    /// or does not fit the component it is loaded into.
    #[error("corrupt training state: {0}")]
    CorruptState(String),
    /// A bundle of another method than this build runs, or one that lacks a network it runs.
    #[error("bundle: {0}")]
    Bundle(String),
    /// A batch or an observation whose sizes do not fit the network.
    #[error("shape mismatch: {0}")]
    Shape(String),
    /// The config names a task that cannot be built.
    #[error(transparent)]
    Task(#[from] csr_tasks::TaskError),
}
