//! [`Task`]: one compiled model and its episode state, behind a Gymnasium-like API.

use std::sync::Arc;

use mujoco_rs::prelude::*;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rand_distr::StandardNormal;

use crate::distractor::Distractors;
use crate::maze::Maze;
use crate::spec::{EvalGoal, TaskName, TaskOptions, TaskSpec};
use crate::suite::{self, Actuation, Anchor, Blueprint, TrainingGoals};
use crate::{TaskError, point};

/// How far past `[-1, 1]` an action entry may lie (rounding) before it is an error.
pub const ACTION_TOLERANCE: f32 = 1e-6;

/// The result of one control step.
#[derive(Debug, Clone, PartialEq)]
pub struct Step {
    /// The observation after the step (`spec().obs_dim` entries).
    pub obs: Vec<f32>,
    /// Sparse binary reward: 1 on a step where the success condition holds, else 0.
    pub reward: f32,
    /// The episode ended because the goal was reached.
    pub terminated: bool,
    /// The episode ended because it reached `max_episode_steps` without success.
    pub truncated: bool,
    /// Extra facts about the step.
    pub info: StepInfo,
}

/// Facts about a step beyond the observation and reward.
#[derive(Debug, Clone, PartialEq)]
pub struct StepInfo {
    /// The success condition holds (the achieved goal is within the radius of the goal).
    pub success: bool,
    /// The achieved goal after the step (`spec().goal_dim` entries).
    pub achieved_goal: Vec<f32>,
}

/// One task instance: its own compiled model, simulation state, goal and episode counter.
///
/// `Task` is `Send`, so an actor thread can own it. Observations, goals and actions are `f32`
/// (what the networks use); the simulation runs in `f64`, and the state setters for tests take
/// `f64` so a state can be restored exactly.
#[derive(Debug)]
pub struct Task {
    bp: Blueprint,
    data: MjData<Arc<MjModel>>,
    anchor: AnchorId,
    actuator: Actuator,
    goal: Vec<f64>,
    t: usize,
    done: bool,
    distractors: Distractors,
}

/// Turns a checked, normalised action into MuJoCo inputs (ctrl, or the point's velocity).
#[derive(Debug, Clone)]
pub(crate) struct Actuator {
    actuation: Actuation,
    /// `(mid, half-width)` of each motor's ctrl range.
    ctrl_map: Vec<(f64, f64)>,
    control_dt: f64,
}

impl Actuator {
    /// Writes `action` (entries clipped to `[-1, 1]`) into `data`.
    pub(crate) fn apply(&self, data: &mut MjData<Arc<MjModel>>, action: &[f32]) {
        let clip = |a: f32| f64::from(a.clamp(-1.0, 1.0));
        match self.actuation {
            Actuation::Motors => {
                for ((c, &(mid, half)), &a) in
                    data.ctrl_mut().iter_mut().zip(&self.ctrl_map).zip(action)
                {
                    *c = mid + half * clip(a);
                }
            }
            Actuation::PointVelocity => {
                let heading = data.qpos()[2];
                let speed = clip(action[0]) / self.control_dt;
                let turn = clip(action[1]) * point::MAX_TURN / self.control_dt;
                let qvel = data.qvel_mut();
                qvel[0] = speed * heading.cos();
                qvel[1] = speed * heading.sin();
                qvel[2] = turn;
            }
        }
    }
}

#[derive(Debug, Clone, Copy)]
enum AnchorId {
    RootXy,
    RootX,
    Site(usize),
}

impl Task {
    /// Builds the task's MJCF, compiles it and resets with seed 0.
    pub fn new(name: TaskName, opts: TaskOptions) -> Result<Self, TaskError> {
        let bp = suite::blueprint(name, &opts);
        let model = MjModel::from_xml_string(&bp.mjcf).map_err(|e| TaskError::Model {
            task: name.as_str(),
            message: e.to_string(),
        })?;
        let anchor = match bp.anchor {
            Anchor::RootXy => AnchorId::RootXy,
            Anchor::RootX => AnchorId::RootX,
            Anchor::Site(site) => AnchorId::Site(
                model
                    .name_to_id(MjtObjBase::mjOBJ_SITE, site)
                    .ok_or_else(|| TaskError::Model {
                        task: name.as_str(),
                        message: format!("no site `{site}` in the generated model"),
                    })?,
            ),
        };
        let ctrl_map = model
            .actuator_ctrlrange()
            .iter()
            .map(|[lo, hi]| ((lo + hi) / 2.0, (hi - lo) / 2.0))
            .collect();
        let data = MjData::new(Arc::new(model));
        let actuator = Actuator {
            actuation: bp.actuation,
            ctrl_map,
            control_dt: bp.spec.control_dt(),
        };
        let mut task = Self {
            goal: bp.initial_goal.clone(),
            distractors: Distractors::new(opts.distractors),
            bp,
            data,
            anchor,
            actuator,
            t: 0,
            done: false,
        };
        task.reset(0);
        Ok(task)
    }

    /// The task's static facts.
    pub fn spec(&self) -> &TaskSpec {
        &self.bp.spec
    }

    /// The MJCF document the model was compiled from.
    pub fn mjcf(&self) -> &str {
        &self.bp.mjcf
    }

    /// The maze layout, for maze tasks.
    pub fn maze(&self) -> Option<&Maze> {
        self.bp.maze.as_ref()
    }

    /// Starts an episode: default pose plus seeded reset noise (`qpos + U(-0.1, 0.1)`,
    /// `qvel + N(0, 0.1^2)` on the robot's joints; none for Reacher3D). The goal is kept.
    /// The same seed gives a bit-identical episode for the same actions.
    pub fn reset(&mut self, seed: u64) -> Vec<f32> {
        self.data.reset();
        let noise = self.bp.reset_noise;
        if noise > 0.0 {
            let mut rng = StdRng::seed_from_u64(seed);
            for q in &mut self.data.qpos_mut()[..self.bp.robot_nq] {
                *q += rng.random_range(-noise..noise);
            }
            for v in &mut self.data.qvel_mut()[..self.bp.robot_nv] {
                *v += noise * rng.sample::<f64, _>(StandardNormal);
            }
        }
        self.restart(seed)
    }

    /// Starts an episode with the robot at rest in its default pose but moved to `(x, y)`, no
    /// reset noise (the placement `csr plot subgoals` maps through `phi_c`). The goal is kept.
    /// Only meaningful for robots whose first two `qpos` entries are their x and y (the maze
    /// tasks); nothing checks that `(x, y)` is free of walls.
    pub fn place_robot(&mut self, [x, y]: [f64; 2]) -> Vec<f32> {
        self.data.reset();
        self.data.qpos_mut()[..2].copy_from_slice(&[x, y]);
        self.restart(0)
    }

    /// The end of every reset: kinematics, distractors, counters, the first observation.
    fn restart(&mut self, seed: u64) -> Vec<f32> {
        self.data.forward();
        self.distractors.reseed(seed);
        self.t = 0;
        self.done = false;
        self.observe()
    }

    /// Advances one control step (`frame_skip` physics steps) with a normalised action in
    /// `[-1, 1]^action_dim`. Errors on a wrong length, a NaN or infinite entry, an entry
    /// outside `[-1, 1]` by more than [`ACTION_TOLERANCE`], or a finished episode.
    pub fn step(&mut self, action: &[f32]) -> Result<Step, TaskError> {
        if self.done {
            return Err(TaskError::EpisodeOver {
                task: self.bp.spec.name.as_str(),
            });
        }
        self.check_action(action)?;
        self.actuator.apply(&mut self.data, action);
        for _ in 0..self.bp.spec.frame_skip {
            self.data.step();
        }
        if let AnchorId::Site(_) = self.anchor {
            // mj_step leaves site positions of the state before its last integration.
            self.data.kinematics();
        }
        self.t += 1;
        let success = self.is_success();
        let truncated = !success && self.t >= self.bp.spec.max_episode_steps;
        self.done = success || truncated;
        Ok(Step {
            obs: self.observe(),
            reward: if success { 1.0 } else { 0.0 },
            terminated: success,
            truncated,
            info: StepInfo {
                success,
                achieved_goal: self.achieved_goal(),
            },
        })
    }

    fn check_action(&self, action: &[f32]) -> Result<(), TaskError> {
        let expected = self.bp.spec.action_dim;
        if action.len() != expected {
            return Err(TaskError::ActionLength {
                task: self.bp.spec.name.as_str(),
                expected,
                got: action.len(),
            });
        }
        for (index, &value) in action.iter().enumerate() {
            if !value.is_finite() {
                return Err(TaskError::ActionNotFinite { index, value });
            }
            if value.abs() > 1.0 + ACTION_TOLERANCE {
                return Err(TaskError::ActionOutOfRange { index, value });
            }
        }
        Ok(())
    }

    /// Control steps taken in the current episode.
    pub fn elapsed_steps(&self) -> usize {
        self.t
    }

    /// The current goal.
    pub fn goal(&self) -> Vec<f32> {
        self.goal.iter().map(|&g| g as f32).collect()
    }

    /// Sets the goal the reward and success refer to (kept across resets).
    pub fn set_goal(&mut self, goal: &[f32]) -> Result<(), TaskError> {
        check_vector(
            "goal",
            goal.iter().map(|&g| f64::from(g)),
            goal.len(),
            self.bp.spec.goal_dim,
        )?;
        self.goal = goal.iter().map(|&g| f64::from(g)).collect();
        Ok(())
    }

    /// Draws a training goal: uniform over the maze's inner box rejecting wall cells (mazes),
    /// the fixed finish (cheetah), or uniform over the reachable box (reacher).
    pub fn sample_training_goal<R: Rng + ?Sized>(&self, rng: &mut R) -> Vec<f32> {
        let goal: Vec<f64> = match &self.bp.training_goals {
            TrainingGoals::Maze => {
                let maze = self.bp.maze.as_ref().expect("maze tasks carry their maze");
                let (lo, hi) = maze.inner_box();
                loop {
                    let p = [
                        rng.random_range(lo[0]..=hi[0]),
                        rng.random_range(lo[1]..=hi[1]),
                    ];
                    if !maze.is_wall_at(p) {
                        break p.to_vec();
                    }
                }
            }
            TrainingGoals::Box(lo, hi) => lo
                .iter()
                .zip(hi)
                .map(|(&a, &b)| rng.random_range(a..=b))
                .collect(),
            TrainingGoals::Fixed(g) => g.clone(),
        };
        goal.iter().map(|&g| g as f32).collect()
    }

    /// An evaluation goal: the fixed one of the task, or (Reacher3D) a training-style draw.
    pub fn eval_goal<R: Rng + ?Sized>(&self, rng: &mut R) -> Vec<f32> {
        match &self.bp.spec.eval_goal {
            EvalGoal::Fixed(g) => g.clone(),
            EvalGoal::Random => self.sample_training_goal(rng),
        }
    }

    /// Where the robot is, in goal space: the torso's xy (ant, point), the torso's (x, y)
    /// (cheetah) or the gripper tip's xyz (reacher).
    pub fn achieved_goal(&self) -> Vec<f32> {
        self.anchor_position()[..self.bp.spec.goal_dim]
            .iter()
            .map(|&v| v as f32)
            .collect()
    }

    fn anchor_position(&self) -> [f64; 3] {
        let q = self.data.qpos();
        match self.anchor {
            AnchorId::RootXy => [q[0], q[1], 0.0],
            AnchorId::RootX => [q[0], 0.0, 0.0],
            AnchorId::Site(id) => self.data.site_xpos()[id],
        }
    }

    /// Whether the current state meets the success condition for the current goal.
    pub fn is_success(&self) -> bool {
        let p = self.anchor_position();
        let d2: f64 = self
            .goal
            .iter()
            .zip(p)
            .map(|(g, a)| (g - a) * (g - a))
            .sum();
        d2.sqrt() <= self.bp.spec.success_radius
    }

    fn observe(&mut self) -> Vec<f32> {
        let bp = &self.bp;
        let mut obs = Vec::with_capacity(bp.spec.obs_dim);
        let (qpos, qvel) = (self.data.qpos(), self.data.qvel());
        let heading = bp.obs_heading.map(|i| [qpos[i].cos(), qpos[i].sin()]);
        let parts = [
            &qpos[bp.obs_qpos.clone()],
            heading.as_ref().map_or(&[][..], |h| &h[..]),
            &qvel[bp.obs_qvel.clone()],
            &qpos[bp.obs_extra_qpos.clone()],
        ];
        obs.extend(parts.into_iter().flatten().map(|&v| v as f32));
        if bp.obs_anchor {
            obs.extend(self.anchor_position().map(|v| v as f32));
        }
        self.distractors.append_to(&mut obs);
        obs
    }

    /// The full MuJoCo `qpos` (robot first; for AntPush the block's x, y follow the ant's 15).
    pub fn qpos(&self) -> &[f64] {
        self.data.qpos()
    }

    /// The full MuJoCo `qvel`.
    pub fn qvel(&self) -> &[f64] {
        self.data.qvel()
    }

    /// Overwrites the full `qpos` (e.g. to place the robot in a test) and recomputes the
    /// kinematics; returns the new observation. The episode counter is kept.
    pub fn set_qpos(&mut self, qpos: &[f64]) -> Result<Vec<f32>, TaskError> {
        let n = self.data.qpos().len();
        check_vector("qpos", qpos.iter().copied(), qpos.len(), n)?;
        self.data.qpos_mut().copy_from_slice(qpos);
        self.data.forward();
        Ok(self.observe())
    }

    /// Overwrites the full `qvel`; returns the new observation.
    pub fn set_qvel(&mut self, qvel: &[f64]) -> Result<Vec<f32>, TaskError> {
        let n = self.data.qvel().len();
        check_vector("qvel", qvel.iter().copied(), qvel.len(), n)?;
        self.data.qvel_mut().copy_from_slice(qvel);
        self.data.forward();
        Ok(self.observe())
    }

    /// The simulation state and the actuator, for the raw-physics benchmark.
    pub(crate) fn physics(&self) -> (&MjData<Arc<MjModel>>, &Actuator) {
        (&self.data, &self.actuator)
    }
}

fn check_vector(
    what: &'static str,
    mut values: impl Iterator<Item = f64>,
    got: usize,
    expected: usize,
) -> Result<(), TaskError> {
    let finite = values.all(f64::is_finite);
    if got == expected && finite {
        return Ok(());
    }
    Err(TaskError::BadVector {
        what,
        expected,
        got,
        nonfinite: if finite { "" } else { ", some not finite" },
    })
}
