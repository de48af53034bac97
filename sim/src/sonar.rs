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
use nalgebra::Matrix3;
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
    Viewpoint::new(cfg, uuv).polar(target)
}

/// One sonar pose, its rotation computed once: a filter that tests thousands
/// of hypotheses against one report sees them exactly as [`polar`] does.
#[derive(Clone, Copy, Debug)]
pub struct Viewpoint {
    /// Earth → body rotation.
    to_body: Matrix3<f64>,
    position: Vec3,
    offset: Vec3,
    /// (sin, cos) of θ_H and of θ_V, for [`Viewpoint::holds`].
    edges: [(f64, f64); 2],
}

impl Viewpoint {
    pub fn new(cfg: &SonarConfig, uuv: &UuvState) -> Self {
        Viewpoint {
            to_body: j1(uuv.pose[3], uuv.pose[4]).transpose(),
            position: uuv.position(),
            offset: Vec3::new(cfg.offset, 0.0, 0.0),
            edges: [cfg.half_azimuth.sin_cos(), cfg.half_elevation.sin_cos()],
        }
    }

    /// The vehicle's position (not the sonar origin, which is `offset` ahead).
    pub fn position(&self) -> Vec3 {
        self.position
    }

    /// Whether the ball of radius `margin` (≥ 0) about `target` lies wholly
    /// inside the sector of `cfg` (the one this viewpoint was made with):
    /// `in_sector_by(cfg, &self.polar(target), -margin)`
    /// without the angles. A filter tests thousands of cells per report, and
    /// for a sector no wider than a half-space each angle test is a distance
    /// to the sector's boundary, h·sin(θ_H − |A|) ≥ margin and
    /// r·sin(θ_V − |E|) ≥ margin, which the body-frame coordinates give.
    pub fn holds(&self, cfg: &SonarConfig, target: &Vec3, margin: f64) -> bool {
        let half = std::f64::consts::FRAC_PI_2;
        if cfg.half_azimuth > half || cfg.half_elevation > half {
            return in_sector_by(cfg, &self.polar(target), -margin);
        }
        let b = self.to_body * (target - self.position) - self.offset;
        let [(sa, ca), (se, ce)] = self.edges;
        if sa * b.x - ca * b.y.abs() < margin {
            return false;
        }
        let r2 = b.norm_squared();
        let reach = cfg.range - margin;
        reach >= 0.0 && r2 <= reach * reach && se * b.x.hypot(b.y) - ce * b.z.abs() >= margin
    }

    /// [A, E, R] of `target` (see [`polar`]).
    pub fn polar(&self, target: &Vec3) -> [f64; 3] {
        let b = self.to_body * (target - self.position) - self.offset;
        let horizontal = b.x.hypot(b.y);
        [b.y.atan2(b.x), b.z.atan2(horizontal), b.norm()]
    }

    /// The earth-frame point of [A, E, R]: Eq. 5's conversion done exactly,
    /// the inverse of [`Viewpoint::polar`].
    pub fn point(&self, aer: &[f64; 3]) -> Vec3 {
        let [a, e, r] = *aer;
        let body = Vec3::new(r * e.cos() * a.cos(), r * e.cos() * a.sin(), r * e.sin());
        self.to_body.transpose() * (body + self.offset) + self.position
    }
}

/// Standard normal deviations beyond which a reading is taken as impossible:
/// the chance of one is below 10⁻¹⁴.
const TAILS: f64 = 8.0;

/// A detection's reading as the noisy [A′, E′, R′] of Eq. 4: every triple
/// that the conversion of the reading to a point (Eq. 5, as [`sense`] does
/// it) maps to the reported point. The multiplicative noise can make R′
/// negative or push A′ and E′ past ±π/2, and each such triple lands on the
/// same point as one inside the usual ranges, so the point alone does not
/// say which one the sonar drew: the likelihood sums over them.
#[derive(Clone, Debug, PartialEq)]
pub struct Reading {
    preimages: Vec<[f64; 3]>,
}

impl Reading {
    /// The reading of a detection at earth-frame `point` by a sonar at `view`.
    pub fn new(cfg: &SonarConfig, view: &Viewpoint, point: &Vec3) -> Self {
        use std::f64::consts::{PI, TAU};
        let [a, e, r] = view.polar(point);
        // The largest |A′|, |E′|, |R′| a target inside the sector can give.
        let reach = 1.0 + TAILS * cfg.noise_scale;
        let bound = [
            cfg.half_azimuth * reach,
            cfg.half_elevation * reach,
            cfg.range * reach,
        ];
        let families = [
            (a, e, r),
            (a + PI, PI - e, r),
            (a + PI, -e, -r),
            (a, PI + e, -r),
        ];
        let mut preimages = Vec::new();
        for (fa, fe, fr) in families {
            for k in [-1.0, 0.0, 1.0] {
                for j in [-1.0, 0.0, 1.0] {
                    let p = [fa + k * TAU, fe + j * TAU, fr];
                    if (0..3).all(|c| p[c].abs() <= bound[c]) {
                        preimages.push(p);
                    }
                }
            }
        }
        Reading { preimages }
    }

    /// The density of this reading over [A′, E′, R′] when the target is at
    /// `aer` (inside the sector), each standard deviation at least `floor`
    /// (a filter's cells blur a hypothesis by their size). The conversion's
    /// Jacobian R′² cos E′ is the same for every hypothesis and left out, so
    /// this is the likelihood up to a factor that depends on the reading only.
    pub fn density(&self, cfg: &SonarConfig, aer: &[f64; 3], floor: &[f64; 3]) -> f64 {
        let m = noise_level(cfg, aer) * cfg.noise_scale;
        let sd: [f64; 3] = std::array::from_fn(|k| (aer[k].abs() * m).max(floor[k]));
        let norm = (std::f64::consts::TAU.powf(1.5) * sd[0] * sd[1] * sd[2]).recip();
        self.preimages
            .iter()
            .map(|p| {
                let z: [f64; 3] = std::array::from_fn(|k| (p[k] - aer[k]) / sd[k]);
                if z.iter().any(|z| z.abs() > TAILS) {
                    0.0
                } else {
                    norm * (-0.5 * (z[0] * z[0] + z[1] * z[1] + z[2] * z[2])).exp()
                }
            })
            .sum()
    }
}

/// Whether [A, E, R] lies inside the sonar sector.
pub fn in_sector(cfg: &SonarConfig, aer: &[f64; 3]) -> bool {
    aer[0].abs() <= cfg.half_azimuth && aer[1].abs() <= cfg.half_elevation && aer[2] <= cfg.range
}

/// Whether [A, E, R] lies inside the sonar sector grown by `margin` metres
/// (shrunk when negative): whether the ball of radius |margin| about the
/// point lies wholly inside the sector (shrunk), or touches it (grown). A
/// filter over cells of finite size clears a cell ("the target is not here")
/// only when its circumscribed ball is inside, and keeps one as possible
/// after a detection when its ball touches the sector.
pub fn in_sector_by(cfg: &SonarConfig, aer: &[f64; 3], margin: f64) -> bool {
    let [a, e, r] = *aer;
    // The angle a ball of radius |margin| at distance d subtends: a point
    // passes the shrunk test only if the whole ball about it is inside.
    let widen = |d: f64| {
        if d > margin.abs() {
            (margin / d).asin()
        } else {
            f64::INFINITY.copysign(margin)
        }
    };
    r <= cfg.range + margin
        && a.abs() <= cfg.half_azimuth + widen(r * e.cos())
        && e.abs() <= cfg.half_elevation + widen(r)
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
    let view = Viewpoint::new(cfg, uuv);
    let aer = view.polar(target);
    if !in_sector(cfg, &aer) {
        return [0.0; 4];
    }
    let p = view.point(&perturb(cfg, &aer, rng));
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

    proptest! {
        #[test]
        fn a_sector_grown_by_nothing_is_the_sector(
            a in -3.1f64..3.1, e in -1.5f64..1.5, r in 0.0f64..90.0
        ) {
            let cfg = SonarConfig::default();
            prop_assert_eq!(in_sector_by(&cfg, &[a, e, r], 0.0), in_sector(&cfg, &[a, e, r]));
            if in_sector_by(&cfg, &[a, e, r], -2.0) {
                prop_assert!(in_sector(&cfg, &[a, e, r]));
            }
            if in_sector(&cfg, &[a, e, r]) {
                prop_assert!(in_sector_by(&cfg, &[a, e, r], 2.0));
            }
        }

        /// The filter's angle-free test is the shrunk sector test, for the
        /// paper's sector and for a narrow, tall one.
        #[test]
        fn holds_is_the_shrunk_sector_test(
            a in -3.1f64..3.1, e in -1.5f64..1.5, r in 0.0f64..80.0,
            theta in -0.8f64..0.8, psi in -7.0f64..7.0,
            margin in 0.0f64..10.0, narrow in proptest::bool::ANY,
        ) {
            let mut cfg = SonarConfig { offset: 0.5, ..SonarConfig::default() };
            if narrow {
                cfg.half_azimuth = 0.3;
                cfg.half_elevation = 1.4;
            }
            let uuv = UuvState { pose: [3.0, -2.0, -50.0, theta, psi], vel: [0.0; 5] };
            let view = Viewpoint::new(&cfg, &uuv);
            let p = view.point(&[a, e, r]);
            prop_assert_eq!(
                view.holds(&cfg, &p, margin),
                in_sector_by(&cfg, &view.polar(&p), -margin)
            );
        }
    }

    /// The reading likelihood is the distribution the sim draws from: readings
    /// [`sense`] draws at a fixed geometry, converted back to [A, E, R] as a
    /// receiver does, fall into bins as often as the likelihood integrated over
    /// each bin says (a χ² test), and the likelihood integrates to one. The
    /// geometry is noisy enough (level 0.75) that one reading in ten comes from
    /// a negative R′ or an angle past ±π/2, so every family of preimages counts.
    #[test]
    fn readings_follow_the_likelihood() {
        use std::f64::consts::{FRAC_PI_2, PI};
        let cfg = SonarConfig::default();
        let uuv = UuvState {
            pose: [10.0, 20.0, -50.0, 0.2, 0.7],
            vel: [0.0; 5],
        };
        let view = Viewpoint::new(&cfg, &uuv);
        let truth = [0.4, -0.3, 45.0];
        assert!((noise_level(&cfg, &truth) - 0.75).abs() < 1e-12);
        let target = view.point(&truth);
        let edges = [
            vec![-PI, 0.0, 0.25, 0.4, 0.55, 0.8, PI],
            vec![-FRAC_PI_2, -0.6, -0.4, -0.3, -0.2, 0.0, FRAC_PI_2],
            vec![0.0, 10.0, 30.0, 45.0, 60.0, 80.0, 250.0],
        ];
        let bin = |y: &[f64; 3]| -> [usize; 3] {
            std::array::from_fn(|k| {
                edges[k]
                    .windows(2)
                    .position(|w| y[k] < w[1])
                    .unwrap_or(edges[k].len() - 2)
            })
        };
        let n = [6, 6, 6];
        let index = |b: [usize; 3]| (b[0] * n[1] + b[1]) * n[2] + b[2];
        let draws = 20_000;
        let mut observed = vec![0.0; 216];
        let mut rng = stream(7, "likelihood-test", 0);
        let mut folded = 0;
        for _ in 0..draws {
            let k = sense(&cfg, &uuv, &target, &mut rng);
            assert_eq!(k[0], 1.0);
            let y = view.polar(&Vec3::new(k[1], k[2], k[3]));
            folded += usize::from(
                Reading::new(&cfg, &view, &Vec3::new(k[1], k[2], k[3]))
                    .preimages
                    .len()
                    > 1,
            );
            observed[index(bin(&y))] += 1.0;
        }
        assert!(
            folded > draws / 20,
            "only {folded} readings had more than one preimage"
        );
        // Midpoint quadrature over each bin, at a fraction of each standard
        // deviation: (node, weight, bin index along the axis) per axis.
        let step = [0.05, 0.04, 5.0];
        let nodes: [Vec<(f64, f64, usize)>; 3] = std::array::from_fn(|k| {
            edges[k]
                .windows(2)
                .enumerate()
                .flat_map(|(b, w)| {
                    let count = ((w[1] - w[0]) / step[k]).ceil() as usize;
                    let h = (w[1] - w[0]) / count as f64;
                    (0..count).map(move |i| (w[0] + (i as f64 + 0.5) * h, h, b))
                })
                .collect()
        });
        let mut expected = vec![0.0; 216];
        let mut total = 0.0;
        for &(a, ha, ba) in &nodes[0] {
            for &(e, he, be) in &nodes[1] {
                for &(r, hr, br) in &nodes[2] {
                    let reading = Reading::new(&cfg, &view, &view.point(&[a, e, r]));
                    let p = reading.density(&cfg, &truth, &[0.0; 3]) * ha * he * hr;
                    total += p;
                    expected[index([ba, be, br])] += p;
                }
            }
        }
        assert!(
            (total - 1.0).abs() < 0.01,
            "the likelihood integrates to {total}"
        );
        let (mut chi2, mut dof) = (0.0, 0);
        for (o, e) in observed.iter().zip(&expected) {
            let e = e * draws as f64;
            if e >= 5.0 {
                chi2 += (o - e) * (o - e) / e;
                dof += 1;
            }
        }
        let dof = (dof - 1) as f64;
        // Four standard deviations of χ² above its mean: failing by chance
        // has a probability below 10⁻⁴ (and this draw is fixed by its seed).
        assert!(dof >= 20.0, "{dof} bins");
        assert!(
            chi2 < dof + 4.0 * (2.0 * dof).sqrt(),
            "χ² {chi2:.1} on {dof} degrees of freedom"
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
