//! `csr plot curves` and `csr plot subgoals` through the binary, on small run folders written
//! here and on a short run.

use std::path::{Path, PathBuf};
use std::process::Command;

mod common;

use common::{CSR, repo, scratch};

/// A run folder holding `configs/pointmaze-u.toml` with `seed` and `rnd`, and a metrics.csv
/// with evaluations `values` every 50,000 steps.
fn run(dir: &Path, name: &str, seed: u64, rnd: bool, values: &[f64]) -> PathBuf {
    let run = dir.join(name);
    std::fs::create_dir_all(&run).unwrap();
    let config = std::fs::read_to_string(repo().join("configs/pointmaze-u.toml"))
        .unwrap()
        .replace("seed = 0", &format!("seed = {seed}"))
        .replace("rnd = false", &format!("rnd = {rnd}"));
    assert!(config.contains(&format!("seed = {seed}")) && config.contains(&format!("rnd = {rnd}")));
    std::fs::write(run.join("config.toml"), config).unwrap();
    let mut csv = String::from("env_step,wall_seconds,key,value\n");
    for (k, v) in values.iter().enumerate() {
        let step = 50_000 * (k + 1) + seed as usize;
        csv.push_str(&format!(
            "{step},1.0,charts/SPS,100\n{step},1.0,eval/success_rate,{v}\n"
        ));
    }
    std::fs::write(run.join("metrics.csv"), csv).unwrap();
    run
}

/// Width and height of a PNG from its IHDR chunk.
fn png_size(path: &Path) -> (u32, u32) {
    let bytes = std::fs::read(path).unwrap();
    assert_eq!(&bytes[1..4], b"PNG", "{} is not a PNG", path.display());
    let word = |at: usize| u32::from_be_bytes(bytes[at..at + 4].try_into().unwrap());
    (word(16), word(20))
}

#[test]
fn curves_of_a_sweep_and_a_run_make_one_png_with_a_group_per_config() {
    let dir = scratch("plot-curves");
    let sweep = dir.join("sweep");
    run(&sweep, "s0", 0, false, &[0.0, 0.4, 0.9]);
    run(&sweep, "s1", 1, false, &[0.1, 0.6, 1.0]);
    let other = run(&dir, "with-rnd", 0, true, &[0.0, 0.1]);
    let out = dir.join("curves.png");
    let output = Command::new(CSR)
        .args(["plot", "curves"])
        .arg(&sweep)
        .arg(&other)
        .arg("-o")
        .arg(&out)
        .args(["--smooth", "2"])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(output.status.success(), "{stderr}");
    assert!(stderr.contains("3 runs in 2 groups"), "{stderr}");
    assert_eq!(png_size(&out), (960, 600));
}

#[test]
fn curves_grouped_by_a_setting_make_one_curve_per_value_and_refuse_an_unknown_setting() {
    let dir = scratch("plot-group-by");
    let runs = [
        run(&dir, "a", 0, false, &[0.0, 0.4]),
        run(&dir, "b", 1, false, &[0.1, 0.6]),
        run(&dir, "c", 0, true, &[0.0, 0.1]),
    ];
    let plot = |group_by: &[&str]| {
        let mut command = Command::new(CSR);
        command.args(["plot", "curves"]).args(&runs);
        command.arg("-o").arg(dir.join("grouped.png"));
        for setting in group_by {
            command.args(["--group-by", setting]);
        }
        command.output().unwrap()
    };
    for (group_by, groups) in [
        (&["exploration.rnd"][..], "3 runs in 2 groups"),
        (&["method"][..], "3 runs in 1 groups"),
        (&["method", "exploration.rnd"][..], "3 runs in 2 groups"),
    ] {
        let output = plot(group_by);
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert!(output.status.success(), "{group_by:?}: {stderr}");
        assert!(stderr.contains(groups), "{group_by:?}: {stderr}");
    }
    let output = plot(&["exploration.nothing"]);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("--group-by exploration.nothing: no such setting"),
        "{stderr}"
    );
}

#[test]
fn curves_refuse_a_folder_without_runs_and_a_missing_metric() {
    let dir = scratch("plot-refusals");
    let empty = dir.join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let plot = |args: &[&str], path: &Path| {
        Command::new(CSR)
            .args(["plot", "curves"])
            .arg(path)
            .arg("-o")
            .arg(dir.join("x.png"))
            .args(args)
            .output()
            .unwrap()
    };
    let output = plot(&[], &empty);
    assert_eq!(output.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&output.stderr).contains("holds no metrics.csv"));

    let one = run(&dir, "one", 0, false, &[0.5]);
    let output = plot(&["--metric", "eval/nothing"], &one);
    assert_eq!(output.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&output.stderr).contains("no `eval/nothing` values"));
}

#[test]
fn a_png_output_in_a_missing_folder_or_not_named_png_is_refused_naming_it() {
    let dir = scratch("plot-outputs");
    let one = run(&dir, "one", 0, false, &[0.5]);
    let missing = dir.join("missing/x.png");
    let not_png = dir.join("x.jpeg");
    let cases: [(Vec<&std::ffi::OsStr>, &str); 3] = [
        (
            vec![
                "plot".as_ref(),
                "curves".as_ref(),
                one.as_os_str(),
                "-o".as_ref(),
                missing.as_os_str(),
            ],
            "does not exist",
        ),
        (
            vec![
                "plot".as_ref(),
                "curves".as_ref(),
                one.as_os_str(),
                "-o".as_ref(),
                not_png.as_os_str(),
            ],
            "name it *.png",
        ),
        (
            vec![
                "tasks".as_ref(),
                "--render".as_ref(),
                "pointmaze-u".as_ref(),
                missing.as_os_str(),
            ],
            "does not exist",
        ),
    ];
    for (args, needle) in cases {
        let output = Command::new(CSR).args(&args).output().unwrap();
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert_eq!(output.status.code(), Some(2), "{args:?}: {stderr}");
        assert!(stderr.contains(needle), "{args:?}: {stderr}");
        assert!(stderr.contains("x."), "the file is named: {stderr}");
        assert!(!stderr.contains("ImageError"), "{stderr}");
    }
}

#[test]
fn subgoals_of_a_short_run_draw_a_panel_per_snapshot_and_refuse_a_missing_step() {
    let dir = scratch("plot-subgoals");
    let run = dir.join("run");
    let output = Command::new(CSR)
        .args(["train", "--config"])
        .arg(repo().join("configs/pointmaze-u.toml"))
        .args(["--actors", "1", "--steps", "2000", "--run-dir"])
        .arg(&run)
        .args(["--set", "learner.checkpoint_every_steps=1000"])
        .output()
        .unwrap();
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    // One snapshot per checkpoint: the new run's at step 0, two periodic ones and the final
    // one (which may share the second's step).
    let mut steps: Vec<String> = std::fs::read_dir(run.join("snapshots"))
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    steps.sort();
    assert!((3..=4).contains(&steps.len()), "{steps:?}");
    assert_eq!(steps[0], "000000000");
    let plot = |args: &[&str]| {
        let out = dir.join(format!("subgoals-{}.png", args.len()));
        let output = Command::new(CSR)
            .args(["plot", "subgoals"])
            .arg(&run)
            .arg("-o")
            .arg(&out)
            .args(args)
            .output()
            .unwrap();
        (output, out)
    };
    let (output, out) = plot(&["--checkpoints", "all"]);
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    assert!(stdout.contains("affine residual"), "{stdout}");
    // The maze panel, then one per snapshot, 420 pixels each.
    assert_eq!(png_size(&out), (420 * (steps.len() as u32 + 1), 420));
    // The latest checkpoint alone.
    let (output, out) = plot(&[]);
    assert!(output.status.success());
    assert_eq!(png_size(&out), (840, 420));
    let (output, _) = plot(&["--checkpoints", "1234", "--per-cell", "3"]);
    assert_eq!(output.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        stderr.contains("no snapshot at step 1234")
            && stderr.contains(steps[1].trim_start_matches('0')),
        "{stderr}"
    );
}
