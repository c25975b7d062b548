//! Hybrid exploration of section IV-C: the RND reward of eq. (11)-(12) and the count-based
//! subgoal of eq. (13).

use csr_agent::counts::VisitCounts;
use csr_agent::device::Backend;
use csr_agent::rnd::Rnd;
use csr_config::{CountStaleness, ExplorationConfig};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

fn points(n: usize, scale: f32, rng: &mut StdRng) -> Vec<f32> {
    (0..2 * n)
        .map(|_| rng.random_range(-scale..scale))
        .collect()
}

#[test]
fn rnd_reward_never_exceeds_r_max() {
    let cfg = ExplorationConfig {
        intrinsic_reward_max: 0.05,
        ..ExplorationConfig::default()
    };
    let rnd = Rnd::new(&cfg, 2, Backend::Flex, 0);
    let mut rng = StdRng::seed_from_u64(1);
    for scale in [0.1, 1.0, 10.0, 1000.0] {
        let rewards = rnd.intrinsic_reward(&points(256, scale, &mut rng)).unwrap();
        assert_eq!(rewards.len(), 256);
        assert!(
            rewards.iter().all(|&r| (0.0..=0.05).contains(&r)),
            "{rewards:?}"
        );
    }
    // far states are novel: the clip binds there
    let far = rnd.intrinsic_reward(&[1000.0, -1000.0]).unwrap();
    assert_eq!(far, vec![0.05]);
}

#[test]
fn rnd_reward_falls_on_states_it_was_trained_on() {
    let cfg = ExplorationConfig {
        intrinsic_reward_max: f32::MAX,
        rnd_lr: 1e-3,
        ..ExplorationConfig::default()
    };
    let mut rnd = Rnd::new(&cfg, 2, Backend::Flex, 2);
    let mut rng = StdRng::seed_from_u64(3);
    let seen = points(64, 3.0, &mut rng);
    let mean = |r: Vec<f32>| r.iter().sum::<f32>() / r.len() as f32;
    let before = mean(rnd.intrinsic_reward(&seen).unwrap());
    let mut last_loss = f32::INFINITY;
    for _ in 0..200 {
        last_loss = rnd.update(&seen).unwrap();
    }
    let after = mean(rnd.intrinsic_reward(&seen).unwrap());
    assert!(
        after < 0.2 * before,
        "reward on trained states {before} -> {after}"
    );
    assert!(last_loss < before);

    // the broadcast copy gives the same rewards
    let mut actor = Rnd::new(&cfg, 2, Backend::Flex, 99);
    actor.load_target(&rnd.target_bytes().unwrap()).unwrap();
    actor
        .load_predictor(&rnd.predictor_bytes().unwrap())
        .unwrap();
    assert_eq!(
        actor.intrinsic_reward(&seen).unwrap(),
        rnd.intrinsic_reward(&seen).unwrap()
    );
}

#[test]
fn count_selection_picks_the_least_visited_cell_within_d_g_and_extends_it() {
    let mut counts = VisitCounts::new(2, 1.0);
    let z = [0.3f32, -0.2];
    let d_g = 3.0;
    // every cell of the box [-4, 4]^2 visited 5 times: cells beyond d_g stay unvisited (0)
    for i in -4..4 {
        for j in -4..4 {
            let centre = [i as f32 + 0.5, j as f32 + 0.5];
            let inside = (centre[0] - z[0]).hypot(centre[1] - z[1]) < d_g;
            let visits = if inside && (i, j) == (1, -3) { 1 } else { 5 };
            for _ in 0..visits {
                counts.record(&centre);
            }
        }
    }
    assert_eq!(counts.count(&[1.5, -2.5]), 1.0);
    let mut rng = StdRng::seed_from_u64(4);
    let delta = 3.0;
    for _ in 0..20 {
        let sg = counts.select_subgoal(&z, d_g, delta, false, &mut rng);
        assert_eq!(sg.cell, vec![1, -3], "the least-visited cell within d_g");
        // (13): sg = z + delta * (centre - z)
        let expected = [z[0] + delta * (1.5 - z[0]), z[1] + delta * (-2.5 - z[1])];
        for k in 0..2 {
            assert!((sg.target[k] - expected[k]).abs() < 1e-5, "{:?}", sg.target);
            assert!((sg.offset[k] - (expected[k] - z[k])).abs() < 1e-5);
        }
    }
    // ties are broken at random among the least-visited cells
    let empty = VisitCounts::new(2, 1.0);
    let picks: std::collections::HashSet<_> = (0..50)
        .map(|_| empty.select_subgoal(&z, d_g, delta, false, &mut rng).cell)
        .collect();
    assert!(picks.len() > 5, "{picks:?}");
    assert!(picks.iter().all(|c| {
        let centre = [c[0] as f32 + 0.5, c[1] as f32 + 0.5];
        (centre[0] - z[0]).hypot(centre[1] - z[1]) < d_g
    }));
}

#[test]
fn frontier_proposals_pick_only_visited_cells_and_their_neighbours() {
    // Visits along a line of cells (0, 0) .. (3, 0); z in the first of them.
    let mut counts = VisitCounts::new(2, 1.0);
    for x in 0..4 {
        for _ in 0..3 {
            counts.record(&[x as f32 + 0.5, 0.5]);
        }
    }
    let z = [0.5, 0.5];
    let (d_g, delta) = (6.0, 1.0);
    let mut rng = StdRng::seed_from_u64(11);
    let next_to_the_line = |c: &Vec<i32>| (-1..=4).contains(&c[0]) && (-1..=1).contains(&c[1]);
    let frontier: Vec<_> = (0..200)
        .map(|_| counts.select_subgoal(&z, d_g, delta, true, &mut rng).cell)
        .collect();
    assert!(frontier.iter().all(next_to_the_line), "{frontier:?}");
    assert!(
        frontier.iter().all(|c| counts.count_cell(c) == 0.0),
        "the least visited of them: unvisited neighbours"
    );
    let distinct: std::collections::HashSet<_> = frontier.iter().collect();
    assert!(distinct.len() > 5, "ties broken at random: {distinct:?}");
    let all: Vec<_> = (0..200)
        .map(|_| counts.select_subgoal(&z, d_g, delta, false, &mut rng).cell)
        .collect();
    assert!(
        !all.iter().all(next_to_the_line),
        "eq. (13) as written picks cells far from every visit"
    );
    // No visit at all: the frontier is empty and every cell within d_g is a candidate.
    let empty = VisitCounts::new(2, 1.0);
    let picks: std::collections::HashSet<_> = (0..50)
        .map(|_| empty.select_subgoal(&z, d_g, delta, true, &mut rng).cell)
        .collect();
    assert!(picks.len() > 5, "{picks:?}");
}

#[test]
fn counts_snapshot_merge_and_both_staleness_policies() {
    let mut counts = VisitCounts::new(2, 1.0);
    counts.record_rows(&[0.5, 0.5, 0.7, 0.2, -3.0, 4.5]);
    assert_eq!(counts.count(&[0.1, 0.9]), 2.0);
    assert_eq!(counts.count(&[-2.5, 4.0]), 1.0);
    let snapshot = counts.snapshot();
    assert_eq!(VisitCounts::restore(&snapshot), counts);
    let mut merged = counts.clone();
    merged.merge(&snapshot);
    assert_eq!(merged.count(&[0.1, 0.9]), 4.0);
    assert_eq!(merged.total(), 6.0);

    let mut decayed = counts.clone();
    decayed.refresh(CountStaleness::Decay, 0.5, || {
        unreachable!("decay re-embeds nothing")
    });
    assert_eq!(decayed.count(&[0.1, 0.9]), 1.0);
    assert_eq!(decayed.count(&[-2.5, 4.0]), 0.5);

    let mut rebuilt = counts.clone();
    rebuilt.refresh(CountStaleness::ReEmbed, 0.5, || vec![7.5, 7.5]);
    assert_eq!(rebuilt.len(), 1);
    assert_eq!(rebuilt.count(&[7.0, 7.0]), 1.0);
    assert_eq!(rebuilt.count(&[0.1, 0.9]), 0.0);
}

#[test]
fn count_proposals_scaled_into_the_box_keep_their_direction() {
    use csr_agent::counts::scale_into_box;
    // (30, -12) against a bound of 10: factor 1/3, so (10, -4); clipping would give (10, -10).
    let mut offset = [30.0f32, -12.0];
    scale_into_box(&mut offset, 10.0);
    assert_eq!(offset, [10.0, -4.0]);
    // Already inside: unchanged.
    let mut inside = [3.0f32, -9.5];
    scale_into_box(&mut inside, 10.0);
    assert_eq!(inside, [3.0, -9.5]);
}
