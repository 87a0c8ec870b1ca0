//! Running observation normalization per node kind (one mean and variance per feature, shared by
//! all nodes of a kind, so a child with new nodes inherits statistics that fit them): batched
//! Welford updates, a variance floor and clipping, as in the reference (floor 1e-2, clip ±5).

use serde::{Deserialize, Serialize};

/// Statistics of one node kind's features.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunningNorm {
    /// Samples seen (node observations).
    pub count: f64,
    /// Mean per feature.
    pub mean: Vec<f64>,
    /// Population variance per feature.
    pub var: Vec<f64>,
    /// Variance floor.
    pub var_floor: f64,
    /// Clip bound of normalized values.
    pub clip: f64,
}

impl RunningNorm {
    /// Fresh statistics for `features` features.
    pub fn new(features: usize) -> RunningNorm {
        RunningNorm { count: 0.0, mean: vec![0.0; features], var: vec![1.0; features], var_floor: 1e-2, clip: 5.0 }
    }

    /// Adds a batch of rows (`data.len()` a multiple of the feature count).
    pub fn update(&mut self, data: &[f32]) {
        let f = self.mean.len();
        if f == 0 || data.is_empty() {
            return;
        }
        let n = (data.len() / f) as f64;
        for j in 0..f {
            let col = data.iter().skip(j).step_by(f).map(|&x| x as f64);
            let mean_b = col.clone().sum::<f64>() / n;
            let var_b = col.map(|x| (x - mean_b).powi(2)).sum::<f64>() / n;
            let total = self.count + n;
            let delta = mean_b - self.mean[j];
            let m2 = if self.count > 0.0 { self.var[j] * self.count } else { 0.0 };
            let m2 = m2 + var_b * n + delta * delta * self.count * n / total;
            self.mean[j] += delta * n / total;
            self.var[j] = m2 / total;
        }
        self.count += n;
    }

    /// The equal-weight mixture of statistics over the same features: the mean of the means,
    /// the mixture's variance, the mean count (`None` when `all` is empty or the features differ).
    pub fn mixture(all: &[&RunningNorm]) -> Option<RunningNorm> {
        let first = *all.first()?;
        let f = first.mean.len();
        if all.iter().any(|r| r.mean.len() != f) {
            return None;
        }
        let n = all.len() as f64;
        let mean: Vec<f64> = (0..f).map(|j| all.iter().map(|r| r.mean[j]).sum::<f64>() / n).collect();
        let second = |j: usize| all.iter().map(|r| r.var[j] + r.mean[j] * r.mean[j]).sum::<f64>() / n;
        let var = (0..f).map(|j| (second(j) - mean[j] * mean[j]).max(0.0)).collect();
        let count = all.iter().map(|r| r.count).sum::<f64>() / n;
        Some(RunningNorm { count, mean, var, ..first.clone() })
    }

    /// Normalizes rows in place.
    pub fn apply(&self, data: &mut [f32]) {
        let f = self.mean.len();
        if f == 0 {
            return;
        }
        for (i, x) in data.iter_mut().enumerate() {
            let j = i % f;
            let z = (*x as f64 - self.mean[j]) / self.var[j].max(self.var_floor).sqrt();
            *x = z.clamp(-self.clip, self.clip) as f32;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn batched_updates_match_the_whole_sample() {
        let data: Vec<f32> =
            (0..600).map(|i| ((i * 37 % 101) as f32) / 10.0 + if i % 2 == 0 { 5.0 } else { -3.0 }).collect();
        let mut whole = RunningNorm::new(2);
        whole.update(&data);
        let mut parts = RunningNorm::new(2);
        for chunk in data.chunks(60) {
            parts.update(chunk);
        }
        for j in 0..2 {
            assert!((whole.mean[j] - parts.mean[j]).abs() < 1e-9);
            assert!((whole.var[j] - parts.var[j]).abs() < 1e-9);
        }
        let col0: Vec<f64> = data.iter().step_by(2).map(|&x| x as f64).collect();
        let mean = col0.iter().sum::<f64>() / col0.len() as f64;
        assert!((whole.mean[0] - mean).abs() < 1e-9);
    }

    #[test]
    fn normalized_values_are_floored_and_clipped() {
        let mut n = RunningNorm::new(1);
        n.update(&[1.0, 1.0, 1.0, 1.0]);
        let mut x = [1.05f32, 100.0, -100.0];
        n.apply(&mut x);
        assert!((x[0] - 0.5).abs() < 1e-5, "variance floor 1e-2: (1.05 - 1) / 0.1 = 0.5, got {}", x[0]);
        assert_eq!(&x[1..], &[5.0, -5.0]);
    }

    #[test]
    fn the_mixture_of_two_equal_samples_is_their_pooled_statistics() {
        // Two samples of 4 rows each: their mixture's mean and variance are the pooled 8 rows'.
        let (a, b) = ([1.0f32, 2.0, 3.0, 4.0], [10.0f32, 20.0, 30.0, 40.0]);
        let (mut na, mut nb, mut all) = (RunningNorm::new(1), RunningNorm::new(1), RunningNorm::new(1));
        na.update(&a);
        nb.update(&b);
        all.update(&[a, b].concat());
        let m = RunningNorm::mixture(&[&na, &nb]).unwrap();
        assert!((m.mean[0] - all.mean[0]).abs() < 1e-9 && (m.var[0] - all.var[0]).abs() < 1e-9, "{m:?} {all:?}");
        assert_eq!(m.count, 4.0);
        assert!(RunningNorm::mixture(&[&na, &RunningNorm::new(2)]).is_none(), "other features");
        assert!(RunningNorm::mixture(&[]).is_none());
    }
}
