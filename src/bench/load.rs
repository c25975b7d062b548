//! `csr bench load`: many synthetic actors against one learner process on loopback, as fast as
//! they can publish, for a bounded time: what the learner's intake takes, refuses and loses.
//!
//! The learner is this binary's `csr learner` on a PointMaze-U config with training switched
//! off (no TD3, representation or RND updates, no evaluation), so the numbers are those of the
//! intake and the ingest into the replay buffers and the episode store. Each synthetic actor
//! has its own Zenoh session, says hello, takes the bundle, and then publishes whole 500-step
//! episodes on its own key as fast as its credit lets it, as a real actor does. With training
//! off the rate limiter grants everything, so the only limit is the learner's credit window
//! (two episodes beyond what it has received from the actor): the actors go at the intake's
//! pace.

use std::process::{Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, anyhow};
use clap::Args;
use csr_protocol::{
    Codec, Credit, EpisodeChunk, Hello, HighLevelDecision, Node, PROTOCOL_VERSION, RunAddress,
};

use crate::CliError;

/// How long the learner gets after the last episode is published to take what is in flight.
const DRAIN: Duration = Duration::from_secs(15);

/// Flags of `csr bench load`.
#[derive(Debug, Args)]
pub struct LoadBenchArgs {
    /// Synthetic actors.
    #[arg(long, default_value_t = 64)]
    actors: usize,
    /// Seconds the actors publish.
    #[arg(long, default_value_t = 20.0)]
    seconds: f64,
}

/// Runs `csr bench load`.
pub fn run(args: LoadBenchArgs) -> Result<(), CliError> {
    if args.actors == 0 || !(args.seconds.is_finite() && args.seconds > 0.0) {
        return Err(CliError::Usage(anyhow!(
            "--actors must be at least 1 and --seconds positive"
        )));
    }
    let dir = std::env::temp_dir().join(format!("csr-bench-load-{}", std::process::id()));
    let run_dir = dir.join("run");
    let endpoint = csr_protocol::free_loopback_endpoint().context("picking a loopback port")?;
    let run_id = format!("load{}", std::process::id());
    let exe = std::env::current_exe().context("locating the csr binary")?;
    let sets = [
        "td3.low_updates_per_step=0",
        "td3.high_updates_per_step=0",
        "representation.update_every_episodes=1000000000",
        "exploration.rnd=false",
        "learner.eval_every_steps=1000000000000",
        "learner.checkpoint_every_steps=1000000000000",
        "learner.episode_store_episodes=2000",
    ];
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    let log_path = dir.join("learner.log");
    let log = std::fs::File::create(&log_path)
        .with_context(|| format!("creating {}", log_path.display()))?;
    let mut learner = Command::new(&exe);
    learner
        .args(["learner", "--config", "configs/pointmaze-u.toml"])
        .args(["--listen", &endpoint, "--run-id", &run_id, "--run-dir"])
        .arg(&run_dir)
        .stdout(Stdio::null())
        .stderr(Stdio::from(log));
    for set in sets {
        learner.args(["--set", set]);
    }
    let mut learner = learner.spawn().context("starting the learner")?;
    let pid = learner.id();

    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .context("starting the tokio runtime")?;
    let sent = Arc::new(AtomicU64::new(0));
    let failed = Arc::new(AtomicU64::new(0));
    // Set when the publishing time is up; actors check it between episodes (and yield, so
    // that the runtime's timers run however fast they publish).
    let publishing = Arc::new(AtomicBool::new(true));
    let address = RunAddress {
        run_id: run_id.clone(),
        listen: Vec::new(),
        connect: vec![endpoint.clone()],
        zenoh_config: None,
    };
    let started = runtime.block_on(async {
        let mut tasks = Vec::new();
        for k in 0..args.actors {
            let (address, sent, failed, publishing) = (
                address.clone(),
                Arc::clone(&sent),
                Arc::clone(&failed),
                Arc::clone(&publishing),
            );
            tasks.push(tokio::spawn(async move {
                let node = synthetic_actor(k, &address, &sent, &publishing).await;
                if let Err(err) = &node {
                    eprintln!("synthetic actor {k} did not join: {err}");
                    failed.fetch_add(1, Ordering::Relaxed);
                }
                node.ok()
            }));
        }
        // Publishing starts as each actor has joined; the clock runs from the first call.
        let started = Instant::now();
        tokio::time::sleep(Duration::from_secs_f64(args.seconds)).await;
        publishing.store(false, Ordering::Relaxed);
        let mut sessions = Vec::new();
        for task in tasks {
            sessions.extend(task.await.ok().flatten());
        }
        (started, sessions)
    });
    let (started, sessions) = started;
    let publish_seconds = started.elapsed().as_secs_f64();
    // Let the learner drain its queues, then read its memory and stop it. The actors' sessions
    // stay open meanwhile: a `put` returns once its message is queued, and closing a session
    // drops what its queues still hold; and a learner that saw an actor leave refuses what
    // arrives from it after (the episodes this bench used to count as lost).
    std::thread::sleep(DRAIN);
    let peak_rss_mb = peak_rss_kb(pid).map(|kb| kb as f64 / 1024.0);
    // SAFETY: kill(2) on the pid of a child we have not yet reaped.
    unsafe { libc::kill(pid as libc::pid_t, libc::SIGINT) };
    let status = learner.wait().context("waiting for the learner")?;
    drop(sessions);
    if !status.success() {
        return Err(CliError::Runtime(anyhow!(
            "the learner exited with {status}"
        )));
    }
    let state =
        csr_learner::checkpoint::read_state(&csr_learner::checkpoint::checkpoint_dir(&run_dir))
            .context("reading the learner's final checkpoint")?;
    let refused = last_metric(&run_dir, "transport/rejected_messages").unwrap_or(0.0) as u64;
    let dropped = last_metric(&run_dir, "transport/dropped_steps").unwrap_or(0.0) as u64;

    let sent = sent.load(Ordering::Relaxed);
    let received = state.episodes;
    let lost = sent.saturating_sub(received + refused);
    println!(
        "{} synthetic actors ({} failed to join), {:.1} s of publishing, 500-step episodes:",
        args.actors,
        failed.load(Ordering::Relaxed),
        publish_seconds
    );
    println!(
        "  episodes sent {sent}, received {received}, refused {refused}, lost {lost}; \
         dropped partial-episode steps {dropped}"
    );
    println!(
        "  learner ingest {:.0} env steps/s ({} steps), peak memory {}",
        state.env_steps as f64 / publish_seconds,
        state.env_steps,
        peak_rss_mb.map_or_else(|| "-".into(), |mb| format!("{mb:.0} MB"))
    );
    if lost > 0 || refused > 0 {
        // Keep the learner's log, which says what it refused and who left.
        return Err(CliError::Runtime(anyhow!(
            "{lost} episodes lost, {refused} refused; the learner's log is {}",
            log_path.display()
        )));
    }
    let _ = std::fs::remove_dir_all(&dir);
    Ok(())
}

/// One synthetic actor: joins like a real one, then publishes whole episodes while it has
/// credit until told to stop, counting them in `sent`. Returns its node and its liveliness token: the session must
/// stay open, and the actor present, until the learner has taken what is in flight.
async fn synthetic_actor(
    k: usize,
    address: &RunAddress,
    sent: &AtomicU64,
    publishing: &AtomicBool,
) -> Result<(Node, impl Send + use<>), csr_protocol::ProtocolError> {
    let timeout = Duration::from_secs(60);
    let (session, keys) = address.open().await?;
    let codec = Codec::default();
    let info = csr_protocol::fetch_run_info(&session, &keys, codec, timeout).await?;
    let config = csr_config::Config::from_toml_str(&info.config_toml, "the run config")
        .map_err(|e| csr_protocol::ProtocolError::Refused(e.to_string()))?;
    let node = Node::new(session, keys.clone(), codec, info.shapes.clone());
    let id = format!("load-{k}");
    let alive = node.declare_alive(&id).await?;
    let hello = Hello {
        protocol_version: PROTOCOL_VERSION,
        actor_id: id.clone(),
        instance: k as u64 + 1,
        shapes: info.shapes.clone(),
        host: String::new(),
        pid: std::process::id(),
    };
    node.fetch_latest_bundle(&hello, timeout).await?;
    let credit = node.subscribe_latest::<Credit>(keys.credit(&id)?).await?;
    let chunks = node.publisher::<EpisodeChunk>(keys.episodes(&id)?).await?;
    chunks.wait_matched(timeout).await?;
    let steps = 500;
    let mut episode = csr_protocol::bench::sample_chunk(&info.shapes, steps);
    episode.actor_id = id;
    episode.instance = hello.instance;
    episode.high_level = (0..steps)
        .step_by(config.hierarchy.subgoal_interval)
        .map(|t| HighLevelDecision {
            step: t as u32,
            action: vec![1.0; info.shapes.subgoal_dim],
            by_count: false,
            candidate: Vec::new(),
        })
        .collect();
    let (mut episode_id, mut published, mut allowed) = (0, 0, 0);
    while publishing.load(Ordering::Relaxed) {
        if published >= allowed {
            // Out of credit: wait for more (briefly, so that the end of publishing is seen).
            let wait = tokio::time::timeout(Duration::from_millis(50), credit.recv()).await;
            if let Ok(grant) = wait
                && let grant = grant?
                && grant.instance == hello.instance
            {
                allowed = grant.allowed_env_steps;
            }
            continue;
        }
        episode.episode_id = episode_id;
        chunks.put(&episode).await?;
        sent.fetch_add(1, Ordering::Relaxed);
        published += steps as u64;
        episode_id += 1;
        tokio::task::yield_now().await;
    }
    drop(chunks);
    Ok((node, alive))
}

/// The peak resident memory of process `pid` (`VmHWM`), in kB.
fn peak_rss_kb(pid: u32) -> Option<u64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

/// The last value of `key` in a run folder's `metrics.csv`.
fn last_metric(run_dir: &std::path::Path, key: &str) -> Option<f64> {
    let rows = csr_learner::metrics::read_rows(&run_dir.join("metrics.csv")).ok()?;
    rows.into_iter()
        .rev()
        .find(|row| row.key == key)
        .map(|row| row.value)
}
