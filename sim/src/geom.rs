//! Frames and rotations.
//!
//! Earth frame O-XYZ: sea surface z = 0, z up, so depth is negative (paper Sec. III-A).
//! Body frame O'-X'Y'Z' of a UUV: X' forward; with roll φ = 0 the body→earth rotation
//! is Fossen's J1(φ = 0, θ, ψ). Paper Eq. 3b prints the (1,3) entry as cφ·sθ; with
//! φ = 0 that equals Fossen's cψ·sθ only when ψ = 0, so we use Fossen's full J1.
//! In this z-up frame a positive pitch θ tilts X' downwards: ż = −u·sθ (see tests).

use nalgebra::{Matrix3, Vector3};

/// A point or vector in the earth frame (m).
pub type Vec3 = Vector3<f64>;

/// Body→earth rotation J1(φ = 0, θ, ψ) (paper Eq. 2b with φ = 0).
pub fn j1(theta: f64, psi: f64) -> Matrix3<f64> {
    let (st, ct) = theta.sin_cos();
    let (sp, cp) = psi.sin_cos();
    j1_from(st, ct, sp, cp)
}

/// J1 from precomputed sines and cosines of θ and ψ (hot paths reuse them).
#[inline]
pub fn j1_from(st: f64, ct: f64, sp: f64, cp: f64) -> Matrix3<f64> {
    Matrix3::new(
        cp * ct,
        -sp,
        cp * st, //
        sp * ct,
        cp,
        sp * st, //
        -st,
        0.0,
        ct,
    )
}

/// Wraps an angle to (−π, π].
pub fn wrap_angle(a: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    let w = (a + PI).rem_euclid(TAU) - PI;
    if w <= -PI {
        w + TAU
    } else {
        w
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn j1_is_a_rotation(theta in -3.2f64..3.2, psi in -7.0f64..7.0) {
            let r = j1(theta, psi);
            let should_be_identity = r.transpose() * r;
            prop_assert!((should_be_identity - Matrix3::identity()).abs().max() < 1e-12);
            prop_assert!((r.determinant() - 1.0).abs() < 1e-12);
        }

        #[test]
        fn wrap_angle_stays_in_range(a in -100.0f64..100.0) {
            let w = wrap_angle(a);
            prop_assert!(w > -std::f64::consts::PI && w <= std::f64::consts::PI);
            prop_assert!(((a - w) / std::f64::consts::TAU).fract().abs() < 1e-9
                || (1.0 - ((a - w) / std::f64::consts::TAU).fract().abs()) < 1e-9);
        }
    }

    #[test]
    fn forward_axis_follows_heading_and_positive_pitch_points_down() {
        let fwd = j1(0.0, std::f64::consts::FRAC_PI_2) * Vec3::x();
        assert!((fwd - Vec3::y()).norm() < 1e-12);
        let nose_down = j1(0.3, 0.0) * Vec3::x();
        assert!(
            nose_down.z < 0.0,
            "positive pitch must point the nose deeper"
        );
    }
}
