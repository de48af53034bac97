//! `hhma eval`: many seeded episodes per planner on all cores, the Table II
//! comparison, eval.csv and eval.json.

use crate::args::{motion_name, EpisodeArgs};
use crate::paper;
use crate::recording;
use crate::stats::{PlannerStats, PAPER_HORIZON_S};
use anyhow::{Context, Result};
use hhma_agents::mission::{run_episode, EpisodeResult, EpisodeSpec};
use hhma_agents::planner::PlannerKind;
use hhma_agents::policy::PolicyFiles;
use hhma_sim::config::{Motion, Scenario};
use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;
use serde::Serialize;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Which motion and time limit each planner runs with.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum Protocol {
    /// Every planner with the scenario's motion and time limit.
    #[default]
    Scenario,
    /// The paper's Sec. V: `rl`, `homing`, `bayes` and `oracle` through the
    /// UUV kinematics with a 640 s limit (its training horizon), the four
    /// sweeps as ideal point masses with the scenario's limit.
    Paper,
}

impl Protocol {
    /// The scenario `planner` runs in under this protocol.
    pub fn scenario(self, planner: PlannerKind, sc: &Scenario) -> Scenario {
        let mut sc = sc.clone();
        if self == Protocol::Paper {
            if !planner.is_sweep() {
                sc.mission.motion = Motion::Kinematic;
                sc.mission.max_time = PAPER_HORIZON_S;
            } else {
                sc.mission.motion = Motion::Ideal;
            }
        }
        sc
    }

    /// How the table's footnote names the motion.
    fn motion(self, sc: &Scenario) -> String {
        match self {
            Protocol::Scenario => format!("`{}`", motion_name(sc)),
            Protocol::Paper => format!(
                "per the paper's protocol (`rl`, `homing`, `bayes`, `oracle` kinematic with a {PAPER_HORIZON_S} s limit; the sweeps ideal, {} s)",
                sc.mission.max_time
            ),
        }
    }
}

#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    setup: EpisodeArgs,
    /// `paper`: each planner in the motion and time limit the paper ran it
    /// with (overrides `--motion` and, for all but the sweeps, `--max-time`).
    #[arg(long, value_enum, default_value = "scenario")]
    protocol: Protocol,
    /// `all` or a comma-separated list of planners.
    #[arg(long, default_value = "all")]
    planner: String,
    #[arg(long, default_value_t = 1000)]
    episodes: u64,
    /// Worker threads (default: all cores). Results do not depend on it.
    #[arg(long)]
    threads: Option<usize>,
    /// Print the summary JSON as the last line.
    #[arg(long)]
    json: bool,
    /// Output directory for eval.csv and eval.json.
    #[arg(long, default_value = "out/eval")]
    out: PathBuf,
    /// Record every episode to DIR/<planner>-<seed>.mcap: one file per
    /// episode, each `hhma replay`-able on its own (a recording holds one
    /// episode's run: its seed, planner and policies).
    #[arg(long, value_name = "DIR")]
    record: Option<PathBuf>,
}

pub fn run(a: Args) -> Result<()> {
    let sc = a.setup.load()?;
    let planners = a.setup.planners(&a.planner)?;
    hhma_node::checks::episodes(a.episodes)?;
    let seed = a.setup.seed(&sc);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(a.threads.unwrap_or(0))
        .build()?;
    eprintln!(
        "hhma eval: {} planner(s) × {} episodes, seeds {}..{}, motion {}, max time {} s, {} threads",
        planners.len(),
        a.episodes,
        seed,
        seed + a.episodes - 1,
        a.protocol.motion(&sc),
        sc.mission.max_time,
        pool.current_num_threads()
    );
    let started = std::time::Instant::now();
    if let Some(dir) = &a.record {
        std::fs::create_dir_all(dir)
            .map_err(|e| hhma_node::usage(format!("cannot create {}: {e}", dir.display())))?;
    }
    let record = a.record.as_deref();
    let results = pool.install(|| run_all(&sc, a.protocol, &planners, a.episodes, seed, record))?;
    let stats = summarise(&planners, &results);
    let has = |k: PlannerKind| planners.iter().any(|(p, _)| *p == k);
    let reference = [PlannerKind::Rl, PlannerKind::Oracle]
        .into_iter()
        .find(|&k| has(k))
        .unwrap_or(planners[0].0)
        .name();
    println!("{}", table(&stats, reference, &a.protocol.motion(&sc)));
    let json = write_outputs(&a.out, &results, &stats)?;
    eprintln!(
        "wrote {0}/eval.csv and {0}/eval.json in {1:.1} s wall time",
        a.out.display(),
        started.elapsed().as_secs_f64()
    );
    if a.json {
        println!("{json}");
    }
    Ok(())
}

/// Every episode of every planner, in (planner, episode) order whatever the
/// thread count — so the outputs are bit-identical across thread counts.
/// An episode that cannot start (a policy file it needs) or whose recording
/// (into `record`, when given) fails fails the whole run: no episode is
/// silently dropped.
pub fn run_all(
    sc: &Scenario,
    protocol: Protocol,
    planners: &[(PlannerKind, PolicyFiles)],
    episodes: u64,
    seed: u64,
    record: Option<&Path>,
) -> Result<Vec<EpisodeResult>> {
    let scenarios: Vec<Scenario> = planners
        .iter()
        .map(|(p, _)| protocol.scenario(*p, sc))
        .collect();
    let jobs: Vec<(&(PlannerKind, PolicyFiles), &Scenario, u64)> = planners
        .iter()
        .zip(&scenarios)
        .flat_map(|(p, sc)| (0..episodes).map(move |i| (p, sc, seed.wrapping_add(i))))
        .collect();
    let bar = ProgressBar::new(jobs.len() as u64);
    bar.set_style(
        ProgressStyle::with_template(
            "{elapsed_precise} [{bar:40}] {pos}/{len} episodes · {per_sec} · eta {eta}",
        )
        .expect("static template")
        .progress_chars("=> "),
    );
    let out = jobs
        .par_iter()
        .map(|&(&(planner, ref policies), scenario, seed)| {
            let spec = EpisodeSpec {
                scenario,
                planner,
                policies,
                seed,
                record: false,
            };
            let r = match record {
                None => run_episode(&spec).map_err(anyhow::Error::from),
                Some(dir) => {
                    let file = dir.join(format!("{planner}-{seed}.mcap"));
                    let out = recording::Outputs {
                        record: Some(&file),
                        live: None,
                    };
                    recording::episode(&spec, out).map(|(r, _)| r)
                }
            };
            bar.inc(1);
            r
        })
        .collect();
    bar.finish_and_clear();
    out
}

/// Per-planner statistics in the order the planners were asked for.
fn summarise(
    planners: &[(PlannerKind, PolicyFiles)],
    results: &[EpisodeResult],
) -> Vec<PlannerStats> {
    planners
        .iter()
        .map(|(p, _)| {
            let eps: Vec<&EpisodeResult> =
                results.iter().filter(|r| r.planner == p.name()).collect();
            PlannerStats::of(p.name(), &eps)
        })
        .collect()
}

/// The eval.json document.
#[derive(Serialize)]
struct EvalJson<'a> {
    planners: &'a [PlannerStats],
}

/// The Markdown comparison: the paper's Table II beside ours, each relative to its
/// own reference row (the paper's: its RL method; ours: `reference`).
fn table(stats: &[PlannerStats], reference: &str, motion: &str) -> String {
    let ours_ref = stats.iter().find(|s| s.planner == reference);
    let mut t = String::new();
    let _ = writeln!(
        t,
        "| Method | Paper SR (%) | Paper SR decrease | Paper time (s) | Paper time increment (%) | Our SR (%) | Our SR decrease | Our time (s) | Our time increment (%) |"
    );
    let _ = writeln!(t, "|---|---:|---:|---:|---:|---:|---:|---:|---:|");
    for s in stats {
        let printed = |x: Option<f64>| x.map_or("-".into(), fmt2);
        let (p_sr, p_dsr, p_t, p_dt) = match paper::row(&s.planner) {
            Some(r) => (
                fmt2(r.success_pct),
                printed(r.success_decrease),
                fmt2(r.mean_time_s),
                printed(r.time_increment),
            ),
            None => ("—".into(), "—".into(), "—".into(), "—".into()),
        };
        let sr = s.success_rate * 100.0;
        let (o_dsr, o_dt) = match ours_ref {
            Some(r) if r.planner == s.planner => ("-".into(), "-".into()),
            Some(r) => (
                fmt2(r.success_rate * 100.0 - sr),
                match (s.mean_success_time_s, r.mean_success_time_s) {
                    (Some(a), Some(b)) if b > 0.0 => fmt2((a - b) / b * 100.0),
                    _ => "—".into(),
                },
            ),
            None => ("—".into(), "—".into()),
        };
        let name = paper::row(&s.planner).map_or(s.planner.clone(), |r| {
            format!("{} (`{}`)", r.method, s.planner)
        });
        let time = s.mean_success_time_s.map_or("—".into(), fmt2);
        let _ = writeln!(
            t,
            "| {name} | {p_sr} | {p_dsr} | {p_t} | {p_dt} | {} | {o_dsr} | {time} | {o_dt} |",
            fmt2(sr)
        );
    }
    let _ = writeln!(
        t,
        "\nOurs: {} episodes per planner, motion {motion}; decrease/increment relative to `{reference}`. Paper: 1000 tests, relative to its RL method.",
        stats.first().map_or(0, |s| s.episodes)
    );
    t
}

fn fmt2(x: f64) -> String {
    format!("{x:.2}")
}

/// Writes eval.csv (one row per episode) and eval.json into `dir`.
fn write_outputs(dir: &Path, results: &[EpisodeResult], stats: &[PlannerStats]) -> Result<String> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let n_uuv = results.first().map_or(0, |r| r.uuv_distances.len());
    let mut csv = String::from("seed,planner,success,time_s");
    for u in 0..n_uuv {
        let _ = write!(csv, ",distance_f{}_uuv{}_m", u / 3, u % 3 + 1);
    }
    csv.push('\n');
    for r in results {
        let _ = write!(csv, "{},{},{},{}", r.seed, r.planner, r.success, r.time);
        for d in &r.uuv_distances {
            let _ = write!(csv, ",{d:.3}");
        }
        csv.push('\n');
    }
    let csv_path = dir.join("eval.csv");
    std::fs::write(&csv_path, csv).with_context(|| format!("writing {}", csv_path.display()))?;
    let json = serde_json::to_string(&EvalJson { planners: stats })?;
    let json_path = dir.join("eval.json");
    std::fs::write(&json_path, format!("{json}\n"))
        .with_context(|| format!("writing {}", json_path.display()))?;
    Ok(json)
}
