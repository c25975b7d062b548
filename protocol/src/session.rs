//! Zenoh session configuration: peers with explicit endpoints and no multicast scouting.

use std::net::TcpListener;

use zenoh::Config;

use crate::error::ProtocolError;

/// A peer-mode configuration that listens on `listen` and connects to `connect` (endpoints such
/// as `tcp/127.0.0.1:7447`), with multicast scouting off, as containers and loopback tests
/// need. Either list may be empty: the learner usually listens, actors connect.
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
    Ok(config)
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
