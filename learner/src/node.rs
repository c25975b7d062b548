//! The learner process: serves the run's config and the latest bundle, receives episodes,
//! trains (the [`Trainer`](csr_agent::trainer::Trainer)), broadcasts bundles, grants credit,
//! schedules evaluations, writes metrics and checkpoints, and tells the actors to stop at the
//! end.
//!
//! ```text
//!   zenoh ──► transport ──Event──► runner ──► roster, intake, trainer, evaluations,
//!     ▲       (next_event:            │         checkpoints, metrics
//!     │        hello, presence,       │
//!     └─────── chunk, stats,  ◄───────┘ bundles, credits, evaluation requests, stop
//!              eval result, tick)
//! ```
//!
//! [`transport`] turns the learner's Zenoh traffic into one [`Event`](transport::Event) at a
//! time and sends what the runner hands it; [`runner`] is synchronous and owns the rest: in
//! each turn ([`runner::Runner::turn`]) it takes the events that came, each followed by the
//! evaluation and checkpoint schedules, then grants credit.
//! [`roster`] holds who is there and the presence rules, [`evaluation`] the evaluation
//! schedule.

mod evaluation;
mod roster;
mod runner;
mod transport;

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use csr_agent::device::Backend;
use csr_config::Config;
use csr_protocol::{RunAddress, Shapes};

use crate::error::LearnerError;
use runner::Runner;

/// How a learner runs.
#[derive(Debug, Clone)]
pub struct LearnerOptions {
    /// The validated run configuration.
    pub config: Config,
    /// The run id and the endpoints to listen on (actors connect to them).
    pub address: RunAddress,
    /// Run folder: metrics, checkpoint.
    pub run_dir: PathBuf,
    /// Whether to go on from the run folder's checkpoint (`--resume`) instead of starting
    /// afresh; `config` is then the checkpoint's, with at most `total_env_steps` changed.
    pub resume: bool,
    /// Where the networks train (`--device`; actors always run on the CPU).
    pub backend: Backend,
    /// Lockstep mode (`--lockstep`): credit for one episode at a time, granted once the
    /// learner has trained on the last one and no evaluation is out, and naming the version
    /// the actor must hold ([`Credit::policy_version`](csr_protocol::Credit::policy_version)).
    /// With one actor a run is then a function of its config and seed.
    pub lockstep: bool,
}

/// What the learner did, when it stops.
#[derive(Debug, Clone, PartialEq)]
pub struct LearnerSummary {
    /// Env steps received.
    pub env_steps: u64,
    /// Episodes received.
    pub episodes: u64,
    /// Final policy version.
    pub version: u64,
    /// Success rate of the last evaluation, if one finished.
    pub last_eval_success_rate: Option<f64>,
    /// Where the final checkpoint is.
    pub checkpoint: PathBuf,
}

/// The shapes of a run: from the task the config names.
pub fn run_shapes(config: &Config) -> Result<Shapes, LearnerError> {
    let spec = csr_tasks::spec_of(&config.task)?;
    Ok(Shapes {
        task: config.task.name.clone(),
        obs_dim: spec.obs_dim,
        action_dim: spec.action_dim,
        goal_dim: spec.goal_dim,
        subgoal_dim: config.subgoal_dim(),
    })
}

/// Runs the learner until `learner.total_env_steps` (if set) or until `stop` is set; then
/// checkpoints and tells the actors to stop.
pub fn run(
    options: &LearnerOptions,
    stop: Arc<AtomicBool>,
) -> Result<LearnerSummary, LearnerError> {
    let mut runner = Runner::start(options)?;
    while !stop.load(Ordering::Relaxed) && !runner.reached_end() {
        runner.turn()?;
    }
    runner.finish()
}
