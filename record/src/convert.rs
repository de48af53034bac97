//! What the ocean saw, as recording messages: the sans-IO half of a
//! recording. A [`Converter`] takes [`Event`]s in the order a [`Tap`] got
//! them and yields, per event, the messages to log with their topic, sim time
//! (ns from the episode's start) and encoding. No file, no clock, no thread.
//!
//! [`Tap`]: hhma_agents::tap::Tap

use crate::messages::{LinkFrame, SonarDetection, WireMessage};
use foxglove::schemas::{
    Color, CubePrimitive, LinePrimitive, LocationFix, Point3, Pose, PoseInFrame, Quaternion,
    SceneEntity, SceneUpdate, SpherePrimitive, Timestamp, Vector3,
};
use foxglove::{Encode, Schema};
use hhma_agents::mission::EpisodeResult;
use hhma_agents::tap::Outcome;
use hhma_links::emulator::DropReason;
use hhma_links::msg::LinkMsg;
use hhma_links::{Link, VehicleId};
use hhma_sim::config::{GeoConfig, Scenario};
use hhma_sim::sonar::SonarConfig;
use hhma_sim::world::{Snapshot, UUVS_PER_FORMATION};
use std::collections::{BTreeMap, HashMap};
use std::sync::Arc;

/// The frame every pose and scene entity is in: the scenario's earth frame
/// (x east, y north, z up, metres from `geo`'s origin).
pub const FRAME: &str = "world";

/// Something a [`Tap`](hhma_agents::tap::Tap) saw, owned so it can travel
/// to the writer thread.
#[derive(Clone, Debug)]
pub enum Event {
    /// One tick's true state, the UAV's heading (rad, counter-clockwise from
    /// east: the snapshot has only its position) and each UUV's sonar
    /// reading κ (vehicle order).
    Tick {
        snapshot: Snapshot,
        uav_heading: f64,
        sonar: Vec<[f64; 4]>,
    },
    /// A frame whose fate is decided.
    Frame {
        link: Link,
        src: VehicleId,
        dst: VehicleId,
        sent: f64,
        bytes: usize,
        msg: LinkMsg,
        outcome: Outcome,
    },
    /// A message as it crossed the wire.
    Wire {
        time: f64,
        key: String,
        payload: Vec<u8>,
        attachment: Vec<u8>,
    },
    /// The episode's summary (digest included).
    Finished(Box<EpisodeResult>),
}

/// How a topic's messages are encoded: called once per topic, when the
/// writer first meets it.
pub type Describe = fn() -> (Option<Schema>, String);

/// A topic's name, shared by every message on it: built once per topic, not
/// once per message.
pub type Topic = Arc<str>;

/// One message to log.
#[derive(Clone, Debug)]
pub struct Message {
    pub topic: Topic,
    /// Sim time, ns from the episode's start.
    pub time: u64,
    pub describe: Describe,
    pub data: Vec<u8>,
}

fn describe<T: Encode>() -> (Option<Schema>, String) {
    (T::get_schema(), T::get_message_encoding())
}

fn describe_json() -> (Option<Schema>, String) {
    (None, "json".to_string())
}

/// Sim seconds as log-time nanoseconds (never negative).
pub fn nanos(t: f64) -> u64 {
    (t.max(0.0) * 1e9).round() as u64
}

fn encoded<T: Encode>(topic: Topic, time: u64, msg: &T) -> Message {
    let mut data = Vec::with_capacity(msg.encoded_len().unwrap_or(64));
    msg.encode(&mut data)
        .expect("a Vec grows to fit any message");
    Message {
        topic,
        time,
        describe: describe::<T>,
        data,
    }
}

fn json(topic: Topic, time: u64, value: &impl serde::Serialize) -> Message {
    Message {
        topic,
        time,
        describe: describe_json,
        data: serde_json::to_vec(value).expect("plain data serialises to JSON"),
    }
}

/// A yaw in the scenario's frame (counter-clockwise from east) as the
/// compass heading `LocationFix` wants (clockwise from north), in [0, 2π).
fn compass(yaw: f64) -> f64 {
    (std::f64::consts::FRAC_PI_2 - yaw).rem_euclid(std::f64::consts::TAU)
}

/// Turns [`Event`]s into [`Message`]s, keeping what the scene shows between
/// frames: each formation's latest estimated globe and each UUV's MTPs.
pub struct Converter {
    geo: GeoConfig,
    sonar: SonarConfig,
    region: (Vec3, Vec3),
    boxes: Vec<(Vec3, Vec3)>,
    globes: BTreeMap<u8, [f32; 4]>,
    mtps: BTreeMap<VehicleId, Vec<[f32; 3]>>,
    last_time: u64,
    topics: HashMap<(Option<VehicleId>, &'static str), Topic>,
}

type Vec3 = [f64; 3];

fn point(p: Vec3) -> Point3 {
    Point3 {
        x: p[0],
        y: p[1],
        z: p[2],
    }
}

fn vector(p: Vec3) -> Vector3 {
    Vector3 {
        x: p[0],
        y: p[1],
        z: p[2],
    }
}

fn color(r: f64, g: f64, b: f64, a: f64) -> Option<Color> {
    Some(Color { r, g, b, a })
}

/// Yaw ψ about z, then pitch θ about the body's y axis (z up: positive pitch
/// tilts the bow down, docs/architecture.md#frames-and-the-uuv).
fn orientation(yaw: f64, pitch: f64) -> Quaternion {
    let (sy, cy) = (yaw / 2.0).sin_cos();
    let (sp, cp) = (pitch / 2.0).sin_cos();
    Quaternion {
        x: -sy * sp,
        y: cy * sp,
        z: sy * cp,
        w: cy * cp,
    }
}

fn pose(p: Vec3, yaw: f64, pitch: f64) -> Pose {
    Pose {
        position: Some(vector(p)),
        orientation: Some(orientation(yaw, pitch)),
    }
}

fn stamp(time: u64) -> Option<Timestamp> {
    Some(Timestamp::new(
        (time / 1_000_000_000) as u32,
        (time % 1_000_000_000) as u32,
    ))
}

fn uuv_id(k: usize) -> VehicleId {
    VehicleId::Uuv {
        f: (k / UUVS_PER_FORMATION) as u8,
        i: (k % UUVS_PER_FORMATION) as u8 + 1,
    }
}

fn kind(msg: &LinkMsg) -> &'static str {
    match msg {
        LinkMsg::Report(_) => "report",
        LinkMsg::Mtp(_) => "mtp",
        LinkMsg::Summary(_) => "summary",
        LinkMsg::Hcc(_) => "hcc",
        LinkMsg::Override(_) => "override",
    }
}

/// The name a drop has in the episode summary's link counters.
pub fn fate_name(outcome: Outcome) -> &'static str {
    match outcome {
        Outcome::Delivered { .. } => "delivered",
        Outcome::Dropped(DropReason::Range) => "dropped_range",
        Outcome::Dropped(DropReason::Loss) => "dropped_loss",
        Outcome::Dropped(DropReason::Collision) => "dropped_collision",
        Outcome::Dropped(DropReason::HalfDuplex) => "dropped_half_duplex",
        Outcome::InFlight => "in_flight",
    }
}

fn cube(id: &str, (lo, hi): (Vec3, Vec3), c: Option<Color>, time: u64) -> SceneEntity {
    let centre = [0, 1, 2].map(|k| (lo[k] + hi[k]) / 2.0);
    let size = [0, 1, 2].map(|k| hi[k] - lo[k]);
    SceneEntity {
        timestamp: stamp(time),
        frame_id: FRAME.into(),
        id: id.into(),
        cubes: vec![CubePrimitive {
            pose: Some(pose(centre, 0.0, 0.0)),
            size: Some(vector(size)),
            color: c,
        }],
        ..Default::default()
    }
}

fn sphere(id: &str, centre: Vec3, diameter: f64, c: Option<Color>, time: u64) -> SceneEntity {
    SceneEntity {
        timestamp: stamp(time),
        frame_id: FRAME.into(),
        id: id.into(),
        spheres: vec![SpherePrimitive {
            pose: Some(pose(centre, 0.0, 0.0)),
            size: Some(vector([diameter; 3])),
            color: c,
        }],
        ..Default::default()
    }
}

fn lines(id: &str, kind: i32, points: Vec<Vec3>, c: Option<Color>, time: u64) -> SceneEntity {
    SceneEntity {
        timestamp: stamp(time),
        frame_id: FRAME.into(),
        id: id.into(),
        lines: vec![LinePrimitive {
            r#type: kind,
            pose: Some(pose([0.0; 3], 0.0, 0.0)),
            thickness: 0.5,
            points: points.into_iter().map(point).collect(),
            color: c,
            ..Default::default()
        }],
        ..Default::default()
    }
}

const LINE_STRIP: i32 = 0;
const LINE_LIST: i32 = 2;

impl Converter {
    pub fn new(sc: &Scenario) -> Self {
        let (lo, hi) = sc.target_box();
        Converter {
            geo: sc.geo.clone(),
            sonar: sc.sonar.clone(),
            region: (lo.into(), hi.into()),
            boxes: (0..sc.formations.len())
                .map(|f| {
                    let (lo, hi) = sc.uuv_box(f);
                    (lo.into(), hi.into())
                })
                .collect(),
            globes: BTreeMap::new(),
            mtps: BTreeMap::new(),
            last_time: 0,
            topics: HashMap::new(),
        }
    }

    /// Vehicle `v`'s topic `what` (`/f0/uuv1/pose`), or with no vehicle the
    /// topic `what` itself (`/scene`).
    fn topic(&mut self, v: Option<VehicleId>, what: &'static str) -> Topic {
        self.topics
            .entry((v, what))
            .or_insert_with(|| match v {
                Some(v) => format!("/{v}/{what}").into(),
                None => what.into(),
            })
            .clone()
    }

    /// The messages `event` stands for, appended to `out`.
    pub fn convert(&mut self, event: Event, out: &mut Vec<Message>) {
        match event {
            Event::Tick {
                snapshot,
                uav_heading,
                sonar,
            } => self.tick(&snapshot, uav_heading, &sonar, out),
            Event::Frame {
                link,
                src,
                dst,
                sent,
                bytes,
                msg,
                outcome,
            } => {
                let (time, delay) = match outcome {
                    Outcome::Delivered { at } => (at, at - sent),
                    Outcome::Dropped(_) | Outcome::InFlight => (sent, 0.0),
                };
                let time = nanos(time);
                out.push(encoded(
                    self.topic(None, "/links/frames"),
                    time,
                    &LinkFrame {
                        link: link.as_str().into(),
                        src: src.to_string(),
                        dst: dst.to_string(),
                        kind: kind(&msg).into(),
                        sent,
                        bytes: bytes as u64,
                        fate: fate_name(outcome).into(),
                        delay,
                    },
                ));
                self.frame((src, dst), msg, outcome, time, out);
            }
            Event::Wire {
                time,
                key,
                payload,
                attachment,
            } => out.push(encoded(
                self.topic(None, "/wire"),
                nanos(time),
                &WireMessage {
                    key,
                    payload: payload.into(),
                    attachment: attachment.into(),
                },
            )),
            Event::Finished(result) => {
                out.push(json(self.topic(None, "/episode"), self.last_time, &*result))
            }
        }
    }

    /// What a frame says, as the scene and the HCC channels show it: a
    /// formation's globe and a UUV's MTPs as sent, a UUV's report as its USV
    /// heard it, summaries and overrides as the RF link delivered them.
    fn frame(
        &mut self,
        (src, dst): (VehicleId, VehicleId),
        msg: LinkMsg,
        outcome: Outcome,
        time: u64,
        out: &mut Vec<Message>,
    ) {
        let delivered = matches!(outcome, Outcome::Delivered { .. });
        match msg {
            LinkMsg::Summary(s) => {
                self.globes.insert(s.formation, s.estimate);
                if delivered {
                    out.push(json(self.topic(None, "/hcc/summary"), time, &s));
                }
            }
            LinkMsg::Mtp(m) => {
                // The plan as the USV made it, whether or not the UUV heard it.
                self.mtps.insert(dst, m.waypoints);
            }
            LinkMsg::Report(r) if delivered => {
                let p = [r.pose[0], r.pose[1], r.pose[2]].map(f64::from);
                out.push(encoded(
                    self.topic(Some(src), "pose/reported"),
                    time,
                    &PoseInFrame {
                        timestamp: stamp(time),
                        frame_id: FRAME.into(),
                        pose: Some(pose(p, r.pose[4].into(), r.pose[3].into())),
                    },
                ));
            }
            LinkMsg::Override(o) if delivered => {
                out.push(json(self.topic(None, "/hcc/override"), time, &o))
            }
            _ => {}
        }
    }

    fn tick(
        &mut self,
        snap: &Snapshot,
        uav_heading: f64,
        sonar: &[[f64; 4]],
        out: &mut Vec<Message>,
    ) {
        let time = nanos(snap.time);
        self.last_time = time;
        let mut vehicles: Vec<(VehicleId, Vec3, f64, f64)> =
            vec![(VehicleId::Uav, snap.uav, uav_heading, 0.0)];
        for (f, usv) in snap.usvs.iter().enumerate() {
            vehicles.push((
                VehicleId::Usv { f: f as u8 },
                [usv[0], usv[1], 0.0],
                usv[2],
                0.0,
            ));
        }
        for (k, u) in snap.uuvs.iter().enumerate() {
            let p = u.pose;
            vehicles.push((uuv_id(k), [p[0], p[1], p[2]], p[4], p[3]));
        }
        let mut scene = vec![
            cube("region", self.region, color(1.0, 0.6, 0.0, 0.15), time),
            sphere("target", snap.target, 4.0, color(1.0, 0.0, 0.0, 1.0), time),
        ];
        for (f, b) in self.boxes.iter().enumerate() {
            scene.push(cube(
                &format!("f{f}/box"),
                *b,
                color(0.3, 0.5, 1.0, 0.05),
                time,
            ));
        }
        for (&f, g) in &self.globes {
            let centre = [g[0], g[1], g[2]].map(f64::from);
            let d = 2.0 * f64::from(g[3]);
            scene.push(sphere(
                &format!("f{f}/globe"),
                centre,
                d,
                color(0.0, 1.0, 0.5, 0.2),
                time,
            ));
        }
        for (v, p, yaw, pitch) in &vehicles {
            out.push(encoded(
                self.topic(Some(*v), "pose"),
                time,
                &PoseInFrame {
                    timestamp: stamp(time),
                    frame_id: FRAME.into(),
                    pose: Some(pose(*p, *yaw, *pitch)),
                },
            ));
            let [latitude, longitude] = self.geo.lat_lon([p[0], p[1]]);
            out.push(encoded(
                self.topic(Some(*v), "fix"),
                time,
                &LocationFix {
                    timestamp: stamp(time),
                    frame_id: FRAME.into(),
                    latitude,
                    longitude,
                    altitude: p[2],
                    heading: Some(compass(*yaw)),
                    ..Default::default()
                },
            ));
            if matches!(v, VehicleId::Uuv { .. }) {
                scene.push(lines(
                    &format!("{v}/sonar"),
                    LINE_LIST,
                    self.cone(*p, *yaw, *pitch),
                    color(0.2, 0.8, 1.0, 0.6),
                    time,
                ));
            }
        }
        for (v, wps) in &self.mtps {
            let pos = vehicles.iter().find(|x| x.0 == *v).map(|x| x.1);
            let pts = pos
                .into_iter()
                .chain(wps.iter().map(|w| w.map(f64::from)))
                .collect();
            scene.push(lines(
                &format!("{v}/mtp"),
                LINE_STRIP,
                pts,
                color(1.0, 1.0, 0.0, 0.9),
                time,
            ));
        }
        out.push(encoded(
            self.topic(None, "/scene"),
            time,
            &SceneUpdate {
                entities: scene,
                ..Default::default()
            },
        ));
        for (k, kappa) in sonar.iter().enumerate() {
            if kappa[0] > 0.5 {
                let d = [1, 2, 3].map(|j| kappa[j] - snap.target[j - 1]);
                out.push(encoded(
                    self.topic(None, "/sonar/detections"),
                    time,
                    &SonarDetection {
                        uuv: uuv_id(k).to_string(),
                        x: kappa[1],
                        y: kappa[2],
                        z: kappa[3],
                        error: (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt(),
                    },
                ));
            }
        }
    }

    /// The FLS sector's outline (Eq. 4: |A| ≤ θ_H, |E| ≤ θ_V, R ≤ R_max) as
    /// line segments: from the sonar to its four far corners, and the far
    /// rectangle between them.
    fn cone(&self, p: Vec3, yaw: f64, pitch: f64) -> Vec<Vec3> {
        let s = &self.sonar;
        let (sy, cy) = yaw.sin_cos();
        let (sp, cp) = pitch.sin_cos();
        // Body (ahead, left, up) to earth: pitch about y (bow down for θ > 0), then yaw.
        let earth = |b: Vec3| {
            let (x, z) = (b[0] * cp + b[2] * sp, -b[0] * sp + b[2] * cp);
            [
                p[0] + x * cy - b[1] * sy,
                p[1] + x * sy + b[1] * cy,
                p[2] + z,
            ]
        };
        let origin = earth([s.offset, 0.0, 0.0]);
        let corner = |a: f64, e: f64| {
            earth([
                s.offset + s.range * e.cos() * a.cos(),
                s.range * e.cos() * a.sin(),
                s.range * e.sin(),
            ])
        };
        let (h, v) = (s.half_azimuth, s.half_elevation);
        let c = [corner(h, v), corner(-h, v), corner(-h, -v), corner(h, -v)];
        let mut pts = Vec::with_capacity(16);
        for k in 0..4 {
            pts.extend([origin, c[k], c[k], c[(k + 1) % 4]]);
        }
        pts
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Rotates `v` by the unit quaternion `q`.
    fn rotate(q: &Quaternion, v: Vec3) -> Vec3 {
        let (w, x, y, z) = (q.w, q.x, q.y, q.z);
        let m = [
            [
                1.0 - 2.0 * (y * y + z * z),
                2.0 * (x * y - w * z),
                2.0 * (x * z + w * y),
            ],
            [
                2.0 * (x * y + w * z),
                1.0 - 2.0 * (x * x + z * z),
                2.0 * (y * z - w * x),
            ],
            [
                2.0 * (x * z - w * y),
                2.0 * (y * z + w * x),
                1.0 - 2.0 * (x * x + y * y),
            ],
        ];
        [0, 1, 2].map(|r| m[r][0] * v[0] + m[r][1] * v[1] + m[r][2] * v[2])
    }

    /// The pose's orientation and the sonar sector drawn around it agree on
    /// where the bow points: ahead along ψ, down for positive pitch.
    #[test]
    fn pose_orientation_and_sonar_sector_share_the_bow() {
        let conv = Converter::new(&Scenario::default());
        for (yaw, pitch) in [(0.0, 0.0), (1.0, 0.3), (-2.5, -0.6), (3.0, 0.7)] {
            let bow = rotate(&orientation(yaw, pitch), [1.0, 0.0, 0.0]);
            let expect = [
                yaw.cos() * pitch.cos(),
                yaw.sin() * pitch.cos(),
                -pitch.sin(),
            ];
            for k in 0..3 {
                assert!((bow[k] - expect[k]).abs() < 1e-12, "{yaw} {pitch}: {bow:?}");
            }
            // The sector's corners straddle the bow symmetrically: their mean
            // direction from the sonar is the bow.
            let pts = conv.cone([10.0, 20.0, -30.0], yaw, pitch);
            let origin = pts[0];
            let mean = [0, 1, 2].map(|k| (0..4).map(|c| pts[4 * c + 1][k]).sum::<f64>() / 4.0);
            let dir = [0, 1, 2].map(|k| mean[k] - origin[k]);
            let n = (dir[0] * dir[0] + dir[1] * dir[1] + dir[2] * dir[2]).sqrt();
            for k in 0..3 {
                assert!((dir[k] / n - bow[k]).abs() < 1e-9, "{yaw} {pitch}: {dir:?}");
            }
        }
    }

    /// East is a compass heading of 90°, north 0°, and a yaw past ±π
    /// still lands in [0, 2π).
    #[test]
    fn compass_heading_is_clockwise_from_north() {
        use std::f64::consts::{FRAC_PI_2, PI};
        for (yaw, heading) in [
            (0.0, FRAC_PI_2),
            (FRAC_PI_2, 0.0),
            (PI, 3.0 * FRAC_PI_2),
            (-FRAC_PI_2, PI),
        ] {
            assert!(
                (compass(yaw) - heading).abs() < 1e-12,
                "{yaw}: {}",
                compass(yaw)
            );
        }
        assert!((0.0..std::f64::consts::TAU).contains(&compass(7.0)));
    }

    /// A local offset lands that far from the origin on the globe
    /// (haversine, mean Earth radius: within 0.5 % at a few hundred metres).
    #[test]
    fn lat_lon_puts_a_local_offset_at_its_distance() {
        let geo = GeoConfig::default();
        let [lat, lon] = geo.lat_lon([300.0, 400.0]);
        let (p1, p2) = (geo.latitude.to_radians(), lat.to_radians());
        let (dp, dl) = (p2 - p1, (lon - geo.longitude).to_radians());
        let a = (dp / 2.0).sin().powi(2) + p1.cos() * p2.cos() * (dl / 2.0).sin().powi(2);
        let d = 2.0 * 6_371_008.8 * a.sqrt().asin();
        assert!((d - 500.0).abs() < 2.5, "{d} m");
        assert!(lat > geo.latitude && lon > geo.longitude, "north-east");
    }
}
