//! `csr probe`: asks a run's learner for its run info over Zenoh and says whether it answered.
//! For health checks (compose) and for checking an endpoint, a certificate or a router before
//! starting actors.

use std::time::Duration;

use anyhow::anyhow;
use clap::Args;
use csr_protocol::Codec;

use crate::CliError;
use crate::zenoh_arg::JoinArgs;

/// Flags of `csr probe`.
#[derive(Debug, Args)]
pub struct ProbeArgs {
    #[command(flatten)]
    join: JoinArgs,
    /// Seconds to wait for the answer.
    #[arg(long, default_value_t = 10)]
    timeout: u64,
}

/// Runs `csr probe`: exit 0 and one line naming the run's task when its learner answers, 1
/// when it does not within the timeout.
pub fn run(args: ProbeArgs) -> Result<(), CliError> {
    let address = args.join.address()?;
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .map_err(|e| CliError::Runtime(e.into()))?;
    let timeout = Duration::from_secs(args.timeout);
    let info = runtime.block_on(async {
        let (session, keys) = address.open().await?;
        csr_protocol::fetch_run_info(&session, &keys, Codec::default(), timeout).await
    });
    match info {
        Ok(info) => {
            println!(
                "run {} answers: task {}, protocol version {}",
                address.run_id, info.shapes.task, info.protocol_version
            );
            Ok(())
        }
        Err(err) => Err(CliError::Runtime(anyhow!(
            "run {} did not answer: {err}",
            address.run_id
        ))),
    }
}
