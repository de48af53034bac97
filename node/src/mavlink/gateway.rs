//! The gateway's translation, without IO (docs/mavlink.md): formation
//! summaries in, one MAVLink 2 system per vehicle out; a ground station's
//! "go to" in, an operator override out. The shell in [`super`] moves the
//! bytes between a UDP socket and Zenoh.

use super::systems;
use crate::drops::{Cause, DropLog};
use crate::hcc::acknowledges;
use ::mavlink::dialects::common::{
    MavAutopilot, MavCmd, MavFrame, MavMessage, MavModeFlag, MavResult, MavState,
    PositionTargetTypemask, ATTITUDE_DATA, COMMAND_ACK_DATA, GLOBAL_POSITION_INT_DATA,
    HEARTBEAT_DATA,
};
use ::mavlink::error::MessageReadError;
use ::mavlink::{MavHeader, MavlinkReader, SigningConfig, SigningData};
use hhma_agents::check;
use hhma_links::msg::{HccSummary, Override, OverrideAction};
use hhma_links::VehicleId;
use hhma_sim::config::Scenario;
use std::collections::BTreeMap;
use std::f64::consts::TAU;

/// Component id of every vehicle system: its autopilot.
const COMPONENT: u8 = 1;
/// UAV ticks from an override's relay to the first summary that can show it
/// (UAV → USV over RF, then the USV's summary back): earlier summaries say
/// nothing about it.
const ACK_TICKS: u64 = 2;
/// Below this speed (m/s) a vehicle keeps its last course: the direction of
/// a standing vehicle's jitter is no heading.
const MIN_COURSE_SPEED: f64 = 1e-3;

/// Where a vehicle was at a summary's tick, and how it moved since the last.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Track {
    tick: u64,
    /// Earth frame, x east, y north, z up (m).
    pos: [f64; 3],
    /// Earth frame (m/s), from the last two summaries.
    vel: [f64; 3],
    /// Course over ground from north, clockwise (rad), and the climb angle.
    yaw: f64,
    pitch: f64,
}

/// One vehicle as a MAVLink system.
#[derive(Debug)]
struct System {
    vehicle: VehicleId,
    seq: u8,
    track: Option<Track>,
    /// A new track position not yet sent as telemetry.
    fresh: bool,
}

/// An override relayed to the UAV and not yet shown by a summary.
#[derive(Clone, Copy, Debug)]
struct Pending {
    over: Override,
    /// The UAV tick of the latest summary when it was relayed.
    since: u64,
}

/// The ground-station side of one run.
pub struct Gateway {
    sc: Scenario,
    systems: BTreeMap<u8, System>,
    pending: BTreeMap<u8, Pending>,
    relay: Vec<Override>,
    last_tick: u64,
    drops: DropLog,
    /// MAVLink 2 signing: every frame out signed, only frames signed with
    /// the same key taken in.
    signing: Option<SigningData>,
}

/// A MAVLink 2 signing key file that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum KeyError {
    #[error("{file}: cannot read the signing key: {source}")]
    Read {
        file: String,
        source: std::io::Error,
    },
    #[error("{file}: expected 64 hex digits (a 32-byte MAVLink 2 signing key)")]
    Malformed { file: String },
}

/// The 32-byte secret key in `file`: 64 hex digits, surrounding whitespace
/// ignored (pymavlink's and MAVProxy's `setup_signing` take the same bytes).
pub fn signing_key(file: &std::path::Path) -> Result<[u8; 32], KeyError> {
    let name = file.display().to_string();
    let text = std::fs::read_to_string(file).map_err(|source| KeyError::Read {
        file: name.clone(),
        source,
    })?;
    let hex = text.trim();
    let malformed = || KeyError::Malformed { file: name.clone() };
    if hex.len() != 64 || !hex.is_ascii() {
        return Err(malformed());
    }
    let mut key = [0u8; 32];
    for (k, byte) in key.iter_mut().enumerate() {
        *byte = u8::from_str_radix(&hex[2 * k..2 * k + 2], 16).map_err(|_| malformed())?;
    }
    Ok(key)
}

impl Gateway {
    /// A gateway for `sc`'s vehicles.
    ///
    /// # Errors
    /// A vehicle has no MAVLink system id (more than 63 formations).
    pub fn new(sc: Scenario, key: Option<[u8; 32]>) -> Result<Self, String> {
        let mut systems = BTreeMap::new();
        for v in crate::acl::vehicles(&sc) {
            let id = systems::system_id(v)
                .ok_or_else(|| format!("{v} has no MAVLink system id (at most 63 formations)"))?;
            systems.insert(
                id,
                System {
                    vehicle: v,
                    seq: 0,
                    track: None,
                    fresh: false,
                },
            );
        }
        Ok(Gateway {
            sc,
            systems,
            pending: BTreeMap::new(),
            relay: Vec::new(),
            last_tick: 0,
            drops: DropLog::new("hhma mavlink"),
            signing: key.map(|k| SigningData::from_config(SigningConfig::new(k, 0, true, false))),
        })
    }

    /// What the gateway dropped, by cause; the shell counts what it drops
    /// (undecodable summaries, a full inbox) here too.
    pub fn log(&mut self) -> &mut DropLog {
        &mut self.drops
    }

    /// One HEARTBEAT per vehicle (the ground station's "vehicle list").
    pub fn heartbeats(&mut self) -> Vec<Vec<u8>> {
        let ids: Vec<u8> = self.systems.keys().copied().collect();
        ids.into_iter()
            .map(|id| {
                let s = &self.systems[&id];
                let msg = MavMessage::HEARTBEAT(HEARTBEAT_DATA {
                    custom_mode: 0,
                    mavtype: systems::mav_type(s.vehicle),
                    autopilot: MavAutopilot::MAV_AUTOPILOT_GENERIC,
                    base_mode: MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED
                        | MavModeFlag::MAV_MODE_FLAG_GUIDED_ENABLED
                        | MavModeFlag::MAV_MODE_FLAG_AUTO_ENABLED,
                    system_status: if s.track.is_some() {
                        MavState::MAV_STATE_ACTIVE
                    } else {
                        MavState::MAV_STATE_STANDBY
                    },
                    mavlink_version: 3,
                });
                self.frame(id, &msg)
            })
            .collect()
    }

    /// Takes the UAV's summary of every formation: the USVs' and UUVs' new
    /// positions, and which relayed overrides it shows in force.
    pub fn summary(&mut self, sum: &HccSummary) {
        if sum.tick < self.last_tick {
            // A new episode: its computers start fresh, and an override of
            // the last one must not be imposed on them by a resend.
            self.pending.clear();
        }
        self.last_tick = sum.tick;
        let dt = self.sc.mission.dt;
        for f in &sum.formations {
            let usv = [f64::from(f.usv[0]), f64::from(f.usv[1]), 0.0];
            let uuvs = f.uuvs.iter().enumerate().map(|(k, p)| {
                let i = u8::try_from(k + 1).unwrap_or(u8::MAX);
                (VehicleId::Uuv { f: f.formation, i }, p.map(f64::from))
            });
            let all = std::iter::once((VehicleId::Usv { f: f.formation }, usv)).chain(uuvs);
            for (v, pos) in all {
                let Some(s) = systems::system_id(v).and_then(|id| self.systems.get_mut(&id)) else {
                    continue;
                };
                if s.vehicle == v && pos.iter().all(|x| x.is_finite()) {
                    s.fresh |= track(&mut s.track, f.tick, pos, dt);
                }
            }
        }
        let shown = |p: &Pending| sum.tick >= p.since + ACK_TICKS && acknowledges(sum, &p.over);
        self.pending.retain(|_, p| !shown(p));
    }

    /// GLOBAL_POSITION_INT and ATTITUDE of every vehicle that moved on since
    /// the last call.
    pub fn telemetry(&mut self) -> Vec<Vec<u8>> {
        let ids: Vec<u8> = self.systems.keys().copied().collect();
        let mut out = Vec::new();
        for id in ids {
            let s = self.systems.get_mut(&id).expect("a key of the map");
            let Some(t) = s.track.filter(|_| s.fresh) else {
                continue;
            };
            s.fresh = false;
            for msg in telemetry(&self.sc, &t) {
                out.push(self.frame(id, &msg));
            }
        }
        out
    }

    /// Overrides to relay to the UAV now: the new ones since the last call.
    pub fn take_relay(&mut self) -> Vec<Override> {
        std::mem::take(&mut self.relay)
    }

    /// Overrides relayed and not yet shown by a summary: to send again.
    pub fn unacknowledged(&self) -> Vec<Override> {
        self.pending.values().map(|p| p.over).collect()
    }

    /// Handles one UDP datagram from the ground station; returns the frames
    /// to answer with (command acknowledgements).
    pub fn datagram(&mut self, bytes: &[u8]) -> Vec<Vec<u8>> {
        // The reader skips frames without a valid signature: counting the
        // frames without checking first tells how many it refused.
        let frames = frames_of(bytes, None).len();
        let mut replies = Vec::new();
        let mut taken = 0;
        for frame in frames_of(bytes, self.signing.as_ref()) {
            taken += 1;
            match frame {
                Ok(msg) => replies.extend(self.message(&msg)),
                Err(e) => self.drops.drop(Cause::Undecodable, "udp", e),
            }
        }
        for _ in taken..frames {
            self.drops.drop(
                Cause::Unbound,
                "udp",
                "a frame not signed with the gateway's key, or a replay",
            );
        }
        if frames == 0 {
            let why = format!("{} bytes without a MAVLink frame", bytes.len());
            self.drops.drop(Cause::Undecodable, "udp", why);
        }
        replies
    }

    fn message(&mut self, msg: &MavMessage) -> Option<Vec<u8>> {
        let (target, command, point) = match msg {
            MavMessage::COMMAND_LONG(c) => {
                let p = [c.param5, c.param6, c.param7].map(f64::from);
                (
                    c.target_system,
                    c.command,
                    Some((MavFrame::MAV_FRAME_GLOBAL, p)),
                )
            }
            MavMessage::COMMAND_INT(c) => {
                let p = [f64::from(c.x) * 1e-7, f64::from(c.y) * 1e-7, f64::from(c.z)];
                (c.target_system, c.command, Some((c.frame, p)))
            }
            MavMessage::SET_POSITION_TARGET_GLOBAL_INT(s) => {
                let ignored = PositionTargetTypemask::POSITION_TARGET_TYPEMASK_X_IGNORE
                    | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_Y_IGNORE
                    | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_Z_IGNORE;
                if s.type_mask.intersects(ignored) {
                    // A velocity or attitude setpoint: not a place to go.
                    return None;
                }
                let p = [
                    f64::from(s.lat_int) * 1e-7,
                    f64::from(s.lon_int) * 1e-7,
                    f64::from(s.alt),
                ];
                let _ = self.go_to(s.target_system, s.coordinate_frame, p);
                return None;
            }
            _ => return None,
        };
        let result = match (command, point) {
            (MavCmd::MAV_CMD_DO_REPOSITION, Some((frame, p))) => self.go_to(target, frame, p)?,
            (MavCmd::MAV_CMD_DO_PAUSE_CONTINUE, _) => self.resume(target, msg)?,
            _ => {
                self.systems.get(&target)?;
                MavResult::MAV_RESULT_UNSUPPORTED
            }
        };
        let ack = MavMessage::COMMAND_ACK(COMMAND_ACK_DATA { command, result });
        Some(self.frame(target, &ack))
    }

    /// The vehicle of system `target`, counted when the run has none.
    fn target(&mut self, target: u8) -> Option<VehicleId> {
        let v = self.systems.get(&target).map(|s| s.vehicle);
        if v.is_none() {
            let why = format!("system {target} is no vehicle of this run");
            self.drops.drop(Cause::NotInScenario, "udp", why);
        }
        v
    }

    /// A "go to" `p` = [lat, lon, alt] for system `target`: an operator MTP
    /// for a UUV. `None` when the target is no vehicle of the run.
    fn go_to(&mut self, target: u8, frame: MavFrame, p: [f64; 3]) -> Option<MavResult> {
        let uuv = self.target(target)?;
        if !matches!(uuv, VehicleId::Uuv { .. }) {
            let why = format!("a go-to for {uuv}: only UUVs take one");
            self.drops.drop(Cause::Mismatch, "udp", why);
            return Some(MavResult::MAV_RESULT_UNSUPPORTED);
        }
        if !global(frame) {
            let why = format!("a go-to in frame {frame:?}, not a global one");
            self.drops.drop(Cause::BadValue, "udp", why);
            return Some(MavResult::MAV_RESULT_COMMAND_UNSUPPORTED_MAV_FRAME);
        }
        let [x, y] = self.sc.geo.local([p[0], p[1]]);
        let point = [x, y, p[2]].map(|c| c as f32);
        let over = Override {
            formation: uuv.formation().unwrap_or(0),
            action: OverrideAction::Mtp { uuv, point },
        };
        Some(self.relay(over))
    }

    /// MAV_CMD_DO_PAUSE_CONTINUE with param1 = 1 ("continue") hands the
    /// target's formation back to its planner.
    fn resume(&mut self, target: u8, msg: &MavMessage) -> Option<MavResult> {
        let v = self.target(target)?;
        let go_on = match msg {
            MavMessage::COMMAND_LONG(c) => c.param1 == 1.0,
            MavMessage::COMMAND_INT(c) => c.param1 == 1.0,
            _ => false,
        };
        let Some(formation) = v.formation().filter(|_| go_on) else {
            return Some(MavResult::MAV_RESULT_UNSUPPORTED);
        };
        Some(self.relay(Override {
            formation,
            action: OverrideAction::Clear,
        }))
    }

    /// Queues `over` for the UAV when the scenario allows it.
    fn relay(&mut self, over: Override) -> MavResult {
        if let Err(e) = check::operator_override(&self.sc, &over) {
            self.drops.drop(hhma_rehearsal::intake::cause(&e), "udp", e);
            return MavResult::MAV_RESULT_DENIED;
        }
        self.pending.insert(
            over.formation,
            Pending {
                over,
                since: self.last_tick,
            },
        );
        self.relay.push(over);
        MavResult::MAV_RESULT_ACCEPTED
    }

    /// `msg` as a MAVLink 2 frame from system `id`, with its next sequence
    /// number.
    fn frame(&mut self, id: u8, msg: &MavMessage) -> Vec<u8> {
        let s = self
            .systems
            .get_mut(&id)
            .expect("frames come from known systems");
        let header = MavHeader {
            system_id: u32::from(id),
            component_id: COMPONENT,
            sequence: s.seq,
        };
        s.seq = s.seq.wrapping_add(1);
        let mut out = Vec::with_capacity(64);
        ::mavlink::write_v2_msg_signed(&mut out, header, msg, self.signing.as_ref())
            .expect("writing into a Vec cannot fail");
        out
    }
}

/// Every frame in a datagram the reader takes (with `signing`: only validly
/// signed ones), as a message or why its payload does not parse.
fn frames_of(
    bytes: &[u8],
    signing: Option<&SigningData>,
) -> Vec<Result<MavMessage, ::mavlink::error::ParserError>> {
    let mut reader = MavlinkReader::new(bytes);
    let mut out = Vec::new();
    loop {
        match reader.read_any_message_signed::<MavMessage>(signing) {
            Ok((_, msg)) => out.push(Ok(msg)),
            Err(MessageReadError::Io(_)) => return out,
            Err(MessageReadError::Parse(e)) => out.push(Err(e)),
        }
    }
}

/// Whether `frame` gives latitude, longitude and an altitude from sea level
/// (the `_INT` spellings are deprecated, but ground stations still send them).
#[allow(deprecated)]
fn global(frame: MavFrame) -> bool {
    matches!(
        frame,
        MavFrame::MAV_FRAME_GLOBAL
            | MavFrame::MAV_FRAME_GLOBAL_INT
            | MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT
            | MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    )
}

/// Moves `track` to `pos` at `tick`; whether that is news. A tick before the
/// track's starts it afresh (a new episode).
fn track(track: &mut Option<Track>, tick: u64, pos: [f64; 3], dt: f64) -> bool {
    let Some(old) = track.filter(|t| t.tick <= tick) else {
        *track = Some(Track {
            tick,
            pos,
            vel: [0.0; 3],
            yaw: 0.0,
            pitch: 0.0,
        });
        return true;
    };
    if old.tick == tick {
        return false;
    }
    let span = (tick - old.tick) as f64 * dt;
    let vel = [0, 1, 2].map(|k| (pos[k] - old.pos[k]) / span);
    let ground = vel[0].hypot(vel[1]);
    let (yaw, pitch) = if vel.iter().map(|v| v * v).sum::<f64>().sqrt() > MIN_COURSE_SPEED {
        (vel[0].atan2(vel[1]), vel[2].atan2(ground))
    } else {
        (old.yaw, old.pitch)
    };
    *track = Some(Track {
        tick,
        pos,
        vel,
        yaw,
        pitch,
    });
    true
}

/// GLOBAL_POSITION_INT and ATTITUDE of a track, NED as MAVLink has it.
fn telemetry(sc: &Scenario, t: &Track) -> [MavMessage; 2] {
    let time_boot_ms = (t.tick as f64 * sc.mission.dt * 1000.0) as u32;
    let [lat, lon] = sc.geo.lat_lon([t.pos[0], t.pos[1]]);
    let mm = (t.pos[2] * 1000.0) as i32;
    let cm_s = |v: f64| (v * 100.0).clamp(i16::MIN.into(), i16::MAX.into()) as i16;
    let hdg = (t.yaw.rem_euclid(TAU).to_degrees() * 100.0) as u16 % 36_000;
    [
        MavMessage::GLOBAL_POSITION_INT(GLOBAL_POSITION_INT_DATA {
            time_boot_ms,
            lat: (lat * 1e7).round() as i32,
            lon: (lon * 1e7).round() as i32,
            alt: mm,
            relative_alt: mm,
            vx: cm_s(t.vel[1]),
            vy: cm_s(t.vel[0]),
            vz: cm_s(-t.vel[2]),
            hdg,
        }),
        MavMessage::ATTITUDE(ATTITUDE_DATA {
            time_boot_ms,
            roll: 0.0,
            pitch: t.pitch as f32,
            yaw: t.yaw as f32,
            rollspeed: 0.0,
            pitchspeed: 0.0,
            yawspeed: 0.0,
        }),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;
    use ::mavlink::dialects::common::{COMMAND_INT_DATA, COMMAND_LONG_DATA};
    use hhma_links::msg::FormationSummary;

    const UUV1: u8 = 3;

    fn sum(tick: u64, uuv1: [f32; 3], overridden: bool) -> HccSummary {
        HccSummary {
            tick,
            formations: vec![FormationSummary {
                formation: 0,
                tick,
                usv: [100.0, 100.0],
                estimate: [100.0, 100.0, -100.0, 50.0],
                uuvs: vec![uuv1, [50.0, 50.0, -50.0], [60.0, 60.0, -60.0]],
                detections: Vec::new(),
                overridden,
            }],
        }
    }

    fn decode(frames: &[Vec<u8>]) -> Vec<(u32, MavMessage)> {
        frames
            .iter()
            .map(|f| {
                let (h, m) = MavlinkReader::new(&f[..])
                    .read_any_message::<MavMessage>()
                    .unwrap();
                (h.system_id, m)
            })
            .collect()
    }

    fn from_gcs(msg: &MavMessage) -> Vec<u8> {
        signed_from_gcs(msg, None)
    }

    fn signed_from_gcs(msg: &MavMessage, key: Option<[u8; 32]>) -> Vec<u8> {
        let header = MavHeader {
            system_id: 255,
            component_id: 190,
            sequence: 0,
        };
        let signing = key.map(|k| SigningData::from_config(SigningConfig::new(k, 1, true, false)));
        let mut out = Vec::new();
        ::mavlink::write_v2_msg_signed(&mut out, header, msg, signing.as_ref()).unwrap();
        out
    }

    #[test]
    fn with_a_key_only_signed_commands_are_taken_and_every_frame_is_signed() {
        let sc = Scenario::default();
        let key = [7u8; 32];
        let mut gw = Gateway::new(sc.clone(), Some(key)).unwrap();
        let go = reposition(UUV1, sc.geo.lat_lon([20.0, 30.0]), -40.0);
        assert!(gw.datagram(&from_gcs(&go)).is_empty(), "unsigned");
        assert!(
            gw.datagram(&signed_from_gcs(&go, Some([8u8; 32])))
                .is_empty(),
            "another key"
        );
        assert_eq!(gw.log().counts().unbound, 2);
        assert!(gw.take_relay().is_empty());
        let replies = gw.datagram(&signed_from_gcs(&go, Some(key)));
        assert_eq!(gw.take_relay().len(), 1);
        // MAVLink 2's incompatibility flags (byte 2): 0x01, signed.
        let [ack] = &replies[..] else {
            panic!("{replies:?}")
        };
        assert_eq!(ack[2] & 0x01, 0x01);
        assert!(gw.heartbeats().iter().all(|f| f[2] & 0x01 == 0x01));
    }

    #[test]
    fn a_signing_key_file_is_64_hex_digits() {
        let dir = std::env::temp_dir().join(format!("hhma-key-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("key");
        std::fs::write(&file, format!("{}\n", "0a".repeat(32))).unwrap();
        assert_eq!(signing_key(&file).unwrap(), [10u8; 32]);
        for bad in ["0a".repeat(31), "zz".repeat(32), "é".repeat(32)] {
            std::fs::write(&file, bad).unwrap();
            let err = signing_key(&file).unwrap_err().to_string();
            assert!(
                err.contains("expected 64 hex digits") && err.contains("key"),
                "{err}"
            );
        }
        assert!(signing_key(&dir.join("absent"))
            .unwrap_err()
            .to_string()
            .contains("absent"));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    fn reposition(target: u8, lat_lon: [f64; 2], alt: f32) -> MavMessage {
        MavMessage::COMMAND_INT(COMMAND_INT_DATA {
            target_system: target,
            target_component: 1,
            command: MavCmd::MAV_CMD_DO_REPOSITION,
            frame: MavFrame::MAV_FRAME_GLOBAL,
            x: (lat_lon[0] * 1e7).round() as i32,
            y: (lat_lon[1] * 1e7).round() as i32,
            z: alt,
            ..Default::default()
        })
    }

    /// The result of the one COMMAND_ACK `gw` answers `msg` with.
    fn ack(gw: &mut Gateway, msg: &MavMessage) -> Option<MavResult> {
        let replies = decode(&gw.datagram(&from_gcs(msg)));
        assert!(replies.len() <= 1, "{replies:?}");
        replies
            .into_iter()
            .map(|(_, m)| match m {
                MavMessage::COMMAND_ACK(a) => a.result,
                other => panic!("{other:?}"),
            })
            .next()
    }

    #[test]
    fn positions_are_ned_in_the_geo_frame() {
        let sc = Scenario::default();
        let mut gw = Gateway::new(sc.clone(), None).unwrap();
        assert!(gw.telemetry().is_empty(), "no summary yet, no position");
        gw.summary(&sum(10, [20.0, 30.0, -40.0], false));
        gw.telemetry();
        // One tick later uuv1 has gone 1 m east and 0.5 m up.
        gw.summary(&sum(11, [21.0, 30.0, -39.5], false));
        let out = decode(&gw.telemetry());
        let [lat, lon] = sc.geo.lat_lon([21.0, 30.0]);
        let pos = out.iter().find_map(|(id, m)| match m {
            MavMessage::GLOBAL_POSITION_INT(p) if *id == u32::from(UUV1) => Some(p.clone()),
            _ => None,
        });
        let pos = pos.expect("uuv1's position");
        assert_eq!(
            (pos.lat, pos.lon),
            ((lat * 1e7).round() as i32, (lon * 1e7).round() as i32)
        );
        assert_eq!((pos.alt, pos.relative_alt), (-39_500, -39_500));
        // North 0, east 1 m/s, down -0.5 m/s; heading east.
        assert_eq!((pos.vx, pos.vy, pos.vz), (0, 100, -50));
        assert_eq!(pos.hdg, 9_000);
        assert_eq!(pos.time_boot_ms, 11_000);
        let att = out.iter().find_map(|(id, m)| match m {
            MavMessage::ATTITUDE(a) if *id == u32::from(UUV1) => Some(a.clone()),
            _ => None,
        });
        let att = att.expect("uuv1's attitude");
        assert!(
            (att.yaw - std::f32::consts::FRAC_PI_2).abs() < 1e-6,
            "{att:?}"
        );
        assert!((att.pitch - 0.5f32.atan2(1.0)).abs() < 1e-6, "{att:?}");
        // The USV and the other UUVs stood still: their course stays north.
        assert_eq!(out.len(), 8, "{out:?}");
        assert!(gw.telemetry().is_empty(), "nothing new");
    }

    #[test]
    fn a_go_to_is_an_operator_mtp_until_a_summary_shows_it() {
        let sc = Scenario::default();
        let mut gw = Gateway::new(sc.clone(), None).unwrap();
        gw.summary(&sum(5, [0.0, 0.0, -10.0], false));
        let target = sc.geo.lat_lon([20.0, 30.0]);
        assert_eq!(
            ack(&mut gw, &reposition(UUV1, target, -40.0)),
            Some(MavResult::MAV_RESULT_ACCEPTED)
        );
        let relayed = gw.take_relay();
        let [o] = relayed[..] else {
            panic!("{relayed:?}")
        };
        let OverrideAction::Mtp { uuv, point } = o.action else {
            panic!("{o:?}")
        };
        assert_eq!((o.formation, uuv), (0, VehicleId::Uuv { f: 0, i: 1 }));
        for (got, want) in point.iter().zip([20.0, 30.0, -40.0]) {
            assert!((got - want).abs() < 0.02, "{point:?}");
        }
        // The next summary cannot show it yet; the one two UAV ticks on does.
        gw.summary(&sum(6, [0.0, 0.0, -10.0], true));
        assert_eq!(gw.unacknowledged(), vec![o]);
        gw.summary(&sum(7, [1.0, 0.0, -10.0], true));
        assert!(gw.unacknowledged().is_empty());
        let resume = MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            target_system: UUV1,
            command: MavCmd::MAV_CMD_DO_PAUSE_CONTINUE,
            param1: 1.0,
            ..Default::default()
        });
        assert_eq!(ack(&mut gw, &resume), Some(MavResult::MAV_RESULT_ACCEPTED));
        assert_eq!(gw.take_relay()[0].action, OverrideAction::Clear);
        assert_eq!(gw.unacknowledged().len(), 1);
        // A new episode (its ticks start again) forgets what is unacknowledged.
        gw.summary(&sum(1, [0.0, 0.0, -10.0], false));
        assert!(gw.unacknowledged().is_empty());
    }

    #[test]
    fn bad_ground_station_input_is_counted_and_refused() {
        let sc = Scenario::default();
        let mut gw = Gateway::new(sc.clone(), None).unwrap();
        let inside = sc.geo.lat_lon([20.0, 30.0]);
        assert!(gw.datagram(b"\xfd\x09junk").is_empty());
        let mut cut = from_gcs(&reposition(UUV1, inside, -40.0));
        cut.truncate(cut.len() - 3);
        assert!(gw.datagram(&cut).is_empty());
        assert_eq!(gw.log().counts().undecodable, 2);
        // A system that is no vehicle of the run (f1/uuv1 of a one-formation
        // run, or 200): not answered, counted.
        assert_eq!(ack(&mut gw, &reposition(7, inside, -40.0)), None);
        assert_eq!(ack(&mut gw, &reposition(200, inside, -40.0)), None);
        assert_eq!(gw.log().counts().not_in_scenario, 2);
        let denied = Some(MavResult::MAV_RESULT_DENIED);
        assert_eq!(ack(&mut gw, &reposition(UUV1, inside, f32::NAN)), denied);
        assert_eq!(
            ack(&mut gw, &reposition(UUV1, inside, 10.0)),
            denied,
            "above the sea"
        );
        let far = sc.geo.lat_lon([20.0, 5_000.0]);
        assert_eq!(ack(&mut gw, &reposition(UUV1, far, -40.0)), denied);
        assert_eq!(gw.log().counts().bad_value, 3);
        // The USV takes no go-to; a command the gateway does not know is unsupported.
        let unsupported = Some(MavResult::MAV_RESULT_UNSUPPORTED);
        assert_eq!(ack(&mut gw, &reposition(2, inside, 0.0)), unsupported);
        let takeoff = MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            target_system: UUV1,
            command: MavCmd::MAV_CMD_NAV_TAKEOFF,
            ..Default::default()
        });
        assert_eq!(ack(&mut gw, &takeoff), unsupported);
        assert!(gw.take_relay().is_empty() && gw.unacknowledged().is_empty());
    }
}
