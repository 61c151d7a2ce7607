//! What defines a training run: PPO's hyperparameters (paper Table 3) with their checks,
//! and the trainer's config (hyperparameters, network, seed, device).

use serde::{Deserialize, Serialize};

use crate::policy::PolicyConfig;
use crate::{DeviceChoice, RlError};

/// PPO hyperparameters. Defaults are the paper's Table 3.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PpoConfig {
    /// Env steps per iteration, all envs together (2048); must be a multiple of the env count.
    pub rollout_steps: usize,
    /// Discount γ (0.99).
    pub gamma: f32,
    /// GAE λ (0.95).
    pub gae_lambda: f32,
    /// Passes over each rollout (4).
    pub epochs: usize,
    /// Minibatch size (256).
    pub minibatch_size: usize,
    /// Clip range ε of the surrogate (0.2).
    pub clip_range: f64,
    /// Clip the value loss too, with the same ε (true).
    pub clip_value_loss: bool,
    /// Value-loss coefficient c_v (0.5).
    pub vf_coef: f64,
    /// Entropy coefficient c_e (0.01).
    pub ent_coef: f64,
    /// Global gradient-norm clip (0.5).
    pub max_grad_norm: f64,
    /// Adam learning rate (3e-4).
    pub learning_rate: f64,
    /// Adam ε (1e-5, CleanRL's; tch's default is 1e-8).
    pub adam_eps: f64,
    /// Anneal the learning rate linearly to 0 over `total_iterations` (false: the paper keeps
    /// it constant).
    pub anneal_lr: bool,
    /// Anneal the entropy coefficient linearly from `ent_coef` to 0 over `total_iterations`,
    /// on the same schedule as `anneal_lr` (false: the paper keeps it constant). RLlib's
    /// `entropy_coeff_schedule` in its simplest form: explore early, sharpen the policy late.
    pub anneal_ent: bool,
    /// Iterations in the run, used by `anneal_lr` and `anneal_ent` (200, the paper's first
    /// experiment).
    pub total_iterations: u64,
    /// Stop an iteration's epochs early when the last minibatch's approx KL exceeds this
    /// (CleanRL's check, after each epoch). Default `Some(0.05)`, the paper's value; `None`
    /// disables it (CleanRL's and SB3's default).
    pub target_kl: Option<f64>,
    /// Normalise advantages per minibatch (true).
    pub normalize_advantage: bool,
    /// Scale rewards by the running spread of the discounted return, clipped to ±10
    /// (false; SB3's `VecNormalize(norm_reward=True)`): see [`crate::reward_scale`].
    pub normalize_reward: bool,
    /// Episodes in the window behind `rollout/ep_rew_mean` etc. (100, as SB3).
    pub stats_window: usize,
}

impl Default for PpoConfig {
    fn default() -> Self {
        PpoConfig {
            rollout_steps: 2048,
            gamma: 0.99,
            gae_lambda: 0.95,
            epochs: 4,
            minibatch_size: 256,
            clip_range: 0.2,
            clip_value_loss: true,
            vf_coef: 0.5,
            ent_coef: 0.01,
            max_grad_norm: 0.5,
            learning_rate: 3e-4,
            adam_eps: 1e-5,
            anneal_lr: false,
            anneal_ent: false,
            total_iterations: 200,
            target_kl: Some(0.05),
            normalize_advantage: true,
            normalize_reward: false,
            stats_window: 100,
        }
    }
}

/// Everything that defines a training run.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrainerConfig {
    pub ppo: PpoConfig,
    pub policy: PolicyConfig,
    /// Seeds libtorch's init, the sampling/shuffling RNG and the env resets.
    pub seed: u64,
    /// `auto`, `cpu` or `cuda`.
    pub device: DeviceChoice,
}

impl PpoConfig {
    /// The share of an annealed value left at (0-based) `iteration`: CleanRL's
    /// `1 − (iteration − 1)/num_iterations`, 1 at the first iteration, 0 from `total_iterations` on.
    pub fn anneal_fraction(&self, iteration: u64) -> f64 {
        (1.0 - iteration as f64 / self.total_iterations.max(1) as f64).max(0.0)
    }

    /// The learning rate of (0-based) `iteration`: `learning_rate`, annealed if `anneal_lr`.
    pub fn learning_rate_at(&self, iteration: u64) -> f64 {
        if self.anneal_lr {
            self.learning_rate * self.anneal_fraction(iteration)
        } else {
            self.learning_rate
        }
    }

    /// The entropy coefficient of (0-based) `iteration`: `ent_coef`, annealed if `anneal_ent`.
    pub fn ent_coef_at(&self, iteration: u64) -> f64 {
        if self.anneal_ent {
            self.ent_coef * self.anneal_fraction(iteration)
        } else {
            self.ent_coef
        }
    }

    /// Checks every value against the range PPO can train with; the error names the key
    /// (`ppo.learning_rate`), the value and the valid range. The bounds are generous (10–1000×
    /// the usual values) and exist to catch typos such as `learning_rate = 1e30`, which would
    /// otherwise turn every weight into NaN.
    pub fn validate(&self, num_envs: usize) -> Result<(), RlError> {
        // Debug, not Display: Display writes 1e30 as thirty-one digits.
        fn bad(field: &str, value: impl std::fmt::Debug, expected: impl Into<String>) -> Result<(), RlError> {
            Err(RlError::InvalidField {
                field: format!("ppo.{field}"),
                value: format!("{value:?}"),
                expected: expected.into(),
            })
        }
        let within = |x: f64, lo: f64, hi: f64| x.is_finite() && x > lo && x <= hi;
        if num_envs == 0 {
            return Err(RlError::Config("need at least one env".into()));
        }
        if self.rollout_steps == 0 || !self.rollout_steps.is_multiple_of(num_envs) {
            return bad(
                "rollout_steps",
                self.rollout_steps,
                format!("a positive multiple of num_envs = {num_envs}"),
            );
        }
        if self.minibatch_size == 0 || self.minibatch_size > self.rollout_steps {
            return bad(
                "minibatch_size",
                self.minibatch_size,
                format!("1 ..= ppo.rollout_steps = {}", self.rollout_steps),
            );
        }
        if self.epochs == 0 || self.epochs > 1000 {
            return bad("epochs", self.epochs, "1 ..= 1000 (the paper uses 4)");
        }
        if !(0.0..=1.0).contains(&self.gamma) {
            return bad("gamma", self.gamma, "a number in [0, 1] (the paper uses 0.99)");
        }
        if !(0.0..=1.0).contains(&self.gae_lambda) {
            return bad(
                "gae_lambda",
                self.gae_lambda,
                "a number in [0, 1] (the paper uses 0.95)",
            );
        }
        if !within(self.learning_rate, 0.0, 0.1) {
            return bad(
                "learning_rate",
                self.learning_rate,
                "0 < learning_rate ≤ 0.1 (PPO uses 1e-5 ..= 1e-3; the paper 3e-4)",
            );
        }
        if !within(self.adam_eps, 0.0, 1.0) {
            return bad("adam_eps", self.adam_eps, "0 < adam_eps ≤ 1 (CleanRL uses 1e-5)");
        }
        if !within(self.clip_range, 0.0, 10.0) {
            return bad(
                "clip_range",
                self.clip_range,
                "0 < clip_range ≤ 10 (the paper uses 0.2)",
            );
        }
        if !within(self.max_grad_norm, 0.0, 1e6) {
            return bad("max_grad_norm", self.max_grad_norm, "0 < max_grad_norm ≤ 1e6 (0.5)");
        }
        if !(0.0..=100.0).contains(&self.ent_coef) {
            return bad("ent_coef", self.ent_coef, "0 ≤ ent_coef ≤ 100 (the paper uses 0.01)");
        }
        if !(0.0..=100.0).contains(&self.vf_coef) {
            return bad("vf_coef", self.vf_coef, "0 ≤ vf_coef ≤ 100 (the paper uses 0.5)");
        }
        if let Some(kl) = self.target_kl {
            if !within(kl, 0.0, 100.0) {
                return bad(
                    "target_kl",
                    kl,
                    "0 < target_kl ≤ 100, or leave it out (the paper uses 0.05)",
                );
            }
        }
        if self.stats_window == 0 {
            return bad("stats_window", self.stats_window, "at least 1 (SB3 uses 100)");
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn annealed_values_fall_linearly_to_zero_at_the_runs_end_and_constant_ones_do_not() {
        let mut c = PpoConfig {
            total_iterations: 4,
            learning_rate: 4e-4,
            ent_coef: 0.02,
            ..PpoConfig::default()
        };
        assert_eq!((c.learning_rate_at(3), c.ent_coef_at(3)), (4e-4, 0.02));
        c.anneal_ent = true;
        for (i, want) in [0.02, 0.015, 0.01, 0.005, 0.0, 0.0].into_iter().enumerate() {
            assert!((c.ent_coef_at(i as u64) - want).abs() < 1e-15, "iteration {i}");
        }
        // Each schedule has its own switch.
        assert_eq!(c.learning_rate_at(2), 4e-4);
        c.anneal_lr = true;
        assert!((c.learning_rate_at(1) - 3e-4).abs() < 1e-18);
    }
}
