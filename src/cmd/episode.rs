//! `hhma episode`: one episode in this process, its summary, trajectory.png and
//! episode.json. `hhma run` prints and plots its episodes the same way.

use crate::args::{motion_name, EpisodeArgs};
use crate::plot;
use crate::recording;
use anyhow::{Context, Result};
use hhma_agents::mission::{EpisodeResult, EpisodeSpec};
use hhma_sim::config::Scenario;
use std::path::{Path, PathBuf};

#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    setup: EpisodeArgs,
    #[arg(long, default_value = "oracle")]
    planner: String,
    #[arg(long)]
    json: bool,
    /// Output directory for trajectory.png and episode.json.
    #[arg(long, default_value = "out/episode")]
    out: PathBuf,
    /// Record the episode to this MCAP file (docs/architecture.md#recording).
    #[arg(long, value_name = "FILE.mcap")]
    record: Option<PathBuf>,
}

pub fn run(a: Args) -> Result<()> {
    let sc = a.setup.load()?;
    let (planner, policies) = a.setup.planner(&a.planner)?;
    let spec = EpisodeSpec {
        scenario: &sc,
        planner,
        policies: &policies,
        seed: a.setup.seed(&sc),
        record: true,
    };
    let (ep, stats) = recording::episode(
        &spec,
        recording::Outputs {
            record: a.record.as_deref(),
            live: None,
        },
    )?;
    let png = plot_trajectory(&sc, &ep, &a.out)?;
    let json = serde_json::to_string(&ep)?;
    std::fs::write(a.out.join("episode.json"), format!("{json}\n"))?;
    print_summary(&sc, &ep);
    println!("  wrote {}", png.display());
    if let (Some(file), Some(s)) = (&a.record, &stats) {
        recording::print_stats(file, s);
    }
    if a.json {
        println!("{json}");
    }
    Ok(())
}

/// Writes `dir/trajectory.png` of `ep`, framed by every formation's UUV box.
pub fn plot_trajectory(sc: &Scenario, ep: &EpisodeResult, dir: &Path) -> Result<PathBuf> {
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
pub fn print_summary(sc: &Scenario, ep: &EpisodeResult) {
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
            "  {link:>8}: sent {} delivered {} dropped {} (range {}, loss {}, collision {}, half-duplex {}), in flight at the end {}",
            r.sent,
            r.delivered,
            r.dropped(),
            r.dropped_range,
            r.dropped_loss,
            r.dropped_collision,
            r.dropped_half_duplex,
            r.in_flight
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
