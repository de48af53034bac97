//! Scenario configuration: TOML, unknown keys rejected, every range validated.
//!
//! One `seed` drives every random stream of an episode
//! (docs/architecture.md#determinism); the evaluation derives episode `i`'s seed
//! as `seed + i`.

use crate::sonar::SonarConfig;
use crate::uav::UavConfig;
use crate::usv::UsvConfig;
use crate::uuv::UuvLimits;
use hhma_links::interval::Interval;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// How the UUVs move.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Motion {
    /// Through the 5-DOF kinematics and its bounds; success needs a sonar detection
    /// within `success_distance` (paper Sec. V-A).
    #[default]
    Kinematic,
    /// Point masses at `ideal_speed`, success on distance alone: how the paper ran
    /// its rule-based baselines (Sec. V-C, "relaxed" success condition).
    Ideal,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MissionConfig {
    /// Tick length (s). Paper: 1.
    pub dt: f64,
    /// Episode time limit (s).
    pub max_time: f64,
    /// A UUV this close to the target (with a detection, in kinematic mode) ends the
    /// search successfully (m). Paper: 10.
    pub success_distance: f64,
    pub motion: Motion,
    /// Point-mass speed in ideal mode (m/s). Paper: 2.
    pub ideal_speed: f64,
    /// Whether a UUV that has the target on its own sonar steers for it
    /// instead of its USV's MTP (not in the paper; off by default). The USV
    /// plans from reports a link delay old, fused from noisy fixes; the UUV's
    /// own reading is this tick's, and its bearing is exact on the sonar's axis.
    pub home_on_contact: bool,
}

impl Default for MissionConfig {
    fn default() -> Self {
        MissionConfig {
            dt: 1.0,
            max_time: 10000.0,
            success_distance: 10.0,
            motion: Motion::Kinematic,
            ideal_speed: 2.0,
            home_on_contact: false,
        }
    }
}

/// Where things may be. The UUV box is per formation, offset by the formation's origin.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RegionConfig {
    /// UUV box size [x, y, depth] (m): x, y ∈ [0, size], z ∈ [−depth, 0] around the origin.
    pub uuv_box: [f64; 3],
    /// Target region corners (m), earth frame.
    pub target_min: [f64; 3],
    pub target_max: [f64; 3],
}

impl Default for RegionConfig {
    fn default() -> Self {
        RegionConfig {
            uuv_box: [200.0, 200.0, 200.0],
            target_min: [50.0, 50.0, -150.0],
            target_max: [150.0, 150.0, -50.0],
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct TargetConfig {
    /// Horizontal drift speed (m/s); 0 = static (the paper's case). With
    /// `drift_draw = "up-to"` the top of the range each episode's speed is
    /// drawn from. Either way the bound the USV's drift tracker knows.
    pub drift_speed: f64,
    /// How each episode's speed follows from `drift_speed`.
    pub drift_draw: DriftDraw,
}

/// How an episode's drift speed is chosen: one speed for every episode, or a
/// range, so that a trainer sees targets from static to the bound.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum DriftDraw {
    /// Every episode at `drift_speed`.
    #[default]
    Exact,
    /// Uniform in [0, `drift_speed`], from the episode's target stream.
    UpTo,
}

/// One basic formation: a USV and three UUVs.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FormationConfig {
    /// Offset [x, y] of this formation's UUV box (m).
    pub origin: [f64; 2],
}

/// The sweep area of the rule-based baselines.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SweepArea {
    /// The target region's horizontal extent, clipped to the formation's box.
    TargetRegion,
    /// The target region's horizontal extent, and only the layers whose
    /// tracks pass within half a spacing of its depth range.
    TargetVolume,
    /// The formation's whole UUV box.
    Box,
}

/// Geometry of the paper's rule-based searches (Sec. V-C, Table I).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BaselineConfig {
    /// Track spacing S and layer step of the plain variants (m). Paper: 20.
    pub spacing: f64,
    /// Track spacing and layer step of the dense variants (m). Paper: 10√2.
    pub dense_spacing: f64,
    /// Start heights z of UUV 1, 2, 3 (m). Paper: −20 / −80 / −160.
    pub start_heights: [f64; 3],
    /// Start [x, y] of the parallel sweeps, relative to the formation origin. Paper: [0, 0].
    pub parallel_start: [f64; 2],
    /// Start [x, y] of the expanding squares, relative to the formation origin. Paper: [100, 100].
    pub square_start: [f64; 2],
    /// What each layer sweeps; the paper does not say. `box` (default) gives
    /// the times closest to its Table II (README, "Results so far").
    pub area: SweepArea,
}

impl Default for BaselineConfig {
    fn default() -> Self {
        BaselineConfig {
            spacing: 20.0,
            dense_spacing: 10.0 * std::f64::consts::SQRT_2,
            start_heights: [-20.0, -80.0, -160.0],
            parallel_start: [0.0, 0.0],
            square_start: [100.0, 100.0],
            area: SweepArea::Box,
        }
    }
}

/// A whole scenario.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Scenario {
    pub seed: u64,
    pub mission: MissionConfig,
    pub region: RegionConfig,
    pub uuv: UuvLimits,
    pub sonar: SonarConfig,
    pub usv: UsvConfig,
    pub uav: UavConfig,
    pub target: TargetConfig,
    pub baselines: BaselineConfig,
    pub formations: Vec<FormationConfig>,
    /// The emulated acoustic and RF channels (default: ideal, as the paper assumes).
    pub links: hhma_links::LinkConfig,
    /// Where on Earth the scenario's origin lies (recordings place the vehicles on a map).
    pub geo: GeoConfig,
}

/// The geodetic point of the scenario's origin (x east, y north, z up, in
/// metres), so a recording can give each vehicle a latitude and longitude.
/// Nothing in the simulation reads it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GeoConfig {
    /// Latitude of the origin (degrees, WGS 84).
    pub latitude: f64,
    /// Longitude of the origin (degrees, WGS 84).
    pub longitude: f64,
}

impl Default for GeoConfig {
    /// At sea, in the Bay of Biscay off Brittany.
    fn default() -> Self {
        GeoConfig {
            latitude: 47.5,
            longitude: -5.0,
        }
    }
}

impl GeoConfig {
    /// [latitude, longitude] (degrees) of the local point `p` (m east, north),
    /// on a local tangent plane: metres per degree of the WGS 84 ellipsoid at
    /// the origin's latitude, exact to centimetres over a few kilometres.
    pub fn lat_lon(&self, p: [f64; 2]) -> [f64; 2] {
        let [per_deg_lat, per_deg_lon] = self.metres_per_degree();
        [
            self.latitude + p[1] / per_deg_lat,
            self.longitude + p[0] / per_deg_lon,
        ]
    }

    /// The local point [m east, m north] of `lat_lon` (degrees): the inverse of
    /// [`GeoConfig::lat_lon`], for positions a ground station sends.
    pub fn local(&self, lat_lon: [f64; 2]) -> [f64; 2] {
        let [per_deg_lat, per_deg_lon] = self.metres_per_degree();
        [
            (lat_lon[1] - self.longitude) * per_deg_lon,
            (lat_lon[0] - self.latitude) * per_deg_lat,
        ]
    }

    /// Metres per degree of latitude and of longitude at the origin.
    fn metres_per_degree(&self) -> [f64; 2] {
        let phi = self.latitude.to_radians();
        let per_deg_lat = 111_132.92 - 559.82 * (2.0 * phi).cos() + 1.175 * (4.0 * phi).cos();
        let per_deg_lon = 111_412.84 * phi.cos() - 93.5 * (3.0 * phi).cos();
        [per_deg_lat, per_deg_lon.max(1e-9)]
    }
}

impl Default for Scenario {
    fn default() -> Self {
        Scenario {
            seed: 1,
            mission: MissionConfig::default(),
            region: RegionConfig::default(),
            uuv: UuvLimits::default(),
            sonar: SonarConfig::default(),
            usv: UsvConfig::default(),
            uav: UavConfig::default(),
            target: TargetConfig::default(),
            baselines: BaselineConfig::default(),
            formations: vec![FormationConfig { origin: [0.0, 0.0] }],
            links: hhma_links::LinkConfig::default(),
            geo: GeoConfig::default(),
        }
    }
}

/// For an error about a relative path: where it was looked for, since the
/// defaults (`configs/…`, `models/…`) are relative to the checkout's root.
pub fn relative_hint(path: &Path) -> String {
    match std::env::current_dir() {
        Ok(cwd) if path.is_relative() => format!(
            " (relative to the current directory {}: run from the checkout's root or give the full path)",
            cwd.display()
        ),
        _ => String::new(),
    }
}

/// A scenario that cannot be used, with the file, key and what is allowed.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("{file}: cannot read: {source}{}", relative_hint(file))]
    Read {
        file: PathBuf,
        source: std::io::Error,
    },
    #[error("{file}:{line}: {message}")]
    Parse {
        file: PathBuf,
        line: usize,
        message: String,
    },
    #[error("{file}: `{key}` = {value}: {allowed}")]
    Invalid {
        file: PathBuf,
        key: String,
        value: String,
        allowed: String,
    },
    #[error("{file}: `{key}`: {message}")]
    Override {
        file: PathBuf,
        key: String,
        message: String,
    },
}

/// A range violation before the file name is known.
struct Bad {
    key: String,
    value: String,
    allowed: String,
}

fn check(key: &str, v: f64, within: Interval) -> Result<(), Bad> {
    if within.contains(v) {
        Ok(())
    } else {
        Err(Bad {
            key: key.into(),
            value: v.to_string(),
            allowed: format!("must be a number in {within}"),
        })
    }
}

/// `(0, hi]`: most scenario numbers are positive sizes, speeds or times.
fn positive(hi: f64) -> Interval {
    Interval::open_below(0.0, hi)
}

impl Scenario {
    /// Reads and validates a scenario file.
    pub fn from_file(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            file: path.into(),
            source,
        })?;
        Self::from_toml(&text, path)
    }

    /// Parses and validates TOML text; `file` names it in errors.
    pub fn from_toml(text: &str, file: &Path) -> Result<Self, ConfigError> {
        let value: toml::Table = toml::from_str(text).map_err(|e| parse_error(text, file, &e))?;
        Self::from_table(value, text, file)
    }

    fn from_table(table: toml::Table, text: &str, file: &Path) -> Result<Self, ConfigError> {
        let sc: Scenario = Scenario::deserialize(toml::Value::Table(table)).map_err(|e| {
            // Re-parse from text to get a line number for the message.
            match toml::from_str::<Scenario>(text) {
                Err(e2) => parse_error(text, file, &e2),
                Ok(_) => ConfigError::Parse {
                    file: file.into(),
                    line: 0,
                    message: one_line(e.message()),
                },
            }
        })?;
        sc.validated(file)
    }

    fn validated(self, file: &Path) -> Result<Self, ConfigError> {
        self.validate().map_err(|b| ConfigError::Invalid {
            file: file.into(),
            key: b.key,
            value: b.value,
            allowed: b.allowed,
        })?;
        Ok(self)
    }

    /// This scenario with the key `dotted` (e.g. `mission.max_time`,
    /// `mission.motion`) set to `value`, validated again: the `--set` and
    /// `hhma sweep` overrides. The value must have the key's type; a whole
    /// number also sets an integer key.
    pub fn with_value(
        &self,
        dotted: &str,
        value: toml::Value,
        file: &Path,
    ) -> Result<Self, ConfigError> {
        let err = |message: String| ConfigError::Override {
            file: file.into(),
            key: dotted.into(),
            message,
        };
        let mut root = toml::Value::try_from(self).map_err(|e| err(e.to_string()))?;
        let mut slot = &mut root;
        for part in dotted.split('.') {
            slot = match slot {
                toml::Value::Table(t) => t
                    .get_mut(part)
                    .ok_or_else(|| err("no such key in the scenario".into()))?,
                toml::Value::Array(a) => {
                    let i: usize = part
                        .parse()
                        .map_err(|_| err(format!("`{part}` is not an index")))?;
                    a.get_mut(i)
                        .ok_or_else(|| err(format!("index {i} is out of range")))?
                }
                _ => return Err(err("no such key in the scenario".into())),
            };
        }
        *slot = retyped(slot, value).map_err(err)?;
        // Named for the key, not for a line: the text deserialised is not the file's.
        Scenario::deserialize(root)
            .map_err(|e| err(one_line(e.message())))?
            .validated(file)
    }

    /// [`Scenario::with_value`] with a number.
    pub fn with_number(&self, dotted: &str, value: f64, file: &Path) -> Result<Self, ConfigError> {
        self.with_value(dotted, toml::Value::Float(value), file)
    }

    fn validate(&self) -> Result<(), Bad> {
        use std::f64::consts::PI;
        let m = &self.mission;
        check(
            "geo.latitude",
            self.geo.latitude,
            Interval::closed(-89.0, 89.0),
        )?;
        check(
            "geo.longitude",
            self.geo.longitude,
            Interval::closed(-180.0, 180.0),
        )?;
        check("mission.dt", m.dt, positive(10.0))?;
        check("mission.max_time", m.max_time, positive(1e6))?;
        check(
            "mission.success_distance",
            m.success_distance,
            positive(1000.0),
        )?;
        check("mission.ideal_speed", m.ideal_speed, positive(100.0))?;
        for k in 0..3 {
            check(
                &format!("region.uuv_box[{k}]"),
                self.region.uuv_box[k],
                positive(1e5),
            )?;
            check(
                &format!("region.target_min[{k}]"),
                self.region.target_min[k],
                Interval::closed(-1e5, 1e5),
            )?;
            check(
                &format!("region.target_max[{k}]"),
                self.region.target_max[k],
                Interval::closed(self.region.target_min[k], 1e5),
            )?;
        }
        check(
            "region.target_max[2]",
            self.region.target_max[2],
            Interval::closed(-1e5, 0.0),
        )?;
        for k in 0..5 {
            check(
                &format!("uuv.v_bound[{k}]"),
                self.uuv.v_bound[k],
                positive(100.0),
            )?;
            check(
                &format!("uuv.a_bound[{k}]"),
                self.uuv.a_bound[k],
                positive(100.0),
            )?;
        }
        check(
            "uuv.pitch_limit",
            self.uuv.pitch_limit,
            positive(PI / 2.0 - 0.01),
        )?;
        check(
            "uuv.substeps",
            self.uuv.substeps as f64,
            Interval::closed(1.0, 100.0),
        )?;
        check("sonar.range", self.sonar.range, positive(10_000.0))?;
        check("sonar.half_azimuth", self.sonar.half_azimuth, positive(PI))?;
        check(
            "sonar.half_elevation",
            self.sonar.half_elevation,
            positive(PI / 2.0),
        )?;
        check(
            "sonar.offset",
            self.sonar.offset,
            Interval::closed(-10.0, 10.0),
        )?;
        check(
            "sonar.noise_scale",
            self.sonar.noise_scale,
            Interval::closed(0.0, 10.0),
        )?;
        check("usv.max_speed", self.usv.max_speed, positive(100.0))?;
        check("usv.max_accel", self.usv.max_accel, positive(100.0))?;
        check("usv.max_yaw_rate", self.usv.max_yaw_rate, positive(10.0))?;
        check("usv.d_max", self.usv.d_max, positive(1e5))?;
        check("uav.altitude", self.uav.altitude, positive(1e4))?;
        check("uav.speed", self.uav.speed, positive(200.0))?;
        check("uav.spacing", self.uav.spacing, positive(1e5))?;
        check("uav.extent", self.uav.extent, positive(1e5))?;
        check(
            "target.drift_speed",
            self.target.drift_speed,
            Interval::closed(0.0, 10.0),
        )?;
        check(
            "baselines.spacing",
            self.baselines.spacing,
            positive(1000.0),
        )?;
        check(
            "baselines.dense_spacing",
            self.baselines.dense_spacing,
            positive(1000.0),
        )?;
        for k in 0..3 {
            check(
                &format!("baselines.start_heights[{k}]"),
                self.baselines.start_heights[k],
                Interval::closed(-self.region.uuv_box[2], 0.0),
            )?;
        }
        self.links.validate().map_err(|e| Bad {
            key: e.key,
            value: e.value.to_string(),
            allowed: format!("must be in {}", e.allowed),
        })?;
        if self.formations.is_empty() || self.formations.len() > 16 {
            return Err(Bad {
                key: "formations".into(),
                value: self.formations.len().to_string(),
                allowed: "must list 1 to 16 formations".into(),
            });
        }
        Ok(())
    }

    /// Lower and upper corners of formation `f`'s UUV box.
    pub fn uuv_box(&self, f: usize) -> (crate::geom::Vec3, crate::geom::Vec3) {
        let o = self.formations[f].origin;
        let b = self.region.uuv_box;
        (
            crate::geom::Vec3::new(o[0], o[1], -b[2]),
            crate::geom::Vec3::new(o[0] + b[0], o[1] + b[1], 0.0),
        )
    }

    /// Lower and upper corners of the target region.
    pub fn target_box(&self) -> (crate::geom::Vec3, crate::geom::Vec3) {
        (self.region.target_min.into(), self.region.target_max.into())
    }

    /// The part of the target region inside formation `f`'s UUV box (the
    /// whole region when they do not meet): where *its* UUVs can find the
    /// target, so its prior and its search-coverage reward cover that.
    pub fn target_box_of(&self, f: usize) -> (crate::geom::Vec3, crate::geom::Vec3) {
        let (tlo, thi) = self.target_box();
        let (blo, bhi) = self.uuv_box(f);
        let (lo, hi) = (tlo.sup(&blo), thi.inf(&bhi));
        if (0..3).all(|k| lo[k] <= hi[k]) {
            (lo, hi)
        } else {
            (tlo, thi)
        }
    }

    /// Formation `f`'s prior on the target, [x, y, z, r] in the earth frame:
    /// the centre and half-diagonal of [`Scenario::target_box_of`]. It is the
    /// USV's first estimate O^E(0), r^E(0), and what the homing rules relax to.
    pub fn prior(&self, f: usize) -> [f64; 4] {
        let (lo, hi) = self.target_box_of(f);
        let c = (lo + hi) / 2.0;
        [c.x, c.y, c.z, (hi - lo).norm() / 2.0]
    }
}

/// `new` as the value of a key that holds `old`: the same type, or a whole
/// number for an integer key; otherwise why not.
fn retyped(old: &toml::Value, new: toml::Value) -> Result<toml::Value, String> {
    use toml::Value as V;
    Ok(match (old, new) {
        (V::Float(_), V::Float(x)) => V::Float(x),
        (V::Float(_), V::Integer(i)) => V::Float(i as f64),
        (V::Integer(_), V::Integer(i)) => V::Integer(i),
        (V::Integer(_), V::Float(x)) if x.fract() == 0.0 => V::Integer(x as i64),
        (V::Integer(_), V::Float(x)) => return Err(format!("takes whole numbers, not {x}")),
        (V::Float(_) | V::Integer(_), new) => {
            return Err(format!("takes a number, not {}", shown(&new)))
        }
        (V::String(_), V::String(t)) => V::String(t),
        (V::String(s), new) => {
            return Err(format!("takes a string such as {s:?}, not {}", shown(&new)))
        }
        (V::Boolean(_), V::Boolean(b)) => V::Boolean(b),
        (V::Boolean(_), new) => return Err(format!("takes true or false, not {}", shown(&new))),
        _ => return Err("holds a table or list, not one value: set one of its keys".into()),
    })
}

/// A value as a user would type it: `3`, not TOML's `3.0`.
fn shown(v: &toml::Value) -> String {
    match v {
        toml::Value::Float(x) => x.to_string(),
        v => v.to_string(),
    }
}

/// A command-line value as TOML: a number if it reads as one (`inf` too),
/// `true` or `false`, else a string — what `--set` and `hhma sweep --values` take.
pub fn parse_value(text: &str) -> toml::Value {
    let text = text.trim();
    if let Ok(x) = text.parse::<f64>() {
        toml::Value::Float(x)
    } else if let Ok(b) = text.parse::<bool>() {
        toml::Value::Boolean(b)
    } else {
        toml::Value::String(text.into())
    }
}

fn one_line(s: &str) -> String {
    s.split_whitespace().collect::<Vec<_>>().join(" ")
}

fn parse_error(text: &str, file: &Path, e: &toml::de::Error) -> ConfigError {
    let line = e
        .span()
        .map(|s| text[..s.start.min(text.len())].matches('\n').count() + 1)
        .unwrap_or(0);
    ConfigError::Parse {
        file: file.into(),
        line,
        message: one_line(e.message()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<Scenario, ConfigError> {
        Scenario::from_toml(text, Path::new("x.toml"))
    }

    #[test]
    fn local_undoes_lat_lon() {
        let geo = GeoConfig::default();
        for p in [[0.0, 0.0], [200.0, -150.5], [-3000.0, 4000.0]] {
            let back = geo.local(geo.lat_lon(p));
            assert!(
                (back[0] - p[0]).abs() < 1e-6 && (back[1] - p[1]).abs() < 1e-6,
                "{p:?} -> {back:?}"
            );
        }
        // North is latitude, east is longitude.
        let [lat, lon] = geo.lat_lon([0.0, 1000.0]);
        assert!(lat > geo.latitude && lon == geo.longitude);
    }

    #[test]
    fn empty_file_is_the_default_scenario() {
        assert_eq!(parse("").unwrap(), Scenario::default());
    }

    #[test]
    fn each_formation_s_prior_is_its_part_of_the_target_region() {
        let sc = Scenario::default();
        let half_diagonal = 3f64.sqrt() * 50.0;
        assert_eq!(sc.prior(0), [100.0, 100.0, -100.0, half_diagonal]);
        let two = parse(
            "[region]\ntarget_max = [350.0, 150.0, -50.0]\n\
             [[formations]]\norigin = [0.0, 0.0]\n[[formations]]\norigin = [200.0, 0.0]\n\
             [[formations]]\norigin = [0.0, 400.0]\n",
        )
        .unwrap();
        let r = (150f64.powi(2) + 2.0 * 100f64.powi(2)).sqrt() / 2.0;
        assert_eq!(two.prior(0), [125.0, 100.0, -100.0, r]);
        assert_eq!(two.prior(1), [275.0, 100.0, -100.0, r]);
        // A formation whose box misses the region starts from the whole region.
        let whole = (300f64.powi(2) + 2.0 * 100f64.powi(2)).sqrt() / 2.0;
        assert_eq!(two.prior(2), [200.0, 100.0, -100.0, whole]);
    }

    #[test]
    fn unknown_key_names_the_file_line_and_key() {
        let e = parse("seed = 3\n[mission]\ndt = 1.0\nbogus = 2\n")
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("x.toml:4:"), "{e}");
        assert!(e.contains("bogus"), "{e}");
        assert!(!e.contains('\n'));
    }

    #[test]
    fn out_of_range_value_names_key_value_and_range() {
        let e = parse("[sonar]\nrange = -5.0\n").unwrap_err().to_string();
        assert_eq!(
            e,
            "x.toml: `sonar.range` = -5: must be a number in (0, 10000]"
        );
    }

    #[test]
    fn with_number_sets_nested_keys_and_rejects_bad_ones() {
        let sc = Scenario::default();
        let f = Path::new("x.toml");
        assert_eq!(
            sc.with_number("mission.max_time", 100.0, f)
                .unwrap()
                .mission
                .max_time,
            100.0
        );
        assert_eq!(
            sc.with_number("formations.0.origin.1", 7.0, f)
                .unwrap()
                .formations[0]
                .origin[1],
            7.0
        );
        assert!(sc
            .with_number("mission.nope", 1.0, f)
            .unwrap_err()
            .to_string()
            .contains("no such key"));
        assert!(sc
            .with_number("sonar.range", -1.0, f)
            .unwrap_err()
            .to_string()
            .contains("sonar.range"));
    }

    #[test]
    fn with_value_sets_keys_of_every_type_and_refuses_the_wrong_type() {
        let sc = Scenario::default();
        let f = Path::new("x.toml");
        let set = |key: &str, text: &str| sc.with_value(key, parse_value(text), f);
        let err = |key: &str, text: &str| set(key, text).unwrap_err().to_string();
        assert_eq!(
            set("mission.motion", "ideal").unwrap().mission.motion,
            Motion::Ideal
        );
        assert_eq!(set("uuv.substeps", "4").unwrap().uuv.substeps, 4);
        assert_eq!(
            set("links.acoustic.d_max", "inf")
                .unwrap()
                .links
                .acoustic
                .d_max,
            f64::INFINITY
        );
        assert_eq!(
            err("mission.max_time", "abc"),
            "x.toml: `mission.max_time`: takes a number, not \"abc\""
        );
        assert_eq!(
            err("mission.motion", "3"),
            "x.toml: `mission.motion`: takes a string such as \"kinematic\", not 3"
        );
        assert_eq!(
            err("uuv.substeps", "2.5"),
            "x.toml: `uuv.substeps`: takes whole numbers, not 2.5"
        );
        let e = err("mission.motion", "warp");
        assert!(
            e.starts_with("x.toml: `mission.motion`: unknown variant `warp`")
                && e.contains("ideal"),
            "{e}"
        );
        assert!(err("mission", "1").contains("set one of its keys"));
    }

    #[test]
    fn parse_value_reads_numbers_booleans_and_names() {
        use toml::Value as V;
        assert_eq!(parse_value("0.3"), V::Float(0.3));
        assert_eq!(parse_value(" 80 "), V::Float(80.0));
        assert_eq!(parse_value("inf"), V::Float(f64::INFINITY));
        assert_eq!(parse_value("true"), V::Boolean(true));
        assert_eq!(parse_value("ideal"), V::String("ideal".into()));
    }
}
