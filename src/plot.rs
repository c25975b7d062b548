//! `csr plot`: learning curves (here) and the learned subgoal space ([`subgoals`]).
//!
//! `csr plot curves`: learning curves of runs against env steps, as the paper's Fig. 4 draws
//! them: the mean over seeds and its 95% confidence interval (Student t, section V-B), one
//! colour per config, every curve smoothed alike.
//!
//! A path given is a run folder (it holds `metrics.csv`) or a folder of run folders (a sweep).
//! Runs are grouped by their resolved config less `learner.seed`; a group's legend is what its
//! config sets differently from the others, or its runs' folder names when that is too long for
//! a line. The k-th logged value of each run is averaged with
//! the k-th of the other runs of its group, at the mean of their env steps (evaluations come
//! every `eval_every_steps`, each a few steps apart between runs).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{Context, anyhow};
use clap::{Args, Subcommand};
use csr_config::Config;
use plotters::prelude::*;
use statrs::distribution::{ContinuousCDF, StudentsT};

use crate::CliError;

mod subgoals;

/// `csr plot ...`.
#[derive(Debug, Subcommand)]
pub enum PlotCommand {
    /// Learning curves of runs or sweeps against env steps: mean and 95% CI over seeds.
    Curves(CurvesArgs),
    /// The learned subgoal space phi_c over the maze, one panel per checkpoint or run (Fig. 6-9).
    Subgoals(subgoals::SubgoalsArgs),
}

/// Flags of `csr plot curves`.
#[derive(Debug, Args)]
pub struct CurvesArgs {
    /// Run folders, or folders of run folders (sweeps).
    #[arg(required = true, value_name = "RUN_OR_SWEEP")]
    runs: Vec<PathBuf>,
    /// The PNG to write.
    #[arg(short, long)]
    out: PathBuf,
    /// The metric to draw (a key of `metrics.csv`).
    #[arg(long, default_value = "eval/success_rate")]
    metric: String,
    /// Trailing moving average over this many logged values, the same for every curve.
    #[arg(long, default_value_t = 1)]
    smooth: usize,
    /// A TrueType font for the axes and the legend.
    #[arg(
        long,
        default_value = "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf"
    )]
    font: PathBuf,
}

/// Runs `csr plot`.
pub fn run(command: PlotCommand) -> Result<(), CliError> {
    match command {
        PlotCommand::Curves(args) => curves(&args),
        PlotCommand::Subgoals(args) => subgoals::subgoals(&args),
    }
}

/// Registers the TrueType font at `path` as plotters' `sans-serif`.
fn register_font(path: &Path) -> Result<(), CliError> {
    let usage = CliError::Usage;
    let font = std::fs::read(path)
        .with_context(|| format!("--font {}", path.display()))
        .map_err(usage)?;
    plotters::style::register_font("sans-serif", FontStyle::Normal, Box::leak(font.into()))
        .map_err(|_| usage(anyhow!("--font {}: not a TrueType font", path.display())))
}

fn curves(args: &CurvesArgs) -> Result<(), CliError> {
    let usage = |e: anyhow::Error| CliError::Usage(e);
    if args.smooth == 0 {
        return Err(usage(anyhow!("--smooth must be at least 1")));
    }
    register_font(&args.font)?;
    let runs = discover_runs(&args.runs).map_err(usage)?;
    let mut groups: BTreeMap<String, Group> = BTreeMap::new();
    for run in &runs {
        let series = read_metric(&run.join("metrics.csv"), &args.metric).map_err(usage)?;
        if series.is_empty() {
            return Err(usage(anyhow!(
                "{}: no `{}` values in metrics.csv",
                run.display(),
                args.metric
            )));
        }
        let config = run_config(run).map_err(usage)?;
        let key = config
            .as_ref()
            .map_or_else(|| format!("run {}", run.display()), |c| c.to_toml_string());
        let group = groups.entry(key).or_insert_with(|| Group {
            config: config.clone(),
            names: Vec::new(),
            series: Vec::new(),
        });
        group.series.push(series);
        group.names.push(
            run.file_name()
                .map_or_else(|| run.display().to_string(), |n| n.to_string_lossy().into()),
        );
    }
    let groups: Vec<Group> = groups.into_values().collect();
    let labels = legend_labels(&groups);
    let curves: Vec<Curve> = groups
        .iter()
        .map(|g| Curve::of(&g.series, args.smooth))
        .collect();
    draw(&curves, &labels, &args.metric, &args.out)?;
    eprintln!(
        "wrote {} ({} runs in {} groups)",
        args.out.display(),
        runs.len(),
        groups.len()
    );
    Ok(())
}

/// The runs of one config: each run's `(env_step, value)` series.
struct Group {
    config: Option<Config>,
    /// The folder names of its runs.
    names: Vec<String>,
    series: Vec<Vec<(f64, f64)>>,
}

/// The run folders among `paths`: each path that holds a `metrics.csv`, else each of its
/// subfolders that does (sorted).
fn discover_runs(paths: &[PathBuf]) -> anyhow::Result<Vec<PathBuf>> {
    let mut runs = Vec::new();
    for path in paths {
        if path.join("metrics.csv").is_file() {
            runs.push(path.clone());
            continue;
        }
        let entries = std::fs::read_dir(path)
            .with_context(|| format!("{}: neither a run nor a sweep folder", path.display()))?;
        let mut inner: Vec<PathBuf> = entries
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.join("metrics.csv").is_file())
            .collect();
        if inner.is_empty() {
            return Err(anyhow!(
                "{}: holds no metrics.csv, nor do its subfolders",
                path.display()
            ));
        }
        inner.sort();
        runs.extend(inner);
    }
    Ok(runs)
}

/// The `(env_step, value)` rows of `metric` in a long-format `metrics.csv`
/// (`env_step,wall_seconds,key,value`).
fn read_metric(csv: &Path, metric: &str) -> anyhow::Result<Vec<(f64, f64)>> {
    let text = std::fs::read_to_string(csv).with_context(|| csv.display().to_string())?;
    let mut rows = Vec::new();
    for (n, line) in text.lines().enumerate().skip(1) {
        let fields: Vec<&str> = line.split(',').collect();
        let [step, _, key, value] = fields[..] else {
            return Err(anyhow!("{}:{}: not 4 fields", csv.display(), n + 1));
        };
        if key == metric {
            let parse = |s: &str| {
                s.parse::<f64>()
                    .with_context(|| format!("{}:{}: `{s}` is not a number", csv.display(), n + 1))
            };
            rows.push((parse(step)?, parse(value)?));
        }
    }
    Ok(rows)
}

/// The resolved config of a run, with `learner.seed` cleared so that seeds of one config
/// group together: `config.toml`, else `checkpoint/config.toml`; `None` when neither exists.
fn run_config(run: &Path) -> anyhow::Result<Option<Config>> {
    for path in [run.join("config.toml"), run.join("checkpoint/config.toml")] {
        if path.is_file() {
            let mut config = Config::load(&path)?;
            config.learner.seed = 0;
            return Ok(Some(config));
        }
    }
    Ok(None)
}

/// The longest legend line made of settings; past it a group is named by its run folders.
const LEGEND_CHARS: usize = 70;

/// One legend line per group: the `section.key = value` settings in which its config differs
/// from the others (the task name when all agree; its run folders' names when the settings
/// would not fit a line), and the number of runs.
fn legend_labels(groups: &[Group]) -> Vec<String> {
    let flat: Vec<BTreeMap<String, String>> = groups
        .iter()
        .map(|g| g.config.as_ref().map(flatten).unwrap_or_default())
        .collect();
    groups
        .iter()
        .zip(&flat)
        .map(|(group, settings)| {
            let differing: Vec<String> = settings
                .iter()
                .filter(|(key, value)| flat.iter().any(|other| other.get(*key) != Some(*value)))
                .map(|(key, value)| format!("{key} = {value}"))
                .collect();
            let method = differing
                .iter()
                .find(|setting| setting.starts_with("method = "));
            let name = match (&group.config, differing.is_empty(), method) {
                (_, false, _) if differing.join(", ").len() <= LEGEND_CHARS => differing.join(", "),
                // methods differ in many settings: the method names the group
                (_, false, Some(method)) => {
                    format!("{method} and {} more settings", differing.len() - 1)
                }
                (_, false, None) => group.names.join(" "),
                (Some(config), true, _) => config.task.name.clone(),
                (None, true, _) => "run without a config".to_string(),
            };
            format!("{name} ({})", run_count(&group.series))
        })
        .collect()
}

/// `n = N`, and how many runs go on past the shortest when some have more logged values than
/// others (a curve's point `i` is the mean of the runs with an `i`-th value, so its last
/// points are then the mean of fewer runs): `n = 5; 2 past 1.00M steps`.
fn run_count(series: &[Vec<(f64, f64)>]) -> String {
    let shortest = series.iter().map(Vec::len).min().unwrap_or(0);
    let longer = series.iter().filter(|s| s.len() > shortest).count();
    if longer == 0 || shortest == 0 {
        return format!("n = {}", series.len());
    }
    // the curve's step at the last point all runs share, as `Curve::of` averages it
    let step = series.iter().map(|s| s[shortest - 1].0).sum::<f64>() / series.len() as f64;
    let at = if step >= 1e6 {
        format!("{:.2}M", step / 1e6)
    } else {
        format!("{:.0}k", step / 1e3)
    };
    format!("n = {}; {longer} past {at} steps", series.len())
}

/// `section.key -> value` for every setting of a config.
fn flatten(config: &Config) -> BTreeMap<String, String> {
    let value: toml::Value = toml::from_str(&config.to_toml_string()).expect("a resolved config");
    let mut out = BTreeMap::new();
    if let toml::Value::Table(sections) = value {
        for (section, table) in sections {
            match table {
                toml::Value::Table(keys) => {
                    for (key, v) in keys {
                        out.insert(format!("{section}.{key}"), v.to_string());
                    }
                }
                other => {
                    out.insert(section, other.to_string());
                }
            }
        }
    }
    out
}

/// A group's curve: per logged index, the mean step, the mean value and the CI half-width.
struct Curve {
    points: Vec<(f64, f64, f64)>,
}

impl Curve {
    fn of(series: &[Vec<(f64, f64)>], smooth: usize) -> Self {
        let smoothed: Vec<Vec<(f64, f64)>> = series
            .iter()
            .map(|s| {
                let values: Vec<f64> = s.iter().map(|p| p.1).collect();
                s.iter()
                    .zip(moving_average(&values, smooth))
                    .map(|(p, v)| (p.0, v))
                    .collect()
            })
            .collect();
        let longest = smoothed.iter().map(Vec::len).max().unwrap_or(0);
        let points = (0..longest)
            .map(|i| {
                let at: Vec<(f64, f64)> =
                    smoothed.iter().filter_map(|s| s.get(i).copied()).collect();
                let step = at.iter().map(|p| p.0).sum::<f64>() / at.len() as f64;
                let values: Vec<f64> = at.iter().map(|p| p.1).collect();
                let (mean, half) = mean_and_ci95(&values);
                (step, mean, half)
            })
            .collect();
        Self { points }
    }
}

/// Trailing moving average over `window` values (fewer at the start).
fn moving_average(values: &[f64], window: usize) -> Vec<f64> {
    (0..values.len())
        .map(|i| {
            let from = (i + 1).saturating_sub(window);
            values[from..=i].iter().sum::<f64>() / (i + 1 - from) as f64
        })
        .collect()
}

/// The mean of `samples` and the half-width of its 95% confidence interval,
/// `t_{0.975, n-1} s / sqrt(n)` with `s` the sample standard deviation (0 for one sample).
fn mean_and_ci95(samples: &[f64]) -> (f64, f64) {
    let n = samples.len() as f64;
    let mean = samples.iter().sum::<f64>() / n;
    if samples.len() < 2 {
        return (mean, 0.0);
    }
    let variance = samples.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0);
    let t = StudentsT::new(0.0, 1.0, n - 1.0)
        .expect("n - 1 >= 1 degrees of freedom")
        .inverse_cdf(0.975);
    (mean, t * variance.sqrt() / n.sqrt())
}

fn draw(curves: &[Curve], labels: &[String], metric: &str, out: &Path) -> anyhow::Result<()> {
    let root = BitMapBackend::new(out, (960, 600)).into_drawing_area();
    root.fill(&WHITE)?;
    let points = curves.iter().flat_map(|c| &c.points);
    let max_step = points.clone().map(|p| p.0).fold(1.0, f64::max);
    let (lo, hi) = points.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
        (lo.min(p.1 - p.2), hi.max(p.1 + p.2))
    });
    let (lo, hi) = if metric.ends_with("success_rate") {
        (0.0, 1.0)
    } else if hi > lo {
        (lo - 0.05 * (hi - lo), hi + 0.05 * (hi - lo))
    } else {
        (lo - 1.0, hi + 1.0)
    };
    let mut chart = ChartBuilder::on(&root)
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(60)
        .caption(metric, ("sans-serif", 22))
        .build_cartesian_2d(0.0..max_step, lo..hi)?;
    chart
        .configure_mesh()
        .x_desc("env steps")
        .y_desc(metric)
        .label_style(("sans-serif", 15))
        .x_label_formatter(&|x| format!("{:.0}k", x / 1000.0))
        .draw()?;
    for (k, (curve, label)) in curves.iter().zip(labels).enumerate() {
        let colour = Palette99::pick(k).to_rgba();
        let band: Vec<(f64, f64)> = curve
            .points
            .iter()
            .map(|p| (p.0, p.1 + p.2))
            .chain(curve.points.iter().rev().map(|p| (p.0, p.1 - p.2)))
            .collect();
        chart.draw_series([Polygon::new(band, colour.mix(0.2).filled())])?;
        chart
            .draw_series(LineSeries::new(
                curve.points.iter().map(|p| (p.0, p.1)),
                colour.stroke_width(2),
            ))?
            .label(label.as_str())
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], colour.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .label_font(("sans-serif", 14))
        .position(SeriesLabelPosition::UpperLeft)
        .draw()?;
    root.present()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_confidence_interval_by_hand() {
        // 0.2, 0.4, 0.6: mean 0.4, s = 0.2, t_{0.975, 2} = 4.302653: half-width 0.496828.
        let (mean, half) = mean_and_ci95(&[0.2, 0.4, 0.6]);
        assert!((mean - 0.4).abs() < 1e-12);
        assert!(
            (half - 4.302_653 * 0.2 / 3f64.sqrt()).abs() < 1e-5,
            "{half}"
        );
        assert_eq!(mean_and_ci95(&[0.7]), (0.7, 0.0), "one seed: no interval");
    }

    #[test]
    fn smoothing_by_hand() {
        let smoothed = moving_average(&[0.0, 1.0, 2.0, 6.0], 2);
        assert_eq!(smoothed, [0.0, 0.5, 1.5, 4.0]);
        assert_eq!(moving_average(&[3.0, 5.0], 1), [3.0, 5.0]);
    }

    #[test]
    fn curves_average_the_kth_values_of_runs_of_unequal_length() {
        let a = vec![(100.0, 0.0), (200.0, 1.0)];
        let b = vec![(110.0, 1.0)];
        let curve = Curve::of(&[a, b], 1);
        assert_eq!(curve.points.len(), 2);
        assert_eq!((curve.points[0].0, curve.points[0].1), (105.0, 0.5));
        assert_eq!(curve.points[1], (200.0, 1.0, 0.0));
    }

    #[test]
    fn legends_name_the_differing_settings_or_the_runs_when_too_long() {
        let group = |edit: fn(&mut Config), name: &str| {
            let mut config = Config::from_toml_str("version = 1", "test").unwrap();
            edit(&mut config);
            Group {
                config: Some(config),
                names: vec![name.to_string()],
                series: vec![vec![(1.0, 0.0)]],
            }
        };
        let labels = legend_labels(&[
            group(|_| {}, "a"),
            group(|c| c.exploration.rnd = false, "b"),
        ]);
        assert_eq!(
            labels,
            [
                "exploration.rnd = true (n = 1)",
                "exploration.rnd = false (n = 1)"
            ]
        );
        let many = |c: &mut Config| {
            c.exploration.rnd = false;
            c.td3.actor_lr = 0.5;
            c.td3.critic_lr = 0.5;
            c.hierarchy.hindsight_goals = 3;
        };
        let labels = legend_labels(&[group(|_| {}, "plain"), group(many, "changed")]);
        assert_eq!(labels, ["plain (n = 1)", "changed (n = 1)"]);
        let lesson = |c: &mut Config| {
            c.method = csr_config::Method::Lesson;
            c.exploration.rnd = false;
            c.td3.actor_lr = 0.5;
            c.td3.critic_lr = 0.5;
            c.hierarchy.hindsight_goals = 3;
        };
        let labels = legend_labels(&[group(|_| {}, "s0"), group(lesson, "s0")]);
        assert_eq!(
            labels,
            [
                "method = \"csr\" and 4 more settings (n = 1)",
                "method = \"lesson\" and 4 more settings (n = 1)"
            ]
        );
    }

    #[test]
    fn the_run_count_says_how_many_runs_go_on_past_the_earliest_end() {
        // evaluations every 50k: runs to 1M have 20, runs resumed to 1.2M have 24
        let run = |evaluations: usize, last: f64| -> Vec<(f64, f64)> {
            let mut s: Vec<(f64, f64)> = (1..evaluations).map(|i| (i as f64 * 5e4, 0.0)).collect();
            s.push((last, 1.0));
            s
        };
        assert_eq!(run_count(&[run(20, 1e6), run(20, 1_000_188.0)]), "n = 2");
        assert_eq!(
            run_count(&[
                run(20, 1_000_188.0),
                run(24, 1.2e6),
                run(20, 1_000_089.0),
                run(24, 1.2e6)
            ]),
            "n = 4; 2 past 1.00M steps"
        );
        assert_eq!(
            run_count(&[run(4, 2e5), run(6, 3e5)]),
            "n = 2; 1 past 200k steps"
        );
    }
}
