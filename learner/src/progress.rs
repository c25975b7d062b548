//! Terminal progress of a run: env steps (of the total when known), steps per second, the last
//! evaluation success rate and the policy version lag.
//!
//! Drawn on stderr, and hidden when stderr is not a terminal (CI, logs redirected to a file).

use indicatif::{ProgressBar, ProgressStyle};

/// Template of the bar when the total is known.
const BAR_TEMPLATE: &str =
    "{elapsed_precise} [{wide_bar}] {human_pos}/{human_len} steps ({per_sec}, eta {eta}) {msg}";
/// Template of the spinner when the total is unknown.
const SPINNER_TEMPLATE: &str = "{spinner} {elapsed_precise} {human_pos} steps ({per_sec}) {msg}";

/// A progress bar (or a spinner when the run has no step limit).
#[derive(Debug)]
pub struct Progress {
    bar: ProgressBar,
    eval_success_rate: Option<f64>,
    version_lag: Option<f64>,
}

impl Progress {
    /// A bar to `total_env_steps`, or a spinner when it is 0 (no limit, as in
    /// `learner.total_env_steps`).
    pub fn new(total_env_steps: u64) -> Self {
        let (bar, template) = match total_env_steps {
            0 => (ProgressBar::new_spinner(), SPINNER_TEMPLATE),
            total => (ProgressBar::new(total), BAR_TEMPLATE),
        };
        let style = ProgressStyle::with_template(template).expect("valid progress template");
        bar.set_style(style.progress_chars("=> "));
        let progress = Self {
            bar,
            eval_success_rate: None,
            version_lag: None,
        };
        progress.redraw_message();
        progress
    }

    /// Sets the env steps received so far (all actors together).
    pub fn set_env_steps(&self, env_steps: u64) {
        self.bar.set_position(env_steps);
    }

    /// Sets the success rate of the last evaluation, in [0, 1].
    pub fn set_eval_success_rate(&mut self, rate: f64) {
        self.eval_success_rate = Some(rate);
        self.redraw_message();
    }

    /// Sets the policy version lag (mean over recent chunks, in versions).
    pub fn set_version_lag(&mut self, lag: f64) {
        self.version_lag = Some(lag);
        self.redraw_message();
    }

    /// Removes the bar from the terminal, e.g. before the final summary is printed.
    pub fn finish(&self) {
        self.bar.finish_and_clear();
    }

    fn redraw_message(&self) {
        self.bar
            .set_message(status_message(self.eval_success_rate, self.version_lag));
    }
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
    fn message_shows_what_is_known() {
        assert_eq!(status_message(None, None), "eval - | lag -");
        assert_eq!(status_message(Some(0.4), Some(1.25)), "eval 40% | lag 1.2");
    }

    #[test]
    fn bar_and_spinner_track_steps() {
        for total in [0, 1_000] {
            let mut progress = Progress::new(total);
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
