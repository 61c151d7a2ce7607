//! Learner micro-benchmarks for `racer bench-learn`: forward latency and one PPO minibatch
//! step with the paper's network, and its FLOP count.

use std::time::Instant;

use racer_sim::{ActionSpec, ObsDtype, ObsSpec};
use tch::{nn, Kind, Tensor};

use crate::adam::Adam;
use crate::loss::{clipped_surrogate_loss, value_loss};
use crate::policy::{ObsTensors, Policy, PolicyConfig};
use crate::RlError;

/// Results of [`bench_learner`], in milliseconds.
#[derive(Debug, Clone, serde::Serialize)]
pub struct LearnerBench {
    pub forward_batch1_ms: f64,
    pub forward_batch_n_ms: f64,
    pub batch_n: usize,
    pub train_step_ms: f64,
    pub minibatch: usize,
    /// Forward multiply-accumulates ×2 per sample.
    pub forward_flops_per_sample: f64,
    /// Achieved FLOP/s of the train step ([`paper_train_flops_per_sample`] per row).
    pub train_flops_per_s: f64,
    /// libtorch's own fp32 matmul FLOP/s (2048³) on this machine: about the best rate its
    /// kernels reach here, so FLOPs divided by it is a floor on the time.
    pub matmul_flops_per_s: f64,
}

/// The paper's stereo + LiDAR observation spec at `h × w`.
pub fn paper_obs_spec(h: usize, w: usize) -> ObsSpec {
    ObsSpec::new(&[
        ("LIDAR", ObsDtype::F32, vec![64], 0.15, 12.0),
        ("STEREO_CAMERAS", ObsDtype::U8, vec![2, h, w], 0.0, 255.0),
    ])
}

fn conv_out(n: i64, k: i64, s: i64) -> i64 {
    (n - k) / s + 1
}

/// Multiply-accumulates of one eye's first conv (1 → 16 channels, 8 × 8 / 4) on `h × w`.
fn eye_conv1_macs(h: i64, w: i64) -> i64 {
    conv_out(h, 8, 4) * conv_out(w, 8, 4) * 16 * 64
}

/// Multiply-accumulates of the LiDAR's first Conv1d (1 → 16 channels, 5 / 2) on 64 beams.
fn lidar_conv1_macs() -> i64 {
    conv_out(64, 5, 2) * 16 * 5
}

/// Forward FLOPs (2 × MACs) of the default network for stereo `h × w` + 64-beam LiDAR and
/// `n_actions` discrete actions.
pub fn paper_forward_flops(h: i64, w: i64, n_actions: i64) -> f64 {
    let (h1, w1) = (conv_out(h, 8, 4), conv_out(w, 8, 4));
    let (h2, w2) = (conv_out(h1, 4, 2), conv_out(w1, 4, 2));
    let (h3, w3) = (conv_out(h2, 3, 1), conv_out(w2, 3, 1));
    let eye = eye_conv1_macs(h, w) + h2 * w2 * 32 * 16 * 16;
    let fuse = h3 * w3 * 64 * 64 * 9;
    let proj = 64 * h3 * w3 * 96;
    let l2 = conv_out(conv_out(64, 5, 2), 3, 2);
    let lidar = lidar_conv1_macs() + l2 * 32 * 16 * 3 + 32 * l2 * 32;
    let heads = 2 * 128 * 128 + 128 * n_actions + 128;
    2.0 * (2 * eye + fuse + proj + lidar + heads) as f64
}

/// FLOPs of one training sample of the default network: the forward, then the backward's
/// weight gradients (as many FLOPs as the forward) and input gradients (as many again), less
/// the input gradients of each branch's first layer, which nothing needs (the observation
/// has no gradient).
pub fn paper_train_flops_per_sample(h: i64, w: i64, n_actions: i64) -> f64 {
    let first_layers = 2 * eye_conv1_macs(h, w) + lidar_conv1_macs();
    3.0 * paper_forward_flops(h, w, n_actions) - 2.0 * first_layers as f64
}

/// FLOPs of one PPO iteration with the default network: `n_steps` forwards to act, then
/// `epochs` passes of training over the `n_steps` samples (the minibatch size does not
/// change the count).
pub fn ppo_iteration_flops(h: i64, w: i64, n_actions: i64, n_steps: usize, epochs: usize) -> f64 {
    n_steps as f64 * paper_forward_flops(h, w, n_actions)
        + (epochs * n_steps) as f64 * paper_train_flops_per_sample(h, w, n_actions)
}

fn time_ms(reps: usize, mut f: impl FnMut()) -> f64 {
    f();
    let t = Instant::now();
    for _ in 0..reps {
        f();
    }
    t.elapsed().as_secs_f64() * 1000.0 / reps as f64
}

/// Times the paper's network at `h × w` on `device`: forward at batch 1 and `batch_n`, and one
/// PPO minibatch step (forward, losses, backward, grad clip, Adam) at `minibatch`, in fp32 or
/// bf16 mixed precision and the conv layout of `config` (its layer sizes are the paper's
/// whatever `config` says, so the FLOP count holds).
pub fn bench_learner(
    device: tch::Device,
    config: &PolicyConfig,
    h: usize,
    w: usize,
    batch_n: usize,
    minibatch: usize,
    reps: usize,
) -> Result<LearnerBench, RlError> {
    let spec = paper_obs_spec(h, w);
    let vs = nn::VarStore::new(device);
    let policy = Policy::new(
        &vs.root(),
        &spec,
        &ActionSpec::Discrete { n: 5 },
        &PolicyConfig {
            precision: config.precision,
            conv_layout: config.conv_layout,
            ..PolicyConfig::default()
        },
    )?;
    let mut opt = Adam::new(vs.variables().into_iter().collect(), 3e-4, 1e-5);
    let obs = |b: usize| ObsTensors {
        f32: Tensor::rand([b as i64, 64], (Kind::Float, device)),
        u8: Tensor::randint(256, [b as i64, spec.u8_len as i64], (Kind::Uint8, device)),
    };
    let o1 = obs(1);
    let on = obs(batch_n);
    let sync = || {
        if let tch::Device::Cuda(_) = device {
            tch::Cuda::synchronize(0);
        }
    };
    let f1 = time_ms(reps, || {
        tch::no_grad(|| policy.forward(&o1).value.sum(Kind::Float).double_value(&[]));
    });
    let fnn = time_ms(reps, || {
        tch::no_grad(|| policy.forward(&on).value.sum(Kind::Float).double_value(&[]));
    });
    let om = obs(minibatch);
    let actions = Tensor::randint(5, [minibatch as i64], (Kind::Int64, device));
    let adv = Tensor::randn([minibatch as i64], (Kind::Float, device));
    let ret = Tensor::randn([minibatch as i64], (Kind::Float, device));
    let old_v = ret.zeros_like();
    let old_lp = ret.zeros_like() - 5f64.ln();
    let train = time_ms(reps, || {
        let (lp, ent, v) = policy.evaluate_actions(&om, &actions);
        let ratio = (lp - &old_lp).exp();
        let loss = clipped_surrogate_loss(&ratio, &adv, 0.2) + value_loss(&v, &old_v, &ret, Some(0.2)) * 0.5
            - ent.mean(Kind::Float) * 0.01;
        opt.zero_grad();
        loss.backward();
        opt.clip_grad_norm(0.5);
        opt.step();
        sync();
    });
    let a = Tensor::randn([2048, 2048], (Kind::Float, device));
    let mm = time_ms(reps.max(3), || {
        let _ = a.matmul(&a).sum(Kind::Float).double_value(&[]);
    });
    let flops = paper_forward_flops(h as i64, w as i64, 5);
    Ok(LearnerBench {
        forward_batch1_ms: f1,
        forward_batch_n_ms: fnn,
        batch_n,
        train_step_ms: train,
        minibatch,
        forward_flops_per_sample: flops,
        train_flops_per_s: paper_train_flops_per_sample(h as i64, w as i64, 5) * minibatch as f64 / (train / 1000.0),
        matmul_flops_per_s: 2.0 * 2048f64.powi(3) / (mm / 1000.0),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flop_count_matches_the_issue() {
        // The issue: ≈ 27.6 MFLOP forward per sample at 2 × 120 × 160.
        let f = paper_forward_flops(120, 160, 5);
        assert!((f / 1e6 - 27.6).abs() < 0.5, "{}", f / 1e6);
    }

    #[test]
    fn training_flops_skip_only_the_first_layers_input_gradients() {
        let f = paper_forward_flops(120, 160, 5);
        // By hand: each eye's first conv is 29 × 39 outputs × 16 channels × 8 × 8 taps, the
        // LiDAR's 30 × 16 × 5; 2 FLOPs per multiply-accumulate.
        let first_layers = 2.0 * (2 * 29 * 39 * 16 * 64 + 30 * 16 * 5) as f64;
        let t = paper_train_flops_per_sample(120, 160, 5);
        assert!((t - (3.0 * f - first_layers)).abs() < 1.0, "{t}");
        // One iteration by hand: 2048 × 27.58 MFLOP to act, 4 × 2048 × 78.11 to train.
        let it = ppo_iteration_flops(120, 160, 5, 2048, 4);
        assert!((it / 1e9 - 696.4).abs() < 1.0, "{}", it / 1e9);
    }
}
