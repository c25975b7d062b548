//! The `--config` flag shared by the subcommands that read a run configuration.

use std::path::PathBuf;

use clap::Args;
use csr_config::Config;

use crate::CliError;

/// `--config FILE`, defaulting to the default task's file.
#[derive(Debug, Args)]
pub struct ConfigArg {
    /// Run configuration (a file of `configs/`).
    #[arg(long, default_value = "configs/antmaze-u.toml")]
    pub config: PathBuf,
}

/// Loads and validates the config; a bad file is a usage error (exit code 2).
pub fn load_config(arg: &ConfigArg) -> Result<Config, CliError> {
    let config = Config::load(&arg.config).map_err(|e| CliError::Usage(e.into()))?;
    if let Err(err) = config.task.name.parse::<csr_tasks::TaskName>() {
        return Err(CliError::Usage(anyhow::anyhow!(
            "invalid config file {}: key `task.name`: {err}",
            arg.config.display()
        )));
    }
    Ok(config)
}
