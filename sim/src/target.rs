//! The underwater target: placed uniformly in the target region, static by default,
//! optionally drifting at constant velocity (reflected at the region's walls so it
//! never leaves the region the searchers are told about).

use crate::config::{DriftDraw, TargetConfig};
use crate::geom::Vec3;
use rand::Rng;
use serde::{Deserialize, Serialize};

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Target {
    pub pos: Vec3,
    pub vel: Vec3,
}

impl Target {
    /// A target uniform in the box [lo, hi]; when `cfg.drift_speed` > 0 it
    /// moves horizontally in a uniformly drawn direction at that speed (or,
    /// drawn `up-to`, at a speed uniform below it: drawn last, so exact
    /// episodes keep their draws).
    pub fn random<R: Rng>(lo: &Vec3, hi: &Vec3, cfg: &TargetConfig, rng: &mut R) -> Self {
        let pos = Vec3::from_fn(|k, _| rng.random_range(lo[k]..=hi[k]));
        let a: f64 = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
        let speed = match cfg.drift_draw {
            DriftDraw::Exact => cfg.drift_speed,
            DriftDraw::UpTo => rng.random_range(0.0..=cfg.drift_speed),
        };
        Target {
            pos,
            vel: Vec3::new(a.cos(), a.sin(), 0.0) * speed,
        }
    }

    /// Drifts for `dt`, reflecting off the walls of [lo, hi].
    pub fn step(&mut self, lo: &Vec3, hi: &Vec3, dt: f64) {
        self.pos += self.vel * dt;
        for k in 0..3 {
            if self.pos[k] < lo[k] {
                self.pos[k] = 2.0 * lo[k] - self.pos[k];
                self.vel[k] = -self.vel[k];
            } else if self.pos[k] > hi[k] {
                self.pos[k] = 2.0 * hi[k] - self.pos[k];
                self.vel[k] = -self.vel[k];
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::stream;

    #[test]
    fn drifting_target_stays_in_its_region() {
        let (lo, hi) = (
            Vec3::new(50.0, 50.0, -150.0),
            Vec3::new(150.0, 150.0, -50.0),
        );
        let cfg = TargetConfig {
            drift_speed: 1.5,
            drift_draw: DriftDraw::Exact,
        };
        let mut t = Target::random(&lo, &hi, &cfg, &mut stream(3, "target", 0));
        let start = t.pos;
        for _ in 0..2000 {
            t.step(&lo, &hi, 1.0);
            assert!((0..3).all(|k| t.pos[k] >= lo[k] && t.pos[k] <= hi[k]));
        }
        assert_ne!(t.pos, start);
        assert_eq!(t.pos.z, start.z, "drift is horizontal");
    }

    #[test]
    fn an_up_to_draw_spreads_speeds_below_the_bound_and_keeps_the_exact_draws() {
        let (lo, hi) = (Vec3::new(0.0, 0.0, -10.0), Vec3::new(10.0, 10.0, 0.0));
        let exact = TargetConfig {
            drift_speed: 1.0,
            drift_draw: DriftDraw::Exact,
        };
        let up_to = TargetConfig {
            drift_draw: DriftDraw::UpTo,
            ..exact.clone()
        };
        let speeds: Vec<f64> = (0..200)
            .map(|k| {
                let a = Target::random(&lo, &hi, &exact, &mut stream(k, "target", 0));
                let b = Target::random(&lo, &hi, &up_to, &mut stream(k, "target", 0));
                assert_eq!(a.pos, b.pos);
                assert!((a.vel.norm() - 1.0).abs() < 1e-12);
                assert!(
                    (a.vel.normalize() - b.vel.normalize()).norm() < 1e-9 || b.vel.norm() == 0.0
                );
                b.vel.norm()
            })
            .collect();
        assert!(speeds.iter().all(|&v| (0.0..=1.0).contains(&v)));
        let slow = speeds.iter().filter(|&&v| v < 0.5).count();
        assert!((70..130).contains(&slow), "{slow} of 200 below 0.5 m/s");
    }
}
