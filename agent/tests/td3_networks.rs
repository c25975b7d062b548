//! Shapes and ranges of the TD3 networks, and weights through bytes.

use csr_agent::AgentError;
use csr_agent::device::Backend;
use csr_agent::loss::critic_regression;
use csr_agent::state::Persisted;
use csr_agent::td3::{ActionBounds, Actor, Batch, PolicyNet, PolicySpec, Td3, TwinCritic};
use csr_config::{CriticLoss, Td3Config};

use burn::tensor::{Distribution, Tensor};

fn small_config() -> Td3Config {
    Td3Config {
        hidden: 16,
        ..Td3Config::default()
    }
}

#[test]
fn network_output_shapes_and_ranges() {
    let device = Backend::Flex.device();
    let obs = Tensor::<2>::random([7, 5], Distribution::Normal(0.0, 100.0), &device);
    let actor = Actor::new(5, 16, 3, &device);
    let a = actor.forward(obs.clone());
    assert_eq!(a.dims(), [7, 3]);
    let a_values = a.clone().into_data().try_to_vec::<f32>().unwrap();
    assert!(a_values.iter().all(|v| (-1.0..=1.0).contains(v)));
    // huge inputs saturate the tanh: some entries must reach the bounds' neighbourhood
    assert!(a_values.iter().any(|v| v.abs() > 0.9), "{a_values:?}");

    let critic = TwinCritic::new(5, 16, 3, &device);
    let (q1, q2) = critic.forward(obs.clone(), a.clone());
    assert_eq!(q1.dims(), [7, 1]);
    assert_eq!(q2.dims(), [7, 1]);
    assert_ne!(
        q1.to_data().try_to_vec::<f32>().unwrap(),
        q2.to_data().try_to_vec::<f32>().unwrap()
    );
    assert_eq!(
        critic.q1(obs, a).into_data().try_to_vec::<f32>().unwrap(),
        q1.into_data().try_to_vec::<f32>().unwrap()
    );
}

#[test]
fn actions_stay_within_asymmetric_bounds() {
    let bounds = ActionBounds::from_low_high(&[-30.0, 0.0, 5.0], &[30.0, 1.0, 6.0]);
    let td3 = Td3::new(4, bounds.clone(), &small_config(), Backend::Flex, 3);
    let obs: Vec<f32> = (0..4 * 50)
        .map(|i| ((i * 37 % 101) as f32 - 50.0) * 10.0)
        .collect();
    let actions = td3.act_batch(&obs).unwrap();
    assert_eq!(actions.len(), 50 * 3);
    for row in actions.chunks(3) {
        for (d, a) in row.iter().enumerate() {
            let (lo, hi) = (
                bounds.offset[d] - bounds.scale[d],
                bounds.offset[d] + bounds.scale[d],
            );
            assert!((lo..=hi).contains(a), "dim {d}: {a} outside [{lo}, {hi}]");
        }
    }
    assert!(matches!(td3.act(&[0.0; 3]), Err(AgentError::Shape(_))));
}

#[test]
fn update_reports_finite_losses_and_rejects_bad_batches() {
    let mut td3 = Td3::new(
        2,
        ActionBounds::symmetric(1, 2.0),
        &small_config(),
        Backend::Flex,
        0,
    );
    let (obs, action, reward, done) = (vec![0.5; 8], vec![1.0; 4], vec![1.0; 4], vec![0.0; 4]);
    let batch = Batch {
        obs: &obs,
        action: &action,
        reward: &reward,
        next_obs: &obs,
        done: &done,
    };
    let first = td3.update(&batch).unwrap();
    assert!(first.critic_loss.is_finite() && first.q_mean.is_finite());
    assert_eq!(
        first.actor_loss, None,
        "policy_delay 2: no actor step on update 1"
    );
    assert!(td3.update(&batch).unwrap().actor_loss.is_some());
    let short = Batch {
        obs: &obs[..7],
        ..batch
    };
    assert!(matches!(td3.update(&short), Err(AgentError::Shape(_))));
}

#[test]
fn actor_weights_round_trip_bit_exactly_into_a_policy() {
    let td3 = Td3::new(
        6,
        ActionBounds::symmetric(2, 10.0),
        &small_config(),
        Backend::Flex,
        9,
    );
    let bytes = td3.actor_bytes().unwrap();
    let policy = PolicyNet::from_bytes(td3.spec().clone(), &bytes, Backend::Flex).unwrap();
    let obs: Vec<f32> = (0..6 * 4).map(|i| i as f32 * 0.3 - 2.0).collect();
    let a = td3.act_batch(&obs).unwrap();
    let b = policy.act(&obs).unwrap();
    assert_eq!(
        a.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
        b.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
    );
}

/// The columns of a batch: obs, action, reward, next obs, done.
type Columns = [Vec<f32>; 5];

/// A batch of `n` rows for a `Td3` of 3-d observations and 2-d actions, varying with `k`.
fn varied_batch(n: usize, k: usize) -> Columns {
    let v = |i: usize, m: usize| ((i * 31 + k * 17 + m) % 23) as f32 / 11.5 - 1.0;
    [
        (0..n * 3).map(|i| v(i, 1)).collect(),
        (0..n * 2).map(|i| v(i, 2)).collect(),
        (0..n).map(|i| v(i, 3)).collect(),
        (0..n * 3).map(|i| v(i, 4)).collect(),
        (0..n).map(|i| f32::from(u8::from(i % 5 == 0))).collect(),
    ]
}

fn update_with(td3: &mut Td3, k: usize) -> (u32, Option<u32>) {
    let [obs, action, reward, next_obs, done] = varied_batch(8, k);
    let losses = td3
        .update(&Batch {
            obs: &obs,
            action: &action,
            reward: &reward,
            next_obs: &next_obs,
            done: &done,
        })
        .unwrap();
    (
        losses.critic_loss.to_bits(),
        losses.actor_loss.map(f32::to_bits),
    )
}

#[test]
fn a_restored_state_trains_on_exactly_as_the_saved_one() {
    let config = small_config();
    let bounds = ActionBounds::symmetric(2, 1.0);
    let mut src = Td3::new(3, bounds.clone(), &config, Backend::Flex, 1);
    // Five updates: Adam moments, the delayed actor's phase, targets and the noise RNG moved.
    for k in 0..5 {
        update_with(&mut src, k);
    }
    let mut dst = Td3::new(3, bounds, &config, Backend::Flex, 2);
    dst.load_state_bytes(&src.state_bytes().unwrap()).unwrap();
    assert_eq!(dst.updates(), 5);
    for k in 5..9 {
        assert_eq!(
            update_with(&mut src, k),
            update_with(&mut dst, k),
            "update {k}"
        );
    }
    // The weights are equal too (the optimiser records' byte order follows a hash map, so
    // whole states are compared through what they do).
    assert!(src.actor_bytes().unwrap() == dst.actor_bytes().unwrap());
    assert!(src.critic_bytes().unwrap() == dst.critic_bytes().unwrap());
}

#[test]
fn a_state_of_other_shapes_is_refused() {
    let config = small_config();
    let src = Td3::new(
        3,
        ActionBounds::symmetric(2, 1.0),
        &config,
        Backend::Flex,
        1,
    );
    let mut wider = Td3::new(
        4,
        ActionBounds::symmetric(2, 1.0),
        &config,
        Backend::Flex,
        1,
    );
    let err = wider
        .load_state_bytes(&src.state_bytes().unwrap())
        .unwrap_err();
    assert!(
        matches!(err, AgentError::ArchitectureMismatch { .. }),
        "{err}"
    );
    let err = wider.load_state_bytes(b"not a state").unwrap_err();
    assert!(matches!(err, AgentError::CorruptState(_)), "{err}");
}

#[test]
fn bytes_of_another_architecture_are_refused() {
    let td3 = Td3::new(
        6,
        ActionBounds::symmetric(2, 1.0),
        &small_config(),
        Backend::Flex,
        0,
    );
    let bytes = td3.actor_bytes().unwrap();
    let wrong_width = PolicySpec {
        hidden: 32,
        ..td3.spec().clone()
    };
    let err = PolicyNet::from_bytes(wrong_width, &bytes, Backend::Flex).unwrap_err();
    let text = err.to_string();
    assert!(
        matches!(err, AgentError::ArchitectureMismatch { .. }),
        "{text}"
    );
    assert!(text.contains("6x16") && text.contains("6x32"), "{text}");
    let critic_bytes = td3.critic_bytes().unwrap();
    let err = PolicyNet::from_bytes(td3.spec().clone(), &critic_bytes, Backend::Flex).unwrap_err();
    assert!(
        matches!(err, AgentError::ArchitectureMismatch { .. }),
        "{err}"
    );
    let err = PolicyNet::from_bytes(td3.spec().clone(), b"junk", Backend::Flex).unwrap_err();
    assert!(matches!(err, AgentError::CorruptWeights(_)), "{err}");
}

#[test]
fn the_pre_tanh_penalty_pulls_saturated_actions_off_the_bound() {
    // Observations of scale 100 saturate a fresh actor's tanh (as the test above shows). With
    // zero rewards the critic gives the actor nothing to follow; plain TD3 leaves the actions
    // where they are, the penalty pulls them towards 0.
    let config = Td3Config {
        policy_delay: 1,
        actor_lr: 1e-3,
        ..small_config()
    };
    let obs: Vec<f32> = (0..32 * 5)
        .map(|i| ((i * 37 % 17) as f32 - 8.0) * 12.0)
        .collect();
    let (action, reward, done) = (vec![0.0f32; 32 * 2], vec![0.0f32; 32], vec![0.0f32; 32]);
    let batch = Batch {
        obs: &obs,
        action: &action,
        reward: &reward,
        next_obs: &obs,
        done: &done,
    };
    let mean_abs_action = |penalty: f32| {
        let mut td3 = Td3::new(
            5,
            ActionBounds::symmetric(2, 10.0),
            &config,
            Backend::Flex,
            3,
        )
        .with_pre_tanh_penalty(penalty);
        for _ in 0..50 {
            td3.update(&batch).unwrap();
        }
        let actions = td3.act_batch(&obs).unwrap();
        actions.iter().map(|a| a.abs()).sum::<f32>() / actions.len() as f32
    };
    let (plain, penalised) = (mean_abs_action(0.0), mean_abs_action(1.0));
    assert!(
        plain > 5.0,
        "the fresh actor should start near the bound of 10: {plain}"
    );
    assert!(
        penalised < 0.5 * plain,
        "penalised {penalised} against plain {plain}"
    );
}

#[test]
fn with_discount_sets_the_gamma_of_the_targets() {
    // Reward 1 on every step of a state that loops onto itself: Q converges to 1 / (1 - gamma),
    // 10 for the config's 0.9 and 2 for the 0.5 that `with_discount` puts in its place.
    let config = Td3Config {
        discount: 0.9,
        critic_lr: 1e-2,
        tau: 0.5,
        ..small_config()
    };
    let obs: Vec<f32> = (0..32 * 3).map(|i| (i % 7) as f32 * 0.1).collect();
    let action: Vec<f32> = (0..32).map(|i| (i % 5) as f32 - 2.0).collect();
    let (reward, done) = (vec![1.0f32; 32], vec![0.0f32; 32]);
    let batch = Batch {
        obs: &obs,
        action: &action,
        reward: &reward,
        next_obs: &obs,
        done: &done,
    };
    let q_after_training = |gamma: Option<f32>| {
        let td3 = Td3::new(
            3,
            ActionBounds::symmetric(1, 2.0),
            &config,
            Backend::Flex,
            5,
        );
        let mut td3 = match gamma {
            Some(g) => td3.with_discount(g),
            None => td3,
        };
        let mut q = 0.0;
        for _ in 0..400 {
            q = td3.update(&batch).unwrap().q_mean;
        }
        q
    };
    let (config_gamma, half) = (q_after_training(None), q_after_training(Some(0.5)));
    assert!((half - 2.0).abs() < 0.3, "gamma 0.5: Q {half}, expected 2");
    assert!(
        (config_gamma - 10.0).abs() < 1.5,
        "gamma 0.9: Q {config_gamma}, expected 10"
    );
}

#[test]
fn the_critic_regression_is_the_mean_squared_or_huber_error() {
    let device = Backend::Flex.device();
    let column = |v: &[f32]| {
        Tensor::<2>::from_data(
            burn::tensor::TensorData::new(v.to_vec(), [v.len(), 1]),
            &device,
        )
    };
    let (q, y) = (
        column(&[-2.0, -0.5, 0.0, 0.5, 3.0]),
        column(&[0.0, 0.0, 0.0, 0.0, 0.0]),
    );
    let value = |loss| {
        let t = critic_regression(q.clone(), y.clone(), loss);
        t.into_data().try_to_vec::<f32>().unwrap()[0]
    };
    // (4 + 0.25 + 0 + 0.25 + 9) / 5 and (1.5 + 0.125 + 0 + 0.125 + 2.5) / 5
    assert!((value(CriticLoss::Mse) - 2.7).abs() < 1e-6);
    assert!((value(CriticLoss::Huber) - 0.85).abs() < 1e-6);
}
