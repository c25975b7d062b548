//! The task suite of csr: MuJoCo goal-reaching tasks behind a Gymnasium-like API.
//!
//! # Brief overview
//!
//! - [`TaskName`] names the eight tasks of `tasks.md` (`antmaze-u`, `antmaze-s`, `antmaze-w`,
//!   `ant-fourrooms`, `antpush`, `halfcheetah-hurdle`, `reacher3d`, `pointmaze-u`); [`make`]
//!   parses a name and builds a [`Task`].
//! - [`Task`] owns its compiled model and simulation state (it is `Send`, for an actor thread):
//!   [`Task::reset`]`(seed) -> obs`, [`Task::step`]`(action) -> `[`Step`] (obs, reward,
//!   terminated, truncated, [`StepInfo`] with `success` and `achieved_goal`),
//!   [`Task::sample_training_goal`], [`Task::eval_goal`], [`Task::set_goal`], state setters
//!   for tests ([`Task::set_qpos`], [`Task::set_qvel`]) and the generated [`Task::mjcf`].
//! - [`TaskSpec`] holds the static facts: dimensions, episode length, evaluation goal,
//!   success radius, timestep and frame skip. [`TaskOptions`] adds distractor dimensions
//!   (k extra N(0, 2^2) observation entries) to any task and sets the ant's ctrl range.
//! - [`maze::Maze`] is the one maze builder: it parses the ASCII layouts, answers geometry
//!   questions (cells, walls, grid paths) and writes the wall geoms of every maze task's MJCF.
//!   The cheetah and the reacher MJCF are written in code too; no model files are read.
//! - [`bench_env`] times env steps against raw `mj_step` on the same model.
//!
//! Conventions: observations, goals and actions are `f32` (what the networks use); physics is
//! `f64`. Actions are normalised to `[-1, 1]` per entry and scaled to each motor's ctrl range
//! inside; NaN, infinite or out-of-range entries are errors, never passed to MuJoCo. Rewards
//! are sparse: 1 on the step where the achieved goal is within the success radius, else 0; that
//! step terminates the episode, and an episode without success is truncated at its limit.
//!
//! Non-goals: this crate knows nothing of networks, transport or config files.
//!
//! # Example
//!
//! ```
//! use csr_tasks::{make, TaskOptions};
//!
//! let mut task = make("pointmaze-u", TaskOptions::default()).unwrap();
//! assert_eq!(task.spec().obs_dim, 7); // x, y, cos and sin of the heading, velocities
//! let obs = task.reset(7);
//! assert_eq!(obs.len(), 7);
//! let step = task.step(&[1.0, 0.0]).unwrap();
//! assert_eq!(step.reward, 0.0); // the goal (0, 8) is behind the U's wall
//! assert!(task.step(&[f32::NAN, 0.0]).is_err());
//! ```

#![deny(missing_docs)]

mod ant;
mod bench;
mod cheetah;
mod distractor;
mod env;
mod error;
pub mod library;
pub mod maze;
mod mjcf;
mod point;
mod reacher;
mod spec;
mod suite;

pub use bench::{EnvBench, bench_env};
pub use distractor::DISTRACTOR_STD;
pub use env::{ACTION_TOLERANCE, Step, StepInfo, Task};
pub use error::TaskError;
pub use spec::{EvalGoal, TaskName, TaskOptions, TaskSpec};

/// The facts of the task called `name` with `opts` (sizes, goals, success radius), without
/// compiling its MuJoCo model; an unknown name is an error that lists the known ones.
pub fn spec(name: &str, opts: &TaskOptions) -> Result<TaskSpec, TaskError> {
    Ok(suite::blueprint(name.parse()?, opts).spec)
}

/// The options a run's `[task]` section sets.
pub fn options(task: &csr_config::TaskConfig) -> TaskOptions {
    TaskOptions {
        distractors: task.distractors,
        ..TaskOptions::default()
    }
}

/// The facts of the task a run's `[task]` section describes: the one place a run turns its
/// config into a task ([`from_config`] builds it).
pub fn spec_of(task: &csr_config::TaskConfig) -> Result<TaskSpec, TaskError> {
    spec(&task.name, &options(task))
}

/// Builds the task a run's `[task]` section describes.
pub fn from_config(task: &csr_config::TaskConfig) -> Result<Task, TaskError> {
    make(&task.name, options(task))
}

/// Builds the task called `name` (see [`TaskName::ALL`]); an unknown name is an error that
/// lists the known ones.
pub fn make(name: &str, opts: TaskOptions) -> Result<Task, TaskError> {
    Task::new(name.parse()?, opts)
}
