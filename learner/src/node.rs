//! The learner process: serves the run's config and the latest bundle, receives episodes,
//! trains (the [`Trainer`]), broadcasts bundles, grants credit, schedules evaluations, writes
//! metrics and checkpoints, and tells the actors to stop at the end.

use std::collections::{HashMap, HashSet};
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use csr_config::Config;
use csr_protocol::{
    ActorStats, Codec, Control, Credit, EpisodeChunk, EvalRequest, EvalResult, Keys, Node,
    Presence, RunInfo, Shapes,
};
use csr_tasks::TaskOptions;

use crate::assembly::{Assembled, EpisodeAssembler};
use crate::checkpoint;
use crate::error::LearnerError;
use crate::metrics::{Metrics, keys};
use crate::progress::Progress;
use crate::trainer::Trainer;

/// How long an evaluation may wait for its results before it is recorded as it stands.
const EVAL_TIMEOUT: Duration = Duration::from_secs(300);

/// How a learner runs.
#[derive(Debug, Clone)]
pub struct LearnerOptions {
    /// The validated run configuration.
    pub config: Config,
    /// The run id (`csr/<run_id>/...`).
    pub run_id: String,
    /// Zenoh endpoints to listen on, e.g. `tcp/127.0.0.1:7447`.
    pub listen: Vec<String>,
    /// Zenoh endpoints to connect to (usually none).
    pub connect: Vec<String>,
    /// Run folder: metrics, checkpoint.
    pub run_dir: PathBuf,
}

/// What the learner did, when it stops.
#[derive(Debug, Clone, PartialEq)]
pub struct LearnerSummary {
    /// Env steps received.
    pub env_steps: u64,
    /// Episodes received.
    pub episodes: u64,
    /// Final policy version.
    pub version: u64,
    /// Success rate of the last evaluation, if one finished.
    pub last_eval_success_rate: Option<f64>,
    /// Where the final checkpoint is.
    pub checkpoint: PathBuf,
}

/// An actor instance the learner has heard from.
struct KnownActor {
    instance: u64,
    received_steps: u64,
    last_lag: u64,
}

/// An evaluation waiting for its results.
struct PendingEval {
    id: u64,
    env_step: u64,
    /// Actors asked that have not answered yet (an actor that leaves is struck off).
    waiting: HashSet<String>,
    successes: u32,
    episodes: u32,
    returns: Vec<f32>,
    asked: Instant,
}

/// The shapes of a run: from the task the config names.
pub fn run_shapes(config: &Config) -> Result<Shapes, LearnerError> {
    let task = csr_tasks::make(
        &config.task.name,
        TaskOptions {
            distractors: config.task.distractors,
            ..TaskOptions::default()
        },
    )?;
    let spec = task.spec();
    Ok(Shapes {
        task: config.task.name.clone(),
        obs_dim: spec.obs_dim,
        action_dim: spec.action_dim,
        goal_dim: spec.goal_dim,
        subgoal_dim: config.representation.causal_dim,
    })
}

/// Runs the learner until `learner.total_env_steps` (if set) or until `stop` is set; then
/// checkpoints and tells the actors to stop.
pub fn run(
    options: &LearnerOptions,
    stop: Arc<AtomicBool>,
) -> Result<LearnerSummary, LearnerError> {
    let config = &options.config;
    let shapes = run_shapes(config)?;
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()?;
    let keys = Keys::new(&options.run_id)?;
    let codec = Codec::default();
    let session = runtime.block_on(csr_protocol::open(csr_protocol::peer_config(
        &options.listen,
        &options.connect,
    )?))?;
    let node = Node::new(session, keys.clone(), codec, shapes.clone());
    let info = RunInfo {
        protocol_version: csr_protocol::PROTOCOL_VERSION,
        config_toml: config.to_toml_string(),
        shapes: shapes.clone(),
    };
    let (_run_info, mut bundles, episodes, stats, eval_results, alive) =
        runtime.block_on(async {
            Ok::<_, LearnerError>((
                node.serve_run_info(&info).await?,
                node.serve_bundles().await?,
                node.subscribe::<EpisodeChunk>(keys.episodes_all()).await?,
                node.subscribe::<ActorStats>(keys.stats_all()).await?,
                node.subscribe::<EvalResult>(keys.eval_result_all()).await?,
                node.watch_alive().await?,
            ))
        })?;
    let eval_requests = runtime.block_on(node.publisher::<EvalRequest>(keys.eval_request()))?;
    let control = runtime.block_on(node.publisher::<Control>(keys.control()))?;
    let mut credits = HashMap::new();

    let mut trainer = Trainer::new(config, shapes.clone())?;
    let mut metrics = Metrics::create(&options.run_dir)?;
    let mut progress = Progress::new(config.learner.total_env_steps);
    runtime.block_on(bundles.publish(&trainer.bundle()?))?;
    tracing::info!(run = %options.run_id, listen = ?options.listen, task = %config.task.name, "learner ready");

    let mut assembler = EpisodeAssembler::new(shapes.obs_dim);
    let mut actors: HashMap<String, KnownActor> = HashMap::new();
    let mut pending_eval: Option<PendingEval> = None;
    let mut next_eval = config.learner.eval_every_steps;
    let mut next_checkpoint = config.learner.checkpoint_every_steps;
    let mut eval_ids = 0u64;
    let mut last_eval_success_rate = None;
    let mut last_credit = Instant::now() - Duration::from_secs(1);
    let mut dropped_steps = 0u64;
    let started = Instant::now();
    let mut updates_since = (Instant::now(), 0u64);
    let total = config.learner.total_env_steps;

    loop {
        let reached_total = total > 0 && trainer.env_steps() >= total;
        if stop.load(Ordering::Relaxed) || (reached_total && pending_eval.is_none()) {
            break;
        }
        // Actors joining (their hello came with the bundle query) and leaving.
        while let Some(hello) = bundles.try_hello() {
            let known = actors.entry(hello.actor_id.clone()).or_insert(KnownActor {
                instance: hello.instance,
                received_steps: 0,
                last_lag: 0,
            });
            if known.instance != hello.instance {
                tracing::info!(actor = %hello.actor_id, "actor restarted");
                *known = KnownActor {
                    instance: hello.instance,
                    received_steps: 0,
                    last_lag: 0,
                };
                dropped_steps += assembler.forget(&hello.actor_id) as u64;
            }
            last_credit = Instant::now() - Duration::from_secs(1);
        }
        while let Some(change) = runtime.block_on(async {
            tokio::time::timeout(Duration::ZERO, alive.recv())
                .await
                .ok()
        }) {
            match change? {
                Presence::Joined(id) => tracing::info!(actor = %id, "actor alive"),
                Presence::Left(id) => {
                    tracing::warn!(actor = %id, "actor left");
                    dropped_steps += assembler.forget(&id) as u64;
                    actors.remove(&id);
                    credits.remove(&id);
                    if let Some(eval) = pending_eval.as_mut() {
                        eval.waiting.remove(&id);
                    }
                }
            }
        }

        // Episodes: wait a little for the next chunk.
        let chunk = runtime.block_on(async {
            tokio::time::timeout(Duration::from_millis(20), episodes.recv())
                .await
                .ok()
        });
        if let Some(chunk) = chunk {
            let chunk = chunk?;
            let lag = trainer.version().saturating_sub(chunk.policy_version);
            if let Some(actor) = actors.get_mut(&chunk.actor_id) {
                actor.received_steps += chunk.steps() as u64;
                actor.last_lag = lag;
            }
            match assembler.push(chunk) {
                Assembled::Pending => {}
                Assembled::Gap { dropped_steps: n } => dropped_steps += n as u64,
                Assembled::Episode(episode) => {
                    trainer.ingest(&episode)?;
                    let step = trainer.env_steps();
                    metrics.scalar(
                        keys::EPISODIC_RETURN,
                        step,
                        episode.rewards.iter().sum::<f32>().into(),
                    )?;
                    metrics.scalar(keys::EPISODIC_LENGTH, step, episode.steps() as f64)?;
                    metrics.scalar(
                        keys::SUCCESS_RATE,
                        step,
                        f64::from(u8::from(episode.success)),
                    )?;
                    metrics.scalar(
                        keys::INTRINSIC_REWARD,
                        step,
                        episode.intrinsic_rewards.iter().sum::<f32>().into(),
                    )?;
                    // Algorithm 1, lines 16-22, then the new weights go out.
                    let report = trainer.train_round()?;
                    for (term, value) in &report.losses {
                        metrics.scalar(&keys::loss(term), step, f64::from(*value))?;
                    }
                    updates_since.1 += report.low_updates + report.high_updates;
                    if report.changed_weights() {
                        runtime.block_on(bundles.publish(&trainer.bundle()?))?;
                    }
                    record_round(
                        &mut metrics,
                        &trainer,
                        &actors,
                        dropped_steps,
                        node.rejections().total(),
                        started,
                        &mut updates_since,
                    )?;
                    progress.set_env_steps(step);
                    last_credit = Instant::now() - Duration::from_secs(1);
                }
            }
        }

        // Credits: each actor may take its received steps plus an equal share of what the rate
        // limiter allows (republished often, since only the newest counts).
        if last_credit.elapsed() >= Duration::from_millis(200) && !actors.is_empty() {
            let share = trainer.rate().env_steps_allowed() / actors.len() as u64;
            for (id, actor) in &actors {
                if !credits.contains_key(id) {
                    let publisher = runtime.block_on(node.publisher::<Credit>(keys.credit(id)?))?;
                    credits.insert(id.clone(), publisher);
                }
                let credit = Credit {
                    actor_id: id.clone(),
                    instance: actor.instance,
                    allowed_env_steps: actor.received_steps.saturating_add(share),
                };
                runtime.block_on(credits[id].put(&credit))?;
            }
            last_credit = Instant::now();
        }

        while let Some(stat) = stats.try_recv()? {
            let step = trainer.env_steps();
            let actor = &stat.actor_id;
            metrics.scalar(
                &keys::actor_steps_per_second(actor),
                step,
                f64::from(stat.steps_per_second),
            )?;
            metrics.scalar(
                &keys::actor_metric(actor, "env_steps"),
                step,
                stat.env_steps as f64,
            )?;
            metrics.scalar(
                &keys::actor_metric(actor, "policy_version"),
                step,
                stat.policy_version as f64,
            )?;
            metrics.scalar(
                &keys::actor_metric(actor, "throttled_seconds"),
                step,
                stat.throttled_seconds,
            )?;
            metrics.flush()?;
        }

        // Evaluation every `eval_every_steps` (section V-B): split over the live actors.
        if pending_eval.is_none() && trainer.env_steps() >= next_eval && !actors.is_empty() {
            eval_ids += 1;
            let per_actor = config.learner.eval_episodes.div_ceil(actors.len()) as u32;
            runtime.block_on(eval_requests.put(&EvalRequest {
                id: eval_ids,
                policy_version: trainer.version(),
                episodes: per_actor,
                goal: None,
            }))?;
            pending_eval = Some(PendingEval {
                id: eval_ids,
                env_step: trainer.env_steps(),
                waiting: actors.keys().cloned().collect(),
                successes: 0,
                episodes: 0,
                returns: Vec::new(),
                asked: Instant::now(),
            });
            while next_eval <= trainer.env_steps() {
                next_eval += config.learner.eval_every_steps;
            }
        }
        while let Some(result) = eval_results.try_recv()? {
            if let Some(eval) = pending_eval.as_mut().filter(|e| e.id == result.request_id) {
                eval.waiting.remove(&result.actor_id);
                eval.successes += result.successes;
                eval.episodes += result.episodes;
                eval.returns.extend(result.returns);
            }
        }
        if let Some(eval) = &pending_eval {
            let answered = eval.waiting.is_empty() && eval.episodes > 0;
            let expired = eval.asked.elapsed() > EVAL_TIMEOUT;
            if answered || (expired && eval.episodes > 0) {
                let rate = f64::from(eval.successes) / f64::from(eval.episodes);
                let mean_return = eval.returns.iter().sum::<f32>() / eval.returns.len() as f32;
                metrics.scalar(keys::EVAL_SUCCESS_RATE, eval.env_step, rate)?;
                metrics.scalar(
                    keys::EVAL_EPISODIC_RETURN,
                    eval.env_step,
                    mean_return.into(),
                )?;
                metrics.flush()?;
                progress.set_eval_success_rate(rate);
                tracing::info!(
                    step = eval.env_step,
                    episodes = eval.episodes,
                    success_rate = rate,
                    "evaluation"
                );
                last_eval_success_rate = Some(rate);
                pending_eval = None;
            } else if expired || (eval.waiting.is_empty() && eval.episodes == 0) {
                tracing::warn!(
                    id = eval.id,
                    "evaluation got no result (its actors left, or it timed out); dropped"
                );
                pending_eval = None;
            }
        }

        if trainer.env_steps() >= next_checkpoint {
            checkpoint::save(&trainer, &options.run_dir)?;
            while next_checkpoint <= trainer.env_steps() {
                next_checkpoint += config.learner.checkpoint_every_steps;
            }
        }
    }

    let checkpoint = checkpoint::save(&trainer, &options.run_dir)?;
    metrics.flush()?;
    progress.finish();
    runtime.block_on(control.put(&Control::Stop))?;
    tracing::info!(steps = trainer.env_steps(), checkpoint = %checkpoint.display(), "learner stopped");
    // Give the stop message time to leave before the session closes.
    std::thread::sleep(Duration::from_millis(300));
    Ok(LearnerSummary {
        env_steps: trainer.env_steps(),
        episodes: trainer.episodes(),
        version: trainer.version(),
        last_eval_success_rate,
        checkpoint,
    })
}

/// The per-round metrics: replay sizes, rate limiter, version lag, transport health.
fn record_round(
    metrics: &mut Metrics,
    trainer: &Trainer,
    actors: &HashMap<String, KnownActor>,
    dropped_steps: u64,
    rejected: u64,
    started: Instant,
    updates_since: &mut (Instant, u64),
) -> Result<(), LearnerError> {
    let step = trainer.env_steps();
    let (low, high) = trainer.replay_sizes();
    metrics.scalar(keys::REPLAY_LOW_SIZE, step, low as f64)?;
    metrics.scalar(keys::REPLAY_HIGH_SIZE, step, high as f64)?;
    metrics.scalar(keys::POLICY_VERSION, step, trainer.version() as f64)?;
    metrics.scalar(
        keys::UPDATES_OWED,
        step,
        trainer.rate().updates_owed() as f64,
    )?;
    metrics.scalar(
        keys::THROTTLING,
        step,
        f64::from(u8::from(trainer.rate().is_throttling())),
    )?;
    metrics.scalar(keys::REJECTED_MESSAGES, step, rejected as f64)?;
    metrics.scalar(keys::DROPPED_STEPS, step, dropped_steps as f64)?;
    metrics.scalar(
        keys::SPS,
        step,
        step as f64 / started.elapsed().as_secs_f64().max(1e-9),
    )?;
    let lags: Vec<u64> = actors.values().map(|a| a.last_lag).collect();
    if let (Some(min), Some(max)) = (lags.iter().min(), lags.iter().max()) {
        let avg = lags.iter().sum::<u64>() as f64 / lags.len() as f64;
        metrics.scalar(keys::VERSION_LAG_MIN, step, *min as f64)?;
        metrics.scalar(keys::VERSION_LAG_AVG, step, avg)?;
        metrics.scalar(keys::VERSION_LAG_MAX, step, *max as f64)?;
    }
    let elapsed = updates_since.0.elapsed().as_secs_f64();
    if elapsed >= 5.0 {
        metrics.scalar(
            keys::UPDATES_PER_SECOND,
            step,
            updates_since.1 as f64 / elapsed,
        )?;
        metrics.flush()?;
        *updates_since = (Instant::now(), 0);
    }
    Ok(())
}
