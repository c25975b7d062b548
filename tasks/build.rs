//! Fails the build early, with the setup command in the message, when the MuJoCo library that
//! `mujoco-rs` links against is missing (see `src/library.rs`).

#[path = "src/library.rs"]
mod library;

use std::path::PathBuf;

fn main() {
    println!("cargo::rerun-if-env-changed=MUJOCO_DYNAMIC_LINK_DIR");
    println!("cargo::rerun-if-env-changed=MUJOCO_STATIC_LINK_DIR");
    println!("cargo::rerun-if-changed=src/library.rs");
    if std::env::var_os("MUJOCO_STATIC_LINK_DIR").is_some() {
        return;
    }
    let dir = std::env::var_os("MUJOCO_DYNAMIC_LINK_DIR").map(PathBuf::from);
    match library::find_mujoco_library(dir.as_deref()) {
        Ok(path) => {
            println!("cargo::rerun-if-changed={}", path.display());
            // Doctests are linked in a temporary folder, where the relative rpath of
            // .cargo/config.toml cannot reach .mujoco/; give this package's executables the
            // absolute folder as well.
            if let Some(dir) = path.parent() {
                println!("cargo::rustc-link-arg=-Wl,-rpath,{}", dir.display());
            }
        }
        Err(err) => {
            if let Some(dir) = &dir {
                // Rerun once the library appears.
                println!("cargo::rerun-if-changed={}", dir.display());
            }
            eprintln!("error: {err}");
            std::process::exit(1);
        }
    }
}
