//! The centralised critics' input: the 49 floats both MPRL critics read, laid
//! out by name (see the module docs of [`crate::search`]).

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

/// One critic input row.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct CriticState(Vec<f32>);

impl CriticState {
    /// The state of `world` with `estimate` (O^E, r^E) in its slot.
    pub fn of(world: &World, estimate: [f64; 4]) -> Self {
        let snap = world.snapshot();
        let sonar = &world.scenario().sonar;
        let target = Vec3::from(snap.target);
        let mut x = Vec::with_capacity(CRITIC_DIM);
        for u in &snap.uuvs {
            x.extend(u.pose.iter().map(|&v| v as f32));
        }
        for u in &snap.uuvs {
            x.extend(u.vel.iter().map(|&v| v as f32));
        }
        for u in &snap.uuvs {
            if in_sector(sonar, &polar(sonar, u, &target)) {
                x.push(1.0);
                x.extend(snap.target.map(|v| v as f32));
            } else {
                x.extend([0.0; 4]);
            }
        }
        debug_assert_eq!(x.len(), layout::ESTIMATE.start);
        x.extend(estimate.map(|v| v as f32));
        x.extend(snap.target.map(|v| v as f32));
        debug_assert_eq!(x.len(), CRITIC_DIM);
        CriticState(x)
    }

    /// The same state with another estimate.
    pub fn with_estimate(&self, estimate: [f64; 4]) -> Self {
        let mut x = self.0.clone();
        for (slot, v) in x[layout::ESTIMATE].iter_mut().zip(estimate) {
            *slot = v as f32;
        }
        CriticState(x)
    }

    /// The row's floats.
    pub fn as_slice(&self) -> &[f32] {
        &self.0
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
        let x = CriticState(vec![7.0; CRITIC_DIM]).with_estimate([1.0, 2.0, 3.0, 4.0]);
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
