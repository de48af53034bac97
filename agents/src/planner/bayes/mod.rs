//! The `bayes` planner: a belief over the target from the sonar's own model
//! ([`Belief`]: every report, a detection or not, applied once at its own
//! tick), and MTPs that go where the belief says a detection is likeliest.
//!
//! - *Search*, while the belief is wide: the UUVs claim, one after the other,
//!   the window of the belief (about half a sonar range across) with the most
//!   weight per second of travel to it ([`TRAVEL_BIAS_S`] added to every
//!   travel time, so a far window with more weight can win over a near
//!   one); a claimed window's weight is not counted again for the UUVs after
//!   it. A UUV keeps its window until another is [`SWITCH_GAIN`] better, so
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

pub use belief::{fold, Belief, P_MISS};

use super::{Plan, PlanInput, Planner};
use hhma_sim::config::Scenario;
use hhma_sim::geom::Vec3;
use hhma_sim::world::UUVS_PER_FORMATION;

/// A search window's half-width, in sonar ranges.
const WINDOW_PER_RANGE: f64 = 0.4;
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
/// How far past a search window's centre a UUV is sent, in sonar ranges.
const SEARCH_OVERSHOOT: f64 = 0.3;
/// Pursue once the 90 % radius is below this many sonar ranges: as soon as
/// a detection has narrowed the belief to a wedge along its bearing (0.25,
/// 0.4, 0.6 and 0.8 gave 53.1, 49.9, 50.0 and 49.8 s on 200 paper episodes).
const PURSUE_WITHIN: f64 = 0.6;
/// How far past the aim point a pursuing UUV is sent, in sonar ranges.
const PURSUIT_OVERSHOOT: f64 = 0.5;
/// A pursuit MTP is sent again only when its aim moved this far (m).
const PURSUIT_STEP: f64 = 1.0;
/// The credible mass of the reported radius.
const CREDIBLE: f64 = 0.9;

/// What one UUV is making for.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Aim {
    /// A search window: its centre cell and the waypoint sent for it.
    Window { cell: usize, waypoint: Vec3 },
    /// The pursuit's aim point and the waypoint sent for it.
    Pursuit { aim: Vec3, waypoint: Vec3 },
}

/// The Bayesian search planner of one formation's USV.
#[derive(Clone, Debug)]
pub struct BayesPlanner {
    belief: Belief,
    /// Where waypoints may lie: the formation's UUV box.
    bounds: (Vec3, Vec3),
    speed: f64,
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
        let half = WINDOW_PER_RANGE * sc.sonar.range;
        BayesPlanner {
            window: std::array::from_fn(|k| (half / cell[k]).round() as usize),
            belief,
            bounds: sc.uuv_box(f),
            speed: sc.uuv.v_bound[0],
            dt: sc.mission.dt,
            range: sc.sonar.range,
            aims: [None; UUVS_PER_FORMATION],
        }
    }

    /// The belief, as the reports so far left it.
    pub fn belief(&self) -> &Belief {
        &self.belief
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

    fn pursue(&mut self, i: usize, from: &Vec3, mean: &Vec3, velocity: &Vec3) -> Vec3 {
        let lead = mean + velocity * ((mean - from).norm() / self.speed);
        if let Some(Aim::Pursuit { aim, waypoint }) = self.aims[i] {
            if (aim - lead).norm() < PURSUIT_STEP {
                return waypoint;
            }
        }
        let waypoint = self.past(from, &lead, PURSUIT_OVERSHOOT * self.range);
        self.aims[i] = Some(Aim::Pursuit {
            aim: lead,
            waypoint,
        });
        waypoint
    }

    fn search(&mut self, i: usize, from: &Vec3, windows: &mut Windows) -> Vec3 {
        let min_leg = MIN_LEG * self.range;
        let score = |c: usize, w: &Windows| {
            let distance = (self.belief.centre(c) - from).norm();
            if distance < min_leg {
                return 0.0;
            }
            w.sum(c, self.window) / (distance / self.speed + TRAVEL_BIAS_S)
        };
        let best = (0..windows.cells())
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
        let mut windows = Windows::new(&mass, self.belief.shape());
        let mut plan = Plan::default();
        for (i, view) in input.uuvs.iter().enumerate() {
            let Some(view) = view else { continue };
            let from = view.position();
            let w = if pursuing {
                self.pursue(i, &from, &mean, &velocity)
            } else {
                self.search(i, &from, &mut windows)
            };
            plan.waypoints[i] = vec![[w.x as f32, w.y as f32, w.z as f32]];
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
    fn new(mass: &[f64], n: [usize; 3]) -> Self {
        let mut w = Windows {
            mass: mass.to_vec(),
            n,
            table: Vec::new(),
        };
        w.tabulate();
        w
    }

    fn cells(&self) -> usize {
        self.mass.len()
    }

    fn at(&self, x: usize, y: usize, z: usize) -> usize {
        (z * (self.n[1] + 1) + y) * (self.n[0] + 1) + x
    }

    fn tabulate(&mut self) {
        let [nx, ny, nz] = self.n;
        self.table = vec![0.0; (nx + 1) * (ny + 1) * (nz + 1)];
        for z in 1..=nz {
            for y in 1..=ny {
                for x in 1..=nx {
                    let m = self.mass[((z - 1) * ny + (y - 1)) * nx + (x - 1)];
                    let t = &self.table;
                    let v = m
                        + t[self.at(x - 1, y, z)]
                        + t[self.at(x, y - 1, z)]
                        + t[self.at(x, y, z - 1)]
                        - t[self.at(x - 1, y - 1, z)]
                        - t[self.at(x - 1, y, z - 1)]
                        - t[self.at(x, y - 1, z - 1)]
                        + t[self.at(x - 1, y - 1, z - 1)];
                    let i = self.at(x, y, z);
                    self.table[i] = v;
                }
            }
        }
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
