//! `hhma sweep`: one numeric scenario key over a list of values, every planner at
//! every value, with 95 % confidence intervals — the link-degradation experiments.

use crate::args::EpisodeArgs;
use crate::cmd::eval::{run_all, Protocol};
use crate::plot::fonts;
use crate::stats::PlannerStats;
use anyhow::{Context, Result};
use hhma_agents::mission::EpisodeResult;
use hhma_agents::planner::PlannerKind;
use hhma_agents::policy::PolicyFiles;
use hhma_node::usage;
use hhma_sim::config::Scenario;
use plotters::prelude::*;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    setup: EpisodeArgs,
    /// Dotted numeric scenario key, e.g. `links.acoustic.loss` or `usv.d_max`.
    #[arg(long)]
    param: String,
    /// Comma-separated values.
    #[arg(long, value_delimiter = ',', required = true)]
    values: Vec<f64>,
    #[arg(long, default_value = "oracle")]
    planner: String,
    #[arg(long, default_value_t = 200)]
    episodes: u64,
    /// Output directory for sweep.csv and sweep.png.
    #[arg(long, default_value = "out/sweep")]
    out: PathBuf,
}

pub fn run(a: Args) -> Result<()> {
    let sc = a.setup.load()?;
    let planners = a.setup.planners(&a.planner)?;
    let seed = a.setup.seed(&sc);
    let cells = cells(
        &sc,
        &a.setup.config,
        &a.param,
        &a.values,
        &planners,
        a.episodes,
        seed,
    )?;
    println!("{}", table(&a.param, &cells));
    write_outputs(&a.out, &a.param, &cells)?;
    eprintln!("wrote {0}/sweep.csv and {0}/sweep.png", a.out.display());
    Ok(())
}

/// One (value, planner) cell of a sweep.
struct Cell {
    value: f64,
    stats: PlannerStats,
    /// Wilson 95 % interval of the success rate.
    success_ci: (f64, f64),
    /// Normal 95 % half-width of the mean search time of the successes.
    time_ci: Option<f64>,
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

/// Runs the sweep: for each value, the scenario with `key` set to it.
fn cells(
    sc: &Scenario,
    file: &Path,
    key: &str,
    values: &[f64],
    planners: &[(PlannerKind, PolicyFiles)],
    episodes: u64,
    seed: u64,
) -> Result<Vec<Cell>> {
    // Check every value first, so a bad one fails before any work is done.
    let scenarios: Vec<Scenario> = values
        .iter()
        .map(|&v| sc.with_number(key, v, file))
        .collect::<Result<_, _>>()
        .map_err(usage)?;
    let mut cells = Vec::new();
    for (v, s) in values.iter().zip(&scenarios) {
        eprintln!("{key} = {v}");
        let results = run_all(s, Protocol::Scenario, planners, episodes, seed)?;
        for (p, _) in planners {
            let eps: Vec<&EpisodeResult> =
                results.iter().filter(|r| r.planner == p.name()).collect();
            let stats = PlannerStats::of(p.name(), &eps);
            let k = eps.iter().filter(|e| e.success).count();
            cells.push(Cell {
                value: *v,
                success_ci: wilson(k, eps.len()),
                time_ci: time_half_width(&eps),
                stats,
            });
        }
    }
    Ok(cells)
}

/// The Markdown table of a sweep.
fn table(key: &str, cells: &[Cell]) -> String {
    let mut t = format!("| {key} | planner | success (%) | 95 % CI | mean time (s) | ± 95 % | frames sent | dropped |\n");
    t.push_str("|---:|---|---:|---|---:|---:|---:|---:|\n");
    for c in cells {
        let s = &c.stats;
        let _ = writeln!(
            t,
            "| {} | {} | {:.1} | [{:.1}, {:.1}] | {} | {} | {} | {} |",
            c.value,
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

/// Writes sweep.csv and sweep.png into `dir`.
fn write_outputs(dir: &Path, key: &str, cells: &[Cell]) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let mut csv = String::from(
        "value,planner,episodes,success_rate,success_lo95,success_hi95,mean_success_time_s,time_halfwidth95_s,frames_sent,frames_delivered,frames_dropped\n",
    );
    for c in cells {
        let s = &c.stats;
        let opt = |x: Option<f64>| x.map_or(String::new(), |v| v.to_string());
        let _ = writeln!(
            csv,
            "{},{},{},{},{},{},{},{},{},{},{}",
            c.value,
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
    plot(&dir.join("sweep.png"), key, cells)
}

const COLOURS: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
];

fn plot(file: &Path, key: &str, cells: &[Cell]) -> Result<()> {
    fonts();
    let root = BitMapBackend::new(file, (1300, 560)).into_drawing_area();
    root.fill(&WHITE)?;
    let (left, right) = root.split_horizontally(650);
    let xs: Vec<f64> = cells.iter().map(|c| c.value).collect();
    let (x0, x1) = (
        xs.iter().copied().fold(f64::MAX, f64::min),
        xs.iter().copied().fold(f64::MIN, f64::max),
    );
    let pad = ((x1 - x0) * 0.05).max(1e-9);
    let mut planners: Vec<&str> = Vec::new();
    for c in cells {
        if !planners.contains(&c.stats.planner.as_str()) {
            planners.push(&c.stats.planner);
        }
    }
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
            .build_cartesian_2d(x0 - pad..x1 + pad, y)?;
        chart
            .configure_mesh()
            .x_desc(key)
            .y_desc(if success {
                "success (%), 95 % Wilson CI"
            } else {
                "time (s), 95 % CI"
            })
            .draw()?;
        for (k, p) in planners.iter().enumerate() {
            let colour = COLOURS[k % COLOURS.len()];
            let mine: Vec<&Cell> = cells.iter().filter(|c| c.stats.planner == *p).collect();
            let pts: Vec<(f64, f64, f64, f64)> = mine
                .iter()
                .filter_map(|c| {
                    if success {
                        Some((
                            c.value,
                            c.stats.success_rate * 100.0,
                            c.success_ci.0 * 100.0,
                            c.success_ci.1 * 100.0,
                        ))
                    } else {
                        let t = c.stats.mean_success_time_s?;
                        let h = c.time_ci.unwrap_or(0.0);
                        Some((c.value, t, t - h, t + h))
                    }
                })
                .collect();
            chart
                .draw_series(LineSeries::new(
                    pts.iter().map(|p| (p.0, p.1)),
                    colour.stroke_width(2),
                ))?
                .label(p.to_string())
                .legend(move |(x, y)| {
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
}
