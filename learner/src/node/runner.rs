//! The learner's synchronous side: takes one [`Event`] at a time from the
//! [transport](super::transport) and owns everything else: the [roster](super::roster), the
//! intake, the trainer, the credits, the schedules of evaluations and checkpoints, and the
//! metrics. The evaluation and checkpoint schedules are asked after every event, from one
//! place (`Runner::schedules`); credits and presence once per [`Runner::turn`].

use std::path::Path;
use std::time::{Duration, Instant};

use csr_config::Config;
use csr_protocol::{
    ActorStats, Credit, EpisodeChunk, EvalResult, Hello, Presence, RejectReason, RunInfo,
};

use super::evaluation::{Evaluations, Settled};
use super::roster::{Greeting, Roster};
use super::transport::{Event, Transport};
use super::{LearnerOptions, LearnerSummary, run_shapes};
use crate::checkpoint;
use crate::error::LearnerError;
use crate::intake::{Limits, Refusal};
use crate::metrics::{self, Metrics, RollingMean, SUCCESS_WINDOW, keys};
use crate::progress::Progress;
use csr_agent::assembly::{Assembled, EpisodeAssembler};
use csr_agent::rollback::RollbackGuard;
use csr_agent::trainer::{LearnedState, RoundReport, Trainer};

/// How often the learner writes its buffered metrics to disk.
const METRICS_FLUSH_INTERVAL: Duration = Duration::from_secs(2);

/// How often credits go to the board when nothing made them due sooner.
const CREDIT_INTERVAL: Duration = Duration::from_millis(200);

/// Episodes of the task an actor may run beyond what the learner has received from it, whatever
/// the rate limiter allows (the credit window). With the limiter off (`td3.low_updates_per_step
/// = 0`; the flat SAC's `sac.updates_per_step` is always above 0) its credit is otherwise
/// unlimited, and actors faster than the learner's intake would fill its queue: a full queue
/// stalls zenoh's link readers until links are declared dead.
const CREDIT_WINDOW_EPISODES: u64 = 2;

/// Chunks beyond its credit an actor instance may send before the learner lets it go.
const CREDIT_OVERRUNS: u32 = 3;

/// How long a turn waits for its first event.
const EVENT_WAIT: Duration = Duration::from_millis(20);

/// Events taken in one turn before presence, credits and the metrics get theirs: a busy
/// intake answers in batches, and what an actor sent within one turn is held to the credit it
/// had when the turn began.
const EVENTS_PER_TURN: usize = 64;

/// The learner process's state between events.
pub struct Runner<'a> {
    config: &'a Config,
    /// [`LearnerOptions::lockstep`].
    lockstep: bool,
    transport: Transport,
    trainer: Trainer,
    metrics: Metrics,
    progress: Progress,
    assembler: EpisodeAssembler,
    limits: Limits,
    recent_successes: RollingMean,
    roster: Roster,
    evaluations: Evaluations,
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

impl<'a> Runner<'a> {
    /// Opens the transport, builds the trainer (or resumes it from the run folder's
    /// checkpoint) and broadcasts its bundle.
    pub fn start(options: &'a LearnerOptions) -> Result<Self, LearnerError> {
        let config = &options.config;
        let shapes = run_shapes(config)?;
        let info = RunInfo {
            protocol_version: csr_protocol::PROTOCOL_VERSION,
            config_toml: config.to_toml_string(),
            shapes: shapes.clone(),
        };
        let transport = Transport::open(&options.address, shapes.clone(), &info)?;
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
        let spec = csr_tasks::spec_of(&config.task)?;
        transport.publish_bundle(&trainer.bundle()?)?;
        tracing::info!(
            run = %options.address.run_id,
            listen = ?options.address.listen,
            task = %config.task.name,
            "learner ready"
        );
        Ok(Self {
            config,
            lockstep: options.lockstep,
            transport,
            metrics,
            progress: Progress::new(config.learner.total_env_steps, steps),
            assembler: EpisodeAssembler::new(shapes.obs_dim),
            limits: Limits::new(config, &spec),
            recent_successes,
            roster: Roster::default(),
            evaluations: Evaluations::new(&config.learner, steps),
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

    /// Whether the run is over: `learner.total_env_steps` (if set) reached and no evaluation
    /// out.
    pub fn reached_end(&self) -> bool {
        let total = self.config.learner.total_env_steps;
        total > 0 && self.trainer.env_steps() >= total && !self.evaluations.is_pending()
    }

    /// One turn of the learner: the events that have come (waiting at most [`EVENT_WAIT`] for
    /// the first, then taking what is already there, [`EVENTS_PER_TURN`] at most), each
    /// followed by the schedules; then presence, credits and the metrics.
    pub fn turn(&mut self) -> Result<(), LearnerError> {
        let mut wait = EVENT_WAIT;
        for _ in 0..EVENTS_PER_TURN {
            let event = self.transport.next_event(wait)?;
            let idle = matches!(event, Event::Tick);
            self.handle(event)?;
            self.schedules()?;
            if idle {
                break;
            }
            wait = Duration::ZERO;
        }
        for id in self.roster.past_grace() {
            self.let_go(&id);
        }
        self.grant_credits();
        self.flush_metrics()
    }

    /// Takes one event in.
    fn handle(&mut self, event: Event) -> Result<(), LearnerError> {
        match event {
            Event::Hello(hello) => self.hello(&hello),
            Event::Presence(change) => self.presence(change),
            Event::Chunk(chunk) => self.take_chunk(chunk)?,
            Event::Stats(stats) => self.record_actor_stats(&stats)?,
            Event::EvalResult(result) => self.eval_result(result),
            Event::Tick => {}
        }
        Ok(())
    }

    /// The evaluation and the checkpoint, from this one place, after every event: so once
    /// per episode, and a backlog of episodes that passes several multiples of
    /// `checkpoint_every_steps` is checkpointed at each. The evaluation comes first (and
    /// before the turn's credits, so that in lockstep mode one due after an episode is out
    /// before the next training episode is granted: none is while one is out): one due at the
    /// checkpoint's multiple is asked for at its step, so its row (written at that step once
    /// answered) survives a resume from it, which does not ask for it again.
    fn schedules(&mut self) -> Result<(), LearnerError> {
        self.evaluate()?;
        self.checkpoint_if_due()
    }

    /// A hello (answered with the bundle by the transport); a new instance of a known id is a
    /// restart: its old partial episode is dropped, and so is its place in a pending
    /// evaluation (the new instance never saw the request).
    fn hello(&mut self, hello: &Hello) {
        let id = &hello.actor_id;
        match self.roster.hello(hello) {
            Greeting::New => {
                tracing::info!(actor = %id, host = %hello.host, pid = hello.pid, "actor said hello");
            }
            Greeting::Again => {}
            Greeting::Restarted => {
                tracing::info!(actor = %id, "actor restarted");
                self.dropped_steps += self.assembler.forget(id) as u64;
                self.evaluations.strike(id);
            }
        }
        // At once, not at the end of the turn: an actor sends as soon as its hello is
        // answered, and what it sends is held to what it was granted.
        self.credits_due = true;
        self.grant_credits();
    }

    fn presence(&mut self, change: Presence) {
        if self.roster.presence(change) {
            self.credits_due = true;
        }
    }

    /// An actor whose token is gone for good: its partial episode is dropped, its credit and
    /// its place in a pending evaluation go, and its state is kept in case it comes back.
    fn let_go(&mut self, id: &str) {
        tracing::warn!(actor = %id, "actor left");
        self.dropped_steps += self.assembler.forget(id) as u64;
        self.roster.let_go(id);
        self.transport.remove_credit(id);
        self.evaluations.strike(id);
    }

    /// One chunk through the intake rules; a whole episode is ingested and followed by the
    /// updates of Algorithm 1, lines 16-22, and a new bundle.
    fn take_chunk(&mut self, chunk: EpisodeChunk) -> Result<(), LearnerError> {
        if let Err(refusal) = self.admit_chunk(&chunk) {
            self.transport.rejections().add(refusal.reason);
            tracing::warn!(
                actor = %chunk.actor_id,
                episode = chunk.episode_id,
                chunk = chunk.chunk_index,
                reason = ?refusal.reason,
                detail = %refusal.detail,
                "refused an episode chunk"
            );
            let actor = self.roster.actors().get(&chunk.actor_id);
            if actor.is_some_and(|a| a.overruns >= CREDIT_OVERRUNS) {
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
            self.transport.publish_bundle(&self.trainer.bundle()?)?;
        }
        if let Some(lag) = self.record_round()? {
            self.progress.set_version_lag(lag);
        }
        self.record_rejections()?;
        self.progress.set_env_steps(step);
        self.credits_due = true;
        Ok(())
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
            self.transport.stop_actors()?;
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
        let total = self.transport.rejections().total();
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
        let version = self.trainer.version();
        let Some(actor) = self.roster.get_mut(&chunk.actor_id) else {
            return Err(Refusal {
                reason: RejectReason::Unannounced,
                detail: "no hello from this actor (or it left)".into(),
            });
        };
        if chunk.instance != actor.instance {
            return Err(Refusal {
                reason: RejectReason::StaleInstance,
                detail: format!(
                    "instance {} of the actor; the learner holds instance {}",
                    chunk.instance, actor.instance
                ),
            });
        }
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
        actor.last_lag = version.saturating_sub(chunk.policy_version);
        Ok(())
    }

    /// Credits: each actor may take its received steps plus its share
    /// ([`RateLimiter::share`](csr_agent::rate_limiter::RateLimiter::share)) of what the rate limiter
    /// allows and the run has left, and never more than the credit window
    /// ([`CREDIT_WINDOW_EPISODES`]); set on the credit board, whose task publishes it at once
    /// and republishes it every 200 ms, even while the runner is in a training round.
    ///
    /// An actor checks its credit before each episode and then runs the episode whole, so all
    /// actors together produce at most what the limiter allows plus one episode each: what is
    /// in flight (sent, not yet received) is bounded by `rate_margin_steps` plus an episode per
    /// actor, and so are the policy version lag and the steps left unread when the run ends;
    /// and each actor's part of it by its window plus an episode, the limiter on or off.
    fn grant_credits(&mut self) {
        let due = self.credits_due || self.last_credit.elapsed() >= CREDIT_INTERVAL;
        if !due || self.roster.actors().is_empty() {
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
            true if self.evaluations.is_pending() => return,
            true => (u64::from(left > 0), self.trainer.version()),
            false => {
                let share = self.trainer.rate().share(self.roster.actors().len(), left);
                (share.min(self.credit_window), 0)
            }
        };
        for (id, actor) in self.roster.iter_mut() {
            let allowed = actor.received_steps.saturating_add(share);
            actor.granted_steps = actor.granted_steps.max(allowed);
            self.transport.set_credit(Credit {
                actor_id: id.clone(),
                instance: actor.instance,
                allowed_env_steps: allowed,
                policy_version,
            });
        }
        self.credits_due = false;
        self.last_credit = Instant::now();
    }

    /// A joined actor's stats, as `actor/<id>/...` metrics; stats of an actor that has not
    /// said hello (or was let go) are refused and counted as unannounced, like its chunks.
    fn record_actor_stats(&mut self, stat: &ActorStats) -> Result<(), LearnerError> {
        let actor = &stat.actor_id;
        if !self.roster.contains(actor) {
            self.transport.rejections().add(RejectReason::Unannounced);
            tracing::warn!(actor = %actor, "refused stats of an actor that has not joined");
            return Ok(());
        }
        let step = self.trainer.env_steps();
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
        Ok(())
    }

    /// An evaluation result: counted to the evaluation out, and its actor asked again.
    fn eval_result(&mut self, result: EvalResult) {
        if let Some(actor) = self.roster.get_mut(&result.actor_id) {
            actor.evaluates = true;
        }
        self.evaluations.answer(result);
    }

    /// Evaluation every `eval_every_steps` (section V-B), split over the live actors; recorded
    /// when every asked actor has answered (or left), or after `learner.eval_timeout_seconds`
    /// with the episodes that came. An actor that let an evaluation time out is not asked
    /// again until a result of its arrives (or it restarts), unless no other actor is left.
    fn evaluate(&mut self) -> Result<(), LearnerError> {
        let step = self.trainer.env_steps();
        let version = self.trainer.version();
        // The evaluators only when one is due: this runs after every event.
        if self.evaluations.is_due(step)
            && let Some(request) = self
                .evaluations
                .ask(step, version, self.roster.evaluators())
        {
            self.transport.request_eval(&request)?;
        }
        let (settled, late) = self.evaluations.settle();
        for id in late {
            tracing::warn!(
                actor = %id,
                "actor did not answer an evaluation in time; not asked again until it answers"
            );
            if let Some(actor) = self.roster.get_mut(&id) {
                actor.evaluates = false;
            }
        }
        match settled {
            Settled::Open => {}
            Settled::Recorded(eval) => {
                let metrics = &mut self.metrics;
                metrics.scalar(keys::EVAL_SUCCESS_RATE, eval.env_step, eval.success_rate)?;
                metrics.scalar(keys::EVAL_EPISODIC_RETURN, eval.env_step, eval.mean_return)?;
                metrics.flush()?;
                self.progress.set_eval_success_rate(eval.success_rate);
                tracing::info!(
                    step = eval.env_step,
                    episodes = eval.episodes,
                    success_rate = eval.success_rate,
                    "evaluation"
                );
                self.last_eval_success_rate = Some(eval.success_rate);
            }
            Settled::Dropped { id } => tracing::warn!(
                id,
                "evaluation got no result (its actors left, or it timed out); dropped"
            ),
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
    pub fn finish(mut self) -> Result<LearnerSummary, LearnerError> {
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
        self.transport.stop_actors()?;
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

    /// The per-round metrics: replay sizes, rate limiter, version lag, transport health.
    /// Returns the mean version lag over the actors, if any is known.
    fn record_round(&mut self) -> Result<Option<f64>, LearnerError> {
        let (metrics, trainer) = (&mut self.metrics, &self.trainer);
        let step = trainer.env_steps();
        let (low, high) = trainer.replay_sizes();
        metrics.scalar(keys::REPLAY_LOW_SIZE, step, low as f64)?;
        metrics.scalar(keys::REPLAY_HIGH_SIZE, step, high as f64)?;
        metrics.scalar(keys::POLICY_VERSION, step, trainer.version() as f64)?;
        let rate = trainer.rate();
        metrics.scalar(keys::UPDATES_OWED, step, rate.updates_owed() as f64)?;
        let throttling = f64::from(u8::from(rate.is_throttling()));
        metrics.scalar(keys::THROTTLING, step, throttling)?;
        metrics.scalar(keys::DROPPED_STEPS, step, self.dropped_steps as f64)?;
        let elapsed = self.started.elapsed().as_secs_f64().max(1e-9);
        metrics.scalar(keys::SPS, step, step as f64 / elapsed)?;
        let lags: Vec<u64> = self.roster.actors().values().map(|a| a.last_lag).collect();
        let mut mean_lag = None;
        if let (Some(min), Some(max)) = (lags.iter().min(), lags.iter().max()) {
            let avg = lags.iter().sum::<u64>() as f64 / lags.len() as f64;
            metrics.scalar(keys::VERSION_LAG_MIN, step, *min as f64)?;
            metrics.scalar(keys::VERSION_LAG_AVG, step, avg)?;
            metrics.scalar(keys::VERSION_LAG_MAX, step, *max as f64)?;
            mean_lag = Some(avg);
        }
        let (since, updates) = self.updates_since;
        let elapsed = since.elapsed().as_secs_f64();
        if elapsed >= 5.0 {
            metrics.scalar(keys::UPDATES_PER_SECOND, step, updates as f64 / elapsed)?;
            metrics.flush()?;
            self.updates_since = (Instant::now(), 0);
        }
        Ok(mean_lag)
    }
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

#[cfg(test)]
mod tests {
    use super::*;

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
