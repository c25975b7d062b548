//! `csr plot`: learning curves (here) and the learned subgoal space ([`subgoals`]).
//!
//! `csr plot curves`: learning curves of runs against env steps, as the paper's Fig. 4 draws
//! them: the mean over seeds and its 95% confidence interval (Student t, section V-B), one
//! colour per config, every curve smoothed alike.
//!
//! A path given is a run folder (it holds `metrics.csv`) or a folder of run folders (a sweep).
//! Runs are grouped by their resolved config less `learner.seed`; a group's legend is what its
//! config sets differently from the others, or its runs' folder names when that is too long for
//! a line. Each run's (smoothed) values are put in bins of env steps, one bin as wide as the
//! longest of the runs' median gaps between logged values (an evaluation interval, or an
//! episode for per-episode metrics). A run's value in a bin is the mean of its values there,
//! or, in a bin it logged nothing in between its first and its last, the value it held last;
//! a bin's point is the mean over the runs that reach it, at the mean of the steps logged in it.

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
    /// Group the runs by this setting (`method`, or `section.key` as in the config, e.g.
    /// `representation.updates_per_round`; repeatable) instead of by their whole config, and
    /// name each curve by its value: `--group-by method` gives one curve per method.
    #[arg(long, value_name = "SETTING")]
    group_by: Vec<String>,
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

/// Refuses, before any work, a PNG output path that cannot be written: not named `*.png`
/// (plotters picks the format by the extension) or in a folder that does not exist. `flag`
/// names it in the message.
pub(crate) fn check_png_output(flag: &str, out: &Path) -> Result<(), CliError> {
    let usage = |why: String| Err(CliError::Usage(anyhow!("{flag} {}: {why}", out.display())));
    let png = out
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("png"));
    if !png {
        return usage("the plot is a PNG file: name it *.png".into());
    }
    match out.parent() {
        Some(folder) if !folder.as_os_str().is_empty() && !folder.is_dir() => {
            usage(format!("the folder {} does not exist", folder.display()))
        }
        _ => Ok(()),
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
    check_png_output("--out", &args.out)?;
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
        let label = match (&config, args.group_by.is_empty()) {
            (_, true) => None,
            (Some(config), false) => Some(settings_label(config, &args.group_by).map_err(usage)?),
            (None, false) => {
                return Err(usage(anyhow!(
                    "--group-by: {} has no config.toml to read the settings from",
                    run.display()
                )));
            }
        };
        let key = match (&label, &config) {
            (Some(label), _) => label.clone(),
            (None, Some(config)) => config.to_toml_string(),
            (None, None) => format!("run {}", run.display()),
        };
        let group = groups.entry(key).or_insert_with(|| Group {
            config: config.clone(),
            label,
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

/// The runs of one config (or of one value of `--group-by`): each run's `(env_step, value)`
/// series.
struct Group {
    config: Option<Config>,
    /// Its name in the legend when the runs are grouped by `--group-by`.
    label: Option<String>,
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

/// The `(env_step, value)` rows of `metric` in a `metrics.csv`.
fn read_metric(csv: &Path, metric: &str) -> anyhow::Result<Vec<(f64, f64)>> {
    let rows = csr_learner::metrics::read_rows(csv)?;
    Ok(rows
        .into_iter()
        .filter(|row| row.key == metric)
        .map(|row| (row.env_step as f64, row.value))
        .collect())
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

/// A `--group-by` group's name: the value of the one setting (a string without its quotes),
/// or `key = value` of each of several; a setting the config does not have is an error.
fn settings_label(config: &Config, keys: &[String]) -> anyhow::Result<String> {
    let flat = flatten(config);
    let values = keys
        .iter()
        .map(|key| {
            let value = flat.get(key).ok_or_else(|| {
                anyhow!(
                    "--group-by {key}: no such setting (`method`, or `section.key` as in a config)"
                )
            })?;
            Ok((key, value.trim_matches('"')))
        })
        .collect::<anyhow::Result<Vec<_>>>()?;
    Ok(match &values[..] {
        [(_, value)] => value.to_string(),
        _ => values
            .iter()
            .map(|(key, value)| format!("{key} = {value}"))
            .collect::<Vec<_>>()
            .join(", "),
    })
}

/// One legend line per group: its `--group-by` name, or else the `section.key = value`
/// settings in which its config differs from the others (the task name when all agree; its run
/// folders' names when the settings would not fit a line), and the number of runs.
fn legend_labels(groups: &[Group]) -> Vec<String> {
    let flat: Vec<BTreeMap<String, String>> = groups
        .iter()
        .map(|g| g.config.as_ref().map(flatten).unwrap_or_default())
        .collect();
    groups
        .iter()
        .zip(&flat)
        .map(|(group, settings)| {
            if let Some(label) = &group.label {
                return format!("{label} ({})", run_count(&group.series));
            }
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

/// `n = N`, and how many runs go on past the end of the shortest when some log beyond it by
/// more than a bin (a curve's last points are then the mean of fewer runs):
/// `n = 5; 2 past 1.00M steps`.
fn run_count(series: &[Vec<(f64, f64)>]) -> String {
    let width = bin_width(series);
    let last = |s: &Vec<(f64, f64)>| s.last().map_or(0.0, |p| p.0);
    let end = series.iter().map(last).fold(f64::INFINITY, f64::min);
    let longer = series.iter().filter(|s| last(s) > end + width).count();
    if longer == 0 {
        return format!("n = {}", series.len());
    }
    let at = if end >= 1e6 {
        format!("{:.2}M", end / 1e6)
    } else {
        format!("{:.0}k", end / 1e3)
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

/// A group's curve: per bin of env steps, the step, the mean value and the CI half-width.
struct Curve {
    points: Vec<(f64, f64, f64)>,
}

/// What the runs of a group have in one bin of env steps.
#[derive(Default)]
struct Bin {
    /// The value of each run that reaches the bin.
    values: Vec<f64>,
    /// The sum and the number of the env steps logged in the bin.
    steps: (f64, f64),
}

impl Curve {
    fn of(series: &[Vec<(f64, f64)>], smooth: usize) -> Self {
        let width = bin_width(series);
        let mut bins: BTreeMap<i64, Bin> = BTreeMap::new();
        for s in series {
            let values: Vec<f64> = s.iter().map(|p| p.1).collect();
            // the sum and the number of the run's values in each bin it logged in
            let mut own: BTreeMap<i64, (f64, f64)> = BTreeMap::new();
            for (p, v) in s.iter().zip(moving_average(&values, smooth)) {
                let bin = (p.0 / width).round() as i64;
                let (sum, count) = own.entry(bin).or_default();
                *sum += v;
                *count += 1.0;
                let steps = &mut bins.entry(bin).or_default().steps;
                steps.0 += p.0;
                steps.1 += 1.0;
            }
            let (Some(&first), Some(&last)) = (own.keys().next(), own.keys().next_back()) else {
                continue;
            };
            // from its first bin to its last, a bin it did not log in holds its last value
            let mut held = 0.0;
            for bin in first..=last {
                if let Some((sum, count)) = own.get(&bin) {
                    held = sum / count;
                }
                bins.entry(bin).or_default().values.push(held);
            }
        }
        let points = bins
            .into_iter()
            .map(|(bin, Bin { values, steps })| {
                let (mean, half) = mean_and_ci95(&values);
                // at the mean of the steps logged there (the bin's centre if none was)
                let step = if steps.1 > 0.0 {
                    steps.0 / steps.1
                } else {
                    bin as f64 * width
                };
                (step, mean, half)
            })
            .collect();
        Self { points }
    }
}

/// The env steps one bin of a curve spans: the longest of the runs' median gaps between
/// consecutive logged values (1 when no run has two).
fn bin_width(series: &[Vec<(f64, f64)>]) -> f64 {
    let median_gap = |s: &Vec<(f64, f64)>| {
        let mut gaps: Vec<f64> = s.windows(2).map(|w| w[1].0 - w[0].0).collect();
        gaps.sort_by(f64::total_cmp);
        gaps.get(gaps.len() / 2).copied()
    };
    series
        .iter()
        .filter_map(median_gap)
        .fold(0.0, f64::max)
        .max(1.0)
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
    fn curves_average_runs_that_log_at_different_rates_at_the_same_steps() {
        // a per-episode metric: one run's episodes are 500 steps, the other's 250
        let long: Vec<(f64, f64)> = (1..=20).map(|i| (i as f64 * 500.0, 1.0)).collect();
        let short: Vec<(f64, f64)> = (1..=40).map(|i| (i as f64 * 250.0, 0.0)).collect();
        let curve = Curve::of(&[long, short], 1);
        assert_eq!(curve.points.len(), 20);
        for (i, &(step, mean, _)) in curve.points.iter().enumerate() {
            assert!((mean - 0.5).abs() < 1e-12, "bin {i}: {mean}");
            // 500 (i + 1) twice and 500 (i + 1) - 250 once
            let expected = (i + 1) as f64 * 500.0 - 250.0 / 3.0;
            assert!((step - expected).abs() < 1e-9, "bin {i} at {step}");
        }
        assert_eq!(
            run_count(&[
                (1..=20).map(|i| (i as f64 * 500.0, 1.0)).collect(),
                (1..=40).map(|i| (i as f64 * 250.0, 0.0)).collect(),
            ]),
            "n = 2",
            "both end at 10k steps"
        );
    }

    #[test]
    fn curves_average_the_values_of_runs_of_unequal_length_bin_by_bin() {
        let a = vec![(100.0, 0.0), (200.0, 1.0)];
        let b = vec![(110.0, 1.0)];
        let curve = Curve::of(&[a, b], 1);
        assert_eq!(curve.points.len(), 2);
        assert_eq!((curve.points[0].0, curve.points[0].1), (105.0, 0.5));
        assert_eq!(curve.points[1], (200.0, 1.0, 0.0), "b has ended");
    }

    #[test]
    fn a_run_with_no_value_in_a_bin_holds_its_last_one_there() {
        let a = vec![
            (100.0, 0.0),
            (200.0, 0.0),
            (300.0, 0.0),
            (400.0, 0.0),
            (600.0, 0.0),
        ];
        let b: Vec<(f64, f64)> = (1..=6).map(|i| (i as f64 * 100.0, 1.0)).collect();
        let curve = Curve::of(&[a, b], 1);
        assert_eq!(curve.points.len(), 6);
        assert_eq!((curve.points[4].0, curve.points[4].1), (500.0, 0.5));
        assert!(curve.points[4].2 > 0.0, "two runs there: an interval");
    }

    #[test]
    fn legends_name_the_differing_settings_or_the_runs_when_too_long() {
        let group = |edit: fn(&mut Config), name: &str| {
            let mut config = Config::from_toml_str("version = 1", "test").unwrap();
            edit(&mut config);
            Group {
                config: Some(config),
                label: None,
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
    fn a_group_by_label_is_the_value_of_one_setting_or_the_settings_of_several() {
        let mut config = Config::from_toml_str("version = 1", "test").unwrap();
        config.method = csr_config::Method::Lesson;
        let label = |keys: &[&str]| {
            let keys: Vec<String> = keys.iter().map(|k| k.to_string()).collect();
            settings_label(&config, &keys)
        };
        assert_eq!(label(&["method"]).unwrap(), "lesson");
        assert_eq!(
            label(&["method", "exploration.rnd"]).unwrap(),
            "method = lesson, exploration.rnd = true"
        );
        let err = label(&["td3.nothing"]).unwrap_err().to_string();
        assert!(
            err.starts_with("--group-by td3.nothing: no such setting"),
            "{err}"
        );
        // The label names the curve in the legend, with its run count.
        let group = Group {
            config: Some(config.clone()),
            label: Some("lesson".into()),
            names: vec!["s0".into()],
            series: vec![vec![(1.0, 0.0)], vec![(1.0, 1.0)]],
        };
        assert_eq!(legend_labels(&[group]), ["lesson (n = 2)"]);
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
