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
