//! Which MAVLink system each vehicle of a run is (docs/mavlink.md#systems).
//!
//! A ground station tells vehicles apart by system id alone, so the mapping is
//! fixed by the vehicle id and nothing else: the UAV is system 1, formation k's
//! USV is 2 + 4k and its UUV i is 2 + 4k + i. 63 formations fit below the
//! ground stations' own 255.

use ::mavlink::dialects::common::MavType;
use hhma_links::VehicleId;
use hhma_sim::world::UUVS_PER_FORMATION;

/// Systems per formation: its USV and its UUVs.
const PER_FORMATION: u16 = 1 + UUVS_PER_FORMATION as u16;

/// The MAVLink system id of `v`, if it has one below 255.
pub fn system_id(v: VehicleId) -> Option<u8> {
    let id = match v {
        VehicleId::Uav => 1,
        VehicleId::Usv { f } => 2 + PER_FORMATION * u16::from(f),
        VehicleId::Uuv { f, i } if (1..PER_FORMATION).contains(&u16::from(i)) => {
            2 + PER_FORMATION * u16::from(f) + u16::from(i)
        }
        VehicleId::Uuv { .. } => return None,
    };
    u8::try_from(id).ok().filter(|&id| id < 255)
}

/// The vehicle of system `id`, if any (whether the scenario has it is the
/// caller's question).
pub fn vehicle(id: u8) -> Option<VehicleId> {
    match u16::from(id) {
        0 | 255 => None,
        1 => Some(VehicleId::Uav),
        n => {
            let f = u8::try_from((n - 2) / PER_FORMATION).ok()?;
            match ((n - 2) % PER_FORMATION) as u8 {
                0 => Some(VehicleId::Usv { f }),
                i => Some(VehicleId::Uuv { f, i }),
            }
        }
    }
}

/// The MAVLink vehicle type a ground station draws `v` as.
pub fn mav_type(v: VehicleId) -> MavType {
    match v {
        VehicleId::Uav => MavType::MAV_TYPE_QUADROTOR,
        VehicleId::Usv { .. } => MavType::MAV_TYPE_SURFACE_BOAT,
        VehicleId::Uuv { .. } => MavType::MAV_TYPE_SUBMARINE,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_vehicle_of_63_formations_has_its_own_system() {
        let mut seen = std::collections::BTreeSet::new();
        for f in 0..63u8 {
            let mut ids = vec![VehicleId::Usv { f }];
            ids.extend((1..=3).map(|i| VehicleId::Uuv { f, i }));
            if f == 0 {
                ids.push(VehicleId::Uav);
            }
            for v in ids {
                let id = system_id(v).unwrap_or_else(|| panic!("{v} has no system id"));
                assert_eq!(vehicle(id), Some(v));
                assert!(seen.insert(id), "{v}: system {id} twice");
            }
        }
        assert_eq!(system_id(VehicleId::Uuv { f: 63, i: 1 }), None);
        assert_eq!(system_id(VehicleId::Uuv { f: 0, i: 4 }), None);
        assert_eq!(system_id(VehicleId::Uuv { f: 0, i: 1 }), Some(3));
        assert_eq!(vehicle(0), None);
        assert_eq!(vehicle(255), None);
    }
}
