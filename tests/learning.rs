//! The learning test of issue 4: `csr train` on PointMaze-U with two actors (seed 0, 300,000
//! env steps) reaches an evaluation success rate of at least 0.8. It trains for about 45 minutes
//! on a 2-core machine (`results/pointmaze-u/`: 1.0 at 130,000 steps, 0.8-1.0 from 150,000
//! on), so it is ignored by default; run it with
//!
//! ```sh
//! cargo test --release --test learning -- --ignored --nocapture
//! ```

use std::path::PathBuf;
use std::process::Command;

#[test]
#[ignore = "trains for a long time; see the module docs"]
fn csr_train_learns_pointmaze_u() {
    let repo = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let run_dir = repo.join("target/test-runs/learning");
    let _ = std::fs::remove_dir_all(&run_dir);
    let status = Command::new(env!("CARGO_BIN_EXE_csr"))
        .current_dir(&repo)
        .args([
            "train",
            "--config",
            "configs/pointmaze-u.toml",
            "--actors",
            "2",
        ])
        .args(["--seed", "0", "--steps", "300000", "--run-dir"])
        .arg(&run_dir)
        .status()
        .unwrap();
    assert!(status.success());
    let rows = csr_learner::metrics::read_rows(&run_dir.join("metrics.csv")).unwrap();
    let best = rows
        .iter()
        .filter(|row| row.key == "eval/success_rate")
        .map(|row| row.value)
        .fold(0.0, f64::max);
    assert!(best >= 0.8, "best evaluation success rate {best} < 0.8");
}
