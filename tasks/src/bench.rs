//! `csr bench env`: environment steps per second against raw `mj_step` on the same model.

use std::time::Instant;

use mujoco_rs::prelude::*;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

use crate::{Task, TaskError, TaskName, TaskOptions};

/// What [`bench_env`] measured.
#[derive(Debug, Clone, PartialEq)]
pub struct EnvBench {
    /// The task.
    pub task: TaskName,
    /// Control steps timed in each loop (each round).
    pub steps: usize,
    /// Physics steps per control step.
    pub frame_skip: usize,
    /// `Task::step` calls per second, random actions, resetting at episode ends.
    pub env_steps_per_s: f64,
    /// Raw `mj_step` calls per second on the same compiled model in the same run, driven the
    /// same way (a random action written to ctrl, or to the point's velocity, every
    /// `frame_skip` calls; reset every episode length) but with no env layer around it.
    pub raw_mj_steps_per_s: f64,
}

impl EnvBench {
    /// Env steps/s over raw control-step equivalents (`raw_mj_steps_per_s / frame_skip`).
    pub fn ratio(&self) -> f64 {
        self.env_steps_per_s * self.frame_skip as f64 / self.raw_mj_steps_per_s
    }

    /// The env layer's overhead over raw physics: `1 - ratio`.
    pub fn overhead(&self) -> f64 {
        1.0 - self.ratio()
    }
}

/// Timing rounds; each reports the best of its rounds, so that a busy machine (other
/// processes stealing the core now and then) distorts the ratio less.
const ROUNDS: usize = 3;

/// Times `steps` env steps, then `steps * frame_skip` raw `mj_step` calls on the same model,
/// alternating the two loops for a few rounds and keeping each one's best rate.
pub fn bench_env(name: TaskName, opts: TaskOptions, steps: usize) -> Result<EnvBench, TaskError> {
    let mut task = Task::new(name, opts)?;
    let spec = task.spec().clone();
    let (mut env_rng, mut raw_rng) = (StdRng::seed_from_u64(0), StdRng::seed_from_u64(1));
    let mut action = vec![0.0f32; spec.action_dim];
    let mut env_loop = |task: &mut Task, n: usize| -> Result<f64, TaskError> {
        let mut episode = 0;
        task.reset(episode);
        let t0 = Instant::now();
        for _ in 0..n {
            action
                .iter_mut()
                .for_each(|a| *a = env_rng.random_range(-1.0..=1.0));
            let step = task.step(&action)?;
            if step.terminated || step.truncated {
                episode += 1;
                task.reset(episode);
            }
        }
        Ok(n as f64 / t0.elapsed().as_secs_f64())
    };
    let (data, actuator) = task.physics();
    let (mut data, actuator) = (MjData::new(data.model_clone()), actuator.clone());
    let mut raw_action = vec![0.0f32; spec.action_dim];
    let mut raw_loop = |n: usize| {
        data.reset();
        let t0 = Instant::now();
        for i in 0..n {
            raw_action
                .iter_mut()
                .for_each(|a| *a = raw_rng.random_range(-1.0..=1.0));
            actuator.apply(&mut data, &raw_action);
            for _ in 0..spec.frame_skip {
                data.step();
            }
            if (i + 1) % spec.max_episode_steps == 0 {
                data.reset();
            }
        }
        (n * spec.frame_skip) as f64 / t0.elapsed().as_secs_f64()
    };
    env_loop(&mut task, steps / 10 + 1)?; // warm-up
    raw_loop(steps / 10 + 1);
    let (mut env_steps_per_s, mut raw_mj_steps_per_s) = (0.0f64, 0.0f64);
    for _ in 0..ROUNDS {
        env_steps_per_s = env_steps_per_s.max(env_loop(&mut task, steps)?);
        raw_mj_steps_per_s = raw_mj_steps_per_s.max(raw_loop(steps));
    }
    Ok(EnvBench {
        task: name,
        steps,
        frame_skip: spec.frame_skip,
        env_steps_per_s,
        raw_mj_steps_per_s,
    })
}
