//! `csr tasks`: list the task suite, render a maze, write a task's MJCF.

use std::path::Path;

use anyhow::{Context, anyhow};
use clap::Args;
use csr_tasks::maze::{Cell, Maze};
use csr_tasks::{TaskName, TaskOptions, make};
use plotters::prelude::*;

use crate::CliError;

/// Flags of `csr tasks`.
#[derive(Debug, Args)]
pub struct TasksArgs {
    /// Write a top-down PNG of TASK's maze (walls, start, goal and its success radius).
    #[arg(long, num_args = 2, value_names = ["TASK", "OUT_PNG"])]
    render: Option<Vec<String>>,
    /// Write TASK's generated MJCF model to OUT_XML.
    #[arg(long, num_args = 2, value_names = ["TASK", "OUT_XML"])]
    mjcf: Option<Vec<String>>,
    /// Distractor dimensions to include in the listed observation sizes.
    #[arg(long, default_value_t = 0)]
    distractors: usize,
}

/// Runs `csr tasks`.
pub fn run(args: TasksArgs) -> Result<(), CliError> {
    let opts = TaskOptions {
        distractors: args.distractors,
        ..Default::default()
    };
    if let Some([task, out]) = args.mjcf.as_deref() {
        let t = make(task, opts.clone()).map_err(|e| CliError::Usage(anyhow!("{e}")))?;
        std::fs::write(out, t.mjcf()).with_context(|| format!("writing {out}"))?;
        println!("wrote the MJCF of {task} to {out}");
    }
    if let Some([task, out]) = args.render.as_deref() {
        let name: TaskName = task.parse().map_err(|e| CliError::Usage(anyhow!("{e}")))?;
        crate::plot::check_png_output("--render", Path::new(out))?;
        let maze = name
            .maze()
            .ok_or_else(|| CliError::Usage(anyhow!("{name} has no maze layout to render")))?;
        let radius = make(task, opts.clone())
            .map_err(|e| CliError::Runtime(e.into()))?
            .spec()
            .success_radius;
        render(&maze, radius, Path::new(out)).with_context(|| format!("rendering {out}"))?;
        println!("wrote a top-down picture of {task} to {out}");
    }
    if args.mjcf.is_none() && args.render.is_none() {
        list(&opts)?;
    }
    Ok(())
}

fn list(opts: &TaskOptions) -> Result<(), CliError> {
    println!(
        "{:<20} {:>4} {:>4} {:>4} {:>6} {:>12} {:>7} {:>10}",
        "task", "obs", "act", "goal", "steps", "eval goal", "radius", "dt x skip"
    );
    for name in TaskName::ALL {
        let t =
            csr_tasks::Task::new(name, opts.clone()).map_err(|e| CliError::Runtime(e.into()))?;
        let s = t.spec();
        println!(
            "{:<20} {:>4} {:>4} {:>4} {:>6} {:>12} {:>7} {:>10}",
            name.as_str(),
            s.obs_dim,
            s.action_dim,
            s.goal_dim,
            s.max_episode_steps,
            s.eval_goal.to_string(),
            s.success_radius,
            format!("{} x {}", s.timestep, s.frame_skip),
        );
    }
    Ok(())
}

/// Draws walls (brown), the movable block (orange), the start (blue) and the evaluation goal
/// with its success radius (green), y up.
fn render(maze: &Maze, success_radius: f64, out: &Path) -> anyhow::Result<()> {
    const PX_PER_CELL: u32 = 60;
    let (w, h) = (
        maze.ncols() as u32 * PX_PER_CELL,
        maze.nrows() as u32 * PX_PER_CELL,
    );
    let root = BitMapBackend::new(out, (w, h)).into_drawing_area();
    root.fill(&WHITE)?;
    let half = maze.scale() / 2.0;
    let lo = maze.center((0, 0));
    let hi = maze.center((maze.nrows() - 1, maze.ncols() - 1));
    let mut chart = ChartBuilder::on(&root).build_cartesian_2d(
        (lo[0] - half)..(hi[0] + half),
        (lo[1] - half)..(hi[1] + half),
    )?;
    let cell_rect = |cell, shrink: f64, style: ShapeStyle| {
        let [x, y] = maze.center(cell);
        let s = half - shrink;
        Rectangle::new([(x - s, y - s), (x + s, y + s)], style)
    };
    let wall = RGBColor(140, 100, 60).filled();
    chart.draw_series(maze.cells_of(Cell::Wall).map(|c| cell_rect(c, 0.0, wall)))?;
    let block = RGBColor(230, 110, 40).filled();
    chart.draw_series(
        maze.cells_of(Cell::Block)
            .map(|c| cell_rect(c, 0.05 * maze.scale(), block)),
    )?;
    let px_per_unit = f64::from(PX_PER_CELL) / maze.scale();
    for cell in maze.cells_of(Cell::Goal) {
        let [x, y] = maze.center(cell);
        let r = (success_radius * px_per_unit) as i32;
        chart.draw_series([Circle::new((x, y), r, GREEN.mix(0.4).filled())])?;
        chart.draw_series([Circle::new((x, y), 5, GREEN.filled())])?;
    }
    let [sx, sy] = maze.center(maze.start());
    chart.draw_series([Circle::new((sx, sy), 8, BLUE.filled())])?;
    root.present()?;
    Ok(())
}
