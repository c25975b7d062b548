//! `csr router`: a Zenoh router for runs whose actors are on other hosts or networks. The
//! learner and the actors connect to it (the learner needs no open port of its own), and with
//! the `router.json5` that `deploy/make-certs.sh` writes when `CSR_ROUTER_HOSTS` is set it
//! holds the TLS and the access control that a learner holds when actors connect to it
//! directly. It carries any run: it knows no run id.

use std::sync::atomic::Ordering;
use std::time::Duration;

use anyhow::{Context, anyhow};
use clap::Args;

use crate::CliError;
use crate::zenoh_arg::ServeArgs;

/// Flags of `csr router`.
#[derive(Debug, Args)]
pub struct RouterArgs {
    /// Where the learner and the actors reach the router.
    #[command(flatten)]
    endpoints: ServeArgs,
}

/// Runs `csr router` until SIGINT or SIGTERM.
pub fn run(args: RouterArgs) -> Result<(), CliError> {
    let endpoints = &args.endpoints;
    let config = csr_protocol::router_config(
        &endpoints.listen(),
        &endpoints.connect,
        endpoints.zenoh.zenoh_config.as_deref(),
    )
    .map_err(|e| CliError::Usage(anyhow!("--zenoh-config: {e}")))?;
    let listening = config.get_json("listen/endpoints").unwrap_or_default();
    let stop = crate::shutdown::stop_flag()?;
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .context("starting the router's runtime")?;
    runtime
        .block_on(async {
            let session = csr_protocol::open(config).await?;
            tracing::info!(zid = %session.zid(), listen = %listening, "router up");
            while !stop.load(Ordering::Relaxed) {
                tokio::time::sleep(Duration::from_millis(200)).await;
            }
            session
                .close()
                .await
                .map_err(|e| anyhow!("closing the router's session: {e}"))?;
            tracing::info!("router stopped");
            Ok::<_, anyhow::Error>(())
        })
        .map_err(CliError::Runtime)
}
