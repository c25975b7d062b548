//! Zenoh session configuration: peers with explicit endpoints and no multicast scouting, or
//! whatever a Zenoh configuration file (`--zenoh-config`) says, under the endpoint flags.

use std::net::TcpListener;
use std::path::{Path, PathBuf};

use zenoh::Config;

use crate::error::ProtocolError;
use crate::keys::Keys;

/// Where a process finds its run: the run id and its Zenoh endpoints.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RunAddress {
    /// The run (`csr/<run_id>/...`).
    pub run_id: String,
    /// Endpoints to listen on, e.g. `tcp/0.0.0.0:7447` (the learner).
    pub listen: Vec<String>,
    /// Endpoints to connect to, e.g. `tcp/<learner-host>:7447` (an actor).
    pub connect: Vec<String>,
    /// A Zenoh configuration file (json5, Zenoh's own format) the session starts from.
    pub zenoh_config: Option<PathBuf>,
}

impl RunAddress {
    /// The run's keys and a session configured by [`session_config`](Self::session_config).
    pub async fn open(&self) -> Result<(zenoh::Session, Keys), ProtocolError> {
        self.open_with(Self::session_config).await
    }

    /// [`open`](Self::open) for the learner, configured by
    /// [`learner_config`](Self::learner_config).
    pub async fn open_learner(&self) -> Result<(zenoh::Session, Keys), ProtocolError> {
        self.open_with(Self::learner_config).await
    }

    async fn open_with(
        &self,
        config: impl FnOnce(&Self) -> Result<Config, ProtocolError>,
    ) -> Result<(zenoh::Session, Keys), ProtocolError> {
        let keys = Keys::new(&self.run_id)?;
        let session = open(config(self)?).await?;
        Ok((session, keys))
    }

    /// The learner's configuration: [`session_config`](Self::session_config)'s layers, with
    /// the learner's patience for blocked links ([`LEARNER_BLOCK_BEFORE_CLOSE_MICROS`]) where
    /// the file sets none, unless the learner is a client (of a router): its one link then
    /// carries every actor, and closing it would drop them all, so it keeps the patience of
    /// other processes ([`BLOCK_BEFORE_CLOSE_MICROS`]); the router gives up on a cut actor's
    /// link instead ([`router_config`]).
    pub fn learner_config(&self) -> Result<Config, ProtocolError> {
        let config = self.config_with(LEARNER_BLOCK_BEFORE_CLOSE_MICROS)?;
        if config.get_json("mode").unwrap_or_default() == CLIENT_MODE {
            return self.config_with(BLOCK_BEFORE_CLOSE_MICROS);
        }
        Ok(config)
    }

    /// The session's configuration, in three layers, each over the one before:
    /// 1. this crate's defaults ([`peer_config`]: peer mode, no multicast scouting, patient
    ///    blocked publishers);
    /// 2. every key the `zenoh_config` file sets (Zenoh validates the file and names what is
    ///    wrong in it), e.g. TLS, access control, a router to connect to, `mode: "client"`;
    /// 3. `listen` and `connect`, where not empty (the flags win over the file).
    pub fn session_config(&self) -> Result<Config, ProtocolError> {
        self.config_with(BLOCK_BEFORE_CLOSE_MICROS)
    }

    fn config_with(&self, block_before_close: u64) -> Result<Config, ProtocolError> {
        layered_config(
            &self.listen,
            &self.connect,
            self.zenoh_config.as_deref(),
            Base {
                mode: PEER_MODE,
                block_before_close,
            },
        )
    }
}

/// What differs between the processes' [`defaults`]: the mode (json5) and the blocked-link
/// patience in microseconds.
#[derive(Debug, Clone, Copy)]
struct Base {
    mode: &'static str,
    block_before_close: u64,
}

/// [`RunAddress::session_config`]'s three layers, for any run or none, over `base`.
fn layered_config(
    listen: &[String],
    connect: &[String],
    zenoh_config: Option<&Path>,
    base: Base,
) -> Result<Config, ProtocolError> {
    let Some(path) = zenoh_config else {
        return config_over_defaults(listen, connect, base);
    };
    let mut config = config_file(path, base)?;
    if !listen.is_empty() {
        set(&mut config, "listen/endpoints", json_list(listen))?;
    }
    if !connect.is_empty() {
        set(&mut config, "connect/endpoints", json_list(connect))?;
    }
    Ok(config)
}

/// The configuration of a Zenoh router (`csr router`, between actors on other hosts and the
/// learner): [`RunAddress::session_config`]'s layers in mode `"router"`, with the learner's
/// patience for blocked links ([`LEARNER_BLOCK_BEFORE_CLOSE_MICROS`]), since a router forwards
/// the learner's bundles and credits and a link it blocks on would stall them for everyone.
/// A file that sets another mode is refused: it is a peer's or a client's file.
pub fn router_config(
    listen: &[String],
    connect: &[String],
    zenoh_config: Option<&Path>,
) -> Result<Config, ProtocolError> {
    let config = layered_config(
        listen,
        connect,
        zenoh_config,
        Base {
            mode: ROUTER_MODE,
            block_before_close: LEARNER_BLOCK_BEFORE_CLOSE_MICROS,
        },
    )?;
    let mode = config.get_json("mode").unwrap_or_default();
    if let (Some(path), false) = (zenoh_config, mode == ROUTER_MODE) {
        return Err(ProtocolError::ZenohConfig {
            path: path.to_path_buf(),
            reason: format!("sets mode {mode}; a router's file sets \"router\" or no mode"),
        });
    }
    Ok(config)
}

/// The mode of every csr process but a router (json5).
const PEER_MODE: &str = "\"peer\"";
/// The mode of `csr router` (json5).
const ROUTER_MODE: &str = "\"router\"";
/// The mode of a process whose one link goes to a router (json5).
const CLIENT_MODE: &str = "\"client\"";

/// The keys [`peer_config`] sets, with their values (json5), before any file or flag: `mode`
/// and the blocked-link patience as given. No
/// endpoints: a process listens only where it is told to (Zenoh's own default has every peer
/// listen on a random TCP port of every interface, which gossip then tells other peers about:
/// a direct way to an actor around the learner and its access control).
fn defaults(base: Base) -> [(&'static str, String); 5] {
    [
        ("listen/endpoints", "[]".into()),
        ("connect/endpoints", "[]".into()),
        ("mode", base.mode.into()),
        ("scouting/multicast/enabled", "false".into()),
        (
            "transport/link/tx/queue/congestion_control/block/wait_before_close",
            base.block_before_close.to_string(),
        ),
    ]
}

/// A Zenoh configuration file over [`defaults`]: the file's keys as Zenoh reads them, and
/// each default the file does not set.
fn config_file(path: &Path, base: Base) -> Result<Config, ProtocolError> {
    let bad = |reason: String| ProtocolError::ZenohConfig {
        path: path.to_path_buf(),
        reason,
    };
    let text = std::fs::read_to_string(path).map_err(|e| bad(e.to_string()))?;
    let mut config = Config::from_json5(&text).map_err(|e| bad(e.to_string()))?;
    let tree: serde_json::Value = json5::from_str(&text).map_err(|e| bad(e.to_string()))?;
    for (key, value) in defaults(base) {
        let in_file = key
            .split('/')
            .try_fold(&tree, |node, part| node.get(part))
            .is_some();
        if !in_file {
            set(&mut config, key, value)?;
        }
    }
    Ok(config)
}

fn set(config: &mut Config, key: &str, value: String) -> Result<(), ProtocolError> {
    config
        .insert_json5(key, &value)
        .map_err(ProtocolError::zenoh("configuration"))
}

/// A peer-mode configuration that listens on `listen` and connects to `connect` (endpoints such
/// as `tcp/127.0.0.1:7447`), with multicast scouting off, as containers and loopback tests
/// need, and blocked publishers patient ([`BLOCK_BEFORE_CLOSE_MICROS`]). Either list may be empty: the learner usually listens, actors connect.
pub fn peer_config(listen: &[String], connect: &[String]) -> Result<Config, ProtocolError> {
    let base = Base {
        mode: PEER_MODE,
        block_before_close: BLOCK_BEFORE_CLOSE_MICROS,
    };
    config_over_defaults(listen, connect, base)
}

fn config_over_defaults(
    listen: &[String],
    connect: &[String],
    base: Base,
) -> Result<Config, ProtocolError> {
    let mut config = Config::default();
    for (key, value) in defaults(base) {
        set(&mut config, key, value)?;
    }
    set(&mut config, "listen/endpoints", json_list(listen))?;
    set(&mut config, "connect/endpoints", json_list(connect))?;
    Ok(config)
}

/// How long a blocked publisher waits for room in its link's queue before zenoh closes the
/// link, in microseconds: 60 s instead of zenoh's 5. Under a flood (`csr bench load`: 64
/// actors publishing as fast as they can) a sender's queue stays full for more than 5 s at a
/// time, and closing the link throws away every message queued on it. A peer that is really
/// gone is found by zenoh's lease (10 s) instead.
pub const BLOCK_BEFORE_CLOSE_MICROS: u64 = 60_000_000;

/// The same for the learner's session ([`RunAddress::open_learner`]). What the learner
/// publishes (bundles, credits, evaluation requests, control) goes to actors whose receivers
/// never block (bundles and credits land in keep-the-newest queues), so a full queue towards an
/// actor means its link carries nothing: a network cut. A put blocked on that one link blocks
/// the learner's loop, every other actor's credit and bundles included, until zenoh closes the
/// link: with 60 s, one actor cut off for 20 s stopped the whole run for a minute
/// (`tests/compose.rs`). 5 s bounds that stall and still carries a 1 MB bundle over a link of
/// 1.6 Mbit/s.
pub const LEARNER_BLOCK_BEFORE_CLOSE_MICROS: u64 = 5_000_000;

/// Checks a `--listen` or `--connect` value: a Zenoh endpoint `tcp/<host>:<port>` or
/// `tls/<host>:<port>` (the links this build has; TLS needs its certificates from a
/// `--zenoh-config` file). For `clap`'s `value_parser`, so a bad value is a usage error naming
/// the flag.
pub fn parse_endpoint(text: &str) -> Result<String, String> {
    let endpoint: zenoh::config::EndPoint = text
        .parse()
        .map_err(|e| format!("not a Zenoh endpoint (tcp/<host>:<port>): {e}"))?;
    let protocol = endpoint.protocol();
    if !["tcp", "tls"].contains(&protocol.as_str()) {
        return Err(format!(
            "protocol {:?} is not built in; use tcp/<host>:<port> or tls/<host>:<port>",
            protocol.as_str()
        ));
    }
    let address = endpoint.address();
    match address.as_str().rsplit_once(':') {
        Some((host, port)) if !host.is_empty() && port.parse::<u16>().is_ok() => Ok(text.into()),
        _ => Err(format!(
            "address {:?} is not <host>:<port>",
            address.as_str()
        )),
    }
}

/// Opens a zenoh session with `config`.
pub async fn open(config: Config) -> Result<zenoh::Session, ProtocolError> {
    zenoh::open(config)
        .await
        .map_err(ProtocolError::zenoh("open session"))
}

/// A `tcp/127.0.0.1:<port>` endpoint on a port that was free a moment ago (bound to port 0 and
/// released), for tests and benchmarks that run side by side.
pub fn free_loopback_endpoint() -> std::io::Result<String> {
    let port = TcpListener::bind("127.0.0.1:0")?.local_addr()?.port();
    Ok(format!("tcp/127.0.0.1:{port}"))
}

fn json_list(items: &[String]) -> String {
    let quoted: Vec<String> = items.iter().map(|s| format!("{s:?}")).collect();
    format!("[{}]", quoted.join(","))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sessions_are_peers_without_scouting_and_with_patient_blocked_publishers() {
        let config = peer_config(&["tcp/127.0.0.1:7447".into()], &[]).unwrap();
        let get = |key: &str| config.get_json(key).unwrap();
        assert_eq!(get("mode"), "\"peer\"");
        assert_eq!(get("scouting/multicast/enabled"), "false");
        assert_eq!(
            get("transport/link/tx/queue/congestion_control/block/wait_before_close"),
            BLOCK_BEFORE_CLOSE_MICROS.to_string()
        );
    }

    #[test]
    fn the_learner_gives_up_on_a_blocked_link_sooner_unless_its_file_says_otherwise() {
        const KEY: &str = "transport/link/tx/queue/congestion_control/block/wait_before_close";
        let plain = RunAddress {
            run_id: "r".into(),
            listen: vec!["tcp/127.0.0.1:7447".into()],
            connect: Vec::new(),
            zenoh_config: None,
        };
        let learner = plain
            .config_with(LEARNER_BLOCK_BEFORE_CLOSE_MICROS)
            .unwrap();
        assert_eq!(
            learner.get_json(KEY).unwrap(),
            LEARNER_BLOCK_BEFORE_CLOSE_MICROS.to_string()
        );
        let (quiet, _) = address("{ mode: \"peer\" }");
        let learner = quiet
            .config_with(LEARNER_BLOCK_BEFORE_CLOSE_MICROS)
            .unwrap();
        assert_eq!(
            learner.get_json(KEY).unwrap(),
            LEARNER_BLOCK_BEFORE_CLOSE_MICROS.to_string()
        );
        let (set, _) = address(
            "{ transport: { link: { tx: { queue: { congestion_control: { block: { wait_before_close: 7 } } } } } } }",
        );
        let learner = set.config_with(LEARNER_BLOCK_BEFORE_CLOSE_MICROS).unwrap();
        assert_eq!(learner.get_json(KEY).unwrap(), "7", "the file wins");
        assert_eq!(set.learner_config().unwrap().get_json(KEY).unwrap(), "7");
        assert_eq!(
            plain.learner_config().unwrap().get_json(KEY).unwrap(),
            LEARNER_BLOCK_BEFORE_CLOSE_MICROS.to_string()
        );
        // A client of a router: its one link carries every actor, so it is as patient as
        // other processes, unless its file says otherwise.
        let (client, _) = address("{ mode: \"client\" }");
        assert_eq!(
            client.learner_config().unwrap().get_json(KEY).unwrap(),
            BLOCK_BEFORE_CLOSE_MICROS.to_string()
        );
        let (client_set, _) = address(
            "{ mode: \"client\", transport: { link: { tx: { queue: { congestion_control: { block: { wait_before_close: 9 } } } } } } }",
        );
        assert_eq!(
            client_set.learner_config().unwrap().get_json(KEY).unwrap(),
            "9"
        );
    }

    fn address(file: &str) -> (RunAddress, PathBuf) {
        let dir = std::env::temp_dir().join(format!("csr-zenoh-config-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        static FILES: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
        let n = FILES.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let path = dir.join(format!("{n}.json5"));
        std::fs::write(&path, file).unwrap();
        let address = RunAddress {
            run_id: "r".into(),
            listen: Vec::new(),
            connect: Vec::new(),
            zenoh_config: Some(path.clone()),
        };
        (address, path)
    }

    #[test]
    fn a_zenoh_config_file_sits_over_the_defaults_and_under_the_flags() {
        let (mut address, _) = address(
            r#"{
                // json5: comments and unquoted keys
                mode: "client",
                connect: { endpoints: ["tcp/router:7447"] },
                listen: { endpoints: ["tcp/0.0.0.0:7000"] },
                transport: { link: { tx: { batch_size: 8192 } } },
            }"#,
        );
        let config = address.session_config().unwrap();
        let get = |config: &Config, key: &str| config.get_json(key).unwrap();
        // Nothing said about where to listen: nowhere, not Zenoh's random port.
        let (quiet, _) = self::address("{ mode: \"peer\" }");
        assert_eq!(
            get(&quiet.session_config().unwrap(), "listen/endpoints"),
            "[]"
        );
        // The file's keys.
        assert_eq!(get(&config, "mode"), "\"client\"");
        assert_eq!(get(&config, "transport/link/tx/batch_size"), "8192");
        assert_eq!(get(&config, "connect/endpoints"), r#"["tcp/router:7447"]"#);
        // The defaults the file leaves alone.
        assert_eq!(get(&config, "scouting/multicast/enabled"), "false");
        assert_eq!(
            get(
                &config,
                "transport/link/tx/queue/congestion_control/block/wait_before_close"
            ),
            BLOCK_BEFORE_CLOSE_MICROS.to_string()
        );
        // The flags over the file.
        address.connect = vec!["tcp/other:7447".into()];
        let config = address.session_config().unwrap();
        assert_eq!(get(&config, "connect/endpoints"), r#"["tcp/other:7447"]"#);
        assert_eq!(get(&config, "listen/endpoints"), r#"["tcp/0.0.0.0:7000"]"#);
    }

    #[test]
    fn a_bad_zenoh_config_file_is_refused_naming_the_file() {
        for (file, why) in [
            ("{ mode: ", ""),
            ("{ no_such_key: 1 }", "no_such_key"),
            (r#"{ mode: "nonsense" }"#, ""),
        ] {
            let (address, path) = address(file);
            let err = address.session_config().unwrap_err().to_string();
            assert!(err.contains(&path.display().to_string()), "{file}: {err}");
            assert!(err.contains(why), "{file}: {err}");
        }
        let missing = RunAddress {
            zenoh_config: Some("/no/such/zenoh.json5".into()),
            ..address("{}").0
        };
        let err = missing.session_config().unwrap_err().to_string();
        assert!(err.contains("/no/such/zenoh.json5"), "{err}");
    }

    #[test]
    fn a_router_is_in_router_mode_and_refuses_a_file_of_another_mode() {
        let get = |config: &Config, key: &str| config.get_json(key).unwrap();
        let flags = router_config(&["tcp/0.0.0.0:7447".into()], &[], None).unwrap();
        assert_eq!(get(&flags, "mode"), ROUTER_MODE);
        assert_eq!(get(&flags, "listen/endpoints"), r#"["tcp/0.0.0.0:7447"]"#);
        assert_eq!(
            get(
                &flags,
                "transport/link/tx/queue/congestion_control/block/wait_before_close"
            ),
            LEARNER_BLOCK_BEFORE_CLOSE_MICROS.to_string()
        );
        for file in ["{}", r#"{ mode: "router" }"#] {
            let (_, path) = address(file);
            let config = router_config(&[], &[], Some(&path)).unwrap();
            assert_eq!(get(&config, "mode"), ROUTER_MODE, "{file}");
        }
        for (file, mode) in [
            (r#"{ mode: "peer" }"#, "peer"),
            (r#"{ mode: "client" }"#, "client"),
        ] {
            let (_, path) = address(file);
            let err = router_config(&[], &[], Some(&path))
                .unwrap_err()
                .to_string();
            assert!(err.contains(&path.display().to_string()), "{err}");
            assert!(err.contains(&format!("sets mode \"{mode}\"")), "{err}");
        }
    }

    #[test]
    fn the_example_files_in_deploy_zenoh_are_valid_and_set_what_they_say() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy/zenoh");
        let file = |name: &str| dir.join(name);
        let get = |config: &Config, key: &str| config.get_json(key).unwrap();
        let router = router_config(&[], &[], Some(&file("router.json5"))).unwrap();
        assert_eq!(get(&router, "listen/endpoints"), r#"["tcp/0.0.0.0:7447"]"#);
        for name in ["learner-via-router.json5", "actor-via-router.json5"] {
            let config = RunAddress {
                run_id: "r".into(),
                listen: Vec::new(),
                connect: Vec::new(),
                zenoh_config: Some(file(name)),
            }
            .session_config()
            .unwrap();
            assert_eq!(get(&config, "mode"), "\"client\"", "{name}");
            assert_eq!(
                get(&config, "connect/endpoints"),
                r#"["tcp/router-host:7447"]"#
            );
            assert_eq!(get(&config, "listen/endpoints"), "[]", "{name}");
        }
        let slow = RunAddress {
            run_id: "r".into(),
            listen: Vec::new(),
            connect: vec!["tcp/learner:7447".into()],
            zenoh_config: Some(file("slow-link.json5")),
        }
        .session_config()
        .unwrap();
        assert_eq!(get(&slow, "transport/link/tx/lease"), "30000");
        assert_eq!(
            get(
                &slow,
                "transport/link/tx/queue/congestion_control/block/wait_before_close"
            ),
            "120000000"
        );
        assert_eq!(get(&slow, "mode"), PEER_MODE);
        let names: Vec<_> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .collect();
        assert_eq!(
            names.len(),
            4,
            "a new example needs a check here: {names:?}"
        );
    }

    #[test]
    fn endpoints_are_tcp_host_and_port() {
        for good in [
            "tcp/0.0.0.0:7447",
            "tcp/learner:7447",
            "tcp/[::1]:7447",
            "tls/learner:7447",
        ] {
            assert_eq!(parse_endpoint(good).as_deref(), Ok(good));
        }
        for (bad, why) in [
            ("7447", "not a Zenoh endpoint"),
            ("udp/1.2.3.4:7447", "protocol \"udp\""),
            ("tcp/1.2.3.4", "is not <host>:<port>"),
            ("quic/1.2.3.4:7447", "protocol \"quic\""),
            ("tcp/host:99999", "is not <host>:<port>"),
        ] {
            let err = parse_endpoint(bad).unwrap_err();
            assert!(err.contains(why), "{bad}: {err}");
        }
    }
}
