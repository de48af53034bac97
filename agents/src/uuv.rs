//! The UUV computer: follows the MTPs its USV sends, reports its state and sonar.
//!
//! Under degraded links it keeps following the last MTPs it heard; when it has heard
//! nothing from its USV for `silence_timeout` seconds it holds station (brakes to
//! rest where it is) until a command arrives again, which keeps it inside the area
//! its USV last saw it in, where the USV (moving to stay in range of its last
//! reports) may come back in range. After `rally_after` seconds of silence it
//! gives that up and makes for the rally point, its formation's prior centre
//! ([`rally_point`]): under a short acoustic range (the `harsh` preset's 150 m) a
//! pursuit can carry a UUV out of reach at the region's edge, where holding kept
//! it for the rest of the episode. A UUV that has never heard its USV has no such
//! area (its USV does not know where it is either) and makes for the rally point
//! after `silence_timeout`; its USV goes to the surface over it too. A formation
//! can start with every UUV out of its USV's reach, and without a rally it never
//! moved at all.
//!
//! With `mission.home_on_contact` a UUV that has the target on its own sonar
//! steers for it, past the reading along its bearing, for as long as it sees
//! it, whatever its USV sent (a reading beyond the sonar's range is taken
//! for noise): the MTPs are planned from reports a link delay
//! old and from fixes of a target that may have moved since. Off by default.

use crate::control::{ideal_step, GeometricController, MovingController};
use crate::outbox::{to_f32, Outbox, Outgoing};
use hhma_links::mac::Modem;
use hhma_links::msg::{Command, LinkMsg, MtpCommand, UuvReport, UuvSensors};
use hhma_links::{wire, VehicleId};
use hhma_sim::config::{Motion, Scenario};
use hhma_sim::geom::Vec3;
use std::collections::VecDeque;

/// Seconds without a message from the USV before a UUV holds station, or,
/// if it never heard one, makes for the rally point.
pub const SILENCE_TIMEOUT_S: f64 = 60.0;
/// Seconds of silence after which a UUV that did hear its USV makes for the
/// rally point. Twice the hold's timeout: under TDMA at 80 bit/s (a 40 s
/// cycle) one lost command already means 80 s of silence, and rallying then
/// (at 60 s) cost a sixth of the finds; at 120 s it costs none.
pub const RALLY_AFTER_S: f64 = 2.0 * SILENCE_TIMEOUT_S;

/// A UUV homing on its own contact aims this many times the reading's range
/// out along its bearing: the reading's range is noisy (Eq. 4 scales its noise
/// with the range), so aiming at the reading itself would brake short of or
/// beyond the target; aiming past it crosses the target at speed, with the
/// sonar on it, as the pursuit does.
const CONTACT_REACH: f64 = 3.0;
/// Where a formation's vehicles meet when they have never heard each other:
/// the centre of its prior (x, y, z; the USV takes x, y). Both know it before
/// the mission starts, and it is where the search begins.
pub fn rally_point(sc: &Scenario, f: usize) -> Vec3 {
    let [x, y, z, _] = sc.prior(f);
    Vec3::new(x, y, z)
}

/// Settings of a UUV computer.
#[derive(Clone, Debug)]
pub struct UuvSettings {
    pub motion: Motion,
    pub ideal_speed: f64,
    pub dt: f64,
    /// A waypoint counts as reached within this distance (m). Paper: 1.
    pub reach_tolerance: f64,
    /// Hold station after this long without a message from the USV (s).
    pub silence_timeout: f64,
    /// Make for the rally point after this long without one (s).
    pub rally_after: f64,
    /// With `mission.home_on_contact`, the farthest reading the UUV steers
    /// for: the sonar's range (a longer reading is mostly Eq. 4's range noise).
    pub home_within: Option<f64>,
}

impl UuvSettings {
    pub fn from_scenario(sc: &Scenario) -> Self {
        UuvSettings {
            motion: sc.mission.motion,
            ideal_speed: sc.mission.ideal_speed,
            dt: sc.mission.dt,
            reach_tolerance: 1.0,
            silence_timeout: SILENCE_TIMEOUT_S,
            rally_after: RALLY_AFTER_S,
            home_within: sc.mission.home_on_contact.then_some(sc.sonar.range),
        }
    }
}

/// How many recently reached waypoints a UUV remembers, to skip them when a command
/// sent before the USV knew about them arrives.
const REACHED_MEMORY: usize = 8;

/// The UUV's onboard computer (sans-IO).
pub struct UuvComputer {
    id: VehicleId,
    usv: VehicleId,
    set: UuvSettings,
    controller: Box<dyn MovingController>,
    brake: GeometricController,
    queue: VecDeque<[f32; 3]>,
    reached: VecDeque<[f32; 3]>,
    last_heard: Option<u64>,
    /// Where it goes once lost ([`rally_point`]).
    rally: Vec3,
    /// Its acoustic modem: a report is skipped while the previous one is on air.
    modem: Modem,
}

impl UuvComputer {
    /// A UUV computer driving with `controller` (the geometric one unless a moving
    /// policy is given).
    pub fn new(
        id: VehicleId,
        sc: &Scenario,
        controller: Option<Box<dyn MovingController>>,
    ) -> Self {
        let set = UuvSettings::from_scenario(sc);
        let brake = GeometricController {
            limits: sc.uuv.clone(),
            dt: set.dt,
        };
        let f = id.formation().unwrap_or(0);
        UuvComputer {
            id,
            usv: VehicleId::Usv { f },
            controller: controller.unwrap_or_else(|| Box::new(brake.clone())),
            brake,
            set,
            queue: VecDeque::new(),
            reached: VecDeque::new(),
            last_heard: None,
            rally: rally_point(sc, f as usize),
            modem: Modem::new(&sc.links.acoustic, id),
        }
    }

    pub fn id(&self) -> VehicleId {
        self.id
    }

    /// Moving-policy actions replaced by the brake so far.
    pub fn fallbacks(&self) -> u64 {
        self.controller.fallbacks()
    }

    /// The waypoints still to visit.
    pub fn queue(&self) -> impl Iterator<Item = &[f32; 3]> {
        self.queue.iter()
    }

    /// Takes the latest waypoint command. Commands are taken in delivery
    /// order (the link's, which the sim stamps), never by their `seq`: a
    /// number the sender chooses would let one forged command outrank every
    /// real one after it.
    fn accept(&mut self, cmd: &MtpCommand) {
        self.queue = cmd
            .waypoints
            .iter()
            .take(hhma_links::msg::MAX_WAYPOINTS)
            .skip_while(|w| self.reached.contains(w))
            .copied()
            .collect();
    }

    fn mark_reached(&mut self) {
        if let Some(w) = self.queue.pop_front() {
            if self.reached.len() == REACHED_MEMORY {
                self.reached.pop_front();
            }
            self.reached.push_back(w);
        }
    }

    /// The command that drives straight for `point` (no queue kept).
    fn towards(&mut self, s: &UuvSensors, point: Vec3) -> Command {
        match self.set.motion {
            Motion::Ideal => ideal_step(s, &[point], self.set.ideal_speed, self.set.dt).0,
            Motion::Kinematic => Command::UuvAccel(self.controller.accel(s, &point, 0.0)),
        }
    }

    /// One tick: read the inbox, pick the command, report to the USV.
    /// `inbox` holds (sender, message) pairs; only the own USV's waypoints count.
    pub fn step(&mut self, tick: u64, s: &UuvSensors, inbox: &[(VehicleId, LinkMsg)]) -> Outbox {
        for (from, msg) in inbox {
            if let (true, LinkMsg::Mtp(cmd)) = (*from == self.usv, msg) {
                self.accept(cmd);
                self.last_heard = Some(tick);
            }
        }
        let quiet = (tick - self.last_heard.unwrap_or(0)) as f64 * self.set.dt;
        let silent = quiet > self.set.silence_timeout;
        let lost = quiet > self.set.rally_after || (silent && self.last_heard.is_none());
        let pos = Vec3::new(s.pose[0], s.pose[1], s.pose[2]);
        let path: Vec<Vec3> = self
            .queue
            .iter()
            .map(|w| Vec3::new(w[0] as f64, w[1] as f64, w[2] as f64))
            .collect();
        let to_contact = Vec3::new(s.kappa[1], s.kappa[2], s.kappa[3]) - pos;
        let homing =
            s.kappa[0] > 0.5 && self.set.home_within.is_some_and(|r| to_contact.norm() <= r);
        let command = if homing {
            self.towards(s, pos + to_contact * CONTACT_REACH)
        } else if lost {
            self.towards(s, self.rally)
        } else if silent || path.is_empty() {
            match self.set.motion {
                Motion::Ideal => Command::UuvVelocity {
                    vel: [0.0; 3],
                    heading: s.pose[4],
                },
                Motion::Kinematic => Command::UuvAccel(self.brake.hold(s)),
            }
        } else {
            match self.set.motion {
                Motion::Ideal => {
                    let (cmd, reached) = ideal_step(s, &path, self.set.ideal_speed, self.set.dt);
                    for _ in 0..reached {
                        self.mark_reached();
                    }
                    cmd
                }
                Motion::Kinematic => {
                    if (path[0] - pos).norm() < self.set.reach_tolerance {
                        self.mark_reached();
                    }
                    match self.queue.front() {
                        None => Command::UuvAccel(self.brake.hold(s)),
                        Some(_) => {
                            let path = &path[path.len() - self.queue.len()..];
                            let then: f64 = path.windows(2).map(|w| (w[1] - w[0]).norm()).sum();
                            Command::UuvAccel(self.controller.accel(s, &path[0], then))
                        }
                    }
                }
            }
        };
        let msg = LinkMsg::Report(UuvReport {
            tick,
            pose: to_f32(&s.pose),
            vel: to_f32(&s.vel),
            kappa: to_f32(&s.kappa),
        });
        let (now, next) = (tick as f64 * self.set.dt, (tick + 1) as f64 * self.set.dt);
        let send = self
            .modem
            .try_send(now, next, || wire::encode_link(tick, self.id, &msg).len());
        Outbox {
            command,
            frames: send
                .then_some(Outgoing { dst: self.usv, msg })
                .into_iter()
                .collect(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use hhma_sim::uuv::UuvState;

    const USV: VehicleId = VehicleId::Usv { f: 0 };

    fn sensors_at(p: Vec3) -> UuvSensors {
        let s = UuvState::at_rest(p, 0.0);
        UuvSensors {
            pose: s.pose,
            vel: s.vel,
            kappa: [0.0; 4],
        }
    }

    #[test]
    fn stale_commands_skip_reached_waypoints_and_the_latest_delivery_wins() {
        let mut sc = Scenario::default();
        sc.mission.motion = Motion::Ideal;
        let mut c = UuvComputer::new(VehicleId::Uuv { f: 0, i: 1 }, &sc, None);
        let a = [1.0f32, 0.0, -20.0];
        let b = [1.0f32, 10.0, -20.0];
        let d = [30.0f32, 10.0, -20.0];
        let cmd = MtpCommand {
            seq: 3,
            waypoints: vec![a, b],
        };
        c.step(
            0,
            &sensors_at(Vec3::new(0.0, 0.0, -20.0)),
            &[(USV, LinkMsg::Mtp(cmd.clone()))],
        );
        assert_eq!(
            c.queue().copied().collect::<Vec<_>>(),
            vec![b],
            "a reached within the tick"
        );
        c.step(
            1,
            &sensors_at(Vec3::new(1.0, 1.0, -20.0)),
            &[(USV, LinkMsg::Mtp(cmd))],
        );
        assert_eq!(
            c.queue().copied().collect::<Vec<_>>(),
            vec![b],
            "the resent a is skipped"
        );
        c.step(
            2,
            &sensors_at(Vec3::new(1.0, 3.0, -20.0)),
            &[(
                USV,
                LinkMsg::Mtp(MtpCommand {
                    seq: 2,
                    waypoints: vec![d],
                }),
            )],
        );
        assert_eq!(
            c.queue().copied().collect::<Vec<_>>(),
            vec![d],
            "a lower seq delivered later still wins"
        );
    }

    #[test]
    fn silence_makes_the_uuv_hold_station() {
        let sc = Scenario::default();
        let mut c = UuvComputer::new(VehicleId::Uuv { f: 0, i: 2 }, &sc, None);
        let s = sensors_at(Vec3::new(50.0, 50.0, -50.0));
        let far = MtpCommand {
            seq: 0,
            waypoints: vec![[150.0, 150.0, -50.0]],
        };
        let out = c.step(0, &s, &[(USV, LinkMsg::Mtp(far.clone()))]);
        assert!(
            matches!(out.command, Command::UuvAccel(a) if a[0] > 0.0),
            "drives towards the MTP"
        );
        let out = c.step(61, &s, &[]);
        assert_eq!(
            out.command,
            Command::UuvAccel([0.0; 5]),
            "holds after 60 s of silence"
        );
        assert!(matches!(out.frames[0].msg, LinkMsg::Report(r) if r.tick == 61));
    }

    /// A UUV that never heard its USV makes for the rally point after 60 s;
    /// one that did holds station after 60 s of silence and makes for it
    /// after 120 s.
    #[test]
    fn a_lost_uuv_makes_for_the_rally_point() {
        let mut sc = Scenario::default();
        sc.mission.motion = Motion::Ideal;
        let here = Vec3::new(50.0, 50.0, -50.0);
        let s = sensors_at(here);
        let to_rally = (rally_point(&sc, 0) - here).normalize();
        assert_eq!(rally_point(&sc, 0), Vec3::new(100.0, 100.0, -100.0));
        let heading_for_rally = |cmd: Command| match cmd {
            Command::UuvVelocity { vel, .. } => {
                (Vec3::from(vel).normalize() - to_rally).norm() < 1e-9
            }
            _ => false,
        };
        let still = Command::UuvVelocity {
            vel: [0.0; 3],
            heading: s.pose[4],
        };
        let id = VehicleId::Uuv { f: 0, i: 1 };
        let mut never = UuvComputer::new(id, &sc, None);
        assert_eq!(never.step(60, &s, &[]).command, still);
        assert!(heading_for_rally(never.step(61, &s, &[]).command));
        // A command at last: it follows that, not the rally.
        let away = MtpCommand {
            seq: 0,
            waypoints: vec![[0.0, 0.0, -50.0]],
        };
        let out = never.step(62, &s, &[(USV, LinkMsg::Mtp(away.clone()))]);
        assert!(!heading_for_rally(out.command) && out.command != still);
        let mut heard = UuvComputer::new(id, &sc, None);
        heard.step(0, &s, &[(USV, LinkMsg::Mtp(away))]);
        assert_eq!(heard.step(61, &s, &[]).command, still, "holds");
        assert_eq!(heard.step(120, &s, &[]).command, still, "still holds");
        assert!(heading_for_rally(heard.step(121, &s, &[]).command));
    }

    /// With `home_on_contact` a contact within the sonar's range overrides the
    /// MTP, and only while it lasts; without it the UUV follows its MTP.
    #[test]
    fn a_uuv_homes_on_its_own_contact_when_told_to() {
        let mut sc = Scenario::default();
        sc.mission.motion = Motion::Ideal;
        let here = Vec3::new(50.0, 50.0, -50.0);
        let mut seeing = sensors_at(here);
        seeing.kappa = [1.0, 50.0, 70.0, -50.0];
        let north = |cmd: Command| matches!(cmd, Command::UuvVelocity { vel, .. } if vel[1] > 1.9);
        let east = |cmd: Command| matches!(cmd, Command::UuvVelocity { vel, .. } if vel[0] > 1.9);
        let mtp = MtpCommand {
            seq: 0,
            waypoints: vec![[150.0, 50.0, -50.0]],
        };
        let id = VehicleId::Uuv { f: 0, i: 1 };
        let mut plain = UuvComputer::new(id, &sc, None);
        let out = plain.step(0, &seeing, &[(USV, LinkMsg::Mtp(mtp.clone()))]);
        assert!(east(out.command), "off: the MTP, {:?}", out.command);
        sc.mission.home_on_contact = true;
        let mut homing = UuvComputer::new(id, &sc, None);
        let out = homing.step(0, &seeing, &[(USV, LinkMsg::Mtp(mtp))]);
        assert!(north(out.command), "on: the contact, {:?}", out.command);
        let out = homing.step(1, &sensors_at(here), &[]);
        assert!(
            east(out.command),
            "contact lost: the MTP again, {:?}",
            out.command
        );
        seeing.kappa = [1.0, 50.0, 120.0, -50.0];
        let out = homing.step(2, &seeing, &[]);
        assert!(
            east(out.command),
            "a 70 m reading of a 60 m sonar: noise, {:?}",
            out.command
        );
    }

    #[test]
    fn waypoints_count_only_from_the_own_usv() {
        let sc = Scenario::default();
        let mut c = UuvComputer::new(VehicleId::Uuv { f: 0, i: 2 }, &sc, None);
        let s = sensors_at(Vec3::new(50.0, 50.0, -50.0));
        let far = MtpCommand {
            seq: 0,
            waypoints: vec![[150.0, 150.0, -50.0]],
        };
        for stranger in [VehicleId::Uav, VehicleId::Usv { f: 1 }] {
            c.step(0, &s, &[(stranger, LinkMsg::Mtp(far.clone()))]);
            assert_eq!(c.queue().count(), 0, "from {stranger}");
        }
        c.step(1, &s, &[(USV, LinkMsg::Mtp(far))]);
        assert_eq!(c.queue().count(), 1);
    }
}
