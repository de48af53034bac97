//! The in-process mission loop: world + vehicle computers + link emulator, stepping
//! at dt with no I/O and no clock (design principle 1).
//!
//! Per tick: the world senses (and applies the success rule); frames due by now are
//! delivered to their receivers' inboxes; every computer steps in the fixed vehicle
//! order; their frames are submitted to the emulator at the current time (so even an
//! ideal link delivers them at the next tick, as it would between separate
//! processes); the world advances by the commands.

use crate::control::{GeometricController, MovingController, PolicyController};
use crate::outbox::{link_between, Outbox};
use crate::planner::{Planner, PlannerKind};
use crate::policy::{PolicyError, PolicyFiles, Role};
use crate::uav::UavComputer;
use crate::usv::UsvComputer;
use crate::uuv::UuvComputer;
use hhma_links::emulator::LinkReport;
use hhma_links::msg::{Command, LinkMsg};
use hhma_links::wire::{self, Body, Envelope};
use hhma_links::{Frame, FrameEmulator, VehicleId};
use hhma_sim::config::Scenario;
use hhma_sim::world::{Found, Sensing, Snapshot, Starts, World, UUVS_PER_FORMATION};
use serde::Serialize;
use std::collections::BTreeMap;

/// What to run.
#[derive(Clone, Debug)]
pub struct EpisodeSpec<'a> {
    pub scenario: &'a Scenario,
    pub planner: PlannerKind,
    /// Policy files: the `rl` planner's π^E and π^P, and π^M for the UUVs
    /// when `moving` is set (else the geometric controller drives).
    pub policies: &'a PolicyFiles,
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
    /// Policy actions (NaN, infinite, out of contract, failed) replaced by a
    /// safe default, over all vehicles.
    pub policy_fallbacks: u64,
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

/// Who runs an episode: the method's name and starts, and the planner and
/// UUV controllers every vehicle computer is built with.
pub struct Crew {
    pub planner: String,
    pub starts: Starts,
    /// Hand the true target to the USVs (the oracle).
    pub oracle: bool,
    /// One per formation.
    pub planners: Vec<Box<dyn Planner>>,
    /// One per UUV in vehicle order (formation-major); `None` or missing: the
    /// geometric controller.
    pub controllers: Vec<Option<Box<dyn MovingController>>>,
}

/// One episode in progress: the world, every vehicle computer and the link
/// emulator, advanced one tick at a time by [`Mission::step`].
pub struct Mission {
    planner: String,
    seed: u64,
    record: bool,
    world: World,
    ids: Vec<VehicleId>,
    uav: UavComputer,
    usvs: Vec<UsvComputer>,
    uuvs: Vec<UuvComputer>,
    emu: FrameEmulator,
    inbox: BTreeMap<VehicleId, Vec<(VehicleId, LinkMsg)>>,
    sensing: Option<Sensing>,
    undecodable: u64,
    trace: Vec<Snapshot>,
    detections: Vec<(f64, [f64; 3])>,
    estimates: Vec<Vec<[f64; 4]>>,
}

impl Mission {
    /// An episode run by `crew`. The trainer uses this to plug in its own
    /// actors; [`Mission::from_spec`] builds the deployed ones.
    pub fn new(sc: &Scenario, seed: u64, crew: Crew, record: bool) -> Self {
        let world = World::new(sc, seed, &crew.starts, crew.oracle);
        let ids = world.vehicles();
        let usvs: Vec<UsvComputer> = crew
            .planners
            .into_iter()
            .enumerate()
            .map(|(f, p)| UsvComputer::new(f as u8, sc, p))
            .collect();
        let mut controllers = crew.controllers.into_iter();
        let uuvs = ids
            .iter()
            .filter(|id| matches!(id, VehicleId::Uuv { .. }))
            .map(|id| UuvComputer::new(*id, sc, controllers.next().flatten()))
            .collect();
        Mission {
            planner: crew.planner,
            seed,
            record,
            ids,
            uav: UavComputer::new(sc),
            estimates: vec![Vec::new(); usvs.len()],
            usvs,
            uuvs,
            emu: FrameEmulator::new(&sc.links, seed),
            inbox: BTreeMap::new(),
            sensing: None,
            undecodable: 0,
            trace: Vec::new(),
            detections: Vec::new(),
            world,
        }
    }

    /// The episode `spec` describes, with its policies loaded.
    ///
    /// # Errors
    /// A policy file is missing or violates its contract.
    pub fn from_spec(spec: &EpisodeSpec) -> Result<Self, PolicyError> {
        let sc = spec.scenario;
        let planners = (0..sc.formations.len())
            .map(|f| spec.planner.build(sc, f, spec.policies))
            .collect::<Result<Vec<_>, _>>()?;
        let brake = GeometricController {
            limits: sc.uuv.clone(),
            dt: sc.mission.dt,
        };
        let controllers = match &spec.policies.moving {
            Some(_) => (0..sc.formations.len() * UUVS_PER_FORMATION)
                .map(|_| {
                    let p = spec.policies.load(Role::Moving)?;
                    let c = PolicyController::new(Box::new(p), brake.clone());
                    Ok(Some(Box::new(c) as Box<dyn MovingController>))
                })
                .collect::<Result<Vec<_>, PolicyError>>()?,
            None => Vec::new(),
        };
        let crew = Crew {
            planner: spec.planner.name().to_string(),
            starts: spec.planner.starts(sc),
            oracle: spec.planner.needs_oracle(),
            planners,
            controllers,
        };
        Ok(Mission::new(sc, spec.seed, crew, spec.record))
    }

    pub fn world(&self) -> &World {
        &self.world
    }

    /// What the vehicles sensed at the start of the last tick stepped.
    pub fn sensing(&self) -> Option<&Sensing> {
        self.sensing.as_ref()
    }

    /// Formation `f`'s USV computer.
    pub fn usv(&self, f: usize) -> &UsvComputer {
        &self.usvs[f]
    }

    /// One tick: sense (and apply the success rule); deliver the frames due;
    /// step every computer in the fixed vehicle order; submit their frames at
    /// the current time (so even an ideal link delivers them at the next tick,
    /// as between separate processes); advance the world. Returns `false`,
    /// without stepping, once the episode is over.
    pub fn step(&mut self) -> bool {
        let sensing = self.world.sense();
        if self.record {
            self.trace.push(self.world.snapshot());
        }
        if self.world.done() {
            self.sensing = Some(sensing);
            return false;
        }
        let (tick, now) = (self.world.tick(), self.world.time());
        for d in self.emu.due(now) {
            match decode(&d.frame.payload) {
                Some(msg) => self
                    .inbox
                    .entry(d.frame.dst)
                    .or_default()
                    .push((d.frame.src, msg)),
                None => self.undecodable += 1,
            }
        }
        let inbox = &mut self.inbox;
        let mut take = |id: VehicleId| inbox.remove(&id).unwrap_or_default();
        let mut outboxes: Vec<(VehicleId, Outbox)> = Vec::with_capacity(self.ids.len());
        outboxes.push((
            VehicleId::Uav,
            self.uav.step(tick, &sensing.uav, &take(VehicleId::Uav)),
        ));
        for (f, usv) in self.usvs.iter_mut().enumerate() {
            let id = VehicleId::Usv { f: f as u8 };
            let msgs = take(id);
            for (_, m) in &msgs {
                if let LinkMsg::Report(r) = m {
                    if r.kappa[0] > 0.5 {
                        self.detections.push((
                            now,
                            [r.kappa[1] as f64, r.kappa[2] as f64, r.kappa[3] as f64],
                        ));
                    }
                }
            }
            outboxes.push((id, usv.step(tick, &sensing.usvs[f], &msgs)));
            self.estimates[f].push(usv.estimate());
            for k in 0..UUVS_PER_FORMATION {
                let n = f * UUVS_PER_FORMATION + k;
                let u = &mut self.uuvs[n];
                let msgs: Vec<LinkMsg> = take(u.id()).into_iter().map(|(_, m)| m).collect();
                outboxes.push((u.id(), u.step(tick, &sensing.uuvs[n], &msgs)));
            }
        }
        let mut commands: Vec<Command> = Vec::with_capacity(outboxes.len());
        for (src, out) in outboxes {
            for o in out.frames {
                let Some(link) = link_between(src, o.dst) else {
                    continue;
                };
                self.emu.submit(Frame {
                    link,
                    src,
                    dst: o.dst,
                    send_time: now,
                    src_pos: self.world.position(src),
                    dst_pos: self.world.position(o.dst),
                    payload: wire::encode_link(tick, src, &o.msg),
                });
            }
            commands.push(out.command);
        }
        self.sensing = Some(sensing);
        self.world.advance(&commands);
        true
    }

    /// The episode's outcome (call after [`Mission::step`] returned `false`,
    /// or any time to cut the episode short).
    pub fn finish(self) -> EpisodeResult {
        let found: Option<Found> = self.world.found();
        let stats = self.emu.stats();
        let policy_fallbacks = self.usvs.iter().map(UsvComputer::fallbacks).sum::<u64>()
            + self.uuvs.iter().map(UuvComputer::fallbacks).sum::<u64>();
        EpisodeResult {
            seed: self.seed,
            planner: self.planner,
            success: found.is_some(),
            time: found.map_or(self.world.time(), |f| f.time),
            found_by: found.map(|f| f.uuv.to_string()),
            ticks: self.world.tick(),
            uuv_distances: self.world.uuv_distances(),
            links: [hhma_links::Link::Acoustic, hhma_links::Link::Rf]
                .into_iter()
                .map(|l| (l.as_str().to_string(), stats.link(l).report()))
                .collect(),
            undecodable: self.undecodable,
            policy_fallbacks,
            trace: self.trace,
            detections: self.detections,
            estimates: self.estimates,
        }
    }
}

/// Runs one episode to success or the time limit.
///
/// # Errors
/// A policy file of `spec` is missing or violates its contract.
pub fn run_episode(spec: &EpisodeSpec) -> Result<EpisodeResult, PolicyError> {
    let mut m = Mission::from_spec(spec)?;
    while m.step() {}
    Ok(m.finish())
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
            policies: &PolicyFiles::geometric(),
            seed,
            record: false,
        })
        .unwrap()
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
                policies: &PolicyFiles::geometric(),
                seed,
                record: true,
            })
            .unwrap();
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
                policies: &PolicyFiles::geometric(),
                seed: 4,
                record: false,
            })
            .unwrap()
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
