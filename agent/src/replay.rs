//! Fixed-capacity ring buffer of transitions with flat, column-wise `f32` storage.
//!
//! Every field of a transition lives in its own preallocated column (`obs`, `action`, `reward`,
//! `next_obs`, `done`, `extra`), so pushing and sampling never allocate per transition. When the
//! buffer is full, a push overwrites the oldest slot: the buffer always holds the newest
//! `capacity` transitions.
//!
//! Sampling is uniform with replacement and driven by a caller-owned RNG (the learner keeps one
//! `StdRng` seeded from the run seed), so it is deterministic for a given seed. The
//! [`Batch`] it fills is reused across calls.
//!
//! # Relabelling the low-level reward
//!
//! The low-level reward `r_{l,t} = -||phi_c(s_t) + sg_t - phi_c(s_{t+1})||_2` and the next
//! subgoal `sg_{t+1} = sg_t + phi_c(s_t) - phi_c(s_{t+1})` depend on the representation, which
//! keeps changing, so both are recomputed at sample time. The low level stores the raw states in
//! `obs`/`next_obs` and `sg_t` in `extra`; the learner then
//!
//! 1. samples a [`Batch`] (slots and raw columns),
//! 2. encodes `batch.obs` and `batch.next_obs` with `phi_c` in one batched call each,
//! 3. computes `sg_{t+1}` and overwrites `batch.reward` (`r = -||sg_{t+1}||`),
//! 4. builds the TD3 inputs `(s_t, sg_t)` and `(s_{t+1}, sg_{t+1})` with [`concat_rows`].
//!
//! ```
//! use csr_agent::subgoal_space;
//! use csr_agent::replay::{Batch, ReplayBuffer, ReplaySpec, Transition, concat_rows};
//! use rand::{SeedableRng, rngs::StdRng};
//!
//! // s has 3 coordinates, the subgoal 2, the action 1.
//! let spec = ReplaySpec { obs_dim: 3, action_dim: 1, extra_dim: 2, capacity: 100 };
//! let mut low = ReplayBuffer::new(spec);
//! low.push(&Transition {
//!     obs: &[0.0, 0.0, 9.0],
//!     action: &[0.5],
//!     reward: 0.0, // relabelled below
//!     next_obs: &[1.0, 0.0, 9.0],
//!     done: false,
//!     extra: &[1.0, 0.0], // sg_t
//! });
//!
//! let mut rng = StdRng::seed_from_u64(0);
//! let mut batch = Batch::new(&spec);
//! low.sample_into(8, &mut rng, &mut batch).unwrap();
//!
//! // A stand-in for phi_c, batched: the first two coordinates of each state.
//! let phi = |s: &[f32]| -> Vec<f32> { s.chunks_exact(3).flat_map(|s| [s[0], s[1]]).collect() };
//! let (z, z_next) = (phi(&batch.obs), phi(&batch.next_obs));
//! let sg = &batch.extra;
//! let mut sg_next = sg.clone();
//! for (row, reward) in batch.reward.iter_mut().enumerate() {
//!     let next = &mut sg_next[2 * row..2 * row + 2];
//!     subgoal_space::advance(next, &z[2 * row..2 * row + 2], &z_next[2 * row..2 * row + 2]);
//!     *reward = subgoal_space::low_level_reward(next);
//! }
//! assert!(batch.reward.iter().all(|&r| r == 0.0)); // the subgoal was reached exactly
//!
//! // TD3 inputs: 3 + 2 columns per row.
//! let (mut td3_obs, mut td3_next_obs) = (Vec::new(), Vec::new());
//! concat_rows(&batch.obs, 3, sg, 2, &mut td3_obs);
//! concat_rows(&batch.next_obs, 3, &sg_next, 2, &mut td3_next_obs);
//! assert_eq!(&td3_obs[..5], &[0.0, 0.0, 9.0, 1.0, 0.0]);
//! assert_eq!(&td3_next_obs[..5], &[1.0, 0.0, 9.0, 0.0, 0.0]);
//! ```
//!
//! # Saving
//!
//! [`ReplayBuffer::to_bytes`] writes a little-endian header (magic `CSRRPLY\0`, format version,
//! the four [`ReplaySpec`] numbers, `len`, the write position) followed by the occupied slots of
//! each column in storage order, so [`ReplayBuffer::from_bytes`] restores the buffer exactly,
//! including which slot the next push overwrites and what a seeded sample returns.

use crate::AgentError;
use crate::state::Persisted;
use rand::Rng;
use thiserror::Error;

/// Shape of a replay buffer: the width of each column and the number of slots.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ReplaySpec {
    /// Width of `obs` and `next_obs`.
    pub obs_dim: usize,
    /// Width of `action`.
    pub action_dim: usize,
    /// Width of the per-transition `extra` slab (0 when unused).
    pub extra_dim: usize,
    /// Number of transitions kept; older ones are overwritten.
    pub capacity: usize,
}

impl ReplaySpec {
    /// The bytes a buffer of this spec allocates when it is made: `capacity` rows of `obs`,
    /// `next_obs`, `action`, `extra`, the reward and the done flag, in f32.
    pub fn bytes(&self) -> u128 {
        let row = 2 * self.obs_dim + self.action_dim + self.extra_dim + 2;
        4 * row as u128 * self.capacity as u128
    }

    fn widths(&self) -> (usize, usize, usize) {
        (self.obs_dim, self.action_dim, self.extra_dim)
    }
}

/// One transition to push, borrowed from the caller.
#[derive(Debug, Clone, Copy)]
pub struct Transition<'a> {
    /// Observation at t, `obs_dim` values.
    pub obs: &'a [f32],
    /// Action taken at t, `action_dim` values.
    pub action: &'a [f32],
    /// Reward of the step (may be relabelled at sample time).
    pub reward: f32,
    /// Observation at t + 1, `obs_dim` values.
    pub next_obs: &'a [f32],
    /// Whether t + 1 is terminal (not a time-limit truncation): stored as a 1.0/0.0 mask.
    pub done: bool,
    /// Extra per-transition data, `extra_dim` values (empty when `extra_dim` is 0).
    pub extra: &'a [f32],
}

/// Errors of sampling and of restoring a buffer from bytes.
#[derive(Debug, Error, PartialEq, Eq)]
pub enum ReplayError {
    /// Sampling was asked of a buffer that holds no transition.
    #[error("cannot sample from an empty replay buffer")]
    Empty,
    /// The bytes do not start with the replay buffer magic.
    #[error("not a replay buffer: bad magic")]
    BadMagic,
    /// The bytes were written by an unknown format version.
    #[error("unsupported replay buffer format version {found} (this build reads {expected})")]
    UnsupportedVersion {
        /// Version this build reads.
        expected: u32,
        /// Version found in the header.
        found: u32,
    },
    /// The saved buffer has another shape than the one expected.
    #[error("replay buffer {field} mismatch: expected {expected}, saved {found}")]
    Mismatch {
        /// Which [`ReplaySpec`] field differs.
        field: &'static str,
        /// Value expected by the caller.
        expected: u64,
        /// Value found in the header.
        found: u64,
    },
    /// The header is inconsistent (`len` or write position out of range).
    #[error("corrupt replay buffer header: {0}")]
    Corrupt(&'static str),
    /// The bytes end before the data the header announces.
    #[error("truncated replay buffer: expected {expected} bytes, got {found}")]
    Truncated {
        /// Total size announced by the header.
        expected: usize,
        /// Size received.
        found: usize,
    },
    /// There are bytes after the data the header announces.
    #[error("replay buffer has {0} trailing bytes")]
    TrailingBytes(usize),
}

/// One column of the buffer: `capacity` rows of `dim` values.
#[derive(Debug, Clone, PartialEq)]
struct Column {
    dim: usize,
    data: Vec<f32>,
}

impl Column {
    fn new(dim: usize, capacity: usize) -> Self {
        Self {
            dim,
            data: vec![0.0; dim * capacity],
        }
    }

    fn write(&mut self, slot: usize, values: &[f32]) {
        self.data[slot * self.dim..(slot + 1) * self.dim].copy_from_slice(values);
    }

    fn row(&self, slot: usize) -> &[f32] {
        &self.data[slot * self.dim..(slot + 1) * self.dim]
    }

    fn gather_into(&self, slots: &[usize], out: &mut Vec<f32>) {
        out.clear();
        out.reserve(slots.len() * self.dim);
        for &slot in slots {
            out.extend_from_slice(self.row(slot));
        }
    }
}

/// Fixed-capacity ring buffer of transitions; see the [module docs](self).
#[derive(Debug, Clone, PartialEq)]
pub struct ReplayBuffer {
    spec: ReplaySpec,
    /// Number of occupied slots (`<= capacity`).
    len: usize,
    /// Slot the next push writes.
    head: usize,
    obs: Column,
    action: Column,
    reward: Column,
    next_obs: Column,
    done: Column,
    extra: Column,
}

impl ReplayBuffer {
    /// Creates an empty buffer, allocating (zeroed, lazily mapped) storage for all slots.
    ///
    /// # Panics
    /// If `spec.capacity` is 0.
    pub fn new(spec: ReplaySpec) -> Self {
        assert!(spec.capacity > 0, "replay buffer capacity must be positive");
        let cap = spec.capacity;
        Self {
            spec,
            len: 0,
            head: 0,
            obs: Column::new(spec.obs_dim, cap),
            action: Column::new(spec.action_dim, cap),
            reward: Column::new(1, cap),
            next_obs: Column::new(spec.obs_dim, cap),
            done: Column::new(1, cap),
            extra: Column::new(spec.extra_dim, cap),
        }
    }

    /// Shape of the buffer.
    pub fn spec(&self) -> &ReplaySpec {
        &self.spec
    }

    /// Number of transitions held.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Maximum number of transitions held.
    pub fn capacity(&self) -> usize {
        self.spec.capacity
    }

    /// Whether the buffer holds no transition.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Appends a transition, overwriting the oldest one when the buffer is full.
    ///
    /// # Panics
    /// If a slice's length differs from its column width in the [`ReplaySpec`].
    pub fn push(&mut self, t: &Transition<'_>) {
        let spec = &self.spec;
        assert_eq!(t.obs.len(), spec.obs_dim, "obs width");
        assert_eq!(t.action.len(), spec.action_dim, "action width");
        assert_eq!(t.next_obs.len(), spec.obs_dim, "next_obs width");
        assert_eq!(t.extra.len(), spec.extra_dim, "extra width");
        let slot = self.head;
        self.obs.write(slot, t.obs);
        self.action.write(slot, t.action);
        self.reward.write(slot, &[t.reward]);
        self.next_obs.write(slot, t.next_obs);
        self.done.write(slot, &[if t.done { 1.0 } else { 0.0 }]);
        self.extra.write(slot, t.extra);
        self.head = (self.head + 1) % spec.capacity;
        self.len = (self.len + 1).min(spec.capacity);
    }

    /// The `i`-th transition held, oldest first (`i = len - 1` is the newest).
    ///
    /// Returns `None` when `i >= len`.
    pub fn get(&self, i: usize) -> Option<Transition<'_>> {
        (i < self.len).then(|| {
            let slot = (self.head + self.spec.capacity - self.len + i) % self.spec.capacity;
            self.slot(slot)
        })
    }

    fn slot(&self, slot: usize) -> Transition<'_> {
        Transition {
            obs: self.obs.row(slot),
            action: self.action.row(slot),
            reward: self.reward.row(slot)[0],
            next_obs: self.next_obs.row(slot),
            done: self.done.row(slot)[0] != 0.0,
            extra: self.extra.row(slot),
        }
    }

    /// Appends to `out` the `back` states before storage slot `slot`'s state in its episode,
    /// oldest first, as far as the buffer still holds them: it walks back through the slots
    /// before `slot` while each one's next state is, number for number, the state of the one
    /// after it (an episode's transitions are pushed in order). Where the walk stops sooner
    /// (the episode's start, or the buffer's oldest slot), the earliest state reached stands
    /// in for the rest, as HLPS repeats an episode's first state before its start.
    ///
    /// # Panics
    /// If `slot` is not occupied.
    pub fn states_before(&self, slot: usize, back: usize, out: &mut Vec<f32>) {
        assert!(slot < self.len, "slot {slot} of {} occupied", self.len);
        let cap = self.spec.capacity;
        let previous = |at: usize| (at + cap - 1) % cap;
        // how many of the slots just before `slot` continue its episode
        let (mut found, mut at) = (0, slot);
        while found < back && (self.len == cap || at > 0) {
            let before = previous(at);
            if before == slot || self.next_obs.row(before) != self.obs.row(at) {
                break;
            }
            (found, at) = (found + 1, before);
        }
        // `at` is now the earliest of them (or `slot` itself)
        for _ in found..back {
            out.extend_from_slice(self.obs.row(at));
        }
        for k in 0..found {
            out.extend_from_slice(self.obs.row((at + k) % cap));
        }
    }

    /// Samples `batch_size` storage slots uniformly with replacement into `out`.
    ///
    /// The slots are storage positions, valid for [`gather_into`](Self::gather_into) until the
    /// next push.
    pub fn sample_indices_into<R: Rng + ?Sized>(
        &self,
        batch_size: usize,
        rng: &mut R,
        out: &mut Vec<usize>,
    ) -> Result<(), ReplayError> {
        if self.is_empty() {
            return Err(ReplayError::Empty);
        }
        out.clear();
        out.extend((0..batch_size).map(|_| rng.random_range(0..self.len)));
        Ok(())
    }

    /// Copies the rows of the given storage slots into `batch` (its `indices` become `slots`).
    ///
    /// # Panics
    /// If a slot is not occupied, or `batch` was made for another [`ReplaySpec`]'s widths.
    pub fn gather_into(&self, slots: &[usize], batch: &mut Batch) {
        batch.indices.clear();
        batch.indices.extend_from_slice(slots);
        self.gather_rows(batch);
    }

    /// Samples `batch_size` transitions uniformly with replacement into `batch`, reusing its
    /// allocations: [`sample_indices_into`](Self::sample_indices_into) then
    /// [`gather_into`](Self::gather_into).
    pub fn sample_into<R: Rng + ?Sized>(
        &self,
        batch_size: usize,
        rng: &mut R,
        batch: &mut Batch,
    ) -> Result<(), ReplayError> {
        self.sample_indices_into(batch_size, rng, &mut batch.indices)?;
        self.gather_rows(batch);
        Ok(())
    }

    /// Fills every column of `batch` from the slots in `batch.indices`.
    fn gather_rows(&self, batch: &mut Batch) {
        assert_eq!(
            batch.widths,
            self.spec.widths(),
            "batch made for another spec"
        );
        let (slots, outs) = batch.split_mut();
        assert!(slots.iter().all(|&s| s < self.len), "slot out of range");
        for (column, out) in self.columns().into_iter().zip(outs) {
            column.gather_into(slots, out);
        }
    }

    fn columns(&self) -> [&Column; 6] {
        [
            &self.obs,
            &self.action,
            &self.reward,
            &self.next_obs,
            &self.done,
            &self.extra,
        ]
    }

    fn columns_mut(&mut self) -> [&mut Column; 6] {
        [
            &mut self.obs,
            &mut self.action,
            &mut self.reward,
            &mut self.next_obs,
            &mut self.done,
            &mut self.extra,
        ]
    }

    /// Size in bytes of the data following the header for a buffer holding `len` slots.
    fn payload_bytes(spec: &ReplaySpec, len: usize) -> Option<usize> {
        let row = (2 * spec.obs_dim)
            .checked_add(spec.action_dim)?
            .checked_add(spec.extra_dim)?
            .checked_add(2)?;
        row.checked_mul(len)?.checked_mul(4)
    }

    /// Serialises the whole buffer (header then occupied slots); see the [module docs](self).
    pub fn to_bytes(&self) -> Vec<u8> {
        let payload = Self::payload_bytes(&self.spec, self.len).expect("buffer fits in memory");
        let mut bytes = Vec::with_capacity(HEADER_BYTES + payload);
        bytes.extend_from_slice(&MAGIC);
        bytes.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
        for value in [
            self.spec.obs_dim,
            self.spec.action_dim,
            self.spec.extra_dim,
            self.spec.capacity,
            self.len,
            self.head,
        ] {
            bytes.extend_from_slice(&(value as u64).to_le_bytes());
        }
        for column in self.columns() {
            for value in &column.data[..self.len * column.dim] {
                bytes.extend_from_slice(&value.to_le_bytes());
            }
        }
        bytes
    }

    /// Restores a buffer written by [`to_bytes`](Self::to_bytes), refusing bytes whose shape
    /// differs from `expected`, that are truncated, or that carry trailing data.
    pub fn from_bytes(bytes: &[u8], expected: &ReplaySpec) -> Result<Self, ReplayError> {
        let truncated = || ReplayError::Truncated {
            expected: HEADER_BYTES,
            found: bytes.len(),
        };
        let header = bytes.get(..HEADER_BYTES).ok_or_else(truncated)?;
        let (magic, rest) = header.split_at(MAGIC.len());
        if magic != MAGIC {
            return Err(ReplayError::BadMagic);
        }
        let (version, rest) = rest.split_at(4);
        let version = u32::from_le_bytes(version.try_into().expect("4 bytes"));
        if version != FORMAT_VERSION {
            return Err(ReplayError::UnsupportedVersion {
                expected: FORMAT_VERSION,
                found: version,
            });
        }
        let mut fields = rest
            .chunks_exact(8)
            .map(|c| u64::from_le_bytes(c.try_into().expect("8 bytes")));
        let [obs_dim, action_dim, extra_dim, capacity, len, head] =
            std::array::from_fn(|_| fields.next().expect("header holds six u64 fields"));
        for (field, want, found) in [
            ("obs_dim", expected.obs_dim, obs_dim),
            ("action_dim", expected.action_dim, action_dim),
            ("extra_dim", expected.extra_dim, extra_dim),
            ("capacity", expected.capacity, capacity),
        ] {
            if want as u64 != found {
                return Err(ReplayError::Mismatch {
                    field,
                    expected: want as u64,
                    found,
                });
            }
        }
        if len > capacity {
            return Err(ReplayError::Corrupt("len exceeds capacity"));
        }
        // The ring only wraps once full, so the write position is `len` until then.
        if head >= capacity || (len < capacity && head != len) {
            return Err(ReplayError::Corrupt("write position inconsistent with len"));
        }
        let (len, head) = (len as usize, head as usize);
        let total = Self::payload_bytes(expected, len)
            .and_then(|p| p.checked_add(HEADER_BYTES))
            .ok_or(ReplayError::Corrupt("size overflows"))?;
        if bytes.len() < total {
            return Err(ReplayError::Truncated {
                expected: total,
                found: bytes.len(),
            });
        }
        if bytes.len() > total {
            return Err(ReplayError::TrailingBytes(bytes.len() - total));
        }
        let mut buffer = Self::new(*expected);
        buffer.len = len;
        buffer.head = head;
        let mut values = bytes[HEADER_BYTES..]
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes(c.try_into().expect("4 bytes")));
        for column in buffer.columns_mut() {
            for (dst, src) in column.data[..len * column.dim].iter_mut().zip(&mut values) {
                *dst = src;
            }
        }
        Ok(buffer)
    }
}

impl Persisted for ReplayBuffer {
    /// [`ReplayBuffer::to_bytes`].
    fn state_bytes(&self) -> Result<Vec<u8>, AgentError> {
        Ok(self.to_bytes())
    }

    /// [`ReplayBuffer::from_bytes`] of this buffer's own spec.
    fn load_state_bytes(&mut self, bytes: &[u8]) -> Result<(), AgentError> {
        *self = Self::from_bytes(bytes, &self.spec)
            .map_err(|e| AgentError::CorruptState(e.to_string()))?;
        Ok(())
    }
}

/// First bytes of a saved buffer.
const MAGIC: [u8; 8] = *b"CSRRPLY\0";
/// Version of the byte format written by [`ReplayBuffer::to_bytes`].
const FORMAT_VERSION: u32 = 1;
/// Magic, version, then six u64 fields.
const HEADER_BYTES: usize = 8 + 4 + 6 * 8;

/// A sampled minibatch in row-major flat arrays, reused across [`ReplayBuffer::sample_into`]
/// calls.
///
/// Row `i` of each field belongs to the transition stored at slot `indices[i]`. Fields are
/// public so the learner can relabel `reward` in place.
#[derive(Debug, Clone, PartialEq)]
pub struct Batch {
    /// `(obs_dim, action_dim, extra_dim)` of the buffers this batch is filled from.
    widths: (usize, usize, usize),
    /// Storage slots the rows came from.
    pub indices: Vec<usize>,
    /// `[batch, obs_dim]` observations at t.
    pub obs: Vec<f32>,
    /// `[batch, action_dim]` actions.
    pub action: Vec<f32>,
    /// `[batch]` rewards.
    pub reward: Vec<f32>,
    /// `[batch, obs_dim]` observations at t + 1.
    pub next_obs: Vec<f32>,
    /// `[batch]` terminal mask, 1.0 where t + 1 is terminal.
    pub done: Vec<f32>,
    /// `[batch, extra_dim]` extra data.
    pub extra: Vec<f32>,
}

impl Batch {
    /// An empty batch for buffers of this shape.
    pub fn new(spec: &ReplaySpec) -> Self {
        Self {
            widths: spec.widths(),
            indices: Vec::new(),
            obs: Vec::new(),
            action: Vec::new(),
            reward: Vec::new(),
            next_obs: Vec::new(),
            done: Vec::new(),
            extra: Vec::new(),
        }
    }

    /// The slots, and the row arrays in [`ReplayBuffer`] column order.
    fn split_mut(&mut self) -> (&[usize], [&mut Vec<f32>; 6]) {
        let Self {
            indices,
            obs,
            action,
            reward,
            next_obs,
            done,
            extra,
            ..
        } = self;
        (indices, [obs, action, reward, next_obs, done, extra])
    }

    /// Number of rows.
    pub fn len(&self) -> usize {
        self.indices.len()
    }

    /// Whether the batch has no row.
    pub fn is_empty(&self) -> bool {
        self.indices.is_empty()
    }
}

/// Writes the row-wise concatenation `[left_i | right_i]` of two row-major arrays into `out`
/// (cleared first), e.g. the TD3 input `(s_t, sg_t)`.
///
/// # Panics
/// If the two arrays do not have the same number of rows.
pub fn concat_rows(
    left: &[f32],
    left_dim: usize,
    right: &[f32],
    right_dim: usize,
    out: &mut Vec<f32>,
) {
    let rows = left
        .len()
        .checked_div(left_dim)
        .or(right.len().checked_div(right_dim))
        .unwrap_or(0);
    assert_eq!(left.len(), rows * left_dim, "left rows");
    assert_eq!(right.len(), rows * right_dim, "right rows");
    out.clear();
    out.reserve(rows * (left_dim + right_dim));
    for row in 0..rows {
        out.extend_from_slice(&left[row * left_dim..(row + 1) * left_dim]);
        out.extend_from_slice(&right[row * right_dim..(row + 1) * right_dim]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{SeedableRng, rngs::StdRng};

    const SPEC: ReplaySpec = ReplaySpec {
        obs_dim: 3,
        action_dim: 2,
        extra_dim: 1,
        capacity: 5,
    };

    /// Pushes transition `k` whose every value encodes `k`, so rows can be checked by content.
    fn push_numbered(buffer: &mut ReplayBuffer, k: usize) {
        let v = k as f32;
        buffer.push(&Transition {
            obs: &[v, v + 0.1, v + 0.2],
            action: &[-v, -v - 0.5],
            reward: 10.0 * v,
            next_obs: &[v + 1.0, v + 1.1, v + 1.2],
            done: k.is_multiple_of(2),
            extra: &[100.0 + v],
        });
    }

    fn filled(n: usize) -> ReplayBuffer {
        let mut buffer = ReplayBuffer::new(SPEC);
        (0..n).for_each(|k| push_numbered(&mut buffer, k));
        buffer
    }

    /// The state of [`push_numbered`]'s transition `k`.
    fn obs(k: usize) -> [f32; 3] {
        let v = k as f32;
        [v, v + 0.1, v + 0.2]
    }

    #[test]
    fn states_before_walk_back_through_one_episode() {
        let before = |buffer: &ReplayBuffer, slot: usize, back: usize| {
            let mut out = Vec::new();
            buffer.states_before(slot, back, &mut out);
            out
        };
        // Not full: transitions 0, 1, 2 in slots 0, 1, 2, each next state the next one's state.
        let buffer = filled(3);
        assert_eq!(before(&buffer, 2, 2), [obs(0), obs(1)].concat());
        assert_eq!(
            before(&buffer, 0, 2),
            [obs(0), obs(0)].concat(),
            "the start repeats"
        );
        assert_eq!(before(&buffer, 1, 3), [obs(0), obs(0), obs(0)].concat());
        assert!(before(&buffer, 1, 0).is_empty());
        // Full, wrapped: slots hold 5, 6, 2, 3, 4; the oldest (2) stands in before itself.
        let buffer = filled(7);
        assert_eq!(before(&buffer, 1, 3), [obs(3), obs(4), obs(5)].concat());
        assert_eq!(before(&buffer, 3, 2), [obs(2), obs(2)].concat());
        // A new episode: its first state is no previous transition's next state.
        let mut buffer = filled(2);
        buffer.push(&Transition {
            obs: &[50.0, 50.0, 50.0],
            action: &[0.0, 0.0],
            reward: 0.0,
            next_obs: &[51.0, 51.0, 51.0],
            done: false,
            extra: &[0.0],
        });
        assert_eq!(before(&buffer, 2, 2), [[50.0; 3], [50.0; 3]].concat());
    }

    #[test]
    fn wraparound_keeps_the_newest_capacity_items() {
        let buffer = filled(12);
        assert_eq!(buffer.len(), 5);
        assert_eq!(buffer.capacity(), 5);
        let kept: Vec<f32> = (0..5).map(|i| buffer.get(i).unwrap().reward).collect();
        assert_eq!(kept, [70.0, 80.0, 90.0, 100.0, 110.0]);
        assert!(buffer.get(5).is_none());
    }

    #[test]
    fn empty_buffer_refuses_to_sample() {
        let buffer = ReplayBuffer::new(SPEC);
        assert!(buffer.is_empty());
        let mut batch = Batch::new(&SPEC);
        let mut rng = StdRng::seed_from_u64(0);
        assert_eq!(
            buffer.sample_into(4, &mut rng, &mut batch),
            Err(ReplayError::Empty)
        );
    }

    #[test]
    fn sampling_is_seeded_deterministic() {
        let buffer = filled(4);
        let sample = |seed| {
            let mut batch = Batch::new(&SPEC);
            buffer
                .sample_into(64, &mut StdRng::seed_from_u64(seed), &mut batch)
                .unwrap();
            batch
        };
        assert_eq!(sample(3), sample(3));
        assert_ne!(sample(3).indices, sample(4).indices);
        // Uniform with replacement over the 4 occupied slots: all of them show up, none beyond.
        let indices = sample(3).indices;
        assert!(indices.iter().all(|&i| i < 4));
        assert!((0..4).all(|slot| indices.contains(&slot)));
    }

    #[test]
    fn gathered_rows_equal_what_was_pushed() {
        let buffer = filled(8);
        let mut batch = Batch::new(&SPEC);
        let mut rng = StdRng::seed_from_u64(1);
        buffer.sample_into(16, &mut rng, &mut batch).unwrap();
        assert_eq!(batch.len(), 16);
        for (row, &slot) in batch.indices.iter().enumerate() {
            // Slot s holds transition k = s + 5 when s < 3 (overwritten), else k = s.
            let k = if slot < 3 { slot + 5 } else { slot };
            let v = k as f32;
            assert_eq!(&batch.obs[3 * row..3 * row + 3], &[v, v + 0.1, v + 0.2]);
            assert_eq!(&batch.action[2 * row..2 * row + 2], &[-v, -v - 0.5]);
            assert_eq!(batch.reward[row], 10.0 * v);
            assert_eq!(
                &batch.next_obs[3 * row..3 * row + 3],
                &[v + 1.0, v + 1.1, v + 1.2]
            );
            assert_eq!(batch.done[row], if k.is_multiple_of(2) { 1.0 } else { 0.0 });
            assert_eq!(batch.extra[row], 100.0 + v);
        }
        // Reuse: a smaller second sample leaves no stale rows behind.
        buffer.sample_into(2, &mut rng, &mut batch).unwrap();
        assert_eq!((batch.obs.len(), batch.extra.len()), (6, 2));
        // Explicit slots: slot 0 holds transition 5, slot 4 transition 4.
        buffer.gather_into(&[0, 4, 0], &mut batch);
        assert_eq!(batch.indices, [0, 4, 0]);
        assert_eq!(batch.reward, [50.0, 40.0, 50.0]);
    }

    #[test]
    fn bytes_round_trip_exactly() {
        for n in [0, 3, 5, 12] {
            let buffer = filled(n);
            let restored = ReplayBuffer::from_bytes(&buffer.to_bytes(), &SPEC).unwrap();
            assert_eq!(restored, buffer, "{n} pushes");
        }
        // The restored buffer keeps its write position: both overwrite the same slot next.
        let (mut a, mut b) = (
            filled(7),
            ReplayBuffer::from_bytes(&filled(7).to_bytes(), &SPEC).unwrap(),
        );
        push_numbered(&mut a, 99);
        push_numbered(&mut b, 99);
        assert_eq!(a, b);
    }

    #[test]
    fn bad_bytes_are_refused() {
        let bytes = filled(3).to_bytes();
        let err = |b: &[u8], spec: &ReplaySpec| ReplayBuffer::from_bytes(b, spec).unwrap_err();

        let mut bad_magic = bytes.clone();
        bad_magic[0] = b'X';
        assert_eq!(err(&bad_magic, &SPEC), ReplayError::BadMagic);

        let mut bad_version = bytes.clone();
        bad_version[8] = 9;
        assert!(matches!(
            err(&bad_version, &SPEC),
            ReplayError::UnsupportedVersion { found: 9, .. }
        ));

        let other = ReplaySpec { obs_dim: 4, ..SPEC };
        assert_eq!(
            err(&bytes, &other),
            ReplayError::Mismatch {
                field: "obs_dim",
                expected: 4,
                found: 3
            }
        );
        let other = ReplaySpec {
            capacity: 6,
            ..SPEC
        };
        assert!(matches!(
            err(&bytes, &other),
            ReplayError::Mismatch {
                field: "capacity",
                ..
            }
        ));

        assert!(matches!(
            err(&bytes[..bytes.len() - 1], &SPEC),
            ReplayError::Truncated { .. }
        ));
        assert!(matches!(
            err(&bytes[..10], &SPEC),
            ReplayError::Truncated { .. }
        ));
        let mut longer = bytes.clone();
        longer.push(0);
        assert_eq!(err(&longer, &SPEC), ReplayError::TrailingBytes(1));

        let mut bad_len = bytes.clone();
        bad_len[44..52].copy_from_slice(&9u64.to_le_bytes());
        assert!(matches!(err(&bad_len, &SPEC), ReplayError::Corrupt(_)));
    }

    #[test]
    fn concat_rows_interleaves_rows() {
        let mut out = vec![7.0];
        concat_rows(&[1.0, 2.0, 3.0, 4.0], 2, &[9.0, 8.0], 1, &mut out);
        assert_eq!(out, [1.0, 2.0, 9.0, 3.0, 4.0, 8.0]);
    }
}
