//! The learner process: serves the run's config and the latest bundle, receives episodes,
//! trains (the [`Trainer`]), broadcasts bundles, grants credit, schedules evaluations, writes
//! metrics and checkpoints, and tells the actors to stop at the end.

use std::collections::{HashMap, HashSet};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use csr_agent::device::Backend;
use csr_config::Config;
use csr_protocol::{
    ActorStats, AliveWatcher, BundleServer, Codec, Control, Credit, EpisodeChunk, EvalRequest,
    EvalResult, Node, Presence, Publisher, RejectReason, RunAddress, RunInfo, Shapes, Subscriber,
};
use zenoh::query::Queryable;

use crate::assembly::{Assembled, EpisodeAssembler};
use crate::checkpoint;
use crate::credits::CreditBoard;
use crate::error::LearnerError;
use crate::intake::{ChunkOrder, Limits, Refusal};
use crate::metrics::{self, Metrics, RollingMean, SUCCESS_WINDOW, keys};
use crate::progress::Progress;
use crate::rollback::RollbackGuard;
use crate::trainer::{LearnedState, RoundReport, Trainer};

/// How often the learner writes its buffered metrics to disk.
const METRICS_FLUSH_INTERVAL: Duration = Duration::from_secs(2);

/// Episodes of the task an actor may run beyond what the learner has received from it, whatever
/// the rate limiter allows (the credit window). With the limiter off (`td3.low_updates_per_step
/// = 0`; the flat SAC's `sac.updates_per_step` is always above 0) its credit is otherwise unlimited, and actors faster than the learner's intake would
/// fill its queue: a full queue stalls zenoh's link readers until links are declared dead.
const CREDIT_WINDOW_EPISODES: u64 = 2;

/// Chunks the learner's episode queue holds. An actor checks its credit before an episode and
/// then runs it whole, so what actors have in flight together is at most their credit windows
/// plus an episode each: for 64 actors of 500-step episodes in the default 250-step chunks,
/// 64 x 3 x 2 = 384 chunks, well inside the queue. Only an actor that ignores its credit can
/// fill it (and then at most this many chunks are held).
const EPISODE_QUEUE: usize = 8192;

/// Chunks taken from the episode queue in one turn of the learner's loop before presence,
/// credits, evaluations and checkpoints get theirs: a busy intake answers in batches.
const CHUNKS_PER_TURN: usize = 64;

/// How long an actor's liveliness token may be gone before the learner lets the actor go. A
/// router can withdraw and redeclare every token it forwards within milliseconds when another
/// client joins (seen in `tests/compose.rs` through `csr router`: all actors "left" and were
/// "back" 7 ms later, and a chunk in between was refused); a token back within this grace is
/// such a flicker, and nothing of the actor's is dropped. A dead actor is let go this much
/// later than its token goes (zenoh's lease is 10 s), a restarted one says hello at once.
const TOKEN_GRACE: Duration = Duration::from_secs(2);

/// How many let-go actors the learner remembers for their return, and for how long: one that
/// comes back later says hello again as a new instance (actors do after a credit silence), so
/// forgetting it loses nothing but its partial episode.
const DEPARTED_KEPT: usize = 1024;
const DEPARTED_FOR: Duration = Duration::from_secs(3600);

/// Chunks beyond its credit an actor instance may send before the learner lets it go.
const CREDIT_OVERRUNS: u32 = 3;

/// How a learner runs.
#[derive(Debug, Clone)]
pub struct LearnerOptions {
    /// The validated run configuration.
    pub config: Config,
    /// The run id and the endpoints to listen on (actors connect to them).
    pub address: RunAddress,
    /// Run folder: metrics, checkpoint.
    pub run_dir: PathBuf,
    /// Whether to go on from the run folder's checkpoint (`--resume`) instead of starting
    /// afresh; `config` is then the checkpoint's, with at most `total_env_steps` changed.
    pub resume: bool,
    /// Where the networks train (`--device`; actors always run on the CPU).
    pub backend: Backend,
    /// Lockstep mode (`--lockstep`): credit for one episode at a time, granted once the
    /// learner has trained on the last one and no evaluation is out, and naming the version
    /// the actor must hold ([`Credit::policy_version`]). With one actor a run is then a
    /// function of its config and seed.
    pub lockstep: bool,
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
    /// The largest credit granted to this instance (`Credit::allowed_env_steps`).
    granted_steps: u64,
    /// Chunks refused as beyond its credit; past [`CREDIT_OVERRUNS`] the actor is let go.
    overruns: u32,
    last_lag: u64,
    /// The last chunk taken from this instance (duplicates and replays are refused).
    order: ChunkOrder,
    /// Whether it is asked to evaluate: false once it let an evaluation time out, true again
    /// when any result of its arrives.
    evaluates: bool,
}

impl KnownActor {
    fn new(instance: u64) -> Self {
        Self {
            instance,
            received_steps: 0,
            granted_steps: 0,
            overruns: 0,
            last_lag: 0,
            order: ChunkOrder::default(),
            evaluates: true,
        }
    }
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
    let spec = csr_tasks::spec_of(&config.task)?;
    Ok(Shapes {
        task: config.task.name.clone(),
        obs_dim: spec.obs_dim,
        action_dim: spec.action_dim,
        goal_dim: spec.goal_dim,
        subgoal_dim: config.subgoal_dim(),
    })
}

/// The Zenoh side of the learner: what it serves, publishes and receives.
struct Channels {
    node: Node,
    _run_info: Queryable<()>,
    bundles: BundleServer,
    episodes: Subscriber<EpisodeChunk>,
    stats: Subscriber<ActorStats>,
    eval_results: Subscriber<EvalResult>,
    alive: AliveWatcher,
    /// The learner's own liveliness token, which actors watch.
    _learner_alive: zenoh::liveliness::LivelinessToken,
    eval_requests: Publisher<EvalRequest>,
    control: Publisher<Control>,
    credits: CreditBoard,
}

/// The learner process's state between messages.
struct Learner<'a> {
    config: &'a Config,
    /// [`LearnerOptions::lockstep`].
    lockstep: bool,
    runtime: tokio::runtime::Runtime,
    channels: Channels,
    trainer: Trainer,
    metrics: Metrics,
    progress: Progress,
    assembler: EpisodeAssembler,
    limits: Limits,
    recent_successes: RollingMean,
    actors: HashMap<String, KnownActor>,
    /// The actor ids whose liveliness token is there.
    tokens: HashSet<String>,
    /// Known actors whose liveliness token has gone, since when: let go after [`TOKEN_GRACE`]
    /// unless it comes back.
    leaving: HashMap<String, Instant>,
    /// Actors that said hello while their token was not there, since when: let go after
    /// [`TOKEN_GRACE`] unless it comes (usually it follows the hello within milliseconds).
    awaiting_token: HashMap<String, Instant>,
    /// Actors let go, kept in case the same instance comes back (its token returns after a
    /// pause or a network cut that outlasted zenoh's lease on this side only), since when:
    /// at most [`DEPARTED_KEPT`] of them, for at most [`DEPARTED_FOR`].
    departed: HashMap<String, (KnownActor, Instant)>,
    pending_eval: Option<PendingEval>,
    next_eval: u64,
    eval_ids: u64,
    last_eval_success_rate: Option<f64>,
    next_checkpoint: u64,
    /// When the last checkpoint was taken, and at which env step.
    last_checkpoint: (Instant, u64),
    checkpoints: checkpoint::Writer,
    credits_due: bool,
    last_credit: Instant,
    /// [`CREDIT_WINDOW_EPISODES`] of the task, in env steps.
    credit_window: u64,
    last_flush: Instant,
    /// The `transport/rejected_messages` value last written.
    recorded_rejections: Option<u64>,
    dropped_steps: u64,
    started: Instant,
    updates_since: (Instant, u64),
    /// The last good learned state, for a round with a non-finite loss.
    rollback: RollbackGuard<LearnedState>,
}

/// Runs the learner until `learner.total_env_steps` (if set) or until `stop` is set; then
/// checkpoints and tells the actors to stop.
pub fn run(
    options: &LearnerOptions,
    stop: Arc<AtomicBool>,
) -> Result<LearnerSummary, LearnerError> {
    let mut learner = Learner::start(options)?;
    let total = options.config.learner.total_env_steps;
    loop {
        let reached_total = total > 0 && learner.trainer.env_steps() >= total;
        if stop.load(Ordering::Relaxed) || (reached_total && learner.pending_eval.is_none()) {
            break;
        }
        learner.admit_actors();
        learner.follow_presence()?;
        learner.receive_episodes()?;
        learner.grant_credits();
        learner.record_actor_stats()?;
        learner.evaluate()?;
        learner.flush_metrics()?;
        learner.checkpoint_if_due()?;
    }
    learner.finish()
}

/// Whether a checkpoint is due at `steps`: the step schedule has reached `next_step`, or
/// `minutes` (> 0) have passed since the last one (`since`, taken at `last_steps`) and the run
/// has moved since.
fn checkpoint_due(
    steps: u64,
    next_step: u64,
    (since, last_steps): (Duration, u64),
    minutes: f64,
) -> bool {
    let late = minutes > 0.0 && since.as_secs_f64() >= minutes * 60.0;
    steps >= next_step || (late && steps > last_steps)
}

/// The first multiple of `every` after `step` (`every` > 0).
fn next_multiple(step: u64, every: u64) -> u64 {
    (step / every + 1) * every
}

/// The rolling training success of a run resumed from its checkpoint: the last
/// [`SUCCESS_WINDOW`] episode successes its `metrics.csv` kept (the rows up to the checkpoint),
/// so that `charts/success_rate` goes on as if the run had not stopped.
fn resumed_successes(run_dir: &Path) -> Result<RollingMean, LearnerError> {
    let rows = metrics::read_rows(&metrics::csv_path(run_dir))?;
    let successes: Vec<f64> = rows
        .iter()
        .filter(|row| row.key == keys::EPISODE_SUCCESS)
        .map(|row| row.value)
        .collect();
    let mut recent = RollingMean::new(SUCCESS_WINDOW);
    for &success in &successes[successes.len().saturating_sub(SUCCESS_WINDOW)..] {
        recent.push(success);
    }
    Ok(recent)
}

/// Forgets the let-go actors that left more than [`DEPARTED_FOR`] ago, then the oldest beyond
/// [`DEPARTED_KEPT`].
fn prune_departed<T>(departed: &mut HashMap<String, (T, Instant)>, now: Instant) {
    departed.retain(|_, (_, since)| now.saturating_duration_since(*since) < DEPARTED_FOR);
    while departed.len() > DEPARTED_KEPT {
        let oldest = departed.iter().min_by_key(|(_, (_, since))| *since);
        let Some(id) = oldest.map(|(id, _)| id.clone()) else {
            break;
        };
        departed.remove(&id);
    }
}

/// The actors an evaluation asks (and waits for): those that have sent training data (a hello
/// alone does not make an evaluator) and did not let their last evaluation time out; all that
/// have sent data when every one of them did.
fn evaluators(actors: &HashMap<String, KnownActor>) -> HashSet<String> {
    let working = || actors.iter().filter(|(_, a)| a.received_steps > 0);
    let answering: HashSet<String> = working()
        .filter(|(_, a)| a.evaluates)
        .map(|(id, _)| id.clone())
        .collect();
    match answering.is_empty() {
        true => working().map(|(id, _)| id.clone()).collect(),
        false => answering,
    }
}

impl<'a> Learner<'a> {
    /// Opens the session, declares everything, builds the trainer and broadcasts version 0.
    fn start(options: &'a LearnerOptions) -> Result<Self, LearnerError> {
        let config = &options.config;
        let shapes = run_shapes(config)?;
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(1)
            .enable_all()
            .build()?;
        let (session, keys) = runtime.block_on(options.address.open_learner())?;
        let node = Node::new(session, keys.clone(), Codec::default(), shapes.clone());
        let info = RunInfo {
            protocol_version: csr_protocol::PROTOCOL_VERSION,
            config_toml: config.to_toml_string(),
            shapes: shapes.clone(),
        };
        let channels = runtime.block_on(async {
            Ok::<_, LearnerError>(Channels {
                _run_info: node.serve_run_info(&info).await?,
                bundles: node.serve_bundles().await?,
                episodes: node
                    .subscribe_queued(keys.episodes_all(), EPISODE_QUEUE)
                    .await?,
                stats: node.subscribe(keys.stats_all()).await?,
                eval_results: node.subscribe(keys.eval_result_all()).await?,
                alive: node.watch_alive().await?,
                _learner_alive: node.declare_learner_alive().await?,
                eval_requests: node.publisher(keys.eval_request()).await?,
                control: node.publisher(keys.control()).await?,
                credits: CreditBoard::start(runtime.handle(), node.clone()),
                node,
            })
        })?;
        let (trainer, metrics, recent_successes) = if options.resume {
            let (trainer, state) = checkpoint::resume(&options.run_dir, options.backend)
                .map_err(LearnerError::Resume)?;
            tracing::info!(
                env_steps = state.env_steps,
                episodes = state.episodes,
                version = state.version,
                "resuming from the checkpoint"
            );
            let metrics = Metrics::resume(&options.run_dir, state.env_steps)?;
            let recent_successes = resumed_successes(&options.run_dir)?;
            (trainer, metrics, recent_successes)
        } else {
            let trainer = Trainer::new(config, shapes.clone(), options.backend)?;
            let metrics = Metrics::create(&options.run_dir)?;
            (trainer, metrics, RollingMean::new(SUCCESS_WINDOW))
        };
        let steps = trainer.env_steps();
        let progress = Progress::new(config.learner.total_env_steps, steps);
        let spec = csr_tasks::spec_of(&config.task)?;
        let limits = Limits::new(config, &spec);
        runtime.block_on(channels.bundles.publish(&trainer.bundle()?))?;
        tracing::info!(
            run = %options.address.run_id,
            listen = ?options.address.listen,
            task = %config.task.name,
            "learner ready"
        );
        Ok(Self {
            config,
            lockstep: options.lockstep,
            runtime,
            channels,
            metrics,
            progress,
            assembler: EpisodeAssembler::new(shapes.obs_dim),
            limits,
            recent_successes,
            actors: HashMap::new(),
            tokens: HashSet::new(),
            leaving: HashMap::new(),
            awaiting_token: HashMap::new(),
            departed: HashMap::new(),
            pending_eval: None,
            next_eval: next_multiple(steps, config.learner.eval_every_steps),
            eval_ids: 0,
            last_eval_success_rate: None,
            // A new run checkpoints at once, so that its folder never holds a run without a
            // checkpoint: a learner that crashes before its first periodic one and is started
            // again with `--resume-existing` (compose's restart policy) goes on from step 0
            // instead of finding a run it cannot resume.
            next_checkpoint: if options.resume {
                next_multiple(steps, config.learner.checkpoint_every_steps)
            } else {
                0
            },
            last_checkpoint: (Instant::now(), steps),
            checkpoints: checkpoint::Writer::new(
                &options.run_dir,
                config.learner.keep_network_snapshots,
            ),
            credits_due: true,
            last_credit: Instant::now(),
            credit_window: CREDIT_WINDOW_EPISODES * spec.max_episode_steps as u64,
            last_flush: Instant::now(),
            recorded_rejections: None,
            dropped_steps: 0,
            started: Instant::now(),
            updates_since: (Instant::now(), 0),
            rollback: RollbackGuard::new(
                trainer.learned_state()?,
                config.learner.max_non_finite_rounds,
            ),
            trainer,
        })
    }

    /// Actors that said hello (a query on their own `hello/<id>` key, answered with the
    /// bundle); a new instance of a known id is a restart: its old partial episode is dropped,
    /// and so is its place in a pending evaluation (the new instance never saw the request).
    /// An actor whose liveliness token is not there is let go after [`TOKEN_GRACE`] unless
    /// the token comes.
    fn admit_actors(&mut self) {
        while let Some(hello) = self.channels.bundles.try_hello() {
            let id = &hello.actor_id;
            // A hello is a new start: whatever a departed instance of this id had is gone.
            self.departed.remove(id);
            let known = self.actors.entry(id.clone()).or_insert_with(|| {
                tracing::info!(actor = %id, host = %hello.host, pid = hello.pid, "actor said hello");
                KnownActor::new(hello.instance)
            });
            if known.instance != hello.instance {
                tracing::info!(actor = %id, "actor restarted");
                *known = KnownActor::new(hello.instance);
                self.dropped_steps += self.assembler.forget(id) as u64;
                if let Some(eval) = self.pending_eval.as_mut() {
                    eval.waiting.remove(id);
                }
            }
            if !self.tokens.contains(id) && !self.leaving.contains_key(id) {
                self.awaiting_token
                    .entry(id.clone())
                    .or_insert_with(Instant::now);
            }
            self.credits_due = true;
        }
        // At once, not at the end of the loop's turn: an actor sends as soon as its hello is
        // answered, and what it sends is held to what it was granted.
        self.grant_credits();
    }

    /// Liveliness: an actor whose token has been gone for [`TOKEN_GRACE`] is let go: it loses
    /// its partial episode, its credit and its place in a pending evaluation; the others go
    /// on. A token back within the grace changes nothing.
    fn follow_presence(&mut self) -> Result<(), LearnerError> {
        let alive = &self.channels.alive;
        while let Some(change) = self.runtime.block_on(async {
            tokio::time::timeout(Duration::ZERO, alive.recv())
                .await
                .ok()
        }) {
            match change? {
                Presence::Joined(id) => {
                    self.tokens.insert(id.clone());
                    self.awaiting_token.remove(&id);
                    if self.leaving.remove(&id).is_some() {
                        tracing::info!(actor = %id, "actor's liveliness token back within the grace");
                    } else if let Some((actor, _)) = self.departed.remove(&id) {
                        // Back after a pause longer than zenoh's lease: the same instance, so
                        // its credit and chunk order go on where they were.
                        tracing::info!(actor = %id, "actor back");
                        self.actors.insert(id, actor);
                        self.credits_due = true;
                    } else {
                        tracing::info!(actor = %id, "actor alive");
                    }
                }
                Presence::Left(id) => {
                    self.tokens.remove(&id);
                    if self.actors.contains_key(&id) {
                        self.leaving.entry(id).or_insert_with(Instant::now);
                    }
                }
            }
        }
        let gone: Vec<String> = (self.leaving.iter())
            .chain(&self.awaiting_token)
            .filter(|(_, since)| since.elapsed() >= TOKEN_GRACE)
            .map(|(id, _)| id.clone())
            .collect();
        for id in gone {
            self.leaving.remove(&id);
            self.awaiting_token.remove(&id);
            self.let_go(&id);
        }
        Ok(())
    }

    /// An actor whose token is gone for good: its partial episode is dropped, its credit and
    /// its place in a pending evaluation go, and its state is kept in case it comes back.
    fn let_go(&mut self, id: &str) {
        tracing::warn!(actor = %id, "actor left");
        self.dropped_steps += self.assembler.forget(id) as u64;
        if let Some(actor) = self.actors.remove(id) {
            self.departed.insert(id.to_owned(), (actor, Instant::now()));
            prune_departed(&mut self.departed, Instant::now());
        }
        self.channels.credits.remove(id);
        if let Some(eval) = self.pending_eval.as_mut() {
            eval.waiting.remove(id);
        }
    }

    /// Waits a little for the next chunk, then takes what else is queued, up to
    /// [`CHUNKS_PER_TURN`] chunks in all.
    fn receive_episodes(&mut self) -> Result<(), LearnerError> {
        let episodes = &self.channels.episodes;
        let chunk = self.runtime.block_on(async {
            tokio::time::timeout(Duration::from_millis(20), episodes.recv())
                .await
                .ok()
        });
        let Some(chunk) = chunk.transpose()? else {
            return Ok(());
        };
        // A hello may have arrived while this call waited for the chunk.
        self.admit_actors();
        self.take_chunk(chunk)?;
        for _ in 1..CHUNKS_PER_TURN {
            match self.channels.episodes.try_recv()? {
                Some(chunk) => self.take_chunk(chunk)?,
                None => break,
            }
        }
        Ok(())
    }

    /// One chunk through the intake rules; a whole episode is ingested and followed by the
    /// updates of Algorithm 1, lines 16-22, a new bundle, and the evaluation and checkpoint
    /// if they are due.
    fn take_chunk(&mut self, chunk: EpisodeChunk) -> Result<(), LearnerError> {
        if let Err(refusal) = self.admit_chunk(&chunk) {
            self.channels.node.rejections().add(refusal.reason);
            tracing::warn!(
                actor = %chunk.actor_id,
                episode = chunk.episode_id,
                chunk = chunk.chunk_index,
                reason = ?refusal.reason,
                detail = %refusal.detail,
                "refused an episode chunk"
            );
            let overran = self.actors.get(&chunk.actor_id).map(|a| a.overruns);
            if overran.is_some_and(|n| n >= CREDIT_OVERRUNS) {
                tracing::warn!(
                    actor = %chunk.actor_id,
                    "actor ran past its credit {CREDIT_OVERRUNS} times; letting it go"
                );
                self.let_go(&chunk.actor_id);
            }
            return Ok(());
        }
        let episode = match self.assembler.push(chunk) {
            Assembled::Pending => return Ok(()),
            Assembled::Gap { dropped_steps } => {
                self.dropped_steps += dropped_steps as u64;
                return Ok(());
            }
            Assembled::Episode(episode) => episode,
        };
        self.trainer.ingest(&episode)?;
        let step = self.trainer.env_steps();
        let sum = |values: &[f32]| f64::from(values.iter().sum::<f32>());
        let metrics = &mut self.metrics;
        metrics.scalar(keys::EPISODIC_RETURN, step, sum(&episode.rewards))?;
        metrics.scalar(keys::EPISODIC_LENGTH, step, episode.steps() as f64)?;
        let success = f64::from(u8::from(episode.success));
        metrics.scalar(keys::EPISODE_SUCCESS, step, success)?;
        let rate = self.recent_successes.push(success);
        metrics.scalar(keys::SUCCESS_RATE, step, rate)?;
        metrics.scalar(
            keys::INTRINSIC_REWARD,
            step,
            sum(&episode.intrinsic_rewards),
        )?;

        let report = self.trainer.train_round()?;
        let rolled_back = self.guard_round(&report)?;
        let metrics = &mut self.metrics;
        if !rolled_back {
            for (term, value) in &report.losses {
                metrics.scalar(&keys::loss(term), step, f64::from(*value))?;
            }
            for (term, value) in &report.diagnostics {
                metrics.scalar(&keys::diagnostic(term), step, f64::from(*value))?;
            }
            for (cells, value) in &report.success_by_goal_distance {
                let key = keys::train_success_by_goal_distance(*cells);
                metrics.scalar(&key, step, f64::from(*value))?;
            }
        }
        self.updates_since.1 += report.low_updates + report.high_updates;
        if report.changed_weights() || rolled_back {
            let bundle = self.trainer.bundle()?;
            self.runtime
                .block_on(self.channels.bundles.publish(&bundle))?;
        }
        let lag = record_round(
            &mut self.metrics,
            &self.trainer,
            &self.actors,
            self.dropped_steps,
            self.started,
            &mut self.updates_since,
        )?;
        if let Some(lag) = lag {
            self.progress.set_version_lag(lag);
        }
        self.record_rejections()?;
        self.progress.set_env_steps(step);
        self.credits_due = true;
        // Here and not only between turns: a turn may take many episodes (a backlog), and
        // each episode that passes a multiple of `checkpoint_every_steps` is followed by a
        // checkpoint. The evaluation comes first, as in the run loop: one due at the same
        // multiple is asked for at the checkpoint's step, so its row (written at that step
        // once answered) survives a resume from it, which does not ask for it again.
        self.evaluate()?;
        self.checkpoint_if_due()
    }

    /// A round with a NaN or infinite loss is dropped: the trainer goes back to the last good
    /// learned state ([`RollbackGuard`]), the round's losses are not recorded and its weights
    /// never leave the learner; the rollback is counted and logged. Past
    /// `learner.max_non_finite_rounds` the actors are told to stop and the run ends with
    /// [`LearnerError::NonFiniteLoss`]. Returns whether the round was rolled back.
    fn guard_round(&mut self, report: &RoundReport) -> Result<bool, LearnerError> {
        let Some((term, value)) = report.non_finite_loss() else {
            self.rollback
                .finite_round(|| self.trainer.learned_state())?;
            return Ok(false);
        };
        let env_steps = self.trainer.env_steps();
        let Some(good) = self.rollback.non_finite_round() else {
            self.metrics.flush()?;
            self.runtime
                .block_on(self.channels.control.put(&Control::Stop))?;
            return Err(LearnerError::NonFiniteLoss {
                term,
                value,
                env_steps,
                rounds: self.rollback.failures(),
            });
        };
        self.trainer.roll_back(good)?;
        tracing::warn!(
            loss = term,
            value,
            env_steps,
            in_a_row = self.rollback.failures(),
            "a loss went non-finite: the round is dropped and the weights rolled back"
        );
        let rolled_back = self.rollback.rolled_back() as f64;
        (self.metrics).scalar(keys::ROLLED_BACK_ROUNDS, env_steps, rolled_back)?;
        self.metrics.flush()?;
        Ok(true)
    }

    /// Writes the buffered metrics every [`METRICS_FLUSH_INTERVAL`], so that `metrics.csv` and
    /// TensorBoard are never more than that behind.
    fn flush_metrics(&mut self) -> Result<(), LearnerError> {
        if self.last_flush.elapsed() >= METRICS_FLUSH_INTERVAL {
            self.record_rejections()?;
            self.metrics.flush()?;
            self.last_flush = Instant::now();
        }
        Ok(())
    }

    /// `transport/rejected_messages` when it has changed since it was last written (or was
    /// never written): after every round, and at every flush, so that a refusal shows even
    /// when no episode follows it (messages other than chunks are refused on other queues).
    fn record_rejections(&mut self) -> Result<(), LearnerError> {
        let total = self.channels.node.rejections().total();
        if self.recorded_rejections != Some(total) {
            let step = self.trainer.env_steps();
            self.metrics
                .scalar(keys::REJECTED_MESSAGES, step, total as f64)?;
            self.recorded_rejections = Some(total);
        }
        Ok(())
    }

    /// The intake rules of [`crate::intake`]; an admitted chunk is counted to its actor.
    fn admit_chunk(&mut self, chunk: &EpisodeChunk) -> Result<(), Refusal> {
        if !self.actors.contains_key(&chunk.actor_id) {
            // Its hello may have come in since this round's admissions: an actor publishes
            // as soon as its hello is answered.
            self.admit_actors();
        }
        let Some(actor) = self.actors.get_mut(&chunk.actor_id) else {
            return Err(Refusal {
                reason: RejectReason::Unannounced,
                detail: "no hello from this actor (or it left)".into(),
            });
        };
        self.limits.check(chunk).map_err(|detail| Refusal {
            reason: RejectReason::Implausible,
            detail,
        })?;
        if !actor.order.advance(chunk) {
            return Err(Refusal {
                reason: RejectReason::Duplicate,
                detail: "this chunk or a later one was already taken".into(),
            });
        }
        let after = actor.received_steps + chunk.steps() as u64;
        let ceiling = actor.granted_steps + self.limits.max_episode_steps as u64;
        if after > ceiling {
            actor.overruns += 1;
            return Err(Refusal {
                reason: RejectReason::BeyondCredit,
                detail: format!(
                    "it would bring the actor to {after} env steps, past its credit of {} and \
                     one episode",
                    actor.granted_steps
                ),
            });
        }
        actor.received_steps = after;
        actor.last_lag = self.trainer.version().saturating_sub(chunk.policy_version);
        Ok(())
    }

    /// Credits: each actor may take its received steps plus its share
    /// ([`RateLimiter::share`](crate::rate_limiter::RateLimiter::share)) of what the rate limiter
    /// allows and the run has left, and never more than the credit window
    /// ([`CREDIT_WINDOW_EPISODES`]); set on the [`CreditBoard`], whose task publishes it at once
    /// and republishes it every 200 ms, even while this loop is in a training round.
    ///
    /// An actor checks its credit before each episode and then runs the episode whole, so all
    /// actors together produce at most what the limiter allows plus one episode each: what is
    /// in flight (sent, not yet received) is bounded by `rate_margin_steps` plus an episode per
    /// actor, and so are the policy version lag and the steps left unread when the run ends;
    /// and each actor's part of it by its window plus an episode, the limiter on or off.
    fn grant_credits(&mut self) {
        let due = self.credits_due || self.last_credit.elapsed() >= Duration::from_millis(200);
        if !due || self.actors.is_empty() {
            return;
        }
        let total = self.config.learner.total_env_steps;
        let left = match total {
            0 => u64::MAX,
            total => total.saturating_sub(self.trainer.env_steps()),
        };
        // Lockstep: one episode past what was received (each received episode has had its
        // round by now), on this round's weights, and none while an evaluation is out: its
        // episodes come before the next training episode.
        let (share, policy_version) = match self.lockstep {
            true if self.pending_eval.is_some() => return,
            true => (u64::from(left > 0), self.trainer.version()),
            false => {
                let share = self.trainer.rate().share(self.actors.len(), left);
                (share.min(self.credit_window), 0)
            }
        };
        for (id, actor) in &mut self.actors {
            let allowed = actor.received_steps.saturating_add(share);
            actor.granted_steps = actor.granted_steps.max(allowed);
            self.channels.credits.set(Credit {
                actor_id: id.clone(),
                instance: actor.instance,
                allowed_env_steps: allowed,
                policy_version,
            });
        }
        self.credits_due = false;
        self.last_credit = Instant::now();
    }

    /// Each joined actor's stats, as `actor/<id>/...` metrics; stats of an actor that has not
    /// said hello (or was let go) are refused and counted as unannounced, like its chunks.
    fn record_actor_stats(&mut self) -> Result<(), LearnerError> {
        while let Some(stat) = self.channels.stats.try_recv()? {
            if !self.actors.contains_key(&stat.actor_id) {
                self.channels
                    .node
                    .rejections()
                    .add(RejectReason::Unannounced);
                tracing::warn!(actor = %stat.actor_id, "refused stats of an actor that has not joined");
                continue;
            }
            let step = self.trainer.env_steps();
            let actor = &stat.actor_id;
            let metrics = &mut self.metrics;
            let sps = f64::from(stat.steps_per_second);
            metrics.scalar(&keys::actor_steps_per_second(actor), step, sps)?;
            let env_steps = stat.env_steps as f64;
            metrics.scalar(&keys::actor_metric(actor, "env_steps"), step, env_steps)?;
            let version = stat.policy_version as f64;
            metrics.scalar(&keys::actor_metric(actor, "policy_version"), step, version)?;
            let throttled = stat.throttled_seconds;
            metrics.scalar(
                &keys::actor_metric(actor, "throttled_seconds"),
                step,
                throttled,
            )?;
            metrics.flush()?;
        }
        Ok(())
    }

    /// Evaluation every `eval_every_steps` (section V-B), split over the live actors; recorded
    /// when every asked actor has answered (or left), or after `learner.eval_timeout_seconds`
    /// with the episodes that came. An actor that let an evaluation time out is not asked
    /// again until a result of its arrives (or it restarts), unless no other actor is left.
    fn evaluate(&mut self) -> Result<(), LearnerError> {
        let learner = &self.config.learner;
        let step = self.trainer.env_steps();
        let due = self.pending_eval.is_none() && step >= self.next_eval;
        let evaluators = match due {
            true => evaluators(&self.actors),
            false => HashSet::new(),
        };
        if !evaluators.is_empty() {
            self.eval_ids += 1;
            let per_actor = learner.eval_episodes.div_ceil(evaluators.len()) as u32;
            let request = EvalRequest {
                id: self.eval_ids,
                policy_version: self.trainer.version(),
                episodes: per_actor,
                goal: None,
            };
            self.runtime
                .block_on(self.channels.eval_requests.put(&request))?;
            self.pending_eval = Some(PendingEval {
                id: self.eval_ids,
                env_step: step,
                waiting: evaluators,
                successes: 0,
                episodes: 0,
                returns: Vec::new(),
                asked: Instant::now(),
            });
            while self.next_eval <= step {
                self.next_eval += learner.eval_every_steps;
            }
        }
        while let Some(result) = self.channels.eval_results.try_recv()? {
            if let Some(actor) = self.actors.get_mut(&result.actor_id) {
                actor.evaluates = true;
            }
            let pending = self.pending_eval.as_mut();
            // One answer per asked actor; anything else is not counted.
            if let Some(eval) = pending.filter(|e| e.id == result.request_id)
                && eval.waiting.remove(&result.actor_id)
            {
                eval.successes += result.successes;
                eval.episodes += result.episodes;
                eval.returns.extend(result.returns);
            }
        }
        let Some(eval) = &self.pending_eval else {
            return Ok(());
        };
        let answered = eval.waiting.is_empty() && eval.episodes > 0;
        let expired = eval.asked.elapsed().as_secs_f64() > learner.eval_timeout_seconds;
        if expired {
            for id in &eval.waiting {
                tracing::warn!(
                    actor = %id,
                    evaluation = eval.id,
                    "actor did not answer an evaluation in time; not asked again until it answers"
                );
                if let Some(actor) = self.actors.get_mut(id) {
                    actor.evaluates = false;
                }
            }
        }
        if answered || (expired && eval.episodes > 0) {
            let rate = f64::from(eval.successes) / f64::from(eval.episodes);
            let mean_return = eval.returns.iter().sum::<f32>() / eval.returns.len() as f32;
            self.metrics
                .scalar(keys::EVAL_SUCCESS_RATE, eval.env_step, rate)?;
            let mean_return = f64::from(mean_return);
            self.metrics
                .scalar(keys::EVAL_EPISODIC_RETURN, eval.env_step, mean_return)?;
            self.metrics.flush()?;
            self.progress.set_eval_success_rate(rate);
            tracing::info!(
                step = eval.env_step,
                episodes = eval.episodes,
                success_rate = rate,
                "evaluation"
            );
            self.last_eval_success_rate = Some(rate);
            self.pending_eval = None;
        } else if expired || (eval.waiting.is_empty() && eval.episodes == 0) {
            tracing::warn!(
                id = eval.id,
                "evaluation got no result (its actors left, or it timed out); dropped"
            );
            self.pending_eval = None;
        }
        Ok(())
    }

    /// Every `checkpoint_every_steps` env steps, or `checkpoint_every_minutes` after the last
    /// one: serialises the trainer here and hands the files to the background writer. Records
    /// a write that has finished.
    fn checkpoint_if_due(&mut self) -> Result<(), LearnerError> {
        if let Some(saved) = self.checkpoints.poll()? {
            self.record_checkpoint(&saved)?;
        }
        let due = checkpoint_due(
            self.trainer.env_steps(),
            self.next_checkpoint,
            (self.last_checkpoint.0.elapsed(), self.last_checkpoint.1),
            self.config.learner.checkpoint_every_minutes,
        );
        if !due {
            return Ok(());
        }
        let started = Instant::now();
        let contents = checkpoint::Contents::of(&self.trainer)?;
        self.metrics.scalar(
            keys::CHECKPOINT_SERIALISE_SECONDS,
            self.trainer.env_steps(),
            started.elapsed().as_secs_f64(),
        )?;
        if let Some(saved) = self.checkpoints.start(contents)? {
            self.record_checkpoint(&saved)?;
        }
        self.next_checkpoint = next_multiple(
            self.trainer.env_steps(),
            self.config.learner.checkpoint_every_steps,
        );
        self.last_checkpoint = (Instant::now(), self.trainer.env_steps());
        Ok(())
    }

    /// Logs and records, at the step it was taken, the size and write time of a checkpoint
    /// that is on disk.
    fn record_checkpoint(&mut self, saved: &checkpoint::Saved) -> Result<(), LearnerError> {
        let step = saved.env_steps;
        let megabytes = saved.bytes as f64 / 1e6;
        tracing::info!(
            step,
            megabytes = format!("{megabytes:.1}"),
            seconds = format!("{:.2}", saved.seconds),
            "checkpoint written"
        );
        self.metrics
            .scalar(keys::CHECKPOINT_MEGABYTES, step, megabytes)?;
        self.metrics
            .scalar(keys::CHECKPOINT_SECONDS, step, saved.seconds)?;
        Ok(())
    }

    /// The final checkpoint (after any write in flight), then `Control::Stop` to the actors.
    fn finish(mut self) -> Result<LearnerSummary, LearnerError> {
        if let Some(saved) = self.checkpoints.wait()? {
            self.record_checkpoint(&saved)?;
        }
        self.checkpoints
            .start(checkpoint::Contents::of(&self.trainer)?)?;
        let saved = self
            .checkpoints
            .wait()?
            .expect("the final write was started");
        self.record_checkpoint(&saved)?;
        let checkpoint = saved.path;
        self.record_rejections()?;
        self.metrics.flush()?;
        self.progress.finish();
        self.runtime
            .block_on(self.channels.control.put(&Control::Stop))?;
        tracing::info!(
            steps = self.trainer.env_steps(),
            checkpoint = %checkpoint.display(),
            "learner stopped"
        );
        // Give the stop message time to leave before the session closes.
        std::thread::sleep(Duration::from_millis(300));
        Ok(LearnerSummary {
            env_steps: self.trainer.env_steps(),
            episodes: self.trainer.episodes(),
            version: self.trainer.version(),
            last_eval_success_rate: self.last_eval_success_rate,
            checkpoint,
        })
    }
}

/// The per-round metrics: replay sizes, rate limiter, version lag, transport health. Returns
/// the mean version lag over the actors, if any is known.
fn record_round(
    metrics: &mut Metrics,
    trainer: &Trainer,
    actors: &HashMap<String, KnownActor>,
    dropped_steps: u64,
    started: Instant,
    updates_since: &mut (Instant, u64),
) -> Result<Option<f64>, LearnerError> {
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
    metrics.scalar(keys::DROPPED_STEPS, step, dropped_steps as f64)?;
    metrics.scalar(
        keys::SPS,
        step,
        step as f64 / started.elapsed().as_secs_f64().max(1e-9),
    )?;
    let lags: Vec<u64> = actors.values().map(|a| a.last_lag).collect();
    let mut mean_lag = None;
    if let (Some(min), Some(max)) = (lags.iter().min(), lags.iter().max()) {
        let avg = lags.iter().sum::<u64>() as f64 / lags.len() as f64;
        metrics.scalar(keys::VERSION_LAG_MIN, step, *min as f64)?;
        metrics.scalar(keys::VERSION_LAG_AVG, step, avg)?;
        metrics.scalar(keys::VERSION_LAG_MAX, step, *max as f64)?;
        mean_lag = Some(avg);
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
    Ok(mean_lag)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn departed_actors_are_forgotten_after_an_hour_and_beyond_the_cap_oldest_first() {
        let start = Instant::now();
        let at = |secs| start + Duration::from_secs(secs);
        let mut departed: HashMap<String, ((), Instant)> = (0..DEPARTED_KEPT as u64 + 2)
            .map(|i| (format!("a{i}"), ((), at(2 + i))))
            .collect();
        departed.insert("old".into(), ((), start));
        prune_departed(&mut departed, at(DEPARTED_FOR.as_secs() + 1));
        assert_eq!(departed.len(), DEPARTED_KEPT);
        assert!(!departed.contains_key("old"), "gone for more than an hour");
        assert!(!departed.contains_key("a0"), "the oldest beyond the cap");
        assert!(!departed.contains_key("a1"));
        assert!(departed.contains_key("a2"));
    }

    #[test]
    fn an_actor_that_let_an_evaluation_time_out_is_asked_only_when_no_other_is_left() {
        let actor = |received_steps, evaluates| KnownActor {
            received_steps,
            evaluates,
            ..KnownActor::new(1)
        };
        let ids = |set: HashSet<String>| {
            let mut ids: Vec<String> = set.into_iter().collect();
            ids.sort();
            ids
        };
        let mut actors = HashMap::from([
            ("a0".to_string(), actor(500, true)),
            ("ghost".to_string(), actor(500, false)),
            ("new".to_string(), actor(0, true)),
        ]);
        assert_eq!(
            ids(evaluators(&actors)),
            ["a0"],
            "a hello alone does not evaluate"
        );
        actors.remove("a0");
        assert_eq!(
            ids(evaluators(&actors)),
            ["ghost"],
            "the only one left with data"
        );
        actors.clear();
        assert!(evaluators(&actors).is_empty());
    }

    #[test]
    fn a_checkpoint_is_due_by_steps_or_by_minutes_once_the_run_has_moved() {
        let now = (Duration::ZERO, 1_000);
        let an_hour_ago = (Duration::from_secs(3_600), 1_000);
        assert!(!checkpoint_due(1_500, 2_000, now, 30.0));
        assert!(checkpoint_due(2_000, 2_000, now, 30.0), "the step schedule");
        assert!(
            checkpoint_due(1_500, 2_000, an_hour_ago, 30.0),
            "30 minutes passed"
        );
        assert!(
            !checkpoint_due(1_500, 2_000, an_hour_ago, 0.0),
            "minutes off"
        );
        assert!(
            !checkpoint_due(1_000, 2_000, an_hour_ago, 30.0),
            "no new step since the last checkpoint"
        );
    }
}
