//! `hhma`: the launcher CLI — evaluate planners, run and plot single episodes.

mod eval;
mod paper;
mod plot;
mod run;
mod stats;
mod sweep;
mod train;

use anyhow::{Context, Result};
use clap::{Args, Parser, Subcommand, ValueEnum};
use hhma_agents::mission::{run_episode, EpisodeResult, EpisodeSpec};
use hhma_agents::planner::PlannerKind;
use hhma_agents::policy::PolicyFiles;
use hhma_node::policies::PolicyArgs;
use hhma_sim::config::{Motion, Scenario};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "hhma",
    version,
    about = "Heterogeneous marine search: simulate, evaluate, rehearse"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Run many seeded episodes per planner; print the paper's Table II beside ours.
    Eval(EvalArgs),
    /// Run one episode, print its summary and plot its trajectories.
    Episode(EpisodeArgs),
    /// Sweep one numeric scenario key (e.g. links.acoustic.loss) over values.
    Sweep(SweepArgs),
    /// Rehearse: the sim and one process per vehicle over Zenoh on loopback
    /// (or, with --in-process, the same episodes in this process).
    Run(RunArgs),
    /// Measure lockstep ticks per second over Zenoh (median per scenario) beside
    /// the in-process loop.
    Bench(BenchArgs),
    /// The human command centre: print the formation summaries the UAV relays
    /// and send an operator override (--override/--estimate, --mtp, --clear).
    Hcc(hhma_node::hcc::HccArgs),
    /// Check ONNX policy files against their contract and run them on both backends.
    Inspect(InspectArgs),
    /// Train policies offline: `moving` (PPO) or `search` (MPRL: estimating + planning).
    Train(train::TrainArgs),
}

#[derive(Args)]
struct InspectArgs {
    /// ONNX policy files.
    #[arg(required = true)]
    files: Vec<PathBuf>,
}

#[derive(Clone, Copy, ValueEnum)]
enum MotionArg {
    Ideal,
    Kinematic,
}

/// Options that shape the scenario.
#[derive(Args)]
struct ScenarioArgs {
    /// Scenario file (TOML).
    #[arg(long, default_value = "configs/paper.toml")]
    config: PathBuf,
    /// Episode time limit in seconds (overrides `mission.max_time`).
    #[arg(long)]
    max_time: Option<f64>,
    /// UUV motion: through the kinematics, or ideal point masses (overrides `mission.motion`).
    #[arg(long, value_enum)]
    motion: Option<MotionArg>,
}

/// Each planner with its files, every file checked once up front.
fn resolve_policies(
    a: &PolicyArgs,
    planners: &[PlannerKind],
) -> Result<Vec<(PlannerKind, PolicyFiles)>> {
    let out: Vec<_> = planners.iter().map(|&p| (p, a.for_planner(p))).collect();
    eval::check_policies(&out).map_err(usage)?;
    Ok(out)
}

#[derive(Args)]
struct EvalArgs {
    #[command(flatten)]
    scenario: ScenarioArgs,
    #[command(flatten)]
    policies: PolicyArgs,
    /// `all` or a comma-separated list of planners.
    #[arg(long, default_value = "all")]
    planner: String,
    #[arg(long, default_value_t = 1000)]
    episodes: u64,
    /// First episode seed (episode i uses seed + i); default: the scenario's seed.
    #[arg(long)]
    seed: Option<u64>,
    /// Worker threads (default: all cores). Results do not depend on it.
    #[arg(long)]
    threads: Option<usize>,
    /// Print the summary JSON as the last line.
    #[arg(long)]
    json: bool,
    /// Output directory for eval.csv and eval.json.
    #[arg(long, default_value = "out/eval")]
    out: PathBuf,
}

#[derive(Args)]
struct EpisodeArgs {
    #[command(flatten)]
    scenario: ScenarioArgs,
    #[command(flatten)]
    policies: PolicyArgs,
    #[arg(long, default_value = "oracle")]
    planner: String,
    #[arg(long)]
    seed: Option<u64>,
    #[arg(long)]
    json: bool,
    /// Output directory for trajectory.png and episode.json.
    #[arg(long, default_value = "out/episode")]
    out: PathBuf,
}

#[derive(Args)]
struct RunArgs {
    #[command(flatten)]
    scenario: ScenarioArgs,
    #[command(flatten)]
    policies: PolicyArgs,
    #[arg(long, default_value = "oracle")]
    planner: String,
    /// First episode seed (episode i uses seed + i); default: the scenario's seed.
    #[arg(long)]
    seed: Option<u64>,
    #[arg(long, default_value_t = 1)]
    episodes: u64,
    /// Run the episodes in this process, without Zenoh.
    #[arg(long)]
    in_process: bool,
    /// `lockstep` (reproducible: equals --in-process bit for bit) or `realtime`
    /// (wall-clock pacing, as on the vehicles).
    #[arg(long, value_enum, default_value = "lockstep")]
    clock: hhma_node::sim::ClockMode,
    /// Real time: simulated seconds per wall second.
    #[arg(long, default_value_t = 1.0)]
    speed: f64,
    /// Lockstep: seconds the sim waits for a vehicle's tick before holding its
    /// last command and counting a miss.
    #[arg(long, default_value_t = 10.0)]
    tick_timeout: f64,
    /// Print the summary JSON (with each episode's digest) as the last line.
    #[arg(long)]
    json: bool,
    /// Output directory for trajectory.png and scenario.toml.
    #[arg(long, default_value = "out/run")]
    out: PathBuf,
}

#[derive(Args)]
struct BenchArgs {
    #[command(flatten)]
    policies: PolicyArgs,
    /// Scenario files (comma-separated).
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "configs/paper.toml,configs/two-formations.toml"
    )]
    configs: Vec<PathBuf>,
    #[arg(long, default_value = "parallel")]
    planner: String,
    /// Episodes per scenario (the median is over these).
    #[arg(long, default_value_t = 5)]
    episodes: u64,
    /// Episode length in simulated seconds (= ticks at dt 1 s).
    #[arg(long, default_value_t = 1000.0)]
    max_time: f64,
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Real-time runs: simulated seconds per wall second.
    #[arg(long, default_value_t = 20.0)]
    speed: f64,
    /// Real-time runs: episode length in simulated seconds.
    #[arg(long, default_value_t = 100.0)]
    realtime_time: f64,
    /// Real-time episodes per scenario (0: skip the real-time table).
    #[arg(long, default_value_t = 1)]
    realtime_episodes: u64,
    /// Scratch directory for the processes' scenario files.
    #[arg(long, default_value = "out/bench")]
    out: PathBuf,
}

#[derive(Args)]
struct SweepArgs {
    #[command(flatten)]
    scenario: ScenarioArgs,
    #[command(flatten)]
    policies: PolicyArgs,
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
    #[arg(long)]
    seed: Option<u64>,
    /// Output directory for sweep.csv and sweep.png.
    #[arg(long, default_value = "out/sweep")]
    out: PathBuf,
}

// Bad usage or configuration: exit code 2 with one line. One type for the CLI
// and the node library, so `hhma hcc`'s usage errors map to 2 as well.
pub(crate) use hhma_node::{usage, UsageError};

fn load_scenario(a: &ScenarioArgs) -> Result<Scenario> {
    let mut sc = Scenario::from_file(&a.config).map_err(usage)?;
    if let Some(t) = a.max_time {
        sc = sc
            .with_number("mission.max_time", t, Path::new("--max-time"))
            .map_err(usage)?;
    }
    if let Some(m) = a.motion {
        sc.mission.motion = match m {
            MotionArg::Ideal => Motion::Ideal,
            MotionArg::Kinematic => Motion::Kinematic,
        };
    }
    Ok(sc)
}

fn parse_planners(list: &str) -> Result<Vec<PlannerKind>> {
    if list == "all" {
        return Ok(PlannerKind::ALL.to_vec());
    }
    list.split(',')
        .map(|p| p.trim().parse::<PlannerKind>().map_err(usage))
        .collect()
}

fn motion_name(sc: &Scenario) -> &'static str {
    match sc.mission.motion {
        Motion::Ideal => "ideal",
        Motion::Kinematic => "kinematic",
    }
}

fn cmd_eval(a: EvalArgs) -> Result<()> {
    let sc = load_scenario(&a.scenario)?;
    let planners = resolve_policies(&a.policies, &parse_planners(&a.planner)?)?;
    if a.episodes == 0 {
        return Err(usage("--episodes must be at least 1"));
    }
    let seed = a.seed.unwrap_or(sc.seed);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(a.threads.unwrap_or(0))
        .build()?;
    eprintln!(
        "hhma eval: {} planner(s) × {} episodes, seeds {}..{}, motion {}, max time {} s, {} threads",
        planners.len(),
        a.episodes,
        seed,
        seed + a.episodes - 1,
        motion_name(&sc),
        sc.mission.max_time,
        pool.current_num_threads()
    );
    let started = std::time::Instant::now();
    let results = pool.install(|| eval::run_all(&sc, &planners, a.episodes, seed))?;
    let stats = eval::summarise(&planners, &results);
    let has = |k: PlannerKind| planners.iter().any(|(p, _)| *p == k);
    let reference = [PlannerKind::Rl, PlannerKind::Oracle]
        .into_iter()
        .find(|&k| has(k))
        .unwrap_or(planners[0].0)
        .name();
    println!("{}", eval::table(&stats, reference, motion_name(&sc)));
    let json = eval::write_outputs(&a.out, &results, &stats)?;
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

/// Writes `dir/trajectory.png` of `ep`, framed by every formation's UUV box.
fn plot_episode(sc: &Scenario, ep: &EpisodeResult, dir: &Path) -> Result<PathBuf> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let png = dir.join("trajectory.png");
    let (mut lo, mut hi) = sc.uuv_box(0);
    for f in 1..sc.formations.len() {
        let (l, h) = sc.uuv_box(f);
        lo = lo.inf(&l);
        hi = hi.sup(&h);
    }
    plot::trajectory(ep, lo.into(), hi.into(), &png)?;
    Ok(png)
}

/// The human-readable episode summary: outcome, per-link frames, distances.
fn print_episode(sc: &Scenario, ep: &EpisodeResult) {
    let outcome = match &ep.found_by {
        Some(by) => format!("FOUND by {by} after {:.0} s", ep.time),
        None => format!("NOT FOUND within {:.0} s", ep.time),
    };
    println!(
        "episode: planner {} seed {} motion {} — {outcome}",
        ep.planner,
        ep.seed,
        motion_name(sc)
    );
    for (link, r) in &ep.links {
        println!(
            "  {link:>8}: sent {} delivered {} dropped {} (range {}, loss {}, collision {})",
            r.sent,
            r.delivered,
            r.dropped_range + r.dropped_loss + r.dropped_collision,
            r.dropped_range,
            r.dropped_loss,
            r.dropped_collision
        );
    }
    let dists: Vec<String> = ep
        .uuv_distances
        .iter()
        .map(|d| format!("{d:.0} m"))
        .collect();
    println!("  travelled: {}", dists.join(", "));
    println!("  policy fallbacks: {}", ep.policy_fallbacks);
    println!("  digest: {}", ep.digest);
}

fn cmd_episode(a: EpisodeArgs) -> Result<()> {
    let sc = load_scenario(&a.scenario)?;
    let planner: PlannerKind = a.planner.parse().map_err(usage)?;
    let (_, policies) = resolve_policies(&a.policies, &[planner])?.remove(0);
    let seed = a.seed.unwrap_or(sc.seed);
    let ep = run_episode(&EpisodeSpec {
        scenario: &sc,
        planner,
        policies: &policies,
        seed,
        record: true,
    })?;
    let png = plot_episode(&sc, &ep, &a.out)?;
    let json = serde_json::to_string(&ep)?;
    std::fs::write(a.out.join("episode.json"), format!("{json}\n"))?;
    print_episode(&sc, &ep);
    println!("  wrote {}", png.display());
    if a.json {
        println!("{json}");
    }
    Ok(())
}

/// Exit code 1 when any process died; the summary is printed first either way.
fn cmd_run(a: RunArgs) -> Result<()> {
    let sc = load_scenario(&a.scenario)?;
    let planner: PlannerKind = a.planner.parse().map_err(usage)?;
    let (_, policies) = resolve_policies(&a.policies, &[planner])?.remove(0);
    let plan = run::RunPlan {
        scenario: &sc,
        planner,
        policies: &policies,
        seed: a.seed.unwrap_or(sc.seed),
        episodes: a.episodes,
        clock: a.clock,
        speed: a.speed,
        tick_timeout: a.tick_timeout,
        out: &a.out,
    };
    run::check(&plan, a.in_process)?;
    let summary = if a.in_process {
        run::in_process(&plan)?
    } else {
        run::zenoh(&plan)?
    };
    for ep in &summary.episodes {
        print_episode(&sc, &ep.result);
        let misses: u64 = ep.misses.values().sum();
        println!(
            "  {} {} · {:.0} ticks/s · {misses} missed ticks · {} late · {} messages dropped by the sim",
            summary.transport,
            summary.clock,
            ep.ticks_per_s,
            ep.late,
            ep.dropped.total()
        );
        if let Some(rt) = &ep.realtime {
            println!(
                "  real time: tick jitter p50 {:.2} ms p99 {:.2} ms · frame delay error p99 {:.2} ms ({} frames)",
                rt.tick_jitter_ms_p50, rt.tick_jitter_ms_p99, rt.frame_delay_error_ms_p99, rt.frames
            );
        }
    }
    if let Some(last) = summary.episodes.last() {
        let png = plot_episode(&sc, &last.result, &a.out)?;
        println!("  wrote {}", png.display());
    }
    for d in &summary.died {
        eprintln!("error: {d}");
    }
    if a.json {
        println!("{}", serde_json::to_string(&summary)?);
    }
    if !summary.died.is_empty() {
        anyhow::bail!("{} process(es) died or failed", summary.died.len());
    }
    if summary.episodes.len() as u64 != a.episodes {
        anyhow::bail!(
            "{} of {} episodes completed",
            summary.episodes.len(),
            a.episodes
        );
    }
    Ok(())
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    match v.len() {
        0 => f64::NAN,
        n if n % 2 == 1 => v[n / 2],
        n => (v[n / 2 - 1] + v[n / 2]) / 2.0,
    }
}

/// Lockstep throughput (over Zenoh beside in-process), then real-time pacing
/// (tick jitter, emulated-frame-delay error), medians over the episodes.
fn cmd_bench(a: BenchArgs) -> Result<()> {
    use hhma_node::sim::ClockMode;
    let planner: PlannerKind = a.planner.parse().map_err(usage)?;
    let (_, policies) = resolve_policies(&a.policies, &[planner])?.remove(0);
    let scenario = |cfg: &Path, max_time: f64| {
        Scenario::from_file(cfg)
            .and_then(|sc| sc.with_number("mission.max_time", max_time, Path::new("--max-time")))
            .map_err(usage)
    };
    let plan = |sc: &Scenario, clock, episodes, speed| -> Result<_> {
        // A closure cannot return a borrow of its argument: build and run here.
        let plan = run::RunPlan {
            scenario: sc,
            planner,
            policies: &policies,
            seed: a.seed,
            episodes,
            clock,
            speed,
            tick_timeout: 10.0,
            out: &a.out,
        };
        run::check(&plan, false)?;
        let z = run::zenoh(&plan)?;
        if !z.died.is_empty() {
            anyhow::bail!("{}", z.died.join("; "));
        }
        let i = (clock == ClockMode::Lockstep)
            .then(|| run::in_process(&plan))
            .transpose()?;
        Ok((z, i))
    };
    println!("| scenario | vehicles | ticks/episode | lockstep over Zenoh (median ticks/s) | in-process (median ticks/s) |");
    println!("|---|---|---|---|---|");
    for cfg in &a.configs {
        let sc = scenario(cfg, a.max_time)?;
        let (z, i) = plan(&sc, ClockMode::Lockstep, a.episodes, 1.0)
            .with_context(|| cfg.display().to_string())?;
        let i = i.expect("lockstep runs in process too");
        let ticks = median(z.episodes.iter().map(|e| e.result.ticks as f64).collect());
        println!(
            "| {} | {} | {ticks:.0} | {:.0} | {:.0} |",
            cfg.display(),
            1 + sc.formations.len() * 4,
            median(z.episodes.iter().map(|e| e.ticks_per_s).collect()),
            median(i.episodes.iter().map(|e| e.ticks_per_s).collect()),
        );
    }
    if a.realtime_episodes == 0 {
        return Ok(());
    }
    println!();
    println!("| scenario | speed | ticks | tick jitter p50 (ms) | tick jitter p99 (ms) | frame delay error p99 (ms) | frames |");
    println!("|---|---|---|---|---|---|---|");
    for cfg in &a.configs {
        let sc = scenario(cfg, a.realtime_time)?;
        let (z, _) = plan(&sc, ClockMode::Realtime, a.realtime_episodes, a.speed)
            .with_context(|| cfg.display().to_string())?;
        let rt: Vec<_> = z
            .episodes
            .iter()
            .filter_map(|e| e.realtime.as_ref())
            .collect();
        let m = |f: fn(&hhma_node::sim::RealtimeStats) -> f64| {
            median(rt.iter().map(|r| f(r)).collect())
        };
        println!(
            "| {} | {}× | {:.0} | {:.2} | {:.2} | {:.2} | {:.0} |",
            cfg.display(),
            a.speed,
            median(z.episodes.iter().map(|e| e.result.ticks as f64).collect()),
            m(|r| r.tick_jitter_ms_p50),
            m(|r| r.tick_jitter_ms_p99),
            m(|r| r.frame_delay_error_ms_p99),
            m(|r| r.frames as f64),
        );
    }
    Ok(())
}

fn cmd_sweep(a: SweepArgs) -> Result<()> {
    let sc = load_scenario(&a.scenario)?;
    let planners = resolve_policies(&a.policies, &parse_planners(&a.planner)?)?;
    let seed = a.seed.unwrap_or(sc.seed);
    let cells = sweep::run(
        &sc,
        &a.scenario.config,
        &a.param,
        &a.values,
        &planners,
        a.episodes,
        seed,
    )?;
    println!("{}", sweep::table(&a.param, &cells));
    sweep::write_outputs(&a.out, &a.param, &cells)?;
    eprintln!("wrote {0}/sweep.csv and {0}/sweep.png", a.out.display());
    Ok(())
}

/// A file that breaks its policy contract: exit code 1, after every file is reported.
fn cmd_inspect(a: InspectArgs) -> Result<()> {
    let mut bad = 0;
    for f in &a.files {
        match hhma_agents::policy::inspect(f) {
            Ok(report) => println!("{report}"),
            Err(e) => {
                eprintln!("error: {e}");
                bad += 1;
            }
        }
    }
    if bad > 0 {
        anyhow::bail!(
            "{bad} of {} file(s) violate their policy contract",
            a.files.len()
        );
    }
    Ok(())
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.cmd {
        Cmd::Eval(a) => cmd_eval(a),
        Cmd::Episode(a) => cmd_episode(a),
        Cmd::Sweep(a) => cmd_sweep(a),
        Cmd::Run(a) => cmd_run(a),
        Cmd::Bench(a) => cmd_bench(a),
        Cmd::Inspect(a) => cmd_inspect(a),
        Cmd::Hcc(a) => hhma_node::block_on(hhma_node::hcc::run(a)),
        Cmd::Train(a) => train::run(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) if e.is::<UsageError>() => {
            eprintln!("error: {e}");
            ExitCode::from(2)
        }
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(1)
        }
    }
}
