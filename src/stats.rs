//! Per-planner summary statistics of an evaluation.

use hhma_agents::mission::EpisodeResult;
use hhma_links::emulator::LinkTotals;
use hhma_links::stats::quantile;
use serde::Serialize;
use std::collections::BTreeMap;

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
    /// Per link (`acoustic`, `rf`), every frame's fate summed over the episodes.
    pub links: BTreeMap<String, LinkTotals>,
    /// Policy actions replaced by a safe default, over all episodes.
    pub policy_fallbacks: u64,
}

impl PlannerStats {
    pub fn of(planner: &str, eps: &[&EpisodeResult]) -> Self {
        let mut times: Vec<f64> = eps.iter().filter(|e| e.success).map(|e| e.time).collect();
        // Sorted before the mean sums them, so its rounding does not depend on episode order.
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
            p50_time_s: quantile(&mut times, 0.5),
            p90_time_s: quantile(&mut times, 0.9),
            success_within_640s: times.iter().filter(|&&t| t <= PAPER_HORIZON_S).count() as f64 / n,
            frames_sent: frames(|r| r.sent),
            frames_delivered: frames(|r| r.delivered),
            frames_dropped: frames(|r| r.dropped()),
            links: eps
                .iter()
                .flat_map(|e| &e.links)
                .fold(BTreeMap::new(), |mut m, (link, r)| {
                    m.entry(link.clone())
                        .or_insert_with(LinkTotals::default)
                        .add(r);
                    m
                }),
            policy_fallbacks: eps.iter().map(|e| e.policy_fallbacks).sum(),
        }
    }
}
