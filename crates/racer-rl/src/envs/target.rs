//! `Target1D`: a one-step continuous task whose optimum is known, for the Gaussian head's
//! smoke test. Observation `state` `[1]` = a target t ~ U(−1, 1); action a ∈ [−1, 1] (the env
//! clips); reward −(a − t)²; every episode terminates after its one step. The optimal policy
//! a = t earns 0; a policy that ignores t earns about −1/3 at best.

use racer_sim::{
    check_action_batch, ActionSpec, Actions, EnvError, EpisodeSummary, ObsBatch, ObsDtype, ObsSpec, StepBatch,
    VectorEnv,
};
use rand::Rng;
use rand_pcg::Pcg64;

/// N one-step "move to target" envs.
pub struct Target1D {
    obs_spec: ObsSpec,
    action_spec: ActionSpec,
    targets: Vec<f32>,
    rngs: Vec<Pcg64>,
    reset_obs: ObsBatch,
    batch: StepBatch,
}

impl Target1D {
    /// `num_envs` envs; call [`VectorEnv::reset`] before stepping.
    pub fn new(num_envs: usize) -> Self {
        let obs_spec = ObsSpec::new(&[("state", ObsDtype::F32, vec![1], -1.0, 1.0)]);
        Target1D {
            action_spec: ActionSpec::Continuous {
                low: vec![-1.0],
                high: vec![1.0],
            },
            targets: vec![0.0; num_envs],
            rngs: (0..num_envs).map(|i| Pcg64::new(0, i as u128)).collect(),
            reset_obs: ObsBatch::zeros(&obs_spec, num_envs),
            batch: StepBatch::new(&obs_spec, num_envs),
            obs_spec,
        }
    }
}

impl VectorEnv for Target1D {
    fn num_envs(&self) -> usize {
        self.targets.len()
    }
    fn observation_spec(&self) -> &ObsSpec {
        &self.obs_spec
    }
    fn action_spec(&self) -> &ActionSpec {
        &self.action_spec
    }
    fn reset(&mut self, seed: u64) -> &ObsBatch {
        for i in 0..self.num_envs() {
            self.rngs[i] = Pcg64::new(seed as u128, i as u128);
            self.targets[i] = self.rngs[i].gen_range(-1.0..1.0);
            self.reset_obs.f32_row_mut(i)[0] = self.targets[i];
        }
        &self.reset_obs
    }
    fn step(&mut self, actions: Actions<'_>) -> Result<&StepBatch, EnvError> {
        check_action_batch(&self.action_spec, &actions, self.num_envs())?;
        let Actions::Continuous(a) = actions else {
            return Err(EnvError::WrongActionKind("discrete", "continuous"));
        };
        self.batch.finished.clear();
        for (i, &ai) in a.iter().enumerate() {
            let ai = if ai.is_nan() { 0.0 } else { ai.clamp(-1.0, 1.0) };
            let r = -(ai - self.targets[i]).powi(2);
            self.batch.rewards[i] = r;
            self.batch.terminated[i] = true;
            self.batch.truncated[i] = false;
            self.batch.final_obs.f32_row_mut(i)[0] = self.targets[i];
            self.batch.finished.push(EpisodeSummary {
                env_index: i,
                episode_return: r as f64,
                length: 1,
                terminated: true,
                metrics: vec![("abs_error", (ai - self.targets[i]).abs() as f64)],
            });
            self.targets[i] = self.rngs[i].gen_range(-1.0..1.0);
            self.batch.obs.f32_row_mut(i)[0] = self.targets[i];
        }
        Ok(&self.batch)
    }
}
