//! `hhma replay --check`: the recorded episode run again in this process from
//! what the recording says it was run from. Its digest covers every vehicle's
//! and the target's true state at every tick, so equal digests mean the same
//! episode.

use super::source;
use anyhow::Result;
use hhma_agents::mission::{run_episode, EpisodeResult, EpisodeSpec};
use hhma_node::usage;
use hhma_record::Recording;
use std::time::Instant;

/// `rec`'s episode run again.
pub struct Rerun {
    pub again: EpisodeResult,
    /// Same digest and ticks as recorded.
    pub same: bool,
    /// Wall time of the run (s).
    pub secs: f64,
}

/// Runs `rec`'s episode again.
///
/// # Errors
/// The recording lacks its seed, planner or summary, or its policy files are
/// not the recorded ones.
pub fn rerun(rec: &Recording) -> Result<Rerun> {
    let recorded = summary(rec)?;
    let planner = source::planner(rec)?;
    let policies = source::policy_files(rec, planner)?;
    let spec = EpisodeSpec {
        scenario: &rec.info.scenario,
        planner,
        policies: &policies,
        seed: rec.info.seed.unwrap_or(recorded.seed),
        record: false,
    };
    let start = Instant::now();
    let again = run_episode(&spec).map_err(usage)?;
    let secs = start.elapsed().as_secs_f64();
    let same = again.digest == recorded.digest && again.ticks == recorded.ticks;
    Ok(Rerun { again, same, secs })
}

fn summary(rec: &Recording) -> Result<&EpisodeResult> {
    rec.episode.as_ref().ok_or_else(|| {
        usage(format!(
            "{} has no episode summary to check against (its run did not finish, or it was recorded from outside with `hhma record`)",
            rec.file.display()
        ))
    })
}

/// Runs `rec`'s episode again and prints whether its digest matches; `false`
/// when it does not.
///
/// # Errors
/// As [`rerun`].
pub fn run(rec: &Recording) -> Result<bool> {
    let Rerun { again, same, secs } = rerun(rec)?;
    let recorded = summary(rec)?;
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
