//! The messages on the wire and their invariants.
//!
//! Numbers that go into networks are `f32`; weights are opaque bytes (burnpack records produced
//! by `csr-agent`), which this crate never interprets.

use serde::{Deserialize, Serialize};

use crate::error::ProtocolError;

/// One byte in the header that names the message type, so that a receiver refuses a message
/// sent on the wrong key before decoding its body.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[repr(u8)]
pub enum MessageKind {
    /// [`Hello`].
    Hello = 1,
    /// [`EpisodeChunk`].
    EpisodeChunk = 2,
    /// [`Bundle`].
    Bundle = 3,
    /// [`ActorStats`].
    ActorStats = 4,
    /// [`Credit`].
    Credit = 5,
    /// [`EvalRequest`].
    EvalRequest = 6,
    /// [`EvalResult`].
    EvalResult = 7,
    /// [`Control`].
    Control = 8,
    /// [`crate::RunInfo`].
    RunInfo = 9,
}

/// A message type that travels through [`crate::Codec`].
pub trait WireMessage: Serialize + for<'de> Deserialize<'de> {
    /// The kind byte written in the header.
    const KIND: MessageKind;

    /// Checks the decoded message against the receiver's shapes and the type's invariants.
    /// Receivers call it (through [`crate::Codec::decode_valid`]) on everything they accept.
    fn validate(&self, shapes: &Shapes) -> Result<(), ProtocolError>;

    /// The actor id a per-actor message names, which must be the last chunk of the key it
    /// arrives on (`episodes/<id>`, `stats/<id>`, `credit/<id>`, `eval/result/<id>`,
    /// `hello/<id>`), so that
    /// one peer cannot speak for another on its own key; `None` for run-wide messages.
    fn keyed_actor(&self) -> Option<&str> {
        None
    }
}

/// The task and model shapes both sides must agree on; carried by every [`Hello`] and
/// [`Bundle`].
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shapes {
    /// Task name, e.g. `"antmaze-u"`.
    pub task: String,
    /// Length of one observation `s_t`.
    pub obs_dim: usize,
    /// Length of one low-level action `a_t`.
    pub action_dim: usize,
    /// Length of the episode goal `g`.
    pub goal_dim: usize,
    /// Length of a subgoal: the causal dimension of `phi_c` (2 in the paper); 0 for the flat
    /// SAC, whose chunks carry no subgoals and no high-level decisions.
    pub subgoal_dim: usize,
}

impl Shapes {
    /// Refuses `found` (a peer's shapes) unless it equals `self`, naming the first field that
    /// differs.
    pub fn check(&self, found: &Shapes) -> Result<(), ProtocolError> {
        let mismatch = |field, expected: &dyn ToString, found: &dyn ToString| {
            Err(ProtocolError::ShapeMismatch {
                field,
                expected: expected.to_string(),
                found: found.to_string(),
            })
        };
        if self.task != found.task {
            return mismatch("task", &self.task, &found.task);
        }
        let dims = [
            ("obs_dim", self.obs_dim, found.obs_dim),
            ("action_dim", self.action_dim, found.action_dim),
            ("goal_dim", self.goal_dim, found.goal_dim),
            ("subgoal_dim", self.subgoal_dim, found.subgoal_dim),
        ];
        for (field, mine, theirs) in dims {
            if mine != theirs {
                return mismatch(field, &mine, &theirs);
            }
        }
        Ok(())
    }
}

/// Builds the [`ProtocolError::Invalid`] of message kind `K`.
fn invalid<K: WireMessage>(field: &'static str, reason: impl Into<String>) -> ProtocolError {
    ProtocolError::Invalid {
        kind: K::KIND,
        field,
        reason: reason.into(),
    }
}

/// Refuses `values` unless it holds `expected` numbers, all finite.
fn check_floats<K: WireMessage>(
    field: &'static str,
    values: &[f32],
    expected: usize,
    layout: &str,
) -> Result<(), ProtocolError> {
    if values.len() != expected {
        return Err(invalid::<K>(
            field,
            format!("length {}, expected {expected} ({layout})", values.len()),
        ));
    }
    match values.iter().position(|v| !v.is_finite()) {
        Some(i) => Err(invalid::<K>(
            field,
            format!("value {} at index {i} is not finite", values[i]),
        )),
        None => Ok(()),
    }
}

/// The first message of an actor: who it is and what shapes it was built for. Sent as the
/// payload of a query on the actor's own `hello/<id>` key
/// ([`crate::Node::fetch_latest_bundle`]), which the learner answers with the latest bundle; it
/// refuses actors whose version or shapes differ from its own, and a hello on another actor's
/// key.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Hello {
    /// [`crate::PROTOCOL_VERSION`] of the sender (repeated from the header for the log).
    pub protocol_version: u16,
    /// The actor's id (also the last chunk of its keys).
    pub actor_id: String,
    /// A random number chosen at every (re)join of the actor; [`Credit`]s name it so that an
    /// actor that restarted or joined again ignores credits meant for its previous instance.
    pub instance: u64,
    /// The shapes the actor was built for.
    pub shapes: Shapes,
    /// Host name, for the log.
    pub host: String,
    /// Process id, for the log.
    pub pid: u32,
}

impl WireMessage for Hello {
    const KIND: MessageKind = MessageKind::Hello;

    fn keyed_actor(&self) -> Option<&str> {
        Some(&self.actor_id)
    }

    fn validate(&self, shapes: &Shapes) -> Result<(), ProtocolError> {
        if self.protocol_version != crate::PROTOCOL_VERSION {
            return Err(ProtocolError::WrongVersion {
                found: self.protocol_version,
                expected: crate::PROTOCOL_VERSION,
            });
        }
        crate::keys::validate_id("actor id", &self.actor_id)?;
        shapes.check(&self.shapes)
    }
}

/// A decision of the high-level policy inside an [`EpisodeChunk`] (Algorithm 1, line 7).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HighLevelDecision {
    /// Episode step `t` at which the high level decided (`t ≡ 0 mod H`).
    pub step: u32,
    /// The high-level action as the high-level replay buffer stores it (`subgoal_dim` numbers):
    /// the subgoal chosen by `pi_h`, or by the method's exploration rule (CSR: the count-based
    /// rule of Eq. (13); HESS: a scored candidate).
    pub action: Vec<f32>,
    /// Whether the exploration rule chose it (with its probability) instead of `pi_h`.
    pub by_count: bool,
    /// The candidate the exploration rule aimed from (HESS: the bundle's candidate point
    /// before its outward push, `subgoal_dim` numbers), so the learner can charge a missed
    /// subgoal to that candidate's cell; empty for `pi_h`'s subgoals and for CSR's rule.
    pub candidate: Vec<f32>,
}

/// A run of consecutive steps of one episode, from one actor.
///
/// Layout (`n` = steps in this chunk = `rewards.len()`, at least 1): `observations` holds the
/// `n + 1` states `s_first_step ..= s_{first_step + n}` (each step's `s_t` plus the chunk's
/// final `s_{t+1}`), so a chunk is self-contained and the next chunk repeats its first state;
/// `actions`, `subgoals` hold `n` rows; `rewards`, `intrinsic_rewards` hold `n` numbers. All
/// rows are flattened row-major. An episode is chunks `0, 1, ...` with the last one flagged
/// `last`; `terminated` and `truncated` may be set only there, and `success` reports "goal
/// reached so far" (the episode's outcome in the last chunk).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeChunk {
    /// The sending actor.
    pub actor_id: String,
    /// The [`Hello::instance`] the actor had when the episode began: the learner takes chunks
    /// of the instance it holds for the actor and refuses those of one it no longer holds
    /// (late chunks of a session the actor has left), so they are never counted to the next.
    pub instance: u64,
    /// Per-actor episode counter, from 0.
    pub episode_id: u64,
    /// Position of this chunk in the episode, from 0.
    pub chunk_index: u32,
    /// Whether this is the episode's last chunk.
    pub last: bool,
    /// [`Bundle::version`] of the policies that produced these steps.
    pub policy_version: u64,
    /// Seed the environment was reset with.
    pub seed: u64,
    /// Episode step index of this chunk's first step.
    pub first_step: u32,
    /// The episode goal `g` (`goal_dim` numbers).
    pub goal: Vec<f32>,
    /// `(n + 1) * obs_dim` numbers: states `s_t` for the chunk's steps plus the final `s_{t+1}`.
    pub observations: Vec<f32>,
    /// `n * action_dim` numbers: the low-level actions `a_t`.
    pub actions: Vec<f32>,
    /// `n` external rewards `r_t`.
    pub rewards: Vec<f32>,
    /// `n` intrinsic rewards `r_{t,int}` (Eq. 11), kept apart from `rewards`.
    pub intrinsic_rewards: Vec<f32>,
    /// `n * subgoal_dim` numbers: the subgoal `sg_t` the low level saw at each step.
    pub subgoals: Vec<f32>,
    /// The high-level decisions taken inside this chunk, in step order.
    pub high_level: Vec<HighLevelDecision>,
    /// Whether the goal has been reached (in this episode, up to this chunk's end).
    pub success: bool,
    /// The episode ended in a terminal state (only in the last chunk).
    pub terminated: bool,
    /// The episode hit its time limit (only in the last chunk).
    pub truncated: bool,
}

impl EpisodeChunk {
    /// Number of steps (transitions) in this chunk.
    pub fn steps(&self) -> usize {
        self.rewards.len()
    }
}

impl WireMessage for EpisodeChunk {
    const KIND: MessageKind = MessageKind::EpisodeChunk;

    fn keyed_actor(&self) -> Option<&str> {
        Some(&self.actor_id)
    }

    fn validate(&self, shapes: &Shapes) -> Result<(), ProtocolError> {
        type K = EpisodeChunk;
        crate::keys::validate_id("actor id", &self.actor_id)?;
        let n = self.steps();
        if n == 0 {
            return Err(invalid::<K>("rewards", "a chunk needs at least one step"));
        }
        check_floats::<K>("goal", &self.goal, shapes.goal_dim, "goal_dim")?;
        check_floats::<K>(
            "observations",
            &self.observations,
            (n + 1) * shapes.obs_dim,
            &format!("(steps {n} + 1) × obs_dim {}", shapes.obs_dim),
        )?;
        let rows = |dim: usize, name: &str| format!("steps {n} × {name} {dim}");
        let action_layout = rows(shapes.action_dim, "action_dim");
        check_floats::<K>(
            "actions",
            &self.actions,
            n * shapes.action_dim,
            &action_layout,
        )?;
        check_floats::<K>("rewards", &self.rewards, n, "steps")?;
        check_floats::<K>("intrinsic_rewards", &self.intrinsic_rewards, n, "steps")?;
        let subgoal_layout = rows(shapes.subgoal_dim, "subgoal_dim");
        check_floats::<K>(
            "subgoals",
            &self.subgoals,
            n * shapes.subgoal_dim,
            &subgoal_layout,
        )?;
        let first = u64::from(self.first_step);
        let end = first + n as u64;
        let mut previous: Option<u32> = None;
        for decision in &self.high_level {
            let t = u64::from(decision.step);
            if t < first || t >= end || previous.is_some_and(|p| decision.step <= p) {
                return Err(invalid::<K>(
                    "high_level",
                    format!("step {t} is outside the chunk's steps {first}..{end} or out of order"),
                ));
            }
            previous = Some(decision.step);
            check_floats::<K>(
                "high_level.action",
                &decision.action,
                shapes.subgoal_dim,
                "subgoal_dim",
            )?;
            if !decision.candidate.is_empty() {
                check_floats::<K>(
                    "high_level.candidate",
                    &decision.candidate,
                    shapes.subgoal_dim,
                    "subgoal_dim (or none)",
                )?;
            }
        }
        if !self.last && (self.terminated || self.truncated) {
            return Err(invalid::<K>(
                "terminated",
                "terminated/truncated set on a chunk that is not the last",
            ));
        }
        Ok(())
    }
}

/// A snapshot of the visit-count grid `C` over the subgoal space (Eq. 13): cell
/// `floor(z / cell_size)` per dimension, sparse.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct CountSnapshot {
    /// Edge length of one cell in subgoal space.
    pub cell_size: f32,
    /// `cells × subgoal_dim` integer cell coordinates, flattened row-major.
    pub coords: Vec<i32>,
    /// Visit count of each cell (same order as `coords`); fractional after a decay.
    pub counts: Vec<f32>,
}

/// Everything an actor needs to act: the policy weights and exploration state of one learner
/// version. Broadcast on every update and served to late joiners.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Bundle {
    /// Policy version, increasing by one per update; stamped on the chunks it produces.
    pub version: u64,
    /// A number the learner process draws when it starts: a bundle of another instance (a
    /// restarted or resumed learner) replaces an actor's networks even when its version is
    /// lower than theirs.
    pub learner_instance: u64,
    /// The learner's shapes; actors refuse a bundle whose shapes differ from theirs.
    pub shapes: Shapes,
    /// The method that trained these networks (`csr`); an actor refuses another method's.
    pub method: String,
    /// The networks actors run, each under its own name (for CSR `low_actor`, `high_actor`,
    /// `causal_encoder`, `rnd_predictor`, `rnd_target`: `csr_agent::networks`).
    pub networks: Vec<NamedWeights>,
    /// The visit-count grid for count-based subgoal selection.
    pub counts: CountSnapshot,
    /// HESS's scored subgoal candidates (empty for every other method).
    pub candidates: SubgoalCandidates,
}

/// Points of the subgoal space an exploring high level may aim at, each with a score (lower
/// is more worth exploring), and the probability of exploring at a high-level decision: what
/// HESS's learner measures (novelty and potential of each explored cell) and its actors
/// choose from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct SubgoalCandidates {
    /// `candidates × subgoal_dim` points, row-major.
    pub points: Vec<f32>,
    /// One score per point, lower first to explore.
    pub scores: Vec<f32>,
    /// Probability that a high-level decision explores (picks a candidate) instead of asking
    /// `pi_h`.
    pub probability: f32,
    /// How much further from `phi(s)` than the chosen candidate the subgoal aims (0 before
    /// HESS's potential counts).
    pub push: f32,
}

/// The most candidates a bundle may carry.
pub const MAX_SUBGOAL_CANDIDATES: usize = 65_536;

/// One network's weights in a [`Bundle`], under the name its method gives it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NamedWeights {
    /// The network's name, unique within the bundle.
    pub name: String,
    /// Its weights (burnpack bytes).
    #[serde(with = "opaque")]
    pub bytes: Vec<u8>,
}

impl NamedWeights {
    /// `(name, bytes)` pairs as a bundle's network list, in their order.
    pub fn list<'a>(pairs: impl IntoIterator<Item = (&'a str, Vec<u8>)>) -> Vec<Self> {
        pairs
            .into_iter()
            .map(|(name, bytes)| Self {
                name: name.to_string(),
                bytes,
            })
            .collect()
    }
}

/// The longest method or network name a bundle may carry.
pub const MAX_NAME_LEN: usize = 64;

/// The most networks a bundle may carry.
pub const MAX_BUNDLE_NETWORKS: usize = 64;

impl Bundle {
    /// The weights of network `name`, if the bundle carries it.
    pub fn network(&self, name: &str) -> Option<&[u8]> {
        self.networks
            .iter()
            .find(|n| n.name == name)
            .map(|n| n.bytes.as_slice())
    }
}

/// Refuses an empty name, one longer than [`MAX_NAME_LEN`], or one with characters outside
/// `[a-z0-9_-]`.
fn check_name(field: &'static str, name: &str) -> Result<(), ProtocolError> {
    let allowed = |c: char| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_' || c == '-';
    if name.is_empty() || name.len() > MAX_NAME_LEN || !name.chars().all(allowed) {
        return Err(invalid::<Bundle>(
            field,
            format!("{name:?} is not 1-{MAX_NAME_LEN} characters of [a-z0-9_-]"),
        ));
    }
    Ok(())
}

impl WireMessage for Bundle {
    const KIND: MessageKind = MessageKind::Bundle;

    fn validate(&self, shapes: &Shapes) -> Result<(), ProtocolError> {
        type K = Bundle;
        shapes.check(&self.shapes)?;
        check_name("method", &self.method)?;
        if self.networks.len() > MAX_BUNDLE_NETWORKS {
            return Err(invalid::<K>(
                "networks",
                format!(
                    "{} networks, at most {MAX_BUNDLE_NETWORKS}",
                    self.networks.len()
                ),
            ));
        }
        for (i, network) in self.networks.iter().enumerate() {
            check_name("networks.name", &network.name)?;
            if self.networks[..i].iter().any(|n| n.name == network.name) {
                return Err(invalid::<K>(
                    "networks.name",
                    format!("{:?} appears more than once", network.name),
                ));
            }
        }
        let counts = &self.counts;
        if !(counts.cell_size.is_finite() && counts.cell_size > 0.0) {
            return Err(invalid::<K>(
                "counts.cell_size",
                format!("{} is not a positive finite number", counts.cell_size),
            ));
        }
        let candidates = &self.candidates;
        let n = candidates.scores.len();
        if n > MAX_SUBGOAL_CANDIDATES {
            return Err(invalid::<K>(
                "candidates.scores",
                format!("{n} candidates, at most {MAX_SUBGOAL_CANDIDATES}"),
            ));
        }
        check_floats::<K>("candidates.scores", &candidates.scores, n, "candidates")?;
        check_floats::<K>(
            "candidates.points",
            &candidates.points,
            n * shapes.subgoal_dim,
            &format!("candidates {n} × subgoal_dim {}", shapes.subgoal_dim),
        )?;
        if !(0.0..=1.0).contains(&candidates.probability) {
            return Err(invalid::<K>(
                "candidates.probability",
                format!("{} is not in [0, 1]", candidates.probability),
            ));
        }
        if !(candidates.push.is_finite() && candidates.push >= 0.0) {
            return Err(invalid::<K>(
                "candidates.push",
                format!("{} is not a finite number >= 0", candidates.push),
            ));
        }
        if counts.coords.len() != counts.counts.len() * shapes.subgoal_dim {
            return Err(invalid::<K>(
                "counts.coords",
                format!(
                    "length {}, expected {} (cells {} × subgoal_dim {})",
                    counts.coords.len(),
                    counts.counts.len() * shapes.subgoal_dim,
                    counts.counts.len(),
                    shapes.subgoal_dim
                ),
            ));
        }
        Ok(())
    }
}

/// Weights as one length-prefixed byte string (`serialize_bytes`): the same bytes on the wire
/// as a `Vec<u8>` sequence, but bincode copies them in one go instead of byte by byte.
mod opaque {
    use serde::de::{Deserializer, Error, Visitor};
    use serde::ser::Serializer;

    pub fn serialize<S: Serializer>(bytes: &[u8], serializer: S) -> Result<S::Ok, S::Error> {
        serializer.serialize_bytes(bytes)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(deserializer: D) -> Result<Vec<u8>, D::Error> {
        struct Bytes;
        impl<'de> Visitor<'de> for Bytes {
            type Value = Vec<u8>;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a byte string")
            }
            fn visit_byte_buf<E: Error>(self, v: Vec<u8>) -> Result<Vec<u8>, E> {
                Ok(v)
            }
            fn visit_bytes<E: Error>(self, v: &[u8]) -> Result<Vec<u8>, E> {
                Ok(v.to_vec())
            }
        }
        deserializer.deserialize_byte_buf(Bytes)
    }
}

/// Periodic stats of one actor, for the learner's log (`actor/...` metrics).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ActorStats {
    /// The reporting actor.
    pub actor_id: String,
    /// Env steps taken since the actor started.
    pub env_steps: u64,
    /// Episodes finished since the actor started.
    pub episodes: u64,
    /// Recent env steps per second.
    pub steps_per_second: f32,
    /// Policy version in use.
    pub policy_version: u64,
    /// Latest version announced by the learner minus the version in use.
    pub version_lag: u64,
    /// Seconds spent waiting for [`Credit`] (the learner lagging), since the actor started.
    pub throttled_seconds: f64,
    /// Messages this actor refused (bad bundles, credits, requests), since it started.
    pub rejected_messages: u64,
}

impl WireMessage for ActorStats {
    const KIND: MessageKind = MessageKind::ActorStats;

    fn keyed_actor(&self) -> Option<&str> {
        Some(&self.actor_id)
    }

    fn validate(&self, _shapes: &Shapes) -> Result<(), ProtocolError> {
        crate::keys::validate_id("actor id", &self.actor_id)?;
        let rates = [
            ("steps_per_second", f64::from(self.steps_per_second)),
            ("throttled_seconds", self.throttled_seconds),
        ];
        match rates.iter().find(|(_, v)| !(v.is_finite() && *v >= 0.0)) {
            Some((field, value)) => Err(invalid::<Self>(
                field,
                format!("{value} is not a finite number >= 0"),
            )),
            None => Ok(()),
        }
    }
}

/// The wire part of the learner's rate limiter: permission for one actor to take env steps.
///
/// `allowed_env_steps` is cumulative, counted from the actor instance's start: the actor may
/// start a new episode only while the env steps it has taken are below it, and waits otherwise
/// (counting `throttled_seconds`). The learner raises it as it does gradient updates (keeping
/// its configured ratio of updates to received env steps) and publishes it on every raise and
/// again every 200 ms; since each credit replaces the previous one, a lost or repeated credit
/// does no harm.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Credit {
    /// The actor the credit is for.
    pub actor_id: String,
    /// The [`Hello::instance`] it is for; other instances ignore it.
    pub instance: u64,
    /// Total env steps the actor instance may have taken before starting another episode.
    pub allowed_env_steps: u64,
    /// The bundle version the actor must hold before it starts the episode this credit
    /// allows: in lockstep mode (`csr learner --lockstep`) the learner's version after the
    /// round on the last episode it received, so that the next episode runs on those weights;
    /// 0 (any version) otherwise.
    pub policy_version: u64,
}

impl WireMessage for Credit {
    const KIND: MessageKind = MessageKind::Credit;

    fn keyed_actor(&self) -> Option<&str> {
        Some(&self.actor_id)
    }

    fn validate(&self, _shapes: &Shapes) -> Result<(), ProtocolError> {
        crate::keys::validate_id("actor id", &self.actor_id)
    }
}

/// A request to every actor to run evaluation episodes (no exploration, no training data).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvalRequest {
    /// Request id, echoed in the results.
    pub id: u64,
    /// Evaluate with this bundle version (actors wait until they have it).
    pub policy_version: u64,
    /// Episodes per actor.
    pub episodes: u32,
    /// Goal to evaluate on; `None` means the task's fixed evaluation goal.
    pub goal: Option<Vec<f32>>,
}

impl WireMessage for EvalRequest {
    const KIND: MessageKind = MessageKind::EvalRequest;

    fn validate(&self, shapes: &Shapes) -> Result<(), ProtocolError> {
        match &self.goal {
            Some(goal) => check_floats::<Self>("goal", goal, shapes.goal_dim, "goal_dim"),
            None => Ok(()),
        }
    }
}

/// One actor's answer to an [`EvalRequest`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvalResult {
    /// [`EvalRequest::id`].
    pub request_id: u64,
    /// The answering actor.
    pub actor_id: String,
    /// Bundle version evaluated.
    pub policy_version: u64,
    /// Episodes that reached the goal.
    pub successes: u32,
    /// Episodes run.
    pub episodes: u32,
    /// External return of each episode.
    pub returns: Vec<f32>,
}

impl WireMessage for EvalResult {
    const KIND: MessageKind = MessageKind::EvalResult;

    fn keyed_actor(&self) -> Option<&str> {
        Some(&self.actor_id)
    }

    fn validate(&self, _shapes: &Shapes) -> Result<(), ProtocolError> {
        crate::keys::validate_id("actor id", &self.actor_id)?;
        if self.successes > self.episodes {
            return Err(invalid::<Self>(
                "successes",
                format!("{} successes in {} episodes", self.successes, self.episodes),
            ));
        }
        check_floats::<Self>(
            "returns",
            &self.returns,
            self.episodes as usize,
            "one per episode",
        )
    }
}

/// Run-wide commands.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Control {
    /// Finish the current episode, publish it, and exit.
    Stop,
}

impl WireMessage for Control {
    const KIND: MessageKind = MessageKind::Control;

    fn validate(&self, _shapes: &Shapes) -> Result<(), ProtocolError> {
        Ok(())
    }
}
