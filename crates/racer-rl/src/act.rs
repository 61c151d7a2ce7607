//! Acting: one batched no-grad forward for N envs, then sampling, argmax or the mean, with
//! a recurrent policy's memory and a frame stack per env.

use racer_sim::{Actions, ObsBatch};
use rand::Rng;
use rand_distr::StandardNormal;
use rand_pcg::Pcg64;
use tch::{Kind, Tensor};

use crate::policy::{ActionKind, ObsTensors, Policy};

/// Reusable per-step action outputs for N envs (no per-step allocation on the Rust side), and
/// a recurrent policy's memory of each env's episode so far.
#[derive(Debug, Default)]
pub struct ActBuffers {
    pub discrete: Vec<i64>,
    /// `num_envs × dim`, unclipped samples (the env clips).
    pub continuous: Vec<f32>,
    pub log_probs: Vec<f32>,
    pub values: Vec<f32>,
    logits: Vec<f32>,
    /// `[num_envs, gru_hidden]` on the policy's device: the GRU state each env's next act
    /// starts from. `None` (or another env count) means every env starts an episode.
    memory: Option<Tensor>,
    /// A frame-stacking policy's last frames per env.
    pub(crate) frames: crate::frames::Frames,
}

impl ActBuffers {
    /// Tells a recurrent policy which envs begin a new episode at their next act (`done[i]`:
    /// env i's episode ended at the step just taken, and the env has reset): their memory is
    /// cleared. Call it after every env step; a feed-forward policy has nothing to clear.
    pub fn episode_starts(&mut self, done: &[bool]) {
        self.frames.episode_starts(done);
        if let Some(m) = &self.memory {
            if done.iter().any(|&d| d) && m.size()[0] == done.len() as i64 {
                let keep: Vec<f32> = done.iter().map(|&d| if d { 0.0 } else { 1.0 }).collect();
                let keep = Tensor::from_slice(&keep).to_device(m.device()).unsqueeze(-1);
                self.memory = Some(m * keep);
            }
        }
    }

    /// Forgets every env's memory and frames (all envs start new episodes).
    pub fn clear_memory(&mut self) {
        self.memory = None;
        self.frames.clear();
    }

    /// The recurrent state `[n, hidden]` the next act starts from (zeros when there is none).
    pub fn memory(&self, n: usize, hidden: i64, device: tch::Device) -> Tensor {
        match &self.memory {
            Some(m) if m.size() == [n as i64, hidden] => m.shallow_clone(),
            _ => Tensor::zeros([n as i64, hidden], (Kind::Float, device)),
        }
    }

    /// The actions as the env interface takes them.
    pub fn actions(&self, kind: ActionKind) -> Actions<'_> {
        match kind {
            ActionKind::Discrete(_) => Actions::Discrete(&self.discrete),
            ActionKind::Continuous(_) => Actions::Continuous(&self.continuous),
        }
    }
}

/// Batched acting: one no-grad forward for all envs, then sampling (or argmax / mean when
/// `deterministic`) with `rng`, which keeps runs reproducible and resumable. A recurrent
/// policy steps its memory in `out`; the caller reports episode ends with
/// [`ActBuffers::episode_starts`].
pub fn act(
    policy: &Policy,
    obs: &ObsBatch,
    device: tch::Device,
    deterministic: bool,
    rng: &mut Pcg64,
    out: &mut ActBuffers,
) {
    let n = obs.num_envs;
    let (dist, values) = tch::no_grad(|| {
        let t = out
            .frames
            .push(policy.frame_stack(), ObsTensors::from_batch(obs, device));
        let o = match policy.recurrent_dim() {
            None => policy.forward(&t),
            Some(h) => {
                let state = out.memory(n, h, device);
                let starts = Tensor::zeros([n as i64], (Kind::Float, device));
                let (o, next) = policy.forward_sequence(&t, &state, &starts, 1);
                out.memory = Some(next);
                o
            }
        };
        let dist = match policy.action_kind() {
            ActionKind::Discrete(_) => o.dist.log_softmax(-1, Kind::Float),
            ActionKind::Continuous(_) => o.dist,
        };
        (
            dist.to_device(tch::Device::Cpu).contiguous(),
            o.value.to_device(tch::Device::Cpu).contiguous(),
        )
    });
    out.values.resize(n, 0.0);
    values.copy_data(&mut out.values, n);
    out.log_probs.resize(n, 0.0);
    match policy.action_kind() {
        ActionKind::Discrete(k) => {
            let k = k as usize;
            out.logits.resize(n * k, 0.0);
            dist.copy_data(&mut out.logits, n * k);
            out.discrete.resize(n, 0);
            for i in 0..n {
                let lp = &out.logits[i * k..(i + 1) * k];
                let a = if deterministic {
                    lp.iter()
                        .enumerate()
                        .fold(0, |best, (j, &v)| if v > lp[best] { j } else { best })
                } else {
                    let u: f32 = rng.gen();
                    let mut acc = 0.0f32;
                    let mut a = k - 1;
                    for (j, &v) in lp.iter().enumerate() {
                        acc += v.exp();
                        if u < acc {
                            a = j;
                            break;
                        }
                    }
                    a
                };
                out.discrete[i] = a as i64;
                out.log_probs[i] = lp[a];
            }
        }
        ActionKind::Continuous(d) => {
            let d = d as usize;
            out.continuous.resize(n * d, 0.0);
            dist.copy_data(&mut out.continuous, n * d);
            let log_std = policy
                .log_std()
                .map(|t| Vec::<f32>::try_from(t).unwrap_or_default())
                .unwrap_or_default();
            let half_log_2pi = 0.5 * (2.0 * std::f32::consts::PI).ln();
            for i in 0..n {
                let mut lp = 0.0f32;
                for j in 0..d {
                    let z: f32 = if deterministic { 0.0 } else { rng.sample(StandardNormal) };
                    let ls = log_std.get(j).copied().unwrap_or(0.0);
                    out.continuous[i * d + j] += ls.exp() * z;
                    lp += -0.5 * z * z - ls - half_log_2pi;
                }
                out.log_probs[i] = lp;
            }
        }
    }
}
