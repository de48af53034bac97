//! The acoustic channel (UUV ↔ USV): the simple model users sweep, and a physical
//! model whose packet error rate follows from sonar-equation figures (design.md
//! "Channels"). Both share the delay formula and range gate of [`Channel`].

use crate::channel::Channel;
use crate::config::{AcousticConfig, AcousticModel, PhysicalConfig};

/// The acoustic [`Channel`] described by `cfg` (assumed validated).
pub fn channel(cfg: &AcousticConfig) -> Channel {
    Channel {
        speed: cfg.sound_speed,
        bitrate: cfg.bitrate,
        preamble: cfg.preamble,
        latency: cfg.latency,
        jitter: cfg.jitter,
        range: cfg.d_max,
        loss: cfg.loss,
        physical: match cfg.model {
            AcousticModel::Simple => None,
            AcousticModel::Physical => Some(PhysicalModel::new(&cfg.physical, cfg.bitrate)),
        },
    }
}

/// Thorp absorption α(f) in dB/km, f in kHz (stated for f ≥ 0.4 kHz; the config
/// refuses lower carriers): 0.11f²/(1+f²) + 44f²/(4100+f²) + 2.75e-4 f² + 0.003.
pub fn thorp_db_per_km(f_khz: f64) -> f64 {
    let f2 = f_khz * f_khz;
    0.11 * f2 / (1.0 + f2) + 44.0 * f2 / (4100.0 + f2) + 2.75e-4 * f2 + 0.003
}

/// Ambient noise power spectral density (dB re 1 µPa²/Hz) at f kHz after Urick /
/// Coates: turbulence, shipping (activity `s` ∈ [0, 1]), wind (`w` m/s) and thermal
/// noise, each a dB level, summed as powers (10·log10 Σ 10^(Nᵢ/10)). All logarithms
/// are base 10 and take f in kHz.
pub fn urick_noise_db(f_khz: f64, shipping: f64, wind: f64) -> f64 {
    let lf = f_khz.log10();
    let turbulence = 17.0 - 30.0 * lf;
    let ship = 40.0 + 20.0 * (shipping - 0.5) + 26.0 * lf - 60.0 * (f_khz + 0.03).log10();
    let wind = 50.0 + 7.5 * wind.sqrt() + 20.0 * lf - 40.0 * (f_khz + 0.4).log10();
    let thermal = -15.0 + 20.0 * lf;
    let power: f64 = [turbulence, ship, wind, thermal]
        .iter()
        .map(|db| 10f64.powf(db / 10.0))
        .sum();
    10.0 * power.log10()
}

/// BPSK bit error rate ½·erfc(√(Eb/N0)) for a linear (not dB) Eb/N0.
pub fn bpsk_ber(eb_n0: f64) -> f64 {
    0.5 * libm::erfc(eb_n0.sqrt())
}

/// The physical packet-error model with its frequency-only terms precomputed, so a
/// frame costs two logarithms, one power, one erfc and one exp.
#[derive(Clone, Debug, PartialEq)]
pub struct PhysicalModel {
    /// 10·k: transmission loss per decade of distance (dB).
    spreading_db: f64,
    /// Thorp α(f) (dB/km).
    alpha_db_per_km: f64,
    /// SL − (NL + 10·log10 B): the SNR before transmission loss (dB).
    snr_at_1m_db: f64,
    /// B / bitrate: turns the in-band SNR into Eb/N0.
    bandwidth_per_bit: f64,
}

impl PhysicalModel {
    /// Precomputes the model for a modem sending at `bitrate` bit/s.
    pub fn new(cfg: &PhysicalConfig, bitrate: f64) -> Self {
        let bandwidth_hz = cfg.bandwidth_khz * 1000.0;
        let noise_db = urick_noise_db(cfg.carrier_khz, cfg.shipping, cfg.wind);
        PhysicalModel {
            spreading_db: 10.0 * cfg.spreading,
            alpha_db_per_km: thorp_db_per_km(cfg.carrier_khz),
            // The noise PSD is evaluated at the carrier and taken flat across B, so
            // the in-band noise is NL + 10·log10(B), B in Hz.
            snr_at_1m_db: cfg.source_level - (noise_db + 10.0 * bandwidth_hz.log10()),
            bandwidth_per_bit: bandwidth_hz / bitrate,
        }
    }

    /// Transmission loss TL = k·10·log10(d) + α·d/1000 (dB), d in m. The source level
    /// is referenced to 1 m, so distances below 1 m are taken as 1 m (no gain).
    pub fn transmission_loss_db(&self, d: f64) -> f64 {
        let d = d.max(1.0);
        self.spreading_db * d.log10() + self.alpha_db_per_km * d / 1000.0
    }

    /// SNR = SL − TL − (NL + 10·log10 B) in dB at distance `d` m.
    pub fn snr_db(&self, d: f64) -> f64 {
        self.snr_at_1m_db - self.transmission_loss_db(d)
    }

    /// Bit error rate at distance `d` m. Reading: the SNR is measured in the receiver
    /// bandwidth B, so Eb/N0 = SNR_linear · B / bitrate (energy per bit over noise
    /// density: S/R over N/B).
    pub fn ber(&self, d: f64) -> f64 {
        let snr = 10f64.powf(self.snr_db(d) / 10.0);
        bpsk_ber(snr * self.bandwidth_per_bit)
    }

    /// Packet error rate of a `bytes`-long frame: 1 − (1 − BER)^(8·bytes), bit errors
    /// taken independent and any bit error losing the frame (no FEC). Evaluated as
    /// −expm1(8·bytes·ln1p(−BER)) so tiny BERs keep their precision.
    pub fn per(&self, d: f64, bytes: usize) -> f64 {
        let bits = 8.0 * bytes as f64;
        -(bits * (-self.ber(d)).ln_1p()).exp_m1()
    }
}
