//! How an actor learns which run it joined: the learner serves a [`RunInfo`] (its resolved
//! config and the shapes) on `csr/<run>/run`, and an actor asks for it before anything else,
//! since its task and networks depend on it. `csr actor --connect` thus needs no config file.

use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};
use zenoh::Session;
use zenoh::Wait;
use zenoh::bytes::ZBytes;
use zenoh::query::Queryable;

use crate::codec::Codec;
use crate::error::ProtocolError;
use crate::keys::Keys;
use crate::message::{MessageKind, Shapes, WireMessage};
use crate::transport::Node;

/// The run as the learner sees it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunInfo {
    /// [`crate::PROTOCOL_VERSION`] of the learner.
    pub protocol_version: u16,
    /// The learner's resolved run configuration, as TOML (`csr_config::Config`).
    pub config_toml: String,
    /// The task and model shapes of the run.
    pub shapes: Shapes,
}

impl WireMessage for RunInfo {
    const KIND: MessageKind = MessageKind::RunInfo;

    fn validate(&self, shapes: &Shapes) -> Result<(), ProtocolError> {
        if self.protocol_version != crate::PROTOCOL_VERSION {
            return Err(ProtocolError::WrongVersion {
                found: self.protocol_version,
                expected: crate::PROTOCOL_VERSION,
            });
        }
        shapes.check(&self.shapes)
    }
}

impl Node {
    /// Learner side: answers every query on `csr/<run>/run` with `info`, for as long as the
    /// returned queryable lives.
    pub async fn serve_run_info(&self, info: &RunInfo) -> Result<Queryable<()>, ProtocolError> {
        let bytes = ZBytes::from(self.codec().encode(info)?);
        let key = self.keys().run();
        self.session()
            .declare_queryable(key)
            .callback(move |query| {
                if let Err(err) = query.reply(query.key_expr().clone(), bytes.clone()).wait() {
                    tracing::warn!(%err, "cannot answer a run-info query");
                }
            })
            .await
            .map_err(ProtocolError::zenoh("declare run-info queryable"))
    }
}

/// Actor side: asks the run's learner for its [`RunInfo`], again and again until one answers
/// or `timeout` passes. The shapes are the learner's; the caller checks them against the task
/// it builds from the config.
pub async fn fetch_run_info(
    session: &Session,
    keys: &Keys,
    codec: Codec,
    timeout: Duration,
) -> Result<RunInfo, ProtocolError> {
    let deadline = Instant::now() + timeout;
    loop {
        let left = deadline.saturating_duration_since(Instant::now());
        if left.is_zero() {
            return Err(ProtocolError::Timeout {
                what: "the learner's run info (is a learner of this run id reachable?)",
                after: timeout,
            });
        }
        let replies = session
            .get(keys.run())
            .timeout(left.min(Duration::from_secs(1)))
            .await
            .map_err(ProtocolError::zenoh("query the run info"))?;
        if let Ok(reply) = replies.recv_async().await
            && let Ok(sample) = reply.into_result()
        {
            let info: RunInfo = codec.decode(&sample.payload().to_bytes())?;
            info.validate(&info.shapes)?;
            return Ok(info);
        }
        tokio::time::sleep(Duration::from_millis(50).min(left)).await;
    }
}
