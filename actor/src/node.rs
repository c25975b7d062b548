//! The actor process: joins a run over Zenoh, then runs training episodes with the newest
//! bundle it has and publishes them, within the learner's credit; answers evaluation requests.

use std::collections::VecDeque;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use csr_config::Config;
use csr_protocol::{
    ActorStats, Bundle, BundleReceiver, Codec, Control, Credit, EpisodeChunk, EvalRequest,
    EvalResult, Hello, LearnerWatcher, Node, PROTOCOL_VERSION, Publisher, RunAddress, RunInfo,
    Subscriber,
};
use csr_tasks::Task;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use zenoh::liveliness::LivelinessToken;

use crate::error::ActorError;
use csr_agent::policies::Policies;
use csr_agent::rollout::{EpisodeLabel, Mode, run_episode};

/// How an actor joins a run.
#[derive(Debug, Clone)]
pub struct ActorOptions {
    /// The run to join and the learner's endpoints (`connect`).
    pub address: RunAddress,
    /// This actor's id, unique in the run.
    pub actor_id: String,
    /// Steps per published chunk (long episodes travel in pieces).
    pub chunk_steps: usize,
    /// How long to wait for the learner when joining.
    pub join_timeout: Duration,
    /// How long a throttled actor waits without hearing any credit for its instance (the
    /// learner sends it every 200 ms) before it joins the learner again as a new instance, on
    /// a new zenoh session.
    pub credit_silence: Duration,
    /// How long an actor waits with the learner gone before it closes its zenoh session,
    /// opens a new one and joins again (within `join_timeout`, or it exits with that error):
    /// after a network cut the old session may never reconnect.
    pub reopen_after: Duration,
}

/// What an actor did, when it stops.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ActorSummary {
    /// Training env steps taken.
    pub env_steps: u64,
    /// Training episodes finished.
    pub episodes: u64,
    /// Seconds spent waiting for credit.
    pub throttled_seconds: f64,
}

/// The actor's subscriptions and publications.
struct Channels {
    chunks: Publisher<EpisodeChunk>,
    stats: Publisher<ActorStats>,
    eval_results: Publisher<EvalResult>,
    credit: Subscriber<Credit>,
    eval_requests: Subscriber<EvalRequest>,
    control: Subscriber<Control>,
    bundles: BundleReceiver,
}

/// Counters of one actor's life.
struct Counters {
    env_steps: u64,
    episodes: u64,
    /// Training env steps taken since this actor (re)joined the learner it has now: what the
    /// learner's credit counts.
    joined_steps: u64,
    allowed_env_steps: u64,
    /// The bundle version the next episode must run on ([`Credit::policy_version`]).
    required_version: u64,
    throttled: Duration,
    started: Instant,
    /// Bundles that did not load or probed non-finite.
    refused_bundles: u64,
}

impl Counters {
    /// The stats message the learner records as `actor/<id>/...`.
    fn stats(
        &self,
        actor_id: &str,
        policies: &Policies,
        bundles: &BundleReceiver,
        node: &Node,
    ) -> ActorStats {
        ActorStats {
            actor_id: actor_id.to_string(),
            env_steps: self.env_steps,
            episodes: self.episodes,
            steps_per_second: (self.env_steps as f64
                / self.started.elapsed().as_secs_f64().max(1e-9))
                as f32,
            policy_version: policies.version(),
            // A restarted learner's bundles may carry a lower version than the networks held.
            version_lag: bundles.version().saturating_sub(policies.version()),
            throttled_seconds: self.throttled.as_secs_f64(),
            rejected_messages: node.rejections().total() + self.refused_bundles,
        }
    }
}

/// How often a throttled actor (one waiting for credit) still publishes its stats.
const STATS_WHILE_THROTTLED: Duration = Duration::from_secs(1);

/// Runs an actor until the learner says stop or `stop` is set (Ctrl-C).
pub fn run(options: &ActorOptions, stop: Arc<AtomicBool>) -> Result<ActorSummary, ActorError> {
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()?;
    let codec = Codec::default();
    let (session, keys) = runtime.block_on(options.address.open())?;
    tracing::info!(
        run = %options.address.run_id,
        actor = %options.actor_id,
        connect = ?options.address.connect,
        timeout = ?options.join_timeout,
        "looking for the learner"
    );
    let info: RunInfo = runtime.block_on(csr_protocol::fetch_run_info(
        &session,
        &keys,
        codec,
        options.join_timeout,
    ))?;
    let config = Config::from_toml_str(&info.config_toml, "the learner's run config")?;
    let mut task = csr_tasks::from_config(&config.task)?;
    let shapes = csr_agent::policies::shapes(&config, &task);
    shapes.check(&info.shapes)?;
    let node = Node::new(session, keys.clone(), codec, shapes.clone());
    let mut link = runtime.block_on(Link::new(node, &options.actor_id))?;

    // A new instance for every (re)join: the learner's credit and its duplicate checks are per
    // instance, so a learner that comes back sees a fresh actor.
    let mut hello = Hello {
        protocol_version: PROTOCOL_VERSION,
        actor_id: options.actor_id.clone(),
        instance: rand::rng().random(),
        shapes,
        host: std::env::var("HOSTNAME").unwrap_or_default(),
        pid: std::process::id(),
    };
    let id = &options.actor_id;
    let (mut channels, first) = runtime.block_on(join(&link.node, &hello, options.join_timeout))?;
    let mut policies = Policies::from_bundle(&config, &first)?;
    tracing::info!(actor = %id, version = first.version, "joined");

    let base_seed = episode_seed_base(config.learner.seed, id);
    let mut seeds = EpisodeSeeds::new(base_seed);
    let mut counters = Counters {
        env_steps: 0,
        episodes: 0,
        joined_steps: 0,
        allowed_env_steps: 0,
        required_version: 0,
        throttled: Duration::ZERO,
        started: Instant::now(),
        refused_bundles: 0,
    };
    let stopping = |channels: &Channels| {
        stop.load(Ordering::Relaxed)
            || matches!(
                channels.control.try_recv(),
                Ok(Some(Control::Stop)) | Err(_)
            )
    };

    let mut learner_lost = false;
    let mut lost_since = Instant::now();
    // Evaluation requests whose version has not come yet.
    let mut deferred_evals: VecDeque<EvalRequest> = VecDeque::new();
    'episodes: loop {
        if stopping(&channels) {
            break;
        }
        // The rate limiter's credit: wait while it is used up (the learner is behind). The
        // newest bundle is taken up while waiting (credit usually follows a new bundle), and
        // an evaluation the learner asks for meanwhile is answered at once: the learner waits
        // for it, at the end of a run before it stops.
        let mut last_stats = Instant::now();
        // Since when this wait has heard no credit for this instance.
        let mut silent_since = Instant::now();
        loop {
            let rejoin_because = match link.learner.try_recv()? {
                Some(false) => {
                    if !learner_lost {
                        // From the first loss: a token that comes and goes does not put the
                        // reopen off.
                        lost_since = Instant::now();
                    }
                    learner_lost = true;
                    tracing::warn!(
                        actor = %id,
                        version = policies.version(),
                        "lost the learner; keeping the networks it has and waiting for a \
                         learner to come back"
                    );
                    None
                }
                // A learner is back (restarted, resumed, or out of a pause or a cut): hello
                // again, as a new instance, and start over on its credit. Even the same
                // learner cannot go on with the old instance's count: what was in flight when
                // the link went is lost, and its credit follows what arrived.
                Some(true) if learner_lost => {
                    learner_lost = false;
                    Some(Rejoin::SameSession)
                }
                // Gone for longer than a restart takes: after a cut the session itself may never
                // reconnect (the learner closed its link meanwhile, and neither side hears of
                // the other again). A new session connects afresh; the join on it waits for the
                // learner's answer up to `join_timeout`.
                _ if learner_lost && lost_since.elapsed() >= options.reopen_after => {
                    tracing::warn!(
                        actor = %id,
                        seconds = lost_since.elapsed().as_secs(),
                        "no learner for a while; opening a new zenoh session"
                    );
                    learner_lost = false;
                    Some(Rejoin::NewSession)
                }
                // The learner is there (its token is) but none of its credit, sent every
                // 200 ms even while it trains, reached this instance: the routes between the
                // learner and this session can be lost when the actor reconnects after a cut
                // (zenoh #1886), and declaring the channels again on the same session did not
                // always bring them back (in CI the next hello on it went unanswered). A new
                // session is a new link, with every route declared afresh.
                _ if !learner_lost && silent_since.elapsed() >= options.credit_silence => {
                    tracing::warn!(
                        actor = %id,
                        seconds = silent_since.elapsed().as_secs(),
                        "no credit from the learner; joining it again on a new zenoh session"
                    );
                    Some(Rejoin::NewSession)
                }
                _ => None,
            };
            if let Some(rejoin_as) = rejoin_because {
                // A stop waiting on the old channels would go with them.
                if stopping(&channels) {
                    break 'episodes;
                }
                // The session a rejoin leaves, closed once its channels are gone.
                let left_session = match rejoin_as {
                    Rejoin::SameSession => None,
                    Rejoin::NewSession => {
                        let old;
                        (link, old) = runtime.block_on(link.reopen(
                            &options.address,
                            id,
                            options.join_timeout,
                        ))?;
                        Some(old)
                    }
                };
                let version;
                (channels, version) = runtime.block_on(rejoin(
                    &link.node,
                    &config,
                    options.join_timeout,
                    &mut hello,
                    channels,
                    &mut policies,
                    &mut counters,
                ))?;
                tracing::info!(actor = %id, version, "{}", rejoin_as.joined());
                // The learner that asked for them is gone or counts this instance as new.
                deferred_evals.clear();
                silent_since = Instant::now();
                if let Some(old) = left_session {
                    runtime.block_on(old.close());
                }
            }
            if let Some(bundle) = channels.bundles.try_newer()? {
                take_bundle(&config, &bundle, &mut policies, &mut counters, id);
            }
            while let Some(request) = channels.eval_requests.try_recv()? {
                deferred_evals.push_back(request);
            }
            // Each on the version it asks for or a newer one: the bundle may come after the
            // request. Its own random numbers, so that when it runs leaves training alone.
            while let Some(request) = deferred_evals
                .front()
                .filter(|r| r.policy_version <= policies.version())
            {
                let result = evaluate(
                    &mut task,
                    &mut policies,
                    &config,
                    id,
                    request,
                    0.0, // the paper's protocol: deterministic
                    &mut StdRng::seed_from_u64(eval_seed(base_seed, request.policy_version)),
                    &mut |_| {},
                )?;
                runtime.block_on(channels.eval_results.put(&result))?;
                deferred_evals.pop_front();
            }
            if counters.joined_steps < counters.allowed_env_steps
                && policies.version() >= counters.required_version
            {
                break;
            }
            if let Some(credit) = channels.credit.try_recv()?
                && credit.instance == hello.instance
            {
                // Round again: a bundle sent with the credit is taken up first.
                counters.allowed_env_steps = credit.allowed_env_steps;
                counters.required_version = credit.policy_version;
                silent_since = Instant::now();
                continue;
            }
            if stopping(&channels) {
                break 'episodes;
            }
            // A throttled actor still reports, so its waiting shows in the metrics.
            if last_stats.elapsed() >= STATS_WHILE_THROTTLED {
                let stats = counters.stats(id, &policies, &channels.bundles, &link.node);
                runtime.block_on(channels.stats.put(&stats))?;
                last_stats = Instant::now();
            }
            let waited = Instant::now();
            std::thread::sleep(Duration::from_millis(5));
            counters.throttled += waited.elapsed();
        }

        let seed = seeds.next(policies.version());
        let mut rng = StdRng::seed_from_u64(seed);
        let label = EpisodeLabel {
            actor_id: id.clone(),
            instance: hello.instance,
            episode_id: counters.episodes,
            seed,
        };
        let goal = task.sample_training_goal(&mut rng);
        let mut failed = None;
        let outcome = run_episode(
            &mut task,
            &mut policies,
            &config,
            Mode::Train,
            label,
            &goal,
            options.chunk_steps,
            &mut rng,
            &mut |chunk| {
                if failed.is_none()
                    && let Err(err) = runtime.block_on(channels.chunks.put(&chunk))
                {
                    failed = Some(err);
                }
            },
        )?;
        if let Some(err) = failed {
            return Err(err.into());
        }
        counters.env_steps += outcome.steps as u64;
        counters.joined_steps += outcome.steps as u64;
        counters.episodes += 1;
        let stats = counters.stats(id, &policies, &channels.bundles, &link.node);
        runtime.block_on(channels.stats.put(&stats))?;
    }
    tracing::info!(actor = %id, steps = counters.env_steps, "stopping");
    Ok(ActorSummary {
        env_steps: counters.env_steps,
        episodes: counters.episodes,
        throttled_seconds: counters.throttled.as_secs_f64(),
    })
}

/// How an actor joins the learner again.
#[derive(Debug, Clone, Copy)]
enum Rejoin {
    /// On the session it has (a learner is back on it).
    SameSession,
    /// On a new session ([`Link::reopen`]).
    NewSession,
}

impl Rejoin {
    /// What the actor logs once joined.
    fn joined(self) -> &'static str {
        match self {
            Rejoin::SameSession => "a learner is back; joined it again",
            Rejoin::NewSession => "joined the learner again on a new session",
        }
    }
}

/// The actor's zenoh session: its node, its liveliness token (there for as long as the
/// session holds it) and its watcher of the learner's token (one per session, so a learner
/// lost during a rejoin still shows).
struct Link {
    node: Node,
    alive: LivelinessToken,
    learner: LearnerWatcher,
}

impl Link {
    /// Declares the actor's token and the learner's watcher on `node`.
    async fn new(node: Node, id: &str) -> Result<Self, ActorError> {
        let alive = node.declare_alive(id).await?;
        let learner = node.watch_learner().await?;
        Ok(Link {
            node,
            alive,
            learner,
        })
    }

    /// A new session on `address`, with a token and a watcher of its own, in place of this
    /// one, which is returned to be closed once the channels on it are gone (closed earlier,
    /// the actor's stop check would read their end as a stop). This session's token is
    /// undeclared first, so a learner that still sees it sees it go before the new one comes
    /// (normally within its grace: `token back within the grace`). An open that fails (a
    /// client's connect refused) is tried again every second for up to `timeout`. The new
    /// node goes on counting refusals where this one left off ([`Node::on_session`]).
    async fn reopen(
        self,
        address: &RunAddress,
        id: &str,
        timeout: Duration,
    ) -> Result<(Self, Node), ActorError> {
        let Link { node, alive, .. } = self;
        if let Err(err) = alive.undeclare().await {
            tracing::warn!(actor = %id, %err, "undeclaring the liveliness token");
        }
        let deadline = Instant::now() + timeout;
        let (session, keys) = loop {
            match address.open().await {
                Ok(opened) => break opened,
                Err(err) if Instant::now() < deadline => {
                    tracing::warn!(actor = %id, %err, "opening a new zenoh session; trying again");
                    tokio::time::sleep(Duration::from_secs(1)).await;
                }
                Err(err) => return Err(err.into()),
            }
        };
        Ok((Link::new(node.on_session(session, keys), id).await?, node))
    }
}

/// Declares the actor's channels and says `hello` to the learner; returns the channels and
/// the learner's newest bundle. The subscribers come before the hello, so no control message,
/// evaluation request, credit or bundle sent in answer to it is missed.
async fn join(
    node: &Node,
    hello: &Hello,
    timeout: Duration,
) -> Result<(Channels, Bundle), ActorError> {
    let keys = node.keys();
    let id = &hello.actor_id;
    let control = node.subscribe(keys.control()).await?;
    let eval_requests = node.subscribe(keys.eval_request()).await?;
    let credit = node.subscribe_latest(keys.credit(id)?).await?;
    let (bundles, first) = node.join_bundles(hello, timeout).await?;
    let chunks = node.publisher(keys.episodes(id)?).await?;
    chunks.wait_matched(timeout).await?;
    let channels = Channels {
        chunks,
        stats: node.publisher(keys.stats(id)?).await?,
        eval_results: node.publisher(keys.eval_result(id)?).await?,
        credit,
        eval_requests,
        control,
        bundles,
    };
    Ok((channels, first))
}

/// Joins the learner again as a new instance, on channels declared afresh, takes up the
/// learner's newest bundle whatever its version (a restarted learner's may be lower) and
/// starts over on the new instance's credit. Returns the new channels and the bundle's
/// version.
///
/// The old channels are undeclared first: zenoh sends no declaration for a subscriber on a key
/// that another subscriber of the same session already holds, so declaring the new ones
/// beside the old would leave the learner's routes as they were (on a new session they are
/// undeclared on the old one).
async fn rejoin(
    node: &Node,
    config: &Config,
    timeout: Duration,
    hello: &mut Hello,
    channels: Channels,
    policies: &mut Policies,
    counters: &mut Counters,
) -> Result<(Channels, u64), ActorError> {
    drop(channels);
    hello.instance = rand::rng().random();
    let (fresh, bundle) = join(node, hello, timeout).await?;
    take_bundle(config, &bundle, policies, counters, &hello.actor_id);
    counters.joined_steps = 0;
    counters.allowed_env_steps = 0;
    counters.required_version = 0;
    Ok((fresh, bundle.version))
}

/// Replaces `policies` by the networks of `bundle`; a bundle that does not load or probes
/// non-finite is refused (counted, logged) and the actor goes on with the networks it has.
fn take_bundle(
    config: &Config,
    bundle: &Bundle,
    policies: &mut Policies,
    counters: &mut Counters,
    id: &str,
) {
    match Policies::from_bundle(config, bundle) {
        Ok(newer) => *policies = newer,
        Err(err) => {
            counters.refused_bundles += 1;
            tracing::warn!(
                actor = %id,
                version = bundle.version,
                %err,
                "refused a bundle; keeping version {}",
                policies.version()
            );
        }
    }
}

/// The seed of the random numbers of an evaluation on `policy_version` (goals where the task
/// draws them), from the actor's episode seed base. By version, not by request id, so that a
/// resumed run (whose learner counts requests afresh) draws what the run that did not stop drew.
/// Rotated, so that it is not the seed of the first training episode on that version.
fn eval_seed(base_seed: u64, policy_version: u64) -> u64 {
    (base_seed ^ policy_version.wrapping_mul(0x9e37_79b9_7f4a_7c15)).rotate_left(17)
}

/// The seeds of an actor's training episodes (the reset, the goal, the exploration): one per
/// episode from the base, the policy version the episode starts on and how many episodes this
/// actor started on that version before. Not one stream from the base: an actor that starts
/// again on a resumed run starts on the version the run had reached, so in lockstep mode (one
/// episode per version) the resumed run draws what the run that did not stop drew.
#[derive(Debug)]
struct EpisodeSeeds {
    base: u64,
    version: u64,
    on_version: u64,
}

impl EpisodeSeeds {
    fn new(base: u64) -> Self {
        EpisodeSeeds {
            base,
            version: 0,
            on_version: 0,
        }
    }

    /// The seed of the next episode, which starts on `version`.
    fn next(&mut self, version: u64) -> u64 {
        if version != self.version {
            self.version = version;
            self.on_version = 0;
        }
        let seed = self.base
            ^ version.wrapping_mul(0x9e37_79b9_7f4a_7c15)
            ^ self
                .on_version
                .wrapping_mul(0xbf58_476d_1ce4_e5b9)
                .rotate_left(31);
        self.on_version += 1;
        seed
    }
}

/// The base of an actor's episode seeds: the run seed mixed with the actor id (FNV-1a), so
/// actors of one run explore differently and a rerun with the same seed repeats them.
fn episode_seed_base(run_seed: u64, actor_id: &str) -> u64 {
    actor_id
        .bytes()
        .fold(0xcbf2_9ce4_8422_2325 ^ run_seed, |h, b| {
            (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
        })
}

/// Runs the evaluation episodes of `request` (deterministic policies, the task's evaluation
/// goal unless the request names one); each episode is handed whole to `trace`.
/// `high_level_noise` is [`Mode::Eval`]'s: 0 for the paper's protocol.
#[allow(clippy::too_many_arguments)]
pub fn evaluate(
    task: &mut Task,
    policies: &mut Policies,
    config: &Config,
    actor_id: &str,
    request: &EvalRequest,
    high_level_noise: f32,
    rng: &mut StdRng,
    trace: &mut dyn FnMut(EpisodeChunk),
) -> Result<EvalResult, ActorError> {
    let mut returns = Vec::with_capacity(request.episodes as usize);
    let mut successes = 0;
    for k in 0..request.episodes {
        let goal = match &request.goal {
            Some(goal) => goal.clone(),
            None => task.eval_goal(rng),
        };
        let label = EpisodeLabel {
            actor_id: actor_id.to_string(),
            // Evaluation episodes go to no learner's intake (their result does).
            instance: 0,
            episode_id: u64::from(k),
            seed: request
                .id
                .wrapping_mul(1_000_003)
                .wrapping_add(u64::from(k)),
        };
        let outcome = run_episode(
            task,
            policies,
            config,
            Mode::Eval { high_level_noise },
            label,
            &goal,
            usize::MAX,
            rng,
            trace,
        )?;
        successes += u32::from(outcome.success);
        returns.push(outcome.external_return);
    }
    Ok(EvalResult {
        request_id: request.id,
        actor_id: actor_id.to_string(),
        policy_version: policies.version(),
        successes,
        episodes: request.episodes,
        returns,
    })
}

#[cfg(test)]
mod tests {
    use std::collections::HashSet;

    use super::*;

    #[test]
    fn episode_seeds_depend_on_the_version_not_on_how_long_the_actor_ran() {
        let mut long_running = EpisodeSeeds::new(7);
        for version in 0..5 {
            long_running.next(version);
            long_running.next(version);
        }
        let first_on_5 = long_running.next(5);
        // An actor that starts on a resumed run at version 5.
        let mut fresh = EpisodeSeeds::new(7);
        assert_eq!(fresh.next(5), first_on_5);

        let mut seeds = EpisodeSeeds::new(7);
        let mut seen = HashSet::new();
        for version in 0..50 {
            for _ in 0..5 {
                assert!(seen.insert(seeds.next(version)), "a seed drawn twice");
            }
        }
        for version in 0..50 {
            assert!(
                !seen.contains(&eval_seed(7, version)),
                "an evaluation seed on a training one"
            );
        }
        assert_ne!(
            EpisodeSeeds::new(8).next(5),
            first_on_5,
            "another base, other seeds"
        );
    }
}
