//! One house per method: what each of the six methods adds to the shared two-level machinery,
//! on the learner and on the actors, and [`of`], the one registry that maps the config's
//! `method` to it.
//!
//! | `method` | here | its learner adds | its actors run | its bundle carries |
//! |---|---|---|---|---|
//! | `csr` | [`csr`] | nothing: the shared representation of eq. (10) | eq. (13)'s counts | the two-level networks |
//! | `lesson` | [`lesson`] | nothing: its slowness objective is the representation's coefficients | no exploration rule | the two-level networks |
//! | `hrac` | [`hrac`] | the adjacency network and its actor-loss term | no exploration rule | the two-level networks |
//! | `hess` | [`hess`] | novelty, potential, candidates, a stability schedule | the candidates | the two-level networks and the candidates |
//! | `hlps` | [`hlps`] | the GP kernel | `phi_c` through the kernel | the two-level networks and the kernel |
//! | `sac` | [`sac`] | (the trainer's flat agent) | the flat policy | the SAC actor |
//!
//! Adding a two-level method is a module here with a [`Method`] and, where its learner keeps
//! state, a [`MethodLearner`], one arm in [`of`], and its config section
//! (`csr_config::sections`, validated in `csr_config::validate`).

pub mod csr;
pub mod hess;
pub mod hlps;
pub mod hrac;
mod learner;
pub mod lesson;
pub mod sac;

pub(crate) use learner::{MethodLearner, MethodRound, RoundTrigger, Shared};

use csr_config::Config;
use csr_protocol::Bundle;

use crate::AgentError;
use crate::device::Backend;
use crate::exploration::{self, Exploration};
use crate::networks;
use crate::subgoal_space::SubgoalEncoder;

/// What a method is to the shared machinery: each hook's default is the shared behaviour, so
/// a method implements the ones it changes.
pub(crate) trait Method: Sync {
    /// The networks its bundle carries to actors, in order.
    fn bundle_networks(&self) -> &'static [&'static str] {
        &networks::IN_BUNDLE
    }

    /// Its part of the learner for a subgoal space of `dim` coordinates; `seed` is the
    /// run's. `None`: the shared learner alone.
    fn learner(
        &self,
        _config: &Config,
        _dim: usize,
        _backend: Backend,
        _seed: u64,
    ) -> Option<Box<dyn MethodLearner>> {
        None
    }

    /// An actor's map from states to subgoal coordinates, given `phi_c`'s and the bundle.
    fn subgoal_encoder(
        &self,
        _config: &Config,
        _bundle: &Bundle,
        phi: SubgoalEncoder,
    ) -> Result<SubgoalEncoder, AgentError> {
        Ok(phi)
    }

    /// An actor's exploration rule, from what the bundle carries for it: eq. (13) over the
    /// bundle's visit counts where `exploration.count` is on, else none.
    fn exploration(&self, config: &Config, bundle: &Bundle) -> Box<dyn Exploration> {
        exploration::by_counts(config, bundle)
    }

    /// Whether a state's subgoal coordinates read the states before it in its episode (then
    /// a grid of lone states shows `phi_c` before that reading).
    fn reads_recent_states(&self) -> bool {
        false
    }
}

/// The method the config's `method` names: the one registry of methods.
pub(crate) fn of(method: csr_config::Method) -> &'static dyn Method {
    use csr_config::Method as Name;
    match method {
        Name::Csr => &csr::Csr,
        Name::Lesson => &lesson::Lesson,
        Name::Hrac => &hrac::Hrac,
        Name::Hess => &hess::Hess,
        Name::Hlps => &hlps::Hlps,
        Name::Sac => &sac::FlatSac,
    }
}

/// The networks a bundle of `method` carries, in order: the one list that the learner's
/// bundle and checkpoint and the actors' networks share.
pub fn bundle_networks(method: csr_config::Method) -> &'static [&'static str] {
    of(method).bundle_networks()
}

/// Whether a state's subgoal coordinates under `method` read the states before it (HLPS's
/// GP): a grid of lone states then shows `phi_c` before that reading.
pub fn reads_recent_states(method: csr_config::Method) -> bool {
    of(method).reads_recent_states()
}

#[cfg(test)]
mod tests {
    use super::*;
    use csr_protocol::{CountSnapshot, Shapes, SubgoalCandidates};
    use rand::SeedableRng;
    use rand::rngs::StdRng;

    fn config(text: &str) -> Config {
        Config::from_toml_str(&format!("version = 1\n{text}"), "test.toml").unwrap()
    }

    /// A bundle of a 2-d subgoal space with one visited cell and `candidates`.
    fn bundle(candidates: SubgoalCandidates) -> Bundle {
        Bundle {
            version: 1,
            learner_instance: 0,
            shapes: Shapes {
                task: "test".into(),
                obs_dim: 4,
                action_dim: 2,
                goal_dim: 2,
                subgoal_dim: 2,
            },
            method: String::new(),
            networks: Vec::new(),
            counts: CountSnapshot {
                cell_size: 1.0,
                coords: vec![0, 0],
                counts: vec![5.0],
            },
            candidates,
        }
    }

    #[test]
    fn each_method_gets_its_own_exploration_rule() {
        let mut rng = StdRng::seed_from_u64(0);
        let none = bundle(SubgoalCandidates::default());
        // CSR: eq. (13) with its p, every proposal a subgoal away from the visited cell.
        let csr_config = config("");
        let mut csr = of(csr_config.method).exploration(&csr_config, &none);
        assert_eq!(csr.probability(), Some(0.3));
        let proposal = csr.propose(&[0.5, 0.5], &mut rng).unwrap();
        assert!(proposal.candidate.is_empty());
        assert!(proposal.offset.iter().any(|a| a.abs() > 0.5));
        csr.record_visit(&[3.5, 3.5]);

        // LESSON: none.
        let lesson = config(
            "method = \"lesson\"\n[representation]\nrec_coef = 0.0\ndyn_coef = 0.0\n\
             nce_coef = 0.0\nstb_coef = 0.0\nslowness_coef = 1.0\n[exploration]\nrnd = false\n\
             count = false\n",
        );
        let rule = of(lesson.method).exploration(&lesson, &none);
        assert_eq!(rule.probability(), None);
        assert_eq!(rule.propose(&[0.0, 0.0], &mut rng), None);

        // HESS: the candidates' own probability once there are candidates, scaled into the box.
        let mut hess = lesson.clone();
        hess.method = csr_config::Method::Hess;
        let candidates = SubgoalCandidates {
            points: vec![6.0, 8.0],
            scores: vec![0.0],
            probability: 0.6,
            push: 5.0,
        };
        let rule = of(hess.method).exploration(&hess, &bundle(candidates));
        assert_eq!(rule.probability(), Some(0.6));
        let aim = rule.propose(&[0.0, 0.0], &mut rng).unwrap();
        assert_eq!(aim.candidate, vec![6.0, 8.0]);
        // (6, 8) is 10 away, pushed to 15: (9, 12), scaled into [-10, 10]: (7.5, 10).
        assert_eq!(aim.offset, vec![7.5, 10.0]);
        let empty = of(hess.method).exploration(&hess, &none);
        assert_eq!(empty.probability(), None, "no candidates yet: no exploring");
    }

    #[test]
    fn bundles_carry_the_shared_networks_then_the_methods_own() {
        use csr_config::Method as Name;
        for name in [Name::Csr, Name::Lesson, Name::Hrac, Name::Hess] {
            assert_eq!(bundle_networks(name), networks::IN_BUNDLE, "{name:?}");
        }
        let hlps = bundle_networks(Name::Hlps);
        assert_eq!(hlps[..5], networks::IN_BUNDLE);
        assert_eq!(hlps[5..], [networks::SUBGOAL_GP]);
        assert_eq!(bundle_networks(Name::Sac), [networks::SAC_ACTOR]);
        assert!(reads_recent_states(Name::Hlps));
        assert!(!reads_recent_states(Name::Csr));
    }
}
