//! The csr actor process: runs episodes of a MuJoCo task with the newest bundle the learner
//! has broadcast, and publishes them over Zenoh (Algorithm 1, lines 4-15, on one process of
//! many). The episode itself is the algorithm's [`csr_agent::rollout::run_episode`], with the
//! [`csr_agent::policies::Policies`] of a bundle.
//!
//! # Brief overview
//! - [`node::run`]: the process: join the run (config and shapes from the learner, a
//!   liveliness token, the latest bundle at once), then episodes within the learner's credit,
//!   never blocked on the network between steps; evaluation on request; stats per episode.
#![deny(missing_docs)]

mod error;
pub mod node;

pub use error::ActorError;
pub use node::{ActorOptions, ActorSummary, run};
