//! `hhma sweep`: one or two scenario keys over lists of values, every planner in
//! every cell (each combination of values), with 95 % confidence intervals — the
//! link-degradation experiments. Every cell runs the same seeds (common random
//! numbers), so cells differ by the swept keys rather than by luck.
//!
//! Written into `--out`:
//! - one key: `sweep.csv` (`value,planner,episodes,…`, one row per value and
//!   planner) and `sweep.png`, success and search time against the value — lines
//!   over a numeric axis when every value is a finite number, evenly spaced
//!   categories otherwise (`ideal,kinematic`, `100,inf`);
//! - two keys A and B: `sweep.csv` whose first two columns are named after the
//!   keys (`links.acoustic.bitrate,mission.motion,planner,episodes,…`, rows by A,
//!   then B, then planner) and one `sweep-<planner>.png` per planner: heatmaps
//!   of success and search time over A (x) × B (y).

use crate::args::EpisodeArgs;
use crate::cmd::eval::{run_all, Protocol};
use crate::plot::fonts;
use crate::stats::PlannerStats;
use anyhow::{Context, Result};
use clap::ArgAction;
use hhma_agents::mission::EpisodeResult;
use hhma_agents::planner::PlannerKind;
use hhma_agents::policy::PolicyFiles;
use hhma_node::usage;
use hhma_sim::config::{parse_value, Scenario};
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    setup: EpisodeArgs,
    /// Dotted scenario key, e.g. `links.acoustic.loss` or `mission.motion`; give
    /// a second `--param` (with its own `--values`) for a two-parameter sweep.
    #[arg(long, required = true, action = ArgAction::Append)]
    param: Vec<String>,
    /// Comma-separated values of the matching `--param` (the first list for the
    /// first key): numbers (`inf` too), `true`/`false` or names (`ideal,kinematic`).
    // One string per occurrence, split here: clap 4.6's derive groups
    // occurrences (`Vec<Vec<_>>`) only behind its `unstable-v5` feature.
    #[arg(long, required = true, action = ArgAction::Append, value_name = "V1,V2,...")]
    values: Vec<String>,
    #[arg(long, default_value = "oracle")]
    planner: String,
    #[arg(long, default_value_t = 200)]
    episodes: u64,
    /// Output directory for sweep.csv and the plots.
    #[arg(long, default_value = "out/sweep")]
    out: PathBuf,
}

pub fn run(a: Args) -> Result<()> {
    let axes = axes(&a.param, &a.values)?;
    let sc = a.setup.load()?;
    let planners = a.setup.planners(&a.planner)?;
    let seed = a.setup.seed(&sc);
    let cells = cells(&sc, &a.setup.config, &axes, &planners, a.episodes, seed)?;
    println!("{}", table(&axes, &cells));
    let files = write_outputs(&a.out, &axes, &cells)?;
    let names: Vec<String> = files.iter().map(|f| f.display().to_string()).collect();
    eprintln!("wrote {}", names.join(", "));
    Ok(())
}

/// One swept key and its values, in the order given.
#[derive(Debug)]
struct Axis {
    key: String,
    values: Vec<toml::Value>,
}

impl Axis {
    /// Value `i` as the CSV, the table and the plots show it (`0.5`, `inf`, `ideal`).
    fn label(&self, i: usize) -> String {
        match &self.values[i] {
            toml::Value::String(s) => s.clone(),
            toml::Value::Float(x) => x.to_string(),
            v => v.to_string(),
        }
    }

    /// The values, if all are finite numbers: then they get a numeric axis.
    fn numbers(&self) -> Option<Vec<f64>> {
        self.values
            .iter()
            .map(|v| v.as_float().filter(|x| x.is_finite()))
            .collect()
    }
}

/// Pairs each `--param` with its `--values`: one or two keys, each once.
fn axes(params: &[String], values: &[String]) -> Result<Vec<Axis>> {
    if params.len() != values.len() {
        return Err(usage(format!(
            "each --param takes its own --values list, got {} --param and {} --values",
            params.len(),
            values.len()
        )));
    }
    if params.len() > 2 {
        return Err(usage(format!(
            "a sweep takes one or two --param, got {}",
            params.len()
        )));
    }
    if params.len() == 2 && params[0] == params[1] {
        return Err(usage(format!("--param {} given twice", params[0])));
    }
    Ok(params
        .iter()
        .zip(values)
        .map(|(key, values)| Axis {
            key: key.clone(),
            values: values.split(',').map(parse_value).collect(),
        })
        .collect())
}

/// One (values, planner) cell of a sweep.
struct Cell {
    /// The index of the cell's value on each axis.
    at: Vec<usize>,
    stats: PlannerStats,
    /// Wilson 95 % interval of the success rate.
    success_ci: (f64, f64),
    /// Normal 95 % half-width of the mean search time of the successes.
    time_ci: Option<f64>,
}

impl Cell {
    fn labels(&self, axes: &[Axis]) -> Vec<String> {
        self.at.iter().zip(axes).map(|(&i, a)| a.label(i)).collect()
    }
}

/// Wilson score interval at 95 % for k successes out of n.
fn wilson(k: usize, n: usize) -> (f64, f64) {
    if n == 0 {
        return (0.0, 1.0);
    }
    let (z, n) = (1.96f64, n as f64);
    let p = k as f64 / n;
    let denom = 1.0 + z * z / n;
    let centre = (p + z * z / (2.0 * n)) / denom;
    let half = z * (p * (1.0 - p) / n + z * z / (4.0 * n * n)).sqrt() / denom;
    ((centre - half).max(0.0), (centre + half).min(1.0))
}

fn time_half_width(eps: &[&EpisodeResult]) -> Option<f64> {
    let t: Vec<f64> = eps.iter().filter(|e| e.success).map(|e| e.time).collect();
    if t.len() < 2 {
        return None;
    }
    let n = t.len() as f64;
    let mean = t.iter().sum::<f64>() / n;
    let var = t.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0);
    Some(1.96 * (var / n).sqrt())
}

/// Runs the sweep: for each combination of values (the first axis outermost),
/// the scenario with every swept key set to its value.
fn cells(
    sc: &Scenario,
    file: &Path,
    axes: &[Axis],
    planners: &[(PlannerKind, PolicyFiles)],
    episodes: u64,
    seed: u64,
) -> Result<Vec<Cell>> {
    let points: Vec<Vec<usize>> = axes.iter().fold(vec![vec![]], |points, axis| {
        points
            .iter()
            .flat_map(|p| (0..axis.values.len()).map(move |i| [&p[..], &[i]].concat()))
            .collect()
    });
    // Check every cell first, so a bad value (or pair) fails before any work is done.
    let scenarios: Vec<Scenario> = points
        .iter()
        .map(|p| {
            p.iter().zip(axes).try_fold(sc.clone(), |s, (&i, a)| {
                s.with_value(&a.key, a.values[i].clone(), file)
            })
        })
        .collect::<Result<_, _>>()
        .map_err(usage)?;
    let mut cells = Vec::new();
    for (n, (p, s)) in points.iter().zip(&scenarios).enumerate() {
        let at: Vec<String> = p
            .iter()
            .zip(axes)
            .map(|(&i, a)| format!("{} = {}", a.key, a.label(i)))
            .collect();
        eprintln!("{} ({}/{})", at.join(", "), n + 1, points.len());
        let results = run_all(s, Protocol::Scenario, planners, episodes, seed, None)?;
        for (planner, _) in planners {
            let eps: Vec<&EpisodeResult> = results
                .iter()
                .filter(|r| r.planner == planner.name())
                .collect();
            let k = eps.iter().filter(|e| e.success).count();
            cells.push(Cell {
                at: p.clone(),
                success_ci: wilson(k, eps.len()),
                time_ci: time_half_width(&eps),
                stats: PlannerStats::of(planner.name(), &eps),
            });
        }
    }
    Ok(cells)
}

/// The Markdown table of a sweep.
fn table(axes: &[Axis], cells: &[Cell]) -> String {
    let keys: String = axes.iter().map(|a| format!("| {} ", a.key)).collect();
    let mut t = format!("{keys}| planner | success (%) | 95 % CI | mean time (s) | ± 95 % | frames sent | dropped |\n");
    t.push_str(&"|---:".repeat(axes.len()));
    t.push_str("|---|---:|---|---:|---:|---:|---:|\n");
    for c in cells {
        let s = &c.stats;
        let at: String = c.labels(axes).iter().map(|l| format!("| {l} ")).collect();
        let _ = writeln!(
            t,
            "{at}| {} | {:.1} | [{:.1}, {:.1}] | {} | {} | {} | {} |",
            s.planner,
            s.success_rate * 100.0,
            c.success_ci.0 * 100.0,
            c.success_ci.1 * 100.0,
            s.mean_success_time_s
                .map_or("—".into(), |t| format!("{t:.1}")),
            c.time_ci.map_or("—".into(), |h| format!("{h:.1}")),
            s.frames_sent,
            s.frames_dropped
        );
    }
    t
}

/// Writes sweep.csv and the plots into `dir`; returns the files written.
fn write_outputs(dir: &Path, axes: &[Axis], cells: &[Cell]) -> Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let head = match axes {
        [_] => "value".to_string(),
        _ => axes
            .iter()
            .map(|a| a.key.as_str())
            .collect::<Vec<_>>()
            .join(","),
    };
    let mut csv = format!(
        "{head},planner,episodes,success_rate,success_lo95,success_hi95,mean_success_time_s,time_halfwidth95_s,frames_sent,frames_delivered,frames_dropped\n",
    );
    for c in cells {
        let s = &c.stats;
        let opt = |x: Option<f64>| x.map_or(String::new(), |v| v.to_string());
        let _ = writeln!(
            csv,
            "{},{},{},{},{},{},{},{},{},{},{}",
            c.labels(axes).join(","),
            s.planner,
            s.episodes,
            s.success_rate,
            c.success_ci.0,
            c.success_ci.1,
            opt(s.mean_success_time_s),
            opt(c.time_ci),
            s.frames_sent,
            s.frames_delivered,
            s.frames_dropped
        );
    }
    let csv_path = dir.join("sweep.csv");
    std::fs::write(&csv_path, csv).with_context(|| format!("writing {}", csv_path.display()))?;
    let mut files = vec![csv_path];
    if let [axis] = axes {
        let png = dir.join("sweep.png");
        plot(&png, axis, cells)?;
        files.push(png);
    } else {
        for p in planners(cells) {
            let png = dir.join(format!("sweep-{p}.png"));
            let mine: Vec<&Cell> = cells.iter().filter(|c| c.stats.planner == p).collect();
            heatmap(&png, p, axes, &mine)?;
            files.push(png);
        }
    }
    Ok(files)
}

/// The planners of a sweep, in the order they ran.
fn planners(cells: &[Cell]) -> Vec<&str> {
    let mut planners: Vec<&str> = Vec::new();
    for c in cells {
        if !planners.contains(&c.stats.planner.as_str()) {
            planners.push(&c.stats.planner);
        }
    }
    planners
}

const COLOURS: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
];

type Chart<'a, 'b> =
    ChartContext<'a, BitMapBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// Success and search time against the one swept key. Categories sit at the
/// centres of [i, i + 1], each planner nudged sideways so error bars stay apart.
fn plot(file: &Path, axis: &Axis, cells: &[Cell]) -> Result<()> {
    fonts();
    let root = BitMapBackend::new(file, (1300, 560)).into_drawing_area();
    root.fill(&WHITE)?;
    let (left, right) = root.split_horizontally(650);
    let numbers = axis.numbers();
    let planners = planners(cells);
    let nudge = 0.6 / planners.len() as f64;
    let x = |c: &Cell, k: usize| match &numbers {
        Some(v) => v[c.at[0]],
        None => c.at[0] as f64 + 0.5 + nudge * (k as f64 - (planners.len() - 1) as f64 / 2.0),
    };
    let xs = match &numbers {
        Some(v) => {
            let (x0, x1) = (
                v.iter().copied().fold(f64::MAX, f64::min),
                v.iter().copied().fold(f64::MIN, f64::max),
            );
            let pad = ((x1 - x0) * 0.05).max(1e-9);
            x0 - pad..x1 + pad
        }
        None => 0.0..axis.values.len() as f64,
    };
    let t_max = cells
        .iter()
        .filter_map(|c| {
            c.stats
                .mean_success_time_s
                .map(|t| t + c.time_ci.unwrap_or(0.0))
        })
        .fold(1.0, f64::max);
    for (area, success) in [(left, true), (right, false)] {
        let y = if success {
            0.0..100.0
        } else {
            0.0..t_max * 1.1
        };
        let mut chart = ChartBuilder::on(&area)
            .margin(15)
            .caption(
                if success {
                    "success rate"
                } else {
                    "mean search time of successes"
                },
                ("sans-serif", 20),
            )
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(xs.clone(), y)?;
        let mut mesh = chart.configure_mesh();
        mesh.x_desc(&axis.key).y_desc(if success {
            "success (%), 95 % Wilson CI"
        } else {
            "time (s), 95 % CI"
        });
        if numbers.is_none() {
            mesh.x_labels(0);
        }
        mesh.draw()?;
        if numbers.is_none() {
            category_labels(&root, &chart, axis, true)?;
        }
        for (k, p) in planners.iter().enumerate() {
            let colour = COLOURS[k % COLOURS.len()];
            let mine: Vec<&Cell> = cells.iter().filter(|c| c.stats.planner == *p).collect();
            let pts: Vec<(f64, f64, f64, f64)> = mine
                .iter()
                .filter_map(|c| {
                    if success {
                        Some((
                            x(c, k),
                            c.stats.success_rate * 100.0,
                            c.success_ci.0 * 100.0,
                            c.success_ci.1 * 100.0,
                        ))
                    } else {
                        let t = c.stats.mean_success_time_s?;
                        let h = c.time_ci.unwrap_or(0.0);
                        Some((x(c, k), t, t - h, t + h))
                    }
                })
                .collect();
            // Lines join numbers only: between categories they would suggest values in between.
            let series = if numbers.is_some() {
                chart.draw_series(LineSeries::new(
                    pts.iter().map(|p| (p.0, p.1)),
                    colour.stroke_width(2),
                ))?
            } else {
                chart.draw_series(
                    pts.iter()
                        .map(|p| Circle::new((p.0, p.1), 4, colour.filled())),
                )?
            };
            series.label(p.to_string()).legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2))
            });
            chart.draw_series(
                pts.iter()
                    .map(|p| ErrorBar::new_vertical(p.0, p.2, p.1, p.3, colour.filled(), 8)),
            )?;
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()?;
    }
    root.present()
        .with_context(|| format!("writing {}", file.display()))?;
    Ok(())
}

/// Writes `axis`'s labels on `root` beside a chart's x axis (`along_x`) or y
/// axis, centred on each category's [i, i + 1]: plotters' own ticks fall on
/// round numbers, not on every category.
fn category_labels(
    root: &DrawingArea<BitMapBackend<'_>, Shift>,
    chart: &Chart<'_, '_>,
    axis: &Axis,
    along_x: bool,
) -> Result<()> {
    let (xs, ys) = (chart.x_range(), chart.y_range());
    for i in 0..axis.values.len() {
        let centre = i as f64 + 0.5;
        let (at, pos, (dx, dy)) = if along_x {
            (
                (centre, ys.start),
                Pos::new(HPos::Center, VPos::Top),
                (0, 6),
            )
        } else {
            (
                (xs.start, centre),
                Pos::new(HPos::Right, VPos::Center),
                (-6, 0),
            )
        };
        let (px, py) = chart.backend_coord(&at);
        let style = ("sans-serif", 16).into_font().color(&BLACK).pos(pos);
        root.draw(&Text::new(axis.label(i), (px + dx, py + dy), style))?;
    }
    Ok(())
}

/// Fill of a heatmap cell without a value (no success, so no search time).
const NO_VALUE: RGBColor = RGBColor(200, 200, 200);

/// `t` ∈ [0, 1] on viridis (dark purple → yellow), which stays ordered in grey
/// and to colour-blind eyes; outside [0, 1] clamps.
fn viridis(t: f64) -> RGBColor {
    const STOPS: [(f64, f64, f64); 5] = [
        (68.0, 1.0, 84.0),
        (59.0, 82.0, 139.0),
        (33.0, 145.0, 140.0),
        (94.0, 201.0, 98.0),
        (253.0, 231.0, 37.0),
    ];
    let t = t.clamp(0.0, 1.0) * (STOPS.len() - 1) as f64;
    let k = (t.floor() as usize).min(STOPS.len() - 2);
    let (a, b, f) = (STOPS[k], STOPS[k + 1], t - k as f64);
    let mix = |a: f64, b: f64| (a + (b - a) * f).round() as u8;
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

/// Black text on a light fill, white on a dark one.
fn ink(fill: RGBColor) -> RGBColor {
    let luma = 0.299 * fill.0 as f64 + 0.587 * fill.1 as f64 + 0.114 * fill.2 as f64;
    if luma > 128.0 {
        BLACK
    } else {
        WHITE
    }
}

/// A heatmap cell's fill and text: the value on viridis over [0, max], or grey
/// and "—" without one.
fn shade(value: Option<f64>, max: f64) -> (RGBColor, String) {
    match value {
        Some(v) => (viridis(v / max), format!("{v:.1}")),
        None => (NO_VALUE, "—".into()),
    }
}

/// One planner's heatmaps over two keys: success rate and mean search time of
/// the successes, side by side, each with its colour bar. Time runs from 0 to
/// this planner's slowest cell: a scale shared with a slower planner would
/// paint every cell of a fast one the same colour.
fn heatmap(file: &Path, planner: &str, axes: &[Axis], cells: &[&Cell]) -> Result<()> {
    fonts();
    let t_max = cells
        .iter()
        .filter_map(|c| c.stats.mean_success_time_s)
        .fold(1.0, f64::max);
    let (a, b) = (&axes[0], &axes[1]);
    let root = BitMapBackend::new(file, (1400, 640)).into_drawing_area();
    root.fill(&WHITE)?;
    let episodes = cells.first().map_or(0, |c| c.stats.episodes);
    let titled = root.titled(
        &format!("planner {planner} · {episodes} episodes per cell, the same seeds in every cell"),
        ("sans-serif", 24),
    )?;
    let (left, right) = titled.split_horizontally(700);
    // Room left of the grid for B's longest label and the rotated key name.
    let longest = (0..b.values.len()).map(|i| b.label(i).chars().count());
    let y_room = longest.max().unwrap_or(0) as u32 * 9 + 40;
    for (area, success) in [(left, true), (right, false)] {
        let (caption, unit, max) = if success {
            ("success rate", "%", 100.0)
        } else {
            ("mean search time of successes", "s", t_max)
        };
        let (grid, bar) = area.split_horizontally(600);
        let mut chart = ChartBuilder::on(&grid)
            .margin(15)
            .caption(caption, ("sans-serif", 20))
            .x_label_area_size(55)
            .y_label_area_size(y_room.clamp(60, 240))
            .build_cartesian_2d(0.0..a.values.len() as f64, 0.0..b.values.len() as f64)?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_labels(0)
            .y_labels(0)
            .x_desc(&a.key)
            .y_desc(&b.key)
            .axis_desc_style(("sans-serif", 16))
            .draw()?;
        category_labels(&root, &chart, a, true)?;
        category_labels(&root, &chart, b, false)?;
        for c in cells {
            let (i, j) = (c.at[0] as f64, c.at[1] as f64);
            let (fill, text) = if success {
                shade(Some(c.stats.success_rate * 100.0), max)
            } else {
                shade(c.stats.mean_success_time_s, max)
            };
            let corners = [(i, j), (i + 1.0, j + 1.0)];
            chart.draw_series([
                Rectangle::new(corners, fill.filled()),
                Rectangle::new(corners, WHITE.stroke_width(2)),
            ])?;
            let style = ("sans-serif", 18)
                .into_font()
                .color(&ink(fill))
                .pos(Pos::new(HPos::Center, VPos::Center));
            chart.draw_series([Text::new(text, (i + 0.5, j + 0.5), style)])?;
        }
        colour_bar(&bar, unit, max)?;
    }
    root.present()
        .with_context(|| format!("writing {}", file.display()))?;
    Ok(())
}

/// A vertical viridis bar over [0, max] with its ticks, beside a heatmap panel
/// and aligned with its grid (same margins, caption and bottom label room).
fn colour_bar(area: &DrawingArea<BitMapBackend<'_>, Shift>, unit: &str, max: f64) -> Result<()> {
    let mut chart = ChartBuilder::on(area)
        .margin(15)
        .margin_left(0)
        .caption(unit, ("sans-serif", 20))
        .x_label_area_size(55)
        .right_y_label_area_size(50)
        .build_cartesian_2d(0.0..1.0, 0.0..max)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .disable_x_axis()
        .y_labels(6)
        .y_label_style(("sans-serif", 14))
        .y_label_formatter(&|v| v.to_string())
        .draw()?;
    const STEPS: usize = 100;
    chart.draw_series((0..STEPS).map(|k| {
        let (lo, hi) = (k as f64 / STEPS as f64, (k + 1) as f64 / STEPS as f64);
        Rectangle::new(
            [(0.0, lo * max), (1.0, hi * max)],
            viridis((lo + hi) / 2.0).filled(),
        )
    }))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wilson_interval_matches_known_values() {
        let (lo, hi) = wilson(50, 100);
        assert!(
            (lo - 0.4038).abs() < 1e-3 && (hi - 0.5962).abs() < 1e-3,
            "{lo} {hi}"
        );
        let (lo, hi) = wilson(0, 20);
        assert_eq!(lo, 0.0);
        assert!((hi - 0.1611).abs() < 1e-3, "{hi}");
    }

    #[test]
    fn heatmap_cells_run_dark_to_light_with_readable_text() {
        assert_eq!(viridis(0.0), RGBColor(68, 1, 84));
        assert_eq!(viridis(1.0), RGBColor(253, 231, 37));
        assert_eq!(viridis(-1.0), viridis(0.0), "clamps below");
        assert_eq!(viridis(7.0), viridis(1.0), "clamps above");
        assert_eq!(viridis(0.5), RGBColor(33, 145, 140));
        assert_eq!(ink(viridis(0.0)), WHITE);
        assert_eq!(ink(viridis(1.0)), BLACK);
        assert_eq!(shade(Some(50.0), 100.0), (viridis(0.5), "50.0".into()));
        assert_eq!(shade(None, 100.0), (NO_VALUE, "—".into()));
    }

    fn axes_of(params: &[&str], values: &[&str]) -> Result<Vec<Axis>> {
        let own = |v: &[&str]| v.iter().map(|x| x.to_string()).collect::<Vec<_>>();
        axes(&own(params), &own(values))
    }

    #[test]
    fn params_pair_with_their_values_and_finite_numbers_get_a_numeric_axis() {
        let two = axes_of(
            &["links.acoustic.loss", "mission.motion"],
            &["0,0.5", "ideal,kinematic"],
        )
        .unwrap();
        assert_eq!(two[0].numbers(), Some(vec![0.0, 0.5]));
        assert_eq!(two[1].numbers(), None);
        assert_eq!(two[1].label(1), "kinematic");
        let gate = axes_of(&["usv.d_max"], &["100,inf"]).unwrap();
        assert_eq!(
            gate[0].numbers(),
            None,
            "inf has no place on a numeric axis"
        );
        assert_eq!(gate[0].label(1), "inf");
        for refused in [
            axes_of(&["a", "b"], &["1"]),
            axes_of(&["a", "b", "c"], &["1", "2", "3"]),
            axes_of(&["a", "a"], &["1", "2"]),
        ] {
            let e = refused.unwrap_err().to_string();
            assert!(e.contains("--param"), "{e}");
        }
    }
}
