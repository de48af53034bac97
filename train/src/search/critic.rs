//! The centralised critics' input: the 49 floats both MPRL critics read, laid
//! out by name (see the module docs of [`crate::search`]).

use hhma_agents::policy::frame_origin;
use hhma_sim::geom::Vec3;
use hhma_sim::sonar::{in_sector, polar};
use hhma_sim::world::{World, UUVS_PER_FORMATION};
use std::ops::Range;

/// Where each field of the critic state sits, in order.
pub(crate) mod layout {
    use super::{Range, UUVS_PER_FORMATION};

    const fn after(prev: Range<usize>, per_uuv: usize) -> Range<usize> {
        prev.end..prev.end + per_uuv * UUVS_PER_FORMATION
    }

    /// ε of the three UUVs (5 each).
    pub const POSES: Range<usize> = after(0..0, 5);
    /// ν of the three UUVs (5 each).
    pub const VELOCITIES: Range<usize> = after(POSES, 5);
    /// The noise-free sonar signal of the three UUVs: [β, η^T if detected
    /// else 0] (4 each).
    pub const SIGNALS: Range<usize> = after(VELOCITIES, 4);
    /// O^E and r^E: π^E's critic sees the estimate before the tick, π^P's
    /// after it.
    pub const ESTIMATE: Range<usize> = SIGNALS.end..SIGNALS.end + 4;
    /// η^T, the true target.
    pub const TARGET: Range<usize> = ESTIMATE.end..ESTIMATE.end + 3;
}

/// Width of the centralised critics' input.
pub const CRITIC_DIM: usize = layout::TARGET.end;

/// One critic input row, and the origin of the formation whose frame it is in.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct CriticState {
    x: Vec<f32>,
    origin: [f64; 2],
}

impl CriticState {
    /// Formation `f`'s state in `world` with `estimate` (O^E, r^E, earth
    /// frame) in its slot. Positions are in the formation's frame (x and y
    /// relative to [`frame_origin`]), as the policies see them, so one critic
    /// layout serves every formation of a scenario.
    pub fn of(world: &World, f: usize, estimate: [f64; 4]) -> Self {
        let snap = world.snapshot();
        let sc = world.scenario();
        let sonar = &sc.sonar;
        let [ox, oy] = frame_origin(sc, f);
        let local = |p: [f64; 3]| [(p[0] - ox) as f32, (p[1] - oy) as f32, p[2] as f32];
        let uuvs = &snap.uuvs[f * UUVS_PER_FORMATION..(f + 1) * UUVS_PER_FORMATION];
        let target = Vec3::from(snap.target);
        let mut x = Vec::with_capacity(CRITIC_DIM);
        for u in uuvs {
            x.extend(local([u.pose[0], u.pose[1], u.pose[2]]));
            x.extend(u.pose[3..].iter().map(|&v| v as f32));
        }
        for u in uuvs {
            x.extend(u.vel.iter().map(|&v| v as f32));
        }
        for u in uuvs {
            if in_sector(sonar, &polar(sonar, u, &target)) {
                x.push(1.0);
                x.extend(local(snap.target));
            } else {
                x.extend([0.0; 4]);
            }
        }
        debug_assert_eq!(x.len(), layout::ESTIMATE.start);
        x.extend(local([estimate[0], estimate[1], estimate[2]]));
        x.push(estimate[3] as f32);
        x.extend(local(snap.target));
        debug_assert_eq!(x.len(), CRITIC_DIM);
        CriticState {
            x,
            origin: [ox, oy],
        }
    }

    /// The same state with another estimate (earth frame).
    pub fn with_estimate(&self, estimate: [f64; 4]) -> Self {
        let [ox, oy] = self.origin;
        self.with_local_estimate([
            (estimate[0] - ox) as f32,
            (estimate[1] - oy) as f32,
            estimate[2] as f32,
            estimate[3] as f32,
        ])
    }

    /// The same state with an estimate already in the formation's frame (as
    /// the planning observation ends with it).
    pub fn with_local_estimate(&self, local: [f32; 4]) -> Self {
        let mut x = self.x.clone();
        x[layout::ESTIMATE].copy_from_slice(&local);
        CriticState {
            x,
            origin: self.origin,
        }
    }

    /// The row's floats.
    pub fn as_slice(&self) -> &[f32] {
        &self.x
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_layout_tiles_the_49_inputs_and_with_estimate_writes_only_its_slot() {
        let fields = [
            layout::POSES,
            layout::VELOCITIES,
            layout::SIGNALS,
            layout::ESTIMATE,
            layout::TARGET,
        ];
        assert_eq!(fields[0].start, 0);
        for pair in fields.windows(2) {
            assert_eq!(pair[0].end, pair[1].start);
        }
        assert_eq!(CRITIC_DIM, 49);
        let row = CriticState {
            x: vec![7.0; CRITIC_DIM],
            origin: [200.0, 0.0],
        };
        let x = row.with_estimate([201.0, 2.0, 3.0, 4.0]);
        for (k, v) in x.as_slice().iter().enumerate() {
            let want = if layout::ESTIMATE.contains(&k) {
                (k - layout::ESTIMATE.start + 1) as f32
            } else {
                7.0
            };
            assert_eq!(*v, want, "field {k}");
        }
    }
}
