//! `csr bench learner`: TD3 updates per second on each compiled burn backend, policy inference
//! latency, and the PyTorch reference (`../shared/bench/td3_update_torch.py --threads 1`) measured
//! in the same run when `python3 -c 'import torch'` works.

use std::path::PathBuf;
use std::process::Command;

use anyhow::{Context, anyhow};
use clap::Args;
use csr_agent::bench::{
    Td3BenchShape, matmul_gmacs_per_sec, policy_act_micros, representation_updates_per_sec,
    td3_sustained_updates_per_sec, td3_updates_per_sec,
};
use csr_agent::device::Backend;
use csr_config::RepresentationConfig;

use crate::CliError;

/// Flags of `csr bench learner`.
#[derive(Debug, Args)]
pub struct LearnerBenchArgs {
    /// Print the report as JSON.
    #[arg(long)]
    json: bool,
    /// Timed TD3 updates per backend (after 20 warm-up updates).
    #[arg(long, default_value_t = 300)]
    updates: usize,
    /// Timed single-observation policy calls per backend.
    #[arg(long, default_value_t = 5000)]
    acts: usize,
    /// Timed CSR representation updates per backend (after 3 warm-up updates).
    #[arg(long, default_value_t = 20)]
    representation_updates: usize,
    /// `representation.nce_negative_pool` of the benchmarked representation update: 0 draws
    /// every anchor's negatives on their own (`batch * nce_negatives` states through `phi_c`),
    /// P > 0 from one pool of P states per batch.
    #[arg(long, default_value_t = RepresentationConfig::default().nce_negative_pool)]
    negative_pool: usize,
    /// Also run 3,000 TD3 updates on one sparse-reward batch with and without denormal
    /// flushing (about a minute), and print the first and last 500 updates' rates.
    #[arg(long)]
    sustained: bool,
    /// Benchmark only this backend (repeatable; default: every backend compiled in, e.g.
    /// `--backend cuda` in a build with `--features cuda`).
    #[arg(long)]
    backend: Vec<Backend>,
    /// TD3 minibatch size (the paper's 128; 1024 to see what a GPU does with more work per
    /// update). The PyTorch reference runs at the same size.
    #[arg(long, default_value_t = 128)]
    batch: usize,
    /// Python interpreter with torch for the reference number.
    #[arg(long, default_value = "python3")]
    python: PathBuf,
    /// The PyTorch reference script [default: `shared/bench/td3_update_torch.py` in the first
    /// folder above the working directory, or above the binary, that has it].
    #[arg(long)]
    torch_script: Option<PathBuf>,
}

/// Where the PyTorch reference script lives relative to a checkout (beside the repository).
const TORCH_SCRIPT: &str = "shared/bench/td3_update_torch.py";

/// [`TORCH_SCRIPT`] in the first folder above the working directory, then above the binary,
/// that holds it.
fn find_torch_script() -> Option<PathBuf> {
    let cwd = std::env::current_dir().ok();
    let exe = std::env::current_exe().ok();
    [cwd, exe]
        .into_iter()
        .flatten()
        .flat_map(|start| {
            start
                .ancestors()
                .map(|folder| folder.join(TORCH_SCRIPT))
                .collect::<Vec<_>>()
        })
        .find(|path| path.is_file())
}

/// The benchmark's TD3 observation is an ant state plus a 2-d subgoal; the representation
/// sees the state alone.
const SUBGOAL_DIM: usize = 2;

/// Side of the square matrices whose product gives the matmul ceiling, and how many are timed.
const CEILING_SIZE: usize = 1024;
const CEILING_PRODUCTS: usize = 10;

/// Runs `csr bench learner`.
pub fn run(args: LearnerBenchArgs) -> Result<(), CliError> {
    if args.updates == 0 || args.acts == 0 || args.representation_updates == 0 || args.batch == 0 {
        return Err(CliError::Usage(anyhow!(
            "--updates, --acts, --representation-updates and --batch must be at least 1"
        )));
    }
    let defaults = RepresentationConfig::default();
    if !defaults.accepts_negative_pool(args.negative_pool) {
        let pool = defaults.negative_pool_range();
        return Err(CliError::Usage(anyhow!(
            "--negative-pool must be 0 or between {} and {} (the benchmark's nce_negatives and \
             batch_size * nce_negatives), got {}",
            pool.start(),
            pool.end(),
            args.negative_pool
        )));
    }
    let shape = Td3BenchShape {
        batch: args.batch,
        ..Td3BenchShape::default()
    };
    let backends = if args.backend.is_empty() {
        Backend::ALL
    } else {
        &args.backend[..]
    };
    let mut rows = Vec::new();
    for &backend in backends {
        let updates = td3_updates_per_sec(backend, shape, args.updates);
        let act_us = policy_act_micros(backend, shape, args.acts);
        let repr = representation_updates_per_sec(
            backend,
            shape.obs - SUBGOAL_DIM,
            shape.act,
            args.negative_pool,
            args.representation_updates,
        );
        let ceiling = matmul_gmacs_per_sec(backend, CEILING_SIZE, CEILING_PRODUCTS);
        rows.push((backend, updates, act_us, repr, ceiling));
    }
    let sustained = args.sustained.then(|| {
        [true, false].map(|flush| {
            (
                flush,
                td3_sustained_updates_per_sec(Backend::Flex, flush, 6),
            )
        })
    });
    let torch = torch_updates_per_sec(&args)?;
    let best = rows.iter().map(|r| r.1).fold(0.0, f64::max);
    let ratio = torch.map(|t| best / t);
    if args.json {
        let backends: Vec<_> = rows
            .iter()
            .map(|(b, u, a, r, c)| {
                serde_json::json!({
                    "backend": b.name(),
                    "td3_updates_per_sec": u,
                    "policy_act_us": a,
                    "representation_updates_per_sec": r,
                    "matmul_gmacs_per_sec": c,
                })
            })
            .collect();
        let report = serde_json::json!({
            "build": build_profile(),
            "shape": {"obs": shape.obs, "act": shape.act, "batch": shape.batch, "hidden": shape.hidden},
            "representation_negative_pool": args.negative_pool,
            "backends": backends,
            "sustained_td3_updates_per_sec": sustained.map(|runs| runs.map(|(flush, (first, last))| {
                serde_json::json!({"flush_denormals": flush, "first_500": first, "last_500": last})
            })),
            "torch_td3_updates_per_sec": torch,
            "ratio_best_burn_over_torch": ratio,
        });
        println!(
            "{}",
            serde_json::to_string_pretty(&report).context("cannot write JSON")?
        );
    } else {
        println!(
            "TD3 update, batch {} obs {} act {} hidden {}, one thread",
            shape.batch, shape.obs, shape.act, shape.hidden
        );
        println!(
            "{:<10} {:>12} {:>16} {:>20} {:>16}",
            "backend", "updates/s", "policy act µs", "repr. updates/s", "matmul GMAC/s"
        );
        for (b, u, a, r, c) in &rows {
            println!(
                "{:<10} {:>12.1} {:>16.1} {:>20.2} {:>16.1}",
                b.name(),
                u,
                a,
                r,
                c
            );
        }
        for (flush, (first, last)) in sustained.into_iter().flatten() {
            let label = if flush { "flushed" } else { "kept" };
            println!(
                "sustained sparse-reward TD3, denormals {label}: {first:.1} updates/s in the \
                 first 500, {last:.1} in the last 500 of 3,000"
            );
        }
        match (torch, ratio) {
            (Some(t), Some(r)) => {
                println!("{:<10} {:>12.1}", "pytorch", t);
                println!("best burn / pytorch: {r:.2}x");
            }
            _ => println!(
                "pytorch: not measured ({} cannot import torch)",
                args.python.display()
            ),
        }
        println!(
            "CSR representation update: obs {} act {}, Table II/III sizes, all loss terms, \
             negative pool {}",
            shape.obs - SUBGOAL_DIM,
            shape.act,
            match args.negative_pool {
                0 => "none (every negative its own draw)".to_owned(),
                pool => pool.to_string(),
            }
        );
        println!(
            "matmul GMAC/s: one [{n} x {n}] x [{n} x {n}] f32 product (flex: on the calling thread), \
             the ceiling of updates that are mostly matrix products",
            n = CEILING_SIZE
        );
        if cfg!(debug_assertions) {
            println!(
                "note: debug build; debug assertions in burn's gemm roughly halve its matmul \
                 speed, so compare with `cargo run --release -- bench learner`"
            );
        }
    }
    Ok(())
}

/// `"debug"` or `"release"`: debug assertions (on in the dev profile, dependencies included)
/// make the gemm matmul kernels that dominate a TD3 update about 2x slower.
fn build_profile() -> &'static str {
    if cfg!(debug_assertions) {
        "debug"
    } else {
        "release"
    }
}

/// The PyTorch script's updates per second, or `None` when the interpreter has no torch.
fn torch_updates_per_sec(args: &LearnerBenchArgs) -> Result<Option<f64>, CliError> {
    let has_torch = Command::new(&args.python)
        .args(["-c", "import torch"])
        .output()
        .is_ok_and(|o| o.status.success());
    if !has_torch {
        return Ok(None);
    }
    let script = match &args.torch_script {
        Some(script) => script.clone(),
        None => find_torch_script().ok_or_else(|| {
            CliError::Usage(anyhow!(
                "--torch-script: no {TORCH_SCRIPT} above the working directory or the binary; \
                 name the PyTorch reference script"
            ))
        })?,
    };
    let out = Command::new(&args.python)
        .arg(&script)
        .args(["--threads", "1", "--batch", &args.batch.to_string()])
        .output()
        .with_context(|| format!("cannot run {}", script.display()))?;
    if !out.status.success() {
        return Err(CliError::Runtime(anyhow!(
            "{} failed: {}",
            script.display(),
            String::from_utf8_lossy(&out.stderr)
        )));
    }
    // `torch td3 updates/s: N (threads T, ...)`
    let text = String::from_utf8_lossy(&out.stdout);
    let number = text
        .split("updates/s:")
        .nth(1)
        .and_then(|rest| rest.split_whitespace().next())
        .and_then(|n| n.parse().ok())
        .ok_or_else(|| anyhow!("unexpected output of the torch script: {text}"))?;
    Ok(Some(number))
}
