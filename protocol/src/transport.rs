//! Thin typed wrappers over zenoh that the actor and the learner use.
//!
//! Publishers use [`CongestionControl::Block`] and zenoh's default reliability (`Reliable`;
//! the only link compiled in is TCP): a message is never dropped because a queue is full; a
//! slow receiver slows the sender down instead. The one exception is
//! [`Node::dropping_publisher`], for messages republished on a timer (credits). Receivers decode, validate against
//! their [`Shapes`] and *skip* bad messages, counting them in [`Rejections`] and logging a
//! warning, so one bad peer cannot stop a run.

use std::marker::PhantomData;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use zenoh::Session;
use zenoh::Wait;
use zenoh::bytes::ZBytes;
use zenoh::handlers::{FifoChannel, FifoChannelHandler, RingChannel, RingChannelHandler};
use zenoh::liveliness::LivelinessToken;
use zenoh::qos::CongestionControl;
use zenoh::query::{Query, Queryable};
use zenoh::sample::{Sample, SampleKind};

use crate::codec::Codec;
use crate::error::{ProtocolError, Rejections};
use crate::keys::Keys;
use crate::message::{Bundle, Hello, Shapes, WireMessage};

/// Messages a [`Node::subscribe`] queue holds (zenoh's own default).
const DEFAULT_QUEUE: usize = 256;

/// One process's view of a run: its zenoh session, the run's keys, the codec, its own shapes
/// (what it checks every received message against) and the counters of refused messages.
#[derive(Debug, Clone)]
pub struct Node {
    session: Session,
    keys: Keys,
    intake: Intake,
}

/// What every receiver needs: decode, validate against this side's shapes, count refusals.
#[derive(Debug, Clone)]
struct Intake {
    codec: Codec,
    shapes: Shapes,
    rejections: Arc<Rejections>,
}

impl Intake {
    /// Decodes and validates `bytes` received on `key` (a per-actor message must name the
    /// actor of its key); a refusal is counted and logged.
    fn accept<M: WireMessage>(&self, key: &str, bytes: &[u8]) -> Result<M, ProtocolError> {
        self.codec
            .decode_valid(bytes, &self.shapes)
            .and_then(|message: M| match message.keyed_actor() {
                Some(actor) if key.rsplit('/').next() != Some(actor) => {
                    Err(ProtocolError::WrongSender {
                        key: key.to_owned(),
                        actor: actor.to_owned(),
                    })
                }
                _ => Ok(message),
            })
            .inspect_err(|err| {
                self.rejections.record(err);
                tracing::warn!(key, %err, "refused a message");
            })
    }

    fn accept_sample<M: WireMessage>(&self, sample: &Sample) -> Result<M, ProtocolError> {
        self.accept(sample.key_expr().as_str(), &sample.payload().to_bytes())
    }
}

impl Node {
    /// Closes the node's zenoh session (its subscribers, publishers and tokens go with it);
    /// a failure to close is logged, not returned: the session is left either way.
    pub async fn close(self) {
        if let Err(err) = self.session.close().await {
            tracing::warn!(%err, "closing a zenoh session");
        }
    }

    /// A node on `session` for the run whose keys are `keys`.
    pub fn new(session: Session, keys: Keys, codec: Codec, shapes: Shapes) -> Self {
        Node {
            session,
            keys,
            intake: Intake {
                codec,
                shapes,
                rejections: Arc::default(),
            },
        }
    }

    /// A node on `session` (a new one, for the same run) with this node's codec, shapes and
    /// refusal counters: what a reopened session refuses adds to what this one did.
    pub fn on_session(&self, session: Session, keys: Keys) -> Self {
        Node {
            session,
            keys,
            intake: self.intake.clone(),
        }
    }

    /// The zenoh session.
    pub fn session(&self) -> &Session {
        &self.session
    }

    /// The run's key expressions.
    pub fn keys(&self) -> &Keys {
        &self.keys
    }

    /// The codec.
    pub fn codec(&self) -> Codec {
        self.intake.codec
    }

    /// This side's shapes.
    pub fn shapes(&self) -> &Shapes {
        &self.intake.shapes
    }

    /// Refused messages, counted over every receiver of this node.
    pub fn rejections(&self) -> &Arc<Rejections> {
        &self.intake.rejections
    }

    /// A publisher of `M` on `key` with blocking congestion control: a put waits while
    /// zenoh's queue towards a subscriber is full (and zenoh closes a link it has waited on
    /// for too long).
    pub async fn publisher<M: WireMessage>(
        &self,
        key: String,
    ) -> Result<Publisher<M>, ProtocolError> {
        self.declare_publisher(key, CongestionControl::Block).await
    }

    /// A publisher of `M` on `key` whose messages zenoh drops instead of waiting when its
    /// queue towards a subscriber is full: for messages sent again and again of which only the
    /// newest counts (credits), so that a put never waits on a dead link.
    pub async fn dropping_publisher<M: WireMessage>(
        &self,
        key: String,
    ) -> Result<Publisher<M>, ProtocolError> {
        self.declare_publisher(key, CongestionControl::Drop).await
    }

    async fn declare_publisher<M: WireMessage>(
        &self,
        key: String,
        congestion: CongestionControl,
    ) -> Result<Publisher<M>, ProtocolError> {
        let inner = self
            .session
            .declare_publisher(key)
            .congestion_control(congestion)
            .await
            .map_err(ProtocolError::zenoh("declare publisher"))?;
        Ok(Publisher {
            inner,
            codec: self.intake.codec,
            message: PhantomData,
        })
    }

    /// A subscriber that delivers every message of type `M` on `key` (may be a wildcard) in
    /// order, with zenoh's default queue of 256 messages. When the caller does
    /// not keep up, the queue fills and the publishers block.
    pub async fn subscribe<M: WireMessage>(
        &self,
        key: String,
    ) -> Result<Subscriber<M>, ProtocolError> {
        self.subscribe_queued(key, DEFAULT_QUEUE).await
    }

    /// [`subscribe`](Self::subscribe) with a queue of `capacity` messages. A full queue blocks
    /// zenoh's thread that reads the links, and a link nobody reads for its lease is closed
    /// with everything queued on it; so a subscriber that many peers feed (the learner's
    /// episodes) needs room for all that they may have in flight together.
    pub async fn subscribe_queued<M: WireMessage>(
        &self,
        key: String,
        capacity: usize,
    ) -> Result<Subscriber<M>, ProtocolError> {
        let inner = self
            .session
            .declare_subscriber(key)
            .with(FifoChannel::new(capacity))
            .await
            .map_err(ProtocolError::zenoh("declare subscriber"))?;
        Ok(self.subscriber(Queue::Every(inner)))
    }

    /// A subscriber that keeps only the newest message on `key` and never blocks the
    /// publisher: for bundles and credits, where only the latest matters.
    pub async fn subscribe_latest<M: WireMessage>(
        &self,
        key: String,
    ) -> Result<Subscriber<M>, ProtocolError> {
        let inner = self
            .session
            .declare_subscriber(key)
            .with(RingChannel::new(1))
            .await
            .map_err(ProtocolError::zenoh("declare subscriber"))?;
        Ok(self.subscriber(Queue::Latest(inner)))
    }

    fn subscriber<M>(&self, queue: Queue) -> Subscriber<M> {
        Subscriber {
            queue,
            intake: self.intake.clone(),
            message: PhantomData,
        }
    }

    /// Declares the liveliness token `csr/<run>/alive/actor/<actor_id>`; the actor is alive
    /// for the learner while the token lives (dropping it, or the session dying, ends it).
    pub async fn declare_alive(&self, actor_id: &str) -> Result<LivelinessToken, ProtocolError> {
        self.session
            .liveliness()
            .declare_token(self.keys.alive(actor_id)?)
            .await
            .map_err(ProtocolError::zenoh("declare liveliness token"))
    }

    /// Learner side: declares the learner's liveliness token, which actors watch to notice a
    /// learner that is gone and one that is back. Keep it for the learner's lifetime.
    pub async fn declare_learner_alive(&self) -> Result<LivelinessToken, ProtocolError> {
        self.session
            .liveliness()
            .declare_token(self.keys.learner_alive())
            .await
            .map_err(ProtocolError::zenoh(
                "declare the learner's liveliness token",
            ))
    }

    /// Actor side: watches the learner's liveliness token (a learner already up is reported
    /// first).
    pub async fn watch_learner(&self) -> Result<LearnerWatcher, ProtocolError> {
        let inner = self
            .session
            .liveliness()
            .declare_subscriber(self.keys.learner_alive())
            .history(true)
            .await
            .map_err(ProtocolError::zenoh("watch the learner's liveliness"))?;
        Ok(LearnerWatcher { inner })
    }

    /// Watches the actors' liveliness tokens; actors already alive are reported first.
    pub async fn watch_alive(&self) -> Result<AliveWatcher, ProtocolError> {
        let inner = self
            .session
            .liveliness()
            .declare_subscriber(self.keys.alive_all())
            .history(true)
            .await
            .map_err(ProtocolError::zenoh("declare liveliness subscriber"))?;
        Ok(AliveWatcher {
            inner,
            keys: self.keys.clone(),
        })
    }

    /// Learner side: publishes bundles on `csr/<run>/bundle` and answers each actor's hello
    /// (a query on `csr/<run>/hello/<id>`) with the latest one.
    pub async fn serve_bundles(&self) -> Result<BundleServer, ProtocolError> {
        let publisher = self.publisher::<Bundle>(self.keys.bundle()).await?;
        let latest: Arc<Mutex<Option<ZBytes>>> = Arc::default();
        let (hello_tx, hellos) = tokio::sync::mpsc::unbounded_channel();
        let intake = self.intake.clone();
        let served = Arc::clone(&latest);
        let queryable = self
            .session
            .declare_queryable(self.keys.hello_all())
            .callback(move |query| answer_hello(&intake, &query, &served, &hello_tx))
            .await
            .map_err(ProtocolError::zenoh("declare the hello queryable"))?;
        Ok(BundleServer {
            publisher,
            latest,
            _queryable: queryable,
            hellos,
        })
    }

    /// Actor side: sends `hello` to the learner (a query on the actor's own
    /// `csr/<run>/hello/<id>`) and returns the latest bundle, asking again
    /// until one comes or `timeout` passes. Errors: [`ProtocolError::Refused`] when the learner
    /// refuses the hello (its message names the reason, e.g. a shape field), the bundle's own
    /// decoding/shape error, or [`ProtocolError::Timeout`].
    pub async fn fetch_latest_bundle(
        &self,
        hello: &Hello,
        timeout: Duration,
    ) -> Result<Bundle, ProtocolError> {
        let payload = ZBytes::from(self.intake.codec.encode(hello)?);
        let key = self.keys.hello(&hello.actor_id)?;
        let deadline = Instant::now() + timeout;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Err(ProtocolError::Timeout {
                    what: "the latest bundle",
                    after: timeout,
                });
            }
            let replies = self
                .session
                .get(key.as_str())
                .payload(payload.clone())
                .timeout(left.min(Duration::from_secs(1)))
                .await
                .map_err(ProtocolError::zenoh("query the latest bundle"))?;
            if let Ok(reply) = replies.recv_async().await {
                return match reply.into_result() {
                    Ok(sample) => self.intake.accept_sample(&sample),
                    // zenoh's own answer to a query that timed out (a learner too busy to
                    // reply within the second): ask again.
                    Err(err) if is_query_timeout(&err) => {
                        tokio::time::sleep(Duration::from_millis(50).min(left)).await;
                        continue;
                    }
                    Err(err) => Err(ProtocolError::Refused(
                        err.payload()
                            .try_to_string()
                            .map(|s| s.into_owned())
                            .unwrap_or_else(|_| "(no readable reason)".into()),
                    )),
                };
            }
            // No learner answered yet (not started, or declarations still propagating).
            tokio::time::sleep(Duration::from_millis(50).min(left)).await;
        }
    }

    /// Actor side: subscribes to bundle updates, then fetches the latest bundle, so that no
    /// update between the two is missed. Returns the receiver and the first bundle.
    pub async fn join_bundles(
        &self,
        hello: &Hello,
        timeout: Duration,
    ) -> Result<(BundleReceiver, Bundle), ProtocolError> {
        let updates = self.subscribe_latest::<Bundle>(self.keys.bundle()).await?;
        let first = self.fetch_latest_bundle(hello, timeout).await?;
        let receiver = BundleReceiver {
            updates,
            version: first.version,
            learner_instance: first.learner_instance,
        };
        Ok((receiver, first))
    }
}

/// Answers one hello query: checks the [`Hello`] it carries (its actor id must be the key's
/// last chunk), passes it on to the learner, and replies with the latest bundle (no reply
/// while there is none yet: the actor asks again).
fn answer_hello(
    intake: &Intake,
    query: &Query,
    latest: &Mutex<Option<ZBytes>>,
    hellos: &tokio::sync::mpsc::UnboundedSender<Hello>,
) {
    let payload = query.payload().map(|p| p.to_bytes()).unwrap_or_default();
    let answer = match intake.accept::<Hello>(query.key_expr().as_str(), &payload) {
        Ok(hello) => {
            // The learner may have dropped its end; the reply still goes out.
            let _ = hellos.send(hello);
            let bundle = latest.lock().unwrap_or_else(|p| p.into_inner()).clone();
            match bundle {
                Some(bytes) => query.reply(query.key_expr().clone(), bytes).wait(),
                None => return,
            }
        }
        Err(err) => query.reply_err(err.to_string()).wait(),
    };
    if let Err(err) = answer {
        tracing::warn!(key = %query.key_expr(), %err, "cannot answer a hello");
    }
}

/// Publishes messages of type `M` on one key (see [`Node::publisher`]).
#[derive(Debug)]
pub struct Publisher<M> {
    inner: zenoh::pubsub::Publisher<'static>,
    codec: Codec,
    message: PhantomData<fn(&M)>,
}

impl<M: WireMessage> Publisher<M> {
    /// Encodes and publishes `message`; returns its size in bytes. Blocks (the calling thread)
    /// while zenoh's queues are full.
    pub async fn put(&self, message: &M) -> Result<usize, ProtocolError> {
        let bytes = self.codec.encode(message)?;
        let len = bytes.len();
        self.put_bytes(ZBytes::from(bytes)).await?;
        Ok(len)
    }

    /// Waits until at least one subscriber matches this publisher's key. zenoh drops
    /// publications that match no subscriber, so an actor calls this before its first chunk
    /// (and after losing the learner) to lose nothing.
    pub async fn wait_matched(&self, timeout: Duration) -> Result<(), ProtocolError> {
        let deadline = Instant::now() + timeout;
        loop {
            let status = self
                .inner
                .matching_status()
                .await
                .map_err(ProtocolError::zenoh("matching status"))?;
            if status.matching() {
                return Ok(());
            }
            if Instant::now() >= deadline {
                return Err(ProtocolError::Timeout {
                    what: "a matching subscriber",
                    after: timeout,
                });
            }
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    }

    async fn put_bytes(&self, bytes: ZBytes) -> Result<(), ProtocolError> {
        self.inner
            .put(bytes)
            .await
            .map_err(ProtocolError::zenoh("publish"))
    }
}

/// The zenoh queue behind a [`Subscriber`].
#[derive(Debug)]
enum Queue {
    Every(zenoh::pubsub::Subscriber<FifoChannelHandler<Sample>>),
    Latest(zenoh::pubsub::Subscriber<RingChannelHandler<Sample>>),
}

/// Receives valid messages of type `M` (see [`Node::subscribe`], [`Node::subscribe_latest`]).
#[derive(Debug)]
pub struct Subscriber<M> {
    queue: Queue,
    intake: Intake,
    message: PhantomData<fn() -> M>,
}

impl<M: WireMessage> Subscriber<M> {
    /// The next valid message; bad ones are counted, logged and skipped. Errors only when
    /// the subscriber is closed.
    pub async fn recv(&self) -> Result<M, ProtocolError> {
        loop {
            let sample = match &self.queue {
                Queue::Every(s) => s.recv_async().await,
                Queue::Latest(s) => s.recv_async().await,
            }
            .map_err(|_| ProtocolError::Closed("subscriber"))?;
            if let Some(message) = self.accept(&sample) {
                return Ok(message);
            }
        }
    }

    /// The next valid message if one is waiting, without blocking.
    pub fn try_recv(&self) -> Result<Option<M>, ProtocolError> {
        loop {
            let sample = match &self.queue {
                Queue::Every(s) => s.try_recv(),
                Queue::Latest(s) => s.try_recv(),
            }
            .map_err(|_| ProtocolError::Closed("subscriber"))?;
            match sample {
                None => return Ok(None),
                Some(sample) => {
                    if let Some(message) = self.accept(&sample) {
                        return Ok(Some(message));
                    }
                }
            }
        }
    }

    fn accept(&self, sample: &Sample) -> Option<M> {
        self.intake.accept_sample(sample).ok()
    }
}

/// The learner's end of the bundle channel (see [`Node::serve_bundles`]).
#[derive(Debug)]
pub struct BundleServer {
    publisher: Publisher<Bundle>,
    latest: Arc<Mutex<Option<ZBytes>>>,
    _queryable: Queryable<()>,
    hellos: tokio::sync::mpsc::UnboundedReceiver<Hello>,
}

impl BundleServer {
    /// Makes `bundle` the one served to late joiners, then broadcasts it; returns its size.
    pub async fn publish(&self, bundle: &Bundle) -> Result<usize, ProtocolError> {
        let bytes = ZBytes::from(self.publisher.codec.encode(bundle)?);
        let len = bytes.len();
        *self.latest.lock().unwrap_or_else(|p| p.into_inner()) = Some(bytes.clone());
        self.publisher.put_bytes(bytes).await?;
        Ok(len)
    }

    /// The next valid [`Hello`] received, if any is waiting. An actor
    /// that retries its query sends its hello again: deduplicate by `(actor_id, instance)`.
    pub fn try_hello(&mut self) -> Option<Hello> {
        self.hellos.try_recv().ok()
    }

    /// The next valid [`Hello`], waiting for one; `None` once the queryable is gone.
    /// Cancel-safe: a hello is never lost by dropping the future (`tokio::select!`).
    pub async fn hello(&mut self) -> Option<Hello> {
        self.hellos.recv().await
    }
}

/// Whether a reply error is the one zenoh itself delivers when a query's timeout passes (its
/// payload is `Timeout`), rather than a refusal the learner sent. A learner's refusal always
/// names what was wrong, so it is never that one word.
fn is_query_timeout(err: &zenoh::query::ReplyError) -> bool {
    err.payload()
        .try_to_string()
        .is_ok_and(|text| text == "Timeout")
}

/// The actor's end of the bundle channel (see [`Node::join_bundles`]).
#[derive(Debug)]
pub struct BundleReceiver {
    updates: Subscriber<Bundle>,
    version: u64,
    learner_instance: u64,
}

impl BundleReceiver {
    /// Version of the newest bundle handed out so far.
    pub fn version(&self) -> u64 {
        self.version
    }

    /// The learner instance of the newest bundle handed out so far.
    pub fn learner_instance(&self) -> u64 {
        self.learner_instance
    }

    /// A bundle newer than the last one handed out, if one has arrived (call between
    /// episodes). Newer: a higher version from the same learner instance, or any version
    /// from another one (a restarted learner).
    pub fn try_newer(&mut self) -> Result<Option<Bundle>, ProtocolError> {
        while let Some(bundle) = self.updates.try_recv()? {
            if let Some(bundle) = self.take_if_newer(bundle) {
                return Ok(Some(bundle));
            }
        }
        Ok(None)
    }

    /// Waits for a bundle newer than the last one handed out.
    pub async fn newer(&mut self) -> Result<Bundle, ProtocolError> {
        loop {
            let bundle = self.updates.recv().await?;
            if let Some(bundle) = self.take_if_newer(bundle) {
                return Ok(bundle);
            }
        }
    }

    fn take_if_newer(&mut self, bundle: Bundle) -> Option<Bundle> {
        let newer =
            bundle.learner_instance != self.learner_instance || bundle.version > self.version;
        newer.then(|| {
            self.version = bundle.version;
            self.learner_instance = bundle.learner_instance;
            bundle
        })
    }
}

/// The actor's view of the learner's liveliness token (see [`Node::watch_learner`]).
pub struct LearnerWatcher {
    inner: zenoh::pubsub::Subscriber<FifoChannelHandler<Sample>>,
}

impl LearnerWatcher {
    /// The latest change since the last call, if any: `Some(true)` when the learner's token
    /// (re)appeared, `Some(false)` when it went away.
    pub fn try_recv(&self) -> Result<Option<bool>, ProtocolError> {
        let mut latest = None;
        while let Some(sample) = self
            .inner
            .try_recv()
            .map_err(|_| ProtocolError::Closed("learner liveliness subscriber"))?
        {
            latest = Some(sample.kind() == SampleKind::Put);
        }
        Ok(latest)
    }
}

/// A change in the set of live actors.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Presence {
    /// The actor's liveliness token appeared.
    Joined(String),
    /// The actor's token disappeared (it exited, or its session died).
    Left(String),
}

/// Reports actors joining and leaving (see [`Node::watch_alive`]).
#[derive(Debug)]
pub struct AliveWatcher {
    inner: zenoh::pubsub::Subscriber<FifoChannelHandler<Sample>>,
    keys: Keys,
}

impl AliveWatcher {
    /// The next change; tokens whose key is not an actor key of this run are skipped.
    pub async fn recv(&self) -> Result<Presence, ProtocolError> {
        loop {
            let sample = self
                .inner
                .recv_async()
                .await
                .map_err(|_| ProtocolError::Closed("liveliness subscriber"))?;
            let Some(actor) = self
                .keys
                .actor_of("alive/actor", sample.key_expr().as_str())
            else {
                continue;
            };
            let actor = actor.to_owned();
            return Ok(match sample.kind() {
                SampleKind::Put => Presence::Joined(actor),
                SampleKind::Delete => Presence::Left(actor),
            });
        }
    }
}
