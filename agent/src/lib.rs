//! The learning algorithm of csr, all of it and nothing else: the networks and losses, both
//! levels' TD3, the representation, exploration, replay, the episode loop and the per-episode
//! training schedule. No transport here: the `csr-actor` and `csr-learner` crates are process
//! shells that move this crate's episodes and bundles over Zenoh.
//!
//! # Algorithm 1, top to bottom
//! | Lines | What | Here |
//! |---|---|---|
//! | 2 | the networks and buffers | [`trainer::Trainer::new`]; [`td3::Td3`], [`representation::Representation`], [`rnd::Rnd`], [`counts::VisitCounts`], [`replay::ReplayBuffer`] |
//! | 4-15 | one episode on an actor | [`rollout::run_episode`] with the [`policies::Policies`] of one bundle |
//! | 7 | a subgoal by eq. (13) or `pi_h` | [`exploration::Exploration`] |
//! | 10 | the subgoal transition | [`subgoal_space`] |
//! | 13 | `r_int`, eq. (11) | [`rnd::Rnd::intrinsic_reward`], [`intrinsic`] |
//! | 8, 14 | transitions into `B_h`, `B_l` | [`assembly`] (chunks back into episodes), [`transitions`], [`hierarchy`] (relabelled with the current `phi_c`), [`off_policy_correction`] |
//! | 16 | `pi_h`, `pi_l` by TD3 | [`trainer::Trainer::train`], [`td3::Td3::update`], paced by [`rate_limiter::RateLimiter`] |
//! | 17-18 | `phi` by eq. (10) | [`representation::Representation::update`], the losses in [`loss`] |
//! | 20-21 | `psi_pre` by eq. (12) | [`rnd::Rnd`] |
//!
//! The baselines on the same machinery: [`adjacency::Adjacency`] (HRAC),
//! [`active_exploration::ActiveExploration`] (HESS), [`gp_smoothing`] (HLPS), [`sac::Sac`]
//! (the flat SAC), each reached from the trainer's method seam.
//!
//! Around it: [`networks`] (the names a bundle and a checkpoint carry), [`weights`] and
//! [`state`] (networks and training state as bytes), [`rollback`] (a round undone when its
//! loss is not finite), [`diagnostics`] (what the subgoal space says about the maze),
//! [`segment`], [`episodes`], [`device::Backend`] (the one place the burn backend is chosen),
//! [`AgentError`].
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

pub mod adam;
pub mod assembly;
pub mod bench;
pub mod counts;
pub mod device;
pub mod diagnostics;
pub mod episodes;
pub mod error;
pub mod exploration;
pub mod hierarchy;
pub mod intrinsic;
pub mod loss;
pub mod method;
pub mod networks;
pub mod nn;
pub mod off_policy_correction;
pub mod policies;
pub mod rate_limiter;
pub mod replay;
pub mod representation;
pub mod rnd;
pub mod rollback;
pub mod rollout;
pub mod segment;
pub mod state;
pub mod subgoal_space;
pub mod td3;
pub mod trainer;
pub mod transitions;
pub mod weights;

pub use error::AgentError;
