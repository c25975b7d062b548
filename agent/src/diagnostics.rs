//! What a researcher looks at to see why a run fails, reported every representation round as
//! `diagnostics/<term>`:
//!
//! - how the low level fares with its subgoals ([`SubgoalStats`]): the share of segments that
//!   end within [`REACHED_DISTANCE`] of their target in the subgoal space, the share whose
//!   subgoal the method's exploration rule chose (CSR's eq. 13, HESS's candidates), the mean offset asked
//!   and distance left, the share of high-level actions on the subgoal bound, and the
//!   high-level reward split into its external and intrinsic parts;
//! - how well the learned `phi_c` explains the robot's xy and back ([`affine_r2`]): R^2 of the
//!   best affine map between the two over a sample of stored states;
//! - in a maze, `phi_c` over the whole maze and where training went ([`MazeProbe`]): the R^2 on
//!   a grid of every free cell, the share of episodes that reach the goal's arm, and training
//!   success by the goal's distance from the start.

use std::collections::BTreeMap;

use csr_tasks::Task;
use csr_tasks::maze::Maze;
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

use crate::assembly::Episode;

/// A segment "reached" its subgoal when it ends this close to the target, in subgoal-space
/// units.
pub const REACHED_DISTANCE: f32 = 1.0;

/// `|| z_start + offset - z_end ||`: how far a segment from step `start` to step `end` ended
/// from the target its subgoal `offset` set, with `z` the row-major subgoal-space coordinates
/// of the episode's states (`dim` wide).
pub fn distance_left(z: &[f32], dim: usize, start: usize, end: usize, offset: &[f32]) -> f32 {
    (0..dim)
        .map(|d| z[start * dim + d] + offset[d] - z[end * dim + d])
        .map(|x| x * x)
        .sum::<f32>()
        .sqrt()
}

/// Subgoal statistics accumulated over the episodes of one representation round (saved in a
/// checkpoint, so that a resumed run's first round reports the episodes before the stop too).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct SubgoalStats {
    segments: u64,
    reached: u64,
    explored: u64,
    on_bound: u64,
    offset: f64,
    distance_left: f64,
    external: f64,
    intrinsic: f64,
}

impl SubgoalStats {
    /// Adds every high-level segment of `episode`. `z` holds the subgoal-space coordinates of
    /// all `steps + 1` observations (row-major, `dim` wide); `range` is the subgoal bound.
    ///
    /// A segment runs from its decision at step `s` to the next decision (or the episode's end)
    /// `e`; its target is `z_s + sg_s` and what is left of it at the end is
    /// `|| z_s + sg_s - z_e ||`, the norm of the subgoal the transition carries to step `e`.
    pub fn add_episode(&mut self, episode: &Episode, z: &[f32], dim: usize, range: f32) {
        let steps = episode.steps();
        debug_assert_eq!(z.len(), (steps + 1) * dim);
        let decisions = &episode.high_level;
        for (k, decision) in decisions.iter().enumerate() {
            let start = decision.step as usize;
            let end = decisions
                .get(k + 1)
                .map_or(steps, |next| next.step as usize);
            let offset = &decision.action;
            let left = distance_left(z, dim, start, end, offset);
            self.segments += 1;
            self.reached += u64::from(left <= REACHED_DISTANCE);
            self.explored += u64::from(decision.by_count);
            self.on_bound += u64::from(offset.iter().any(|a| a.abs() >= range * (1.0 - 1e-4)));
            self.offset += f64::from(offset.iter().map(|a| a * a).sum::<f32>().sqrt());
            self.distance_left += f64::from(left);
            let sum = |values: &[f32]| f64::from(values[start..end].iter().sum::<f32>());
            self.external += sum(&episode.rewards);
            self.intrinsic += sum(&episode.intrinsic_rewards);
        }
    }

    /// The means as `(term, value)` pairs (nothing when no segment was added), then starts
    /// afresh.
    pub fn drain_into(&mut self, out: &mut Vec<(&'static str, f32)>) {
        if self.segments == 0 {
            return;
        }
        let n = self.segments as f64;
        out.extend(
            [
                ("subgoal_reach_rate", self.reached as f64 / n),
                ("subgoal_explored_share", self.explored as f64 / n),
                ("subgoal_on_bound", self.on_bound as f64 / n),
                ("subgoal_offset", self.offset / n),
                ("subgoal_distance_left", self.distance_left / n),
                ("high_external_reward", self.external / n),
                ("high_intrinsic_reward", self.intrinsic / n),
            ]
            .map(|(term, value)| (term, value as f32)),
        );
        *self = Self::default();
    }
}

/// R^2 of the best affine map from `x` (row-major, `x_dim` wide) to `y` (`y_dim` wide, as many
/// rows): `1 - SS_res / SS_tot`, both summed over `y`'s dimensions, with the map fitted by least
/// squares. 1 when `y` is an exact affine function of `x`; 0 when `x` explains nothing. `None`
/// when the shapes disagree, there are fewer rows than unknowns or `y` does not vary.
pub fn affine_r2(x: &[f32], x_dim: usize, y: &[f32], y_dim: usize) -> Option<f64> {
    if x_dim == 0 || y_dim == 0 || !x.len().is_multiple_of(x_dim) {
        return None;
    }
    let rows = x.len() / x_dim;
    if y.len() != rows * y_dim || rows <= x_dim + 1 {
        return None;
    }
    let design = DMatrix::from_fn(rows, x_dim + 1, |i, j| {
        if j < x_dim {
            f64::from(x[i * x_dim + j])
        } else {
            1.0
        }
    });
    let target = DMatrix::from_fn(rows, y_dim, |i, j| f64::from(y[i * y_dim + j]));
    let map = design.clone().svd(true, true).solve(&target, 1e-12).ok()?;
    let residual = (design * map - &target).norm_squared();
    let total: f64 = (0..y_dim)
        .map(|j| {
            let column = target.column(j);
            let mean = column.mean();
            column.iter().map(|v| (v - mean).powi(2)).sum::<f64>()
        })
        .sum();
    (total > 0.0).then(|| 1.0 - residual / total)
}

/// Points per cell edge of the maze grid ([`MazeProbe`]): `csr plot subgoals`'s default.
pub const GRID_POINTS_PER_CELL: usize = 5;

/// A maze run measured against the maze itself rather than against its replay: `phi_c` over
/// the robot placed at rest on a grid of every free cell ([`Maze::free_cell_grid`], the
/// picture `csr plot subgoals` draws), and where the training episodes went.
///
/// - `grid_phi_to_xy_r2`: R^2 of the best affine map from `phi_c` of the grid's states to
///   their xy ([`affine_r2`]). The replay's states cover only where the robot has been, so a
///   map folded over the unvisited arms scores well there and badly here.
/// - `goal_arm_share`: the share of training episodes in which the robot entered the goal's
///   arm, the cells within a third of the start's distance from the evaluation goal's cell
///   (AntMaze-U: the top corridor).
/// - training success by the training goal's distance from the start in cells along the maze
///   ([`MazeProbe::drain_into`]): how far out the agent's competence reaches.
#[derive(Debug, Clone)]
pub struct MazeProbe {
    maze: Maze,
    obs_dim: usize,
    /// The robot at rest on the grid: observations, row-major.
    grid_states: Vec<f32>,
    /// The grid's xy, row-major `[points, 2]`.
    grid_xy: Vec<f32>,
    /// Per cell, its distance from the start (`None`: a wall or cut off).
    from_start: Vec<Vec<Option<usize>>>,
    /// Per cell, whether it is in the goal's arm.
    in_goal_arm: Vec<Vec<bool>>,
    /// Where the training episodes since the last drain went.
    tally: GoalTally,
}

/// What [`MazeProbe`] counts of the training episodes since its last drain (saved in a
/// checkpoint, as [`SubgoalStats`]).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct GoalTally {
    /// Per goal distance from the start: (episodes, successes).
    by_goal_distance: BTreeMap<usize, (u64, u64)>,
    episodes: u64,
    reached_goal_arm: u64,
}

impl MazeProbe {
    /// The probe of `task`'s maze with `per_cell x per_cell` points in each free cell; `None`
    /// for a task without a maze or one whose layout has no evaluation-goal cell.
    pub fn new(task: &mut Task, per_cell: usize) -> Option<Self> {
        let maze = task.maze()?.clone();
        let goal = maze.goal_cell()?;
        let from_start = maze.distances_from(maze.start(), &[]);
        let to_goal = maze.distances_from(goal, &[]);
        let arm = from_start[goal.0][goal.1]? / 3;
        let in_goal_arm = to_goal
            .iter()
            .map(|row| row.iter().map(|d| d.is_some_and(|d| d <= arm)).collect())
            .collect();
        let grid = maze.free_cell_grid(per_cell);
        let mut grid_states = Vec::new();
        for point in &grid {
            grid_states.extend(task.place_robot(point.xy));
        }
        let obs_dim = grid_states.len() / grid.len().max(1);
        let grid_xy = grid.iter().flat_map(|p| p.xy.map(|v| v as f32)).collect();
        Some(Self {
            maze,
            obs_dim,
            grid_states,
            grid_xy,
            from_start,
            in_goal_arm,
            tally: GoalTally::default(),
        })
    }

    /// The episodes counted since the last drain.
    pub fn tally(&self) -> &GoalTally {
        &self.tally
    }

    /// Goes on counting from `tally` (a resumed run's, [`Self::tally`] when it was saved).
    pub fn restore_tally(&mut self, tally: GoalTally) {
        self.tally = tally;
    }

    /// The width of the task's observations.
    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }

    /// The grid's observations (row-major), for the encoder to map.
    pub fn grid_states(&self) -> &[f32] {
        &self.grid_states
    }

    /// `grid_phi_to_xy_r2` from `z`, the encoder's `dim`-wide image of [`Self::grid_states`].
    pub fn grid_r2(&self, z: &[f32], dim: usize) -> Option<f64> {
        affine_r2(z, dim, &self.grid_xy, 2)
    }

    /// Adds a training episode: its goal's distance and outcome, and whether the robot (the
    /// first two numbers of each observation) entered the goal's arm.
    pub fn add_episode(&mut self, episode: &Episode) {
        let cell = |x: f32, y: f32| self.maze.cell_at([f64::from(x), f64::from(y)]);
        let reached = episode
            .observations
            .chunks_exact(self.obs_dim)
            .filter_map(|row| cell(row[0], row[1]))
            .any(|(i, j)| self.in_goal_arm[i][j]);
        let tally = &mut self.tally;
        tally.episodes += 1;
        tally.reached_goal_arm += u64::from(reached);
        let distance = match episode.goal.as_slice() {
            [x, y, ..] => cell(*x, *y).and_then(|(i, j)| self.from_start[i][j]),
            _ => None,
        };
        if let Some(distance) = distance {
            let (episodes, successes) = tally.by_goal_distance.entry(distance).or_default();
            *episodes += 1;
            *successes += u64::from(episode.success);
        }
    }

    /// `goal_arm_share` into `diagnostics` and the training success per goal distance (in
    /// cells, nearest first) into `by_goal_distance`, over the episodes added since the last
    /// drain (nothing when there were none); then starts afresh.
    pub fn drain_into(
        &mut self,
        diagnostics: &mut Vec<(&'static str, f32)>,
        by_goal_distance: &mut Vec<(usize, f32)>,
    ) {
        let tally = std::mem::take(&mut self.tally);
        if tally.episodes > 0 {
            let share = tally.reached_goal_arm as f64 / tally.episodes as f64;
            diagnostics.push(("goal_arm_share", share as f32));
        }
        by_goal_distance.extend(
            tally
                .by_goal_distance
                .iter()
                .map(|(d, (n, s))| (*d, (*s as f64 / *n as f64) as f32)),
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use csr_protocol::HighLevelDecision;

    #[test]
    fn an_exact_affine_copy_has_r2_one_and_noise_about_zero() {
        let x: Vec<f32> = (0..40)
            .map(|i| ((i * 7) % 13) as f32 - (i % 5) as f32)
            .collect();
        // y = A x + b with A = [[2, -1], [0.5, 3]], b = (1, -2).
        let y: Vec<f32> = x
            .chunks(2)
            .flat_map(|p| [2.0 * p[0] - p[1] + 1.0, 0.5 * p[0] + 3.0 * p[1] - 2.0])
            .collect();
        assert!((affine_r2(&x, 2, &y, 2).unwrap() - 1.0).abs() < 1e-9);
        // A y that does not depend on x at all: (1, -1, 1, -1, ...) against a ramp x.
        let ramp: Vec<f32> = (0..20).map(|i| i as f32).collect();
        let alternating: Vec<f32> = (0..20)
            .map(|i| if i % 2 == 0 { 1.0 } else { -1.0 })
            .collect();
        let r2 = affine_r2(&ramp, 1, &alternating, 1).unwrap();
        assert!(r2 < 0.05, "r2 {r2}");
        assert_eq!(affine_r2(&ramp, 1, &[3.0; 20], 1), None, "constant y");
        assert_eq!(
            affine_r2(&ramp, 1, &[1.0; 19], 1),
            None,
            "row counts differ"
        );
    }

    #[test]
    fn subgoal_stats_by_hand() {
        // Two decisions in a 4-step 1-d... 2-d episode: z_t = (t, 0).
        let decision = |step: u32, action: Vec<f32>| HighLevelDecision {
            step,
            action,
            by_count: false,
            candidate: Vec::new(),
        };
        let episode = Episode {
            actor_id: "a".into(),
            instance: 1,
            episode_id: 0,
            chunk_index: 0,
            last: true,
            policy_version: 1,
            seed: 0,
            first_step: 0,
            goal: vec![0.0, 0.0],
            observations: vec![0.0; 5],
            actions: vec![0.0; 4],
            rewards: vec![0.0, 0.0, 0.0, 1.0],
            intrinsic_rewards: vec![0.5, 0.5, 0.25, 0.25],
            subgoals: vec![0.0; 8],
            // Segment 0: steps 0..2, asks (2.5, 0) from z_0 = (0, 0), ends at z_2 = (2, 0):
            // 0.5 left, reached. Segment 1: steps 2..4, asks (-3, 4) (on the bound 4), ends at
            // z_4 = (4, 0): target (-1, 4), left = sqrt(25 + 16).
            // The second one the exploration rule chose.
            high_level: vec![
                decision(0, vec![2.5, 0.0]),
                HighLevelDecision {
                    by_count: true,
                    ..decision(2, vec![-3.0, 4.0])
                },
            ],
            success: true,
            terminated: true,
            truncated: false,
        };
        let z: Vec<f32> = (0..5).flat_map(|t| [t as f32, 0.0]).collect();
        let mut stats = SubgoalStats::default();
        stats.add_episode(&episode, &z, 2, 4.0);
        let mut out = Vec::new();
        stats.drain_into(&mut out);
        let get = |term: &str| out.iter().find(|(t, _)| *t == term).unwrap().1;
        assert_eq!(get("subgoal_reach_rate"), 0.5);
        assert_eq!(get("subgoal_explored_share"), 0.5);
        assert_eq!(get("subgoal_on_bound"), 0.5);
        assert!((get("subgoal_offset") - (2.5 + 5.0) / 2.0).abs() < 1e-6);
        assert!((get("subgoal_distance_left") - (0.5 + 41f32.sqrt()) / 2.0).abs() < 1e-5);
        assert_eq!(get("high_external_reward"), 0.5);
        assert_eq!(get("high_intrinsic_reward"), 0.75);
        let mut again = Vec::new();
        stats.drain_into(&mut again);
        assert!(again.is_empty(), "drained");
    }

    fn pointmaze_probe(per_cell: usize) -> MazeProbe {
        let mut task = csr_tasks::make("pointmaze-u", csr_tasks::TaskOptions::default()).unwrap();
        MazeProbe::new(&mut task, per_cell).unwrap()
    }

    /// The grid's observations mapped by `encode`, a hand-made encoder of each state's xy.
    fn encoded(probe: &MazeProbe, encode: impl Fn(f32, f32) -> [f32; 2]) -> Vec<f32> {
        probe
            .grid_states()
            .chunks_exact(probe.obs_dim)
            .flat_map(|row| encode(row[0], row[1]))
            .collect()
    }

    #[test]
    fn the_grid_r2_is_one_for_an_affine_encoder_and_low_for_a_fold() {
        let probe = pointmaze_probe(5);
        // Seven cells of 25 points; the placed robot's observation starts with its xy.
        assert_eq!(probe.grid_states().len() / probe.obs_dim, 175);
        let affine = encoded(&probe, |x, y| [0.5 * x - 2.0 * y + 3.0, x + y - 1.0]);
        let r2 = probe.grid_r2(&affine, 2).unwrap();
        assert!((r2 - 1.0).abs() < 1e-9, "affine: {r2}");
        // The U folded: both arms onto one (y -> |y - 4|, x kept). The best affine map back
        // to xy explains x and none of y's spread between the arms.
        let folded = encoded(&probe, |x, y| [x, (y - 4.0).abs()]);
        let r2 = probe.grid_r2(&folded, 2).unwrap();
        assert!((0.3..0.8).contains(&r2), "folded: {r2}");
        // A constant map explains nothing: R^2 0 (up to rounding), never above it.
        let constant = encoded(&probe, |_, _| [1.0, 2.0]);
        assert!(probe.grid_r2(&constant, 2).unwrap().abs() < 1e-9);
    }

    /// A training episode of PointMaze-U's shape (observations 7 wide, xy first) through
    /// `path` (xy per state) towards `goal`.
    fn maze_episode(path: &[[f32; 2]], goal: [f32; 2], success: bool) -> Episode {
        let shapes = csr_protocol::Shapes {
            task: "pointmaze-u".into(),
            obs_dim: 7,
            action_dim: 2,
            goal_dim: 2,
            subgoal_dim: 2,
        };
        let observation = |p: &[f32; 2]| [p[0], p[1], 0.0, 0.0, 0.0, 0.0, 0.0];
        Episode {
            goal: goal.to_vec(),
            observations: path.iter().flat_map(observation).collect(),
            success,
            ..csr_protocol::bench::sample_chunk(&shapes, path.len() - 1)
        }
    }

    #[test]
    fn training_success_by_goal_distance_and_the_goal_arm_share_by_hand() {
        let mut probe = pointmaze_probe(1);
        assert_eq!(probe.obs_dim, 7);
        // PointMaze-U: cells of 4, start (0, 0), the U's cells 0-6 from the start, the goal's
        // arm the top corridor: (0, 8), (4, 8), (8, 8), 0-2 from the goal (6 / 3 = 2).
        // 1. Stays in the start cell, goal one cell east: fails.
        probe.add_episode(&maze_episode(&[[0.0, 0.0], [1.0, 0.0]], [4.0, 0.0], false));
        // 2. Walks to the goal one cell east: succeeds.
        probe.add_episode(&maze_episode(&[[0.0, 0.0], [3.9, 0.5]], [4.0, 0.0], true));
        // 3. Up the right arm into the top corridor at (7, 8), goal (0, 8): fails, but
        //    reached the arm.
        let up = [[0.0, 0.0], [8.0, 0.0], [8.0, 4.0], [7.0, 8.0]];
        probe.add_episode(&maze_episode(&up, [0.5, 7.5], false));
        // 4. Only up the right arm (8, 4), not into the corridor: goal (8, 4), succeeds.
        let right = [[0.0, 0.0], [8.0, 0.0], [8.0, 4.0]];
        probe.add_episode(&maze_episode(&right, [8.0, 4.0], true));
        let (mut diagnostics, mut by_distance) = (Vec::new(), Vec::new());
        probe.drain_into(&mut diagnostics, &mut by_distance);
        assert_eq!(diagnostics, [("goal_arm_share", 0.25)]);
        assert_eq!(by_distance, [(1, 0.5), (3, 1.0), (6, 0.0)]);
        // Drained: nothing until the next episode.
        let (mut diagnostics, mut by_distance) = (Vec::new(), Vec::new());
        probe.drain_into(&mut diagnostics, &mut by_distance);
        assert!(diagnostics.is_empty() && by_distance.is_empty());
    }
}
