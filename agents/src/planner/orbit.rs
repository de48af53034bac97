//! What keeps a sweep that has heard nothing from closing on itself: once no
//! fix has come for a while, the estimate's centre circles the prior's.
//!
//! π^P and the homing rules sweep around the estimate, reading only the
//! current state. While no fix comes the estimate rests on the prior, and the
//! UUVs settle into one closed orbit around it (about 25 m on the paper's
//! region, whatever the sweep circle's radius); a target off that orbit is
//! never in a sonar's sector (with a 40 m sonar, 8 % of episodes found nothing
//! in 1000 s). Moving the centre slowly on a circle about the prior's opens
//! the orbit. The circle starts 14 m out and widens by as much each turn to
//! 35 m, then narrows back, so that the sweep reaches the region's corners
//! in time (a 40 m sonar missed 1.3 % of targets in 1000 s with one fixed
//! 14 m circle, none with this). It starts only after a minute's worth of
//! reports without a fix ([`STALL_S`] of every UUV reporting each tick), so
//! a search that detects early runs as before; counting reports rather than
//! seconds keeps it off where reports are rare (a TDMA cycle of 40 s at
//! 80 bit/s), where moving the centre between two waypoints cost a tenth of
//! the finds.

use super::UuvView;
use hhma_sim::config::Scenario;
use hhma_sim::world::UUVS_PER_FORMATION;

/// Seconds of reports from every UUV without a fix before the centre starts
/// to move.
const STALL_S: f64 = 60.0;
/// The circle's first radius as a fraction of the target region's
/// horizontal half-diagonal (14 m on the paper's region), and how much it
/// widens each turn.
const OFFSET: f64 = 0.2;
/// The widest circle, as the same fraction (35 m on the paper's region).
const WIDEST: f64 = 0.5;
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
    /// New reports without a fix before the orbit starts.
    stall_reports: u64,
    /// Per UUV the sensing tick of its newest report counted.
    counted: [Option<u64>; UUVS_PER_FORMATION],
    /// New reports since the last one with a fix.
    quiet: u64,
    /// Ticks the centre has circled since the orbit last started.
    circled: u64,
    /// The widest circle's radius (m); `offset` is the narrowest's.
    widest: f64,
}

impl PriorOrbit {
    /// The orbit for formation `f` of `sc`, about its prior.
    pub fn new(sc: &Scenario, f: usize) -> Self {
        let (lo, hi) = sc.target_box_of(f);
        let dt = sc.mission.dt;
        let half_diagonal = (hi.x - lo.x).hypot(hi.y - lo.y) / 2.0;
        PriorOrbit {
            prior: sc.prior(f),
            offset: OFFSET * half_diagonal,
            turn: std::f64::consts::TAU * dt / PERIOD_S,
            stall_reports: (STALL_S / dt).ceil() as u64 * UUVS_PER_FORMATION as u64,
            counted: [None; UUVS_PER_FORMATION],
            quiet: 0,
            circled: 0,
            widest: WIDEST * half_diagonal,
        }
    }

    /// The circle's radius after `circled` ticks round it: from the offset
    /// it widens by one offset a turn to the widest, then narrows back at the
    /// same pace, and so on.
    fn radius(&self) -> f64 {
        let span = self.widest - self.offset;
        let out = self.offset * self.circled as f64 * self.turn / std::f64::consts::TAU;
        let phase = out % (2.0 * span);
        self.offset + span - (span - phase).abs()
    }

    /// `estimate` (the USV's previous one) as π^E is to see it, given the
    /// reports known this tick: unchanged while fixes come or it is narrow;
    /// otherwise one tick further round the circle about the prior's centre
    /// (east of it when on it).
    pub fn step(
        &mut self,
        uuvs: &[Option<UuvView>; UUVS_PER_FORMATION],
        estimate: [f64; 4],
    ) -> [f64; 4] {
        for (counted, v) in self.counted.iter_mut().zip(uuvs) {
            let Some(v) = v.filter(|v| counted.is_none_or(|t| t < v.report.tick)) else {
                continue;
            };
            *counted = Some(v.report.tick);
            self.quiet = if v.report.detected() {
                0
            } else {
                self.quiet + 1
            };
        }
        let p = self.prior;
        if self.quiet < self.stall_reports {
            self.circled = 0;
            return estimate;
        }
        if estimate[3] < WIDE * p[3] {
            return estimate;
        }
        let (dx, dy) = (estimate[0] - p[0], estimate[1] - p[1]);
        let d = dx.hypot(dy);
        let (ux, uy) = if d > 1e-3 {
            (dx / d, dy / d)
        } else {
            (1.0, 0.0)
        };
        let len = d + APPROACH * (self.radius() - d);
        self.circled += 1;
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
        let quiet = |tick| {
            [
                report(tick, false),
                report(tick, false),
                report(tick, false),
            ]
        };
        // The first minute of reports: the estimate is left alone.
        for tick in 0..59 {
            assert_eq!(o.step(&quiet(tick), prior), prior);
        }
        // Then it steps east by 5 % of the 14.1 m offset, turned 1/200 turn.
        let offset = 0.2 * 50.0 * 2f64.sqrt();
        let turn = std::f64::consts::TAU / 200.0;
        let e = o.step(&quiet(59), prior);
        assert!(
            (e[0] - (100.0 + 0.05 * offset * turn.cos())).abs() < 1e-9,
            "{e:?}"
        );
        assert!(
            (e[1] - (100.0 + 0.05 * offset * turn.sin())).abs() < 1e-9,
            "{e:?}"
        );
        assert_eq!(e[2..], prior[2..]);
        // On the circle it turns counter-clockwise, widening as it goes.
        let mut e = [100.0 + offset, 100.0, -100.0, 86.6];
        for tick in 60..110 {
            e = o.step(&quiet(tick), e);
        }
        let (dx, dy) = (e[0] - 100.0, e[1] - 100.0);
        let d = dx.hypot(dy);
        assert!(d > offset && d < 1.25 * offset, "{e:?}");
        assert!((dy.atan2(dx) - 50.0 * turn).abs() < 1e-9, "{e:?}");
    }

    /// The circle widens by one offset a turn from 0.2 to 0.5 of the
    /// half-diagonal (a turn and a half), then narrows back as fast.
    #[test]
    fn the_circle_widens_to_the_widest_and_back() {
        let mut o = PriorOrbit::new(&Scenario::default(), 0);
        let half_diagonal = 50.0 * 2f64.sqrt();
        let radius_after = |o: &mut PriorOrbit, ticks| {
            o.circled = ticks;
            o.radius() / half_diagonal
        };
        for (ticks, want) in [
            (0, 0.2),
            (100, 0.3),
            (300, 0.5),
            (450, 0.35),
            (600, 0.2),
            (700, 0.3),
        ] {
            let r = radius_after(&mut o, ticks);
            assert!((r - want).abs() < 1e-9, "after {ticks} ticks: {r}");
        }
    }

    #[test]
    fn a_fix_a_stale_report_or_a_narrow_estimate_keeps_the_estimate() {
        let sc = Scenario::default();
        let mut o = PriorOrbit::new(&sc, 0);
        let prior = sc.prior(0);
        // 179 new reports without a fix, then one with: the count restarts.
        for tick in 0..60 {
            let fix = tick == 59;
            let uuvs = [report(tick, false), report(tick, false), report(tick, fix)];
            assert_eq!(o.step(&uuvs, prior), prior);
        }
        // The same reports heard again (no new ones, as under a slow TDMA
        // cycle) count nothing, however long.
        let stale = [report(59, false), report(59, false), None];
        for _ in 0..500 {
            assert_eq!(o.step(&stale, prior), prior);
        }
        // 180 new quiet reports start it.
        for tick in 60..119 {
            let uuvs = [
                report(tick, false),
                report(tick, false),
                report(tick, false),
            ];
            assert_eq!(o.step(&uuvs, prior), prior);
        }
        let uuvs = [report(119, false), report(119, false), report(119, false)];
        let narrow = [120.0, 80.0, -90.0, 20.0];
        // A narrowed estimate is being pursued: never moved.
        assert_eq!(o.clone().step(&uuvs, narrow), narrow);
        assert_ne!(o.step(&uuvs, prior), prior);
    }
}
