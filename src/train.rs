//! `csr train`: the main job. Starts one learner and N actor processes of this same binary on
//! this machine, connected over loopback TCP (no router, no multicast), and waits for them.

use std::process::{Child, Command, ExitStatus};
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use anyhow::{Context, anyhow};
use clap::Args;

use crate::CliError;
use crate::config_arg::{ConfigArg, load_config};
use crate::device_arg::DeviceArg;
use crate::run_folder::{self, RunDirArg};
use crate::zenoh_arg::ZenohConfigArg;

/// Flags of `csr train`.
#[derive(Debug, Args)]
pub struct TrainArgs {
    #[command(flatten)]
    config: ConfigArg,
    /// Number of actor processes [default: 2; 1 with `--lockstep`].
    #[arg(long)]
    actors: Option<usize>,
    /// Stop after this many environment steps (all actors together); overrides
    /// `learner.total_env_steps`.
    #[arg(long)]
    steps: Option<u64>,
    #[command(flatten)]
    run: RunDirArg,
    /// Seed of the run; overrides `learner.seed`.
    #[arg(long)]
    seed: Option<u64>,
    /// Passed on to the learner and every actor (their endpoints stay this machine's
    /// loopback ones).
    #[command(flatten)]
    zenoh: ZenohConfigArg,
    /// Passed on to the learner (actors stay on the CPU).
    #[command(flatten)]
    device: DeviceArg,
    /// One actor, and the learner trains on each episode before the actor starts the next
    /// (`csr learner --lockstep`): the same config and seed give the same metrics, bit for
    /// bit, but for wall-clock ones (`docs`: the metrics table), so two settings can be
    /// compared on the same draw. As fast as one actor and the learner in turn.
    #[arg(long)]
    lockstep: bool,
}

/// Runs `csr train`.
pub fn run(args: TrainArgs) -> Result<(), CliError> {
    let actors = match (args.actors, args.lockstep) {
        (Some(0), _) => return Err(CliError::Usage(anyhow!("--actors must be at least 1"))),
        (Some(n), true) if n != 1 => {
            return Err(CliError::Usage(anyhow!(
                "--lockstep runs one actor; --actors {n} asks for more"
            )));
        }
        (Some(n), _) => n,
        (None, true) => 1,
        (None, false) => 2,
    };
    let resume_from = args.run.resume_from();
    let config = match &resume_from {
        // Checked here too, so that a bad folder is refused before anything starts.
        Some(dir) => run_folder::resumed_config(dir, args.steps)?.0,
        None => {
            let mut config = load_config(&args.config)?;
            if let Some(seed) = args.seed {
                config.learner.seed = seed;
            }
            config
        }
    };
    let run_dir = args.run.path(&config);
    if resume_from.is_none() {
        // Refused here, before anything starts; the learner then finds the folder free.
        run_folder::claim(&run_dir, args.run.overwrite)?;
    }
    let stamp = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    let run_id = format!("train-{stamp}-{}", std::process::id());
    let endpoint = csr_protocol::free_loopback_endpoint().context("picking a loopback port")?;
    let exe = std::env::current_exe().context("locating the csr binary")?;
    eprintln!("run folder: {}", run_dir.display());

    let mut learner = Command::new(&exe);
    let command: Vec<String> = std::env::args().collect();
    learner
        .env(
            run_folder::LAUNCHER_ENV,
            serde_json::to_string(&command).context("recording the command line")?,
        )
        .arg("learner")
        .args(["--run-id", &run_id, "--listen", &endpoint])
        .args(args.zenoh.to_args())
        .args(args.device.to_args());
    if resume_from.is_some() {
        learner.arg("--resume").arg(&run_dir);
    } else {
        learner
            .args(args.config.to_args())
            .arg("--run-dir")
            .arg(&run_dir);
    }
    if let Some(steps) = args.steps {
        learner.args(["--steps", &steps.to_string()]);
    }
    if let (Some(seed), None) = (args.seed, &resume_from) {
        learner.args(["--seed", &seed.to_string()]);
    }
    if args.lockstep {
        learner.arg("--lockstep");
    }
    let mut learner = learner.spawn().context("starting the learner")?;
    let count = actors;
    let mut actors: Vec<Child> = Vec::with_capacity(count);
    for k in 0..count {
        let actor = Command::new(&exe)
            .args(["actor", "--connect", &endpoint, "--run-id", &run_id])
            .args(["--id", &format!("actor-{k}")])
            .args(args.zenoh.to_args())
            // The learner reports progress; actors log warnings only unless asked otherwise.
            .env(
                "RUST_LOG",
                std::env::var("RUST_LOG").unwrap_or_else(|_| "warn".into()),
            )
            .spawn()
            .with_context(|| format!("starting actor {k}"));
        match actor {
            Ok(child) => actors.push(child),
            Err(err) => {
                stop_all(&mut learner, &mut actors);
                return Err(err.into());
            }
        }
    }

    // Ctrl-C in a terminal reaches every process of the foreground group; a SIGINT or SIGTERM
    // sent to this process alone is passed on to the learner. Either way the learner
    // checkpoints and tells the actors to stop; this process waits for them.
    let stop = crate::shutdown::stop_flag()?;
    let mut forwarded = false;
    let status = loop {
        if let Some(status) = learner.try_wait().context("waiting for the learner")? {
            break status;
        }
        if stop.load(std::sync::atomic::Ordering::Relaxed) && !forwarded {
            // SAFETY: kill(2) on the pid of a child we have not yet reaped.
            unsafe { libc::kill(learner.id() as libc::pid_t, libc::SIGINT) };
            forwarded = true;
        }
        std::thread::sleep(Duration::from_millis(100));
    };
    for actor in &mut actors {
        wait_or_kill(actor, Duration::from_secs(30));
    }
    if status.success() || interrupted(status) {
        eprintln!("run folder: {}", run_dir.display());
        Ok(())
    } else {
        Err(CliError::Runtime(anyhow!(
            "the learner exited with {status}"
        )))
    }
}

/// Whether a child ended because of Ctrl-C (SIGINT) rather than an error.
fn interrupted(status: ExitStatus) -> bool {
    use std::os::unix::process::ExitStatusExt;
    status.signal() == Some(2) || status.code() == Some(130)
}

fn wait_or_kill(child: &mut Child, grace: Duration) {
    let deadline = std::time::Instant::now() + grace;
    while std::time::Instant::now() < deadline {
        if let Ok(Some(_)) = child.try_wait() {
            return;
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    let _ = child.kill();
    let _ = child.wait();
}

fn stop_all(learner: &mut Child, actors: &mut [Child]) {
    for child in actors.iter_mut().chain(std::iter::once(learner)) {
        let _ = child.kill();
        let _ = child.wait();
    }
}
