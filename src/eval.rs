//! `hhma eval`: many seeded episodes per planner on all cores, the Table II
//! comparison, eval.csv and eval.json.

use crate::paper;
use crate::stats::PlannerStats;
use anyhow::{Context, Result};
use hhma_agents::mission::{run_episode, EpisodeResult, EpisodeSpec};
use hhma_agents::planner::PlannerKind;
use hhma_agents::policy::{PolicyError, PolicyFiles};
use hhma_sim::config::Scenario;
use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;
use serde::Serialize;
use std::fmt::Write as _;
use std::path::Path;

/// Every episode of every planner, in (planner, episode) order whatever the
/// thread count — so the outputs are bit-identical across thread counts.
/// An episode that cannot start (a policy file it needs) fails the whole run:
/// no episode is silently dropped.
pub fn run_all(
    sc: &Scenario,
    planners: &[(PlannerKind, PolicyFiles)],
    episodes: u64,
    seed: u64,
) -> Result<Vec<EpisodeResult>, PolicyError> {
    let jobs: Vec<(&(PlannerKind, PolicyFiles), u64)> = planners
        .iter()
        .flat_map(|p| (0..episodes).map(move |i| (p, seed.wrapping_add(i))))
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
        .map(|&(&(planner, ref policies), seed)| {
            let r = run_episode(&EpisodeSpec {
                scenario: sc,
                planner,
                policies,
                seed,
                record: false,
            });
            bar.inc(1);
            r
        })
        .collect();
    bar.finish_and_clear();
    out
}

/// Loads every policy file that `planners` will use once, so a missing or
/// mismatched file is reported before any episode runs.
pub fn check_policies(planners: &[(PlannerKind, PolicyFiles)]) -> Result<(), PolicyError> {
    use hhma_agents::policy::Role;
    for (planner, policies) in planners {
        if policies.moving.is_some() {
            policies.load(Role::Moving)?;
        }
        if planner.needs_policies() {
            policies.load(Role::Estimating)?;
            policies.load(Role::Planning)?;
        }
    }
    Ok(())
}

/// Per-planner statistics in the order the planners were asked for.
pub fn summarise(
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
pub struct EvalJson<'a> {
    pub planners: &'a [PlannerStats],
}

/// The Markdown comparison: the paper's Table II beside ours, each relative to its
/// own reference row (the paper's: its RL method; ours: `reference`).
pub fn table(stats: &[PlannerStats], reference: &str, motion: &str) -> String {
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
        "\nOurs: {} episodes per planner, motion `{motion}`; decrease/increment relative to `{reference}`. Paper: 1000 tests, relative to its RL method.",
        stats.first().map_or(0, |s| s.episodes)
    );
    t
}

fn fmt2(x: f64) -> String {
    format!("{x:.2}")
}

/// Writes eval.csv (one row per episode) and eval.json into `dir`.
pub fn write_outputs(
    dir: &Path,
    results: &[EpisodeResult],
    stats: &[PlannerStats],
) -> Result<String> {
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
