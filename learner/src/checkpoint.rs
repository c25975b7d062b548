//! Checkpoints: `<run_dir>/checkpoint/` holds the resolved config, every network's burnpack
//! weights (what evaluation reads), the whole training state (what `--resume` reads: optimisers,
//! targets, replay buffers, episode store, counts, RNGs, ledgers; [`Trainer::state_files`]) and
//! a small state file, written last, with the format version, the counters and a CRC-32 of every
//! other file. A folder with a state file is complete; a file whose checksum does not match is
//! refused by name.
//!
//! A new checkpoint is written to `checkpoint.partial/` (each file and the folder fsynced),
//! the old one is renamed aside to `checkpoint.previous/`, the new one renamed in, and only then
//! the old one deleted: a complete checkpoint exists at every instant, and a reader that finds
//! no `checkpoint/` (a crash between the two renames) takes `checkpoint.previous/`.
//!
//! The learner serialises a checkpoint on its update thread ([`Contents::of`]) and writes it on
//! another ([`Writer`]). With `learner.keep_network_snapshots` each checkpoint's config (the
//! new run's at step 0, the periodic ones, the final one) and networks (a few MB, no training state) are also kept in `snapshots/<env steps>/`, for
//! `csr eval` and `csr plot subgoals` over the course of a run.

use std::collections::BTreeMap;
use std::io;
use std::path::{Path, PathBuf};
use std::time::Instant;

use csr_agent::device::Backend;
use csr_agent::networks;
use csr_config::Config;
use csr_protocol::{Bundle, CountSnapshot, NamedWeights, Shapes};
use serde::{Deserialize, Serialize};

use csr_agent::trainer::{Trainer, state_files};

mod writer;
pub use writer::Writer;

/// The checkpoint format this build writes and resumes from. Format 3 adds the episode
/// statistics of the representation round in progress to the learner state; formats 1 (no
/// `format` key, no training state) and 2 still load for evaluation.
pub const FORMAT: u32 = 3;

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
/// Where the networks of every periodic checkpoint are kept, one folder per env step
/// (`learner.keep_network_snapshots`).
pub const SNAPSHOTS_DIR: &str = "snapshots";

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
    /// A file that is there but cannot be used: another format, a checksum that does not
    /// match, contents that do not decode or do not fit the run.
    #[error("checkpoint file {path}: {why}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// What is wrong with it.
        why: String,
    },
}

/// The state file: format, counters, and the checksum of every other file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CheckpointState {
    /// [`FORMAT`] when written by this build; 1 when the key is missing (an older build).
    #[serde(default = "format_1")]
    pub format: u32,
    /// The policy version.
    pub version: u64,
    /// Env steps received.
    pub env_steps: u64,
    /// Episodes received.
    pub episodes: u64,
    /// CRC-32 (IEEE) of every other file of the checkpoint, as 8 hex digits, by file name.
    #[serde(default)]
    pub checksums: BTreeMap<String, String>,
}

fn format_1() -> u32 {
    1
}

/// The CRC-32 of `bytes` as the state file writes it.
fn checksum(bytes: &[u8]) -> String {
    format!("{:08x}", crc32fast::hash(bytes))
}

/// What [`save`] or [`write`] wrote, for the log and the metrics.
#[derive(Debug, Clone, PartialEq)]
pub struct Saved {
    /// The checkpoint folder.
    pub path: PathBuf,
    /// The env steps the checkpoint was taken at.
    pub env_steps: u64,
    /// Bytes written.
    pub bytes: u64,
    /// Seconds it took: the whole save for [`save`] (serialisation, writes, fsyncs, renames),
    /// the write alone for [`write`].
    pub seconds: f64,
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

/// A checkpoint serialised in memory, every file with its checksum: taken on the thread that
/// trains (a consistent state), written anywhere else ([`write`], [`Writer`]).
#[derive(Debug, Clone)]
pub struct Contents {
    /// `(file name, bytes)`: the config, the networks, then the training state.
    files: Vec<(String, Vec<u8>)>,
    /// How many of `files`, from the first, a network snapshot keeps (the config and the
    /// networks).
    snapshot_files: usize,
    /// The state file, with the checksum of every file.
    state: CheckpointState,
}

impl Contents {
    /// Serialises `trainer`: its resolved config, every network and the whole training state.
    pub fn of(trainer: &Trainer) -> Result<Self, CheckpointError> {
        let config = trainer.config().to_toml_string().into_bytes();
        let mut files = vec![(CONFIG_FILE.to_string(), config)];
        files.extend(trainer.network_files()?);
        let snapshot_files = files.len();
        let state = trainer.state_files()?.into_iter();
        files.extend(state.map(|(name, bytes)| (name.to_string(), bytes)));
        let checksums = files
            .iter()
            .map(|(name, bytes)| (name.to_string(), checksum(bytes)))
            .collect();
        Ok(Self {
            files,
            snapshot_files,
            state: CheckpointState {
                format: FORMAT,
                version: trainer.version(),
                env_steps: trainer.env_steps(),
                episodes: trainer.episodes(),
                checksums,
            },
        })
    }

    /// The env steps the checkpoint was taken at.
    pub fn env_steps(&self) -> u64 {
        self.state.env_steps
    }

    /// The bytes of all files.
    pub fn bytes(&self) -> u64 {
        self.files.iter().map(|(_, b)| b.len() as u64).sum()
    }
}

/// Writes the trainer's config, networks and training state to `<run_dir>/checkpoint/` (see
/// the module docs for the order of the steps), on this thread.
pub fn save(trainer: &Trainer, run_dir: &Path) -> Result<Saved, CheckpointError> {
    let started = Instant::now();
    let saved = write(&Contents::of(trainer)?, run_dir)?;
    Ok(Saved {
        seconds: started.elapsed().as_secs_f64(),
        ..saved
    })
}

/// Writes `contents` to `<run_dir>/checkpoint/`; `seconds` in the answer is the write alone.
pub fn write(contents: &Contents, run_dir: &Path) -> Result<Saved, CheckpointError> {
    let started = Instant::now();
    let path = write_until(contents, run_dir, |_| true)?;
    Ok(Saved {
        path,
        env_steps: contents.env_steps(),
        bytes: contents.bytes(),
        seconds: started.elapsed().as_secs_f64(),
    })
}

/// [`write`], stopping after the first step for which `go_on` returns `false`, as a crash there
/// would (for tests of what a crash leaves).
pub fn write_until(
    contents: &Contents,
    run_dir: &Path,
    mut go_on: impl FnMut(SaveStep) -> bool,
) -> Result<PathBuf, CheckpointError> {
    let target = run_dir.join(CHECKPOINT_DIR);
    let partial = run_dir.join(PARTIAL_DIR);
    let previous = run_dir.join(PREVIOUS_DIR);
    write_folder(&partial, &contents.files, &contents.state)?;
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

/// Writes the config and networks of `contents` (what `csr eval` and `csr plot subgoals`
/// read, a few MB) to `<run_dir>/snapshots/<env steps, 9 digits>/`, through a `.partial`
/// folder renamed in: a snapshot folder with a state file is complete. An existing snapshot of
/// the same step is replaced.
pub fn write_snapshot(contents: &Contents, run_dir: &Path) -> Result<PathBuf, CheckpointError> {
    let snapshots = run_dir.join(SNAPSHOTS_DIR);
    let target = snapshots.join(format!("{:09}", contents.env_steps()));
    let partial = snapshots.join(format!("{:09}.partial", contents.env_steps()));
    let files = &contents.files[..contents.snapshot_files];
    let state = CheckpointState {
        checksums: files
            .iter()
            .map(|(name, _)| (name.to_string(), contents.state.checksums[name].clone()))
            .collect(),
        ..contents.state.clone()
    };
    write_folder(&partial, files, &state)?;
    if target.exists() {
        std::fs::remove_dir_all(&target).map_err(io_error(&target))?;
    }
    std::fs::rename(&partial, &target).map_err(io_error(&target))?;
    sync_dir(&snapshots).map_err(io_error(&snapshots))?;
    Ok(target)
}

/// The complete network snapshots of a run folder as `(env steps, folder)`, oldest first
/// (none when it has no `snapshots/`).
pub fn snapshots(run_dir: &Path) -> io::Result<Vec<(u64, PathBuf)>> {
    let dir = run_dir.join(SNAPSHOTS_DIR);
    if !dir.is_dir() {
        return Ok(Vec::new());
    }
    let mut found = Vec::new();
    for entry in std::fs::read_dir(&dir)? {
        let path = entry?.path();
        let step = path
            .file_name()
            .and_then(|n| n.to_str()?.parse::<u64>().ok());
        if let Some(step) = step.filter(|_| path.join(STATE_FILE).is_file()) {
            found.push((step, path));
        }
    }
    found.sort();
    Ok(found)
}

/// Writes `files` and then `state` as the state file into a fresh folder `dir` (whatever was
/// there is removed first), each file and the folder fsynced.
fn write_folder(
    dir: &Path,
    files: &[(String, Vec<u8>)],
    state: &CheckpointState,
) -> Result<(), CheckpointError> {
    if dir.exists() {
        std::fs::remove_dir_all(dir).map_err(io_error(dir))?;
    }
    std::fs::create_dir_all(dir).map_err(io_error(dir))?;
    let state = toml::to_string(state).expect("the state file serialises");
    let state = [(STATE_FILE.to_string(), state.into_bytes())];
    for (name, bytes) in files.iter().chain(&state) {
        let path = dir.join(name);
        write_synced(&path, bytes).map_err(io_error(&path))?;
    }
    sync_dir(dir).map_err(io_error(dir))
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

/// Reads the state file of a checkpoint folder.
pub fn read_state(dir: &Path) -> Result<CheckpointState, CheckpointError> {
    let path = dir.join(STATE_FILE);
    let text = std::fs::read_to_string(&path).map_err(io_error(&path))?;
    toml::from_str(&text).map_err(|e| CheckpointError::Invalid {
        path,
        why: format!("not a csr checkpoint state file: {}", e.message()),
    })
}

/// Reads `name` from the checkpoint folder `dir`, checked against its checksum in `state`
/// (format 1 has none).
fn read_checked(
    dir: &Path,
    state: &CheckpointState,
    name: &str,
) -> Result<Vec<u8>, CheckpointError> {
    let path = dir.join(name);
    let bytes = std::fs::read(&path).map_err(io_error(&path))?;
    if state.format >= 2 {
        let expected = state
            .checksums
            .get(name)
            .ok_or_else(|| CheckpointError::Invalid {
                path: path.clone(),
                why: format!("the state file lists no checksum for {name}"),
            })?;
        let found = checksum(&bytes);
        if &found != expected {
            return Err(CheckpointError::Invalid {
                path,
                why: format!("damaged: CRC-32 {found}, the state file says {expected}"),
            });
        }
    }
    Ok(bytes)
}

/// Reads the config of a checkpoint (`dir` is a run folder or its checkpoint folder).
pub fn load_config(dir: &Path) -> Result<Config, CheckpointError> {
    let dir = checkpoint_dir(dir);
    let state = read_state(&dir)?;
    let path = dir.join(CONFIG_FILE);
    let text = String::from_utf8(read_checked(&dir, &state, CONFIG_FILE)?).map_err(|_| {
        CheckpointError::Invalid {
            path: path.clone(),
            why: "not UTF-8".into(),
        }
    })?;
    Ok(Config::from_toml_str(&text, &path.display().to_string())?)
}

/// The policy bundle stored in a checkpoint of a run of `config` (its method, and `shapes`),
/// with empty visit counts and candidates (evaluation does not explore). The weights are checked when the
/// actor's networks load them.
pub fn load_bundle(dir: &Path, config: &Config, shapes: Shapes) -> Result<Bundle, CheckpointError> {
    let dir = checkpoint_dir(dir);
    let state = read_state(&dir)?;
    let read = |name: &str| read_checked(&dir, &state, name);
    Ok(Bundle {
        version: state.version,
        // Evaluation runs one bundle; no actor compares it with another.
        learner_instance: 0,
        shapes,
        method: config.method.name().into(),
        networks: NamedWeights::list(
            csr_agent::method::bundle_networks(config.method)
                .iter()
                .map(|&name| Ok((name, read(&networks::file_name(name))?)))
                .collect::<Result<Vec<_>, CheckpointError>>()?,
        ),
        counts: CountSnapshot {
            cell_size: config.exploration.count_cell_size,
            coords: Vec::new(),
            counts: Vec::new(),
        },
        candidates: csr_protocol::SubgoalCandidates::default(),
    })
}

/// Checks that a run folder's checkpoint can be resumed: this build's format, and every file
/// the state file lists present with its checksum. Returns the state file.
///
/// # Errors
/// As [`resume`], for everything but the contents of the files.
pub fn verify(run_dir: &Path) -> Result<CheckpointState, CheckpointError> {
    let dir = checkpoint_dir(run_dir);
    // From the run folder: `load_config` finds the checkpoint folder the same way, and names
    // `<run>/checkpoint/state.toml` when it is missing.
    load_config(run_dir)?;
    let state = read_resumable_state(&dir)?;
    for name in state.checksums.keys() {
        read_checked(&dir, &state, name)?;
    }
    Ok(state)
}

/// The state file of the checkpoint folder `dir`, refused unless it is of [`FORMAT`] and lists
/// training state (a network snapshot lists networks only). Which files a method's training
/// state holds, its trainer says ([`Trainer::state_file_names`]); [`resume`] reads those.
fn read_resumable_state(dir: &Path) -> Result<CheckpointState, CheckpointError> {
    let state = read_state(dir)?;
    if state.format != FORMAT {
        return Err(CheckpointError::Invalid {
            path: dir.join(STATE_FILE),
            why: format!(
                "checkpoint format {}, this csr resumes format {FORMAT} only{}",
                state.format,
                match state.format {
                    1 => " (an older csr saved networks only: `csr eval` still reads it)",
                    2 =>
                        " (an older csr saved its training state without the episode statistics of the round in progress: `csr eval` still reads it)",
                    _ => "",
                }
            ),
        });
    }
    if !state.checksums.contains_key(state_files::LEARNER) {
        return Err(no_training_state(dir, state_files::LEARNER));
    }
    Ok(state)
}

/// A checkpoint whose state file does not list `missing`, a file of its training state.
fn no_training_state(dir: &Path, missing: &str) -> CheckpointError {
    CheckpointError::Invalid {
        path: dir.join(STATE_FILE),
        why: format!(
            "lists no training state ({missing}): a network snapshot, which `csr eval` \
             reads but --resume cannot"
        ),
    }
}

/// The trainer of a run folder's checkpoint, exactly as it was saved, its networks on
/// `backend`, with the checkpoint's config and state file: what `--resume` starts from. Every
/// file is checked against its checksum first.
///
/// # Errors
/// [`CheckpointError::Invalid`] naming the file for a checkpoint of another format (format 1
/// holds networks only: it can be evaluated, not resumed), a damaged file, or training state
/// that does not fit the config.
pub fn resume(
    run_dir: &Path,
    backend: Backend,
) -> Result<(Trainer, CheckpointState), CheckpointError> {
    let dir = checkpoint_dir(run_dir);
    // From the run folder: `load_config` finds the checkpoint folder the same way, and names
    // `<run>/checkpoint/state.toml` when it is missing.
    let config = load_config(run_dir)?;
    let state = read_resumable_state(&dir)?;
    let shapes = crate::node::run_shapes(&config).map_err(|e| CheckpointError::Invalid {
        path: dir.join(CONFIG_FILE),
        why: e.to_string(),
    })?;
    // Each file the trainer asks for is checked as it is read; the first that fails is the
    // error, whatever the trainer then made of the empty bytes it got instead.
    let mut unreadable = None;
    let restored = Trainer::restore(&config, shapes, backend, |name| {
        let read = if state.checksums.contains_key(name) {
            read_checked(&dir, &state, name)
        } else {
            Err(no_training_state(&dir, name))
        };
        read.unwrap_or_else(|e| {
            unreadable.get_or_insert(e);
            Vec::new()
        })
    })
    .map_err(|e| CheckpointError::Invalid {
        path: dir.join(CONFIG_FILE),
        why: e.to_string(),
    })?;
    if let Some(e) = unreadable {
        return Err(e);
    }
    let trainer = restored.map_err(|e| CheckpointError::Invalid {
        path: dir.join(e.file),
        why: e.cause.to_string(),
    })?;
    if (trainer.env_steps(), trainer.version()) != (state.env_steps, state.version) {
        return Err(CheckpointError::Invalid {
            path: dir.join(state_files::LEARNER),
            why: format!(
                "holds step {} and version {}, the state file says {} and {}",
                trainer.env_steps(),
                trainer.version(),
                state.env_steps,
                state.version
            ),
        });
    }
    Ok((trainer, state))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A small trainer; `seed` sets its initial weights.
    fn trainer(seed: u64) -> Trainer {
        let (mut config, shapes) = csr_agent::bench::small_run();
        config.learner.seed = seed;
        Trainer::new(&config, shapes, Backend::default()).unwrap()
    }

    /// The low-level actor a reader of `run_dir` finds (the config must load too).
    fn stored_low_actor(run_dir: &Path) -> Vec<u8> {
        let config = load_config(run_dir).unwrap();
        let shapes = trainer(0).shapes().clone();
        let bundle = load_bundle(run_dir, &config, shapes).unwrap();
        bundle.network(networks::LOW_ACTOR).unwrap().to_vec()
    }

    fn low_actor(trainer: &Trainer) -> Vec<u8> {
        let files = trainer.network_files().unwrap();
        let (_, bytes) = files
            .into_iter()
            .find(|(name, _)| *name == networks::file_name(networks::LOW_ACTOR))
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
            write_until(&Contents::of(&new).unwrap(), run_dir, |step| {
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

    #[test]
    fn resume_restores_the_trainer_and_refuses_a_damaged_or_older_checkpoint() {
        let dir = tempfile::tempdir().unwrap();
        let run_dir = dir.path();
        let (config, _) = csr_agent::bench::small_run();
        // A task the learner knows, so that the checkpoint's config gives the shapes.
        let mut config = config;
        config.task.name = "pointmaze-u".into();
        let shapes = crate::node::run_shapes(&config).unwrap();
        let trainer = Trainer::new(&config, shapes.clone(), Backend::default()).unwrap();
        let saved = save(&trainer, run_dir).unwrap();
        assert!(saved.bytes > 0 && saved.seconds >= 0.0);
        let (resumed, state) = resume(run_dir, Backend::default()).unwrap();
        assert_eq!(state.format, FORMAT);
        assert!(resumed.network_files().unwrap() == trainer.network_files().unwrap());
        assert_eq!(resumed.replay_sizes(), trainer.replay_sizes());
        assert_eq!(verify(run_dir).unwrap(), state);

        // One flipped bit in one file: refused, naming the file.
        let replay = saved.path.join(state_files::HIGH_REPLAY);
        let mut bytes = std::fs::read(&replay).unwrap();
        bytes[40] ^= 1;
        std::fs::write(&replay, &bytes).unwrap();
        for err in [
            resume(run_dir, Backend::default()).err().unwrap(),
            verify(run_dir).unwrap_err(),
        ] {
            let text = err.to_string();
            assert!(
                text.contains(state_files::HIGH_REPLAY) && text.contains("damaged"),
                "{text}"
            );
        }

        // Checkpoints of older formats are still evaluated, but not resumed: format 1 (no
        // `format`, no checksums, no training state) and format 2 (the learner state without
        // the round's episode statistics; its checksums still checked).
        let state_path = saved.path.join(STATE_FILE);
        for format in ["format 1", "format 2"] {
            save(&trainer, run_dir).unwrap();
            let text = std::fs::read_to_string(&state_path).unwrap();
            let older = match format {
                "format 1" => "version = 0\nenv_steps = 0\nepisodes = 0\n".to_string(),
                _ => text.replace(&format!("format = {FORMAT}"), "format = 2"),
            };
            std::fs::write(&state_path, older).unwrap();
            assert!(load_bundle(run_dir, trainer.config(), shapes.clone()).is_ok());
            let text = resume(run_dir, Backend::default())
                .err()
                .unwrap()
                .to_string();
            assert!(text.contains(format) && text.contains("csr eval"), "{text}");
        }
        std::fs::write(&state_path, "not = [a state").unwrap();
        let text = verify(run_dir).unwrap_err().to_string();
        assert!(
            text.contains("state.toml") && text.contains("not a csr checkpoint"),
            "{text}"
        );
        // No state file: the error names the one that is missing (issue 35 saw
        // `checkpoint/checkpoint/state.toml`).
        let fresh = tempfile::tempdir().unwrap();
        let saved = save(&trainer, fresh.path()).unwrap();
        let state_path = saved.path.join(STATE_FILE);
        std::fs::remove_file(&state_path).unwrap();
        let text = resume(fresh.path(), Backend::default())
            .err()
            .unwrap()
            .to_string();
        let expected = state_path.display().to_string();
        assert!(text.contains(&expected), "{text} does not name {expected}");
    }

    #[test]
    fn a_flat_sac_checkpoint_resumes_from_its_own_state_files() {
        use csr_protocol::WireMessage;
        let dir = tempfile::tempdir().unwrap();
        let run_dir = dir.path();
        let (mut config, _) = csr_agent::bench::small_run();
        config.task.name = "pointmaze-u".into();
        config.method = csr_config::Method::Sac;
        (config.exploration.rnd, config.exploration.count) = (false, false);
        config.sac.hidden = 16;
        let shapes = crate::node::run_shapes(&config).unwrap();
        assert_eq!(shapes.subgoal_dim, 0);
        let trainer = Trainer::new(&config, shapes.clone(), Backend::default()).unwrap();
        save(&trainer, run_dir).unwrap();
        let state = verify(run_dir).unwrap();
        for name in trainer.state_file_names() {
            assert!(state.checksums.contains_key(name), "{name}");
        }
        assert!(!state.checksums.contains_key(state_files::LOW_TD3));
        let (resumed, _) = resume(run_dir, Backend::default()).unwrap();
        assert!(resumed.network_files().unwrap() == trainer.network_files().unwrap());
        let bundle = load_bundle(run_dir, &config, shapes).unwrap();
        let names: Vec<&str> = bundle.networks.iter().map(|n| n.name.as_str()).collect();
        assert_eq!(names, [networks::SAC_ACTOR]);
        bundle.validate(resumed.shapes()).unwrap();
    }
}
