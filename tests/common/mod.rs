//! Helpers shared by the integration tests of the `csr` binary.

use std::path::{Path, PathBuf};

/// The `csr` binary under test.
pub const CSR: &str = env!("CARGO_BIN_EXE_csr");

/// The repository root.
pub fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// A fresh folder under the target directory for one test.
pub fn scratch(name: &str) -> PathBuf {
    let dir = repo()
        .join("target/test-runs")
        .join(format!("{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Puts `Control::Stop` on run `run_id`'s control key five times, 200 ms apart, from a session
/// of `zenoh_config` (whose certificate access control judges) connected to `connect`, for a run
/// of the config file `config`. Only the learner and an operator may: the TLS tests check that
/// an actor's certificate gets nothing through.
#[allow(dead_code)] // the TLS tests' only (each test binary compiles this module)
pub fn put_control_stop(run_id: &str, connect: &str, zenoh_config: &Path, config: &Path) {
    use csr_protocol::{Codec, Control, Node, RunAddress};

    let runtime = tokio::runtime::Runtime::new().unwrap();
    runtime.block_on(async {
        let address = RunAddress {
            run_id: run_id.to_string(),
            listen: Vec::new(),
            connect: vec![connect.to_string()],
            zenoh_config: Some(zenoh_config.to_path_buf()),
        };
        let (session, keys) = address.open().await.unwrap();
        let config = csr_config::Config::load(config).unwrap();
        let shapes = csr_learner::run_shapes(&config).unwrap();
        let node = Node::new(session, keys.clone(), Codec::default(), shapes);
        let control = node.publisher::<Control>(keys.control()).await.unwrap();
        for _ in 0..5 {
            control.put(&Control::Stop).await.unwrap();
            tokio::time::sleep(std::time::Duration::from_millis(200)).await;
        }
    });
}
