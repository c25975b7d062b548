//! The `--config` flag shared by the subcommands that read a run configuration.

use std::path::PathBuf;

use clap::Args;
use csr_config::{Config, SubgoalSpace};

use crate::CliError;

/// `--config FILE`, defaulting to the default task's file, and `--set section.key=value`
/// overrides.
#[derive(Debug, Args)]
pub struct ConfigArg {
    /// Run configuration (a file of `configs/`).
    #[arg(long, default_value = "configs/antmaze-u.toml")]
    pub config: PathBuf,
    /// Override one key of the config file, e.g. `--set td3.actor_lr=3e-4`; repeatable, later
    /// ones win. Validated like the file.
    #[arg(long = "set", value_name = "SECTION.KEY=VALUE")]
    pub overrides: Vec<String>,
}

impl ConfigArg {
    /// The flags again, for a child process (`csr train` starting its learner).
    pub fn to_args(&self) -> Vec<String> {
        let mut args = vec!["--config".to_string(), self.config.display().to_string()];
        for assignment in &self.overrides {
            args.extend(["--set".to_string(), assignment.clone()]);
        }
        args
    }
}

/// Loads and validates the config with its overrides; a bad file or override is a usage error
/// (exit code 2).
pub fn load_config(arg: &ConfigArg) -> Result<Config, CliError> {
    let config = Config::load_with_overrides(&arg.config, &arg.overrides)
        .map_err(|e| CliError::Usage(e.into()))?;
    let task = match config.task.name.parse::<csr_tasks::TaskName>() {
        Ok(task) => task,
        Err(err) => {
            return Err(CliError::Usage(anyhow::anyhow!(
                "invalid config file {}: key `task.name`: {err}",
                arg.config.display()
            )));
        }
    };
    if config.representation.subgoal_space == SubgoalSpace::Xy && task.maze().is_none() {
        return Err(CliError::Usage(anyhow::anyhow!(
            "invalid config file {}: key `representation.subgoal_space`: \"xy\" needs a maze \
             task (the robot's xy first in the observation), {task} has none",
            arg.config.display()
        )));
    }
    if config.hierarchy.hindsight_goals > 0 && task.maze().is_none() {
        return Err(CliError::Usage(anyhow::anyhow!(
            "invalid config file {}: key `hierarchy.hindsight_goals`: hindsight goals need a \
             maze task (the robot's xy first in the observation), {task} has none",
            arg.config.display()
        )));
    }
    Ok(config)
}
