//! Metric keys, as constants and builders; the [`metrics`](super) module docs give each one's
//! meaning.

use std::fmt::Display;

/// `charts/SPS`.
pub const SPS: &str = "charts/SPS";
/// `charts/episodic_return`.
pub const EPISODIC_RETURN: &str = "charts/episodic_return";
/// `charts/episodic_length`.
pub const EPISODIC_LENGTH: &str = "charts/episodic_length";
/// `charts/success_rate`.
pub const SUCCESS_RATE: &str = "charts/success_rate";
/// `charts/episode_success`.
pub const EPISODE_SUCCESS: &str = "charts/episode_success";
/// `charts/intrinsic_reward`.
pub const INTRINSIC_REWARD: &str = "charts/intrinsic_reward";
/// `eval/success_rate`.
pub const EVAL_SUCCESS_RATE: &str = "eval/success_rate";
/// `eval/episodic_return`.
pub const EVAL_EPISODIC_RETURN: &str = "eval/episodic_return";
/// `learner/updates_per_second`.
pub const UPDATES_PER_SECOND: &str = "learner/updates_per_second";
/// `learner/policy_version`.
pub const POLICY_VERSION: &str = "learner/policy_version";
/// `learner/version_lag_min`.
pub const VERSION_LAG_MIN: &str = "learner/version_lag_min";
/// `learner/version_lag_avg`.
pub const VERSION_LAG_AVG: &str = "learner/version_lag_avg";
/// `learner/version_lag_max`.
pub const VERSION_LAG_MAX: &str = "learner/version_lag_max";
/// `learner/updates_owed`.
pub const UPDATES_OWED: &str = "learner/updates_owed";
/// `learner/throttling`.
pub const THROTTLING: &str = "learner/throttling";
/// `learner/checkpoint_megabytes`.
pub const CHECKPOINT_MEGABYTES: &str = "learner/checkpoint_megabytes";
/// `learner/checkpoint_seconds`.
pub const CHECKPOINT_SECONDS: &str = "learner/checkpoint_seconds";
/// `learner/checkpoint_serialise_seconds`.
pub const CHECKPOINT_SERIALISE_SECONDS: &str = "learner/checkpoint_serialise_seconds";
/// Update rounds with a NaN or infinite loss, rolled back to the last good learned state
/// (`agent/src/rollback.rs`), counted over the run (this process).
pub const ROLLED_BACK_ROUNDS: &str = "learner/rolled_back_rounds";
/// `replay/low_size`.
pub const REPLAY_LOW_SIZE: &str = "replay/low_size";
/// `replay/high_size`.
pub const REPLAY_HIGH_SIZE: &str = "replay/high_size";
/// `transport/rejected_messages`.
pub const REJECTED_MESSAGES: &str = "transport/rejected_messages";
/// `transport/dropped_steps`.
pub const DROPPED_STEPS: &str = "transport/dropped_steps";

/// Whether a metric depends on the wall clock or on when messages happen to arrive:
/// throughput, timings, checkpoint sizes (checkpoints are also taken by minutes) and the
/// actors' own reports. A lockstep run (`csr train --lockstep`) repeats every other metric bit
/// for bit.
pub fn is_wall_clock(key: &str) -> bool {
    const KEYS: [&str; 5] = [
        SPS,
        UPDATES_PER_SECOND,
        CHECKPOINT_MEGABYTES,
        CHECKPOINT_SECONDS,
        CHECKPOINT_SERIALISE_SECONDS,
    ];
    KEYS.contains(&key) || key.starts_with("actor/")
}

/// `losses/<term>`, e.g. `loss("low_qf1_loss")`.
pub fn loss(term: &str) -> String {
    format!("losses/{term}")
}

/// `diagnostics/<term>`, e.g. `diagnostic("subgoal_reach_rate")` ([`csr_agent::diagnostics`]).
pub fn diagnostic(term: &str) -> String {
    format!("diagnostics/{term}")
}

/// `diagnostics/train_success_goal_<cells>_cells`: training success of the episodes whose goal
/// lies `cells` cells from the start along the maze ([`csr_agent::diagnostics::MazeProbe`]).
pub fn train_success_by_goal_distance(cells: usize) -> String {
    diagnostic(&format!("train_success_goal_{cells}_cells"))
}

/// `actor/<id>/steps_per_second`.
pub fn actor_steps_per_second(actor: impl Display) -> String {
    actor_metric(actor, "steps_per_second")
}

/// `actor/<id>/<name>`, e.g. `actor_metric("actor-0", "policy_version")`.
pub fn actor_metric(actor: impl Display, name: &str) -> String {
    format!("actor/{actor}/{name}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builders_follow_the_naming_scheme() {
        assert_eq!(loss("rnd_loss"), "losses/rnd_loss");
        assert_eq!(actor_steps_per_second(3), "actor/3/steps_per_second");
        assert_eq!(
            train_success_by_goal_distance(6),
            "diagnostics/train_success_goal_6_cells"
        );
    }

    #[test]
    fn wall_clock_metrics_are_the_timings_and_the_actors_reports() {
        for key in [SPS, CHECKPOINT_SECONDS, &actor_steps_per_second("a0")] {
            assert!(is_wall_clock(key), "{key}");
        }
        for key in [
            SUCCESS_RATE,
            EVAL_SUCCESS_RATE,
            &loss("repr_loss"),
            POLICY_VERSION,
        ] {
            assert!(!is_wall_clock(key), "{key}");
        }
    }
}
