//! The low-level segment a high-level transition covers, kept in the high-level replay's
//! `extra` column when something must look at it again at sample time: HIRO's off-policy
//! correction ([`crate::off_policy_correction`]) and the recomputed intrinsic reward
//! ([`crate::intrinsic`]).

/// Layout of one high-level transition's low-level segment in the replay's `extra` column:
/// `[k | s_t .. s_{t+H-1} | a_t .. a_{t+H-1}]`, zero-padded after the segment's `k <= H` steps.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Segment {
    /// The subgoal interval H: the longest segment.
    pub interval: usize,
    /// Width of a low-level state.
    pub obs_dim: usize,
    /// Width of a low-level action.
    pub action_dim: usize,
}

impl Segment {
    /// Numbers per packed segment (the high-level replay's `extra_dim`).
    pub fn width(&self) -> usize {
        1 + self.interval * (self.obs_dim + self.action_dim)
    }

    /// Packs the `k = actions.len() / action_dim` steps of a segment into `out` (cleared first).
    ///
    /// # Panics
    /// If `states` and `actions` do not hold the same number of steps, or more than H.
    pub fn pack(&self, states: &[f32], actions: &[f32], out: &mut Vec<f32>) {
        let k = actions.len() / self.action_dim;
        assert_eq!(states.len(), k * self.obs_dim, "one state per action");
        assert!(
            k <= self.interval,
            "a segment of {k} steps is longer than H"
        );
        out.clear();
        out.push(k as f32);
        out.extend_from_slice(states);
        out.resize(1 + self.interval * self.obs_dim, 0.0);
        out.extend_from_slice(actions);
        out.resize(self.width(), 0.0);
    }

    /// `(k, states, actions)` of a packed segment; the slices hold all H (padded) steps.
    pub fn unpack<'a>(&self, packed: &'a [f32]) -> (usize, &'a [f32], &'a [f32]) {
        let (states, actions) = packed[1..].split_at(self.interval * self.obs_dim);
        (packed[0] as usize, states, actions)
    }
}
