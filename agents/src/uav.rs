//! The UAV computer: flies its pattern and aggregates the formation summaries it
//! hears into one summary for the human command centre (HCC).

use crate::outbox::Outbox;
use hhma_links::msg::{Command, FormationSummary, HccSummary, LinkMsg, UavSensors};
use hhma_links::VehicleId;
use hhma_sim::config::Scenario;
use hhma_sim::usv::Vec2;

/// A waypoint of the pattern counts as reached within this distance (m).
const REACHED: f64 = 1.0;

/// The UAV's onboard computer (sans-IO).
pub struct UavComputer {
    waypoints: Vec<Vec2>,
    next: usize,
    speed: f64,
    latest: Vec<Option<FormationSummary>>,
}

impl UavComputer {
    pub fn new(sc: &Scenario) -> Self {
        UavComputer {
            waypoints: sc.uav.waypoints(),
            next: 0,
            speed: sc.uav.speed,
            latest: vec![None; sc.formations.len()],
        }
    }

    /// The summary for the HCC: the latest of every formation heard from.
    pub fn hcc_summary(&self, tick: u64) -> HccSummary {
        HccSummary {
            tick,
            formations: self.latest.iter().flatten().cloned().collect(),
        }
    }

    /// One tick: keep the newest summary per formation, fly on.
    pub fn step(&mut self, _tick: u64, s: &UavSensors, inbox: &[(VehicleId, LinkMsg)]) -> Outbox {
        for (_, msg) in inbox {
            if let LinkMsg::Summary(sum) = msg {
                if let Some(slot) = self.latest.get_mut(sum.formation as usize) {
                    if slot.as_ref().is_none_or(|old| old.tick <= sum.tick) {
                        *slot = Some(sum.clone());
                    }
                }
            }
        }
        let here = Vec2::new(s.pos[0], s.pos[1]);
        let mut goal = self.waypoints[self.next];
        if (goal - here).norm() < REACHED && self.waypoints.len() > 1 {
            self.next = (self.next + 1) % self.waypoints.len();
            goal = self.waypoints[self.next];
        }
        let d = goal - here;
        let want = if d.norm() > self.speed {
            d * (self.speed / d.norm())
        } else {
            d
        };
        Outbox {
            command: Command::UavVelocity(want.into()),
            frames: Vec::new(),
        }
    }
}
