//! The in-process mission loop: world + vehicle computers + link emulator, stepping
//! at dt with no I/O and no clock (docs/architecture.md#the-tick).
//!
//! Per tick: the world senses (and applies the success rule); frames due by now are
//! delivered to their receivers' inboxes; every computer steps in the fixed vehicle
//! order; their frames are submitted to the emulator at the current time (so even an
//! ideal link delivers them at the next tick, as it would between separate
//! processes); the world advances by the commands.
//!
//! The ocean's half of that tick (sense, deliver, submit, advance, and the episode's
//! bookkeeping) is [`Ocean`], shared with the Zenoh sim node, so the distributed
//! rehearsal runs the very same code and reproduces this loop bit for bit.

use crate::actor::Actor;
use crate::computer::VehicleComputer;
use crate::control::{GeometricController, MovingController, PolicyController};
use crate::outbox::link_between;
use crate::planner::{Planner, PlannerKind};
use crate::policy::{PolicyError, PolicyFiles, Role};
use crate::tap::{FrameFate, Outcome, Tap};
use crate::uav::UavComputer;
use crate::usv::UsvComputer;
use crate::uuv::UuvComputer;
use hhma_links::emulator::Fate;
use hhma_links::emulator::LinkReport;
use hhma_links::msg::{Actuators, LinkMsg};
use hhma_links::wire;
use hhma_links::{Frame, FrameEmulator, Key, Link, Run, VehicleId};
use hhma_sim::config::Scenario;
use hhma_sim::world::{
    uuv_index, Commands, Found, Sensing, Snapshot, Starts, World, UUVS_PER_FORMATION,
};
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, HashMap};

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
#[derive(Clone, Debug, Serialize, Deserialize)]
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
    /// BLAKE3 (hex) over every vehicle's and the target's true state at every tick:
    /// two transports ran the same episode iff their digests agree.
    pub digest: String,
    /// Policy actions (NaN, infinite, out of contract, failed) replaced by a
    /// safe default, over all vehicles (over Zenoh each agent reports its own
    /// count in its actuator messages and the sim sums them).
    #[serde(default)]
    pub policy_fallbacks: u64,
    #[serde(skip)]
    pub trace: Vec<Snapshot>,
    /// Earth-frame sonar detections received by the USVs, with their time.
    #[serde(skip)]
    pub detections: Vec<(f64, [f64; 3])>,
    /// Each formation's target estimate per tick [x, y, z, r] (in-process only: over
    /// Zenoh the estimates live in the USV processes).
    #[serde(skip)]
    pub estimates: Vec<Vec<[f64; 4]>>,
}

/// One link frame handed to its receiver this tick.
#[derive(Clone, Debug, PartialEq)]
pub struct Delivered {
    pub link: hhma_links::Link,
    pub src: VehicleId,
    pub dst: VehicleId,
    /// The encoded envelope as the sender produced it (the Zenoh sim forwards it).
    pub payload: Vec<u8>,
    /// Its message, as submitted (the in-process loop hands it to the computer;
    /// it equals the payload's decoding, which nobody needs to redo).
    pub msg: LinkMsg,
    /// Emulated arrival time (s): a real-time node publishes it then.
    pub at: f64,
}

/// A frame the emulator scheduled: its message and what a [`Tap`] reports
/// of it when its fate comes.
struct InFlight {
    msg: LinkMsg,
    link: Link,
    src: VehicleId,
    dst: VehicleId,
    sent: f64,
    bytes: usize,
}

impl InFlight {
    fn fate(&self, outcome: Outcome) -> FrameFate<'_> {
        FrameFate {
            link: self.link,
            src: self.src,
            dst: self.dst,
            sent: self.sent,
            bytes: self.bytes,
            msg: &self.msg,
            outcome,
        }
    }
}

/// The ocean's side of the mission loop: the world, the link emulator and the
/// episode's records. Both transports drive it in the same order per tick —
/// [`Ocean::sense`], [`Ocean::deliver`], the computers, [`Ocean::submit`] for each
/// frame in vehicle order, [`Ocean::advance`] — which is what makes a lockstep
/// episode over Zenoh identical to the in-process one.
pub struct Ocean {
    world: World,
    emu: FrameEmulator,
    ids: Vec<VehicleId>,
    spec_seed: u64,
    planner: String,
    record: bool,
    /// Every frame in flight, by its emulator submit order.
    in_flight: HashMap<u64, InFlight>,
    submitted: u64,
    trace: Vec<Snapshot>,
    detections: Vec<(f64, [f64; 3])>,
    digest: blake3::Hasher,
    tap: Option<Box<dyn Tap>>,
}

impl Ocean {
    /// The episode's world (starts as the planner prescribes) and emulator.
    pub fn new(spec: &EpisodeSpec) -> Self {
        let p = spec.planner;
        let sc = spec.scenario;
        Ocean::with(
            sc,
            spec.seed,
            p.name(),
            &p.starts(sc),
            p.needs_oracle(),
            spec.record,
        )
    }

    /// The world of `seed` with `starts` (and the true target handed to the
    /// USVs when `oracle`), for the method named `planner`.
    pub fn with(
        sc: &Scenario,
        seed: u64,
        planner: &str,
        starts: &Starts,
        oracle: bool,
        record: bool,
    ) -> Self {
        let world = World::new(sc, seed, starts, oracle);
        Ocean {
            ids: world.vehicles(),
            world,
            emu: FrameEmulator::new(&sc.links, seed),
            spec_seed: seed,
            planner: planner.to_string(),
            record,
            in_flight: HashMap::new(),
            submitted: 0,
            trace: Vec::new(),
            detections: Vec::new(),
            digest: blake3::Hasher::new(),
            tap: None,
        }
    }

    /// Hands everything this episode's ocean sees to `tap` from now on.
    pub fn set_tap(&mut self, tap: Box<dyn Tap>) {
        self.tap = Some(tap);
    }

    /// The tap, for the transport to add what crossed its wire.
    pub fn tap(&mut self) -> Option<&mut (dyn Tap + 'static)> {
        self.tap.as_deref_mut()
    }

    /// Every vehicle in the fixed processing order (commands go in this order).
    pub fn vehicles(&self) -> &[VehicleId] {
        &self.ids
    }

    pub fn world(&self) -> &World {
        &self.world
    }

    /// Senses the current tick, folds the true state into the digest (and the trace
    /// when recording); `None` once the episode is over (that last state is hashed
    /// too).
    pub fn sense(&mut self) -> Option<Sensing> {
        let sensing = self.world.sense();
        let snap = self.world.snapshot();
        // postcard writes every f64 as its 8 little-endian bytes: the digest sees
        // the exact bits.
        postcard::to_io(&snap, &mut self.digest)
            .expect("postcard serialisation into a hasher cannot fail");
        if let Some(tap) = &mut self.tap {
            tap.sensed(&snap, &sensing);
        }
        if self.record {
            self.trace.push(snap);
        }
        (!self.world.done()).then_some(sensing)
    }

    /// Frames due by `now`, in the emulator's order (arrival time, submit order).
    /// Sonar detections reported to a USV are recorded for the plots.
    pub fn deliver(&mut self, now: f64) -> Vec<Delivered> {
        let mut out = Vec::new();
        for d in self.emu.due(now) {
            let flight = self
                .in_flight
                .remove(&d.seq)
                .expect("every queued frame's message is in flight");
            if let Some(tap) = &mut self.tap {
                tap.frame(&flight.fate(Outcome::Delivered { at: d.at }));
            }
            let msg = flight.msg;
            if let (VehicleId::Usv { .. }, LinkMsg::Report(r)) = (d.frame.dst, &msg) {
                if r.detected() {
                    self.detections.push((
                        now,
                        [r.kappa[1] as f64, r.kappa[2] as f64, r.kappa[3] as f64],
                    ));
                }
            }
            out.push(Delivered {
                link: d.frame.link,
                src: d.frame.src,
                dst: d.frame.dst,
                payload: d.frame.payload,
                msg,
                at: d.at,
            });
        }
        for (seq, reason) in self.emu.take_late_drops() {
            let flight = self.in_flight.remove(&seq);
            if let (Some(tap), Some(f)) = (&mut self.tap, flight) {
                tap.frame(&f.fate(Outcome::Dropped(reason)));
            }
        }
        out
    }

    /// Arrival time of the next queued frame (a real-time node sleeps until then).
    pub fn next_due(&self) -> Option<f64> {
        self.emu.next_due()
    }

    /// Submits `msg` from `src` to `dst` at the current time, as `payload`
    /// (its encoded envelope, whose length sets the frame time). Returns false
    /// (and submits nothing) when no link joins the two vehicles or the
    /// scenario lacks one of them.
    pub fn submit(
        &mut self,
        src: VehicleId,
        dst: VehicleId,
        msg: LinkMsg,
        payload: Vec<u8>,
    ) -> bool {
        let now = self.world.time();
        self.submit_at(src, dst, msg, payload, now)
    }

    /// [`Ocean::submit`] for a frame sent at `send_time` (s), not before the
    /// current tick: a real-time node stamps a frame with the moment it arrived,
    /// so its emulated delay runs from when the vehicle actually sent it. The
    /// range gate still uses the positions of the current tick.
    pub fn submit_at(
        &mut self,
        src: VehicleId,
        dst: VehicleId,
        msg: LinkMsg,
        payload: Vec<u8>,
        send_time: f64,
    ) -> bool {
        let (Some(link), Some(src_pos), Some(dst_pos)) = (
            link_between(src, dst),
            self.world.position(src),
            self.world.position(dst),
        ) else {
            return false;
        };
        let sent = send_time.max(self.world.time());
        let bytes = payload.len();
        let fate = self.emu.submit(Frame {
            link,
            src,
            dst,
            send_time: sent,
            src_pos,
            dst_pos,
            payload,
        });
        let flight = InFlight {
            msg,
            link,
            src,
            dst,
            sent,
            bytes,
        };
        match fate {
            Fate::Delivered { .. } => {
                self.in_flight.insert(self.submitted, flight);
            }
            Fate::Dropped(reason) => {
                if let Some(tap) = &mut self.tap {
                    tap.frame(&flight.fate(Outcome::Dropped(reason)));
                }
            }
        }
        self.submitted += 1;
        true
    }

    /// Applies each vehicle's command for one dt.
    pub fn advance(&mut self, commands: &Commands) {
        self.world.advance(commands);
    }

    /// The episode's outcome and counters, with the `policy_fallbacks` the
    /// computers counted (only their transport knows them).
    pub fn finish(mut self, policy_fallbacks: u64) -> EpisodeResult {
        let mut tap = self.tap.take();
        if let Some(tap) = &mut tap {
            let mut left: Vec<_> = self.in_flight.iter().collect();
            left.sort_by_key(|(seq, _)| **seq);
            for (_, f) in left {
                tap.frame(&f.fate(Outcome::InFlight));
            }
        }
        let mut result = self.result();
        result.policy_fallbacks = policy_fallbacks;
        if let Some(mut tap) = tap {
            tap.finished(&result);
        }
        result
    }

    fn result(self) -> EpisodeResult {
        let world = &self.world;
        let found: Option<Found> = world.found();
        let stats = self.emu.stats();
        EpisodeResult {
            seed: self.spec_seed,
            planner: self.planner,
            success: found.is_some(),
            time: found.map_or(world.time(), |f| f.time),
            found_by: found.map(|f| f.uuv.to_string()),
            ticks: world.tick(),
            uuv_distances: world.uuv_distances(),
            links: [hhma_links::Link::Acoustic, hhma_links::Link::Rf]
                .into_iter()
                .map(|l| (l.as_str().to_string(), stats.link(l).report()))
                .collect(),
            digest: self.digest.finalize().to_hex().to_string(),
            policy_fallbacks: 0,
            trace: self.trace,
            detections: self.detections,
            estimates: Vec::new(),
        }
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

/// One episode in progress in one process: the [`Ocean`] and every vehicle
/// computer, advanced one tick at a time by [`Mission::step`].
pub struct Mission {
    ocean: Ocean,
    uav: UavComputer,
    usvs: Vec<UsvComputer>,
    uuvs: Vec<UuvComputer>,
    estimates: Vec<Vec<[f64; 4]>>,
    keys: WireKeys,
}

impl Mission {
    /// An episode run by `crew`. The trainer uses this to plug in its own
    /// actors; [`Mission::from_spec`] builds the deployed ones.
    pub fn new(sc: &Scenario, seed: u64, crew: Crew, record: bool) -> Self {
        let ocean = Ocean::with(sc, seed, &crew.planner, &crew.starts, crew.oracle, record);
        let usvs: Vec<UsvComputer> = crew
            .planners
            .into_iter()
            .enumerate()
            .map(|(f, p)| UsvComputer::new(f as u8, sc, p))
            .collect();
        let mut controllers = crew.controllers.into_iter();
        let uuvs = ocean
            .vehicles()
            .iter()
            .filter(|id| matches!(id, VehicleId::Uuv { .. }))
            .map(|id| UuvComputer::new(*id, sc, controllers.next().flatten()))
            .collect();
        Mission {
            ocean,
            uav: UavComputer::new(sc),
            estimates: vec![Vec::new(); usvs.len()],
            usvs,
            uuvs,
            keys: WireKeys::default(),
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
        let controllers = (0..sc.formations.len() * UUVS_PER_FORMATION)
            .map(|_| uuv_controller(sc, spec.policies))
            .collect::<Result<Vec<_>, PolicyError>>()?;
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
        self.ocean.world()
    }

    /// Hands what this episode sees to `tap` ([`Ocean::set_tap`]), and what
    /// would cross the wire between processes: every vehicle's sensors, each
    /// frame as sent (`tx`) and as delivered (`rx`), and every vehicle's
    /// actuators, under the keys of the run named `in-process`.
    pub fn set_tap(&mut self, tap: Box<dyn Tap>) {
        self.ocean.set_tap(tap);
    }

    /// Formation `f`'s USV computer.
    pub fn usv(&self, f: usize) -> &UsvComputer {
        &self.usvs[f]
    }

    /// Formation `f`'s USV computer, for a trainer to set its first estimate.
    pub fn usv_mut(&mut self, f: usize) -> &mut UsvComputer {
        &mut self.usvs[f]
    }

    /// Vehicle `id`'s computer, if the scenario has that vehicle.
    fn computer(&mut self, id: VehicleId) -> Option<&mut dyn VehicleComputer> {
        Some(match id {
            VehicleId::Uav => &mut self.uav,
            VehicleId::Usv { f } => self.usvs.get_mut(f as usize)?,
            VehicleId::Uuv { .. } => self.uuvs.get_mut(uuv_index(id)?)?,
        })
    }

    /// One tick in [`Ocean`]'s order: sense, deliver, every computer in the
    /// fixed vehicle order, submit their frames, advance. Returns `false`,
    /// without stepping, once the episode is over.
    pub fn step(&mut self) -> bool {
        let Some(sensing) = self.ocean.sense() else {
            return false;
        };
        let (tick, now) = (self.ocean.world().tick(), self.ocean.world().time());
        let mut inbox: BTreeMap<VehicleId, Vec<(VehicleId, LinkMsg)>> = BTreeMap::new();
        let delivered = self.ocean.deliver(now);
        let ids = self.ocean.vehicles().to_vec();
        if let Some(tap) = self.ocean.tap() {
            wire_in(tap, &mut self.keys, (tick, now), &ids, &sensing, &delivered);
        }
        for d in delivered {
            inbox.entry(d.dst).or_default().push((d.src, d.msg));
        }
        let mut commands = Commands::new();
        for id in ids {
            let (Some(sensors), Some(c)) = (sensing.of(id), self.computer(id)) else {
                continue;
            };
            let msgs = inbox.remove(&id).unwrap_or_default();
            let out = c
                .step(tick, &sensors, &msgs)
                .expect("each vehicle's sensors are of its own kind");
            let fallbacks = c.fallbacks();
            if let (VehicleId::Usv { f }, Some(e)) = (id, c.estimate()) {
                self.estimates[f as usize].push(e);
            }
            let mut sent = 0;
            for o in out.frames {
                let payload = wire::encode_link(tick, id, &o.msg);
                if let (Some(tap), Some(link)) = (self.ocean.tap(), link_between(id, o.dst)) {
                    let key = self.keys.get(Key::LinkTx { link, src: id });
                    tap.wire(now, key, &payload, &[]);
                    sent += 1;
                }
                self.ocean.submit(id, o.dst, o.msg, payload);
            }
            if let Some(tap) = self.ocean.tap() {
                let a = Actuators {
                    tick,
                    frames_sent: sent,
                    command: out.command,
                    policy_fallbacks: fallbacks,
                };
                let key = self.keys.get(Key::Actuators(id));
                tap.wire(now, key, &wire::encode_actuators(id, a), &[]);
            }
            commands.insert(id, out.command);
        }
        self.ocean.advance(&commands);
        true
    }

    /// The episode's outcome (call after [`Mission::step`] returned `false`,
    /// or any time to cut the episode short).
    pub fn finish(self) -> EpisodeResult {
        let policy_fallbacks = self.usvs.iter().map(UsvComputer::fallbacks).sum::<u64>()
            + self.uuvs.iter().map(UuvComputer::fallbacks).sum::<u64>();
        let mut result = self.ocean.finish(policy_fallbacks);
        result.estimates = self.estimates;
        result
    }
}

/// The keys an in-process [`Tap`] is shown, in the run named `in-process`,
/// each formatted once: formatting them anew for every message cost the
/// recorded loop more than the recording itself.
struct WireKeys {
    run: Run,
    text: HashMap<Key, String>,
}

impl Default for WireKeys {
    fn default() -> Self {
        WireKeys {
            run: Run::new("in-process").expect("a valid run name"),
            text: HashMap::new(),
        }
    }
}

impl WireKeys {
    fn get(&mut self, key: Key) -> &str {
        let run = &self.run;
        self.text.entry(key).or_insert_with(|| key.to_keyexpr(run))
    }
}

/// Shows `tap` the wire traffic into the computers at the start of `tick`:
/// the frames due now on their `rx` keys, then every vehicle's sensors, in
/// the order the Zenoh sim publishes them.
fn wire_in(
    tap: &mut dyn Tap,
    keys: &mut WireKeys,
    (tick, now): (u64, f64),
    ids: &[VehicleId],
    sensing: &Sensing,
    delivered: &[Delivered],
) {
    for d in delivered {
        let key = Key::LinkRx {
            link: d.link,
            dst: d.dst,
        };
        tap.wire(now, keys.get(key), &d.payload, &[]);
    }
    for (id, sensors) in ids.iter().filter_map(|&id| Some((id, sensing.of(id)?))) {
        let payload = wire::encode(&wire::Envelope {
            tick,
            sender: id,
            body: sensors.into(),
        });
        tap.wire(now, keys.get(Key::Sensors(id)), &payload, &[]);
    }
}

/// The controller one UUV computer drives with: π^M from `policies.moving`
/// (braking to rest on a refused action), or `None` for the geometric
/// controller when that slot is empty. The in-process loop and the `hhma-uuv`
/// agent build their UUVs through this, so both drive the same way.
///
/// # Errors
/// The moving-policy file is missing or violates its contract.
pub fn uuv_controller(
    sc: &Scenario,
    policies: &PolicyFiles,
) -> Result<Option<Box<dyn MovingController>>, PolicyError> {
    if policies.moving.is_none() {
        return Ok(None);
    }
    let policy = policies.load(Role::Moving)?;
    Ok(Some(moving_controller(sc, Box::new(policy))))
}

/// π^M as `actor` driving one UUV of `sc`, braking to rest on a refused
/// action: what [`uuv_controller`] builds around a policy file, open to any
/// actor (`hhma replay --policy` puts a shadowing one in).
pub fn moving_controller(sc: &Scenario, actor: Box<dyn Actor>) -> Box<dyn MovingController> {
    let brake = GeometricController {
        limits: sc.uuv.clone(),
        dt: sc.mission.dt,
    };
    Box::new(PolicyController::new(actor, brake))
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
    fn digest_tells_episodes_apart() {
        let a = run(PlannerKind::Parallel, Motion::Kinematic, 3);
        let b = run(PlannerKind::Parallel, Motion::Kinematic, 4);
        assert_eq!(a.digest.len(), 64, "{}", a.digest);
        assert_ne!(a.digest, b.digest);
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
