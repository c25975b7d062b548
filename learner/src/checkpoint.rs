//! Checkpoints: `<run_dir>/checkpoint/` holds the resolved config, every network's burnpack
//! weights and a small state file (written last, so a folder with a state file is complete).
//!
//! A new checkpoint is written to `checkpoint.partial/` (each file and the folder fsynced),
//! the old one is renamed aside to `checkpoint.previous/`, the new one renamed in, and only then
//! the old one deleted: a complete checkpoint exists at every instant, and a reader that finds
//! no `checkpoint/` (a crash between the two renames) takes `checkpoint.previous/`.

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
/// Where a new checkpoint is written before it replaces the current one.
pub const PARTIAL_DIR: &str = "checkpoint.partial";
/// Where the current checkpoint waits while the new one is renamed in.
pub const PREVIOUS_DIR: &str = "checkpoint.previous";

/// The steps of [`save`], in order; a crash can happen after any of them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SaveStep {
    /// `checkpoint.partial/` is complete and on disk.
    PartialWritten,
    /// The old `checkpoint/` is now `checkpoint.previous/`.
    OldMovedAside,
    /// The new checkpoint is `checkpoint/`.
    NewMovedIn,
    /// `checkpoint.previous/` is gone.
    OldRemoved,
}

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
        return run_or_checkpoint.to_path_buf();
    }
    let current = run_or_checkpoint.join(CHECKPOINT_DIR);
    let previous = run_or_checkpoint.join(PREVIOUS_DIR);
    if !current.join(STATE_FILE).is_file() && previous.join(STATE_FILE).is_file() {
        previous
    } else {
        current
    }
}

/// Writes the trainer's config, networks and counters to `<run_dir>/checkpoint/` (see the
/// module docs for the order of the steps).
pub fn save(trainer: &Trainer, run_dir: &Path) -> Result<PathBuf, CheckpointError> {
    save_until(trainer, run_dir, |_| true)
}

/// [`save`], stopping after the first step for which `go_on` returns `false`, as a crash there
/// would (for tests of what a crash leaves).
pub fn save_until(
    trainer: &Trainer,
    run_dir: &Path,
    mut go_on: impl FnMut(SaveStep) -> bool,
) -> Result<PathBuf, CheckpointError> {
    let target = run_dir.join(CHECKPOINT_DIR);
    let partial = run_dir.join(PARTIAL_DIR);
    let previous = run_dir.join(PREVIOUS_DIR);
    let write = |name: &str, bytes: &[u8]| {
        let path = partial.join(name);
        write_synced(&path, bytes).map_err(io_error(&path))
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
    sync_dir(&partial).map_err(io_error(&partial))?;
    if !go_on(SaveStep::PartialWritten) {
        return Ok(partial);
    }
    if target.join(STATE_FILE).is_file() {
        if previous.exists() {
            std::fs::remove_dir_all(&previous).map_err(io_error(&previous))?;
        }
        std::fs::rename(&target, &previous).map_err(io_error(&target))?;
    } else if target.exists() {
        // An incomplete folder under the checkpoint's name is not a checkpoint.
        std::fs::remove_dir_all(&target).map_err(io_error(&target))?;
    }
    sync_dir(run_dir).map_err(io_error(run_dir))?;
    if !go_on(SaveStep::OldMovedAside) {
        return Ok(partial);
    }
    std::fs::rename(&partial, &target).map_err(io_error(&target))?;
    sync_dir(run_dir).map_err(io_error(run_dir))?;
    if !go_on(SaveStep::NewMovedIn) {
        return Ok(target);
    }
    if previous.exists() {
        std::fs::remove_dir_all(&previous).map_err(io_error(&previous))?;
    }
    go_on(SaveStep::OldRemoved);
    Ok(target)
}

/// Writes `bytes` to `path` and waits until they are on disk.
fn write_synced(path: &Path, bytes: &[u8]) -> io::Result<()> {
    use std::io::Write;
    let mut file = std::fs::File::create(path)?;
    file.write_all(bytes)?;
    file.sync_all()
}

/// Makes the entries of `dir` (new files, renames) durable.
fn sync_dir(dir: &Path) -> io::Result<()> {
    std::fs::File::open(dir)?.sync_all()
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

#[cfg(test)]
mod tests {
    use super::*;

    /// A small trainer; `seed` sets its initial weights.
    fn trainer(seed: u64) -> Trainer {
        let (mut config, shapes) = crate::trainer::tests::small_run();
        config.learner.seed = seed;
        Trainer::new(&config, shapes).unwrap()
    }

    /// The low-level actor a reader of `run_dir` finds (the config must load too).
    fn stored_low_actor(run_dir: &Path) -> Vec<u8> {
        load_config(run_dir).unwrap();
        let shapes = trainer(0).shapes().clone();
        load_bundle(run_dir, shapes, 1.0).unwrap().low_actor
    }

    fn low_actor(trainer: &Trainer) -> Vec<u8> {
        let files = trainer.network_files().unwrap();
        let (_, bytes) = files
            .into_iter()
            .find(|(name, _)| *name == files::LOW_ACTOR)
            .unwrap();
        bytes
    }

    #[test]
    fn a_crash_after_any_step_of_a_save_leaves_a_complete_checkpoint() {
        let (old, new) = (trainer(1), trainer(2));
        assert_ne!(low_actor(&old), low_actor(&new));
        let cases = [
            (SaveStep::PartialWritten, &old),
            (SaveStep::OldMovedAside, &old),
            (SaveStep::NewMovedIn, &new),
            (SaveStep::OldRemoved, &new),
        ];
        for (crash_after, survivor) in cases {
            let dir = tempfile::tempdir().unwrap();
            let run_dir = dir.path();
            save(&old, run_dir).unwrap();
            let mut seen = Vec::new();
            save_until(&new, run_dir, |step| {
                seen.push(step);
                step != crash_after
            })
            .unwrap();
            assert_eq!(seen.last(), Some(&crash_after));
            assert!(
                stored_low_actor(run_dir) == low_actor(survivor),
                "after a crash after {crash_after:?} the reader must find a whole checkpoint"
            );
            // The next save cleans up whatever the crash left.
            save(&new, run_dir).unwrap();
            assert!(stored_low_actor(run_dir) == low_actor(&new));
            let left: Vec<String> = std::fs::read_dir(run_dir)
                .unwrap()
                .map(|e| e.unwrap().file_name().into_string().unwrap())
                .collect();
            assert_eq!(left, [CHECKPOINT_DIR], "after {crash_after:?}");
        }
    }

    #[test]
    fn a_reader_takes_the_previous_checkpoint_when_the_current_one_is_incomplete() {
        let dir = tempfile::tempdir().unwrap();
        let run_dir = dir.path();
        let old = trainer(1);
        save(&old, run_dir).unwrap();
        std::fs::rename(run_dir.join(CHECKPOINT_DIR), run_dir.join(PREVIOUS_DIR)).unwrap();
        // A folder under the checkpoint's name without a state file is not a checkpoint.
        std::fs::create_dir(run_dir.join(CHECKPOINT_DIR)).unwrap();
        assert_eq!(checkpoint_dir(run_dir), run_dir.join(PREVIOUS_DIR));
        assert!(stored_low_actor(run_dir) == low_actor(&old));
    }
}
