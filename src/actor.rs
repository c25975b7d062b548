//! `csr actor`: one actor process; it takes its config from the learner it connects to.

use std::time::Duration;

use clap::Args;
use csr_actor::{ActorOptions, run};

use crate::CliError;
use crate::zenoh_arg::JoinArgs;

/// Flags of `csr actor`.
#[derive(Debug, Args)]
pub struct ActorArgs {
    #[command(flatten)]
    join: JoinArgs,
    /// This actor's id, unique in the run (default: `actor-<host name>-<pid>`, unique across
    /// containers too, whose processes all have pid 1).
    #[arg(long)]
    id: Option<String>,
    /// Steps per published chunk of an episode.
    #[arg(long, default_value_t = 250)]
    chunk_steps: usize,
    /// Seconds to wait for the learner.
    #[arg(long, default_value_t = 120)]
    join_timeout: u64,
    /// Seconds a throttled actor waits without hearing any credit for itself from a learner
    /// whose token is there before it joins that learner again as a new instance, on a new zenoh
    /// session (the learner sends every actor's credit every 200 ms, also while it trains).
    #[arg(long, default_value_t = 30, value_parser = clap::value_parser!(u64).range(1..))]
    credit_silence: u64,
    /// Seconds an actor waits with the learner gone before it closes its zenoh session, opens
    /// a new one and joins again within --join-timeout (after a network cut the old session
    /// may never reconnect).
    #[arg(long, default_value_t = 30, value_parser = clap::value_parser!(u64).range(1..))]
    reopen_after: u64,
}

/// `actor-<host name>-<pid>`, the host name cut to what an actor id may hold.
fn default_id() -> String {
    let host: String = crate::run_folder::hostname()
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' {
                c
            } else {
                '-'
            }
        })
        .take(64)
        .collect();
    format!("actor-{host}-{}", std::process::id())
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
        address: args.join.address()?,
        actor_id: args.id.unwrap_or_else(default_id),
        chunk_steps: args.chunk_steps,
        join_timeout: Duration::from_secs(args.join_timeout),
        credit_silence: Duration::from_secs(args.credit_silence),
        reopen_after: Duration::from_secs(args.reopen_after),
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
