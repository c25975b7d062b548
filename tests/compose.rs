//! The docker compose deployment (`deploy/compose.yaml`): the image, mutual TLS, a scaled actor
//! service, a killed actor restarted by compose, an actor cut off the network for 20 s and
//! taken back, a restarted learner container going on from its checkpoint in the volume,
//! `stop` leaving a checkpoint that `csr eval` reads from the volume. Skipped, saying so, where no Docker engine or compose answers.

use std::collections::HashSet;
use std::path::Path;
use std::process::{Command, Output};
use std::time::{Duration, Instant};

mod common;

use common::{CSR, repo, scratch};

/// Whether `docker info` and `docker-compose version` both answer.
fn docker_available() -> bool {
    let answers = |program: &str, arg: &str| {
        Command::new(program)
            .arg(arg)
            .output()
            .is_ok_and(|o| o.status.success())
    };
    answers("docker", "info") && answers("docker-compose", "version")
}

/// A compose project of this test, taken down with its volume when dropped.
struct Project {
    name: String,
    env: Vec<(&'static str, String)>,
}

impl Project {
    /// `docker-compose ARGS` on this project, to run with [`run_ok`] or `output()`.
    fn command(&self, args: &[&str]) -> Command {
        let mut command = Command::new("docker-compose");
        command
            .arg("-f")
            .arg(repo().join("deploy/compose.yaml"))
            .args(["-p", &self.name])
            .args(args)
            .envs(self.env.iter().map(|(k, v)| (*k, v.as_str())));
        command
    }

    fn compose(&self, args: &[&str]) -> Output {
        self.command(args).output().unwrap()
    }

    fn logs(&self, service: &str) -> String {
        let out = self.compose(&["logs", "--no-color", service]);
        String::from_utf8_lossy(&out.stdout).into_owned()
    }
}

impl Drop for Project {
    fn drop(&mut self) {
        let _ = self.compose(&["down", "-v", "-t", "5"]);
    }
}

/// The distinct actor ids the learner has logged as alive.
fn actors_alive(learner_log: &str) -> HashSet<String> {
    learner_log
        .lines()
        .filter_map(|l| l.split("actor alive actor=").nth(1))
        .map(|id| id.trim().to_string())
        .collect()
}

fn wait_for(what: &str, timeout: Duration, project: &Project, mut done: impl FnMut() -> bool) {
    let deadline = Instant::now() + timeout;
    while !done() {
        assert!(
            Instant::now() < deadline,
            "timed out waiting for {what}; learner log:\n{}",
            project.logs("learner")
        );
        std::thread::sleep(Duration::from_secs(1));
    }
}

fn run_ok(command: &mut Command, what: &str) -> Output {
    let out = command.output().unwrap();
    assert!(
        out.status.success(),
        "{what} failed:\n{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

#[test]
fn compose_trains_over_tls_through_an_actor_crash_a_network_cut_and_a_learner_restart() {
    if !docker_available() {
        eprintln!("skipped: no Docker engine or docker-compose answers (`docker info`)");
        return;
    }
    let dir = scratch("compose");
    let pid = std::process::id();
    let image = format!("csr-test:{pid}");
    run_ok(
        Command::new(repo().join("deploy/build-image.sh"))
            .arg(CSR)
            .env("CSR_IMAGE", &image),
        "build-image.sh",
    );
    let certs = dir.join("certs");
    run_ok(
        Command::new(repo().join("deploy/make-certs.sh"))
            .arg(&certs)
            .args(["--group", "compose-actor"])
            .env("CSR_LEARNER_HOSTS", "learner,localhost")
            .env("CSR_CERT_DIR", "/run/secrets"),
        "make-certs.sh",
    );
    let port = csr_protocol::free_loopback_endpoint().unwrap();
    let port = port.rsplit(':').next().unwrap().to_string();
    let project = Project {
        name: format!("csrtest{pid}"),
        env: vec![
            ("CSR_IMAGE", image.clone()),
            ("CSR_CERTS", certs.to_str().unwrap().to_string()),
            ("CSR_CONFIG", "configs/pointmaze-u.toml".into()),
            ("CSR_PORT", port),
        ],
    };
    run_ok(
        &mut project.command(&["up", "-d", "--scale", "actor=2"]),
        "docker-compose up",
    );
    wait_for("two actors", Duration::from_secs(180), &project, || {
        actors_alive(&project.logs("learner")).len() >= 2
    });
    // One actor's process killed (a crash: `docker kill` would count as a manual stop, which
    // restart policies leave alone): compose starts it again (restart: unless-stopped) and it
    // rejoins with the newest weights.
    let container = format!("{}_actor_1", project.name);
    let inspect = run_ok(
        Command::new("docker").args(["inspect", "-f", "{{.State.Pid}}", &container]),
        "docker inspect",
    );
    let actor_pid = String::from_utf8_lossy(&inspect.stdout).trim().to_string();
    run_ok(Command::new("kill").args(["-9", &actor_pid]), "kill -9");
    // The container keeps its host name, so the actor comes back under the same id: as a
    // new instance ("actor restarted") or, if its liveliness token arrives first, "actor back".
    wait_for(
        "the killed actor back",
        Duration::from_secs(120),
        &project,
        || {
            let log = project.logs("learner");
            log.split_once("actor left").is_some_and(|(_, after)| {
                ["actor alive", "actor back", "actor restarted"]
                    .iter()
                    .any(|line| after.contains(line))
            })
        },
    );
    // The other actor cut off the network for 20 s. A put towards it blocks the learner's
    // loop until zenoh gives up on the link: within the cut (5 s for the learner; with the 60 s
    // of the other processes one cut actor stopped the run for a minute). The learner lets the
    // actor go and takes it back when it reconnects; nothing it sent before the cut is taken
    // twice (the intake refuses a chunk that does not come after the last one taken).
    let cut = format!("{}_actor_2", project.name);
    let network = format!("{}_default", project.name);
    let inspect = run_ok(
        Command::new("docker").args(["inspect", "-f", "{{.Config.Hostname}}", &cut]),
        "docker inspect",
    );
    let cut_id = format!(
        "actor-{}-1",
        String::from_utf8_lossy(&inspect.stdout).trim()
    );
    let left = format!("actor left actor={cut_id}");
    let left_before = project.logs("learner").matches(&left).count();
    let actor_log = run_ok(Command::new("docker").args(["logs", &cut]), "docker logs");
    // `docker logs` replays the container's stderr, where csr logs, on its own stderr.
    let zid = String::from_utf8_lossy(&actor_log.stderr)
        .split("Using ZID: ")
        .nth(1)
        .and_then(|rest| rest.split_whitespace().next())
        .map(str::to_string)
        .expect("the actor logs its zenoh id");
    let gave_up = format!("network message to {zid}. Closing transport");
    run_ok(
        Command::new("docker").args(["network", "disconnect", &network, &cut]),
        "docker network disconnect",
    );
    let cut_at = Instant::now();
    wait_for(
        "the learner giving up on the cut link during the cut",
        Duration::from_secs(20),
        &project,
        || project.logs("learner").contains(&gave_up),
    );
    std::thread::sleep(Duration::from_secs(20).saturating_sub(cut_at.elapsed()));
    run_ok(
        Command::new("docker").args(["network", "connect", &network, &cut]),
        "docker network connect",
    );
    wait_for(
        "the cut actor let go and back",
        Duration::from_secs(120),
        &project,
        || {
            let log = project.logs("learner");
            log.matches(&left).count() > left_before
                && log.rsplit_once(&left).is_some_and(|(_, after)| {
                    ["actor alive", "actor back", "actor restarted"]
                        .iter()
                        .any(|line| after.contains(&format!("{line} actor={cut_id}")))
                })
        },
    );
    // The learner container restarted (SIGTERM, so it checkpoints first): the same command
    // line, with `--resume-existing`, goes on from the checkpoint in the volume, and the
    // actors, which kept their networks, join it again.
    run_ok(
        &mut project.command(&["restart", "-t", "60", "learner"]),
        "docker-compose restart learner",
    );
    wait_for(
        "the restarted learner resumed with actors",
        Duration::from_secs(180),
        &project,
        || {
            let log = project.logs("learner");
            log.rsplit_once("resuming from the checkpoint")
                .is_some_and(|(_, after)| !actors_alive(after).is_empty())
        },
    );
    let log = project.logs("learner");
    assert!(
        !log.contains("Duplicate"),
        "a chunk was taken twice or replayed:\n{log}"
    );
    run_ok(
        &mut project.command(&["stop", "-t", "60"]),
        "docker-compose stop",
    );
    let log = project.logs("learner");
    let stopped = log
        .lines()
        .find_map(|l| l.split("learner stopped steps=").nth(1))
        .unwrap_or_else(|| panic!("the learner did not stop cleanly:\n{log}"));
    let steps: u64 = stopped.split_whitespace().next().unwrap().parse().unwrap();
    assert!(steps >= 500, "only {steps} steps trained:\n{log}");
    let eval = run_ok(
        Command::new("docker").args([
            "run",
            "--rm",
            "-v",
            &format!("{}_runs:/runs", project.name),
            &image,
            "eval",
            "--checkpoint",
            "/runs/compose",
            "--episodes",
            "1",
        ]),
        "csr eval in a container",
    );
    let text = String::from_utf8_lossy(&eval.stdout);
    assert!(text.contains("pointmaze-u: policy version"), "{text}");
    drop(project);
    let _ = Command::new("docker").args(["rmi", &image]).output();
    let _ = std::fs::remove_dir_all(Path::new(&dir));
}
