//! `metrics.csv`: one `env_step,wall_seconds,key,value` row per scalar (long format).

use std::fs::{File, OpenOptions};
use std::io::{self, BufWriter, Write};
use std::path::Path;

/// Header line of the file.
pub(super) const HEADER: &str = "env_step,wall_seconds,key,value";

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
        write_row(&mut self.out, env_step, wall_seconds, key, value)
    }

    /// Writes the buffered rows to the file.
    pub(super) fn flush(&mut self) -> io::Result<()> {
        self.out.flush()
    }
}

/// Drops the rows of the CSV at `path` whose step is past `env_step` (a missing file is an
/// empty one, a torn last line is dropped too), by writing the rows kept to a temporary file
/// and renaming it over the old one. Returns the largest `wall_seconds` kept (0 when none).
pub(super) fn truncate_after(path: &Path, env_step: u64) -> io::Result<f64> {
    let rows = match super::rows::read_rows(path) {
        Ok(rows) => rows,
        Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok(0.0),
        Err(e) => return Err(e),
    };
    let partial = path.with_extension("csv.partial");
    let mut out = BufWriter::new(File::create(&partial)?);
    writeln!(out, "{HEADER}")?;
    let mut wall = 0.0f64;
    for row in rows.iter().filter(|row| row.env_step <= env_step) {
        wall = wall.max(row.wall_seconds);
        write_row(
            &mut out,
            row.env_step,
            row.wall_seconds,
            &row.key,
            row.value,
        )?;
    }
    out.into_inner().map_err(|e| e.into_error())?.sync_all()?;
    std::fs::rename(&partial, path)?;
    Ok(wall)
}

/// One row as the file holds it.
fn write_row(
    out: &mut impl Write,
    env_step: u64,
    wall_seconds: f64,
    key: &str,
    value: f64,
) -> io::Result<()> {
    writeln!(out, "{env_step},{wall_seconds:.3},{key},{value}")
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

    #[test]
    fn truncating_keeps_the_rows_up_to_the_step_and_drops_a_torn_line() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("metrics.csv");
        let text = format!(
            "{HEADER}\n100,1.500,charts/SPS,10\n200,2.500,charts/SPS,11\n300,3.500,charts/SPS,12\n300,3.5"
        );
        std::fs::write(&path, text).unwrap();
        assert_eq!(truncate_after(&path, 200).unwrap(), 2.5);
        let mut csv = CsvWriter::open(&path).unwrap();
        csv.row(201, 2.6, "charts/SPS", 13.0).unwrap();
        csv.flush().unwrap();
        assert_eq!(
            std::fs::read_to_string(&path).unwrap(),
            format!(
                "{HEADER}\n100,1.500,charts/SPS,10\n200,2.500,charts/SPS,11\n201,2.600,charts/SPS,13\n"
            )
        );
        assert_eq!(
            truncate_after(&dir.path().join("none.csv"), 5).unwrap(),
            0.0
        );
    }
}
