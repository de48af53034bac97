//! `hhma replay --policy ROLE=FILE`: one vehicle's recorded inputs (its
//! sensors and the frames delivered to it, from `/wire`) fed open-loop into
//! its computer as it ran, with every observation of ROLE also handed to
//! FILE. The computer keeps acting on the recorded policy, so each
//! observation is the one the vehicle really had; FILE's answers are only
//! compared, per tick, in fractions of each action's half-range. The
//! computer's own outputs are checked against the recorded ones, which shows
//! the re-drive is faithful.

use super::source;
use anyhow::Result;
use hhma_agents::actor::Actor;
use hhma_agents::computer::VehicleComputer;
use hhma_agents::mission::moving_controller;
use hhma_agents::planner::{PlannerKind, RlPlanner};
use hhma_agents::policy::{Policy, PolicyFiles, Role};
use hhma_agents::usv::UsvComputer;
use hhma_agents::uuv::UuvComputer;
use hhma_links::msg::{Actuators, LinkMsg};
use hhma_links::wire::{self, Body};
use hhma_links::{Key, VehicleId};
use hhma_node::usage;
use hhma_record::Recording;
use hhma_sim::config::Scenario;
use std::collections::BTreeMap;
use std::io::Write;
use std::path::Path;
use std::sync::{Arc, Mutex};

/// How `--policy` reports.
pub struct Options<'a> {
    pub vehicle: Option<&'a str>,
    /// Fraction of an action's half-range above which a tick has diverged.
    pub threshold: f64,
    pub csv: Option<&'a Path>,
}

/// One observation answered by the recorded policy and the candidate.
struct Pair {
    recorded: Vec<f32>,
    candidate: Result<Vec<f32>, String>,
}

type Log = Arc<Mutex<Vec<Pair>>>;

/// The recorded policy acting, the candidate asked the same question.
struct Shadow {
    recorded: Box<dyn Actor>,
    candidate: Box<dyn Actor>,
    log: Log,
}

impl Actor for Shadow {
    fn act(&mut self, obs: &[f32]) -> Result<Vec<f32>, String> {
        let a = self.recorded.act(obs)?;
        let candidate = self.candidate.act(obs);
        if let Ok(mut log) = self.log.lock() {
            log.push(Pair {
                recorded: a.clone(),
                candidate,
            });
        }
        Ok(a)
    }
}

/// What the vehicle sent at one tick, as recorded.
#[derive(Default)]
struct Sent {
    tx: Vec<Vec<u8>>,
    actuators: Option<Vec<u8>>,
}

/// One tick's comparison.
struct Row {
    tick: u64,
    decisions: usize,
    max: f64,
    mean: f64,
}

/// Compares `spec`'s policy against `rec`'s on one vehicle and prints the report.
///
/// # Errors
/// A bad `ROLE=FILE` or vehicle, a candidate file that breaks its contract,
/// a recording whose vehicle did not run that role's policy.
pub fn run(rec: &Recording, spec: &str, o: &Options) -> Result<()> {
    let (role, file) = parse_spec(spec)?;
    let id = vehicle(role, o.vehicle)?;
    let planner = source::planner(rec)?;
    let files = source::policy_files(rec, planner)?;
    let candidate = Policy::load(file, role, files.backend).map_err(usage)?;
    let log: Log = Arc::default();
    let sc = &rec.info.scenario;
    let mut computer = build(
        sc,
        id,
        role,
        planner,
        &files,
        Box::new(candidate),
        &log,
        rec,
    )?;
    let run = rec.run().map_err(usage)?;
    let decode = |payload: &[u8], key: &str| {
        wire::decode(payload)
            .map_err(|e| anyhow::anyhow!("{}: /wire message on '{key}': {e}", rec.file.display()))
    };
    let mut sent: BTreeMap<u64, Sent> = BTreeMap::new();
    for w in &rec.wire {
        match Key::parse(&run, &w.key) {
            Ok(Key::LinkTx { src, .. }) if src == id => {
                let env = decode(&w.payload, &w.key)?;
                sent.entry(env.tick).or_default().tx.push(w.payload.clone());
            }
            Ok(Key::Actuators(v)) if v == id => {
                let env = decode(&w.payload, &w.key)?;
                sent.entry(env.tick).or_default().actuators = Some(w.payload.clone());
            }
            _ => {}
        }
    }
    let (low, high) = (role.action_low(), role.action_high());
    let mut inbox: Vec<(VehicleId, LinkMsg)> = Vec::new();
    let (mut rows, mut failed, mut stepped) = (Vec::new(), 0u64, 0u64);
    let (mut compared, mut faithful, mut first_unfaithful) = (0u64, 0u64, None);
    for w in &rec.wire {
        match Key::parse(&run, &w.key) {
            Ok(Key::LinkRx { dst, .. }) if dst == id => {
                let env = decode(&w.payload, &w.key)?;
                if let Body::Link(m) = env.body {
                    inbox.push((env.sender, m));
                }
            }
            Ok(Key::Sensors(v)) if v == id => {
                let env = decode(&w.payload, &w.key)?;
                let Some(sensors) = env.body.sensors() else {
                    continue;
                };
                let tick = env.tick;
                stepped += 1;
                let Some(out) = computer.step(tick, &sensors, &inbox) else {
                    anyhow::bail!(
                        "{}: {id}'s sensors at tick {tick} are another vehicle's",
                        rec.file.display()
                    );
                };
                inbox.clear();
                if let Some(s) = sent.get(&tick) {
                    compared += 1;
                    let tx: Vec<Vec<u8>> = out
                        .frames
                        .iter()
                        .filter(|f| hhma_agents::outbox::link_between(id, f.dst).is_some())
                        .map(|f| wire::encode_link(tick, id, &f.msg))
                        .collect();
                    let actuators = wire::encode_actuators(
                        id,
                        Actuators {
                            tick,
                            frames_sent: tx.len() as u32,
                            command: out.command,
                            policy_fallbacks: computer.fallbacks(),
                        },
                    );
                    if tx == s.tx && s.actuators.as_ref().is_none_or(|a| *a == actuators) {
                        faithful += 1;
                    } else if first_unfaithful.is_none() {
                        first_unfaithful = Some(tick);
                    }
                }
                let pairs = std::mem::take(
                    &mut *log
                        .lock()
                        .map_err(|_| anyhow::anyhow!("the comparison log was poisoned"))?,
                );
                if pairs.is_empty() {
                    continue;
                }
                let mut diffs = Vec::new();
                for p in &pairs {
                    match &p.candidate {
                        Ok(c) if c.len() == p.recorded.len() && c.iter().all(|x| x.is_finite()) => {
                            for (i, (a, b)) in p.recorded.iter().zip(c).enumerate() {
                                let half = f64::from(high[i] - low[i]) / 2.0;
                                diffs.push(f64::from((a - b).abs()) / half);
                            }
                        }
                        _ => failed += 1,
                    }
                }
                let max = diffs.iter().copied().fold(0.0, f64::max);
                let mean = diffs.iter().sum::<f64>() / diffs.len().max(1) as f64;
                rows.push(Row {
                    tick,
                    decisions: pairs.len(),
                    max,
                    mean,
                });
            }
            _ => {}
        }
    }
    if stepped == 0 {
        return Err(usage(format!(
            "{} holds no sensors of {id} on /wire (a vehicle of its scenario?)",
            rec.file.display()
        )));
    }
    report(rec, role, file, id, &rows, failed, o)?;
    println!(
        "  re-drive: the recorded policy's outputs equal the recorded ones on {faithful} of {compared} ticks{}",
        first_unfaithful.map_or(String::new(), |t| format!(" (first difference at tick {t}: the comparison is against what this build's computer did on the recorded inputs)"))
    );
    Ok(())
}

fn parse_spec(spec: &str) -> Result<(Role, &Path)> {
    let (role, file) = spec.split_once('=').ok_or_else(|| {
        usage(format!(
            "--policy {spec:?}: expected ROLE=FILE, e.g. moving=my-moving.onnx"
        ))
    })?;
    let role = Role::from_name(role.trim()).ok_or_else(|| {
        usage(format!(
            "--policy {spec:?}: unknown role '{role}' (expected moving, estimating or planning)"
        ))
    })?;
    Ok((role, Path::new(file)))
}

/// `--vehicle`, or the first vehicle that runs `role`.
fn vehicle(role: Role, given: Option<&str>) -> Result<VehicleId> {
    let id = match given {
        Some(v) => v.parse().map_err(usage)?,
        None if role == Role::Moving => VehicleId::Uuv { f: 0, i: 1 },
        None => VehicleId::Usv { f: 0 },
    };
    match (role, id) {
        (Role::Moving, VehicleId::Uuv { .. }) => Ok(id),
        (Role::Estimating | Role::Planning, VehicleId::Usv { .. }) => Ok(id),
        _ => Err(usage(format!(
            "--vehicle {id}: the {role} policy runs on {}",
            if role == Role::Moving {
                "the UUVs (e.g. f0/uuv0)"
            } else {
                "the USVs (e.g. f0/usv)"
            }
        ))),
    }
}

/// `id`'s computer as it ran, with `role`'s actor shadowed by `candidate`.
#[allow(clippy::too_many_arguments)]
fn build(
    sc: &Scenario,
    id: VehicleId,
    role: Role,
    planner: PlannerKind,
    files: &PolicyFiles,
    candidate: Box<dyn Actor>,
    log: &Log,
    rec: &Recording,
) -> Result<Box<dyn VehicleComputer>> {
    let load = |r: Role| -> Result<Box<dyn Actor>> { Ok(Box::new(files.load(r).map_err(usage)?)) };
    let mut candidate = Some(candidate);
    let mut actor = |r: Role| -> Result<Box<dyn Actor>> {
        let recorded = load(r)?;
        if r != role {
            return Ok(recorded);
        }
        Ok(match candidate.take() {
            Some(candidate) => Box::new(Shadow {
                recorded,
                candidate,
                log: log.clone(),
            }),
            None => recorded,
        })
    };
    let known = |f: u8| usize::from(f) < sc.formations.len();
    match id {
        VehicleId::Uuv { f, .. } if known(f) => {
            if files.moving.is_none() {
                return Err(usage(format!(
                    "{}: its UUVs drove with the geometric controller, not a moving policy",
                    rec.file.display()
                )));
            }
            let controller = moving_controller(sc, actor(Role::Moving)?);
            Ok(Box::new(UuvComputer::new(id, sc, Some(controller))))
        }
        VehicleId::Usv { f } if known(f) => {
            if planner != PlannerKind::Rl {
                return Err(usage(format!(
                    "{}: its USVs ran the {planner} planner; --policy {role}=… needs an rl recording",
                    rec.file.display()
                )));
            }
            let (e, p) = (actor(Role::Estimating)?, actor(Role::Planning)?);
            let rl = RlPlanner::for_formation(e, p, sc, usize::from(f));
            Ok(Box::new(UsvComputer::new(f, sc, Box::new(rl))))
        }
        _ => Err(usage(format!(
            "{}: its scenario has no vehicle {id}",
            rec.file.display()
        ))),
    }
}

fn report(
    rec: &Recording,
    role: Role,
    file: &Path,
    id: VehicleId,
    rows: &[Row],
    failed: u64,
    o: &Options,
) -> Result<()> {
    let decisions: usize = rows.iter().map(|r| r.decisions).sum();
    let worst = rows
        .iter()
        .filter(|r| r.max > 0.0)
        .max_by(|a, b| a.max.total_cmp(&b.max));
    let mean = rows
        .iter()
        .map(|r| r.mean * r.decisions as f64)
        .sum::<f64>()
        / decisions.max(1) as f64;
    let first = rows.iter().find(|r| r.max > o.threshold);
    let dt = rec.info.scenario.mission.dt;
    println!(
        "policy {role} {} on {id}: {} ticks, {decisions} decisions; |Δ action| / half-range: mean {mean:.4}, max {:.4}{}; first tick above {}: {}; candidate failures (error, NaN, wrong size): {failed}",
        file.display(),
        rows.len(),
        worst.map_or(0.0, |r| r.max),
        worst.map_or(String::new(), |r| format!(" at tick {} ({:.0} s)", r.tick, r.tick as f64 * dt)),
        o.threshold,
        first.map_or("none".to_string(), |r| format!("{} ({:.0} s)", r.tick, r.tick as f64 * dt)),
    );
    if let Some(path) = o.csv {
        let mut out = std::fs::File::create(path)
            .map_err(|e| usage(format!("cannot create {}: {e}", path.display())))?;
        writeln!(out, "tick,time,decisions,max,mean")?;
        for r in rows {
            writeln!(
                out,
                "{},{},{},{},{}",
                r.tick,
                r.tick as f64 * dt,
                r.decisions,
                r.max,
                r.mean
            )?;
        }
        println!("  wrote {}", path.display());
    }
    Ok(())
}
