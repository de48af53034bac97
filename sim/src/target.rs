//! The underwater target: placed uniformly in the target region, static by default,
//! optionally drifting at constant velocity (reflected at the region's walls so it
//! never leaves the region the searchers are told about).

use crate::geom::Vec3;
use rand::Rng;
use serde::{Deserialize, Serialize};

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Target {
    pub pos: Vec3,
    pub vel: Vec3,
}

impl Target {
    /// A target uniform in the box [lo, hi]; when `drift_speed` > 0 it moves
    /// horizontally in a uniformly drawn direction at that speed.
    pub fn random<R: Rng>(lo: &Vec3, hi: &Vec3, drift_speed: f64, rng: &mut R) -> Self {
        let pos = Vec3::from_fn(|k, _| rng.random_range(lo[k]..=hi[k]));
        let a: f64 = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
        Target {
            pos,
            vel: Vec3::new(a.cos(), a.sin(), 0.0) * drift_speed,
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
        let mut t = Target::random(&lo, &hi, 1.5, &mut stream(3, "target", 0));
        let start = t.pos;
        for _ in 0..2000 {
            t.step(&lo, &hi, 1.0);
            assert!((0..3).all(|k| t.pos[k] >= lo[k] && t.pos[k] <= hi[k]));
        }
        assert_ne!(t.pos, start);
        assert_eq!(t.pos.z, start.z, "drift is horizontal");
    }
}
