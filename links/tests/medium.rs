//! The shared acoustic medium on hand-built timelines: every expected fate is
//! worked out in the test from the geometry and the airtime.

use hhma_links::config::{AcousticModel, Fading, Mac, PhysicalConfig};
use hhma_links::mac::Modem;
use hhma_links::{AcousticConfig, Fate, Frame, FrameEmulator, Link, LinkConfig, VehicleId};

const USV: VehicleId = VehicleId::Usv { f: 0 };
const UUV1: VehicleId = VehicleId::Uuv { f: 0, i: 1 };
const UUV2: VehicleId = VehicleId::Uuv { f: 0, i: 2 };
const UUV3: VehicleId = VehicleId::Uuv { f: 0, i: 3 };

/// Sound at 1500 m/s, an 80 bit/s modem without preamble: a 68-byte frame is
/// 8·68/80 = 6.8 s on air; 150 m of water delay it by 0.1 s.
fn slow(interference_range: f64) -> AcousticConfig {
    AcousticConfig {
        sound_speed: 1500.0,
        bitrate: 80.0,
        half_duplex: true,
        interference_range,
        ..AcousticConfig::default()
    }
}

fn emulator(a: AcousticConfig, seed: u64) -> FrameEmulator {
    let cfg = LinkConfig {
        acoustic: a,
        ..LinkConfig::default()
    };
    cfg.validate().unwrap();
    FrameEmulator::new(&cfg, seed)
}

/// Positions: the USV at the origin, UUV 1 150 m east, UUV 2 150 m west,
/// UUV 3 150 m north (UUV 1–UUV 2 300 m apart, UUV 1–UUV 3 212.1 m).
fn pos(v: VehicleId) -> [f64; 3] {
    match v {
        UUV1 => [150.0, 0.0, 0.0],
        UUV2 => [-150.0, 0.0, 0.0],
        UUV3 => [0.0, 150.0, 0.0],
        _ => [0.0; 3],
    }
}

fn frame(src: VehicleId, dst: VehicleId, t: f64, bytes: usize) -> Frame {
    Frame {
        link: Link::Acoustic,
        src,
        dst,
        send_time: t,
        src_pos: pos(src),
        dst_pos: pos(dst),
        payload: vec![7; bytes],
    }
}

/// Submits every frame, then collects which arrived and which the medium
/// spoilt (by submit order).
fn run(emu: &mut FrameEmulator, frames: Vec<Frame>) -> (Vec<Fate>, Vec<u64>, Vec<u64>) {
    let fates = frames.into_iter().map(|f| emu.submit(f)).collect();
    let arrived = emu.due(f64::INFINITY).iter().map(|d| d.seq).collect();
    let late = emu
        .take_late_drops()
        .into_iter()
        .map(|(seq, _)| seq)
        .collect();
    (fates, arrived, late)
}

/// UUV 1 sends at 0 s, UUV 2 at 0.01 s, both to the USV. At the USV the first
/// arrives over [0.1, 6.9] s and the second over [0.11, 6.91] s: they overlap,
/// each sender is 150 m (within 1000 m) from the USV, so both are lost.
#[test]
fn two_reports_ten_ms_apart_collide_at_80_bps() {
    let mut emu = emulator(slow(1000.0), 1);
    let (fates, arrived, late) = run(
        &mut emu,
        vec![frame(UUV1, USV, 0.0, 68), frame(UUV2, USV, 0.01, 68)],
    );
    assert_eq!(fates[0], Fate::Delivered { at: 0.1 + 6.8 }, "scheduled");
    assert!(arrived.is_empty());
    assert_eq!(late, [0, 1]);
    let r = emu.stats().acoustic.report();
    assert_eq!(
        (r.sent, r.delivered, r.dropped_collision, r.in_flight),
        (2, 0, 2, 0)
    );
    // UUV 2 again at 7.0 s arrives over [7.1, 13.9] s, after the first frame
    // ended there (6.9 s) and after its own first one (6.91 s): delivered.
    let (_, arrived, _) = run(&mut emu, vec![frame(UUV2, USV, 7.0, 68)]);
    assert_eq!(arrived, [2]);
}

/// UUV 1's report reaches the USV over [0.1, 6.9] s; the USV starts a 6.8 s
/// waypoint frame to UUV 2 at 3 s, so its half-duplex modem is deaf over
/// [3, 9.8] s and the report is lost (`half_duplex`). The waypoints reach
/// UUV 2 over [3.1, 9.9] s; UUV 1's transmission is 300 m from UUV 2, beyond
/// the 200 m interference range, so they arrive.
#[test]
fn a_report_arriving_while_the_usv_transmits_is_lost_to_half_duplex() {
    let mut emu = emulator(slow(200.0), 2);
    let (_, arrived, late) = run(
        &mut emu,
        vec![frame(UUV1, USV, 0.0, 68), frame(USV, UUV2, 3.0, 68)],
    );
    assert_eq!((arrived, late), (vec![1], vec![0]));
    let r = emu.stats().acoustic.report();
    assert_eq!(
        (r.dropped_half_duplex, r.dropped_collision, r.delivered),
        (1, 0, 1)
    );
}

/// The USV queues two 6.8 s frames at 0 s: the second goes on air when the
/// first ends (6.8 s), so it arrives at UUV 2 at 6.8 + 0.1 + 6.8 = 13.7 s.
#[test]
fn a_half_duplex_modem_sends_one_frame_at_a_time() {
    let mut emu = emulator(slow(0.0), 3);
    let fates = [UUV1, UUV2].map(|dst| emu.submit(frame(USV, dst, 0.0, 68)));
    assert_eq!(
        fates,
        [
            Fate::Delivered { at: 0.1 + 6.8 },
            Fate::Delivered {
                at: 6.8 + (0.1 + 6.8)
            }
        ]
    );
}

/// TDMA, 10 s slots (cycle 40 s), every vehicle's computer gating its sends
/// through its [`Modem`] at 1 s ticks for 400 s: each 6.8 s frame fits its slot,
/// so nothing collides and nobody is deaf when a frame arrives. The same
/// traffic without a MAC (every modem sends whenever it is idle) collides.
#[test]
fn tdma_slots_longer_than_the_airtime_never_collide() {
    let traffic = |mac: Mac| {
        let a = AcousticConfig {
            mac,
            slot: 10.0,
            ..slow(1000.0)
        };
        let mut emu = emulator(a.clone(), 4);
        let mut modems = [USV, UUV1, UUV2, UUV3].map(|v| (v, Modem::new(&a, v)));
        for t in 0..400 {
            let now = t as f64;
            emu.due(now);
            for (v, modem) in &mut modems {
                let dst = if *v == USV { UUV1 } else { USV };
                if modem.try_send(now, now + 1.0, || 68) {
                    emu.submit(frame(*v, dst, now, 68));
                }
            }
        }
        emu.due(f64::INFINITY);
        emu.stats().acoustic.report()
    };
    let tdma = traffic(Mac::Tdma);
    // 400 s hold 10 cycles: one frame per vehicle per cycle.
    assert_eq!(tdma.sent, 40);
    assert_eq!((tdma.dropped_collision, tdma.dropped_half_duplex), (0, 0));
    assert_eq!(tdma.delivered, 40);
    let none = traffic(Mac::None);
    assert!(
        none.dropped_collision + none.dropped_half_duplex > 30,
        "{none:?}"
    );
}

/// Physical model with capture at 10 dB: a report from 50 m and one from 2 km
/// overlap at the USV. The near one's SNR exceeds the far one's by the
/// difference in transmission loss, 15·log10(2000/50) + 1.19·(2000 − 50)/1000
/// = 24.0 + 2.3 ≈ 26 dB, so it captures the receiver; the far one's SINR is
/// about −26 dB: lost.
#[test]
fn the_stronger_frame_captures_the_receiver() {
    let a = AcousticConfig {
        model: AcousticModel::Physical,
        capture_db: 10.0,
        physical: PhysicalConfig {
            carrier_khz: 10.0,
            ..PhysicalConfig::default()
        },
        ..slow(5000.0)
    };
    let mut emu = emulator(a, 5);
    let mut near = frame(UUV1, USV, 0.0, 68);
    near.src_pos = [50.0, 0.0, 0.0];
    let mut far = frame(UUV2, USV, 0.0, 68);
    far.src_pos = [-2000.0, 0.0, 0.0];
    let (_, arrived, late) = run(&mut emu, vec![near, far]);
    assert_eq!((arrived, late), (vec![0], vec![1]));
}

/// Everything on (ALOHA, half-duplex, collisions, capture, Rician fading,
/// loss and jitter): the same seed gives the same fates, another seed others.
#[test]
fn every_feature_on_is_deterministic() {
    let a = AcousticConfig {
        model: AcousticModel::Physical,
        capture_db: 6.0,
        mac: Mac::Aloha,
        backoff: 3.0,
        fading: Fading::Rician,
        rician_k: 2.0,
        loss: 0.1,
        jitter: 0.2,
        physical: PhysicalConfig {
            source_level: 120.0,
            ..PhysicalConfig::default()
        },
        ..slow(1000.0)
    };
    let go = |seed: u64| {
        let mut emu = emulator(a.clone(), seed);
        let mut log = Vec::new();
        for t in 0..300 {
            log.extend(
                emu.due(t as f64)
                    .iter()
                    .map(|d| format!("{}@{}", d.seq, d.at)),
            );
            for (k, v) in [UUV1, UUV2, UUV3].into_iter().enumerate() {
                if (t + k) % 9 == 0 {
                    log.push(format!("{:?}", emu.submit(frame(v, USV, t as f64, 40))));
                }
            }
        }
        let r = emu.stats().acoustic.report();
        assert!(
            r.dropped_collision > 0 && r.dropped_loss > 0 && r.delivered > 0,
            "{r:?}"
        );
        log.push(format!("{r:?}"));
        log
    };
    assert_eq!(go(8), go(8));
    assert_ne!(go(8), go(9));
}
