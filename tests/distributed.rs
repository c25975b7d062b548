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

/// A child process that is killed and reaped when dropped, so a failing test leaves no
/// learner or actor behind.
struct Reaped(Child);

impl std::ops::Deref for Reaped {
    type Target = Child;
    fn deref(&self) -> &Child {
        &self.0
    }
}

impl std::ops::DerefMut for Reaped {
    fn deref_mut(&mut self) -> &mut Child {
        &mut self.0
    }
}

impl Drop for Reaped {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn spawn(args: &[&str], log: &Path) -> Reaped {
    let file = std::fs::File::create(log).unwrap();
    let child = Command::new(CSR)
        .args(args)
        .env("RUST_LOG", "info")
        .stdout(file.try_clone().unwrap())
        .stderr(file)
        .spawn()
        .unwrap();
    Reaped(child)
}

/// `csr learner` on `endpoint` for run `run_id` into `run_dir`, with `extra` flags.
fn spawn_learner(
    config: &Path,
    endpoint: &str,
    run_id: &str,
    run_dir: &Path,
    extra: &[&str],
    log: &Path,
) -> Reaped {
    let mut args = vec![
        "learner",
        "--config",
        config.to_str().unwrap(),
        "--listen",
        endpoint,
        "--run-id",
        run_id,
        "--run-dir",
        run_dir.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    spawn(&args, log)
}

/// What a test with a learner of its own needs: a scratch folder with the small config, a
/// run folder, a free loopback endpoint, a run id and the learner's log file.
struct LearnerSetup {
    dir: PathBuf,
    config: PathBuf,
    run_dir: PathBuf,
    endpoint: String,
    run_id: String,
    log: PathBuf,
}

impl LearnerSetup {
    fn new(name: &str) -> Self {
        let dir = scratch(name);
        Self {
            config: small_config(&dir),
            run_dir: dir.join("run"),
            endpoint: csr_protocol::free_loopback_endpoint().unwrap(),
            run_id: format!("{name}{}", std::process::id()),
            log: dir.join("learner.log"),
            dir,
        }
    }

    /// A Rust client of this setup's learner (a peer session connected to it), for tests that
    /// speak the protocol by hand.
    async fn client(&self, shapes: &csr_protocol::Shapes) -> csr_protocol::Node {
        use csr_protocol::{Codec, Keys, Node, open, peer_config};
        let session = open(peer_config(&[], std::slice::from_ref(&self.endpoint)).unwrap())
            .await
            .unwrap();
        let keys = Keys::new(&self.run_id).unwrap();
        Node::new(session, keys, Codec::default(), shapes.clone())
    }

    /// The Rust test client joined as actor `tester` (instance 1), as `csr actor` joins: its
    /// liveliness token first (the learner lets an actor without one go after its grace), its
    /// hello answered, and a publisher on its own episodes key that the learner has matched.
    async fn joined_tester(
        &self,
        shapes: &csr_protocol::Shapes,
    ) -> (
        csr_protocol::Node,
        impl Sized,
        csr_protocol::Publisher<csr_protocol::EpisodeChunk>,
    ) {
        let node = self.client(shapes).await;
        let keys = node.keys().clone();
        let alive = node.declare_alive("tester").await.unwrap();
        node.fetch_latest_bundle(&tester_hello(shapes, 1), Duration::from_secs(60))
            .await
            .unwrap();
        let mine = node
            .publisher(keys.episodes("tester").unwrap())
            .await
            .unwrap();
        mine.wait_matched(Duration::from_secs(10)).await.unwrap();
        (node, alive, mine)
    }

    /// `csr actor --id id` joining this setup's learner, with `extra` flags, logging to
    /// `<id>.log`.
    fn spawn_actor(&self, id: &str, extra: &[&str]) -> Reaped {
        let flags = [
            "actor",
            "--connect",
            &self.endpoint,
            "--run-id",
            &self.run_id,
            "--id",
            id,
        ];
        let args: Vec<&str> = flags.iter().chain(extra).copied().collect();
        spawn(&args, &self.dir.join(format!("{id}.log")))
    }

    /// The env steps actor `id` last reported, as the learner's metrics have them (0 before
    /// its first report).
    fn actor_steps(&self, id: &str) -> f64 {
        values(&metrics(&self.run_dir), &format!("actor/{id}/env_steps"))
            .last()
            .copied()
            .unwrap_or(0.0)
    }

    /// Waits until actor `id` has reported 1,000 env steps.
    fn wait_for_first_episodes(&self, id: &str) {
        wait_for(
            "the actor's first episodes",
            Duration::from_secs(120),
            || self.actor_steps(id) >= 1000.0,
        );
    }

    /// `csr learner` of this setup, with `extra` flags.
    fn spawn_learner(&self, extra: &[&str]) -> Reaped {
        spawn_learner(
            &self.config,
            &self.endpoint,
            &self.run_id,
            &self.run_dir,
            extra,
            &self.log,
        )
    }
}

/// Rows `(env_step, key, value)` of a run's metrics.csv.
fn metrics(run_dir: &Path) -> Vec<(u64, String, f64)> {
    let rows = csr_learner::metrics::read_rows(&run_dir.join("metrics.csv")).unwrap_or_default();
    rows.into_iter()
        .map(|row| (row.env_step, row.key, row.value))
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
    let setup = LearnerSetup::new("distributed");
    let LearnerSetup {
        dir,
        run_dir,
        log: learner_log,
        ..
    } = &setup;
    let mut learner = setup.spawn_learner(&["--steps", &TOTAL_STEPS.to_string()]);
    let actor = |id: &str| setup.spawn_actor(id, &[]);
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
            let rows = metrics(run_dir);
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
    let steps_at_kill = setup.actor_steps("actor-a");
    wait_for(
        "the surviving actor to go on",
        Duration::from_secs(300),
        || setup.actor_steps("actor-a") > steps_at_kill + 500.0,
    );
    assert!(
        learner.try_wait().unwrap().is_none(),
        "the learner stopped when an actor died"
    );

    // The run ends at its step limit: an evaluation was recorded, a checkpoint written, and the
    // surviving actor stops when the learner says so.
    let status = exit_within(&mut learner, Duration::from_secs(600), learner_log);
    assert!(
        status.success(),
        "learner failed:\n{}",
        log_text(learner_log)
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
    let summary = log_text(learner_log);
    let received: u64 = summary
        .lines()
        .find_map(|line| line.strip_prefix("learner: "))
        .and_then(|rest| rest.split(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no learner summary in the log:\n{summary}"));
    assert!(
        (TOTAL_STEPS..=TOTAL_STEPS + 2 * EPISODE_STEPS).contains(&received),
        "--steps {TOTAL_STEPS} with two actors of {EPISODE_STEPS}-step episodes stopped at {received}"
    );
    let rows = metrics(run_dir);
    let eval = values(&rows, "eval/success_rate");
    assert!(!eval.is_empty(), "no evaluation result recorded");
    assert!(eval.iter().all(|r| (0.0..=1.0).contains(r)));
    assert!(run_dir.join("metrics.csv").is_file());
    assert!(
        std::fs::read_dir(run_dir).unwrap().any(|e| e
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

/// The rows of a run's metrics.csv as written, without their wall time and without the
/// wall-clock keys ([`csr_learner::metrics::keys::is_wall_clock`]): `env_step,key,value`.
fn reproducible_rows(run_dir: &Path) -> Vec<String> {
    let text = std::fs::read_to_string(run_dir.join("metrics.csv")).unwrap();
    text.lines()
        .skip(1)
        .filter_map(|line| {
            let [step, _wall, key, value] = line.splitn(4, ',').collect::<Vec<_>>()[..] else {
                panic!("a metrics row of four fields: {line}");
            };
            let keep = !csr_learner::metrics::keys::is_wall_clock(key);
            keep.then(|| format!("{step},{key},{value}"))
        })
        .collect()
}

#[test]
fn a_lockstep_run_repeats_itself_bit_for_bit() {
    let dir = scratch("lockstep");
    let config = small_config(&dir);
    let train = |name: &str| {
        let run_dir = dir.join(name);
        let out = Command::new(CSR)
            .args(["train", "--lockstep", "--config", config.to_str().unwrap()])
            .args(["--steps", "3000", "--seed", "3"])
            .args(["--run-dir", run_dir.to_str().unwrap()])
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(out.status.success(), "{name}: {stderr}");
        reproducible_rows(&run_dir)
    };
    let (first, second) = (train("first"), train("second"));
    // Everything Algorithm 1 does is in them: TD3 at both levels, the representation, RND,
    // the maze's diagnostics and the evaluations.
    for key in [
        ",losses/low_critic_loss,",
        ",losses/high_critic_loss,",
        ",losses/repr_loss,",
        ",losses/rnd_loss,",
        ",diagnostics/grid_phi_to_xy_r2,",
        ",eval/success_rate,",
    ] {
        assert!(
            first.iter().any(|row| row.contains(key)),
            "no {key} row in the first run"
        );
    }
    for (k, (a, b)) in first.iter().zip(&second).enumerate() {
        assert_eq!(a, b, "row {k} of the two runs");
    }
    assert_eq!(first.len(), second.len());

    // It runs one actor: asking for more is the flag's fault.
    let out = Command::new(CSR)
        .args(["train", "--lockstep", "--actors", "2"])
        .args(["--config", config.to_str().unwrap()])
        .args(["--run-dir", dir.join("refused").to_str().unwrap()])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("--lockstep runs one actor"), "{stderr}");
}

#[test]
fn a_lockstep_run_stopped_and_resumed_repeats_the_run_that_did_not_stop() {
    let dir = scratch("lockstep-resume");
    let config = small_config(&dir);
    let train = |run_dir: &Path, steps: &str, resume: bool| {
        let mut command = Command::new(CSR);
        command.args(["train", "--lockstep", "--steps", steps]);
        match resume {
            true => command.args(["--resume", run_dir.to_str().unwrap()]),
            false => command
                .args(["--config", config.to_str().unwrap(), "--seed", "3"])
                .args(["--run-dir", run_dir.to_str().unwrap()]),
        };
        let out = command.output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(out.status.success(), "{}: {stderr}", run_dir.display());
    };
    let (straight, stopped) = (dir.join("straight"), dir.join("stopped"));
    train(&straight, "3000", false);
    // Stopped past the first evaluation (1500) and past the representation's and RND's first
    // rounds, then resumed: a new learner process and a new actor.
    train(&stopped, "1700", false);
    train(&stopped, "3000", true);
    // The rows a process counts for itself (how many messages it refused) start again with it.
    let rows = |run_dir: &Path| {
        let mut rows = reproducible_rows(run_dir);
        rows.retain(|row| !row.contains(csr_learner::metrics::keys::REJECTED_MESSAGES));
        rows.sort();
        rows
    };
    let (straight, stopped) = (rows(&straight), rows(&stopped));
    for key in [",losses/repr_loss,", ",eval/success_rate,"] {
        let past_the_stop = |rows: &[String]| {
            rows.iter()
                .filter(|row| row.contains(key))
                .filter(|row| row.split(',').next().unwrap().parse::<u64>().unwrap() > 1700)
                .count()
        };
        assert!(past_the_stop(&straight) > 0, "no {key} row past the stop");
    }
    for (k, (a, b)) in straight.iter().zip(&stopped).enumerate() {
        assert_eq!(
            a, b,
            "row {k} (sorted) of the run without a stop and the resumed one"
        );
    }
    assert_eq!(straight.len(), stopped.len());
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
        (
            "halfcheetah-hurdle",
            "hierarchy.low_level_sees_xy=false",
            "hierarchy.low_level_sees_xy",
        ),
        // Issue 35: a size no machine holds is refused before the run folder exists (it used
        // to abort with a failed allocation after making it).
        (
            "pointmaze-u",
            "td3.low_buffer_size=1000000000000",
            "key `td3.low_buffer_size`: its replay takes 80000000000000 bytes",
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
    // a negative or non-finite subgoal noise is refused before anything is read
    for noise in ["--high-level-noise=-0.1", "--high-level-noise=nan"] {
        let out = Command::new(CSR)
            .args(["eval", "--checkpoint", "/nonexistent/run", noise])
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{noise}: {stderr}");
        assert!(stderr.contains("--high-level-noise"), "{noise}: {stderr}");
    }
}

/// `transport/rejected_messages` and `replay/low_size` as the learner last recorded them.
fn intake_counters(run_dir: &Path) -> (f64, f64) {
    let rows = metrics(run_dir);
    let last = |key| values(&rows, key).last().copied().unwrap_or(-1.0);
    (last("transport/rejected_messages"), last("replay/low_size"))
}

/// Steps of [`test_episode`].
const TEST_EPISODE_STEPS: usize = 50;

/// Stats of `actor` having taken `env_steps` steps in one episode, at 1 step/s, unthrottled.
fn test_stats(actor: &str, env_steps: u64) -> csr_protocol::ActorStats {
    csr_protocol::ActorStats {
        actor_id: actor.into(),
        env_steps,
        episodes: 1,
        steps_per_second: 1.0,
        policy_version: 0,
        version_lag: 0,
        throttled_seconds: 0.0,
        rejected_messages: 0,
    }
}

/// A whole episode of `TEST_EPISODE_STEPS` steps from `actor`, with id `id`.
fn test_episode(shapes: &csr_protocol::Shapes, actor: &str, id: u64) -> csr_protocol::EpisodeChunk {
    csr_protocol::EpisodeChunk {
        actor_id: actor.into(),
        episode_id: id,
        ..csr_protocol::bench::sample_chunk(shapes, TEST_EPISODE_STEPS)
    }
}

/// The hello of the Rust test client `tester`, instance `instance`.
fn tester_hello(shapes: &csr_protocol::Shapes, instance: u64) -> csr_protocol::Hello {
    csr_protocol::Hello {
        protocol_version: csr_protocol::PROTOCOL_VERSION,
        actor_id: "tester".into(),
        instance,
        shapes: shapes.clone(),
        host: "localhost".into(),
        pid: std::process::id(),
    }
}

#[test]
fn an_actor_without_a_liveliness_token_is_let_go_after_the_grace() {
    use csr_protocol::EpisodeChunk;

    let setup = LearnerSetup::new("tokenless");
    let config = csr_config::Config::load(&setup.config).unwrap();
    let shapes = csr_learner::run_shapes(&config).unwrap();
    let _learner = setup.spawn_learner(&[]);
    const STEPS: usize = TEST_EPISODE_STEPS;
    let episode = |id: u64| test_episode(&shapes, "tester", id);
    let runtime = tokio::runtime::Runtime::new().unwrap();
    runtime.block_on(async {
        let node = setup.client(&shapes).await;
        let keys = node.keys().clone();
        let mine = node
            .publisher::<EpisodeChunk>(keys.episodes("tester").unwrap())
            .await
            .unwrap();
        // A hello and no liveliness token: an episode at once is taken, within the grace.
        node.fetch_latest_bundle(&tester_hello(&shapes, 1), Duration::from_secs(60))
            .await
            .unwrap();
        mine.wait_matched(Duration::from_secs(10)).await.unwrap();
        mine.put(&episode(0)).await.unwrap();
        wait_for("the first episode", Duration::from_secs(30), || {
            intake_counters(&setup.run_dir) == (0.0, STEPS as f64)
        });
        // After the grace the learner lets it go, and refuses what it sends then.
        wait_for("the learner to let it go", Duration::from_secs(30), || {
            log_text(&setup.log).contains("actor left actor=tester")
        });
        mine.put(&episode(1)).await.unwrap();
        wait_for(
            "the second episode refused",
            Duration::from_secs(30),
            || intake_counters(&setup.run_dir) == (1.0, STEPS as f64),
        );
    });
}

#[test]
fn the_learner_refuses_spoofed_repeated_and_impossible_chunks_and_trains_on() {
    use csr_protocol::{ActorStats, Codec, EpisodeChunk};

    let setup = LearnerSetup::new("intake");
    let LearnerSetup {
        run_dir,
        run_id,
        log,
        ..
    } = &setup;
    let config = csr_config::Config::load(&setup.config).unwrap();
    let shapes = csr_learner::run_shapes(&config).unwrap();
    let mut learner = setup.spawn_learner(&[]);
    const STEPS: usize = TEST_EPISODE_STEPS;
    let episode = |actor: &str, id: u64| test_episode(&shapes, actor, id);
    let runtime = tokio::runtime::Runtime::new().unwrap();
    runtime.block_on(async {
        let (node, _alive, mine) = setup.joined_tester(&shapes).await;
        let keys = node.keys().clone();
        mine.put(&episode("tester", 0)).await.unwrap();
        wait_for("the first episode", Duration::from_secs(30), || {
            intake_counters(run_dir) == (0.0, STEPS as f64)
        });

        // 1. The same episode again.
        mine.put(&episode("tester", 0)).await.unwrap();
        // 2. Finite but extreme values (they would make every loss NaN).
        let mut extreme = episode("tester", 1);
        extreme.observations.iter_mut().for_each(|v| *v = 3e38);
        mine.put(&extreme).await.unwrap();
        // ... in the actions and in the running subgoals, which turned the low critic's loss
        // NaN and ended the run (issue 35), and a chunk longer than an episode of the task,
        // which froze the learner and overwrote its replay.
        let mut huge_actions = episode("tester", 4);
        huge_actions.actions[3] = 3e38;
        mine.put(&huge_actions).await.unwrap();
        let mut huge_subgoals = episode("tester", 5);
        huge_subgoals.subgoals[7] = -3e38;
        mine.put(&huge_subgoals).await.unwrap();
        let too_long = csr_protocol::EpisodeChunk {
            actor_id: "tester".into(),
            episode_id: 6,
            ..csr_protocol::bench::sample_chunk(&shapes, 100_000)
        };
        mine.put(&too_long).await.unwrap();
        // 3. Another actor's id on this actor's key.
        mine.put(&episode("someone-else", 2)).await.unwrap();
        // 4. An actor that never said hello, on its own key.
        let stranger = node
            .publisher::<EpisodeChunk>(keys.episodes("stranger").unwrap())
            .await
            .unwrap();
        stranger
            .wait_matched(Duration::from_secs(10))
            .await
            .unwrap();
        stranger.put(&episode("stranger", 0)).await.unwrap();
        // 5. Ids that would break a metric key, sent as raw bytes past the key builder.
        let codec = Codec::default();
        let comma_stats = test_stats("a,b", 1);
        let raw_key = format!("csr/{run_id}/stats/a,b");
        let bytes = codec.encode(&comma_stats).unwrap();
        node.session().put(&raw_key, bytes).await.unwrap();
        // 6. Forged stats (issue 35): a negative wait on a joined actor's key, and stats of
        // an actor that never said hello.
        let forged = ActorStats {
            actor_id: "tester".into(),
            env_steps: 1_000_000_000_000,
            throttled_seconds: -5.0,
            ..comma_stats.clone()
        };
        let stats = node.publisher::<ActorStats>(keys.stats("tester").unwrap());
        stats.await.unwrap().put(&forged).await.unwrap();
        let strangers = ActorStats {
            actor_id: "stranger".into(),
            ..comma_stats.clone()
        };
        let stats = node.publisher::<ActorStats>(keys.stats("stranger").unwrap());
        stats.await.unwrap().put(&strangers).await.unwrap();
        let bytes = codec.encode(&episode("a,b", 0)).unwrap();
        node.session()
            .put(format!("csr/{run_id}/episodes/a,b"), bytes)
            .await
            .unwrap();
        // 7. A late chunk of an instance the learner no longer holds (sent before a rejoin).
        let stale = csr_protocol::EpisodeChunk {
            instance: 99,
            ..episode("tester", 6)
        };
        mine.put(&stale).await.unwrap();
        // A good episode after all that: the learner takes it and records its counters.
        mine.put(&episode("tester", 7)).await.unwrap();
    });
    // The stats refusal may come after the last episode: the count is written at the next
    // metrics flush then.
    wait_for(
        "the refusals to be counted",
        Duration::from_secs(30),
        || intake_counters(run_dir) == (12.0, (2 * STEPS) as f64),
    );
    let (rejected, low_size) = intake_counters(run_dir);
    assert_eq!(low_size, (2 * STEPS) as f64, "only the two good episodes");
    assert_eq!(rejected, 12.0, "log:\n{}", log_text(log));
    let rows = metrics(run_dir);
    let forged_keys = rows
        .iter()
        .filter(|(_, key, _)| key.starts_with("actor/"))
        .map(|(_, key, _)| key.as_str())
        .collect::<Vec<_>>();
    assert!(
        forged_keys.is_empty(),
        "forged stats recorded: {forged_keys:?}"
    );
    assert!(
        learner.try_wait().unwrap().is_none(),
        "the learner died; log:\n{}",
        log_text(log)
    );
    let text = log_text(log);
    for expected in [
        "Duplicate",
        "Implausible",
        "observations holds 3e38",
        "actions holds 3e38",
        "subgoals holds -3e38",
        "steps 0..100000 reach past the task's 500 steps",
        "Unannounced",
        "StaleInstance",
    ] {
        assert!(
            text.contains(expected),
            "{expected} not in the log:\n{text}"
        );
    }
    // The run folder says what produced it, in plain text.
    let record: toml::Table = std::fs::read_to_string(run_dir.join("run.toml"))
        .unwrap()
        .parse()
        .unwrap();
    for key in [
        "command",
        "learner_command",
        "csr_version",
        "seed",
        "hostname",
        "start_time",
    ] {
        assert!(record.contains_key(key), "run.toml lacks {key}: {record}");
    }
    assert_eq!(record["command"][0].as_str(), Some(CSR));
    csr_config::Config::load(run_dir.join("config.toml")).unwrap();
    let run_log = log_text(&run_dir.join("learner.log"));
    assert!(run_log.contains("refused an episode chunk"), "{run_log}");
    assert!(!run_log.contains('\u{1b}'), "colour codes in the log file");
}

#[test]
fn an_actor_that_runs_past_its_credit_is_refused_and_let_go() {
    use csr_protocol::EpisodeChunk;
    use csr_protocol::bench::sample_chunk;

    let setup = LearnerSetup::new("overrun");
    let config = csr_config::Config::load(&setup.config).unwrap();
    let shapes = csr_learner::run_shapes(&config).unwrap();
    let episode_steps = csr_tasks::spec_of(&config.task).unwrap().max_episode_steps;
    // No updates: the credit is what was received plus the window of two episodes, granted
    // once per turn of the learner's loop (at most 64 chunks).
    let _learner = setup.spawn_learner(&["--set", "td3.low_updates_per_step=0"]);
    let runtime = tokio::runtime::Runtime::new().unwrap();
    runtime.block_on(async {
        let (_node, _alive, mine) = setup.joined_tester(&shapes).await;
        // Forty whole episodes at once, never looking at the credit.
        for id in 0..40 {
            let episode = EpisodeChunk {
                actor_id: "tester".into(),
                episode_id: id,
                ..sample_chunk(&shapes, episode_steps)
            };
            mine.put(&episode).await.unwrap();
        }
    });
    wait_for(
        "the learner to let the actor go",
        Duration::from_secs(120),
        || log_text(&setup.log).contains("ran past its credit"),
    );
    let text = log_text(&setup.log);
    assert!(text.contains("BeyondCredit"), "{text}");
    // The refusals reach metrics.csv at the learner's next flush (every few seconds).
    wait_for(
        "the refusals in metrics.csv",
        Duration::from_secs(60),
        || intake_counters(&setup.run_dir).0 >= 3.0,
    );
    let (_, low_size) = intake_counters(&setup.run_dir);
    assert!(
        low_size < (40 * episode_steps) as f64,
        "the low-level replay holds {low_size} steps: the whole flood"
    );
}

#[test]
fn an_actor_that_never_answers_an_evaluation_holds_one_and_is_not_asked_again() {
    let setup = LearnerSetup::new("ghost");
    let config = csr_config::Config::load(&setup.config).unwrap();
    let shapes = csr_learner::run_shapes(&config).unwrap();
    // Lockstep, so that a0 waits while an evaluation is out: the run cannot race to its end
    // while the ghost holds one (a0 alone ran 5,500 steps in those 4 s).
    let mut learner = setup.spawn_learner(&[
        "--lockstep",
        "--set",
        "learner.eval_timeout_seconds=4",
        "--set",
        "learner.total_env_steps=7000",
    ]);
    // The ghost: a hello, a liveliness token and one episode, then silence (issue 35: it held
    // every evaluation for 300 s, and the end of the run with it).
    let runtime = tokio::runtime::Runtime::new().unwrap();
    let _ghost = runtime.block_on(async {
        let (node, alive, mine) = setup.joined_tester(&shapes).await;
        mine.put(&test_episode(&shapes, "tester", 0)).await.unwrap();
        (node, alive)
    });
    let _actor = setup.spawn_actor("a0", &[]);
    let status = exit_within(&mut learner, Duration::from_secs(300), &setup.log);
    assert!(status.success(), "{}", log_text(&setup.log));
    let text = log_text(&setup.run_dir.join("learner.log"));
    let missed: Vec<&str> = text
        .lines()
        .filter(|l| l.contains("did not answer an evaluation in time"))
        .collect();
    assert_eq!(missed.len(), 1, "{text}");
    assert!(missed[0].contains("tester"), "{}", missed[0]);
    // Every evaluation after the ghost's miss asked a0 alone, for all of the episodes.
    let after: Vec<&str> = text
        .split("did not answer an evaluation in time")
        .nth(1)
        .unwrap()
        .lines()
        .filter(|l| l.contains(" evaluation step="))
        .collect();
    let rows = metrics(&setup.run_dir);
    let evaluations = values(&rows, "eval/success_rate").len();
    assert!(
        evaluations >= 4,
        "{evaluations} evaluations in 7,000 steps:\n{text}"
    );
    // The held one is recorded first, with the episodes that came (a0's one of two).
    let (held, later) = after.split_first().expect("the held evaluation recorded");
    assert!(held.contains("episodes=1"), "{held}");
    assert!(later.len() >= 3, "{text}");
    for line in later {
        assert!(line.contains("episodes=2"), "{line}");
    }
}

#[test]
fn rounds_with_a_non_finite_loss_are_rolled_back_and_past_the_limit_stop_the_run_clearly() {
    // A critic learning rate that blows every round up from any good state: each round is
    // rolled back, and the third in a row stops the run (learner.max_non_finite_rounds = 3).
    let setup = LearnerSetup::new("nonfinite");
    let mut learner = setup.spawn_learner(&["--set", "td3.critic_lr=1e30"]);
    let _actor = setup.spawn_actor("a0", &[]);
    let status = exit_within(&mut learner, Duration::from_secs(240), &setup.log);
    let text = log_text(&setup.run_dir.join("learner.log"));
    assert!(!status.success(), "{text}");
    let rollbacks = text.matches("the round is dropped and the weights rolled back");
    assert_eq!(rollbacks.count(), 2, "{text}");
    let stopped = log_text(&setup.log);
    assert!(
        stopped.contains("3 rounds in a row with a non-finite loss"),
        "{stopped}"
    );
    let rows = metrics(&setup.run_dir);
    assert_eq!(values(&rows, "learner/rolled_back_rounds"), [1.0, 2.0]);
    // No loss of a dropped round was recorded.
    let losses = rows.iter().filter(|(_, key, _)| key.starts_with("losses/"));
    for (step, key, value) in losses {
        assert!(value.is_finite(), "{key} = {value} at {step}");
    }
}

#[test]
fn with_the_rate_limiter_off_credit_stays_two_episodes_ahead_of_what_was_received() {
    use csr_protocol::bench::sample_chunk;
    use csr_protocol::{Credit, EpisodeChunk};

    let setup = LearnerSetup::new("window");
    let config = csr_config::Config::load(&setup.config).unwrap();
    let shapes = csr_learner::run_shapes(&config).unwrap();
    let window = 2 * csr_tasks::spec_of(&config.task).unwrap().max_episode_steps as u64;
    // No updates: the rate limiter grants everything, so only the window bounds the credit.
    let _learner = setup.spawn_learner(&["--set", "td3.low_updates_per_step=0"]);
    const STEPS: usize = 50;
    let runtime = tokio::runtime::Runtime::new().unwrap();
    runtime.block_on(async {
        let node = setup.client(&shapes).await;
        let keys = node.keys().clone();
        let _alive = node.declare_alive("tester").await.unwrap();
        let hello = tester_hello(&shapes, 7);
        let credit = node
            .subscribe_latest::<Credit>(keys.credit("tester").unwrap())
            .await
            .unwrap();
        node.fetch_latest_bundle(&hello, Duration::from_secs(60))
            .await
            .unwrap();
        let next_credit = async || {
            tokio::time::timeout(Duration::from_secs(30), credit.recv())
                .await
                .expect("no credit within 30 s")
                .unwrap()
        };
        let first = next_credit().await;
        assert_eq!((first.instance, first.allowed_env_steps), (7, window));
        let mine = node
            .publisher::<EpisodeChunk>(keys.episodes("tester").unwrap())
            .await
            .unwrap();
        mine.wait_matched(Duration::from_secs(10)).await.unwrap();
        let episode = EpisodeChunk {
            actor_id: "tester".into(),
            instance: hello.instance,
            ..sample_chunk(&shapes, STEPS)
        };
        mine.put(&episode).await.unwrap();
        // Credits are republished every 200 ms; the first after the episode moves the window.
        let deadline = std::time::Instant::now() + Duration::from_secs(30);
        loop {
            let grant = next_credit().await;
            if grant.allowed_env_steps != window {
                assert_eq!(grant.allowed_env_steps, STEPS as u64 + window);
                break;
            }
            assert!(
                std::time::Instant::now() < deadline,
                "the window never moved"
            );
        }
    });
}

#[test]
fn a_run_folder_that_holds_a_run_is_refused_unless_overwrite() {
    let dir = scratch("run-folder");
    let config = small_config(&dir);
    let run_dir = dir.join("run");
    std::fs::create_dir_all(&run_dir).unwrap();
    std::fs::write(
        run_dir.join("metrics.csv"),
        "env_step,wall_seconds,key,value\n",
    )
    .unwrap();
    std::fs::write(run_dir.join("notes.txt"), "kept").unwrap();
    for command in ["train", "learner"] {
        let out = Command::new(CSR)
            .args([command, "--config", config.to_str().unwrap()])
            .args(["--run-dir", run_dir.to_str().unwrap(), "--steps", "1"])
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{command}: {stderr}");
        assert!(
            stderr.contains("already holds a run (metrics.csv)") && stderr.contains("--overwrite"),
            "{command}: {stderr}"
        );
    }
    // --overwrite clears the old run (and only it) and starts the new one there.
    let log = dir.join("learner.log");
    let mut learner = spawn(
        &[
            "learner",
            "--config",
            config.to_str().unwrap(),
            "--listen",
            &csr_protocol::free_loopback_endpoint().unwrap(),
            "--run-dir",
            run_dir.to_str().unwrap(),
            "--overwrite",
        ],
        &log,
    );
    wait_for("run.toml", Duration::from_secs(30), || {
        run_dir.join("run.toml").is_file()
    });
    learner.kill().unwrap();
    learner.wait().unwrap();
    assert!(!run_dir.join("metrics.csv").exists() || metrics(&run_dir).is_empty());
    assert_eq!(
        std::fs::read_to_string(run_dir.join("notes.txt")).unwrap(),
        "kept"
    );
}

#[test]
fn a_sweep_trains_each_seed_into_its_own_run_folder() {
    let dir = scratch("sweep");
    let config = small_config(&dir);
    let sweep_dir = dir.join("sweep");
    let sweep = |extra: &[&str]| {
        Command::new(CSR)
            .args(["sweep", "--config", config.to_str().unwrap()])
            .args(["--seeds", "2", "--first-seed", "4", "--parallel", "2"])
            .args(["--steps", "700", "--actors", "1"])
            .args(["--sweep-dir", sweep_dir.to_str().unwrap()])
            .args(extra)
            .output()
            .unwrap()
    };
    let out = sweep(&["--set", "td3.batch_size=64", "--device", "flex"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    for seed in [4, 5] {
        assert!(
            stderr.contains(&format!("seed {seed}: finished")),
            "{stderr}"
        );
        let run = sweep_dir.join(format!("s{seed}"));
        let record: toml::Table = std::fs::read_to_string(run.join("run.toml"))
            .unwrap()
            .parse()
            .unwrap();
        assert_eq!(record["seed"].as_integer(), Some(seed), "{record}");
        let resolved = csr_config::Config::load(run.join("config.toml")).unwrap();
        assert_eq!(
            resolved.td3.batch_size, 64,
            "the override reached seed {seed}"
        );
        assert!(values(&metrics(&run), "replay/low_size").last() >= Some(&700.0));
    }
    let record = std::fs::read_to_string(sweep_dir.join("sweep.toml")).unwrap();
    assert!(record.contains("seeds = [4, 5]"), "{record}");
    assert!(record.contains("device = \"flex\""), "{record}");

    // The sweep folder plots as one group of two seeds.
    let png = dir.join("curves.png");
    let plot = Command::new(CSR)
        .args(["plot", "curves", sweep_dir.to_str().unwrap(), "-o"])
        .arg(&png)
        .args(["--metric", "replay/low_size"])
        .output()
        .unwrap();
    assert!(
        plot.status.success(),
        "{}",
        String::from_utf8_lossy(&plot.stderr)
    );
    assert!(png.is_file());

    // A sweep folder is used once.
    let again = sweep(&[]);
    assert_eq!(again.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&again.stderr).contains("is not empty"));
}

#[test]
fn an_actor_paused_past_the_lease_gets_credit_again() {
    let setup = LearnerSetup::new("pause");
    let LearnerSetup { log, .. } = &setup;
    let _learner = setup.spawn_learner(&[]);
    let actor = setup.spawn_actor("sleeper", &[]);
    let steps = || setup.actor_steps("sleeper");
    setup.wait_for_first_episodes("sleeper");
    // SIGSTOP for longer than zenoh's 10 s lease: the learner sees the actor leave.
    // SAFETY: kill(2) on the pid of a child we have not yet reaped.
    unsafe { libc::kill(actor.id() as libc::pid_t, libc::SIGSTOP) };
    wait_for(
        "the learner to see the actor leave",
        Duration::from_secs(30),
        || log_text(log).contains("actor left"),
    );
    let before = steps();
    // SAFETY: as above.
    unsafe { libc::kill(actor.id() as libc::pid_t, libc::SIGCONT) };
    wait_for("the actor to train again", Duration::from_secs(120), || {
        steps() >= before + 1000.0
    });
    // Either the learner took the same instance back, or the actor (which saw the learner's
    // token go too) joined again as a new one; whichever came first, it trains.
    let actor_log = log_text(&setup.dir.join("sleeper.log"));
    assert!(
        log_text(log).contains("actor back") || actor_log.contains("joined it again"),
        "{}\n{actor_log}",
        log_text(log)
    );
}

#[test]
fn an_actor_that_hears_no_credit_from_a_learner_that_is_there_joins_it_again() {
    let setup = LearnerSetup::new("silence");
    let LearnerSetup { log, .. } = &setup;
    let learner = setup.spawn_learner(&[]);
    let _actor = setup.spawn_actor("quiet", &["--credit-silence", "2"]);
    let steps = || setup.actor_steps("quiet");
    setup.wait_for_first_episodes("quiet");
    // The learner stopped for 6 s: shorter than zenoh's 10 s lease, so its token stays and
    // the actor does not take it for lost, but three times the actor's credit silence.
    // SAFETY: kill(2) on the pid of a child we have not yet reaped.
    unsafe { libc::kill(learner.id() as libc::pid_t, libc::SIGSTOP) };
    std::thread::sleep(Duration::from_secs(6));
    // SAFETY: as above.
    unsafe { libc::kill(learner.id() as libc::pid_t, libc::SIGCONT) };
    let before = steps();
    wait_for("the actor to train again", Duration::from_secs(120), || {
        steps() >= before + 1000.0
    });
    let actor_log = log_text(&setup.dir.join("quiet.log"));
    assert!(
        actor_log.contains("no credit from the learner; joining it again on a new zenoh session")
            && actor_log.contains("joined the learner again on a new session"),
        "{actor_log}"
    );
    // A new instance of a known actor: its credit starts over.
    assert!(
        log_text(log).contains("actor restarted actor=quiet"),
        "{}",
        log_text(log)
    );
}

#[test]
fn an_actor_whose_learner_is_gone_past_reopen_after_opens_a_new_session_and_joins_again() {
    let setup = LearnerSetup::new("reopen");
    let learner = setup.spawn_learner(&[]);
    let _actor = setup.spawn_actor("patient", &["--reopen-after", "2"]);
    let steps = || setup.actor_steps("patient");
    setup.wait_for_first_episodes("patient");
    // The learner stopped for 20 s: past zenoh's 10 s lease, so the actor takes it for lost,
    // and past the actor's --reopen-after 2, so it opens a new session while the learner is
    // still stopped; its join on that session waits for the learner's answer.
    // SAFETY: kill(2) on the pid of a child we have not yet reaped.
    unsafe { libc::kill(learner.id() as libc::pid_t, libc::SIGSTOP) };
    std::thread::sleep(Duration::from_secs(20));
    // SAFETY: as above.
    unsafe { libc::kill(learner.id() as libc::pid_t, libc::SIGCONT) };
    let before = steps();
    wait_for("the actor to train again", Duration::from_secs(120), || {
        steps() >= before + 1000.0
    });
    let actor_log = log_text(&setup.dir.join("patient.log"));
    assert!(
        actor_log.contains("lost the learner")
            && actor_log.contains("opening a new zenoh session")
            && actor_log.contains("joined the learner again on a new session"),
        "{actor_log}"
    );
}

#[test]
fn a_bad_endpoint_device_or_an_unwritable_run_folder_exits_with_code_2_naming_the_flag() {
    let dir = scratch("bad-endpoint");
    let config = small_config(&dir);
    let cases: [(&[&str], &str); 4] = [
        (&["learner", "--listen", "udp/0.0.0.0:7447"], "--listen"),
        (&["learner", "--connect", "tcp/nohost"], "--connect"),
        (&["actor", "--connect", "7447"], "--connect"),
        // A backend no build has: the message names the flag and what this build has.
        (&["learner", "--device", "tpu"], "--device"),
    ];
    for (args, flag) in cases {
        let out = Command::new(CSR)
            .args(args)
            .args(["--run-id", "x"])
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {stderr}");
        assert!(stderr.contains(flag), "{args:?}: {stderr}");
    }
    // A run folder under a file cannot be created.
    let file = dir.join("a-file");
    std::fs::write(&file, "x").unwrap();
    let out = Command::new(CSR)
        .args(["learner", "--config", config.to_str().unwrap()])
        .arg("--run-dir")
        .arg(file.join("run"))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("--run-dir"), "{stderr}");
}

/// `env_steps` of the state file of `run_dir`'s checkpoint, once there is one.
fn checkpoint_steps(run_dir: &Path) -> Option<u64> {
    let text = std::fs::read_to_string(run_dir.join("checkpoint/state.toml")).ok()?;
    let state: toml::Table = text.parse().ok()?;
    u64::try_from(state.get("env_steps")?.as_integer()?).ok()
}

#[test]
fn a_learner_killed_after_a_checkpoint_resumes_with_one_series_of_metrics() {
    let setup = LearnerSetup::new("resume");
    let LearnerSetup { dir, run_dir, .. } = &setup;
    let mut learner = setup.spawn_learner(&["--set", "learner.checkpoint_every_steps=1000"]);
    let mut actor = setup.spawn_actor("a", &[]);
    wait_for(
        "a checkpoint past the warm-up",
        Duration::from_secs(180),
        || checkpoint_steps(run_dir).is_some_and(|steps| steps >= 2000),
    );
    // Let the run go past its latest checkpoint, so that rows exist which the resume must
    // drop (a checkpoint taken meanwhile only moves the mark).
    wait_for(
        "metrics past the checkpoint",
        Duration::from_secs(120),
        || {
            let saved = checkpoint_steps(run_dir).unwrap();
            metrics(run_dir).iter().any(|r| r.0 > saved + 100)
                && checkpoint_steps(run_dir) == Some(saved)
        },
    );
    // SIGKILL: no final checkpoint, the metrics file ends wherever it was.
    learner.kill().unwrap();
    learner.wait().unwrap();
    actor.kill().unwrap();
    actor.wait().unwrap();
    let saved = checkpoint_steps(run_dir).unwrap();

    let total = saved + 1500;
    let resume_log = dir.join("resume.log");
    let mut resumed = spawn(
        &[
            "train",
            "--resume",
            run_dir.to_str().unwrap(),
            "--steps",
            &total.to_string(),
            "--actors",
            "1",
        ],
        &resume_log,
    );
    let status = exit_within(&mut resumed, Duration::from_secs(240), &resume_log);
    assert!(status.success(), "{}", log_text(&resume_log));
    assert!(checkpoint_steps(run_dir).unwrap() >= total);
    let learner_log = log_text(&run_dir.join("learner.log"));
    assert!(
        learner_log.contains("resuming from the checkpoint"),
        "{learner_log}"
    );

    // One series: the replay size is never written twice for a step and never shrinks; its
    // first value after the resume is the checkpoint's buffer (every step so far), not 0.
    let rows = metrics(run_dir);
    let sizes: Vec<(u64, f64)> = rows
        .iter()
        .filter(|r| r.1 == "replay/low_size")
        .map(|r| (r.0, r.2))
        .collect();
    for pair in sizes.windows(2) {
        assert!(
            pair[1].0 > pair[0].0 && pair[1].1 >= pair[0].1,
            "replay/low_size goes {:?} -> {:?}",
            pair[0],
            pair[1]
        );
    }
    let after = sizes.iter().find(|(step, _)| *step > saved).unwrap();
    assert!(
        after.1 >= saved as f64,
        "{after:?} after the resume at {saved}"
    );
    let record = std::fs::read_to_string(run_dir.join("run.toml")).unwrap();
    let record: toml::Table = record.parse().unwrap();
    let resumes = record["resumed"].as_array().unwrap();
    assert_eq!(resumes.len(), 1, "{record}");
    assert_eq!(
        resumes[0]["from_env_steps"].as_integer(),
        Some(saved as i64)
    );

    // Bad resumes are usage errors naming what is wrong, before anything starts.
    let learner_resume = |extra: &[&str]| {
        Command::new(CSR)
            .args([
                "learner",
                "--listen",
                &csr_protocol::free_loopback_endpoint().unwrap(),
            ])
            .args(extra)
            .output()
            .unwrap()
    };
    let replay = run_dir.join("checkpoint/low_replay.bin");
    let mut bytes = std::fs::read(&replay).unwrap();
    let last = bytes.len() - 1;
    bytes[last] ^= 0x40;
    std::fs::write(&replay, bytes).unwrap();
    let empty = dir.join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let cases: [(&[&str], &str); 5] = [
        (
            &["--resume", run_dir.to_str().unwrap()],
            "low_replay.bin: damaged",
        ),
        (
            &["--run-dir", run_dir.to_str().unwrap(), "--resume-existing"],
            "low_replay.bin: damaged",
        ),
        (&["--resume-existing"], "--run-dir"),
        (&["--resume", empty.to_str().unwrap()], "--resume"),
        (
            &["--resume", run_dir.to_str().unwrap(), "--seed", "3"],
            "--seed",
        ),
    ];
    for (args, needle) in cases {
        let out = learner_resume(args);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {stderr}");
        assert!(stderr.contains(needle), "{args:?}: {stderr}");
    }
}

#[test]
fn actors_keep_their_networks_through_a_learner_restart_and_rejoin_the_resumed_one() {
    let setup = LearnerSetup::new("rejoin");
    let LearnerSetup {
        dir,
        run_dir,
        endpoint,
        run_id,
        ..
    } = &setup;
    // The command line a supervisor (compose, systemd) repeats on every restart: the first
    // start finds no run and starts one; the restart below finds its checkpoint.
    let supervised = [
        "--set",
        "learner.checkpoint_every_steps=1000",
        "--resume-existing",
    ];
    let mut learner = setup.spawn_learner(&supervised);
    let mut actors = [setup.spawn_actor("a", &[]), setup.spawn_actor("b", &[])];
    wait_for(
        "a checkpoint past the warm-up",
        Duration::from_secs(180),
        || checkpoint_steps(run_dir).is_some_and(|steps| steps >= 2000),
    );
    learner.kill().unwrap();
    learner.wait().unwrap();
    let actor_log = |id: &str| log_text(&dir.join(format!("{id}.log")));
    wait_for("both actors to notice", Duration::from_secs(60), || {
        ["a", "b"]
            .iter()
            .all(|id| actor_log(id).contains("lost the learner"))
    });
    // The actors are still there, waiting.
    for actor in &mut actors {
        assert!(actor.try_wait().unwrap().is_none(), "an actor exited");
    }

    let saved = checkpoint_steps(run_dir).unwrap();
    let total = saved + 2000;
    let resumed_log = dir.join("resumed.log");
    let total_flag = total.to_string();
    let mut resumed = spawn_learner(
        &setup.config,
        endpoint,
        run_id,
        run_dir,
        &[&supervised[..], &["--steps", &total_flag]].concat(),
        &resumed_log,
    );
    let status = exit_within(&mut resumed, Duration::from_secs(240), &resumed_log);
    assert!(status.success(), "{}", log_text(&resumed_log));
    assert!(checkpoint_steps(run_dir).unwrap() >= total);
    for (id, actor) in ["a", "b"].iter().zip(&mut actors) {
        assert!(
            actor_log(id).contains("joined it again"),
            "{id}: {}",
            actor_log(id)
        );
        // Both took part: the resumed learner recorded their steps.
        assert!(
            metrics(run_dir)
                .iter()
                .any(|r| r.1 == format!("actor/{id}/env_steps") && r.0 > saved),
            "no steps of {id} after the resume"
        );
        let status = exit_within(
            actor,
            Duration::from_secs(30),
            &dir.join(format!("{id}.log")),
        );
        assert!(status.success(), "{id}: {}", actor_log(id));
    }
}

/// Puts, as raw bytes from a session of `zenoh_config` connected to `connect`, a chunk of
/// `victim`'s with episode id 10^9 on its `episodes/<id>` key and stats of 10^12 env steps on
/// its `stats/<id>` key, three times each.
fn forge_on_keys_of(victim: &str, setup: &LearnerSetup, connect: &str, zenoh_config: &Path) {
    use csr_protocol::{Codec, EpisodeChunk, RunAddress};

    let config = csr_config::Config::load(&setup.config).unwrap();
    let shapes = csr_learner::run_shapes(&config).unwrap();
    let chunk = EpisodeChunk {
        episode_id: 1_000_000_000,
        ..test_episode(&shapes, victim, 0)
    };
    let stats = test_stats(victim, 1_000_000_000_000);
    let codec = Codec::default();
    let runtime = tokio::runtime::Runtime::new().unwrap();
    runtime.block_on(async {
        let address = RunAddress {
            run_id: setup.run_id.clone(),
            listen: Vec::new(),
            connect: vec![connect.to_string()],
            zenoh_config: Some(zenoh_config.to_path_buf()),
        };
        let (session, keys) = address.open().await.unwrap();
        let puts = [
            (
                keys.episodes(victim).unwrap(),
                codec.encode(&chunk).unwrap(),
            ),
            (keys.stats(victim).unwrap(), codec.encode(&stats).unwrap()),
        ];
        for _ in 0..3 {
            for (key, bytes) in &puts {
                session.put(key, bytes.clone()).await.unwrap();
            }
            tokio::time::sleep(Duration::from_millis(200)).await;
        }
    });
}

/// Whether, with `victim`'s own certificate (`victim_config`), a credit of 10^12 env steps put
/// on `credit/<victim>` (a copy of a real one, so of the actor's instance) reaches a subscriber
/// of the operator's certificate (`watcher_config`) that hears the learner's real credits.
/// Returns (real credits heard, forged credit heard).
fn self_granted_credit_heard(
    victim: &str,
    setup: &LearnerSetup,
    connect: &str,
    victim_config: &Path,
    watcher_config: &Path,
) -> (bool, bool) {
    use csr_protocol::{Codec, Credit, RunAddress};

    const FORGED: u64 = 1_000_000_000_000;
    let codec = Codec::default();
    let address = |config: &Path| RunAddress {
        run_id: setup.run_id.clone(),
        listen: Vec::new(),
        connect: vec![connect.to_string()],
        zenoh_config: Some(config.to_path_buf()),
    };
    let runtime = tokio::runtime::Runtime::new().unwrap();
    runtime.block_on(async {
        let (watcher, keys) = address(watcher_config).open().await.unwrap();
        let key = keys.credit(victim).unwrap();
        let credits = watcher.declare_subscriber(&key).await.unwrap();
        let (forger, _) = address(victim_config).open().await.unwrap();
        let (mut real, mut forged, mut put) = (None::<Credit>, false, 0);
        let deadline = tokio::time::Instant::now() + Duration::from_secs(20);
        while tokio::time::Instant::now() < deadline && put < 10 {
            let wait = tokio::time::timeout(Duration::from_millis(200), credits.recv_async());
            if let Ok(Ok(sample)) = wait.await {
                let credit: Credit = codec.decode(&sample.payload().to_bytes()).unwrap();
                match credit.allowed_env_steps >= FORGED {
                    true => forged = true,
                    false => real = Some(credit),
                }
            }
            if let Some(credit) = &real {
                let forgery = Credit {
                    allowed_env_steps: FORGED,
                    ..credit.clone()
                };
                forger
                    .put(&key, codec.encode(&forgery).unwrap())
                    .await
                    .unwrap();
                put += 1;
            }
        }
        // The last forgeries' time to arrive.
        let until = tokio::time::Instant::now() + Duration::from_secs(2);
        while let Ok(Ok(sample)) = tokio::time::timeout_at(until, credits.recv_async()).await {
            let credit: Credit = codec.decode(&sample.payload().to_bytes()).unwrap();
            forged |= credit.allowed_env_steps >= FORGED;
        }
        (real.is_some(), forged)
    })
}

/// Runs `deploy/make-certs.sh` into `dir` for `actors`, for a learner on 127.0.0.1.
fn make_certs(dir: &Path, actors: &[&str]) {
    let status = Command::new(repo().join("deploy/make-certs.sh"))
        .arg(dir)
        .args(actors)
        .env("CSR_LEARNER_HOSTS", "localhost,127.0.0.1")
        .stdout(std::process::Stdio::null())
        .status()
        .unwrap();
    assert!(status.success(), "make-certs.sh failed");
}

#[test]
fn over_mutual_tls_only_actors_with_a_certificate_join_and_each_only_on_its_own_keys() {
    let setup = LearnerSetup::new("tls");
    let LearnerSetup {
        dir, run_dir, log, ..
    } = &setup;
    let certs = dir.join("certs");
    make_certs(&certs, &["a1", "a2"]);
    let port = setup.endpoint.rsplit(':').next().unwrap();
    let endpoint = format!("tls/127.0.0.1:{port}");
    let learner_config = certs.join("learner.json5");
    let _learner = spawn_learner(
        &setup.config,
        &endpoint,
        &setup.run_id,
        run_dir,
        &["--zenoh-config", learner_config.to_str().unwrap()],
        log,
    );
    let actor = |id: &str, zenoh_config: Option<&Path>, connect: &str| {
        let mut args = vec!["actor", "--connect", connect, "--run-id", &setup.run_id];
        args.extend(["--id", id, "--join-timeout", "15"]);
        if let Some(path) = zenoh_config {
            args.extend(["--zenoh-config", path.to_str().unwrap()]);
        }
        spawn(&args, &dir.join(format!("{id}.log")))
    };
    let a1_config = certs.join("actor-a1.json5");
    let _a1 = actor("a1", Some(&a1_config), &endpoint);
    let steps_of = |id: &str| {
        values(&metrics(run_dir), &format!("actor/{id}/env_steps"))
            .last()
            .copied()
            .unwrap_or(0.0)
    };
    wait_for("a1 to train over TLS", Duration::from_secs(120), || {
        steps_of("a1") >= 1000.0
    });

    // No certificate (plain TCP to the TLS port, or TLS without a client certificate): the
    // actor never joins and gives up.
    let mut plain = actor("plain", None, &setup.endpoint);
    let no_cert = dir.join("no-cert.json5");
    let ca = certs.join("ca.pem");
    std::fs::write(
        &no_cert,
        format!(
            "{{ transport: {{ link: {{ tls: {{ root_ca_certificate: {:?} }} }} }} }}",
            ca.to_str().unwrap()
        ),
    )
    .unwrap();
    let mut anonymous = actor("anonymous", Some(&no_cert), &endpoint);
    // a1's certificate under another id: access control refuses its hello on a2's key (and
    // whatever it would put on a2's keys), so it never joins and gives up.
    let mut impostor = actor("a2", Some(&a1_config), &endpoint);
    for (child, id) in [
        (&mut plain, "plain"),
        (&mut anonymous, "anonymous"),
        (&mut impostor, "a2"),
    ] {
        let status = exit_within(
            child,
            Duration::from_secs(60),
            &dir.join(format!("{id}.log")),
        );
        assert!(!status.success(), "{id} joined without its certificate");
    }
    // a1's certificate putting `control` (only the learner may): nothing reaches a1.
    common::put_control_stop(&setup.run_id, &endpoint, &a1_config, &setup.config);
    let before = steps_of("a1");
    wait_for("a1 to train on", Duration::from_secs(120), || {
        steps_of("a1") >= before + 1000.0
    });
    // a1's own certificate granting a1 a credit of 10^12 env steps: `credit/a1` is
    // subscribe-only for actors, so the forgery reaches nobody (a subscriber with the
    // operator's certificate hears the learner's credits, not it).
    let (real, forged) = self_granted_credit_heard(
        "a1",
        &setup,
        &endpoint,
        &a1_config,
        &certs.join("operator.json5"),
    );
    assert!(real, "no credit of the learner's heard on credit/a1");
    assert!(!forged, "a1's self-granted credit went through");
    // a2's own certificate putting raw bytes on a1's keys: a chunk of a1's with an episode id
    // far ahead (taken, it would make a1's real chunks duplicates) and stats of 10^12 steps.
    forge_on_keys_of("a1", &setup, &endpoint, &certs.join("actor-a2.json5"));
    let before = steps_of("a1");
    wait_for("a1 to train on", Duration::from_secs(120), || {
        steps_of("a1") >= before + 1000.0
    });
    let text = log_text(log);
    assert!(
        !text.contains("Duplicate"),
        "a forged chunk was taken:\n{text}"
    );
    let a1_steps = values(&metrics(run_dir), "actor/a1/env_steps");
    assert!(
        a1_steps.iter().all(|&steps| steps < 1e12),
        "forged stats recorded"
    );
    // Nothing of the impostor's arrived under a2's id: no hello, no stats, no liveliness
    // token, no chunk.
    let rows = metrics(run_dir);
    assert!(
        rows.iter().all(|(_, key, _)| !key.starts_with("actor/a2/")),
        "stats of the impostor reached the learner"
    );
    let text = log_text(log);
    for never in ["actor=a2", "actor=plain", "actor=anonymous"] {
        assert!(
            !text.contains(never),
            "{never} in the learner's log:\n{text}"
        );
    }
}

/// Trains `configs/baselines/pointmaze-u-<method>.toml` through `csr train` for 3,000 steps
/// with one actor, small networks and the schedule shrunk (`sets` on top, the method's own
/// rounds), checks that it evaluated, and that `csr eval` reads its checkpoint. Returns the
/// run folder and its metrics.
fn a_short_baseline_run(method: &str, sets: &[&str]) -> (PathBuf, Vec<(u64, String, f64)>) {
    let dir = scratch(method);
    let run_dir = dir.join("run");
    let config = repo().join(format!("configs/baselines/pointmaze-u-{method}.toml"));
    let mut command = Command::new(CSR);
    command
        .args(["train", "--config", config.to_str().unwrap()])
        .args(["--actors", "1", "--steps", "3000"])
        .args(["--run-dir", run_dir.to_str().unwrap()]);
    let shrunk = [
        "td3.hidden=64",
        "td3.warmup_steps=500",
        "td3.low_updates_per_step=0.1",
        "td3.high_updates_per_step=0.01",
        "learner.eval_every_steps=1500",
        "learner.eval_episodes=2",
    ];
    for set in shrunk.iter().chain(sets) {
        command.args(["--set", set]);
    }
    let out = command.output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    let rows = metrics(&run_dir);
    assert!(!values(&rows, "eval/success_rate").is_empty());
    let eval = Command::new(CSR)
        .args(["eval", "--checkpoint", run_dir.to_str().unwrap()])
        .args(["--episodes", "1"])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&eval.stdout);
    assert!(
        eval.status.success() && text.contains("pointmaze-u: policy version"),
        "{text}{}",
        String::from_utf8_lossy(&eval.stderr)
    );
    (run_dir, rows)
}

#[test]
fn lesson_trains_pointmaze_u_through_csr_train_and_its_checkpoint_evaluates() {
    let (_, rows) = a_short_baseline_run(
        "lesson",
        &[
            "representation.update_every_episodes=2",
            "representation.updates_per_round=5",
        ],
    );
    let slowness = values(&rows, "losses/slowness_loss");
    assert!(
        !slowness.is_empty() && slowness.iter().all(|v| v.is_finite()),
        "LESSON's term trained: {slowness:?}"
    );
    for csr_term in ["losses/nce_loss", "losses/rec_loss", "losses/dyn_loss"] {
        assert!(values(&rows, csr_term).is_empty(), "{csr_term} trained");
    }
}

#[test]
fn hess_trains_pointmaze_u_through_csr_train_and_its_checkpoint_evaluates() {
    let (run_dir, rows) = a_short_baseline_run(
        "hess",
        &[
            "representation.update_every_episodes=2",
            "representation.updates_per_round=5",
            "hess.potential_after_episodes=2",
        ],
    );
    for own in ["losses/slowness_loss", "losses/stb_loss"] {
        let trained = values(&rows, own);
        assert!(
            !trained.is_empty() && trained.iter().all(|v| v.is_finite()),
            "HESS's {own}: {trained:?}"
        );
    }
    // Candidates were scored and the potential grew from the actor's exploring decisions.
    let cells = values(&rows, "diagnostics/hess_cells");
    assert!(cells.iter().any(|&n| n > 0.0), "{cells:?}");
    let potential = values(&rows, "diagnostics/hess_potential");
    assert!(potential.last().is_some_and(|&p| p > 0.0), "{potential:?}");
    assert!(values(&rows, "losses/nce_loss").is_empty());
    assert!(
        run_dir.join("checkpoint/active_exploration.state").exists(),
        "the checkpoint holds novelty and potential"
    );
}

#[test]
fn hlps_trains_pointmaze_u_through_csr_train_and_its_checkpoint_evaluates() {
    let (run_dir, rows) = a_short_baseline_run(
        "hlps",
        &[
            "representation.update_every_episodes=2",
            "representation.updates_per_round=5",
            "hlps.gp_every_episodes=2",
            "hlps.gp_updates_per_round=5",
            "hlps.gp_batch_size=20",
            // large enough to see the kernel move in five steps
            "hlps.gp_lr=0.01",
        ],
    );
    for own in ["losses/slowness_loss", "losses/gp_loss"] {
        let trained = values(&rows, own);
        assert!(
            !trained.is_empty() && trained.iter().all(|v| v.is_finite()),
            "HLPS's {own}: {trained:?}"
        );
    }
    let length = values(&rows, "diagnostics/gp_log_length");
    assert!(
        length.iter().any(|&l| (l - 0.001).abs() > 1e-3),
        "the kernel trained: {length:?}"
    );
    assert!(values(&rows, "losses/stb_loss").is_empty());
    for file in ["subgoal_gp.state", "subgoal_gp.bpk"] {
        assert!(
            run_dir.join("checkpoint").join(file).exists(),
            "the checkpoint holds {file}"
        );
    }
}

#[test]
fn hrac_trains_pointmaze_u_through_csr_train_and_its_checkpoint_evaluates() {
    let (run_dir, rows) = a_short_baseline_run(
        "hrac",
        &[
            "adjacency.update_every_episodes=2",
            "adjacency.updates_per_round=5",
        ],
    );
    for own in ["losses/adjacency_loss", "losses/high_adjacency_penalty"] {
        let trained = values(&rows, own);
        assert!(
            !trained.is_empty() && trained.iter().all(|v| v.is_finite()),
            "HRAC's {own}: {trained:?}"
        );
    }
    // No representation round: HRAC's subgoal space is fixed.
    assert!(values(&rows, "losses/repr_loss").is_empty());
    assert!(
        run_dir.join("checkpoint/adjacency.state").exists(),
        "the checkpoint holds the adjacency graph"
    );
}

#[test]
fn sac_trains_pointmaze_u_through_csr_train_and_its_checkpoint_evaluates() {
    let (run_dir, rows) = a_short_baseline_run(
        "sac",
        &[
            "sac.hidden=64",
            "sac.warmup_steps=500",
            "sac.updates_per_step=0.1",
        ],
    );
    for own in [
        "losses/sac_critic_loss",
        "losses/sac_actor_loss",
        "losses/sac_alpha",
    ] {
        let trained = values(&rows, own);
        assert!(
            !trained.is_empty() && trained.iter().all(|v| v.is_finite()),
            "SAC's {own}: {trained:?}"
        );
    }
    // One flat policy: no TD3 level, no subgoal space, no high-level replay.
    for two_level in ["losses/low_critic_loss", "losses/repr_loss"] {
        assert!(values(&rows, two_level).is_empty(), "{two_level} trained");
    }
    assert!(values(&rows, "replay/high_size").iter().all(|&n| n == 0.0));
    assert!(run_dir.join("checkpoint/sac.state").exists());
    assert!(run_dir.join("checkpoint/sac_actor.bpk").exists());
}
