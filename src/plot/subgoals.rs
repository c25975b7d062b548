//! `csr plot subgoals`: the learned subgoal space as the paper's Fig. 6-9 draw it. The robot is
//! placed, in its default pose, on a grid of points over the maze's free cells; each state is
//! mapped by a checkpoint's `phi_c` and scattered in 2-d, coloured by how far its cell is from
//! the start along the maze, with the start and the evaluation goal marked. One panel per
//! checkpoint (drift over training) or per run (seeds), after a first panel of the points in xy.
//!
//! As numbers: for each pair of panels, the residual of the best affine map from one point set
//! to the other, `sqrt(1 - R^2)` (0: the same picture up to an affine map; about 1: nothing in
//! common); and for each panel the R^2 of the best affine map from `phi_c` to the robot's xy.

use std::path::{Path, PathBuf};

use anyhow::{Context, anyhow};
use clap::Args;
use csr_agent::diagnostics::affine_r2;
use csr_agent::representation::CausalEncoder;
use csr_config::Config;
use csr_learner::checkpoint;
use csr_tasks::maze::Maze;
use plotters::prelude::*;

use crate::CliError;

/// Flags of `csr plot subgoals`.
#[derive(Debug, Args)]
pub struct SubgoalsArgs {
    /// Run folders or checkpoint folders (a run's `checkpoint/` or one of its `snapshots/`):
    /// one panel each, in this order, all of one maze task.
    #[arg(required = true, value_name = "RUN_OR_CHECKPOINT")]
    runs: Vec<PathBuf>,
    /// Panels from each run's network snapshots (`snapshots/`, one per checkpoint, from step 0)
    /// at these env steps, or `all` of them, instead of its latest checkpoint.
    #[arg(long, value_delimiter = ',', value_name = "STEPS|all")]
    checkpoints: Vec<String>,
    /// The PNG to write.
    #[arg(short, long)]
    out: PathBuf,
    /// Points per cell edge: each free cell is sampled on an n x n grid.
    #[arg(long, default_value_t = 5, value_parser = clap::value_parser!(u32).range(1..=40))]
    per_cell: u32,
    /// A TrueType font for the titles.
    #[arg(
        long,
        default_value = "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf"
    )]
    font: PathBuf,
}

/// Edge of one square panel, in pixels.
const PANEL: u32 = 420;

/// Runs `csr plot subgoals`.
pub fn subgoals(args: &SubgoalsArgs) -> Result<(), CliError> {
    let usage = CliError::Usage;
    super::check_png_output("--out", &args.out)?;
    super::register_font(&args.font)?;
    let folders = panel_folders(&args.runs, &args.checkpoints).map_err(usage)?;
    let first = checkpoint::load_config(&folders[0]).map_err(|e| usage(e.into()))?;
    let mut task = csr_tasks::from_config(&first.task).context("building the task")?;
    let maze = task.maze().cloned().ok_or_else(|| {
        usage(anyhow!(
            "task {} has no maze to place the robot in",
            first.task.name
        ))
    })?;
    let points = SamplePoints::over(&maze, args.per_cell as usize);
    let mut states = Vec::new();
    for xy in points.xy.iter().chain([&points.start, &points.goal]) {
        states.extend(task.place_robot(*xy));
    }
    let mut panels = Vec::new();
    for folder in &folders {
        let config = checkpoint::load_config(folder).map_err(|e| usage(e.into()))?;
        if config.task.name != first.task.name {
            return Err(usage(anyhow!(
                "{} is a {} run, {} a {} run: one task per plot",
                folder.display(),
                config.task.name,
                folders[0].display(),
                first.task.name
            )));
        }
        panels.push(Panel::of(folder, &config, &states).map_err(usage)?);
    }
    let xy: Vec<f32> = points.xy.iter().flat_map(|p| p.map(|v| v as f32)).collect();
    for panel in &mut panels {
        panel.r2_to_xy = affine_r2(&panel.z[..xy.len()], 2, &xy, 2);
    }
    print_numbers(&panels, points.xy.len());
    draw(&maze, &points, &panels, &args.out)
        .with_context(|| format!("drawing {}", args.out.display()))?;
    eprintln!("wrote {} ({} panels)", args.out.display(), panels.len() + 1);
    Ok(())
}

/// The checkpoint folders to draw, one per panel.
fn panel_folders(runs: &[PathBuf], steps: &[String]) -> anyhow::Result<Vec<PathBuf>> {
    let mut folders = Vec::new();
    for run in runs {
        if steps.is_empty() {
            folders.push(checkpoint::checkpoint_dir(run));
            continue;
        }
        let snapshots = checkpoint::snapshots(run)
            .with_context(|| format!("the snapshots of {}", run.display()))?;
        if snapshots.is_empty() {
            return Err(anyhow!(
                "{} has no network snapshots (one is kept at each periodic checkpoint when \
                 learner.keep_network_snapshots = true)",
                run.display()
            ));
        }
        if steps.iter().any(|s| s == "all") {
            folders.extend(snapshots.into_iter().map(|(_, dir)| dir));
            continue;
        }
        for step in steps {
            let wanted: u64 = step
                .parse()
                .map_err(|_| anyhow!("--checkpoints: `{step}` is neither an env step nor `all`"))?;
            let (_, dir) = snapshots
                .iter()
                .find(|(at, _)| *at == wanted)
                .ok_or_else(|| {
                    let have: Vec<String> = snapshots.iter().map(|(s, _)| s.to_string()).collect();
                    anyhow!(
                        "{} has no snapshot at step {wanted} (it has {})",
                        run.display(),
                        have.join(", ")
                    )
                })?;
            folders.push(dir.clone());
        }
    }
    Ok(folders)
}

/// Where the robot is placed: an n x n grid inside every free cell, each point with its cell's
/// distance from the start (in cells, along the maze), and the start and the goal.
struct SamplePoints {
    xy: Vec<[f64; 2]>,
    /// Per point, its cell's distance from the start over the largest such distance (0..=1).
    progress: Vec<f64>,
    start: [f64; 2],
    goal: [f64; 2],
}

impl SamplePoints {
    fn over(maze: &Maze, per_cell: usize) -> Self {
        let grid = maze.free_cell_grid(per_cell);
        let farthest = grid.iter().map(|p| p.distance).max().unwrap_or(0).max(1);
        let xy = grid.iter().map(|p| p.xy).collect();
        let progress = grid
            .iter()
            .map(|p| p.distance as f64 / farthest as f64)
            .collect();
        let goal = maze
            .goal_cell()
            .map_or([0.0, 0.0], |cell| maze.center(cell));
        Self {
            xy,
            progress,
            start: maze.center(maze.start()),
            goal,
        }
    }
}

/// One checkpoint's picture of the sample points.
struct Panel {
    title: String,
    /// `phi_c` of every sample point, then of the start and of the goal (row-major, 2 wide).
    z: Vec<f32>,
    r2_to_xy: Option<f64>,
}

impl Panel {
    fn of(folder: &Path, config: &Config, states: &[f32]) -> anyhow::Result<Self> {
        if !config.method.is_hierarchical() {
            return Err(anyhow!(
                "{}: a run of the flat method {:?}, which has no subgoal space to plot",
                folder.display(),
                config.method.name()
            ));
        }
        let shapes = csr_learner::run_shapes(config)?;
        let bundle = checkpoint::load_bundle(folder, config, shapes.clone())?;
        if shapes.subgoal_dim != 2 {
            return Err(anyhow!(
                "{}: a {}-d subgoal space; the plot draws 2-d ones",
                folder.display(),
                shapes.subgoal_dim
            ));
        }
        let encoder = CausalEncoder::from_bytes(
            &config.representation,
            shapes.obs_dim,
            bundle
                .network(csr_agent::networks::CAUSAL_ENCODER)
                .expect("load_bundle reads every network of the bundle"),
            csr_agent::device::Backend::default(),
        )?;
        let z = encoder.encode_rows(states)?;
        let state = checkpoint::read_state(folder)?;
        let run = run_name(folder);
        // A method whose coordinates read the states before each one (HLPS's GP): a grid of
        // states has none, so its panel is phi before that reading, and says so.
        let before_gp = if csr_agent::method::reads_recent_states(config.method) {
            ", phi before the GP"
        } else {
            ""
        };
        Ok(Self {
            title: format!("{run} at {}k steps{before_gp}", state.env_steps / 1000),
            z,
            r2_to_xy: None,
        })
    }
}

/// The name of the run a checkpoint folder belongs to: `RUN` for `RUN/checkpoint`,
/// `RUN/checkpoint.previous` and `RUN/snapshots/STEP`; the folder's own name otherwise.
fn run_name(folder: &Path) -> String {
    let name = |path: &Path| path.file_name().map(|n| n.to_string_lossy().into_owned());
    let parent = folder.parent();
    let run = match (name(folder).as_deref(), parent.and_then(name).as_deref()) {
        (Some(checkpoint::CHECKPOINT_DIR | checkpoint::PREVIOUS_DIR), _) => parent,
        (_, Some(checkpoint::SNAPSHOTS_DIR)) => parent.and_then(Path::parent),
        _ => Some(folder),
    };
    run.and_then(name)
        .unwrap_or_else(|| folder.display().to_string())
}

/// `sqrt(1 - R^2)` of the best affine map from point set `from` to `to` (both 2 wide, row by
/// row the same states): 0 for the same picture up to an affine map, about 1 for unrelated
/// ones. `None` when `to` does not vary.
fn affine_residual(from: &[f32], to: &[f32]) -> Option<f64> {
    affine_r2(from, 2, to, 2).map(|r2| (1.0 - r2).max(0.0).sqrt())
}

/// Prints, per panel, the R^2 of `phi_c` to xy, and the residual of the affine map from
/// every panel to every other.
fn print_numbers(panels: &[Panel], points: usize) {
    println!("panel\tcheckpoint\tR2 phi_c -> xy");
    for (k, panel) in panels.iter().enumerate() {
        let r2 = panel.r2_to_xy.map_or("-".into(), |r| format!("{r:.3}"));
        println!("{k}\t{}\t{r2}", panel.title);
    }
    if panels.len() < 2 {
        return;
    }
    println!("affine residual sqrt(1 - R^2) from panel (row) to panel (column), {points} points:");
    let header: Vec<String> = (0..panels.len()).map(|k| k.to_string()).collect();
    println!("\t{}", header.join("\t"));
    for (i, a) in panels.iter().enumerate() {
        let row: Vec<String> = panels
            .iter()
            .map(|b| {
                affine_residual(&a.z[..points * 2], &b.z[..points * 2])
                    .map_or("-".into(), |r| format!("{r:.3}"))
            })
            .collect();
        println!("{i}\t{}", row.join("\t"));
    }
}

fn draw(maze: &Maze, points: &SamplePoints, panels: &[Panel], out: &Path) -> anyhow::Result<()> {
    let count = panels.len() as u32 + 1;
    let root = BitMapBackend::new(out, (PANEL * count, PANEL)).into_drawing_area();
    root.fill(&WHITE)?;
    let areas = root.split_evenly((1, count as usize));
    let colours: Vec<RGBColor> = points
        .progress
        .iter()
        .map(|&p| ViridisRGB::get_color(p))
        .collect();
    let xy: Vec<(f64, f64)> = points
        .xy
        .iter()
        .chain([&points.start, &points.goal])
        .map(|p| (p[0], p[1]))
        .collect();
    let walls: Vec<[(f64, f64); 2]> = (0..maze.nrows())
        .flat_map(|i| (0..maze.ncols()).map(move |j| (i, j)))
        .filter(|&c| maze.cell(c) == csr_tasks::maze::Cell::Wall)
        .map(|c| {
            let [x, y] = maze.center(c);
            let h = maze.scale() / 2.0;
            [(x - h, y - h), (x + h, y + h)]
        })
        .collect();
    scatter(&areas[0], "maze (x, y)", &xy, &colours, &walls)?;
    for (area, panel) in areas[1..].iter().zip(panels) {
        let z: Vec<(f64, f64)> = panel
            .z
            .chunks_exact(2)
            .map(|p| (f64::from(p[0]), f64::from(p[1])))
            .collect();
        let r2 = panel.r2_to_xy.map_or("-".into(), |r| format!("{r:.2}"));
        scatter(
            area,
            &format!("{} · R² to xy {r2}", panel.title),
            &z,
            &colours,
            &[],
        )?;
    }
    root.present()?;
    Ok(())
}

/// One panel: the sample points (all but the last two) in their colours, the start (the
/// second to last, a black cross) and the goal (the last, a red star), over grey `boxes`.
fn scatter<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    title: &str,
    points: &[(f64, f64)],
    colours: &[RGBColor],
    boxes: &[[(f64, f64); 2]],
) -> anyhow::Result<()>
where
    DB::ErrorType: 'static,
{
    let corners = points
        .iter()
        .copied()
        .chain(boxes.iter().flatten().copied());
    let (lo, hi) = corners.fold(
        (
            (f64::INFINITY, f64::INFINITY),
            (f64::NEG_INFINITY, f64::NEG_INFINITY),
        ),
        |(lo, hi), (x, y)| ((lo.0.min(x), lo.1.min(y)), (hi.0.max(x), hi.1.max(y))),
    );
    let pad = 0.05 * (hi.0 - lo.0).max(hi.1 - lo.1).max(1e-6);
    let mut chart = ChartBuilder::on(area)
        .margin(10)
        .x_label_area_size(30)
        .y_label_area_size(40)
        .caption(title, ("sans-serif", 15))
        .build_cartesian_2d(lo.0 - pad..hi.0 + pad, lo.1 - pad..hi.1 + pad)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .label_style(("sans-serif", 12))
        .draw()?;
    chart.draw_series(
        boxes
            .iter()
            .map(|b| Rectangle::new(*b, RGBColor(200, 200, 200).filled())),
    )?;
    let (samples, marks) = points.split_at(points.len() - 2);
    chart.draw_series(
        samples
            .iter()
            .zip(colours)
            .map(|(p, c)| Circle::new(*p, 3, c.filled())),
    )?;
    chart.draw_series([Cross::new(marks[0], 7, BLACK.stroke_width(3))])?;
    chart.draw_series([TriangleMarker::new(marks[1], 8, RED.filled())])?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn panels_are_named_after_their_run() {
        for folder in [
            "runs/a/checkpoint",
            "runs/a/checkpoint.previous",
            "runs/a/snapshots/000100000",
            "runs/a",
        ] {
            assert_eq!(run_name(Path::new(folder)), "a", "{folder}");
        }
    }

    #[test]
    fn the_affine_residual_is_zero_for_an_affine_copy_and_large_for_a_shuffled_one() {
        let points: Vec<f32> = (0..50)
            .flat_map(|i| {
                let t = i as f32 * 0.3;
                [t.cos() * (1.0 + 0.1 * t), t.sin() * 2.0 + 0.05 * t]
            })
            .collect();
        // A rotation, a shear, a scale and a shift.
        let copy: Vec<f32> = points
            .chunks(2)
            .flat_map(|p| [0.6 * p[0] - 1.7 * p[1] + 3.0, 2.2 * p[0] + 0.4 * p[1] - 1.0])
            .collect();
        let residual = affine_residual(&points, &copy).unwrap();
        assert!(residual < 1e-3, "affine copy: {residual}");
        // The same points, each row moved to another state.
        let mut shuffled = Vec::new();
        for k in 0..50 {
            let from = (k * 17 + 5) % 50;
            shuffled.extend_from_slice(&copy[from * 2..from * 2 + 2]);
        }
        let residual = affine_residual(&points, &shuffled).unwrap();
        assert!(residual > 0.8, "shuffled copy: {residual}");
    }
}
