//! `hhma replay --check`: the recorded episode run again in this process from
//! what the recording says it was run from. Its digest covers every vehicle's
//! and the target's true state at every tick, so equal digests mean the same
//! episode.

use super::source;
use anyhow::Result;
use hhma_agents::mission::{run_episode, EpisodeSpec};
use hhma_node::usage;
use hhma_record::Recording;
use std::time::Instant;

/// Runs `rec`'s episode again and prints whether its digest matches; `false`
/// when it does not.
///
/// # Errors
/// The recording lacks its seed, planner or summary, or its policy files are
/// not the recorded ones.
pub fn run(rec: &Recording) -> Result<bool> {
    let recorded = rec.episode.as_ref().ok_or_else(|| {
        usage(format!(
            "{} has no episode summary to check against (its run did not finish, or it was recorded from outside with `hhma record`)",
            rec.file.display()
        ))
    })?;
    let planner = source::planner(rec)?;
    let policies = source::policy_files(rec, planner)?;
    let seed = rec.info.seed.unwrap_or(recorded.seed);
    let spec = EpisodeSpec {
        scenario: &rec.info.scenario,
        planner,
        policies: &policies,
        seed,
        record: false,
    };
    let start = Instant::now();
    let again = run_episode(&spec).map_err(usage)?;
    let secs = start.elapsed().as_secs_f64();
    let same = again.digest == recorded.digest && again.ticks == recorded.ticks;
    println!(
        "check: {} — run again {} ticks in {:.2} s ({:.0} ticks/s), digest {}{}",
        if same {
            "same episode"
        } else {
            "DIFFERENT episode"
        },
        again.ticks,
        secs,
        again.ticks as f64 / secs.max(1e-9),
        again.digest,
        if same {
            String::new()
        } else {
            format!(
                " (recorded: {} ticks, digest {})",
                recorded.ticks, recorded.digest
            )
        }
    );
    Ok(same)
}
