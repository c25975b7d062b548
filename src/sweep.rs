//! `csr sweep`: one config over several seeds, each seed a separate `csr train` process with its
//! own run folder inside one sweep folder, a few at a time.
//!
//! The sweep folder holds `sweep.toml` (the command, the seeds) and, per seed `k`, the run
//! folder `s<k>/` and the `csr train` output `s<k>.out`; `csr plot curves SWEEP` reads it as a
//! sweep. Every minute the sweep prints one line per running seed (env steps, last evaluation).

use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant, SystemTime};

use anyhow::{Context, anyhow};
use clap::Args;
use serde::Serialize;

use csr_learner::metrics::keys;

use crate::CliError;
use crate::config_arg::{ConfigArg, load_config};
use crate::device_arg::DeviceArg;

/// How often the progress lines are printed.
const REPORT_INTERVAL: Duration = Duration::from_secs(60);
/// Bytes read from the end of a run's `metrics.csv` for its progress line.
const TAIL_BYTES: u64 = 1 << 20;

/// Flags of `csr sweep`.
#[derive(Debug, Args)]
pub struct SweepArgs {
    #[command(flatten)]
    config: ConfigArg,
    /// Number of seeds: `--first-seed` and the ones after it.
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
    seeds: u64,
    /// The first seed.
    #[arg(long, default_value_t = 0)]
    first_seed: u64,
    /// Seeds trained at the same time; default: one per core (a run is paced by its
    /// learner, which keeps one core busy).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
    parallel: Option<u64>,
    /// Actor processes per seed.
    #[arg(long, default_value_t = 2)]
    actors: usize,
    /// Env steps per seed (overrides `learner.total_env_steps`, which must then be set).
    #[arg(long)]
    steps: Option<u64>,
    /// Sweep folder; default `sweeps/<task>__<UTC yyyymmdd-hhmmss>`. It must be new or empty.
    #[arg(long)]
    sweep_dir: Option<PathBuf>,
    #[command(flatten)]
    device: DeviceArg,
}

/// `sweep.toml`: what the sweep ran.
#[derive(Debug, Serialize)]
struct SweepRecord {
    command: Vec<String>,
    config: String,
    overrides: Vec<String>,
    seeds: Vec<u64>,
    steps: u64,
    actors: usize,
    parallel: u64,
    /// Every seed's learner device (`--device`).
    device: String,
    start_time: String,
}

/// One seed's `csr train`.
struct Running {
    seed: u64,
    child: Child,
    run_dir: PathBuf,
    started: Instant,
}

/// Runs `csr sweep`.
pub fn run(args: SweepArgs) -> Result<(), CliError> {
    let config = load_config(&args.config)?;
    let steps = args.steps.unwrap_or(config.learner.total_env_steps);
    if steps == 0 {
        return Err(CliError::Usage(anyhow!(
            "a sweep needs a step limit: give --steps or set learner.total_env_steps"
        )));
    }
    if args.actors == 0 {
        return Err(CliError::Usage(anyhow!("--actors must be at least 1")));
    }
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get() as u64);
    let parallel = args.parallel.unwrap_or(cores).min(args.seeds);
    let dir = args.sweep_dir.clone().unwrap_or_else(|| {
        let stamp = crate::run_folder::utc_stamp(SystemTime::now());
        PathBuf::from(format!("sweeps/{}__{stamp}", config.task.name))
    });
    claim_sweep_dir(&dir)?;
    let seeds: Vec<u64> = (args.first_seed..args.first_seed + args.seeds).collect();
    let record = SweepRecord {
        command: std::env::args().collect(),
        config: args.config.config.display().to_string(),
        overrides: args.config.overrides.clone(),
        seeds: seeds.clone(),
        steps,
        actors: args.actors,
        parallel,
        device: args.device.device.name().to_string(),
        start_time: humantime::format_rfc3339_seconds(SystemTime::now()).to_string(),
    };
    let text = toml::to_string(&record).context("serialising sweep.toml")?;
    std::fs::write(dir.join("sweep.toml"), text).context("writing sweep.toml")?;
    eprintln!(
        "sweep folder: {} ({} seeds, {parallel} at a time)",
        dir.display(),
        seeds.len()
    );

    let stop = crate::shutdown::stop_flag()?;
    let exe = std::env::current_exe().context("locating the csr binary")?;
    let mut waiting = seeds.into_iter();
    let mut running: Vec<Running> = Vec::new();
    let mut failed: Vec<u64> = Vec::new();
    let mut last_report = Instant::now();
    let mut forwarded = false;
    loop {
        let stopping = stop.load(Ordering::Relaxed);
        if stopping && !forwarded {
            // Each train checkpoints its learner and stops its actors on SIGINT.
            for run in &running {
                // SAFETY: kill(2) on the pid of a child we have not yet reaped.
                unsafe { libc::kill(run.child.id() as libc::pid_t, libc::SIGINT) };
            }
            forwarded = true;
        }
        while !stopping && running.len() < parallel as usize {
            let Some(seed) = waiting.next() else { break };
            running.push(start_seed(&exe, &args, &dir, seed, steps)?);
            eprintln!("seed {seed}: started");
        }
        let mut still = Vec::with_capacity(running.len());
        for mut run in running {
            match run.child.try_wait().context("waiting for a seed")? {
                Some(status) => {
                    let minutes = run.started.elapsed().as_secs_f64() / 60.0;
                    eprintln!(
                        "seed {}: {} after {minutes:.1} min, {}",
                        run.seed,
                        if status.success() {
                            "finished"
                        } else {
                            "FAILED"
                        },
                        progress_line(&run.run_dir)
                    );
                    if !status.success() {
                        failed.push(run.seed);
                    }
                }
                None => still.push(run),
            }
        }
        running = still;
        if running.is_empty() && (stopping || waiting.len() == 0) {
            break;
        }
        if last_report.elapsed() >= REPORT_INTERVAL {
            for run in &running {
                eprintln!("seed {}: {}", run.seed, progress_line(&run.run_dir));
            }
            last_report = Instant::now();
        }
        std::thread::sleep(Duration::from_millis(200));
    }
    eprintln!("sweep folder: {}", dir.display());
    match failed.as_slice() {
        [] => Ok(()),
        seeds => Err(CliError::Runtime(anyhow!(
            "seeds {seeds:?} failed; their output is in {}/s<seed>.out",
            dir.display()
        ))),
    }
}

/// Creates the sweep folder, refusing one that holds anything.
fn claim_sweep_dir(dir: &Path) -> Result<(), CliError> {
    if let Ok(mut entries) = std::fs::read_dir(dir)
        && entries.next().is_some()
    {
        return Err(CliError::Usage(anyhow!(
            "--sweep-dir {} is not empty; a sweep needs a new or empty folder",
            dir.display()
        )));
    }
    std::fs::create_dir_all(dir).map_err(|e| {
        CliError::Usage(anyhow!(
            "--sweep-dir {}: cannot create it: {e}",
            dir.display()
        ))
    })
}

/// Starts `csr train` for `seed` into `<dir>/s<seed>`, its output into `<dir>/s<seed>.out`.
fn start_seed(
    exe: &Path,
    args: &SweepArgs,
    dir: &Path,
    seed: u64,
    steps: u64,
) -> Result<Running, CliError> {
    let run_dir = dir.join(format!("s{seed}"));
    let out = std::fs::File::create(dir.join(format!("s{seed}.out")))
        .with_context(|| format!("creating the output file of seed {seed}"))?;
    let child = Command::new(exe)
        .arg("train")
        .args(args.config.to_args())
        .args(["--seed", &seed.to_string(), "--steps", &steps.to_string()])
        .args(["--actors", &args.actors.to_string()])
        .args(args.device.to_args())
        .arg("--run-dir")
        .arg(&run_dir)
        .stdin(Stdio::null())
        .stdout(out.try_clone().context("duplicating a file handle")?)
        .stderr(out)
        .spawn()
        .with_context(|| format!("starting seed {seed}"))?;
    Ok(Running {
        seed,
        child,
        run_dir,
        started: Instant::now(),
    })
}

/// `N env steps, eval R` from the end of a run's `metrics.csv`.
fn progress_line(run_dir: &Path) -> String {
    let tail = read_tail(&run_dir.join("metrics.csv")).unwrap_or_default();
    let rows = csr_learner::metrics::parse_rows(&tail).unwrap_or_default();
    let steps = rows.iter().map(|row| row.env_step).max().unwrap_or(0);
    let eval = rows
        .iter()
        .rev()
        .find(|row| row.key == keys::EVAL_SUCCESS_RATE);
    format!(
        "{} env steps, last eval success {}",
        indicatif::HumanCount(steps),
        eval.map_or_else(|| "-".to_string(), |row| row.value.to_string())
    )
}

/// The last [`TAIL_BYTES`] of a file (from the first whole line in them).
fn read_tail(path: &Path) -> std::io::Result<String> {
    let mut file = std::fs::File::open(path)?;
    let len = file.metadata()?.len();
    let start = len.saturating_sub(TAIL_BYTES);
    file.seek(SeekFrom::Start(start))?;
    let mut bytes = Vec::new();
    file.read_to_end(&mut bytes)?;
    let text = String::from_utf8_lossy(&bytes).into_owned();
    Ok(match (start, text.find('\n')) {
        (0, _) | (_, None) => text,
        (_, Some(first)) => text[first + 1..].to_owned(),
    })
}
