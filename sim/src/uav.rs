//! UAV patterns (paper Sec. III-A-3): hover, or fly one of the IAMSAR search
//! patterns (expanding square, sector, parallel sweep) at a fixed altitude.
//! The UAV has no range constraint to the USVs (its RF coverage, 2.5 km, spans the
//! whole area), so its path only matters for surface observation and the plots.

use crate::usv::Vec2;
use serde::{Deserialize, Serialize};

/// Which path the UAV flies.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum UavPattern {
    Hover,
    ExpandingSquare,
    Sector,
    ParallelSweep,
}

/// UAV flight settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct UavConfig {
    pub pattern: UavPattern,
    /// Fixed altitude (m above the surface).
    pub altitude: f64,
    /// Ground speed (m/s).
    pub speed: f64,
    /// Pattern centre or hover point [x, y] (m).
    pub centre: [f64; 2],
    /// Track spacing S (m) of the expanding square and parallel sweep; sector radius.
    pub spacing: f64,
    /// Half-width of the square area the sweep patterns cover (m).
    pub extent: f64,
}

impl Default for UavConfig {
    fn default() -> Self {
        UavConfig {
            pattern: UavPattern::ExpandingSquare,
            altitude: 2000.0,
            speed: 15.0,
            centre: [100.0, 100.0],
            spacing: 50.0,
            extent: 200.0,
        }
    }
}

impl UavConfig {
    /// The pattern's waypoints in flying order (flown in a loop).
    pub fn waypoints(&self) -> Vec<Vec2> {
        let c = Vec2::new(self.centre[0], self.centre[1]);
        let s = self.spacing;
        match self.pattern {
            UavPattern::Hover => vec![c],
            UavPattern::ExpandingSquare => expanding_square(c, s, self.extent),
            UavPattern::Sector => sector(c, self.extent),
            UavPattern::ParallelSweep => parallel_sweep(c, s, self.extent),
        }
    }
}

/// IAMSAR expanding square from the datum: legs S, S, 2S, 2S, 3S, … turning 90°
/// each time, until the legs pass the extent.
pub fn expanding_square(c: Vec2, s: f64, extent: f64) -> Vec<Vec2> {
    let dirs = [
        Vec2::new(0.0, 1.0),
        Vec2::new(1.0, 0.0),
        Vec2::new(0.0, -1.0),
        Vec2::new(-1.0, 0.0),
    ];
    let mut p = c;
    let mut out = vec![p];
    let mut k = 0;
    while (p - c).amax() <= extent {
        let leg = s * (k / 2 + 1) as f64;
        p += dirs[k % 4] * leg;
        out.push(p);
        k += 1;
    }
    out
}

/// IAMSAR sector search: three legs of length `radius` through the datum, each
/// turned 120° from the last (the classic six-leg "triangle" pattern).
pub fn sector(c: Vec2, radius: f64) -> Vec<Vec2> {
    let mut out = vec![c];
    for k in 0..3 {
        let a1 = (k as f64) * 2.0 * std::f64::consts::FRAC_PI_3;
        let a2 = a1 + std::f64::consts::FRAC_PI_3;
        out.push(c + Vec2::new(a1.cos(), a1.sin()) * radius);
        out.push(c + Vec2::new(a2.cos(), a2.sin()) * radius);
        out.push(c);
    }
    out
}

/// IAMSAR parallel sweep over the square [c − extent, c + extent]²: tracks S apart,
/// the first S/2 in from the edge, flown in alternating directions.
pub fn parallel_sweep(c: Vec2, s: f64, extent: f64) -> Vec<Vec2> {
    let (lo, hi) = (c.y - extent, c.y + extent);
    let mut out = Vec::new();
    let mut x = c.x - extent + s / 2.0;
    let mut up = true;
    while x <= c.x + extent {
        let (a, b) = if up { (lo, hi) } else { (hi, lo) };
        out.push(Vec2::new(x, a));
        out.push(Vec2::new(x, b));
        x += s;
        up = !up;
    }
    out
}

/// UAV state: position (altitude fixed) and heading.
#[derive(Clone, Copy, Debug, PartialEq, Default, Serialize, Deserialize)]
pub struct UavState {
    pub pos: [f64; 3],
    pub heading: f64,
}

impl UavState {
    /// Flies at most `speed·dt` along the desired horizontal velocity.
    pub fn step(&mut self, want: Vec2, speed: f64, dt: f64) {
        let want = if want.iter().all(|c| c.is_finite()) {
            want
        } else {
            Vec2::zeros()
        };
        let n = want.norm();
        let v = if n > speed { want * (speed / n) } else { want };
        self.pos[0] += v.x * dt;
        self.pos[1] += v.y * dt;
        if n > 1e-6 {
            self.heading = v.y.atan2(v.x);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn expanding_square_legs_grow_s_s_2s_2s() {
        let w = expanding_square(Vec2::zeros(), 10.0, 35.0);
        let legs: Vec<f64> = w.windows(2).map(|p| (p[1] - p[0]).norm()).collect();
        assert_eq!(&legs[..6], &[10.0, 10.0, 20.0, 20.0, 30.0, 30.0]);
    }

    #[test]
    fn parallel_sweep_starts_half_a_track_in() {
        let w = parallel_sweep(Vec2::new(100.0, 100.0), 20.0, 100.0);
        assert_eq!(w[0], Vec2::new(10.0, 0.0));
        assert_eq!(w[2].x, 30.0);
        assert_eq!(w.len(), 20);
    }

    #[test]
    fn sector_returns_to_the_datum() {
        let w = sector(Vec2::new(5.0, 5.0), 50.0);
        assert_eq!(w.len(), 10);
        assert!(w
            .iter()
            .skip(1)
            .step_by(3)
            .all(|p| ((p - Vec2::new(5.0, 5.0)).norm() - 50.0).abs() < 1e-9));
    }
}
