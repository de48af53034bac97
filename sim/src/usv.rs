//! USV: planar kinematics (Eq. 6) and the formation-keeping rule (Eq. 7).
//!
//! Eq. 6b prints T^S = diag(cθ, 1, 1), which would make ẋ = cθ·u and ẏ = v with no
//! heading coupling; we read it as the standard planar kinematics
//! ẋ = u cψ − v sψ, ẏ = u sψ + v cψ, ψ̇ = r (the paper's θ^S is the heading).

use crate::geom::wrap_angle;
use nalgebra::Vector2;
use serde::{Deserialize, Serialize};

/// A planar point or vector (m).
pub type Vec2 = Vector2<f64>;

/// USV motion limits and the Eq. 7b range (none of them given in the paper).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct UsvConfig {
    /// Speed over ground (m/s).
    pub max_speed: f64,
    /// Change of velocity per second (m/s²).
    pub max_accel: f64,
    /// Turn rate (rad/s).
    pub max_yaw_rate: f64,
    /// d_max^{S2U} of Eq. 7b (m): the USV keeps every UUV of its formation closer
    /// than this.
    pub d_max: f64,
}

impl Default for UsvConfig {
    fn default() -> Self {
        UsvConfig {
            max_speed: 4.0,
            max_accel: 1.0,
            max_yaw_rate: 0.5,
            d_max: 250.0,
        }
    }
}

/// Planar state: pose [x, y, ψ] and body velocity [u, v, r].
#[derive(Clone, Copy, Debug, PartialEq, Default, Serialize, Deserialize)]
pub struct UsvState {
    pub pose: [f64; 3],
    pub vel: [f64; 3],
}

impl UsvState {
    pub fn position(&self) -> Vec2 {
        Vec2::new(self.pose[0], self.pose[1])
    }

    fn earth_velocity(&self) -> Vec2 {
        let (s, c) = self.pose[2].sin_cos();
        Vec2::new(
            self.vel[0] * c - self.vel[1] * s,
            self.vel[0] * s + self.vel[1] * c,
        )
    }

    /// Moves `dt` towards the desired earth velocity `want`: the velocity changes
    /// by at most `max_accel·dt`, the speed stays ≤ `max_speed`, and the bow turns
    /// towards the direction of travel at ≤ `max_yaw_rate` (the hull is treated as
    /// fully actuated in the plane, so sway covers what the heading lags).
    pub fn step(&mut self, want: Vec2, lim: &UsvConfig, dt: f64) {
        let want = if want.iter().all(|c| c.is_finite()) {
            want
        } else {
            Vec2::zeros()
        };
        let want = cap(want, lim.max_speed);
        let now = self.earth_velocity();
        let v = cap(now + cap(want - now, lim.max_accel * dt), lim.max_speed);
        self.pose[0] += 0.5 * (now.x + v.x) * dt;
        self.pose[1] += 0.5 * (now.y + v.y) * dt;
        let mut r = 0.0;
        if v.norm() > 0.1 {
            let err = wrap_angle(v.y.atan2(v.x) - self.pose[2]);
            r = (err / dt).clamp(-lim.max_yaw_rate, lim.max_yaw_rate);
            self.pose[2] = wrap_angle(self.pose[2] + r * dt);
        }
        let (s, c) = self.pose[2].sin_cos();
        self.vel = [v.x * c + v.y * s, -v.x * s + v.y * c, r];
    }
}

fn cap(v: Vec2, max: f64) -> Vec2 {
    let n = v.norm();
    if n > max {
        v * (max / n)
    } else {
        v
    }
}

/// Eq. 7: the surface point p minimising Σᵢ ‖(p, 0) − ηᵢ‖ subject to
/// maxᵢ ‖(p, 0) − ηᵢ‖ < d_max, for UUV positions ηᵢ = (qᵢ, zᵢ).
///
/// Each term is convex in p and each constraint is a disk ‖p − qᵢ‖ ≤ ρᵢ with
/// ρᵢ² = d_max² − zᵢ², so this is a convex problem. We run projected gradient descent
/// with backtracking (projection onto the disk intersection by Dykstra's method),
/// starting from the centroid. When no surface point is within d_max of every UUV
/// (infeasible), we return the point minimising the largest distance instead, so the
/// worst link is as short as it can be. Returns (point, feasible).
pub fn formation_point(uuvs: &[[f64; 3]], d_max: f64) -> (Vec2, bool) {
    if uuvs.is_empty() {
        return (Vec2::zeros(), true);
    }
    let q: Vec<Vec2> = uuvs.iter().map(|u| Vec2::new(u[0], u[1])).collect();
    let z2: Vec<f64> = uuvs.iter().map(|u| u[2] * u[2]).collect();
    let rho: Vec<f64> = z2.iter().map(|z2| (d_max * d_max - z2).max(-1.0)).collect();
    let feasible_set = rho.iter().all(|&r| r >= 0.0) && {
        let mm = minimax_point(&q, &z2);
        worst(&mm, &q, &z2) <= d_max
    };
    if !feasible_set {
        return (minimax_point(&q, &z2), false);
    }
    let rho: Vec<f64> = rho.iter().map(|r| r.sqrt()).collect();
    let f = |p: &Vec2| -> f64 {
        q.iter()
            .zip(&z2)
            .map(|(qi, z2)| ((p - qi).norm_squared() + z2).sqrt())
            .sum()
    };
    let grad = |p: &Vec2| -> Vec2 {
        q.iter()
            .zip(&z2)
            .map(|(qi, z2)| {
                let d = ((p - qi).norm_squared() + z2).sqrt();
                if d > 1e-9 {
                    (p - qi) / d
                } else {
                    Vec2::zeros()
                }
            })
            .sum()
    };
    let centroid = q.iter().sum::<Vec2>() / q.len() as f64;
    let mut p = project(&centroid, &q, &rho);
    let mut step = 10.0;
    let mut fp = f(&p);
    for _ in 0..200 {
        let g = grad(&p);
        if g.norm() < 1e-12 {
            break;
        }
        loop {
            let cand = project(&(p - g * step), &q, &rho);
            let fc = f(&cand);
            if fc <= fp - 1e-4 * (p - cand).norm_squared() / step || step < 1e-6 {
                if (cand - p).norm() < 1e-9 {
                    return (p, true);
                }
                p = cand;
                fp = fc;
                step *= 1.5;
                break;
            }
            step *= 0.5;
        }
    }
    (p, true)
}

/// Largest 3-D distance from the surface point `p` to the UUVs.
fn worst(p: &Vec2, q: &[Vec2], z2: &[f64]) -> f64 {
    q.iter()
        .zip(z2)
        .map(|(qi, z2)| ((p - qi).norm_squared() + z2).sqrt())
        .fold(0.0, f64::max)
}

/// Surface point minimising the largest distance to the UUVs (subgradient descent
/// on the max with a diminishing step; the objective is convex).
fn minimax_point(q: &[Vec2], z2: &[f64]) -> Vec2 {
    let mut p = q.iter().sum::<Vec2>() / q.len() as f64;
    let mut best = (worst(&p, q, z2), p);
    let scale = q.iter().map(|qi| (qi - p).norm()).fold(1.0, f64::max);
    for k in 0..400 {
        let far = q
            .iter()
            .zip(z2)
            .max_by(|a, b| {
                let da = (p - a.0).norm_squared() + a.1;
                let db = (p - b.0).norm_squared() + b.1;
                da.total_cmp(&db)
            })
            .map(|(qi, _)| *qi)
            .unwrap_or(p);
        let dir = far - p;
        if dir.norm() < 1e-12 {
            break;
        }
        p += dir.normalize() * (scale / (k as f64 + 2.0));
        let w = worst(&p, q, z2);
        if w < best.0 {
            best = (w, p);
        }
    }
    best.1
}

/// Projection onto ∩ disks(qᵢ, ρᵢ) by Dykstra's alternating projections.
fn project(x: &Vec2, q: &[Vec2], rho: &[f64]) -> Vec2 {
    let inside = |p: &Vec2| q.iter().zip(rho).all(|(qi, r)| (p - qi).norm() <= r + 1e-9);
    if inside(x) {
        return *x;
    }
    let mut p = *x;
    let mut incr = vec![Vec2::zeros(); q.len()];
    for _ in 0..500 {
        let start = p;
        for (i, (qi, r)) in q.iter().zip(rho).enumerate() {
            let y = p + incr[i];
            let d = y - qi;
            let proj = if d.norm() > *r {
                qi + d * (r / d.norm())
            } else {
                y
            };
            incr[i] = y - proj;
            p = proj;
        }
        if (p - start).norm() < 1e-10 {
            break;
        }
    }
    p
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::stream;
    use rand::Rng;

    fn brute_force(uuvs: &[[f64; 3]], d_max: f64) -> Option<f64> {
        let mut best: Option<f64> = None;
        let (mut lo, mut hi) = (Vec2::new(f64::MAX, f64::MAX), Vec2::new(f64::MIN, f64::MIN));
        for u in uuvs {
            lo = lo.inf(&Vec2::new(u[0], u[1]));
            hi = hi.sup(&Vec2::new(u[0], u[1]));
        }
        let n = 400;
        for i in 0..=n {
            for j in 0..=n {
                let p = Vec2::new(
                    lo.x + (hi.x - lo.x) * i as f64 / n as f64,
                    lo.y + (hi.y - lo.y) * j as f64 / n as f64,
                );
                let ds: Vec<f64> = uuvs
                    .iter()
                    .map(|u| ((p.x - u[0]).powi(2) + (p.y - u[1]).powi(2) + u[2] * u[2]).sqrt())
                    .collect();
                if ds.iter().all(|&d| d < d_max) {
                    let s: f64 = ds.iter().sum();
                    best = Some(best.map_or(s, |b: f64| b.min(s)));
                }
            }
        }
        best
    }

    fn total(p: &Vec2, uuvs: &[[f64; 3]]) -> f64 {
        uuvs.iter()
            .map(|u| ((p.x - u[0]).powi(2) + (p.y - u[1]).powi(2) + u[2] * u[2]).sqrt())
            .sum()
    }

    #[test]
    fn summed_distance_is_within_one_percent_of_brute_force() {
        let mut rng = stream(42, "usv-test", 0);
        let mut checked = 0;
        for _ in 0..40 {
            let uuvs: Vec<[f64; 3]> = (0..3)
                .map(|_| {
                    [
                        rng.random_range(0.0..400.0),
                        rng.random_range(0.0..400.0),
                        rng.random_range(-200.0..0.0),
                    ]
                })
                .collect();
            let d_max = 250.0;
            let (p, feasible) = formation_point(&uuvs, d_max);
            match brute_force(&uuvs, d_max) {
                Some(best) => {
                    assert!(feasible);
                    let ours = total(&p, &uuvs);
                    assert!(
                        ours <= best * 1.01,
                        "ours {ours} vs brute force {best} for {uuvs:?}"
                    );
                    let far = uuvs
                        .iter()
                        .map(|u| ((p.x - u[0]).powi(2) + (p.y - u[1]).powi(2) + u[2] * u[2]).sqrt())
                        .fold(0.0, f64::max);
                    assert!(far <= d_max + 1e-6);
                    checked += 1;
                }
                None => assert!(!feasible || total(&p, &uuvs).is_finite()),
            }
        }
        assert!(checked > 10, "only {checked} feasible cases");
    }

    #[test]
    fn infeasible_cases_minimise_the_worst_distance() {
        let uuvs = [[0.0, 0.0, -10.0], [600.0, 0.0, -10.0], [300.0, 0.0, -10.0]];
        let (p, feasible) = formation_point(&uuvs, 250.0);
        assert!(!feasible);
        assert!((p.x - 300.0).abs() < 2.0 && p.y.abs() < 2.0, "{p:?}");
    }

    #[test]
    fn step_respects_limits_and_turns_towards_travel() {
        let lim = UsvConfig::default();
        let mut s = UsvState::default();
        for _ in 0..50 {
            s.step(Vec2::new(0.0, 10.0), &lim, 1.0);
            let speed = s.vel[0].hypot(s.vel[1]);
            assert!(speed <= lim.max_speed + 1e-9);
        }
        assert!((s.pose[2] - std::f64::consts::FRAC_PI_2).abs() < 1e-6);
        assert!(s.pose[1] > 100.0);
    }
}
