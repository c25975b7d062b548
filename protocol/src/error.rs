//! The crate's error type, and the counters of refused wire messages.

use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

use crate::message::MessageKind;

/// Everything that can go wrong in `csr-protocol`: bad wire bytes, invalid contents, bad ids,
/// and transport failures.
#[derive(Debug, thiserror::Error)]
pub enum ProtocolError {
    /// The first four bytes are not [`crate::codec::MAGIC`]: the bytes are not a csr message.
    #[error("not a csr message: magic bytes {found:02x?}, expected {expected:02x?}")]
    BadMagic {
        /// The four bytes found.
        found: [u8; 4],
        /// The magic this build expects.
        expected: [u8; 4],
    },
    /// The header carries another protocol version than this build speaks.
    #[error("protocol version {found} on the wire, this build speaks version {expected}")]
    WrongVersion {
        /// Version in the header.
        found: u16,
        /// [`crate::PROTOCOL_VERSION`].
        expected: u16,
    },
    /// The header names another message type than the one the receiver expects.
    #[error("expected a {expected:?} message, got message kind byte {found}")]
    WrongKind {
        /// What the receiver asked for.
        expected: MessageKind,
        /// The kind byte on the wire (possibly not a known kind).
        found: u8,
    },
    /// The message ended before its header or body was complete.
    #[error("truncated {what}: {len} bytes, more needed")]
    Truncated {
        /// Which part was cut short ("header" or the message kind).
        what: String,
        /// Bytes received.
        len: usize,
    },
    /// The message is larger than the codec's size limit (on encode or decode).
    #[error("message of {len} bytes exceeds the {limit}-byte limit")]
    Oversize {
        /// Size of the message (or the size the body claimed).
        len: usize,
        /// The configured limit.
        limit: usize,
    },
    /// The body is not a valid encoding of the expected type.
    #[error("malformed {kind:?} body: {reason}")]
    Malformed {
        /// The expected message type.
        kind: MessageKind,
        /// bincode's description.
        reason: String,
    },
    /// A task or model shape differs between the sender and the receiver.
    #[error("shape mismatch in {field}: this side has {expected}, the message has {found}")]
    ShapeMismatch {
        /// The [`crate::Shapes`] field that differs.
        field: &'static str,
        /// The receiver's value.
        expected: String,
        /// The sender's value.
        found: String,
    },
    /// A decoded message breaks an invariant (lengths, finiteness, ranges).
    #[error("invalid {kind:?}: {field}: {reason}")]
    Invalid {
        /// The message type.
        kind: MessageKind,
        /// The offending field.
        field: &'static str,
        /// What is wrong with it.
        reason: String,
    },
    /// A per-actor message arrived on another actor's key (see
    /// [`crate::WireMessage::keyed_actor`]).
    #[error("message on key {key:?} names actor {actor:?}: an actor speaks on its own key only")]
    WrongSender {
        /// The key the message arrived on.
        key: String,
        /// The actor id in its body.
        actor: String,
    },
    /// A run id or actor id cannot be used in a key expression.
    #[error("invalid {what} {id:?}: {reason}")]
    BadId {
        /// "run id" or "actor id".
        what: &'static str,
        /// The id given.
        id: String,
        /// Why it was refused.
        reason: String,
    },
    /// The codec was asked for a size limit above [`crate::codec::MESSAGE_BYTES_CEILING`].
    #[error("size limit {limit} exceeds the ceiling of {ceiling} bytes")]
    LimitTooLarge {
        /// The limit asked for.
        limit: usize,
        /// The ceiling.
        ceiling: usize,
    },
    /// bincode could not encode a message.
    #[error("cannot encode {kind:?}: {reason}")]
    Encode {
        /// The message type.
        kind: MessageKind,
        /// bincode's description.
        reason: String,
    },
    /// Zenoh failed (opening a session, declaring, publishing, querying).
    #[error("zenoh {action}: {source}")]
    Zenoh {
        /// What was being done.
        action: &'static str,
        /// Zenoh's error.
        #[source]
        source: zenoh::Error,
    },
    /// A Zenoh configuration file (`--zenoh-config`) cannot be read or is not a valid Zenoh
    /// configuration.
    #[error("zenoh configuration {}: {reason}", path.display())]
    ZenohConfig {
        /// The file.
        path: std::path::PathBuf,
        /// What is wrong with it (Zenoh's or the json5 parser's words).
        reason: String,
    },
    /// An operating-system call failed (e.g. finding a free port).
    #[error("cannot {action}: {source}")]
    Io {
        /// What was being done.
        action: &'static str,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// The learner answered a hello with an error (e.g. it refused the actor's shapes).
    #[error("learner refused: {0}")]
    Refused(String),
    /// Nothing arrived in time.
    #[error("timed out after {after:?} waiting for {what}")]
    Timeout {
        /// What was awaited.
        what: &'static str,
        /// How long we waited.
        after: Duration,
    },
    /// The subscriber or session was closed.
    #[error("{0} closed")]
    Closed(&'static str),
}

impl ProtocolError {
    /// Wraps a zenoh error with what was being done.
    pub(crate) fn zenoh(action: &'static str) -> impl FnOnce(zenoh::Error) -> Self {
        move |source| ProtocolError::Zenoh { action, source }
    }

    /// Why a received message was refused, or `None` for errors that are not about a message's
    /// contents (transport failures, timeouts).
    pub fn reject_reason(&self) -> Option<RejectReason> {
        Some(match self {
            ProtocolError::BadMagic { .. } => RejectReason::BadMagic,
            ProtocolError::WrongVersion { .. } => RejectReason::WrongVersion,
            ProtocolError::WrongKind { .. } => RejectReason::WrongKind,
            ProtocolError::Truncated { .. } => RejectReason::Truncated,
            ProtocolError::Oversize { .. } => RejectReason::Oversize,
            ProtocolError::Malformed { .. } => RejectReason::Malformed,
            ProtocolError::ShapeMismatch { .. } => RejectReason::ShapeMismatch,
            ProtocolError::Invalid { .. } => RejectReason::Invalid,
            ProtocolError::WrongSender { .. } => RejectReason::WrongSender,
            // Received ids are part of the message (a local bad id never reaches a receiver).
            ProtocolError::BadId { .. } => RejectReason::Invalid,
            _ => return None,
        })
    }
}

/// Why a received message was refused: the classes counted by [`Rejections`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub enum RejectReason {
    /// [`ProtocolError::BadMagic`].
    BadMagic,
    /// [`ProtocolError::WrongVersion`].
    WrongVersion,
    /// [`ProtocolError::WrongKind`].
    WrongKind,
    /// [`ProtocolError::Truncated`].
    Truncated,
    /// [`ProtocolError::Oversize`].
    Oversize,
    /// [`ProtocolError::Malformed`].
    Malformed,
    /// [`ProtocolError::ShapeMismatch`].
    ShapeMismatch,
    /// [`ProtocolError::Invalid`].
    Invalid,
    /// [`ProtocolError::WrongSender`].
    WrongSender,
    /// A chunk from an actor the learner has not admitted (no hello, or it left).
    Unannounced,
    /// A chunk that repeats or precedes one already received from its actor instance.
    Duplicate,
    /// A chunk with a value no task can produce (beyond the observation bound, a reward
    /// outside the task's range, a subgoal beyond the bound).
    Implausible,
    /// A chunk past what its actor instance was granted: its credit and the one episode it
    /// may finish after it (an actor checks its credit before each episode).
    BeyondCredit,
    /// A chunk of an actor instance the learner no longer holds: sent before the actor joined
    /// again (a restart, or a new session) and arrived after its new hello.
    StaleInstance,
}

impl RejectReason {
    /// All reasons, in counter order.
    pub const ALL: [RejectReason; 14] = [
        RejectReason::BadMagic,
        RejectReason::WrongVersion,
        RejectReason::WrongKind,
        RejectReason::Truncated,
        RejectReason::Oversize,
        RejectReason::Malformed,
        RejectReason::ShapeMismatch,
        RejectReason::Invalid,
        RejectReason::WrongSender,
        RejectReason::Unannounced,
        RejectReason::Duplicate,
        RejectReason::Implausible,
        RejectReason::BeyondCredit,
        RejectReason::StaleInstance,
    ];
}

/// Thread-safe counters of refused messages, one per [`RejectReason`]. Receivers share one
/// (`Arc<Rejections>`) and report it in their stats.
#[derive(Debug, Default)]
pub struct Rejections {
    counts: [AtomicU64; RejectReason::ALL.len()],
}

impl Rejections {
    /// Counts `err` if it is a refusal of a message; returns whether it was counted.
    pub fn record(&self, err: &ProtocolError) -> bool {
        match err.reject_reason() {
            Some(reason) => {
                self.counts[reason as usize].fetch_add(1, Ordering::Relaxed);
                true
            }
            None => false,
        }
    }

    /// Counts a message that the receiver itself refused for `reason` after decoding (the
    /// learner's intake rules).
    pub fn add(&self, reason: RejectReason) {
        self.counts[reason as usize].fetch_add(1, Ordering::Relaxed);
    }

    /// How many messages were refused for `reason`.
    pub fn count(&self, reason: RejectReason) -> u64 {
        self.counts[reason as usize].load(Ordering::Relaxed)
    }

    /// How many messages were refused, all reasons together.
    pub fn total(&self) -> u64 {
        RejectReason::ALL.iter().map(|&r| self.count(r)).sum()
    }
}
