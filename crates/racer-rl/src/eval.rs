//! Evaluation: a policy as a [`Driver`] of racer-sim's episode runner, and the summary of
//! the episodes it drives.

use racer_sim::{run_episodes, Driver, EpisodePlan};
use racer_sim::{Actions, EpisodeSummary, ObsBatch, VectorEnv};
use rand::SeedableRng;
use rand_pcg::Pcg64;

use crate::act::{act, ActBuffers};
use crate::policy::Policy;
use crate::RlError;

/// A policy driving envs: argmax / mean actions when `deterministic`, else sampled from its
/// own RNG. Its frame stack and GRU state follow the episodes
/// ([`Driver::episodes_ended`]).
pub struct PolicyDriver<'a> {
    policy: &'a Policy,
    device: tch::Device,
    deterministic: bool,
    rng: Pcg64,
    buffers: ActBuffers,
}

impl<'a> PolicyDriver<'a> {
    /// `seed` seeds the sampling RNG (unused when `deterministic`).
    pub fn new(policy: &'a Policy, device: tch::Device, deterministic: bool, seed: u64) -> Self {
        PolicyDriver {
            policy,
            device,
            deterministic,
            rng: Pcg64::seed_from_u64(seed),
            buffers: ActBuffers::default(),
        }
    }
}

/// A policy acts on observations alone, so it drives any env.
impl<E: ?Sized> Driver<E> for PolicyDriver<'_> {
    fn act(&mut self, _env: &E, obs: &ObsBatch) -> Actions<'_> {
        act(
            self.policy,
            obs,
            self.device,
            self.deterministic,
            &mut self.rng,
            &mut self.buffers,
        );
        self.buffers.actions(self.policy.action_kind())
    }
    fn episodes_ended(&mut self, done: &[bool]) {
        self.buffers.episode_starts(done);
    }
}

/// Summary of an evaluation.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct EvalStats {
    pub episodes: usize,
    pub mean_return: f64,
    pub mean_length: f64,
    /// Means of every `EpisodeSummary` metric (`progress`, `completed`, …), by name.
    pub metric_means: Vec<(String, f64)>,
    /// Max `progress`, when the env reports it.
    pub max_progress: Option<f64>,
    /// Share of episodes with `progress ≥ 100` (the paper's completion rate), when reported.
    pub completion_rate: Option<f64>,
    /// Every episode's return, in the order counted.
    pub returns: Vec<f64>,
}

/// Runs `episodes` episodes (deterministic = argmax/mean actions) after `env.reset(seed)`
/// through racer-sim's runner ([`run_episodes`]: env `i` contributes at most ⌈episodes / N⌉
/// episodes, as SB3's `evaluate_policy`).
pub fn evaluate(
    policy: &Policy,
    device: tch::Device,
    env: &mut dyn VectorEnv,
    episodes: usize,
    seed: u64,
    deterministic: bool,
) -> Result<EvalStats, RlError> {
    let mut driver = PolicyDriver::new(policy, device, deterministic, seed);
    let finished = run_episodes(env, &mut driver, &EpisodePlan::new(episodes, seed), &mut ()).map_err(|e| match e {
        racer_sim::RunError::Env(e) => RlError::Env(e),
        other => RlError::Config(other.to_string()),
    })?;
    Ok(EvalStats::of(&finished))
}

impl EvalStats {
    /// The summary of finished episodes.
    pub fn of(finished: &[EpisodeSummary]) -> EvalStats {
        let k = finished.len().max(1) as f64;
        let mut names: Vec<&'static str> = finished
            .iter()
            .flat_map(|e| e.metrics.iter().map(|(n, _)| *n))
            .collect();
        names.sort();
        names.dedup();
        let metric = |name: &str| -> Vec<f64> {
            finished
                .iter()
                .filter_map(|e| e.metrics.iter().find(|(n, _)| *n == name).map(|(_, v)| *v))
                .collect()
        };
        let metric_means = names
            .iter()
            .map(|name| {
                let v = metric(name);
                (name.to_string(), v.iter().sum::<f64>() / v.len().max(1) as f64)
            })
            .collect();
        let progress = metric("progress");
        EvalStats {
            episodes: finished.len(),
            mean_return: finished.iter().map(|e| e.episode_return).sum::<f64>() / k,
            mean_length: finished.iter().map(|e| e.length as f64).sum::<f64>() / k,
            metric_means,
            max_progress: (!progress.is_empty()).then(|| progress.iter().cloned().fold(f64::MIN, f64::max)),
            completion_rate: (!progress.is_empty())
                .then(|| progress.iter().filter(|&&p| p >= 100.0).count() as f64 / progress.len() as f64),
            returns: finished.iter().map(|e| e.episode_return).collect(),
        }
    }

    /// The mean of episode metric `name` (`progress`, `completed`, …), if the env reports it.
    pub fn metric_mean(&self, name: &str) -> Option<f64> {
        self.metric_means.iter().find(|(k, _)| k == name).map(|(_, v)| *v)
    }

    /// `eval/*` scalars for the metrics log (SB3's `eval/mean_reward`, `eval/mean_ep_length`,
    /// plus the paper's progress and completion figures when the env reports progress).
    pub fn scalars(&self) -> Vec<(String, f64)> {
        let mut v = vec![
            ("eval/mean_reward".to_string(), self.mean_return),
            ("eval/mean_ep_length".to_string(), self.mean_length),
            ("eval/episodes".to_string(), self.episodes as f64),
        ];
        for (k, m) in &self.metric_means {
            v.push((format!("eval/{k}_mean"), *m));
        }
        if let Some(p) = self.max_progress {
            v.push(("eval/progress_max".into(), p));
        }
        if let Some(c) = self.completion_rate {
            v.push(("eval/completion_rate".into(), c));
        }
        v
    }
}
