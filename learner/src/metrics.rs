//! Scalar metrics of a run, written to `metrics.csv` and to a TensorBoard event file under the
//! run folder.
//!
//! - `<run_dir>/metrics.csv`: long format, one `env_step,wall_seconds,key,value` row per scalar,
//!   so a new key never changes the header. `wall_seconds` counts from [`Metrics::create`].
//!   A resumed run appends to the same file.
//! - `<run_dir>/events.out.tfevents.<secs>.<host>`: TensorBoard scalars (`tensorboard
//!   --logdir <run_dir>`), one new file per [`Metrics::create`].
//!
//! Every scalar is keyed by the environment step (all actors together), as in cleanrl. Writes
//! are buffered: call [`Metrics::flush`] after each batch of scalars.
//!
//! # Keys
//!
//! The [`keys`] module has them as constants. E is the env step count, U the low-level update
//! count, Δ a difference over the last logging interval.
//!
//! | key | meaning | equation |
//! | --- | --- | --- |
//! | `charts/SPS` | env steps received per second, all actors | E / wall seconds |
//! | `charts/episodic_return` | external return of a finished training episode | Σ_t r_t |
//! | `charts/episodic_length` | steps of a finished training episode | T |
//! | `charts/success_rate` | share of the last [`SUCCESS_WINDOW`] training episodes (fewer at the start) that reached the goal | successes / episodes |
//! | `charts/episode_success` | whether a finished training episode reached the goal | 0 or 1 |
//! | `charts/intrinsic_reward` | RND bonus summed over a training episode, as the actor computed it | Σ_t min{r_max, ‖ψ_pre(φ_c(s)) − ψ_tar(φ_c(s))‖²} (eq. 11) |
//! | `eval/success_rate` | share of evaluation episodes (deterministic policy) that reached the goal; the paper's curve | successes / eval_episodes |
//! | `eval/episodic_return` | mean external return of the evaluation episodes | mean Σ_t r_t |
//! | `losses/low_critic_loss` | low-level TD3 twin-critic loss | E[(Q_1(s,a) − y)² + (Q_2(s,a) − y)²], y = r + γ(1 − d) min_j Q'_j(s', π'(s') + ε) |
//! | `losses/low_actor_loss` | low-level TD3 actor loss | −E[Q_1(s, π(s))] |
//! | `losses/low_q_values` | mean low-level Q_1 on the batch | E[Q_1(s, a)] |
//! | `losses/high_critic_loss`, `losses/high_actor_loss`, `losses/high_q_values` | the same at the high level | as above, r = r_h |
//! | `losses/repr_loss` | representation loss | L_cau + α L_nce + β L_stb (eq. 10) |
//! | `losses/dyn_loss`, `losses/rec_loss` | the terms of the causal loss L_cau = L_dyn + c L_rec (eq. 6) | eq. 5; eq. 4 |
//! | `losses/nce_loss`, `losses/stb_loss` | InfoNCE and stability regularisers | eq. 7; eq. 9 |
//! | `losses/rnd_loss` | RND predictor loss | E‖ψ_pre(φ_c(s)) − ψ_tar(φ_c(s))‖² (eq. 12) |
//! | `losses/high_recomputed_intrinsic` | mean r_int added per high-level transition at sample time (`intrinsic_reward = "recomputed"`) | w Σ_{i=1..k} r_int(s_{t+i}) |
//! | `losses/high_relabelled_fraction` | share of high-level rows the off-policy correction changed | |
//! | `diagnostics/subgoal_reach_rate` | share of the round's segments that ended within 1 of their target in the subgoal space | ‖z_s + sg_s − z_e‖ ≤ 1 |
//! | `diagnostics/subgoal_offset`, `diagnostics/subgoal_distance_left` | mean ‖sg_s‖ asked and mean distance left at the segment's end | ‖sg_s‖; ‖z_s + sg_s − z_e‖ |
//! | `diagnostics/subgoal_on_bound` | share of high-level actions with a coordinate on the subgoal bound | max_i \|sg_i\| = range |
//! | `diagnostics/high_external_reward`, `diagnostics/high_intrinsic_reward` | the high-level reward per segment split into its parts, as collected | Σ r_t; Σ r_int,t |
//! | `diagnostics/phi_to_xy_r2`, `diagnostics/xy_to_phi_r2` | R² of the best affine map from φ_c(s) to the robot's xy and back, over 4,096 stored states (maze tasks) | 1 − SS_res / SS_tot |
//! | `actor/<id>/steps_per_second` | env steps per second of one actor | ΔE_id / Δt |
//! | `learner/updates_per_second` | low-level gradient updates per second | ΔU / Δt |
//! | `learner/policy_version` | version of the latest broadcast weights | |
//! | `learner/version_lag_min`, `_avg`, `_max` | staleness of the received steps | current version − chunk's policy version, over the interval's chunks |
//! | `learner/updates_owed` | updates behind the target ratio | floor(r (E − W)) − U (see [`rate_limiter`](crate::rate_limiter)) |
//! | `learner/throttling` | 1 while actors must wait for updates, else 0 | |
//! | `replay/low_size`, `replay/high_size` | transitions held by each replay buffer | |
//! | `transport/rejected_messages` | messages refused so far (bad version, shape or decoding) | cumulative count |
//! | `transport/dropped_steps` | steps of partial episodes dropped (an actor died or restarted mid-episode) | cumulative count |
//! | `actor/<id>/env_steps`, `actor/<id>/policy_version`, `actor/<id>/throttled_seconds` | one actor's stats, per episode | |

pub mod keys;

mod crc32c;
mod csv;
mod tensorboard;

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
