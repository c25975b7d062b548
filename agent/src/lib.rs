//! The learning side of csr: TD3 agents for both levels of the hierarchy, the networks they are
//! built from, and module weights as bytes. No transport and no MuJoCo here: the learner and the
//! actor crates combine this with `csr-protocol` and `csr-tasks`.
//!
//! # Brief overview
//! - [`nn::Mlp`] ([`nn::MlpConfig`]): the multilayer perceptron every network here uses.
//! - [`td3::Td3`]: actor, twin critics, targets, Adam ([`adam::FusedAdam`]); [`td3::Td3::update`] takes a
//!   [`td3::Batch`] of row-major f32 slices and returns [`td3::Td3Losses`].
//! - [`td3::PolicyNet`]: the inference-only actor that actor processes run every step, built from
//!   [`td3::Td3::actor_bytes`].
//! - [`weights`]: any burn module to and from bytes (burnpack behind an architecture header).
//! - [`state`]: training state (optimisers, targets, RNGs, counters) as bytes, for resuming.
//! - [`networks`]: the names of the networks a bundle and a checkpoint carry.
//! - [`active_exploration::ActiveExploration`]: HESS's novelty, potential and exploration
//!   probability (`method = "hess"`).
//! - [`exploration::Exploration`]: a two-level method's exploration rule on actors (CSR's
//!   counts, HESS's candidates, none).
//! - [`adjacency::Adjacency`]: HRAC's adjacency graph, network and penalty (`method = "hrac"`).
//! - [`sac::Sac`], [`sac::SacPolicy`]: the flat SAC baseline's learner and policy (`method = "sac"`).
//! - [`device::Backend`]: the one place where the burn backend (flex by default) is chosen.
//! - [`AgentError`]: the crate's error type.
//!
//! # Example
//! ```
//! use csr_agent::device::Backend;
//! use csr_agent::td3::{ActionBounds, Batch, PolicyNet, Td3};
//! use csr_config::Td3Config;
//!
//! let config = Td3Config { hidden: 16, ..Td3Config::default() };
//! // the high level: 2-d relative subgoals in [-10, 10]
//! let mut td3 = Td3::new(3, ActionBounds::symmetric(2, 10.0), &config, Backend::Flex, 0);
//! let (obs, action, reward, done) = ([0.1f32; 6], [1.0f32; 4], [0.5f32; 2], [0.0f32; 2]);
//! let batch = Batch { obs: &obs, action: &action, reward: &reward, next_obs: &obs, done: &done };
//! let losses = td3.update(&batch)?;
//! assert!(losses.critic_loss.is_finite());
//!
//! let policy = PolicyNet::from_bytes(td3.spec().clone(), &td3.actor_bytes()?, Backend::Flex)?;
//! let subgoal = policy.act(&[0.1, 0.2, 0.3])?;
//! assert!(subgoal.len() == 2 && subgoal.iter().all(|g| g.abs() <= 10.0));
//! # Ok::<(), csr_agent::AgentError>(())
//! ```
#![deny(missing_docs)]

pub mod active_exploration;
pub mod adam;
pub mod adjacency;
pub mod bench;
pub mod counts;
pub mod device;
pub mod episodes;
pub mod error;
pub mod exploration;
pub mod gp_smoothing;
pub mod loss;
pub mod networks;
pub mod nn;
pub mod representation;
pub mod rnd;
pub mod sac;
pub mod state;
pub mod subgoal_space;
pub mod td3;
pub mod weights;

pub use error::AgentError;
