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
/// `replay/low_size`.
pub const REPLAY_LOW_SIZE: &str = "replay/low_size";
/// `replay/high_size`.
pub const REPLAY_HIGH_SIZE: &str = "replay/high_size";
/// `transport/rejected_messages`.
pub const REJECTED_MESSAGES: &str = "transport/rejected_messages";
/// `transport/dropped_steps`.
pub const DROPPED_STEPS: &str = "transport/dropped_steps";

/// `losses/<term>`, e.g. `loss("low_qf1_loss")`.
pub fn loss(term: &str) -> String {
    format!("losses/{term}")
}

/// `diagnostics/<term>`, e.g. `diagnostic("subgoal_reach_rate")` ([`crate::diagnostics`]).
pub fn diagnostic(term: &str) -> String {
    format!("diagnostics/{term}")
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
    }
}
