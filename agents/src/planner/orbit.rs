//! What keeps a sweep that has heard nothing from closing on itself: once no
//! fix has come for a while, the estimate's centre circles the prior's.
//!
//! π^P and the homing rules sweep around the estimate, reading only the
//! current state. While no fix comes the estimate rests on the prior, and the
//! UUVs settle into one closed orbit around it (about 25 m on the paper's
//! region, whatever the sweep circle's radius); a target off that orbit is
//! never in a sonar's sector (with a 40 m sonar, 8 % of episodes found nothing
//! in 1000 s). Moving the centre slowly on a circle about the prior's opens
//! the orbit. It starts only after [`STALL_S`] without a fix, so a search that
//! detects early runs as before.

use super::UuvView;
use hhma_sim::config::Scenario;
use hhma_sim::world::UUVS_PER_FORMATION;

/// Seconds without a fix before the centre starts to move.
const STALL_S: f64 = 60.0;
/// The circle's radius as a fraction of the target region's horizontal
/// half-diagonal (14 m on the paper's region).
const OFFSET: f64 = 0.2;
/// Fraction of the gap to that radius the centre closes per tick.
const APPROACH: f64 = 0.05;
/// One turn (s).
const PERIOD_S: f64 = 200.0;
/// Only an estimate at least this fraction of the prior's radius is moved: a
/// narrowed one is being pursued.
const WIDE: f64 = 0.7;

/// One formation's orbit of the estimate's centre.
#[derive(Clone, Debug)]
pub struct PriorOrbit {
    /// [x, y, z, r] (earth frame).
    prior: [f64; 4],
    offset: f64,
    /// Angle turned per tick (rad).
    turn: f64,
    stall_ticks: u64,
    /// The sensing tick of the newest fix heard (0 before any).
    last_fix: u64,
}

impl PriorOrbit {
    /// The orbit for formation `f` of `sc`, about its prior.
    pub fn new(sc: &Scenario, f: usize) -> Self {
        let (lo, hi) = sc.target_box_of(f);
        let dt = sc.mission.dt;
        PriorOrbit {
            prior: sc.prior(f),
            offset: OFFSET * (hi.x - lo.x).hypot(hi.y - lo.y) / 2.0,
            turn: std::f64::consts::TAU * dt / PERIOD_S,
            stall_ticks: (STALL_S / dt).ceil() as u64,
            last_fix: 0,
        }
    }

    /// `estimate` (the USV's previous one) as π^E is to see it at `tick`:
    /// unchanged while fixes come or it is narrow; otherwise one tick further
    /// round the circle about the prior's centre (east of it when on it).
    pub fn step(
        &mut self,
        tick: u64,
        uuvs: &[Option<UuvView>; UUVS_PER_FORMATION],
        estimate: [f64; 4],
    ) -> [f64; 4] {
        for v in uuvs.iter().flatten().filter(|v| v.report.detected()) {
            self.last_fix = self.last_fix.max(v.report.tick);
        }
        let p = self.prior;
        if tick < self.last_fix + self.stall_ticks || estimate[3] < WIDE * p[3] {
            return estimate;
        }
        let (dx, dy) = (estimate[0] - p[0], estimate[1] - p[1]);
        let d = dx.hypot(dy);
        let (ux, uy) = if d > 1e-3 {
            (dx / d, dy / d)
        } else {
            (1.0, 0.0)
        };
        let len = d + APPROACH * (self.offset - d);
        let (sin, cos) = self.turn.sin_cos();
        [
            p[0] + len * (cos * ux - sin * uy),
            p[1] + len * (sin * ux + cos * uy),
            estimate[2],
            estimate[3],
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use hhma_links::msg::UuvReport;

    fn report(tick: u64, detected: bool) -> Option<UuvView> {
        Some(UuvView {
            report: UuvReport {
                tick,
                pose: [50.0, 50.0, -50.0, 0.0, 0.0],
                vel: [0.0; 5],
                kappa: if detected {
                    [1.0, 60.0, 50.0, -50.0]
                } else {
                    [0.0; 4]
                },
            },
            age: 0,
        })
    }

    #[test]
    fn after_a_minute_without_a_fix_the_centre_circles_the_prior() {
        let sc = Scenario::default();
        let mut o = PriorOrbit::new(&sc, 0);
        let prior = sc.prior(0);
        let quiet = [report(0, false), None, None];
        // The first minute: the estimate is left alone.
        for tick in 0..60 {
            assert_eq!(o.step(tick, &quiet, prior), prior);
        }
        // Then it steps east by 5 % of the 14.1 m offset, turned 1/200 turn.
        let offset = 0.2 * 50.0 * 2f64.sqrt();
        let turn = std::f64::consts::TAU / 200.0;
        let e = o.step(60, &quiet, prior);
        assert!(
            (e[0] - (100.0 + 0.05 * offset * turn.cos())).abs() < 1e-9,
            "{e:?}"
        );
        assert!(
            (e[1] - (100.0 + 0.05 * offset * turn.sin())).abs() < 1e-9,
            "{e:?}"
        );
        assert_eq!(e[2..], prior[2..]);
        // On the circle it keeps its distance and turns counter-clockwise.
        let mut e = [100.0 + offset, 100.0, -100.0, 86.6];
        for tick in 61..111 {
            e = o.step(tick, &quiet, e);
        }
        let (dx, dy) = (e[0] - 100.0, e[1] - 100.0);
        assert!((dx.hypot(dy) - offset).abs() < 1e-9, "{e:?}");
        assert!((dy.atan2(dx) - 50.0 * turn).abs() < 1e-9, "{e:?}");
    }

    #[test]
    fn a_recent_fix_or_a_narrow_estimate_stops_the_orbit() {
        let sc = Scenario::default();
        let mut o = PriorOrbit::new(&sc, 0);
        let prior = sc.prior(0);
        // A fix sensed at tick 100 holds the estimate until tick 160.
        let heard = [None, report(100, true), None];
        assert_eq!(o.step(130, &heard, prior), prior);
        let quiet = [None; UUVS_PER_FORMATION];
        assert_eq!(o.step(159, &quiet, prior), prior);
        assert_ne!(o.step(160, &quiet, prior), prior);
        // A narrowed estimate is being pursued: never moved.
        let narrow = [120.0, 80.0, -90.0, 20.0];
        assert_eq!(o.step(500, &quiet, narrow), narrow);
    }
}
