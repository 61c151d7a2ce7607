//! The actor-critic network (paper §3.1 "Function approximation").
//!
//! The encoder is chosen from the [`ObsSpec`]:
//! - DeepRacer sensors (`STEREO_CAMERAS` u8 `[2, H, W]`, `FRONT_FACING_CAMERA` u8 `[1, H, W]`,
//!   `LIDAR` f32 `[64]`, any subset): each camera image is scaled from 0–255 to [0, 1] (the
//!   paper's pitfall); each stereo eye has its own 2-D CNN, the two maps are concatenated along
//!   channels and go through another 2-D CNN, are flattened and projected to 96; the single
//!   front camera (one grey channel, as the simapp's network and the car see it) is one CNN
//!   branch with the same shape; LiDAR goes through a 1-D CNN to 32.
//!   Latent = concatenation (128 for stereo + LiDAR).
//! - Plain vector observations (only f32 parts, e.g. CartPole's `state`): an MLP.
//!
//! Two separate heads (actor, critic) each with hidden layers of width 128 and tanh; orthogonal
//! init with gain √2 on hidden layers, 0.01 on the actor output, 1.0 on the critic output,
//! biases 0 (CleanRL's `layer_init`). Variable names (`encoder.stereo.left.conv1.weight`,
//! `actor.out.bias`, `actor.log_std`, …) are the checkpoint contract: see [`Policy::layout`].

use racer_sim::camera::RGB_FRONT_CAMERA_HINT;
use racer_sim::{ActionSpec, ObsDtype, ObsPart, ObsSpec};
use serde::{Deserialize, Serialize};
use tch::nn;
use tch::{Kind, Tensor};

use crate::RlError;

/// A convolution: output channels, kernel size, stride (no padding).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ConvSpec {
    pub out_channels: i64,
    pub kernel: i64,
    pub stride: i64,
}

impl ConvSpec {
    const fn new(out_channels: i64, kernel: i64, stride: i64) -> Self {
        ConvSpec {
            out_channels,
            kernel,
            stride,
        }
    }
    /// Output length along one axis for an input of length `n`.
    pub fn out_len(&self, n: i64) -> i64 {
        if n < self.kernel {
            0
        } else {
            (n - self.kernel) / self.stride + 1
        }
    }
}

/// Hidden-layer activation of the MLP encoder.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Activation {
    Tanh,
    Relu,
}

impl Activation {
    fn apply(self, x: &Tensor) -> Tensor {
        match self {
            Activation::Tanh => x.tanh(),
            Activation::Relu => x.relu(),
        }
    }
}

/// Layer sizes. Defaults are the paper's (Table 3) and the benchmarked conv sizes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PolicyConfig {
    /// First conv of each camera branch (per stereo eye): 16 channels, k8, s4.
    pub camera_conv1: ConvSpec,
    /// Second conv of each camera branch: 32 channels, k4, s2.
    pub camera_conv2: ConvSpec,
    /// Conv over the channel-concatenated eyes (or the front camera branch's third conv): 64, k3, s1.
    pub camera_fuse_conv: ConvSpec,
    /// Camera projection width (96).
    pub camera_latent: i64,
    /// First LiDAR Conv1d: 16 channels, k5, s2.
    pub lidar_conv1: ConvSpec,
    /// Second LiDAR Conv1d: 32 channels, k3, s2.
    pub lidar_conv2: ConvSpec,
    /// LiDAR projection width (32).
    pub lidar_latent: i64,
    /// Hidden widths of the MLP encoder for vector observations (`[64, 64]`); empty feeds the
    /// raw vector to the heads.
    pub mlp_hidden: Vec<i64>,
    /// Activation of the MLP encoder (tanh).
    pub mlp_activation: Activation,
    /// Hidden widths of each head, tanh (`[128]`: one hidden layer of width 128).
    pub head_hidden: Vec<i64>,
    /// Initial log σ of the Gaussian head for continuous actions (−0.5).
    pub log_std_init: f64,
    /// Compute precision of the forward pass: `auto` (default: bf16 where measured faster,
    /// see [`Precision::Auto`]), `fp32`, or `bf16` mixed precision (fp32 master weights cast
    /// to bf16 inside forward; outputs and losses in fp32).
    pub precision: Precision,
    /// Memory layout of the camera convolutions: `channels_last` (default) or `plain`.
    pub conv_layout: ConvLayout,
    /// Width of a GRU beside the encoder: a recurrent policy (0, the default, is the paper's
    /// feed-forward one). It sees the episode so far, not one frame: how fast a bot moves,
    /// which way it turns. The heads read the GRU's state and the encoder's latent side by
    /// side (`[h, z]`), so a warm start from a feed-forward agent keeps its policy exactly:
    /// the heads' new columns for `h` start at zero (see [`crate::WarmStart`]). Trained with
    /// sequence minibatches (`PpoConfig`; see [`Policy::forward_sequence`]).
    pub gru_hidden: i64,
    /// Frames the policy sees at once: the current observation and the `frame_stack − 1`
    /// before it in the episode (1, the default, is the paper's single frame). Each camera
    /// eye's CNN and the LiDAR's Conv1d take the frames as input channels, oldest first; an
    /// episode's first frame stands in for the frames before it (gymnasium's
    /// `FrameStackObservation` padding). The env is unchanged: the rollout keeps each frame
    /// once and the stacks are gathered by index (see `ActBuffers` in the act module).
    pub frame_stack: usize,
}

/// Most frames a policy may stack.
pub const MAX_FRAME_STACK: usize = 16;

/// Memory layout the camera convolutions run in. The parameters are stored plain either way,
/// so a checkpoint loads under both; the outputs agree up to float summation order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ConvLayout {
    /// NHWC: oneDNN then picks its channels-last kernels, much faster on CPU for this network,
    /// above all the weight gradient of the one-channel 8×8 / stride-4 first conv (PyTorch on
    /// the same libtorch, one thread, minibatch 256: 300 ms → 42 ms per call). One PPO
    /// minibatch step of the paper's network: 790–800 ms plain → 457–472 ms on the 2-core
    /// AMD EPYC CI-class machine (`racer bench-learn`, README "Benchmarks"). Used for
    /// batches of [`CHANNELS_LAST_MIN_BATCH`] rows and more; acting's small batches run plain.
    #[default]
    ChannelsLast,
    /// NCHW, libtorch's default (what racer ran before channels-last).
    Plain,
}

/// Forward-pass precision.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Precision {
    /// bf16 where it was measured faster, else fp32: bf16 for a camera (CNN) encoder on a
    /// CPU with AVX-512 BF16 (the paper's network: one PPO minibatch step 148 ms instead of
    /// 258 ms on the 2-core development machine, `racer bench-learn`); fp32 for MLP
    /// encoders (CartPole), on other CPUs, and on CUDA (not measured there yet).
    #[default]
    Auto,
    Fp32,
    Bf16,
}

impl Precision {
    /// The precision `Auto` stands for on `device` for a policy with or without a CNN.
    pub fn resolve(self, device: tch::Device, has_camera: bool) -> Precision {
        match self {
            Precision::Auto => {
                if device == tch::Device::Cpu && has_camera && cpu_has_bf16() {
                    Precision::Bf16
                } else {
                    Precision::Fp32
                }
            }
            p => p,
        }
    }
}

fn cpu_has_bf16() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx512bf16")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

impl Default for PolicyConfig {
    fn default() -> Self {
        PolicyConfig {
            camera_conv1: ConvSpec::new(16, 8, 4),
            camera_conv2: ConvSpec::new(32, 4, 2),
            camera_fuse_conv: ConvSpec::new(64, 3, 1),
            camera_latent: 96,
            lidar_conv1: ConvSpec::new(16, 5, 2),
            lidar_conv2: ConvSpec::new(32, 3, 2),
            lidar_latent: 32,
            mlp_hidden: vec![64, 64],
            mlp_activation: Activation::Tanh,
            head_hidden: vec![128],
            log_std_init: -0.5,
            precision: Precision::Auto,
            conv_layout: ConvLayout::ChannelsLast,
            gru_hidden: 0,
            frame_stack: 1,
        }
    }
}

/// Observation batch on the network's device: `f32` `[B, f32_len]` and `u8` `[B, u8_len]`.
pub struct ObsTensors {
    pub f32: Tensor,
    pub u8: Tensor,
}

impl ObsTensors {
    /// Uploads an [`racer_sim::ObsBatch`].
    pub fn from_batch(batch: &racer_sim::ObsBatch, device: tch::Device) -> Self {
        let n = batch.num_envs as i64;
        ObsTensors {
            f32: Tensor::from_slice(&batch.f32_data)
                .view([n, batch.f32_len as i64])
                .to_device(device),
            u8: Tensor::from_slice(&batch.u8_data)
                .view([n, batch.u8_len as i64])
                .to_device(device),
        }
    }
    /// Rows `index` (an i64 tensor) of both buffers.
    pub fn select(&self, index: &Tensor) -> Self {
        ObsTensors {
            f32: self.f32.index_select(0, index),
            u8: self.u8.index_select(0, index),
        }
    }
    /// Number of rows.
    pub fn len(&self) -> i64 {
        self.f32.size()[0]
    }
    /// Each row repeated `k` times along the row: a frame stack of an episode's first frame.
    pub fn repeat_frames(&self, k: i64) -> Self {
        ObsTensors {
            f32: self.f32.repeat([1, k]),
            u8: self.u8.repeat([1, k]),
        }
    }
    /// True when there are no rows.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

fn ortho(gain: f64) -> nn::Init {
    nn::Init::Orthogonal { gain }
}

fn linear(p: nn::Path, i: i64, o: i64, gain: f64) -> nn::Linear {
    nn::linear(
        p,
        i,
        o,
        nn::LinearConfig {
            ws_init: ortho(gain),
            bs_init: Some(nn::Init::Const(0.0)),
            bias: true,
        },
    )
}

fn conv_cfg(c: &ConvSpec) -> nn::ConvConfig {
    // tch 0.26's `Init::Orthogonal` at creation returns the flattened 2-D matrix for a conv
    // kernel, so kernels are created at 0 and re-initialised in place (`Tensor::init` keeps
    // the shape) by `conv2d`/`conv1d` below.
    nn::ConvConfig {
        stride: c.stride,
        ws_init: nn::Init::Const(0.0),
        bs_init: nn::Init::Const(0.0),
        ..Default::default()
    }
}

/// A convolution (no padding) whose forward can run in a lower precision.
#[derive(Debug)]
struct Conv {
    ws: Tensor,
    bs: Option<Tensor>,
    stride: i64,
    two_d: bool,
    /// 2-D only: run the convolution channels-last ([`ConvLayout`]).
    channels_last: bool,
}

impl Conv {
    /// Whether a batch of `rows` runs channels-last.
    fn runs_channels_last(&self, rows: i64) -> bool {
        self.two_d && self.channels_last && rows >= CHANNELS_LAST_MIN_BATCH
    }

    fn forward(&self, x: &Tensor, k: Option<Kind>) -> Tensor {
        let (w, b) = cast(&self.ws, self.bs.as_ref(), k);
        let s = self.stride;
        if self.runs_channels_last(x.size()[0]) {
            channels_last(x).conv2d(&channels_last(&w), b.as_ref(), [s, s], [0, 0], [1, 1], 1)
        } else if self.two_d {
            x.conv2d(&w, b.as_ref(), [s, s], [0, 0], [1, 1], 1)
        } else {
            x.conv1d(&w, b.as_ref(), [s], [0], [1], 1)
        }
    }
}

/// Smallest batch the channels-last layout is used for. Below it the layout changes cost more
/// than they save: acting at batch 8 took 7.3 ms channels-last against 5.4 ms plain (batch
/// 1: 2.4 against 1.6 ms) on the 2-core AVX2 machine, where the 256-row minibatch step gains
/// 1.5×. The two layouts agree to float rounding (`conv_layouts_agree`).
const CHANNELS_LAST_MIN_BATCH: i64 = 32;

/// The same `[N, C, H, W]` tensor laid out channels-last (NHWC strides); a no-op for one that
/// already is. tch has no memory-format API, so this is the permute → contiguous → permute
/// that `Tensor.to(memory_format=torch.channels_last)` amounts to.
///
/// Autograd flows through the permutes, so parameters keep their plain layout and
/// checkpoints do not depend on the layout. See [`ConvLayout`] for why.
fn channels_last(x: &Tensor) -> Tensor {
    x.permute([0, 2, 3, 1]).contiguous().permute([0, 3, 1, 2])
}

fn conv2d(p: nn::Path, i: i64, c: &ConvSpec, layout: ConvLayout) -> Conv {
    let mut conv = nn::conv2d(p, i, c.out_channels, c.kernel, conv_cfg(c));
    tch::no_grad(|| conv.ws.init(ortho(2f64.sqrt())));
    Conv {
        ws: conv.ws,
        bs: conv.bs,
        stride: c.stride,
        two_d: true,
        channels_last: layout == ConvLayout::ChannelsLast,
    }
}

fn conv1d(p: nn::Path, i: i64, c: &ConvSpec) -> Conv {
    let mut conv = nn::conv1d(p, i, c.out_channels, c.kernel, conv_cfg(c));
    tch::no_grad(|| conv.ws.init(ortho(2f64.sqrt())));
    Conv {
        ws: conv.ws,
        bs: conv.bs,
        stride: c.stride,
        two_d: false,
        channels_last: false,
    }
}

/// fp32 master weights cast to the compute kind inside forward (autograd flows back to fp32).
fn cast(w: &Tensor, b: Option<&Tensor>, k: Option<Kind>) -> (Tensor, Option<Tensor>) {
    match k {
        None => (w.shallow_clone(), b.map(|b| b.shallow_clone())),
        Some(k) => (w.to_kind(k), b.map(|b| b.to_kind(k))),
    }
}

fn lin(x: &Tensor, l: &nn::Linear, k: Option<Kind>) -> Tensor {
    let (w, b) = cast(&l.ws, l.bs.as_ref(), k);
    x.linear(&w, b.as_ref())
}

/// A camera's u8 frames `[B, C, H, W]` as the CNN's input: scaled from 0–255 to [0, 1] (the
/// paper's pitfall), in the compute kind, laid out channels-last when the first conv runs so.
///
/// One pass from u8: converting the whole stereo pair to float, dividing it, and then
/// copying each eye into the conv's layout took three passes over a 39 MB float tensor per
/// 256-row minibatch (docs/benchmarks.md, "Where the time goes"). Here each eye's strided u8
/// view is converted straight into a tensor of the conv's layout (then the channels-last
/// permute in [`Conv::forward`] is free) and divided in place; the values are the same as
/// before, bit for bit. For one channel the layout is only strides, but they still choose
/// oneDNN's kernel: without them the first conv's backward took the slower plain path.
///
/// In bf16 the tensor is bf16 from the start: 0–255 are exact in bf16, and libtorch divides
/// bf16 in float and rounds once, so this is the float quotient rounded to bf16, as a cast
/// after the division gave, without the float tensor.
fn scaled_image(frames_u8: &Tensor, channels_last: bool, k: Option<Kind>) -> Tensor {
    let (b, c, h, w) = frames_u8.size4().expect("camera frames are [B, C, H, W]");
    let opts = (k.unwrap_or(Kind::Float), frames_u8.device());
    let mut x = if channels_last {
        Tensor::empty([b, h, w, c], opts).permute([0, 3, 1, 2])
    } else {
        Tensor::empty([b, c, h, w], opts)
    };
    x.copy_(frames_u8);
    let _ = x.g_div_scalar_(255.0);
    x
}

fn to_compute(x: Tensor, k: Option<Kind>) -> Tensor {
    match k {
        Some(k) => x.to_kind(k),
        None => x,
    }
}

/// One part of every frame of a stacked batch `[B, frames · row_len]`: `[B, frames, len]`.
fn part_frames(buf: &Tensor, part: &ObsPart, frames: i64) -> Tensor {
    let b = buf.size()[0];
    buf.view([b, frames, -1])
        .narrow(2, part.offset as i64, part.len() as i64)
}

/// Channels of the `FRONT_FACING_CAMERA` observation: one grey (luma) channel. The simapp
/// feeds its network the camera through `ObservationRGBToYFilter` (deepracer-simapp
/// `bundle/markov/sagemaker_graph_manager.py`, `get_graph_manager`) and the car's inference
/// node converts its frame to grey (aws-deepracer-inference-pkg `image_process.cpp`,
/// `Grey::processImage`), so a model trained on colour would not run on the car.
pub const FRONT_CAMERA_CHANNELS: usize = 1;

#[derive(Debug)]
struct CameraCnn {
    conv1: Conv,
    conv2: Conv,
}

impl CameraCnn {
    fn new(p: nn::Path, in_ch: i64, cfg: &PolicyConfig) -> Self {
        CameraCnn {
            conv1: conv2d(&p / "conv1", in_ch, &cfg.camera_conv1, cfg.conv_layout),
            conv2: conv2d(
                &p / "conv2",
                cfg.camera_conv1.out_channels,
                &cfg.camera_conv2,
                cfg.conv_layout,
            ),
        }
    }
    /// `frames_u8`: the eye's u8 frames `[B, C, H, W]`, any strides.
    fn forward(&self, frames_u8: &Tensor, k: Option<Kind>) -> Tensor {
        let x = scaled_image(frames_u8, self.conv1.runs_channels_last(frames_u8.size()[0]), k);
        self.conv2.forward(&self.conv1.forward(&x, k).relu(), k).relu()
    }
}

/// A camera branch: the stereo pair (two eye CNNs + fuse conv) or the front camera's one grey
/// CNN, then a projection.
#[derive(Debug)]
struct CameraBranch {
    part: ObsPart,
    frames: i64,
    eyes: Vec<CameraCnn>,
    fuse: Conv,
    proj: nn::Linear,
    shape: [i64; 3],
}

impl CameraBranch {
    fn new(p: nn::Path, part: &ObsPart, cfg: &PolicyConfig) -> Result<Self, RlError> {
        let stereo = part.name == "STEREO_CAMERAS";
        let want_ch = if stereo { 2 } else { FRONT_CAMERA_CHANNELS };
        if part.dtype != ObsDtype::U8 || part.shape.len() != 3 || part.shape[0] != want_ch {
            return Err(RlError::UnsupportedObservation(format!(
                "{} must be u8 [{want_ch}, H, W], got {} {:?}{}",
                part.name,
                part.dtype.as_str(),
                part.shape,
                if stereo {
                    String::new()
                } else {
                    format!(": {RGB_FRONT_CAMERA_HINT}")
                }
            )));
        }
        let (c, h, w) = (part.shape[0] as i64, part.shape[1] as i64, part.shape[2] as i64);
        let (mut oh, mut ow) = (h, w);
        for conv in [&cfg.camera_conv1, &cfg.camera_conv2, &cfg.camera_fuse_conv] {
            oh = conv.out_len(oh);
            ow = conv.out_len(ow);
        }
        if oh <= 0 || ow <= 0 {
            return Err(RlError::UnsupportedObservation(format!(
                "{} image {h}×{w} is too small for the CNN",
                part.name
            )));
        }
        let flat = cfg.camera_fuse_conv.out_channels * oh * ow;
        let frames = cfg.frame_stack as i64;
        let eyes: Vec<CameraCnn> = if stereo {
            vec![
                CameraCnn::new(&p / "left", frames, cfg),
                CameraCnn::new(&p / "right", frames, cfg),
            ]
        } else {
            vec![CameraCnn::new(&p / "grey", frames, cfg)]
        };
        let fuse_in = cfg.camera_conv2.out_channels * eyes.len() as i64;
        let fuse = conv2d(&p / "fuse", fuse_in, &cfg.camera_fuse_conv, cfg.conv_layout);
        let proj = linear(&p / "proj", flat, cfg.camera_latent, 2f64.sqrt());
        Ok(CameraBranch {
            part: part.clone(),
            frames,
            eyes,
            fuse,
            proj,
            shape: [c, h, w],
        })
    }

    fn forward(&self, u8_buf: &Tensor, k: Option<Kind>) -> Tensor {
        let b = u8_buf.size()[0];
        let [c, h, w] = self.shape;
        let f = self.frames;
        let img_u8 = part_frames(u8_buf, &self.part, f).reshape([b, f, c, h, w]);
        // Each eye sees its own frames as channels; so does the front camera's grey CNN.
        let maps: Vec<Tensor> = if self.eyes.len() == 2 {
            (0..2)
                .map(|e| self.eyes[e as usize].forward(&img_u8.select(2, e), k))
                .collect()
        } else {
            vec![self.eyes[0].forward(&img_u8.view([b, f * c, h, w]), k)]
        };
        let x = match maps.as_slice() {
            [one] => one.shallow_clone(),
            _ => Tensor::cat(&maps, 1),
        };
        lin(&self.fuse.forward(&x, k).relu().flatten(1, -1), &self.proj, k).relu()
    }
}

#[derive(Debug)]
struct LidarBranch {
    part: ObsPart,
    frames: i64,
    conv1: Conv,
    conv2: Conv,
    proj: nn::Linear,
}

impl LidarBranch {
    fn new(p: nn::Path, part: &ObsPart, cfg: &PolicyConfig) -> Result<Self, RlError> {
        if part.dtype != ObsDtype::F32 || part.shape.len() != 1 {
            return Err(RlError::UnsupportedObservation(format!(
                "LIDAR must be f32 [n], got {:?} {:?}",
                part.dtype, part.shape
            )));
        }
        let n = part.shape[0] as i64;
        let out = cfg.lidar_conv2.out_len(cfg.lidar_conv1.out_len(n));
        if out <= 0 {
            return Err(RlError::UnsupportedObservation(format!(
                "LIDAR with {n} beams is too short for the 1-D CNN"
            )));
        }
        let c1 = &cfg.lidar_conv1;
        let c2 = &cfg.lidar_conv2;
        Ok(LidarBranch {
            part: part.clone(),
            frames: cfg.frame_stack as i64,
            conv1: conv1d(&p / "conv1", cfg.frame_stack as i64, c1),
            conv2: conv1d(&p / "conv2", c1.out_channels, c2),
            proj: linear(&p / "proj", c2.out_channels * out, cfg.lidar_latent, 2f64.sqrt()),
        })
    }
    fn forward(&self, f32_buf: &Tensor, k: Option<Kind>) -> Tensor {
        // `[B, frames, beams]`: the frames are the Conv1d's input channels.
        let x = to_compute(part_frames(f32_buf, &self.part, self.frames), k);
        let x = self.conv2.forward(&self.conv1.forward(&x, k).relu(), k).relu();
        lin(&x.flatten(1, -1), &self.proj, k).relu()
    }
}

#[derive(Debug)]
#[allow(clippy::large_enum_variant)] // built once per policy
enum Encoder {
    Sensors {
        cameras: Vec<CameraBranch>,
        lidar: Option<LidarBranch>,
    },
    Mlp {
        layers: Vec<nn::Linear>,
        act: Activation,
    },
}

impl Encoder {
    fn new(p: nn::Path, spec: &ObsSpec, cfg: &PolicyConfig) -> Result<(Self, i64), RlError> {
        let sensor_names = ["STEREO_CAMERAS", "FRONT_FACING_CAMERA", "LIDAR"];
        if spec.parts.is_empty() {
            return Err(RlError::UnsupportedObservation(
                "the observation spec has no parts".into(),
            ));
        }
        if spec.parts.iter().any(|q| sensor_names.contains(&q.name.as_str())) {
            let mut cameras = Vec::new();
            let mut lidar = None;
            let mut latent = 0;
            for part in &spec.parts {
                match part.name.as_str() {
                    "STEREO_CAMERAS" => cameras.push(CameraBranch::new(&p / "stereo", part, cfg)?),
                    "FRONT_FACING_CAMERA" => cameras.push(CameraBranch::new(&p / "front", part, cfg)?),
                    "LIDAR" => lidar = Some(LidarBranch::new(&p / "lidar", part, cfg)?),
                    other => {
                        return Err(RlError::UnsupportedObservation(format!(
                            "part '{other}' next to DeepRacer sensors has no encoder"
                        )))
                    }
                }
            }
            latent += cfg.camera_latent * cameras.len() as i64;
            if lidar.is_some() {
                latent += cfg.lidar_latent;
            }
            return Ok((Encoder::Sensors { cameras, lidar }, latent));
        }
        if let Some(u) = spec.parts.iter().find(|q| q.dtype == ObsDtype::U8) {
            return Err(RlError::UnsupportedObservation(format!(
                "u8 part '{}' is not a known camera",
                u.name
            )));
        }
        let mut dim = (spec.f32_len * cfg.frame_stack) as i64;
        let mut layers = Vec::new();
        let mlp = &p / "mlp";
        for (k, &h) in cfg.mlp_hidden.iter().enumerate() {
            layers.push(linear(&mlp / k, dim, h, 2f64.sqrt()));
            dim = h;
        }
        Ok((
            Encoder::Mlp {
                layers,
                act: cfg.mlp_activation,
            },
            dim,
        ))
    }

    fn forward(&self, obs: &ObsTensors, k: Option<Kind>) -> Tensor {
        match self {
            Encoder::Sensors { cameras, lidar } => {
                let mut feats: Vec<Tensor> = cameras.iter().map(|c| c.forward(&obs.u8, k)).collect();
                if let Some(l) = lidar {
                    feats.push(l.forward(&obs.f32, k));
                }
                Tensor::cat(&feats, 1)
            }
            Encoder::Mlp { layers, act, .. } => {
                // The f32 parts are contiguous in the row, in spec order: the whole row is the input.
                let mut x = to_compute(obs.f32.shallow_clone(), k);
                for l in layers {
                    x = act.apply(&lin(&x, l, k));
                }
                x
            }
        }
    }
}

/// A head: tanh hidden layers then a linear output.
#[derive(Debug)]
struct Head {
    hidden: Vec<nn::Linear>,
    out: nn::Linear,
}

impl Head {
    fn new(p: nn::Path, latent: i64, hidden: &[i64], out_dim: i64, out_gain: f64) -> Self {
        let mut dim = latent;
        let hp = &p / "hidden";
        let hidden = hidden
            .iter()
            .enumerate()
            .map(|(k, &h)| {
                let l = linear(&hp / k, dim, h, 2f64.sqrt());
                dim = h;
                l
            })
            .collect();
        Head {
            hidden,
            out: linear(&p / "out", dim, out_dim, out_gain),
        }
    }
    fn forward(&self, x: &Tensor, k: Option<Kind>) -> Tensor {
        let mut x = x.shallow_clone();
        for l in &self.hidden {
            x = lin(&x, l, k).tanh();
        }
        // Distribution parameters and values are always fp32.
        lin(&x, &self.out, k).to_kind(Kind::Float)
    }

    fn device(&self) -> tch::Device {
        self.out.ws.device()
    }
}

/// The action distribution's family.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ActionKind {
    /// Categorical over `n` actions.
    Discrete(i64),
    /// Diagonal Gaussian of this dimension.
    Continuous(i64),
}

/// A GRU cell (`torch.nn.GRUCell` gate layout: reset, update, new), weights orthogonal and
/// biases 0 as CleanRL's recurrent PPO initialises its LSTM. Variables
/// `memory.weight_ih` `[3H, in]`, `memory.weight_hh` `[3H, H]`, `memory.bias_ih`,
/// `memory.bias_hh` `[3H]`: PyTorch's names, so a checkpoint maps onto `nn.GRUCell`.
#[derive(Debug)]
struct Gru {
    w_ih: Tensor,
    w_hh: Tensor,
    b_ih: Tensor,
    b_hh: Tensor,
    hidden: i64,
}

impl Gru {
    fn new(p: nn::Path, input: i64, hidden: i64) -> Self {
        let w_ih = p.var("weight_ih", &[3 * hidden, input], ortho(1.0));
        let w_hh = p.var("weight_hh", &[3 * hidden, hidden], ortho(1.0));
        Gru {
            w_ih,
            w_hh,
            b_ih: p.var("bias_ih", &[3 * hidden], nn::Init::Const(0.0)),
            b_hh: p.var("bias_hh", &[3 * hidden], nn::Init::Const(0.0)),
            hidden,
        }
    }

    /// One step: `x` `[E, in]`, `h` `[E, H]` → the next `h`.
    fn step(&self, x: &Tensor, h: &Tensor) -> Tensor {
        x.gru_cell(h, &self.w_ih, &self.w_hh, Some(&self.b_ih), Some(&self.b_hh))
    }
}

/// The actor-critic network. Build with [`Policy::new`] on a `VarStore`'s root path.
#[derive(Debug)]
pub struct Policy {
    encoder: Encoder,
    memory: Option<Gru>,
    frame_stack: usize,
    /// One frame's row widths (f32, u8), to tell a single frame from a stack.
    frame_row: (i64, i64),
    actor: Head,
    critic: Head,
    log_std: Option<Tensor>,
    kind: ActionKind,
    latent_dim: i64,
    compute: Option<Kind>,
}

/// Distribution outputs for a batch: logits (discrete) or means (continuous), and values.
pub struct PolicyOutput {
    /// `[B, n]` logits or `[B, dim]` means.
    pub dist: Tensor,
    /// `[B]` state values.
    pub value: Tensor,
}

impl Policy {
    /// Builds the network under `p` for this observation and action space.
    pub fn new(p: &nn::Path, obs: &ObsSpec, action: &ActionSpec, cfg: &PolicyConfig) -> Result<Self, RlError> {
        let kind = match action {
            ActionSpec::Discrete { n } if *n > 0 => ActionKind::Discrete(*n as i64),
            ActionSpec::Continuous { low, high } if !low.is_empty() && low.len() == high.len() => {
                ActionKind::Continuous(low.len() as i64)
            }
            other => return Err(RlError::UnsupportedAction(format!("{other:?}"))),
        };
        if cfg.head_hidden.iter().chain(&cfg.mlp_hidden).any(|&h| h <= 0)
            || cfg.camera_latent <= 0
            || cfg.lidar_latent <= 0
        {
            return Err(RlError::Config("layer widths must be positive".into()));
        }
        if !(1..=MAX_FRAME_STACK).contains(&cfg.frame_stack) {
            return Err(RlError::Config(format!(
                "policy.frame_stack must be in 1..={MAX_FRAME_STACK}, got {}",
                cfg.frame_stack
            )));
        }
        if cfg.gru_hidden < 0 {
            return Err(RlError::Config(format!(
                "policy.gru_hidden must be 0 (feed-forward) or a positive width, got {}",
                cfg.gru_hidden
            )));
        }
        let (encoder, encoder_dim) = Encoder::new(p / "encoder", obs, cfg)?;
        if encoder_dim <= 0 {
            return Err(RlError::UnsupportedObservation(
                "the observation has no elements".into(),
            ));
        }
        let (memory, latent_dim) = if cfg.gru_hidden > 0 {
            (
                Some(Gru::new(p / "memory", encoder_dim, cfg.gru_hidden)),
                cfg.gru_hidden + encoder_dim,
            )
        } else {
            (None, encoder_dim)
        };
        let (out_dim, log_std) = match kind {
            ActionKind::Discrete(n) => (n, None),
            ActionKind::Continuous(d) => (
                d,
                Some((p / "actor").var("log_std", &[d], nn::Init::Const(cfg.log_std_init))),
            ),
        };
        Ok(Policy {
            encoder,
            memory,
            frame_stack: cfg.frame_stack,
            frame_row: (obs.f32_len as i64, obs.u8_len as i64),
            actor: Head::new(p / "actor", latent_dim, &cfg.head_hidden, out_dim, 0.01),
            critic: Head::new(p / "critic", latent_dim, &cfg.head_hidden, 1, 1.0),
            log_std,
            kind,
            latent_dim,
            compute: match cfg
                .precision
                .resolve(p.device(), obs.parts.iter().any(|part| part.dtype == ObsDtype::U8))
            {
                Precision::Bf16 => Some(Kind::BFloat16),
                _ => None,
            },
        })
    }

    /// Discrete or continuous, with its size.
    pub fn action_kind(&self) -> ActionKind {
        self.kind
    }

    /// Width of what the heads read: the encoder's latent (128 for stereo + LiDAR), after
    /// the GRU's state when the policy is recurrent.
    pub fn latent_dim(&self) -> i64 {
        self.latent_dim
    }

    /// The Gaussian head's log σ (`[dim]`), for continuous actions.
    pub fn log_std(&self) -> Option<&Tensor> {
        self.log_std.as_ref()
    }

    /// Width of the recurrent state when the policy is recurrent (`gru_hidden`).
    pub fn recurrent_dim(&self) -> Option<i64> {
        self.memory.as_ref().map(|m| m.hidden)
    }

    /// Frames per observation the network takes ([`PolicyConfig::frame_stack`]).
    pub fn frame_stack(&self) -> usize {
        self.frame_stack
    }

    /// The encoder's latent for `obs`, rows of a stack of `frame_stack` frames; rows of one
    /// frame are stacked as an episode's first frame is (repeated).
    fn encode(&self, obs: &ObsTensors) -> Tensor {
        let single = obs.f32.size()[1] == self.frame_row.0 && obs.u8.size()[1] == self.frame_row.1;
        if self.frame_stack > 1 && single {
            self.encoder
                .forward(&obs.repeat_frames(self.frame_stack as i64), self.compute)
        } else {
            self.encoder.forward(obs, self.compute)
        }
    }

    /// Distribution parameters and values for a batch of independent observations (rows of
    /// one frame, or of `frame_stack` frames oldest first). A recurrent policy sees each as
    /// the first of its episode (a zero state): use [`Policy::forward_sequence`] to give it
    /// its memory.
    pub fn forward(&self, obs: &ObsTensors) -> PolicyOutput {
        match self.recurrent_dim() {
            None => self.heads(&self.encode(obs)),
            Some(h) => {
                let state = Tensor::zeros([obs.len(), h], (Kind::Float, self.device()));
                let starts = Tensor::ones([obs.len()], (Kind::Float, self.device()));
                self.forward_sequence(obs, &state, &starts, 1).0
            }
        }
    }

    /// Outputs for `steps` consecutive steps of `E` envs, rows time-major (`t·E + e`), from
    /// the recurrent state `state` `[E, gru_hidden]` before the first step, and the state
    /// after the last. `starts` `[steps·E]` is 1.0 where a row begins an episode: the state
    /// is zeroed there first. The encoder (almost all of the compute) runs once over all
    /// rows; only the GRU steps through time, and the heads read each row's GRU state beside
    /// its encoder latent. A feed-forward policy ignores `state` and `starts` and gives
    /// `state` back.
    pub fn forward_sequence(
        &self,
        obs: &ObsTensors,
        state: &Tensor,
        starts: &Tensor,
        steps: i64,
    ) -> (PolicyOutput, Tensor) {
        let z = self.encode(obs);
        let Some(gru) = &self.memory else {
            return (self.heads(&z), state.shallow_clone());
        };
        let envs = obs.len() / steps.max(1);
        let z_steps = z.to_kind(Kind::Float).view([steps, envs, -1]);
        let keep = (starts.to_kind(Kind::Float) * -1.0 + 1.0).view([steps, envs, 1]);
        let mut h = state.shallow_clone();
        let mut outs = Vec::with_capacity(steps as usize);
        for t in 0..steps {
            h = gru.step(&z_steps.get(t), &(h * keep.get(t)));
            outs.push(h.shallow_clone());
        }
        let memory = to_compute(Tensor::cat(&outs, 0), self.compute);
        let latent = z.to_kind(memory.kind());
        let out = self.heads(&Tensor::cat(&[memory, latent], 1));
        (out, h)
    }

    fn heads(&self, z: &Tensor) -> PolicyOutput {
        PolicyOutput {
            dist: self.actor.forward(z, self.compute),
            value: self.critic.forward(z, self.compute).squeeze_dim(-1),
        }
    }

    fn device(&self) -> tch::Device {
        self.actor.device()
    }

    /// State values `[B]` of independent observations (see [`Policy::forward`]).
    pub fn value(&self, obs: &ObsTensors) -> Tensor {
        match self.memory {
            None => {
                let z = self.encode(obs);
                self.critic.forward(&z, self.compute).squeeze_dim(-1)
            }
            Some(_) => self.forward(obs).value,
        }
    }

    /// Log-probabilities `[B]` of `actions` (i64 `[B]` or f32 `[B, dim]`), entropies `[B]`
    /// and values `[B]`, with gradients: what the PPO update needs.
    pub fn evaluate_actions(&self, obs: &ObsTensors, actions: &Tensor) -> (Tensor, Tensor, Tensor) {
        let out = self.forward(obs);
        let (logp, entropy) = self.log_prob_entropy(&out.dist, actions);
        (logp, entropy, out.value)
    }

    /// Log-probabilities and entropies of `actions` under distribution parameters `dist`.
    pub fn log_prob_entropy(&self, dist: &Tensor, actions: &Tensor) -> (Tensor, Tensor) {
        match (&self.kind, &self.log_std) {
            (ActionKind::Discrete(_), _) => {
                let logp_all = dist.log_softmax(-1, Kind::Float);
                let logp = logp_all.gather(1, &actions.unsqueeze(-1), false).squeeze_dim(-1);
                let entropy = -(logp_all.exp() * &logp_all).sum_dim_intlist(-1, false, Kind::Float);
                (logp, entropy)
            }
            (ActionKind::Continuous(d), Some(log_std)) => {
                let z = (actions - dist) * (-log_std).exp();
                let half_log_2pi = 0.5 * (2.0 * std::f64::consts::PI).ln();
                let logp = (z.square() * -0.5 - log_std - half_log_2pi).sum_dim_intlist(-1, false, Kind::Float);
                let entropy =
                    (log_std.sum(Kind::Float) + (*d as f64) * (0.5 + half_log_2pi)).expand([dist.size()[0]], false);
                (logp, entropy)
            }
            (ActionKind::Continuous(_), None) => unreachable!("continuous policies always have log_std"),
        }
    }

    /// `(name, shape)` of every variable in `vs`, sorted: the checkpoint layout.
    pub fn layout(vs: &nn::VarStore) -> Vec<(String, Vec<i64>)> {
        let mut v: Vec<(String, Vec<i64>)> = vs.variables().into_iter().map(|(k, t)| (k, t.size())).collect();
        v.sort();
        v
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn deepracer_spec(stereo: bool, front: bool, lidar: bool) -> ObsSpec {
        let mut parts = Vec::new();
        if lidar {
            parts.push(("LIDAR", ObsDtype::F32, vec![64], 0.15, 12.0));
        }
        if stereo {
            parts.push(("STEREO_CAMERAS", ObsDtype::U8, vec![2, 120, 160], 0.0, 255.0));
        }
        if front {
            parts.push(("FRONT_FACING_CAMERA", ObsDtype::U8, vec![1, 120, 160], 0.0, 255.0));
        }
        ObsSpec::new(&parts)
    }

    #[test]
    fn paper_network_layout_and_shapes() {
        let vs = nn::VarStore::new(tch::Device::Cpu);
        let spec = deepracer_spec(true, false, true);
        let pol = Policy::new(
            &vs.root(),
            &spec,
            &ActionSpec::Discrete { n: 5 },
            &PolicyConfig::default(),
        )
        .unwrap();
        assert_eq!(pol.latent_dim(), 128);
        let layout = Policy::layout(&vs);
        let get = |k: &str| layout.iter().find(|(n, _)| n == k).map(|(_, s)| s.clone());
        assert_eq!(get("encoder.stereo.proj.weight"), Some(vec![96, 11264]));
        assert_eq!(get("encoder.lidar.proj.weight"), Some(vec![32, 448]));
        assert_eq!(get("encoder.stereo.fuse.weight"), Some(vec![64, 64, 3, 3]));
        assert_eq!(get("encoder.stereo.left.conv1.weight"), Some(vec![16, 1, 8, 8]));
        assert_eq!(get("actor.hidden.0.weight"), Some(vec![128, 128]));
        assert_eq!(get("actor.out.weight"), Some(vec![5, 128]));
        assert_eq!(get("critic.out.weight"), Some(vec![1, 128]));
        let names: Vec<&str> = layout.iter().map(|(n, _)| n.as_str()).collect();
        let expected = [
            "actor.hidden.0.bias",
            "actor.hidden.0.weight",
            "actor.out.bias",
            "actor.out.weight",
            "critic.hidden.0.bias",
            "critic.hidden.0.weight",
            "critic.out.bias",
            "critic.out.weight",
            "encoder.lidar.conv1.bias",
            "encoder.lidar.conv1.weight",
            "encoder.lidar.conv2.bias",
            "encoder.lidar.conv2.weight",
            "encoder.lidar.proj.bias",
            "encoder.lidar.proj.weight",
            "encoder.stereo.fuse.bias",
            "encoder.stereo.fuse.weight",
            "encoder.stereo.left.conv1.bias",
            "encoder.stereo.left.conv1.weight",
            "encoder.stereo.left.conv2.bias",
            "encoder.stereo.left.conv2.weight",
            "encoder.stereo.proj.bias",
            "encoder.stereo.proj.weight",
            "encoder.stereo.right.conv1.bias",
            "encoder.stereo.right.conv1.weight",
            "encoder.stereo.right.conv2.bias",
            "encoder.stereo.right.conv2.weight",
        ];
        assert_eq!(names, expected, "checkpoint key layout changed");
        let obs = ObsTensors {
            f32: Tensor::ones([3, 64], (Kind::Float, tch::Device::Cpu)),
            u8: Tensor::full([3, 2 * 120 * 160], 255, (Kind::Uint8, tch::Device::Cpu)),
        };
        let out = pol.forward(&obs);
        assert_eq!(out.dist.size(), vec![3, 5]);
        assert_eq!(out.value.size(), vec![3]);
        // Actor output gain 0.01 keeps the initial policy near uniform.
        let p = out.dist.softmax(-1, Kind::Float);
        assert!((p.max().double_value(&[]) - 0.2).abs() < 0.05);
        // Biases start at 0.
        assert_eq!(
            vs.variables()["actor.out.bias"]
                .abs()
                .sum(Kind::Float)
                .double_value(&[]),
            0.0
        );
    }

    #[test]
    fn camera_input_is_each_eye_over_255_in_the_first_convs_layout() {
        // One eye of a stereo batch `[B, frames, 2, H, W]` is a strided view: its
        // conversion must give the values the whole pair's `to_kind / 255` gave, bit for
        // bit, and channels-last strides when the conv runs so (they pick oneDNN's kernel).
        let pair = Tensor::randint(256, [4, 3, 2, 5, 6], (Kind::Uint8, tch::Device::Cpu));
        let reference = pair.to_kind(Kind::Float) / 255.0;
        for eye in 0..2 {
            let view = pair.select(2, eye);
            let want = reference.select(2, eye);
            for channels_last in [false, true] {
                let x = scaled_image(&view, channels_last, None);
                assert!(x.equal(&want), "eye {eye}, channels_last {channels_last}");
                let (c_stride, w_stride) = (x.stride()[1], x.stride()[3]);
                if channels_last {
                    assert_eq!((c_stride, w_stride), (1, 3), "NHWC strides: {:?}", x.stride());
                } else {
                    assert!(x.is_contiguous(), "{:?}", x.stride());
                }
            }
        }
        // In bf16, straight from u8: every grey level as the float quotient rounded to bf16.
        let levels = Tensor::arange(256, (Kind::Uint8, tch::Device::Cpu)).view([1, 1, 1, 256]);
        let bf16 = scaled_image(&levels.expand([32, 1, 2, 256], false), true, Some(Kind::BFloat16));
        let want = (levels.to_kind(Kind::Float) / 255.0).to_kind(Kind::BFloat16);
        assert_eq!(bf16.kind(), Kind::BFloat16);
        assert!(bf16.equal(&want.expand([32, 1, 2, 256], false)));
    }

    /// Channels-last and plain convolutions are the same function of the same parameters:
    /// outputs and every gradient agree to float summation order (relative 1e-4; seen: 1.7e-6
    /// here, at most 2.3e-6 over seeds 1–5 at batch 6), on the stereo pair and on the
    /// front camera's branch, at the smallest batch that runs channels-last. Seeded: with
    /// unlucky weights a ReLU input within rounding of 0 flips and moves one bias gradient
    /// by more (once 7e-3, unseeded).
    #[test]
    fn conv_layouts_agree() {
        for (stereo, front) in [(true, false), (false, true)] {
            let spec = deepracer_spec(stereo, front, true);
            let build = |layout| {
                let vs = nn::VarStore::new(tch::Device::Cpu);
                let cfg = PolicyConfig {
                    conv_layout: layout,
                    precision: Precision::Fp32,
                    ..PolicyConfig::default()
                };
                let pol = Policy::new(&vs.root(), &spec, &ActionSpec::Discrete { n: 5 }, &cfg).unwrap();
                (vs, pol)
            };
            tch::manual_seed(7);
            let (vs_cl, cl) = build(ConvLayout::ChannelsLast);
            let (mut vs_plain, plain) = build(ConvLayout::Plain);
            vs_plain.copy(&vs_cl).unwrap();
            let obs = ObsTensors {
                f32: Tensor::rand([CHANNELS_LAST_MIN_BATCH, 64], (Kind::Float, tch::Device::Cpu)),
                u8: Tensor::randint(
                    256,
                    [CHANNELS_LAST_MIN_BATCH, spec.u8_len as i64],
                    (Kind::Uint8, tch::Device::Cpu),
                ),
            };
            let rel = |a: &Tensor, b: &Tensor| {
                let scale = b.abs().max().double_value(&[]).max(1e-12);
                (a - b).abs().max().double_value(&[]) / scale
            };
            let (o_cl, o_plain) = (cl.forward(&obs), plain.forward(&obs));
            assert!(rel(&o_cl.dist, &o_plain.dist) < 1e-4);
            assert!(rel(&o_cl.value, &o_plain.value) < 1e-4);
            // A loss that reaches every parameter: the value plus the log-softmax of action 1.
            let loss = |o: PolicyOutput| {
                o.value.sum(Kind::Float) + o.dist.log_softmax(-1, Kind::Float).select(1, 1).sum(Kind::Float)
            };
            loss(o_cl).backward();
            loss(o_plain).backward();
            let (g_cl, g_plain) = (vs_cl.variables(), vs_plain.variables());
            let mut checked = 0;
            for (name, p) in &g_cl {
                let (a, b) = (p.grad(), g_plain[name].grad());
                assert!(a.defined() && b.defined(), "{name} has no gradient");
                assert!(
                    b.abs().max().double_value(&[]) > 0.0,
                    "{name}: zero gradient tests nothing"
                );
                let r = rel(&a, &b);
                assert!(r < 1e-4, "{name}: layouts differ by {r:e}");
                checked += 1;
            }
            assert_eq!(checked, g_plain.len());
        }
    }

    #[test]
    fn sensor_subsets_and_mlp() {
        for (s, f, l, latent) in [
            (true, false, false, 96),
            (false, false, true, 32),
            (false, true, true, 128),
        ] {
            let vs = nn::VarStore::new(tch::Device::Cpu);
            let spec = deepracer_spec(s, f, l);
            let pol = Policy::new(
                &vs.root(),
                &spec,
                &ActionSpec::Discrete { n: 3 },
                &PolicyConfig::default(),
            )
            .unwrap();
            assert_eq!(pol.latent_dim(), latent);
            let obs = ObsTensors {
                f32: Tensor::zeros([2, spec.f32_len as i64], (Kind::Float, tch::Device::Cpu)),
                u8: Tensor::zeros([2, spec.u8_len as i64], (Kind::Uint8, tch::Device::Cpu)),
            };
            assert_eq!(pol.forward(&obs).dist.size(), vec![2, 3]);
        }
        let vs = nn::VarStore::new(tch::Device::Cpu);
        let spec = ObsSpec::new(&[("state", ObsDtype::F32, vec![4], -1.0, 1.0)]);
        let act = ActionSpec::Continuous {
            low: vec![-1.0; 2],
            high: vec![1.0; 2],
        };
        let pol = Policy::new(&vs.root(), &spec, &act, &PolicyConfig::default()).unwrap();
        assert_eq!(pol.latent_dim(), 64);
        let ls = Vec::<f32>::try_from(pol.log_std().unwrap()).unwrap();
        assert_eq!(ls, vec![-0.5, -0.5]);
        let bad = ObsSpec::new(&[("PIXELS", ObsDtype::U8, vec![3, 8, 8], 0.0, 255.0)]);
        assert!(matches!(
            Policy::new(&(vs.root() / "x"), &bad, &act, &PolicyConfig::default()),
            Err(RlError::UnsupportedObservation(_))
        ));
    }

    #[test]
    fn gaussian_log_prob_and_entropy() {
        let vs = nn::VarStore::new(tch::Device::Cpu);
        let spec = ObsSpec::new(&[("state", ObsDtype::F32, vec![1], -1.0, 1.0)]);
        let act = ActionSpec::Continuous {
            low: vec![-1.0],
            high: vec![1.0],
        };
        let pol = Policy::new(&vs.root(), &spec, &act, &PolicyConfig::default()).unwrap();
        let mean = Tensor::from_slice(&[0.0f32]).view([1, 1]);
        let a = Tensor::from_slice(&[1.0f32]).view([1, 1]);
        let (lp, ent) = pol.log_prob_entropy(&mean, &a);
        let s = (-0.5f64).exp();
        let want = -0.5 * (1.0 / s).powi(2) - (-0.5) - 0.5 * (2.0 * std::f64::consts::PI).ln();
        assert!((lp.double_value(&[0]) - want).abs() < 1e-5);
        let want_ent = 0.5 + 0.5 * (2.0 * std::f64::consts::PI).ln() - 0.5;
        assert!((ent.double_value(&[0]) - want_ent).abs() < 1e-5);
    }
}
