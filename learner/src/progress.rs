//! Progress of a run: env steps (of the total when known), steps per second, the last
//! evaluation success rate and the mean policy version lag of the actors.
//!
//! On a terminal: one line on stderr, redrawn every second. Otherwise (CI, logs redirected to a
//! file): a plain `progress` log line every [`PLAIN_INTERVAL`] instead.

use std::io::{IsTerminal, Write};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use indicatif::{HumanCount, ProgressBar, ProgressState, ProgressStyle};

/// Template of the bar when the total is known.
const BAR_TEMPLATE: &str =
    "{elapsed_precise} [{wide_bar}] {human_pos}/{human_len} steps ({rate}, eta {eta}) {msg}";
/// Template of the spinner when the total is unknown.
const SPINNER_TEMPLATE: &str = "{spinner} {elapsed_precise} {human_pos} steps ({rate}) {msg}";
/// How often the plain progress line is logged when stderr is not a terminal.
pub const PLAIN_INTERVAL: Duration = Duration::from_secs(30);

/// The bar on the terminal now, if any, for [`LogStderr`].
static ON_SCREEN: Mutex<Option<ProgressBar>> = Mutex::new(None);

/// Standard error for log lines, around the progress bar: a line written while this process
/// has a bar on the terminal hides the bar, writes, and draws it again below, so no stale bar
/// line is left above the log (`tracing_subscriber`'s `with_writer(|| LogStderr)`).
#[derive(Debug, Clone, Copy, Default)]
pub struct LogStderr;

impl Write for LogStderr {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let bar = ON_SCREEN.lock().ok().and_then(|bar| bar.clone());
        match bar {
            Some(bar) => bar.suspend(|| std::io::stderr().write(buf)),
            None => std::io::stderr().write(buf),
        }
    }

    fn flush(&mut self) -> std::io::Result<()> {
        std::io::stderr().flush()
    }
}

/// Puts `bar` on [`ON_SCREEN`] (or takes it off, with `None`).
fn show(bar: Option<&ProgressBar>) {
    if let Ok(mut on_screen) = ON_SCREEN.lock() {
        *on_screen = bar.cloned();
    }
}

/// A progress bar (or a spinner when the run has no step limit).
#[derive(Debug)]
pub struct Progress {
    bar: ProgressBar,
    total: u64,
    eval_success_rate: Option<f64>,
    version_lag: Option<f64>,
    /// `Some` when stderr is not a terminal: when the last plain line was logged.
    plain: Option<Instant>,
    started: Instant,
    /// The steps the run had when this process took it up (0, or a resumed run's).
    first_steps: u64,
}

impl Progress {
    /// A bar to `total_env_steps`, or a spinner when it is 0 (no limit, as in
    /// `learner.total_env_steps`), starting at `env_steps` (a resumed run's); rates count
    /// the steps from there.
    pub fn new(total_env_steps: u64, env_steps: u64) -> Self {
        let (bar, template) = match total_env_steps {
            0 => (ProgressBar::new_spinner(), SPINNER_TEMPLATE),
            total => (ProgressBar::new(total), BAR_TEMPLATE),
        };
        let style = ProgressStyle::with_template(template)
            .expect("valid progress template")
            .with_key(
                "rate",
                |state: &ProgressState, w: &mut dyn std::fmt::Write| {
                    let _ = write!(w, "{}", rate_text(state.per_sec()));
                },
            );
        bar.set_style(style.progress_chars("=> "));
        let terminal = std::io::stderr().is_terminal();
        if terminal {
            // Elapsed time and rate move between episodes too.
            bar.enable_steady_tick(Duration::from_secs(1));
            show(Some(&bar));
        }
        let progress = Self {
            bar,
            total: total_env_steps,
            eval_success_rate: None,
            version_lag: None,
            plain: (!terminal).then(Instant::now),
            started: Instant::now(),
            first_steps: env_steps,
        };
        progress.bar.set_position(env_steps);
        // The jump to a resumed position is not progress: the rate estimate starts here.
        progress.bar.reset_eta();
        progress.redraw_message();
        progress
    }

    /// Sets the env steps received so far (all actors together).
    pub fn set_env_steps(&mut self, env_steps: u64) {
        self.bar.set_position(env_steps);
        if let Some(last) = self.plain
            && last.elapsed() >= PLAIN_INTERVAL
        {
            self.plain = Some(Instant::now());
            let seconds = self.started.elapsed().as_secs_f64().max(1e-9);
            let of_total = match self.total {
                0 => String::new(),
                total => format!("/{}", HumanCount(total)),
            };
            tracing::info!(
                "progress: {}{of_total} steps, {}, {}",
                HumanCount(env_steps),
                rate_text(env_steps.saturating_sub(self.first_steps) as f64 / seconds),
                self.bar.message()
            );
        }
    }

    /// Sets the success rate of the last evaluation, in [0, 1].
    pub fn set_eval_success_rate(&mut self, rate: f64) {
        self.eval_success_rate = Some(rate);
        self.redraw_message();
    }

    /// Sets the policy version lag (mean over the actors, in versions).
    pub fn set_version_lag(&mut self, lag: f64) {
        self.version_lag = Some(lag);
        self.redraw_message();
    }

    /// Removes the bar from the terminal, e.g. before the final summary is printed.
    pub fn finish(&self) {
        if self.plain.is_none() {
            show(None);
        }
        self.bar.finish_and_clear();
    }

    fn redraw_message(&self) {
        self.bar
            .set_message(status_message(self.eval_success_rate, self.version_lag));
    }
}

/// A rate as the progress line shows it: whole steps per second.
fn rate_text(per_second: f64) -> String {
    format!("{} steps/s", HumanCount(per_second.round() as u64))
}

/// The `eval … | lag …` part of the line, with `-` for what is not known yet.
fn status_message(eval_success_rate: Option<f64>, version_lag: Option<f64>) -> String {
    let eval = eval_success_rate.map_or_else(|| "-".to_owned(), |r| format!("{:.0}%", 100.0 * r));
    let lag = version_lag.map_or_else(|| "-".to_owned(), |l| format!("{l:.1}"));
    format!("eval {eval} | lag {lag}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn message_and_rate_show_what_is_known_rounded() {
        assert_eq!(status_message(None, None), "eval - | lag -");
        assert_eq!(status_message(Some(0.4), Some(1.25)), "eval 40% | lag 1.2");
        assert_eq!(rate_text(1111.0789), "1,111 steps/s");
        assert_eq!(rate_text(0.4), "0 steps/s");
    }

    #[test]
    fn bar_and_spinner_track_steps() {
        for total in [0, 1_000] {
            let mut progress = Progress::new(total, 100);
            assert_eq!(
                progress.bar.position(),
                100,
                "a resumed run starts where it was"
            );
            progress.set_env_steps(250);
            progress.set_eval_success_rate(0.5);
            progress.set_version_lag(2.0);
            assert_eq!(progress.bar.position(), 250);
            assert_eq!(progress.bar.length(), (total > 0).then_some(total));
            assert_eq!(progress.bar.message(), "eval 50% | lag 2.0");
            progress.finish();
        }
    }
}
