//! The losses of one short seeded run of each method through the [`Trainer`], pinned. CSR's:
//! both TD3 levels, the representation, RND, the counts and HIRO's correction, on the two
//! update threads, computed by the code before the trainer was split into a two-level and a
//! flat agent (commit 5c7b50e, 2026-12-17). The baselines': the sum of each loss and
//! diagnostic over the run, computed by the code before the method seam (commit 5b225fd,
//! 2026-12-25). Any change to what a method's learner computes moves them.
//!
//! burn seeds its initialisation per device, so models built by tests on other threads of the
//! same process would draw from the same generator: the tests take [`SERIAL`] first.

use csr_agent::assembly::Episode;
use csr_agent::device::Backend;
use csr_agent::trainer::Trainer;
use csr_config::{Config, Method, SubgoalSpace};
use csr_protocol::{HighLevelDecision, Shapes};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use std::sync::Mutex;

/// Held by each test while it builds and trains models (see the module's doc).
static SERIAL: Mutex<()> = Mutex::new(());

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
    let (mut config, shapes) = csr_agent::bench::small_run();
    assert_eq!(config.hierarchy.subgoal_interval, H);
    config.hierarchy.off_policy_correction = true;
    config.representation.update_every_episodes = 2;
    config.representation.updates_per_round = 2;
    config.representation.batch_size = 8;
    config.exploration.rnd_update_every_episodes = 2;
    config.exploration.rnd_updates_per_round = 2;
    (config, shapes)
}

/// Six episodes (`episode` of 0 to 5) each followed by an update round: every round's
/// `losses/...` and `diagnostics/...` in the order the trainer reports them, and the CRC-32 of
/// the checkpoint's `learner.state` at the end.
fn run(
    config: &Config,
    shapes: Shapes,
    episode: fn(u64) -> Episode,
) -> (Vec<(&'static str, f32)>, u32) {
    let _serial = SERIAL
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner());
    let mut trainer = Trainer::new(config, shapes, Backend::Flex).unwrap();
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
        .find(|(name, _)| *name == csr_agent::trainer::state_files::LEARNER)
        .unwrap()
        .1;
    (got, crc32fast::hash(&learner_state))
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
    let (got, crc) = run(&config, shapes, episode);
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

/// [`config`] as `method`, with the switches its validation asks for and its own rounds due
/// within the six episodes.
fn baseline(method: Method) -> (Config, Shapes) {
    let (mut config, mut shapes) = config();
    config.method = method;
    let r = &mut config.representation;
    match method {
        Method::Lesson | Method::Hess | Method::Hlps => {
            (r.rec_coef, r.dyn_coef, r.nce_coef) = (0.0, 0.0, 0.0);
            r.slowness_coef = 1.0;
            r.stb_coef = if method == Method::Hess { 0.001 } else { 0.0 };
        }
        Method::Hrac => r.subgoal_space = SubgoalSpace::Xy,
        Method::Csr | Method::Sac => {}
    }
    (config.exploration.rnd, config.exploration.count) = (false, false);
    config.hess.novelty_every_episodes = 2;
    config.hess.potential_after_episodes = 3;
    config.hess.late_stability_after_episodes = 3;
    config.hess.success_window_episodes = 2;
    config.hlps.gp_every_episodes = 3;
    config.hlps.gp_updates_per_round = 4;
    config.hlps.gp_batch_size = 6;
    config.adjacency.update_every_episodes = 2;
    config.adjacency.updates_per_round = 5;
    (config.adjacency.hidden, config.adjacency.embedding_dim) = (16, 8);
    if method == Method::Hlps {
        config.hierarchy.off_policy_correction = false;
    }
    if method == Method::Sac {
        config.hierarchy.off_policy_correction = false;
        (
            config.sac.hidden,
            config.sac.batch_size,
            config.sac.warmup_steps,
        ) = (16, 16, 0);
        shapes.subgoal_dim = 0;
    }
    (config, shapes)
}

/// [`episode`] for HESS: every decision explored from the candidate (1, 1).
fn explored_episode(id: u64) -> Episode {
    let mut episode = episode(id);
    for decision in &mut episode.high_level {
        (decision.by_count, decision.candidate) = (true, vec![1.0, 1.0]);
    }
    episode
}

/// [`episode`] for SAC: no subgoals, and a success on the last step.
fn flat_episode(id: u64) -> Episode {
    let mut episode = episode(id);
    episode.subgoals.clear();
    episode.high_level.clear();
    episode.rewards[STEPS - 1] = 1.0;
    (episode.terminated, episode.truncated) = (true, false);
    episode
}

/// Each key of `got` in the order it first appears, with its count and its sum.
fn sums(got: &[(&'static str, f32)]) -> Vec<(&'static str, usize, f64)> {
    let mut sums: Vec<(&'static str, usize, f64)> = Vec::new();
    for &(key, value) in got {
        match sums.iter_mut().find(|(k, _, _)| *k == key) {
            Some((_, n, sum)) => (*n, *sum) = (*n + 1, *sum + f64::from(value)),
            None => sums.push((key, 1, f64::from(value))),
        }
    }
    sums
}

/// Per baseline: the CRC-32 of `learner.state` and each key's count and sum over the run.
type Pinned = (Method, u32, &'static [(&'static str, usize, f64)]);

#[test]
fn a_seeded_run_of_each_baseline_computes_its_pinned_sums() {
    let pinned: &[Pinned] = &[
        (
            Method::Lesson,
            412338274,
            &[
                ("low_critic_loss", 6, 10.988277047872543),
                ("low_actor_loss", 6, 10.851066410541534),
                ("low_q_values", 6, -10.851304531097412),
                ("high_relabelled_fraction", 6, 5.552083313465118),
                ("high_critic_loss", 6, 2.483743667602539),
                ("high_actor_loss", 6, -1.5465341359376907),
                ("high_q_values", 6, 1.511251151561737),
                ("slowness_loss", 3, 2.8553548455238342),
                ("repr_loss", 3, 2.8553548455238342),
                ("subgoal_reach_rate", 3, 0.0),
                ("subgoal_explored_share", 3, 1.0000000298023224),
                ("subgoal_on_bound", 3, 0.0),
                ("subgoal_offset", 3, 25.74958848953247),
                ("subgoal_distance_left", 3, 25.9257869720459),
                ("high_external_reward", 3, 0.3333333432674408),
                ("high_intrinsic_reward", 3, 1.739999771118164),
            ],
        ),
        (
            Method::Hrac,
            3827083409,
            &[
                ("low_critic_loss", 6, 16.082307755947113),
                ("low_actor_loss", 6, 11.524865746498108),
                ("low_q_values", 6, -11.60626232624054),
                ("high_relabelled_fraction", 6, 5.687499940395355),
                ("high_critic_loss", 6, 2.658107876777649),
                ("high_actor_loss", 6, -1.561041995882988),
                ("high_q_values", 6, 1.5311949402093887),
                ("adjacency_loss", 3, 0.6978802531957626),
                ("adjacency_adjacent_fraction", 3, 0.9718749821186066),
                ("adjacency_cells", 3, 204.0),
                ("adjacency_edges", 3, 1881.0),
                ("subgoal_reach_rate", 3, 0.0),
                ("subgoal_explored_share", 3, 1.0000000298023224),
                ("subgoal_on_bound", 3, 0.0),
                ("subgoal_offset", 3, 25.74958848953247),
                ("subgoal_distance_left", 3, 25.165730953216553),
                ("high_external_reward", 3, 0.3333333432674408),
                ("high_intrinsic_reward", 3, 1.739999771118164),
                ("high_adjacency_penalty", 4, 0.0),
            ],
        ),
        (
            Method::Hess,
            1445508303,
            &[
                ("low_critic_loss", 6, 10.988728314638138),
                ("low_actor_loss", 6, 10.851000368595123),
                ("low_q_values", 6, -10.851206064224243),
                ("high_relabelled_fraction", 6, 5.5),
                ("high_critic_loss", 6, 2.6179364025592804),
                ("high_actor_loss", 6, -1.563758298754692),
                ("high_q_values", 6, 1.5411421060562134),
                ("stb_loss", 3, 0.0001311996966251172),
                ("slowness_loss", 3, 2.7973554134368896),
                ("repr_loss", 3, 2.7973655462265015),
                ("subgoal_reach_rate", 3, 0.0),
                ("subgoal_explored_share", 3, 3.0),
                ("subgoal_on_bound", 3, 0.0),
                ("subgoal_offset", 3, 25.74958848953247),
                ("subgoal_distance_left", 3, 25.92072582244873),
                ("high_external_reward", 3, 0.3333333432674408),
                ("high_intrinsic_reward", 3, 1.739999771118164),
                ("hess_cells", 3, 9.0),
                ("hess_probability", 3, 1.7310585975646973),
                ("hess_potential", 3, 307.0671501159668),
            ],
        ),
        (
            Method::Hlps,
            3664038301,
            &[
                ("low_critic_loss", 6, 10.990700244903564),
                ("low_actor_loss", 6, 10.85197788476944),
                ("low_q_values", 6, -10.852220237255096),
                ("high_critic_loss", 6, 2.541256010532379),
                ("high_actor_loss", 6, -1.5443722307682037),
                ("high_q_values", 6, 1.4777604192495346),
                ("slowness_loss", 3, 2.8721981048583984),
                ("repr_loss", 3, 2.8721981048583984),
                ("subgoal_reach_rate", 3, 0.0),
                ("subgoal_explored_share", 3, 1.0000000298023224),
                ("subgoal_on_bound", 3, 0.0),
                ("subgoal_offset", 3, 25.74958848953247),
                ("subgoal_distance_left", 3, 25.921897888183594),
                ("high_external_reward", 3, 0.3333333432674408),
                ("high_intrinsic_reward", 3, 1.739999771118164),
                ("gp_loss", 2, 2.4881550073623657),
                ("gp_log_signal", 2, 2.0),
                ("gp_log_length", 2, 0.002015258534811437),
                ("gp_log_noise", 2, -6.0),
            ],
        ),
        (
            Method::Sac,
            3696569708,
            &[
                ("sac_critic_loss", 6, 7.444544434547424),
                ("sac_actor_loss", 6, -11.04868346452713),
                ("sac_alpha_loss", 6, 16.64983034133911),
                ("sac_alpha", 6, 5.676007390022278),
                ("sac_entropy", 6, 5.661455512046814),
                ("sac_q_values", 6, 6.351545691490173),
            ],
        ),
    ];
    let mut listing = String::new();
    let mut mismatches = Vec::new();
    for &(method, crc, keys) in pinned {
        let (config, shapes) = baseline(method);
        let episodes: fn(u64) -> Episode = match method {
            Method::Hess => explored_episode,
            Method::Sac => flat_episode,
            _ => episode,
        };
        let (got, got_crc) = run(&config, shapes, episodes);
        let got = sums(&got);
        listing += &format!("        (Method::{method:?}, {got_crc}, &[\n");
        for (key, n, sum) in &got {
            listing += &format!("            ({key:?}, {n}, {sum:?}),\n");
        }
        listing += "        ]),\n";
        let agrees = got_crc == crc
            && got.len() == keys.len()
            && got.iter().zip(keys).all(|((k, n, g), (pk, pn, e))| {
                k == pk && n == pn && (g - e).abs() <= 1e-6 + 1e-4 * e.abs()
            });
        if !agrees {
            mismatches.push(method);
        }
    }
    assert!(
        mismatches.is_empty(),
        "{mismatches:?} moved; got:\n{listing}"
    );
}
