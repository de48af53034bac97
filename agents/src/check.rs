//! What a message may say, checked against the scenario: the rules of the trust
//! boundary (docs/architecture.md#trust-boundary) that do not depend on the
//! transport. The sim node checks every frame and actuator message with them
//! before anything reaches the world or the emulator; the vehicle computers
//! check what they obey (an override, a waypoint) again, so a frame that
//! bypassed the sim still cannot steer a vehicle off the region or freeze it
//! with a NaN.

use crate::outbox::link_between;
use hhma_links::msg::{Command, LinkMsg, Override, OverrideAction, MAX_WAYPOINTS};
use hhma_links::{Link, VehicleId};
use hhma_sim::config::Scenario;
use hhma_sim::world::UUVS_PER_FORMATION;

/// Largest encoded link frame any vehicle sends (a USV summary with a full
/// detection list is ~850 bytes; a UUV report ~70).
pub const MAX_FRAME_BYTES: usize = 1024;
/// Largest encoded sensors or actuators message.
pub const MAX_ONBOARD_BYTES: usize = 256;
/// Detections one formation summary may list.
pub const MAX_DETECTIONS: usize = 64;

/// A message that breaks a rule, with the rule it breaks in one line.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum Violation {
    /// A vehicle or formation the scenario does not have.
    #[error("{0}")]
    NotInScenario(String),
    /// No link joins the two vehicles, or the link does not carry this kind of
    /// message in this direction.
    #[error("{0}")]
    IllegalLink(String),
    /// A value that is not finite or outside the region.
    #[error("{0}")]
    BadValue(String),
    /// A command the vehicle's actuators do not execute.
    #[error("{0}")]
    WrongKind(String),
}

/// Whether `v` is a vehicle of `sc`.
pub fn in_scenario(sc: &Scenario, v: VehicleId) -> bool {
    let formations = sc.formations.len();
    match v {
        VehicleId::Uav => true,
        VehicleId::Usv { f } => (f as usize) < formations,
        VehicleId::Uuv { f, i } => {
            (f as usize) < formations && (1..=UUVS_PER_FORMATION as u8).contains(&i)
        }
    }
}

fn member(sc: &Scenario, v: VehicleId) -> Result<(), Violation> {
    if in_scenario(sc, v) {
        Ok(())
    } else {
        Err(Violation::NotInScenario(format!(
            "{v} is not a vehicle of the scenario ({} formation(s) of {UUVS_PER_FORMATION} UUVs)",
            sc.formations.len()
        )))
    }
}

fn finite(what: &str, values: impl IntoIterator<Item = f64>) -> Result<(), Violation> {
    if values.into_iter().all(f64::is_finite) {
        Ok(())
    } else {
        Err(Violation::BadValue(format!(
            "{what} has a value that is not finite"
        )))
    }
}

fn f64s<const N: usize>(v: &[f32; N]) -> impl Iterator<Item = f64> + '_ {
    v.iter().map(|&x| x as f64)
}

/// Whether `p` lies in formation `f`'s UUV box (where its UUVs may go).
fn in_box(sc: &Scenario, f: u8, what: &str, p: [f64; 3]) -> Result<(), Violation> {
    let (lo, hi) = sc.uuv_box(f as usize);
    if (0..3).all(|k| lo[k] <= p[k] && p[k] <= hi[k]) {
        Ok(())
    } else {
        Err(Violation::BadValue(format!(
            "{what} {p:?} is outside formation {f}'s box [{:?}, {:?}]",
            [lo[0], lo[1], lo[2]],
            [hi[0], hi[1], hi[2]]
        )))
    }
}

/// Checks an operator override for formation `o.formation` of `sc`: the
/// formation exists, an imposed globe is finite with its centre in the box and
/// a positive radius no larger than the box, an MTP names a UUV of that
/// formation and lies in its box.
pub fn operator_override(sc: &Scenario, o: &Override) -> Result<(), Violation> {
    let f = o.formation;
    member(sc, VehicleId::Usv { f })?;
    match o.action {
        OverrideAction::Estimate(e) => {
            finite("the imposed estimate", f64s(&e))?;
            in_box(
                sc,
                f,
                "the imposed centre",
                [e[0], e[1], e[2]].map(f64::from),
            )?;
            let size = sc.region.uuv_box;
            let diagonal = (size[0].powi(2) + size[1].powi(2) + size[2].powi(2)).sqrt();
            let r = e[3] as f64;
            if !(r > 0.0 && r <= diagonal) {
                return Err(Violation::BadValue(format!(
                    "the imposed radius {r} m is not in (0, {diagonal:.0}] m"
                )));
            }
            Ok(())
        }
        OverrideAction::Mtp { uuv, point } => {
            member(sc, uuv)?;
            if uuv.formation() != Some(f) || !matches!(uuv, VehicleId::Uuv { .. }) {
                return Err(Violation::NotInScenario(format!(
                    "{uuv} is not a UUV of formation {f}"
                )));
            }
            finite("the imposed MTP", f64s(&point))?;
            in_box(sc, f, "the imposed MTP", point.map(f64::from))
        }
        OverrideAction::Clear => Ok(()),
    }
}

/// Checks a link frame that `src` sent to `dst` at `tick`: both are vehicles
/// of `sc`, a link joins them, the message is of the one kind that link
/// carries in that direction (UUV → USV report, USV → UUV waypoints, USV → UAV
/// summary, UAV → USV override) and its values are finite (and in the region,
/// for an override). A waypoint command's sequence number is at most
/// `tick + 1`: a USV raises it at most once per tick from 0, so a larger one is
/// forged (a UUV orders commands by delivery, not by it, so even a legal
/// forged one is obeyed only until the next real command).
/// Returns the link.
pub fn link_frame(
    sc: &Scenario,
    src: VehicleId,
    dst: VehicleId,
    tick: u64,
    msg: &LinkMsg,
) -> Result<Link, Violation> {
    member(sc, src)?;
    member(sc, dst)?;
    let Some(link) = link_between(src, dst) else {
        return Err(Violation::IllegalLink(format!(
            "no link joins {src} and {dst}"
        )));
    };
    let wrong = |kind: &str| {
        Err(Violation::IllegalLink(format!(
            "a {kind} does not travel from {src} to {dst}"
        )))
    };
    match (src, dst, msg) {
        (VehicleId::Uuv { .. }, VehicleId::Usv { .. }, LinkMsg::Report(r)) => {
            finite(
                "the report",
                f64s(&r.pose).chain(f64s(&r.vel)).chain(f64s(&r.kappa)),
            )?;
        }
        (VehicleId::Usv { .. }, VehicleId::Uuv { .. }, LinkMsg::Mtp(m)) => {
            if m.waypoints.is_empty() || m.waypoints.len() > MAX_WAYPOINTS {
                return Err(Violation::BadValue(format!(
                    "{} waypoints, expected 1 to {MAX_WAYPOINTS}",
                    m.waypoints.len()
                )));
            }
            finite("a waypoint", m.waypoints.iter().flat_map(f64s))?;
            if u64::from(m.seq) > tick.saturating_add(1) {
                return Err(Violation::BadValue(format!(
                    "waypoint sequence number {} at tick {tick}: a USV counts at most one a tick",
                    m.seq
                )));
            }
        }
        (VehicleId::Usv { f }, VehicleId::Uav, LinkMsg::Summary(s)) => {
            if s.formation != f {
                return wrong("summary of another formation");
            }
            if s.uuvs.len() > UUVS_PER_FORMATION || s.detections.len() > MAX_DETECTIONS {
                return Err(Violation::BadValue(format!(
                    "a summary with {} UUVs and {} detections (at most {UUVS_PER_FORMATION} and {MAX_DETECTIONS})",
                    s.uuvs.len(),
                    s.detections.len()
                )));
            }
            finite(
                "the summary",
                f64s(&s.usv)
                    .chain(f64s(&s.estimate))
                    .chain(s.uuvs.iter().flat_map(f64s))
                    .chain(s.detections.iter().flat_map(f64s)),
            )?;
        }
        (VehicleId::Uav, VehicleId::Usv { f }, LinkMsg::Override(o)) => {
            if o.formation != f {
                return wrong("override for another formation");
            }
            operator_override(sc, o)?;
        }
        (_, _, m) => return wrong(kind(m)),
    }
    Ok(link)
}

fn kind(m: &LinkMsg) -> &'static str {
    match m {
        LinkMsg::Report(_) => "report",
        LinkMsg::Mtp(_) => "waypoint command",
        LinkMsg::Summary(_) => "summary",
        LinkMsg::Hcc(_) => "HCC summary",
        LinkMsg::Override(_) => "override",
    }
}

/// Checks that `command` is one `v`'s actuators execute (a USV cannot be given
/// UUV accelerations) and is finite: a command that is not is refused, never
/// turned into something else.
pub fn command(v: VehicleId, command: &Command) -> Result<(), Violation> {
    let values: Vec<f64> = match (v, command) {
        (_, Command::Hold) => Vec::new(),
        (VehicleId::Uuv { .. }, Command::UuvAccel(a)) => a.to_vec(),
        (VehicleId::Uuv { .. }, Command::UuvVelocity { vel, heading }) => {
            vel.iter().copied().chain([*heading]).collect()
        }
        (VehicleId::Usv { .. }, Command::UsvVelocity(w))
        | (VehicleId::Uav, Command::UavVelocity(w)) => w.to_vec(),
        (v, c) => {
            return Err(Violation::WrongKind(format!(
                "{v}'s actuators do not execute {c:?}"
            )))
        }
    };
    finite("the command", values)
}

#[cfg(test)]
mod tests {
    use super::*;
    use hhma_links::msg::{MtpCommand, UuvReport};

    const UUV: VehicleId = VehicleId::Uuv { f: 0, i: 1 };
    const USV: VehicleId = VehicleId::Usv { f: 0 };

    fn report() -> LinkMsg {
        LinkMsg::Report(UuvReport {
            tick: 1,
            pose: [1.0; 5],
            vel: [0.0; 5],
            kappa: [0.0; 4],
        })
    }

    #[test]
    fn only_the_scenarios_vehicles_and_links_pass() {
        let sc = Scenario::default();
        assert_eq!(link_frame(&sc, UUV, USV, 1, &report()), Ok(Link::Acoustic));
        let ghost = VehicleId::Uuv { f: 0, i: 4 };
        assert!(matches!(
            link_frame(&sc, UUV, ghost, 1, &report()),
            Err(Violation::NotInScenario(_))
        ));
        assert!(matches!(
            link_frame(&sc, ghost, USV, 1, &report()),
            Err(Violation::NotInScenario(_))
        ));
        let other = VehicleId::Usv { f: 1 };
        assert!(matches!(
            link_frame(&sc, UUV, other, 1, &report()),
            Err(Violation::NotInScenario(_))
        ));
        assert!(matches!(
            link_frame(&sc, UUV, VehicleId::Uav, 1, &report()),
            Err(Violation::IllegalLink(_))
        ));
    }

    #[test]
    fn each_link_carries_its_own_kinds_only() {
        let sc = Scenario::default();
        let mtp = LinkMsg::Mtp(MtpCommand {
            seq: 1,
            waypoints: vec![[1.0, 2.0, -3.0]],
        });
        assert_eq!(link_frame(&sc, USV, UUV, 1, &mtp), Ok(Link::Acoustic));
        assert!(matches!(
            link_frame(&sc, UUV, USV, 1, &mtp),
            Err(Violation::IllegalLink(_))
        ));
        assert!(matches!(
            link_frame(&sc, USV, UUV, 1, &report()),
            Err(Violation::IllegalLink(_))
        ));
        let clear = LinkMsg::Override(Override {
            formation: 0,
            action: OverrideAction::Clear,
        });
        assert_eq!(
            link_frame(&sc, VehicleId::Uav, USV, 1, &clear),
            Ok(Link::Rf)
        );
        assert!(matches!(
            link_frame(&sc, USV, VehicleId::Uav, 1, &clear),
            Err(Violation::IllegalLink(_))
        ));
    }

    #[test]
    fn values_must_be_finite_and_inside_the_region() {
        let sc = Scenario::default();
        let nan = LinkMsg::Mtp(MtpCommand {
            seq: 1,
            waypoints: vec![[f32::NAN, 2.0, -3.0]],
        });
        assert!(matches!(
            link_frame(&sc, USV, UUV, 1, &nan),
            Err(Violation::BadValue(_))
        ));
        let none = LinkMsg::Mtp(MtpCommand {
            seq: 1,
            waypoints: vec![],
        });
        assert!(matches!(
            link_frame(&sc, USV, UUV, 1, &none),
            Err(Violation::BadValue(_))
        ));
        let estimate = |e: [f32; 4]| Override {
            formation: 0,
            action: OverrideAction::Estimate(e),
        };
        assert_eq!(
            operator_override(&sc, &estimate([100.0, 100.0, -90.0, 20.0])),
            Ok(())
        );
        for bad in [
            [f32::NAN, 100.0, -90.0, 20.0],
            [100.0, 100.0, -90.0, 0.0],
            [100.0, 100.0, -90.0, -5.0],
            [900.0, 100.0, -90.0, 20.0],
            [100.0, 100.0, 10.0, 20.0],
        ] {
            assert!(
                matches!(
                    operator_override(&sc, &estimate(bad)),
                    Err(Violation::BadValue(_))
                ),
                "{bad:?}"
            );
        }
        let mtp = |uuv, point| Override {
            formation: 0,
            action: OverrideAction::Mtp { uuv, point },
        };
        assert_eq!(
            operator_override(&sc, &mtp(UUV, [60.0, 80.0, -40.0])),
            Ok(())
        );
        assert!(operator_override(
            &sc,
            &mtp(VehicleId::Uuv { f: 1, i: 1 }, [60.0, 80.0, -40.0])
        )
        .is_err());
        assert!(operator_override(&sc, &mtp(UUV, [60.0, 80.0, f32::INFINITY])).is_err());
        assert!(operator_override(
            &sc,
            &Override {
                formation: 3,
                action: OverrideAction::Clear
            }
        )
        .is_err());
    }

    #[test]
    fn commands_fit_their_vehicle() {
        assert_eq!(command(UUV, &Command::UuvAccel([0.1; 5])), Ok(()));
        assert_eq!(command(USV, &Command::Hold), Ok(()));
        assert!(matches!(
            command(USV, &Command::UuvAccel([0.1; 5])),
            Err(Violation::WrongKind(_))
        ));
        assert!(matches!(
            command(UUV, &Command::UuvAccel([f64::NAN, 0.0, 0.0, 0.0, 0.0])),
            Err(Violation::BadValue(_))
        ));
        assert!(command(VehicleId::Uav, &Command::UavVelocity([1.0, f64::INFINITY])).is_err());
    }
}
