//! `--record FILE.mcap` and `--foxglove IP:PORT` for the in-process commands
//! (`hhma episode`, `hhma run --in-process`): one episode through a
//! recorder's tap, to the file, the live view, or both.

use anyhow::Result;
use hhma_agents::mission::{EpisodeResult, EpisodeSpec, Mission};
use hhma_node::usage;
use hhma_record::{LiveView, RecordStats, Recorder, RunInfo, WhenFull};
use std::path::Path;
use std::time::{Duration, Instant};

/// Where an in-process episode goes besides its summary.
#[derive(Clone, Copy, Debug, Default)]
pub struct Outputs<'a> {
    /// The MCAP file to record to.
    pub record: Option<&'a Path>,
    /// The live view to serve.
    pub live: Option<Live<'a>>,
}

/// A live view of an in-process episode. The loop runs some 100k ticks/s,
/// which no viewer can follow, so it is paced to `speed`.
#[derive(Clone, Copy, Debug)]
pub struct Live<'a> {
    /// `IP:PORT` to serve on.
    pub addr: &'a str,
    /// Simulated seconds per wall second.
    pub speed: f64,
    /// How long the view keeps serving after the episode.
    pub linger: Duration,
}

/// Runs `spec`'s episode into `out`. The file is created and the address
/// bound before the episode starts, so a bad path or address costs no
/// episode; recording waits for the writer (the file is whole), and the live
/// view paces the loop.
///
/// # Errors
/// The file cannot be created or the address served (a usage error naming
/// it), a policy file is refused, or a write failed.
pub fn episode(spec: &EpisodeSpec, out: Outputs) -> Result<(EpisodeResult, Option<RecordStats>)> {
    // The server runs on a runtime of its own: nothing else here is async.
    let (runtime, live) = match out.live {
        Some(l) => {
            let rt = hhma_node::sim::runtime()?;
            let view = rt.block_on(LiveView::serve(l.addr)).map_err(usage)?;
            (Some(rt), Some(view))
        }
        None => (None, None),
    };
    let url = live.as_ref().map(LiveView::url);
    let recorder = match (out.record, live) {
        (None, None) => None,
        (file, live) => Some(Recorder::start(&run_info(spec), file, live).map_err(usage)?),
    };
    if let Some(url) = url {
        eprintln!("foxglove: serving {url}");
    }
    let mut m = Mission::from_spec(spec).map_err(|e| anyhow::anyhow!("seed {}: {e}", spec.seed))?;
    if let Some(r) = &recorder {
        m.set_tap(r.tap(WhenFull::Wait));
    }
    let started = Instant::now();
    while m.step() {
        if let Some(l) = out.live {
            pace(started, m.world().time() / l.speed);
        }
    }
    let result = m.finish();
    let Some(r) = recorder else {
        return Ok((result, None));
    };
    let done = r.finish()?;
    if let (Some(view), Some(l)) = (done.live, out.live) {
        std::thread::sleep(l.linger);
        view.close();
    }
    drop(runtime);
    Ok((result, done.file))
}

/// Sleeps until `secs` after `started`.
fn pace(started: Instant, secs: f64) {
    let due = Duration::try_from_secs_f64(secs)
        .ok()
        .and_then(|at| started.checked_add(at));
    if let Some(wait) = due.and_then(|d| d.checked_duration_since(Instant::now())) {
        std::thread::sleep(wait);
    }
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
