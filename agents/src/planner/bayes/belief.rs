//! The `bayes` planner's belief: where the target is, as a grid of weights
//! over the target's *initial* state.
//!
//! A state is a cell of the formation's part of the target region (where the
//! target may start) and a motion layer (a velocity the target may drift at).
//! The sim moves a drifting target at constant velocity and reflects it off
//! the region's walls axis by axis, so a state's position at any time is its
//! start moved on and folded back into the region ([`fold`]): the belief over
//! initial states never has to be moved, and a report is applied exactly at
//! its own tick however late it arrives. A static target has one layer.
//!
//! Every report updates the weights with the sonar's own model
//! (`hhma_sim::sonar`, which the sim senses with):
//! - *no detection*: the sonar detects if and only if the target is inside
//!   its sector, so every state inside the sector at the report's tick is
//!   cleared (kept at [`P_MISS`], so that a model error can be recovered
//!   from). Only states whose cell lies wholly inside count: the sector is
//!   shrunk by the cell's half-diagonal and by how far the layers'
//!   discretisation of the drift may have carried the target off its state;
//! - *detection*: the sector grown by the same margin, times Eq. 4's reading
//!   likelihood ([`Reading::density`]).
//!
//! Each (UUV, tick) report is applied once; duplicates and late copies of a
//! report already applied change nothing.

use hhma_links::msg::UuvReport;
use hhma_sim::config::{DriftDraw, Scenario};
use hhma_sim::geom::Vec3;
use hhma_sim::sonar::{in_sector_by, Reading, SonarConfig, Viewpoint};
use hhma_sim::uuv::UuvState;
use std::collections::BTreeSet;
use std::ops::Range;

/// At most this many states (cells × layers): the cell size follows, so a
/// drifting target's layers cost resolution, not time.
const STATE_BUDGET: usize = 12_000;
/// Directions a drifting target's layers are spread over.
const DIRECTIONS: usize = 12;
/// Speeds a drift drawn `up-to` its bound is spread over.
const SPEEDS: usize = 3;
/// What a state inside a report's cleared sector keeps of its weight.
const P_MISS: f64 = 0.02;
/// A state outside every possible sector of a detection keeps this fraction
/// of the largest likelihood.
const OUTSIDE_DETECTION: f64 = 1e-6;

/// Folds `x` into [lo, hi] as a point moving along the axis and reflected by
/// both walls would be; the second value is the sign its velocity then has.
pub fn fold(x: f64, lo: f64, hi: f64) -> (f64, f64) {
    let span = hi - lo;
    if span <= 0.0 {
        return (lo, 1.0);
    }
    let u = (x - lo).rem_euclid(2.0 * span);
    if u > span {
        (hi - (u - span), -1.0)
    } else {
        (lo + u, 1.0)
    }
}

/// The belief of one formation's USV.
#[derive(Clone, Debug)]
pub struct Belief {
    /// Cell centres, x fastest, then y, then z.
    centres: Vec<Vec3>,
    lo: Vec3,
    cell: Vec3,
    n: [usize; 3],
    /// Where a drifting target reflects: the whole target region.
    walls: (Vec3, Vec3),
    layers: Vec<Vec3>,
    /// Weights, layer by layer, summing to 1.
    weights: Vec<f64>,
    sonar: SonarConfig,
    dt: f64,
    /// The largest distance from a cell's centre to its corners (m).
    half_diagonal: f64,
    /// How fast the layers' discretisation lets the target drift off its
    /// state (m/s).
    spread: f64,
    applied: BTreeSet<(usize, u64)>,
    likelihood: Vec<f64>,
}

impl Belief {
    /// A uniform belief over formation `f`'s part of the target region, with
    /// the scenario's sonar and drift bound.
    pub fn new(sc: &Scenario, f: usize) -> Self {
        let (lo, hi) = sc.target_box_of(f);
        let (layers, spread) = motion_layers(sc.target.drift_speed, sc.target.drift_draw);
        let size = hi - lo;
        let volume = size.x.max(1.0) * size.y.max(1.0) * size.z.max(1.0);
        let side = (volume / (STATE_BUDGET / layers.len()) as f64).cbrt();
        let n: [usize; 3] = std::array::from_fn(|k| ((size[k] / side).ceil() as usize).max(1));
        let cell = Vec3::from_fn(|k, _| size[k] / n[k] as f64);
        let mut centres = Vec::with_capacity(n[0] * n[1] * n[2]);
        for z in 0..n[2] {
            for y in 0..n[1] {
                for x in 0..n[0] {
                    let i = Vec3::new(x as f64 + 0.5, y as f64 + 0.5, z as f64 + 0.5);
                    centres.push(lo + cell.component_mul(&i));
                }
            }
        }
        let states = centres.len() * layers.len();
        Belief {
            centres,
            lo,
            cell,
            n,
            walls: sc.target_box(),
            layers,
            weights: vec![1.0 / states as f64; states],
            sonar: sc.sonar.clone(),
            dt: sc.mission.dt,
            half_diagonal: cell.norm() / 2.0,
            spread,
            applied: BTreeSet::new(),
            likelihood: vec![0.0; states],
        }
    }

    /// Cells per axis.
    pub fn shape(&self) -> [usize; 3] {
        self.n
    }

    /// A cell's size (m).
    pub fn cell(&self) -> Vec3 {
        self.cell
    }

    /// The centre of cell `c`.
    pub fn centre(&self, c: usize) -> Vec3 {
        self.centres[c]
    }

    /// The cell holding `p` (clamped into the grid).
    pub fn cell_of(&self, p: &Vec3) -> usize {
        let i: [usize; 3] = std::array::from_fn(|k| {
            (((p[k] - self.lo[k]) / self.cell[k]).floor().max(0.0) as usize).min(self.n[k] - 1)
        });
        (i[2] * self.n[1] + i[1]) * self.n[0] + i[0]
    }

    /// Where state `s` (cell, layer) is at time `t` (s), and its velocity then.
    fn state_at(&self, s: usize, t: f64) -> (Vec3, Vec3) {
        let cells = self.centres.len();
        let (c, v) = (self.centres[s % cells], self.layers[s / cells]);
        let (lo, hi) = &self.walls;
        let mut p = c;
        let mut vel = v;
        for k in 0..3 {
            if v[k] != 0.0 {
                let (x, sign) = fold(c[k] + v[k] * t, lo[k], hi[k]);
                p[k] = x;
                vel[k] *= sign;
            }
        }
        (p, vel)
    }

    /// Applies one report of UUV `uuv` (0-based); `false` when that UUV's
    /// report of that tick was applied before.
    pub fn apply(&mut self, uuv: usize, report: &UuvReport) -> bool {
        if !self.applied.insert((uuv, report.tick)) {
            return false;
        }
        let state = UuvState {
            pose: report.pose.map(f64::from),
            vel: [0.0; 5],
        };
        let view = Viewpoint::new(&self.sonar, &state);
        let t = report.tick as f64 * self.dt;
        let margin = self.half_diagonal + self.spread * t;
        let reach = self.sonar.range + self.sonar.offset.abs() + margin;
        if report.detected() {
            let k = report.kappa.map(f64::from);
            let reading = Reading::new(&self.sonar, &view, &Vec3::new(k[1], k[2], k[3]));
            self.detection(&view, &reading, t, margin, reach);
        } else if margin < self.sonar.range {
            self.clearance(&view, t, margin, reach);
        }
        let total: f64 = self.weights.iter().sum();
        if total > 0.0 && total.is_finite() {
            self.weights.iter_mut().for_each(|w| *w /= total);
        } else {
            let uniform = 1.0 / self.weights.len() as f64;
            self.weights.iter_mut().for_each(|w| *w = uniform);
        }
        true
    }

    /// The states that may lie within `reach` of `from`, as runs of
    /// consecutive indices: for a static target, the part of each row of
    /// cells inside the ball (a report's sector touches a fraction of the
    /// grid); for a drifting one, whose states move, every state.
    fn near(&self, from: &Vec3, reach: f64) -> Vec<Range<usize>> {
        if !self.is_static() {
            return std::iter::once(0..self.weights.len()).collect();
        }
        let [nx, ny, nz] = self.n;
        let index = |x: f64| ((x - self.lo.x) / self.cell.x).floor();
        let mut rows = Vec::new();
        for z in 0..nz {
            for y in 0..ny {
                let row = (z * ny + y) * nx;
                let centre = self.centres[row];
                let rest =
                    reach * reach - (centre.y - from.y).powi(2) - (centre.z - from.z).powi(2);
                if rest < 0.0 {
                    continue;
                }
                let dx = rest.sqrt();
                let x0 = index(from.x - dx).clamp(0.0, nx as f64) as usize;
                let x1 = (index(from.x + dx) + 1.0).clamp(0.0, nx as f64) as usize;
                if x0 < x1 {
                    rows.push(row + x0..row + x1);
                }
            }
        }
        rows
    }

    /// No detection: every state wholly inside the sector keeps [`P_MISS`].
    fn clearance(&mut self, view: &Viewpoint, t: f64, margin: f64, reach: f64) {
        for s in self.near(&view.position(), reach).into_iter().flatten() {
            let (p, _) = self.state_at(s, t);
            if view.holds(&self.sonar, &p, margin) {
                self.weights[s] *= P_MISS;
            }
        }
    }

    /// A detection: the grown sector times the reading's likelihood.
    fn detection(&mut self, view: &Viewpoint, reading: &Reading, t: f64, margin: f64, reach: f64) {
        let mut best: f64 = 0.0;
        self.likelihood.iter_mut().for_each(|l| *l = 0.0);
        for s in self.near(&view.position(), reach).into_iter().flatten() {
            let (p, _) = self.state_at(s, t);
            let l = if (p - view.position()).norm_squared() > reach * reach {
                0.0
            } else {
                let aer = view.polar(&p);
                if in_sector_by(&self.sonar, &aer, margin) {
                    // A cell's size blurs its hypothesis: at least a cell
                    // across in range and in the angles it subtends.
                    let r = aer[2].max(margin);
                    let floor = [margin / (r * aer[1].cos()).max(margin), margin / r, margin];
                    reading.density(&self.sonar, &aer, &floor)
                } else {
                    0.0
                }
            };
            self.likelihood[s] = l;
            best = best.max(l);
        }
        let least = best * OUTSIDE_DETECTION;
        for (w, l) in self.weights.iter_mut().zip(&self.likelihood) {
            *w *= l.max(least);
        }
    }

    /// The weight of each cell at time `t` (s): where the target may be now.
    pub fn now(&self, t: f64) -> Vec<f64> {
        let cells = self.centres.len();
        if self.is_static() {
            return self.weights.clone();
        }
        let mut h = vec![0.0; cells];
        for (s, w) in self.weights.iter().enumerate() {
            let (p, _) = self.state_at(s, t);
            h[self.cell_of(&p)] += w;
        }
        h
    }

    fn is_static(&self) -> bool {
        self.layers == [Vec3::zeros()]
    }

    /// The mean velocity of the target at time `t` (zero for a static one).
    pub fn velocity(&self, t: f64) -> Vec3 {
        if self.is_static() {
            return Vec3::zeros();
        }
        (0..self.weights.len())
            .map(|s| self.state_at(s, t).1 * self.weights[s])
            .sum()
    }
}

/// The velocities of a drifting target's layers, and how fast the target may
/// drift off the nearest one (m/s): half the angle between two directions at
/// the largest speed, and half the step between two speeds.
fn motion_layers(speed: f64, draw: DriftDraw) -> (Vec<Vec3>, f64) {
    if speed <= 0.0 {
        return (vec![Vec3::zeros()], 0.0);
    }
    let speeds: Vec<f64> = match draw {
        DriftDraw::Exact => vec![speed],
        DriftDraw::UpTo => (0..SPEEDS)
            .map(|k| speed * (k as f64 + 0.5) / SPEEDS as f64)
            .collect(),
    };
    let step = std::f64::consts::TAU / DIRECTIONS as f64;
    let layers = speeds
        .iter()
        .flat_map(|&v| {
            (0..DIRECTIONS).map(move |d| {
                let a = d as f64 * step;
                Vec3::new(a.cos(), a.sin(), 0.0) * v
            })
        })
        .collect();
    let across = speed * (step / 2.0).sin();
    let along = match draw {
        DriftDraw::Exact => 0.0,
        DriftDraw::UpTo => speed / SPEEDS as f64 / 2.0,
    };
    (layers, across + along)
}

#[cfg(test)]
mod tests {
    use super::*;
    use hhma_sim::sonar::in_sector;
    use hhma_sim::target::Target;

    fn report(tick: u64, pose: [f64; 5], kappa: [f64; 4]) -> UuvReport {
        UuvReport {
            tick,
            pose: pose.map(|x| x as f32),
            vel: [0.0; 5],
            kappa: kappa.map(|x| x as f32),
        }
    }

    fn view(sc: &Scenario, pose: [f64; 5]) -> Viewpoint {
        Viewpoint::new(
            &sc.sonar,
            &UuvState {
                pose,
                vel: [0.0; 5],
            },
        )
    }

    /// One report without a detection: every cell wholly inside the sector
    /// (all eight corners inside it, as the sim tests them) keeps [`P_MISS`]
    /// of the weight of a cell the sector does not reach.
    #[test]
    fn a_swept_sector_keeps_what_the_detection_model_says() {
        let sc = Scenario::default();
        let mut b = Belief::new(&sc, 0);
        let pose = [60.0, 100.0, -100.0, 0.1, 0.3];
        assert!(b.apply(0, &report(0, pose, [0.0; 4])));
        let v = view(&sc, pose);
        let far = b.weights[b.cell_of(&Vec3::new(150.0, 50.0, -50.0))];
        let (mut cleared, mut centres_inside) = (0, 0);
        for c in 0..b.centres.len() {
            let centre = b.centre(c);
            centres_inside += usize::from(in_sector(&sc.sonar, &v.polar(&centre)));
            let w = b.weights[c] / far;
            if (w - P_MISS).abs() < 1e-9 {
                cleared += 1;
                for corner in 0..8 {
                    let d = Vec3::from_fn(|k, _| if corner >> k & 1 == 1 { 0.5 } else { -0.5 });
                    let p = centre + b.cell().component_mul(&d);
                    assert!(
                        in_sector(&sc.sonar, &v.polar(&p)),
                        "cell {c} cleared, corner {p} outside"
                    );
                }
            } else {
                assert!((w - 1.0).abs() < 1e-9, "cell {c}: {w}");
            }
        }
        assert!(
            cleared > centres_inside / 2,
            "{cleared} of {centres_inside}"
        );
    }

    /// One detection on the sonar's axis: along the axis the belief is the
    /// closed form R² · N(R′; R, σ(R)) with σ(R) = R·R/R_max (Eq. 4 on the axis,
    /// each cell's angles blurred by its size: a cell at range R meets a
    /// bearing's cone in a volume ∝ R²), and nothing beyond the sonar's range.
    #[test]
    fn one_detection_concentrates_where_the_closed_form_says() {
        let sc = Scenario::default();
        let mut b = Belief::new(&sc, 0);
        let (x0, y, z) = (40.0, 100.0, -100.0);
        let pose = [x0, y, z, 0.0, 0.0];
        b.apply(0, &report(0, pose, [1.0, x0 + 30.0, y, z]));
        let on_axis: Vec<(f64, f64)> = (0..b.centres.len())
            .filter(|&c| (b.centre(c).y - y).abs() < 1e-9 && (b.centre(c).z - z).abs() < 1e-9)
            .map(|c| (b.centre(c).x - x0, b.weights[c]))
            .collect();
        assert!(on_axis.len() > 10, "{} cells on the axis", on_axis.len());
        let closed = |r: f64| {
            let sigma = (r * r / sc.sonar.range).max(b.half_diagonal);
            let z = (30.0 - r) / sigma;
            r * r * (-0.5 * z * z).exp() / sigma
        };
        let (r_best, w_best) =
            on_axis
                .iter()
                .copied()
                .fold((0.0, 0.0), |a, c| if c.1 > a.1 { c } else { a });
        let overall = b.weights.iter().cloned().fold(0.0, f64::max);
        assert_eq!(w_best, overall, "the mode lies on the axis");
        for (r, w) in &on_axis {
            if *r > sc.sonar.range + b.half_diagonal {
                assert!(
                    w / w_best <= 2.0 * OUTSIDE_DETECTION,
                    "R {r} is outside every sector"
                );
                continue;
            }
            let want = closed(*r) / closed(r_best);
            assert!(
                (w / w_best - want).abs() < 1e-6 * want.max(1e-3),
                "R {r}: {} against {want}",
                w / w_best
            );
        }
        assert!((r_best - 30.0).abs() < 10.0, "mode at {r_best} m");
    }

    /// A report applied twice, or late after later ones, changes nothing twice:
    /// the order reports arrive in does not matter.
    #[test]
    fn late_and_duplicate_reports_change_nothing_twice() {
        let sc = Scenario::default();
        let a = report(3, [60.0, 100.0, -100.0, 0.0, 0.0], [0.0; 4]);
        let d = report(5, [70.0, 90.0, -90.0, 0.0, 0.5], [1.0, 100.0, 110.0, -95.0]);
        let mut in_order = Belief::new(&sc, 0);
        assert!(in_order.apply(0, &a) && in_order.apply(1, &d));
        let before = in_order.weights.clone();
        assert!(!in_order.apply(0, &a) && !in_order.apply(1, &d));
        assert_eq!(in_order.weights, before);
        let mut late = Belief::new(&sc, 0);
        assert!(late.apply(1, &d) && late.apply(0, &a));
        let gap = before
            .iter()
            .zip(&late.weights)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max);
        assert!(gap < 1e-15, "{gap}");
    }

    /// A drifting target's state moves as the sim moves the target: folded
    /// back by the region's walls, tick by tick.
    #[test]
    fn a_state_moves_as_the_sim_moves_the_target() {
        let (lo, hi) = (
            Vec3::new(50.0, 50.0, -150.0),
            Vec3::new(150.0, 150.0, -50.0),
        );
        let mut t = Target {
            pos: Vec3::new(60.0, 140.0, -70.0),
            vel: Vec3::new(0.9, 1.3, 0.0),
        };
        let start = t;
        for tick in 1..=400u32 {
            t.step(&lo, &hi, 0.5);
            let time = f64::from(tick) * 0.5;
            for k in 0..2 {
                let (x, sign) = fold(start.pos[k] + start.vel[k] * time, lo[k], hi[k]);
                assert!(
                    (x - t.pos[k]).abs() < 1e-9,
                    "tick {tick} axis {k}: {x} against {}",
                    t.pos[k]
                );
                assert_eq!(sign * start.vel[k], t.vel[k]);
            }
        }
    }
}
