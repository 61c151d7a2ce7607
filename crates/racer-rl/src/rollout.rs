//! Preallocated rollout storage, `[num_steps][num_envs]` (SB3's `RolloutBuffer`, CleanRL's
//! `obs`, `actions`, `logprobs`, `rewards`, `dones`, `values`). Images stay u8 here
//! (2048 × 38 400 bytes for the paper's stereo pair) and are converted per minibatch.

use racer_sim::{ActionSpec, ObsBatch, ObsSpec};
use tch::{Device, Tensor};

use crate::policy::ObsTensors;

/// One iteration's transitions.
#[derive(Debug)]
pub struct RolloutBuffer {
    pub num_steps: usize,
    pub num_envs: usize,
    f32_len: usize,
    u8_len: usize,
    action_dim: usize,
    discrete: bool,
    pub obs_f32: Vec<f32>,
    pub obs_u8: Vec<u8>,
    pub actions_discrete: Vec<i64>,
    pub actions_continuous: Vec<f32>,
    pub log_probs: Vec<f32>,
    pub values: Vec<f32>,
    /// Rewards, with γ·V(final_obs) already added on truncated steps.
    pub rewards: Vec<f32>,
    /// The step ended its episode (terminated or truncated).
    pub dones: Vec<bool>,
}

/// The flattened rollout on the training device (CleanRL's `b_*`).
pub struct RolloutBatch {
    pub obs: ObsTensors,
    /// i64 `[B]` or f32 `[B, dim]`.
    pub actions: Tensor,
    pub log_probs: Tensor,
    pub values: Tensor,
    pub advantages: Tensor,
    pub returns: Tensor,
    /// f32 `[B]`: 1.0 where the row is the first of an episode inside this rollout (the step
    /// before it ended one). A recurrent policy's memory is cleared there.
    pub starts: Tensor,
    /// Rows are `t · num_envs + env`: a recurrent update replays whole env sequences.
    pub num_steps: usize,
    pub num_envs: usize,
    /// A recurrent policy's memory `[num_envs, hidden]` before the rollout's first step.
    pub initial_memory: Option<Tensor>,
    /// A frame-stacking policy's stacks: `[B, k]` rows of `obs` per row, oldest first
    /// ([`crate::frames::stack_index`]); `obs` then holds the `k − 1` frames before the
    /// rollout ahead of its own rows.
    pub frame_index: Option<Tensor>,
}

impl RolloutBatch {
    /// The network input of minibatch rows `rows`: single frames, or their frame stacks.
    pub fn minibatch_obs(&self, rows: &Tensor) -> ObsTensors {
        match &self.frame_index {
            None => self.obs.select(rows),
            Some(index) => {
                let (n, k) = (rows.size()[0], index.size()[1]);
                let o = self.obs.select(&index.index_select(0, rows).flatten(0, -1));
                // Explicit widths: a part may have no elements.
                let width = |t: &Tensor| k * t.size()[1];
                ObsTensors {
                    f32: o.f32.view([n, width(&o.f32)]),
                    u8: o.u8.view([n, width(&o.u8)]),
                }
            }
        }
    }
}

impl RolloutBuffer {
    /// Storage for `num_steps × num_envs` transitions.
    pub fn new(num_steps: usize, num_envs: usize, obs: &ObsSpec, action: &ActionSpec) -> Self {
        let n = num_steps * num_envs;
        let discrete = matches!(action, ActionSpec::Discrete { .. });
        let action_dim = action.dim();
        RolloutBuffer {
            num_steps,
            num_envs,
            f32_len: obs.f32_len,
            u8_len: obs.u8_len,
            action_dim,
            discrete,
            obs_f32: vec![0.0; n * obs.f32_len],
            obs_u8: vec![0; n * obs.u8_len],
            actions_discrete: vec![0; if discrete { n } else { 0 }],
            actions_continuous: vec![0.0; if discrete { 0 } else { n * action_dim }],
            log_probs: vec![0.0; n],
            values: vec![0.0; n],
            rewards: vec![0.0; n],
            dones: vec![false; n],
        }
    }

    /// Stores step `t`'s observations (all envs).
    pub fn store_obs(&mut self, t: usize, obs: &ObsBatch) {
        let k = t * self.num_envs;
        self.obs_f32[k * self.f32_len..(k + self.num_envs) * self.f32_len].copy_from_slice(&obs.f32_data);
        self.obs_u8[k * self.u8_len..(k + self.num_envs) * self.u8_len].copy_from_slice(&obs.u8_data);
    }

    /// Stores step `t`'s actions, log-probs and values.
    pub fn store_policy(&mut self, t: usize, discrete: &[i64], continuous: &[f32], log_probs: &[f32], values: &[f32]) {
        let (k, n) = (t * self.num_envs, self.num_envs);
        if self.discrete {
            self.actions_discrete[k..k + n].copy_from_slice(discrete);
        } else {
            self.actions_continuous[k * self.action_dim..(k + n) * self.action_dim].copy_from_slice(continuous);
        }
        self.log_probs[k..k + n].copy_from_slice(log_probs);
        self.values[k..k + n].copy_from_slice(values);
    }

    /// Rows whose previous step (same env) ended an episode.
    pub fn episode_start_rows(&self) -> Vec<bool> {
        let n = self.num_envs;
        (0..self.num_steps * n).map(|k| k >= n && self.dones[k - n]).collect()
    }

    fn episode_starts(&self) -> Vec<f32> {
        self.episode_start_rows()
            .into_iter()
            .map(|s| if s { 1.0 } else { 0.0 })
            .collect()
    }

    /// Flattens to tensors on `device`.
    pub fn to_batch(&self, advantages: &[f32], returns: &[f32], device: Device) -> RolloutBatch {
        let n = (self.num_steps * self.num_envs) as i64;
        let t = |v: &[f32]| Tensor::from_slice(v).to_device(device);
        let actions = if self.discrete {
            Tensor::from_slice(&self.actions_discrete).to_device(device)
        } else {
            Tensor::from_slice(&self.actions_continuous)
                .view([n, self.action_dim as i64])
                .to_device(device)
        };
        RolloutBatch {
            obs: ObsTensors {
                f32: Tensor::from_slice(&self.obs_f32)
                    .view([n, self.f32_len as i64])
                    .to_device(device),
                u8: Tensor::from_slice(&self.obs_u8)
                    .view([n, self.u8_len as i64])
                    .to_device(device),
            },
            actions,
            log_probs: t(&self.log_probs),
            values: t(&self.values),
            advantages: t(advantages),
            returns: t(returns),
            starts: t(&self.episode_starts()),
            num_steps: self.num_steps,
            num_envs: self.num_envs,
            initial_memory: None,
            frame_index: None,
        }
    }
}
