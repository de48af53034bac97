//! Per-planner summary statistics of an evaluation.

use hhma_agents::mission::EpisodeResult;
use serde::Serialize;

/// Table I's buffer size (max steps): the horizon the paper trained its search for.
pub const PAPER_HORIZON_S: f64 = 640.0;

/// One planner's figures, as written to eval.json.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct PlannerStats {
    pub planner: String,
    pub episodes: usize,
    /// Fraction of episodes that found the target (0–1).
    pub success_rate: f64,
    /// Mean search time of the successful episodes (s).
    pub mean_success_time_s: Option<f64>,
    /// Median and 90th percentile of the successful episodes' search time (s).
    pub p50_time_s: Option<f64>,
    pub p90_time_s: Option<f64>,
    /// Fraction of episodes that found the target within 640 s.
    pub success_within_640s: f64,
    pub frames_sent: u64,
    pub frames_delivered: u64,
    pub frames_dropped: u64,
    /// Policy actions replaced by a safe default, over all episodes.
    pub policy_fallbacks: u64,
}

/// The `q`-quantile (0–1) of sorted values, by the nearest-rank rule.
fn quantile(sorted: &[f64], q: f64) -> Option<f64> {
    if sorted.is_empty() {
        return None;
    }
    let rank = ((q * sorted.len() as f64).ceil() as usize).clamp(1, sorted.len());
    Some(sorted[rank - 1])
}

impl PlannerStats {
    pub fn of(planner: &str, eps: &[&EpisodeResult]) -> Self {
        let mut times: Vec<f64> = eps.iter().filter(|e| e.success).map(|e| e.time).collect();
        times.sort_by(f64::total_cmp);
        let n = eps.len().max(1) as f64;
        let frames = |f: fn(&hhma_links::emulator::LinkReport) -> u64| -> u64 {
            eps.iter().flat_map(|e| e.links.values()).map(f).sum()
        };
        PlannerStats {
            planner: planner.to_string(),
            episodes: eps.len(),
            success_rate: times.len() as f64 / n,
            mean_success_time_s: (!times.is_empty())
                .then(|| times.iter().sum::<f64>() / times.len() as f64),
            p50_time_s: quantile(&times, 0.5),
            p90_time_s: quantile(&times, 0.9),
            success_within_640s: times.iter().filter(|&&t| t <= PAPER_HORIZON_S).count() as f64 / n,
            frames_sent: frames(|r| r.sent),
            frames_delivered: frames(|r| r.delivered),
            frames_dropped: frames(|r| r.dropped_range + r.dropped_loss + r.dropped_collision),
            policy_fallbacks: eps.iter().map(|e| e.policy_fallbacks).sum(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_rank_quantiles() {
        let v = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0];
        assert_eq!(quantile(&v, 0.5), Some(5.0));
        assert_eq!(quantile(&v, 0.9), Some(9.0));
        assert_eq!(quantile(&[], 0.5), None);
    }
}
