//! What a training run leaves behind besides the ONNX file: learning curves
//! (CSV + PNG), the model card inputs (sha256, machine load), JSON helpers and
//! the progress bar.

use crate::ppo::IterStats;
use crate::{RunOptions, TrainError};
use plotters::prelude::*;
use serde::{de::DeserializeOwned, Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::fmt::Write as _;
use std::path::Path;
use std::time::Instant;

/// Font for the plots, shipped in the repository (plotters' ab_glyph backend
/// has no system font lookup).
static FONT: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> TrainError + '_ {
    move |source| TrainError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// How a training run went, common to every model card (flattened into
/// each card's JSON).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct RunFacts {
    /// The command line that produced the run.
    pub command: String,
    /// Environment steps trained.
    pub steps: u64,
    /// Training iterations.
    pub iterations: u64,
    /// Training wall time in seconds, over all resumed segments, without the
    /// final evaluation.
    pub wall_secs: f64,
    /// Rollout throughput: environment steps per second of rollout time.
    pub rollout_steps_per_sec: f64,
    /// Update throughput: samples (buffer · epochs, every learner) per second
    /// of update time.
    pub update_samples_per_sec: f64,
    /// Machine load (1/5/15-min averages) when this segment started and ended.
    pub load_average: [String; 2],
    /// Logical cores of the machine.
    pub cores: usize,
    /// The directory a resumed run continued from.
    pub resumed_from: Option<String>,
}

impl RunFacts {
    /// The card lines on how the run was made: command, preset and seeds,
    /// steps, wall time, machine load, throughput.
    pub fn markdown(&self, preset: &str, seed: u64, eval_seed: u64) -> String {
        format!(
            "- command: `{}`\n\
             - preset: {preset}, seed {seed}, eval seed {eval_seed}\n\
             - trained: {} environment steps in {} iterations, wall time {:.0} s on {} cores \
               (load average at start / end: {} / {})\n\
             - throughput: rollout {:.0} steps/s, update {:.0} samples/s\n",
            self.command,
            self.steps,
            self.iterations,
            self.wall_secs,
            self.cores,
            self.load_average[0],
            self.load_average[1],
            self.rollout_steps_per_sec,
            self.update_samples_per_sec
        )
    }
}

/// Writes `value` as pretty JSON.
pub fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<(), TrainError> {
    let text = serde_json::to_string_pretty(value).map_err(|e| TrainError::Json {
        path: path.to_path_buf(),
        source: e,
    })?;
    std::fs::write(path, text).map_err(io(path))
}

/// Reads JSON written by [`write_json`].
pub fn read_json<T: DeserializeOwned>(path: &Path) -> Result<T, TrainError> {
    let text = std::fs::read_to_string(path).map_err(io(path))?;
    serde_json::from_str(&text).map_err(|e| TrainError::Json {
        path: path.to_path_buf(),
        source: e,
    })
}

/// Writes `text` to `path`.
pub fn write_text(path: &Path, text: &str) -> Result<(), TrainError> {
    std::fs::write(path, text).map_err(io(path))
}

/// Lower-case hex sha256 of a file, for the model card.
pub fn sha256_file(path: &Path) -> Result<String, TrainError> {
    let bytes = std::fs::read(path).map_err(io(path))?;
    Ok(Sha256::digest(&bytes)
        .iter()
        .fold(String::new(), |mut s, b| {
            let _ = write!(s, "{b:02x}");
            s
        }))
}

/// `/proc/loadavg` (1, 5, 15 min), so a card says how busy the machine was;
/// "unknown" where the file does not exist.
pub fn load_average() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_else(|_| "unknown".into())
}

/// A run's clock: its wall time over every resumed segment, and the machine
/// load when this segment started.
pub(crate) struct RunClock {
    started: Instant,
    load_start: String,
    /// Wall time of the segments this run continues (0 for a fresh run).
    pub prior_secs: f64,
}

/// What a run's throughput figures are made of.
pub(crate) struct Throughput {
    pub iterations: u64,
    /// Environment steps per iteration.
    pub rollout_steps: f64,
    /// Samples the updates pass over per iteration (buffer · epochs, every
    /// learner).
    pub update_samples: f64,
    /// Rollout seconds summed over the iterations.
    pub rollout_secs: f64,
    /// Update seconds summed over the iterations.
    pub update_secs: f64,
}

impl RunClock {
    /// Starts the clock and creates the run directory `out`.
    pub fn start(out: &Path) -> Result<Self, TrainError> {
        let clock = RunClock {
            started: Instant::now(),
            load_start: load_average(),
            prior_secs: 0.0,
        };
        std::fs::create_dir_all(out).map_err(io(out))?;
        Ok(clock)
    }

    /// Training wall time so far, over all segments.
    pub fn wall_secs(&self) -> f64 {
        self.prior_secs + self.started.elapsed().as_secs_f64()
    }

    /// The card's facts of a run that trained `steps` in `wall_secs`.
    pub fn facts(&self, opts: &RunOptions, steps: u64, wall_secs: f64, t: Throughput) -> RunFacts {
        let iterations = t.iterations as f64;
        RunFacts {
            command: opts.command.clone(),
            steps,
            iterations: t.iterations,
            wall_secs,
            rollout_steps_per_sec: t.rollout_steps * iterations / t.rollout_secs,
            update_samples_per_sec: t.update_samples * iterations / t.update_secs,
            load_average: [self.load_start.clone(), load_average()],
            cores: std::thread::available_parallelism().map_or(0, |n| n.get()),
            resumed_from: opts.resume.as_ref().map(|p| p.display().to_string()),
        }
    }
}

/// Writes what a run leaves besides its ONNX files into `out`: `card.json`
/// (`card`), `card.md`, `curves.csv` and `curves.png` (see [`plot_curves`]).
pub(crate) fn write_record<C: Serialize>(
    out: &Path,
    card: &C,
    card_md: &str,
    curves_csv: &str,
    title: &str,
    series: &[(&str, Vec<(f64, f64)>)],
    marker: Option<(f64, &str)>,
) -> Result<(), TrainError> {
    write_json(&out.join("card.json"), card)?;
    write_text(&out.join("card.md"), card_md)?;
    write_text(&out.join("curves.csv"), curves_csv)?;
    plot_curves(&out.join("curves.png"), title, series, marker)
}

/// The (environment steps, value) points of a curve over `history`: `at`
/// gives an iteration's steps and its value, if any.
pub(crate) fn points<H>(history: &[H], at: impl Fn(&H) -> (u64, Option<f64>)) -> Vec<(f64, f64)> {
    history
        .iter()
        .filter_map(|h| {
            let (steps, v) = at(h);
            v.map(|v| (steps as f64, v))
        })
        .collect()
}

const CSV_HEADER: &str = "iteration,steps,episodes,mean_return,success_rate,mean_len,policy_loss,value_loss,entropy,approx_kl,rollout_secs,update_secs";

/// `curves.csv`: one row per iteration; empty cells where no episode ended.
pub fn curves_csv(history: &[IterStats]) -> String {
    let opt = |v: Option<f64>| v.map(|v| format!("{v:.6}")).unwrap_or_default();
    let mut s = format!("{CSV_HEADER}\n");
    for h in history {
        let _ = writeln!(
            s,
            "{},{},{},{},{},{},{:.6},{:.6},{:.6},{:.6},{:.4},{:.4}",
            h.iteration,
            h.steps,
            h.episodes,
            opt(h.mean_return),
            opt(h.success_rate),
            opt(h.mean_len),
            h.policy_loss,
            h.value_loss,
            h.entropy,
            h.approx_kl,
            h.rollout_secs,
            h.update_secs
        );
    }
    s
}

/// `curves.png`: one panel per named series of (environment steps, value)
/// points, stacked, like the paper's Fig. 7.
///
/// `marker`, when set, draws a dashed vertical line at that step with its
/// label in every panel (e.g. where cloning hands over to reinforcement
/// learning).
pub fn plot_curves(
    path: &Path,
    title: &str,
    series: &[(&str, Vec<(f64, f64)>)],
    marker: Option<(f64, &str)>,
) -> Result<(), TrainError> {
    let plot_err = |e: String| TrainError::Plot {
        path: path.to_path_buf(),
        message: e,
    };
    // Registering twice (a second run in one process) is harmless.
    let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    let root =
        BitMapBackend::new(path, (900, 350 * series.len().max(1) as u32)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| plot_err(e.to_string()))?;
    let root = root
        .titled(title, ("sans-serif", 22))
        .map_err(|e| plot_err(e.to_string()))?;
    let panels = root.split_evenly((series.len().max(1), 1));
    let max_steps = series
        .iter()
        .flat_map(|(_, pts)| pts.iter().map(|p| p.0))
        .fold(1.0, f64::max);
    for (panel, (label, pts)) in panels.iter().zip(series) {
        let (lo, hi) = pts
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
                (lo.min(p.1), hi.max(p.1))
            });
        let (lo, hi) = if lo.is_finite() && hi > lo {
            (lo, hi)
        } else {
            (0.0, 1.0)
        };
        let pad = 0.05 * (hi - lo);
        let mut chart = ChartBuilder::on(panel)
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(0.0..max_steps, (lo - pad)..(hi + pad))
            .map_err(|e| plot_err(e.to_string()))?;
        chart
            .configure_mesh()
            .x_desc("environment steps")
            .y_desc(*label)
            .label_style(("sans-serif", 14))
            .draw()
            .map_err(|e| plot_err(e.to_string()))?;
        chart
            .draw_series(LineSeries::new(pts.iter().copied(), &BLUE))
            .map_err(|e| plot_err(e.to_string()))?;
        if let Some((x, text)) = marker {
            let (y0, y1) = (lo - pad, hi + pad);
            chart
                .draw_series(DashedLineSeries::new(
                    [(x, y0), (x, y1)],
                    6,
                    4,
                    RED.stroke_width(2),
                ))
                .map_err(|e| plot_err(e.to_string()))?;
            chart
                .draw_series(std::iter::once(Text::new(
                    format!(" {text}"),
                    (x, y1),
                    ("sans-serif", 14).into_font().color(&RED),
                )))
                .map_err(|e| plot_err(e.to_string()))?;
        }
    }
    root.present().map_err(|e| plot_err(e.to_string()))
}

/// An indicatif bar over `total_steps` environment steps.
pub fn steps_bar(total_steps: u64) -> indicatif::ProgressBar {
    let bar = indicatif::ProgressBar::new(total_steps);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{elapsed_precise} [{wide_bar}] {human_pos}/{human_len} steps  eta {eta}  {msg}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    bar
}

/// Moves `bar` to `steps` with `message`, finishing it at the end. Where
/// the bar cannot draw (stderr is not a terminal: CI, a log file), a plain
/// line goes to stderr at every 5 % of the run instead.
pub fn advance(bar: &indicatif::ProgressBar, steps: u64, message: String) {
    let total = bar.length().unwrap_or(steps).max(1);
    let twentieth = |s: u64| s.min(total) * 20 / total;
    if bar.is_hidden() && twentieth(bar.position()) != twentieth(steps) {
        eprintln!("{}/{total} steps  {message}", steps.min(total));
    }
    bar.set_position(steps.min(total));
    bar.set_message(message);
    if steps >= total {
        bar.finish();
    }
}

/// One figure for a progress message: `–` when no episode ended.
pub fn figure(v: Option<f64>, scale: f64) -> String {
    v.map_or("–".to_string(), |v| format!("{:.1}", v * scale))
}

/// A progress callback drawing a bar over `total_steps`, with the latest
/// rollout return and reach rate in its message.
pub fn progress_bar(total_steps: u64) -> impl FnMut(&IterStats) {
    let bar = steps_bar(total_steps);
    move |s: &IterStats| {
        let msg = format!(
            "return {}  reach {} %",
            figure(s.mean_return, 1.0),
            figure(s.success_rate, 100.0)
        );
        advance(&bar, s.steps, msg);
    }
}
