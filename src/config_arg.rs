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
    let needs_maze = [
        (
            config.representation.subgoal_space == SubgoalSpace::Xy,
            "representation.subgoal_space",
            "\"xy\" needs",
        ),
        (
            config.hierarchy.hindsight_goals > 0,
            "hierarchy.hindsight_goals",
            "hindsight goals need",
        ),
        (
            !config.hierarchy.low_level_sees_xy,
            "hierarchy.low_level_sees_xy",
            "hiding xy from the low level needs",
        ),
    ];
    if let Some((_, key, what)) = needs_maze.iter().find(|(on, ..)| *on)
        && task.maze().is_none()
    {
        return Err(CliError::Usage(anyhow::anyhow!(
            "invalid config file {}: key `{key}`: {what} a maze task (the robot's xy first in \
             the observation), {task} has none",
            arg.config.display()
        )));
    }
    check_replay_memory(&config, arg)?;
    Ok(config)
}

/// Refuses replay buffers larger than this machine's memory, naming the key that sizes the
/// largest and the bytes: they are allocated whole when the learner starts, and an allocation
/// that fails aborts the process.
fn check_replay_memory(config: &Config, arg: &ConfigArg) -> Result<(), CliError> {
    let Some(memory) = machine_memory() else {
        return Ok(());
    };
    let shapes = csr_learner::run_shapes(config).map_err(|e| CliError::Usage(e.into()))?;
    let replays = csr_agent::trainer::Trainer::replay_bytes(config, &shapes);
    let total: u128 = replays.iter().map(|(_, bytes)| bytes).sum();
    match replays.iter().max_by_key(|(_, bytes)| *bytes) {
        Some((key, bytes)) if total > memory => Err(CliError::Usage(anyhow::anyhow!(
            "invalid config file {}: key `{key}`: its replay takes {bytes} bytes ({total} for \
             every replay together), more than this machine's memory of {memory} bytes",
            arg.config.display()
        ))),
        _ => Ok(()),
    }
}

/// This machine's memory in bytes (`MemTotal` of `/proc/meminfo`), where it can be read.
fn machine_memory() -> Option<u128> {
    let meminfo = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = meminfo.lines().find(|l| l.starts_with("MemTotal:"))?;
    let kib: u128 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024)
}
