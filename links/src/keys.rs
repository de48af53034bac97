//! The Zenoh key-expression scheme (docs/architecture.md#zenoh-keys), as typed
//! builders and a parser over plain strings, so this crate needs no zenoh dependency and every node
//! spells keys the same way.
//!
//! All keys live under `hhma/<run>/`:
//!
//! | key                         | direction                                    |
//! |-----------------------------|----------------------------------------------|
//! | `<vehicle>/hello`           | agent → sim: the handshake that binds the id |
//! | `<vehicle>/welcome`         | sim → agent: the handshake's answer          |
//! | `<vehicle>/sensors`         | sim → that vehicle's computer                |
//! | `<vehicle>/actuators`       | computer → sim                               |
//! | `<vehicle>/alive`           | liveliness token of the computer             |
//! | `sim/alive`                 | liveliness token of the sim node             |
//! | `link/<link>/tx/<src>`      | vehicle → sim's emulator (`link` = acoustic, rf) |
//! | `link/<link>/rx/<dst>`      | emulator → receiving vehicle                 |
//! | `hcc/summary`, `hcc/override` | UAV → HCC, HCC → UAV                       |
//!
//! Vehicle ids contain a slash (`f0/uuv1`), so a vehicle takes one or two chunks;
//! the parser reads the leaf chunk first and hands the rest to [`VehicleId`].

use crate::emulator::Link;
use crate::id::IdParseError;
use crate::VehicleId;
use std::fmt;

/// Root chunk of every hhma key.
pub const ROOT: &str = "hhma";

/// A run name: the second chunk of every key, isolating concurrent runs on one
/// Zenoh network. One non-empty chunk free of Zenoh's special characters.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub struct Run(String);

impl Run {
    /// Checks that `name` can stand as a single key chunk.
    pub fn new(name: impl Into<String>) -> Result<Self, KeyError> {
        let name = name.into();
        let bad = name.is_empty() || name.contains(['/', '*', '$', '?', '#', '@']);
        if bad {
            return Err(KeyError::BadRun(name));
        }
        Ok(Run(name))
    }

    pub fn as_str(&self) -> &str {
        &self.0
    }

    /// `hhma/<run>`, the prefix of every key of this run.
    pub fn prefix(&self) -> String {
        format!("{ROOT}/{}", self.0)
    }

    /// `hhma/<run>/**`: everything of the run (recorders, inspectors).
    pub fn all(&self) -> String {
        format!("{}/**", self.prefix())
    }

    /// `hhma/<run>/link/<link>/tx/**`: what the sim's emulator subscribes to.
    pub fn link_tx_all(&self, link: Link) -> String {
        format!("{}/link/{}/tx/**", self.prefix(), link.as_str())
    }

    /// `hhma/<run>/link/<link>/rx/**`: every delivery on a link (recorders).
    pub fn link_rx_all(&self, link: Link) -> String {
        format!("{}/link/{}/rx/**", self.prefix(), link.as_str())
    }

    /// `hhma/<run>/**/actuators`: every computer's commands (the sim subscribes).
    /// Vehicle ids take one or two chunks, hence `**`; no other key ends in `actuators`.
    pub fn actuators_all(&self) -> String {
        format!("{}/**/actuators", self.prefix())
    }

    /// `hhma/<run>/**/hello`: every agent's handshake (the sim subscribes).
    pub fn hello_all(&self) -> String {
        format!("{}/**/hello", self.prefix())
    }

    /// `hhma/<run>/**/alive`: liveliness of every vehicle computer.
    pub fn alive_all(&self) -> String {
        format!("{}/**/alive", self.prefix())
    }

    /// `hhma/<run>/hcc/**`: summaries up and overrides down.
    pub fn hcc_all(&self) -> String {
        format!("{}/hcc/**", self.prefix())
    }
}

impl fmt::Display for Run {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

/// One concrete key of the scheme.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Key {
    /// An agent's handshake: it names the process and its scenario.
    Hello(VehicleId),
    /// The sim's answer to a [`Key::Hello`]: accepted or refused, and why.
    Welcome(VehicleId),
    Sensors(VehicleId),
    Actuators(VehicleId),
    /// Liveliness token of a vehicle computer.
    Alive(VehicleId),
    /// Liveliness token of the sim node: agents watch it to tell a sim that is
    /// gone (and may come back) from one that is only slow.
    SimAlive,
    /// A frame a vehicle sends on a link, before emulation.
    LinkTx {
        link: Link,
        src: VehicleId,
    },
    /// A frame the emulator delivers to `dst`.
    LinkRx {
        link: Link,
        dst: VehicleId,
    },
    HccSummary,
    HccOverride,
}

/// A string that is not a key of the scheme (or not of this run).
#[derive(Debug, PartialEq, Eq, thiserror::Error)]
pub enum KeyError {
    #[error("'{0}' is not a run name (one non-empty key chunk without / * $ ? # @)")]
    BadRun(String),
    #[error("key '{key}' is not under '{expected}/'")]
    WrongPrefix { key: String, expected: String },
    #[error("key '{0}' is not part of the hhma key scheme")]
    Unknown(String),
    #[error("key '{key}': {source}")]
    BadVehicle { key: String, source: IdParseError },
}

fn link_name(s: &str) -> Option<Link> {
    [Link::Acoustic, Link::Rf]
        .into_iter()
        .find(|l| l.as_str() == s)
}

impl Key {
    /// The full key expression of this key in `run`.
    pub fn to_keyexpr(&self, run: &Run) -> String {
        let p = run.prefix();
        match self {
            Key::Hello(v) => format!("{p}/{v}/hello"),
            Key::Welcome(v) => format!("{p}/{v}/welcome"),
            Key::Sensors(v) => format!("{p}/{v}/sensors"),
            Key::Actuators(v) => format!("{p}/{v}/actuators"),
            Key::Alive(v) => format!("{p}/{v}/alive"),
            Key::SimAlive => format!("{p}/sim/alive"),
            Key::LinkTx { link, src } => format!("{p}/link/{}/tx/{src}", link.as_str()),
            Key::LinkRx { link, dst } => format!("{p}/link/{}/rx/{dst}", link.as_str()),
            Key::HccSummary => format!("{p}/hcc/summary"),
            Key::HccOverride => format!("{p}/hcc/override"),
        }
    }

    /// Parses a concrete key of `run` (as a subscriber receives it on a sample).
    pub fn parse(run: &Run, key: &str) -> Result<Key, KeyError> {
        let unknown = || KeyError::Unknown(key.to_string());
        let vehicle = |s: &str| {
            s.parse::<VehicleId>()
                .map_err(|source| KeyError::BadVehicle {
                    key: key.to_string(),
                    source,
                })
        };
        let rest = key
            .strip_prefix(run.prefix().as_str())
            .and_then(|r| r.strip_prefix('/'))
            .ok_or_else(|| KeyError::WrongPrefix {
                key: key.to_string(),
                expected: run.prefix(),
            })?;
        match rest {
            "hcc/summary" => return Ok(Key::HccSummary),
            "hcc/override" => return Ok(Key::HccOverride),
            "sim/alive" => return Ok(Key::SimAlive),
            _ => {}
        }
        if let Some(link_rest) = rest.strip_prefix("link/") {
            let (name, dir_rest) = link_rest.split_once('/').ok_or_else(unknown)?;
            let link = link_name(name).ok_or_else(unknown)?;
            let (dir, id) = dir_rest.split_once('/').ok_or_else(unknown)?;
            return match dir {
                "tx" => Ok(Key::LinkTx {
                    link,
                    src: vehicle(id)?,
                }),
                "rx" => Ok(Key::LinkRx {
                    link,
                    dst: vehicle(id)?,
                }),
                _ => Err(unknown()),
            };
        }
        let (id, leaf) = rest.rsplit_once('/').ok_or_else(unknown)?;
        let make = match leaf {
            "sensors" => Key::Sensors,
            "actuators" => Key::Actuators,
            "alive" => Key::Alive,
            "hello" => Key::Hello,
            "welcome" => Key::Welcome,
            _ => return Err(unknown()),
        };
        Ok(make(vehicle(id)?))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::vehicle;
    use proptest::prelude::*;

    fn run() -> Run {
        Run::new("r7").unwrap()
    }

    fn key() -> impl Strategy<Value = Key> {
        let link = prop_oneof![Just(Link::Acoustic), Just(Link::Rf)];
        prop_oneof![
            Just(Key::HccSummary),
            Just(Key::HccOverride),
            Just(Key::SimAlive),
            vehicle().prop_map(Key::Sensors),
            vehicle().prop_map(Key::Actuators),
            vehicle().prop_map(Key::Alive),
            vehicle().prop_map(Key::Hello),
            vehicle().prop_map(Key::Welcome),
            (link.clone(), vehicle()).prop_map(|(link, src)| Key::LinkTx { link, src }),
            (link, vehicle()).prop_map(|(link, dst)| Key::LinkRx { link, dst }),
        ]
    }

    proptest! {
        #[test]
        fn every_key_round_trips(k in key()) {
            prop_assert_eq!(Key::parse(&run(), &k.to_keyexpr(&run())), Ok(k));
        }

        #[test]
        fn arbitrary_strings_never_panic(s in "[a-z0-9/]{0,40}") {
            let _ = Key::parse(&run(), &s);
            let _ = Key::parse(&run(), &format!("hhma/r7/{s}"));
        }
    }

    #[test]
    fn keys_are_spelled_as_documented() {
        let r = run();
        let uuv = VehicleId::Uuv { f: 0, i: 1 };
        let cases = [
            (Key::Hello(uuv), "hhma/r7/f0/uuv1/hello"),
            (Key::Welcome(VehicleId::Uav), "hhma/r7/uav/welcome"),
            (Key::Sensors(uuv), "hhma/r7/f0/uuv1/sensors"),
            (Key::Actuators(VehicleId::Uav), "hhma/r7/uav/actuators"),
            (Key::Alive(VehicleId::Usv { f: 2 }), "hhma/r7/f2/usv/alive"),
            (
                Key::LinkTx {
                    link: Link::Acoustic,
                    src: uuv,
                },
                "hhma/r7/link/acoustic/tx/f0/uuv1",
            ),
            (
                Key::LinkRx {
                    link: Link::Rf,
                    dst: VehicleId::Uav,
                },
                "hhma/r7/link/rf/rx/uav",
            ),
            (Key::HccSummary, "hhma/r7/hcc/summary"),
            (Key::HccOverride, "hhma/r7/hcc/override"),
            (Key::SimAlive, "hhma/r7/sim/alive"),
        ];
        for (key, text) in cases {
            assert_eq!(key.to_keyexpr(&r), text);
            assert_eq!(Key::parse(&r, text), Ok(key));
        }
        assert_eq!(r.link_tx_all(Link::Acoustic), "hhma/r7/link/acoustic/tx/**");
        assert_eq!(r.link_rx_all(Link::Rf), "hhma/r7/link/rf/rx/**");
        assert_eq!(r.alive_all(), "hhma/r7/**/alive");
        assert_eq!(r.actuators_all(), "hhma/r7/**/actuators");
        assert_eq!(r.hcc_all(), "hhma/r7/hcc/**");
        assert_eq!(r.all(), "hhma/r7/**");
    }

    #[test]
    fn bad_keys_say_why() {
        let r = run();
        assert!(matches!(
            Key::parse(&r, "hhma/r8/clock"),
            Err(KeyError::WrongPrefix { .. })
        ));
        assert!(matches!(
            Key::parse(&r, "hhma/r77/clock"),
            Err(KeyError::WrongPrefix { .. })
        ));
        for unknown in [
            "hhma/r7/",
            "hhma/r7/clocks",
            "hhma/r7/link/sonar/tx/uav",
            "hhma/r7/link/rf/up/uav",
            "hhma/r7/link/rf/tx",
            "hhma/r7/uav/engine",
        ] {
            assert!(
                matches!(Key::parse(&r, unknown), Err(KeyError::Unknown(_))),
                "{unknown}"
            );
        }
        let err = Key::parse(&r, "hhma/r7/f0/uuv0/sensors").unwrap_err();
        assert!(err.to_string().contains("f0/uuv0"), "{err}");
        assert!(Key::parse(&r, "hhma/r7/link/acoustic/tx/f0/ship").is_err());
        for bad in ["", "a/b", "r*", "$x"] {
            assert!(Run::new(bad).is_err(), "{bad}");
        }
    }
}
