//! The csr learner process: receives actors' episode chunks over Zenoh, hands them to the
//! algorithm's [`csr_agent::trainer::Trainer`] (replay, both levels' TD3, the representation
//! and RND of Algorithm 1, lines 16-22), and broadcasts its weights back.
//!
//! # Brief overview
//!
//! - [`node::run`]: the process: a transport task turns Zenoh traffic into events, a runner
//!   owns the roster, the schedules (evaluation, checkpoint), the recorder and the trainer;
//!   it serves the run's config and the latest bundle, trains, broadcasts, grants credit,
//!   evaluates, checkpoints.
//! - [`intake`]: what the learner refuses of an actor's chunks beyond the wire checks.
//! - [`credits::CreditBoard`]: each actor's credit, published by a task off the loop.
//! - [`metrics::Metrics`] (CSV and TensorBoard), [`progress::Progress`] (terminal),
//!   [`checkpoint`] (every network's weights and the resolved config).
#![deny(missing_docs)]

pub mod checkpoint;
pub mod credits;
mod error;
pub mod intake;
pub mod metrics;
pub mod node;
pub mod progress;

pub use error::LearnerError;
pub use node::{LearnerOptions, LearnerSummary, run, run_shapes};
