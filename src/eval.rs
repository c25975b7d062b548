//! `csr eval`: replays the evaluation protocol (section V-B) on a checkpoint, locally: the
//! deterministic policies on the task's evaluation goal, no exploration (`--high-level-noise`
//! perturbs the high level's subgoals, as a diagnostic).

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;
use csr_actor::node::evaluate;
use csr_agent::policies::Policies;
use csr_protocol::{EpisodeChunk, EvalRequest};
use rand::SeedableRng;
use rand::rngs::StdRng;

use crate::CliError;

/// Flags of `csr eval`.
#[derive(Debug, Args)]
pub struct EvalArgs {
    /// A run folder, its `checkpoint/` folder or one of its `snapshots/<env steps>/`.
    #[arg(long)]
    checkpoint: PathBuf,
    /// Evaluation episodes (paper: 10).
    #[arg(long, default_value_t = 10, value_parser = clap::value_parser!(u32).range(1..))]
    episodes: u32,
    /// Seed of the evaluation episodes.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Also write every step of the episodes to this CSV file: the state's first two numbers
    /// (x, y on the maze tasks), `z = phi_c(s)`, the subgoal's target `z + sg` in the causal
    /// space, whether the high level decided, the reward, then the whole state `s_0..` and the
    /// action `a_0..` (the ant's torso height is `s_2`). A flat method's trace has no `z` and no
    /// target columns.
    #[arg(long)]
    trace: Option<PathBuf>,
    /// Gaussian noise on the high level's subgoals, as a fraction of `subgoal_range` (as
    /// `td3.high_exploration_noise` in training); the low level stays deterministic. 0, the
    /// default, is the paper's protocol; above 0 it is a diagnostic, not an evaluation.
    #[arg(long, default_value_t = 0.0, value_parser = noise_fraction)]
    high_level_noise: f32,
}

/// A finite fraction of at least 0.
fn noise_fraction(text: &str) -> Result<f32, String> {
    match text.parse::<f32>() {
        Ok(v) if v.is_finite() && v >= 0.0 => Ok(v),
        _ => Err(format!("{text:?} is not a finite number of at least 0")),
    }
}

/// Runs `csr eval`.
pub fn run(args: EvalArgs) -> Result<(), CliError> {
    let checkpoint = csr_learner::checkpoint::checkpoint_dir(&args.checkpoint);
    if args.checkpoint.join(crate::run_folder::RUN_FILE).is_file() && !checkpoint.is_dir() {
        return Err(CliError::Usage(anyhow::anyhow!(
            "--checkpoint {}: the run has no checkpoint yet (one is written every \
             learner.checkpoint_every_steps env steps or learner.checkpoint_every_minutes, \
             and when the learner stops)",
            args.checkpoint.display()
        )));
    }
    let config = csr_learner::checkpoint::load_config(&args.checkpoint)
        .map_err(|e| CliError::Usage(e.into()))?;
    if args.high_level_noise > 0.0 && !config.method.is_hierarchical() {
        return Err(CliError::Usage(anyhow::anyhow!(
            "--high-level-noise {}: the checkpoint is of the flat method {:?}, which has no \
             high level",
            args.high_level_noise,
            config.method.name()
        )));
    }
    let shapes = csr_learner::run_shapes(&config).map_err(|e| CliError::Usage(e.into()))?;
    let bundle = csr_learner::checkpoint::load_bundle(&args.checkpoint, &config, shapes)
        .map_err(|e| CliError::Usage(e.into()))?;
    let mut policies =
        Policies::from_bundle(&config, &bundle).context("loading the checkpoint's networks")?;
    let mut task = csr_tasks::from_config(&config.task).context("building the task")?;
    let request = EvalRequest {
        id: args.seed,
        policy_version: bundle.version,
        episodes: args.episodes,
        goal: None,
    };
    let mut rng = StdRng::seed_from_u64(args.seed);
    let mut episodes = Vec::new();
    let result = evaluate(
        &mut task,
        &mut policies,
        &config,
        "eval",
        &request,
        args.high_level_noise,
        &mut rng,
        &mut |chunk| episodes.push(chunk),
    )
    .context("running evaluation episodes")?;
    if let Some(path) = &args.trace {
        write_trace(path, &episodes, &policies)
            .with_context(|| format!("writing the trace {}", path.display()))?;
    }
    let mean_return = result.returns.iter().sum::<f32>() / result.returns.len().max(1) as f32;
    let noise = if args.high_level_noise > 0.0 {
        format!(
            " with high-level noise {} (a diagnostic, not the paper's protocol)",
            args.high_level_noise
        )
    } else {
        String::new()
    };
    println!(
        "{}: policy version {}, {} / {} episodes reached the goal (success rate {:.2}), mean return {:.3}{noise}",
        config.task.name,
        result.policy_version,
        result.successes,
        result.episodes,
        f64::from(result.successes) / f64::from(result.episodes.max(1)),
        mean_return
    );
    Ok(())
}

/// Writes `episode,step,x,y,z_0..,target_0..,decision,reward,s_0..,a_0..` rows, one per step
/// of `episodes` (each a whole evaluation episode, one chunk).
fn write_trace(
    path: &std::path::Path,
    episodes: &[EpisodeChunk],
    policies: &Policies,
) -> std::io::Result<()> {
    use std::io::Write;
    let mut out = std::io::BufWriter::new(std::fs::File::create(path)?);
    let Some(first) = episodes.first() else {
        return out.flush();
    };
    let steps = first.rewards.len().max(1);
    let sub = first.subgoals.len() / steps;
    let action_dim = first.actions.len() / steps;
    let obs_dim = first.observations.len() / (first.rewards.len() + 1);
    // The flat agent has no subgoal space: no z or target columns (sub = 0).
    let dims = |prefix: &'static str, n: usize| (0..n).map(move |d| format!("{prefix}_{d}"));
    let header: Vec<String> = ["episode", "step", "x", "y"]
        .map(String::from)
        .into_iter()
        .chain(dims("z", sub))
        .chain(dims("target", sub))
        .chain(["decision", "reward"].map(String::from))
        .chain(dims("s", obs_dim))
        .chain(dims("a", action_dim))
        .collect();
    writeln!(out, "{}", header.join(","))?;
    for (episode, chunk) in episodes.iter().enumerate() {
        let states = &chunk.observations[..chunk.rewards.len() * obs_dim];
        let z = policies.encode_trajectory(states);
        for (t, reward) in chunk.rewards.iter().enumerate() {
            let (s, z_t) = (&states[t * obs_dim..], &z[t * sub..(t + 1) * sub]);
            let target = z_t
                .iter()
                .zip(&chunk.subgoals[t * sub..])
                .map(|(z, sg)| z + sg);
            let decision = chunk.high_level.iter().any(|d| d.step as usize == t);
            let numbers: Vec<String> = [s[0], s[1]]
                .into_iter()
                .chain(z_t.iter().copied())
                .chain(target)
                .map(|v| v.to_string())
                .collect();
            let state_and_action: Vec<String> = s[..obs_dim]
                .iter()
                .chain(&chunk.actions[t * action_dim..(t + 1) * action_dim])
                .map(|v| v.to_string())
                .collect();
            writeln!(
                out,
                "{episode},{t},{},{},{reward},{}",
                numbers.join(","),
                u8::from(decision),
                state_and_action.join(",")
            )?;
        }
    }
    out.flush()
}
