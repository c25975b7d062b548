//! The learner's Zenoh side: what it serves, receives and publishes. Inbound traffic comes out
//! of [`Transport::next_event`] as one [`Event`] at a time; outbound messages go through its
//! other methods. Everything here is synchronous for the [runner](super::runner): the tokio
//! runtime that zenoh needs lives inside the transport.

use std::sync::Arc;
use std::time::Duration;

use csr_protocol::{
    ActorStats, AliveWatcher, Bundle, BundleServer, Codec, Control, Credit, EpisodeChunk,
    EvalRequest, EvalResult, Hello, Node, Presence, ProtocolError, Publisher, Rejections,
    RunAddress, RunInfo, Shapes, Subscriber,
};
use zenoh::query::Queryable;

use crate::credits::CreditBoard;
use crate::error::LearnerError;

/// Chunks the learner's episode queue holds. An actor checks its credit before an episode and
/// then runs it whole, so what actors have in flight together is at most their credit windows
/// plus an episode each: for 64 actors of 500-step episodes in the default 250-step chunks,
/// 64 x 3 x 2 = 384 chunks, well inside the queue. Only an actor that ignores its credit can
/// fill it (and then at most this many chunks are held).
const EPISODE_QUEUE: usize = 8192;

/// One thing that came in from the network, or [`Event::Tick`] when nothing did in time.
#[derive(Debug)]
pub enum Event {
    /// An actor said hello (and was answered with the latest bundle).
    Hello(Hello),
    /// An actor's liveliness token came or went.
    Presence(Presence),
    /// A valid chunk of an episode.
    Chunk(EpisodeChunk),
    /// An actor's stats.
    Stats(ActorStats),
    /// An actor's answer to an evaluation request.
    EvalResult(EvalResult),
    /// Nothing arrived within the wait.
    Tick,
}

/// The session and everything the learner declared on it.
pub struct Transport {
    runtime: tokio::runtime::Runtime,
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

impl Transport {
    /// Opens the learner's session at `address` and declares everything: the run-info
    /// queryable (answering `info`), the bundle server, the subscriptions, the learner's
    /// liveliness token, the publishers and the credit board.
    pub fn open(
        address: &RunAddress,
        shapes: Shapes,
        info: &RunInfo,
    ) -> Result<Self, LearnerError> {
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(1)
            .enable_all()
            .build()?;
        let (session, keys) = runtime.block_on(address.open_learner())?;
        let node = Node::new(session, keys.clone(), Codec::default(), shapes);
        let declared = runtime.block_on(async {
            Ok::<_, ProtocolError>((
                node.serve_run_info(info).await?,
                node.serve_bundles().await?,
                node.subscribe_queued(keys.episodes_all(), EPISODE_QUEUE)
                    .await?,
                node.subscribe(keys.stats_all()).await?,
                node.subscribe(keys.eval_result_all()).await?,
                node.watch_alive().await?,
                node.declare_learner_alive().await?,
                node.publisher(keys.eval_request()).await?,
                node.publisher(keys.control()).await?,
            ))
        })?;
        let (
            run_info,
            bundles,
            episodes,
            stats,
            eval_results,
            alive,
            learner_alive,
            eval_requests,
            control,
        ) = declared;
        let credits = CreditBoard::start(runtime.handle(), node.clone());
        Ok(Self {
            runtime,
            node,
            _run_info: run_info,
            bundles,
            episodes,
            stats,
            eval_results,
            alive,
            _learner_alive: learner_alive,
            eval_requests,
            control,
            credits,
        })
    }

    /// The next event, waiting at most `wait` ([`Event::Tick`] if none came; with a `wait` of
    /// zero, only what is already there is taken). Hellos come
    /// first, then presence, chunks, stats and evaluation results: an actor publishes as soon
    /// as its hello is answered, and its hello is queued before the answer goes out, so a
    /// chunk is never taken before the hello of its actor.
    pub fn next_event(&mut self, wait: Duration) -> Result<Event, LearnerError> {
        let Self {
            runtime,
            bundles,
            alive,
            episodes,
            stats,
            eval_results,
            ..
        } = self;
        let event = runtime.block_on(async {
            tokio::select! {
                biased;
                Some(hello) = bundles.hello() => Ok(Event::Hello(hello)),
                presence = alive.recv() => presence.map(Event::Presence),
                chunk = episodes.recv() => chunk.map(Event::Chunk),
                stat = stats.recv() => stat.map(Event::Stats),
                result = eval_results.recv() => result.map(Event::EvalResult),
                () = waited(wait) => Ok(Event::Tick),
            }
        })?;
        Ok(event)
    }

    /// Makes `bundle` the one served to actors that join, and broadcasts it.
    pub fn publish_bundle(&self, bundle: &Bundle) -> Result<(), LearnerError> {
        self.runtime.block_on(self.bundles.publish(bundle))?;
        Ok(())
    }

    /// Asks the actors for an evaluation.
    pub fn request_eval(&self, request: &EvalRequest) -> Result<(), LearnerError> {
        self.runtime.block_on(self.eval_requests.put(request))?;
        Ok(())
    }

    /// Tells every actor to stop.
    pub fn stop_actors(&self) -> Result<(), LearnerError> {
        self.runtime.block_on(self.control.put(&Control::Stop))?;
        Ok(())
    }

    /// Makes `credit` its actor's credit (published at once and every 200 ms after).
    pub fn set_credit(&self, credit: Credit) {
        self.credits.set(credit);
    }

    /// Stops publishing credit to `actor_id`.
    pub fn remove_credit(&self, actor_id: &str) {
        self.credits.remove(actor_id);
    }

    /// The messages refused so far, by reason (the codec's, the intake's and the learner's).
    pub fn rejections(&self) -> &Arc<Rejections> {
        self.node.rejections()
    }
}

/// Ready after `wait`, or at once for a zero wait (a zero `tokio::time::sleep` waits for the
/// timer's next tick).
async fn waited(wait: Duration) {
    if !wait.is_zero() {
        tokio::time::sleep(wait).await;
    }
}
