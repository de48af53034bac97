//! The world: every vehicle's true state, the target, and the mission rule.
//!
//! One tick: [`World::sense`] produces each vehicle's sensor message for the current
//! time and checks the success rule; the vehicle computers answer with commands;
//! [`World::advance`] applies them for `dt`. No I/O, no clock: the same seed and the
//! same commands give the same world, bit for bit.

use crate::config::{Motion, Scenario};
use crate::geom::Vec3;
use crate::rng::{stream, Stream};
use crate::sonar;
use crate::target::Target;
use crate::uav::UavState;
use crate::usv::{formation_point, UsvState, Vec2};
use crate::uuv::UuvState;
use hhma_links::msg::{Command, Sensors, UavSensors, UsvSensors, UuvSensors};
use hhma_links::VehicleId;
use rand::Rng;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// What each vehicle does for the next dt, by id. A vehicle without an entry
/// holds. Kinds are checked where commands enter (the vehicle computers make
/// their own kind; the rehearsal's intake refuses a command of another kind):
/// [`World::advance`] still treats a mismatched kind as a hold rather than
/// trusting it.
pub type Commands = BTreeMap<VehicleId, Command>;

/// Number of UUVs in a basic formation (paper Sec. III-A).
pub const UUVS_PER_FORMATION: usize = 3;

/// Where the UUVs start.
#[derive(Clone, Debug, PartialEq)]
pub enum Starts {
    /// Uniform in each formation's box, at rest, level, random heading.
    Random,
    /// Given positions (per formation, per UUV) and headings, at rest: the
    /// rule-based searches prescribe their starts.
    Fixed(Vec<[(Vec3, f64); UUVS_PER_FORMATION]>),
}

/// How an episode ended (or that it has not).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Found {
    /// Simulated time of the sensing that met the success rule (s).
    pub time: f64,
    pub uuv: VehicleId,
}

/// Position of UUV `id` in the formation-major UUV lists ([`Sensing::uuvs`],
/// snapshots, controllers), or `None` when `id` is not a UUV.
pub fn uuv_index(id: VehicleId) -> Option<usize> {
    match id {
        VehicleId::Uuv { f, i } if (1..=UUVS_PER_FORMATION as u8).contains(&i) => {
            Some(f as usize * UUVS_PER_FORMATION + i as usize - 1)
        }
        _ => None,
    }
}

/// Everything every vehicle senses at one tick, in [`World::vehicles`] order within
/// each kind.
#[derive(Clone, Debug, PartialEq)]
pub struct Sensing {
    pub uav: UavSensors,
    pub usvs: Vec<UsvSensors>,
    pub uuvs: Vec<UuvSensors>,
}

impl Sensing {
    /// What vehicle `v` senses; `None` for a vehicle the scenario does not have.
    pub fn of(&self, v: VehicleId) -> Option<Sensors> {
        Some(match v {
            VehicleId::Uav => Sensors::Uav(self.uav),
            VehicleId::Usv { f } => Sensors::Usv(*self.usvs.get(f as usize)?),
            VehicleId::Uuv { .. } => Sensors::Uuv(*self.uuvs.get(uuv_index(v)?)?),
        })
    }
}

/// A snapshot of all true states, recorded per tick for plots and digests.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Snapshot {
    pub time: f64,
    pub uav: [f64; 3],
    pub usvs: Vec<[f64; 3]>,
    pub uuvs: Vec<UuvState>,
    pub target: [f64; 3],
}

#[derive(Clone, Debug)]
struct UuvBody {
    id: VehicleId,
    state: UuvState,
    sonar_rng: Stream,
    travelled: f64,
}

/// The simulated ocean with its vehicles.
#[derive(Clone, Debug)]
pub struct World {
    cfg: Scenario,
    tick: u64,
    uav: UavState,
    usvs: Vec<(VehicleId, UsvState)>,
    uuvs: Vec<UuvBody>,
    target: Target,
    found: Option<Found>,
    oracle: bool,
}

impl World {
    /// A new episode. `oracle` hands the true target to the USV computers (only the
    /// oracle planner may use it).
    pub fn new(cfg: &Scenario, seed: u64, starts: &Starts, oracle: bool) -> Self {
        let (tlo, thi) = cfg.target_box();
        let target = Target::random(&tlo, &thi, &cfg.target, &mut stream(seed, "target", 0));
        let mut uuvs = Vec::new();
        let mut usvs = Vec::new();
        for f in 0..cfg.formations.len() {
            let (lo, hi) = cfg.uuv_box(f);
            let mut rng = stream(seed, "start", f as u64);
            let poses: Vec<(Vec3, f64)> = match starts {
                Starts::Random => (0..UUVS_PER_FORMATION)
                    .map(|_| {
                        let p = Vec3::from_fn(|k, _| rng.random_range(lo[k]..=hi[k]));
                        (
                            p,
                            rng.random_range(-std::f64::consts::PI..std::f64::consts::PI),
                        )
                    })
                    .collect(),
                Starts::Fixed(v) => v[f].to_vec(),
            };
            for (i, (p, psi)) in poses.iter().enumerate() {
                let id = VehicleId::Uuv {
                    f: f as u8,
                    i: i as u8 + 1,
                };
                let k = (f * UUVS_PER_FORMATION + i) as u64;
                uuvs.push(UuvBody {
                    id,
                    state: UuvState::at_rest(*p, *psi),
                    sonar_rng: stream(seed, "sonar", k),
                    travelled: 0.0,
                });
            }
            let pts: Vec<[f64; 3]> = poses.iter().map(|(p, _)| [p.x, p.y, p.z]).collect();
            let (at, _) = formation_point(&pts, cfg.usv.d_max);
            usvs.push((
                VehicleId::Usv { f: f as u8 },
                UsvState {
                    pose: [at.x, at.y, 0.0],
                    vel: [0.0; 3],
                },
            ));
        }
        let first = cfg.uav.waypoints()[0];
        let uav = UavState {
            pos: [first.x, first.y, cfg.uav.altitude],
            heading: 0.0,
        };
        World {
            cfg: cfg.clone(),
            tick: 0,
            uav,
            usvs,
            uuvs,
            target,
            found: None,
            oracle,
        }
    }

    /// Every vehicle in the fixed processing order: UAV, then per formation the USV
    /// and its UUVs.
    pub fn vehicles(&self) -> Vec<VehicleId> {
        let mut v = vec![VehicleId::Uav];
        for (f, (usv, _)) in self.usvs.iter().enumerate() {
            v.push(*usv);
            v.extend(
                self.uuvs[f * UUVS_PER_FORMATION..(f + 1) * UUVS_PER_FORMATION]
                    .iter()
                    .map(|u| u.id),
            );
        }
        v
    }

    pub fn scenario(&self) -> &Scenario {
        &self.cfg
    }

    pub fn tick(&self) -> u64 {
        self.tick
    }

    /// Simulated time of the current tick (s).
    pub fn time(&self) -> f64 {
        self.tick as f64 * self.cfg.mission.dt
    }

    pub fn target(&self) -> &Target {
        &self.target
    }

    /// The success, once reached.
    pub fn found(&self) -> Option<Found> {
        self.found
    }

    /// Whether the episode is over: target found or time limit reached.
    pub fn done(&self) -> bool {
        self.found.is_some() || self.time() >= self.cfg.mission.max_time
    }

    /// True earth-frame position of any vehicle (the link emulator range-gates
    /// with it); `None` for an id the scenario does not have (ids come from the
    /// wire: a lookup must never panic).
    pub fn position(&self, id: VehicleId) -> Option<[f64; 3]> {
        match id {
            VehicleId::Uav => Some(self.uav.pos),
            VehicleId::Usv { f } => {
                let p = self.usvs.get(f as usize)?.1.pose;
                Some([p[0], p[1], 0.0])
            }
            VehicleId::Uuv { .. } => {
                let p = self.uuvs.get(uuv_index(id)?)?.state.pose;
                Some([p[0], p[1], p[2]])
            }
        }
    }

    /// Metres travelled by each UUV so far.
    pub fn uuv_distances(&self) -> Vec<f64> {
        self.uuvs.iter().map(|u| u.travelled).collect()
    }

    /// Sensor messages for the current tick; also applies the success rule: a UUV
    /// within `success_distance` of the target that sees it on sonar (kinematic
    /// mode), or on distance alone (ideal mode, the paper's relaxed baseline rule).
    pub fn sense(&mut self) -> Sensing {
        let cfg = &self.cfg;
        let t = self.target.pos;
        let mut uuvs = Vec::with_capacity(self.uuvs.len());
        for u in self.uuvs.iter_mut() {
            let kappa = sonar::sense(&cfg.sonar, &u.state, &t, &mut u.sonar_rng);
            let near = (u.state.position() - t).norm() < cfg.mission.success_distance;
            let seen = match cfg.mission.motion {
                Motion::Kinematic => {
                    sonar::in_sector(&cfg.sonar, &sonar::polar(&cfg.sonar, &u.state, &t))
                }
                Motion::Ideal => true,
            };
            if near && seen && self.found.is_none() {
                self.found = Some(Found {
                    time: self.tick as f64 * cfg.mission.dt,
                    uuv: u.id,
                });
            }
            uuvs.push(UuvSensors {
                pose: u.state.pose,
                vel: u.state.vel,
                kappa,
            });
        }
        let oracle_target = self.oracle.then_some([t.x, t.y, t.z]);
        let usvs = self
            .usvs
            .iter()
            .map(|(_, s)| UsvSensors {
                pose: s.pose,
                vel: s.vel,
                oracle_target,
            })
            .collect();
        let uav = UavSensors {
            pos: self.uav.pos,
            heading: self.uav.heading,
        };
        Sensing { uav, usvs, uuvs }
    }

    /// Applies each vehicle's command (see [`Commands`]) for `dt`.
    pub fn advance(&mut self, commands: &Commands) {
        let cfg = &self.cfg;
        let dt = cfg.mission.dt;
        let of = |id: VehicleId| commands.get(&id).copied().unwrap_or(Command::Hold);
        match of(VehicleId::Uav) {
            Command::UavVelocity(v) => self.uav.step(Vec2::from(v), cfg.uav.speed, dt),
            _ => self.uav.step(Vec2::zeros(), cfg.uav.speed, dt),
        }
        for f in 0..self.usvs.len() {
            let (usv, state) = &mut self.usvs[f];
            let want = match of(*usv) {
                Command::UsvVelocity(v) => Vec2::from(v),
                _ => Vec2::zeros(),
            };
            state.step(want, &cfg.usv, dt);
            let (lo, hi) = cfg.uuv_box(f);
            for u in self.uuvs[f * UUVS_PER_FORMATION..(f + 1) * UUVS_PER_FORMATION].iter_mut() {
                let before = u.state.position();
                match of(u.id) {
                    Command::UuvAccel(a) => u.state.step(&a, &cfg.uuv, dt),
                    Command::UuvVelocity { vel, heading } => {
                        u.state
                            .step_ideal(Vec3::from(vel), heading, cfg.mission.ideal_speed, dt)
                    }
                    _ => u.state.step(&[0.0; 5], &cfg.uuv, dt),
                }
                u.state.confine(&lo, &hi);
                u.travelled += (u.state.position() - before).norm();
            }
        }
        let (tlo, thi) = cfg.target_box();
        self.target.step(&tlo, &thi, dt);
        self.tick += 1;
    }

    /// All true states now.
    pub fn snapshot(&self) -> Snapshot {
        Snapshot {
            time: self.time(),
            uav: self.uav.pos,
            usvs: self.usvs.iter().map(|(_, s)| s.pose).collect(),
            uuvs: self.uuvs.iter().map(|u| u.state).collect(),
            target: self.target.pos.into(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_seed_same_world_and_target_independent_of_starts() {
        let sc = Scenario::default();
        let a = World::new(&sc, 9, &Starts::Random, false);
        let b = World::new(&sc, 9, &Starts::Random, false);
        assert_eq!(a.snapshot(), b.snapshot());
        let fixed = Starts::Fixed(vec![[(Vec3::new(1.0, 1.0, -20.0), 0.0); 3]]);
        let c = World::new(&sc, 9, &fixed, false);
        assert_eq!(
            a.target().pos,
            c.target().pos,
            "the target does not depend on the planner's starts"
        );
        assert_ne!(
            World::new(&sc, 10, &Starts::Random, false).target().pos,
            a.target().pos
        );
    }

    #[test]
    fn vehicle_order_is_uav_then_formations() {
        let mut sc = Scenario::default();
        sc.formations.push(crate::config::FormationConfig {
            origin: [200.0, 0.0],
        });
        let w = World::new(&sc, 1, &Starts::Random, false);
        let ids: Vec<String> = w.vehicles().iter().map(|v| v.to_string()).collect();
        assert_eq!(
            ids,
            [
                "uav", "f0/usv", "f0/uuv1", "f0/uuv2", "f0/uuv3", "f1/usv", "f1/uuv1", "f1/uuv2",
                "f1/uuv3"
            ]
        );
    }

    #[test]
    fn ideal_mode_succeeds_on_distance_and_kinematic_needs_the_sonar() {
        for (motion, heading, expect) in [
            (Motion::Ideal, std::f64::consts::PI, true),
            (Motion::Kinematic, std::f64::consts::PI, false),
            (Motion::Kinematic, 0.0, true),
        ] {
            let mut sc = Scenario::default();
            sc.mission.motion = motion;
            let probe = World::new(&sc, 5, &Starts::Random, false);
            let t = probe.target().pos;
            // UUV 1 five metres "behind" the target along x, facing `heading`.
            let p = t - Vec3::new(5.0, 0.0, 0.0);
            let far = (Vec3::new(0.0, 0.0, -1.0), 0.0);
            let mut w = World::new(
                &sc,
                5,
                &Starts::Fixed(vec![[(p, heading), far, far]]),
                false,
            );
            w.sense();
            assert_eq!(w.found().is_some(), expect, "{motion:?} heading {heading}");
        }
    }
}
