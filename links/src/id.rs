//! Vehicle identifiers: `uav`, `f<k>/usv`, `f<k>/uuv<i>`
//! (docs/architecture.md#zenoh-keys).

use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;

/// One vehicle of the system. The derived ordering (UAV, then every USV, then
/// every UUV, each by formation) is a stable key for maps, not the processing
/// order: the sim and the in-process loop step and submit formation by
/// formation (UAV, f0/usv, f0/uuv1…3, f1/usv, …; `World::vehicles`), which
/// differs as soon as there are two formations.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub enum VehicleId {
    /// The single UAV.
    Uav,
    /// The USV of formation `f`.
    Usv { f: u8 },
    /// UUV `i` (1-based, as in `f0/uuv1`) of formation `f`.
    Uuv { f: u8, i: u8 },
}

impl VehicleId {
    /// Formation index, if the vehicle belongs to one.
    pub fn formation(&self) -> Option<u8> {
        match *self {
            VehicleId::Uav => None,
            VehicleId::Usv { f } | VehicleId::Uuv { f, .. } => Some(f),
        }
    }
}

impl fmt::Display for VehicleId {
    fn fmt(&self, out: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            VehicleId::Uav => write!(out, "uav"),
            VehicleId::Usv { f } => write!(out, "f{f}/usv"),
            VehicleId::Uuv { f, i } => write!(out, "f{f}/uuv{i}"),
        }
    }
}

/// A string that is not a vehicle id.
#[derive(Debug, PartialEq, Eq, thiserror::Error)]
#[error("'{0}' is not a vehicle id (expected 'uav', 'f<k>/usv' or 'f<k>/uuv<i>')")]
pub struct IdParseError(pub String);

/// A number as [`VehicleId`]'s `Display` writes it: decimal digits only, no
/// sign and no leading zero, so every id has exactly one spelling (`f01/usv`
/// on a key must not reach `f1/usv`'s computer).
fn canonical_u8(s: &str) -> Option<u8> {
    let digits = !s.is_empty() && s.bytes().all(|b| b.is_ascii_digit());
    if !digits || (s.len() > 1 && s.starts_with('0')) {
        return None;
    }
    s.parse().ok()
}

impl FromStr for VehicleId {
    type Err = IdParseError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let bad = || IdParseError(s.to_string());
        if s == "uav" {
            return Ok(VehicleId::Uav);
        }
        let (form, rest) = s.split_once('/').ok_or_else(bad)?;
        let f = form
            .strip_prefix('f')
            .and_then(canonical_u8)
            .ok_or_else(bad)?;
        if rest == "usv" {
            return Ok(VehicleId::Usv { f });
        }
        let i = rest
            .strip_prefix("uuv")
            .and_then(canonical_u8)
            .filter(|&i| i >= 1)
            .ok_or_else(bad)?;
        Ok(VehicleId::Uuv { f, i })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn display_and_parse_round_trip() {
        for id in [
            VehicleId::Uav,
            VehicleId::Usv { f: 3 },
            VehicleId::Uuv { f: 0, i: 2 },
        ] {
            assert_eq!(id.to_string().parse::<VehicleId>().unwrap(), id);
        }
        for bad in [
            "", "uav2", "f/usv", "f0/uuv0", "f0/uuv", "g0/usv", "f0/ship", "f01/usv", "f+1/usv",
            "f0/uuv01", "f0/uuv+1", "f256/usv",
        ] {
            assert!(bad.parse::<VehicleId>().is_err(), "{bad}");
        }
    }
}
