//! Zenoh session configuration: peers with explicit endpoints and no multicast scouting.

use std::net::TcpListener;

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
}

impl RunAddress {
    /// The run's keys and a peer session on these endpoints (see [`peer_config`]).
    pub async fn open(&self) -> Result<(zenoh::Session, Keys), ProtocolError> {
        let keys = Keys::new(&self.run_id)?;
        let session = open(peer_config(&self.listen, &self.connect)?).await?;
        Ok((session, keys))
    }
}

/// A peer-mode configuration that listens on `listen` and connects to `connect` (endpoints such
/// as `tcp/127.0.0.1:7447`), with multicast scouting off, as containers and loopback tests
/// need, and blocked publishers patient ([`BLOCK_BEFORE_CLOSE_MICROS`]). Either list may be empty: the learner usually listens, actors connect.
pub fn peer_config(listen: &[String], connect: &[String]) -> Result<Config, ProtocolError> {
    let mut config = Config::default();
    let set = |config: &mut Config, key: &str, value: String| {
        config
            .insert_json5(key, &value)
            .map_err(ProtocolError::zenoh("configuration"))
    };
    set(&mut config, "mode", "\"peer\"".into())?;
    set(&mut config, "scouting/multicast/enabled", "false".into())?;
    set(&mut config, "listen/endpoints", json_list(listen))?;
    set(&mut config, "connect/endpoints", json_list(connect))?;
    set(
        &mut config,
        "transport/link/tx/queue/congestion_control/block/wait_before_close",
        BLOCK_BEFORE_CLOSE_MICROS.to_string(),
    )?;
    Ok(config)
}

/// How long a blocked publisher waits for room in its link's queue before zenoh closes the
/// link, in microseconds: 60 s instead of zenoh's 5. Under a flood (`csr bench load`: 64
/// actors publishing as fast as they can) a sender's queue stays full for more than 5 s at a
/// time, and closing the link throws away every message queued on it. A peer that is really
/// gone is found by zenoh's lease (10 s) instead.
pub const BLOCK_BEFORE_CLOSE_MICROS: u64 = 60_000_000;

/// Checks a `--listen` or `--connect` value: a Zenoh endpoint `tcp/<host>:<port>` (TCP is the
/// only link this build has). For `clap`'s `value_parser`, so a bad value is a usage error
/// naming the flag.
pub fn parse_endpoint(text: &str) -> Result<String, String> {
    let endpoint: zenoh::config::EndPoint = text
        .parse()
        .map_err(|e| format!("not a Zenoh endpoint (tcp/<host>:<port>): {e}"))?;
    let protocol = endpoint.protocol();
    if protocol.as_str() != "tcp" {
        return Err(format!(
            "protocol {:?} is not built in; use tcp/<host>:<port>",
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
    fn endpoints_are_tcp_host_and_port() {
        for good in ["tcp/0.0.0.0:7447", "tcp/learner:7447", "tcp/[::1]:7447"] {
            assert_eq!(parse_endpoint(good).as_deref(), Ok(good));
        }
        for (bad, why) in [
            ("7447", "not a Zenoh endpoint"),
            ("udp/1.2.3.4:7447", "protocol \"udp\""),
            ("tcp/1.2.3.4", "is not <host>:<port>"),
            ("tcp/host:99999", "is not <host>:<port>"),
        ] {
            let err = parse_endpoint(bad).unwrap_err();
            assert!(err.contains(why), "{bad}: {err}");
        }
    }
}
