//! Planners: what the USV computer runs to turn its UUVs' reports into MTPs.
//!
//! Rule-based sweeps (the paper's Sec. V-C baselines), the `oracle` that knows the
//! target (the lower bound every method is compared to), the `homing` rules
//! (ours: the rl pipeline with hand-written actors, the trainer's teacher) and —
//! with the ONNX policies — the `rl` planner (π^E then π^P), and the `bayes`
//! planner (ours: a belief over the target from the sonar's own model).

mod bayes;
mod drift;
mod homing;
mod oracle;
mod orbit;
mod rl;
mod sweep;

pub use bayes::BayesPlanner;
pub use drift::DriftTracker;
pub use homing::{HomingEstimator, HomingPlanner, HomingRules};
pub use oracle::Oracle;
pub use orbit::PriorOrbit;
pub use rl::{blend, RlPlanner};
pub use sweep::{parallel_path, square_path, Sweep};

use crate::policy::{PolicyError, PolicyFiles, Role};

use hhma_links::msg::UuvReport;
use hhma_sim::config::Scenario;
use hhma_sim::geom::Vec3;
use hhma_sim::world::{Starts, UUVS_PER_FORMATION};
use std::fmt;
use std::str::FromStr;

/// One UUV as the USV knows it: its last report and how old that is.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct UuvView {
    pub report: UuvReport,
    /// Ticks since the report was sensed.
    pub age: u64,
}

impl UuvView {
    pub fn position(&self) -> Vec3 {
        let p = self.report.pose;
        Vec3::new(p[0] as f64, p[1] as f64, p[2] as f64)
    }
}

/// What a planner sees at one tick.
#[derive(Clone, Debug)]
pub struct PlanInput<'a> {
    pub tick: u64,
    pub uuvs: &'a [Option<UuvView>; UUVS_PER_FORMATION],
    /// Every report delivered this tick, by UUV index (0-based), in the order
    /// they arrived: late ones and duplicates included, so a planner that
    /// learns from every report deduplicates by UUV and tick itself.
    pub reports: &'a [(usize, UuvReport)],
    /// The true target: only set for the oracle.
    pub oracle_target: Option<Vec3>,
    /// The USV's current target estimate [x, y, z, r] (the `rl` planner's
    /// O^E(t−1), r^E(t−1); an operator override shows here).
    pub estimate: [f64; 4],
}

/// A planner's decision: the waypoints to send each UUV (empty: send nothing new)
/// and the current target estimate [x, y, z, r], when the planner has one.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Plan {
    pub waypoints: [Vec<[f32; 3]>; UUVS_PER_FORMATION],
    pub estimate: Option<[f64; 4]>,
}

/// A formation's planner (runs on the USV).
pub trait Planner: Send {
    fn plan(&mut self, input: &PlanInput) -> Plan;
    /// Policy actions replaced by a safe default so far (policy planners only).
    fn fallbacks(&self) -> u64 {
        0
    }
}

/// The planners by name, as the CLI and configs spell them.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum PlannerKind {
    Parallel,
    DenseParallel,
    ExtendedSquare,
    DenseExtendedSquare,
    Oracle,
    /// π^E + Eq. 11 + π^P from ONNX files (paper Sec. IV).
    Rl,
    /// The same pipeline with the hand-written [`HomingEstimator`] and
    /// [`HomingPlanner`] (ours, not in the paper).
    Homing,
    /// [`BayesPlanner`]: a belief over the target and MTPs where a detection
    /// is likeliest (ours, not in the paper).
    Bayes,
}

impl PlannerKind {
    /// Every planner, in the order of the paper's Table II (then the oracle).
    pub const ALL: [PlannerKind; 8] = [
        PlannerKind::Rl,
        PlannerKind::Homing,
        PlannerKind::Bayes,
        PlannerKind::Parallel,
        PlannerKind::DenseParallel,
        PlannerKind::ExtendedSquare,
        PlannerKind::DenseExtendedSquare,
        PlannerKind::Oracle,
    ];

    pub fn name(self) -> &'static str {
        match self {
            PlannerKind::Parallel => "parallel",
            PlannerKind::DenseParallel => "dense-parallel",
            PlannerKind::ExtendedSquare => "extended-square",
            PlannerKind::DenseExtendedSquare => "dense-extended-square",
            PlannerKind::Oracle => "oracle",
            PlannerKind::Rl => "rl",
            PlannerKind::Homing => "homing",
            PlannerKind::Bayes => "bayes",
        }
    }

    /// Whether the world must hand the true target to the USV.
    pub fn needs_oracle(self) -> bool {
        self == PlannerKind::Oracle
    }

    /// The start the method prescribes (the sweeps' fixed starts), or random.
    pub fn starts(self, sc: &Scenario) -> Starts {
        let b = &sc.baselines;
        let xy = match self {
            PlannerKind::Parallel | PlannerKind::DenseParallel => b.parallel_start,
            PlannerKind::ExtendedSquare | PlannerKind::DenseExtendedSquare => b.square_start,
            PlannerKind::Oracle | PlannerKind::Rl | PlannerKind::Homing | PlannerKind::Bayes => {
                return Starts::Random
            }
        };
        let per_formation = sc
            .formations
            .iter()
            .map(|f| {
                std::array::from_fn(|i| {
                    (
                        Vec3::new(f.origin[0] + xy[0], f.origin[1] + xy[1], b.start_heights[i]),
                        std::f64::consts::FRAC_PI_2,
                    )
                })
            })
            .collect();
        Starts::Fixed(per_formation)
    }

    /// Whether the planner is one of the paper's four rule-based sweeps,
    /// which its Sec. V ran as ideal point masses.
    pub fn is_sweep(self) -> bool {
        matches!(
            self,
            PlannerKind::Parallel
                | PlannerKind::DenseParallel
                | PlannerKind::ExtendedSquare
                | PlannerKind::DenseExtendedSquare
        )
    }

    /// Whether the planner runs the estimating and planning policy files.
    pub fn needs_policies(self) -> bool {
        self == PlannerKind::Rl
    }

    /// Whether the UUVs drive with π^M by default (the rl pipeline and its
    /// teacher, which the trainer runs with π^M); the sweeps drive with the
    /// geometric controller, as the paper's baselines did.
    pub fn drives_with_moving_policy(self) -> bool {
        matches!(self, PlannerKind::Rl | PlannerKind::Homing)
    }

    /// A planner instance for formation `f` (the `rl` planner loads its two
    /// policy files from `policies`).
    pub fn build(
        self,
        sc: &Scenario,
        f: usize,
        policies: &PolicyFiles,
    ) -> Result<Box<dyn Planner>, PolicyError> {
        let b = &sc.baselines;
        Ok(match self {
            PlannerKind::Parallel => Box::new(Sweep::new(sc, f, parallel_path, b.spacing)),
            PlannerKind::DenseParallel => {
                Box::new(Sweep::new(sc, f, parallel_path, b.dense_spacing))
            }
            PlannerKind::ExtendedSquare => Box::new(Sweep::new(sc, f, square_path, b.spacing)),
            PlannerKind::DenseExtendedSquare => {
                Box::new(Sweep::new(sc, f, square_path, b.dense_spacing))
            }
            PlannerKind::Oracle => Box::new(Oracle),
            PlannerKind::Rl => Box::new(RlPlanner::for_formation(
                Box::new(policies.load(Role::Estimating)?),
                Box::new(policies.load(Role::Planning)?),
                sc,
                f,
            )),
            PlannerKind::Homing => {
                let rules = HomingRules::new(sc, f);
                Box::new(RlPlanner::for_formation(
                    Box::new(HomingEstimator(rules.clone())),
                    Box::new(HomingPlanner(rules)),
                    sc,
                    f,
                ))
            }
            PlannerKind::Bayes => Box::new(BayesPlanner::new(sc, f)),
        })
    }
}

impl fmt::Display for PlannerKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A planner name that does not exist.
#[derive(Debug, thiserror::Error)]
#[error("unknown planner '{0}' (expected one of: all, rl, homing, bayes, parallel, dense-parallel, extended-square, dense-extended-square, oracle)")]
pub struct UnknownPlanner(pub String);

impl FromStr for PlannerKind {
    type Err = UnknownPlanner;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        PlannerKind::ALL
            .into_iter()
            .find(|k| k.name() == s)
            .ok_or_else(|| UnknownPlanner(s.to_string()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_unknown_names_are_rejected() {
        for k in PlannerKind::ALL {
            assert_eq!(k.name().parse::<PlannerKind>().unwrap(), k);
        }
        let e = "spiral".parse::<PlannerKind>().unwrap_err().to_string();
        assert!(
            e.contains("'spiral'") && e.contains("dense-parallel"),
            "{e}"
        );
    }
}
