//! What the learner does with an update round whose loss came out NaN or infinite: it puts
//! back the last learned state known to train well, drops the round (no weights of it are
//! broadcast or checkpointed), counts it and goes on; after `learner.max_non_finite_rounds`
//! such rounds with no good state in between, it stops.
//!
//! "Known to train well" is one step behind: the state after a finite round may already hold
//! the weights that make the next loss NaN (a step can blow up after a finite loss), so a
//! snapshot, taken every [`SNAPSHOT_EVERY_ROUNDS`] finite rounds in a row, becomes the one to
//! go back to only once the round after it is finite too. A run whose every round from the
//! good state blows up again (a learning rate far too large) therefore stops after the
//! configured number of rollbacks instead of alternating between a good round and a bad one.

/// Finite rounds in a row after which the learned state is taken as the next one to go back
/// to: a rollback loses at most this many rounds of updates, at the cost of serialising the
/// networks and optimisers once per this many rounds.
pub const SNAPSHOT_EVERY_ROUNDS: u32 = 10;

/// The last good learned state `S` and the count of rounds rolled back to it.
#[derive(Debug)]
pub struct RollbackGuard<S> {
    good: S,
    /// Taken after a finite round; good once the next round is finite too.
    candidate: Option<S>,
    finite_in_a_row: u32,
    /// Rounds rolled back since the good state was last renewed.
    failures: u32,
    max_failures: u32,
    rolled_back: u64,
}

impl<S> RollbackGuard<S> {
    /// A guard whose good state is `initial` (the state a run starts or resumes from), that
    /// stops at the `max_failures`-th rollback without a good state renewed between.
    pub fn new(initial: S, max_failures: u32) -> Self {
        Self {
            good: initial,
            candidate: None,
            finite_in_a_row: 0,
            failures: 0,
            max_failures,
            rolled_back: 0,
        }
    }

    /// After a round whose losses were all finite: the candidate (if any) becomes the good
    /// state, and every [`SNAPSHOT_EVERY_ROUNDS`]-th finite round in a row `take`s a new one.
    pub fn finite_round<E>(&mut self, take: impl FnOnce() -> Result<S, E>) -> Result<(), E> {
        if let Some(candidate) = self.candidate.take() {
            self.good = candidate;
            self.failures = 0;
        }
        self.finite_in_a_row += 1;
        if self.finite_in_a_row.is_multiple_of(SNAPSHOT_EVERY_ROUNDS) {
            self.candidate = Some(take()?);
        }
        Ok(())
    }

    /// After a round with a non-finite loss: the state to go back to, or `None` when this is
    /// the `max_failures`-th such round since the good state was renewed (the run stops).
    pub fn non_finite_round(&mut self) -> Option<&S> {
        self.candidate = None;
        self.finite_in_a_row = 0;
        self.failures += 1;
        self.rolled_back += 1;
        (self.failures < self.max_failures).then_some(&self.good)
    }

    /// Rounds rolled back since the good state was last renewed.
    pub fn failures(&self) -> u32 {
        self.failures
    }

    /// Rounds rolled back over the whole run (this process).
    pub fn rolled_back(&self) -> u64 {
        self.rolled_back
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Runs `rounds` ("f" finite, "n" not) through a guard whose states are the round numbers
    /// at which they were taken (0: the initial one); returns what each "n" went back to.
    fn replay(rounds: &str, max_failures: u32) -> Vec<Option<u32>> {
        let mut guard = RollbackGuard::new(0, max_failures);
        let mut back_to = Vec::new();
        for (i, round) in rounds.chars().enumerate() {
            match round {
                'f' => guard.finite_round(|| Ok::<_, ()>(i as u32 + 1)).unwrap(),
                _ => back_to.push(guard.non_finite_round().copied()),
            }
        }
        back_to
    }

    #[test]
    fn a_snapshot_is_gone_back_to_only_once_the_round_after_it_was_finite() {
        let ten = "f".repeat(SNAPSHOT_EVERY_ROUNDS as usize);
        // The 10th finite round's snapshot, then a NaN at once: back to the initial state.
        assert_eq!(replay(&format!("{ten}n"), 3), [Some(0)]);
        // One more finite round makes it good: back to round 10's state.
        assert_eq!(replay(&format!("{ten}fn"), 3), [Some(10)]);
    }

    #[test]
    fn rollbacks_without_a_good_state_between_stop_the_run_and_a_renewed_one_resets_them() {
        // A blow-up from every good state: finite, then NaN, again and again.
        assert_eq!(replay("fnfnfn", 3), [Some(0), Some(0), None]);
        // A one-off NaN, then a long good stretch: the count starts again.
        let good = "f".repeat(SNAPSHOT_EVERY_ROUNDS as usize + 1);
        let back_to = replay(&format!("nn{good}nn"), 3);
        assert_eq!(back_to, [Some(0), Some(0), Some(12), Some(12)]);
    }
}
