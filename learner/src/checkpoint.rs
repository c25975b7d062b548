//! Checkpoints: `<run_dir>/checkpoint/` holds the resolved config, every network's burnpack
//! weights and a small state file. A new checkpoint is written to a sibling folder and renamed
//! over the old one, so a crash mid-write never leaves a half checkpoint.

use std::io;
use std::path::{Path, PathBuf};

use csr_config::Config;
use csr_protocol::{Bundle, CountSnapshot, Shapes};

use crate::trainer::{Trainer, checkpoint_files as files};

/// Name of the checkpoint folder inside a run folder.
pub const CHECKPOINT_DIR: &str = "checkpoint";
/// The resolved config inside a checkpoint.
pub const CONFIG_FILE: &str = "config.toml";
/// Counters of the run, as `key = value` lines.
pub const STATE_FILE: &str = "state.toml";

/// Why a checkpoint could not be written or read.
#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    /// A file could not be written or read.
    // `cause` is not marked as the error's source: `{:#}` would print it twice.
    #[error("checkpoint file {path}: {cause}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        cause: io::Error,
    },
    /// The config stored in the checkpoint is invalid.
    #[error(transparent)]
    Config(#[from] csr_config::ConfigError),
    /// The networks could not be serialised.
    #[error(transparent)]
    Agent(#[from] csr_agent::AgentError),
}

fn io_error(path: &Path) -> impl FnOnce(io::Error) -> CheckpointError + '_ {
    move |cause| CheckpointError::Io {
        path: path.to_path_buf(),
        cause,
    }
}

/// The checkpoint folder of a run folder (or the folder itself if it already is one: it holds
/// the state file; a run folder has a `config.toml` of its own too).
pub fn checkpoint_dir(run_or_checkpoint: &Path) -> PathBuf {
    if run_or_checkpoint.join(STATE_FILE).is_file() {
        run_or_checkpoint.to_path_buf()
    } else {
        run_or_checkpoint.join(CHECKPOINT_DIR)
    }
}

/// Writes the trainer's config, networks and counters to `<run_dir>/checkpoint/`.
pub fn save(trainer: &Trainer, run_dir: &Path) -> Result<PathBuf, CheckpointError> {
    let target = run_dir.join(CHECKPOINT_DIR);
    let partial = run_dir.join(format!("{CHECKPOINT_DIR}.partial"));
    let write = |name: &str, bytes: &[u8]| {
        let path = partial.join(name);
        std::fs::write(&path, bytes).map_err(io_error(&path))
    };
    if partial.exists() {
        std::fs::remove_dir_all(&partial).map_err(io_error(&partial))?;
    }
    std::fs::create_dir_all(&partial).map_err(io_error(&partial))?;
    write(CONFIG_FILE, trainer.config().to_toml_string().as_bytes())?;
    for (name, bytes) in trainer.network_files()? {
        write(name, &bytes)?;
    }
    let state = format!(
        "version = {}\nenv_steps = {}\nepisodes = {}\n",
        trainer.version(),
        trainer.env_steps(),
        trainer.episodes()
    );
    write(STATE_FILE, state.as_bytes())?;
    if target.exists() {
        std::fs::remove_dir_all(&target).map_err(io_error(&target))?;
    }
    std::fs::rename(&partial, &target).map_err(io_error(&target))?;
    Ok(target)
}

/// Reads the config of a checkpoint (`dir` is a run folder or its checkpoint folder).
pub fn load_config(dir: &Path) -> Result<Config, CheckpointError> {
    let path = checkpoint_dir(dir).join(CONFIG_FILE);
    let text = std::fs::read_to_string(&path).map_err(io_error(&path))?;
    Ok(Config::from_toml_str(&text, &path.display().to_string())?)
}

/// The policy bundle stored in a checkpoint, with empty visit counts (evaluation does not
/// explore). The weights are checked when the actor's networks load them.
pub fn load_bundle(dir: &Path, shapes: Shapes, cell_size: f32) -> Result<Bundle, CheckpointError> {
    let dir = checkpoint_dir(dir);
    let read = |name: &str| {
        let path = dir.join(name);
        std::fs::read(&path).map_err(io_error(&path))
    };
    let state_path = dir.join(STATE_FILE);
    let state = std::fs::read_to_string(&state_path).map_err(io_error(&state_path))?;
    let version = state
        .lines()
        .find_map(|line| line.strip_prefix("version = "))
        .and_then(|v| v.trim().parse().ok())
        .ok_or_else(|| CheckpointError::Io {
            path: state_path.clone(),
            cause: io::Error::new(io::ErrorKind::InvalidData, "no `version = N` line"),
        })?;
    Ok(Bundle {
        version,
        shapes,
        low_actor: read(files::LOW_ACTOR)?,
        high_actor: read(files::HIGH_ACTOR)?,
        causal_encoder: read(files::CAUSAL_ENCODER)?,
        rnd_predictor: read(files::RND_PREDICTOR)?,
        rnd_target: read(files::RND_TARGET)?,
        counts: CountSnapshot {
            cell_size,
            coords: Vec::new(),
            counts: Vec::new(),
        },
    })
}
