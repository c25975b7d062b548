//! HRAC's adjacency constraint: its loss and penalty by hand, the k-step graph, the network
//! learning to tell adjacent cells from the others, the penalty's gradient reaching the
//! actor, and its state round trip.

use burn::tensor::{Tensor, TensorData};
use csr_agent::device::Backend;
use csr_agent::loss;
use csr_agent::method::hrac::adjacency::{Adjacency, AdjacencyGraph};
use csr_agent::state::Persisted;
use csr_agent::td3::{ActionBounds, Batch, Td3};
use csr_config::{AdjacencyConfig, Td3Config};
use rand::SeedableRng;
use rand::rngs::StdRng;

fn t2(rows: usize, cols: usize, data: Vec<f32>) -> Tensor<2> {
    Tensor::from_data(TensorData::new(data, [rows, cols]), &Backend::Flex.device())
}

fn scalar(t: Tensor<1>) -> f32 {
    t.into_scalar::<f32>()
}

#[test]
fn the_adjacency_loss_and_penalty_equal_the_hand_computed_values() {
    // distances 0.5, 2.0, 1.1 (3-4-5 triangles scaled)
    let x = t2(3, 2, vec![0.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
    let y = t2(3, 2, vec![0.3, 0.4, 1.2, 1.6, 0.66, 0.88]);
    let adjacent = Tensor::from_data(TensorData::new(vec![1.0f32, 1.0, 0.0], [3]), &x.device());
    // adjacent at 0.5: within m_pos = 1, 0; adjacent at 2: 2 - 1 = 1; apart at 1.1: 1.2 - 1.1
    let value = scalar(loss::adjacency_loss(
        x.clone(),
        y.clone(),
        adjacent,
        1.0,
        1.2,
    ));
    assert!((value - (0.0 + 1.0 + 0.1) / 3.0).abs() < 1e-5, "{value}");
    // the penalty at m = 1.1: max(0, d - 1.1) = 0, 0.9, 0
    let value = scalar(loss::adjacency_penalty(x, y, 1.1));
    assert!((value - 0.9 / 3.0).abs() < 1e-5, "{value}");
}

#[test]
fn identical_embeddings_give_a_finite_gradient() {
    // ||0|| has no derivative; the loss must not turn the network's gradients into NaN.
    let device = Backend::Flex.autodiff_device();
    let x: Tensor<2> =
        Tensor::from_data(TensorData::new(vec![0.5f32, 0.5], [1, 2]), &device).require_grad();
    let adjacent = Tensor::from_data(TensorData::new(vec![1.0f32], [1]), &device);
    let loss = loss::adjacency_loss(x.clone(), x.clone(), adjacent, 1.0, 1.2)
        + loss::adjacency_penalty(x.clone(), x.clone(), 1.1);
    let grads = loss.backward();
    let grad = x.grad(&grads).expect("a gradient");
    let values = grad.into_data().try_into_vec::<f32>().unwrap();
    assert!(values.iter().all(|v| v.is_finite()), "{values:?}");
}

#[test]
fn cells_fewer_than_k_steps_apart_are_adjacent() {
    // One episode along x, one cell per step: cells 0..=6, k = 3.
    let mut graph = AdjacencyGraph::new(2, 1.0, 3);
    let z: Vec<f32> = (0..7).flat_map(|i| [i as f32 + 0.2, -0.3]).collect();
    graph.add_episode(&z).unwrap();
    assert_eq!(graph.cells(), 7);
    // pairs 1 and 2 steps apart: 6 + 5
    assert_eq!(graph.edges(), 11);
    assert!(graph.adjacent(0, 2) && graph.adjacent(2, 0) && graph.adjacent(4, 4));
    assert!(
        !graph.adjacent(0, 3),
        "3 steps apart is not fewer than k = 3"
    );
    // A second episode that crosses back from cell 6 to cell 0 in one step links them.
    graph.add_episode(&[6.0, 0.0, 0.1, 0.1]).unwrap();
    assert_eq!(graph.cells(), 7, "no new cell");
    assert!(graph.adjacent(6, 0) && graph.edges() == 12);
    assert!(
        graph.add_episode(&[1.0, 2.0, 3.0]).is_err(),
        "odd row width"
    );
}

fn config() -> AdjacencyConfig {
    AdjacencyConfig {
        hidden: 32,
        embedding_dim: 8,
        lr: 1e-3,
        updates_per_round: 300,
        ..AdjacencyConfig::default()
    }
}

/// An [`Adjacency`] that has seen one walk along x over cells 0..=19 with k = 3.
fn trained_on_a_corridor() -> Adjacency {
    let mut adjacency = Adjacency::new(&config(), 2, 3, Backend::Flex, 7);
    let z: Vec<f32> = (0..20).flat_map(|i| [i as f32, 0.0]).collect();
    adjacency.add_episode(&z).unwrap();
    adjacency
}

fn distance(adjacency: &Adjacency, a: [f32; 2], b: [f32; 2]) -> f32 {
    let e = adjacency.embed(&[a[0], a[1], b[0], b[1]]).unwrap();
    let (x, y) = e.split_at(e.len() / 2);
    x.iter()
        .zip(y)
        .map(|(p, q)| (p - q) * (p - q))
        .sum::<f32>()
        .sqrt()
}

#[test]
fn the_network_learns_to_put_far_cells_beyond_the_near_ones() {
    let mut adjacency = trained_on_a_corridor();
    let mut rng = StdRng::seed_from_u64(3);
    assert!(!adjacency.trained());
    let first = adjacency.update(&mut rng).unwrap().expect("cells explored");
    assert!(adjacency.trained());
    for _ in 0..4 {
        adjacency.update(&mut rng).unwrap();
    }
    let last = adjacency.update(&mut rng).unwrap().unwrap();
    assert!(last.loss < first.loss * 0.5, "{first:?} -> {last:?}");
    // 20 cells, 19 + 18 adjacent pairs among 190 distinct ones: 0.19.
    assert!((0.1..0.35).contains(&last.adjacent_fraction), "{last:?}");
    let near = distance(&adjacency, [5.0, 0.0], [6.0, 0.0]);
    let far = distance(&adjacency, [5.0, 0.0], [15.0, 0.0]);
    assert!(near < 1.1 && far > 1.1 && far > 2.0 * near, "{near} {far}");
    // Nothing explored: nothing to train.
    let mut empty = Adjacency::new(&config(), 2, 3, Backend::Flex, 7);
    assert!(empty.update(&mut rng).unwrap().is_none());
    // One cell: no pair of distinct cells to learn from either.
    empty.add_episode(&[0.1, 0.1, 0.2, 0.0]).unwrap();
    assert!(empty.update(&mut rng).unwrap().is_none());
    assert!(!empty.trained());
}

#[test]
fn the_penalty_pulls_the_actors_subgoals_toward_reachable_ones() {
    let mut adjacency = trained_on_a_corridor();
    let mut rng = StdRng::seed_from_u64(4);
    for _ in 0..5 {
        adjacency.update(&mut rng).unwrap();
    }
    // A high level whose critic sees only zero rewards: its actor moves by the extra term.
    let td3_config = Td3Config {
        hidden: 32,
        policy_delay: 1,
        actor_lr: 1e-3,
        ..Td3Config::default()
    };
    let mut td3 = Td3::new(
        2,
        ActionBounds::symmetric(2, 10.0),
        &td3_config,
        Backend::Flex,
        5,
    );
    let n = 32;
    let z: Vec<f32> = (0..n).flat_map(|i| [(i % 16) as f32, 0.0]).collect();
    let (action, reward, done) = (vec![0.0; 2 * n], vec![0.0; n], vec![0.0; n]);
    let batch = Batch {
        obs: &z,
        action: &action,
        reward: &reward,
        next_obs: &z,
        done: &done,
    };
    let mean_x = |td3: &Td3| {
        let a = td3.act_batch(&z).unwrap();
        a.chunks(2).map(|g| g[0]).sum::<f32>() / n as f32
    };
    // First teach the actor subgoals 6 cells down the corridor (k = 3: not reachable).
    let six: Vec<f32> = (0..n).flat_map(|_| [6.0, 0.0]).collect();
    let outward = |subgoals: Tensor<2>| Ok((subgoals - t2(n, 2, six.clone())).square().mean());
    for _ in 0..300 {
        td3.update_with_actor_term(&batch, Some(&outward)).unwrap();
    }
    let before = mean_x(&td3);
    assert!(before > 4.5, "taught: {before}");
    // Then the penalty alone.
    let term = |subgoals| adjacency.penalty(&z, subgoals);
    let mut penalties = Vec::new();
    for _ in 0..300 {
        let losses = td3.update_with_actor_term(&batch, Some(&term)).unwrap();
        penalties.push(losses.actor_term.expect("the actor stepped every update"));
    }
    let after = mean_x(&td3);
    let (first, last) = (penalties[0], *penalties.last().unwrap());
    assert!(first > 1.0, "subgoals 6 cells away cost: {first}");
    assert!(last < first / 4.0, "{first} -> {last}");
    assert!(
        after < before / 2.0,
        "subgoals pulled in: {before} -> {after}"
    );
    // A plain update reports no term.
    assert!(td3.update(&batch).unwrap().actor_term.is_none());
}

#[test]
fn the_state_round_trips_and_refuses_another_graph() {
    let mut saved = trained_on_a_corridor();
    let mut rng = StdRng::seed_from_u64(5);
    saved.update(&mut rng).unwrap();
    let bytes = saved.state_bytes().unwrap();
    let mut restored = Adjacency::new(&config(), 2, 3, Backend::Flex, 99);
    assert!(!restored.trained());
    restored.load_state_bytes(&bytes).unwrap();
    assert!(restored.trained());
    assert_eq!(restored.graph(), saved.graph());
    assert_eq!(
        restored.network_bytes().unwrap(),
        saved.network_bytes().unwrap()
    );
    let (mut a, mut b) = (StdRng::seed_from_u64(6), StdRng::seed_from_u64(6));
    assert_eq!(
        saved.update(&mut a).unwrap(),
        restored.update(&mut b).unwrap(),
        "the same next round"
    );
    // New cells after the restore are indexed as before it.
    saved.add_episode(&[30.0, 0.0, 31.0, 0.0]).unwrap();
    restored.add_episode(&[30.0, 0.0, 31.0, 0.0]).unwrap();
    assert_eq!(restored.graph(), saved.graph());
    let mut other_k = Adjacency::new(&config(), 2, 4, Backend::Flex, 7);
    let err = other_k.load_state_bytes(&bytes).unwrap_err().to_string();
    assert!(err.contains("k = 3"), "{err}");
}
