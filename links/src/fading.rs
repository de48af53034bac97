//! Small-scale fading of an acoustic frame's received power: the power gain
//! |h|² of a Rayleigh or Rician channel coefficient h with E[|h|²] = 1, so
//! fading spreads the physical model's SNR around its mean without shifting it.

use crate::config::Fading;

/// The power gain of one frame from two uniforms `u1, u2 ∈ [0, 1)` (the frame's
/// draws from its sender's fading stream). h = μ + σ·(x + iy) with x, y standard
/// normals (Box–Muller), μ² = K/(K+1) the direct path and 2σ² = 1/(K+1) the
/// scatter; Rayleigh is K = 0, where the gain is −ln(1 − u1): exponential, mean 1.
pub fn gain(kind: Fading, k: f64, u1: f64, u2: f64) -> f64 {
    let k = match kind {
        Fading::None => return 1.0,
        Fading::Rayleigh => 0.0,
        Fading::Rician => k,
    };
    let r = (-2.0 * (-u1).ln_1p()).sqrt();
    let theta = std::f64::consts::TAU * u2;
    let (x, y) = (r * theta.cos(), r * theta.sin());
    let mu = (k / (k + 1.0)).sqrt();
    let sigma = (0.5 / (k + 1.0)).sqrt();
    (mu + sigma * x).powi(2) + (sigma * y).powi(2)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng;
    use rand::Rng;

    const N: usize = 100_000;

    fn draws(kind: Fading, k: f64) -> Vec<f64> {
        let mut s = rng::stream(5, "link/acoustic/fading", 1);
        (0..N)
            .map(|_| gain(kind, k, s.random(), s.random()))
            .collect()
    }

    /// Modified Bessel function I0 by its power series Σ ((z/2)^m / m!)².
    fn bessel_i0(z: f64) -> f64 {
        let (mut term, mut sum) = (1.0, 1.0);
        for m in 1..200 {
            term *= (z / 2.0) / m as f64;
            sum += term * term;
            if term * term < sum * 1e-17 {
                break;
            }
        }
        sum
    }

    /// The Rician power-gain density with E = 1:
    /// (K+1)·e^(−K)·e^(−(K+1)x)·I0(2·√(K(K+1)x)).
    fn rician_pdf(k: f64, x: f64) -> f64 {
        (k + 1.0) * (-k - (k + 1.0) * x).exp() * bessel_i0(2.0 * (k * (k + 1.0) * x).sqrt())
    }

    /// ∫₀^b f(x) dx by Simpson's rule on 20 000 intervals.
    fn integral(f: impl Fn(f64) -> f64, a: f64, b: f64) -> f64 {
        let n = 20_000;
        let h = (b - a) / n as f64;
        let mut s = f(a) + f(b);
        for i in 1..n {
            s += f(a + i as f64 * h) * if i % 2 == 1 { 4.0 } else { 2.0 };
        }
        s * h / 3.0
    }

    fn fraction_below(g: &[f64], x: f64) -> f64 {
        g.iter().filter(|&&v| v <= x).count() as f64 / g.len() as f64
    }

    fn mean_db(g: &[f64]) -> f64 {
        g.iter().map(|v| 10.0 * v.log10()).sum::<f64>() / g.len() as f64
    }

    /// Within 4.5 binomial standard deviations of the closed-form probability.
    fn assert_cdf(got: f64, want: f64) {
        let sd = (want * (1.0 - want) / N as f64).sqrt();
        assert!(
            (got - want).abs() < 4.5 * sd,
            "CDF {got}, closed form {want}"
        );
    }

    /// Rayleigh: the gain is Exp(1), so P(g ≤ x) = 1 − e^(−x) and the mean
    /// loss in dB is E[10·log10 g] = −10·γ/ln 10 = −2.5068 dB (γ Euler's constant).
    #[test]
    fn rayleigh_matches_the_closed_form() {
        let g = draws(Fading::Rayleigh, 99.0);
        let mean = g.iter().sum::<f64>() / N as f64;
        assert!((mean - 1.0).abs() < 0.015, "mean gain {mean}");
        for x in [0.1, 1.0] {
            assert_cdf(fraction_below(&g, x), 1.0 - (-x).exp());
        }
        // The dB values have a standard deviation of 5.57 dB: 4.5 σ/√N ≈ 0.08 dB.
        let want = -10.0 * 0.577_215_664_901_532_9 / std::f64::consts::LN_10;
        assert!((mean_db(&g) - want).abs() < 0.08, "{} dB", mean_db(&g));
    }

    /// Rician K = 4: CDF and mean dB loss against the density integrated numerically.
    #[test]
    fn rician_matches_its_density() {
        let k = 4.0;
        let g = draws(Fading::Rician, k);
        let mean = g.iter().sum::<f64>() / N as f64;
        assert!((mean - 1.0).abs() < 0.01, "mean gain {mean}");
        for x in [0.3, 1.2] {
            assert_cdf(
                fraction_below(&g, x),
                integral(|v| rician_pdf(k, v), 0.0, x),
            );
        }
        // 10·log10 x has an integrable log singularity at 0: start just above it.
        let want = integral(|v| 10.0 * v.log10() * rician_pdf(k, v), 1e-12, 12.0);
        assert!(
            (mean_db(&g) - want).abs() < 0.05,
            "{} vs {want} dB",
            mean_db(&g)
        );
        assert!(want < 0.0 && want > -2.5, "milder than Rayleigh: {want}");
    }

    #[test]
    fn no_fading_is_unit_gain() {
        assert_eq!(gain(Fading::None, 4.0, 0.3, 0.9), 1.0);
    }
}
