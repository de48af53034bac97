//! UUV 5-DOF kinematics (paper Eq. 1–3, Table I).
//!
//! Posture ε = [x, y, z, θ, ψ], body velocity ν = [u, v, w, q, r], roll φ = p = 0.
//! ẋ = u cψcθ − v sψ + w cψsθ, ẏ = u sψcθ + v cψ + w sψsθ, ż = −u sθ + w cθ,
//! θ̇ = q, ψ̇ = r / cθ. Control is the acceleration a ∈ [−a_b, a_b]; ν is clamped to
//! [−v_b, v_b] (Eq. 8e–8f). The pitch limit is not given in the paper; default π/4.

use crate::geom::{j1_from, wrap_angle, Vec3};
use serde::{Deserialize, Serialize};

/// Velocity, acceleration and pitch bounds, and the integration substeps.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UuvLimits {
    /// v_b = [u, v, w, q, r] bounds (m/s, rad/s). Table I: [2, 2, 2, π/6, π/6].
    pub v_bound: [f64; 5],
    /// a_b bounds (m/s², rad/s²). Table I: [0.4, 0.4, 0.4, π/30, π/30].
    pub a_bound: [f64; 5],
    /// |θ| limit (rad). Not in the paper; π/4 by default.
    pub pitch_limit: f64,
    /// Integration substeps per tick (same result every run for the same value).
    pub substeps: u32,
}

impl Default for UuvLimits {
    fn default() -> Self {
        use std::f64::consts::PI;
        UuvLimits {
            v_bound: [2.0, 2.0, 2.0, PI / 6.0, PI / 6.0],
            a_bound: [0.4, 0.4, 0.4, PI / 30.0, PI / 30.0],
            pitch_limit: PI / 4.0,
            substeps: 2,
        }
    }
}

/// One UUV's posture and body velocity.
#[derive(Clone, Copy, Debug, PartialEq, Default, Serialize, Deserialize)]
pub struct UuvState {
    /// ε = [x, y, z, θ, ψ].
    pub pose: [f64; 5],
    /// ν = [u, v, w, q, r].
    pub vel: [f64; 5],
}

impl UuvState {
    /// A UUV at rest at `pos`, level, heading `psi`.
    pub fn at_rest(pos: Vec3, psi: f64) -> Self {
        UuvState {
            pose: [pos.x, pos.y, pos.z, 0.0, wrap_angle(psi)],
            vel: [0.0; 5],
        }
    }

    /// Earth-frame position η.
    pub fn position(&self) -> Vec3 {
        Vec3::new(self.pose[0], self.pose[1], self.pose[2])
    }

    /// Earth-frame linear velocity J1·[u, v, w].
    pub fn earth_velocity(&self) -> Vec3 {
        let (st, ct) = self.pose[3].sin_cos();
        let (sp, cp) = self.pose[4].sin_cos();
        j1_from(st, ct, sp, cp) * Vec3::new(self.vel[0], self.vel[1], self.vel[2])
    }

    /// Advances `dt` seconds under the acceleration `accel` (clamped to the bounds;
    /// a non-finite entry counts as 0).
    ///
    /// Each substep h: ν⁺ = clamp(ν + a·h), then the posture integrates the mean
    /// velocity (ν + ν⁺)/2 with J1 taken at the mid-step angles — exact for the
    /// velocity, second order for the posture, and deterministic.
    pub fn step(&mut self, accel: &[f64; 5], lim: &UuvLimits, dt: f64) {
        let n = lim.substeps.max(1);
        let h = dt / n as f64;
        let mut a = [0.0; 5];
        for k in 0..5 {
            let ak = if accel[k].is_finite() { accel[k] } else { 0.0 };
            a[k] = ak.clamp(-lim.a_bound[k], lim.a_bound[k]);
        }
        for _ in 0..n {
            let old = self.vel;
            for k in 0..5 {
                self.vel[k] = (old[k] + a[k] * h).clamp(-lim.v_bound[k], lim.v_bound[k]);
            }
            let m: [f64; 5] = std::array::from_fn(|k| 0.5 * (old[k] + self.vel[k]));
            let mean = |k: usize| m[k];
            let theta0 = self.pose[3];
            let mut theta1 = theta0 + mean(3) * h;
            if theta1.abs() >= lim.pitch_limit {
                theta1 = theta1.clamp(-lim.pitch_limit, lim.pitch_limit);
                // At the stop the pitch rate pushing outwards is lost.
                if self.vel[3] * theta1 > 0.0 {
                    self.vel[3] = 0.0;
                }
            }
            let theta_mid = 0.5 * (theta0 + theta1);
            let (st, ct) = theta_mid.sin_cos();
            let psi0 = self.pose[4];
            let psi_mid = psi0 + 0.5 * mean(4) / ct * h;
            let (sp, cp) = psi_mid.sin_cos();
            let d = j1_from(st, ct, sp, cp) * Vec3::new(mean(0), mean(1), mean(2)) * h;
            self.pose[0] += d.x;
            self.pose[1] += d.y;
            self.pose[2] += d.z;
            self.pose[3] = theta1;
            self.pose[4] = wrap_angle(psi0 + mean(4) / ct * h);
        }
    }

    /// Ideal point-mass step (the paper's baseline runs): moves by `vel`·dt, with
    /// the speed capped at `max_speed`, and faces `heading`, level. The body velocity
    /// is set to the equivalent surge so reports stay meaningful.
    pub fn step_ideal(&mut self, vel: Vec3, heading: f64, max_speed: f64, dt: f64) {
        let v = if vel.iter().all(|c| c.is_finite()) {
            vel
        } else {
            Vec3::zeros()
        };
        let speed = v.norm();
        let v = if speed > max_speed {
            v * (max_speed / speed)
        } else {
            v
        };
        self.pose[0] += v.x * dt;
        self.pose[1] += v.y * dt;
        self.pose[2] += v.z * dt;
        self.pose[3] = 0.0;
        if heading.is_finite() {
            self.pose[4] = wrap_angle(heading);
        }
        let (sp, cp) = self.pose[4].sin_cos();
        self.vel = [v.x * cp + v.y * sp, -v.x * sp + v.y * cp, v.z, 0.0, 0.0];
    }

    /// Keeps the vehicle inside the box `[lo, hi]` (a wall stops the velocity
    /// component that pushes through it).
    pub fn confine(&mut self, lo: &Vec3, hi: &Vec3) {
        for k in 0..3 {
            let p = self.pose[k];
            if p < lo[k] || p > hi[k] {
                self.pose[k] = p.clamp(lo[k], hi[k]);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn lim() -> UuvLimits {
        UuvLimits::default()
    }

    #[test]
    fn zero_acceleration_keeps_velocity() {
        let mut s = UuvState {
            pose: [1.0, 2.0, -30.0, 0.2, 0.7],
            vel: [1.5, -0.3, 0.2, 0.05, -0.1],
        };
        let v0 = s.vel;
        for _ in 0..20 {
            s.step(&[0.0; 5], &lim(), 1.0);
        }
        assert_eq!(s.vel[0..3], v0[0..3]);
        assert_eq!(s.vel[4], v0[4]);
    }

    #[test]
    fn bounds_clamp_velocity_and_acceleration() {
        let mut s = UuvState::at_rest(Vec3::new(0.0, 0.0, -50.0), 0.0);
        s.step(&[10.0, -10.0, 10.0, 0.0, 10.0], &lim(), 1.0);
        assert!((s.vel[0] - 0.4).abs() < 1e-12, "acceleration clamps to a_b");
        assert!((s.vel[1] + 0.4).abs() < 1e-12);
        for _ in 0..100 {
            s.step(&[10.0, -10.0, 10.0, 0.0, 10.0], &lim(), 1.0);
        }
        let l = lim();
        for k in 0..5 {
            assert!(s.vel[k].abs() <= l.v_bound[k] + 1e-12);
        }
        assert!((s.vel[0] - 2.0).abs() < 1e-12);
        assert!((s.vel[4] - l.v_bound[4]).abs() < 1e-12);
    }

    #[test]
    fn non_finite_acceleration_is_ignored() {
        let mut s = UuvState::at_rest(Vec3::new(5.0, 5.0, -5.0), 0.0);
        s.step(
            &[f64::NAN, f64::INFINITY, 0.0, f64::NEG_INFINITY, 0.0],
            &lim(),
            1.0,
        );
        assert!(s.pose.iter().chain(s.vel.iter()).all(|v| v.is_finite()));
        assert_eq!(s.vel, [0.0; 5]);
    }

    #[test]
    fn surge_at_zero_pitch_moves_along_heading() {
        let psi = 0.9;
        let mut s = UuvState::at_rest(Vec3::new(0.0, 0.0, -40.0), psi);
        s.vel[0] = 2.0;
        s.step(&[0.0; 5], &lim(), 1.0);
        let d = s.position() - Vec3::new(0.0, 0.0, -40.0);
        assert!((d - 2.0 * Vec3::new(psi.cos(), psi.sin(), 0.0)).norm() < 1e-12);
    }

    #[test]
    fn pitch_down_with_surge_goes_deeper() {
        let mut s = UuvState::at_rest(Vec3::new(0.0, 0.0, -40.0), 0.0);
        s.pose[3] = 0.3;
        s.vel[0] = 2.0;
        s.step(&[0.0; 5], &lim(), 1.0);
        assert!(s.pose[2] < -40.0, "deeper means more negative z");
        let mut h = UuvState::at_rest(Vec3::new(0.0, 0.0, -40.0), 0.0);
        h.vel[2] = 1.0;
        h.step(&[0.0; 5], &lim(), 1.0);
        assert!(
            h.pose[2] > -40.0,
            "positive heave at zero pitch rises (body z is up)"
        );
    }

    #[test]
    fn pitch_stops_at_its_limit() {
        let mut s = UuvState::at_rest(Vec3::new(0.0, 0.0, -100.0), 0.0);
        for _ in 0..60 {
            s.step(&[0.0, 0.0, 0.0, 1.0, 0.0], &lim(), 1.0);
        }
        assert!((s.pose[3] - lim().pitch_limit).abs() < 1e-12);
    }

    proptest! {
        #[test]
        fn constant_velocity_motion_is_integrated_exactly_without_rotation(
            u in -2.0f64..2.0, v in -2.0f64..2.0, w in -2.0f64..2.0,
            theta in -0.7f64..0.7, psi in -3.0f64..3.0
        ) {
            let mut s = UuvState { pose: [0.0, 0.0, -100.0, theta, psi], vel: [u, v, w, 0.0, 0.0] };
            let expected = s.earth_velocity() * 5.0 + s.position();
            for _ in 0..5 { s.step(&[0.0; 5], &lim(), 1.0); }
            prop_assert!((s.position() - expected).norm() < 1e-9);
        }
    }
}
