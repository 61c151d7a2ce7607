//! What an iteration reports: gradient-step and iteration diagnostics under SB3/CleanRL
//! names, and the window of finished episodes behind `rollout/*` and `race/*`.

use std::collections::VecDeque;

use racer_sim::EpisodeSummary;
use serde::{Deserialize, Serialize};

/// Diagnostics of one gradient step.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct GradStepStats {
    pub policy_gradient_loss: f64,
    pub value_loss: f64,
    /// SB3's sign: −mean(entropy).
    pub entropy_loss: f64,
    pub loss: f64,
    pub approx_kl: f64,
    pub clip_fraction: f64,
    /// Global gradient norm before clipping.
    pub grad_norm: f64,
}

/// Diagnostics of one iteration, written under SB3/CleanRL names by [`IterationStats::scalars`].
#[derive(Debug, Clone, Default, Serialize)]
pub struct IterationStats {
    /// Iterations completed, this one included.
    pub iteration: u64,
    /// Env steps taken so far (all envs).
    pub global_step: u64,
    /// Mean return / length over the last `stats_window` episodes (None before the first).
    pub ep_rew_mean: Option<f64>,
    pub ep_len_mean: Option<f64>,
    /// Episodes that ended in this iteration's rollout.
    pub episodes: usize,
    /// `race/*` scalars over the same window (means of every `EpisodeSummary` metric, rates of
    /// `crashed`, `off_track`, `completed`, `progress_max`, `lap_time_best`).
    pub race: Vec<(String, f64)>,
    /// Rollout env steps per second (collection only).
    pub fps: f64,
    /// Seconds for the rollout and for the update.
    pub rollout_seconds: f64,
    pub update_seconds: f64,
    /// Means over the iteration's gradient steps.
    pub mean: GradStepStats,
    pub explained_variance: f64,
    pub learning_rate: f64,
    /// The entropy coefficient the update used (`ppo.ent_coef`, annealed if `ppo.anneal_ent`).
    pub ent_coef: f64,
    /// Gradient steps taken and epochs run (fewer than `epochs` after a KL early stop).
    pub n_updates: usize,
    pub epochs_run: usize,
    /// Mean σ of the Gaussian head (continuous actions).
    pub std: Option<f64>,
    /// Every gradient step, in order.
    pub steps: Vec<GradStepStats>,
}

impl IterationStats {
    /// `(name, value)` pairs with SB3's names (`rollout/ep_rew_mean`, `train/approx_kl`, …).
    pub fn scalars(&self) -> Vec<(String, f64)> {
        let mut v: Vec<(String, f64)> = Vec::new();
        let mut put = |k: &str, x: f64| v.push((k.to_string(), x));
        put("time/iterations", self.iteration as f64);
        put("time/total_timesteps", self.global_step as f64);
        put("time/fps", self.fps);
        put("time/rollout_seconds", self.rollout_seconds);
        put("time/update_seconds", self.update_seconds);
        if let (Some(r), Some(l)) = (self.ep_rew_mean, self.ep_len_mean) {
            put("rollout/ep_rew_mean", r);
            put("rollout/ep_len_mean", l);
        }
        put("rollout/episodes", self.episodes as f64);
        put("train/policy_gradient_loss", self.mean.policy_gradient_loss);
        put("train/value_loss", self.mean.value_loss);
        put("train/entropy_loss", self.mean.entropy_loss);
        put("train/loss", self.mean.loss);
        put("train/approx_kl", self.mean.approx_kl);
        put("train/clip_fraction", self.mean.clip_fraction);
        put("train/grad_norm", self.mean.grad_norm);
        put("train/explained_variance", self.explained_variance);
        put("train/learning_rate", self.learning_rate);
        put("train/ent_coef", self.ent_coef);
        put("train/n_updates", self.n_updates as f64);
        put("train/epochs", self.epochs_run as f64);
        if let Some(s) = self.std {
            put("train/std", s);
        }
        v.extend(self.race.iter().cloned());
        v
    }
}

/// One finished episode as the statistics window keeps it (and checkpoints save it).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WindowEpisode {
    pub episode_return: f64,
    pub length: u64,
    /// The episode's finite metrics (non-finite ones are never averaged, so not kept).
    pub metrics: Vec<(String, f64)>,
}

impl From<&EpisodeSummary> for WindowEpisode {
    fn from(e: &EpisodeSummary) -> Self {
        WindowEpisode {
            episode_return: e.episode_return,
            length: e.length,
            metrics: e
                .metrics
                .iter()
                .filter(|(_, v)| v.is_finite())
                .map(|(k, v)| (k.to_string(), *v))
                .collect(),
        }
    }
}

/// A running statistics window over finished episodes. It is part of a checkpoint, so a
/// resumed run logs the same `rollout/*` and `race/*` values as an uninterrupted one.
#[derive(Debug, Default, Clone)]
pub(crate) struct EpisodeWindow {
    pub(crate) episodes: VecDeque<WindowEpisode>,
}

impl EpisodeWindow {
    pub(crate) fn push(&mut self, e: WindowEpisode, cap: usize) {
        self.episodes.push_back(e);
        while self.episodes.len() > cap.max(1) {
            self.episodes.pop_front();
        }
    }
    pub(crate) fn race_scalars(&self) -> Vec<(String, f64)> {
        let mut names: Vec<&str> = Vec::new();
        for e in &self.episodes {
            for (k, _) in &e.metrics {
                if !names.contains(&k.as_str()) {
                    names.push(k);
                }
            }
        }
        names.sort();
        let mut out = Vec::new();
        for name in names {
            let vals: Vec<f64> = self
                .episodes
                .iter()
                .filter_map(|e| e.metrics.iter().find(|(k, _)| k == name).map(|(_, v)| *v))
                .filter(|v| v.is_finite())
                .collect();
            if vals.is_empty() {
                continue;
            }
            let mean = vals.iter().sum::<f64>() / vals.len() as f64;
            let key = match name {
                "crashed" => "race/crash_rate".to_string(),
                "off_track" => "race/off_track_rate".to_string(),
                "completed" => "race/completion_rate".to_string(),
                other => format!("race/{other}_mean"),
            };
            out.push((key, mean));
            if name == "progress" {
                out.push((
                    "race/progress_max".into(),
                    vals.iter().cloned().fold(f64::MIN, f64::max),
                ));
            }
            if name == "lap_time" {
                out.push((
                    "race/lap_time_best".into(),
                    vals.iter().cloned().fold(f64::MAX, f64::min),
                ));
            }
        }
        out
    }
}
