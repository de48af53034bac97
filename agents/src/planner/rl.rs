//! The `rl` planner (paper Sec. IV-B, IV-C): π^E estimates the target sphere,
//! the USV blends it with its previous estimate (Eq. 11), then π^P plans one
//! MTP per UUV from the blended estimate.
//!
//! Readings, as implemented:
//! - Observations come from the UUVs' last reports (what the USV actually
//!   knows, possibly stale under degraded links). A UUV never heard from
//!   contributes zeros.
//! - Positions are in the formation's frame: x and y relative to
//!   [`frame_origin`], which puts the formation's prior centre at the middle
//!   of its box (the formation's origin, 0, for the paper's single
//!   formation), so one policy serves every formation of a scenario; MTPs
//!   are shifted back.
//! - κ = [β, sx, sy, sz] with the sonar fix in the (formation) earth frame,
//!   zeros when not detected (docs/architecture.md#sonar).
//! - Eq. 11 is applied here, in the computer, not in the graph: [O^E(t),
//!   r^E(t)] = (1 − λ)[O^E(t−1), r^E(t−1)] + λ[O′, r′].
//! - O^E(0), r^E(0): the centre of the target region and its half-diagonal
//!   (the USV's initial estimate), the same in training and deployment.
//! - A drifting target (`target.drift_speed` > 0): O^E(t−1) is first moved on
//!   by the velocity a [`DriftTracker`] estimates from the fixes (the
//!   prediction step; π^E and Eq. 11 are the update).
//! - After a minute's worth of reports without a fix a wide O^E(t−1) is
//!   moved one tick round a circle about the prior ([`PriorOrbit`]), so the
//!   sweep's orbit does not close on itself.
//! - Safe defaults: a refused π^E action keeps the previous estimate (λ = 0);
//!   a refused π^P action holds every known UUV at its reported position.

use super::drift::DriftTracker;
use super::orbit::PriorOrbit;
use super::{Plan, PlanInput, Planner, UuvView};
use crate::actor::{Actor, Guard};
use crate::policy::{frame_origin, Role};
use hhma_links::msg::UuvReport;
use hhma_sim::config::Scenario;
use hhma_sim::world::UUVS_PER_FORMATION;

/// π^E then π^P on one formation's USV.
pub struct RlPlanner {
    estimating: Box<dyn Actor>,
    planning: Box<dyn Actor>,
    origin: [f64; 2],
    drift: Option<DriftTracker>,
    orbit: Option<PriorOrbit>,
    estimating_guard: Guard,
    planning_guard: Guard,
}

/// `[O^E, r^E]` from the previous estimate and π^E's action [O′, r′, λ] (Eq. 11).
pub fn blend(previous: [f64; 4], action: &[f32]) -> [f64; 4] {
    let lambda = action[4] as f64;
    std::array::from_fn(|k| (1.0 - lambda) * previous[k] + lambda * action[k] as f64)
}

impl RlPlanner {
    /// A planner whose policies' frame has its origin at `origin` (x, y).
    pub fn new(estimating: Box<dyn Actor>, planning: Box<dyn Actor>, origin: [f64; 2]) -> Self {
        RlPlanner {
            estimating,
            planning,
            origin,
            drift: None,
            orbit: None,
            estimating_guard: Guard::new(Role::Estimating),
            planning_guard: Guard::new(Role::Planning),
        }
    }

    /// The planner for formation `f` of `sc`: its frame, the orbit of a
    /// fix-less estimate about its prior, and a drift tracker when the
    /// scenario's target drifts. Every runner (eval, agents, trainer, replay)
    /// builds its rl pipeline through this.
    pub fn for_formation(
        estimating: Box<dyn Actor>,
        planning: Box<dyn Actor>,
        sc: &Scenario,
        f: usize,
    ) -> Self {
        RlPlanner {
            drift: DriftTracker::for_scenario(sc),
            orbit: Some(PriorOrbit::new(sc, f)),
            ..RlPlanner::new(estimating, planning, frame_origin(sc, f))
        }
    }

    /// The first three of `p` (x, y, z) in the formation frame.
    fn local(&self, p: &[f32]) -> [f32; 3] {
        [
            (p[0] as f64 - self.origin[0]) as f32,
            (p[1] as f64 - self.origin[1]) as f32,
            p[2],
        ]
    }

    fn local_estimate(&self, e: [f64; 4]) -> [f32; 4] {
        [
            (e[0] - self.origin[0]) as f32,
            (e[1] - self.origin[1]) as f32,
            e[2] as f32,
            e[3] as f32,
        ]
    }

    /// Per UUV its ε (position in the formation frame) then `tail` of its
    /// report — zeros for a UUV never heard from — then the estimate.
    fn observation<const N: usize>(
        &self,
        role: Role,
        uuvs: &[Option<UuvView>],
        estimate: [f64; 4],
        tail: impl Fn(&UuvReport) -> [f32; N],
    ) -> Vec<f32> {
        let mut obs = Vec::with_capacity(role.obs_dim());
        for v in uuvs {
            match v {
                Some(v) => {
                    obs.extend(self.local(&v.report.pose));
                    obs.extend_from_slice(&v.report.pose[3..]);
                    obs.extend(tail(&v.report));
                }
                None => obs.extend(std::iter::repeat_n(0.0, 5 + N)),
            }
        }
        obs.extend(self.local_estimate(estimate));
        obs
    }

    /// The estimating observation (31): per UUV ε (5) and κ (4), then O^E(t−1), r^E(t−1).
    pub fn estimating_obs(&self, uuvs: &[Option<UuvView>], previous: [f64; 4]) -> Vec<f32> {
        self.observation(Role::Estimating, uuvs, previous, |r| {
            if r.detected() {
                let [x, y, z] = self.local(&r.kappa[1..]);
                [r.kappa[0], x, y, z]
            } else {
                [0.0; 4]
            }
        })
    }

    /// The planning observation (34): per UUV ε (5) and ν (5), then O^E(t), r^E(t).
    pub fn planning_obs(&self, uuvs: &[Option<UuvView>], estimate: [f64; 4]) -> Vec<f32> {
        self.observation(Role::Planning, uuvs, estimate, |r| r.vel)
    }

    /// Policy actions replaced by their safe default so far (π^E, π^P).
    pub fn fallbacks_by_role(&self) -> (u64, u64) {
        (
            self.estimating_guard.fallbacks(),
            self.planning_guard.fallbacks(),
        )
    }
}

impl Planner for RlPlanner {
    fn plan(&mut self, input: &PlanInput) -> Plan {
        let mut previous = input.estimate;
        if let Some(d) = &mut self.drift {
            let step = d.observe(input.tick, input.uuvs, previous);
            previous[0] += step[0];
            previous[1] += step[1];
        }
        if let Some(o) = &mut self.orbit {
            previous = o.step(input.uuvs, previous);
        }
        let obs_e = self.estimating_obs(input.uuvs, previous);
        let estimate = match self.estimating_guard.check(&mut *self.estimating, &obs_e) {
            Some(a) => {
                let [ox, oy] = self.origin;
                let global = [a[0] + ox as f32, a[1] + oy as f32, a[2], a[3], a[4]];
                blend(previous, &global)
            }
            None => previous,
        };
        let obs_p = self.planning_obs(input.uuvs, estimate);
        let waypoints = match self.planning_guard.check(&mut *self.planning, &obs_p) {
            Some(a) => std::array::from_fn(|i| {
                vec![[
                    a[3 * i] + self.origin[0] as f32,
                    a[3 * i + 1] + self.origin[1] as f32,
                    a[3 * i + 2],
                ]]
            }),
            None => std::array::from_fn(|i| {
                input.uuvs[i]
                    .map(|v| vec![[v.report.pose[0], v.report.pose[1], v.report.pose[2]]])
                    .unwrap_or_default()
            }),
        };
        Plan {
            waypoints,
            estimate: Some(estimate),
        }
    }

    fn fallbacks(&self) -> u64 {
        let (e, p) = self.fallbacks_by_role();
        e + p
    }
}

const _: () = assert!(UUVS_PER_FORMATION * 9 + 4 == Role::Estimating.obs_dim());
const _: () = assert!(UUVS_PER_FORMATION * 10 + 4 == Role::Planning.obs_dim());

#[cfg(test)]
mod tests {
    use super::*;
    use crate::actor::testing::Fixed;

    fn view(pos: [f32; 3], kappa: [f32; 4]) -> Option<UuvView> {
        Some(UuvView {
            report: UuvReport {
                tick: 0,
                pose: [pos[0], pos[1], pos[2], 0.1, 0.2],
                vel: [1.0, 0.0, 0.0, 0.0, 0.0],
                kappa,
            },
            age: 1,
        })
    }

    #[test]
    fn eq11_blends_the_previous_estimate_by_lambda() {
        let prev = [100.0, 100.0, -100.0, 80.0];
        assert_eq!(blend(prev, &[0.0, 50.0, -50.0, 10.0, 0.0]), prev);
        assert_eq!(
            blend(prev, &[0.0, 50.0, -50.0, 10.0, 1.0]),
            [0.0, 50.0, -50.0, 10.0]
        );
        assert_eq!(
            blend(prev, &[0.0, 50.0, -50.0, 10.0, 0.5]),
            [50.0, 75.0, -75.0, 45.0]
        );
    }

    #[test]
    fn observations_follow_the_contract_layout_in_the_formation_frame() {
        let p = RlPlanner::new(
            Box::new(Fixed(Err(String::new()))),
            Box::new(Fixed(Err(String::new()))),
            [300.0, 0.0],
        );
        let uuvs = [
            view([310.0, 20.0, -30.0], [1.0, 320.0, 40.0, -60.0]),
            None,
            view([350.0, 0.0, -10.0], [0.0; 4]),
        ];
        let e = p.estimating_obs(&uuvs, [400.0, 100.0, -100.0, 50.0]);
        assert_eq!(e.len(), 31);
        assert_eq!(
            &e[..9],
            &[10.0, 20.0, -30.0, 0.1, 0.2, 1.0, 20.0, 40.0, -60.0]
        );
        assert_eq!(&e[9..18], &[0.0; 9]);
        assert_eq!(
            &e[18..27],
            &[50.0, 0.0, -10.0, 0.1, 0.2, 0.0, 0.0, 0.0, 0.0]
        );
        assert_eq!(&e[27..], &[100.0, 100.0, -100.0, 50.0]);
        let pl = p.planning_obs(&uuvs, [400.0, 100.0, -100.0, 50.0]);
        assert_eq!(pl.len(), 34);
        assert_eq!(
            &pl[..10],
            &[10.0, 20.0, -30.0, 0.1, 0.2, 1.0, 0.0, 0.0, 0.0, 0.0]
        );
    }

    #[test]
    fn refused_actions_keep_the_estimate_and_hold_the_uuvs() {
        let mut p = RlPlanner::new(
            Box::new(Fixed(Ok(vec![f32::NAN; 5]))),
            Box::new(Fixed(Ok(vec![500.0; 9]))),
            [0.0, 0.0],
        );
        let uuvs = [view([10.0, 20.0, -30.0], [0.0; 4]), None, None];
        let prev = [100.0, 100.0, -100.0, 86.6];
        let plan = p.plan(&PlanInput {
            tick: 3,
            uuvs: &uuvs,
            reports: &[],
            oracle_target: None,
            estimate: prev,
        });
        assert_eq!(plan.estimate, Some(prev));
        assert_eq!(plan.waypoints[0], vec![[10.0, 20.0, -30.0]]);
        assert!(plan.waypoints[1].is_empty() && plan.waypoints[2].is_empty());
        assert_eq!(p.fallbacks_by_role(), (1, 1));
    }

    #[test]
    fn accepted_actions_become_the_estimate_and_the_mtps() {
        let mtps = vec![10.0, 10.0, -10.0, 20.0, 20.0, -20.0, 30.0, 30.0, -30.0];
        let mut p = RlPlanner::new(
            Box::new(Fixed(Ok(vec![60.0, 70.0, -80.0, 5.0, 1.0]))),
            Box::new(Fixed(Ok(mtps))),
            [200.0, 0.0],
        );
        let uuvs = [None, None, None];
        let plan = p.plan(&PlanInput {
            tick: 0,
            uuvs: &uuvs,
            reports: &[],
            oracle_target: None,
            estimate: [300.0, 100.0, -100.0, 86.6],
        });
        assert_eq!(plan.estimate, Some([260.0, 70.0, -80.0, 5.0]));
        assert_eq!(plan.waypoints[2], vec![[230.0, 30.0, -30.0]]);
        assert_eq!(p.fallbacks(), 0);
    }

    /// With a drifting target the estimate π^E starts from is moved on by
    /// the tracked velocity; with a static one it is the USV's as it was.
    #[test]
    fn a_drifting_target_moves_the_estimate_on_between_fixes() {
        let estimate_of = |drift: f64| {
            let mut sc = hhma_sim::config::Scenario::default();
            sc.target.drift_speed = drift;
            // π^E keeps the previous estimate (λ = 0); π^P holds still.
            let mut p = RlPlanner::for_formation(
                Box::new(Fixed(Ok(vec![0.0, 0.0, -100.0, 10.0, 0.0]))),
                Box::new(Fixed(Ok([100.0, 100.0, -100.0].repeat(3)))),
                &sc,
                0,
            );
            let mut estimate = [90.0, 100.0, -100.0, 10.0];
            for tick in 0..60u64 {
                // A fix right on a target drifting east at 0.8 m/s.
                let x = 90.0 + 0.8 * tick as f32;
                let mut v = view([x - 10.0, 100.0, -100.0], [1.0, x, 100.0, -100.0]);
                v.as_mut().unwrap().report.tick = tick;
                let uuvs = [v, None, None];
                let input = PlanInput {
                    tick,
                    uuvs: &uuvs,
                    reports: &[],
                    oracle_target: None,
                    estimate,
                };
                estimate = p.plan(&input).estimate.unwrap();
            }
            estimate
        };
        assert_eq!(estimate_of(0.0), [90.0, 100.0, -100.0, 10.0]);
        let moved = estimate_of(1.0);
        // The target is at x = 137.2 by tick 59: the estimate has followed
        // most of the way, on the fixes' line.
        assert!(moved[0] > 120.0 && moved[0] < 140.0, "{moved:?}");
        assert!(
            (moved[1] - 100.0).abs() < 2.0 && moved[2] == -100.0,
            "{moved:?}"
        );
    }
}
