//! Cross-process tests of the `csr` binary: a learner and two actor processes on loopback
//! (issue 4), run on PointMaze-U with a small, fast config.

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

mod common;

use common::{CSR, repo, scratch};

/// `configs/pointmaze-u.toml` with the schedule shrunk so that a few thousand steps exercise
/// every part: warm-up, TD3 rounds, representation and RND rounds, an evaluation.
fn small_config(dir: &Path) -> PathBuf {
    let text = std::fs::read_to_string(repo().join("configs/pointmaze-u.toml")).unwrap();
    let replacements = [
        ("hidden = 300", "hidden = 64"),
        ("warmup_steps = 5000", "warmup_steps = 500"),
        ("low_updates_per_step = 1.0", "low_updates_per_step = 0.1"),
        (
            "high_updates_per_step = 0.1",
            "high_updates_per_step = 0.01",
        ),
        ("update_every_episodes = 20", "update_every_episodes = 2"),
        ("updates_per_round = 100", "updates_per_round = 5"),
        (
            "rnd_update_every_episodes = 50",
            "rnd_update_every_episodes = 2",
        ),
        ("rnd_updates_per_round = 50", "rnd_updates_per_round = 5"),
        // The whole method (RND included), whatever the smoke task's own choice.
        ("rnd = false", "rnd = true"),
        ("eval_every_steps = 10000", "eval_every_steps = 1500"),
        ("eval_episodes = 10", "eval_episodes = 2"),
    ];
    let mut small = text.clone();
    for (from, to) in replacements {
        assert!(
            small.contains(from),
            "{from} is not in configs/pointmaze-u.toml"
        );
        small = small.replacen(from, to, 1);
    }
    let path = dir.join("pointmaze-u-small.toml");
    std::fs::write(&path, small).unwrap();
    path
}

fn spawn(args: &[&str], log: &Path) -> Child {
    let file = std::fs::File::create(log).unwrap();
    Command::new(CSR)
        .args(args)
        .env("RUST_LOG", "info")
        .stdout(file.try_clone().unwrap())
        .stderr(file)
        .spawn()
        .unwrap()
}

/// Rows `(env_step, key, value)` of a run's metrics.csv.
fn metrics(run_dir: &Path) -> Vec<(u64, String, f64)> {
    let Ok(text) = std::fs::read_to_string(run_dir.join("metrics.csv")) else {
        return Vec::new();
    };
    text.lines()
        .skip(1)
        .filter_map(|line| {
            let mut parts = line.split(',');
            let step = parts.next()?.parse().ok()?;
            let _wall = parts.next()?;
            let key = parts.next()?.to_string();
            let value = parts.next()?.parse().ok()?;
            Some((step, key, value))
        })
        .collect()
}

fn values(rows: &[(u64, String, f64)], key: &str) -> Vec<f64> {
    rows.iter().filter(|r| r.1 == key).map(|r| r.2).collect()
}

fn wait_for(what: &str, timeout: Duration, mut done: impl FnMut() -> bool) {
    let deadline = Instant::now() + timeout;
    while !done() {
        assert!(Instant::now() < deadline, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(200));
    }
}

fn log_text(path: &Path) -> String {
    let mut text = String::new();
    if let Ok(mut f) = std::fs::File::open(path) {
        let _ = f.read_to_string(&mut text);
    }
    text
}

fn exit_within(child: &mut Child, timeout: Duration, log: &Path) -> std::process::ExitStatus {
    let deadline = Instant::now() + timeout;
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            return status;
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            panic!("process did not exit in time; log:\n{}", log_text(log));
        }
        std::thread::sleep(Duration::from_millis(200));
    }
}

/// The distributed run's `--steps`: long enough that an actor is killed mid-run.
const TOTAL_STEPS: u64 = 12_000;

/// PointMaze-U's episode length (a training episode ends earlier only on success).
const EPISODE_STEPS: u64 = 500;

#[test]
fn learner_and_two_actors_train_evaluate_checkpoint_and_survive_a_killed_actor() {
    let dir = scratch("distributed");
    let config = small_config(&dir);
    let run_dir = dir.join("run");
    let endpoint = {
        let port = std::net::TcpListener::bind("127.0.0.1:0")
            .unwrap()
            .local_addr()
            .unwrap()
            .port();
        format!("tcp/127.0.0.1:{port}")
    };
    let run_id = format!("it{}", std::process::id());
    let learner_log = dir.join("learner.log");
    let mut learner = spawn(
        &[
            "learner",
            "--config",
            config.to_str().unwrap(),
            "--listen",
            &endpoint,
            "--run-id",
            &run_id,
            "--run-dir",
            run_dir.to_str().unwrap(),
            "--steps",
            &TOTAL_STEPS.to_string(),
        ],
        &learner_log,
    );
    let actor = |id: &str| {
        spawn(
            &[
                "actor",
                "--connect",
                &endpoint,
                "--run-id",
                &run_id,
                "--id",
                id,
            ],
            &dir.join(format!("{id}.log")),
        )
    };
    // The second actor joins late, when the first already has the learner's credit: it must
    // get its share, and the first must not run far ahead on stale policies.
    let mut first = actor("actor-a");
    std::thread::sleep(Duration::from_secs(1));
    let mut second = actor("actor-b");

    // Both actors' data arrive, and both run with advancing policy versions.
    let versions =
        |rows: &[(u64, String, f64)], id: &str| values(rows, &format!("actor/{id}/policy_version"));
    wait_for(
        "both actors' episodes and new policy versions",
        Duration::from_secs(300),
        || {
            let rows = metrics(&run_dir);
            ["actor-a", "actor-b"].iter().all(|id| {
                let v = versions(&rows, id);
                v.len() >= 2 && v.last() > v.first()
            })
        },
    );

    // Killing one actor leaves the learner and the other actor running.
    assert!(
        learner.try_wait().unwrap().is_none(),
        "the run ended before an actor could be killed: raise TOTAL_STEPS"
    );
    second.kill().unwrap();
    second.wait().unwrap();
    let steps_at_kill = values(&metrics(&run_dir), "actor/actor-a/env_steps")
        .last()
        .copied()
        .unwrap_or(0.0);
    wait_for(
        "the surviving actor to go on",
        Duration::from_secs(300),
        || {
            values(&metrics(&run_dir), "actor/actor-a/env_steps")
                .last()
                .copied()
                .unwrap_or(0.0)
                > steps_at_kill + 500.0
        },
    );
    assert!(
        learner.try_wait().unwrap().is_none(),
        "the learner stopped when an actor died"
    );

    // The run ends at its step limit: an evaluation was recorded, a checkpoint written, and the
    // surviving actor stops when the learner says so.
    let status = exit_within(&mut learner, Duration::from_secs(600), &learner_log);
    assert!(
        status.success(),
        "learner failed:\n{}",
        log_text(&learner_log)
    );
    let status = exit_within(
        &mut first,
        Duration::from_secs(60),
        &dir.join("actor-a.log"),
    );
    assert!(
        status.success(),
        "actor failed:\n{}",
        log_text(&dir.join("actor-a.log"))
    );
    // The run stops at its step limit: credit never exceeds what the run has left, so the
    // actors overshoot it by at most the episode each had started.
    let summary = log_text(&learner_log);
    let received: u64 = summary
        .split("learner: ")
        .nth(1)
        .and_then(|rest| rest.split(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no learner summary in the log:\n{summary}"));
    assert!(
        (TOTAL_STEPS..=TOTAL_STEPS + 2 * EPISODE_STEPS).contains(&received),
        "--steps {TOTAL_STEPS} with two actors of {EPISODE_STEPS}-step episodes stopped at {received}"
    );
    let rows = metrics(&run_dir);
    let eval = values(&rows, "eval/success_rate");
    assert!(!eval.is_empty(), "no evaluation result recorded");
    assert!(eval.iter().all(|r| (0.0..=1.0).contains(r)));
    assert!(run_dir.join("metrics.csv").is_file());
    assert!(
        std::fs::read_dir(&run_dir).unwrap().any(|e| e
            .unwrap()
            .file_name()
            .to_string_lossy()
            .starts_with("events.out.tfevents")),
        "no TensorBoard event file"
    );
    for network in [
        "low_actor.bpk",
        "low_critic.bpk",
        "high_actor.bpk",
        "high_critic.bpk",
        "causal_encoder.bpk",
        "representation.bpk",
        "dynamics.bpk",
        "rnd_predictor.bpk",
        "rnd_target.bpk",
        "config.toml",
    ] {
        assert!(
            run_dir.join("checkpoint").join(network).is_file(),
            "checkpoint lacks {network}"
        );
    }

    // `csr eval` loads the checkpoint and replays the evaluation protocol, with a trace.
    let trace = dir.join("trace.csv");
    let out: Output = Command::new(CSR)
        .args([
            "eval",
            "--checkpoint",
            run_dir.to_str().unwrap(),
            "--episodes",
            "2",
            "--trace",
            trace.to_str().unwrap(),
        ])
        .stdin(Stdio::null())
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "eval failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(stdout.contains("/ 2 episodes reached the goal"), "{stdout}");
    let trace = std::fs::read_to_string(trace).unwrap();
    let mut lines = trace.lines();
    // PointMaze-U: 7 state numbers, 2 action numbers after the first 10 columns.
    assert_eq!(
        lines.next(),
        Some(
            "episode,step,x,y,z_0,z_1,target_0,target_1,decision,reward,\
             s_0,s_1,s_2,s_3,s_4,s_5,s_6,a_0,a_1"
        )
    );
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    assert!(rows.iter().all(|r| r.len() == 10 + 7 + 2));
    assert_eq!(rows[0][..2], [0.0, 0.0], "episode 0 starts at step 0");
    assert!(
        rows.iter().all(|r| r[2] == r[10] && r[3] == r[11]),
        "x, y are the state's first two numbers"
    );
    assert!(rows.iter().all(|r| r[17..].iter().all(|a| a.abs() <= 1.0)));
    assert!(rows.iter().any(|r| r[0] == 1.0), "both episodes are traced");
    assert_eq!(rows[0][8], 1.0, "the first step is a high-level decision");
}

#[test]
fn a_bad_config_exits_with_code_2_naming_the_key() {
    let dir = scratch("bad-config");
    let path = dir.join("bad.toml");
    let text = std::fs::read_to_string(repo().join("configs/pointmaze-u.toml")).unwrap();
    for (from, to, key) in [
        (
            "subgoal_interval = 5",
            "subgoal_interval = 0",
            "hierarchy.subgoal_interval",
        ),
        ("tau = 0.005", "tau = 0.005\ntua = 1", "tua"),
        (
            "batch_size = 128\nhidden",
            "batch_size = \"x\"\nhidden",
            "batch_size",
        ),
        (
            "name = \"pointmaze-u\"",
            "name = \"pointmaze-q\"",
            "task.name",
        ),
    ] {
        // A stale pattern would leave the config valid, and `csr train` would then train.
        assert!(
            text.contains(from),
            "configs/pointmaze-u.toml has no {from:?}"
        );
        std::fs::write(&path, text.replacen(from, to, 1)).unwrap();
        for command in ["train", "learner"] {
            let out = Command::new(CSR)
                .args([command, "--config", path.to_str().unwrap()])
                .output()
                .unwrap();
            let stderr = String::from_utf8_lossy(&out.stderr);
            assert_eq!(out.status.code(), Some(2), "{command} with {to}: {stderr}");
            assert!(
                stderr.contains(key),
                "{command}: {stderr} does not name {key}"
            );
            assert!(
                stderr.contains("bad.toml"),
                "{stderr} does not name the file"
            );
        }
    }
}

#[test]
fn a_bad_override_or_a_switch_the_task_cannot_take_exits_with_code_2() {
    for (config, set, key) in [
        ("pointmaze-u", "td3.nope=1", "nope"),
        ("pointmaze-u", "td3", "--set td3"),
        (
            "pointmaze-u",
            "representation.subgoal_space=z",
            "subgoal_space",
        ),
        (
            "halfcheetah-hurdle",
            "representation.subgoal_space=xy",
            "representation.subgoal_space",
        ),
        (
            "reacher3d",
            "hierarchy.hindsight_goals=4",
            "hierarchy.hindsight_goals",
        ),
    ] {
        let path = repo().join("configs").join(format!("{config}.toml"));
        for command in ["train", "learner"] {
            let out = Command::new(CSR)
                .args([command, "--config", path.to_str().unwrap(), "--set", set])
                .output()
                .unwrap();
            let stderr = String::from_utf8_lossy(&out.stderr);
            assert_eq!(
                out.status.code(),
                Some(2),
                "{command} --set {set}: {stderr}"
            );
            assert!(
                stderr.contains(key),
                "{command}: {stderr} does not name {key}"
            );
        }
    }
}

#[test]
fn eval_of_a_missing_checkpoint_is_a_clear_usage_error() {
    let out = Command::new(CSR)
        .args(["eval", "--checkpoint", "/nonexistent/run"])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("/nonexistent/run"), "{stderr}");
}
