//! One episode of the hierarchical agent (and of the flat SAC) on PointMaze-U, checked against
//! Algorithm 1 and the chunk layout of the wire protocol.

use csr_agent::device::Backend;
use csr_agent::method::sac::{Sac, SacPolicy, SacSpec};
use csr_agent::networks;
use csr_agent::policies::{Policies, policy_specs};
use csr_agent::representation::{CausalEncoder, Representation};
use csr_agent::rnd::Rnd;
use csr_agent::rollout::{EpisodeLabel, Mode, run_episode};
use csr_agent::td3::Td3;
use csr_config::Config;
use csr_protocol::{
    Bundle, CountSnapshot, EpisodeChunk, NamedWeights, SubgoalCandidates, WireMessage,
};
use csr_tasks::{Task, TaskOptions};
use rand::SeedableRng;
use rand::rngs::StdRng;

fn config() -> Config {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../configs/pointmaze-u.toml");
    let mut config = Config::load(path).unwrap();
    config.td3.hidden = 32;
    // The whole method, whatever the smoke task's own choice.
    config.exploration.rnd = true;
    config
}

/// A bundle of freshly initialised networks, at `version` (0 means "act at random").
fn bundle(config: &Config, task: &Task, version: u64) -> Bundle {
    let shapes = csr_agent::policies::shapes(config, task);
    let (low, high) = policy_specs(config, &shapes);
    let backend = Backend::default();
    let low = Td3::new(low.obs_dim, low.bounds, &config.td3, backend, 1);
    let high = Td3::new(high.obs_dim, high.bounds, &config.td3, backend, 2);
    let representation = Representation::new(
        &config.representation,
        config.hierarchy.subgoal_interval,
        shapes.obs_dim,
        shapes.action_dim,
        backend,
        3,
    );
    let rnd = Rnd::new(&config.exploration, shapes.subgoal_dim, backend, 4);
    Bundle {
        version,
        learner_instance: 1,
        method: config.method.name().into(),
        networks: NamedWeights::list([
            (networks::LOW_ACTOR, low.actor_bytes().unwrap()),
            (networks::HIGH_ACTOR, high.actor_bytes().unwrap()),
            (
                networks::CAUSAL_ENCODER,
                representation.causal_encoder_bytes().unwrap(),
            ),
            (networks::RND_PREDICTOR, rnd.predictor_bytes().unwrap()),
            (networks::RND_TARGET, rnd.target_bytes().unwrap()),
        ]),
        counts: CountSnapshot {
            cell_size: 1.0,
            coords: vec![],
            counts: vec![],
        },
        candidates: SubgoalCandidates::default(),
        shapes,
    }
}

/// An episode's states `s_0..s_T` and subgoals `sg_0..sg_{T-1}` from its chunks, row-major
/// (each chunk after the first repeats the previous one's final state first).
fn episode_rows(chunks: &[EpisodeChunk], obs_dim: usize) -> (Vec<f32>, Vec<f32>) {
    let observations = chunks
        .iter()
        .enumerate()
        .flat_map(|(i, c)| c.observations[if i == 0 { 0 } else { obs_dim }..].to_vec())
        .collect();
    let subgoals = chunks.iter().flat_map(|c| c.subgoals.clone()).collect();
    (observations, subgoals)
}

/// The bundle's `phi_c`, as an actor loads it.
fn causal_encoder(config: &Config, bundle: &Bundle) -> CausalEncoder {
    CausalEncoder::from_bytes(
        &config.representation,
        bundle.shapes.obs_dim,
        bundle.network(networks::CAUSAL_ENCODER).unwrap(),
        Backend::default(),
    )
    .unwrap()
}

fn run(config: &Config, bundle: &Bundle, mode: Mode, seed: u64) -> (Vec<EpisodeChunk>, f32, usize) {
    let mut task = csr_tasks::make("pointmaze-u", TaskOptions::default()).unwrap();
    let mut policies = Policies::from_bundle(config, bundle).unwrap();
    let mut chunks = Vec::new();
    let label = EpisodeLabel {
        actor_id: "actor-t".into(),
        instance: 3,
        episode_id: 0,
        seed,
    };
    let mut rng = StdRng::seed_from_u64(seed);
    let outcome = run_episode(
        &mut task,
        &mut policies,
        config,
        mode,
        label,
        &[0.0, 8.0],
        120,
        &mut rng,
        &mut |chunk| chunks.push(chunk),
    )
    .unwrap();
    (chunks, outcome.external_return, outcome.steps)
}

#[test]
fn a_training_episode_follows_algorithm_one_and_the_chunk_layout() {
    let config = config();
    let task = csr_tasks::make("pointmaze-u", TaskOptions::default()).unwrap();
    let bundle = bundle(&config, &task, 1);
    let (chunks, _, steps) = run(&config, &bundle, Mode::Train, 5);
    let shapes = csr_agent::policies::shapes(&config, &task);
    let encoder = causal_encoder(&config, &bundle);
    let (obs_dim, k, h) = (
        shapes.obs_dim,
        shapes.subgoal_dim,
        config.hierarchy.subgoal_interval,
    );

    assert_eq!(steps, 500, "an untrained policy does not reach (0, 8)");
    assert_eq!(chunks.len(), 5, "500 steps in chunks of 120");
    for (i, chunk) in chunks.iter().enumerate() {
        chunk.validate(&shapes).unwrap();
        assert_eq!(chunk.chunk_index as usize, i);
        assert_eq!(chunk.first_step as usize, i * 120);
        assert_eq!(chunk.last, i == chunks.len() - 1);
        if let Some(next) = chunks.get(i + 1) {
            // The next chunk starts from this chunk's final state.
            assert_eq!(
                &chunk.observations[chunk.steps() * obs_dim..],
                &next.observations[..obs_dim]
            );
        }
    }
    assert!(chunks.last().unwrap().truncated);

    let (observations, subgoals) = episode_rows(&chunks, obs_dim);
    let decisions: Vec<_> = chunks.iter().flat_map(|c| c.high_level.clone()).collect();
    let z = encoder.encode_rows(&observations).unwrap();

    // Line 6: the high level decides at t = 0 mod H, within the subgoal range.
    assert_eq!(decisions.len(), 500 / h);
    for (n, decision) in decisions.iter().enumerate() {
        assert_eq!(decision.step as usize, n * h);
        let t = decision.step as usize;
        assert_eq!(&subgoals[t * k..(t + 1) * k], decision.action.as_slice());
        let range = config.hierarchy.subgoal_range;
        assert!(decision.action.iter().all(|a| a.abs() <= range));
    }
    // Line 10: sg_t = sg_{t-1} + phi_c(s_{t-1}) - phi_c(s_t) between decisions.
    for t in 1..steps {
        if t % h == 0 {
            continue;
        }
        for d in 0..k {
            let expected = subgoals[(t - 1) * k + d] + z[(t - 1) * k + d] - z[t * k + d];
            let found = subgoals[t * k + d];
            assert!(
                (expected - found).abs() < 1e-4,
                "t {t}: {found} != {expected}"
            );
        }
    }
    // Line 13: intrinsic rewards are within [0, r_max].
    let r_max = config.exploration.intrinsic_reward_max;
    assert!(
        chunks
            .iter()
            .flat_map(|c| &c.intrinsic_rewards)
            .all(|r| (0.0..=r_max).contains(r))
    );
}

#[test]
fn evaluation_episodes_explore_nothing() {
    let config = config();
    let task = csr_tasks::make("pointmaze-u", TaskOptions::default()).unwrap();
    let bundle = bundle(&config, &task, 1);
    let deterministic = Mode::Eval {
        high_level_noise: 0.0,
    };
    let (chunks, _, steps) = run(&config, &bundle, deterministic, 3);
    assert_eq!(steps, 500);
    assert_eq!(
        chunks.len(),
        5,
        "handed out like training episodes, for traces"
    );
    assert!(
        chunks
            .iter()
            .all(|c| c.intrinsic_rewards.iter().all(|&r| r == 0.0))
    );
    let decisions: Vec<_> = chunks.iter().flat_map(|c| &c.high_level).collect();
    assert_eq!(decisions.len(), 500 / config.hierarchy.subgoal_interval);
    assert!(
        decisions.iter().all(|d| !d.by_count),
        "no count-based subgoals"
    );
    let subgoals = |chunks: &[EpisodeChunk]| -> Vec<Vec<f32>> {
        chunks
            .iter()
            .flat_map(|c| c.high_level.iter().map(|d| d.action.clone()))
            .collect()
    };
    // High-level noise moves the subgoals of the same episode (same seed, same start) and
    // nothing else: still no counts, no RND; and it is reproducible.
    let noisy = Mode::Eval {
        high_level_noise: 0.3,
    };
    let (a, _, _) = run(&config, &bundle, noisy, 3);
    let (b, _, _) = run(&config, &bundle, noisy, 3);
    assert_eq!(subgoals(&a), subgoals(&b), "the same seed, the same noise");
    assert_ne!(subgoals(&a), subgoals(&chunks), "noise moved the subgoals");
    assert!(
        a.iter()
            .all(|c| c.intrinsic_rewards.iter().all(|&r| r == 0.0))
    );
    assert!(a.iter().flat_map(|c| &c.high_level).all(|d| !d.by_count));
}

#[test]
fn version_zero_acts_at_random_for_the_warm_up() {
    let config = config();
    let task = csr_tasks::make("pointmaze-u", TaskOptions::default()).unwrap();
    let bundle = bundle(&config, &task, 0);
    let (a, _, _) = run(&config, &bundle, Mode::Train, 1);
    let (b, _, _) = run(&config, &bundle, Mode::Train, 2);
    assert_ne!(
        a[0].actions, b[0].actions,
        "random actions depend on the seed"
    );
    let (c, _, _) = run(&config, &bundle, Mode::Train, 1);
    assert_eq!(a[0].actions, c[0].actions, "and only on the seed");
}

#[test]
fn a_bundle_whose_networks_give_non_finite_outputs_is_refused() {
    use csr_agent::td3::Batch;
    let config = config();
    let task = csr_tasks::make("pointmaze-u", TaskOptions::default()).unwrap();
    let sane = bundle(&config, &task, 1);
    assert!(Policies::from_bundle(&config, &sane).is_ok());
    // A low-level actor trained on 3e38 states and rewards diverges: its weights go NaN.
    let (low, _) = policy_specs(&config, &sane.shapes);
    let action_dim = low.bounds.dim();
    let mut td3 = Td3::new(low.obs_dim, low.bounds, &config.td3, Backend::default(), 1);
    let n = 8;
    let obs = vec![3e38f32; n * low.obs_dim];
    let (action, reward, done) = (vec![0.0; n * action_dim], vec![3e38; n], vec![0.0; n]);
    for _ in 0..4 {
        td3.update(&Batch {
            obs: &obs,
            action: &action,
            reward: &reward,
            next_obs: &obs,
            done: &done,
        })
        .unwrap();
    }
    let mut poisoned = sane.clone();
    poisoned.networks[0] = NamedWeights {
        name: networks::LOW_ACTOR.into(),
        bytes: td3.actor_bytes().unwrap(),
    };
    match Policies::from_bundle(&config, &poisoned) {
        Ok(_) => panic!("a bundle with a diverged low-level actor must be refused"),
        Err(err) => assert!(err.to_string().contains("low-level actor"), "{err}"),
    }
}

#[test]
fn a_bundle_of_another_method_or_without_a_network_is_refused_naming_it() {
    let config = config();
    let task = csr_tasks::make("pointmaze-u", TaskOptions::default()).unwrap();
    let sane = bundle(&config, &task, 1);
    assert!(Policies::from_bundle(&config, &sane).is_ok());
    let other = Bundle {
        method: "hrac".into(),
        ..sane.clone()
    };
    let err = Policies::from_bundle(&config, &other).err().unwrap();
    assert!(err.to_string().contains("\"hrac\""), "{err}");
    let mut lacking = sane;
    lacking.networks.retain(|n| n.name != networks::RND_TARGET);
    let err = Policies::from_bundle(&config, &lacking).err().unwrap();
    assert!(
        err.to_string().contains("no network \"rnd_target\""),
        "{err}"
    );
}

#[test]
fn a_flat_sac_episode_carries_no_subgoals_and_evaluates_its_mean_action() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../configs/baselines/pointmaze-u-sac.toml"
    );
    let mut config = Config::load(path).unwrap();
    config.sac.hidden = 32;
    let task = csr_tasks::make("pointmaze-u", TaskOptions::default()).unwrap();
    let shapes = csr_agent::policies::shapes(&config, &task);
    assert_eq!(shapes.subgoal_dim, 0, "the flat agent has no subgoal space");
    let spec = SacSpec {
        obs_dim: shapes.obs_dim + shapes.goal_dim,
        hidden: 32,
        action_dim: shapes.action_dim,
    };
    let sac = Sac::new(spec, &config.sac, Backend::default(), 1);
    let bundle = Bundle {
        version: 3,
        learner_instance: 1,
        method: "sac".into(),
        networks: NamedWeights::list([(networks::SAC_ACTOR, sac.actor_bytes().unwrap())]),
        counts: CountSnapshot {
            cell_size: 1.0,
            coords: vec![],
            counts: vec![],
        },
        candidates: SubgoalCandidates::default(),
        shapes: shapes.clone(),
    };
    bundle.validate(&shapes).unwrap();

    let (chunks, _, steps) = run(&config, &bundle, Mode::Train, 5);
    assert_eq!(steps, 500, "an untrained policy does not reach (0, 8)");
    assert_eq!(chunks.iter().map(|c| c.rewards.len()).sum::<usize>(), steps);
    for chunk in &chunks {
        chunk.validate(&shapes).unwrap();
        assert!(chunk.subgoals.is_empty() && chunk.high_level.is_empty());
    }
    // Evaluation acts with tanh(mu(s, g)); training draws around it.
    let policy =
        SacPolicy::from_bytes(spec, &sac.actor_bytes().unwrap(), Backend::default()).unwrap();
    let first_action = |chunks: &[EpisodeChunk]| chunks[0].actions[..shapes.action_dim].to_vec();
    let mut input = chunks[0].observations[..shapes.obs_dim].to_vec();
    input.extend_from_slice(&[0.0, 8.0]);
    let mean = policy.act(&input, None).unwrap();
    let (evaluated, _, _) = run(
        &config,
        &bundle,
        Mode::Eval {
            high_level_noise: 0.0,
        },
        5,
    );
    assert_eq!(first_action(&evaluated), mean);
    assert_ne!(first_action(&chunks), mean, "a training step is a draw");

    // A flat bundle is not a two-level run's, and the other way round.
    let two_level = self::config();
    let err = Policies::from_bundle(&two_level, &bundle).err().unwrap();
    assert!(err.to_string().contains("\"sac\""), "{err}");
}

#[test]
fn hess_actors_aim_at_the_lowest_scored_candidate_in_reach_and_say_which() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../configs/baselines/pointmaze-u-hess.toml"
    );
    let mut config = Config::load(path).unwrap();
    config.td3.hidden = 32;
    let task = csr_tasks::make("pointmaze-u", TaskOptions::default()).unwrap();
    let mut bundle = bundle(&config, &task, 1);
    // Always explore; (1, 1) scores lowest but only (2, 0) and (0, -3) are ever in reach
    // of an untrained phi near the origin: the candidate at 100 is beyond the radius of 10.
    bundle.candidates = SubgoalCandidates {
        points: vec![100.0, 100.0, 0.5, 0.5, 0.0, -3.0],
        scores: vec![-5.0, 1.0, 2.0],
        probability: 1.0,
        push: 2.5,
    };
    bundle.validate(&bundle.shapes.clone()).unwrap();
    let (chunks, _, _) = run(&config, &bundle, Mode::Train, 5);
    let decisions: Vec<_> = chunks.iter().flat_map(|c| &c.high_level).collect();
    assert!(!decisions.is_empty());
    let range = config.hierarchy.subgoal_range;
    for d in &decisions {
        assert!(d.by_count, "p = 1: every decision explores");
        assert_eq!(d.candidate, vec![0.5, 0.5], "the best candidate in reach");
        assert!(d.action.iter().all(|a| a.abs() <= range));
    }
    // Without candidates a HESS actor asks pi_h.
    bundle.candidates = SubgoalCandidates::default();
    let (chunks, _, _) = run(&config, &bundle, Mode::Train, 5);
    assert!(
        chunks
            .iter()
            .flat_map(|c| &c.high_level)
            .all(|d| !d.by_count && d.candidate.is_empty())
    );
}

#[test]
fn hlps_actors_step_subgoals_with_the_gp_over_each_states_window() {
    use csr_agent::method::hlps::gp_smoothing::GpKernel;
    use csr_agent::subgoal_space::SubgoalEncoder;
    let mut config = config();
    config.method = csr_config::Method::Hlps;
    (config.exploration.rnd, config.exploration.count) = (false, false);
    let task = csr_tasks::make("pointmaze-u", TaskOptions::default()).unwrap();
    let shapes = csr_agent::policies::shapes(&config, &task);
    let kernel = GpKernel {
        log_signal: 1.0,
        log_length: 0.0,
        log_noise: -2.0,
    };
    let mut bundle = bundle(&config, &task, 1);
    let err = Policies::from_bundle(&config, &bundle).err().unwrap();
    assert!(
        err.to_string().contains("no network \"subgoal_gp\""),
        "{err}"
    );
    bundle.networks.push(NamedWeights {
        name: networks::SUBGOAL_GP.into(),
        bytes: kernel.to_bytes().unwrap(),
    });
    let (chunks, _, steps) = run(&config, &bundle, Mode::Train, 5);
    let phi_c = causal_encoder(&config, &bundle);
    let encoder = SubgoalEncoder::new(config.representation.subgoal_space, phi_c.clone())
        .with_smoothing(kernel, config.hlps.window);
    let obs_dim = shapes.obs_dim;
    let (observations, subgoals) = episode_rows(&chunks, obs_dim);
    let z = encoder.encode_trajectory(&observations).unwrap();
    let phi = phi_c.encode_rows(&observations).unwrap();
    let (k, h) = (shapes.subgoal_dim, config.hierarchy.subgoal_interval);
    let (mut gp_fits, mut phi_fits) = (true, true);
    for t in (1..steps).filter(|t| t % h != 0) {
        for d in 0..k {
            let found = subgoals[t * k + d];
            let by = |z: &[f32]| subgoals[(t - 1) * k + d] + z[(t - 1) * k + d] - z[t * k + d];
            gp_fits &= (by(&z) - found).abs() < 1e-4;
            phi_fits &= (by(&phi) - found).abs() < 1e-4;
        }
    }
    assert!(gp_fits, "sg_t = sg_t-1 + z_t-1 - z_t with the GP's z");
    assert!(!phi_fits, "and not with phi alone");
    let with_gp = |bytes: Vec<u8>| {
        let mut other = bundle.clone();
        let gp = other
            .networks
            .iter_mut()
            .find(|n| n.name == networks::SUBGOAL_GP)
            .unwrap();
        gp.bytes = bytes;
        Policies::from_bundle(&config, &other)
            .err()
            .map(|e| e.to_string())
    };
    assert!(with_gp(vec![1, 2, 3]).is_some(), "garbage is refused");
    let tiny_noise = GpKernel {
        log_noise: -60.0,
        ..kernel
    };
    let err = with_gp(tiny_noise.to_bytes().unwrap()).expect("refused");
    assert!(err.contains("log_noise"), "{err}");
}
