//! What a vehicle computer hands back after a tick: its actuator command and the
//! link messages it sends.

use hhma_links::msg::{Command, LinkMsg};
use hhma_links::{Link, VehicleId};

/// One link message addressed to one vehicle.
#[derive(Clone, Debug, PartialEq)]
pub struct Outgoing {
    pub dst: VehicleId,
    pub msg: LinkMsg,
}

/// A computer's answer to one tick.
#[derive(Clone, Debug, PartialEq)]
pub struct Outbox {
    pub command: Command,
    pub frames: Vec<Outgoing>,
}

/// The channel between two vehicles: acoustic under water (UUV ↔ USV), RF above
/// (USV ↔ UAV). Nothing else talks directly.
pub fn link_between(a: VehicleId, b: VehicleId) -> Option<Link> {
    use VehicleId::*;
    match (a, b) {
        (Uuv { f, .. }, Usv { f: g }) | (Usv { f: g }, Uuv { f, .. }) if f == g => {
            Some(Link::Acoustic)
        }
        (Usv { .. }, Uav) | (Uav, Usv { .. }) => Some(Link::Rf),
        _ => None,
    }
}

/// `f64` → `f32` for link payloads (acoustic bandwidth is scarce).
pub fn to_f32<const N: usize>(v: &[f64; N]) -> [f32; N] {
    v.map(|x| x as f32)
}

/// `f32` → `f64` after decoding a link payload.
pub fn to_f64<const N: usize>(v: &[f32; N]) -> [f64; N] {
    v.map(|x| x as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn links_follow_the_hierarchy() {
        let uuv = VehicleId::Uuv { f: 0, i: 1 };
        assert_eq!(
            link_between(uuv, VehicleId::Usv { f: 0 }),
            Some(Link::Acoustic)
        );
        assert_eq!(link_between(uuv, VehicleId::Usv { f: 1 }), None);
        assert_eq!(
            link_between(VehicleId::Uav, VehicleId::Usv { f: 1 }),
            Some(Link::Rf)
        );
        assert_eq!(link_between(uuv, VehicleId::Uav), None);
    }
}
