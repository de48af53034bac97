//! Running observation normalisation.
//!
//! The statistics are merged once per PPO iteration (after the update) and are
//! frozen in between, so the old and new log-probabilities of one update see
//! the same network input. The final mean/std are frozen into the exported
//! ONNX graph (`x = (obs − mean) / std`).

use serde::{Deserialize, Serialize};

/// Per-field count, mean and sum of squared deviations (Chan et al. merge).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunningNorm {
    count: f64,
    mean: Vec<f64>,
    m2: Vec<f64>,
}

/// Floor on the standard deviation: a field that never varies (e.g. pitch
/// before any pitching) must not blow up the normalised input.
const MIN_STD: f64 = 1e-2;

impl RunningNorm {
    /// Identity normalisation until the first merge.
    pub fn new(dim: usize) -> Self {
        RunningNorm {
            count: 0.0,
            mean: vec![0.0; dim],
            m2: vec![0.0; dim],
        }
    }

    /// Merges a batch of rows (`rows.len()` a multiple of the width), in row
    /// order so the result never depends on threading.
    pub fn update(&mut self, rows: &[f32]) {
        let dim = self.mean.len();
        let n = (rows.len() / dim) as f64;
        if n == 0.0 {
            return;
        }
        for k in 0..dim {
            let col = rows.iter().skip(k).step_by(dim).map(|&x| x as f64);
            let bmean = col.clone().sum::<f64>() / n;
            let bm2: f64 = col.map(|x| (x - bmean).powi(2)).sum();
            let delta = bmean - self.mean[k];
            let total = self.count + n;
            self.mean[k] += delta * n / total;
            self.m2[k] += bm2 + delta * delta * self.count * n / total;
        }
        self.count += n;
    }

    /// Mean as the network sees it.
    pub fn mean_f32(&self) -> Vec<f32> {
        self.mean.iter().map(|&m| m as f32).collect()
    }

    /// Standard deviation as the network sees it (1 before any data).
    pub fn std_f32(&self) -> Vec<f32> {
        self.m2
            .iter()
            .map(|&m2| {
                if self.count > 1.0 {
                    (m2 / self.count).sqrt().max(MIN_STD) as f32
                } else {
                    1.0
                }
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn batched_merge_matches_one_pass_statistics() {
        let rows: Vec<f32> = (0..60).map(|i| ((i * 37) % 17) as f32 - 3.0).collect();
        let mut a = RunningNorm::new(3);
        a.update(&rows[..27]);
        a.update(&rows[27..]);
        let mut b = RunningNorm::new(3);
        b.update(&rows);
        for k in 0..3 {
            assert!((a.mean[k] - b.mean[k]).abs() < 1e-12);
            assert!((a.m2[k] - b.m2[k]).abs() < 1e-9);
        }
        let col0: Vec<f64> = rows.iter().step_by(3).map(|&x| x as f64).collect();
        let mean = col0.iter().sum::<f64>() / 20.0;
        let var = col0.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / 20.0;
        assert!((b.std_f32()[0] as f64 - var.sqrt()).abs() < 1e-5);
    }
}
