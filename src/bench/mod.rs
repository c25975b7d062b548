//! `csr bench ...`: benchmarks that print numbers (and JSON with `--json`).

use clap::Subcommand;

use crate::CliError;

mod checkpoint;
mod env;
mod learner;
mod load;
mod transport;

/// Which benchmark to run.
#[derive(Debug, Subcommand)]
pub enum BenchCommand {
    /// Environment steps/s beside raw mj_step/s on the same model, and their ratio.
    Env(env::EnvBenchArgs),
    /// Episode-chunk throughput and weights-broadcast latency over Zenoh on loopback.
    Transport(transport::TransportBenchArgs),
    /// TD3 updates per second (burn backends vs PyTorch) and policy inference latency.
    Learner(learner::LearnerBenchArgs),
    /// Size, write and read time of a full checkpoint with the replay buffers full.
    Checkpoint(checkpoint::CheckpointBenchArgs),
    /// Many synthetic actors against one learner: episodes sent, received, refused, lost.
    Load(load::LoadBenchArgs),
}

/// Runs one benchmark.
pub fn run(cmd: BenchCommand) -> Result<(), CliError> {
    match cmd {
        BenchCommand::Env(args) => env::run(args),
        BenchCommand::Transport(args) => transport::run(args),
        BenchCommand::Learner(args) => learner::run(args),
        BenchCommand::Checkpoint(args) => checkpoint::run(args),
        BenchCommand::Load(args) => load::run(args),
    }
}
