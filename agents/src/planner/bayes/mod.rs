//! The `bayes` planner: a belief over the target from the sonar's own model
//! ([`Belief`]: every report, a detection or not, applied once at its own
//! tick), and MTPs that go where the belief says a detection is likeliest.
//!
//! - *Search*, while the belief is wide: the UUVs claim, one after the other,
//!   the window of the belief ([`WINDOW_S`] of travel either side of its
//!   centre) with the most weight per second of travel to it, the turn
//!   towards it included ([`TRAVEL_BIAS_S`] added to every travel time, so a
//!   far window with more weight can win over a near one); a claimed
//!   window's weight is not counted again for the UUVs after it. A UUV keeps its window until another is [`SWITCH_GAIN`] better, so
//!   its MTP changes seldom — every change is frame time on a slow modem. It
//!   is sent past its window's centre, so it crosses the window at speed with
//!   the forward-looking sonar clearing what it passes.
//! - *Pursuit*, once 90 % of the weight lies within [`PURSUE_WITHIN`] sonar
//!   ranges of the belief's mean (a detection's wedge): every UUV aims past the mean (led by the
//!   belief's mean velocity for a drifting target) along its line to it, so
//!   it crosses the target at speed with the target ahead of it, in its
//!   sector, as the success rule needs.
//!
//! The estimate it reports is the belief's mean and its 90 % radius. It reads
//! the sonar, the region, the drift bound and the UUVs' limits from the
//! scenario, and draws nothing at random.

mod belief;

use belief::Belief;

use super::{Plan, PlanInput, Planner};
use hhma_sim::config::Scenario;
use hhma_sim::geom::Vec3;
use hhma_sim::world::UUVS_PER_FORMATION;
use std::f64::consts::{PI, TAU};

/// A search window's half-width, in seconds of travel at full speed: 24 m
/// at the paper's 2 m/s. On 200 episodes a window of 0.4 sonar ranges was
/// best at 60 m; at 40 m, 0.55 and 0.6 ranges (22 and 24 m) beat 0.4 (66.1
/// and 66.2 s against 70.9); at 80 m, 0.3 and 0.4 tied: the window is the
/// ground a UUV commits to, not what its sonar sees.
const WINDOW_S: f64 = 12.0;
/// Seconds added to every travel time when windows are compared.
const TRAVEL_BIAS_S: f64 = 10.0;
/// How much better (score ratio) a new window must be before a UUV leaves
/// the one it is making for.
const SWITCH_GAIN: f64 = 1.3;
/// The shortest leg a searching UUV is sent on, in sonar ranges: the sonar
/// looks ahead, so weight beside or behind a UUV that stopped at its window
/// would never be cleared; a UUV is kept moving, and a window it has come
/// this close to is given up.
const MIN_LEG: f64 = 0.5;
/// How far past a search window's centre a UUV is sent, in sonar ranges
/// (0.7 against 0.3: 48.95 against 49.14 s on 200 paper episodes, 69.1
/// against 70.9 s with a 40 m sonar).
const SEARCH_OVERSHOOT: f64 = 0.7;
/// Pursue once the 90 % radius is below this many sonar ranges: as soon as
/// a detection has narrowed the belief to a wedge along its bearing (0.25,
/// 0.4, 0.6 and 0.8 gave 53.1, 49.9, 50.0 and 49.8 s on 200 paper episodes).
const PURSUE_WITHIN: f64 = 0.6;
/// How far past the aim point a pursuing UUV is sent, in sonar ranges.
const PURSUIT_OVERSHOOT: f64 = 0.5;
/// The steepest line a pursuing UUV crosses its aim on (rad): the geometric
/// controller keeps the bow level, so a target ahead on a line of slope α is
/// at elevation α, and must stay inside the sonar's ±60° (seed 114 of the
/// paper's scenario was missed by UUVs that dived through the target).
const STEEPEST_PURSUIT: f64 = std::f64::consts::FRAC_PI_4;
/// A steep pursuit first comes level with the aim this far short of it, in
/// sonar ranges.
const STANDOFF: f64 = 0.25;
/// A pursuing UUV this close to the waypoint beyond its aim, in sonar
/// ranges, has crossed it and is sent back through it (it used to hold
/// there for good).
const REPURSUE_WITHIN: f64 = 0.1;
/// A pursuit MTP is sent again only when its aim moved this far (m).
const PURSUIT_STEP: f64 = 1.0;
/// The credible mass of the reported radius.
const CREDIBLE: f64 = 0.9;

/// What one UUV is making for.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Aim {
    /// A search window: its centre cell and the waypoint sent for it.
    Window { cell: usize, waypoint: Vec3 },
    /// The pursuit's aim point and the waypoints sent for it: a level
    /// approach point when the line to the aim is too steep, then a point
    /// beyond the aim.
    Pursuit {
        aim: Vec3,
        approach: Option<Vec3>,
        beyond: Vec3,
    },
}

/// The Bayesian search planner of one formation's USV.
#[derive(Clone, Debug)]
pub struct BayesPlanner {
    belief: Belief,
    /// Where waypoints may lie: the formation's UUV box.
    bounds: (Vec3, Vec3),
    speed: f64,
    /// The UUVs' fastest turn (rad/s): a window behind a UUV is further off
    /// in time than its distance says (with the turn counted, 64.4 against
    /// 66.2 s on 200 episodes with a 40 m sonar; 49.3 against 49.0 on the
    /// paper's, within its noise).
    yaw_rate: f64,
    dt: f64,
    range: f64,
    /// A search window's half-width, in cells per axis.
    window: [usize; 3],
    aims: [Option<Aim>; UUVS_PER_FORMATION],
}

impl BayesPlanner {
    /// The planner for formation `f` of `sc`.
    pub fn new(sc: &Scenario, f: usize) -> Self {
        let belief = Belief::new(sc, f);
        let cell = belief.cell();
        let half = WINDOW_S * sc.uuv.v_bound[0];
        BayesPlanner {
            window: std::array::from_fn(|k| (half / cell[k]).round() as usize),
            belief,
            bounds: sc.uuv_box(f),
            speed: sc.uuv.v_bound[0],
            yaw_rate: sc.uuv.v_bound[4],
            dt: sc.mission.dt,
            range: sc.sonar.range,
            aims: [None; UUVS_PER_FORMATION],
        }
    }

    fn clamp(&self, p: Vec3) -> Vec3 {
        let (lo, hi) = &self.bounds;
        Vec3::from_fn(|k, _| p[k].clamp(lo[k], hi[k]))
    }

    /// `to`, pushed `beyond` metres further along the line from `from`.
    fn past(&self, from: &Vec3, to: &Vec3, beyond: f64) -> Vec3 {
        let d = to - from;
        let n = d.norm();
        let ahead = if n > 1e-9 {
            d / n * beyond
        } else {
            Vec3::zeros()
        };
        self.clamp(to + ahead)
    }

    fn pursue(
        &mut self,
        i: usize,
        from: &Vec3,
        heading: f64,
        mean: &Vec3,
        velocity: &Vec3,
    ) -> Vec<Vec3> {
        let lead = mean + velocity * ((mean - from).norm() / self.speed);
        if let Some(Aim::Pursuit {
            aim,
            approach,
            beyond,
        }) = self.aims[i]
        {
            let passed = (beyond - from).norm() < REPURSUE_WITHIN * self.range;
            if (aim - lead).norm() < PURSUIT_STEP && !passed {
                return approach.into_iter().chain([beyond]).collect();
            }
        }
        let d = lead - from;
        let horizontal = d.x.hypot(d.y);
        let overshoot = PURSUIT_OVERSHOOT * self.range;
        let (approach, beyond) = if d.z.abs() <= horizontal * STEEPEST_PURSUIT.tan() {
            (None, self.past(from, &lead, overshoot))
        } else {
            // Too steep for the level sonar to keep the target in its sector:
            // come level with it first, a standoff short of it, then cross it.
            let across = if horizontal > 1.0 {
                Vec3::new(d.x / horizontal, d.y / horizontal, 0.0)
            } else {
                Vec3::new(heading.cos(), heading.sin(), 0.0)
            };
            let standoff = self.clamp(lead - across * (STANDOFF * self.range));
            (Some(standoff), self.clamp(lead + across * overshoot))
        };
        self.aims[i] = Some(Aim::Pursuit {
            aim: lead,
            approach,
            beyond,
        });
        approach.into_iter().chain([beyond]).collect()
    }

    fn search(&mut self, i: usize, from: &Vec3, heading: f64, windows: &mut Windows) -> Vec3 {
        let min_leg = MIN_LEG * self.range;
        let score = |c: usize, w: &Windows| {
            let d = self.belief.centre(c) - from;
            let distance = d.norm();
            if distance < min_leg {
                return 0.0;
            }
            let turn = (d.y.atan2(d.x) - heading + PI).rem_euclid(TAU) - PI;
            let time = distance / self.speed + turn.abs() / self.yaw_rate;
            w.sum(c, self.window) / (time + TRAVEL_BIAS_S)
        };
        let best = windows
            .candidates()
            .map(|c| (c, score(c, windows)))
            .fold((0, f64::MIN), |a, b| if b.1 > a.1 { b } else { a });
        let (cell, waypoint) = match self.aims[i] {
            Some(Aim::Window { cell, waypoint })
                if score(cell, windows) * SWITCH_GAIN >= best.1 =>
            {
                (cell, waypoint)
            }
            _ => {
                let centre = self.belief.centre(best.0);
                let w = self.past(from, &centre, SEARCH_OVERSHOOT * self.range);
                (best.0, w)
            }
        };
        windows.claim(cell, self.window);
        self.aims[i] = Some(Aim::Window { cell, waypoint });
        waypoint
    }
}

impl Planner for BayesPlanner {
    fn plan(&mut self, input: &PlanInput) -> Plan {
        for (i, report) in input.reports {
            self.belief.apply(*i, report);
        }
        let t = input.tick as f64 * self.dt;
        let mass = self.belief.now(t);
        let (mean, radius) = summary(&self.belief, &mass);
        let pursuing = radius <= PURSUE_WITHIN * self.range;
        let velocity = if pursuing {
            self.belief.velocity(t)
        } else {
            Vec3::zeros()
        };
        let mut windows = Windows::new(mass, self.belief.shape());
        let mut plan = Plan::default();
        for (i, view) in input.uuvs.iter().enumerate() {
            let Some(view) = view else { continue };
            let from = view.position();
            let heading = f64::from(view.report.pose[4]);
            let path = if pursuing {
                self.pursue(i, &from, heading, &mean, &velocity)
            } else {
                vec![self.search(i, &from, heading, &mut windows)]
            };
            plan.waypoints[i] = path
                .iter()
                .map(|w| [w.x as f32, w.y as f32, w.z as f32])
                .collect();
        }
        plan.estimate = Some([mean.x, mean.y, mean.z, radius]);
        plan
    }
}

/// The mean of `mass` over the belief's cells and the radius about it that
/// holds [`CREDIBLE`] of the weight.
fn summary(belief: &Belief, mass: &[f64]) -> (Vec3, f64) {
    let mean: Vec3 = mass
        .iter()
        .enumerate()
        .map(|(c, w)| belief.centre(c) * *w)
        .sum();
    // Distances binned by a quarter of the smallest cell side.
    let bin = belief.cell().min() / 4.0;
    let mut bins: Vec<f64> = Vec::new();
    for (c, w) in mass.iter().enumerate() {
        let k = ((belief.centre(c) - mean).norm() / bin) as usize;
        if bins.len() <= k {
            bins.resize(k + 1, 0.0);
        }
        bins[k] += w;
    }
    let mut held = 0.0;
    let k = bins
        .iter()
        .position(|w| {
            held += w;
            held >= CREDIBLE
        })
        .unwrap_or(bins.len());
    // At least half a cell: the belief cannot say more than its grid.
    (mean, ((k + 1) as f64 * bin).max(belief.cell().max() / 2.0))
}

/// Window sums over a grid of weights (a 3-D summed-area table), with
/// claimed windows taken out.
struct Windows {
    mass: Vec<f64>,
    n: [usize; 3],
    table: Vec<f64>,
}

impl Windows {
    fn new(mass: Vec<f64>, n: [usize; 3]) -> Self {
        let mut w = Windows {
            mass,
            n,
            table: Vec::new(),
        };
        w.tabulate();
        w
    }

    #[cfg(test)]
    fn cells(&self) -> usize {
        self.mass.len()
    }

    /// The cells a window may be centred on: every other one along each
    /// axis. A window is several cells across, so centring it one cell
    /// off changes little, and this scores an eighth of the grid.
    fn candidates(&self) -> impl Iterator<Item = usize> + '_ {
        let [nx, ny, nz] = self.n;
        (0..nz).step_by(2).flat_map(move |z| {
            (0..ny)
                .step_by(2)
                .flat_map(move |y| (0..nx).step_by(2).map(move |x| (z * ny + y) * nx + x))
        })
    }

    fn at(&self, x: usize, y: usize, z: usize) -> usize {
        (z * (self.n[1] + 1) + y) * (self.n[0] + 1) + x
    }

    /// Prefix sums along x, then y, then z: each pass runs over contiguous
    /// memory, and the table is rebuilt once per claimed window.
    fn tabulate(&mut self) {
        let [nx, ny, nz] = self.n;
        let (row, slab) = (nx + 1, (nx + 1) * (ny + 1));
        let mut t = vec![0.0; slab * (nz + 1)];
        for (r, cells) in self.mass.chunks_exact(nx).enumerate() {
            let start = self.at(1, r % ny + 1, r / ny + 1);
            let mut acc = 0.0;
            for (x, m) in cells.iter().enumerate() {
                acc += m;
                t[start + x] = acc;
            }
        }
        for z in 1..=nz {
            for y in 2..=ny {
                let start = self.at(1, y, z);
                for i in start..start + nx {
                    t[i] += t[i - row];
                }
            }
        }
        for i in 2 * slab..t.len() {
            t[i] += t[i - slab];
        }
        self.table = t;
    }

    /// The cell ranges [lo, hi) of the window of half-width `half` about `c`.
    fn span(&self, c: usize, half: [usize; 3]) -> [(usize, usize); 3] {
        let [nx, ny, _] = self.n;
        let i = [c % nx, (c / nx) % ny, c / (nx * ny)];
        std::array::from_fn(|k| {
            (
                i[k].saturating_sub(half[k]),
                (i[k] + half[k] + 1).min(self.n[k]),
            )
        })
    }

    /// The weight in the window of half-width `half` about cell `c`.
    fn sum(&self, c: usize, half: [usize; 3]) -> f64 {
        let [(x0, x1), (y0, y1), (z0, z1)] = self.span(c, half);
        let t = &self.table;
        t[self.at(x1, y1, z1)]
            - t[self.at(x0, y1, z1)]
            - t[self.at(x1, y0, z1)]
            - t[self.at(x1, y1, z0)]
            + t[self.at(x0, y0, z1)]
            + t[self.at(x0, y1, z0)]
            + t[self.at(x1, y0, z0)]
            - t[self.at(x0, y0, z0)]
    }

    /// Takes the window about `c` out of every later sum.
    fn claim(&mut self, c: usize, half: [usize; 3]) {
        let [(x0, x1), (y0, y1), (z0, z1)] = self.span(c, half);
        let [nx, ny, _] = self.n;
        for z in z0..z1 {
            for y in y0..y1 {
                for x in x0..x1 {
                    self.mass[(z * ny + y) * nx + x] = 0.0;
                }
            }
        }
        self.tabulate();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planner::UuvView;
    use hhma_links::msg::UuvReport;

    /// UUV `i`'s report of `tick`.
    fn report(i: usize, tick: u64, pose: [f32; 5], kappa: [f32; 4]) -> (usize, UuvReport) {
        let vel = [0.0; 5];
        (
            i,
            UuvReport {
                tick,
                pose,
                vel,
                kappa,
            },
        )
    }

    /// The plan for the reporting UUV, the only one heard this tick.
    fn plan(p: &mut BayesPlanner, (i, r): (usize, UuvReport)) -> Vec<[f32; 3]> {
        let mut uuvs = [None; UUVS_PER_FORMATION];
        uuvs[i] = Some(UuvView { report: r, age: 0 });
        let input = PlanInput {
            tick: r.tick,
            uuvs: &uuvs,
            reports: &[(i, r)],
            oracle_target: None,
            estimate: [0.0; 4],
        };
        p.plan(&input).waypoints[i].clone()
    }

    /// Every window sum, before and after a claim, is the sum of its cells.
    #[test]
    fn window_sums_are_the_sums_of_their_cells() {
        let n = [7, 5, 4];
        let mass: Vec<f64> = (0..140).map(|i| ((i * 37) % 11) as f64 + 0.5).collect();
        let mut w = Windows::new(mass, n);
        let half = [2, 1, 1];
        let brute = |w: &Windows, c: usize| {
            let [(x0, x1), (y0, y1), (z0, z1)] = w.span(c, half);
            let mut sum = 0.0;
            for z in z0..z1 {
                for y in y0..y1 {
                    for x in x0..x1 {
                        sum += w.mass[(z * n[1] + y) * n[0] + x];
                    }
                }
            }
            sum
        };
        for claim in [None, Some(38), Some(0)] {
            if let Some(c) = claim {
                w.claim(c, half);
            }
            for c in 0..w.cells() {
                assert!(
                    (w.sum(c, half) - brute(&w, c)).abs() < 1e-9,
                    "cell {c} after {claim:?}"
                );
            }
        }
    }

    /// A UUV above a detected target is not sent straight down through it
    /// (its level sonar would not see it there): it comes level with the
    /// target short of it, then crosses it; and once past, it is sent back.
    #[test]
    fn a_steep_pursuit_comes_level_first_and_a_passed_uuv_turns_back() {
        let sc = Scenario::default();
        let mut p = BayesPlanner::new(&sc, 0);
        let target = [100.0f32, 100.0, -120.0];
        let seen = [1.0, target[0], target[1], target[2]];
        // UUV 2's detections, level with the target, pin it down.
        for tick in 0..8 {
            let x = 60.0 + 2.0 * tick as f32;
            plan(&mut p, report(1, tick, [x, 100.0, -120.0, 0.0, 0.0], seen));
        }
        // UUV 1, 80 m above it.
        let above = plan(
            &mut p,
            report(0, 8, [100.0, 100.0, -40.0, 0.0, 0.0], [0.0; 4]),
        );
        assert_eq!(above.len(), 2, "{above:?}");
        let [first, last] = [above[0], above[1]];
        assert!(
            (first[2] - target[2]).abs() < 5.0 && (last[2] - target[2]).abs() < 5.0,
            "{above:?}"
        );
        let across = (first[0] - last[0]).hypot(first[1] - last[1]);
        assert!(
            across > 0.5 * sc.sonar.range as f32,
            "crosses it level: {above:?}"
        );
        // UUV 3, level with it and near: one waypoint past it; once there,
        // one back through it.
        let level = plan(&mut p, report(2, 9, [80.0, 100.0, -120.0, 0.0, 0.0], seen));
        assert_eq!(level.len(), 1, "{level:?}");
        assert!(level[0][0] > target[0] + 20.0, "past it: {level:?}");
        let at = level[0];
        let back = plan(
            &mut p,
            report(2, 10, [at[0], at[1], at[2], 0.0, 0.0], [0.0; 4]),
        );
        assert!(
            back[back.len() - 1][0] < target[0] - 20.0,
            "back through it: {back:?}"
        );
    }
}
