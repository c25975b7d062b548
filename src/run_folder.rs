//! Run folders: one run per folder, and a record of what produced it before the first step.
//!
//! A run folder holds, from the start of the run on: `config.toml` (the resolved config),
//! `run.toml` ([`RunRecord`]: command lines, csr version and git commit, seed, host, start
//! time, `--set` overrides) and `learner.log` (the learner's log, plain text); then
//! `metrics.csv`, the TensorBoard event file and `checkpoint/`. A folder that already holds
//! any of these is refused unless `--overwrite` is given, which removes exactly those entries
//! and nothing else in the folder.

use std::path::{Path, PathBuf};
use std::time::SystemTime;

use anyhow::{Context, anyhow};
use clap::Args;
use csr_config::Config;
use serde::Serialize;

use crate::CliError;

/// The record of a run's origin, `run.toml`.
pub const RUN_FILE: &str = "run.toml";
/// The run's resolved config.
pub const CONFIG_FILE: &str = "config.toml";
/// The learner's log, plain text.
pub const LOG_FILE: &str = "learner.log";
/// The environment variable through which `csr train` hands its own command line to the
/// learner it starts (a JSON array of strings), so that `run.toml` names what the user typed.
pub const LAUNCHER_ENV: &str = "CSR_LAUNCHER_COMMAND";

/// Names in a run folder that belong to a run (besides `events.out.tfevents.*`).
const RUN_ENTRIES: [&str; 7] = [
    RUN_FILE,
    CONFIG_FILE,
    LOG_FILE,
    "metrics.csv",
    "checkpoint",
    "checkpoint.partial",
    "checkpoint.previous",
];
/// Prefix of the TensorBoard event files.
const EVENTS_PREFIX: &str = "events.out.tfevents.";

/// `--run-dir` and `--overwrite`, shared by `csr train` and `csr learner`.
#[derive(Debug, Args)]
pub struct RunDirArg {
    /// Run folder (config, run record, log, metrics, checkpoint); default
    /// `runs/<task>__s<seed>__<UTC time>`. One run per folder.
    #[arg(long)]
    pub run_dir: Option<PathBuf>,
    /// Delete the run that `--run-dir` already holds and start a new one there.
    #[arg(long)]
    pub overwrite: bool,
    /// Go on with the run in this folder from its checkpoint: its config and seed, every
    /// counter, buffer and optimiser as saved, its metrics continued (`--steps` may set a new
    /// total).
    #[arg(
        long,
        value_name = "RUN_DIR",
        conflicts_with_all = ["run_dir", "overwrite", "config", "overrides", "seed"]
    )]
    pub resume: Option<PathBuf>,
    /// With `--run-dir`: when that folder holds a run with a checkpoint, go on with it as
    /// `--resume` would (the checkpoint's config and seed, not `--config`, `--set` or
    /// `--seed`); when it holds no run, start one there. For a learner that a supervisor
    /// (compose, systemd) restarts with the same command line.
    #[arg(long, requires = "run_dir", conflicts_with_all = ["overwrite", "resume"])]
    pub resume_existing: bool,
}

impl RunDirArg {
    /// The folder to go on from: `--resume`'s, or with `--resume-existing` `--run-dir`'s when
    /// it holds a checkpoint. `None`: a new run.
    pub fn resume_from(&self) -> Option<PathBuf> {
        self.resume.clone().or_else(|| {
            let dir = self.run_dir.as_ref().filter(|_| self.resume_existing)?;
            let state = csr_learner::checkpoint::checkpoint_dir(dir)
                .join(csr_learner::checkpoint::STATE_FILE);
            state.exists().then(|| dir.clone())
        })
    }

    /// The run folder of a run of `config` (`--resume`, `--run-dir`, or [`default_path`] now).
    pub fn path(&self, config: &Config) -> PathBuf {
        self.resume
            .clone()
            .or_else(|| self.run_dir.clone())
            .unwrap_or_else(|| default_path(config, SystemTime::now()))
    }
}

/// The config of the run that `--resume` names (its checkpoint's), with `steps` as the new
/// total if given, and the step the checkpoint was taken at. A folder without a checkpoint
/// this build can resume (missing, of another format, a damaged file) is a usage error
/// naming the flag and the file.
pub fn resumed_config(dir: &Path, steps: Option<u64>) -> Result<(Config, u64), CliError> {
    let refused = |e: csr_learner::checkpoint::CheckpointError| {
        CliError::Usage(anyhow!("--resume {}: cannot resume: {e}", dir.display()))
    };
    let state = csr_learner::checkpoint::verify(dir).map_err(refused)?;
    let mut config = csr_learner::checkpoint::load_config(dir).map_err(refused)?;
    if let Some(steps) = steps {
        config.learner.total_env_steps = steps;
    }
    Ok((config, state.env_steps))
}

/// Appends a `[[resumed]]` record to the run's `run.toml`: who resumed it, when, from which
/// step.
pub fn record_resume(dir: &Path, env_steps: u64) -> anyhow::Result<()> {
    #[derive(Serialize)]
    struct Resumed {
        resumed: [ResumeRecord; 1],
    }
    #[derive(Serialize)]
    struct ResumeRecord {
        command: Vec<String>,
        csr_version: String,
        git_commit: Option<String>,
        hostname: String,
        time: String,
        from_env_steps: u64,
    }
    let record = Resumed {
        resumed: [ResumeRecord {
            command: launcher_command(),
            csr_version: env!("CARGO_PKG_VERSION").to_owned(),
            git_commit: option_env!("CSR_GIT_COMMIT").map(str::to_owned),
            hostname: hostname(),
            time: humantime::format_rfc3339_seconds(SystemTime::now()).to_string(),
            from_env_steps: env_steps,
        }],
    };
    let path = dir.join(RUN_FILE);
    let text = toml::to_string(&record).context("serialising the resume record")?;
    let mut file = std::fs::OpenOptions::new()
        .append(true)
        .create(true)
        .open(&path)
        .with_context(|| format!("opening {}", path.display()))?;
    std::io::Write::write_all(&mut file, format!("\n{text}").as_bytes())
        .with_context(|| format!("writing {}", path.display()))
}

/// The command the user ran: `csr train ...` when it started this learner, else this
/// process's own command line.
fn launcher_command() -> Vec<String> {
    std::env::var(LAUNCHER_ENV)
        .ok()
        .and_then(|json| serde_json::from_str(&json).ok())
        .unwrap_or_else(|| std::env::args().collect())
}

/// The default run folder of a run: `runs/<task>__s<seed>__<UTC yyyymmdd-hhmmss>`.
pub fn default_path(config: &Config, now: SystemTime) -> PathBuf {
    PathBuf::from(format!(
        "runs/{}__s{}__{}",
        config.task.name,
        config.learner.seed,
        utc_stamp(now)
    ))
}

/// `now` as `yyyymmdd-hhmmss`, UTC: the time part of default run and sweep folder names.
pub fn utc_stamp(now: SystemTime) -> String {
    let digits: String = humantime::format_rfc3339_seconds(now)
        .to_string()
        .chars()
        .filter(char::is_ascii_digit)
        .collect();
    format!("{}-{}", &digits[..8], &digits[8..14])
}

/// The entries of `dir` that belong to a run, sorted; empty if `dir` does not exist.
fn run_entries(dir: &Path) -> Vec<String> {
    let Ok(read) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    let mut found: Vec<String> = read
        .filter_map(|e| e.ok()?.file_name().into_string().ok())
        .filter(|name| RUN_ENTRIES.contains(&name.as_str()) || name.starts_with(EVENTS_PREFIX))
        .collect();
    found.sort();
    found
}

/// Makes `dir` ready for a new run: refuses a folder that holds a run (a usage error naming
/// what it holds) unless `overwrite`, which removes those entries.
pub fn claim(dir: &Path, overwrite: bool) -> Result<(), CliError> {
    let found = run_entries(dir);
    if !found.is_empty() {
        if !overwrite {
            return Err(CliError::Usage(anyhow!(
                "--run-dir {} already holds a run ({}); choose another folder, or pass \
                 --overwrite to delete that run",
                dir.display(),
                found.join(", ")
            )));
        }
        for name in &found {
            let path = dir.join(name);
            let removed = if path.is_dir() {
                std::fs::remove_dir_all(&path)
            } else {
                std::fs::remove_file(&path)
            };
            removed.with_context(|| format!("removing {} (--overwrite)", path.display()))?;
        }
    }
    std::fs::create_dir_all(dir).map_err(|e| {
        CliError::Usage(anyhow!(
            "--run-dir {}: cannot create it: {e}",
            dir.display()
        ))
    })
}

/// What produced a run: `run.toml`.
#[derive(Debug, Serialize)]
pub struct RunRecord {
    /// The command the user ran (`csr train ...` when the learner was started by it).
    pub command: Vec<String>,
    /// The learner's own command line.
    pub learner_command: Vec<String>,
    /// The `--set` overrides, as given.
    pub overrides: Vec<String>,
    /// `csr --version`.
    pub csr_version: String,
    /// The git commit the binary was built from, when the build could tell.
    pub git_commit: Option<String>,
    /// `learner.seed` as resolved.
    pub seed: u64,
    /// This machine's host name.
    pub hostname: String,
    /// When the learner started, UTC, RFC 3339.
    pub start_time: String,
}

impl RunRecord {
    /// The record of the learner this process is, with `config` resolved.
    pub fn of_this_process(config: &Config, overrides: &[String]) -> Self {
        Self {
            command: launcher_command(),
            learner_command: std::env::args().collect(),
            overrides: overrides.to_vec(),
            csr_version: env!("CARGO_PKG_VERSION").to_owned(),
            git_commit: option_env!("CSR_GIT_COMMIT").map(str::to_owned),
            seed: config.learner.seed,
            hostname: hostname(),
            start_time: humantime::format_rfc3339_seconds(SystemTime::now()).to_string(),
        }
    }
}

/// Writes `config.toml` and `run.toml` into a claimed run folder.
pub fn write_start(dir: &Path, config: &Config, record: &RunRecord) -> anyhow::Result<()> {
    let write = |name: &str, text: String| {
        let path = dir.join(name);
        std::fs::write(&path, text).with_context(|| format!("writing {}", path.display()))
    };
    write(CONFIG_FILE, config.to_toml_string())?;
    write(
        RUN_FILE,
        toml::to_string(record).context("serialising run.toml")?,
    )
}

/// The host name, or `"unknown"`.
pub fn hostname() -> String {
    let mut buf = [0u8; 256];
    // SAFETY: gethostname(2) writes at most `buf.len()` bytes into `buf`.
    let rc = unsafe { libc::gethostname(buf.as_mut_ptr().cast(), buf.len()) };
    if rc != 0 {
        return "unknown".into();
    }
    let end = buf.iter().position(|&b| b == 0).unwrap_or(buf.len());
    String::from_utf8_lossy(&buf[..end]).into_owned()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_paths_carry_task_seed_and_time() {
        let mut config = Config::from_toml_str("version = 1", "t.toml").unwrap();
        config.learner.seed = 3;
        // 2026-12-14 22:30:05 UTC.
        let at = SystemTime::UNIX_EPOCH + std::time::Duration::from_secs(1_797_287_405);
        assert_eq!(
            default_path(&config, at),
            PathBuf::from(format!("runs/{}__s3__20261214-223005", config.task.name))
        );
    }

    #[test]
    fn a_folder_with_a_run_is_refused_and_overwrite_removes_only_the_run() {
        let dir = tempfile::tempdir().unwrap();
        let run = dir.path().join("run");
        claim(&run, false).unwrap();
        assert!(run.is_dir());
        claim(&run, false).unwrap();
        std::fs::write(run.join("metrics.csv"), "x").unwrap();
        std::fs::write(run.join("events.out.tfevents.1.host"), "x").unwrap();
        std::fs::create_dir(run.join("checkpoint")).unwrap();
        std::fs::write(run.join("notes.txt"), "mine").unwrap();
        let Err(CliError::Usage(err)) = claim(&run, false) else {
            panic!("a folder with a run must be refused");
        };
        let message = err.to_string();
        assert!(
            message.contains("checkpoint, events.out.tfevents.1.host, metrics.csv"),
            "{message}"
        );
        claim(&run, true).unwrap();
        let left: Vec<String> = std::fs::read_dir(&run)
            .unwrap()
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .collect();
        assert_eq!(left, ["notes.txt"]);
    }
}
