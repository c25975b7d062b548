//! `metrics.csv`: one `env_step,wall_seconds,key,value` row per scalar (long format).

use std::fs::{File, OpenOptions};
use std::io::{self, BufWriter, Write};
use std::path::Path;

/// Header line of the file.
const HEADER: &str = "env_step,wall_seconds,key,value";

/// Appends rows to a `metrics.csv`, writing the header only when the file is new or empty (so a
/// resumed run keeps appending to the same file).
#[derive(Debug)]
pub(super) struct CsvWriter {
    out: BufWriter<File>,
}

impl CsvWriter {
    /// Opens `path` for appending, creating it with its header when needed.
    pub(super) fn open(path: &Path) -> io::Result<Self> {
        let file = OpenOptions::new().create(true).append(true).open(path)?;
        let is_new = file.metadata()?.len() == 0;
        let mut out = BufWriter::new(file);
        if is_new {
            writeln!(out, "{HEADER}")?;
        }
        Ok(Self { out })
    }

    /// Appends one row (buffered until [`flush`](Self::flush)). `key` must not need quoting.
    pub(super) fn row(
        &mut self,
        env_step: u64,
        wall_seconds: f64,
        key: &str,
        value: f64,
    ) -> io::Result<()> {
        writeln!(self.out, "{env_step},{wall_seconds:.3},{key},{value}")
    }

    /// Writes the buffered rows to the file.
    pub(super) fn flush(&mut self) -> io::Result<()> {
        self.out.flush()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn header_is_written_once_across_reopens() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("metrics.csv");
        for step in [1, 2] {
            let mut csv = CsvWriter::open(&path).unwrap();
            csv.row(step, 0.5, "charts/SPS", 10.0).unwrap();
            csv.flush().unwrap();
        }
        let text = std::fs::read_to_string(&path).unwrap();
        assert_eq!(
            text,
            "env_step,wall_seconds,key,value\n1,0.500,charts/SPS,10\n2,0.500,charts/SPS,10\n"
        );
    }
}
