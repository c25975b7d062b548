//! Encoding and decoding with a header and a size limit.
//!
//! Wire format of every message: an 8-byte header, then the bincode 2 body
//! (`bincode::config::standard()`: little-endian, variable-length integers).
//!
//! | bytes | content |
//! |---|---|
//! | 0..4 | [`MAGIC`] `b"CSR\x01"` |
//! | 4..6 | [`PROTOCOL_VERSION`], u16 little-endian |
//! | 6 | [`MessageKind`](crate::MessageKind) byte |
//! | 7 | reserved, 0 |
//!
//! The header is checked before the body is touched, so foreign bytes, another protocol
//! version or a message of the wrong type are refused with a precise error.

use crate::PROTOCOL_VERSION;
use crate::error::ProtocolError;
use crate::message::{Shapes, WireMessage};

/// First four bytes of every csr message.
pub const MAGIC: [u8; 4] = *b"CSR\x01";

/// Length of the header in bytes.
pub const HEADER_LEN: usize = 8;

/// Default size limit: 16 MiB (a bundle is about 1 MB, a 1000-step ant chunk about 170 kB).
pub const DEFAULT_MAX_MESSAGE_BYTES: usize = 16 << 20;

/// Highest size limit a [`Codec`] accepts. It is also bincode's decode limit, which bounds what
/// a lying length prefix inside a message can make the decoder allocate.
pub const MESSAGE_BYTES_CEILING: usize = 256 << 20;

type BincodeConfig = bincode::config::Configuration<
    bincode::config::LittleEndian,
    bincode::config::Varint,
    bincode::config::Limit<MESSAGE_BYTES_CEILING>,
>;

const BINCODE: BincodeConfig = bincode::config::standard().with_limit::<MESSAGE_BYTES_CEILING>();

/// Encodes and decodes [`WireMessage`]s, refusing messages above its size limit both ways.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Codec {
    max_message_bytes: usize,
}

impl Default for Codec {
    fn default() -> Self {
        Codec {
            max_message_bytes: DEFAULT_MAX_MESSAGE_BYTES,
        }
    }
}

impl Codec {
    /// A codec whose messages (header included) are at most `max_message_bytes` long;
    /// refuses limits above [`MESSAGE_BYTES_CEILING`].
    pub fn new(max_message_bytes: usize) -> Result<Self, ProtocolError> {
        if max_message_bytes > MESSAGE_BYTES_CEILING {
            return Err(ProtocolError::LimitTooLarge {
                limit: max_message_bytes,
                ceiling: MESSAGE_BYTES_CEILING,
            });
        }
        Ok(Codec { max_message_bytes })
    }

    /// The size limit in bytes.
    pub fn max_message_bytes(&self) -> usize {
        self.max_message_bytes
    }

    /// Header plus body of `message`; refuses messages above the limit.
    pub fn encode<M: WireMessage>(&self, message: &M) -> Result<Vec<u8>, ProtocolError> {
        let mut bytes = Vec::with_capacity(256);
        bytes.extend_from_slice(&MAGIC);
        bytes.extend_from_slice(&PROTOCOL_VERSION.to_le_bytes());
        bytes.extend_from_slice(&[M::KIND as u8, 0]);
        bincode::serde::encode_into_std_write(message, &mut bytes, BINCODE).map_err(|e| {
            ProtocolError::Encode {
                kind: M::KIND,
                reason: e.to_string(),
            }
        })?;
        self.check_size(bytes.len())?;
        Ok(bytes)
    }

    /// Decodes a message of type `M` without checking it against shapes; see
    /// [`Codec::decode_valid`] for what receivers should call.
    pub fn decode<M: WireMessage>(&self, bytes: &[u8]) -> Result<M, ProtocolError> {
        self.check_size(bytes.len())?;
        let truncated = |what: &str| ProtocolError::Truncated {
            what: what.to_owned(),
            len: bytes.len(),
        };
        let magic_len = bytes.len().min(MAGIC.len());
        if bytes[..magic_len] != MAGIC[..magic_len] {
            let mut found = [0; 4];
            found[..magic_len].copy_from_slice(&bytes[..magic_len]);
            return Err(ProtocolError::BadMagic {
                found,
                expected: MAGIC,
            });
        }
        if bytes.len() < HEADER_LEN {
            return Err(truncated("header"));
        }
        let version = u16::from_le_bytes([bytes[4], bytes[5]]);
        if version != PROTOCOL_VERSION {
            return Err(ProtocolError::WrongVersion {
                found: version,
                expected: PROTOCOL_VERSION,
            });
        }
        if bytes[6] != M::KIND as u8 {
            return Err(ProtocolError::WrongKind {
                expected: M::KIND,
                found: bytes[6],
            });
        }
        let body = &bytes[HEADER_LEN..];
        let (message, used) =
            bincode::serde::decode_from_slice::<M, _>(body, BINCODE).map_err(|e| match e {
                bincode::error::DecodeError::UnexpectedEnd { .. } => {
                    truncated(&format!("{:?} body", M::KIND))
                }
                bincode::error::DecodeError::LimitExceeded => ProtocolError::Malformed {
                    kind: M::KIND,
                    reason: format!(
                        "a length prefix claims more than {MESSAGE_BYTES_CEILING} bytes"
                    ),
                },
                other => ProtocolError::Malformed {
                    kind: M::KIND,
                    reason: other.to_string(),
                },
            })?;
        if used != body.len() {
            return Err(ProtocolError::Malformed {
                kind: M::KIND,
                reason: format!("{} trailing bytes after the body", body.len() - used),
            });
        }
        Ok(message)
    }

    /// Decodes a message of type `M` and checks it with [`WireMessage::validate`] against the
    /// receiver's `shapes`.
    pub fn decode_valid<M: WireMessage>(
        &self,
        bytes: &[u8],
        shapes: &Shapes,
    ) -> Result<M, ProtocolError> {
        let message: M = self.decode(bytes)?;
        message.validate(shapes)?;
        Ok(message)
    }

    fn check_size(&self, len: usize) -> Result<(), ProtocolError> {
        if len > self.max_message_bytes {
            return Err(ProtocolError::Oversize {
                len,
                limit: self.max_message_bytes,
            });
        }
        Ok(())
    }
}
