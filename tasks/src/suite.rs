//! The per-task recipe: which MJCF, how actions act, what the observation holds, where goals
//! come from. Everything task-specific is decided here, once, as data; `env.rs` is generic.

use std::fmt::Write;
use std::ops::Range;

use crate::maze::{Cell, Maze};
use crate::spec::{EvalGoal, TaskName, TaskOptions, TaskSpec};
use crate::{ant, cheetah, mjcf, point, reacher};

/// How a normalised action reaches MuJoCo.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Actuation {
    /// One motor per action entry, scaled to the motor's ctrl range.
    Motors,
    /// The point's body-frame velocity command (see `point.rs`).
    PointVelocity,
}

/// What the achieved goal is. Root joints give it exactly from `qpos` (the torso body sits
/// at x = y = 0 in its parent), with no kinematics pass after `mj_step`.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Anchor {
    /// `(qpos[0], qpos[1])`: the ant's free joint, the point's slide x and y.
    RootXy,
    /// `(qpos[0], 0)`: the planar cheetah's slide x; its torso's world y is always 0.
    RootX,
    /// A site's world position (the reacher's tip), from a kinematics pass.
    Site(&'static str),
}

/// Where training goals come from.
#[derive(Debug, Clone)]
pub(crate) enum TrainingGoals {
    /// Uniform over the maze's inner box, rejecting points inside walls.
    Maze,
    /// Always the same goal.
    Fixed(Vec<f64>),
    /// Uniform over an axis-aligned box.
    Box(Vec<f64>, Vec<f64>),
}

/// Everything `Task` needs besides the compiled model.
#[derive(Debug, Clone)]
pub(crate) struct Blueprint {
    pub spec: TaskSpec,
    pub mjcf: String,
    pub maze: Option<Maze>,
    pub actuation: Actuation,
    pub anchor: Anchor,
    pub training_goals: TrainingGoals,
    /// The goal a fresh task starts with.
    pub initial_goal: Vec<f64>,
    /// The observation: `qpos[obs_qpos] ++ (cos, sin of qpos[obs_heading]) ++ qvel[obs_qvel]
    /// ++ qpos[obs_extra_qpos] ++ (anchor xyz if obs_anchor)`.
    pub obs_qpos: Range<usize>,
    /// An unlimited hinge observed as a point on the unit circle, so that the observation stays
    /// bounded however often the robot turns.
    pub obs_heading: Option<usize>,
    pub obs_qvel: Range<usize>,
    pub obs_extra_qpos: Range<usize>,
    pub obs_anchor: bool,
    /// Reset noise: `U(-n, n)` on `qpos[..robot_nq]`, `N(0, n^2)` on `qvel[..robot_nv]`.
    pub reset_noise: f64,
    pub robot_nq: usize,
    pub robot_nv: usize,
}

/// Shrink of the AntPush block's footprint relative to its cell, per side.
const BLOCK_SHRINK: f64 = 0.05;
/// Mass of the AntPush block (the ant weighs about 0.9).
const BLOCK_MASS: f64 = 0.2;

/// The [`TaskSpec::observation_bound`] of every task: 25x the largest maze (40 units), far
/// above any joint velocity a stable simulation reaches, and 500 standard deviations of a
/// distractor.
const OBSERVATION_BOUND: f64 = 1e3;

/// The movable block of AntPush: a body with two slide joints, floating 0.05 above the floor
/// (it has no z freedom, so the floor would only add friction it cannot feel). The joints'
/// `ref` is the block's start, so their `qpos` is the block's world x and y.
fn block_body(maze: &Maze, cell: (usize, usize)) -> String {
    let [x, y] = maze.center(cell);
    let h = maze.scale() * (0.5 - BLOCK_SHRINK);
    let hz = maze.scale() / 4.0;
    let z = hz + 0.05;
    let mut out = String::new();
    let _ = write!(
        out,
        r#"    <body name="block" pos="{x} {y} {z}">
      <joint name="block_x" type="slide" axis="1 0 0" ref="{x}" damping="0" armature="0" limited="false"/>
      <joint name="block_y" type="slide" axis="0 1 0" ref="{y}" damping="0" armature="0" limited="false"/>
      <geom name="block_geom" type="box" size="{h} {h} {hz}" mass="{BLOCK_MASS}" contype="1" conaffinity="1" margin="0" rgba="0.9 0.4 0.2 1"/>
    </body>
"#
    );
    out
}

/// The eval goal of a maze: the centre of its `G` cell.
fn maze_goal(maze: &Maze) -> Vec<f64> {
    let cell = maze
        .cells_of(Cell::Goal)
        .next()
        .expect("every built-in maze has a `G`");
    maze.center(cell).to_vec()
}

pub(crate) fn blueprint(name: TaskName, opts: &TaskOptions) -> Blueprint {
    let k = opts.distractors;
    let spec = |obs: usize,
                act: usize,
                goal_dim: usize,
                steps: usize,
                eval: EvalGoal,
                radius: f64,
                dt: f64,
                skip: usize| TaskSpec {
        name,
        obs_dim: obs + k,
        action_dim: act,
        goal_dim,
        max_episode_steps: steps,
        eval_goal: eval,
        success_radius: radius,
        timestep: dt,
        frame_skip: skip,
        distractors: k,
        observation_bound: OBSERVATION_BOUND,
        reward_range: (0.0, 1.0),
    };
    let to_f32 = |g: &[f64]| g.iter().map(|&v| v as f32).collect::<Vec<f32>>();
    match name {
        TaskName::HalfCheetahHurdle => {
            let goal = vec![4.0, 0.2];
            Blueprint {
                spec: spec(
                    2 * cheetah::NQ,
                    6,
                    2,
                    1000,
                    EvalGoal::Fixed(to_f32(&goal)),
                    0.5,
                    0.01,
                    5,
                ),
                mjcf: cheetah::mjcf(),
                maze: None,
                actuation: Actuation::Motors,
                anchor: Anchor::RootX,
                training_goals: TrainingGoals::Fixed(goal.clone()),
                initial_goal: goal,
                obs_qpos: 0..cheetah::NQ,
                obs_heading: None,
                obs_qvel: 0..cheetah::NQ,
                obs_extra_qpos: 0..0,
                obs_anchor: false,
                reset_noise: 0.1,
                robot_nq: cheetah::NQ,
                robot_nv: cheetah::NQ,
            }
        }
        TaskName::Reacher3D => {
            let (lo, hi) = reacher::GOAL_BOX;
            let centre: Vec<f64> = lo.iter().zip(&hi).map(|(a, b)| (a + b) / 2.0).collect();
            Blueprint {
                spec: spec(
                    2 * reacher::NQ + 3,
                    reacher::NQ,
                    3,
                    100,
                    EvalGoal::Random,
                    0.25,
                    0.01,
                    2,
                ),
                mjcf: reacher::mjcf(),
                maze: None,
                actuation: Actuation::Motors,
                anchor: Anchor::Site("tip"),
                training_goals: TrainingGoals::Box(lo.to_vec(), hi.to_vec()),
                initial_goal: centre,
                obs_qpos: 0..reacher::NQ,
                obs_heading: None,
                obs_qvel: 0..reacher::NQ,
                obs_extra_qpos: 0..0,
                obs_anchor: true,
                reset_noise: 0.0,
                robot_nq: reacher::NQ,
                robot_nv: reacher::NQ,
            }
        }
        TaskName::PointMazeU => {
            let maze = name.maze().expect("a maze task");
            let goal = maze_goal(&maze);
            let mut world = String::new();
            maze.write_world_geoms(&mut world);
            Blueprint {
                spec: spec(
                    point::OBS_DIM,
                    2,
                    2,
                    500,
                    EvalGoal::Fixed(to_f32(&goal)),
                    1.5,
                    0.02,
                    3,
                ),
                mjcf: mjcf::document(name.as_str(), &point::parts(), &world),
                maze: Some(maze),
                actuation: Actuation::PointVelocity,
                anchor: Anchor::RootXy,
                training_goals: TrainingGoals::Maze,
                initial_goal: goal,
                obs_qpos: 0..2,
                obs_heading: Some(2),
                obs_qvel: 0..point::NQ,
                obs_extra_qpos: 0..0,
                obs_anchor: false,
                reset_noise: 0.1,
                robot_nq: point::NQ,
                robot_nv: point::NQ,
            }
        }
        _ => {
            let maze = name.maze().expect("every other task is an ant maze");
            let goal = maze_goal(&maze);
            let mut world = String::new();
            maze.write_world_geoms(&mut world);
            let block = maze.cells_of(Cell::Block).next();
            if let Some(cell) = block {
                world.push_str(&block_body(&maze, cell));
            }
            let (steps, extra) = match (name, block) {
                (TaskName::AntMazeU, _) => (500, 0),
                (_, Some(_)) => (500, 2),
                _ => (1000, 0),
            };
            Blueprint {
                spec: spec(
                    ant::NQ + ant::NV + extra,
                    8,
                    2,
                    steps,
                    EvalGoal::Fixed(to_f32(&goal)),
                    1.5,
                    0.02,
                    10,
                ),
                mjcf: mjcf::document(name.as_str(), &ant::parts(opts.ant_ctrl_range), &world),
                maze: Some(maze),
                actuation: Actuation::Motors,
                anchor: Anchor::RootXy,
                training_goals: TrainingGoals::Maze,
                initial_goal: goal,
                obs_qpos: 0..ant::NQ,
                obs_heading: None,
                obs_qvel: 0..ant::NV,
                obs_extra_qpos: ant::NQ..ant::NQ + extra,
                obs_anchor: false,
                reset_noise: 0.1,
                robot_nq: ant::NQ,
                robot_nv: ant::NV,
            }
        }
    }
}
