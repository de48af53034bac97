//! The acoustic channel (UUV ↔ USV): the simple model users sweep, and a physical
//! model whose packet error rate follows from sonar-equation figures
//! (docs/architecture.md#links-and-the-frame-emulator). Both share the delay formula and range gate of [`Channel`].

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
        self.ber_at(self.snr(d))
    }

    /// The linear SNR at distance `d` m (what fading scales and capture compares).
    pub fn snr(&self, d: f64) -> f64 {
        10f64.powf(self.snr_db(d) / 10.0)
    }

    /// Bit error rate at a linear in-band SNR.
    pub fn ber_at(&self, snr: f64) -> f64 {
        bpsk_ber(snr * self.bandwidth_per_bit)
    }

    /// Packet error rate of a `bytes`-long frame at distance `d` m.
    pub fn per(&self, d: f64, bytes: usize) -> f64 {
        self.per_at(self.snr(d), bytes)
    }

    /// Packet error rate of a `bytes`-long frame at a linear SNR:
    /// 1 − (1 − BER)^(8·bytes), bit errors taken independent and any bit error
    /// losing the frame (no FEC). Evaluated as −expm1(8·bytes·ln1p(−BER)) so tiny
    /// BERs keep their precision.
    pub fn per_at(&self, snr: f64, bytes: usize) -> f64 {
        let bits = 8.0 * bytes as f64;
        -(bits * (-self.ber_at(snr)).ln_1p()).exp_m1()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::LinkConfig;
    use crate::emulator::{DropReason, Fate, Frame, FrameEmulator, Link};
    use crate::testing::{assert_binomial, preset};
    use crate::VehicleId;

    /// A deliberately weak modem so the packet error rate changes over 1–1.5 km:
    /// SL 130 dB, f = 10 kHz (log10 f = 1), B = 4 kHz, 1000 bit/s, k = 1.5,
    /// shipping 0.5, wind 4 m/s (√w = 2), 64-byte frames.
    fn weak() -> PhysicalConfig {
        PhysicalConfig {
            source_level: 130.0,
            carrier_khz: 10.0,
            bandwidth_khz: 4.0,
            spreading: 1.5,
            shipping: 0.5,
            wind: 4.0,
        }
    }

    fn close(got: f64, want: f64, rel: f64) {
        assert!(
            (got - want).abs() <= rel * want.abs(),
            "got {got}, want {want}"
        );
    }

    /// The computation by hand (a calculator, step by step), f = 10 kHz:
    ///
    /// Thorp: 0.11·100/101 + 44·100/4200 + 2.75e-4·100 + 0.003
    ///      = 0.108911 + 1.047619 + 0.0275 + 0.003 = 1.187030 dB/km.
    /// Urick: turbulence 17 − 30 = −13; shipping 40 + 0 + 26 − 60·log10(10.03) = 5.921944;
    ///        wind 50 + 15 + 20 − 40·log10(10.4) = 44.318666; thermal −15 + 20 = 5;
    ///        10·log10(10^−1.3 + 10^0.5922 + 10^4.4319 + 10^0.5) = 44.319811 dB re µPa²/Hz.
    /// In-band noise: 44.319811 + 10·log10(4000) = 44.319811 + 36.020600 = 80.340411 dB.
    ///
    /// Per distance, TL = 15·log10 d + 1.187030·d/1000, SNR = 130 − TL − 80.340411,
    /// Eb/N0 = 10^(SNR/10)·B/R = 10^(SNR/10)·4, BER = ½·erfc(√(Eb/N0)),
    /// PER = 1 − (1 − BER)^(8·64):
    ///
    /// | d (m) | 15·log10 d | α·d/1000 | TL        | SNR (dB) | Eb/N0    | BER         | PER      |
    /// |------:|-----------:|---------:|----------:|---------:|---------:|------------:|---------:|
    /// | 1000  | 45.000000  | 1.187030 | 46.187030 | 3.472560 | 8.898482 | 1.228875e-5 | 0.006272 |
    /// | 1300  | 46.709150  | 1.543139 | 48.252289 | 1.407300 | 5.530826 | 4.406578e-4 | 0.202016 |
    /// | 1500  | 47.641369  | 1.780545 | 49.421914 | 0.237676 | 4.225008 | 1.825201e-3 | 0.607554 |
    #[test]
    fn physical_per_matches_hand_computation() {
        close(thorp_db_per_km(10.0), 1.187030, 1e-6);
        close(urick_noise_db(10.0, 0.5, 4.0), 44.319811, 1e-7);
        let m = PhysicalModel::new(&weak(), 1000.0);
        for (d, tl, snr, ber, per) in [
            (1000.0, 46.187030, 3.472560, 1.228875e-5, 0.006272),
            (1300.0, 48.252289, 1.407300, 4.406578e-4, 0.202016),
            (1500.0, 49.421914, 0.237676, 1.825201e-3, 0.607554),
        ] {
            close(m.transmission_loss_db(d), tl, 1e-7);
            close(m.snr_db(d), snr, 1e-5);
            close(m.ber(d), ber, 1e-5);
            close(m.per(d, 64), per, 1e-4);
        }
    }

    #[test]
    fn physical_per_rises_monotonically_with_distance_and_size() {
        let m = PhysicalModel::new(&weak(), 1000.0);
        let mut last = 0.0;
        for k in 0..=4000 {
            let d = k as f64; // 0 .. 4 km in 1 m steps
            let per = m.per(d, 64);
            assert!(
                (0.0..=1.0).contains(&per) && per >= last,
                "PER {per} at {d} m after {last}"
            );
            last = per;
        }
        assert!(last > 0.999, "PER at 4 km is {last}");
        assert!(m.per(1300.0, 16) < m.per(1300.0, 64));
        assert_eq!(m.per(0.5, 64), m.per(1.0, 64), "below 1 m is taken as 1 m");
    }

    #[test]
    fn emulated_physical_loss_rate_follows_the_per() {
        let mut cfg = LinkConfig::default();
        cfg.acoustic.model = AcousticModel::Physical;
        cfg.acoustic.bitrate = 1000.0;
        cfg.acoustic.physical = weak();
        cfg.validate().unwrap();
        let mut emu = FrameEmulator::new(&cfg, 21);
        let n = 20_000;
        for k in 0..n {
            let f = Frame {
                link: Link::Acoustic,
                src: VehicleId::Uuv { f: 0, i: 2 },
                dst: VehicleId::Usv { f: 0 },
                send_time: k as f64,
                src_pos: [1300.0, 0.0, 0.0],
                dst_pos: [0.0; 3],
                payload: vec![0; 64],
            };
            if let Fate::Dropped(reason) = emu.submit(f) {
                assert_eq!(reason, DropReason::Loss);
            }
        }
        assert_binomial(emu.stats().acoustic.dropped_loss, n, 0.202016);
    }

    /// What `configs/links/physical.toml` tells its reader to expect.
    #[test]
    fn physical_preset_is_as_its_comments_say() {
        let cfg = LinkConfig::from_toml_file(preset("physical.toml")).unwrap();
        let m = PhysicalModel::new(&cfg.acoustic.physical, cfg.acoustic.bitrate);
        close(m.snr_db(250.0), 61.7, 1e-3);
        close(m.snr_db(10_000.0), 22.8, 1e-3);
        assert!(m.per(10_000.0, 64) < 1e-12);
        assert!(m.per(20_000.0, 64) > 0.5);
    }

    #[test]
    fn simple_model_has_no_physical_part() {
        let cfg = LinkConfig::default();
        assert_eq!(channel(&cfg.acoustic).physical, None);
    }
}
