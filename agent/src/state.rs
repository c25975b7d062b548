//! Training state as bytes, for checkpoints that resume a run exactly where it stopped.
//!
//! A network's weights alone ([`crate::weights`]) are enough to act and to evaluate; to go on
//! training, a checkpoint also needs each optimiser's moments and step counts, the target
//! networks, every random number generator's position and the update counters. Each part a
//! checkpoint keeps as a file ([`crate::td3::Td3`], [`crate::representation::Representation`],
//! [`crate::rnd::Rnd`], [`crate::episodes::EpisodeStore`], ...) is [`Persisted`]: it turns all
//! of that into one byte string and puts it back in place.
//!
//! Optimiser states are burn's records (burnpack), keyed by parameter id; the weights' burnpack
//! records carry the same ids, so a module loaded from its bytes finds its optimiser state again.
//! The layout of the byte strings is bincode (standard configuration) of each component's
//! private state struct; a format change needs a new checkpoint format version
//! (`csr_learner::checkpoint`).

use burn::optim::ModuleOptimizer;
use burn::tensor::Bytes;
use rand::SeedableRng;
use rand_chacha::ChaCha12Rng;
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

use crate::AgentError;

/// A part of a trainer's state that a checkpoint keeps as one file (and a rollback as one
/// byte string). The part keeps its shapes and settings; bytes that do not fit them are
/// refused with [`AgentError::CorruptState`] and leave it as it was.
pub trait Persisted {
    /// Everything the part needs to go on exactly where it is.
    fn state_bytes(&self) -> Result<Vec<u8>, AgentError>;
    /// Puts back what [`Persisted::state_bytes`] wrote.
    fn load_state_bytes(&mut self, bytes: &[u8]) -> Result<(), AgentError>;
}

/// The random number generator of everything that trains here: ChaCha with 12 rounds, the
/// algorithm behind `rand::rngs::StdRng` (the same stream for the same `seed_from_u64`), whose
/// position can be saved.
pub type TrainingRng = ChaCha12Rng;

/// A [`TrainingRng`]'s exact position: its seed, stream and word position.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct RngState {
    seed: [u8; 32],
    stream: u64,
    word_pos: u128,
}

impl RngState {
    /// Where `rng` is now.
    pub fn of(rng: &TrainingRng) -> Self {
        Self {
            seed: rng.get_seed(),
            stream: rng.get_stream(),
            word_pos: rng.get_word_pos(),
        }
    }

    /// A generator at this position: it draws what the saved one would have drawn next.
    pub fn restore(&self) -> TrainingRng {
        let mut rng = TrainingRng::from_seed(self.seed);
        rng.set_stream(self.stream);
        rng.set_word_pos(self.word_pos);
        rng
    }
}

/// An optimiser's state (moments and step counts of every parameter) as burnpack bytes.
pub fn optimizer_bytes(optim: &ModuleOptimizer) -> Result<Vec<u8>, AgentError> {
    optim
        .into_bytes()
        .map(|bytes| bytes.to_vec())
        .map_err(|e| AgentError::CorruptState(format!("optimiser record: {e}")))
}

/// `optim` with the state of [`optimizer_bytes`] loaded.
pub fn load_optimizer(optim: ModuleOptimizer, bytes: &[u8]) -> Result<ModuleOptimizer, AgentError> {
    optim
        .from_bytes(Bytes::from_bytes_vec(bytes.to_vec()))
        .map_err(|e| AgentError::CorruptState(format!("optimiser record: {e}")))
}

/// `value` as bincode bytes (standard configuration).
pub fn encode<T: Serialize>(value: &T) -> Result<Vec<u8>, AgentError> {
    bincode::serde::encode_to_vec(value, bincode::config::standard())
        .map_err(|e| AgentError::CorruptState(format!("encoding: {e}")))
}

/// The value of [`encode`]'s bytes; `what` names it in the error. Trailing bytes are refused.
pub fn decode<T: DeserializeOwned>(bytes: &[u8], what: &str) -> Result<T, AgentError> {
    let (value, read) = bincode::serde::decode_from_slice(bytes, bincode::config::standard())
        .map_err(|e| AgentError::CorruptState(format!("{what}: {e}")))?;
    if read != bytes.len() {
        return Err(AgentError::CorruptState(format!(
            "{what}: {} trailing bytes",
            bytes.len() - read
        )));
    }
    Ok(value)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, rngs::StdRng};

    #[test]
    fn a_restored_rng_draws_what_the_saved_one_draws_next() {
        let mut rng = TrainingRng::seed_from_u64(7);
        let _: Vec<u64> = (0..13).map(|_| rng.random()).collect();
        let mut restored = decode::<RngState>(&encode(&RngState::of(&rng)).unwrap(), "rng")
            .unwrap()
            .restore();
        let next: Vec<u64> = (0..5).map(|_| rng.random()).collect();
        let again: Vec<u64> = (0..5).map(|_| restored.random()).collect();
        assert_eq!(next, again);
    }

    #[test]
    fn the_training_rng_is_std_rng_s_stream() {
        let mut ours = TrainingRng::seed_from_u64(3);
        let mut std = StdRng::seed_from_u64(3);
        for _ in 0..8 {
            assert_eq!(ours.random::<u64>(), std.random::<u64>());
        }
    }

    #[test]
    fn trailing_bytes_are_refused() {
        let mut bytes = encode(&5u64).unwrap();
        bytes.push(0);
        let err = decode::<u64>(&bytes, "counter").unwrap_err();
        assert!(
            err.to_string().contains("counter: 1 trailing bytes"),
            "{err}"
        );
    }
}
