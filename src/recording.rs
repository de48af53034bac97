//! `--record FILE.mcap` for the in-process commands (`hhma episode`, `hhma
//! run --in-process`): one episode through a recorder's tap.

use anyhow::Result;
use hhma_agents::mission::{EpisodeResult, EpisodeSpec, Mission};
use hhma_node::usage;
use hhma_record::{RecordStats, Recorder, RunInfo, WhenFull};
use std::path::Path;

/// Runs `spec`'s episode, recording it to `file` when given. The file is
/// created before the episode starts, so a bad path costs no episode.
///
/// # Errors
/// The file cannot be created (a usage error naming it), a policy file is
/// refused, or a write failed.
pub fn episode(
    spec: &EpisodeSpec,
    file: Option<&Path>,
) -> Result<(EpisodeResult, Option<RecordStats>)> {
    let recorder = file
        .map(|f| Recorder::create(f, &run_info(spec)).map_err(usage))
        .transpose()?;
    let mut m = Mission::from_spec(spec).map_err(|e| anyhow::anyhow!("seed {}: {e}", spec.seed))?;
    if let Some(r) = &recorder {
        m.set_tap(r.tap(WhenFull::Wait));
    }
    while m.step() {}
    let result = m.finish();
    let stats = recorder.map(Recorder::finish).transpose()?;
    Ok((result, stats))
}

/// What `spec`'s recording says it was run from: all of it, so `hhma replay
/// --check` can run it again.
pub fn run_info(spec: &EpisodeSpec) -> RunInfo {
    RunInfo {
        seed: Some(spec.seed),
        planner: Some(spec.planner.name().to_string()),
        policies: RunInfo::policies_of(spec.policies, spec.planner.needs_policies()),
        ..RunInfo::scenario(spec.scenario)
    }
}

/// One line saying what a recording holds and lost.
pub fn print_stats(file: &Path, s: &RecordStats) {
    println!(
        "  recorded {}: {} messages, {} bytes, {} dropped (writer queue full)",
        file.display(),
        s.messages,
        s.bytes,
        s.dropped
    );
}
