//! `--zenoh-config FILE` and `--connect`, shared by the commands that open a Zenoh session.

use std::path::PathBuf;

use anyhow::anyhow;
use clap::Args;
use csr_protocol::RunAddress;

use crate::CliError;

/// The `--zenoh-config` flag.
#[derive(Debug, Clone, Args)]
pub struct ZenohConfigArg {
    /// A Zenoh configuration file (json5, Zenoh's own format): TLS and its certificates,
    /// access control, a router, timeouts, buffer sizes. Its keys sit over csr's defaults
    /// (peer mode, no multicast scouting); `--listen` and `--connect`, where given, win over
    /// its endpoints. Examples in `deploy/zenoh/`.
    #[arg(long, value_name = "FILE")]
    pub zenoh_config: Option<PathBuf>,
}

impl ZenohConfigArg {
    /// The flag as arguments for a child process (`csr train` passes it on).
    pub fn to_args(&self) -> Vec<std::ffi::OsString> {
        match &self.zenoh_config {
            Some(path) => vec!["--zenoh-config".into(), path.into()],
            None => Vec::new(),
        }
    }
}

/// Where a learner or a router listens when neither `--listen` nor a `--zenoh-config` file
/// says: this machine only, since plain mode trusts every peer that reaches it.
const DEFAULT_LISTEN: &str = "tcp/127.0.0.1:7447";

/// Where a process that others connect to (the learner, a router) listens and connects.
#[derive(Debug, Clone, Args)]
pub struct ServeArgs {
    /// Zenoh endpoint to listen on; default `tcp/127.0.0.1:7447` (this machine only), or the
    /// `--zenoh-config` file's endpoints when one is given. Plain `tcp/` or `udp/` on another
    /// address takes anyone who reaches it, and is logged as such: `deploy/make-certs.sh`
    /// makes the TLS and access-control files for other hosts.
    #[arg(long, value_parser = csr_protocol::parse_endpoint)]
    listen: Vec<String>,
    /// Zenoh endpoints to connect to (e.g. a router), in addition to listening.
    #[arg(long, value_parser = csr_protocol::parse_endpoint)]
    pub connect: Vec<String>,
    #[command(flatten)]
    pub zenoh: ZenohConfigArg,
}

impl ServeArgs {
    /// `--listen`, or `tcp/127.0.0.1:7447` where neither it nor a file says where; warns of
    /// each plain endpoint that other hosts can reach ([`is_open_plain_endpoint`]).
    pub fn listen(&self) -> Vec<String> {
        let listen = match (self.listen.is_empty(), &self.zenoh.zenoh_config) {
            (true, None) => vec![DEFAULT_LISTEN.to_string()],
            _ => self.listen.clone(),
        };
        for endpoint in listen.iter().filter(|e| is_open_plain_endpoint(e)) {
            tracing::warn!(
                endpoint = %endpoint,
                "listening in plain mode beyond this machine: every peer that reaches it is \
                 trusted (its episodes train the run, its stats go into the metrics); use TLS \
                 with access control (deploy/make-certs.sh, --zenoh-config) between hosts"
            );
        }
        listen
    }
}

/// Whether `endpoint` is plain (`tcp/` or `udp/`, no TLS) on an address other than loopback.
pub fn is_open_plain_endpoint(endpoint: &str) -> bool {
    let Some((_, address)) = ["tcp/", "udp/"]
        .iter()
        .find_map(|scheme| endpoint.split_once(scheme))
    else {
        return false;
    };
    let host = address
        .rsplit_once(':')
        .map_or(address, |(host, _)| host)
        .trim_matches(['[', ']']);
    let loopback = host == "localhost"
        || host
            .parse::<std::net::IpAddr>()
            .is_ok_and(|ip| ip.is_loopback());
    !loopback
}

/// Where a process that joins a run (an actor, a probe) finds it.
#[derive(Debug, Clone, Args)]
pub struct JoinArgs {
    /// Zenoh endpoint of the learner (or of a router), e.g. `tcp/127.0.0.1:7447`; may come
    /// from the `--zenoh-config` file instead.
    #[arg(long, required_unless_present = "zenoh_config", value_parser = csr_protocol::parse_endpoint)]
    connect: Vec<String>,
    #[command(flatten)]
    zenoh: ZenohConfigArg,
    /// Run id to join.
    #[arg(long, default_value = "main")]
    run_id: String,
}

impl JoinArgs {
    /// The run's address (listening nowhere), [`checked`].
    pub fn address(self) -> Result<RunAddress, CliError> {
        checked(RunAddress {
            run_id: self.run_id,
            listen: Vec::new(),
            connect: self.connect,
            zenoh_config: self.zenoh.zenoh_config,
        })
    }
}

/// `address` once its session configuration has been built: a file that cannot be read, is
/// not valid, or does not fit the endpoint flags is a usage error naming the flag, before
/// anything starts.
pub fn checked(address: RunAddress) -> Result<RunAddress, CliError> {
    match address.session_config() {
        Ok(_) => Ok(address),
        Err(err) => Err(CliError::Usage(anyhow!("--zenoh-config: {err}"))),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_plain_endpoints_beyond_loopback_are_open() {
        for open in ["tcp/0.0.0.0:7447", "tcp/192.168.1.4:7447", "udp/[::]:7447"] {
            assert!(is_open_plain_endpoint(open), "{open}");
        }
        for closed in [
            "tcp/127.0.0.1:7447",
            "tcp/localhost:7447",
            "tcp/[::1]:7447",
            "tls/0.0.0.0:7447",
            "quic/0.0.0.0:7447",
        ] {
            assert!(!is_open_plain_endpoint(closed), "{closed}");
        }
    }
}
