//! The names of the methods' networks, the one list of names that the learner's bundle and checkpoint,
//! the actor's networks and `csr eval` share: a bundle carries each network under its name, and
//! a checkpoint stores it as `<name>.bpk` ([`file_name`]).

/// `pi_l`.
pub const LOW_ACTOR: &str = "low_actor";
/// `pi_h`.
pub const HIGH_ACTOR: &str = "high_actor";
/// `phi_c` alone (what actors run).
pub const CAUSAL_ENCODER: &str = "causal_encoder";
/// `psi_pre`.
pub const RND_PREDICTOR: &str = "rnd_predictor";
/// `psi_tar` (frozen, but sent so a bundle is self-contained).
pub const RND_TARGET: &str = "rnd_target";

/// HLPS's GP kernel over the subgoal space (`method = "hlps"`: its three parameters,
/// [`crate::method::hlps::gp_smoothing::GpKernel::to_bytes`]).
pub const SUBGOAL_GP: &str = "subgoal_gp";

/// The flat SAC's policy (`method = "sac"`).
pub const SAC_ACTOR: &str = "sac_actor";

/// Every network a two-level method's bundle carries to actors, in the order the learner puts
/// them in; a method whose actors run more puts its own after them
/// ([`crate::method::bundle_networks`]).
pub const IN_BUNDLE: [&str; 5] = [
    LOW_ACTOR,
    HIGH_ACTOR,
    CAUSAL_ENCODER,
    RND_PREDICTOR,
    RND_TARGET,
];

/// The low level's twin critic (learner only).
pub const LOW_CRITIC: &str = "low_critic";
/// The high level's twin critic (learner only).
pub const HIGH_CRITIC: &str = "high_critic";
/// `phi_c`, `phi_nc` and the decoder (learner only).
pub const REPRESENTATION: &str = "representation";
/// The latent dynamics model (learner only).
pub const DYNAMICS: &str = "dynamics";
/// HRAC's adjacency network `psi` (learner only, `method = "hrac"`).
pub const ADJACENCY: &str = "adjacency";

/// The flat SAC's twin critic (learner only).
pub const SAC_CRITIC: &str = "sac_critic";

/// The checkpoint file of network `name`.
pub fn file_name(name: &str) -> String {
    format!("{name}.bpk")
}
