//! Reverb-style rate limiter between received environment steps and gradient updates.
//!
//! The learner aims at `updates_per_env_step` (r) gradient updates per environment step it
//! receives, counted from the end of a warm-up of W steps. Actors may run at most
//! `margin_steps` (M) environment steps ahead of what the updates done so far pay for; past
//! that they must wait for the learner (they are throttled). The limiter is a pure counter: the
//! caller records what happened and asks what to do, there is no clock or lock inside.
//!
//! With E env steps received and U updates done:
//!
//! ```text
//! updates owed       = floor(r * max(E - W, 0)) - U             (>= 0)
//! env steps allowed  = W + M + floor(U / r) - E                 (>= 0; unlimited when r = 0)
//! throttling         = env steps allowed == 0
//! ```
//!
//! A timeline with r = 1, W = 4, M = 3 (`e`: an env step arrives, `u`: an update is run,
//! `.`: nothing happens):
//!
//! ```text
//! event    e  e  e  e | e  e  e  .  u  e  u  u  u  .
//! E        1  2  3  4 | 5  6  7  7  7  8  8  8  8  8
//! U        0  0  0  0 | 0  0  0  0  1  1  2  3  4  4
//! owed     0  0  0  0 | 1  2  3  3  2  3  2  1  0  0
//! allowed  6  5  4  3 | 2  1  0  0  1  0  1  2  3  3
//!                     ^ warm-up ends (E = W)
//!                             ^ throttled (allowed = 0): actors wait until updates grant credit
//! ```
//!
//! Restoring a checkpoint is recording the saved counts into a fresh limiter.

use thiserror::Error;

/// Parameters of a [`RateLimiter`] (from `td3.low_updates_per_step`,
/// `learner.rate_margin_steps` and `td3.warmup_steps`; for the flat SAC `sac.updates_per_step`
/// and `sac.warmup_steps`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RateLimit {
    /// Target gradient updates per received env step (r); 0 disables the limiter.
    pub updates_per_env_step: f32,
    /// Env steps actors may run ahead of the updates before they are throttled (M).
    pub margin_steps: u64,
    /// Env steps received before any update is required or any actor throttled (W).
    pub warmup_steps: u64,
}

/// A [`RateLimit`] that cannot be used.
#[derive(Debug, Error, PartialEq)]
#[error("updates_per_env_step must be finite and >= 0, got {0}")]
pub struct InvalidRatio(pub f32);

/// Counts env steps and updates against a [`RateLimit`]; see the [module docs](self).
#[derive(Debug, Clone, PartialEq)]
pub struct RateLimiter {
    limit: RateLimit,
    env_steps: u64,
    updates: u64,
}

impl RateLimiter {
    /// A limiter with no step and no update recorded.
    pub fn new(limit: RateLimit) -> Result<Self, InvalidRatio> {
        let ratio = limit.updates_per_env_step;
        if !ratio.is_finite() || ratio < 0.0 {
            return Err(InvalidRatio(ratio));
        }
        Ok(Self {
            limit,
            env_steps: 0,
            updates: 0,
        })
    }

    /// Records `n` env steps received from the actors.
    pub fn record_env_steps(&mut self, n: u64) {
        self.env_steps = self.env_steps.saturating_add(n);
    }

    /// Records `n` gradient updates done by the learner.
    pub fn record_updates(&mut self, n: u64) {
        self.updates = self.updates.saturating_add(n);
    }

    /// Env steps received so far (E).
    pub fn env_steps(&self) -> u64 {
        self.env_steps
    }

    /// Updates done so far (U).
    pub fn updates(&self) -> u64 {
        self.updates
    }

    fn ratio(&self) -> f64 {
        f64::from(self.limit.updates_per_env_step)
    }

    /// Updates the learner should run now to be back at the ratio: `floor(r * (E - W)) - U`.
    pub fn updates_owed(&self) -> u64 {
        let counted = self.env_steps.saturating_sub(self.limit.warmup_steps);
        let required = (self.ratio() * counted as f64).floor() as u64;
        required.saturating_sub(self.updates)
    }

    /// Env steps actors may still produce before they must wait (the credit the learner
    /// grants): `W + M + floor(U / r) - E`, or `u64::MAX` when r is 0.
    pub fn env_steps_allowed(&self) -> u64 {
        if self.ratio() == 0.0 {
            return u64::MAX;
        }
        // The float-to-int cast saturates, so a tiny ratio cannot overflow.
        let paid = (self.updates as f64 / self.ratio()).floor() as u64;
        self.limit
            .warmup_steps
            .saturating_add(self.limit.margin_steps)
            .saturating_add(paid)
            .saturating_sub(self.env_steps)
    }

    /// Whether actors must wait for updates before producing more env steps.
    pub fn is_throttling(&self) -> bool {
        self.env_steps_allowed() == 0
    }

    /// The env steps each of `actors` actors may take beyond what it has delivered: an equal
    /// share of [`env_steps_allowed`](Self::env_steps_allowed), never more than the `steps_left`
    /// of the run, rounded up so that any credit at all lets every actor run (a share rounded
    /// down to 0 would stall them all while the learner waits for data).
    pub fn share(&self, actors: usize, steps_left: u64) -> u64 {
        let allowed = self.env_steps_allowed().min(steps_left);
        allowed.div_ceil(actors.max(1) as u64)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn limiter(ratio: f32, margin: u64, warmup: u64) -> RateLimiter {
        RateLimiter::new(RateLimit {
            updates_per_env_step: ratio,
            margin_steps: margin,
            warmup_steps: warmup,
        })
        .unwrap()
    }

    #[test]
    fn actors_run_at_most_margin_steps_ahead_at_ratio_one() {
        let margin = 50;
        let mut rl = limiter(1.0, margin, 0);
        assert_eq!(rl.env_steps_allowed(), margin);
        // Actors greedily take all credit; the learner runs 3 updates between their batches.
        for _ in 0..100 {
            let take = rl.env_steps_allowed();
            rl.record_env_steps(take);
            assert!(rl.env_steps() - rl.updates() <= margin);
            assert!(rl.is_throttling());
            rl.record_updates(3.min(rl.updates_owed()));
        }
        assert_eq!(rl.env_steps() - rl.updates(), margin - 3);
    }

    #[test]
    fn updates_grant_credit() {
        let mut rl = limiter(1.0, 10, 0);
        rl.record_env_steps(10);
        assert!(rl.is_throttling());
        assert_eq!(rl.updates_owed(), 10);
        rl.record_updates(4);
        assert_eq!(rl.env_steps_allowed(), 4);
        assert_eq!(rl.updates_owed(), 6);
        assert!(!rl.is_throttling());
        rl.record_updates(6);
        assert_eq!((rl.env_steps_allowed(), rl.updates_owed()), (10, 0));
    }

    #[test]
    fn ratio_half_halves_the_required_updates() {
        let mut rl = limiter(0.5, 100, 0);
        rl.record_env_steps(41);
        assert_eq!(rl.updates_owed(), 20);
        rl.record_updates(20);
        assert_eq!(rl.updates_owed(), 0);
        // 20 updates pay for 40 steps: 41 received, margin 100.
        assert_eq!(rl.env_steps_allowed(), 99);
    }

    #[test]
    fn warmup_neither_throttles_nor_requires_updates() {
        let mut rl = limiter(1.0, 5, 1_000);
        rl.record_env_steps(999);
        assert_eq!(rl.updates_owed(), 0);
        assert_eq!(rl.env_steps_allowed(), 6);
        rl.record_env_steps(1);
        assert_eq!(rl.updates_owed(), 0);
        rl.record_env_steps(5);
        assert_eq!(rl.updates_owed(), 5);
        assert!(rl.is_throttling());
    }

    #[test]
    fn module_doc_timeline_holds() {
        let mut rl = limiter(1.0, 3, 4);
        let mut row = Vec::new();
        for event in "eeeeeee.ueuuu.".chars() {
            match event {
                'e' => rl.record_env_steps(1),
                'u' => rl.record_updates(1),
                _ => {}
            }
            row.push((rl.updates_owed(), rl.env_steps_allowed()));
        }
        let owed: Vec<u64> = row.iter().map(|r| r.0).collect();
        let allowed: Vec<u64> = row.iter().map(|r| r.1).collect();
        assert_eq!(owed, [0, 0, 0, 0, 1, 2, 3, 3, 2, 3, 2, 1, 0, 0]);
        assert_eq!(allowed, [6, 5, 4, 3, 2, 1, 0, 0, 1, 0, 1, 2, 3, 3]);
    }

    #[test]
    fn shares_split_the_credit_round_up_and_respect_the_steps_left() {
        let mut rl = limiter(1.0, 10, 0);
        assert_eq!(rl.share(2, u64::MAX), 5);
        assert_eq!(rl.share(3, u64::MAX), 4);
        assert_eq!(rl.share(2, 4), 2, "the run has 4 steps left");
        assert_eq!(rl.share(2, 0), 0, "the run is over");
        rl.record_env_steps(9);
        assert_eq!(rl.env_steps_allowed(), 1);
        assert_eq!(
            rl.share(8, u64::MAX),
            1,
            "one step of credit still lets all 8 run"
        );
        rl.record_env_steps(1);
        assert_eq!(rl.share(8, u64::MAX), 0);
    }

    #[test]
    fn zero_ratio_never_throttles_and_bad_ratios_are_refused() {
        let mut rl = limiter(0.0, 0, 0);
        rl.record_env_steps(1 << 40);
        assert_eq!(rl.updates_owed(), 0);
        assert!(!rl.is_throttling());
        for bad in [-1.0, f32::NAN, f32::INFINITY] {
            let limit = RateLimit {
                updates_per_env_step: bad,
                margin_steps: 0,
                warmup_steps: 0,
            };
            assert!(RateLimiter::new(limit).is_err());
        }
    }
}
