//! Scalar metrics of a run, written to `metrics.csv` and to a TensorBoard event file under the
//! run folder.
//!
//! - `<run_dir>/metrics.csv`: long format, one `env_step,wall_seconds,key,value` row per scalar,
//!   so a new key never changes the header. `wall_seconds` counts from [`Metrics::create`].
//!   A resumed run ([`Metrics::resume`]) goes on in the same file: the rows written after the
//!   checkpoint it resumes from are dropped first, and its wall time goes on from the last row
//!   kept, so the file holds one series.
//! - `<run_dir>/events.out.tfevents.<secs>.<host>`: TensorBoard scalars (`tensorboard
//!   --logdir <run_dir>`), one new file per start; a resumed run's file begins with a
//!   `SessionLog START` event at the checkpoint's step, on which TensorBoard discards the
//!   older files' events past that step.
//!
//! Every scalar is keyed by the environment step (all actors together), as in cleanrl. Writes
//! are buffered: call [`Metrics::flush`] after each batch of scalars.
//!
//! # Keys
//!
//! The [`keys`] module has them as constants.
//!
//! docs/metrics.md has the table of every key: its meaning, unit and equation.

pub mod keys;

mod csv;
mod rows;
mod tensorboard;

pub use rows::{MetricRow, parse_rows, read_rows};

use std::io;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Training episodes in the rolling `charts/success_rate`.
pub const SUCCESS_WINDOW: usize = 100;

/// The mean of the last `window` values pushed (of all of them while fewer).
#[derive(Debug, Clone)]
pub struct RollingMean {
    window: usize,
    values: std::collections::VecDeque<f64>,
    sum: f64,
}

impl RollingMean {
    /// An empty mean over the last `window` values (`window` at least 1).
    pub fn new(window: usize) -> Self {
        Self {
            window: window.max(1),
            values: std::collections::VecDeque::new(),
            sum: 0.0,
        }
    }

    /// Adds `value` and returns the mean of the window.
    pub fn push(&mut self, value: f64) -> f64 {
        self.values.push_back(value);
        self.sum += value;
        if self.values.len() > self.window {
            self.sum -= self.values.pop_front().expect("longer than the window");
        }
        self.sum / self.values.len() as f64
    }
}

/// File name of the CSV under the run folder.
const CSV_FILE_NAME: &str = "metrics.csv";

/// Writes scalars to `metrics.csv` and a TensorBoard event file; see the [module docs](self).
#[derive(Debug)]
pub struct Metrics {
    csv: csv::CsvWriter,
    events: tensorboard::EventWriter,
    start: Instant,
    /// Scalars whose key could not be written (see [`Metrics::scalar`]).
    skipped: u64,
}

impl Metrics {
    /// Creates `run_dir` if needed, opens (or appends to) its `metrics.csv` and starts a new
    /// event file in it.
    pub fn create(run_dir: impl AsRef<Path>) -> io::Result<Self> {
        let run_dir = run_dir.as_ref();
        std::fs::create_dir_all(run_dir)?;
        Ok(Self {
            csv: csv::CsvWriter::open(&csv_path(run_dir))?,
            events: tensorboard::EventWriter::create(run_dir)?,
            start: Instant::now(),
            skipped: 0,
        })
    }

    /// Opens the metrics of a run resumed from a checkpoint at `env_step`: `metrics.csv` keeps
    /// its rows up to that step (those after it came from the part of the run that is being
    /// redone) and `wall_seconds` goes on from the last one kept; a new event file starts with
    /// TensorBoard's `SessionLog START` at `env_step`.
    pub fn resume(run_dir: impl AsRef<Path>, env_step: u64) -> io::Result<Self> {
        let run_dir = run_dir.as_ref();
        let wall_offset = csv::truncate_after(&csv_path(run_dir), env_step)?;
        let mut events = tensorboard::EventWriter::create(run_dir)?;
        events.session_start(env_step)?;
        Ok(Self {
            csv: csv::CsvWriter::open(&csv_path(run_dir))?,
            events,
            start: Instant::now() - std::time::Duration::from_secs_f64(wall_offset),
            skipped: 0,
        })
    }

    /// Path of the TensorBoard event file being written.
    pub fn event_file(&self) -> &Path {
        self.events.path()
    }

    /// Records `value` of `key` at `env_step` (buffered until [`flush`](Self::flush)).
    ///
    /// TensorBoard stores the value as `f32`, the CSV as written. A key that holds a comma,
    /// quote or line break (it would break the CSV) is not written but skipped, logged and
    /// counted ([`skipped`](Self::skipped)): a metric must never end a run.
    ///
    /// # Errors
    /// Any write error.
    pub fn scalar(&mut self, key: &str, env_step: u64, value: f64) -> io::Result<()> {
        if key.contains([',', '"', '\n', '\r']) {
            self.skipped += 1;
            tracing::warn!(
                key,
                "metric key holds a CSV separator; the scalar is skipped"
            );
            return Ok(());
        }
        let wall_seconds = self.start.elapsed().as_secs_f64();
        self.csv.row(env_step, wall_seconds, key, value)?;
        self.events.scalar(key, env_step, value as f32)
    }

    /// Scalars skipped so far because their key could not be written.
    pub fn skipped(&self) -> u64 {
        self.skipped
    }

    /// Writes everything buffered to both files.
    pub fn flush(&mut self) -> io::Result<()> {
        self.csv.flush()?;
        self.events.flush()
    }
}

/// Where a [`Metrics`] writes its CSV, for tools that read it back.
pub fn csv_path(run_dir: impl AsRef<Path>) -> PathBuf {
    run_dir.as_ref().join(CSV_FILE_NAME)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scalars_reach_both_files() {
        let dir = tempfile::tempdir().unwrap();
        let run_dir = dir.path().join("run");
        let mut metrics = Metrics::create(&run_dir).unwrap();
        metrics.scalar(keys::SPS, 100, 250.0).unwrap();
        metrics
            .scalar(&keys::loss("low_actor_loss"), 200, -1.5)
            .unwrap();
        metrics.scalar(keys::EVAL_SUCCESS_RATE, 200, 0.3).unwrap();
        metrics.flush().unwrap();

        let csv = std::fs::read_to_string(csv_path(&run_dir)).unwrap();
        let rows: Vec<Vec<&str>> = csv.lines().map(|l| l.split(',').collect()).collect();
        assert_eq!(rows[0], ["env_step", "wall_seconds", "key", "value"]);
        let without_time: Vec<[&str; 3]> = rows[1..].iter().map(|r| [r[0], r[2], r[3]]).collect();
        assert_eq!(
            without_time,
            [
                ["100", "charts/SPS", "250"],
                ["200", "losses/low_actor_loss", "-1.5"],
                ["200", "eval/success_rate", "0.3"],
            ]
        );
        assert!(
            rows[1..]
                .iter()
                .all(|r| r[1].parse::<f64>().unwrap() >= 0.0)
        );

        let events = tensorboard::reader::read_events(metrics.event_file());
        let scalars: Vec<(i64, String, f32)> = events
            .into_iter()
            .skip(1)
            .flat_map(|e| e.values.into_iter().map(move |(tag, v)| (e.step, tag, v)))
            .collect();
        assert_eq!(
            scalars,
            [
                (100, "charts/SPS".to_owned(), 250.0),
                (200, "losses/low_actor_loss".to_owned(), -1.5),
                (200, "eval/success_rate".to_owned(), 0.3),
            ]
        );
    }

    #[test]
    fn rolling_mean_covers_the_last_window() {
        let mut mean = RollingMean::new(3);
        let got: Vec<f64> = [1.0, 0.0, 0.0, 1.0, 1.0, 1.0]
            .into_iter()
            .map(|v| mean.push(v))
            .collect();
        // 1/1, 1/2, 1/3, then windows (0,0,1), (0,1,1), (1,1,1).
        let want = [1.0, 0.5, 1.0 / 3.0, 1.0 / 3.0, 2.0 / 3.0, 1.0];
        for (g, w) in got.iter().zip(want) {
            assert!((g - w).abs() < 1e-12, "{got:?}");
        }
    }

    #[test]
    fn keys_that_would_break_the_csv_are_skipped_and_counted() {
        let dir = tempfile::tempdir().unwrap();
        let mut metrics = Metrics::create(dir.path()).unwrap();
        for bad in ["a,b", "q\"", "l\nm"] {
            metrics.scalar(bad, 0, 1.0).unwrap();
        }
        metrics.scalar(keys::SPS, 1, 2.0).unwrap();
        metrics.flush().unwrap();
        assert_eq!(metrics.skipped(), 3);
        let csv = std::fs::read_to_string(csv_path(dir.path())).unwrap();
        let rows: Vec<&str> = csv.lines().skip(1).collect();
        assert_eq!(rows.len(), 1, "{csv}");
        assert!(rows[0].ends_with(",charts/SPS,2"), "{csv}");
    }
}
