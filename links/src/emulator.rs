//! The frame emulator: decides every link frame's fate (delivered at t, or dropped
//! for range / loss / half-duplex / collision) and holds delivered frames until
//! their arrival time.
//!
//! It is sans-IO (docs/architecture.md#the-tick): the in-process mission loop and the Zenoh sim
//! node both feed it frames with sim-time stamps and true positions, and ask it for
//! what is due. Determinism (docs/architecture.md#determinism): each (link, sender) pair draws from its
//! own named stream `rng::stream(seed, "link/acoustic" | "link/rf", sender)`, and every
//! frame takes exactly two draws from it (loss, then jitter) whatever its fate. So
//! frame n of a sender always sees the same numbers, independent of other senders,
//! of arrival order and of the config: sweeping `loss` reuses the same uniforms
//! (common random numbers), which keeps sweep curves smooth. Fading and the ALOHA
//! backoff draw from their own streams (`link/acoustic/fading`, `link/acoustic/mac`)
//! only when they are on, so turning them on leaves every other draw in place.
//!
//! **The shared acoustic medium** (`half_duplex`, `interference_range`): a frame
//! goes on air when its sender's modem and MAC let it, occupies the channel for
//! its airtime and reaches its receiver over [start + d/c, start + d/c + airtime].
//! Whether another frame overlaps it there is only known once every frame that
//! could has been submitted, so on a shared medium a frame that passes the range
//! gate and the loss draw is scheduled, and decided when it falls due: lost to
//! `half_duplex` if its receiver was transmitting meanwhile, to `collision` if a
//! frame from a third vehicle within `interference_range` of the receiver
//! overlapped it (unless it captures the receiver: SINR ≥ `capture_db`).

use crate::channel::Channel;
use crate::config::{AcousticConfig, Fading, LinkConfig, Mac};
use crate::mac::Schedule;
use crate::rng::{self, Stream};
use crate::{acoustic, fading, rf, VehicleId};
use rand::Rng;
use serde::{Deserialize, Serialize, Serializer};
use std::cmp::{Ordering, Reverse};
use std::collections::{BinaryHeap, HashMap};

/// Which emulated channel a frame crosses.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub enum Link {
    /// UUV ↔ USV.
    Acoustic,
    /// USV ↔ UAV, UAV ↔ HCC.
    Rf,
}

impl Link {
    /// Name used in key expressions and as the RNG stream suffix.
    pub fn as_str(self) -> &'static str {
        match self {
            Link::Acoustic => "acoustic",
            Link::Rf => "rf",
        }
    }

    fn stream_name(self) -> &'static str {
        match self {
            Link::Acoustic => "link/acoustic",
            Link::Rf => "link/rf",
        }
    }
}

/// One frame from one sender to one receiver (the caller fans broadcasts out), with
/// the true positions at send time, which only the sim knows
/// (docs/architecture.md#links-and-the-frame-emulator).
#[derive(Clone, Debug, PartialEq)]
pub struct Frame {
    pub link: Link,
    /// The transmitting vehicle (for a relayed message, the relay); its stream decides.
    pub src: VehicleId,
    /// Receiver whose position gates and delays this copy of the frame.
    pub dst: VehicleId,
    /// Sim time (s) at which the first bit leaves the sender.
    pub send_time: f64,
    /// Earth-frame positions (m) of sender and receiver at `send_time`; the receiver
    /// is taken as still for the frame's flight (vehicles move ≤ 2 m/s, sound 1500).
    pub src_pos: [f64; 3],
    pub dst_pos: [f64; 3],
    /// The encoded envelope (see `wire`); its length sets the serialisation time.
    pub payload: Vec<u8>,
}

impl Frame {
    /// Sender–receiver distance (m).
    pub fn distance(&self) -> f64 {
        dist(&self.src_pos, &self.dst_pos)
    }
}

/// Why a frame was not delivered.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum DropReason {
    /// Sender and receiver farther apart than the link's range gate.
    Range,
    /// Lost to the channel (Bernoulli loss or physical packet error).
    Loss,
    /// Overlapped, at the receiver, a frame from another vehicle within the
    /// interference range.
    Collision,
    /// Arrived while the receiver's half-duplex modem was transmitting.
    HalfDuplex,
}

/// A frame's fate as [`FrameEmulator::submit`] decides it.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum Fate {
    /// Arrives at sim time `at` (s). On a shared acoustic medium this is the
    /// schedule: the frame may still be lost when it falls due (see the module docs).
    Delivered {
        at: f64,
    },
    Dropped(DropReason),
}

/// A frame whose arrival time has come.
#[derive(Clone, Debug, PartialEq)]
pub struct Delivery {
    pub frame: Frame,
    /// The frame's place in submit order (0 for the first frame submitted):
    /// the submitter's handle on what it attached to the frame.
    pub seq: u64,
    /// Arrival sim time (s); `at ≥ frame.send_time`.
    pub at: f64,
}

/// Bounded-memory delay distribution: log-spaced bins growing by 1 % from 0.1 ms to
/// 10⁴ s (1853 counters), plus exact count, sum and maximum. The p99 reported is
/// the upper edge of the bin holding the 99th percentile, capped at the maximum
/// seen: never below the exact sample p99, and at most 1 % (or 0.1 ms) above it.
#[derive(Clone, Debug, PartialEq)]
pub struct DelayHistogram {
    bins: Vec<u64>,
    count: u64,
    sum: f64,
    max: f64,
}

const HIST_MIN: f64 = 1e-4;
const HIST_GROWTH: f64 = 1.01;
/// Bin 0 holds [0, HIST_MIN); bin i ≥ 1 holds [HIST_MIN·g^(i−1), HIST_MIN·g^i); the last
/// bin also takes everything above 10⁴ s. ln(10⁸)/ln(1.01) = 1851.2, so 1853 bins.
const HIST_BINS: usize = 1853;

impl Default for DelayHistogram {
    fn default() -> Self {
        DelayHistogram {
            bins: vec![0; HIST_BINS],
            count: 0,
            sum: 0.0,
            max: 0.0,
        }
    }
}

impl DelayHistogram {
    fn record(&mut self, delay: f64) {
        let bin = if delay < HIST_MIN {
            0
        } else {
            // Float-to-int casts saturate, so huge delays land in the last bin.
            (1 + ((delay / HIST_MIN).ln() / HIST_GROWTH.ln()) as usize).min(HIST_BINS - 1)
        };
        self.bins[bin] += 1;
        self.count += 1;
        self.sum += delay;
        self.max = self.max.max(delay);
    }

    /// Mean delay (s), `None` before the first delivery.
    pub fn mean(&self) -> Option<f64> {
        (self.count > 0).then(|| self.sum / self.count as f64)
    }

    /// 99th-percentile delay (s) as described on the type, `None` before the first.
    pub fn p99(&self) -> Option<f64> {
        if self.count == 0 {
            return None;
        }
        // The smallest delay with ≥ 99 % of samples at or below.
        let rank = crate::stats::nearest_rank(0.99, self.count as usize) as u64;
        let mut seen = 0;
        let bin = self
            .bins
            .iter()
            .position(|&n| {
                seen += n;
                seen >= rank
            })
            .unwrap_or(HIST_BINS - 1);
        let upper = HIST_MIN * HIST_GROWTH.powi(bin as i32);
        Some(upper.min(self.max))
    }
}

/// Counters of one link, with the delay histogram. Serialises as its [`LinkReport`].
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LinkStats {
    pub sent: u64,
    pub delivered: u64,
    pub dropped_range: u64,
    pub dropped_loss: u64,
    pub dropped_collision: u64,
    pub dropped_half_duplex: u64,
    /// Delays of delivered frames (arrival − send time).
    pub delay: DelayHistogram,
}

/// A detached snapshot of [`LinkStats`] for episode summaries: the counters plus
/// mean and p99 evaluated once, without the 15 kB histogram.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LinkReport {
    /// Frames decided (every submitted frame, whatever its fate).
    pub sent: u64,
    pub delivered: u64,
    pub dropped_range: u64,
    pub dropped_loss: u64,
    pub dropped_collision: u64,
    #[serde(default)]
    pub dropped_half_duplex: u64,
    /// Scheduled on a shared medium but not yet due when the report was taken
    /// (at an episode's end: still on their way). sent = delivered + dropped + this.
    #[serde(default)]
    pub in_flight: u64,
    /// Seconds; `null` when nothing was delivered.
    pub mean_delay: Option<f64>,
    pub p99_delay: Option<f64>,
}

impl LinkReport {
    /// Frames lost for any reason.
    pub fn dropped(&self) -> u64 {
        self.dropped_range + self.dropped_loss + self.dropped_collision + self.dropped_half_duplex
    }
}

/// The frame counters of many episodes on one link, summed (eval.json's
/// per-link fates: where a planner's frames went).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct LinkTotals {
    pub sent: u64,
    pub delivered: u64,
    pub dropped_range: u64,
    pub dropped_loss: u64,
    pub dropped_collision: u64,
    pub dropped_half_duplex: u64,
    pub in_flight: u64,
}

impl LinkTotals {
    /// Adds one episode's report.
    pub fn add(&mut self, r: &LinkReport) {
        self.sent += r.sent;
        self.delivered += r.delivered;
        self.dropped_range += r.dropped_range;
        self.dropped_loss += r.dropped_loss;
        self.dropped_collision += r.dropped_collision;
        self.dropped_half_duplex += r.dropped_half_duplex;
        self.in_flight += r.in_flight;
    }
}

impl LinkStats {
    /// The summary numbers, with mean and p99 evaluated now.
    pub fn report(&self) -> LinkReport {
        LinkReport {
            sent: self.sent,
            delivered: self.delivered,
            dropped_range: self.dropped_range,
            dropped_loss: self.dropped_loss,
            dropped_collision: self.dropped_collision,
            dropped_half_duplex: self.dropped_half_duplex,
            in_flight: self.sent
                - self.delivered
                - self.dropped_range
                - self.dropped_loss
                - self.dropped_collision
                - self.dropped_half_duplex,
            mean_delay: self.delay.mean(),
            p99_delay: self.delay.p99(),
        }
    }

    /// Counts a decided fate (`sent` counts at submit, see [`FrameEmulator::submit`])
    /// and hands it back.
    fn record(&mut self, fate: Fate, delay: f64) -> Fate {
        match fate {
            Fate::Delivered { .. } => {
                self.delivered += 1;
                self.delay.record(delay);
            }
            Fate::Dropped(DropReason::Range) => self.dropped_range += 1,
            Fate::Dropped(DropReason::Loss) => self.dropped_loss += 1,
            Fate::Dropped(DropReason::Collision) => self.dropped_collision += 1,
            Fate::Dropped(DropReason::HalfDuplex) => self.dropped_half_duplex += 1,
        }
        fate
    }
}

impl Serialize for LinkStats {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        self.report().serialize(s)
    }
}

/// Per-link counters, reported in the episode summary
/// (docs/architecture.md#links-and-the-frame-emulator).
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct EmulatorStats {
    pub acoustic: LinkStats,
    pub rf: LinkStats,
}

impl EmulatorStats {
    /// The counters of `link`.
    pub fn link(&self, link: Link) -> &LinkStats {
        match link {
            Link::Acoustic => &self.acoustic,
            Link::Rf => &self.rf,
        }
    }

    fn link_mut(&mut self, link: Link) -> &mut LinkStats {
        match link {
            Link::Acoustic => &mut self.acoustic,
            Link::Rf => &mut self.rf,
        }
    }
}

/// A scheduled frame waiting for its arrival time, ordered by (at, submit order).
#[derive(Debug)]
struct Pending {
    at: f64,
    seq: u64,
    frame: Frame,
    /// On a shared medium, what its fate still depends on.
    arrival: Option<Arrival>,
}

/// When and how strongly a frame reaches its receiver, kept to decide its fate
/// once every frame that could overlap it has been submitted.
#[derive(Clone, Copy, Debug)]
struct Arrival {
    /// First and last bit at the receiver (s).
    from: f64,
    to: f64,
    /// Its own transmission (never its own interferer).
    tx: u64,
    /// Fading power gain of this frame at its receiver.
    gain: f64,
}

impl Ord for Pending {
    fn cmp(&self, other: &Self) -> Ordering {
        self.at.total_cmp(&other.at).then(self.seq.cmp(&other.seq))
    }
}

impl PartialOrd for Pending {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

impl PartialEq for Pending {
    fn eq(&self, other: &Self) -> bool {
        self.cmp(other) == Ordering::Equal
    }
}

impl Eq for Pending {}

/// RNG entity of a vehicle: injective over all ids (UAV 0; formation f's USV
/// (f+1)·512; its UUV i (f+1)·512 + 256 + i).
fn entity(id: VehicleId) -> u64 {
    match id {
        VehicleId::Uav => 0,
        VehicleId::Usv { f } => (f as u64 + 1) << 9,
        VehicleId::Uuv { f, i } => ((f as u64 + 1) << 9) | (1 << 8) | i as u64,
    }
}

/// One acoustic transmission: who sent it, from where, and when it was on air.
#[derive(Clone, Copy, Debug)]
struct Tx {
    id: u64,
    src: VehicleId,
    pos: [f64; 3],
    start: f64,
    end: f64,
}

/// Whether [a0, a1) and [b0, b1) share an instant: frames that only touch do
/// not overlap, so zero-airtime frames never collide.
fn overlaps(a0: f64, a1: f64, b0: f64, b1: f64) -> bool {
    a0 < b1 && b0 < a1
}

fn dist(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    let [dx, dy, dz] = [0, 1, 2].map(|k| a[k] - b[k]);
    (dx * dx + dy * dy + dz * dz).sqrt()
}

/// The shared acoustic medium: modem occupancy, the MAC, and the recent
/// transmissions a frame's fate at its receiver depends on.
#[derive(Debug)]
struct Medium {
    half_duplex: bool,
    interference_range: f64,
    capture_db: f64,
    schedule: Schedule,
    aloha: bool,
    /// When each modem's last queued frame leaves the air.
    busy_until: HashMap<VehicleId, f64>,
    log: Vec<Tx>,
    /// Longest airtime, latency + jitter and interference delay seen or possible:
    /// how far back a still-pending frame can reach.
    max_airtime: f64,
    horizon: f64,
    mac_streams: HashMap<VehicleId, Stream>,
}

impl Medium {
    /// `None` unless the config shares the acoustic channel between modems.
    fn new(cfg: &AcousticConfig) -> Option<Self> {
        (cfg.half_duplex || cfg.interference_range > 0.0).then(|| Medium {
            half_duplex: cfg.half_duplex,
            interference_range: cfg.interference_range,
            capture_db: cfg.capture_db,
            schedule: Schedule::new(cfg),
            aloha: cfg.mac == Mac::Aloha,
            busy_until: HashMap::new(),
            log: Vec::new(),
            max_airtime: 0.0,
            horizon: cfg.latency + cfg.jitter + cfg.interference_range / cfg.sound_speed,
            mac_streams: HashMap::new(),
        })
    }

    /// Puts transmission `id` of `frame` on air: after the sender's previous
    /// frame (half-duplex), at its MAC's time; returns its start.
    fn transmit(&mut self, seed: u64, id: u64, frame: &Frame, airtime: f64) -> f64 {
        let ready = if self.half_duplex {
            let busy = self.busy_until.get(&frame.src).copied();
            busy.map_or(frame.send_time, |b| b.max(frame.send_time))
        } else {
            frame.send_time
        };
        let mut start = self.schedule.start(frame.src, ready, airtime);
        if self.aloha {
            let u: f64 = self
                .mac_streams
                .entry(frame.src)
                .or_insert_with(|| rng::stream(seed, "link/acoustic/mac", entity(frame.src)))
                .random();
            start += self.schedule.max_backoff() * u;
        }
        let end = start + airtime;
        if self.half_duplex {
            self.busy_until.insert(frame.src, end);
        }
        self.max_airtime = self.max_airtime.max(airtime);
        self.log.push(Tx {
            id,
            src: frame.src,
            pos: frame.src_pos,
            start,
            end,
        });
        start
    }

    /// The fate of `frame` at its receiver: `None` if nothing spoilt its arrival.
    fn spoilt(
        &self,
        frame: &Frame,
        arr: &Arrival,
        channel: &Channel,
        sound: f64,
    ) -> Option<DropReason> {
        let rx = frame.dst;
        if self.half_duplex
            && self
                .log
                .iter()
                .any(|t| t.src == rx && overlaps(t.start, t.end, arr.from, arr.to))
        {
            return Some(DropReason::HalfDuplex);
        }
        let mut interference = 0.0;
        let mut collided = false;
        for t in &self.log {
            if t.id == arr.tx || t.src == frame.src || t.src == rx {
                continue;
            }
            let d = dist(&t.pos, &frame.dst_pos);
            let delay = d / sound;
            if d <= self.interference_range
                && overlaps(t.start + delay, t.end + delay, arr.from, arr.to)
            {
                collided = true;
                if let Some(m) = &channel.physical {
                    interference += m.snr(d);
                }
            }
        }
        if !collided {
            return None;
        }
        let captured = channel.physical.as_ref().is_some_and(|m| {
            let signal = m.snr(frame.distance()) * arr.gain;
            // Powers relative to the noise: SINR = S / (N + ΣI) with N = 1.
            10.0 * (signal / (1.0 + interference)).log10() >= self.capture_db
        });
        (!captured).then_some(DropReason::Collision)
    }

    /// Forgets transmissions that can no longer overlap a pending or future frame.
    fn prune(&mut self, now: f64) {
        let oldest = now - self.horizon - self.max_airtime;
        self.log.retain(|t| t.end >= oldest);
    }
}

/// See the module docs.
#[derive(Debug)]
pub struct FrameEmulator {
    seed: u64,
    acoustic: Channel,
    rf: Channel,
    sound_speed: f64,
    fading: (Fading, f64),
    medium: Option<Medium>,
    streams: HashMap<(Link, VehicleId), Stream>,
    fading_streams: HashMap<VehicleId, Stream>,
    queue: BinaryHeap<Reverse<Pending>>,
    submitted: u64,
    late_drops: Vec<(u64, DropReason)>,
    stats: EmulatorStats,
}

impl FrameEmulator {
    /// An emulator for `cfg` (validate it first: an invalid config gives meaningless
    /// fates, never a panic) drawing from the episode's `seed`.
    pub fn new(cfg: &LinkConfig, seed: u64) -> Self {
        FrameEmulator {
            seed,
            acoustic: acoustic::channel(&cfg.acoustic),
            rf: rf::channel(&cfg.rf),
            sound_speed: cfg.acoustic.sound_speed,
            fading: (cfg.acoustic.fading, cfg.acoustic.rician_k),
            medium: Medium::new(&cfg.acoustic),
            streams: HashMap::new(),
            fading_streams: HashMap::new(),
            queue: BinaryHeap::new(),
            submitted: 0,
            late_drops: Vec::new(),
            stats: EmulatorStats::default(),
        }
    }

    /// Decides `frame`'s fate as far as it can now and, if it may arrive, queues
    /// it for [`Self::due`]: range gate first, then loss, then the arrival time.
    /// Always takes two draws from the sender's stream. Every frame counts as
    /// sent now; a dropped one as dropped now; a delivered one when it is decided
    /// (now, or on a shared medium when it falls due).
    pub fn submit(&mut self, frame: Frame) -> Fate {
        let seq = self.submitted;
        self.submitted += 1;
        let seed = self.seed;
        let rng = self
            .streams
            .entry((frame.link, frame.src))
            .or_insert_with(|| rng::stream(seed, frame.link.stream_name(), entity(frame.src)));
        let u_loss: f64 = rng.random();
        let u_jitter: f64 = rng.random();
        let (channel, shared) = match frame.link {
            Link::Acoustic => (&self.acoustic, self.medium.as_mut()),
            Link::Rf => (&self.rf, None),
        };
        let d = frame.distance();
        let bytes = frame.payload.len();
        let gain = match (frame.link, self.fading.0) {
            (Link::Rf, _) | (_, Fading::None) => 1.0,
            (Link::Acoustic, kind) => {
                let s = self.fading_streams.entry(frame.src).or_insert_with(|| {
                    rng::stream(seed, "link/acoustic/fading", entity(frame.src))
                });
                fading::gain(kind, self.fading.1, s.random(), s.random())
            }
        };
        // On a shared medium the frame is on air whatever its receiver makes of it.
        let start = match shared {
            Some(m) => m.transmit(seed, seq, &frame, channel.airtime(bytes)),
            None => frame.send_time,
        };
        let stats = self.stats.link_mut(frame.link);
        stats.sent += 1;
        if !channel.in_range(d) {
            return stats.record(Fate::Dropped(DropReason::Range), 0.0);
        }
        if u_loss < channel.loss_probability(d, bytes, gain) {
            return stats.record(Fate::Dropped(DropReason::Loss), 0.0);
        }
        let delay = channel.delay(d, bytes, u_jitter);
        let at = start + delay;
        let fate = Fate::Delivered { at };
        let arrival = (self.medium.is_some() && frame.link == Link::Acoustic).then(|| {
            let from = start + d / self.sound_speed;
            Arrival {
                from,
                to: from + channel.airtime(bytes),
                tx: seq,
                gain,
            }
        });
        if arrival.is_none() {
            // Without a medium start = send_time, so this is `delay` to the bit.
            stats.record(fate, (start - frame.send_time) + delay);
        }
        self.queue.push(Reverse(Pending {
            at,
            seq,
            frame,
            arrival,
        }));
        fate
    }

    /// Removes and returns every queued frame with arrival time ≤ `now` that
    /// arrived intact, ordered by (arrival time, submit order), so ties resolve
    /// the same way in every transport. Frames the shared medium spoilt are
    /// counted and listed in [`Self::take_late_drops`].
    pub fn due(&mut self, now: f64) -> Vec<Delivery> {
        let mut out = Vec::new();
        while self.queue.peek().is_some_and(|p| p.0.at <= now) {
            let Reverse(p) = self.queue.pop().expect("peeked");
            if let (Some(arr), Some(m)) = (&p.arrival, &self.medium) {
                let stats = &mut self.stats.acoustic;
                if let Some(reason) = m.spoilt(&p.frame, arr, &self.acoustic, self.sound_speed) {
                    stats.record(Fate::Dropped(reason), 0.0);
                    self.late_drops.push((p.seq, reason));
                    continue;
                }
                stats.record(Fate::Delivered { at: p.at }, p.at - p.frame.send_time);
            }
            out.push(Delivery {
                frame: p.frame,
                seq: p.seq,
                at: p.at,
            });
        }
        if let Some(m) = &mut self.medium {
            m.prune(now);
        }
        out
    }

    /// Submit orders of the scheduled frames that [`Self::due`] found spoilt
    /// since the last call, and why: their submitter can forget what it
    /// attached to them (and a recorder log their fate).
    pub fn take_late_drops(&mut self) -> Vec<(u64, DropReason)> {
        std::mem::take(&mut self.late_drops)
    }

    /// Arrival time of the next queued frame: a real-time node sleeps until then.
    pub fn next_due(&self) -> Option<f64> {
        self.queue.peek().map(|p| p.0.at)
    }

    /// Number of frames queued and not yet due.
    pub fn pending(&self) -> usize {
        self.queue.len()
    }

    /// Per-link counters since construction.
    pub fn stats(&self) -> &EmulatorStats {
        &self.stats
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{AcousticConfig, RfConfig};
    use crate::testing::assert_binomial;

    const UUV: VehicleId = VehicleId::Uuv { f: 0, i: 1 };
    const USV: VehicleId = VehicleId::Usv { f: 0 };

    fn frame(link: Link, src: VehicleId, d: f64, bytes: usize, t: f64) -> Frame {
        Frame {
            link,
            src,
            dst: USV,
            send_time: t,
            src_pos: [d * 0.6, d * 0.8, -10.0],
            dst_pos: [0.0, 0.0, -10.0],
            payload: vec![0xA5; bytes],
        }
    }

    fn acoustic(a: AcousticConfig) -> LinkConfig {
        LinkConfig {
            acoustic: a,
            rf: RfConfig::default(),
        }
    }

    #[test]
    fn loss_rate_within_binomial_bound() {
        for p in [0.01, 0.2, 0.5, 0.9] {
            for link in [Link::Acoustic, Link::Rf] {
                let mut cfg = LinkConfig::default();
                cfg.acoustic.loss = p;
                cfg.rf.loss = p;
                let mut emu = FrameEmulator::new(&cfg, 42);
                let n = 20_000;
                for k in 0..n {
                    emu.submit(frame(link, UUV, 100.0, 32, k as f64));
                }
                let s = emu.stats().link(link);
                assert_eq!((s.sent, s.dropped_range), (n, 0));
                assert_eq!(s.delivered + s.dropped_loss, n);
                assert_binomial(s.dropped_loss, n, p);
            }
        }
    }

    #[test]
    fn delay_is_exactly_the_formula_without_jitter() {
        let (c, bitrate, preamble, latency) = (1500.0, 1000.0, 0.1, 0.05);
        let cfg = acoustic(AcousticConfig {
            sound_speed: c,
            bitrate,
            preamble,
            latency,
            d_max: 250.0,
            ..AcousticConfig::default()
        });
        let mut emu = FrameEmulator::new(&cfg, 1);
        for (k, d) in [0.0, 1.0, 37.5, 100.0, 249.9, 250.0]
            .into_iter()
            .enumerate()
        {
            let bytes = 10 * k + 1;
            let t = 3.25 * k as f64;
            let f = frame(Link::Acoustic, UUV, d, bytes, t);
            let d = f.distance();
            let expected = t + (d / c + 8.0 * bytes as f64 / bitrate + preamble + latency);
            assert_eq!(emu.submit(f), Fate::Delivered { at: expected });
        }
        let rf = RfConfig {
            latency: 0.02,
            bitrate: 9600.0,
            range: 2500.0,
            loss: 0.0,
        };
        let mut emu = FrameEmulator::new(
            &LinkConfig {
                rf,
                ..LinkConfig::default()
            },
            1,
        );
        let f = frame(Link::Rf, USV, 2000.0, 100, 5.0);
        assert_eq!(
            emu.submit(f),
            Fate::Delivered {
                at: 5.0 + (800.0 / 9600.0 + 0.02)
            }
        );
    }

    #[test]
    fn ideal_delivers_everything_instantly() {
        let mut emu = FrameEmulator::new(&LinkConfig::default(), 3);
        for k in 0..1000 {
            let t = k as f64;
            for link in [Link::Acoustic, Link::Rf] {
                let f = frame(link, UUV, 1e6 * k as f64, 200, t);
                assert_eq!(emu.submit(f), Fate::Delivered { at: t });
            }
            assert_eq!(emu.due(t).len(), 2);
        }
        let r = emu.stats().acoustic.report();
        assert_eq!(
            (r.delivered, r.mean_delay, r.p99_delay),
            (1000, Some(0.0), Some(0.0))
        );
    }

    #[test]
    fn jitter_stays_within_bounds() {
        let cfg = acoustic(AcousticConfig {
            sound_speed: 1500.0,
            jitter: 0.5,
            ..AcousticConfig::default()
        });
        let mut emu = FrameEmulator::new(&cfg, 9);
        let base = 150.0 / 1500.0;
        let delays: Vec<f64> = (0..10_000)
            .map(
                |_| match emu.submit(frame(Link::Acoustic, UUV, 150.0, 8, 0.0)) {
                    Fate::Delivered { at } => at - base,
                    other => panic!("{other:?}"),
                },
            )
            .collect();
        assert!(delays.iter().all(|j| (0.0..=0.5).contains(j)));
        let mean = delays.iter().sum::<f64>() / delays.len() as f64;
        assert!((mean - 0.25).abs() < 0.01, "mean jitter {mean}");
    }

    #[test]
    fn nothing_is_delivered_beyond_the_range_gate() {
        let mut cfg = LinkConfig::default();
        cfg.acoustic.d_max = 250.0;
        cfg.rf.range = 2500.0;
        let mut emu = FrameEmulator::new(&cfg, 5);
        for k in 0..20_000 {
            let (link, gate) = if k % 2 == 0 {
                (Link::Acoustic, 250.0)
            } else {
                (Link::Rf, 2500.0)
            };
            let d = gate * 2.0 * (k as f64 / 20_000.0);
            let f = frame(link, UUV, d, 16, 0.0);
            let dist = f.distance();
            let fate = emu.submit(f);
            assert_eq!(
                dist > gate,
                fate == Fate::Dropped(DropReason::Range),
                "d = {dist}"
            );
        }
        for delivery in emu.due(f64::INFINITY) {
            let gate = match delivery.frame.link {
                Link::Acoustic => 250.0,
                Link::Rf => 2500.0,
            };
            assert!(delivery.frame.distance() <= gate);
        }
        let mut bad = frame(Link::Acoustic, UUV, 10.0, 16, 0.0);
        bad.src_pos[0] = f64::NAN;
        assert_eq!(emu.submit(bad), Fate::Dropped(DropReason::Range));
    }

    #[test]
    fn due_orders_by_arrival_then_submit_order() {
        let cfg = acoustic(AcousticConfig {
            sound_speed: 1500.0,
            ..AcousticConfig::default()
        });
        let mut emu = FrameEmulator::new(&cfg, 0);
        // Arrivals: 0 + 0.2, 0.1 + 0.1, 0.05 + 0.15 (all 0.2 s, submit order breaks ties),
        // then an earlier one submitted last.
        emu.submit(frame(Link::Acoustic, UUV, 300.0, 1, 0.0));
        emu.submit(frame(Link::Acoustic, USV, 150.0, 2, 0.1));
        emu.submit(frame(Link::Acoustic, UUV, 225.0, 3, 0.05));
        emu.submit(frame(Link::Acoustic, UUV, 15.0, 4, 0.0));
        assert_eq!(emu.next_due(), Some(0.01));
        assert!(emu.due(0.009).is_empty());
        let got: Vec<usize> = emu.due(1.0).iter().map(|d| d.frame.payload.len()).collect();
        assert_eq!(got, [4, 1, 2, 3]);
        assert_eq!(emu.pending(), 0);
    }

    #[test]
    fn fates_depend_only_on_seed_stream_and_frame_order() {
        let mut cfg = LinkConfig::default();
        cfg.acoustic.loss = 0.5;
        cfg.acoustic.jitter = 0.3;
        let run = |interleave_other: bool, seed: u64| {
            let mut emu = FrameEmulator::new(&cfg, seed);
            let mut fates = Vec::new();
            for k in 0..500 {
                if interleave_other {
                    // Another sender's frames and a range drop must not shift UUV's draws.
                    emu.submit(frame(Link::Acoustic, USV, 10.0, 8, 0.0));
                    emu.submit(frame(Link::Rf, UUV, 10.0, 8, 0.0));
                }
                let d = if k % 7 == 0 { 1e9 } else { 50.0 };
                fates.push(emu.submit(frame(Link::Acoustic, UUV, d, 8, k as f64)));
            }
            fates
        };
        assert_eq!(run(false, 11), run(true, 11));
        assert_ne!(run(false, 11), run(false, 12));
    }

    #[test]
    fn p99_is_a_tight_upper_bound() {
        let mut h = DelayHistogram::default();
        for k in 1..=10_000 {
            h.record(k as f64 * 1e-3); // 1 ms .. 10 s
        }
        let exact = 9.9; // nearest rank 9900 of 10 000
        let p99 = h.p99().unwrap();
        assert!(p99 >= exact && p99 <= exact * 1.01, "{p99}");
        assert!((h.mean().unwrap() - 5.0005).abs() < 1e-9);
        h.record(1e9);
        assert!(h.p99().unwrap() <= 1e9);
        assert_eq!(DelayHistogram::default().p99(), None);
    }

    #[test]
    fn stats_serialise_with_mean_and_p99() {
        let mut emu = FrameEmulator::new(&LinkConfig::default(), 0);
        emu.submit(frame(Link::Rf, USV, 1.0, 1, 0.0));
        let json = toml::to_string(&emu.stats().rf.report()).unwrap();
        assert!(
            json.contains("p99_delay = 0.0") && json.contains("sent = 1"),
            "{json}"
        );
    }
}
