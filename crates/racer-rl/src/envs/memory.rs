//! `CueRecall`: a task a feed-forward policy cannot solve and a recurrent one can, for the
//! recurrent policy's test. The first observation shows a cue, −1 or +1 (`cue`); the next
//! `delay` observations are blank; the last one raises `answer` and shows no cue. The action
//! at that step (0 or 1) earns +1 if it names the cue (1 for +1) and −1 otherwise, and ends
//! the episode; every other step earns 0 whatever the action. The answer step looks the same
//! whatever the cue, so a policy of the current observation alone is right half the time;
//! one that remembers the first observation is always right.

use racer_sim::{
    check_action_batch, ActionSpec, Actions, EnvError, EpisodeSummary, ObsBatch, ObsDtype, ObsSpec, StepBatch,
    VectorEnv,
};
use rand::Rng;
use rand_pcg::Pcg64;

/// N cue-recall envs with the cue `delay + 1` steps before the answer.
pub struct CueRecall {
    delay: usize,
    obs_spec: ObsSpec,
    action_spec: ActionSpec,
    cues: Vec<f32>,
    /// Steps taken in the current episode, per env.
    t: Vec<usize>,
    rngs: Vec<Pcg64>,
    reset_obs: ObsBatch,
    batch: StepBatch,
}

impl CueRecall {
    /// `num_envs` envs; call [`VectorEnv::reset`] before stepping.
    pub fn new(num_envs: usize, delay: usize) -> Self {
        let obs_spec = ObsSpec::new(&[
            ("cue", ObsDtype::F32, vec![1], -1.0, 1.0),
            ("answer", ObsDtype::F32, vec![1], 0.0, 1.0),
        ]);
        CueRecall {
            delay,
            action_spec: ActionSpec::Discrete { n: 2 },
            cues: vec![0.0; num_envs],
            t: vec![0; num_envs],
            rngs: (0..num_envs).map(|i| Pcg64::new(0, i as u128)).collect(),
            reset_obs: ObsBatch::zeros(&obs_spec, num_envs),
            batch: StepBatch::new(&obs_spec, num_envs),
            obs_spec,
        }
    }

    /// Starts env `i`'s next episode and writes its first observation into `row`.
    fn begin(&mut self, i: usize, row: &mut [f32]) {
        self.cues[i] = if self.rngs[i].gen::<bool>() { 1.0 } else { -1.0 };
        self.t[i] = 0;
        row.copy_from_slice(&[self.cues[i], 0.0]);
    }

    /// The observation at step `t` of an episode with this cue.
    fn observation(&self, t: usize, cue: f32) -> [f32; 2] {
        match t {
            0 => [cue, 0.0],
            t if t > self.delay => [0.0, 1.0],
            _ => [0.0, 0.0],
        }
    }
}

impl VectorEnv for CueRecall {
    fn num_envs(&self) -> usize {
        self.cues.len()
    }
    fn observation_spec(&self) -> &ObsSpec {
        &self.obs_spec
    }
    fn action_spec(&self) -> &ActionSpec {
        &self.action_spec
    }
    fn reset(&mut self, seed: u64) -> &ObsBatch {
        let mut obs = std::mem::replace(&mut self.reset_obs, ObsBatch::zeros(&self.obs_spec, 0));
        for i in 0..self.num_envs() {
            self.rngs[i] = Pcg64::new(seed as u128, i as u128);
            self.begin(i, obs.f32_row_mut(i));
        }
        self.reset_obs = obs;
        &self.reset_obs
    }
    fn step(&mut self, actions: Actions<'_>) -> Result<&StepBatch, EnvError> {
        check_action_batch(&self.action_spec, &actions, self.num_envs())?;
        let Actions::Discrete(a) = actions else {
            return Err(EnvError::WrongActionKind("continuous", "discrete"));
        };
        let mut batch = std::mem::replace(&mut self.batch, StepBatch::new(&self.obs_spec, 0));
        batch.finished.clear();
        for (i, &ai) in a.iter().enumerate() {
            let answering = self.t[i] > self.delay;
            self.t[i] += 1;
            batch.truncated[i] = false;
            batch.terminated[i] = answering;
            if answering {
                let correct = (ai == 1) == (self.cues[i] > 0.0);
                let r = if correct { 1.0 } else { -1.0 };
                batch.rewards[i] = r;
                let last = self.observation(self.t[i] - 1, self.cues[i]);
                batch.final_obs.f32_row_mut(i).copy_from_slice(&last);
                batch.finished.push(EpisodeSummary {
                    env_index: i,
                    episode_return: r as f64,
                    length: self.t[i] as u64,
                    terminated: true,
                    metrics: vec![("correct", if correct { 1.0 } else { 0.0 })],
                });
                self.begin(i, batch.obs.f32_row_mut(i));
            } else {
                batch.rewards[i] = 0.0;
                let next = self.observation(self.t[i], self.cues[i]);
                batch.obs.f32_row_mut(i).copy_from_slice(&next);
            }
        }
        self.batch = batch;
        Ok(&self.batch)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_answer_step_hides_the_cue_and_scores_it() {
        let mut env = CueRecall::new(2, 2);
        let first = env.reset(3).f32_data.clone();
        let cues = [first[0], first[2]];
        assert!(cues.iter().all(|c| c.abs() == 1.0) && first[1] == 0.0 && first[3] == 0.0);
        // Steps 1, 2 blank; step 3 asks; the answer at step 3 ends the episode.
        for expect in [[0.0, 0.0], [0.0, 0.0], [0.0, 1.0]] {
            let s = env.step(Actions::Discrete(&[0, 0])).unwrap();
            assert_eq!(&s.obs.f32_data[..2], &expect);
            assert!(s.finished.is_empty() && s.rewards == [0.0, 0.0]);
        }
        let right: Vec<i64> = cues.iter().map(|&c| i64::from(c > 0.0)).collect();
        let s = env.step(Actions::Discrete(&[right[0], 1 - right[1]])).unwrap();
        assert_eq!(s.rewards, [1.0, -1.0]);
        assert_eq!(s.terminated, [true, true]);
        assert_eq!(s.finished.len(), 2);
        // The next episode begins with a fresh cue and no answer flag.
        assert!(s.obs.f32_data[0].abs() == 1.0 && s.obs.f32_data[1] == 0.0);
    }
}
