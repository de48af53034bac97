//! What `hhma run` and `hhma bench` launch: the rehearsal — the sim and one
//! process per vehicle on loopback, talking only through Zenoh — or the same
//! episodes in this process. Both give the same summary, which ends `--json`.

use crate::children::{sibling, Logs, Proc};
use anyhow::{Context, Result};
use hhma_agents::mission::{EpisodeResult, EpisodeSpec, Ocean};
use hhma_agents::planner::PlannerKind;
use hhma_agents::policy::PolicyFiles;
use hhma_links::VehicleId;
use hhma_node::drops::Drops;
use hhma_node::policies;
use hhma_node::session::free_port;
use hhma_node::sim::{ClockMode, RealtimeStats, SimEpisode, SimLine};
use hhma_sim::config::Scenario;
use serde::Serialize;
use std::collections::BTreeMap;
use std::io::{BufRead, BufReader, IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// One episode of a run, whatever the transport.
#[derive(Clone, Debug, Serialize)]
pub struct RunEpisode {
    /// The mission loop's summary (digest included): equal across transports.
    pub result: EpisodeResult,
    /// Ticks each vehicle missed (Zenoh only; empty in-process).
    pub misses: BTreeMap<String, u64>,
    /// Real time: actuator messages applied a tick late.
    pub late: u64,
    /// Messages the sim dropped (Zenoh only).
    pub dropped: Drops,
    pub ticks_per_s: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub realtime: Option<RealtimeStats>,
}

/// The last line of `hhma run --json`.
#[derive(Clone, Debug, Serialize)]
pub struct RunSummary {
    /// `zenoh` or `in-process`.
    pub transport: &'static str,
    pub clock: &'static str,
    pub episodes: Vec<RunEpisode>,
    /// Processes that exited before they were told to (name and status).
    pub died: Vec<String>,
    /// What `--record` wrote (in process; over Zenoh the sim logs it).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub recording: Option<hhma_record::RecordStats>,
}

/// What `hhma run` was asked to do, resolved.
pub struct RunPlan<'a> {
    pub scenario: &'a Scenario,
    pub planner: PlannerKind,
    /// The files the planner and the UUVs run (checked by the caller).
    pub policies: &'a PolicyFiles,
    pub seed: u64,
    pub episodes: u64,
    pub clock: ClockMode,
    pub speed: f64,
    pub tick_timeout: f64,
    /// Where the scenario file, the process logs and the plot go.
    pub out: &'a Path,
    /// The processes' logs on this terminal instead of `out/logs/`.
    pub verbose: bool,
    /// Record the (single) episode to this MCAP file.
    pub record: Option<&'a Path>,
    /// Serve the (single) episode live on this `IP:PORT` (Foxglove WebSocket).
    pub foxglove: Option<&'a str>,
    /// Seconds the live view keeps serving after the episode.
    pub foxglove_linger: f64,
}

impl RunPlan<'_> {
    /// Bad values, before anything starts: the checks `hhma-sim` makes of the
    /// same flags.
    pub fn check(&self) -> Result<()> {
        hhma_node::checks::run_flags(self.episodes, self.speed, self.tick_timeout)?;
        if self.record.is_some() && self.episodes > 1 {
            return Err(hhma_node::usage(
                "--record records one episode: drop --episodes",
            ));
        }
        if self.foxglove.is_some() && self.episodes > 1 {
            return Err(hhma_node::usage(
                "--foxglove serves one episode: drop --episodes",
            ));
        }
        self.linger()?;
        Ok(())
    }

    fn linger(&self) -> Result<Duration> {
        Duration::try_from_secs_f64(self.foxglove_linger).map_err(|_| {
            hhma_node::usage(format!(
                "--foxglove-linger {}: expected a non-negative number of seconds",
                self.foxglove_linger
            ))
        })
    }
}

fn clock_name(c: ClockMode) -> &'static str {
    match c {
        ClockMode::Lockstep => "lockstep",
        ClockMode::Realtime => "realtime",
    }
}

/// Runs the episodes in this process.
///
/// # Errors
/// A policy file stopped loading after the caller checked it.
pub fn in_process(plan: &RunPlan) -> Result<RunSummary> {
    let mut recording = None;
    let episodes = (0..plan.episodes)
        .map(|i| {
            let started = Instant::now();
            let spec = EpisodeSpec {
                scenario: plan.scenario,
                planner: plan.planner,
                policies: plan.policies,
                seed: plan.seed + i,
                record: true,
            };
            let live = plan
                .foxglove
                .map(|addr| {
                    Ok::<_, anyhow::Error>(crate::recording::Live {
                        addr,
                        speed: plan.speed,
                        linger: plan.linger()?,
                    })
                })
                .transpose()?;
            let out = crate::recording::Outputs {
                record: plan.record,
                live,
            };
            let (result, stats) = crate::recording::episode(&spec, out)?;
            if stats.is_some() {
                recording = stats;
            }
            let ticks_per_s = result.ticks as f64 / started.elapsed().as_secs_f64().max(1e-9);
            Ok(RunEpisode {
                result,
                misses: BTreeMap::new(),
                late: 0,
                dropped: Drops::default(),
                ticks_per_s,
                realtime: None,
            })
        })
        .collect::<Result<_>>()?;
    Ok(RunSummary {
        transport: "in-process",
        clock: "lockstep",
        episodes,
        died: Vec::new(),
        recording,
    })
}

/// Prints a one-line status, overwriting the previous one on a terminal.
fn status_line(text: &str) {
    let mut err = std::io::stderr().lock();
    if err.is_terminal() {
        let _ = write!(err, "\r\x1b[2K{text}");
    } else {
        let _ = writeln!(err, "{text}");
    }
    let _ = err.flush();
}

/// Runs the episodes over Zenoh: `hhma-sim` (router on a free loopback port) and
/// one agent process per vehicle.
pub fn zenoh(plan: &RunPlan) -> Result<RunSummary> {
    std::fs::create_dir_all(plan.out)
        .with_context(|| format!("creating {}", plan.out.display()))?;
    if let Some(file) = plan.record {
        // The sim writes it; a bad path is told here, before anything starts.
        std::fs::File::create(file).map_err(|e| {
            hhma_node::usage(format!(
                "cannot create the recording {}: {e}",
                file.display()
            ))
        })?;
    }
    if let Some(addr) = plan.foxglove {
        // The sim serves it; a bad or busy address is told here, first.
        hhma_record::live::check(addr).map_err(hhma_node::usage)?;
    }
    // Agents and sim read the very scenario this process resolved (overrides included).
    let scenario_file = plan.out.join("scenario.toml");
    let text = toml::to_string(plan.scenario).context("serialising the scenario")?;
    std::fs::write(&scenario_file, text)
        .with_context(|| format!("writing {}", scenario_file.display()))?;
    let scenario_arg = scenario_file.to_string_lossy().into_owned();
    let endpoint = format!("tcp/127.0.0.1:{}", free_port()?);
    let run = format!("run{}", std::process::id());
    let ids: Vec<VehicleId> = Ocean::new(&EpisodeSpec {
        scenario: plan.scenario,
        planner: plan.planner,
        policies: &PolicyFiles::geometric(),
        seed: plan.seed,
        record: false,
    })
    .vehicles()
    .to_vec();
    let sim_bin = sibling("hhma-sim")?;
    let agent_bins: Vec<(VehicleId, &str, PathBuf)> = ids
        .iter()
        .map(|&v| {
            let name = match v {
                VehicleId::Uav => "hhma-uav",
                VehicleId::Usv { .. } => "hhma-usv",
                VehicleId::Uuv { .. } => "hhma-uuv",
            };
            sibling(name).map(|p| (v, name, p))
        })
        .collect::<Result<_>>()?;
    let logs = Logs::new(plan.out, plan.verbose)?;
    let mut sim = Proc::spawn(
        "hhma-sim".into(),
        Command::new(&sim_bin)
            .args(["--config", &scenario_arg, "--planner", plan.planner.name()])
            .args([
                "--seed",
                &plan.seed.to_string(),
                "--episodes",
                &plan.episodes.to_string(),
            ])
            .args(["--run", &run, "--listen", &endpoint, "--trace"])
            .args(
                plan.record
                    .map(|f| vec!["--record".into(), f.as_os_str().to_owned()])
                    .unwrap_or_default(),
            )
            .args(
                plan.foxglove
                    .map(|addr| {
                        vec![
                            "--foxglove".to_string(),
                            addr.to_string(),
                            "--foxglove-linger".to_string(),
                            plan.foxglove_linger.to_string(),
                        ]
                    })
                    .unwrap_or_default(),
            )
            .args(["--tick-timeout", &plan.tick_timeout.to_string()])
            .args([
                "--clock",
                clock_name(plan.clock),
                "--speed",
                &plan.speed.to_string(),
            ])
            .stdout(Stdio::piped()),
        &logs,
        "sim",
    )?;
    let (tx, lines) = mpsc::channel::<Result<SimLine, String>>();
    let stdout = sim.child.stdout.take().context("the sim's stdout")?;
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines() {
            let Ok(line) = line else { break };
            let parsed = serde_json::from_str::<SimLine>(&line).map_err(|e| format!("{e}: {line}"));
            if tx.send(parsed).is_err() {
                break;
            }
        }
    });
    let ready_by = Instant::now() + Duration::from_secs(60);
    loop {
        match lines.recv_timeout(ready_by.saturating_duration_since(Instant::now())) {
            Ok(Ok(SimLine::Ready { foxglove, .. })) => {
                if let Some(url) = foxglove {
                    eprintln!("foxglove: serving {url}");
                }
                break;
            }
            Ok(Ok(_)) => {}
            Ok(Err(e)) => anyhow::bail!("hhma-sim printed a line that is not a SimLine: {e}"),
            Err(_) => {
                sim.terminate();
                let status = sim.reap(Duration::from_secs(5));
                anyhow::bail!(
                    "hhma-sim did not become ready on {endpoint} (exit status {status:?})"
                );
            }
        }
    }
    let mut agents = Vec::new();
    for (v, name, bin) in &agent_bins {
        let mut cmd = Command::new(bin);
        cmd.args(["--id", &v.to_string(), "--config", &scenario_arg])
            .args(["--run", &run, "--connect", &endpoint])
            .stdout(Stdio::null());
        match v {
            VehicleId::Usv { .. } => {
                cmd.args(["--planner", plan.planner.name()]);
                cmd.args(policies::flags(plan.policies));
            }
            VehicleId::Uuv { .. } => {
                cmd.args(policies::flags(plan.policies));
            }
            VehicleId::Uav => {}
        }
        // `f0/uuv1` logs to f0-uuv1.log.
        let log = v.to_string().replace('/', "-");
        match Proc::spawn(format!("{name} {v}"), &mut cmd, &logs, &log) {
            Ok(agent) => agents.push(agent),
            Err(e) => {
                for a in agents.iter_mut().chain(std::iter::once(&mut sim)) {
                    a.terminate();
                    a.reap(Duration::from_secs(5));
                }
                return Err(e);
            }
        }
    }
    let mut died = Vec::new();
    let mut episodes = Vec::new();
    let mut sim_error = None;
    loop {
        match lines.recv_timeout(Duration::from_millis(200)) {
            Ok(Ok(SimLine::Status(s))) => status_line(&format!(
                "episode {} seed {} · tick {} (t = {:.0} s) · {}/{} vehicles live · {} misses · {} dropped · {:.0} ticks/s",
                s.episode, s.seed, s.tick, s.time, s.live, s.vehicles, s.misses, s.dropped, s.ticks_per_s
            )),
            Ok(Ok(SimLine::Episode(ep))) => {
                status_line("");
                episodes.push(*ep);
            }
            Ok(Ok(SimLine::Ready { .. })) => {}
            Ok(Err(e)) => sim_error = Some(format!("hhma-sim printed a line that is not a SimLine: {e}")),
            Err(mpsc::RecvTimeoutError::Timeout) => {}
            Err(mpsc::RecvTimeoutError::Disconnected) => break,
        }
        for a in agents.iter_mut() {
            if let Ok(Some(status)) = a.child.try_wait() {
                if !died.iter().any(|d: &String| d.starts_with(&a.name)) {
                    died.push(format!("{} exited early ({status})", a.name));
                    tracing::warn!("{} exited early ({status})", a.name);
                }
            }
        }
    }
    let sim_status = sim.reap(Duration::from_secs(10));
    for a in agents.iter_mut() {
        a.terminate();
    }
    for a in agents.iter_mut() {
        let already = died.iter().any(|d| d.starts_with(&a.name));
        match a.reap(Duration::from_secs(10)) {
            Some(s) if s.success() || already => {}
            s => died.push(format!("{} failed at shutdown ({s:?})", a.name)),
        }
    }
    if !sim_status.is_some_and(|s| s.success()) {
        died.push(format!("hhma-sim failed ({sim_status:?})"));
    }
    if let Some(e) = sim_error {
        died.push(e);
    }
    Ok(RunSummary {
        transport: "zenoh",
        clock: clock_name(plan.clock),
        episodes: episodes.into_iter().map(into_run_episode).collect(),
        died,
        recording: None,
    })
}

fn into_run_episode(ep: SimEpisode) -> RunEpisode {
    let mut result = ep.result;
    result.trace = ep.trace.unwrap_or_default();
    result.detections = ep.detections.unwrap_or_default();
    RunEpisode {
        result,
        misses: ep.misses,
        late: ep.late,
        dropped: ep.dropped,
        ticks_per_s: ep.ticks_per_s,
        realtime: ep.realtime,
    }
}
