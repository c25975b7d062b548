//! `csr bench transport`: what one actor can push to the learner over Zenoh on loopback, and
//! how long a weights broadcast takes to reach two actors.
//!
//! Everything runs in one process with three peer sessions connected over TCP loopback
//! (explicit endpoints, no scouting), through the same [`Node`] wrappers the actor and the
//! learner use, so the numbers include encoding, decoding and validation.

use std::time::{Duration, Instant};

use serde::Serialize;

use crate::codec::Codec;
use crate::error::ProtocolError;
use crate::keys::Keys;
use crate::message::{
    Bundle, CountSnapshot, EpisodeChunk, Hello, HighLevelDecision, NamedWeights, Shapes,
    SubgoalCandidates,
};
use crate::session::{free_loopback_endpoint, open, peer_config};
use crate::transport::Node;

/// What to measure.
#[derive(Debug, Clone)]
pub struct TransportBenchOptions {
    /// How long the actor pushes episode chunks.
    pub seconds: f64,
    /// Steps per chunk (500: one AntMaze-U episode).
    pub steps_per_chunk: usize,
    /// How many bundles to broadcast for the latency figures.
    pub broadcasts: usize,
}

impl Default for TransportBenchOptions {
    fn default() -> Self {
        TransportBenchOptions {
            seconds: 3.0,
            steps_per_chunk: 500,
            broadcasts: 200,
        }
    }
}

/// The measured numbers.
#[derive(Debug, Clone, Serialize)]
pub struct TransportBenchReport {
    /// Bytes of one encoded chunk.
    pub chunk_bytes: usize,
    /// Chunks the actor published.
    pub chunks_sent: u64,
    /// Chunks the learner received, valid and in order.
    pub chunks_received: u64,
    /// Chunks missing or out of order at the learner (must be 0).
    pub chunks_lost: u64,
    /// Seconds from the first publication to the last reception.
    pub seconds: f64,
    /// Transitions (env steps) received per second.
    pub transitions_per_second: f64,
    /// Payload bytes received per second.
    pub bytes_per_second: f64,
    /// Bytes of one encoded bundle.
    pub bundle_bytes: usize,
    /// Milliseconds for each of the two late-joining actors to get the latest bundle (query).
    pub late_join_ms: Vec<f64>,
    /// Bundles broadcast.
    pub broadcasts: usize,
    /// Median publish→receive latency over both actors, milliseconds.
    pub broadcast_p50_ms: f64,
    /// 99th percentile publish→receive latency over both actors, milliseconds.
    pub broadcast_p99_ms: f64,
    /// Worst publish→receive latency, milliseconds.
    pub broadcast_max_ms: f64,
}

/// The AntMaze shapes the benchmark uses.
pub fn antmaze_shapes() -> Shapes {
    Shapes {
        task: "antmaze-u".into(),
        obs_dim: 29,
        action_dim: 8,
        goal_dim: 2,
        subgoal_dim: 2,
    }
}

/// Runs both measurements.
pub async fn transport(
    options: &TransportBenchOptions,
) -> Result<TransportBenchReport, ProtocolError> {
    let shapes = antmaze_shapes();
    let keys = Keys::new("bench")?;
    let endpoint = free_loopback_endpoint().map_err(|source| ProtocolError::Io {
        action: "find a free loopback port",
        source,
    })?;
    let node = |listen: Vec<String>, connect: Vec<String>| {
        let (keys, shapes) = (keys.clone(), shapes.clone());
        async move {
            let session = open(peer_config(&listen, &connect)?).await?;
            Ok::<_, ProtocolError>(Node::new(session, keys, Codec::default(), shapes))
        }
    };
    let learner = node(vec![endpoint.clone()], vec![]).await?;
    let actors = [
        node(vec![], vec![endpoint.clone()]).await?,
        node(vec![], vec![endpoint]).await?,
    ];
    let mut report = push_chunks(&learner, &actors[0], options).await?;
    broadcast_bundles(&learner, &actors, options.broadcasts, &mut report).await?;
    Ok(report)
}

/// Part 1: one actor pushes chunks as fast as it can for `options.seconds`.
async fn push_chunks(
    learner: &Node,
    actor: &Node,
    options: &TransportBenchOptions,
) -> Result<TransportBenchReport, ProtocolError> {
    let subscriber = learner
        .subscribe::<EpisodeChunk>(learner.keys().episodes_all())
        .await?;
    let publisher = actor
        .publisher::<EpisodeChunk>(actor.keys().episodes("actor-0")?)
        .await?;
    publisher.wait_matched(Duration::from_secs(10)).await?;
    let mut chunk = sample_chunk(actor.shapes(), options.steps_per_chunk);
    let chunk_bytes = actor.codec().encode(&chunk)?.len();
    let run_for = Duration::from_secs_f64(options.seconds);

    let start = Instant::now();
    let mut sender = tokio::spawn(async move {
        let mut sent = 0u64;
        while start.elapsed() < run_for {
            chunk.episode_id = sent;
            publisher.put(&chunk).await?;
            sent += 1;
        }
        Ok::<_, ProtocolError>(sent)
    });
    let mut received = 0u64;
    let mut in_order = 0u64;
    let mut last_reception = start;
    let mut sent = None;
    loop {
        if sent.is_none() && sender.is_finished() {
            sent = Some(
                (&mut sender)
                    .await
                    .map_err(|_| ProtocolError::Closed("benchmark sender task"))??,
            );
        }
        if sent.is_some_and(|n| received >= n) {
            break;
        }
        let wait = if sent.is_some() { 5 } else { 1 };
        match tokio::time::timeout(Duration::from_secs(wait), subscriber.recv()).await {
            Ok(message) => {
                let got = message?;
                in_order += u64::from(got.episode_id == received);
                received += 1;
                last_reception = Instant::now();
            }
            Err(_) if sent.is_some() => break,
            Err(_) => {}
        }
    }
    let sent = sent.unwrap_or(received);
    let seconds = (last_reception - start).as_secs_f64();
    Ok(TransportBenchReport {
        chunk_bytes,
        chunks_sent: sent,
        chunks_received: received,
        chunks_lost: sent - in_order.min(sent),
        seconds,
        transitions_per_second: (received * options.steps_per_chunk as u64) as f64 / seconds,
        bytes_per_second: (received * chunk_bytes as u64) as f64 / seconds,
        bundle_bytes: 0,
        late_join_ms: vec![],
        broadcasts: 0,
        broadcast_p50_ms: 0.0,
        broadcast_p99_ms: 0.0,
        broadcast_max_ms: 0.0,
    })
}

/// Part 2: the learner serves bundle 0, both actors join late, then the learner broadcasts
/// `broadcasts` bundles one at a time, each after both actors got the previous one.
async fn broadcast_bundles(
    learner: &Node,
    actors: &[Node; 2],
    broadcasts: usize,
    report: &mut TransportBenchReport,
) -> Result<(), ProtocolError> {
    let server = learner.serve_bundles().await?;
    let mut bundle = sample_bundle(learner.shapes());
    report.bundle_bytes = server.publish(&bundle).await?;
    let (tx, mut rx) = tokio::sync::mpsc::unbounded_channel::<(u64, Instant)>();
    for (i, actor) in actors.iter().enumerate() {
        let hello = Hello {
            protocol_version: crate::PROTOCOL_VERSION,
            actor_id: format!("actor-{i}"),
            instance: i as u64,
            shapes: actor.shapes().clone(),
            host: "localhost".into(),
            pid: std::process::id(),
        };
        let joined = Instant::now();
        let (mut receiver, _first) = actor.join_bundles(&hello, Duration::from_secs(10)).await?;
        report
            .late_join_ms
            .push(joined.elapsed().as_secs_f64() * 1e3);
        let tx = tx.clone();
        tokio::spawn(async move {
            while let Ok(bundle) = receiver.newer().await {
                if tx.send((bundle.version, Instant::now())).is_err() {
                    break;
                }
            }
        });
    }
    let mut latencies = Vec::with_capacity(2 * broadcasts);
    for version in 1..=broadcasts as u64 {
        bundle.version = version;
        let published = Instant::now();
        server.publish(&bundle).await?;
        let mut got = 0;
        while got < actors.len() {
            let (v, at) = tokio::time::timeout(Duration::from_secs(10), rx.recv())
                .await
                .map_err(|_| ProtocolError::Timeout {
                    what: "a broadcast bundle",
                    after: Duration::from_secs(10),
                })?
                .ok_or(ProtocolError::Closed("bundle receiver"))?;
            if v == version {
                latencies.push((at - published).as_secs_f64() * 1e3);
                got += 1;
            }
        }
    }
    latencies.sort_by(f64::total_cmp);
    let quantile = |q: f64| {
        latencies
            .get(((latencies.len() as f64 - 1.0) * q).round() as usize)
            .copied()
            .unwrap_or(0.0)
    };
    report.broadcasts = broadcasts;
    report.broadcast_p50_ms = quantile(0.5);
    report.broadcast_p99_ms = quantile(0.99);
    report.broadcast_max_ms = quantile(1.0);
    Ok(())
}

/// A valid chunk of `steps` steps with plausible values and a high-level decision every 10
/// steps, of actor instance 1 (also a fixture for tests).
pub fn sample_chunk(shapes: &Shapes, steps: usize) -> EpisodeChunk {
    let wave = |len: usize, scale: f32| -> Vec<f32> {
        (0..len).map(|i| (i as f32 * 0.37).sin() * scale).collect()
    };
    EpisodeChunk {
        actor_id: "actor-0".into(),
        instance: 1,
        episode_id: 0,
        chunk_index: 0,
        last: true,
        policy_version: 0,
        seed: 1,
        first_step: 0,
        goal: wave(shapes.goal_dim, 8.0),
        observations: wave((steps + 1) * shapes.obs_dim, 2.0),
        actions: wave(steps * shapes.action_dim, 1.0),
        // Sparse 0/1 rewards and non-negative bonuses, as a task and RND produce them.
        rewards: (0..steps).map(|t| f32::from(t % 50 == 49)).collect(),
        intrinsic_rewards: wave(steps, 0.1).into_iter().map(f32::abs).collect(),
        subgoals: wave(steps * shapes.subgoal_dim, 5.0),
        high_level: (0..steps)
            .step_by(10)
            .map(|t| HighLevelDecision {
                step: t as u32,
                action: wave(shapes.subgoal_dim, 5.0),
                by_count: t % 20 == 0,
                candidate: Vec::new(),
            })
            .collect(),
        success: false,
        terminated: false,
        truncated: true,
    }
}

/// A bundle of the size CSR's networks have, in f32: low actor (obs+subgoal → 300 → 300 →
/// action), high actor (obs+goal → 300 → 300 → subgoal), phi_c (obs → 128 → 128 → subgoal)
/// and two RND nets (subgoal → 64 → 64 → 16), filled with arbitrary bytes (also a fixture for
/// tests).
pub fn sample_bundle(shapes: &Shapes) -> Bundle {
    let mlp = |sizes: &[usize]| -> Vec<u8> {
        let params: usize = sizes.windows(2).map(|w| w[0] * w[1] + w[1]).sum();
        (0..params * 4)
            .map(|i| (i.wrapping_mul(2_654_435_761) >> 13) as u8)
            .collect()
    };
    let (obs, sub) = (shapes.obs_dim, shapes.subgoal_dim);
    Bundle {
        version: 0,
        learner_instance: 1,
        shapes: shapes.clone(),
        method: "csr".into(),
        networks: NamedWeights::list([
            ("low_actor", mlp(&[obs + sub, 300, 300, shapes.action_dim])),
            ("high_actor", mlp(&[obs + shapes.goal_dim, 300, 300, sub])),
            ("causal_encoder", mlp(&[obs, 128, 128, sub])),
            ("rnd_predictor", mlp(&[sub, 64, 64, 16])),
            ("rnd_target", mlp(&[sub, 64, 64, 16])),
        ]),
        counts: CountSnapshot {
            cell_size: 0.5,
            coords: (0..2000).map(|i| i % 40 - 20).collect(),
            counts: (0..1000).map(|n| n as f32).collect(),
        },
        candidates: SubgoalCandidates::default(),
    }
}
