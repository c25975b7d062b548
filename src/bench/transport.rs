//! `csr bench transport`: episode-chunk throughput from one actor to the learner and
//! weights-broadcast latency to two actors, over Zenoh on TCP loopback.

use anyhow::{Context, anyhow};
use clap::Args;
use csr_protocol::bench::{TransportBenchOptions, TransportBenchReport, transport};

use crate::CliError;

/// Flags of `csr bench transport`.
#[derive(Debug, Args)]
pub struct TransportBenchArgs {
    /// Print the report as JSON.
    #[arg(long)]
    json: bool,
    /// Seconds the actor pushes episode chunks.
    #[arg(long, default_value_t = 3.0)]
    seconds: f64,
    /// Steps per episode chunk (500: one AntMaze-U episode).
    #[arg(long, default_value_t = 500)]
    steps: usize,
    /// Bundles to broadcast for the latency percentiles.
    #[arg(long, default_value_t = 200)]
    broadcasts: usize,
}

/// Runs `csr bench transport`.
pub fn run(args: TransportBenchArgs) -> Result<(), CliError> {
    if !(args.seconds.is_finite() && args.seconds > 0.0) {
        return Err(CliError::Usage(anyhow!(
            "--seconds must be positive, got {}",
            args.seconds
        )));
    }
    if args.steps == 0 || args.broadcasts == 0 {
        return Err(CliError::Usage(anyhow!(
            "--steps and --broadcasts must be at least 1"
        )));
    }
    let options = TransportBenchOptions {
        seconds: args.seconds,
        steps_per_chunk: args.steps,
        broadcasts: args.broadcasts,
    };
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .context("cannot start the tokio runtime")?;
    let report = runtime
        .block_on(transport(&options))
        .context("transport benchmark failed")?;
    if report.chunks_lost > 0 {
        return Err(CliError::Runtime(anyhow!(
            "{} of {} chunks lost or out of order",
            report.chunks_lost,
            report.chunks_sent
        )));
    }
    if args.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&report).context("cannot write JSON")?
        );
    } else {
        print_report(&report, args.steps);
    }
    Ok(())
}

fn print_report(r: &TransportBenchReport, steps: usize) {
    println!(
        "episode chunks, one actor -> learner ({steps} steps, {} bytes each):",
        r.chunk_bytes
    );
    println!(
        "  {} sent, {} received in order, {} lost, in {:.2} s",
        r.chunks_sent, r.chunks_received, r.chunks_lost, r.seconds
    );
    println!(
        "  {:.0} transitions/s, {:.1} MB/s",
        r.transitions_per_second,
        r.bytes_per_second / 1e6
    );
    println!(
        "bundle broadcast, learner -> 2 actors ({} bytes each):",
        r.bundle_bytes
    );
    let joins: Vec<String> = r
        .late_join_ms
        .iter()
        .map(|ms| format!("{ms:.1} ms"))
        .collect();
    println!(
        "  late join (hello query -> latest bundle): {}",
        joins.join(", ")
    );
    println!(
        "  {} broadcasts: p50 {:.2} ms, p99 {:.2} ms, max {:.2} ms",
        r.broadcasts, r.broadcast_p50_ms, r.broadcast_p99_ms, r.broadcast_max_ms
    );
}
