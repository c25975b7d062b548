//! Typed, validated configuration of a CSR training run.
//!
//! One TOML file per task lives in `configs/` and mirrors the paper's Tables II and III
//! (plus the TD3 and system settings the paper leaves to its code). [`Config::load`] parses a
//! file into [`Config`] and validates it: an unknown key, a wrong type or an impossible value
//! is a [`ConfigError`] that names the file and the key.
//!
//! # Brief overview
//! - [`Config`]: the whole run, split by concern: [`TaskConfig`], [`HierarchyConfig`],
//!   [`Td3Config`], [`RepresentationConfig`], [`ExplorationConfig`], [`LearnerConfig`], and
//!   HRAC's [`AdjacencyConfig`], HESS's [`HessConfig`], HLPS's [`HlpsConfig`] and the flat SAC's [`SacConfig`].
//! - Every field has a doc line and a default (Table II's value where the paper gives one), so
//!   a file may omit keys; the files in `configs/` spell out every key of the sections their
//!   method reads (`[adjacency]` in HRAC's files only, `[hess]` in HESS's, `[hlps]` in HLPS's, `[sac]` in SAC's).
//!
//! # Example
//! ```
//! let config = csr_config::Config::from_toml_str(
//!     "version = 1\n[task]\nname = \"pointmaze-u\"\n[hierarchy]\nsubgoal_interval = 20\n",
//!     "inline.toml",
//! )
//! .unwrap();
//! assert_eq!(config.hierarchy.subgoal_interval, 20);
//! assert_eq!(config.representation.causal_dim, 2);
//!
//! let err = csr_config::Config::from_toml_str("version = 1\n[td3]\nactor_lr = -1.0\n", "bad.toml")
//!     .unwrap_err();
//! assert!(err.to_string().contains("td3.actor_lr"));
//! ```
#![deny(missing_docs)]

mod error;
mod sections;
mod validate;

use std::path::Path;

use serde::{Deserialize, Serialize};

pub use error::ConfigError;
pub use sections::{
    AdjacencyConfig, CountBound, CountCandidates, CountStaleness, CriticLoss, DynamicsGradient,
    ExplorationConfig, HessConfig, HierarchyConfig, HlpsConfig, IntrinsicReward, LearnerConfig,
    Method, RepresentationConfig, SacConfig, StabilitySampling, SubgoalSpace, TargetNoise,
    TaskConfig, Td3Config,
};

/// The version of the config schema that this crate reads.
pub const SCHEMA_VERSION: u32 = 1;

/// A whole training run: task, both policy levels, representation, exploration, learner.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    /// Schema version of the file; must equal [`SCHEMA_VERSION`].
    pub version: u32,
    /// The method this config trains (default `csr`); validation holds the sections to it.
    #[serde(default)]
    pub method: Method,
    /// Which environment to train on.
    #[serde(default)]
    pub task: TaskConfig,
    /// The two-level structure: subgoal interval H and subgoal range.
    #[serde(default)]
    pub hierarchy: HierarchyConfig,
    /// TD3 settings shared by both levels (Table II and the appendix).
    #[serde(default)]
    pub td3: Td3Config,
    /// The causal subgoal representation (section IV-A, IV-B; Tables II, III).
    #[serde(default)]
    pub representation: RepresentationConfig,
    /// Hybrid exploration: RND and count-based subgoals (section IV-C; Table II).
    #[serde(default)]
    pub exploration: ExplorationConfig,
    /// The learner process: update schedule, rate limiter, evaluation, checkpoints.
    #[serde(default)]
    pub learner: LearnerConfig,
    /// HRAC's adjacency network (`method = "hrac"` only).
    #[serde(default)]
    pub adjacency: AdjacencyConfig,
    /// The flat SAC agent (`method = "sac"` only).
    #[serde(default)]
    pub sac: SacConfig,
    /// HESS's active exploration (`method = "hess"` only).
    #[serde(default)]
    pub hess: HessConfig,
    /// HLPS's Gaussian-process layer (`method = "hlps"` only).
    #[serde(default)]
    pub hlps: HlpsConfig,
}

impl Config {
    /// Size of the subgoals the actors send and the learner stores: the subgoal space's
    /// (`representation.causal_dim`) for a two-level method, 0 for the flat SAC.
    pub fn subgoal_dim(&self) -> usize {
        if self.method.is_hierarchical() {
            self.representation.causal_dim
        } else {
            0
        }
    }

    /// Reads, parses and validates a TOML config file.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, ConfigError> {
        Self::load_with_overrides(path, &[])
    }

    /// Reads a TOML config file, applies `overrides` (`section.key=value`, in order, each as
    /// `--set` gives it) and validates the result; errors name the file, and an override's
    /// error names its key.
    pub fn load_with_overrides(
        path: impl AsRef<Path>,
        overrides: &[String],
    ) -> Result<Self, ConfigError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            file: path.display().to_string(),
            source,
        })?;
        let origin = path.display().to_string();
        if overrides.is_empty() {
            // Straight from the text, so that parse errors keep their line and column.
            return Self::from_toml_str(&text, &origin);
        }
        let mut table: toml::Table = toml::from_str(&text).map_err(|err| ConfigError::Parse {
            file: origin.clone(),
            message: err.to_string(),
        })?;
        for assignment in overrides {
            apply_override(&mut table, assignment)?;
        }
        let origin = format!("{origin} with --set {}", overrides.join(" --set "));
        let config = toml::Value::Table(table)
            .try_into()
            .map_err(|err: toml::de::Error| ConfigError::Parse {
                file: origin.clone(),
                message: err.to_string(),
            })?;
        Self::validated(config, &origin)
    }

    /// Parses and validates TOML text; `origin` names the file in errors.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Self, ConfigError> {
        let config: Config = toml::from_str(text).map_err(|err| ConfigError::Parse {
            file: origin.to_string(),
            message: err.to_string(),
        })?;
        Self::validated(config, origin)
    }

    /// `config` if it passes every value check; `origin` names the file in errors.
    fn validated(config: Config, origin: &str) -> Result<Self, ConfigError> {
        config
            .validate()
            .map_err(|(key, reason)| ConfigError::Invalid {
                file: origin.to_string(),
                key,
                reason,
            })?;
        Ok(config)
    }

    /// The resolved config as TOML, to save beside checkpoints and run folders.
    pub fn to_toml_string(&self) -> String {
        toml::to_string_pretty(self).expect("a validated Config always serialises to TOML")
    }
}

/// Sets `section.key = value` in a parsed config table. The value is read as a TOML value
/// (`0.5`, `true`, `"xy"`), or taken as a string when it is not one (`xy`).
fn apply_override(table: &mut toml::Table, assignment: &str) -> Result<(), ConfigError> {
    let refuse = |reason: &str| ConfigError::Override {
        assignment: assignment.to_string(),
        reason: reason.to_string(),
    };
    let (key, raw) = assignment
        .split_once('=')
        .ok_or_else(|| refuse("expected section.key=value"))?;
    let (section, name) = key
        .trim()
        .split_once('.')
        .ok_or_else(|| refuse("the key must be section.key, e.g. td3.actor_lr"))?;
    if section.is_empty() || name.is_empty() || name.contains('.') {
        return Err(refuse("the key must be section.key, e.g. td3.actor_lr"));
    }
    let raw = raw.trim();
    let value = toml::from_str::<toml::Table>(&format!("v = {raw}"))
        .ok()
        .and_then(|mut t| t.remove("v"))
        .unwrap_or_else(|| toml::Value::String(raw.to_string()));
    let entry = table
        .entry(section.to_string())
        .or_insert_with(|| toml::Value::Table(toml::Table::new()));
    let toml::Value::Table(keys) = entry else {
        return Err(refuse(&format!("`{section}` is not a section")));
    };
    keys.insert(name.to_string(), value);
    Ok(())
}
