//! The plain-text copy of this process's log in its run folder (`learner.log`).
//!
//! The tracing subscriber is set up before the run folder is known, so its file layer writes
//! through [`RunLog`], which drops lines until [`open`] names the file.

use std::fs::File;
use std::io::{self, Write};
use std::path::Path;
use std::sync::{Mutex, OnceLock};

use tracing_subscriber::fmt::MakeWriter;

static FILE: OnceLock<Mutex<File>> = OnceLock::new();

/// Sends every later log line of this process to `path` too (created or appended to). Only the
/// first call takes effect.
pub fn open(path: &Path) -> io::Result<()> {
    let file = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(path)?;
    let _ = FILE.set(Mutex::new(file));
    Ok(())
}

/// The [`MakeWriter`] of the file layer: writes to the file once [`open`] has named it.
#[derive(Debug, Clone, Copy, Default)]
pub struct RunLog;

impl<'a> MakeWriter<'a> for RunLog {
    type Writer = RunLog;

    fn make_writer(&'a self) -> Self::Writer {
        RunLog
    }
}

impl Write for RunLog {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        if let Some(file) = FILE.get() {
            // A failed log write must not end the run; the stderr copy still has the line.
            let mut file = file.lock().unwrap_or_else(|e| e.into_inner());
            let _ = file.write_all(buf);
        }
        Ok(buf.len())
    }

    fn flush(&mut self) -> io::Result<()> {
        if let Some(file) = FILE.get() {
            let mut file = file.lock().unwrap_or_else(|e| e.into_inner());
            let _ = file.flush();
        }
        Ok(())
    }
}
