//! The one error type of this crate.

use crate::library::MissingMujoco;

/// Everything that can go wrong when building or driving a task.
#[derive(Debug, thiserror::Error)]
pub enum TaskError {
    /// The task name is not one of [`crate::TaskName::ALL`].
    #[error("unknown task `{name}`; known tasks: {known}")]
    UnknownTask {
        /// The name that was asked for.
        name: String,
        /// The known names, comma separated.
        known: String,
    },
    /// The action vector has the wrong number of entries.
    #[error("action has {got} numbers but task `{task}` expects {expected}")]
    ActionLength {
        /// The task's name.
        task: &'static str,
        /// The task's action dimension.
        expected: usize,
        /// The length that was passed.
        got: usize,
    },
    /// An action entry is NaN or infinite (never passed on to MuJoCo).
    #[error("action[{index}] is {value}: actions must be finite numbers")]
    ActionNotFinite {
        /// Which entry.
        index: usize,
        /// Its value.
        value: f32,
    },
    /// An action entry lies outside the normalised range `[-1, 1]`.
    #[error(
        "action[{index}] = {value} is outside [-1, 1] (actions are normalised; the task scales them)"
    )]
    ActionOutOfRange {
        /// Which entry.
        index: usize,
        /// Its value.
        value: f32,
    },
    /// A goal, qpos or qvel vector has the wrong length or holds a non-finite number.
    #[error("{what} must hold {expected} finite numbers (got {got} numbers{nonfinite})")]
    BadVector {
        /// What the vector is (`"goal"`, `"qpos"`, `"qvel"`).
        what: &'static str,
        /// The expected length.
        expected: usize,
        /// The length that was passed.
        got: usize,
        /// Empty, or a note that a non-finite entry was found.
        nonfinite: &'static str,
    },
    /// `step` was called after the episode ended; call `reset` first.
    #[error(
        "step called after the episode of `{task}` ended (terminated or truncated); call reset first"
    )]
    EpisodeOver {
        /// The task's name.
        task: &'static str,
    },
    /// MuJoCo refused the MJCF this crate generated (a bug in this crate).
    #[error("MuJoCo could not compile the generated model of `{task}`: {message}")]
    Model {
        /// The task's name.
        task: &'static str,
        /// MuJoCo's message.
        message: String,
    },
    /// A maze layout string is malformed.
    #[error("bad maze layout: {0}")]
    Layout(String),
    /// The MuJoCo shared library is not where the build expects it.
    #[error(transparent)]
    MissingMujoco(#[from] MissingMujoco),
}
