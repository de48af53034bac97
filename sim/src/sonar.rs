//! Forward-looking sonar (paper Eq. 4–5).
//!
//! The target, seen from the sonar origin (shifted δx along X'), has body-frame
//! azimuth A = atan2(y, x), elevation E = atan2(z, √(x² + y²)) and range R. It is
//! detected iff |A| ≤ θ_H, |E| ≤ θ_V and R ≤ R_max. Eq. 4b reads sig₂ / sig₁ =
//! N(0,1)·max(|A|/θ_H, |E|/θ_V, R/R_max): each of A, E, R gets its own multiplicative
//! noise sig₁·N(0,1)·m·noise_scale (noise_scale = 1 is the paper as printed).
//! Eq. 5b–5d as printed are not invertible (they are not a spherical conversion), so
//! the reading is converted exactly: x = R cosE cosA + δx, y = R cosE sinA, z = R sinE,
//! η_sig = J1·[x, y, z] + η^U. κ = [1, η_sig] when detected, [0, 0, 0, 0] otherwise.

use crate::geom::{j1, Vec3};
use crate::uuv::UuvState;
use rand::Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

/// Sonar geometry and noise.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SonarConfig {
    /// R_max (m). Table I: 60.
    pub range: f64,
    /// θ_H, half-angle in azimuth (rad). Table I: π/3.
    pub half_azimuth: f64,
    /// θ_V, half-angle in elevation (rad). Table I: π/3.
    pub half_elevation: f64,
    /// δx, sonar origin ahead of the vehicle origin along X' (m).
    pub offset: f64,
    /// Multiplier of the Eq. 4 noise: 1 as printed, 0 for a perfect sonar.
    pub noise_scale: f64,
}

impl Default for SonarConfig {
    fn default() -> Self {
        SonarConfig {
            range: 60.0,
            half_azimuth: std::f64::consts::FRAC_PI_3,
            half_elevation: std::f64::consts::FRAC_PI_3,
            offset: 0.0,
            noise_scale: 1.0,
        }
    }
}

/// Body-frame spherical coordinates [A, E, R] of `target` seen by the sonar of `uuv`.
pub fn polar(cfg: &SonarConfig, uuv: &UuvState, target: &Vec3) -> [f64; 3] {
    let rot = j1(uuv.pose[3], uuv.pose[4]);
    let b = rot.transpose() * (target - uuv.position()) - Vec3::new(cfg.offset, 0.0, 0.0);
    let horizontal = b.x.hypot(b.y);
    [b.y.atan2(b.x), b.z.atan2(horizontal), b.norm()]
}

/// Whether [A, E, R] lies inside the sonar sector.
pub fn in_sector(cfg: &SonarConfig, aer: &[f64; 3]) -> bool {
    aer[0].abs() <= cfg.half_azimuth && aer[1].abs() <= cfg.half_elevation && aer[2] <= cfg.range
}

/// The Eq. 4b noise multiplier max(|A|/θ_H, |E|/θ_V, R/R_max).
pub fn noise_level(cfg: &SonarConfig, aer: &[f64; 3]) -> f64 {
    (aer[0].abs() / cfg.half_azimuth)
        .max(aer[1].abs() / cfg.half_elevation)
        .max(aer[2] / cfg.range)
}

/// The Eq. 4 reading sig = sig₁ + sig₂ of the true [A, E, R].
pub fn perturb<R: Rng>(cfg: &SonarConfig, aer: &[f64; 3], rng: &mut R) -> [f64; 3] {
    let m = noise_level(cfg, aer) * cfg.noise_scale;
    aer.map(|c| {
        let n: f64 = rng.sample(StandardNormal);
        c + c * n * m
    })
}

/// One sonar reading κ = [β, x, y, z] (earth frame). Noise is drawn from `rng`
/// only when the target is detected.
pub fn sense<R: Rng>(cfg: &SonarConfig, uuv: &UuvState, target: &Vec3, rng: &mut R) -> [f64; 4] {
    let aer = polar(cfg, uuv, target);
    if !in_sector(cfg, &aer) {
        return [0.0; 4];
    }
    let [a, e, r] = perturb(cfg, &aer, rng);
    let body = Vec3::new(
        r * e.cos() * a.cos() + cfg.offset,
        r * e.cos() * a.sin(),
        r * e.sin(),
    );
    let p = j1(uuv.pose[3], uuv.pose[4]) * body + uuv.position();
    [1.0, p.x, p.y, p.z]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::stream;
    use proptest::prelude::*;

    fn exact() -> SonarConfig {
        SonarConfig {
            noise_scale: 0.0,
            offset: 0.7,
            ..SonarConfig::default()
        }
    }

    proptest! {
        #[test]
        fn noiseless_detection_recovers_the_target(
            x in 0.0f64..200.0, y in 0.0f64..200.0, z in -200.0f64..0.0,
            theta in -0.78f64..0.78, psi in -3.1f64..3.1,
            a in -1.0f64..1.0, e in -1.0f64..1.0, r in 1.0f64..59.0
        ) {
            let cfg = exact();
            let uuv = UuvState { pose: [x, y, z, theta, psi], vel: [0.0; 5] };
            // Place the target at (A, E, R) from the sonar origin.
            let body = Vec3::new(r * e.cos() * a.cos() + cfg.offset, r * e.cos() * a.sin(), r * e.sin());
            let target = j1(theta, psi) * body + uuv.position();
            let k = sense(&cfg, &uuv, &target, &mut stream(1, "t", 0));
            prop_assert_eq!(k[0], 1.0);
            prop_assert!((Vec3::new(k[1], k[2], k[3]) - target).norm() < 1e-6);
        }

        #[test]
        fn outside_the_sector_gives_zeros(
            psi in -3.1f64..3.1, a in 1.1f64..3.1, r in 1.0f64..59.0, sign in prop::bool::ANY
        ) {
            let cfg = SonarConfig::default();
            let uuv = UuvState { pose: [100.0, 100.0, -100.0, 0.0, psi], vel: [0.0; 5] };
            let a = if sign { a } else { -a };
            let target = j1(0.0, psi) * Vec3::new(r * a.cos(), r * a.sin(), 0.0) + uuv.position();
            prop_assert_eq!(sense(&cfg, &uuv, &target, &mut stream(1, "t", 0)), [0.0; 4]);
        }
    }

    #[test]
    fn beyond_range_or_elevation_gives_zeros() {
        let cfg = SonarConfig::default();
        let uuv = UuvState {
            pose: [0.0, 0.0, -100.0, 0.0, 0.0],
            vel: [0.0; 5],
        };
        let mut rng = stream(1, "t", 0);
        assert_eq!(
            sense(&cfg, &uuv, &Vec3::new(60.5, 0.0, -100.0), &mut rng),
            [0.0; 4]
        );
        assert_eq!(
            sense(&cfg, &uuv, &Vec3::new(5.0, 0.0, -80.0), &mut rng),
            [0.0; 4]
        );
        assert_eq!(
            sense(&cfg, &uuv, &Vec3::new(-5.0, 0.0, -100.0), &mut rng),
            [0.0; 4]
        );
        assert_eq!(
            sense(&cfg, &uuv, &Vec3::new(59.5, 0.0, -100.0), &mut rng)[0],
            1.0
        );
    }

    /// Eq. 4: the noise grows towards the edge of the sector. Two targets at the same
    /// range R = 0.25·R_max, one on the axis (level 0.25) and one at |A| = 0.9·θ_H
    /// (level 0.9): the sample standard deviation of the range noise is R·level.
    #[test]
    fn noise_grows_towards_the_edge_of_the_sector() {
        let cfg = SonarConfig::default();
        let r = 15.0;
        let centre = [0.0, 0.0, r];
        let edge = [0.9 * cfg.half_azimuth, 0.0, r];
        let spread = |aer: &[f64; 3], seed| {
            let mut rng = stream(seed, "noise-test", 0);
            let n = 20_000;
            let sq: f64 = (0..n)
                .map(|_| (perturb(&cfg, aer, &mut rng)[2] - r).powi(2))
                .sum();
            (sq / n as f64).sqrt()
        };
        let (s_centre, s_edge) = (spread(&centre, 1), spread(&edge, 2));
        assert!((noise_level(&cfg, &centre) - 0.25).abs() < 1e-12);
        assert!((noise_level(&cfg, &edge) - 0.9).abs() < 1e-12);
        // 20k samples put each estimate within ~1 % (3 % allowed).
        assert!((s_centre / (r * 0.25) - 1.0).abs() < 0.03, "{s_centre}");
        assert!((s_edge / (r * 0.9) - 1.0).abs() < 0.03, "{s_edge}");
        // The azimuth noise is multiplicative too: on the axis there is none.
        let mut rng = stream(3, "noise-test", 0);
        assert_eq!(perturb(&cfg, &centre, &mut rng)[0], 0.0);
    }
}
