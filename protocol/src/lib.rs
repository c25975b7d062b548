//! The wire protocol of `csr`: how actors and the learner talk over Zenoh.
//!
//! Actors run episodes with the current policies and publish [`EpisodeChunk`]s; the learner
//! trains on them and broadcasts a [`Bundle`] of new weights after every update (Algorithm 1 of
//! the paper, split across processes). This crate owns everything both sides must agree on:
//!
//! - [`Keys`]: the key expressions, all under `csr/<run-id>/...` (table in [`keys`]).
//! - The messages: [`Hello`], [`EpisodeChunk`], [`Bundle`] (with [`CountSnapshot`]),
//!   [`ActorStats`], [`Credit`], [`EvalRequest`], [`EvalResult`], [`Control`]; each carries or
//!   is checked against the task and model [`Shapes`].
//! - [`Codec`]: bincode 2 bodies behind an 8-byte header (magic, [`PROTOCOL_VERSION`], message
//!   kind), with a size limit both ways. Foreign bytes, another version, truncated, oversize or
//!   mis-shaped messages are refused with a [`ProtocolError`] naming what was wrong, never a
//!   panic, and receivers count them in [`Rejections`].
//! - [`Node`]: thin typed wrappers over a zenoh session: blocking publishers (no message is
//!   dropped; a slow learner slows the actors), subscribers, the bundle server and the late
//!   joiner's query, liveliness tokens. [`peer_config`] builds a session configuration.
//!
//! Non-goals: this crate knows nothing of networks or environments; weights are opaque bytes.
//!
//! # Example
//!
//! ```
//! use csr_protocol::{Codec, Control, EvalResult, MessageKind, ProtocolError, Shapes};
//!
//! let shapes = Shapes { task: "antmaze-u".into(), obs_dim: 29, action_dim: 8, goal_dim: 2, subgoal_dim: 2 };
//! let codec = Codec::default();
//! let result = EvalResult {
//!     request_id: 7,
//!     actor_id: "actor-0".into(),
//!     policy_version: 42,
//!     successes: 1,
//!     episodes: 2,
//!     returns: vec![-120.5, -80.0],
//! };
//! let bytes = codec.encode(&result)?;
//! assert_eq!(codec.decode_valid::<EvalResult>(&bytes, &shapes)?, result);
//!
//! // Decoding as another type is refused before the body is read.
//! let err = codec.decode::<Control>(&bytes).unwrap_err();
//! assert!(matches!(err, ProtocolError::WrongKind { expected: MessageKind::Control, .. }));
//! # Ok::<(), ProtocolError>(())
//! ```

#![deny(missing_docs)]

pub mod bench;
pub mod codec;
mod error;
pub mod keys;
mod message;
mod run_info;
mod session;
mod transport;

pub use codec::Codec;
pub use error::{ProtocolError, RejectReason, Rejections};
pub use keys::Keys;
pub use message::{
    ActorStats, Bundle, Control, CountSnapshot, Credit, EpisodeChunk, EvalRequest, EvalResult,
    Hello, HighLevelDecision, MAX_BUNDLE_NETWORKS, MAX_NAME_LEN, MAX_SUBGOAL_CANDIDATES,
    MessageKind, NamedWeights, Shapes, SubgoalCandidates, WireMessage,
};
pub use run_info::{RunInfo, fetch_run_info};
pub use session::{
    RunAddress, free_loopback_endpoint, open, parse_endpoint, peer_config, router_config,
};
pub use transport::{
    AliveWatcher, BundleReceiver, BundleServer, LearnerWatcher, Node, Presence, Publisher,
    Subscriber,
};

/// Version of the wire protocol; bump it on any change to the header or a message type.
pub const PROTOCOL_VERSION: u16 = 7;
