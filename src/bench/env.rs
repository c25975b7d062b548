//! `csr bench env`: environment steps per second with random actions, beside raw `mj_step`
//! calls per second on the same compiled model in the same run.

use anyhow::anyhow;
use clap::Args;
use csr_tasks::{TaskName, TaskOptions, bench_env};

use crate::CliError;

/// The env layer may cost at most this fraction of raw physics throughput.
const OVERHEAD_LIMIT: f64 = 0.10;

/// Flags of `csr bench env`.
#[derive(Debug, Args)]
pub struct EnvBenchArgs {
    /// The task to step (see `csr tasks`).
    #[arg(long)]
    task: String,
    /// Control steps to time in each loop (each of 3 rounds).
    #[arg(long, default_value_t = 2000)]
    steps: usize,
    /// Print the report as one JSON object.
    #[arg(long)]
    json: bool,
}

/// Runs `csr bench env`.
pub fn run(args: EnvBenchArgs) -> Result<(), CliError> {
    let name: TaskName = args
        .task
        .parse()
        .map_err(|e| CliError::Usage(anyhow!("{e}")))?;
    if args.steps == 0 {
        return Err(CliError::Usage(anyhow!("--steps must be at least 1")));
    }
    let r = bench_env(name, TaskOptions::default(), args.steps)
        .map_err(|e| CliError::Runtime(e.into()))?;
    let raw_control = r.raw_mj_steps_per_s / r.frame_skip as f64;
    let ok = r.overhead() < OVERHEAD_LIMIT;
    if args.json {
        let report = serde_json::json!({
            "task": r.task.as_str(),
            "steps": r.steps,
            "frame_skip": r.frame_skip,
            "env_steps_per_s": r.env_steps_per_s,
            "raw_mj_steps_per_s": r.raw_mj_steps_per_s,
            "raw_control_steps_per_s": raw_control,
            "ratio": r.ratio(),
            "overhead": r.overhead(),
            "overhead_limit": OVERHEAD_LIMIT,
            "overhead_ok": ok,
        });
        println!("{report}");
    } else {
        println!(
            "task {}: {} control steps per loop, frame_skip {}",
            r.task, r.steps, r.frame_skip
        );
        println!("env steps/s (random actions):  {:>10.0}", r.env_steps_per_s);
        println!(
            "raw mj_step/s (same model):    {:>10.0}  (= {raw_control:.0} control steps/s)",
            r.raw_mj_steps_per_s
        );
        println!(
            "ratio env/raw:                 {:>10.3}  (env overhead {:.1}%, limit {:.0}%{})",
            r.ratio(),
            100.0 * r.overhead(),
            100.0 * OVERHEAD_LIMIT,
            if ok { "" } else { ": OVER THE LIMIT" }
        );
    }
    Ok(())
}
