//! Checkpoint writes off the update thread. The trainer is serialised where it trains
//! ([`Contents::of`], a consistent state); the files are written, fsynced and renamed in by a
//! thread of their own while training goes on. One write is in flight at a time.

use std::path::{Path, PathBuf};
use std::thread::JoinHandle;

use super::{CheckpointError, Contents, Saved, write, write_snapshot};

/// Writes checkpoints (and, if asked, network snapshots) of one run folder in the background.
/// Dropping it waits for the write in flight, so that a learner that stops on an error still
/// leaves the checkpoint it had started.
#[derive(Debug)]
pub struct Writer {
    run_dir: PathBuf,
    snapshots: bool,
    in_flight: Option<JoinHandle<Result<Saved, CheckpointError>>>,
}

impl Writer {
    /// A writer for `run_dir`; with `snapshots`, each checkpoint's networks are also kept in
    /// `snapshots/<env steps>/`.
    pub fn new(run_dir: &Path, snapshots: bool) -> Self {
        Self {
            run_dir: run_dir.to_path_buf(),
            snapshots,
            in_flight: None,
        }
    }

    /// Waits for the previous write, if one is in flight, then starts writing `contents` on a
    /// new thread. Returns what the previous write saved.
    ///
    /// # Errors
    /// The previous write's error, or the writing thread could not be started.
    pub fn start(&mut self, contents: Contents) -> Result<Option<Saved>, CheckpointError> {
        let previous = self.wait()?;
        let (run_dir, snapshots) = (self.run_dir.clone(), self.snapshots);
        let thread = std::thread::Builder::new()
            .name("checkpoint".into())
            .spawn(move || {
                let saved = write(&contents, &run_dir)?;
                if snapshots {
                    write_snapshot(&contents, &run_dir)?;
                }
                Ok(saved)
            })
            .map_err(|cause| CheckpointError::Io {
                path: self.run_dir.clone(),
                cause,
            })?;
        self.in_flight = Some(thread);
        Ok(previous)
    }

    /// What the write in flight saved, once it has finished; `None` while it runs or when
    /// none was started.
    pub fn poll(&mut self) -> Result<Option<Saved>, CheckpointError> {
        match &self.in_flight {
            Some(thread) if thread.is_finished() => self.wait(),
            _ => Ok(None),
        }
    }

    /// Waits for the write in flight and returns what it saved (`None` when none was started).
    pub fn wait(&mut self) -> Result<Option<Saved>, CheckpointError> {
        match self.in_flight.take() {
            None => Ok(None),
            Some(thread) => match thread.join() {
                Ok(saved) => saved.map(Some),
                Err(panic) => std::panic::resume_unwind(panic),
            },
        }
    }
}

impl Drop for Writer {
    fn drop(&mut self) {
        if let Some(thread) = self.in_flight.take() {
            let _ = thread.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::checkpoint::{self, STATE_FILE};
    use csr_agent::device::Backend;
    use csr_agent::trainer::Trainer;

    #[test]
    fn a_background_write_leaves_the_checkpoint_and_the_snapshot_of_its_step() {
        let (config, shapes) = csr_agent::bench::small_run();
        let trainer = Trainer::new(&config, shapes, Backend::default()).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let mut writer = Writer::new(dir.path(), true);
        assert!(writer.poll().unwrap().is_none(), "nothing started");
        let contents = Contents::of(&trainer).unwrap();
        let bytes = contents.bytes();
        assert!(writer.start(contents.clone()).unwrap().is_none());
        // A second start waits for the first and hands back what it saved.
        let first = writer.start(contents).unwrap().expect("the first write");
        assert_eq!(first.bytes, bytes);
        let second = writer.wait().unwrap().expect("the second write");
        assert_eq!(second.path, dir.path().join(checkpoint::CHECKPOINT_DIR));
        assert!(writer.wait().unwrap().is_none(), "nothing in flight");
        checkpoint::verify(dir.path()).unwrap();
        let snapshots = checkpoint::snapshots(dir.path()).unwrap();
        assert_eq!(snapshots.len(), 1, "one step, one snapshot");
        let (step, folder) = &snapshots[0];
        assert_eq!(*step, trainer.env_steps());
        assert!(folder.join(STATE_FILE).is_file());
        // A snapshot holds the networks, not the training state: it evaluates, not resumes.
        let shapes = trainer.shapes().clone();
        assert!(checkpoint::load_bundle(folder, trainer.config(), shapes).is_ok());
        let text = checkpoint::resume(folder, Backend::default())
            .err()
            .unwrap()
            .to_string();
        assert!(text.contains("no training state"), "{text}");
        let snapshot_bytes: u64 = std::fs::read_dir(folder)
            .unwrap()
            .map(|e| e.unwrap().metadata().unwrap().len())
            .sum();
        assert!(snapshot_bytes < bytes, "{snapshot_bytes} of {bytes}");
    }
}
