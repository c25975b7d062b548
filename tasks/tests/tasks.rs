//! Integration tests of the task suite against the facts of `tasks.md`.

use csr_tasks::maze::Cell;
use csr_tasks::{EvalGoal, Task, TaskError, TaskName, TaskOptions, make};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

fn task(name: &str) -> Task {
    make(name, TaskOptions::default()).unwrap()
}

fn random_actions(dim: usize, n: usize, seed: u64) -> Vec<Vec<f32>> {
    let mut rng = StdRng::seed_from_u64(seed);
    (0..n)
        .map(|_| (0..dim).map(|_| rng.random_range(-1.0..=1.0)).collect())
        .collect()
}

/// Runs `actions` from `reset(seed)`, returning every observation; stops early at episode end.
fn rollout(task: &mut Task, seed: u64, actions: &[Vec<f32>]) -> Vec<Vec<f32>> {
    let mut out = vec![task.reset(seed)];
    for a in actions {
        let s = task.step(a).unwrap();
        out.push(s.obs);
        if s.terminated || s.truncated {
            break;
        }
    }
    out
}

#[test]
fn every_task_loads_with_the_dimensions_of_the_table() {
    /// name, obs, action, goal, episode steps, eval goal (None: random)
    type Row = (&'static str, usize, usize, usize, usize, Option<[f32; 2]>);
    let table: [Row; 8] = [
        ("antmaze-u", 29, 8, 2, 500, Some([0.0, 8.0])),
        ("antmaze-s", 29, 8, 2, 1000, Some([16.0, 16.0])),
        ("antmaze-w", 29, 8, 2, 1000, Some([0.0, 8.0])),
        ("ant-fourrooms", 29, 8, 2, 1000, Some([14.0, 14.0])),
        ("antpush", 31, 8, 2, 500, Some([0.0, 8.0])),
        ("halfcheetah-hurdle", 18, 6, 2, 1000, Some([4.0, 0.2])),
        ("reacher3d", 17, 7, 3, 100, None),
        ("pointmaze-u", 7, 2, 2, 500, Some([0.0, 8.0])),
    ];
    assert_eq!(table.len(), TaskName::ALL.len());
    for (name, obs, act, goal, steps, eval) in table {
        let mut t = task(name);
        let s = t.spec().clone();
        assert_eq!(
            (s.obs_dim, s.action_dim, s.goal_dim, s.max_episode_steps),
            (obs, act, goal, steps),
            "{name}"
        );
        match eval {
            Some(g) => assert_eq!(s.eval_goal, EvalGoal::Fixed(g.to_vec()), "{name}"),
            None => assert_eq!(s.eval_goal, EvalGoal::Random, "{name}"),
        }
        assert_eq!(t.reset(1).len(), obs, "{name}");
        let step = t.step(&vec![0.0; act]).unwrap();
        assert_eq!(step.obs.len(), obs, "{name}");
        assert_eq!(step.info.achieved_goal.len(), goal, "{name}");
        assert!(t.mjcf().starts_with("<mujoco"), "{name}");
    }
}

#[test]
fn ant_tasks_follow_the_robot_facts() {
    for name in TaskName::ALL.into_iter().filter(|t| t.is_ant()) {
        let mut t = Task::new(name, TaskOptions::default()).unwrap();
        assert_eq!(t.spec().timestep, 0.02);
        assert_eq!(t.spec().frame_skip, 10);
        let obs = t.reset(3);
        // xy first, torso near z = 0.75 (reset noise is at most 0.1).
        assert!((obs[2] - 0.75).abs() <= 0.1, "{name}: z {}", obs[2]);
        assert_eq!(&obs[..2], &t.achieved_goal()[..], "{name}");
        assert!(t.mjcf().contains(r#"integrator="RK4""#));
        assert!(t.mjcf().contains(r#"ctrlrange="-16 16""#));
    }
    let t30 = Task::new(
        TaskName::AntMazeU,
        TaskOptions {
            ant_ctrl_range: 30.0,
            ..Default::default()
        },
    )
    .unwrap();
    assert!(t30.mjcf().contains(r#"ctrlrange="-30 30""#));
}

#[test]
fn a_placed_robot_rests_in_its_default_pose_at_the_given_xy() {
    for name in ["antmaze-u", "pointmaze-u"] {
        let mut t = task(name);
        let noisy = t.reset(5);
        let placed = t.place_robot([8.0, 4.0]);
        assert_eq!(&placed[..2], &[8.0, 4.0], "{name}");
        assert_eq!(&t.achieved_goal()[..], &[8.0, 4.0], "{name}");
        assert!(t.qvel().iter().all(|&v| v == 0.0), "{name}: at rest");
        // The rest of the pose is the model's default, not the noisy reset's.
        let again = t.place_robot([8.0, 4.0]);
        assert_eq!(placed, again, "{name}: no noise");
        assert_ne!(&noisy[2..], &placed[2..], "{name}");
        let step = t.step(&vec![0.0; t.spec().action_dim]).unwrap();
        assert!(!step.truncated, "{name}: a fresh episode");
    }
}

#[test]
fn same_seed_same_trajectory_different_seed_differs() {
    for name in TaskName::ALL {
        let mut a = Task::new(name, TaskOptions::default()).unwrap();
        let mut b = Task::new(name, TaskOptions::default()).unwrap();
        let actions = random_actions(a.spec().action_dim, 100, 11);
        let ra = rollout(&mut a, 5, &actions);
        let rb = rollout(&mut b, 5, &actions);
        let bits = |r: &[Vec<f32>]| r.iter().flatten().map(|v| v.to_bits()).collect::<Vec<_>>();
        assert_eq!(
            bits(&ra),
            bits(&rb),
            "{name}: same seed must be bit-identical"
        );
        // Reusing a task after another episode gives the same trajectory again.
        assert_eq!(
            bits(&rollout(&mut a, 5, &actions)),
            bits(&ra),
            "{name}: reset must be complete"
        );
        if name == TaskName::Reacher3D {
            continue; // all joints start at exactly 0: seeds only change goals and distractors
        }
        let rc = rollout(&mut b, 6, &actions);
        assert_ne!(bits(&ra), bits(&rc), "{name}: different seeds must differ");
    }
}

#[test]
fn an_ant_driven_at_a_wall_does_not_cross_it() {
    let mut t = task("antmaze-u");
    t.reset(0);
    // The start cell's lower neighbour (0, -4) is a wall whose face is at y = -2. Push the
    // torso towards it at 3 m/s before every step, for 200 steps.
    let mut min_y = f64::INFINITY;
    for _ in 0..200 {
        let mut qvel = t.qvel().to_vec();
        qvel[1] = -3.0;
        t.set_qvel(&qvel).unwrap();
        let step = t.step(&[0.0; 8]).unwrap();
        let y = f64::from(step.info.achieved_goal[1]);
        min_y = min_y.min(y);
        assert!(y > -2.0, "the torso entered the wall: y = {y}");
    }
    assert!(
        min_y < -1.0,
        "the ant never reached the wall (min y {min_y})"
    );
}

#[test]
fn the_point_cannot_leave_the_free_cells() {
    let mut t = task("pointmaze-u");
    let maze = t.maze().unwrap().clone();
    for seed in 0..4 {
        t.reset(seed);
        let mut rng = StdRng::seed_from_u64(seed);
        for i in 0..1500 {
            // Mostly full speed ahead, so walls are hit often and hard.
            let a = [
                if i % 7 == 0 { -1.0 } else { 1.0 },
                rng.random_range(-1.0..=1.0),
            ];
            let s = match t.step(&a) {
                Ok(s) => s,
                Err(TaskError::EpisodeOver { .. }) => {
                    t.reset(seed + 100);
                    continue;
                }
                Err(e) => panic!("{e}"),
            };
            let p = [
                f64::from(s.info.achieved_goal[0]),
                f64::from(s.info.achieved_goal[1]),
            ];
            assert!(
                !maze.is_wall_at(p),
                "seed {seed} step {i}: point in a wall at {p:?}"
            );
        }
    }
    // Straight along +x from the start: the wall face is at x = 10 (radius 0.5).
    t.reset(0);
    let mut qpos = t.qpos().to_vec();
    qpos[2] = 0.0;
    t.set_qpos(&qpos).unwrap();
    for _ in 0..100 {
        t.step(&[1.0, 0.0]).unwrap();
    }
    let x = t.qpos()[0];
    assert!(x > 9.0 && x < 10.0, "x = {x}");
}

#[test]
fn the_points_heading_is_observed_on_the_unit_circle() {
    let mut t = task("pointmaze-u");
    t.reset(3);
    // Turning on the spot for 200 steps winds the hinge to about 50 radians.
    let mut obs = Vec::new();
    for _ in 0..200 {
        obs = t.step(&[0.0, 1.0]).unwrap().obs;
    }
    let heading = t.qpos()[2];
    assert!(heading > 40.0, "heading {heading}");
    let (cos, sin) = (f64::from(obs[2]), f64::from(obs[3]));
    assert!((cos - heading.cos()).abs() < 1e-5, "cos {cos} of {heading}");
    assert!((sin - heading.sin()).abs() < 1e-5, "sin {sin} of {heading}");
    assert_eq!(&obs[..2], &t.achieved_goal()[..], "x, y come first");
}

/// Sets the goal (if given), places the robot with `place(qpos, goal)` and checks reward and
/// success.
fn check_success(
    name: &str,
    goal: Option<[f32; 2]>,
    place: impl Fn(&mut Vec<f64>, &[f32]),
    inside: bool,
) {
    let mut t = task(name);
    t.reset(0);
    if let Some(g) = goal {
        t.set_goal(&g).unwrap();
    }
    let goal = t.goal();
    let mut qpos = t.qpos().to_vec();
    place(&mut qpos, &goal);
    t.set_qpos(&qpos).unwrap();
    t.set_qvel(&vec![0.0; t.qvel().len()]).unwrap();
    assert_eq!(
        t.is_success(),
        inside,
        "{name}: placed at {:?}, goal {goal:?}",
        t.achieved_goal()
    );
    let s = t.step(&vec![0.0; t.spec().action_dim]).unwrap();
    assert_eq!(s.info.success, inside, "{name}");
    assert_eq!(s.reward, if inside { 1.0 } else { 0.0 }, "{name}");
    assert_eq!(s.terminated, inside, "{name}");
    assert!(!s.truncated);
    if inside {
        let err = t.step(&vec![0.0; t.spec().action_dim]).unwrap_err();
        assert!(matches!(err, TaskError::EpisodeOver { .. }), "{err}");
    }
}

#[test]
fn reward_is_one_exactly_within_the_success_radius() {
    // The ant spans +-0.88 in x and y, so it is placed where it touches no wall: right of the
    // U-maze goal, and (goal moved to the start) left of the AntPush start.
    let cases = [
        ("antmaze-u", None, 1.0),
        ("pointmaze-u", None, 1.0),
        ("antpush", Some([0.0, 0.0]), -1.0),
    ];
    for (name, goal, dir) in cases {
        for (dx, inside) in [(1.4, true), (1.6, false)] {
            let place = |q: &mut Vec<f64>, g: &[f32]| {
                q[0] = f64::from(g[0]) + dir * dx;
                q[1] = f64::from(g[1]);
            };
            check_success(name, goal, place, inside);
        }
    }
    // The cheetah's torso y is 0, so success needs |x - 4| < 0.458.
    for (dx, inside) in [(0.3, true), (-0.3, true), (0.6, false)] {
        check_success("halfcheetah-hurdle", None, |q, _| q[0] = 4.0 + dx, inside);
    }
}

#[test]
fn reacher_succeeds_within_a_quarter_of_the_tip() {
    for (dz, inside) in [(0.2f32, true), (0.3, false)] {
        let mut t = task("reacher3d");
        t.reset(0);
        let tip = t.achieved_goal();
        assert!(
            (tip[0] - 0.941).abs() < 1e-4,
            "tip starts at (0.941, 0, 0): {tip:?}"
        );
        t.set_goal(&[tip[0], tip[1], tip[2] + dz]).unwrap();
        let s = t.step(&[0.0; 7]).unwrap();
        assert_eq!(
            (s.reward, s.terminated),
            (if inside { 1.0 } else { 0.0 }, inside),
            "dz {dz}"
        );
    }
}

#[test]
fn episodes_are_truncated_at_the_limit() {
    let mut t = task("reacher3d");
    t.reset(0);
    t.set_goal(&[0.4, 0.3, -0.2]).unwrap();
    for i in 1..=100 {
        let s = t.step(&[0.0; 7]).unwrap();
        assert!(!s.terminated);
        assert_eq!(s.truncated, i == 100, "step {i}");
    }
    assert!(t.step(&[0.0; 7]).is_err());
    t.reset(1);
    assert_eq!(t.elapsed_steps(), 0);
    assert!(t.step(&[0.0; 7]).is_ok());
}

#[test]
fn goals_come_from_the_free_inner_box() {
    for name in TaskName::ALL {
        let t = Task::new(name, TaskOptions::default()).unwrap();
        let mut rng = StdRng::seed_from_u64(1);
        for _ in 0..200 {
            let g = t.sample_training_goal(&mut rng);
            assert_eq!(g.len(), t.spec().goal_dim);
            if let Some(maze) = t.maze() {
                let p = [f64::from(g[0]), f64::from(g[1])];
                let (lo, hi) = maze.inner_box();
                assert!(
                    p[0] >= lo[0] && p[0] <= hi[0] && p[1] >= lo[1] && p[1] <= hi[1],
                    "{name}: {p:?}"
                );
                assert!(!maze.is_wall_at(p), "{name}: goal in a wall {p:?}");
            }
        }
        if let EvalGoal::Fixed(g) = &t.spec().eval_goal {
            assert_eq!(&t.eval_goal(&mut rng), g);
        }
    }
    let t = task("antmaze-u");
    assert_eq!(t.maze().unwrap().inner_box(), ([-2.0, -2.0], [10.0, 10.0]));
}

#[test]
fn antpush_block_moves_when_pushed_and_gates_the_goal() {
    let mut t = task("antpush");
    let maze = t.maze().unwrap().clone();
    let goal_cell = maze.cells_of(Cell::Goal).next().unwrap();
    let block_cell = |t: &Task| maze.cell_at([t.qpos()[15], t.qpos()[16]]).unwrap();
    t.reset(0);
    let block0 = [t.qpos()[15], t.qpos()[16]];
    assert_eq!(block0, [0.0, 4.0], "the block starts in the B cell");
    assert_eq!(
        &t.reset(0)[29..31],
        &[0.0, 4.0],
        "obs ends with the block's xy"
    );
    // Left alone (the ant at the start), the block stays put.
    for _ in 0..20 {
        t.step(&[0.0; 8]).unwrap();
    }
    assert!((t.qpos()[15] - block0[0]).abs() < 1e-6 && (t.qpos()[16] - block0[1]).abs() < 1e-6);
    assert!(
        !maze.path_exists(maze.start(), goal_cell, &[block_cell(&t)]),
        "goal reachable with the block in place"
    );

    // Shove the ant into the block's left face: the block slides right.
    t.reset(0);
    let mut qpos = t.qpos().to_vec();
    qpos[..2].copy_from_slice(&[-2.6, 4.0]);
    t.set_qpos(&qpos).unwrap();
    let mut qvel = vec![0.0; t.qvel().len()];
    qvel[0] = 4.0;
    t.set_qvel(&qvel).unwrap();
    for _ in 0..5 {
        t.step(&[0.0; 8]).unwrap();
    }
    assert!(
        t.qpos()[15] > 0.05,
        "the block did not move: x = {}",
        t.qpos()[15]
    );
    // Frictionless and light, it slides until the wall right of its row (face at x = 6) stops it.
    let stop = 6.0 - maze.scale() * 0.45;
    assert!(
        t.qpos()[15] < stop + 0.02,
        "the block entered the wall: x = {}",
        t.qpos()[15]
    );

    // Once the block sits in the cell to the right, the goal is reachable.
    let mut qpos = t.qpos().to_vec();
    qpos[15] = maze.scale();
    t.set_qpos(&qpos).unwrap();
    assert_eq!(block_cell(&t), (2, 3));
    assert!(maze.path_exists(maze.start(), goal_cell, &[block_cell(&t)]));
}

#[test]
fn bad_actions_are_errors_and_leave_the_state_alone() {
    let mut t = task("antmaze-u");
    t.reset(0);
    let before = t.qpos().to_vec();
    let cases: [(Vec<f32>, &str); 5] = [
        (vec![0.0; 7], "expects 8"),
        (vec![0.0; 9], "expects 8"),
        ([vec![f32::NAN], vec![0.0; 7]].concat(), "finite"),
        ([vec![0.0; 7], vec![f32::INFINITY]].concat(), "finite"),
        (
            [vec![0.0; 3], vec![1.01], vec![0.0; 4]].concat(),
            "outside [-1, 1]",
        ),
    ];
    for (a, text) in cases {
        let err = t.step(&a).unwrap_err().to_string();
        assert!(err.contains(text), "{a:?}: {err}");
    }
    assert_eq!(
        t.qpos(),
        &before[..],
        "a rejected action must not step the physics"
    );
    assert_eq!(t.elapsed_steps(), 0);
    // Rounding past 1 is clipped, not an error.
    assert!(
        t.step(&[1.0 + 1e-7, -1.0 - 1e-7, 1.0, -1.0, 0.0, 0.0, 0.0, 0.0])
            .is_ok()
    );
    assert!(t.set_goal(&[0.0]).is_err());
    assert!(t.set_goal(&[f32::NAN, 0.0]).is_err());
    assert!(t.set_qpos(&[0.0; 3]).is_err());
}

#[test]
fn an_unknown_task_lists_the_known_ones() {
    let err = make("antmaze-q", TaskOptions::default()).unwrap_err();
    assert!(matches!(err, TaskError::UnknownTask { .. }));
    let msg = err.to_string();
    for t in TaskName::ALL {
        assert!(msg.contains(t.as_str()), "{msg}");
    }
}

#[test]
fn distractors_are_n_0_4_noise_and_leave_physics_alone() {
    let k = 3;
    let opts = TaskOptions {
        distractors: k,
        ..Default::default()
    };
    let mut with = Task::new(TaskName::PointMazeU, opts).unwrap();
    let mut without = task("pointmaze-u");
    let own = without.spec().obs_dim;
    assert_eq!(with.spec().obs_dim, own + k);
    let actions = random_actions(2, 499, 3);
    let (mut a, mut b) = (vec![with.reset(9)], vec![without.reset(9)]);
    for seed in 9..15 {
        a.extend(rollout(&mut with, seed, &actions));
        b.extend(rollout(&mut without, seed, &actions));
    }
    assert_eq!(a.len(), b.len());
    let mut noise = Vec::new();
    for (oa, ob) in a.iter().zip(&b) {
        assert_eq!(
            oa[..own].iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
            ob.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
        );
        noise.extend(oa[own..].iter().map(|&v| f64::from(v)));
    }
    let n = noise.len() as f64;
    let mean = noise.iter().sum::<f64>() / n;
    let std = (noise.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / n).sqrt();
    assert!(n > 5000.0);
    assert!(mean.abs() < 0.1, "mean {mean}");
    assert!((std - 2.0).abs() < 0.08, "std {std}");
    // Distractors are fresh every step, not constant.
    assert_ne!(a[1][6..], a[2][6..]);
}

#[test]
fn tasks_are_send() {
    fn send<T: Send>() {}
    send::<Task>();
}

#[test]
fn a_missing_mujoco_library_names_the_setup_step() {
    use csr_tasks::library::find_mujoco_library;
    let dir = std::env::temp_dir().join(format!("csr-tasks-nomujoco-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let err = find_mujoco_library(Some(&dir)).unwrap_err().to_string();
    assert!(
        err.contains("scripts/setup-mujoco.sh") && err.contains("3.17.0"),
        "{err}"
    );
    assert!(
        find_mujoco_library(None)
            .unwrap_err()
            .to_string()
            .contains("not set")
    );
    std::fs::write(dir.join("libmujoco.so"), b"").unwrap();
    assert!(
        find_mujoco_library(Some(&dir)).is_err(),
        "the versioned soname is needed too"
    );
    std::fs::write(dir.join("libmujoco.so.3.17.0"), b"").unwrap();
    assert!(find_mujoco_library(Some(&dir)).is_ok());
    std::fs::remove_dir_all(&dir).unwrap();
    // The library this test binary runs on passes the same check.
    let real = env!("MUJOCO_DYNAMIC_LINK_DIR");
    assert!(find_mujoco_library(Some(std::path::Path::new(real))).is_ok());
}

#[test]
fn random_rollouts_stay_far_inside_the_observation_bound() {
    // The learner refuses observations beyond `observation_bound` as impossible; real ones
    // (random flailing, which throws the ant about most) stay twenty times inside it.
    for name in TaskName::ALL {
        let opts = TaskOptions {
            distractors: 2,
            ..TaskOptions::default()
        };
        let mut t = Task::new(name, opts).unwrap();
        let bound = t.spec().observation_bound as f32;
        let (lo, hi) = t.spec().reward_range;
        let actions = random_actions(t.spec().action_dim, 300, 3);
        let largest = rollout(&mut t, 7, &actions)
            .iter()
            .flatten()
            .fold(0.0f32, |m, v| m.max(v.abs()));
        assert!(largest < bound / 20.0, "{name}: |s| reached {largest}");
        assert_eq!((lo, hi), (0.0, 1.0), "{name}: sparse 0/1 rewards");
    }
}
