//! The networks and exploration state an actor acts with, built from one learner [`Bundle`]:
//! a two-level method's ([`TwoLevelPolicies`]) or the flat SAC's ([`FlatPolicy`]).

use crate::AgentError;
use crate::device::Backend;
use crate::exploration::{Exploration, Exploring};
use crate::method;
use crate::method::sac::{SacPolicy, SacSpec};
use crate::networks;
use crate::representation::CausalEncoder;
use crate::rnd::Rnd;
use crate::subgoal_space::{self, SubgoalEncoder, SubgoalTrack};
use crate::td3::{ActionBounds, PolicyNet, PolicySpec};
use csr_config::Config;
use csr_protocol::{Bundle, Shapes};
use csr_tasks::Task;
use rand::rngs::StdRng;

/// The policy-side specs of both levels, as the config and the task shapes give them.
pub fn policy_specs(config: &Config, shapes: &Shapes) -> (PolicySpec, PolicySpec) {
    let low = PolicySpec {
        obs_dim: shapes.obs_dim + shapes.subgoal_dim,
        hidden: config.td3.hidden,
        bounds: ActionBounds::symmetric(shapes.action_dim, 1.0),
    };
    let high = PolicySpec {
        obs_dim: shapes.obs_dim + shapes.goal_dim,
        hidden: config.td3.hidden,
        bounds: ActionBounds::symmetric(shapes.subgoal_dim, config.hierarchy.subgoal_range),
    };
    (low, high)
}

/// The task and model shapes of a run of `config` on `task`: what both sides check.
pub fn shapes(config: &Config, task: &Task) -> Shapes {
    let spec = task.spec();
    Shapes {
        task: config.task.name.clone(),
        obs_dim: spec.obs_dim,
        action_dim: spec.action_dim,
        goal_dim: spec.goal_dim,
        subgoal_dim: config.subgoal_dim(),
    }
}

/// What an actor acts with: the networks of one bundle version of the run's method.
pub enum Policies {
    /// A two-level method's (CSR, LESSON, HRAC, HESS, HLPS).
    TwoLevel(Box<TwoLevelPolicies>),
    /// The flat SAC's.
    Flat(Box<FlatPolicy>),
}

impl Policies {
    /// Builds the networks of `bundle` for a run of `config`.
    ///
    /// # Errors
    /// [`AgentError::Bundle`] when the bundle is of another method or lacks a network the
    /// method runs; [`AgentError::NonFinite`] when a network gives a non-finite output on a
    /// probe input; shape errors when the weights do not fit the config.
    pub fn from_bundle(config: &Config, bundle: &Bundle) -> Result<Self, AgentError> {
        let method = config.method.name();
        if bundle.method != method {
            return Err(AgentError::Bundle(format!(
                "of method {:?}, this run's config says {method:?}",
                bundle.method
            )));
        }
        if config.method.is_hierarchical() {
            TwoLevelPolicies::from_bundle(config, bundle).map(|p| Self::TwoLevel(Box::new(p)))
        } else {
            FlatPolicy::from_bundle(config, bundle).map(|p| Self::Flat(Box::new(p)))
        }
    }

    /// The bundle version these networks came from (0: the untrained initial weights).
    pub fn version(&self) -> u64 {
        match self {
            Self::TwoLevel(policies) => policies.version(),
            Self::Flat(policy) => policy.version(),
        }
    }

    /// The subgoal-space coordinates of one episode's consecutive states `obs` (row-major,
    /// from its start; none for the flat agent, which has no subgoal space).
    pub fn encode_trajectory(&self, obs: &[f32]) -> Vec<f32> {
        match self {
            Self::TwoLevel(policies) => policies
                .subgoals
                .encode_trajectory(obs)
                .expect("observation sizes are checked against the bundle's shapes"),
            Self::Flat(_) => Vec::new(),
        }
    }
}

/// The bundle's network `name`, or an error naming it.
fn network<'a>(bundle: &'a Bundle, name: &str) -> Result<&'a [u8], AgentError> {
    bundle
        .network(name)
        .ok_or_else(|| AgentError::Bundle(format!("it carries no network {name:?}")))
}

/// Refuses `values` when one is NaN or infinite: acting on `network` would send NaN actions
/// into the simulator.
fn finite(values: &[f32], network: &'static str) -> Result<(), AgentError> {
    if values.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(AgentError::NonFinite { network })
    }
}

/// The flat SAC's policy `pi(a | s, g)` of one bundle version.
pub struct FlatPolicy {
    version: u64,
    policy: SacPolicy,
    input: Vec<f32>,
}

impl FlatPolicy {
    fn from_bundle(config: &Config, bundle: &Bundle) -> Result<Self, AgentError> {
        let shapes = &bundle.shapes;
        let spec = SacSpec {
            obs_dim: shapes.obs_dim + shapes.goal_dim,
            hidden: config.sac.hidden,
            action_dim: shapes.action_dim,
        };
        let policy = SacPolicy::from_bytes(
            spec,
            network(bundle, networks::SAC_ACTOR)?,
            Backend::default(),
        )?;
        let mut flat = Self {
            version: bundle.version,
            policy,
            input: Vec::new(),
        };
        let probe = flat.action(
            &vec![0.0; shapes.obs_dim],
            &vec![0.0; shapes.goal_dim],
            None,
        );
        finite(&probe, "the SAC actor")?;
        Ok(flat)
    }

    /// The bundle version this policy came from (0: the untrained initial weights).
    pub fn version(&self) -> u64 {
        self.version
    }

    /// `tanh(mu(s, g))` where `eps` is `None` (evaluation), else the squashed Gaussian's draw
    /// `tanh(mu + sigma eps)` for the given standard-normal `eps`; in [-1, 1].
    pub fn action(&mut self, obs: &[f32], goal: &[f32], eps: Option<&[f32]>) -> Vec<f32> {
        self.input.clear();
        self.input.extend_from_slice(obs);
        self.input.extend_from_slice(goal);
        self.policy.act(&self.input, eps).expect("checked shapes")
    }
}

/// `pi_l`, `pi_h`, the subgoal map (`phi_c`, with HLPS's GP), RND and the exploration rule
/// (with the visit counts or HESS's candidates) of one bundle version.
pub struct TwoLevelPolicies {
    version: u64,
    low: PolicyNet,
    high: PolicyNet,
    subgoals: SubgoalEncoder,
    rnd: Rnd,
    exploration: Box<dyn Exploration>,
    input: Vec<f32>,
    /// `hierarchy.low_level_sees_xy`.
    low_sees_xy: bool,
}

impl TwoLevelPolicies {
    /// Builds the networks of `bundle` (of this run's method) for a run of `config`.
    fn from_bundle(config: &Config, bundle: &Bundle) -> Result<Self, AgentError> {
        let network = |name: &str| network(bundle, name);
        let backend = Backend::default();
        let (low_spec, high_spec) = policy_specs(config, &bundle.shapes);
        let mut rnd = Rnd::new(&config.exploration, bundle.shapes.subgoal_dim, backend, 0);
        rnd.load_predictor(network(networks::RND_PREDICTOR)?)?;
        rnd.load_target(network(networks::RND_TARGET)?)?;
        let phi_c = CausalEncoder::from_bytes(
            &config.representation,
            bundle.shapes.obs_dim,
            network(networks::CAUSAL_ENCODER)?,
            backend,
        )?;
        let method = method::of(config.method);
        let phi = SubgoalEncoder::new(config.representation.subgoal_space, phi_c);
        let subgoals = method.subgoal_encoder(config, bundle, phi)?;
        let mut policies = Self {
            version: bundle.version,
            low: PolicyNet::from_bytes(low_spec, network(networks::LOW_ACTOR)?, backend)?,
            high: PolicyNet::from_bytes(high_spec, network(networks::HIGH_ACTOR)?, backend)?,
            subgoals,
            rnd,
            exploration: method.exploration(config, bundle),
            input: Vec::new(),
            low_sees_xy: config.hierarchy.low_level_sees_xy,
        };
        policies.probe(&bundle.shapes)?;
        Ok(policies)
    }

    /// Refuses networks that give a NaN or infinite output on a probe input (zero state, goal
    /// and subgoal): acting on them would send NaN actions into the simulator.
    fn probe(&mut self, shapes: &Shapes) -> Result<(), AgentError> {
        let obs = vec![0.0; shapes.obs_dim];
        let z = self.subgoals.encode_trajectory(&obs)?;
        finite(&z, "the causal encoder")?;
        finite(
            &self.low_action(&obs, &vec![0.0; shapes.subgoal_dim]),
            "the low-level actor",
        )?;
        finite(
            &self.high_action(&obs, &vec![0.0; shapes.goal_dim]),
            "the high-level actor",
        )?;
        finite(&[self.intrinsic_reward(&z)], "RND")
    }

    /// The bundle version these networks came from (0: the untrained initial weights).
    pub fn version(&self) -> u64 {
        self.version
    }

    /// The subgoal-space coordinates of `s`, the next state of the episode that `track`
    /// follows: `phi_c(s)` or the robot's xy ([`crate::subgoal_space`]), with HLPS's GP
    /// over the states before it.
    pub fn encode_next(&self, track: &mut SubgoalTrack, obs: &[f32]) -> Vec<f32> {
        track
            .push(&self.subgoals, obs)
            .expect("observation sizes are checked against the bundle's shapes")
    }

    /// `pi_l(s, sg)`, deterministic, in [-1, 1]; the robot's xy hidden from it unless
    /// `hierarchy.low_level_sees_xy`.
    pub fn low_action(&mut self, obs: &[f32], subgoal: &[f32]) -> Vec<f32> {
        self.input.clear();
        self.input.extend_from_slice(obs);
        self.input.extend_from_slice(subgoal);
        let width = self.input.len();
        subgoal_space::low_level_view(&mut self.input, width, self.low_sees_xy);
        self.low.act(&self.input).expect("checked shapes")
    }

    /// `pi_h(s, g)`, deterministic: a subgoal relative to `phi_c(s)`.
    pub fn high_action(&mut self, obs: &[f32], goal: &[f32]) -> Vec<f32> {
        self.input.clear();
        self.input.extend_from_slice(obs);
        self.input.extend_from_slice(goal);
        self.high.act(&self.input).expect("checked shapes")
    }

    /// The probability that a training decision of the high level explores, `None` where its
    /// rule has nothing to explore with ([`Exploration::probability`]).
    pub fn exploration_probability(&self) -> Option<f32> {
        self.exploration.probability()
    }

    /// The exploration rule's subgoal at `z = phi(s)`, or `None` (then `pi_h` decides).
    pub fn explore(&self, z: &[f32], rng: &mut StdRng) -> Option<Exploring> {
        self.exploration.propose(z, rng)
    }

    /// Counts a visit of `z` (Algorithm 1, line 12).
    pub fn record_visit(&mut self, z: &[f32]) {
        self.exploration.record_visit(z);
    }

    /// `r_int(s)` of eq. (11), from `z = phi_c(s)`.
    pub fn intrinsic_reward(&self, z: &[f32]) -> f32 {
        self.rnd.intrinsic_reward(z).expect("checked shapes")[0]
    }
}
