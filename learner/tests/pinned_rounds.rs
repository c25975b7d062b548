//! The losses of one short seeded CSR run through the [`Trainer`], pinned: both TD3 levels,
//! the representation, RND, the counts and HIRO's correction, on the two update threads. They
//! were computed by the code before the trainer was split into a two-level and a flat agent
//! (commit 5c7b50e, 2026-12-17), so any change to what CSR's learner computes moves them. A
//! file of its own: burn seeds its initialisation per device, so models built by tests on
//! other threads of the same process would draw from the same generator.

use csr_agent::device::Backend;
use csr_config::Config;
use csr_learner::assembly::Episode;
use csr_learner::trainer::Trainer;
use csr_protocol::{HighLevelDecision, Shapes};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

const STEPS: usize = 60;
const H: usize = 20;

/// A random-walk episode of a 4-d point (2-d action) with a decision every H steps; every
/// third one reaches the goal on its last step.
fn episode(id: u64) -> Episode {
    let mut rng = StdRng::seed_from_u64(id);
    let mut state = [0.0f32; 4];
    let mut observations = state.to_vec();
    let mut actions = Vec::new();
    for _ in 0..STEPS {
        let a: [f32; 2] = [rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)];
        state[0] += a[0];
        state[1] += a[1];
        state[2] = a[0] * a[1];
        observations.extend_from_slice(&state);
        actions.extend_from_slice(&a);
    }
    let high_level = (0..STEPS / H)
        .map(|k| HighLevelDecision {
            step: (k * H) as u32,
            action: vec![rng.random_range(-10.0..10.0), rng.random_range(-10.0..10.0)],
            by_count: k % 2 == 1,
            candidate: Vec::new(),
        })
        .collect();
    let success = id % 3 == 2;
    let mut rewards = vec![0.0; STEPS];
    rewards[STEPS - 1] = if success { 1.0 } else { 0.0 };
    Episode {
        actor_id: "pin".into(),
        instance: 1,
        episode_id: id,
        chunk_index: 0,
        last: true,
        policy_version: 0,
        seed: id,
        first_step: 0,
        goal: vec![5.0, 5.0],
        observations,
        actions,
        rewards,
        intrinsic_rewards: (0..STEPS).map(|t| 0.01 * (t % 7) as f32).collect(),
        subgoals: (0..2 * STEPS).map(|i| (i % 5) as f32 - 2.0).collect(),
        high_level,
        success,
        terminated: success,
        truncated: !success,
    }
}

/// CSR's default config, shrunk so that every part trains within six episodes.
fn config() -> (Config, Shapes) {
    let mut config = Config::from_toml_str("version = 1", "pin.toml").unwrap();
    config.td3.warmup_steps = 0;
    config.td3.batch_size = 16;
    config.td3.hidden = 16;
    config.hierarchy.subgoal_interval = H;
    config.hierarchy.off_policy_correction = true;
    config.representation.update_every_episodes = 2;
    config.representation.updates_per_round = 2;
    config.representation.batch_size = 8;
    config.exploration.rnd_update_every_episodes = 2;
    config.exploration.rnd_updates_per_round = 2;
    let shapes = Shapes {
        task: "test".into(),
        obs_dim: 4,
        action_dim: 2,
        goal_dim: 2,
        subgoal_dim: 2,
    };
    (config, shapes)
}

/// Every round's `losses/...` and `diagnostics/...`, in the order the trainer reports them,
/// and the CRC-32 of the checkpoint's `learner.state` at the end (its counters, schedule, RNGs,
/// visit counts and, from checkpoint format 3, the episode statistics of the round in progress:
/// the file's layout must not move either).
#[test]
fn a_seeded_csr_run_computes_the_pinned_losses() {
    let pinned_learner_state_crc: u32 = 812_695_228;
    let pinned: &[(&str, f32)] = &[
        ("low_critic_loss", 6.13398),
        ("low_actor_loss", 0.50695354),
        ("low_q_values", -0.5032593),
        ("high_relabelled_fraction", 0.9166667),
        ("high_critic_loss", 0.5213035),
        ("high_actor_loss", -0.17045811),
        ("high_q_values", 0.16050884),
        ("low_critic_loss", 2.6007588),
        ("low_actor_loss", 1.289406),
        ("low_q_values", -1.2826457),
        ("high_relabelled_fraction", 0.84375),
        ("high_critic_loss", 0.36311024),
        ("high_actor_loss", -0.18715867),
        ("high_q_values", 0.17718986),
        ("rec_loss", 53.95056),
        ("dyn_loss", 12.148195),
        ("nce_loss", 2.0915337),
        ("stb_loss", 0.00019049908),
        ("repr_loss", 130.50699),
        ("rnd_loss", 0.52730376),
        ("subgoal_reach_rate", 0.0),
        // Added with the diagnostic: one of the three decisions of each `episode` explores.
        ("subgoal_explored_share", 0.33333334),
        ("subgoal_on_bound", 0.0),
        ("subgoal_offset", 7.8948903),
        ("subgoal_distance_left", 7.945009),
        ("high_external_reward", 0.0),
        ("high_intrinsic_reward", 0.5799999),
        ("low_critic_loss", 1.0086061),
        ("low_actor_loss", 1.9314965),
        ("low_q_values", -1.9185464),
        ("high_relabelled_fraction", 0.90625),
        ("high_critic_loss", 0.54841185),
        ("high_actor_loss", -0.22520688),
        ("high_q_values", 0.21172482),
        ("low_critic_loss", 0.7008528),
        ("low_actor_loss", 2.135868),
        ("low_q_values", -2.1376326),
        ("high_relabelled_fraction", 0.9270833),
        ("high_critic_loss", 0.38384134),
        ("high_actor_loss", -0.28054628),
        ("high_q_values", 0.2760863),
        ("rec_loss", 34.88285),
        ("dyn_loss", 11.539284),
        ("nce_loss", 2.1555762),
        ("stb_loss", 8.512772e-6),
        ("repr_loss", 92.08287),
        ("rnd_loss", 0.35079807),
        ("subgoal_reach_rate", 0.0),
        // Added with the diagnostic: one of the three decisions of each `episode` explores.
        ("subgoal_explored_share", 0.33333334),
        ("subgoal_on_bound", 0.0),
        ("subgoal_offset", 9.309954),
        ("subgoal_distance_left", 9.360573),
        ("high_external_reward", 0.16666667),
        ("high_intrinsic_reward", 0.5799999),
        ("low_critic_loss", 0.3624763),
        ("low_actor_loss", 2.3733327),
        ("low_q_values", -2.3883817),
        ("high_relabelled_fraction", 0.9583333),
        ("high_critic_loss", 0.32971442),
        ("high_actor_loss", -0.3372433),
        ("high_q_values", 0.33482993),
        ("low_critic_loss", 0.18218772),
        ("low_actor_loss", 2.6130304),
        ("low_q_values", -2.6197748),
        ("high_relabelled_fraction", 0.9895833),
        ("high_critic_loss", 0.41301712),
        ("high_actor_loss", -0.3838887),
        ("high_q_values", 0.3798734),
        ("rec_loss", 23.619606),
        ("dyn_loss", 11.005341),
        ("nce_loss", 2.1502895),
        ("stb_loss", 0.00012353883),
        ("repr_loss", 68.99602),
        ("rnd_loss", 0.37387007),
        ("subgoal_reach_rate", 0.0),
        // Added with the diagnostic: one of the three decisions of each `episode` explores.
        ("subgoal_explored_share", 0.33333334),
        ("subgoal_on_bound", 0.0),
        ("subgoal_offset", 8.5447445),
        ("subgoal_distance_left", 8.597211),
        ("high_external_reward", 0.16666667),
        ("high_intrinsic_reward", 0.5799999),
    ];
    let (config, shapes) = config();
    let mut trainer = Trainer::new(&config, shapes, Backend::Flex).unwrap();
    let mut got = Vec::new();
    for id in 0..6 {
        trainer.ingest(&episode(id)).unwrap();
        let report = trainer.train_round().unwrap();
        got.extend(report.losses.iter().chain(&report.diagnostics).copied());
    }
    let learner_state = trainer
        .state_files()
        .unwrap()
        .into_iter()
        .find(|(name, _)| *name == csr_learner::trainer::state_files::LEARNER)
        .unwrap()
        .1;
    let crc = crc32fast::hash(&learner_state);
    let listing: String = got
        .iter()
        .map(|(key, value)| format!("        ({key:?}, {value:?}),\n"))
        .collect();
    assert_eq!(
        crc, pinned_learner_state_crc,
        "learner.state; got:\n{listing}"
    );
    assert_eq!(got.len(), pinned.len(), "got:\n{listing}");
    for ((key, g), (pinned_key, e)) in got.iter().zip(pinned) {
        assert_eq!(key, pinned_key, "got:\n{listing}");
        let tolerance = 1e-6 + 1e-4 * e.abs();
        assert!(
            (g - e).abs() <= tolerance,
            "{key}: {g} against pinned {e}; got:\n{listing}"
        );
    }
}
