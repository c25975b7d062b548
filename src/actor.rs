//! `csr actor`: one actor process; it takes its config from the learner it connects to.

use std::time::Duration;

use clap::Args;
use csr_actor::{ActorOptions, run};
use csr_protocol::RunAddress;

use crate::CliError;

/// Flags of `csr actor`.
#[derive(Debug, Args)]
pub struct ActorArgs {
    /// Zenoh endpoint of the learner, e.g. `tcp/127.0.0.1:7447`.
    #[arg(long, required = true, value_parser = csr_protocol::parse_endpoint)]
    connect: Vec<String>,
    /// Run id to join.
    #[arg(long, default_value = "main")]
    run_id: String,
    /// This actor's id, unique in the run (default: `actor-<pid>`).
    #[arg(long)]
    id: Option<String>,
    /// Steps per published chunk of an episode.
    #[arg(long, default_value_t = 250)]
    chunk_steps: usize,
    /// Seconds to wait for the learner.
    #[arg(long, default_value_t = 120)]
    join_timeout: u64,
}

/// Runs `csr actor`.
pub fn run_actor(args: ActorArgs) -> Result<(), CliError> {
    if args.chunk_steps == 0 {
        return Err(CliError::Usage(anyhow::anyhow!(
            "--chunk-steps must be at least 1"
        )));
    }
    let stop = crate::shutdown::stop_flag()?;
    let options = ActorOptions {
        address: RunAddress {
            run_id: args.run_id,
            listen: Vec::new(),
            connect: args.connect,
        },
        actor_id: args
            .id
            .unwrap_or_else(|| format!("actor-{}", std::process::id())),
        chunk_steps: args.chunk_steps,
        join_timeout: Duration::from_secs(args.join_timeout),
    };
    let summary = run(&options, stop).map_err(|e| CliError::Runtime(e.into()))?;
    tracing::info!(
        actor = %options.actor_id,
        env_steps = summary.env_steps,
        episodes = summary.episodes,
        throttled_seconds = summary.throttled_seconds,
        "actor stopped"
    );
    Ok(())
}
