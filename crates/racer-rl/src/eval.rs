//! Evaluation: run a policy for a number of episodes on an env and summarise them.

use racer_sim::vector::VectorEnv;
use rand::SeedableRng;
use rand_pcg::Pcg64;

use crate::policy::Policy;
use crate::ppo::{act, ActBuffers};
use crate::RlError;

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

/// Runs `episodes` episodes (deterministic = argmax/mean actions) after `env.reset(seed)`.
/// As SB3's `evaluate_policy`, env `i` contributes at most ⌈episodes / N⌉ episodes, so short
/// episodes are not over-counted.
pub fn evaluate(
    policy: &Policy,
    device: tch::Device,
    env: &mut dyn VectorEnv,
    episodes: usize,
    seed: u64,
    deterministic: bool,
) -> Result<EvalStats, RlError> {
    let n = env.num_envs();
    let target = episodes.div_ceil(n.max(1));
    let mut counts = vec![0usize; n];
    let mut rng = Pcg64::seed_from_u64(seed);
    let mut buf = ActBuffers::default();
    let mut obs = env.reset(seed).clone();
    let kind = policy.action_kind();
    let mut finished = Vec::new();
    let mut done = vec![false; n];
    let max_steps = 10_000_000usize;
    let mut steps = 0;
    while finished.len() < episodes && steps < max_steps {
        act(policy, &obs, device, deterministic, &mut rng, &mut buf);
        let step = env.step(buf.actions(kind))?;
        done.iter_mut()
            .zip(step.terminated.iter().zip(step.truncated.iter()))
            .for_each(|(d, (&te, &tr))| *d = te || tr);
        buf.episode_starts(&done);
        for e in &step.finished {
            if counts[e.env_index] < target && finished.len() < episodes {
                counts[e.env_index] += 1;
                finished.push(e.clone());
            }
        }
        obs.f32_data.copy_from_slice(&step.obs.f32_data);
        obs.u8_data.copy_from_slice(&step.obs.u8_data);
        steps += 1;
    }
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
    Ok(EvalStats {
        episodes: finished.len(),
        mean_return: finished.iter().map(|e| e.episode_return).sum::<f64>() / k,
        mean_length: finished.iter().map(|e| e.length as f64).sum::<f64>() / k,
        metric_means,
        max_progress: (!progress.is_empty()).then(|| progress.iter().cloned().fold(f64::MIN, f64::max)),
        completion_rate: (!progress.is_empty())
            .then(|| progress.iter().filter(|&&p| p >= 100.0).count() as f64 / progress.len() as f64),
        returns: finished.iter().map(|e| e.episode_return).collect(),
    })
}

impl EvalStats {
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
