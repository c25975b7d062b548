//! `--device`: where the learner's networks train (`csr learner`, `csr train`).

use clap::Args;
use csr_agent::device::Backend;

/// The learner's compute device. Actors always run their networks on the CPU and receive
/// weights as bytes, whatever the learner trains on.
#[derive(Debug, Clone, Args)]
pub struct DeviceArg {
    /// Where the learner's networks train: `flex` (burn's CPU backend, the default) or `cuda`
    /// (the first GPU; only in a build with `--features cuda`). A backend this build lacks is a
    /// usage error naming the ones it has.
    #[arg(long, default_value = "flex")]
    pub device: Backend,
}

impl DeviceArg {
    /// The flag as `csr train` hands it to its learner process.
    pub fn to_args(&self) -> [String; 2] {
        ["--device".to_string(), self.device.name().to_string()]
    }
}
