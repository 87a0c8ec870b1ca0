//! The pieces of PPO with known answers: generalized advantage estimation that bootstraps on
//! time-limit truncation (the reference treated it as termination: a flaw), the clipped
//! surrogate loss, and the KL-adaptive learning rate. (The training loop lands with the policy
//! issue.)

use tch::Tensor;

/// Discount and GAE settings.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct GaeConfig {
    /// Discount γ.
    pub gamma: f64,
    /// GAE λ.
    pub lambda: f64,
}

impl Default for GaeConfig {
    fn default() -> Self {
        GaeConfig { gamma: 0.99, lambda: 0.95 }
    }
}

/// One rollout of `T` steps of `B` environments, time-major (`index = t * B + b`).
#[derive(Debug, Clone, Default)]
pub struct Trajectory {
    /// Environments.
    pub envs: usize,
    /// Rewards.
    pub rewards: Vec<f32>,
    /// V(s_t).
    pub values: Vec<f32>,
    /// The episode ended by the task's rule after step t (no future value).
    pub terminated: Vec<bool>,
    /// The episode was cut by the time limit after step t.
    pub truncated: Vec<bool>,
    /// V(last observation) of episodes truncated after step t (read only where truncated).
    pub bootstrap: Vec<f32>,
    /// V(s_T) after the last step, per environment.
    pub last_values: Vec<f32>,
}

/// Advantages and value targets (returns) by GAE.
pub fn gae(tr: &Trajectory, cfg: GaeConfig) -> (Vec<f32>, Vec<f32>) {
    let b = tr.envs;
    let t_len = tr.rewards.len() / b.max(1);
    let mut adv = vec![0f32; tr.rewards.len()];
    let mut running = vec![0f64; b];
    for t in (0..t_len).rev() {
        for (e, run) in running.iter_mut().enumerate() {
            let i = t * b + e;
            let next = if t + 1 < t_len { tr.values[i + b] } else { tr.last_values[e] } as f64;
            let (next_value, carry) = if tr.terminated[i] {
                (0.0, 0.0)
            } else if tr.truncated[i] {
                (tr.bootstrap[i] as f64, 0.0)
            } else {
                (next, 1.0)
            };
            let delta = tr.rewards[i] as f64 + cfg.gamma * next_value - tr.values[i] as f64;
            *run = delta + cfg.gamma * cfg.lambda * carry * *run;
            adv[i] = *run as f32;
        }
    }
    let returns = adv.iter().zip(&tr.values).map(|(a, v)| a + v).collect();
    (adv, returns)
}

/// The clipped surrogate loss `-mean(min(r A, clip(r, 1-ε, 1+ε) A))`.
pub fn clipped_surrogate(ratio: &Tensor, advantages: &Tensor, clip: f64) -> Tensor {
    let unclipped = ratio * advantages;
    let clipped = ratio.clamp(1.0 - clip, 1.0 + clip) * advantages;
    -unclipped.minimum(&clipped).mean(tch::Kind::Float)
}

/// The reference's KL-adaptive learning rate: halve above 2× target, ×1.5 below target / 2; a
/// target of 0 (or less) keeps the rate fixed.
pub fn adapt_lr(lr: f64, kl: f64, target: f64) -> f64 {
    if target <= 0.0 {
        lr
    } else if kl > 2.0 * target {
        lr / 2.0
    } else if kl < target / 2.0 {
        lr * 1.5
    } else {
        lr
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: &[f32], b: &[f64]) {
        assert_eq!(a.len(), b.len());
        for (x, y) in a.iter().zip(b) {
            assert!((*x as f64 - y).abs() < 1e-5, "{a:?} vs {b:?}");
        }
    }

    #[test]
    fn gae_matches_hand_computed_values() {
        // One environment, three steps, γ = 0.5, λ = 0.5, no episode end.
        let tr = Trajectory {
            envs: 1,
            rewards: vec![1.0, 2.0, 3.0],
            values: vec![0.5, 1.0, 1.5],
            terminated: vec![false; 3],
            truncated: vec![false; 3],
            bootstrap: vec![0.0; 3],
            last_values: vec![2.0],
        };
        let cfg = GaeConfig { gamma: 0.5, lambda: 0.5 };
        // δ2 = 3 + 0.5·2 - 1.5 = 2.5; δ1 = 2 + 0.75 - 1 = 1.75; δ0 = 1 + 0.5 - 0.5 = 1.
        // A2 = 2.5; A1 = 1.75 + 0.25·2.5 = 2.375; A0 = 1 + 0.25·2.375 = 1.59375.
        let (adv, ret) = gae(&tr, cfg);
        close(&adv, &[1.59375, 2.375, 2.5]);
        close(&ret, &[2.09375, 3.375, 4.0]);
    }

    #[test]
    fn termination_stops_and_truncation_bootstraps() {
        let base = Trajectory {
            envs: 1,
            rewards: vec![1.0, 1.0],
            values: vec![0.0, 0.0],
            terminated: vec![false, false],
            truncated: vec![false, false],
            bootstrap: vec![0.0, 0.0],
            last_values: vec![10.0],
        };
        let cfg = GaeConfig { gamma: 0.5, lambda: 1.0 };
        let term = Trajectory { terminated: vec![true, false], ..base.clone() };
        // Step 0 ends the episode: A0 = 1 (nothing after it); A1 = 1 + 0.5·10 = 6.
        close(&gae(&term, cfg).0, &[1.0, 6.0]);
        let trunc = Trajectory { truncated: vec![true, false], bootstrap: vec![4.0, 0.0], ..base };
        // Step 0 is cut by the time limit: A0 = 1 + 0.5·4 = 3, and nothing flows back from step 1.
        close(&gae(&trunc, cfg).0, &[3.0, 6.0]);
    }

    #[test]
    fn two_environments_are_independent_in_time_major_order() {
        let tr = Trajectory {
            envs: 2,
            rewards: vec![1.0, 0.0, 0.0, 1.0],
            values: vec![0.0; 4],
            terminated: vec![false; 4],
            truncated: vec![false; 4],
            bootstrap: vec![0.0; 4],
            last_values: vec![0.0, 0.0],
        };
        let (adv, _) = gae(&tr, GaeConfig { gamma: 1.0, lambda: 1.0 });
        close(&adv, &[1.0, 1.0, 0.0, 1.0]);
    }

    #[test]
    fn clipped_surrogate_matches_hand_computed_values() {
        let ratio = Tensor::from_slice(&[0.5f32, 1.0, 1.5, 1.5]);
        let adv = Tensor::from_slice(&[1.0f32, 2.0, 1.0, -1.0]);
        // min(rA, clip(r)A) with ε = 0.2: 0.5; 2; 1.2; -1.5 -> mean 2.2 / 4 = 0.55, loss -0.55.
        let loss = clipped_surrogate(&ratio, &adv, 0.2).double_value(&[]);
        assert!((loss + 0.55).abs() < 1e-6, "{loss}");
    }

    #[test]
    fn learning_rate_adapts_to_kl() {
        assert_eq!(adapt_lr(3e-4, 0.03, 0.01), 1.5e-4);
        assert!((adapt_lr(3e-4, 0.001, 0.01) - 4.5e-4).abs() < 1e-12);
        assert_eq!(adapt_lr(3e-4, 0.01, 0.01), 3e-4);
        assert_eq!(adapt_lr(3e-4, 1.0, 0.0), 3e-4, "target 0 keeps the rate fixed");
        assert_eq!(adapt_lr(3e-4, 0.0, 0.0), 3e-4);
    }
}
