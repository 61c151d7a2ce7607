//! The paper's encoder end to end: a toy env with stereo u8 images + LiDAR runs a full PPO
//! iteration (rollout storage keeps u8, minibatches convert) and reports race/* metrics.

use racer_rl::bench::{bench_learner, paper_obs_spec};
use racer_rl::policy::{PolicyConfig, Precision};
use racer_rl::{DeviceChoice, PpoConfig, Trainer, TrainerConfig};
use racer_sim::{
    check_action_batch, ActionSpec, Actions, EnvError, EpisodeSummary, ObsBatch, ObsSpec, StepBatch, VectorEnv,
};

/// Reward 1 when the action equals the brightness class of the left eye; 10-step episodes.
struct ToyRacer {
    spec: ObsSpec,
    action: ActionSpec,
    t: Vec<u64>,
    reset_obs: ObsBatch,
    batch: StepBatch,
    tick: u64,
}

impl ToyRacer {
    fn new(n: usize) -> Self {
        let spec = paper_obs_spec(40, 60);
        ToyRacer {
            action: ActionSpec::Discrete { n: 5 },
            t: vec![0; n],
            reset_obs: ObsBatch::zeros(&spec, n),
            batch: StepBatch::new(&spec, n),
            spec,
            tick: 0,
        }
    }
    fn fill(obs: &mut ObsBatch, i: usize, tick: u64) {
        let v = ((tick * 37 + i as u64 * 11) % 5) as u8;
        obs.u8_row_mut(i).iter_mut().for_each(|p| *p = v * 60);
        obs.f32_row_mut(i).iter_mut().for_each(|x| *x = 0.5);
    }
}

impl VectorEnv for ToyRacer {
    fn num_envs(&self) -> usize {
        self.t.len()
    }
    fn observation_spec(&self) -> &ObsSpec {
        &self.spec
    }
    fn action_spec(&self) -> &ActionSpec {
        &self.action
    }
    fn reset(&mut self, _seed: u64) -> &ObsBatch {
        for i in 0..self.t.len() {
            self.t[i] = 0;
            Self::fill(&mut self.reset_obs, i, self.tick);
        }
        &self.reset_obs
    }
    fn step(&mut self, actions: Actions<'_>) -> Result<&StepBatch, EnvError> {
        check_action_batch(&self.action, &actions, self.t.len())?;
        let Actions::Discrete(a) = actions else { unreachable!() };
        self.batch.finished.clear();
        for (i, &ai) in a.iter().enumerate() {
            let want = ((self.tick * 37 + i as u64 * 11) % 5) as i64;
            self.batch.rewards[i] = (ai == want) as i32 as f32;
            self.t[i] += 1;
            let trunc = self.t[i] >= 10;
            self.batch.terminated[i] = false;
            self.batch.truncated[i] = trunc;
            if trunc {
                self.batch.final_obs.copy_row_from(i, &self.batch.obs, i);
                self.batch.finished.push(EpisodeSummary {
                    env_index: i,
                    episode_return: 0.0,
                    length: 10,
                    terminated: false,
                    metrics: vec![("progress", 50.0 + i as f64), ("crashed", 0.0), ("off_track", 1.0)],
                });
                self.t[i] = 0;
            }
        }
        self.tick += 1;
        for i in 0..self.t.len() {
            Self::fill(&mut self.batch.obs, i, self.tick);
        }
        Ok(&self.batch)
    }
}

#[test]
fn paper_encoder_trains_on_images() {
    let mut env = ToyRacer::new(4);
    let cfg = TrainerConfig {
        ppo: PpoConfig {
            rollout_steps: 64,
            minibatch_size: 32,
            epochs: 1,
            ..PpoConfig::default()
        },
        seed: 0,
        device: DeviceChoice::Cpu,
        ..TrainerConfig::default()
    };
    let mut trainer = Trainer::new(cfg, env.observation_spec(), env.action_spec()).unwrap();
    assert_eq!(trainer.policy().latent_dim(), 128);
    let mut stats = trainer.train_iteration(&mut env).unwrap();
    stats = if stats.episodes == 0 {
        trainer.train_iteration(&mut env).unwrap()
    } else {
        stats
    };
    let s = stats.scalars();
    let get = |k: &str| s.iter().find(|(n, _)| n == k).map(|(_, v)| *v);
    assert_eq!(get("race/off_track_rate"), Some(1.0));
    assert_eq!(get("race/crash_rate"), Some(0.0));
    assert_eq!(get("race/progress_max"), Some(53.0));
    assert!(get("train/grad_norm").unwrap() > 0.0);
    assert_eq!(stats.n_updates, 2);
}

#[test]
fn bench_runs_at_small_resolution() {
    let config = PolicyConfig {
        precision: Precision::Bf16,
        ..PolicyConfig::default()
    };
    let b = bench_learner(tch::Device::Cpu, &config, 40, 60, 4, 8, 1).unwrap();
    assert!(b.train_step_ms > 0.0 && b.forward_batch1_ms > 0.0 && b.matmul_flops_per_s > 0.0);
}
