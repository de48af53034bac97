//! The in-process mission loop: world + vehicle computers + link emulator, stepping
//! at dt with no I/O and no clock (design principle 1).
//!
//! Per tick: the world senses (and applies the success rule); frames due by now are
//! delivered to their receivers' inboxes; every computer steps in the fixed vehicle
//! order; their frames are submitted to the emulator at the current time (so even an
//! ideal link delivers them at the next tick, as it would between separate
//! processes); the world advances by the commands.

use crate::outbox::{link_between, Outbox};
use crate::planner::PlannerKind;
use crate::uav::UavComputer;
use crate::usv::UsvComputer;
use crate::uuv::UuvComputer;
use hhma_links::emulator::LinkReport;
use hhma_links::msg::{Command, LinkMsg};
use hhma_links::wire::{self, Body, Envelope};
use hhma_links::{Frame, FrameEmulator, VehicleId};
use hhma_sim::config::Scenario;
use hhma_sim::world::{Found, Snapshot, World, UUVS_PER_FORMATION};
use serde::Serialize;
use std::collections::BTreeMap;

/// What to run.
#[derive(Clone, Debug)]
pub struct EpisodeSpec<'a> {
    pub scenario: &'a Scenario,
    pub planner: PlannerKind,
    pub seed: u64,
    /// Keep every tick's snapshot (for plots); off for bulk evaluation.
    pub record: bool,
}

/// The outcome of one episode.
#[derive(Clone, Debug, Serialize)]
pub struct EpisodeResult {
    pub seed: u64,
    pub planner: String,
    pub success: bool,
    /// Search time when successful, else the time the episode ran (s).
    pub time: f64,
    pub found_by: Option<String>,
    pub ticks: u64,
    /// Metres travelled per UUV.
    pub uuv_distances: Vec<f64>,
    /// Per link ("acoustic", "rf") frame counters.
    pub links: BTreeMap<String, LinkReport>,
    /// Link frames that arrived but could not be decoded.
    pub undecodable: u64,
    #[serde(skip)]
    pub trace: Vec<Snapshot>,
    /// Earth-frame sonar detections received by the USVs, with their time.
    #[serde(skip)]
    pub detections: Vec<(f64, [f64; 3])>,
    /// Each formation's target estimate per tick [x, y, z, r].
    #[serde(skip)]
    pub estimates: Vec<Vec<[f64; 4]>>,
}

/// Decodes a frame's link message; a frame that does not decode (or is not a link
/// message) is counted by the caller, never fatal.
fn decode(bytes: &[u8]) -> Option<LinkMsg> {
    match wire::decode(bytes) {
        Ok(Envelope {
            body: Body::Link(msg),
            ..
        }) => Some(msg),
        _ => None,
    }
}

/// Runs one episode to success or the time limit.
pub fn run_episode(spec: &EpisodeSpec) -> EpisodeResult {
    let sc = spec.scenario;
    let mut world = World::new(
        sc,
        spec.seed,
        &spec.planner.starts(sc),
        spec.planner.needs_oracle(),
    );
    let ids = world.vehicles();
    let mut uav = UavComputer::new(sc);
    let mut usvs: Vec<UsvComputer> = (0..sc.formations.len())
        .map(|f| UsvComputer::new(f as u8, sc, spec.planner.build(sc, f)))
        .collect();
    let mut uuvs: Vec<UuvComputer> = ids
        .iter()
        .filter(|id| matches!(id, VehicleId::Uuv { .. }))
        .map(|id| UuvComputer::new(*id, sc, None))
        .collect();
    let mut emu = FrameEmulator::new(&sc.links, spec.seed);
    let mut inbox: BTreeMap<VehicleId, Vec<(VehicleId, LinkMsg)>> = BTreeMap::new();
    let mut undecodable = 0;
    let mut trace = Vec::new();
    let mut detections = Vec::new();
    let mut estimates = vec![Vec::new(); usvs.len()];
    loop {
        let sensing = world.sense();
        if spec.record {
            trace.push(world.snapshot());
        }
        if world.done() {
            break;
        }
        let (tick, now) = (world.tick(), world.time());
        for d in emu.due(now) {
            match decode(&d.frame.payload) {
                Some(msg) => inbox
                    .entry(d.frame.dst)
                    .or_default()
                    .push((d.frame.src, msg)),
                None => undecodable += 1,
            }
        }
        let mut take = |id: VehicleId| inbox.remove(&id).unwrap_or_default();
        let mut outboxes: Vec<(VehicleId, Outbox)> = Vec::with_capacity(ids.len());
        outboxes.push((
            VehicleId::Uav,
            uav.step(tick, &sensing.uav, &take(VehicleId::Uav)),
        ));
        for (f, usv) in usvs.iter_mut().enumerate() {
            let id = VehicleId::Usv { f: f as u8 };
            let msgs = take(id);
            for (_, m) in &msgs {
                if let LinkMsg::Report(r) = m {
                    if r.kappa[0] > 0.5 {
                        detections.push((
                            now,
                            [r.kappa[1] as f64, r.kappa[2] as f64, r.kappa[3] as f64],
                        ));
                    }
                }
            }
            outboxes.push((id, usv.step(tick, &sensing.usvs[f], &msgs)));
            estimates[f].push(usv.estimate());
            for k in 0..UUVS_PER_FORMATION {
                let u = &mut uuvs[f * UUVS_PER_FORMATION + k];
                let msgs: Vec<LinkMsg> = take(u.id()).into_iter().map(|(_, m)| m).collect();
                outboxes.push((
                    u.id(),
                    u.step(tick, &sensing.uuvs[f * UUVS_PER_FORMATION + k], &msgs),
                ));
            }
        }
        let mut commands: Vec<Command> = Vec::with_capacity(outboxes.len());
        for (src, out) in outboxes {
            for o in out.frames {
                let Some(link) = link_between(src, o.dst) else {
                    continue;
                };
                emu.submit(Frame {
                    link,
                    src,
                    dst: o.dst,
                    send_time: now,
                    src_pos: world.position(src),
                    dst_pos: world.position(o.dst),
                    payload: wire::encode_link(tick, src, &o.msg),
                });
            }
            commands.push(out.command);
        }
        world.advance(&commands);
    }
    let found: Option<Found> = world.found();
    let stats = emu.stats();
    EpisodeResult {
        seed: spec.seed,
        planner: spec.planner.name().to_string(),
        success: found.is_some(),
        time: found.map_or(world.time(), |f| f.time),
        found_by: found.map(|f| f.uuv.to_string()),
        ticks: world.tick(),
        uuv_distances: world.uuv_distances(),
        links: [hhma_links::Link::Acoustic, hhma_links::Link::Rf]
            .into_iter()
            .map(|l| (l.as_str().to_string(), stats.link(l).report()))
            .collect(),
        undecodable,
        trace,
        detections,
        estimates,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use hhma_sim::config::Motion;

    fn run(planner: PlannerKind, motion: Motion, seed: u64) -> EpisodeResult {
        let mut sc = Scenario::default();
        sc.mission.motion = motion;
        run_episode(&EpisodeSpec {
            scenario: &sc,
            planner,
            seed,
            record: false,
        })
    }

    #[test]
    fn oracle_finds_the_target_in_both_motion_modes() {
        for motion in [Motion::Ideal, Motion::Kinematic] {
            for seed in 0..5 {
                let r = run(PlannerKind::Oracle, motion, seed);
                assert!(r.success, "{motion:?} seed {seed}: {r:?}");
                assert!(r.time < 400.0);
            }
        }
    }

    /// Eq. 7b in the running system: once the USV has settled, its largest
    /// distance to a UUV stays below d_max at every tick where that is feasible.
    #[test]
    fn usv_keeps_its_uuvs_in_range_after_settling() {
        let sc = Scenario::default();
        for (planner, seed) in [
            (PlannerKind::Oracle, 11),
            (PlannerKind::Parallel, 12),
            (PlannerKind::ExtendedSquare, 13),
        ] {
            let mut sc = sc.clone();
            sc.mission.max_time = 900.0;
            let r = run_episode(&EpisodeSpec {
                scenario: &sc,
                planner,
                seed,
                record: true,
            });
            for snap in r.trace.iter().skip(60) {
                let uuvs: Vec<[f64; 3]> = snap
                    .uuvs
                    .iter()
                    .map(|u| [u.pose[0], u.pose[1], u.pose[2]])
                    .collect();
                if !hhma_sim::usv::formation_point(&uuvs, sc.usv.d_max).1 {
                    continue;
                }
                let usv = snap.usvs[0];
                let worst = uuvs
                    .iter()
                    .map(|u| {
                        ((u[0] - usv[0]).powi(2) + (u[1] - usv[1]).powi(2) + u[2] * u[2]).sqrt()
                    })
                    .fold(0.0, f64::max);
                assert!(
                    worst < sc.usv.d_max,
                    "{planner} seed {seed} t={}: {worst:.1} m",
                    snap.time
                );
            }
        }
    }

    #[test]
    fn lossy_links_are_deterministic_and_counted() {
        let mut sc = Scenario::default();
        sc.links.acoustic.loss = 0.3;
        sc.links.acoustic.sound_speed = 1500.0;
        sc.links.acoustic.bitrate = 1000.0;
        sc.mission.max_time = 300.0;
        let go = || {
            run_episode(&EpisodeSpec {
                scenario: &sc,
                planner: PlannerKind::Oracle,
                seed: 4,
                record: false,
            })
        };
        let (a, b) = (go(), go());
        assert_eq!(
            serde_json::to_string(&a).unwrap(),
            serde_json::to_string(&b).unwrap()
        );
        let ac = &a.links["acoustic"];
        assert!(ac.dropped_loss > 0 && ac.delivered > 0, "{ac:?}");
        assert!(
            a.success,
            "the oracle still finds the target through 30 % loss"
        );
    }

    #[test]
    fn same_seed_same_episode() {
        let a = run(PlannerKind::Parallel, Motion::Kinematic, 3);
        let b = run(PlannerKind::Parallel, Motion::Kinematic, 3);
        assert_eq!(
            serde_json::to_string(&a).unwrap(),
            serde_json::to_string(&b).unwrap()
        );
    }
}
