//! The `homing` rule planner: the rl pipeline (estimate, Eq. 11 blend, plan)
//! with hand-written actors in place of π^E and π^P.
//!
//! It is a baseline of ours (not in the paper) and the teacher the search
//! trainer clones before MPRL fine-tuning: the rules read exactly the
//! observation vectors the policies read, so whatever they do a policy can
//! represent.
//!
//! - Estimating: a scalar Kalman update. The sonar's Eq. 4 noise multiplies
//!   each of azimuth A, elevation E and range R by N(0, m²) with
//!   m = max(|A|/θ_H, |E|/θ_V, R/R_max), so a fix is trusted with a standard
//!   deviation of m·R·√(1 + A² + E²) (at least 2 m), A and E read back from
//!   the fix and the reporting UUV's pose, R the farthest range the current
//!   estimate allows: the noisy reading's own range says little (a Monte Carlo
//!   of Eq. 4 over the sector gives a median error of 43 m for readings under
//!   10 m), and trusting short readings pinned early estimates between the
//!   UUVs and the target. Several fixes in one tick are fused by their
//!   information. The estimate's radius plays the estimate's standard
//!   deviation, inflated by a process noise every tick so that the estimate
//!   keeps following new fixes. Without a fix the estimate relaxes back
//!   towards the prior (the target region's centre and half-diagonal), so a
//!   wrong estimate is eventually given up. The prior and the sonar come from
//!   the scenario ([`HomingRules::new`]).
//! - Planning, in two modes on the estimate's radius:
//!   - *Sweep* while the estimate is still wide: the UUVs circle the
//!     estimated centre on three depth layers, each chasing a point ahead of
//!     itself on a circle whose radius shrinks with the estimate's. The
//!     widest circle leaves the sonar just enough reach to cover the target
//!     region's corners; the layers' spacing scales with the sonar range.
//!   - *Pursuit* once a fix has narrowed it: every UUV aims well beyond the
//!     estimate on its line to it, so it crosses the estimate at full speed
//!     with its forward-looking sonar on it and turns back once past. A find
//!     needs the target within 10 m *and* in the sonar's sector; UUVs that
//!     circled a narrow estimate passed within metres of the target with it
//!     beside or behind them.

use crate::actor::Actor;
use crate::policy::{frame_origin, Role};
use hhma_sim::config::Scenario;
use hhma_sim::geom::Vec3;
use hhma_sim::sonar::{noise_level, polar, SonarConfig};
use hhma_sim::uuv::UuvState;
use hhma_sim::world::UUVS_PER_FORMATION;

/// Fraction of the gap to the prior radius closed per tick without a fix:
/// slow, so that a UUV that turns back after crossing the estimate still
/// finds it narrow.
const RELAX: f32 = 0.005;
/// The smallest standard deviation a fix is given (m).
const MIN_SIGMA: f32 = 2.0;
/// The smallest radius an update may leave (m).
const MIN_RADIUS: f32 = 2.0;
/// Variance added to the estimate before each update (m²).
const PROCESS_NOISE: f32 = 9.0;
/// The widest sweep circle is the target region's horizontal half-diagonal
/// less this fraction of the sonar range (35 m at Table I's region and 60 m
/// sonar), and at least [`MIN_SWEEP_PER_RANGE`] of the range.
const SWEEP_REACH_PER_RANGE: f32 = 0.6;
const MIN_SWEEP_PER_RANGE: f32 = 0.25;
/// How the sweep circle scales with the estimate radius.
const SWEEP_PER_RADIUS: f32 = 0.5;
/// Below this fraction of the prior radius the UUVs pursue the estimate
/// (60 m at Table I's region: reached by the first fix).
const PURSUE_BELOW: f32 = 0.7;
/// How far beyond the estimate a pursuing UUV aims, as a fraction of the
/// prior radius (then clamped into the MTP bounds).
const OVERSHOOT: f32 = 1.4;
/// Depth offsets of the three layers at the prior radius, as fractions of the
/// sonar range (±30 m at 60 m), scaled with the estimate radius.
const LAYERS_PER_RANGE: [f32; UUVS_PER_FORMATION] = [0.5, 0.0, -0.5];
/// How far ahead on the circle each UUV aims (rad): more than a quarter
/// turn, so its chord stays within the sonar's ±60° of the centre.
const LEAD: f32 = 2.0;

/// What the rules know of the scenario, for one formation: the prior its USV
/// starts from (in the formation frame) and the sonar its UUVs carry.
#[derive(Clone, Debug)]
pub struct HomingRules {
    /// [x, y, z, r]: where the estimate relaxes to without a fix.
    prior: [f32; 4],
    sonar: SonarConfig,
    /// The widest sweep circle (m).
    sweep: f32,
}

/// The estimating rule on the π^E observation (31 → 5).
#[derive(Clone, Debug)]
pub struct HomingEstimator(pub HomingRules);

/// The planning rule on the π^P observation (34 → 9).
#[derive(Clone, Debug)]
pub struct HomingPlanner(pub HomingRules);

fn clamp_to(role: Role, k: usize, v: f32) -> f32 {
    v.clamp(role.action_low()[k], role.action_high()[k])
}

/// The standard deviation (m) of a sonar fix reported by a UUV at `pose`,
/// given the estimate `prev` [x, y, z, r] (all in one frame). The range the
/// noise scales with is not the noisy reading's (short readings are as often
/// far targets) but the farthest the estimate allows,
/// min(R_max, |O^E − η^U| + r^E).
pub(crate) fn fix_sigma(sonar: &SonarConfig, pose: &[f32; 5], fix: [f32; 3], prev: &[f32]) -> f32 {
    let uuv = UuvState {
        pose: pose.map(f64::from),
        vel: [0.0; 5],
    };
    let [a, e, _] = polar(sonar, &uuv, &Vec3::from(fix.map(f64::from)));
    let to_estimate = (0..3)
        .map(|k| (prev[k] - pose[k]).powi(2))
        .sum::<f32>()
        .sqrt();
    let range = f64::from(to_estimate + prev[3]).min(sonar.range);
    let m = sonar.noise_scale * noise_level(sonar, &[a, e, range]);
    let sigma = m * range * (1.0 + a * a + e * e).sqrt();
    (sigma as f32).max(MIN_SIGMA)
}

impl HomingRules {
    /// The rules for formation `f` of `sc`: its prior ([`Scenario::prior`])
    /// moved into the formation frame ([`frame_origin`]), and the scenario's
    /// sonar.
    pub fn new(sc: &Scenario, f: usize) -> Self {
        let [x, y, z, r] = sc.prior(f);
        let o = frame_origin(sc, f);
        let (lo, hi) = sc.target_box_of(f);
        let half_diagonal = ((hi.x - lo.x).hypot(hi.y - lo.y) / 2.0) as f32;
        let range = sc.sonar.range as f32;
        HomingRules {
            prior: [(x - o[0]) as f32, (y - o[1]) as f32, z as f32, r as f32],
            sonar: sc.sonar.clone(),
            sweep: (half_diagonal - SWEEP_REACH_PER_RANGE * range).max(MIN_SWEEP_PER_RANGE * range),
        }
    }

    /// The estimating action [O′, r′, λ] for one observation.
    pub fn estimate(&self, obs: &[f32]) -> [f32; 5] {
        let prev = &obs[27..31];
        let (mut info, mut sum) = (0.0f32, [0.0f32; 3]);
        for u in obs[..27].chunks(9) {
            if u[5] > 0.5 {
                let fix = [u[6], u[7], u[8]];
                let pose = [u[0], u[1], u[2], u[3], u[4]];
                let w = 1.0 / fix_sigma(&self.sonar, &pose, fix, prev).powi(2);
                info += w;
                (0..3).for_each(|k| sum[k] += w * fix[k]);
            }
        }
        let r = prev[3].max(MIN_RADIUS);
        let raw = if info > 0.0 {
            let fused = sum.map(|s| s / info);
            let predicted = r * r + PROCESS_NOISE;
            let lambda = predicted * info / (predicted * info + 1.0);
            // r' such that (1 − λ) r + λ r' = √((1 − λ) P), the posterior deviation.
            let target = ((1.0 - lambda) * predicted).sqrt().max(MIN_RADIUS);
            let r_new = (target - (1.0 - lambda) * r) / lambda;
            [fused[0], fused[1], fused[2], r_new, lambda]
        } else {
            let p = self.prior;
            [p[0], p[1], p[2], p[3], RELAX]
        };
        std::array::from_fn(|k| clamp_to(Role::Estimating, k, raw[k]))
    }

    /// The planning action (three MTPs) for one observation.
    pub fn plan(&self, obs: &[f32]) -> [f32; 9] {
        let e = &obs[30..34];
        let pursue = e[3] < PURSUE_BELOW * self.prior[3];
        let range = self.sonar.range as f32;
        let sweep = (SWEEP_PER_RADIUS * e[3]).min(self.sweep);
        let depth = (e[3] / self.prior[3]).min(1.0);
        let mut a = [0.0f32; 9];
        for (i, u) in obs[..30].chunks(10).enumerate() {
            let mtp = if pursue {
                let to = [e[0] - u[0], e[1] - u[1], e[2] - u[2]];
                let d = to.iter().map(|c| c * c).sum::<f32>().sqrt().max(1e-3);
                let beyond = OVERSHOOT * self.prior[3] / d;
                std::array::from_fn(|k| e[k] + beyond * to[k])
            } else {
                let phi = (u[1] - e[1]).atan2(u[0] - e[0]) + LEAD;
                [
                    e[0] + sweep * phi.cos(),
                    e[1] + sweep * phi.sin(),
                    e[2] + LAYERS_PER_RANGE[i] * range * depth,
                ]
            };
            for k in 0..3 {
                a[3 * i + k] = clamp_to(Role::Planning, 3 * i + k, mtp[k]);
            }
        }
        a
    }
}

impl Actor for HomingEstimator {
    fn act(&mut self, obs: &[f32]) -> Result<Vec<f32>, String> {
        Ok(self.0.estimate(obs).to_vec())
    }
}

impl Actor for HomingPlanner {
    fn act(&mut self, obs: &[f32]) -> Result<Vec<f32>, String> {
        Ok(self.0.plan(obs).to_vec())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The rules on the paper's scenario: prior [100, 100, −100, 86.6], 60 m sonar.
    fn paper() -> HomingRules {
        HomingRules::new(&Scenario::default(), 0)
    }

    fn estimating_obs(fixes: [Option<([f32; 3], [f32; 3])>; 3], prev: [f32; 4]) -> Vec<f32> {
        let mut obs = Vec::new();
        for f in fixes {
            match f {
                Some((p, s)) => obs.extend([p[0], p[1], p[2], 0.0, 0.0, 1.0, s[0], s[1], s[2]]),
                None => obs.extend([10.0, 10.0, -10.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]),
            }
        }
        obs.extend(prev);
        obs
    }

    /// The estimate after one rule action and the Eq. 11 blend.
    fn next(fixes: [Option<([f32; 3], [f32; 3])>; 3], prev: [f32; 4]) -> [f64; 4] {
        let a = paper().estimate(&estimating_obs(fixes, prev));
        crate::planner::blend(prev.map(f64::from), &a)
    }

    #[test]
    fn without_a_fix_the_estimate_relaxes_towards_the_prior() {
        let prev = [120.0, 80.0, -90.0, 10.0];
        let next = next([None; 3], prev);
        // 0.5 % of the way to [100, 100, −100, 86.6].
        let want = [119.9, 80.1, -90.05, 10.383];
        assert!((0..4).all(|k| (next[k] - want[k]).abs() < 1e-3), "{next:?}");
    }

    #[test]
    fn a_first_fix_takes_most_of_the_way_from_the_prior() {
        let prev = [100.0, 100.0, -100.0, 86.6];
        let fix = Some(([50.0, 50.0, -50.0], [60.0, 50.0, -50.0]));
        let next = next([fix, None, None], prev);
        // The prior allows the full 60 m: σ = 60 m, P = 86.6² + 9, λ = P / (P + 3600).
        let p = 86.6f64.powi(2) + 9.0;
        let lambda = p / (p + 3600.0);
        assert!((next[0] - (100.0 - 40.0 * lambda)).abs() < 1e-3, "{next:?}");
        assert!(
            (next[3] - ((1.0 - lambda) * p).sqrt()).abs() < 1e-3,
            "{next:?}"
        );
    }

    #[test]
    fn a_fix_near_a_confident_estimate_is_trusted() {
        let prev = [62.0, 50.0, -50.0, 3.0];
        let fix = Some(([50.0, 50.0, -50.0], [60.0, 50.0, -50.0]));
        let next = next([fix, None, None], prev);
        // Range ≤ 12 + 3 m: m = 0.25, σ = 3.75 m against P = 18 m²: λ = 0.56.
        let lambda = 18.0 / (18.0 + 3.75f64.powi(2));
        assert!((next[0] - (62.0 - 2.0 * lambda)).abs() < 1e-3, "{next:?}");
    }

    #[test]
    fn a_far_fix_moves_a_confident_estimate_only_a_little() {
        let prev = [100.0, 100.0, -100.0, 5.0];
        let fix = Some(([40.0, 100.0, -100.0], [95.0, 100.0, -100.0]));
        let next = next([None, fix, None], prev);
        // 60 m from the estimate: σ = 60 m against P = 34 m²: λ ≈ 0.01.
        assert!(next[0] > 99.9 && next[0] < 100.0, "{next:?}");
    }

    /// Three UUVs east, north and west of the estimated centre (100, 100, −100).
    fn planning_obs(radius: f32) -> Vec<f32> {
        let mut obs = vec![0.0f32; 34];
        obs[..3].copy_from_slice(&[150.0, 100.0, -100.0]);
        obs[10..13].copy_from_slice(&[100.0, 150.0, -100.0]);
        obs[20..23].copy_from_slice(&[50.0, 100.0, -100.0]);
        obs[30..34].copy_from_slice(&[100.0, 100.0, -100.0, radius]);
        obs
    }

    #[test]
    fn a_wide_estimate_is_swept_in_circles_on_three_layers() {
        let a = paper().plan(&planning_obs(86.6));
        // UUV 1 east of the centre aims 2 rad ahead on a circle of
        // 50√2 − 0.6 · 60 = 34.7 m, 30 m up; UUV 3 30 m down.
        let sweep = 50.0 * 2f32.sqrt() - 36.0;
        assert!((a[0] - (100.0 + sweep * 2f32.cos())).abs() < 1e-3, "{a:?}");
        assert!((a[1] - (100.0 + sweep * 2f32.sin())).abs() < 1e-3, "{a:?}");
        assert!((a[2] + 70.0).abs() < 1e-3 && (a[8] + 130.0).abs() < 1e-3);
    }

    #[test]
    fn a_narrow_estimate_is_crossed_from_every_side() {
        // r^E < 0.7 · 86.6: each UUV aims 121 m past the centre on its line
        // to it, clamped into the 200 m cube.
        let a = paper().plan(&planning_obs(40.0));
        let want = [0.0, 100.0, -100.0, 100.0, 0.0, -100.0, 200.0, 100.0, -100.0];
        assert!((0..9).all(|k| (a[k] - want[k]).abs() < 1e-3), "{a:?}");
        // Unclamped: a UUV 10 m east and 10 m above aims as far on, below-west.
        let mut obs = planning_obs(40.0);
        obs[..3].copy_from_slice(&[110.0, 100.0, -90.0]);
        let a = paper().plan(&obs);
        let on = 1.4 * 86.6 / 2f32.sqrt();
        assert!((a[0] - (100.0 - on)).abs() < 1e-2 && (a[2] - (-100.0 - on)).abs() < 1e-2);
    }

    #[test]
    fn the_sweep_and_the_prior_follow_the_scenario() {
        let mut sc = Scenario::default();
        sc.sonar.range = 40.0;
        sc.formations.push(hhma_sim::config::FormationConfig {
            origin: [200.0, 0.0],
        });
        sc.region.target_max[0] = 350.0;
        // Formation 1 owns x ∈ [200, 400]: its part of the target region is
        // x ∈ [200, 350], centred at the middle of its frame ([`frame_origin`]
        // is 25 m west of its corner).
        let rules = HomingRules::new(&sc, 1);
        let r = (150.0f32.powi(2) + 2.0 * 100.0f32.powi(2)).sqrt() / 2.0;
        let want = [100.0, 100.0, -100.0, r];
        assert!(
            (0..4).all(|k| (rules.prior[k] - want[k]).abs() < 1e-3),
            "{:?}",
            rules.prior
        );
        let mut obs = vec![0.0f32; 34];
        obs[..3].copy_from_slice(&[150.0, 100.0, -100.0]);
        obs[30..34].copy_from_slice(&[100.0, 100.0, -100.0, r]);
        let a = rules.plan(&obs);
        // 40 m sonar: layers ±20 m at the prior radius.
        assert!(
            (a[2] + 80.0).abs() < 1e-3 && (a[8] + 120.0).abs() < 1e-3,
            "{a:?}"
        );
        // The widest circle leaves an 80 m sonar 0.6 · 80 m to the corners of
        // the paper's region: 50√2 − 48 = 22.7 m.
        let mut sc = Scenario::default();
        sc.sonar.range = 80.0;
        let rules = HomingRules::new(&sc, 0);
        assert!((rules.sweep - (50.0 * 2f32.sqrt() - 48.0)).abs() < 1e-3);
        sc.sonar.range = 200.0;
        assert_eq!(HomingRules::new(&sc, 0).sweep, 50.0);
    }
}
