//! The shipped `configs/*.toml` load, and bad files are refused with errors naming key and file.

use std::path::PathBuf;

use csr_config::{Config, ConfigError};

fn configs_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../configs")
}

fn antmaze_u_text() -> String {
    std::fs::read_to_string(configs_dir().join("antmaze-u.toml")).unwrap()
}

#[test]
fn every_shipped_config_loads_and_names_its_own_task() {
    let mut seen = 0;
    for entry in std::fs::read_dir(configs_dir()).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "toml") {
            let config = Config::load(&path).unwrap_or_else(|e| panic!("{e}"));
            let stem = path.file_stem().unwrap().to_str().unwrap();
            // A variant of a task's config says what it varies after the task's name.
            let variant = stem.strip_suffix("-distractors");
            assert_eq!(
                variant.unwrap_or(stem),
                config.task.name,
                "{} trains another task than its name says",
                path.display()
            );
            seen += usize::from(variant.is_none());
        }
    }
    assert_eq!(seen, 8, "one config per task");
}

#[test]
fn the_distractor_config_is_antmaze_u_with_two_distractors_and_nothing_else() {
    let plain = Config::load(configs_dir().join("antmaze-u.toml")).unwrap();
    let distractors = Config::load(configs_dir().join("antmaze-u-distractors.toml")).unwrap();
    assert_eq!(distractors.task.distractors, 2);
    let mut expected = plain;
    expected.task.distractors = 2;
    assert_eq!(distractors.to_toml_string(), expected.to_toml_string());
}

#[test]
fn shipped_values_follow_tables_two_and_three() {
    let u = Config::load(configs_dir().join("antmaze-u.toml")).unwrap();
    assert_eq!(u.hierarchy.subgoal_interval, 20);
    assert_eq!(u.representation.nce_coef, 5.0);
    assert_eq!(u.representation.non_causal_dim, 10);
    assert_eq!(u.exploration.intrinsic_reward_max, 0.8);
    assert_eq!(u.representation.update_every_episodes, 100);
    assert_eq!(u.exploration.rnd_update_every_episodes, 50);
    let cheetah = Config::load(configs_dir().join("halfcheetah-hurdle.toml")).unwrap();
    assert_eq!(cheetah.representation.non_causal_dim, 8);
    assert_eq!(cheetah.representation.nce_coef, 1.0);
    let s = Config::load(configs_dir().join("antmaze-s.toml")).unwrap();
    assert_eq!(s.representation.nce_coef, 0.1);
}

#[test]
fn the_defaults_are_the_papers_antmaze_u_values() {
    let file = Config::load(configs_dir().join("ablations/antmaze-u-paper.toml")).unwrap();
    let defaults = Config::from_toml_str("version = 1", "defaults").unwrap();
    assert_eq!(file, defaults);
}

#[test]
fn the_resolved_config_round_trips_through_toml() {
    let config = Config::from_toml_str(&antmaze_u_text(), "antmaze-u.toml").unwrap();
    let again = Config::from_toml_str(&config.to_toml_string(), "resolved.toml").unwrap();
    assert_eq!(config, again);
}

#[test]
fn an_unknown_key_is_named_with_the_file() {
    let text = antmaze_u_text().replace("tau = 0.005", "tau = 0.005\ntua = 1.0");
    let err = Config::from_toml_str(&text, "typo.toml").unwrap_err();
    assert!(matches!(err, ConfigError::Parse { .. }));
    let message = err.to_string();
    assert!(message.contains("typo.toml"), "{message}");
    assert!(message.contains("tua"), "{message}");
}

#[test]
fn a_wrong_type_is_named_with_the_file() {
    let text = antmaze_u_text().replace(
        "batch_size = 128\nhidden = 300",
        "batch_size = \"big\"\nhidden = 300",
    );
    let message = Config::from_toml_str(&text, "types.toml")
        .unwrap_err()
        .to_string();
    assert!(message.contains("types.toml"), "{message}");
    assert!(message.contains("batch_size"), "{message}");
}

#[test]
fn impossible_values_name_their_key() {
    for (from, to, key) in [
        (
            "subgoal_interval = 20",
            "subgoal_interval = 0",
            "hierarchy.subgoal_interval",
        ),
        ("actor_lr = 0.0001", "actor_lr = -0.0001", "td3.actor_lr"),
        (
            "count_probability = 0.3",
            "count_probability = 1.5",
            "exploration.count_probability",
        ),
        (
            "nce_temperature = 1.0",
            "nce_temperature = 0.0",
            "representation.nce_temperature",
        ),
        ("discount = 0.99", "discount = nan", "td3.discount"),
        (
            "correction_candidates = 10",
            "correction_candidates = 1",
            "hierarchy.correction_candidates",
        ),
        (
            "rate_margin_steps = 1000",
            "rate_margin_steps = 0",
            "learner.rate_margin_steps",
        ),
        (
            "update_threads = 2",
            "update_threads = 3",
            "learner.update_threads",
        ),
        (
            "eval_timeout_seconds = 300.0",
            "eval_timeout_seconds = 0.0",
            "learner.eval_timeout_seconds",
        ),
        (
            "max_non_finite_rounds = 3",
            "max_non_finite_rounds = 0",
            "learner.max_non_finite_rounds",
        ),
        (
            "nce_negatives = 32",
            "nce_negatives = 32\nnce_negative_pool = 31",
            "representation.nce_negative_pool",
        ),
        (
            "nce_negatives = 32",
            "nce_negatives = 32\nnce_negative_pool = 4097",
            "representation.nce_negative_pool",
        ),
    ] {
        let text = antmaze_u_text().replace(from, to);
        assert_ne!(text, antmaze_u_text(), "{from} not in the file");
        assert_eq!(refused_key(&text), key, "{to}");
    }
}

#[test]
fn the_negative_pool_takes_both_of_its_bounds() {
    for pool in [0, 32, 4096] {
        let text = antmaze_u_text().replace(
            "nce_negatives = 32",
            &format!("nce_negatives = 32\nnce_negative_pool = {pool}"),
        );
        let config = Config::from_toml_str(&text, "pool.toml").unwrap();
        assert_eq!(config.representation.nce_negative_pool, pool);
    }
}

/// The key a config text is refused for (as `bad.toml`); panics unless it is refused as
/// [`ConfigError::Invalid`] naming that file.
fn refused_key(text: &str) -> String {
    match Config::from_toml_str(text, "bad.toml").unwrap_err() {
        ConfigError::Invalid { file, key, .. } => {
            assert_eq!(file, "bad.toml");
            key
        }
        other => panic!("expected Invalid, got {other}"),
    }
}

/// `text` with `from` replaced by `to` is refused naming `key` (and `from` is in `text`).
fn assert_edit_refused(text: &str, from: &str, to: &str, key: &str) {
    let edited = text.replace(from, to);
    assert_ne!(edited, text, "{from} not in the file");
    assert_eq!(refused_key(&edited), key, "{to}");
}

#[test]
fn a_config_of_another_schema_version_is_refused() {
    let text = antmaze_u_text().replace("version = 1", "version = 7");
    let message = Config::from_toml_str(&text, "v7.toml")
        .unwrap_err()
        .to_string();
    assert!(message.contains("`version`"), "{message}");
}

#[test]
fn a_missing_file_is_named() {
    let message = Config::load("/nonexistent/csr.toml")
        .unwrap_err()
        .to_string();
    assert!(message.contains("/nonexistent/csr.toml"), "{message}");
}

#[test]
fn every_ablation_config_loads_and_trains_antmaze_u() {
    let mut seen = 0;
    for entry in std::fs::read_dir(configs_dir().join("ablations")).unwrap() {
        let path = entry.unwrap().path();
        let config = Config::load(&path).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(config.task.name, "antmaze-u", "{}", path.display());
        seen += 1;
    }
    assert!(seen >= 4, "the ablations of docs/method.md's table");
}

#[test]
fn xy_subgoals_need_a_two_dimensional_subgoal_space() {
    let text = antmaze_u_text()
        .replace("subgoal_space = \"learned\"", "subgoal_space = \"xy\"")
        .replace("causal_dim = 2", "causal_dim = 3");
    let message = Config::from_toml_str(&text, "xy.toml")
        .unwrap_err()
        .to_string();
    assert!(message.contains("representation.causal_dim"), "{message}");
    let bad_mode = antmaze_u_text().replace(
        "intrinsic_reward = \"recomputed\"",
        "intrinsic_reward = \"stale\"",
    );
    let message = Config::from_toml_str(&bad_mode, "mode.toml")
        .unwrap_err()
        .to_string();
    assert!(message.contains("intrinsic_reward"), "{message}");
}

#[test]
fn overrides_set_keys_and_name_the_bad_ones() {
    let file = configs_dir().join("antmaze-u.toml");
    let set = |overrides: &[&str]| {
        let overrides: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
        Config::load_with_overrides(&file, &overrides)
    };
    let config = set(&[
        "td3.actor_lr=0.0003",
        "representation.subgoal_space=xy",
        "exploration.rnd = false",
    ])
    .unwrap();
    assert_eq!(config.td3.actor_lr, 0.0003);
    assert_eq!(
        config.representation.subgoal_space,
        csr_config::SubgoalSpace::Xy
    );
    assert!(!config.exploration.rnd);
    // Later overrides win.
    assert_eq!(set(&["td3.tau=0.1", "td3.tau=0.2"]).unwrap().td3.tau, 0.2);

    let unknown = set(&["td3.actor_rate=1"]).unwrap_err().to_string();
    assert!(
        unknown.contains("actor_rate") && unknown.contains("--set"),
        "{unknown}"
    );
    let impossible = set(&["td3.actor_lr=-1"]).unwrap_err().to_string();
    assert!(impossible.contains("td3.actor_lr"), "{impossible}");
    let wrong_type = set(&["td3.batch_size=big"]).unwrap_err().to_string();
    assert!(wrong_type.contains("batch_size"), "{wrong_type}");
    for malformed in ["td3.actor_lr", "actor_lr=1", "td3.a.b=1", ".x=1"] {
        let message = set(&[malformed]).unwrap_err().to_string();
        assert!(message.contains(malformed), "{message}");
    }
}

#[test]
fn every_baseline_config_loads_and_names_its_method_and_task() {
    let mut seen = 0;
    for entry in std::fs::read_dir(configs_dir().join("baselines")).unwrap() {
        let path = entry.unwrap().path();
        let config = Config::load(&path).unwrap_or_else(|e| panic!("{e}"));
        let stem = path.file_stem().unwrap().to_str().unwrap();
        assert_eq!(
            stem,
            format!("{}-{}", config.task.name, config.method.name()),
            "<task>-<method>.toml"
        );
        seen += 1;
    }
    assert!(seen >= 1);
}

/// `(section, key, comment)` of every `key = value` line of a config's text (section `""`
/// before the first header; comment `""` where the line has none).
fn assignments(text: &str) -> Vec<(String, String, String)> {
    let mut section = String::new();
    let mut found = Vec::new();
    for line in text.lines() {
        if let Some(name) = line.strip_prefix('[') {
            section = name.split(']').next().unwrap().to_string();
        } else if let Some((key, rest)) = line.split_once('=')
            && !key.trim_start().starts_with('#')
        {
            let comment = rest.split_once('#').map_or("", |(_, c)| c.trim_start());
            found.push((section.clone(), key.trim().to_string(), comment.to_string()));
        }
    }
    found
}

/// The config file `name` of `configs/` as loaded, every key resolved, as a TOML table.
fn resolved(name: &str) -> toml::Table {
    let config = Config::load(configs_dir().join(name)).unwrap_or_else(|e| panic!("{e}"));
    toml::from_str(&config.to_toml_string()).unwrap()
}

#[test]
fn antmaze_u_baselines_differ_from_csrs_config_only_in_their_marked_lines() {
    let csr = resolved("antmaze-u.toml");
    let csr_text = antmaze_u_text();
    let csr_keys: Vec<(String, String)> = assignments(&csr_text)
        .into_iter()
        .map(|(section, key, _)| (section, key))
        .collect();
    // The sections of CSR's file; a section only a baseline's file has is that method's own.
    let shared: Vec<String> = csr_text
        .lines()
        .filter_map(|l| l.strip_prefix('[')?.split(']').next().map(String::from))
        .collect();
    for (method, tags) in [
        ("lesson", &["lesson"][..]),
        ("hess", &["lesson", "hess"]),
        ("hlps", &["lesson", "hlps"]),
        ("hrac", &["hrac"]),
    ] {
        let name = format!("baselines/antmaze-u-{method}.toml");
        let text = std::fs::read_to_string(configs_dir().join(&name)).unwrap();
        let marked: Vec<(String, String)> = assignments(&text)
            .into_iter()
            .filter(|(_, _, comment)| tags.iter().any(|t| comment.starts_with(&format!("{t}:"))))
            .map(|(section, key, _)| (section, key))
            .collect();
        let baseline = resolved(&name);
        for (section, values) in &baseline {
            let Some(values) = values.as_table() else {
                let same = csr.get(section) == Some(values);
                assert!(same || section == "method", "{method}: top-level {section}");
                continue;
            };
            if !shared.contains(section) {
                continue;
            }
            for (key, value) in values {
                let at = (section.clone(), key.clone());
                let differs = csr[section.as_str()].get(key) != Some(value);
                let is_marked = marked.contains(&at);
                // A changed value is marked; a marked value is changed, or one CSR's file
                // leaves to its default (a method naming its own setting).
                let explained = if differs {
                    is_marked
                } else {
                    !is_marked || !csr_keys.contains(&at)
                };
                assert!(
                    explained,
                    "{method}: {section}.{key} is {value} (marked: {is_marked}); a baseline \
                     differs from configs/antmaze-u.toml exactly in its marked lines"
                );
            }
        }
    }
    // The flat SAC shares the task, the evaluation and the run's schedules.
    let sac = resolved("baselines/antmaze-u-sac.toml");
    for section in ["task", "learner"] {
        assert_eq!(sac[section], csr[section], "sac: [{section}]");
    }
}

#[test]
fn every_task_carries_antmaze_us_departures() {
    let u: toml::Table = toml::from_str(
        &Config::load(configs_dir().join("antmaze-u.toml"))
            .unwrap()
            .to_toml_string(),
    )
    .unwrap();
    let departures: Vec<(String, String)> = assignments(&antmaze_u_text())
        .into_iter()
        .filter(|(_, _, comment)| comment.starts_with("departure"))
        .map(|(section, key, _)| (section, key))
        .collect();
    assert_eq!(departures.len(), 8, "{departures:?}");
    // Hindsight goals need a maze (`csr train` refuses them elsewhere), and the segment cost
    // is HER's form of the reward: both stay off on the cheetah and the reacher.
    let maze_only = ["hindsight_goals", "segment_cost"];
    for (task, maze) in [
        ("antmaze-s", true),
        ("antmaze-w", true),
        ("ant-fourrooms", true),
        ("antpush", true),
        ("halfcheetah-hurdle", false),
        ("reacher3d", false),
    ] {
        let name = format!("{task}.toml");
        let text = std::fs::read_to_string(configs_dir().join(&name)).unwrap();
        let config = resolved(&name);
        let marked = assignments(&text);
        for (section, key) in &departures {
            let carried = maze || !maze_only.contains(&key.as_str());
            let value = &config[section.as_str()][key.as_str()];
            assert_eq!(
                value == &u[section.as_str()][key.as_str()],
                carried,
                "{task}: {section}.{key} = {value}"
            );
            let is_marked = marked.iter().any(|(s, k, comment)| {
                (s, k) == (section, key) && comment.starts_with("departure")
            });
            assert_eq!(
                is_marked, carried,
                "{task}: {section}.{key} marked `departure`"
            );
        }
    }
}

#[test]
fn a_method_holds_the_sections_to_its_own_terms() {
    let lesson = || {
        std::fs::read_to_string(configs_dir().join("baselines/pointmaze-u-lesson.toml")).unwrap()
    };
    // CSR with LESSON's term
    let csr = antmaze_u_text().replace("stb_coef = 0.1", "stb_coef = 0.1\nslowness_coef = 1.0");
    assert_eq!(refused_key(&csr), "representation.slowness_coef");
    // LESSON with one of CSR's terms or explorations, or without its own term
    for (from, to, key) in [
        (
            "nce_coef = 0.0",
            "nce_coef = 5.0",
            "representation.nce_coef",
        ),
        (
            "rec_coef = 0.0",
            "rec_coef = 2.0",
            "representation.rec_coef",
        ),
        ("count = false", "count = true", "exploration.count"),
        (
            "slowness_coef = 1.0",
            "slowness_coef = 0.0",
            "representation.slowness_coef",
        ),
        (
            "subgoal_space = \"learned\"",
            "subgoal_space = \"xy\"",
            "representation.subgoal_space",
        ),
        (
            "slowness_margin = 1.0",
            "slowness_margin = 0.0",
            "representation.slowness_margin",
        ),
    ] {
        assert_edit_refused(&lesson(), from, to, key);
    }
    let unknown = lesson().replace("method = \"lesson\"", "method = \"hiro\"");
    let message = Config::from_toml_str(&unknown, "m.toml")
        .unwrap_err()
        .to_string();
    assert!(
        message.contains("method") && message.contains("hiro"),
        "{message}"
    );
}

#[test]
fn hess_needs_the_slowness_and_stability_terms_and_no_csr_bonus() {
    let hess =
        || std::fs::read_to_string(configs_dir().join("baselines/pointmaze-u-hess.toml")).unwrap();
    let config = Config::from_toml_str(&hess(), "hess.toml").unwrap();
    assert!(config.method.learns_subgoal_space());
    assert_eq!(config.hess.candidate_distance, 10.0);
    for (from, to, key) in [
        (
            "nce_coef = 0.0",
            "nce_coef = 5.0",
            "representation.nce_coef",
        ),
        ("count = false", "count = true", "exploration.count"),
        ("rnd = false", "rnd = true", "exploration.rnd"),
        (
            "stb_coef = 0.0005",
            "stb_coef = 0.0",
            "representation.stb_coef",
        ),
        (
            "slowness_coef = 1.0",
            "slowness_coef = 0.0",
            "representation.slowness_coef",
        ),
        (
            "novelty_discount = 0.99",
            "novelty_discount = 1.5",
            "hess.novelty_discount",
        ),
        (
            "candidate_distance = 10.0",
            "candidate_distance = 0.0",
            "hess.candidate_distance",
        ),
        (
            "novelty_every_episodes = 2",
            "novelty_every_episodes = 0",
            "hess.novelty_every_episodes",
        ),
    ] {
        assert_edit_refused(&hess(), from, to, key);
    }
}

#[test]
fn hlps_needs_the_slowness_space_no_correction_and_kernel_values_in_range() {
    let hlps =
        || std::fs::read_to_string(configs_dir().join("baselines/pointmaze-u-hlps.toml")).unwrap();
    let config = Config::from_toml_str(&hlps(), "hlps.toml").unwrap();
    assert!(config.method.learns_subgoal_space());
    assert_eq!(config.hlps.window, 3);
    for (from, to, key) in [
        (
            "stb_coef = 0.0",
            "stb_coef = 0.01",
            "representation.stb_coef",
        ),
        ("count = false", "count = true", "exploration.count"),
        ("rnd = false", "rnd = true", "exploration.rnd"),
        (
            "off_policy_correction = false",
            "off_policy_correction = true",
            "hierarchy.off_policy_correction",
        ),
        (
            "slowness_coef = 1.0",
            "slowness_coef = 0.0",
            "representation.slowness_coef",
        ),
        ("window = 3", "window = 0", "hlps.window"),
        ("window = 3", "window = 17", "hlps.window"),
        (
            "gp_batch_size = 100",
            "gp_batch_size = 513",
            "hlps.gp_batch_size",
        ),
        ("gp_lr = 0.00001", "gp_lr = 0.0", "hlps.gp_lr"),
        (
            "gp_every_episodes = 100",
            "gp_every_episodes = 0",
            "hlps.gp_every_episodes",
        ),
        ("log_noise = -3.0", "log_noise = 0.0", "hlps.log_noise"),
        (
            "log_length_range = [-1.0, 1.0]",
            "log_length_range = [1.0, -1.0]",
            "hlps.log_length_range",
        ),
        (
            "log_length_range = [-1.0, 1.0]",
            "log_length_range = [-30.0, 1.0]",
            "hlps.log_length_range",
        ),
        // noise 20.5 e-folds below the signal: no Cholesky factor of a repeated state
        (
            "log_noise_range = [-3.0, -1.0]",
            "log_noise_range = [-19.5, -1.0]",
            "hlps.log_noise_range",
        ),
    ] {
        assert_edit_refused(&hlps(), from, to, key);
    }
}

#[test]
fn hrac_needs_the_xy_space_no_bonus_and_sane_margins() {
    let hrac =
        || std::fs::read_to_string(configs_dir().join("baselines/pointmaze-u-hrac.toml")).unwrap();
    let config = Config::from_toml_str(&hrac(), "hrac.toml").unwrap();
    assert!(!config.method.learns_subgoal_space());
    assert_eq!(
        config.adjacency.k_steps(config.hierarchy.subgoal_interval),
        5
    );
    for (from, to, key) in [
        (
            "subgoal_space = \"xy\"",
            "subgoal_space = \"learned\"",
            "representation.subgoal_space",
        ),
        ("count = false", "count = true", "exploration.count"),
        ("rnd = false", "rnd = true", "exploration.rnd"),
        (
            "margin_neg = 1.2",
            "margin_neg = 0.9",
            "adjacency.margin_neg",
        ),
        ("cell_size = 0.5", "cell_size = 0.0", "adjacency.cell_size"),
        ("k = 0 ", "k = 1 ", "adjacency.k"),
        (
            "updates_per_round = 500",
            "updates_per_round = 0",
            "adjacency.updates_per_round",
        ),
    ] {
        assert_edit_refused(&hrac(), from, to, key);
    }
    // k = 0 takes H, which must then be at least 2 as well.
    assert_edit_refused(
        &hrac(),
        "subgoal_interval = 5",
        "subgoal_interval = 1",
        "adjacency.k",
    );
    // Other methods ignore the section, as its docs say.
    let csr = antmaze_u_text() + "\n[adjacency]\nmargin_neg = 0.5\n";
    Config::from_toml_str(&csr, "csr.toml").unwrap();
}

#[test]
fn sac_is_flat_and_refuses_the_switches_of_a_hierarchy() {
    let sac =
        || std::fs::read_to_string(configs_dir().join("baselines/pointmaze-u-sac.toml")).unwrap();
    let config = Config::from_toml_str(&sac(), "sac.toml").unwrap();
    assert!(!config.method.is_hierarchical() && !config.method.learns_subgoal_space());
    assert_eq!(config.subgoal_dim(), 0);
    assert_eq!((config.sac.hidden, config.sac.batch_size), (256, 256));
    for (from, to, key) in [
        ("rnd = false", "rnd = true", "exploration.rnd"),
        ("count = false", "count = true", "exploration.count"),
        (
            "off_policy_correction = false",
            "off_policy_correction = true",
            "hierarchy.off_policy_correction",
        ),
        (
            "hindsight_goals = 0",
            "hindsight_goals = 4",
            "hierarchy.hindsight_goals",
        ),
        ("tau = 0.005", "tau = 0.0", "sac.tau"),
        ("alpha_lr = 0.0003", "alpha_lr = -1.0", "sac.alpha_lr"),
        (
            "initial_alpha = 1.0",
            "initial_alpha = 0.0",
            "sac.initial_alpha",
        ),
        ("batch_size = 256", "batch_size = 0", "sac.batch_size"),
    ] {
        assert_edit_refused(&sac(), from, to, key);
    }
    // Other methods ignore the section, as its docs say.
    let csr = antmaze_u_text() + "\n[sac]\ntau = 0.0\n";
    Config::from_toml_str(&csr, "csr.toml").unwrap();
}
