//! Link configuration: what users sweep (loss, delay, bitrate, range) and the
//! physical-model knobs, as TOML.
//!
//! The `[acoustic]` and `[rf]` tables stand at the top level so that one file is both
//! a loadable preset (`configs/links/*.toml`) and the `links` table of a scenario.
//! Validation errors always name the dotted key as a scenario spells it
//! (`links.acoustic.loss`), the offending value and the allowed range.
//!
//! **Defaults are ideal.** Every field has a serde default, and every default is the
//! value of the ideal link: zero delay (infinite sound speed and bitrate, zero
//! preamble/latency/jitter), no loss, no range gate. So a partial file reads as
//! "ideal, except what I wrote", and `LinkConfig::default()` is the paper's perfect
//! communication. Presets therefore write out every physical value they rely on
//! (e.g. `sound_speed = 1500.0`). TOML spells infinity `inf`.

use crate::interval::Interval;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Both emulated channels of a scenario.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LinkConfig {
    /// UUV ↔ USV.
    pub acoustic: AcousticConfig,
    /// USV ↔ UAV and UAV ↔ HCC.
    pub rf: RfConfig,
}

/// Which loss model the acoustic channel uses. Delay and range gate are the same in both.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum AcousticModel {
    /// Bernoulli loss with probability `loss`: the knob users sweep.
    #[default]
    Simple,
    /// Packet error rate from Thorp absorption, Urick noise and BPSK
    /// (docs/architecture.md#links-and-the-frame-emulator), with `loss` as an additional independent Bernoulli loss.
    Physical,
}

/// The acoustic channel (UUV ↔ USV).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AcousticConfig {
    pub model: AcousticModel,
    /// Sound speed c (m/s); propagation delay is d / c. Ideal: `inf`.
    pub sound_speed: f64,
    /// Modem bit rate (bit/s); a frame lasts 8·bytes / bitrate. Ideal: `inf`.
    pub bitrate: f64,
    /// Preamble / synchronisation time added to every frame (s).
    pub preamble: f64,
    /// Fixed processing latency added to every frame (s).
    pub latency: f64,
    /// Jitter (s): each frame gets an extra delay drawn uniformly from [0, jitter].
    pub jitter: f64,
    /// Bernoulli loss probability p ∈ [0, 1] (under `physical`: on top of the PER).
    pub loss: f64,
    /// Range gate (m): frames between vehicles farther apart are dropped. Ideal: `inf`.
    pub d_max: f64,
    /// Parameters of the physical model; ignored by `simple` but always validated.
    pub physical: PhysicalConfig,
    /// Half-duplex modems: a modem sends one frame at a time (frames queue
    /// behind the one on air, so airtime is occupancy, not only delay) and loses
    /// every frame that arrives while it transmits (`dropped_half_duplex`).
    pub half_duplex: bool,
    /// Interference range (m): frames that overlap at a receiver are both lost
    /// (`dropped_collision`) when the other sender is within this distance of
    /// it. 0 (the default) models no collisions.
    pub interference_range: f64,
    /// Capture threshold (dB, physical model only): a colliding frame survives
    /// when its SINR at the receiver is at least this. `inf`: no capture.
    pub capture_db: f64,
    /// Medium access: when a queued frame may go on air (needs `half_duplex`).
    pub mac: Mac,
    /// TDMA slot length (s); each formation's USV owns slot 0, UUV i slot i.
    /// 0: sized to the longest frame's airtime plus the travel over `d_max`.
    pub slot: f64,
    /// ALOHA: each frame waits a backoff drawn uniformly from [0, backoff] s.
    pub backoff: f64,
    /// Per-frame fading of the physical model's SNR.
    pub fading: Fading,
    /// Rician K factor (linear power ratio of the direct path to the scatter).
    pub rician_k: f64,
}

/// Medium access control of the acoustic modems (`links.acoustic.mac`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Mac {
    /// A frame goes on air as soon as the modem is free.
    #[default]
    None,
    /// As `none`, after a random backoff in [0, `backoff`] s.
    Aloha,
    /// Each modem sends only inside its own slot of a formation-wide cycle.
    Tdma,
}

impl Mac {
    /// The name a scenario file spells.
    pub fn as_str(self) -> &'static str {
        match self {
            Mac::None => "none",
            Mac::Aloha => "aloha",
            Mac::Tdma => "tdma",
        }
    }
}

/// Small-scale fading of the received power (`links.acoustic.fading`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Fading {
    #[default]
    None,
    /// No direct path: the power gain is exponential with mean 1.
    Rayleigh,
    /// A direct path `rician_k` times stronger than the scatter.
    Rician,
}

impl Fading {
    /// The name a scenario file spells.
    pub fn as_str(self) -> &'static str {
        match self {
            Fading::None => "none",
            Fading::Rayleigh => "rayleigh",
            Fading::Rician => "rician",
        }
    }
}

impl Default for AcousticConfig {
    fn default() -> Self {
        AcousticConfig {
            model: AcousticModel::Simple,
            sound_speed: f64::INFINITY,
            bitrate: f64::INFINITY,
            preamble: 0.0,
            latency: 0.0,
            jitter: 0.0,
            loss: 0.0,
            d_max: f64::INFINITY,
            physical: PhysicalConfig::default(),
            half_duplex: false,
            interference_range: 0.0,
            capture_db: f64::INFINITY,
            mac: Mac::None,
            slot: 0.0,
            backoff: 0.0,
            fading: Fading::None,
            rician_k: 10.0,
        }
    }
}

/// Modem and ocean figures for the physical acoustic model. There is no "ideal"
/// physical link, so these defaults are a plausible mid-frequency modem in a
/// moderate sea (see `configs/links/physical.toml` for where such figures come from).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PhysicalConfig {
    /// Source level SL (dB re 1 µPa at 1 m).
    pub source_level: f64,
    /// Carrier frequency f (kHz); Thorp's formula is used for f ≥ 0.4 kHz.
    pub carrier_khz: f64,
    /// Receiver bandwidth B (kHz); the noise is integrated over B.
    pub bandwidth_khz: f64,
    /// Spreading factor k (1 cylindrical, 1.5 practical, 2 spherical).
    pub spreading: f64,
    /// Shipping activity s ∈ [0, 1] (Urick).
    pub shipping: f64,
    /// Wind speed w (m/s) (Urick).
    pub wind: f64,
}

impl Default for PhysicalConfig {
    fn default() -> Self {
        PhysicalConfig {
            source_level: 180.0,
            carrier_khz: 11.5,
            bandwidth_khz: 5.0,
            spreading: 1.5,
            shipping: 0.5,
            wind: 5.0,
        }
    }
}

/// The RF channel (USV ↔ UAV, UAV ↔ HCC). Propagation at the speed of light is
/// below a microsecond at these ranges and is not modelled.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RfConfig {
    /// Fixed latency per frame (s).
    pub latency: f64,
    /// Radio bit rate (bit/s). Ideal: `inf`.
    pub bitrate: f64,
    /// Range gate (m). Ideal: `inf`.
    pub range: f64,
    /// Bernoulli loss probability p ∈ [0, 1].
    pub loss: f64,
}

impl Default for RfConfig {
    fn default() -> Self {
        RfConfig {
            latency: 0.0,
            bitrate: f64::INFINITY,
            range: f64::INFINITY,
            loss: 0.0,
        }
    }
}

/// A field outside its allowed range. Displays as
/// `links.acoustic.loss = 1.5 is out of range: allowed [0, 1]`.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{key} = {value} is out of range: allowed {allowed}")]
pub struct ConfigError {
    /// Dotted key as a scenario file spells it, e.g. `links.acoustic.loss`.
    pub key: String,
    /// The value as the file spells it (`1.5`, `NaN`, `tdma`).
    pub value: String,
    /// Human-readable allowed range, e.g. `[0, 1]`.
    pub allowed: &'static str,
}

/// Loading a link config from a file failed; every variant names the file.
#[derive(Debug, thiserror::Error)]
pub enum LinkConfigError {
    #[error("cannot read link config {}: {source}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("cannot parse link config {}: {source}", path.display())]
    Parse {
        path: PathBuf,
        source: toml::de::Error,
    },
    #[error("invalid link config {}: {source}", path.display())]
    Invalid { path: PathBuf, source: ConfigError },
}

/// The allowed ranges, each a predicate and its description. NaN fails every one.
#[derive(Clone, Copy)]
enum Range {
    /// [0, 1]: probabilities and the shipping factor.
    Unit,
    /// Finite and ≥ 0: times, wind.
    NonNegative,
    /// > 0, `inf` allowed: speeds, rates, ranges (`inf` = ideal).
    PositiveOrInf,
    /// Finite and > 0.
    Positive,
    /// Any finite value.
    Finite,
    /// [0.4, 1000] kHz: Thorp's formula is stated for f ≥ 0.4 kHz.
    Carrier,
    /// [1, 2]: between cylindrical and spherical spreading.
    Spreading,
}

impl Range {
    fn contains(self, v: f64) -> bool {
        let within = match self {
            Range::Unit => Interval::closed(0.0, 1.0),
            Range::NonNegative => Interval::closed(0.0, f64::MAX),
            Range::PositiveOrInf => Interval::open_below(0.0, f64::INFINITY),
            Range::Positive => Interval::open_below(0.0, f64::MAX),
            Range::Finite => Interval::closed(f64::MIN, f64::MAX),
            Range::Carrier => Interval::closed(0.4, 1000.0),
            Range::Spreading => Interval::closed(1.0, 2.0),
        };
        within.contains(v)
    }

    fn describe(self) -> &'static str {
        match self {
            Range::Unit => "[0, 1]",
            Range::NonNegative => "finite, >= 0",
            Range::PositiveOrInf => "> 0 (inf allowed)",
            Range::Positive => "finite, > 0",
            Range::Finite => "finite",
            Range::Carrier => "[0.4, 1000] kHz",
            Range::Spreading => "[1, 2]",
        }
    }
}

fn check(key: &str, value: f64, range: Range) -> Result<(), ConfigError> {
    if range.contains(value) {
        Ok(())
    } else {
        Err(ConfigError {
            key: format!("links.{key}"),
            value: value.to_string(),
            allowed: range.describe(),
        })
    }
}

/// A setting that only makes sense together with another one.
fn requires(key: &str, value: &str, ok: bool, allowed: &'static str) -> Result<(), ConfigError> {
    if ok {
        Ok(())
    } else {
        Err(ConfigError {
            key: format!("links.{key}"),
            value: value.to_string(),
            allowed,
        })
    }
}

impl LinkConfig {
    /// Checks every field; the first violation is returned with its dotted key.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let a = &self.acoustic;
        check("acoustic.sound_speed", a.sound_speed, Range::PositiveOrInf)?;
        check("acoustic.bitrate", a.bitrate, Range::PositiveOrInf)?;
        check("acoustic.preamble", a.preamble, Range::NonNegative)?;
        check("acoustic.latency", a.latency, Range::NonNegative)?;
        check("acoustic.jitter", a.jitter, Range::NonNegative)?;
        check("acoustic.loss", a.loss, Range::Unit)?;
        check("acoustic.d_max", a.d_max, Range::PositiveOrInf)?;
        if a.model == AcousticModel::Physical {
            // Eb/N0 = SNR·B/bitrate: an infinite bitrate would make every frame lost.
            check("acoustic.bitrate", a.bitrate, Range::Positive)?;
        }
        let p = &a.physical;
        check(
            "acoustic.physical.source_level",
            p.source_level,
            Range::Finite,
        )?;
        check(
            "acoustic.physical.carrier_khz",
            p.carrier_khz,
            Range::Carrier,
        )?;
        check(
            "acoustic.physical.bandwidth_khz",
            p.bandwidth_khz,
            Range::Positive,
        )?;
        check("acoustic.physical.spreading", p.spreading, Range::Spreading)?;
        check("acoustic.physical.shipping", p.shipping, Range::Unit)?;
        check("acoustic.physical.wind", p.wind, Range::NonNegative)?;
        check(
            "acoustic.interference_range",
            a.interference_range,
            Range::NonNegative,
        )?;
        check("acoustic.slot", a.slot, Range::NonNegative)?;
        check("acoustic.backoff", a.backoff, Range::NonNegative)?;
        check("acoustic.rician_k", a.rician_k, Range::NonNegative)?;
        let physical = a.model == AcousticModel::Physical;
        if a.capture_db != f64::INFINITY {
            check("acoustic.capture_db", a.capture_db, Range::Finite)?;
            requires(
                "acoustic.capture_db",
                &a.capture_db.to_string(),
                physical,
                "only with links.acoustic.model = \"physical\" (capture compares SINRs)",
            )?;
        }
        requires(
            "acoustic.fading",
            a.fading.as_str(),
            a.fading == Fading::None || physical,
            "\"none\" unless links.acoustic.model = \"physical\" (fading scales its SNR)",
        )?;
        requires(
            "acoustic.mac",
            a.mac.as_str(),
            a.mac == Mac::None || a.half_duplex,
            "\"none\" unless links.acoustic.half_duplex = true (a MAC schedules one modem's frames)",
        )?;
        let r = &self.rf;
        check("rf.latency", r.latency, Range::NonNegative)?;
        check("rf.bitrate", r.bitrate, Range::PositiveOrInf)?;
        check("rf.range", r.range, Range::PositiveOrInf)?;
        check("rf.loss", r.loss, Range::Unit)?;
        Ok(())
    }

    /// Parses and validates a TOML document (e.g. a scenario's `links` table as text).
    pub fn from_toml_str(text: &str) -> Result<Self, TomlConfigError> {
        let cfg: LinkConfig = toml::from_str(text).map_err(TomlConfigError::Parse)?;
        cfg.validate().map_err(TomlConfigError::Invalid)?;
        Ok(cfg)
    }

    /// A preset by name (`configs/links/NAME.toml`, relative to the working
    /// directory, as every command resolves it) or by path (ending `.toml`).
    pub fn preset(name: &str) -> Result<Self, LinkConfigError> {
        if name.ends_with(".toml") {
            Self::from_toml_file(name)
        } else {
            Self::from_toml_file(Path::new("configs/links").join(format!("{name}.toml")))
        }
    }

    /// Loads and validates a preset file; errors name the file.
    pub fn from_toml_file(path: impl AsRef<Path>) -> Result<Self, LinkConfigError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| LinkConfigError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_toml_str(&text).map_err(|e| match e {
            TomlConfigError::Parse(source) => LinkConfigError::Parse {
                path: path.to_path_buf(),
                source,
            },
            TomlConfigError::Invalid(source) => LinkConfigError::Invalid {
                path: path.to_path_buf(),
                source,
            },
        })
    }
}

/// Parsing or validating TOML text (no file involved).
#[derive(Debug, thiserror::Error)]
pub enum TomlConfigError {
    #[error("cannot parse link config: {0}")]
    Parse(toml::de::Error),
    #[error("invalid link config: {0}")]
    Invalid(ConfigError),
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::preset;

    #[test]
    fn default_is_ideal_and_valid() {
        let cfg = LinkConfig::default();
        cfg.validate().unwrap();
        assert_eq!(cfg.acoustic.loss, 0.0);
        assert!(cfg.acoustic.d_max.is_infinite() && cfg.rf.range.is_infinite());
        assert_eq!(LinkConfig::from_toml_str("").unwrap(), cfg);
    }

    #[test]
    fn partial_toml_keeps_ideal_defaults() {
        let cfg = LinkConfig::from_toml_str("[acoustic]\nloss = 0.2\n").unwrap();
        assert_eq!(cfg.acoustic.loss, 0.2);
        assert_eq!(cfg.acoustic.bitrate, f64::INFINITY);
        assert_eq!(cfg.rf, RfConfig::default());
    }

    #[test]
    fn every_preset_loads_and_validates() {
        let mut names: Vec<String> = std::fs::read_dir(preset(""))
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .filter(|n| n.ends_with(".toml"))
            .collect();
        names.sort();
        for required in [
            "harsh.toml",
            "ideal.toml",
            "lossy.toml",
            "paper.toml",
            "physical.toml",
        ] {
            assert!(
                names.iter().any(|n| n == required),
                "missing preset {required}"
            );
        }
        for name in &names {
            LinkConfig::from_toml_file(preset(name)).unwrap_or_else(|e| panic!("{e}"));
        }
        let ideal = LinkConfig::from_toml_file(preset("ideal.toml")).unwrap();
        assert_eq!(ideal, LinkConfig::default());
        let paper = LinkConfig::from_toml_file(preset("paper.toml")).unwrap();
        assert_eq!(
            paper,
            LinkConfig::default(),
            "the paper assumes perfect links"
        );
        let physical = LinkConfig::from_toml_file(preset("physical.toml")).unwrap();
        assert_eq!(physical.acoustic.model, AcousticModel::Physical);
    }

    /// A run records the config it used: writing it back out must read the same.
    #[test]
    fn configs_round_trip_through_toml() {
        for name in [
            "ideal.toml",
            "lossy.toml",
            "harsh.toml",
            "physical.toml",
            "whoi-micromodem.toml",
            "nanomodem.toml",
            "evologics-s2c.toml",
        ] {
            let cfg = LinkConfig::from_toml_file(preset(name)).unwrap();
            let text = toml::to_string(&cfg).unwrap();
            assert_eq!(
                LinkConfig::from_toml_str(&text).unwrap(),
                cfg,
                "{name}:\n{text}"
            );
        }
    }

    #[test]
    fn validation_errors_name_key_value_and_range() {
        let cases = [
            (
                "[acoustic]\nloss = 1.5",
                "links.acoustic.loss = 1.5",
                "[0, 1]",
            ),
            (
                "[acoustic]\nsound_speed = -1.0",
                "links.acoustic.sound_speed = -1",
                "> 0",
            ),
            (
                "[acoustic]\njitter = nan",
                "links.acoustic.jitter = NaN",
                ">= 0",
            ),
            (
                "[acoustic.physical]\nshipping = 2.0",
                "links.acoustic.physical.shipping = 2",
                "[0, 1]",
            ),
            (
                "[acoustic]\nmodel = \"physical\"",
                "links.acoustic.bitrate = inf",
                "finite, > 0",
            ),
            ("[rf]\nrange = 0.0", "links.rf.range = 0", "> 0"),
            ("[rf]\nloss = -0.1", "links.rf.loss = -0.1", "[0, 1]"),
            (
                "[acoustic]\nmac = \"tdma\"\nslot = 5.0",
                "links.acoustic.mac = tdma",
                "half_duplex = true",
            ),
            (
                "[acoustic]\nhalf_duplex = true\nmac = \"tdma\"\nslot = -1.0",
                "links.acoustic.slot = -1",
                "finite, >= 0",
            ),
            (
                "[acoustic]\nfading = \"rayleigh\"",
                "links.acoustic.fading = rayleigh",
                "model = \"physical\"",
            ),
            (
                "[acoustic]\ncapture_db = 6.0",
                "links.acoustic.capture_db = 6",
                "model = \"physical\"",
            ),
            (
                "[acoustic]\ninterference_range = inf",
                "links.acoustic.interference_range = inf",
                "finite, >= 0",
            ),
        ];
        for (text, key_value, allowed) in cases {
            let msg = LinkConfig::from_toml_str(text).unwrap_err().to_string();
            assert!(msg.contains(key_value), "{msg:?} lacks {key_value:?}");
            assert!(msg.contains(allowed), "{msg:?} lacks {allowed:?}");
        }
    }

    #[test]
    fn unknown_fields_are_refused() {
        for text in [
            "[acoustic]\nlos = 0.1",
            "[rff]\n",
            "[acoustic.physical]\nsl = 1.0",
        ] {
            let msg = LinkConfig::from_toml_str(text).unwrap_err().to_string();
            assert!(msg.contains("unknown"), "{msg}");
        }
    }

    #[test]
    fn file_errors_name_the_file() {
        let dir = std::env::temp_dir().join(format!("hhma-links-cfg-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let missing = dir.join("missing.toml");
        let msg = LinkConfig::from_toml_file(&missing)
            .unwrap_err()
            .to_string();
        assert!(msg.contains("missing.toml"), "{msg}");
        let bad = dir.join("bad.toml");
        std::fs::write(&bad, "[rf]\nloss = 3.0\n").unwrap();
        let msg = LinkConfig::from_toml_file(&bad).unwrap_err().to_string();
        assert!(
            msg.contains("bad.toml") && msg.contains("links.rf.loss"),
            "{msg}"
        );
        let garbled = dir.join("garbled.toml");
        std::fs::write(&garbled, "[rf\n").unwrap();
        let msg = LinkConfig::from_toml_file(&garbled)
            .unwrap_err()
            .to_string();
        assert!(msg.contains("garbled.toml"), "{msg}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
