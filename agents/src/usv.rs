//! The USV computer: collects its UUVs' reports, runs the formation's planner,
//! sends MTPs, keeps every UUV in acoustic range (Eq. 7), and summarises the
//! formation for the UAV.
//!
//! Under degraded links it plans on the last report it received from each UUV
//! (the planner sees the report's age); a UUV it has never heard from gets no MTP.
//! A USV that has heard from none of its UUVs for [`SILENCE_TIMEOUT_S`] since the
//! start makes for the surface over the rally point, where UUVs that never heard
//! it go too ([`rally_point`]).

use crate::outbox::{to_f32, Outbox, Outgoing};
use crate::planner::{PlanInput, Planner, UuvView};
use crate::uuv::{rally_point, SILENCE_TIMEOUT_S};
use hhma_links::mac::Modem;
use hhma_links::msg::{Command, FormationSummary, LinkMsg, MtpCommand, OverrideAction, UsvSensors};
use hhma_links::{wire, VehicleId};
use hhma_sim::config::Scenario;
use hhma_sim::geom::Vec3;
use hhma_sim::usv::{formation_point, Vec2};
use hhma_sim::world::UUVS_PER_FORMATION;

/// The USV's speed towards its Eq. 7 point, per metre of offset (1/s).
const STATION_GAIN: f64 = 0.5;
/// MTPs that did not change are sent again every this many ticks, so a UUV that
/// lost one still gets it.
const RESEND_EVERY: u64 = 5;

/// The USV's onboard computer (sans-IO).
pub struct UsvComputer {
    f: u8,
    d_max: f64,
    planner: Box<dyn Planner>,
    views: [Option<UuvView>; UUVS_PER_FORMATION],
    last_sent: [(Vec<[f32; 3]>, u64); UUVS_PER_FORMATION],
    seq: [u32; UUVS_PER_FORMATION],
    estimate: [f64; 4],
    estimate_override: Option<[f32; 4]>,
    mtp_override: [Option<[f32; 3]>; UUVS_PER_FORMATION],
    /// Its acoustic modem: an MTP waits (and is re-planned) while it is busy.
    modem: Modem,
    dt: f64,
    /// Where it goes while it has never heard a UUV ([`rally_point`]).
    rally: Vec2,
}

impl UsvComputer {
    pub fn new(f: u8, sc: &Scenario, planner: Box<dyn Planner>) -> Self {
        UsvComputer {
            f,
            d_max: sc.usv.d_max,
            planner,
            views: [None; UUVS_PER_FORMATION],
            last_sent: std::array::from_fn(|_| (Vec::new(), 0)),
            seq: [0; UUVS_PER_FORMATION],
            estimate: sc.prior(f as usize),
            estimate_override: None,
            mtp_override: [None; UUVS_PER_FORMATION],
            modem: Modem::new(&sc.links.acoustic, VehicleId::Usv { f }),
            dt: sc.mission.dt,
            rally: rally_point(sc, f as usize).xy(),
        }
    }

    /// The formation this USV leads.
    pub fn formation(&self) -> u8 {
        self.f
    }

    /// Planner actions replaced by a safe default so far.
    pub fn fallbacks(&self) -> u64 {
        self.planner.fallbacks()
    }

    /// The current target estimate [x, y, z, r].
    pub fn estimate(&self) -> [f64; 4] {
        self.estimate
    }

    /// Replaces the current estimate (earth frame): the random O^E(0),
    /// r^E(0) the paper's training starts an episode from, in place of the
    /// scenario's prior.
    pub fn set_estimate(&mut self, estimate: [f64; 4]) {
        self.estimate = estimate;
    }

    fn uuv_index(&self, id: VehicleId) -> Option<usize> {
        match id {
            VehicleId::Uuv { f, i }
                if f == self.f && (1..=UUVS_PER_FORMATION as u8).contains(&i) =>
            {
                Some(i as usize - 1)
            }
            _ => None,
        }
    }

    /// One tick. `inbox` holds (sender, message) pairs delivered this tick.
    pub fn step(&mut self, tick: u64, s: &UsvSensors, inbox: &[(VehicleId, LinkMsg)]) -> Outbox {
        let mut detections = Vec::new();
        let mut reports = Vec::new();
        for (from, msg) in inbox {
            match msg {
                LinkMsg::Report(r) => {
                    if let Some(i) = self.uuv_index(*from) {
                        reports.push((i, *r));
                        if self.views[i].is_none_or(|v| v.report.tick <= r.tick) {
                            self.views[i] = Some(UuvView { report: *r, age: 0 });
                        }
                        if r.detected() {
                            detections.push([r.kappa[1], r.kappa[2], r.kappa[3]]);
                        }
                    }
                }
                // Only the UAV relays the operator's overrides.
                LinkMsg::Override(o) if o.formation == self.f && *from == VehicleId::Uav => {
                    self.apply_override(o.action)
                }
                _ => {}
            }
        }
        for v in self.views.iter_mut().flatten() {
            v.age = tick.saturating_sub(v.report.tick);
        }
        let input = PlanInput {
            tick,
            uuvs: &self.views,
            reports: &reports,
            oracle_target: s.oracle_target.map(Vec3::from),
            estimate: self.estimate,
        };
        let mut plan = self.planner.plan(&input);
        if let Some(e) = plan.estimate {
            self.estimate = e;
        }
        if let Some(e) = self.estimate_override {
            self.estimate = e.map(|x| x as f64);
        }
        let mut frames = Vec::new();
        let mut order: [usize; UUVS_PER_FORMATION] = std::array::from_fn(|i| i);
        if self.modem.is_shared() {
            // One modem for three UUVs: the one served longest ago goes first,
            // so a UUV whose plan changes every tick cannot starve the others.
            order.sort_by_key(|&i| self.last_sent[i].1);
        }
        for i in order {
            if let Some(p) = self.mtp_override[i] {
                plan.waypoints[i] = vec![p];
            }
            let wps = std::mem::take(&mut plan.waypoints[i]);
            if wps.is_empty() {
                continue;
            }
            let changed = wps != self.last_sent[i].0;
            if changed || tick >= self.last_sent[i].1 + RESEND_EVERY {
                let seq = self.seq[i] + u32::from(changed);
                let msg = LinkMsg::Mtp(MtpCommand {
                    seq,
                    waypoints: wps.clone(),
                });
                let (now, next) = (tick as f64 * self.dt, (tick + 1) as f64 * self.dt);
                let me = VehicleId::Usv { f: self.f };
                if !self
                    .modem
                    .try_send(now, next, || wire::encode_link(tick, me, &msg).len())
                {
                    continue;
                }
                self.seq[i] = seq;
                frames.push(Outgoing {
                    dst: VehicleId::Uuv {
                        f: self.f,
                        i: i as u8 + 1,
                    },
                    msg,
                });
                self.last_sent[i] = (wps, tick);
            }
        }
        let known: Vec<[f64; 3]> = self
            .views
            .iter()
            .flatten()
            .map(|v| v.position().into())
            .collect();
        let here = Vec2::new(s.pose[0], s.pose[1]);
        let want = if !known.is_empty() {
            (formation_point(&known, self.d_max).0 - here) * STATION_GAIN
        } else if tick as f64 * self.dt > SILENCE_TIMEOUT_S {
            (self.rally - here) * STATION_GAIN
        } else {
            Vec2::zeros()
        };
        frames.push(Outgoing {
            dst: VehicleId::Uav,
            msg: LinkMsg::Summary(self.summary(tick, here, &known, detections)),
        });
        Outbox {
            command: Command::UsvVelocity(want.into()),
            frames,
        }
    }

    fn apply_override(&mut self, action: OverrideAction) {
        match action {
            OverrideAction::Estimate(e) => self.estimate_override = Some(e),
            OverrideAction::Mtp { uuv, point } => {
                if let Some(i) = self.uuv_index(uuv) {
                    self.mtp_override[i] = Some(point);
                }
            }
            OverrideAction::Clear => {
                self.estimate_override = None;
                self.mtp_override = [None; UUVS_PER_FORMATION];
            }
        }
    }

    fn summary(
        &self,
        tick: u64,
        here: Vec2,
        known: &[[f64; 3]],
        detections: Vec<[f32; 3]>,
    ) -> FormationSummary {
        FormationSummary {
            formation: self.f,
            tick,
            usv: [here.x as f32, here.y as f32],
            estimate: to_f32(&self.estimate),
            uuvs: known.iter().map(to_f32).collect(),
            detections,
            overridden: self.estimate_override.is_some()
                || self.mtp_override.iter().any(Option::is_some),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planner::Oracle;
    use hhma_links::msg::UuvReport;

    fn sensors_at(x: f64, y: f64) -> UsvSensors {
        UsvSensors {
            pose: [x, y, 0.0],
            vel: [0.0; 3],
            oracle_target: None,
        }
    }

    fn velocity(out: &Outbox) -> [f64; 2] {
        match out.command {
            Command::UsvVelocity(v) => v,
            ref c => panic!("not a USV command: {c:?}"),
        }
    }

    /// Hearing none of its UUVs, the USV waits a minute, then makes for the
    /// surface over the rally point; a report brings it back to Eq. 7.
    #[test]
    fn a_usv_that_hears_no_uuv_makes_for_the_rally_point() {
        let sc = Scenario::default();
        let mut c = UsvComputer::new(0, &sc, Box::new(Oracle));
        let s = sensors_at(0.0, 100.0);
        assert_eq!(velocity(&c.step(60, &s, &[])), [0.0, 0.0]);
        let [vx, vy] = velocity(&c.step(61, &s, &[]));
        assert!(vx > 0.0 && vy == 0.0, "east, to (100, 100): {vx}, {vy}");
        let report = LinkMsg::Report(UuvReport {
            tick: 62,
            pose: [0.0, 100.0, -50.0, 0.0, 0.0],
            vel: [0.0; 5],
            kappa: [0.0; 4],
        });
        let out = c.step(62, &s, &[(VehicleId::Uuv { f: 0, i: 1 }, report)]);
        assert_eq!(velocity(&out), [0.0, 0.0], "over its one UUV already");
    }
}
