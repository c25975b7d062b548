//! Distractor observation dimensions (paper section V-E): i.i.d. N(0, 2^2) noise, drawn from
//! their own seeded stream so that they never touch the physics or the reset noise.

use rand::SeedableRng;
use rand::rngs::StdRng;
use rand_distr::{Distribution, Normal};

/// Standard deviation of each distractor dimension.
pub const DISTRACTOR_STD: f64 = 2.0;

/// Mixed into the episode seed so the distractor stream differs from the reset-noise stream.
const STREAM: u64 = 0xD157_AC70_25EE_D5A1;

/// `k` noise dimensions appended to every observation.
#[derive(Debug, Clone)]
pub(crate) struct Distractors {
    k: usize,
    rng: StdRng,
    normal: Normal<f64>,
}

impl Distractors {
    pub(crate) fn new(k: usize) -> Self {
        Self {
            k,
            rng: StdRng::seed_from_u64(STREAM),
            normal: Normal::new(0.0, DISTRACTOR_STD).expect("a positive std"),
        }
    }

    /// Restarts the stream for the episode that `seed` starts.
    pub(crate) fn reseed(&mut self, seed: u64) {
        self.rng = StdRng::seed_from_u64(seed ^ STREAM);
    }

    /// Appends `k` fresh draws to `obs`.
    pub(crate) fn append_to(&mut self, obs: &mut Vec<f32>) {
        for _ in 0..self.k {
            obs.push(self.normal.sample(&mut self.rng) as f32);
        }
    }
}
