//! Task names, options and the static facts of each task (its [`TaskSpec`]).

use std::fmt;
use std::str::FromStr;

use crate::TaskError;
use crate::maze::{self, Maze};

/// The tasks of the suite (see `tasks.md`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum TaskName {
    /// `antmaze-u`: the ant in the U-maze, scale 4.
    AntMazeU,
    /// `antmaze-s`: the ant in the S-maze, scale 4.
    AntMazeS,
    /// `antmaze-w`: the ant in the W-maze, scale 4.
    AntMazeW,
    /// `ant-fourrooms`: the ant in four rooms, scale 2.
    AntFourRooms,
    /// `antpush`: the ant must push a block aside to reach the goal.
    AntPush,
    /// `halfcheetah-hurdle`: the planar cheetah must clear a hurdle.
    HalfCheetahHurdle,
    /// `reacher3d`: a 7-DOF arm reaching 3-D points.
    Reacher3D,
    /// `pointmaze-u`: a point mass in the U-maze (the fast smoke task).
    PointMazeU,
}

impl TaskName {
    /// Every task, in the order `csr tasks` lists them.
    pub const ALL: [TaskName; 8] = [
        TaskName::AntMazeU,
        TaskName::AntMazeS,
        TaskName::AntMazeW,
        TaskName::AntFourRooms,
        TaskName::AntPush,
        TaskName::HalfCheetahHurdle,
        TaskName::Reacher3D,
        TaskName::PointMazeU,
    ];

    /// The task's command-line name, e.g. `"antmaze-u"`.
    pub fn as_str(self) -> &'static str {
        match self {
            TaskName::AntMazeU => "antmaze-u",
            TaskName::AntMazeS => "antmaze-s",
            TaskName::AntMazeW => "antmaze-w",
            TaskName::AntFourRooms => "ant-fourrooms",
            TaskName::AntPush => "antpush",
            TaskName::HalfCheetahHurdle => "halfcheetah-hurdle",
            TaskName::Reacher3D => "reacher3d",
            TaskName::PointMazeU => "pointmaze-u",
        }
    }

    /// The maze layout of the task, or `None` for the cheetah and the reacher.
    pub fn maze(self) -> Option<Maze> {
        let (layout, scale) = match self {
            TaskName::AntMazeU | TaskName::PointMazeU => (maze::U_MAZE, 4.0),
            TaskName::AntMazeS => (maze::S_MAZE, 4.0),
            TaskName::AntMazeW => (maze::W_MAZE, 4.0),
            TaskName::AntFourRooms => (maze::FOUR_ROOMS, 2.0),
            TaskName::AntPush => (maze::PUSH_MAZE, 4.0),
            TaskName::HalfCheetahHurdle | TaskName::Reacher3D => return None,
        };
        Some(Maze::parse(layout, scale).expect("the built-in layouts parse (unit-tested)"))
    }

    /// Whether the robot is the ant.
    pub fn is_ant(self) -> bool {
        matches!(
            self,
            TaskName::AntMazeU
                | TaskName::AntMazeS
                | TaskName::AntMazeW
                | TaskName::AntFourRooms
                | TaskName::AntPush
        )
    }
}

impl fmt::Display for TaskName {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for TaskName {
    type Err = TaskError;

    fn from_str(name: &str) -> Result<Self, TaskError> {
        TaskName::ALL
            .into_iter()
            .find(|t| t.as_str() == name)
            .ok_or_else(|| TaskError::UnknownTask {
                name: name.to_string(),
                known: TaskName::ALL.map(TaskName::as_str).join(", "),
            })
    }
}

/// Options that apply to any task.
#[derive(Debug, Clone, PartialEq)]
pub struct TaskOptions {
    /// Extra observation dimensions drawn i.i.d. from N(0, 2^2) every step (paper V-E uses 2).
    pub distractors: usize,
    /// The ant's motor ctrl range `[-r, r]` (tasks.md: 16; the literature also uses 30).
    pub ant_ctrl_range: f64,
}

impl Default for TaskOptions {
    fn default() -> Self {
        Self {
            distractors: 0,
            ant_ctrl_range: 16.0,
        }
    }
}

/// How evaluation goals are chosen.
#[derive(Debug, Clone, PartialEq)]
pub enum EvalGoal {
    /// One fixed goal (the maze's `G` cell, the cheetah's finish).
    Fixed(Vec<f32>),
    /// Drawn like training goals, once per evaluation episode (Reacher3D).
    Random,
}

impl fmt::Display for EvalGoal {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            EvalGoal::Fixed(g) => {
                let parts: Vec<String> = g.iter().map(|v| format!("{v}")).collect();
                write!(f, "({})", parts.join(", "))
            }
            EvalGoal::Random => f.write_str("random"),
        }
    }
}

/// The static facts of a task: dimensions, limits and success rule.
#[derive(Debug, Clone, PartialEq)]
pub struct TaskSpec {
    /// Which task.
    pub name: TaskName,
    /// Observation length, distractors included.
    pub obs_dim: usize,
    /// Action length; actions are normalised to `[-1, 1]` in every entry.
    pub action_dim: usize,
    /// Goal (and achieved-goal) length.
    pub goal_dim: usize,
    /// Steps after which a training episode is truncated.
    pub max_episode_steps: usize,
    /// The evaluation goal.
    pub eval_goal: EvalGoal,
    /// Success when the achieved goal is within this Euclidean distance of the goal.
    pub success_radius: f64,
    /// MuJoCo timestep in seconds.
    pub timestep: f64,
    /// Physics steps per control step.
    pub frame_skip: usize,
    /// How many of the `obs_dim` entries (the last ones) are distractors.
    pub distractors: usize,
    /// No observation entry of this task reaches this magnitude (positions within the arena,
    /// joint velocities of a sane simulation, distractors of std 2); the learner refuses
    /// steps beyond it as physically impossible.
    pub observation_bound: f64,
    /// The reward of one step lies in this closed range (every task pays 1 on success, else 0).
    pub reward_range: (f64, f64),
}

impl TaskSpec {
    /// Simulated seconds per control step.
    pub fn control_dt(&self) -> f64 {
        self.timestep * self.frame_skip as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_unknown_lists_known() {
        for t in TaskName::ALL {
            assert_eq!(t.as_str().parse::<TaskName>().unwrap(), t);
        }
        let err = "antmaze-x".parse::<TaskName>().unwrap_err().to_string();
        assert!(err.contains("antmaze-x"), "{err}");
        for t in TaskName::ALL {
            assert!(err.contains(t.as_str()), "{err} lacks {t}");
        }
    }
}
