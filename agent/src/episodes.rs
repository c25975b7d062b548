//! The representation's data: whole episodes, and the samplers of sections IV-A and IV-B.
//!
//! L_nce needs to know which episode a state came from and when, and L_stb needs the first
//! states of every episode, so the representation does not sample from the flat transition
//! replay buffers of TD3 but from this store of whole episodes.
//!
//! # Sampling (decisions the paper leaves open)
//! - Transitions `(s_t, a_t, s_{t+1})`: uniform over all transitions of the store (not over
//!   episodes first, which would favour short episodes).
//! - Contrastive anchors: uniform over the states `s_{i,j}` that begin a transition.
//!   Positives: `num_positives` draws, with replacement, uniform over the other states of the
//!   same episode with `|j - k| < H`. Negatives: `num_negatives` draws, with replacement,
//!   uniform over all states of the store, redrawing any state adjacent to the anchor (same
//!   episode and `|j - k| < H`). Negatives are thus uniform over all non-adjacent states:
//!   mostly other episodes, plus the far states of the anchor's own episode in proportion to
//!   their number, as the paper's "drawn from the entire interaction dataset" says. With a
//!   shared pool (`representation.nce_negative_pool` > 0) the batch first draws that many
//!   states uniformly from the store, and each anchor draws its negatives from the pool,
//!   with replacement, redrawing pool states adjacent to it: each negative is still a
//!   uniform non-adjacent state, but the anchors of one batch share them (and one anchor's
//!   repeat more often), so `phi_c` encodes the pool once instead of `batch * num_negatives`
//!   states (see [`EpisodeStore::sample_contrastive`]).
//! - The start set `S_start`: `s_{i,j}` for every episode `i` and `j < H`.
//! - The priority set `S_prio` is built by [`crate::representation::Representation::begin_round`]
//!   from [`EpisodeStore::sample_contrastive`] candidates; see there.

use std::collections::VecDeque;

use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::state::Persisted;
use crate::subgoal_space::SubgoalEncoder;
use crate::{AgentError, state};

/// Rows per encoder pass when embedding many states.
const EMBED_CHUNK: usize = 8192;

/// Pool draws an anchor tries for a non-adjacent negative before drawing from the whole store.
const POOL_TRIES: usize = 32;

/// One finished episode: `T + 1` observations `s_0..s_T` and the `T` actions between them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Episode {
    /// Observations, row-major `[T + 1, obs_dim]`.
    pub observations: Vec<f32>,
    /// Actions, row-major `[T, action_dim]`; action `t` leads from `s_t` to `s_{t+1}`.
    pub actions: Vec<f32>,
}

/// A state of the store: episode id (monotonic over the store's life) and time step.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct StateRef {
    /// Id of the episode, counted from the first episode ever pushed.
    pub episode: u64,
    /// Time step `j` of the state inside its episode.
    pub step: usize,
}

/// A minibatch of transitions, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct TransitionBatch {
    /// `s_t`, `[batch, obs_dim]`.
    pub observations: Vec<f32>,
    /// `a_t`, `[batch, action_dim]`.
    pub actions: Vec<f32>,
    /// `s_{t+1}`, `[batch, obs_dim]`.
    pub next_observations: Vec<f32>,
}

/// States `s_t`, `s_{t+1}` and `s_{t+H}` of one episode per row, for LESSON's slowness
/// objective ([`crate::loss::slowness_loss`]), row-major `[n, obs_dim]` each.
#[derive(Debug, Clone, PartialEq)]
pub struct SlownessBatch {
    /// Which state each `s_t` is.
    pub starts: Vec<StateRef>,
    /// `s_t`.
    pub states: Vec<f32>,
    /// `s_{t+1}`.
    pub next_states: Vec<f32>,
    /// `s_{t+H}`, or the episode's last state where it ends sooner.
    pub far_states: Vec<f32>,
}

/// Anchors with their positive and negative sets for eq. (7), row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct ContrastiveBatch {
    /// Which state each anchor is.
    pub anchor_refs: Vec<StateRef>,
    /// Anchors `s`, `[batch, obs_dim]`.
    pub anchors: Vec<f32>,
    /// Positives `S_p`, `[batch * num_positives, obs_dim]`, anchor-major.
    pub positives: Vec<f32>,
    /// The negative states drawn, `[rows, obs_dim]`: one per anchor and draw
    /// (`batch * num_negatives` rows), or the batch's shared pool (then any drawn from the
    /// whole store where the pool had none for an anchor).
    pub negatives: Vec<f32>,
    /// `S_n` of each anchor as rows of `negatives`, `[batch * num_negatives]`, anchor-major.
    pub negative_rows: Vec<u32>,
    /// Positives per anchor.
    pub num_positives: usize,
    /// Negatives per anchor.
    pub num_negatives: usize,
}

/// What [`EpisodeStore::state_bytes`] saves: `E` is a borrowed or an owned list of episodes.
#[derive(Serialize, Deserialize)]
struct StoreState<E> {
    obs_dim: usize,
    action_dim: usize,
    first_id: u64,
    episodes: E,
}

/// A bounded store of whole episodes, oldest evicted first.
#[derive(Debug, Clone)]
pub struct EpisodeStore {
    obs_dim: usize,
    action_dim: usize,
    capacity: usize,
    episodes: VecDeque<Episode>,
    /// Id of `episodes[0]`.
    first_id: u64,
    /// `transition_ends[i]`: transitions in episodes `0..=i` (prefix sums, for uniform draws).
    transition_ends: Vec<usize>,
    /// `state_ends[i]`: states in episodes `0..=i`.
    state_ends: Vec<usize>,
}

impl EpisodeStore {
    /// An empty store of at most `capacity` episodes (`learner.episode_store_episodes`).
    pub fn new(obs_dim: usize, action_dim: usize, capacity: usize) -> Self {
        assert!(capacity > 0, "an episode store holds at least one episode");
        Self {
            obs_dim,
            action_dim,
            capacity,
            episodes: VecDeque::with_capacity(capacity),
            first_id: 0,
            transition_ends: Vec::with_capacity(capacity),
            state_ends: Vec::with_capacity(capacity),
        }
    }

    /// Width of an observation row.
    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }

    /// Width of an action row.
    pub fn action_dim(&self) -> usize {
        self.action_dim
    }

    /// Episodes held.
    pub fn len(&self) -> usize {
        self.episodes.len()
    }

    /// Whether the store holds no episode.
    pub fn is_empty(&self) -> bool {
        self.episodes.is_empty()
    }

    /// Transitions held.
    pub fn num_transitions(&self) -> usize {
        self.transition_ends.last().copied().unwrap_or(0)
    }

    /// The episodes held, oldest first.
    pub fn episodes(&self) -> impl Iterator<Item = &Episode> {
        self.episodes.iter()
    }

    /// Adds an episode, evicting the oldest one when full. Episodes without a transition are
    /// ignored (nothing can be sampled from them).
    ///
    /// # Panics
    /// If the rows do not fit `obs_dim` and `action_dim`, or `observations` is not one row
    /// longer than `actions`.
    pub fn push(&mut self, episode: Episode) {
        assert_eq!(
            episode.actions.len() % self.action_dim,
            0,
            "ragged action rows"
        );
        let steps = episode.actions.len() / self.action_dim;
        assert_eq!(
            episode.observations.len(),
            (steps + 1) * self.obs_dim,
            "an episode of T actions needs T + 1 observation rows of obs_dim"
        );
        if steps == 0 {
            return;
        }
        if self.episodes.len() == self.capacity {
            self.episodes.pop_front();
            self.first_id += 1;
        }
        self.episodes.push_back(episode);
        self.transition_ends.clear();
        self.state_ends.clear();
        let (mut transitions, mut states) = (0, 0);
        for e in &self.episodes {
            let steps = e.actions.len() / self.action_dim;
            transitions += steps;
            states += steps + 1;
            self.transition_ends.push(transitions);
            self.state_ends.push(states);
        }
    }

    /// A store of `capacity` episodes holding what [`EpisodeStore::state_bytes`] wrote, with
    /// the same episode ids; refused unless the rows are `obs_dim` and `action_dim` wide and
    /// every episode is whole.
    pub fn from_state_bytes(
        bytes: &[u8],
        obs_dim: usize,
        action_dim: usize,
        capacity: usize,
    ) -> Result<Self, AgentError> {
        let saved: StoreState<VecDeque<Episode>> = state::decode(bytes, "episode store")?;
        let corrupt = |why: String| Err(AgentError::CorruptState(format!("episode store: {why}")));
        if (saved.obs_dim, saved.action_dim) != (obs_dim, action_dim) {
            return corrupt(format!(
                "rows of {} observation and {} action numbers, expected {obs_dim} and {action_dim}",
                saved.obs_dim, saved.action_dim
            ));
        }
        if saved.episodes.len() > capacity {
            return corrupt(format!(
                "{} episodes, more than its capacity {capacity}",
                saved.episodes.len()
            ));
        }
        let mut store = Self::new(obs_dim, action_dim, capacity);
        for (i, episode) in saved.episodes.into_iter().enumerate() {
            let steps = episode.actions.len() / action_dim;
            let whole = episode.actions.len() % action_dim == 0
                && steps > 0
                && episode.observations.len() == (steps + 1) * obs_dim;
            if !whole {
                return corrupt(format!("episode {i} is not whole"));
            }
            store.push(episode);
        }
        store.first_id = saved.first_id;
        Ok(store)
    }

    /// The observation row of a state still held, `None` once evicted.
    pub fn state(&self, state: StateRef) -> Option<&[f32]> {
        let episode = self.episode(state.episode)?;
        episode
            .observations
            .get(state.step * self.obs_dim..(state.step + 1) * self.obs_dim)
    }

    /// The observation rows of the given states, row-major, skipping evicted ones.
    pub fn rows(&self, states: &[StateRef]) -> Vec<f32> {
        let mut rows = Vec::with_capacity(states.len() * self.obs_dim);
        for &s in states {
            if let Some(row) = self.state(s) {
                rows.extend_from_slice(row);
            }
        }
        rows
    }

    /// The start set `S_start` of eq. (9): the first `window` states (`H`) of every episode.
    pub fn start_states(&self, window: usize) -> Vec<StateRef> {
        self.iter_ids()
            .flat_map(|(id, e)| {
                (0..window.min(self.steps(e) + 1)).map(move |step| StateRef { episode: id, step })
            })
            .collect()
    }

    /// Every visited state `s_1..s_T` of every episode, row-major `[n, obs_dim]`: the states
    /// the visit counter records online (Algorithm 1, line 12), to re-embed them.
    pub fn visited_rows(&self) -> Vec<f32> {
        self.episodes
            .iter()
            .flat_map(|e| e.observations[self.obs_dim..].iter().copied())
            .collect()
    }

    /// The subgoal coordinates under `encoder` of every visited state `s_1..s_T` of every
    /// episode, in [`EpisodeStore::visited_rows`]'s order, for the
    /// [`crate::counts::VisitCounts::refresh`] re-embedding. A map that reads the states
    /// before each one (HLPS) gets each episode from its start.
    pub fn embed_visited(&self, encoder: &SubgoalEncoder) -> Vec<f32> {
        let held = "store rows have obs_dim";
        if encoder.window() == 1 {
            return self
                .visited_rows()
                .chunks(EMBED_CHUNK * self.obs_dim)
                .flat_map(|rows| encoder.encode(rows).expect(held))
                .collect();
        }
        self.episodes
            .iter()
            .flat_map(|e| {
                let z = encoder.encode_trajectory(&e.observations).expect(held);
                let dim = z.len() / (e.observations.len() / self.obs_dim);
                z[dim..].to_vec()
            })
            .collect()
    }

    /// `n` transitions drawn uniformly, with replacement.
    ///
    /// # Panics
    /// If the store is empty.
    pub fn sample_transitions(&self, n: usize, rng: &mut impl Rng) -> TransitionBatch {
        let mut batch = TransitionBatch {
            observations: Vec::with_capacity(n * self.obs_dim),
            actions: Vec::with_capacity(n * self.action_dim),
            next_observations: Vec::with_capacity(n * self.obs_dim),
        };
        for _ in 0..n {
            let s = self.sample_transition_start(rng);
            let e = &self.episodes[(s.episode - self.first_id) as usize];
            let (o, a) = (self.obs_dim, self.action_dim);
            let t = s.step;
            batch
                .observations
                .extend_from_slice(&e.observations[t * o..(t + 1) * o]);
            batch
                .actions
                .extend_from_slice(&e.actions[t * a..(t + 1) * a]);
            batch
                .next_observations
                .extend_from_slice(&e.observations[(t + 1) * o..(t + 2) * o]);
        }
        batch
    }

    /// `n` anchors with `num_positives` positives and `num_negatives` negatives each, drawn as
    /// the module docs describe, with adjacency window `window` (`H`). `negative_pool` 0 draws
    /// every negative from the whole store; more draws that many states once and each anchor's
    /// negatives from them, with replacement (an anchor that finds no non-adjacent pool state
    /// in 32 tries draws that negative from the whole store; later anchors do not share it).
    ///
    /// Returns `None` when the store holds fewer than two episodes (negatives might not exist).
    ///
    /// # Panics
    /// If `window < 2`: no state other than the anchor itself would be adjacent.
    pub fn sample_contrastive(
        &self,
        n: usize,
        num_positives: usize,
        num_negatives: usize,
        negative_pool: usize,
        window: usize,
        rng: &mut impl Rng,
    ) -> Option<ContrastiveBatch> {
        assert!(window >= 2, "L_nce needs an adjacency window H >= 2");
        if self.episodes.len() < 2 {
            return None;
        }
        let o = self.obs_dim;
        let mut batch = ContrastiveBatch {
            anchor_refs: Vec::with_capacity(n),
            anchors: Vec::with_capacity(n * o),
            positives: Vec::with_capacity(n * num_positives * o),
            negatives: Vec::new(),
            negative_rows: Vec::with_capacity(n * num_negatives),
            num_positives,
            num_negatives,
        };
        let total_states = self.state_ends.last().copied().unwrap_or(0);
        let draw_state = |rng: &mut _| self.state_at(Rng::random_range(rng, 0..total_states));
        // the negative states drawn: the pool, then those drawn from the whole store
        let mut drawn: Vec<StateRef> = (0..negative_pool).map(|_| draw_state(rng)).collect();
        for _ in 0..n {
            let anchor = self.sample_transition_start(rng);
            let episode = &self.episodes[(anchor.episode - self.first_id) as usize];
            let last = self.steps(episode);
            let j = anchor.step;
            batch.anchor_refs.push(anchor);
            batch
                .anchors
                .extend_from_slice(&episode.observations[j * o..(j + 1) * o]);
            // positives: k != j, |j - k| < H, same episode (j < last, so j + 1 qualifies)
            let lo = j.saturating_sub(window - 1);
            let hi = (j + window - 1).min(last);
            for _ in 0..num_positives {
                let mut k = rng.random_range(lo..hi);
                if k >= j {
                    k += 1;
                }
                batch
                    .positives
                    .extend_from_slice(&episode.observations[k * o..(k + 1) * o]);
            }
            // negatives: uniform over the pool or over all states, rejecting those adjacent to
            // the anchor
            let nonadjacent =
                |s: &StateRef| s.episode != anchor.episode || s.step.abs_diff(j) >= window;
            for _ in 0..num_negatives {
                let from_pool = (negative_pool > 0)
                    .then(|| {
                        (0..POOL_TRIES)
                            .map(|_| rng.random_range(0..negative_pool))
                            .find(|&row| nonadjacent(&drawn[row]))
                    })
                    .flatten();
                let row = from_pool.unwrap_or_else(|| {
                    let negative = loop {
                        let s = draw_state(rng);
                        if nonadjacent(&s) {
                            break s;
                        }
                    };
                    drawn.push(negative);
                    drawn.len() - 1
                });
                batch
                    .negative_rows
                    .push(u32::try_from(row).expect("fewer than 2^32 negatives"));
            }
        }
        batch.negatives = drawn
            .iter()
            .flat_map(|&s| self.state(s).expect("a sampled state is held by the store"))
            .copied()
            .collect();
        Some(batch)
    }

    /// `n` triples `(s_t, s_{t+1}, s_{t+offset})` ([`SlownessBatch`]), `t` uniform over every
    /// stored transition as [`sample_transitions`](Self::sample_transitions) draws it. A start
    /// within `offset` steps of its episode's end is drawn again, up to 16 times (then its
    /// far state is the episode's last), so short episodes cannot stall the sampler. `None`
    /// when the store is empty.
    pub fn sample_slowness(
        &self,
        n: usize,
        offset: usize,
        rng: &mut impl Rng,
    ) -> Option<SlownessBatch> {
        if self.episodes.is_empty() {
            return None;
        }
        let o = self.obs_dim;
        let mut batch = SlownessBatch {
            starts: Vec::with_capacity(n),
            states: Vec::with_capacity(n * o),
            next_states: Vec::with_capacity(n * o),
            far_states: Vec::with_capacity(n * o),
        };
        let held = "a sampled state is held by the store";
        let last = |s: StateRef| self.steps(self.episode(s.episode).expect(held));
        let row = |s: StateRef| self.state(s).expect(held);
        for _ in 0..n {
            let mut start = self.sample_transition_start(rng);
            for _ in 0..16 {
                if start.step + offset <= last(start) {
                    break;
                }
                start = self.sample_transition_start(rng);
            }
            let at = |step| StateRef { step, ..start };
            batch.starts.push(start);
            batch.states.extend_from_slice(row(start));
            batch.next_states.extend_from_slice(row(at(start.step + 1)));
            let far = (start.step + offset).min(last(start));
            batch.far_states.extend_from_slice(row(at(far)));
        }
        Some(batch)
    }

    fn steps(&self, episode: &Episode) -> usize {
        episode.actions.len() / self.action_dim
    }

    fn episode(&self, id: u64) -> Option<&Episode> {
        let index = id.checked_sub(self.first_id)?;
        self.episodes.get(usize::try_from(index).ok()?)
    }

    fn iter_ids(&self) -> impl Iterator<Item = (u64, &Episode)> {
        self.episodes
            .iter()
            .enumerate()
            .map(|(i, e)| (self.first_id + i as u64, e))
    }

    /// A state `s_t` with `t < T`, uniform over all transitions.
    fn sample_transition_start(&self, rng: &mut impl Rng) -> StateRef {
        let total = self.num_transitions();
        assert!(total > 0, "cannot sample from an empty episode store");
        let index = rng.random_range(0..total);
        let episode = self.transition_ends.partition_point(|&end| end <= index);
        let start = if episode == 0 {
            0
        } else {
            self.transition_ends[episode - 1]
        };
        StateRef {
            episode: self.first_id + episode as u64,
            step: index - start,
        }
    }

    /// The `index`-th state of the store, counting all `T + 1` states of each episode.
    fn state_at(&self, index: usize) -> StateRef {
        let episode = self.state_ends.partition_point(|&end| end <= index);
        let start = if episode == 0 {
            0
        } else {
            self.state_ends[episode - 1]
        };
        StateRef {
            episode: self.first_id + episode as u64,
            step: index - start,
        }
    }
}

impl Persisted for EpisodeStore {
    /// The store as bytes, for a checkpoint ([`EpisodeStore::from_state_bytes`] reads them).
    fn state_bytes(&self) -> Result<Vec<u8>, AgentError> {
        state::encode(&StoreState {
            obs_dim: self.obs_dim,
            action_dim: self.action_dim,
            first_id: self.first_id,
            episodes: &self.episodes,
        })
    }

    /// Puts back what [`Persisted::state_bytes`] wrote, refused unless it fits this one's
    /// shapes (as [`EpisodeStore::from_state_bytes`]).
    fn load_state_bytes(&mut self, bytes: &[u8]) -> Result<(), AgentError> {
        *self = Self::from_state_bytes(bytes, self.obs_dim, self.action_dim, self.capacity)?;
        Ok(())
    }
}
