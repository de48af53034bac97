//! What both channel models reduce to: a delay formula, a range gate and a loss
//! probability. The acoustic and RF modules only differ in how they fill this in, so
//! the emulator has one decision path for both links.

use crate::acoustic::PhysicalModel;

/// One link's fate rules, built from its config section once per emulator.
#[derive(Clone, Debug, PartialEq)]
pub struct Channel {
    /// Propagation speed (m/s); `inf` gives no propagation delay.
    pub speed: f64,
    /// Bit rate (bit/s); `inf` gives no serialisation delay.
    pub bitrate: f64,
    /// Preamble time per frame (s).
    pub preamble: f64,
    /// Fixed latency per frame (s).
    pub latency: f64,
    /// Upper end of the uniform jitter (s).
    pub jitter: f64,
    /// Frames between vehicles farther apart than this (m) are dropped.
    pub range: f64,
    /// Bernoulli loss probability independent of the frame.
    pub loss: f64,
    /// Packet error rate from the physical acoustic model, if selected.
    pub physical: Option<PhysicalModel>,
}

impl Channel {
    /// Whether a frame over distance `d` (m) passes the range gate. A NaN distance
    /// (bad position) fails it, so bad input is dropped, not delivered.
    #[inline]
    pub fn in_range(&self, d: f64) -> bool {
        d <= self.range
    }

    /// Delay (s) of a `bytes`-long frame over `d` metres, with `u ∈ [0, 1)` the jitter
    /// draw: d / c + 8·bytes / bitrate + preamble + latency + jitter·u. Evaluated
    /// left to right in exactly this order, so with zero jitter the delay equals the
    /// formula written the same way in a test, bit for bit. Frame duration is the
    /// serialisation time plus the preamble; the receiver gets the frame when its
    /// last bit arrives.
    #[inline]
    pub fn delay(&self, d: f64, bytes: usize, u: f64) -> f64 {
        d / self.speed
            + 8.0 * bytes as f64 / self.bitrate
            + self.preamble
            + self.latency
            + self.jitter * u
    }

    /// How long a `bytes`-long frame occupies the channel (s): its
    /// serialisation time plus the preamble.
    #[inline]
    pub fn airtime(&self, bytes: usize) -> f64 {
        8.0 * bytes as f64 / self.bitrate + self.preamble
    }

    /// Probability that a frame that passed the range gate is lost. Under the
    /// physical model the Bernoulli `loss` is an independent extra cause, so the
    /// frame survives with probability (1 − loss)·(1 − PER), the PER taken at
    /// the SNR scaled by the frame's fading power `gain` (1 without fading).
    #[inline]
    pub fn loss_probability(&self, d: f64, bytes: usize, gain: f64) -> f64 {
        match &self.physical {
            None => self.loss,
            Some(model) => {
                1.0 - (1.0 - self.loss) * (1.0 - model.per_at(model.snr(d) * gain, bytes))
            }
        }
    }
}
