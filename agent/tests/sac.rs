//! The flat SAC baseline: its log-likelihood and temperature loss by hand, what its updates
//! learn, its policy for actors, and its training state.

use burn::tensor::{Device, Tensor, TensorData};
use csr_agent::device::Backend;
use csr_agent::loss::{squashed_gaussian_log_prob, temperature_loss};
use csr_agent::method::sac::{Sac, SacPolicy, SacSpec};
use csr_agent::state::Persisted;
use csr_agent::td3::Batch;
use csr_config::SacConfig;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

fn device() -> Device {
    Backend::default().device()
}

fn rows(values: &[f32], cols: usize) -> Tensor<2> {
    let n = values.len() / cols;
    Tensor::from_data(TensorData::new(values.to_vec(), [n, cols]), &device())
}

fn values(t: Tensor<2>) -> Vec<f32> {
    t.into_data().try_to_vec::<f32>().unwrap()
}

#[test]
fn the_squashed_gaussian_log_likelihood_is_the_formula_by_hand() {
    // Two rows of two dimensions.
    let (eps, log_std, action) = (
        [0.5f32, -1.0, 0.0, 2.0],
        [0.0f32, -0.7, 0.3, -2.0],
        [0.2f32, -0.9, 0.0, 0.99],
    );
    let by_hand: Vec<f32> = (0..2)
        .map(|row| {
            (0..2)
                .map(|d| {
                    let i = 2 * row + d;
                    let gaussian = -0.5 * eps[i] * eps[i]
                        - log_std[i]
                        - 0.5 * (2.0 * std::f32::consts::PI).ln();
                    gaussian - (1.0 - action[i] * action[i] + 1e-6).ln()
                })
                .sum()
        })
        .collect();
    let got = values(squashed_gaussian_log_prob(
        rows(&eps, 2),
        rows(&log_std, 2),
        rows(&action, 2),
    ));
    assert_eq!(got.len(), 2);
    for (g, h) in got.iter().zip(&by_hand) {
        assert!((g - h).abs() < 1e-4, "{got:?} against {by_hand:?}");
    }
}

#[test]
fn the_temperature_loss_is_minus_alpha_times_the_entropy_gap() {
    let log_alpha = Tensor::from_data(TensorData::new(vec![0.5f32.ln()], [1]), &device());
    // mean log pi = -3 (entropy 3), target entropy -2: loss = -0.5 (-3 - 2) = 2.5.
    let loss = temperature_loss(log_alpha, rows(&[-2.0, -4.0], 1), -2.0);
    let value = loss.into_scalar::<f32>();
    assert!((value - 2.5).abs() < 1e-5, "{value}");
}

fn small() -> SacConfig {
    SacConfig {
        hidden: 32,
        actor_lr: 3e-3,
        critic_lr: 3e-3,
        alpha_lr: 3e-3,
        batch_size: 64,
        ..SacConfig::default()
    }
}

/// A one-step task: state in [-1, 1], reward `1 - 4 (a - 0.5)^2`, always terminal.
fn bandit_batch(rng: &mut StdRng, n: usize) -> (Vec<f32>, Vec<f32>, Vec<f32>) {
    let obs: Vec<f32> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
    let action: Vec<f32> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
    let reward = action
        .iter()
        .map(|a| 1.0 - 4.0 * (a - 0.5) * (a - 0.5))
        .collect();
    (obs, action, reward)
}

#[test]
fn sac_finds_the_best_action_of_a_one_step_task_and_tunes_alpha_down() {
    let spec = SacSpec {
        obs_dim: 1,
        hidden: 32,
        action_dim: 1,
    };
    let mut sac = Sac::new(spec, &small(), Backend::default(), 7);
    let mut rng = StdRng::seed_from_u64(7);
    let done = vec![1.0f32; 64];
    let (mut first, mut last) = (None, None);
    for _ in 0..400 {
        let (obs, action, reward) = bandit_batch(&mut rng, 64);
        let batch = Batch {
            obs: &obs,
            action: &action,
            reward: &reward,
            next_obs: &obs,
            done: &done,
        };
        last = Some(sac.update(&batch).unwrap());
        first = first.or(last);
    }
    let (first, last) = (first.unwrap(), last.unwrap());
    assert!(
        last.critic_loss.is_finite() && last.critic_loss < 0.05 * first.critic_loss,
        "the critics fit the reward: {first:?} then {last:?}"
    );
    // The policy's entropy starts above the target (-1 per dimension) and the entropy that
    // balances this reward's curvature is far below it (alpha near 0.06), so alpha falls from 1.
    assert!(sac.alpha() < 0.7, "alpha {}", sac.alpha());
    let policy =
        SacPolicy::from_bytes(spec, &sac.actor_bytes().unwrap(), Backend::default()).unwrap();
    for s in [-0.8f32, 0.0, 0.8] {
        let a = policy.act(&[s], None).unwrap()[0];
        assert!(
            (a - 0.5).abs() < 0.15,
            "action {a} at state {s}, the best is 0.5"
        );
    }
    assert_eq!(sac.updates(), 400);
}

#[test]
fn the_policy_is_tanh_of_the_mean_and_a_draw_moves_it() {
    let spec = SacSpec {
        obs_dim: 3,
        hidden: 16,
        action_dim: 2,
    };
    let sac = Sac::new(spec, &small(), Backend::default(), 1);
    let policy =
        SacPolicy::from_bytes(spec, &sac.actor_bytes().unwrap(), Backend::default()).unwrap();
    let obs = [0.1, -0.2, 0.3];
    let mean = policy.act(&obs, None).unwrap();
    assert_eq!(policy.act(&obs, Some(&[0.0, 0.0])).unwrap(), mean);
    let far = policy.act(&obs, Some(&[1e4, -1e4])).unwrap();
    assert!(far[0] > 0.99 && far[1] < -0.99, "{far:?}");
    assert!(mean.iter().all(|a| a.abs() < 1.0));
    assert!(
        policy.act(&obs, Some(&[0.0])).is_err(),
        "noise of the wrong size"
    );
    assert!(
        policy.act(&[0.0; 2], None).is_err(),
        "an observation of the wrong size"
    );
    // Another architecture's weights are refused.
    let other = SacSpec { hidden: 8, ..spec };
    assert!(SacPolicy::from_bytes(other, &sac.actor_bytes().unwrap(), Backend::default()).is_err());
}

#[test]
fn a_restored_sac_goes_on_exactly_as_the_saved_one() {
    let spec = SacSpec {
        obs_dim: 1,
        hidden: 16,
        action_dim: 1,
    };
    let mut saved = Sac::new(spec, &small(), Backend::default(), 3);
    let mut rng = StdRng::seed_from_u64(3);
    let batches: Vec<_> = (0..6).map(|_| bandit_batch(&mut rng, 64)).collect();
    let done = vec![0.0f32; 64];
    let update = |sac: &mut Sac, (obs, action, reward): &(Vec<f32>, Vec<f32>, Vec<f32>)| {
        sac.update(&Batch {
            obs,
            action,
            reward,
            next_obs: obs,
            done: &done,
        })
        .unwrap()
    };
    for batch in &batches[..3] {
        update(&mut saved, batch);
    }
    let mut restored = Sac::new(spec, &small(), Backend::default(), 99);
    restored
        .load_state_bytes(&saved.state_bytes().unwrap())
        .unwrap();
    for batch in &batches[3..] {
        assert_eq!(update(&mut saved, batch), update(&mut restored, batch));
    }
    assert_eq!(
        saved.actor_bytes().unwrap(),
        restored.actor_bytes().unwrap()
    );
    assert_eq!(restored.updates(), 6);
    let other = Sac::new(
        SacSpec { hidden: 8, ..spec },
        &small(),
        Backend::default(),
        0,
    );
    let mut other = other;
    assert!(
        other
            .load_state_bytes(&saved.state_bytes().unwrap())
            .is_err()
    );
}

#[test]
fn the_soft_targets_bootstrap_to_the_discounted_return() {
    // One state, reward 0.5 on every step, never terminal, gamma 0.9, alpha held near 0:
    // Q = 0.5 / (1 - 0.9) = 5 for every action.
    let config = SacConfig {
        discount: 0.9,
        tau: 0.05,
        autotune: false,
        initial_alpha: 1e-4,
        ..small()
    };
    let spec = SacSpec {
        obs_dim: 1,
        hidden: 16,
        action_dim: 1,
    };
    let mut sac = Sac::new(spec, &config, Backend::default(), 5);
    let mut rng = StdRng::seed_from_u64(5);
    let (obs, reward, done) = (vec![0.3f32; 64], vec![0.5f32; 64], vec![0.0f32; 64]);
    let mut q = 0.0;
    for _ in 0..1500 {
        let action: Vec<f32> = (0..64).map(|_| rng.random_range(-1.0..1.0)).collect();
        let batch = Batch {
            obs: &obs,
            action: &action,
            reward: &reward,
            next_obs: &obs,
            done: &done,
        };
        q = sac.update(&batch).unwrap().q_mean;
    }
    assert!((q - 5.0).abs() < 0.5, "Q {q}, the discounted return is 5");
    assert!(
        (sac.alpha() - 1e-4).abs() < 1e-9,
        "alpha held: {}",
        sac.alpha()
    );
}
