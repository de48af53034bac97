//! Order statistics shared by every report of the project: eval's search-time
//! percentiles, the bench medians, the sim's real-time pacing and the link delay
//! histogram all use the one nearest-rank rule, so their figures agree.

/// The 1-based nearest rank of the `q`-quantile (0–1) among `n ≥ 1` values: the
/// smallest rank with at least `q·n` of the values at or below it.
pub fn nearest_rank(q: f64, n: usize) -> usize {
    ((q * n as f64).ceil() as usize).clamp(1, n.max(1))
}

/// The `q`-quantile (0–1) of `values` by the nearest-rank rule, `None` for none.
/// Sorts `values` in place (NaN last), so several quantiles of one sample cost one sort.
pub fn quantile(values: &mut [f64], q: f64) -> Option<f64> {
    if values.is_empty() {
        return None;
    }
    values.sort_by(f64::total_cmp);
    Some(values[nearest_rank(q, values.len()) - 1])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_rank_quantiles() {
        let mut v = [10.0, 9.0, 8.0, 7.0, 6.0, 5.0, 4.0, 3.0, 2.0, 1.0];
        assert_eq!(quantile(&mut v, 0.5), Some(5.0));
        assert_eq!(quantile(&mut v, 0.9), Some(9.0));
        assert_eq!(quantile(&mut v, 0.99), Some(10.0));
        assert_eq!(quantile(&mut v, 0.0), Some(1.0));
        assert_eq!(quantile(&mut [], 0.5), None);
        assert_eq!(quantile(&mut [3.0, 1.0], 0.5), Some(1.0));
    }
}
