//! Reward scaling by the running spread of the discounted return: Stable-Baselines3's
//! `VecNormalize(norm_reward=True)` and gymnasium's `NormalizeReward` (`ppo.normalize_reward`).
//!
//! Each env keeps its discounted return `G ← γ·G + r`; the running variance of those returns
//! over every env and step so far scales each reward, `r / sqrt(var + 1e-8)`, clipped to ±10.
//! The mean is not subtracted (that would change which episodes are better), so a reward's
//! sign and the order of returns are kept; only their size changes. The point is that the
//! critic's targets, and with them value clipping's ε and the value loss's share of the
//! gradient, mean the same thing whatever the reward function's units: the paper's reward
//! gives returns of about 50, a Python reward of 5 per step about 500.
//!
//! The running statistics are part of the run (checkpointed, restored on resume, fresh on a
//! warm start, since a new stage may have another reward); the per-env returns restart with
//! the envs, as the rollout does after every checkpoint.

use serde::{Deserialize, Serialize};

/// The bound on a scaled reward (SB3's `clip_reward`).
pub const CLIP: f32 = 10.0;
const EPS: f64 = 1e-8;

/// Running mean and variance of a stream of numbers, merged batch by batch (Chan et al.'s
/// parallel update, as SB3's `RunningMeanStd`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunningMeanStd {
    pub count: f64,
    pub mean: f64,
    /// Population variance.
    pub var: f64,
}

impl Default for RunningMeanStd {
    /// SB3's start: a tiny count, so the first batch decides.
    fn default() -> Self {
        RunningMeanStd {
            count: 1e-4,
            mean: 0.0,
            var: 1.0,
        }
    }
}

impl RunningMeanStd {
    /// Merges one batch.
    pub fn update(&mut self, xs: &[f64]) {
        if xs.is_empty() {
            return;
        }
        let n = xs.len() as f64;
        let mean = xs.iter().sum::<f64>() / n;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n;
        let delta = mean - self.mean;
        let total = self.count + n;
        let m2 = self.var * self.count + var * n + delta * delta * self.count * n / total;
        self.mean += delta * n / total;
        self.var = m2 / total;
        self.count = total;
    }
}

/// The scaler: running return statistics and each env's discounted return.
#[derive(Debug, Clone, Default)]
pub struct RewardScaler {
    pub stats: RunningMeanStd,
    returns: Vec<f64>,
}

impl RewardScaler {
    /// Scales one step's rewards of every env in place; `dones` (terminated or truncated)
    /// restart that env's return after this step.
    pub fn scale(&mut self, rewards: &mut [f32], dones: &[bool], gamma: f32) {
        if self.returns.len() != rewards.len() {
            self.returns = vec![0.0; rewards.len()];
        }
        for (g, &r) in self.returns.iter_mut().zip(rewards.iter()) {
            *g = *g * gamma as f64 + r as f64;
        }
        self.stats.update(&self.returns);
        let std = (self.stats.var + EPS).sqrt();
        for (r, (&done, g)) in rewards.iter_mut().zip(dones.iter().zip(self.returns.iter_mut())) {
            *r = ((*r as f64 / std) as f32).clamp(-CLIP, CLIP);
            if done {
                *g = 0.0;
            }
        }
    }

    /// Forgets the envs' returns (the envs are reset); the statistics stay.
    pub fn reset_returns(&mut self) {
        self.returns.clear();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn batches_merge_to_the_whole_streams_mean_and_variance() {
        let xs: Vec<f64> = (0..50).map(|i| ((i * 37) % 11) as f64 * 0.7 - 2.0).collect();
        let mut s = RunningMeanStd {
            count: 0.0,
            mean: 0.0,
            var: 0.0,
        };
        for chunk in xs.chunks(7) {
            s.update(chunk);
        }
        let n = xs.len() as f64;
        let mean = xs.iter().sum::<f64>() / n;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n;
        assert!((s.count - n).abs() < 1e-12);
        assert!((s.mean - mean).abs() < 1e-12, "{} vs {mean}", s.mean);
        assert!((s.var - var).abs() < 1e-12, "{} vs {var}", s.var);
    }

    /// Rewards in other units scale to the same numbers, and the discounted returns of the
    /// scaled rewards have a spread near 1.
    #[test]
    fn the_scale_of_the_reward_function_does_not_matter() {
        let run = |unit: f32| {
            let mut s = RewardScaler::default();
            let mut out = Vec::new();
            for t in 0..400 {
                let mut r = [unit * (1.0 + (t % 5) as f32 * 0.1), unit * 0.5];
                let done = [t % 50 == 49, t % 80 == 79];
                s.scale(&mut r, &done, 0.99);
                out.extend_from_slice(&r);
            }
            (out, s.stats)
        };
        let (small, _) = run(1.0);
        let (big, stats) = run(1000.0);
        // Only the prior (a variance of 1 with a count of 1e-4) is in fixed units, and after
        // a few steps it has no weight left.
        assert!((small[0] - big[0]).abs() > 1e-3);
        for (a, b) in small[20..].iter().zip(&big[20..]) {
            assert!((a - b).abs() < 1e-4 * a.abs(), "{a} vs {b}");
        }
        // The raw returns' spread is in the reward's units (about 12 000 here); once the
        // statistics have seen a few episodes the scaled rewards are a small fraction of 1.
        assert!(stats.var.sqrt() > 1000.0, "{}", stats.var.sqrt());
        assert!(
            big[200..].iter().all(|r| (0.02..0.2).contains(r)),
            "{:?}",
            &big[200..204]
        );
    }

    #[test]
    fn scaled_rewards_are_clipped_and_a_done_restarts_the_return() {
        let mut s = RewardScaler::default();
        let mut r = [1.0_f32, 1.0];
        s.scale(&mut r, &[true, false], 0.9);
        // The first batch decides: two equal returns leave only the prior's variance (about
        // 1e-4), so 1 / 0.01 = 100 clips to 10.
        assert_eq!(r, [CLIP, CLIP]);
        assert_eq!(s.returns, vec![0.0, 1.0]);
        let mut r = [1.0_f32, 1.0];
        s.scale(&mut r, &[false, false], 0.5);
        assert_eq!(s.returns, vec![1.0, 1.5]);
        s.reset_returns();
        assert!(s.returns.is_empty());
    }
}
