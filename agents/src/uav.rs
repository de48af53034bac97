//! The UAV computer: flies its pattern, aggregates the formation summaries it
//! hears into one summary for the human command centre (HCC), and relays the
//! operator's overrides from the HCC to the USVs over RF.

use crate::outbox::{Outbox, Outgoing};
use hhma_links::msg::{Command, FormationSummary, HccSummary, LinkMsg, Override, UavSensors};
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
    /// Overrides from the HCC not yet sent on to their USV.
    relay: Vec<Override>,
}

impl UavComputer {
    pub fn new(sc: &Scenario) -> Self {
        UavComputer {
            waypoints: sc.uav.waypoints(),
            next: 0,
            speed: sc.uav.speed,
            latest: vec![None; sc.formations.len()],
            relay: Vec::new(),
        }
    }

    /// Queues an operator override from the HCC: the next step sends it to its
    /// formation's USV, as an RF frame like any other (the HCC has no link of
    /// its own to the USVs). One override per formation waits at a time: a
    /// newer one replaces it, so a flood of overrides costs one frame per
    /// formation and tick. Returns false, queueing nothing, for a formation
    /// the scenario does not have.
    pub fn relay(&mut self, o: Override) -> bool {
        if (o.formation as usize) >= self.latest.len() {
            return false;
        }
        match self.relay.iter_mut().find(|q| q.formation == o.formation) {
            Some(queued) => *queued = o,
            None => self.relay.push(o),
        }
        true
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
        let frames = self
            .relay
            .drain(..)
            .map(|o| Outgoing {
                dst: VehicleId::Usv { f: o.formation },
                msg: LinkMsg::Override(o),
            })
            .collect();
        Outbox {
            command: Command::UavVelocity(want.into()),
            frames,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use hhma_links::msg::OverrideAction;

    #[test]
    fn overrides_are_relayed_once_to_their_usv() {
        let sc = Scenario::default();
        let mut uav = UavComputer::new(&sc);
        let s = UavSensors {
            pos: [0.0, 0.0, 100.0],
            heading: 0.0,
        };
        let o = Override {
            formation: 0,
            action: OverrideAction::Clear,
        };
        let first = Override {
            formation: 0,
            action: OverrideAction::Estimate([1.0, 2.0, -3.0, 4.0]),
        };
        assert!(uav.relay(first));
        assert!(uav.relay(o), "replaces the queued one of its formation");
        assert!(!uav.relay(Override { formation: 9, ..o }));
        let out = uav.step(0, &s, &[]);
        assert_eq!(
            out.frames,
            vec![Outgoing {
                dst: VehicleId::Usv { f: 0 },
                msg: LinkMsg::Override(o)
            }]
        );
        assert!(uav.step(1, &s, &[]).frames.is_empty());
    }
}
