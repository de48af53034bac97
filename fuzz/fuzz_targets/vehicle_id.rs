//! `hhma_links::VehicleId::from_str` on arbitrary strings, and the rendering of
//! every id the parser can produce (see README.md).
#![no_main]

use hhma_fuzz::{check_vehicle_display, check_vehicle_id};
use hhma_links::VehicleId;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    check_vehicle_id(&String::from_utf8_lossy(data));
    // The first three bytes as an id (UUV indices start at 1): display ∘ parse = id.
    if let [kind, f, i, ..] = *data {
        let id = match kind % 3 {
            0 => VehicleId::Uav,
            1 => VehicleId::Usv { f },
            _ => VehicleId::Uuv { f, i: i.max(1) },
        };
        check_vehicle_display(id);
    }
});
