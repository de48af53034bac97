//! When an acoustic modem may put a frame on air: the MAC schedule the
//! emulator applies, and the vehicle computer's view of its own modem, built
//! from the same schedule so a computer never queues frames its modem cannot
//! send (docs/architecture.md#links-and-the-frame-emulator).

use crate::acoustic;
use crate::channel::Channel;
use crate::config::{AcousticConfig, Mac};
use crate::msg::{LinkMsg, MtpCommand, UuvReport, MAX_WAYPOINTS};
use crate::{wire, VehicleId};

/// TDMA slots per formation cycle: the USV's, then one per UUV.
pub const SLOTS_PER_FORMATION: u64 = 4;

/// The start-time rule of `links.acoustic.mac`.
#[derive(Clone, Debug, PartialEq)]
pub struct Schedule {
    mac: Mac,
    slot: f64,
    backoff: f64,
}

impl Schedule {
    pub fn new(cfg: &AcousticConfig) -> Self {
        Schedule {
            mac: cfg.mac,
            slot: if cfg.slot > 0.0 {
                cfg.slot
            } else {
                auto_slot(cfg)
            },
            backoff: cfg.backoff,
        }
    }

    /// The TDMA slot length in use (s): `slot`, or the automatic one.
    pub fn slot(&self) -> f64 {
        self.slot
    }

    /// The earliest time ≥ `t` at which `v` may start a frame lasting
    /// `airtime` s, before any ALOHA backoff. Under TDMA that is inside `v`'s
    /// own slot with the frame ending by the slot's end; a frame longer than a
    /// slot starts at a slot's start and overruns it.
    pub fn start(&self, v: VehicleId, t: f64, airtime: f64) -> f64 {
        if self.mac != Mac::Tdma {
            return t;
        }
        let cycle = self.slot * SLOTS_PER_FORMATION as f64;
        let offset = slot_of(v) as f64 * self.slot;
        let mut k = ((t - offset) / cycle).floor();
        loop {
            let open = k * cycle + offset;
            let s = t.max(open);
            let fits = if airtime <= self.slot {
                s + airtime <= open + self.slot
            } else {
                s == open
            };
            if fits {
                return s;
            }
            // The next window opens after t, so it always fits: two rounds at most.
            k += 1.0;
        }
    }

    /// The longest ALOHA backoff (s); 0 under the other MACs.
    pub fn max_backoff(&self) -> f64 {
        match self.mac {
            Mac::Aloha => self.backoff,
            Mac::None | Mac::Tdma => 0.0,
        }
    }
}

/// `slot = 0`: the airtime of the largest acoustic frame (a full MTP or a
/// report, whichever is longer) plus the sound's travel over `d_max` (when
/// finite), so every frame fits its slot and lands before the next one opens.
fn auto_slot(cfg: &AcousticConfig) -> f64 {
    let usv = VehicleId::Usv { f: u8::MAX };
    let mtp = LinkMsg::Mtp(MtpCommand {
        seq: u32::MAX,
        waypoints: vec![[f32::MAX; 3]; MAX_WAYPOINTS],
    });
    let report = LinkMsg::Report(UuvReport {
        tick: u64::MAX,
        pose: [f32::MAX; 5],
        vel: [f32::MAX; 5],
        kappa: [f32::MAX; 4],
    });
    let bytes = [(usv, mtp), (VehicleId::Uuv { f: u8::MAX, i: 3 }, report)]
        .iter()
        .map(|(v, m)| wire::encode_link(u64::MAX, *v, m).len())
        .max()
        .unwrap_or(0);
    let travel = if cfg.d_max.is_finite() {
        cfg.d_max / cfg.sound_speed
    } else {
        0.0
    };
    acoustic::channel(cfg).airtime(bytes) + travel
}

/// A vehicle's TDMA slot: the USV slot 0, UUV i slot i.
fn slot_of(v: VehicleId) -> u64 {
    match v {
        VehicleId::Uav | VehicleId::Usv { .. } => 0,
        VehicleId::Uuv { i, .. } => i as u64 % SLOTS_PER_FORMATION,
    }
}

/// A vehicle computer's own acoustic modem: it sends a frame only when the
/// modem is idle and the frame would go on air before the computer's next
/// tick, so reports stay fresh instead of piling up behind a slow modem. It
/// books the worst case (the longest ALOHA backoff), so the emulator's modem is
/// never busier than the computer believes. Without `half_duplex` it always sends.
#[derive(Clone, Debug)]
pub struct Modem {
    id: VehicleId,
    schedule: Schedule,
    channel: Channel,
    half_duplex: bool,
    busy_until: f64,
}

impl Modem {
    pub fn new(cfg: &AcousticConfig, id: VehicleId) -> Self {
        Modem {
            id,
            schedule: Schedule::new(cfg),
            channel: acoustic::channel(cfg),
            half_duplex: cfg.half_duplex,
            busy_until: f64::NEG_INFINITY,
        }
    }

    /// Whether to send a frame of `bytes()` bytes at `now` (the next tick is at
    /// `next`); if so the modem is booked for it. `bytes` is only evaluated when
    /// the modem is modelled.
    pub fn try_send(&mut self, now: f64, next: f64, bytes: impl FnOnce() -> usize) -> bool {
        if !self.half_duplex {
            return true;
        }
        if self.busy_until > now {
            return false;
        }
        let airtime = self.channel.airtime(bytes());
        let start = self.schedule.start(self.id, now, airtime);
        if start >= next {
            return false;
        }
        self.busy_until = start + self.schedule.max_backoff() + airtime;
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const UUV2: VehicleId = VehicleId::Uuv { f: 0, i: 2 };
    const USV: VehicleId = VehicleId::Usv { f: 0 };

    fn tdma(slot: f64) -> AcousticConfig {
        AcousticConfig {
            half_duplex: true,
            mac: Mac::Tdma,
            slot,
            bitrate: 80.0,
            ..AcousticConfig::default()
        }
    }

    /// Slots of 10 s, a cycle of 40 s: UUV 2 owns [20, 30) + 40k.
    #[test]
    fn tdma_starts_inside_the_own_slot() {
        let s = Schedule::new(&tdma(10.0));
        assert_eq!(s.start(UUV2, 0.0, 6.8), 20.0);
        assert_eq!(s.start(UUV2, 21.0, 6.8), 21.0);
        // 24 + 6.8 > 30: wait for the next cycle's slot.
        assert_eq!(s.start(UUV2, 24.0, 6.8), 60.0);
        assert_eq!(s.start(USV, 35.0, 6.8), 40.0);
        // Longer than a slot: at a slot's start.
        assert_eq!(s.start(UUV2, 20.5, 12.0), 60.0);
        let none = Schedule::new(&AcousticConfig::default());
        assert_eq!(none.start(UUV2, 24.0, 6.8), 24.0);
    }

    /// `slot = 0`: the longest frame is a report at its largest (3 header
    /// bytes, envelope tick 10, sender 3, body and message tags 2, the report's
    /// tick 10, 14 f32 = 56: 84 bytes; a full MTP is 71), 8.4 s at 80 bit/s,
    /// plus 300 m / 1500 m/s = 0.2 s of travel.
    #[test]
    fn the_automatic_slot_fits_the_longest_frame() {
        let a = AcousticConfig {
            slot: 0.0,
            sound_speed: 1500.0,
            d_max: 300.0,
            ..tdma(0.0)
        };
        let s = Schedule::new(&a);
        assert!(
            (s.slot() - (8.0 * 84.0 / 80.0 + 0.2)).abs() < 1e-9,
            "{}",
            s.slot()
        );
    }

    /// 80 bit/s, a 68-byte frame: 6.8 s on air. Ticks of 1 s.
    #[test]
    fn the_computer_sends_when_idle_and_its_slot_is_near() {
        let mut m = Modem::new(&tdma(10.0), UUV2);
        let sent: Vec<u32> = (0..100)
            .filter(|&t| m.try_send(t as f64, t as f64 + 1.0, || 68))
            .collect();
        // At each slot's opening tick; later ticks of the slot find the modem busy
        // or the frame no longer fitting before the slot ends.
        assert_eq!(sent, [20, 60]);
        let mut free = Modem::new(&AcousticConfig::default(), UUV2);
        assert!((0..10).all(|t| free.try_send(t as f64, t as f64 + 1.0, || unreachable!())));
    }
}
