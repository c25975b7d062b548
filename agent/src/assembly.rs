//! Reassembles the [`EpisodeChunk`]s of each actor into whole [`Episode`]s.
//!
//! Actors publish long episodes in chunks; high-level transitions (H steps) and the
//! representation's episode store need whole episodes, so the learner keeps one partial episode
//! per actor and hands out an episode when its last chunk arrives. Zenoh delivers one
//! publisher's samples in order; a gap (a restarted actor, a chunk refused as invalid) drops the
//! partial episode, and the drop is counted, never silent.

use std::collections::HashMap;

use csr_protocol::EpisodeChunk;

/// One whole episode of one actor: the [`EpisodeChunk`] that spans it (`chunk_index` 0,
/// `first_step` 0, `last`), with the policy version and seed of its first chunk.
pub type Episode = EpisodeChunk;

/// What [`EpisodeAssembler::push`] made of a chunk.
#[derive(Debug, PartialEq)]
pub enum Assembled {
    /// The chunk was the episode's last: here is the whole episode.
    Episode(Box<Episode>),
    /// The chunk was stored; the episode goes on.
    Pending,
    /// The chunk did not continue the actor's partial episode; that partial episode (of
    /// `dropped_steps` steps) was dropped, and the chunk too unless it starts a new episode.
    Gap {
        /// Steps thrown away.
        dropped_steps: usize,
    },
}

/// Partial episodes, one per actor.
#[derive(Debug, Default)]
pub struct EpisodeAssembler {
    partial: HashMap<String, (u64, u32, Episode)>,
    obs_dim: usize,
}

impl EpisodeAssembler {
    /// An assembler for observations of `obs_dim` numbers.
    pub fn new(obs_dim: usize) -> Self {
        Self {
            partial: HashMap::new(),
            obs_dim,
        }
    }

    /// Adds a validated chunk (see `csr_protocol::WireMessage::validate`).
    pub fn push(&mut self, chunk: EpisodeChunk) -> Assembled {
        let (actor_id, last) = (chunk.actor_id.clone(), chunk.last);
        let mut dropped_steps = 0;
        let continues = match self.partial.get(&actor_id) {
            Some((episode_id, next, _)) => {
                *episode_id == chunk.episode_id && *next == chunk.chunk_index
            }
            None => false,
        };
        if !continues && let Some((_, _, episode)) = self.partial.remove(&actor_id) {
            dropped_steps = episode.steps();
        }
        if continues {
            let (_, next, episode) = self.partial.get_mut(&actor_id).expect("checked");
            *next += 1;
            // The chunk repeats the previous chunk's final state as its first.
            episode
                .observations
                .extend_from_slice(&chunk.observations[self.obs_dim..]);
            episode.actions.extend_from_slice(&chunk.actions);
            episode.rewards.extend_from_slice(&chunk.rewards);
            episode
                .intrinsic_rewards
                .extend_from_slice(&chunk.intrinsic_rewards);
            episode.subgoals.extend_from_slice(&chunk.subgoals);
            episode.high_level.extend(chunk.high_level);
            episode.success |= chunk.success;
            (episode.last, episode.terminated, episode.truncated) =
                (chunk.last, chunk.terminated, chunk.truncated);
        } else if chunk.chunk_index == 0 {
            self.partial
                .insert(actor_id.clone(), (chunk.episode_id, 1, chunk));
        } else {
            return Assembled::Gap {
                dropped_steps: dropped_steps + chunk.rewards.len(),
            };
        }
        if last {
            let (_, _, episode) = self.partial.remove(&actor_id).expect("just stored");
            return Assembled::Episode(Box::new(episode));
        }
        if dropped_steps > 0 {
            Assembled::Gap { dropped_steps }
        } else {
            Assembled::Pending
        }
    }

    /// Forgets the partial episode of an actor that left; returns the steps dropped.
    pub fn forget(&mut self, actor_id: &str) -> usize {
        self.partial
            .remove(actor_id)
            .map_or(0, |(_, _, episode)| episode.steps())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const OBS: usize = 2;

    fn chunk(
        episode_id: u64,
        index: u32,
        first_step: u32,
        steps: usize,
        last: bool,
    ) -> EpisodeChunk {
        let obs = (0..=steps)
            .flat_map(|i| {
                let t = (first_step as usize + i) as f32;
                [t, -t]
            })
            .collect();
        EpisodeChunk {
            actor_id: "a".into(),
            instance: 1,
            episode_id,
            chunk_index: index,
            last,
            policy_version: 3,
            seed: 0,
            first_step,
            goal: vec![1.0, 2.0],
            observations: obs,
            actions: vec![0.5; steps],
            rewards: vec![0.0; steps],
            intrinsic_rewards: vec![0.1; steps],
            subgoals: vec![0.0; steps * 2],
            high_level: vec![],
            success: last,
            terminated: last,
            truncated: false,
        }
    }

    #[test]
    fn chunks_join_into_one_episode_without_repeating_states() {
        let mut assembler = EpisodeAssembler::new(OBS);
        assert_eq!(assembler.push(chunk(0, 0, 0, 3, false)), Assembled::Pending);
        let Assembled::Episode(episode) = assembler.push(chunk(0, 1, 3, 2, true)) else {
            panic!("expected an episode");
        };
        assert_eq!(episode.steps(), 5);
        let xs: Vec<f32> = episode.observations.chunks(OBS).map(|s| s[0]).collect();
        assert_eq!(xs, [0.0, 1.0, 2.0, 3.0, 4.0, 5.0]);
        assert!(episode.success && episode.terminated);
    }

    #[test]
    fn a_missing_chunk_drops_the_partial_episode_and_says_how_much() {
        let mut assembler = EpisodeAssembler::new(OBS);
        assembler.push(chunk(0, 0, 0, 3, false));
        assert_eq!(
            assembler.push(chunk(0, 2, 6, 2, true)),
            Assembled::Gap { dropped_steps: 5 }
        );
        // A new episode after the gap assembles normally.
        assert!(matches!(
            assembler.push(chunk(1, 0, 0, 4, true)),
            Assembled::Episode(_)
        ));
    }

    #[test]
    fn a_new_episode_replaces_an_unfinished_one() {
        let mut assembler = EpisodeAssembler::new(OBS);
        assembler.push(chunk(0, 0, 0, 3, false));
        assert_eq!(
            assembler.push(chunk(1, 0, 0, 2, false)),
            Assembled::Gap { dropped_steps: 3 }
        );
        assert_eq!(assembler.forget("a"), 2);
    }
}
