//! `csr`: the command-line entry point. Glue and flag definitions only; the work lives in the
//! library crates (`csr-tasks`, `csr-agent`, `csr-protocol`, `csr-actor`, `csr-learner`).
//!
//! Exit codes: 0 success, 1 runtime failure, 2 bad input (flags, config files).

mod actor;
mod bench;
mod config_arg;
mod device_arg;
mod eval;
mod learner;
mod log_file;
mod plot;
mod probe;
mod router;
mod run_folder;
mod shutdown;
mod sweep;
mod tasks;
mod train;
mod zenoh_arg;

use std::io::IsTerminal;
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use tracing_subscriber::prelude::*;

/// The log filter when `RUST_LOG` is not set: our own info lines, only zenoh's errors (its
/// scouting and session lines are for debugging the transport: `RUST_LOG=info,zenoh=info`).
const DEFAULT_LOG_FILTER: &str = "info,zenoh=error";

/// Hierarchical RL with Causal Subgoal Representations, trained by actors and a learner over Zenoh.
#[derive(Debug, Parser)]
#[command(name = "csr", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Train CSR: a learner and N actor processes on this machine, over loopback.
    Train(train::TrainArgs),
    /// Train one config over several seeds: a `csr train` per seed, a few at a time.
    Sweep(sweep::SweepArgs),
    /// Run the learner of a run (actors connect to it).
    Learner(learner::LearnerArgs),
    /// Run one actor, connected to a learner.
    Actor(actor::ActorArgs),
    /// Run a Zenoh router: actors on other hosts or networks and the learner connect to it.
    Router(router::RouterArgs),
    /// Ask a run's learner whether it answers (health checks, endpoints, certificates).
    Probe(probe::ProbeArgs),
    /// Evaluate a checkpoint with the paper's protocol (deterministic policy, fixed goal).
    Eval(eval::EvalArgs),
    /// List the tasks, render a maze layout, or write a task's MJCF.
    Tasks(tasks::TasksArgs),
    /// Benchmarks that print numbers (environment, learner, transport).
    #[command(subcommand)]
    Bench(bench::BenchCommand),
    /// Plots of runs: learning curves with confidence intervals over seeds.
    #[command(subcommand)]
    Plot(plot::PlotCommand),
}

/// An error that tells `main` which exit code to use.
#[derive(Debug)]
pub enum CliError {
    /// Bad input from the user: flags, config files (exit code 2).
    Usage(anyhow::Error),
    /// Anything that went wrong while running (exit code 1).
    Runtime(anyhow::Error),
}

impl From<anyhow::Error> for CliError {
    fn from(err: anyhow::Error) -> Self {
        CliError::Runtime(err)
    }
}

/// Zenoh's runtime parameters where `ZENOH_RUNTIME` is unset: eight workers for the tasks that
/// read links (zenoh's default is two). Zenoh forwards on those tasks (a router always, a peer
/// between the peers it links), and one that forwards to a link nobody reads (an actor cut off
/// the network) blocks until the link is closed, while the task that closes it runs there
/// too: with two, `tests/compose.rs` saw a cut actor's link never closed and the actor never
/// find the learner again, in the router and in the learner (zenoh issue #1876, "Blocking push
/// can block the router indefinitely", open for zenoh 1.10). More workers make it rarer.
const ZENOH_RUNTIME_DEFAULT: &str = "(rx: (worker_threads: 8))";

fn main() -> ExitCode {
    if std::env::var_os("ZENOH_RUNTIME").is_none() {
        // SAFETY: no other thread runs yet, and zenoh reads the variable when its first
        // runtime starts. Child processes (`csr train`'s learner and actors) inherit it.
        unsafe { std::env::set_var("ZENOH_RUNTIME", ZENOH_RUNTIME_DEFAULT) };
    }
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(DEFAULT_LOG_FILTER));
    tracing_subscriber::registry()
        .with(filter)
        .with(
            tracing_subscriber::fmt::layer()
                .with_writer(|| csr_learner::progress::LogStderr)
                .with_ansi(std::io::stderr().is_terminal()),
        )
        .with(
            tracing_subscriber::fmt::layer()
                .with_writer(log_file::RunLog)
                .with_ansi(false),
        )
        .init();
    let cli = Cli::parse();
    // Every subcommand runs its networks on this thread.
    csr_agent::device::flush_denormals(true);
    let result = match cli.command {
        Command::Train(args) => train::run(args),
        Command::Sweep(args) => sweep::run(args),
        Command::Learner(args) => learner::run_learner(args),
        Command::Actor(args) => actor::run_actor(args),
        Command::Router(args) => router::run(args),
        Command::Probe(args) => probe::run(args),
        Command::Eval(args) => eval::run(args),
        Command::Tasks(args) => tasks::run(args),
        Command::Bench(cmd) => bench::run(cmd),
        Command::Plot(cmd) => plot::run(cmd),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(CliError::Usage(err)) => {
            eprintln!("error: {err:#}");
            ExitCode::from(2)
        }
        Err(CliError::Runtime(err)) => {
            eprintln!("error: {err:#}");
            ExitCode::from(1)
        }
    }
}
