//! CartPole-v1 with gymnasium's exact dynamics (`gymnasium/envs/classic_control/cartpole.py`,
//! Euler integration) and its `TimeLimit` of 500 steps, vectorised with same-step auto-reset.

use racer_sim::{
    check_action_batch, ActionSpec, Actions, EnvError, EpisodeSummary, ObsBatch, ObsDtype, ObsSpec, StepBatch,
    VectorEnv,
};
use rand::Rng;
use rand_pcg::Pcg64;

/// Gravity (m/s²).
pub const GRAVITY: f64 = 9.8;
/// Cart mass (kg).
pub const MASS_CART: f64 = 1.0;
/// Pole mass (kg).
pub const MASS_POLE: f64 = 0.1;
/// Half the pole's length (m).
pub const LENGTH: f64 = 0.5;
/// Magnitude of the push (N).
pub const FORCE_MAG: f64 = 10.0;
/// Seconds between state updates.
pub const TAU: f64 = 0.02;
/// |x| beyond which an episode terminates (m).
pub const X_THRESHOLD: f64 = 2.4;
/// |θ| beyond which an episode terminates: 12° in radians.
pub const THETA_THRESHOLD: f64 = 12.0 * 2.0 * std::f64::consts::PI / 360.0;
/// CartPole-v1's time limit.
pub const MAX_EPISODE_STEPS: u64 = 500;

/// One CartPole-v1 state `[x, ẋ, θ, θ̇]` advanced by one step of gymnasium's Euler dynamics.
/// `action` 1 pushes right, 0 pushes left. Returns the new state and whether it terminates.
pub fn cartpole_step(state: [f64; 4], action: i64) -> ([f64; 4], bool) {
    let [x, x_dot, theta, theta_dot] = state;
    let force = if action == 1 { FORCE_MAG } else { -FORCE_MAG };
    let total_mass = MASS_POLE + MASS_CART;
    let polemass_length = MASS_POLE * LENGTH;
    let (sintheta, costheta) = theta.sin_cos();
    let temp = (force + polemass_length * theta_dot * theta_dot * sintheta) / total_mass;
    let thetaacc =
        (GRAVITY * sintheta - costheta * temp) / (LENGTH * (4.0 / 3.0 - MASS_POLE * costheta * costheta / total_mass));
    let xacc = temp - polemass_length * thetaacc * costheta / total_mass;
    let next = [
        x + TAU * x_dot,
        x_dot + TAU * xacc,
        theta + TAU * theta_dot,
        theta_dot + TAU * thetaacc,
    ];
    let terminated =
        next[0] < -X_THRESHOLD || next[0] > X_THRESHOLD || next[2] < -THETA_THRESHOLD || next[2] > THETA_THRESHOLD;
    (next, terminated)
}

/// N CartPole-v1 envs: observation part `state` `[4]` f32, action space `Discrete(2)`,
/// reward 1 per step, terminated past the thresholds, truncated at 500 steps.
pub struct CartPole {
    obs_spec: ObsSpec,
    action_spec: ActionSpec,
    states: Vec<[f64; 4]>,
    lengths: Vec<u64>,
    returns: Vec<f64>,
    rngs: Vec<Pcg64>,
    reset_obs: ObsBatch,
    batch: StepBatch,
}

impl CartPole {
    /// `num_envs` envs; call [`VectorEnv::reset`] before stepping.
    pub fn new(num_envs: usize) -> Self {
        let obs_spec = ObsSpec::new(&[("state", ObsDtype::F32, vec![4], f32::MIN, f32::MAX)]);
        CartPole {
            action_spec: ActionSpec::Discrete { n: 2 },
            states: vec![[0.0; 4]; num_envs],
            lengths: vec![0; num_envs],
            returns: vec![0.0; num_envs],
            rngs: (0..num_envs).map(|i| Pcg64::new(0, i as u128)).collect(),
            reset_obs: ObsBatch::zeros(&obs_spec, num_envs),
            batch: StepBatch::new(&obs_spec, num_envs),
            obs_spec,
        }
    }

    fn write_obs(obs: &mut ObsBatch, i: usize, s: &[f64; 4]) {
        let row = obs.f32_row_mut(i);
        for (o, v) in row.iter_mut().zip(s) {
            *o = *v as f32;
        }
    }

    fn reset_one(&mut self, i: usize) {
        let rng = &mut self.rngs[i];
        self.states[i] = [0; 4].map(|_| rng.gen_range(-0.05..0.05));
        self.lengths[i] = 0;
        self.returns[i] = 0.0;
    }

    /// The current physical state of env `i` (f64, as gymnasium keeps it).
    pub fn state(&self, i: usize) -> [f64; 4] {
        self.states[i]
    }
}

impl VectorEnv for CartPole {
    fn num_envs(&self) -> usize {
        self.states.len()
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
            self.reset_one(i);
            Self::write_obs(&mut self.reset_obs, i, &self.states[i]);
        }
        &self.reset_obs
    }
    fn step(&mut self, actions: Actions<'_>) -> Result<&StepBatch, EnvError> {
        check_action_batch(&self.action_spec, &actions, self.num_envs())?;
        let Actions::Discrete(a) = actions else {
            return Err(EnvError::WrongActionKind("continuous", "discrete"));
        };
        if let Some(env) = a.iter().position(|&v| !(0..2).contains(&v)) {
            return Err(EnvError::InvalidAction {
                env,
                reason: format!("action {} is not in Discrete(2)", a[env]),
            });
        }
        self.batch.finished.clear();
        for (i, &ai) in a.iter().enumerate() {
            let (next, terminated) = cartpole_step(self.states[i], ai);
            self.states[i] = next;
            self.lengths[i] += 1;
            self.returns[i] += 1.0;
            let truncated = self.lengths[i] >= MAX_EPISODE_STEPS;
            self.batch.rewards[i] = 1.0;
            self.batch.terminated[i] = terminated;
            self.batch.truncated[i] = truncated;
            if terminated || truncated {
                Self::write_obs(&mut self.batch.final_obs, i, &next);
                self.batch.finished.push(EpisodeSummary {
                    env_index: i,
                    episode_return: self.returns[i],
                    length: self.lengths[i],
                    terminated,
                    metrics: Vec::new(),
                });
                self.reset_one(i);
            }
            Self::write_obs(&mut self.batch.obs, i, &self.states[i]);
        }
        Ok(&self.batch)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_step_matches_hand_computation() {
        // s = (0, 0, 0.1, 0), push right. sin 0.1 = 0.0998334, cos 0.1 = 0.9950042.
        // temp = (10 + 0) / 1.1 = 9.0909091
        // thetaacc = (9.8·0.0998334 − 0.9950042·9.0909091) / (0.5·(4/3 − 0.1·0.9900333/1.1))
        //          = (0.9783673 − 9.0454927) / (0.5·1.2433303) = −8.0671254 / 0.6216652 = −12.976640
        // xacc = 9.0909091 − 0.05·(−12.976640)·0.9950042/1.1 = 9.0909091 + 0.5869005 = 9.6778096
        let (s, term) = cartpole_step([0.0, 0.0, 0.1, 0.0], 1);
        assert!(!term);
        assert!((s[0] - 0.0).abs() < 1e-12);
        assert!((s[1] - 0.02 * 9.6778096).abs() < 1e-7, "{}", s[1]);
        assert!((s[2] - 0.1).abs() < 1e-12);
        assert!((s[3] - 0.02 * -12.976640).abs() < 1e-6, "{}", s[3]);
    }

    #[test]
    fn terminates_truncates_and_auto_resets() {
        let mut env = CartPole::new(2);
        let first = env.reset(7).clone();
        assert!(first.f32_data.iter().all(|v| v.abs() < 0.05));
        assert_ne!(first.f32_row(0), first.f32_row(1));
        // Always pushing right tips the pole over (terminated) well before 500 steps.
        let mut ended = false;
        for _ in 0..200 {
            let b = env.step(Actions::Discrete(&[1, 1])).unwrap();
            if b.terminated[0] {
                assert!(!b.truncated[0]);
                let fin = b.final_obs.f32_row(0);
                assert!(fin[2].abs() > THETA_THRESHOLD as f32 || fin[0].abs() > X_THRESHOLD as f32);
                assert!(b.obs.f32_row(0).iter().all(|v| v.abs() < 0.05), "same-step reset");
                assert_eq!(b.finished[0].env_index, 0);
                ended = true;
                break;
            }
        }
        assert!(ended);
        // Truncation at 500: hold the pole up by hand with a bang-bang controller on θ.
        let mut env = CartPole::new(1);
        env.reset(0);
        for t in 1..=500u64 {
            let s = env.state(0);
            let a = if s[2] + 0.5 * s[3] > 0.0 { 1 } else { 0 };
            let b = env.step(Actions::Discrete(&[a])).unwrap();
            assert!(!b.terminated[0], "controller failed at {t}");
            assert_eq!(b.truncated[0], t == 500);
        }
        assert!(env.step(Actions::Discrete(&[2])).is_err());
    }
}
