//! Codec and validation: round trips, and refusals of bad bytes with the right error.

use csr_protocol::bench::{antmaze_shapes, sample_bundle, sample_chunk};
use csr_protocol::codec::{HEADER_LEN, MESSAGE_BYTES_CEILING};
use csr_protocol::{
    ActorStats, Bundle, Codec, Control, Credit, EpisodeChunk, EvalRequest, EvalResult, Hello,
    MAX_BUNDLE_NETWORKS, MAX_NAME_LEN, MAX_SUBGOAL_CANDIDATES, MessageKind, NamedWeights,
    PROTOCOL_VERSION, ProtocolError, RejectReason, Rejections, Shapes, SubgoalCandidates,
    WireMessage,
};

fn hello(shapes: &Shapes) -> Hello {
    Hello {
        protocol_version: PROTOCOL_VERSION,
        actor_id: "actor-0".into(),
        instance: 99,
        shapes: shapes.clone(),
        host: "localhost".into(),
        pid: 1234,
    }
}

fn stats() -> ActorStats {
    ActorStats {
        actor_id: "actor-0".into(),
        env_steps: 12_000,
        episodes: 24,
        steps_per_second: 2500.5,
        policy_version: 23,
        version_lag: 1,
        throttled_seconds: 0.25,
        rejected_messages: 0,
    }
}

fn round_trip<M: WireMessage + PartialEq + std::fmt::Debug>(message: M) {
    let codec = Codec::default();
    let bytes = codec.encode(&message).unwrap();
    assert_eq!(bytes[6], M::KIND as u8);
    let back: M = codec.decode_valid(&bytes, &antmaze_shapes()).unwrap();
    assert_eq!(back, message);
}

#[test]
fn every_message_type_round_trips() {
    let shapes = antmaze_shapes();
    round_trip(hello(&shapes));
    round_trip(sample_chunk(&shapes, 37));
    round_trip(sample_bundle(&shapes));
    round_trip(stats());
    round_trip(Credit {
        actor_id: "actor-0".into(),
        instance: 99,
        allowed_env_steps: 20_000,
        policy_version: 12,
    });
    round_trip(EvalRequest {
        id: 3,
        policy_version: 40,
        episodes: 10,
        goal: Some(vec![0.0, 8.0]),
    });
    round_trip(EvalRequest {
        id: 4,
        policy_version: 40,
        episodes: 10,
        goal: None,
    });
    round_trip(EvalResult {
        request_id: 3,
        actor_id: "actor-1".into(),
        policy_version: 40,
        successes: 1,
        episodes: 2,
        returns: vec![-10.0, -3.5],
    });
    round_trip(Control::Stop);
}

#[test]
fn a_bundle_is_the_size_of_the_networks() {
    let codec = Codec::default();
    let bundle = sample_bundle(&antmaze_shapes());
    let weights: usize = bundle.networks.iter().map(|n| n.bytes.len()).sum();
    let len = codec.encode(&bundle).unwrap().len();
    assert!((600_000..1_000_000).contains(&weights), "{weights}");
    // Weights travel as raw bytes: overhead is the header, lengths, shapes and count grid.
    assert!(
        len - weights < 8_000,
        "{len} bytes for {weights} bytes of weights"
    );
}

#[test]
fn another_protocol_version_is_refused() {
    let codec = Codec::default();
    let mut bytes = codec.encode(&Control::Stop).unwrap();
    bytes[4..6].copy_from_slice(&(PROTOCOL_VERSION + 1).to_le_bytes());
    let err = codec.decode::<Control>(&bytes).unwrap_err();
    assert!(
        matches!(err, ProtocolError::WrongVersion { found, expected }
            if found == PROTOCOL_VERSION + 1 && expected == PROTOCOL_VERSION),
        "{err}"
    );
    let named = format!("protocol version {}", PROTOCOL_VERSION + 1);
    assert!(err.to_string().contains(&named), "{err}");
}

#[test]
fn foreign_bytes_are_refused() {
    let err = Codec::default()
        .decode::<EpisodeChunk>(b"GET / HTTP/1.1\r\n")
        .unwrap_err();
    assert!(
        matches!(
            err,
            ProtocolError::BadMagic {
                found: [b'G', b'E', b'T', b' '],
                ..
            }
        ),
        "{err}"
    );
    let err = Codec::default().decode::<Control>(b"XY").unwrap_err();
    assert!(matches!(err, ProtocolError::BadMagic { .. }), "{err}");
}

#[test]
fn a_message_of_another_kind_is_refused() {
    let codec = Codec::default();
    let bytes = codec.encode(&sample_bundle(&antmaze_shapes())).unwrap();
    let err = codec.decode::<EpisodeChunk>(&bytes).unwrap_err();
    assert!(
        matches!(
            err,
            ProtocolError::WrongKind {
                expected: MessageKind::EpisodeChunk,
                found: 3
            }
        ),
        "{err}"
    );
}

#[test]
fn truncated_messages_are_refused() {
    let codec = Codec::default();
    let bytes = codec.encode(&sample_chunk(&antmaze_shapes(), 20)).unwrap();
    for len in [0, 3, 5, HEADER_LEN - 1] {
        let err = codec.decode::<EpisodeChunk>(&bytes[..len]).unwrap_err();
        assert!(
            matches!(&err, ProtocolError::Truncated { what, .. } if what == "header"),
            "{len}: {err}"
        );
    }
    for len in [
        HEADER_LEN,
        HEADER_LEN + 10,
        bytes.len() / 2,
        bytes.len() - 1,
    ] {
        let err = codec.decode::<EpisodeChunk>(&bytes[..len]).unwrap_err();
        assert!(
            matches!(&err, ProtocolError::Truncated { what, .. } if what.contains("EpisodeChunk")),
            "{len}: {err}"
        );
    }
}

#[test]
fn trailing_bytes_are_refused() {
    let codec = Codec::default();
    let mut bytes = codec.encode(&Control::Stop).unwrap();
    bytes.extend_from_slice(&[0, 0, 0]);
    let err = codec.decode::<Control>(&bytes).unwrap_err();
    assert!(
        matches!(&err, ProtocolError::Malformed { reason, .. } if reason.contains("3 trailing")),
        "{err}"
    );
}

#[test]
fn oversize_messages_are_refused_both_ways() {
    let small = Codec::new(10_000).unwrap();
    let bundle = sample_bundle(&antmaze_shapes());
    let err = small.encode(&bundle).unwrap_err();
    assert!(
        matches!(err, ProtocolError::Oversize { limit: 10_000, .. }),
        "{err}"
    );
    let bytes = Codec::default().encode(&bundle).unwrap();
    let err = small.decode::<Bundle>(&bytes).unwrap_err();
    assert!(
        matches!(err, ProtocolError::Oversize { len, limit: 10_000 } if len == bytes.len()),
        "{err}"
    );
    let err = Codec::new(MESSAGE_BYTES_CEILING + 1).unwrap_err();
    assert!(matches!(err, ProtocolError::LimitTooLarge { .. }), "{err}");
}

#[test]
fn corrupted_bytes_give_errors_not_panics() {
    let codec = Codec::default();
    let shapes = antmaze_shapes();
    let bytes = codec.encode(&sample_chunk(&shapes, 12)).unwrap();
    let mut state = 0x2545_f491_4f6c_dd1d_u64;
    for _ in 0..2_000 {
        let mut corrupted = bytes.clone();
        for _ in 0..4 {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            let at = HEADER_LEN + (state as usize) % (bytes.len() - HEADER_LEN);
            corrupted[at] = (state >> 32) as u8;
        }
        // Any outcome but a panic is fine; a lying length prefix must not allocate wildly.
        let _ = codec.decode_valid::<EpisodeChunk>(&corrupted, &shapes);
    }
    // A body that is nothing but huge length prefixes.
    let mut lying = bytes[..HEADER_LEN].to_vec();
    lying.extend_from_slice(&[0xff; 64]);
    assert!(codec.decode::<EpisodeChunk>(&lying).is_err());
}

#[test]
fn shape_mismatch_names_the_field() {
    let mine = antmaze_shapes();
    let codec = Codec::default();
    let theirs = Shapes {
        obs_dim: 31,
        ..mine.clone()
    };
    let bytes = codec.encode(&sample_bundle(&theirs)).unwrap();
    let err = codec.decode_valid::<Bundle>(&bytes, &mine).unwrap_err();
    assert!(
        matches!(&err, ProtocolError::ShapeMismatch { field: "obs_dim", expected, found }
            if expected == "29" && found == "31"),
        "{err}"
    );
    let other_task = Shapes {
        task: "antmaze-s".into(),
        ..mine.clone()
    };
    let err = hello(&other_task).validate(&mine).unwrap_err();
    assert!(
        matches!(err, ProtocolError::ShapeMismatch { field: "task", .. }),
        "{err}"
    );
    let err = hello(&Shapes {
        subgoal_dim: 3,
        ..mine.clone()
    })
    .validate(&mine)
    .unwrap_err();
    assert!(err.to_string().contains("subgoal_dim"), "{err}");
}

fn chunk_error(edit: impl FnOnce(&mut EpisodeChunk)) -> ProtocolError {
    let shapes = antmaze_shapes();
    let mut chunk = sample_chunk(&shapes, 30);
    chunk.validate(&shapes).unwrap();
    edit(&mut chunk);
    chunk.validate(&shapes).unwrap_err()
}

fn invalid_field(err: &ProtocolError) -> &'static str {
    match err {
        ProtocolError::Invalid {
            kind: MessageKind::EpisodeChunk,
            field,
            ..
        } => field,
        other => panic!("expected an invalid EpisodeChunk, got {other}"),
    }
}

#[test]
fn chunk_validation_catches_wrong_lengths() {
    let err = chunk_error(|c| {
        c.actions.pop();
    });
    assert_eq!(invalid_field(&err), "actions");
    assert!(
        err.to_string().contains("length 239, expected 240"),
        "{err}"
    );
    // Observations hold steps + 1 rows.
    let err = chunk_error(|c| c.observations.truncate(30 * 29));
    assert_eq!(invalid_field(&err), "observations");
    let err = chunk_error(|c| c.intrinsic_rewards.push(0.0));
    assert_eq!(invalid_field(&err), "intrinsic_rewards");
    let err = chunk_error(|c| c.subgoals.clear());
    assert_eq!(invalid_field(&err), "subgoals");
    let err = chunk_error(|c| c.goal.push(1.0));
    assert_eq!(invalid_field(&err), "goal");
    let err = chunk_error(|c| {
        c.high_level[1].action.pop();
    });
    assert_eq!(invalid_field(&err), "high_level.action");
    // A candidate is either absent or one subgoal wide.
    let err = chunk_error(|c| c.high_level[1].candidate = vec![1.0]);
    assert_eq!(invalid_field(&err), "high_level.candidate");
    let err = chunk_error(|c| c.high_level[1].candidate = vec![f32::NAN; 2]);
    assert_eq!(invalid_field(&err), "high_level.candidate");
}

#[test]
fn chunk_validation_catches_non_finite_values() {
    let err = chunk_error(|c| c.observations[100] = f32::NAN);
    assert_eq!(invalid_field(&err), "observations");
    assert!(err.to_string().contains("index 100 is not finite"), "{err}");
    let err = chunk_error(|c| c.rewards[3] = f32::INFINITY);
    assert_eq!(invalid_field(&err), "rewards");
}

#[test]
fn stats_with_a_negative_or_non_finite_rate_are_refused_naming_the_field() {
    let shapes = antmaze_shapes();
    let field = |stats: ActorStats| match stats.validate(&shapes).unwrap_err() {
        ProtocolError::Invalid {
            kind: MessageKind::ActorStats,
            field,
            ..
        } => field,
        other => panic!("expected an invalid ActorStats, got {other}"),
    };
    let throttled = |throttled_seconds| ActorStats {
        throttled_seconds,
        ..stats()
    };
    assert_eq!(field(throttled(-5.0)), "throttled_seconds");
    assert_eq!(field(throttled(f64::INFINITY)), "throttled_seconds");
    let rate = ActorStats {
        steps_per_second: f32::NAN,
        ..stats()
    };
    assert_eq!(field(rate), "steps_per_second");
    stats().validate(&shapes).unwrap();
}

#[test]
fn chunk_validation_catches_bad_structure() {
    let err = chunk_error(|c| {
        c.first_step = 100;
    });
    assert_eq!(invalid_field(&err), "high_level");
    let err = chunk_error(|c| c.high_level.swap(0, 1));
    assert_eq!(invalid_field(&err), "high_level");
    let err = chunk_error(|c| c.last = false);
    assert_eq!(invalid_field(&err), "terminated");
    let err = chunk_error(|c| {
        c.rewards.clear();
    });
    assert_eq!(invalid_field(&err), "rewards");
    let err = chunk_error(|c| c.actor_id = "a/b".into());
    assert!(
        matches!(
            err,
            ProtocolError::BadId {
                what: "actor id",
                ..
            }
        ),
        "{err}"
    );
}

#[test]
fn refusals_are_counted_by_reason() {
    let rejections = Rejections::default();
    let codec = Codec::default();
    let version = codec
        .decode::<Control>(b"CSR\x01\x09\x00\x08\x00\x00")
        .unwrap_err();
    let magic = codec.decode::<Control>(b"nope").unwrap_err();
    assert!(rejections.record(&version));
    assert!(rejections.record(&magic));
    assert!(rejections.record(&magic));
    assert!(!rejections.record(&ProtocolError::Closed("subscriber")));
    assert_eq!(rejections.count(RejectReason::WrongVersion), 1);
    assert_eq!(rejections.count(RejectReason::BadMagic), 2);
    assert_eq!(rejections.count(RejectReason::Truncated), 0);
    assert_eq!(rejections.total(), 3);
}

/// The field that `bundle`, edited by `edit`, is refused for.
fn refused_field(bundle: &Bundle, shapes: &Shapes, edit: &dyn Fn(&mut Bundle)) -> &'static str {
    let mut b = bundle.clone();
    edit(&mut b);
    match b.validate(shapes).unwrap_err() {
        ProtocolError::Invalid {
            kind: MessageKind::Bundle,
            field,
            ..
        } => field,
        other => panic!("expected an invalid Bundle, got {other}"),
    }
}

#[test]
fn a_bundle_with_bad_or_repeated_names_is_refused_naming_the_field() {
    let shapes = antmaze_shapes();
    let bundle = sample_bundle(&shapes);
    bundle.validate(&shapes).unwrap();
    assert_eq!(
        bundle.network("causal_encoder").map(<[u8]>::len),
        Some(bundle.networks[2].bytes.len())
    );
    assert!(bundle.network("critic").is_none());
    let refused = |edit: &dyn Fn(&mut Bundle)| refused_field(&bundle, &shapes, edit);
    assert_eq!(refused(&|b| b.method.clear()), "method");
    assert_eq!(refused(&|b| b.method = "CSR v2".into()), "method");
    assert_eq!(
        refused(&|b| b.networks[1].name = "x".repeat(MAX_NAME_LEN + 1)),
        "networks.name"
    );
    assert_eq!(
        refused(&|b| b.networks[1].name = "low_actor".into()),
        "networks.name"
    );
    assert_eq!(
        refused(&|b| {
            let extra = (0..MAX_BUNDLE_NETWORKS).map(|i| NamedWeights {
                name: format!("n{i}"),
                bytes: Vec::new(),
            });
            b.networks = extra.collect();
            b.networks.push(NamedWeights {
                name: "one_more".into(),
                bytes: Vec::new(),
            });
        }),
        "networks"
    );
}

#[test]
fn a_bundle_with_ill_formed_subgoal_candidates_is_refused_naming_the_field() {
    let shapes = antmaze_shapes();
    let mut bundle = sample_bundle(&shapes);
    bundle.candidates = SubgoalCandidates {
        points: vec![1.0, 2.0, 3.0, 4.0],
        scores: vec![0.5, 1.5],
        probability: 0.7,
        push: 2.5,
    };
    bundle.validate(&shapes).unwrap();
    let refused = |edit: &dyn Fn(&mut SubgoalCandidates)| {
        refused_field(&bundle, &shapes, &|b| edit(&mut b.candidates))
    };
    assert_eq!(refused(&|c| c.points.push(5.0)), "candidates.points");
    assert_eq!(refused(&|c| c.points[0] = f32::NAN), "candidates.points");
    assert_eq!(
        refused(&|c| c.scores[1] = f32::INFINITY),
        "candidates.scores"
    );
    assert_eq!(refused(&|c| c.probability = 1.5), "candidates.probability");
    assert_eq!(refused(&|c| c.push = -1.0), "candidates.push");
    assert_eq!(
        refused(&|c| {
            c.scores = vec![0.0; MAX_SUBGOAL_CANDIDATES + 1];
            c.points = vec![0.0; 2 * (MAX_SUBGOAL_CANDIDATES + 1)];
        }),
        "candidates.scores"
    );
}
