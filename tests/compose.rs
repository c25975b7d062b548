//! The docker compose deployments, in both topologies: `deploy/compose.yaml` (actors connect to
//! the learner) and `deploy/compose-router.yaml` (a learner and a router on one network, the
//! actors on another, reaching the learner only through the router). In each: the image;
//! mutual TLS with access control (the learner's, or the router's); actor containers without a
//! certificate refused, and one with a replica's certificate under another id never joining;
//! two actor services of `make-certs.sh --replicas`, each with its own certificate; a killed actor restarted by compose, an actor cut off the network for 20 s
//! publishing again after it, a restarted learner container going on from its checkpoint in the
//! volume, `stop` leaving a checkpoint that `csr eval` reads from the volume. The two run one
//! after the other (two deployments at once would share this machine's two cores). Skipped,
//! saying so, where no Docker engine or compose answers, except where `CI` is set: there they
//! fail.

use std::collections::HashSet;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::Mutex;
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

/// What differs between the two deployments.
struct Topology {
    /// The compose file, under `deploy/`.
    file: &'static str,
    /// The service actors connect to (and whose port is published).
    entry: &'static str,
    /// `make-certs.sh`'s variable for that service's host names.
    hosts_variable: &'static str,
    /// The compose network the actors are on.
    actor_network: &'static str,
}

/// Actors connect to the learner.
const DIRECT: Topology = Topology {
    file: "compose.yaml",
    entry: "learner",
    hosts_variable: "CSR_LEARNER_HOSTS",
    actor_network: "default",
};

/// Actors connect to a router, which alone reaches the learner.
const THROUGH_A_ROUTER: Topology = Topology {
    file: "compose-router.yaml",
    entry: "router",
    hosts_variable: "CSR_ROUTER_HOSTS",
    actor_network: "frontend",
};

/// Held by each deployment test: one at a time.
static ONE_DEPLOYMENT: Mutex<()> = Mutex::new(());

/// A compose project of this test, taken down with its volume when dropped.
struct Project {
    name: String,
    file: &'static str,
    /// `compose-actors.yaml` of `make-certs.sh --replicas`: the actor services.
    actors: PathBuf,
    actor_network: &'static str,
    env: Vec<(&'static str, String)>,
}

impl Project {
    /// `docker-compose ARGS` on this project, to run with [`run_ok`] or `output()`.
    fn command(&self, args: &[&str]) -> Command {
        let mut command = Command::new("docker-compose");
        command
            .arg("-f")
            .arg(repo().join("deploy").join(self.file))
            .arg("-f")
            .arg(&self.actors)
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

impl Project {
    /// `docker run` of the test's image as an actor on the actors' network, with the test's
    /// certificate folder at `/run/secrets`: `args` after `actor --run-id compose`.
    fn actor(&self, image: &str, certs: &Path, detach: Option<&str>, args: &[&str]) -> Command {
        let mut command = Command::new("docker");
        command.arg("run");
        match detach {
            Some(name) => command.args(["-d", "--name", name]),
            None => command.arg("--rm"),
        };
        command
            .args(["--network", &self.network()])
            .args(["-v", &format!("{}:/run/secrets:ro", certs.display())])
            .args([image, "actor", "--run-id", "compose"])
            .args(args);
        command
    }

    /// The compose network the actors are on.
    fn network(&self) -> String {
        format!("{}_{}", self.name, self.actor_network)
    }

    /// A container's field, by `docker inspect -f FORMAT`.
    fn inspect(&self, container: &str, format: &str) -> String {
        let out = run_ok(
            Command::new("docker").args(["inspect", "-f", format, container]),
            "docker inspect",
        );
        String::from_utf8_lossy(&out.stdout).trim().to_string()
    }
}

impl Drop for Project {
    fn drop(&mut self) {
        let impostor = format!("{}_impostor", self.name);
        let _ = Command::new("docker")
            .args(["rm", "-f", &impostor])
            .output();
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
            "timed out waiting for {what}; learner log:\n{}\nthe last lines of every service:\n{}",
            project.logs("learner"),
            String::from_utf8_lossy(
                &project
                    .compose(&["logs", "--no-color", "--tail", "40"])
                    .stdout
            )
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

/// Whether Docker and docker-compose answer. Where they do not, a test skips, saying so on
/// the terminal (past libtest's capture, which would hide it in a passing test); with `CI` set
/// it fails instead, so CI cannot pass without its compose tests.
fn docker_or_skip() -> bool {
    if docker_available() {
        return true;
    }
    let why = "no Docker engine or docker-compose answers (`docker info`)";
    if std::env::var_os("CI").is_some() {
        panic!("{why}, and CI is set: the compose tests must run there");
    }
    use std::io::Write;
    let _ = writeln!(std::io::stderr(), "compose test skipped: {why}");
    false
}

#[test]
fn compose_trains_over_tls_refuses_actors_without_their_rights_and_survives_a_crash_a_cut_and_a_learner_restart()
 {
    deployment(&DIRECT);
}

#[test]
fn both_compose_files_are_valid_compose_files() {
    if !docker_or_skip() {
        return;
    }
    for topology in [&DIRECT, &THROUGH_A_ROUTER] {
        let dir = scratch(&format!("compose-config-{}", topology.entry));
        let certs = make_certs(&dir, topology);
        let file = repo().join("deploy").join(topology.file);
        let services = |extra: &[&Path]| {
            let mut command = Command::new("docker-compose");
            command.arg("-f").arg(&file);
            for extra in extra {
                command.arg("-f").arg(extra);
            }
            let out = run_ok(
                command
                    .args(["config", "--services"])
                    .env("CSR_CERTS", &certs),
                "docker-compose config",
            );
            let mut services: Vec<String> = String::from_utf8_lossy(&out.stdout)
                .lines()
                .map(str::to_owned)
                .collect();
            services.sort();
            services
        };
        let base: &[&str] = match topology.entry {
            "router" => &["learner", "router"],
            _ => &["learner"],
        };
        assert_eq!(services(&[]), base, "{}", file.display());
        let mut with_actors = vec!["actor-1", "actor-2"];
        with_actors.extend(base);
        with_actors.sort();
        assert_eq!(
            services(&[&certs.join("compose-actors.yaml")]),
            with_actors,
            "{} with the replicas",
            file.display()
        );
        // Each replica on the actors' network, with its own certificate and id.
        let actors = std::fs::read_to_string(certs.join("compose-actors.yaml")).unwrap();
        for n in [1, 2] {
            assert!(
                actors.contains(&format!("\"--id\", \"compose-{n}\"")),
                "{actors}"
            );
            assert!(
                actors.contains(&format!("actor-compose-{n}.key")),
                "{actors}"
            );
        }
        assert_eq!(
            actors.contains("networks: [frontend]"),
            topology.entry == "router",
            "{actors}"
        );
        let _ = std::fs::remove_dir_all(&dir);
    }
}

/// The direct deployment's cases, with a router between the actors and the learner. Out of
/// CI until it had passed six runs in a row after the fixes of `docs/deployment.md` ("The router
/// topology in compose"), three of them beside a training sweep or a build.
#[test]
fn compose_through_a_router_trains_over_tls_refuses_actors_without_their_rights_and_survives_a_crash_a_cut_and_a_learner_restart()
 {
    deployment(&THROUGH_A_ROUTER);
}

fn deployment(topology: &Topology) {
    if !docker_or_skip() {
        return;
    }
    let _one = ONE_DEPLOYMENT.lock().unwrap_or_else(|p| p.into_inner());
    let entry = topology.entry;
    let dir = scratch(&format!("compose-{entry}"));
    let pid = std::process::id();
    let image = format!("csr-test:{pid}");
    run_ok(
        Command::new(repo().join("deploy/build-image.sh"))
            .arg(CSR)
            .env("CSR_IMAGE", &image),
        "build-image.sh",
    );
    // Two compose actors, compose-1 and compose-2, each with a certificate of its own.
    let certs = make_certs(&dir, topology);
    // Files on the host, for a container without a client certificate and for this test's
    // own session with compose-1's certificate through the published port.
    std::fs::write(
        certs.join("no-cert.json5"),
        format!(
            r#"{{ connect: {{ endpoints: ["tls/{entry}:7447"] }},
             transport: {{ link: {{ tls: {{ root_ca_certificate: "/run/secrets/ca.pem" }} }} }} }}"#
        ),
    )
    .unwrap();
    let replica_on_host = certs.join("compose-1-on-host.json5");
    let replica_file = std::fs::read_to_string(certs.join("actor-compose-1.json5")).unwrap();
    std::fs::write(
        &replica_on_host,
        replica_file.replace("/run/secrets", certs.to_str().unwrap()),
    )
    .unwrap();
    let port = csr_protocol::free_loopback_endpoint().unwrap();
    let port = port.rsplit(':').next().unwrap().to_string();
    let project = Project {
        name: format!("csrtest{pid}{entry}"),
        file: topology.file,
        actors: certs.join("compose-actors.yaml"),
        actor_network: topology.actor_network,
        env: vec![
            ("CSR_IMAGE", image.clone()),
            ("CSR_CERTS", certs.to_str().unwrap().to_string()),
            ("CSR_CONFIG", "configs/pointmaze-u.toml".into()),
            ("CSR_PORT", port.clone()),
        ],
    };
    run_ok(
        &mut project.command(&["up", "-d", "learner"]),
        "docker-compose up (no actor yet)",
    );
    let learner = format!("{}_learner_1", project.name);
    wait_for(
        "the learner healthy",
        Duration::from_secs(120),
        &project,
        || project.inspect(&learner, "{{.State.Health.Status}}") == "healthy",
    );
    // While no actor has joined: plain TCP to the TLS port, and TLS without a client
    // certificate. Neither joins (each gives up after its join timeout), so nothing of theirs
    // reaches the replay.
    let plain = format!("tcp/{entry}:7447");
    let mut refused: Vec<_> = [
        ["--id", "plain", "--connect", &plain],
        [
            "--id",
            "anonymous",
            "--zenoh-config",
            "/run/secrets/no-cert.json5",
        ],
    ]
    .iter()
    .map(|args| {
        let mut all = args.to_vec();
        all.extend(["--join-timeout", "20"]);
        project
            .actor(&image, &certs, None, &all)
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap()
    })
    .collect();
    for child in &mut refused {
        assert!(
            !child.wait().unwrap().success(),
            "an actor container without a certificate joined"
        );
    }
    let log = project.logs("learner");
    assert!(
        actors_alive(&log).is_empty() && !log.contains("actor="),
        "an actor without a certificate reached the learner:\n{log}"
    );
    // A replica's certificate (compose-1's) under another id, a2: it joins the session (it
    // has a certificate), but access control refuses its hello on a2's key (and whatever it
    // would put under a2's keys), so it never joins the run and gives up after its join
    // timeout. Each replica has a certificate of its own, so no replica can act as another.
    let impostor = format!("{}_impostor", project.name);
    run_ok(
        &mut project.actor(
            &image,
            &certs,
            Some(&impostor),
            &[
                "--id",
                "a2",
                "--zenoh-config",
                "/run/secrets/actor-compose-1.json5",
                "--join-timeout",
                "20",
            ],
        ),
        "docker run (the impostor)",
    );
    run_ok(
        &mut project.command(&["up", "-d"]),
        "docker-compose up (two actors)",
    );
    wait_for("two actors", Duration::from_secs(180), &project, || {
        actors_alive(&project.logs("learner")).len() >= 2
    });
    let compose_actors = actors_alive(&project.logs("learner"));
    wait_for("an evaluation", Duration::from_secs(240), &project, || {
        project.logs("learner").contains("evaluation step=")
    });
    // compose-1's certificate putting `control` from this host, through the published port
    // (only the learner and the operator may): no actor stops.
    let config = repo().join("configs/pointmaze-u.toml");
    common::put_control_stop(
        "compose",
        &format!("tls/localhost:{port}"),
        &replica_on_host,
        &config,
    );
    std::thread::sleep(Duration::from_secs(5));
    let log = project.logs("learner");
    assert!(
        !log.contains("actor left"),
        "an actor stopped on compose-1's control message:\n{log}"
    );
    for n in [1, 2] {
        let actor = format!("{}_actor-{n}_1", project.name);
        assert_eq!(project.inspect(&actor, "{{.RestartCount}}"), "0", "{actor}");
    }
    // The impostor has given up, unanswered.
    wait_for(
        "the impostor to give up",
        Duration::from_secs(60),
        &project,
        || project.inspect(&impostor, "{{.State.Running}}") == "false",
    );
    assert_ne!(project.inspect(&impostor, "{{.State.ExitCode}}"), "0");
    // One actor's process killed (a crash: `docker kill` would count as a manual stop, which
    // restart policies leave alone): compose starts it again (restart: unless-stopped) and it
    // rejoins with the newest weights.
    let container = format!("{}_actor-1_1", project.name);
    let inspect = run_ok(
        Command::new("docker").args(["inspect", "-f", "{{.State.Pid}}", &container]),
        "docker inspect",
    );
    let actor_pid = String::from_utf8_lossy(&inspect.stdout).trim().to_string();
    let killed_id = "compose-1";
    let before_kill = project.logs("learner").lines().count();
    run_ok(Command::new("kill").args(["-9", &actor_pid]), "kill -9");
    // The container keeps its host name, so the actor comes back under the same id as a new
    // instance: "actor restarted" if its hello comes within the learner's 2 s grace for a
    // token that has gone, else "actor left" and then its hello ("actor said hello").
    wait_for(
        "the killed actor back",
        Duration::from_secs(120),
        &project,
        || {
            let log = project.logs("learner");
            let mine: Vec<&str> = log
                .lines()
                .skip(before_kill)
                .filter(|line| {
                    line.ends_with(&format!("actor={killed_id}"))
                        || line.contains(&format!("actor={killed_id} "))
                })
                .collect();
            let said = |what: &str| mine.iter().position(|line| line.contains(what));
            said("actor restarted").is_some()
                || said("actor left")
                    .is_some_and(|left| said("actor said hello").is_some_and(|hello| hello > left))
        },
    );
    // The other actor cut off the network for 20 s. The learner trains on with the first
    // actor during the cut (a put blocked on the cut link holds the learner, or the router
    // that forwards it, for 5 s at most: with the 60 s of other processes one cut actor
    // stopped the whole run for a minute, so a progress line, due every 30 s, must come
    // within 40 s). After the cut the actor
    // publishes again, and nothing it sent before the cut is taken twice (the intake refuses
    // a chunk that does not come after the last one taken).
    let cut = format!("{}_actor-2_1", project.name);
    let network = project.network();
    let cut_steps = || actor_steps(&copied_metrics(&learner, &dir), "compose-2");
    let steps_before_cut = cut_steps();
    let progress_before = project.logs("learner").matches("progress: ").count();
    run_ok(
        Command::new("docker").args(["network", "disconnect", &network, &cut]),
        "docker network disconnect",
    );
    let cut_at = Instant::now();
    wait_for(
        "the learner training on during the cut",
        Duration::from_secs(40),
        &project,
        || project.logs("learner").matches("progress: ").count() > progress_before,
    );
    std::thread::sleep(Duration::from_secs(20).saturating_sub(cut_at.elapsed()));
    let steps_in_cut = cut_steps();
    assert!(steps_in_cut >= steps_before_cut);
    run_ok(
        Command::new("docker").args(["network", "connect", &network, &cut]),
        "docker network connect",
    );
    // 180 s: a same-session rejoin that hears no credit is followed, a credit silence (30 s)
    // later, by one on a new session (docs/deployment.md, "A third way"); CI once saw two
    // same-session rejoins in a row before it.
    wait_for(
        "the cut actor publishing again",
        Duration::from_secs(180),
        &project,
        || cut_steps() > steps_in_cut,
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
    // Nothing of the impostor's arrived under a2's id: no hello, no liveliness token, no
    // stats, no chunk.
    for never in ["actor=a2", "actor=plain", "actor=anonymous"] {
        assert!(!log.contains(never), "{never} in the learner's log:\n{log}");
    }
    run_ok(
        &mut project.command(&["stop", "-t", "60"]),
        "docker-compose stop",
    );
    let log = project.logs("learner");
    // What the presence rules saw, for the record (`--nocapture`).
    let seen = |what: &str| log.matches(what).count();
    eprintln!(
        "{entry}: tokens flickered {}, actors left {}, restarted {}, chunks refused {}",
        seen("token back within the grace"),
        seen("actor left"),
        seen("actor restarted"),
        seen("refused an episode chunk"),
    );
    let stopped = log
        .lines()
        .find_map(|l| l.split("learner stopped steps=").nth(1))
        .unwrap_or_else(|| panic!("the learner did not stop cleanly:\n{log}"));
    let steps: u64 = stopped.split_whitespace().next().unwrap().parse().unwrap();
    assert!(steps >= 500, "only {steps} steps trained:\n{log}");
    let metrics = copied_metrics(&learner, &dir);
    for id in &compose_actors {
        assert!(
            metrics.contains(&format!("actor/{id}/env_steps")),
            "no stats of {id}"
        );
    }
    assert!(
        !metrics.contains("actor/a2/"),
        "the impostor's stats reached the learner"
    );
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

/// `make-certs.sh DIR/certs --replicas 2` for a topology, with paths as the containers see
/// them: the CA, the learner's, the router's, the operator's and two actors' certificates,
/// and `compose-actors.yaml`.
fn make_certs(dir: &Path, topology: &Topology) -> PathBuf {
    let certs = dir.join("certs");
    run_ok(
        Command::new(repo().join("deploy/make-certs.sh"))
            .arg(&certs)
            .args(["--replicas", "2"])
            .env(
                topology.hosts_variable,
                format!("{},localhost", topology.entry),
            )
            .env("CSR_CERT_DIR", "/run/secrets"),
        "make-certs.sh",
    );
    certs
}

/// The last `actor/<id>/env_steps` of a `metrics.csv` (0 before the first).
fn actor_steps(metrics: &str, id: &str) -> f64 {
    let key = format!(",actor/{id}/env_steps,");
    metrics
        .lines()
        .rev()
        .find_map(|line| line.split_once(&key)?.1.trim().parse().ok())
        .unwrap_or(0.0)
}

/// The learner's `metrics.csv`, copied out of its container (running or stopped) into `dir`.
fn copied_metrics(learner: &str, dir: &Path) -> String {
    let to: PathBuf = dir.join("metrics.csv");
    run_ok(
        Command::new("docker").args([
            "cp",
            &format!("{learner}:/runs/compose/metrics.csv"),
            to.to_str().unwrap(),
        ]),
        "docker cp metrics.csv",
    );
    std::fs::read_to_string(to).unwrap()
}
