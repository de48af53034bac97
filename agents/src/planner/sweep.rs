//! The rule-based searches of the paper (Sec. V-C, Fig. 9): every UUV sweeps
//! horizontal layers, starting at its own height (−20 / −80 / −160 m) and stepping
//! down by the spacing after each layer, until it reaches the layer where the next
//! UUV started (the last one: the bottom of the box). Within a layer:
//! - *parallel*: IAMSAR parallel tracks S apart along y, the first S/2 in from the
//!   edge of the sweep area, flown alternately up and down;
//! - *extended square*: IAMSAR expanding square from the start point, legs S, S, 2S,
//!   2S, 3S, … until it passes the edge of the sweep area; the next layer flies the
//!   same square inwards, so no transit is wasted.
//!
//! The dense variants use the dense spacing (10√2 m) for both tracks and layers —
//! with 20 m cells the farthest point of a cell is 14.1 m from the nearest track, so
//! about π/4 of the volume lies within the 10 m success distance (the paper's 78 %);
//! at 10√2 m every point lies within 10 m (the paper's 100 %).

use super::{Plan, PlanInput, Planner};
use hhma_links::msg::MAX_WAYPOINTS;
use hhma_sim::config::{Scenario, SweepArea};
use hhma_sim::geom::Vec3;
use hhma_sim::world::UUVS_PER_FORMATION;

/// The horizontal sweep area [x0, x1] × [y0, y1] of formation `f`.
fn area(sc: &Scenario, f: usize) -> [f64; 4] {
    let (lo, hi) = sc.uuv_box(f);
    match sc.baselines.area {
        SweepArea::Box => [lo.x, hi.x, lo.y, hi.y],
        SweepArea::TargetRegion | SweepArea::TargetVolume => {
            let (tlo, thi) = sc.target_box();
            [
                tlo.x.max(lo.x),
                thi.x.min(hi.x),
                tlo.y.max(lo.y),
                thi.y.min(hi.y),
            ]
        }
    }
}

/// The layer heights of UUV `i`: from its start height down in steps of `s` while
/// above the next UUV's start (or, for the last UUV, the bottom); with the
/// `target-volume` area only those within s/2 of the target region's depths.
fn layers(sc: &Scenario, f: usize, i: usize, s: f64) -> Vec<f64> {
    let mut out = all_layers(sc, f, i, s);
    if sc.baselines.area == SweepArea::TargetVolume {
        let (tlo, thi) = sc.target_box();
        out.retain(|z| (tlo.z - s / 2.0..=thi.z + s / 2.0).contains(z));
    }
    out
}

fn all_layers(sc: &Scenario, f: usize, i: usize, s: f64) -> Vec<f64> {
    let heights = sc.baselines.start_heights;
    let (lo, _) = sc.uuv_box(f);
    let mut out = Vec::new();
    let mut z = heights[i];
    if i + 1 < UUVS_PER_FORMATION {
        while z > heights[i + 1] + 1e-9 {
            out.push(z);
            z -= s;
        }
    } else {
        while z >= lo.z - 1e-9 {
            out.push(z);
            z -= s;
        }
    }
    out
}

/// One layer of parallel tracks at height z, as waypoints (track ends).
fn parallel_layer(a: [f64; 4], s: f64, z: f64) -> Vec<Vec3> {
    let mut out = Vec::new();
    let mut x = a[0] + s / 2.0;
    let mut up = true;
    while x <= a[1] + 1e-9 {
        let (y0, y1) = if up {
            (a[2] + s / 2.0, a[3] - s / 2.0)
        } else {
            (a[3] - s / 2.0, a[2] + s / 2.0)
        };
        out.push(Vec3::new(x, y0, z));
        out.push(Vec3::new(x, y1, z));
        x += s;
        up = !up;
    }
    out
}

/// The parallel search path of UUV `i` of formation `f` with spacing `s`.
pub fn parallel_path(sc: &Scenario, f: usize, i: usize, s: f64) -> Vec<Vec3> {
    let a = area(sc, f);
    let mut out = Vec::new();
    for (k, z) in layers(sc, f, i, s).into_iter().enumerate() {
        let mut layer = parallel_layer(a, s, z);
        if k % 2 == 1 {
            layer.reverse();
        }
        out.extend(layer);
    }
    out
}

/// One expanding square at height z around `c`, as its corner points. The
/// square grows until it passes the edge of the sweep area `a`; its corners
/// are kept inside the UUV box `walls`, which the last leg may overshoot and
/// a UUV cannot pass (it would wait at the wall for a corner beyond it).
fn square_layer(a: [f64; 4], walls: [f64; 4], c: [f64; 2], s: f64, z: f64) -> Vec<Vec3> {
    let dirs = [(0.0, 1.0), (1.0, 0.0), (0.0, -1.0), (-1.0, 0.0)];
    let reach = (c[0] - a[0])
        .max(a[1] - c[0])
        .max(c[1] - a[2])
        .max(a[3] - c[1]);
    let (mut x, mut y) = (c[0], c[1]);
    let mut out = vec![Vec3::new(x, y, z)];
    let mut k = 0;
    while (x - c[0]).abs().max((y - c[1]).abs()) < reach {
        let leg = s * (k / 2 + 1) as f64;
        x += dirs[k % 4].0 * leg;
        y += dirs[k % 4].1 * leg;
        out.push(Vec3::new(
            x.clamp(walls[0], walls[1]),
            y.clamp(walls[2], walls[3]),
            z,
        ));
        k += 1;
    }
    out
}

/// The extended-square search path of UUV `i` of formation `f` with spacing `s`.
pub fn square_path(sc: &Scenario, f: usize, i: usize, s: f64) -> Vec<Vec3> {
    let a = area(sc, f);
    let (lo, hi) = sc.uuv_box(f);
    let walls = [lo.x, hi.x, lo.y, hi.y];
    let o = sc.formations[f].origin;
    let c = [
        o[0] + sc.baselines.square_start[0],
        o[1] + sc.baselines.square_start[1],
    ];
    let mut out = Vec::new();
    for (k, z) in layers(sc, f, i, s).into_iter().enumerate() {
        let mut layer = square_layer(a, walls, c, s, z);
        if k % 2 == 1 {
            layer.reverse();
        }
        out.extend(layer);
    }
    out
}

/// Follows precomputed paths, one per UUV. The USV tracks each UUV's progress from
/// its (delayed) reports by matching the reported position to the nearest segment
/// of the path ahead, and sends the next waypoints from there on.
pub struct Sweep {
    paths: [Vec<Vec3>; UUVS_PER_FORMATION],
    next: [usize; UUVS_PER_FORMATION],
    centre: [f64; 4],
}

/// A path generator: (scenario, formation, uuv index, spacing) → waypoints.
pub type PathFn = fn(&Scenario, usize, usize, f64) -> Vec<Vec3>;

/// How far ahead of the last known progress the USV looks for the UUV (waypoints).
const LOOKAHEAD: usize = 4;
/// A waypoint this close to the reported position counts as passed (m).
const PASSED: f64 = 1.0;

impl Sweep {
    pub fn new(sc: &Scenario, f: usize, path: PathFn, spacing: f64) -> Self {
        let a = area(sc, f);
        let (lo, _) = sc.uuv_box(f);
        let centre = [
            (a[0] + a[1]) / 2.0,
            (a[2] + a[3]) / 2.0,
            lo.z / 2.0,
            (a[1] - a[0]).hypot(a[3] - a[2]) / 2.0,
        ];
        Sweep {
            paths: std::array::from_fn(|i| path(sc, f, i, spacing)),
            next: [0; UUVS_PER_FORMATION],
            centre,
        }
    }

    fn progress(&mut self, i: usize, pos: &Vec3) {
        let path = &self.paths[i];
        let start = self.next[i];
        let end = (start + LOOKAHEAD).min(path.len());
        // Segment j runs from path[j-1] (or the current position) to path[j].
        let mut best = (f64::MAX, start);
        for j in start..end {
            let d = match j.checked_sub(1) {
                Some(prev) => segment_distance(pos, &path[prev], &path[j]),
                None => (path[j] - pos).norm(),
            };
            if d < best.0 - 1e-9 {
                best = (d, j);
            }
        }
        let mut j = best.1;
        while j < path.len() && (path[j] - pos).norm() < PASSED {
            j += 1;
        }
        self.next[i] = j.max(start);
    }
}

fn segment_distance(p: &Vec3, a: &Vec3, b: &Vec3) -> f64 {
    let ab = b - a;
    let t = if ab.norm_squared() > 0.0 {
        ((p - a).dot(&ab) / ab.norm_squared()).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (a + ab * t - p).norm()
}

impl Planner for Sweep {
    fn plan(&mut self, input: &PlanInput) -> Plan {
        let mut plan = Plan {
            estimate: Some(self.centre),
            ..Plan::default()
        };
        for (i, view) in input.uuvs.iter().enumerate() {
            let Some(view) = view else { continue };
            self.progress(i, &view.position());
            let path = &self.paths[i];
            // A UUV past its path's end is still sent the last point, where it
            // holds: it hears its USV, so it does not take itself for lost.
            let from = self.next[i].min(path.len().saturating_sub(1));
            plan.waypoints[i] = path[from..(from + MAX_WAYPOINTS).min(path.len())]
                .iter()
                .map(|p| [p.x as f32, p.y as f32, p.z as f32])
                .collect();
        }
        plan
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planner::UuvView;

    /// The paper's scenario with the sweeps over the target region's extent.
    fn target_region() -> Scenario {
        let mut sc = Scenario::default();
        sc.baselines.area = SweepArea::TargetRegion;
        sc
    }

    #[test]
    fn layers_split_the_depth_between_the_uuvs() {
        let sc = target_region();
        assert_eq!(layers(&sc, 0, 0, 20.0), vec![-20.0, -40.0, -60.0]);
        assert_eq!(layers(&sc, 0, 1, 20.0), vec![-80.0, -100.0, -120.0, -140.0]);
        assert_eq!(layers(&sc, 0, 2, 20.0), vec![-160.0, -180.0, -200.0]);
        let mut sc = sc;
        sc.baselines.area = SweepArea::TargetVolume;
        // The target region's depths are [−150, −50]: layers within 10 m of them.
        assert_eq!(layers(&sc, 0, 0, 20.0), vec![-40.0, -60.0]);
        assert_eq!(layers(&sc, 0, 1, 20.0), vec![-80.0, -100.0, -120.0, -140.0]);
        assert_eq!(layers(&sc, 0, 2, 20.0), vec![-160.0]);
    }

    #[test]
    fn parallel_tracks_start_half_a_spacing_in() {
        let sc = target_region();
        let p = parallel_path(&sc, 0, 0, 20.0);
        assert_eq!(p[0], Vec3::new(60.0, 60.0, -20.0));
        assert_eq!(p[1], Vec3::new(60.0, 140.0, -20.0));
        assert_eq!(p[2], Vec3::new(80.0, 140.0, -20.0));
        assert_eq!(p.len(), 3 * 10);
    }

    #[test]
    fn expanding_square_legs_are_s_s_2s_2s() {
        let sc = target_region();
        let p = square_path(&sc, 0, 0, 20.0);
        let legs: Vec<f64> = p.windows(2).take(6).map(|w| (w[1] - w[0]).norm()).collect();
        assert_eq!(legs, vec![20.0, 20.0, 40.0, 40.0, 60.0, 60.0]);
        assert_eq!(p[0], Vec3::new(100.0, 100.0, -20.0));
    }

    #[test]
    fn a_square_over_the_whole_box_keeps_its_corners_inside() {
        let sc = Scenario::default();
        assert_eq!(sc.baselines.area, SweepArea::Box);
        let p = square_path(&sc, 0, 0, sc.baselines.dense_spacing);
        assert!(p
            .iter()
            .all(|w| (0.0..=200.0).contains(&w.x) && (0.0..=200.0).contains(&w.y)));
        // Every layer reaches the walls, so each flies on to the next layer.
        let on_wall = |v: f64| v == 0.0 || v == 200.0;
        assert!(p.iter().any(|w| on_wall(w.x) || on_wall(w.y)), "{p:?}");
        assert!(p.iter().any(|w| w.z < -20.0));
    }

    /// A UUV at its path's end is sent the last point again and again (so it
    /// keeps hearing its USV); before, it was sent nothing.
    #[test]
    fn a_uuv_past_its_path_end_is_still_sent_the_last_point() {
        fn two_points(_: &Scenario, _: usize, _: usize, _: f64) -> Vec<Vec3> {
            vec![Vec3::new(10.0, 0.0, -20.0), Vec3::new(20.0, 0.0, -20.0)]
        }
        let sc = Scenario::default();
        let mut sweep = Sweep::new(&sc, 0, two_points, 20.0);
        let at = |x: f32| UuvView {
            report: hhma_links::msg::UuvReport {
                tick: 0,
                pose: [x, 0.0, -20.0, 0.0, 0.0],
                vel: [0.0; 5],
                kappa: [0.0; 4],
            },
            age: 0,
        };
        let plan_at = |sweep: &mut Sweep, x| {
            let uuvs = [Some(at(x)), None, None];
            let input = PlanInput {
                tick: 0,
                uuvs: &uuvs,
                reports: &[],
                oracle_target: None,
                estimate: [0.0; 4],
            };
            sweep.plan(&input).waypoints
        };
        assert_eq!(plan_at(&mut sweep, 0.0)[0].len(), 2);
        for _ in 0..3 {
            let w = plan_at(&mut sweep, 20.0);
            assert_eq!(w[0], vec![[20.0, 0.0, -20.0]]);
            assert!(w[1].is_empty(), "a UUV never heard from gets nothing");
        }
    }
}
