//! The csr learner: owns the replay buffers, runs the TD3, representation and RND updates of
//! Algorithm 1, and broadcasts weights to the actors.
//!
//! # Brief overview
//!
//! - [`node::run`]: the learner process: serves the run's config and the latest bundle,
//!   receives episode chunks over Zenoh, trains, broadcasts, grants credit, evaluates,
//!   checkpoints.
//! - [`trainer::Trainer`]: the learning state and the per-episode schedule (lines 16-22), with
//!   no networking: both TD3 levels, the representation, RND, visit counts, buffers; or the
//!   flat SAC and its replay (`method = "sac"`).
//! - [`intake`]: what the learner refuses of an actor's chunks beyond the wire checks;
//!   [`assembly`]: chunks back into whole episodes; [`transitions`]: episodes into the two
//!   replay buffers (or the flat SAC's one); [`hierarchy`]: the low-level batch relabelled with the current `phi_c`.
//! - [`replay::ReplayBuffer`]: a fixed-capacity ring buffer in flat column storage.
//! - [`rate_limiter::RateLimiter`]: the Reverb-style ratio of updates to env steps;
//!   [`credits::CreditBoard`]: each actor's credit, published by a task off the loop.
//! - [`metrics::Metrics`] (CSV and TensorBoard), [`progress::Progress`] (terminal),
//!   [`checkpoint`] (every network's weights and the resolved config).
#![deny(missing_docs)]

pub mod assembly;
pub mod checkpoint;
pub mod credits;
pub mod diagnostics;
mod error;
pub mod hierarchy;
pub mod intake;
pub mod intrinsic;
pub mod metrics;
pub mod node;
pub mod off_policy_correction;
pub mod progress;
pub mod rate_limiter;
pub mod replay;
pub mod rollback;
pub mod segment;
pub mod trainer;
pub mod transitions;

pub use error::LearnerError;
pub use node::{LearnerOptions, LearnerSummary, run, run_shapes};
