//! Where the MuJoCo shared library must be, and the error that says how to get it.
//!
//! `mujoco-rs` links MuJoCo dynamically, so a binary without the library cannot even reach
//! `main`: the dynamic loader stops it first. The check here runs earlier, in this crate's
//! build script (which includes this file), so that a missing or deleted `.mujoco/` fails the
//! build with a message naming the setup step instead of a linker error.

use std::fmt;
use std::path::{Path, PathBuf};

/// The MuJoCo version that `mujoco-rs` 7 binds.
pub const MUJOCO_VERSION: &str = "3.17.0";

/// The MuJoCo shared library is missing; the message says how to install it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MissingMujoco {
    /// The file (or folder) that was looked for.
    pub looked_for: PathBuf,
}

impl fmt::Display for MissingMujoco {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "MuJoCo {MUJOCO_VERSION} not found (looked for {}): run `make setup` (scripts/setup-mujoco.sh) \
             from the repository root to unpack it into .mujoco/ (MUJOCO_DYNAMIC_LINK_DIR, set \
             in .cargo/config.toml, must name the folder holding libmujoco.so)",
            self.looked_for.display()
        )
    }
}

impl std::error::Error for MissingMujoco {}

/// Checks that `dir` (the value of `MUJOCO_DYNAMIC_LINK_DIR`, if set) holds both the link-time
/// `libmujoco.so` and the run-time `libmujoco.so.3.17.0`; returns the latter's path.
pub fn find_mujoco_library(dir: Option<&Path>) -> Result<PathBuf, MissingMujoco> {
    let Some(dir) = dir else {
        return Err(MissingMujoco {
            looked_for: PathBuf::from("$MUJOCO_DYNAMIC_LINK_DIR (not set)"),
        });
    };
    for name in [
        "libmujoco.so".to_string(),
        format!("libmujoco.so.{MUJOCO_VERSION}"),
    ] {
        let path = dir.join(&name);
        if !path.is_file() {
            return Err(MissingMujoco { looked_for: path });
        }
    }
    Ok(dir.join(format!("libmujoco.so.{MUJOCO_VERSION}")))
}
