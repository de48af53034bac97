//! The target's motion, as the USV estimates it: a constant-velocity Kalman
//! filter on the horizontal plane, fed with the UUVs' sonar fixes, that moves
//! the estimate on between fixes.
//!
//! A drifting target keeps a constant horizontal velocity and bounces off the
//! walls of the target region (hhma-sim's `Target`); the scenario's
//! `target.drift_speed` is the known bound on its speed. π^E and the homing
//! rules only see the latest fixes and the previous estimate, so without a
//! motion model the estimate trails a drifting target by its speed times the
//! time since the last fix. Filtering the fixes themselves (not the estimate's
//! corrections, which are mostly convergence and sonar noise) gives a
//! velocity whose step the pipeline adds to O^E(t−1) before π^E runs: the
//! Kalman prediction step, with π^E as the update. A static target (bound 0)
//! gets no tracker at all, so the paper's scenario is untouched.

use super::homing::fix_sigma;
use super::UuvView;
use hhma_sim::config::Scenario;
use hhma_sim::sonar::SonarConfig;
use hhma_sim::world::UUVS_PER_FORMATION;
use nalgebra::{Matrix2, Matrix2x4, Matrix4, Vector2, Vector4};

/// Acceleration noise of the constant-velocity model ((m/s²)²): the target
/// turns only at the walls, which are handled apart.
const ACCEL_NOISE: f64 = 1e-4;
/// Fixes whose innovation is this unlikely (χ² with 2 degrees of freedom,
/// 99.9 %) are sonar outliers, not motion.
const GATE: f64 = 13.8;

/// The horizontal state [x, y, vx, vy] (earth frame) and its covariance.
#[derive(Clone, Debug)]
struct Track {
    x: Vector4<f64>,
    p: Matrix4<f64>,
    /// The tick the state is predicted to.
    tick: u64,
}

/// One formation's estimate of the target's velocity.
#[derive(Clone, Debug)]
pub struct DriftTracker {
    max_speed: f64,
    dt: f64,
    sonar: SonarConfig,
    /// The target region's horizontal walls (earth frame).
    lo: [f64; 2],
    hi: [f64; 2],
    /// Per UUV the sensing tick of the last report whose fix was used, so a
    /// stale report is not counted twice.
    used: [Option<u64>; UUVS_PER_FORMATION],
    track: Option<Track>,
}

impl DriftTracker {
    /// The tracker for `sc`, or `None` when its target does not drift.
    pub fn for_scenario(sc: &Scenario) -> Option<Self> {
        let max_speed = sc.target.drift_speed;
        if max_speed <= 0.0 {
            return None;
        }
        let (lo, hi) = sc.target_box();
        Some(DriftTracker {
            max_speed,
            dt: sc.mission.dt,
            sonar: sc.sonar.clone(),
            lo: [lo.x, lo.y],
            hi: [hi.x, hi.y],
            used: [None; UUVS_PER_FORMATION],
            track: None,
        })
    }

    /// Predicts the track to `tick`, reflecting it off the region's walls as
    /// the target is.
    fn predict(&mut self, tick: u64) {
        let Some(t) = &mut self.track else { return };
        if tick <= t.tick {
            return;
        }
        let dt = (tick - t.tick) as f64 * self.dt;
        let mut f = Matrix4::identity();
        f[(0, 2)] = dt;
        f[(1, 3)] = dt;
        let (d2, d3) = (dt * dt / 2.0, dt * dt * dt / 3.0);
        let mut q = Matrix4::zeros();
        for k in 0..2 {
            q[(k, k)] = d3;
            q[(k, k + 2)] = d2;
            q[(k + 2, k)] = d2;
            q[(k + 2, k + 2)] = dt;
        }
        t.x = f * t.x;
        t.p = f * t.p * f.transpose() + q * ACCEL_NOISE;
        for k in 0..2 {
            let (lo, hi) = (self.lo[k], self.hi[k]);
            if t.x[k] < lo || t.x[k] > hi {
                t.x[k] = if t.x[k] < lo {
                    2.0 * lo - t.x[k]
                } else {
                    2.0 * hi - t.x[k]
                };
                t.x[k + 2] = -t.x[k + 2];
                let mut s = Matrix4::identity();
                s[(k + 2, k + 2)] = -1.0;
                t.p = s * t.p * s;
            }
        }
        t.tick = tick;
    }

    /// Folds in one fix (earth frame) with standard deviation `sigma`.
    fn update(&mut self, tick: u64, fix: Vector2<f64>, sigma: f64) {
        let r = Matrix2::identity() * sigma * sigma;
        let Some(t) = &mut self.track else {
            let v = self.max_speed * self.max_speed / 2.0;
            self.track = Some(Track {
                x: Vector4::new(fix.x, fix.y, 0.0, 0.0),
                p: Matrix4::from_diagonal(&Vector4::new(sigma * sigma, sigma * sigma, v, v)),
                tick,
            });
            return;
        };
        let h = Matrix2x4::new(1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0);
        let innovation = fix - h * t.x;
        let s = h * t.p * h.transpose() + r;
        let Some(s_inv) = s.try_inverse() else { return };
        if (innovation.transpose() * s_inv * innovation)[0] > GATE {
            return;
        }
        let k = t.p * h.transpose() * s_inv;
        t.x += k * innovation;
        t.p = (Matrix4::identity() - k * h) * t.p;
        let v = Vector2::new(t.x[2], t.x[3]);
        if v.norm() > self.max_speed {
            let v = v * (self.max_speed / v.norm());
            (t.x[2], t.x[3]) = (v.x, v.y);
        }
    }

    /// Takes in this tick's reports and returns the horizontal step (m) the
    /// target is estimated to make per tick; zero until a fix came.
    /// `estimate` is the USV's previous estimate (earth frame), which bounds
    /// how far a fix can be and so how noisy it is.
    pub fn observe(
        &mut self,
        tick: u64,
        uuvs: &[Option<UuvView>; UUVS_PER_FORMATION],
        estimate: [f64; 4],
    ) -> [f64; 2] {
        self.predict(tick);
        let prev = estimate.map(|c| c as f32);
        for (i, v) in uuvs.iter().enumerate() {
            let Some(v) = v.filter(|v| v.report.detected()) else {
                continue;
            };
            if self.used[i].is_some_and(|t| t >= v.report.tick) {
                continue;
            }
            self.used[i] = Some(v.report.tick);
            let k = &v.report.kappa;
            let sigma = fix_sigma(&self.sonar, &v.report.pose, [k[1], k[2], k[3]], &prev);
            let fix = Vector2::new(f64::from(k[1]), f64::from(k[2]));
            self.update_at(v.report.tick, tick, fix, f64::from(sigma));
        }
        match &self.track {
            Some(t) => [t.x[2] * self.dt, t.x[3] * self.dt],
            None => [0.0; 2],
        }
    }

    /// A fix sensed at `sensed` folded into a track predicted to `now`: the
    /// fix is moved on by the track's velocity over its age first.
    fn update_at(&mut self, sensed: u64, now: u64, fix: Vector2<f64>, sigma: f64) {
        let age = now.saturating_sub(sensed) as f64 * self.dt;
        let moved = match &self.track {
            Some(t) => fix + Vector2::new(t.x[2], t.x[3]) * age,
            None => fix,
        };
        self.update(now, moved, sigma);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use hhma_links::msg::UuvReport;
    use rand::Rng;

    fn drifting(speed: f64) -> Scenario {
        let mut sc = Scenario::default();
        sc.target.drift_speed = speed;
        sc
    }

    fn seeing(tick: u64, fix: [f32; 3]) -> Option<UuvView> {
        Some(UuvView {
            report: UuvReport {
                tick,
                pose: [fix[0] - 8.0, fix[1], fix[2], 0.0, 0.0],
                vel: [0.0; 5],
                kappa: [1.0, fix[0], fix[1], fix[2]],
            },
            age: 0,
        })
    }

    #[test]
    fn a_static_target_gets_no_tracker() {
        assert!(DriftTracker::for_scenario(&drifting(0.0)).is_none());
    }

    #[test]
    fn noisy_fixes_of_a_drifting_target_give_its_velocity() {
        let mut tr = DriftTracker::for_scenario(&drifting(1.0)).unwrap();
        let mut rng = hhma_sim::rng::stream(7, "test", 0);
        let (mut step, v) = ([0.0; 2], [0.6f64, -0.8]);
        for tick in 0..40u64 {
            let truth = [70.0 + v[0] * tick as f64, 120.0 + v[1] * tick as f64];
            let fix = [
                (truth[0] + rng.random_range(-1.5..1.5)) as f32,
                (truth[1] + rng.random_range(-1.5..1.5)) as f32,
                -100.0,
            ];
            let uuvs = [seeing(tick, fix), None, None];
            step = tr.observe(tick, &uuvs, [truth[0], truth[1], -100.0, 5.0]);
        }
        assert!(
            (step[0] - 0.6).abs() < 0.1 && (step[1] + 0.8).abs() < 0.1,
            "{step:?}"
        );
    }

    #[test]
    fn the_speed_stays_within_the_bound_and_a_stale_report_counts_once() {
        let mut tr = DriftTracker::for_scenario(&drifting(0.5)).unwrap();
        // Fixes 3 m apart per tick: the target cannot be that fast.
        for tick in 0..10u64 {
            let uuvs = [
                seeing(tick, [60.0 + 3.0 * tick as f32, 100.0, -100.0]),
                None,
                None,
            ];
            let step = tr.observe(tick, &uuvs, [60.0, 100.0, -100.0, 5.0]);
            assert!(step[0].hypot(step[1]) <= 0.5 + 1e-9, "{step:?}");
        }
        // The same report heard again later changes nothing but the prediction.
        let stale = [seeing(9, [87.0, 100.0, -100.0]), None, None];
        let before = tr.track.clone().unwrap();
        tr.observe(10, &stale, [87.0, 100.0, -100.0, 5.0]);
        let after = tr.track.clone().unwrap();
        assert_eq!(after.x[2], before.x[2]);
        assert!((after.x[0] - (before.x[0] + before.x[2])).abs() < 1e-9);
    }

    #[test]
    fn the_track_bounces_off_the_region_walls() {
        let mut tr = DriftTracker::for_scenario(&drifting(1.0)).unwrap();
        tr.track = Some(Track {
            x: Vector4::new(149.5, 100.0, 1.0, 0.0),
            p: Matrix4::identity(),
            tick: 0,
        });
        let step = tr.observe(1, &[None; UUVS_PER_FORMATION], [149.5, 100.0, -100.0, 5.0]);
        // The paper's region ends at x = 150: 0.5 m out, reflected to 149.5.
        let t = tr.track.as_ref().unwrap();
        assert!(
            (t.x[0] - 149.5).abs() < 1e-9 && step == [-1.0, 0.0],
            "{step:?}"
        );
    }
}
