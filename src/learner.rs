//! `csr learner`: the learner process of a run.

use anyhow::Context;
use clap::Args;
use csr_learner::{LearnerError, LearnerOptions, run};
use csr_protocol::RunAddress;

use crate::CliError;
use crate::config_arg::{ConfigArg, load_config};
use crate::device_arg::DeviceArg;
use crate::run_folder::{self, RunDirArg, RunRecord};
use crate::zenoh_arg::{self, ServeArgs};

/// Flags of `csr learner`.
#[derive(Debug, Args)]
pub struct LearnerArgs {
    #[command(flatten)]
    config: ConfigArg,
    /// Where actors (or a router) reach the learner.
    #[command(flatten)]
    endpoints: ServeArgs,
    /// Run id: the `csr/<run-id>/...` key space actors join.
    #[arg(long, default_value = "main")]
    run_id: String,
    #[command(flatten)]
    run: RunDirArg,
    /// Stop after this many environment steps (overrides `learner.total_env_steps`).
    #[arg(long)]
    steps: Option<u64>,
    /// Seed of the run (overrides `learner.seed`).
    #[arg(long)]
    seed: Option<u64>,
    #[command(flatten)]
    device: DeviceArg,
    /// One episode at a time: each actor starts its next episode only once the learner has
    /// trained on its last one (and has the answer of any evaluation it asked for), on the
    /// weights of that round, as one process would. With one actor, the same config and seed
    /// give the same metrics (`csr train --lockstep`).
    #[arg(long)]
    lockstep: bool,
}

/// Runs `csr learner`.
pub fn run_learner(args: LearnerArgs) -> Result<(), CliError> {
    let address = zenoh_arg::checked(RunAddress {
        run_id: args.run_id,
        listen: args.endpoints.listen(),
        connect: args.endpoints.connect,
        zenoh_config: args.endpoints.zenoh.zenoh_config,
    })?;
    let (config, resumed_at) = match args.run.resume_from() {
        Some(dir) => {
            let (config, steps) = run_folder::resumed_config(&dir, args.steps)?;
            (config, Some(steps))
        }
        None => {
            let mut config = load_config(&args.config)?;
            if let Some(steps) = args.steps {
                config.learner.total_env_steps = steps;
            }
            if let Some(seed) = args.seed {
                config.learner.seed = seed;
            }
            (config, None)
        }
    };
    let run_dir = args.run.path(&config);
    let resume = resumed_at.is_some();
    if !resume {
        run_folder::claim(&run_dir, args.run.overwrite)?;
    }
    // A folder that cannot be written is the flag's fault: a usage error naming it.
    let unwritable = |err: anyhow::Error| {
        CliError::Usage(err.context(format!("--run-dir {} is not writable", run_dir.display())))
    };
    crate::log_file::open(&run_dir.join(run_folder::LOG_FILE))
        .context("opening learner.log")
        .map_err(unwritable)?;
    if let Some(steps) = resumed_at {
        run_folder::record_resume(&run_dir, steps).map_err(unwritable)?;
    } else {
        let record = RunRecord::of_this_process(&config, &args.config.overrides);
        run_folder::write_start(&run_dir, &config, &record).map_err(unwritable)?;
    }
    tracing::info!(run_dir = %run_dir.display(), resume, "run folder ready");
    let stop = crate::shutdown::stop_flag()?;
    let options = LearnerOptions {
        config,
        address,
        run_dir,
        resume,
        backend: args.device.device,
        lockstep: args.lockstep,
    };
    let summary = run(&options, stop).map_err(|e| match e {
        // A checkpoint that cannot be resumed is the flag's fault.
        LearnerError::Resume(_) => CliError::Usage(e.into()),
        e => CliError::Runtime(e.into()),
    })?;
    eprintln!(
        "learner: {} env steps, {} episodes, policy version {}, last eval success rate {}, checkpoint {}",
        summary.env_steps,
        summary.episodes,
        summary.version,
        summary
            .last_eval_success_rate
            .map_or_else(|| "-".to_string(), |r| format!("{r:.2}")),
        summary.checkpoint.display()
    );
    Ok(())
}
