//! `csr bench checkpoint`: the size and the write and read times of a full checkpoint of a
//! config's learner with its buffers full, the numbers behind the checkpoint period.

use std::time::Instant;

use anyhow::{Context, anyhow};
use clap::Args;
use csr_agent::device::Backend;
use csr_agent::trainer::Trainer;
use csr_learner::checkpoint;
use csr_protocol::HighLevelDecision;

use crate::CliError;
use crate::config_arg::{ConfigArg, load_config};

/// Flags of `csr bench checkpoint`.
#[derive(Debug, Args)]
pub struct CheckpointBenchArgs {
    #[command(flatten)]
    config: ConfigArg,
    /// Synthetic episodes of the task's length to fill the learner with (default: enough to
    /// fill the low-level replay buffer, or the flat SAC's one).
    #[arg(long)]
    episodes: Option<usize>,
}

/// Runs `csr bench checkpoint`.
pub fn run(args: CheckpointBenchArgs) -> Result<(), CliError> {
    let config = load_config(&args.config)?;
    let spec = csr_tasks::spec_of(&config.task).map_err(|e| CliError::Usage(e.into()))?;
    let shapes = csr_learner::run_shapes(&config).map_err(|e| CliError::Usage(e.into()))?;
    let steps = spec.max_episode_steps;
    let episodes = args.episodes.unwrap_or_else(|| {
        let capacity = if config.method.is_hierarchical() {
            config.td3.low_buffer_size
        } else {
            config.sac.buffer_size
        };
        capacity.div_ceil(steps)
    });
    if episodes == 0 {
        return Err(CliError::Usage(anyhow!("--episodes must be at least 1")));
    }
    let mut trainer = Trainer::new(&config, shapes.clone(), Backend::default())
        .context("building the learner")?;
    let interval = config.hierarchy.subgoal_interval;
    let filling = Instant::now();
    for id in 0..episodes {
        let mut episode = csr_protocol::bench::sample_chunk(&shapes, steps);
        episode.episode_id = id as u64;
        episode.high_level = (0..steps)
            .step_by(interval)
            .map(|t| HighLevelDecision {
                step: t as u32,
                action: vec![1.0; shapes.subgoal_dim],
                by_count: false,
                candidate: Vec::new(),
            })
            .collect();
        trainer.ingest(&episode).context("ingesting an episode")?;
    }
    let (low, high) = trainer.replay_sizes();
    eprintln!(
        "{}: {episodes} episodes of {steps} steps ingested in {:.1} s; replay {low} low-level, \
         {high} high-level transitions",
        config.task.name,
        filling.elapsed().as_secs_f64()
    );

    let dir = std::env::temp_dir().join(format!("csr-bench-checkpoint-{}", std::process::id()));
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    // What the learner does: serialise on the update thread, write on the checkpoint thread.
    let serialising = Instant::now();
    let contents = checkpoint::Contents::of(&trainer).context("serialising the checkpoint")?;
    let serialise_seconds = serialising.elapsed().as_secs_f64();
    let saved = checkpoint::write(&contents, &dir).context("writing the checkpoint")?;
    let mut sizes: Vec<(String, u64)> = std::fs::read_dir(&saved.path)
        .context("listing the checkpoint")?
        .filter_map(|e| {
            let e = e.ok()?;
            Some((e.file_name().into_string().ok()?, e.metadata().ok()?.len()))
        })
        .collect();
    sizes.sort_by_key(|entry| std::cmp::Reverse(entry.1));
    let reading = Instant::now();
    let resumed =
        checkpoint::resume(&dir, Backend::default()).context("reading the checkpoint back");
    let read_seconds = reading.elapsed().as_secs_f64();
    let _ = std::fs::remove_dir_all(&dir);
    resumed?;
    println!(
        "checkpoint: {:.1} MB serialised in {:.2} s (the update thread's pause), written in \
         {:.2} s ({:.0} MB/s, the checkpoint thread), read and restored in {:.2} s",
        saved.bytes as f64 / 1e6,
        serialise_seconds,
        saved.seconds,
        saved.bytes as f64 / 1e6 / saved.seconds,
        read_seconds
    );
    for (name, bytes) in sizes.iter().take(6) {
        println!("  {name:<24} {:>9.1} MB", *bytes as f64 / 1e6);
    }
    Ok(())
}
