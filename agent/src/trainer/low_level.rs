//! The low level's share of an update round: TD3 on batches relabelled under a snapshot of
//! `phi_c` ([`crate::hierarchy`]), with the next batches sampled ahead on another thread.
//!
//! Sampling a batch (gathering its rows, encoding both states, relabelling rewards and
//! subgoals) needs only the replay, the snapshot and the sampling RNG, none of which changes
//! during a round; so a sampler thread can run ahead of the TD3 updates through a bounded
//! queue, as Reverb's samplers and Sample Factory's batcher do, and the batches are the same
//! ones, in the same order, as when one thread samples and updates in turn.

use std::sync::mpsc;

use crate::AgentError;
use crate::device::flush_denormals;
use crate::state::TrainingRng;
use crate::subgoal_space::SubgoalEncoder;
use crate::td3::Td3;

use super::Mean;
use crate::hierarchy::LowLevelBatch;
use crate::replay::ReplayBuffer;

/// Batches the sampler may have ready before the updates take them.
const PREFETCH_BATCHES: usize = 2;

/// The low-level TD3 and what its batches are drawn and relabelled from.
pub(super) struct LowLevelLearner {
    pub(super) td3: Td3,
    pub(super) replay: ReplayBuffer,
    /// `phi_c` as of the last representation round: what rewards are relabelled with.
    pub(super) subgoals: SubgoalEncoder,
    /// Draws the batches (the TD3's own RNG draws its target-policy noise).
    pub(super) rng: TrainingRng,
    /// `hierarchy.low_level_sees_xy`.
    pub(super) sees_xy: bool,
}

impl LowLevelLearner {
    /// `updates` TD3 updates on batches of `batch_size`, sampled on a second thread when
    /// `prefetch`; the mean losses as `(key, value)` for the round report (none when nothing
    /// was trained).
    pub(super) fn train(
        &mut self,
        updates: u64,
        batch_size: usize,
        prefetch: bool,
    ) -> Result<Vec<(&'static str, f32)>, AgentError> {
        if updates == 0 || self.replay.is_empty() {
            return Ok(Vec::new());
        }
        let Self {
            td3,
            replay,
            subgoals,
            rng,
            sees_xy,
        } = self;
        let sees_xy = *sees_xy;
        let mut means = [Mean::default(), Mean::default(), Mean::default()];
        let mut update = |batch: &LowLevelBatch| -> Result<(), AgentError> {
            let losses = td3.update(&batch.td3())?;
            means[0].add(losses.critic_loss);
            losses.actor_loss.into_iter().for_each(|l| means[1].add(l));
            means[2].add(losses.q_mean);
            Ok(())
        };
        if prefetch {
            std::thread::scope(|scope| {
                let (ready, take) = mpsc::sync_channel::<LowLevelBatch>(PREFETCH_BATCHES);
                let (give_back, reuse) = mpsc::channel::<LowLevelBatch>();
                for _ in 0..=PREFETCH_BATCHES {
                    let _ = give_back.send(LowLevelBatch::new(replay.spec(), sees_xy));
                }
                let sampler = scope.spawn(move || -> Result<(), AgentError> {
                    flush_denormals(true);
                    for _ in 0..updates {
                        // Either channel closed: the updates stopped, on an error of theirs.
                        let Ok(mut batch) = reuse.recv() else {
                            break;
                        };
                        batch.sample(replay, subgoals, batch_size, rng)?;
                        if ready.send(batch).is_err() {
                            break;
                        }
                    }
                    Ok(())
                });
                let mut trained = Ok(());
                for _ in 0..updates {
                    // Closed early: the sampler failed, and its join below says why.
                    let Ok(batch) = take.recv() else { break };
                    trained = update(&batch);
                    if trained.is_err() {
                        break;
                    }
                    let _ = give_back.send(batch);
                }
                drop((take, give_back));
                let sampled = sampler
                    .join()
                    .unwrap_or_else(|panic| std::panic::resume_unwind(panic));
                sampled.and(trained)
            })?;
        } else {
            let mut batch = LowLevelBatch::new(replay.spec(), sees_xy);
            for _ in 0..updates {
                batch.sample(replay, subgoals, batch_size, rng)?;
                update(&batch)?;
            }
        }
        let mut losses = Vec::new();
        for (mean, key) in means
            .iter()
            .zip(["low_critic_loss", "low_actor_loss", "low_q_values"])
        {
            mean.push_to(key, &mut losses);
        }
        Ok(losses)
    }
}
