//! `csr eval`: replays the evaluation protocol (section V-B) on a checkpoint, locally: the
//! deterministic policies on the task's evaluation goal, no exploration.

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;
use csr_actor::node::evaluate;
use csr_actor::policies::Policies;
use csr_protocol::EvalRequest;
use csr_tasks::TaskOptions;
use rand::SeedableRng;
use rand::rngs::StdRng;

use crate::CliError;

/// Flags of `csr eval`.
#[derive(Debug, Args)]
pub struct EvalArgs {
    /// A run folder (or its `checkpoint/` folder).
    #[arg(long)]
    checkpoint: PathBuf,
    /// Evaluation episodes (paper: 10).
    #[arg(long, default_value_t = 10)]
    episodes: u32,
    /// Seed of the evaluation episodes.
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

/// Runs `csr eval`.
pub fn run(args: EvalArgs) -> Result<(), CliError> {
    let config = csr_learner::checkpoint::load_config(&args.checkpoint)
        .map_err(|e| CliError::Usage(e.into()))?;
    let shapes = csr_learner::run_shapes(&config).map_err(|e| CliError::Usage(e.into()))?;
    let bundle = csr_learner::checkpoint::load_bundle(
        &args.checkpoint,
        shapes,
        config.exploration.count_cell_size,
    )
    .map_err(|e| CliError::Usage(e.into()))?;
    let mut policies =
        Policies::from_bundle(&config, &bundle).context("loading the checkpoint's networks")?;
    let mut task = csr_tasks::make(
        &config.task.name,
        TaskOptions {
            distractors: config.task.distractors,
            ..TaskOptions::default()
        },
    )
    .context("building the task")?;
    let request = EvalRequest {
        id: args.seed,
        policy_version: bundle.version,
        episodes: args.episodes,
        goal: None,
    };
    let mut rng = StdRng::seed_from_u64(args.seed);
    let result = evaluate(
        &mut task,
        &mut policies,
        &config,
        "eval",
        &request,
        &mut rng,
    )
    .context("running evaluation episodes")?;
    let mean_return = result.returns.iter().sum::<f32>() / result.returns.len().max(1) as f32;
    println!(
        "{}: policy version {}, {} / {} episodes reached the goal (success rate {:.2}), mean return {:.3}",
        config.task.name,
        result.policy_version,
        result.successes,
        result.episodes,
        f64::from(result.successes) / f64::from(result.episodes.max(1)),
        mean_return
    );
    Ok(())
}
