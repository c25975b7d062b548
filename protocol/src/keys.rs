//! Key expressions: every topic of a run lives under `csr/<run-id>/`.
//!
//! | key | message | who puts | who listens |
//! |---|---|---|---|
//! | `csr/<run>/episodes/<actor>` | [`EpisodeChunk`](crate::EpisodeChunk) | actor | learner |
//! | `csr/<run>/bundle` | [`Bundle`](crate::Bundle) | learner | actors |
//! | `csr/<run>/hello/<actor>` | [`Hello`](crate::Hello) as a query, answered with the latest bundle | actor | learner |
//! | `csr/<run>/alive/actor/<actor>` | liveliness token | actor | learner |
//! | `csr/<run>/stats/<actor>` | [`ActorStats`](crate::ActorStats) | actor | learner |
//! | `csr/<run>/credit/<actor>` | [`Credit`](crate::Credit) | learner | actor |
//! | `csr/<run>/eval/request` | [`EvalRequest`](crate::EvalRequest) | learner | actors |
//! | `csr/<run>/eval/result/<actor>` | [`EvalResult`](crate::EvalResult) | actor | learner |
//! | `csr/<run>/control` | [`Control`](crate::Control) | learner (or `csr stop`) | everyone |
//!
//! Wildcard forms (`.../*`) are for the listening side.

use crate::error::ProtocolError;

/// Checks that `id` can be one chunk of a key expression, a metric key, a log field and a file
/// name: non-empty, at most 128 bytes, only ASCII letters, digits, `-`, `_` and `.` (an
/// allow-list, so no key-expression wildcard, CSV separator, quote or control character can
/// ever reach those).
pub fn validate_id(what: &'static str, id: &str) -> Result<(), ProtocolError> {
    let refuse = |reason: String| ProtocolError::BadId {
        what,
        id: id.to_owned(),
        reason,
    };
    if id.is_empty() {
        return Err(refuse("must not be empty".into()));
    }
    if id.len() > 128 {
        return Err(refuse(format!("{} bytes, at most 128 allowed", id.len())));
    }
    if let Some(c) = id
        .chars()
        .find(|c| !(c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.')))
    {
        return Err(refuse(format!("character {c:?} is not allowed")));
    }
    Ok(())
}

/// The key expressions of one run. Built once from a validated run id; the per-actor builders
/// validate the actor id.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Keys {
    prefix: String,
}

impl Keys {
    /// Keys of run `run_id`; refuses ids that [`validate_id`] refuses.
    pub fn new(run_id: &str) -> Result<Self, ProtocolError> {
        validate_id("run id", run_id)?;
        Ok(Keys {
            prefix: format!("csr/{run_id}"),
        })
    }

    fn per_actor(&self, topic: &str, actor_id: &str) -> Result<String, ProtocolError> {
        validate_id("actor id", actor_id)?;
        Ok(format!("{}/{topic}/{actor_id}", self.prefix))
    }

    fn all(&self, topic: &str) -> String {
        format!("{}/{topic}/*", self.prefix)
    }

    /// `csr/<run>/episodes/<actor>`: the actor's episode chunks.
    pub fn episodes(&self, actor_id: &str) -> Result<String, ProtocolError> {
        self.per_actor("episodes", actor_id)
    }

    /// `csr/<run>/episodes/*`: every actor's episode chunks.
    pub fn episodes_all(&self) -> String {
        self.all("episodes")
    }

    /// `csr/<run>/run`: the run's config and shapes (queryable, see [`crate::RunInfo`]).
    pub fn run(&self) -> String {
        format!("{}/run", self.prefix)
    }

    /// `csr/<run>/bundle`: policy bundles (put on every update).
    pub fn bundle(&self) -> String {
        format!("{}/bundle", self.prefix)
    }

    /// `csr/<run>/hello/<actor>`: the actor's hello, a query the learner answers with the
    /// latest bundle. On the actor's own key, so that access control holds an actor's hello
    /// to its id as it holds its episodes.
    pub fn hello(&self, actor_id: &str) -> Result<String, ProtocolError> {
        self.per_actor("hello", actor_id)
    }

    /// `csr/<run>/hello/*`: every actor's hello (the learner's queryable).
    pub fn hello_all(&self) -> String {
        self.all("hello")
    }

    /// `csr/<run>/alive/actor/<actor>`: the actor's liveliness token.
    pub fn alive(&self, actor_id: &str) -> Result<String, ProtocolError> {
        self.per_actor("alive/actor", actor_id)
    }

    /// `csr/<run>/alive/learner`: the learner's liveliness token.
    pub fn learner_alive(&self) -> String {
        format!("{}/alive/learner", self.prefix)
    }

    /// `csr/<run>/alive/actor/*`: every actor's liveliness token.
    pub fn alive_all(&self) -> String {
        self.all("alive/actor")
    }

    /// `csr/<run>/stats/<actor>`: the actor's periodic stats.
    pub fn stats(&self, actor_id: &str) -> Result<String, ProtocolError> {
        self.per_actor("stats", actor_id)
    }

    /// `csr/<run>/stats/*`: every actor's stats.
    pub fn stats_all(&self) -> String {
        self.all("stats")
    }

    /// `csr/<run>/credit/<actor>`: the learner's env-step credit for one actor.
    pub fn credit(&self, actor_id: &str) -> Result<String, ProtocolError> {
        self.per_actor("credit", actor_id)
    }

    /// `csr/<run>/eval/request`: evaluation requests to all actors.
    pub fn eval_request(&self) -> String {
        format!("{}/eval/request", self.prefix)
    }

    /// `csr/<run>/eval/result/<actor>`: one actor's evaluation results.
    pub fn eval_result(&self, actor_id: &str) -> Result<String, ProtocolError> {
        self.per_actor("eval/result", actor_id)
    }

    /// `csr/<run>/eval/result/*`: every actor's evaluation results.
    pub fn eval_result_all(&self) -> String {
        self.all("eval/result")
    }

    /// `csr/<run>/control`: run-wide commands ([`Control::Stop`](crate::Control::Stop)).
    pub fn control(&self) -> String {
        format!("{}/control", self.prefix)
    }

    /// The actor id at the end of a per-actor key of this run under `topic` (e.g. the key of a
    /// liveliness sample), or `None` if `key` is not such a key.
    pub fn actor_of<'k>(&self, topic: &str, key: &'k str) -> Option<&'k str> {
        let rest = key.strip_prefix(self.prefix.as_str())?.strip_prefix('/')?;
        let id = rest.strip_prefix(topic)?.strip_prefix('/')?;
        validate_id("actor id", id).ok().map(|()| id)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builds_keys_under_the_run() {
        let keys = Keys::new("run-1").unwrap();
        assert_eq!(keys.episodes("a0").unwrap(), "csr/run-1/episodes/a0");
        assert_eq!(keys.episodes_all(), "csr/run-1/episodes/*");
        assert_eq!(keys.bundle(), "csr/run-1/bundle");
        assert_eq!(keys.hello("a0").unwrap(), "csr/run-1/hello/a0");
        assert_eq!(keys.hello_all(), "csr/run-1/hello/*");
        assert_eq!(keys.alive("a0").unwrap(), "csr/run-1/alive/actor/a0");
        assert_eq!(keys.alive_all(), "csr/run-1/alive/actor/*");
        assert_eq!(keys.eval_result("a0").unwrap(), "csr/run-1/eval/result/a0");
        assert_eq!(keys.credit("a0").unwrap(), "csr/run-1/credit/a0");
        assert_eq!(keys.control(), "csr/run-1/control");
    }

    #[test]
    fn rejects_bad_ids_naming_them() {
        for bad in [
            "", "a/b", "a*", "$x", "q?", "h#", "a b", "tab\t", "a,b", "q\"", "é", "a\nb",
        ] {
            let err = Keys::new(bad).unwrap_err();
            assert!(
                matches!(err, ProtocolError::BadId { what: "run id", .. }),
                "{bad:?}: {err}"
            );
        }
        let keys = Keys::new("r").unwrap();
        let err = keys.episodes("a/1").unwrap_err();
        assert!(err.to_string().contains("actor id \"a/1\""), "{err}");
        assert!(keys.stats(&"x".repeat(129)).is_err());
        let err = keys.stats("a,b").unwrap_err();
        assert!(err.to_string().contains("','"), "{err}");
        for good in ["actor-0", "host_1.lab", "A9"] {
            keys.episodes(good).unwrap();
        }
    }

    #[test]
    fn recovers_actor_ids_from_keys() {
        let keys = Keys::new("r").unwrap();
        let key = keys.alive("actor-3").unwrap();
        assert_eq!(keys.actor_of("alive/actor", &key), Some("actor-3"));
        assert_eq!(
            keys.actor_of("alive/actor", "csr/other/alive/actor/a"),
            None
        );
        assert_eq!(keys.actor_of("stats", &key), None);
    }
}
