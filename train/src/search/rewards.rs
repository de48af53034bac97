//! The MPRL rewards: Eq. 13 and Eq. 15 as read (see the module docs of
//! [`crate::search`]) and the default preset's detection and coverage terms.

use super::SearchRewards;
use hhma_sim::config::Scenario;
use hhma_sim::geom::Vec3;
use hhma_sim::sonar::{in_sector, polar, SonarConfig};
use hhma_sim::world::Snapshot;

/// Cells per axis of the target-region grid the coverage reward counts.
pub(crate) const COVERAGE_CELLS: usize = 10;

/// The centres of the target region's coverage cells.
pub(crate) fn coverage_cells(sc: &Scenario) -> Vec<Vec3> {
    let (lo, hi) = sc.target_box();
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
pub(crate) fn cover(
    sonar: &SonarConfig,
    snap: &Snapshot,
    cells: &[Vec3],
    covered: &mut [bool],
) -> usize {
    let mut new = 0;
    for (cell, seen) in cells.iter().zip(covered.iter_mut()) {
        if !*seen
            && snap
                .uuvs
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
pub(crate) fn target_in_view(sonar: &SonarConfig, snap: &Snapshot) -> bool {
    let target = Vec3::from(snap.target);
    snap.uuvs
        .iter()
        .any(|u| in_sector(sonar, &polar(sonar, u, &target)))
}

/// (r^E, r^P) of a step, from the true state after it and the estimate
/// O^E(t), r^E(t).
pub(crate) fn rewards(cfg: &SearchRewards, snap: &Snapshot, estimate: [f64; 4]) -> (f64, f64) {
    let o = Vec3::new(estimate[0], estimate[1], estimate[2]);
    let target = Vec3::from(snap.target);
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

    let pos: Vec<Vec3> = snap.uuvs.iter().map(|u| u.position()).collect();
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
