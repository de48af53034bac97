//! One interface for the three vehicle computers, so the in-process mission
//! loop and the Zenoh agent drive them the same way
//! (docs/architecture.md#the-tick).

use crate::outbox::Outbox;
use crate::uav::UavComputer;
use crate::usv::UsvComputer;
use crate::uuv::UuvComputer;
use hhma_links::msg::{HccSummary, LinkMsg, Override, Sensors};
use hhma_links::VehicleId;

/// A vehicle's onboard computer: sans-IO, stepped once per tick on its
/// sensors and the link messages delivered to it (with their senders).
pub trait VehicleComputer: Send {
    /// The vehicle this computer runs.
    fn id(&self) -> VehicleId;

    /// One tick; `None`, stepping nothing, when `sensors` are another kind of
    /// vehicle's.
    fn step(
        &mut self,
        tick: u64,
        sensors: &Sensors,
        inbox: &[(VehicleId, LinkMsg)],
    ) -> Option<Outbox>;

    /// Policy actions replaced by a safe default so far this episode.
    fn fallbacks(&self) -> u64 {
        0
    }

    /// The formation's target estimate [x, y, z, r] (USVs only).
    fn estimate(&self) -> Option<[f64; 4]> {
        None
    }

    /// Queues an operator override for relay to its USV (the UAV only; the
    /// caller has checked it against the scenario). False when refused.
    fn relay(&mut self, _o: Override) -> bool {
        false
    }

    /// The summary for the human command centre (the UAV only).
    fn hcc_summary(&self, _tick: u64) -> Option<HccSummary> {
        None
    }
}

impl VehicleComputer for UuvComputer {
    fn id(&self) -> VehicleId {
        UuvComputer::id(self)
    }
    fn step(&mut self, tick: u64, s: &Sensors, inbox: &[(VehicleId, LinkMsg)]) -> Option<Outbox> {
        let Sensors::Uuv(s) = s else { return None };
        Some(UuvComputer::step(self, tick, s, inbox))
    }
    fn fallbacks(&self) -> u64 {
        UuvComputer::fallbacks(self)
    }
}

impl VehicleComputer for UsvComputer {
    fn id(&self) -> VehicleId {
        VehicleId::Usv {
            f: self.formation(),
        }
    }
    fn step(&mut self, tick: u64, s: &Sensors, inbox: &[(VehicleId, LinkMsg)]) -> Option<Outbox> {
        let Sensors::Usv(s) = s else { return None };
        Some(UsvComputer::step(self, tick, s, inbox))
    }
    fn fallbacks(&self) -> u64 {
        UsvComputer::fallbacks(self)
    }
    fn estimate(&self) -> Option<[f64; 4]> {
        Some(UsvComputer::estimate(self))
    }
}

impl VehicleComputer for UavComputer {
    fn id(&self) -> VehicleId {
        VehicleId::Uav
    }
    fn step(&mut self, tick: u64, s: &Sensors, inbox: &[(VehicleId, LinkMsg)]) -> Option<Outbox> {
        let Sensors::Uav(s) = s else { return None };
        Some(UavComputer::step(self, tick, s, inbox))
    }
    fn relay(&mut self, o: Override) -> bool {
        UavComputer::relay(self, o)
    }
    fn hcc_summary(&self, tick: u64) -> Option<HccSummary> {
        Some(UavComputer::hcc_summary(self, tick))
    }
}
