//! `hhma run`: the rehearsal over Zenoh (or `--in-process`), each episode's
//! summary with its transport figures, the last one's trajectory plot, and the
//! summary JSON with `--json`.

use crate::args::EpisodeArgs;
use crate::cmd::episode::{plot_trajectory, print_summary};
use crate::launch::{self, RunPlan};
use anyhow::Result;
use hhma_node::sim::ClockMode;
use hhma_node::usage;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    setup: EpisodeArgs,
    #[arg(long, default_value = "oracle")]
    planner: String,
    #[arg(long, default_value_t = 1)]
    episodes: u64,
    /// Run the episodes in this process, without Zenoh.
    #[arg(long)]
    in_process: bool,
    /// `lockstep` (reproducible: equals --in-process bit for bit) or `realtime`
    /// (wall-clock pacing, as on the vehicles).
    #[arg(long, value_enum, default_value = "lockstep")]
    clock: ClockMode,
    /// Real time: simulated seconds per wall second (also the pace of
    /// `--in-process --foxglove`).
    #[arg(long, default_value_t = 1.0)]
    speed: f64,
    /// Lockstep: seconds the sim waits for a vehicle's tick before holding its
    /// last command and counting a miss.
    #[arg(long, default_value_t = 10.0)]
    tick_timeout: f64,
    /// Print the summary JSON (with each episode's digest) as the last line.
    #[arg(long)]
    json: bool,
    /// The processes' logs on this terminal instead of OUT/logs/.
    #[arg(short, long)]
    verbose: bool,
    /// Output directory for trajectory.png, scenario.toml and logs/.
    #[arg(long, default_value = "out/run")]
    out: PathBuf,
    /// Record the episode to this MCAP file (one episode; over Zenoh the sim
    /// writes it): docs/architecture.md#recording.
    #[arg(long, value_name = "FILE.mcap")]
    record: Option<PathBuf>,
    /// Serve the recording's channels live over the Foxglove WebSocket
    /// protocol on IP:PORT while the episode runs (one episode; in Foxglove:
    /// Open connection, Foxglove WebSocket, ws://IP:PORT). Over Zenoh the sim
    /// serves it and lockstep runs as fast as ever (watch with --clock
    /// realtime). In process, where lockstep runs some 100k ticks/s, far too
    /// fast to watch, the loop is paced to --speed. Neither changes the
    /// digest.
    #[arg(long, value_name = "IP:PORT")]
    foxglove: Option<String>,
    /// Seconds the live view keeps serving after the episode ends.
    #[arg(long, value_name = "SECS", default_value_t = 0.0)]
    foxglove_linger: f64,
}

/// Exit code 1 when any process died; the summary is printed first either way.
pub fn run(a: Args) -> Result<()> {
    let sc = a.setup.load()?;
    let (planner, policies) = a.setup.planner(&a.planner)?;
    let plan = RunPlan {
        scenario: &sc,
        planner,
        policies: &policies,
        seed: a.setup.seed(&sc),
        episodes: a.episodes,
        clock: a.clock,
        speed: a.speed,
        tick_timeout: a.tick_timeout,
        out: &a.out,
        verbose: a.verbose,
        record: a.record.as_deref(),
        foxglove: a.foxglove.as_deref(),
        foxglove_linger: a.foxglove_linger,
    };
    if a.in_process && a.clock == ClockMode::Realtime {
        return Err(usage(
            "--in-process runs lockstep only: drop --clock realtime",
        ));
    }
    plan.check()?;
    let summary = if a.in_process {
        launch::in_process(&plan)?
    } else {
        launch::zenoh(&plan)?
    };
    for ep in &summary.episodes {
        print_summary(&sc, &ep.result);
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
        let png = plot_trajectory(&sc, &last.result, &a.out)?;
        println!("  wrote {}", png.display());
    }
    if let (Some(file), Some(s)) = (&a.record, &summary.recording) {
        crate::recording::print_stats(file, s);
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
