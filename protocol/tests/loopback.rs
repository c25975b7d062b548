//! Zenoh over TCP loopback: ordered lossless chunks, late joiners, hellos, liveliness.
//! Every test uses its own free port, so they run in parallel.

use std::time::{Duration, Instant};

use csr_protocol::bench::{antmaze_shapes, sample_bundle, sample_chunk};
use csr_protocol::{
    Bundle, Codec, EpisodeChunk, Hello, Keys, Node, PROTOCOL_VERSION, Presence, ProtocolError,
    RejectReason, Shapes, free_loopback_endpoint, open, peer_config,
};

const WAIT: Duration = Duration::from_secs(10);

/// One run on one loopback port: the learner listens, actors connect.
struct Net {
    keys: Keys,
    endpoint: String,
}

impl Net {
    fn new(run: &str) -> Self {
        Net {
            keys: Keys::new(run).unwrap(),
            endpoint: free_loopback_endpoint().unwrap(),
        }
    }

    async fn node(&self, listen: &[String], connect: &[String], shapes: Shapes) -> Node {
        let session = open(peer_config(listen, connect).unwrap()).await.unwrap();
        Node::new(session, self.keys.clone(), Codec::default(), shapes)
    }

    async fn learner(&self) -> Node {
        self.node(std::slice::from_ref(&self.endpoint), &[], antmaze_shapes())
            .await
    }

    async fn actor(&self, shapes: Shapes) -> Node {
        self.node(&[], std::slice::from_ref(&self.endpoint), shapes)
            .await
    }
}

fn hello(actor: &Node, id: &str) -> Hello {
    Hello {
        protocol_version: PROTOCOL_VERSION,
        actor_id: id.into(),
        instance: 7,
        shapes: actor.shapes().clone(),
        host: "localhost".into(),
        pid: std::process::id(),
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn chunks_arrive_in_order_and_bad_ones_are_counted() {
    let net = Net::new("chunks");
    let learner = net.learner().await;
    let actor = &net.actor(antmaze_shapes()).await;
    let subscriber = learner
        .subscribe::<EpisodeChunk>(learner.keys().episodes_all())
        .await
        .unwrap();
    let publisher = actor
        .publisher::<EpisodeChunk>(actor.keys().episodes("actor-0").unwrap())
        .await
        .unwrap();
    publisher.wait_matched(WAIT).await.unwrap();
    let key = actor.keys().episodes("actor-0").unwrap();
    const N: u64 = 300;
    let mut chunk = sample_chunk(actor.shapes(), 50);
    for i in 0..N {
        chunk.episode_id = i;
        publisher.put(&chunk).await.unwrap();
        if i == 100 {
            // A foreign message in the middle is refused and counted, not delivered.
            actor
                .session()
                .put(&key, b"not a csr message".to_vec())
                .await
                .unwrap();
            let mut bad = chunk.clone();
            bad.actions.pop();
            let bytes = actor.codec().encode(&bad).unwrap();
            actor.session().put(&key, bytes).await.unwrap();
            // A valid chunk that names another actor than its key: a spoof, refused.
            let mut spoof = chunk.clone();
            spoof.actor_id = "actor-1".into();
            publisher.put(&spoof).await.unwrap();
        }
    }
    for i in 0..N {
        let got = tokio::time::timeout(WAIT, subscriber.recv())
            .await
            .unwrap()
            .unwrap();
        assert_eq!(got.episode_id, i, "chunk out of order or lost");
        assert_eq!(got.steps(), 50);
    }
    assert_eq!(subscriber.try_recv().unwrap(), None);
    let rejections = learner.rejections();
    assert_eq!(rejections.count(RejectReason::BadMagic), 1);
    assert_eq!(rejections.count(RejectReason::Invalid), 1);
    assert_eq!(rejections.count(RejectReason::WrongSender), 1);
    assert_eq!(rejections.total(), 3);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_late_joiner_gets_the_latest_bundle_at_once() {
    let net = Net::new("late");
    let learner = net.learner().await;
    let mut server = learner.serve_bundles().await.unwrap();
    let mut bundle = sample_bundle(learner.shapes());
    for version in 0..4 {
        bundle.version = version;
        server.publish(&bundle).await.unwrap();
    }
    // The actor's session opens only now, after the last broadcast.
    let actor = net.actor(antmaze_shapes()).await;
    let asked = Instant::now();
    let (mut receiver, first) = actor
        .join_bundles(&hello(&actor, "a0"), WAIT)
        .await
        .unwrap();
    assert_eq!(first.version, 3);
    assert_eq!(
        first,
        Bundle {
            version: 3,
            ..bundle.clone()
        }
    );
    assert!(
        asked.elapsed() < Duration::from_secs(2),
        "took {:?}",
        asked.elapsed()
    );
    assert_eq!(server.try_hello().unwrap().actor_id, "a0");

    bundle.version = 4;
    server.publish(&bundle).await.unwrap();
    let next = tokio::time::timeout(WAIT, receiver.newer())
        .await
        .unwrap()
        .unwrap();
    assert_eq!(next.version, 4);
    assert_eq!(receiver.version(), 4);
    assert!(receiver.try_newer().unwrap().is_none());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_learner_refuses_an_actor_with_other_shapes() {
    let wrong = Shapes {
        action_dim: 6,
        ..antmaze_shapes()
    };
    let net = Net::new("shapes");
    let learner = net.learner().await;
    let actor = net.actor(wrong).await;
    let mut server = learner.serve_bundles().await.unwrap();
    server
        .publish(&sample_bundle(learner.shapes()))
        .await
        .unwrap();
    let err = actor
        .fetch_latest_bundle(&hello(&actor, "a0"), WAIT)
        .await
        .unwrap_err();
    let ProtocolError::Refused(reason) = &err else {
        panic!("expected a refusal, got {err}");
    };
    assert!(reason.contains("action_dim"), "{reason}");
    assert_eq!(learner.rejections().count(RejectReason::ShapeMismatch), 1);
    assert!(server.try_hello().is_none());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_hello_on_another_actors_key_is_refused() {
    let net = Net::new("spoof");
    let learner = net.learner().await;
    let actor = net.actor(antmaze_shapes()).await;
    let mut server = learner.serve_bundles().await.unwrap();
    server
        .publish(&sample_bundle(learner.shapes()))
        .await
        .unwrap();
    // a2's hello on a1's key: the learner refuses it and hears of no hello at all.
    let payload = actor.codec().encode(&hello(&actor, "a2")).unwrap();
    let key = actor.keys().hello("a1").unwrap();
    let deadline = Instant::now() + WAIT;
    let refusal = loop {
        let replies = actor
            .session()
            .get(key.as_str())
            .payload(payload.clone())
            .timeout(Duration::from_secs(1))
            .await
            .unwrap();
        if let Ok(reply) = replies.recv_async().await {
            let refusal = reply.into_result().unwrap_err();
            // zenoh's own answer to a query whose second passed: ask again.
            if refusal.payload().try_to_string().unwrap() != "Timeout" {
                break refusal;
            }
        }
        assert!(Instant::now() < deadline, "no learner answered");
    };
    let reason = refusal.payload().try_to_string().unwrap().into_owned();
    assert!(reason.contains("a2") && reason.contains(&key), "{reason}");
    assert_eq!(learner.rejections().count(RejectReason::WrongSender), 1);
    assert!(server.try_hello().is_none());
    // Its own key is answered.
    let bundle = actor
        .fetch_latest_bundle(&hello(&actor, "a2"), WAIT)
        .await
        .unwrap();
    assert_eq!(bundle.version, sample_bundle(learner.shapes()).version);
    assert_eq!(server.try_hello().unwrap().actor_id, "a2");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn fetching_without_a_learner_times_out() {
    let net = Net::new("alone");
    let _learner = net.learner().await;
    let actor = net.actor(antmaze_shapes()).await;
    let err = actor
        .fetch_latest_bundle(&hello(&actor, "a0"), Duration::from_millis(300))
        .await
        .unwrap_err();
    assert!(matches!(err, ProtocolError::Timeout { .. }), "{err}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn liveliness_reports_actors_joining_and_leaving() {
    let net = Net::new("alive");
    let learner = net.learner().await;
    let actor = net.actor(antmaze_shapes()).await;
    let token = actor.declare_alive("a0").await.unwrap();
    let watcher = learner.watch_alive().await.unwrap();
    let joined = tokio::time::timeout(WAIT, watcher.recv())
        .await
        .unwrap()
        .unwrap();
    assert_eq!(joined, Presence::Joined("a0".into()));
    drop(token);
    let left = tokio::time::timeout(WAIT, watcher.recv())
        .await
        .unwrap()
        .unwrap();
    assert_eq!(left, Presence::Left("a0".into()));
}
