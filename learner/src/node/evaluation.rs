//! The evaluation schedule (section V-B): every `learner.eval_every_steps` env steps the
//! deterministic policies are run for `learner.eval_episodes` episodes, split over the actors
//! asked; the evaluation is settled when every asked actor has answered (or left), or after
//! `learner.eval_timeout_seconds` with the episodes that came.

use std::collections::HashSet;
use std::time::Instant;

use csr_config::LearnerConfig;
use csr_protocol::{EvalRequest, EvalResult};

/// An evaluation waiting for its results.
#[derive(Debug)]
struct Pending {
    id: u64,
    env_step: u64,
    /// Actors asked that have not answered yet (an actor that leaves is struck off).
    waiting: HashSet<String>,
    successes: u32,
    episodes: u32,
    returns: Vec<f32>,
    asked: Instant,
}

/// A finished evaluation, recorded at the env step it was asked at.
#[derive(Debug, Clone, PartialEq)]
pub struct Evaluated {
    /// The env step it was asked at.
    pub env_step: u64,
    /// Its episodes.
    pub episodes: u32,
    /// The share of them that succeeded.
    pub success_rate: f64,
    /// Their mean return.
    pub mean_return: f64,
}

/// What [`Evaluations::settle`] found.
#[derive(Debug, PartialEq)]
pub enum Settled {
    /// No evaluation is out, or the one out is still within its time.
    Open,
    /// The evaluation out is finished.
    Recorded(Evaluated),
    /// The evaluation out got no episode at all (its actors left, or it timed out).
    Dropped {
        /// Its request id.
        id: u64,
    },
}

/// The evaluation out, if any, and when the next is due.
#[derive(Debug)]
pub struct Evaluations {
    every_steps: u64,
    episodes: usize,
    timeout_seconds: f64,
    next_due: u64,
    last_id: u64,
    pending: Option<Pending>,
}

impl Evaluations {
    /// The schedule of `learner`, for a run at env step `steps`.
    pub fn new(learner: &LearnerConfig, steps: u64) -> Self {
        Self {
            every_steps: learner.eval_every_steps,
            episodes: learner.eval_episodes,
            timeout_seconds: learner.eval_timeout_seconds,
            next_due: (steps / learner.eval_every_steps + 1) * learner.eval_every_steps,
            last_id: 0,
            pending: None,
        }
    }

    /// Whether an evaluation is out.
    pub fn is_pending(&self) -> bool {
        self.pending.is_some()
    }

    /// Whether an evaluation is due at `step`: none is out and the schedule has reached it.
    pub fn is_due(&self, step: u64) -> bool {
        self.pending.is_none() && step >= self.next_due
    }

    /// The request of an evaluation due at `step` (none out, the schedule reached) on the
    /// policies of `version`, split over `evaluators`; `None` when none is due or no actor can
    /// take it.
    pub fn ask(
        &mut self,
        step: u64,
        version: u64,
        evaluators: HashSet<String>,
    ) -> Option<EvalRequest> {
        if !self.is_due(step) || evaluators.is_empty() {
            return None;
        }
        self.last_id += 1;
        let request = EvalRequest {
            id: self.last_id,
            policy_version: version,
            episodes: self.episodes.div_ceil(evaluators.len()) as u32,
            goal: None,
        };
        self.pending = Some(Pending {
            id: self.last_id,
            env_step: step,
            waiting: evaluators,
            successes: 0,
            episodes: 0,
            returns: Vec::new(),
            asked: Instant::now(),
        });
        while self.next_due <= step {
            self.next_due += self.every_steps;
        }
        Some(request)
    }

    /// Counts `result`: one answer per asked actor to the evaluation out; anything else is
    /// not counted.
    pub fn answer(&mut self, result: EvalResult) {
        if let Some(eval) = self.pending.as_mut().filter(|e| e.id == result.request_id)
            && eval.waiting.remove(&result.actor_id)
        {
            eval.successes += result.successes;
            eval.episodes += result.episodes;
            eval.returns.extend(result.returns);
        }
    }

    /// Strikes `actor` off the evaluation out (it left, or restarted and never saw the
    /// request).
    pub fn strike(&mut self, actor: &str) {
        if let Some(eval) = self.pending.as_mut() {
            eval.waiting.remove(actor);
        }
    }

    /// Settles the evaluation out when it is answered or past its time; returns the asked
    /// actors that did not answer in time (once, as it expires).
    pub fn settle(&mut self) -> (Settled, Vec<String>) {
        let Some(eval) = &self.pending else {
            return (Settled::Open, Vec::new());
        };
        let answered = eval.waiting.is_empty() && eval.episodes > 0;
        let expired = eval.asked.elapsed().as_secs_f64() > self.timeout_seconds;
        let late: Vec<String> = match expired {
            true => eval.waiting.iter().cloned().collect(),
            false => Vec::new(),
        };
        let settled = if answered || (expired && eval.episodes > 0) {
            let mean_return = eval.returns.iter().sum::<f32>() / eval.returns.len() as f32;
            Settled::Recorded(Evaluated {
                env_step: eval.env_step,
                episodes: eval.episodes,
                success_rate: f64::from(eval.successes) / f64::from(eval.episodes),
                mean_return: f64::from(mean_return),
            })
        } else if expired || (eval.waiting.is_empty() && eval.episodes == 0) {
            Settled::Dropped { id: eval.id }
        } else {
            Settled::Open
        };
        if settled != Settled::Open {
            self.pending = None;
        }
        (settled, late)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn result(actor: &str, request_id: u64, successes: u32) -> EvalResult {
        EvalResult {
            actor_id: actor.into(),
            request_id,
            policy_version: 0,
            episodes: 2,
            successes,
            returns: vec![1.0, 3.0],
        }
    }

    #[test]
    fn an_evaluation_is_asked_at_its_step_split_over_the_actors_and_recorded_once_all_answered() {
        let learner = LearnerConfig {
            eval_every_steps: 1000,
            eval_episodes: 4,
            ..LearnerConfig::default()
        };
        let mut evals = Evaluations::new(&learner, 0);
        let both = HashSet::from(["a0".to_string(), "a1".to_string()]);
        assert_eq!(evals.ask(999, 3, both.clone()), None, "not due");
        let request = evals.ask(1200, 3, both.clone()).unwrap();
        assert_eq!((request.episodes, request.policy_version), (2, 3));
        assert_eq!(evals.ask(2500, 3, both.clone()), None, "one out at a time");
        evals.answer(result("a0", request.id, 2));
        evals.answer(result("a0", request.id, 2));
        evals.answer(result("a9", request.id, 2));
        assert_eq!(evals.settle().0, Settled::Open, "a1 has not answered");
        evals.answer(result("a1", request.id, 0));
        let (settled, late) = evals.settle();
        let expected = Evaluated {
            env_step: 1200,
            episodes: 4,
            success_rate: 0.5,
            mean_return: 2.0,
        };
        assert_eq!(settled, Settled::Recorded(expected));
        assert!(late.is_empty());
        assert!(!evals.is_pending());
        assert!(evals.ask(1999, 3, both.clone()).is_none(), "next at 2000");
        assert!(evals.ask(2000, 3, both).is_some());
    }

    #[test]
    fn an_evaluation_past_its_time_is_recorded_with_what_came_and_names_the_late() {
        let learner = LearnerConfig {
            eval_every_steps: 1000,
            eval_episodes: 4,
            eval_timeout_seconds: 0.0,
            ..LearnerConfig::default()
        };
        let mut evals = Evaluations::new(&learner, 0);
        let both = HashSet::from(["a0".to_string(), "ghost".to_string()]);
        let request = evals.ask(1000, 0, both.clone()).unwrap();
        evals.answer(result("a0", request.id, 1));
        std::thread::sleep(std::time::Duration::from_millis(2));
        let (settled, late) = evals.settle();
        assert!(matches!(
            settled,
            Settled::Recorded(Evaluated { episodes: 2, .. })
        ));
        assert_eq!(late, ["ghost"]);
        let request = evals.ask(2000, 0, both).unwrap();
        evals.strike("a0");
        evals.strike("ghost");
        assert_eq!(evals.settle().0, Settled::Dropped { id: request.id });
    }
}
