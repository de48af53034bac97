//! `hhma replay FILE.mcap`: a past run again (docs/architecture.md#replay).
//! Without a mode flag it re-publishes the recording's wire traffic on Zenoh
//! for `hhma hcc`, `hhma record` or a live view; `--check` runs the episode
//! again and compares digests; `--policy ROLE=FILE` asks another policy file
//! for every action one vehicle took, on that vehicle's recorded inputs.

use crate::replay::{check, compare, source};
use anyhow::Result;
use hhma_node::replay as publish;
use hhma_node::session::ZenohArgs;
use hhma_node::usage;
use hhma_record::Recording;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// The recording (`--record` of `hhma episode`, `hhma run` or `hhma-sim`).
    #[arg(value_name = "FILE.mcap")]
    file: PathBuf,
    /// Run the episode again from the recording's scenario, seed, planner
    /// and policy files, and confirm its digest is the recorded one (exit 1
    /// when it is not).
    #[arg(long)]
    check: bool,
    /// Feed one vehicle's recorded inputs open-loop into its computer, and
    /// every observation of ROLE (moving, estimating, planning) also into
    /// FILE: how far FILE's actions differ from the recorded policy's.
    #[arg(long, value_name = "ROLE=FILE")]
    policy: Option<String>,
    /// The vehicle `--policy` replays (default: f0/uuv1 for moving, f0/usv
    /// for estimating and planning).
    #[arg(long, value_name = "VEHICLE")]
    vehicle: Option<String>,
    /// `--policy`: the difference, as a fraction of each action's half-range,
    /// above which a tick counts as diverged (the first one is reported).
    #[arg(long, default_value_t = 0.1)]
    threshold: f64,
    /// `--policy`: write the per-tick differences here (CSV).
    #[arg(long, value_name = "FILE.csv")]
    csv: Option<PathBuf>,
    /// Re-publishing: sim seconds per wall second (0: as fast as the
    /// session takes them).
    #[arg(long, default_value_t = 1.0)]
    speed: f64,
    /// Re-publishing: the run name to publish under (default: the
    /// recording's own, `in-process` for an in-process recording).
    #[arg(long)]
    run: Option<String>,
    /// Re-publishing: the endpoint this replay's router listens on, as
    /// `hhma-sim --listen` (default tcp/127.0.0.1:7447).
    #[arg(long, value_name = "ENDPOINT")]
    listen: Option<String>,
    #[command(flatten)]
    zenoh: ZenohArgs,
    /// A scenario file the recording must have been made with: refused,
    /// naming both fingerprints, when it is another.
    #[arg(long, value_name = "FILE.toml")]
    config: Option<PathBuf>,
}

pub fn run(a: Args) -> Result<()> {
    let rec = Recording::open(&a.file).map_err(usage)?;
    source::describe(&rec);
    if let Some(cfg) = &a.config {
        source::same_scenario(&rec, cfg)?;
    }
    if !a.check && a.policy.is_none() {
        let opts = publish::Options {
            speed: a.speed,
            run: a.run,
            listen: a.listen,
            zenoh: a.zenoh,
        };
        return hhma_node::block_on(publish::run(&rec, opts));
    }
    let mut ok = true;
    if a.check {
        ok &= check::run(&rec)?;
    }
    if let Some(spec) = &a.policy {
        let opts = compare::Options {
            vehicle: a.vehicle.as_deref(),
            threshold: a.threshold,
            csv: a.csv.as_deref(),
        };
        compare::run(&rec, spec, &opts)?;
    }
    if !ok {
        anyhow::bail!(
            "{}: the episode run again is not the recorded one",
            a.file.display()
        );
    }
    Ok(())
}
