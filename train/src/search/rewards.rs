//! The MPRL rewards: Eq. 13 and Eq. 15 as read (see the module docs of
//! [`crate::search`]) and the default preset's detection and coverage terms.

use super::SearchRewards;
use hhma_sim::config::Scenario;
use hhma_sim::geom::Vec3;
use hhma_sim::sonar::{in_sector, polar, SonarConfig};
use hhma_sim::uuv::UuvState;
use hhma_sim::world::UUVS_PER_FORMATION;

/// Cells per axis of the target-region grid the coverage reward counts.
const COVERAGE_CELLS: usize = 10;

/// The centres of the coverage cells of formation `f`'s part of the target
/// region.
fn coverage_cells(sc: &Scenario, f: usize) -> Vec<Vec3> {
    let (lo, hi) = sc.target_box_of(f);
    let n = COVERAGE_CELLS;
    let step = (hi - lo) / n as f64;
    let mut cells = Vec::with_capacity(n * n * n);
    for i in 0..n {
        for j in 0..n {
            for k in 0..n {
                let f = |c: usize| c as f64 + 0.5;
                cells.push(lo + Vec3::new(f(i) * step.x, f(j) * step.y, f(k) * step.z));
            }
        }
    }
    cells
}

/// Marks the cells inside any UUV's sonar sector; returns how many were new.
fn cover(sonar: &SonarConfig, uuvs: &[UuvState], cells: &[Vec3], covered: &mut [bool]) -> usize {
    let mut new = 0;
    for (cell, seen) in cells.iter().zip(covered.iter_mut()) {
        if !*seen
            && uuvs
                .iter()
                .any(|u| in_sector(sonar, &polar(sonar, u, cell)))
        {
            *seen = true;
            new += 1;
        }
    }
    new
}

/// Whether any UUV's sonar sector holds the target (noise-free).
fn target_in_view(sonar: &SonarConfig, uuvs: &[UuvState], target: &Vec3) -> bool {
    uuvs.iter()
        .any(|u| in_sector(sonar, &polar(sonar, u, target)))
}

/// (r^E, r^P) of a step, from the true state after it (one formation's
/// UUVs and the target) and the estimate O^E(t), r^E(t).
fn rewards(cfg: &SearchRewards, uuvs: &[UuvState], target: Vec3, estimate: [f64; 4]) -> (f64, f64) {
    let o = Vec3::new(estimate[0], estimate[1], estimate[2]);
    let d = (o - target).norm();
    let slack = estimate[3] - d;
    let r2 = if slack < 0.0 {
        -0.1
    } else if slack < 5.0 {
        1.0
    } else {
        0.0
    };
    let r3 = if d <= 10.0 && slack > 0.0 { 5.0 } else { 0.0 };
    let r_e = 0.7 * (-d / cfg.e2t_max) + 0.3 * r2 + r3;

    let pos: Vec<Vec3> = uuvs.iter().map(|u| u.position()).collect();
    let goal = if cfg.approach_truth { target } else { o };
    let d_min = pos
        .iter()
        .map(|p| (p - goal).norm())
        .fold(f64::INFINITY, f64::min);
    let mut spread = 0.0;
    for i in 0..pos.len() {
        for j in i + 1..pos.len() {
            spread += (pos[i] - pos[j]).norm().min(cfg.spread_cap);
        }
    }
    let terminal = if d_min < 5.0 {
        cfg.planning_terminal
    } else {
        0.0
    };
    let s = cfg.distance_scale;
    let r_p = 0.9 * (-d_min / s) + 0.1 * (spread / s) + terminal;
    (r_e, r_p)
}

/// One formation's rewards over an episode: Eq. 13 and 15 every tick, plus
/// the once-per-episode detection and coverage bonuses, which need what the
/// episode has seen so far. The trainer and the Python environment both
/// score through this, so their rewards cannot drift apart.
pub(crate) struct Scorer {
    formation: usize,
    cells: Vec<Vec3>,
    /// A UUV has had the target in its sonar sector this episode.
    seen: bool,
    /// Cells swept by a sonar this episode.
    covered: Vec<bool>,
}

impl Scorer {
    /// A scorer of formation `f` of `sc`, at the start of an episode.
    pub fn new(sc: &Scenario, f: usize) -> Self {
        let cells = coverage_cells(sc, f);
        Scorer {
            formation: f,
            covered: vec![false; cells.len()],
            cells,
            seen: false,
        }
    }

    /// (r^E, r^P) of the step that led to `snap`, with the estimate O^E(t),
    /// r^E(t) it was planned on (earth frame).
    pub fn tick(
        &mut self,
        cfg: &SearchRewards,
        sonar: &SonarConfig,
        snap: &hhma_sim::world::Snapshot,
        estimate: [f64; 4],
    ) -> (f64, f64) {
        let f = self.formation;
        let uuvs = &snap.uuvs[f * UUVS_PER_FORMATION..(f + 1) * UUVS_PER_FORMATION];
        let target = Vec3::from(snap.target);
        let (r_e, mut r_p) = rewards(cfg, uuvs, target, estimate);
        if !self.seen && target_in_view(sonar, uuvs, &target) {
            self.seen = true;
            r_p += cfg.first_detection_bonus;
        }
        if cfg.coverage_bonus > 0.0 {
            let new = cover(sonar, uuvs, &self.cells, &mut self.covered);
            r_p += cfg.coverage_bonus * new as f64 / self.cells.len() as f64;
        }
        (r_e, r_p)
    }

    /// Forgets the episode (the next one starts unseen and uncovered).
    pub fn reset(&mut self) {
        self.seen = false;
        self.covered.iter_mut().for_each(|c| *c = false);
    }
}
