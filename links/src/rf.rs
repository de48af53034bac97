//! The RF channel (USV ↔ UAV, UAV ↔ HCC): fixed latency, serialisation at the radio
//! bit rate, a range gate and Bernoulli loss. Propagation at the speed of light
//! (< 10 µs over 2.5 km) is below the resolution anyone sweeps and is left out.

use crate::channel::Channel;
use crate::config::RfConfig;

/// The RF [`Channel`] described by `cfg` (assumed validated).
pub fn channel(cfg: &RfConfig) -> Channel {
    Channel {
        speed: f64::INFINITY,
        bitrate: cfg.bitrate,
        preamble: 0.0,
        latency: cfg.latency,
        jitter: 0.0,
        range: cfg.range,
        loss: cfg.loss,
        physical: None,
    }
}
