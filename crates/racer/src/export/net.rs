//! A checkpoint's actor network as plain data: the layers, their sizes and fp32 weights, read
//! from the checkpoint JSON and its safetensors file (no libtorch). Both exporters
//! (`tf`, `onnx`) write this, so the two files compute the same function.
//!
//! The network is racer-rl's `Policy` (see `racer_rl::policy`): per camera, one CNN per
//! stereo eye (or one for the front camera's grey image), a fuse conv, a projection; a 1-D CNN and a
//! projection for LiDAR; the latents concatenated; the actor head (tanh hidden layers, a
//! linear output). The critic is not exported: the car only acts.

use anyhow::{anyhow, bail, Context};
use racer_rl::checkpoint::CheckpointMeta;
use racer_rl::policy::{ConvSpec, FRONT_CAMERA_CHANNELS};
use racer_sim::camera::RGB_FRONT_CAMERA_HINT;
use racer_sim::{ActionSpec, ObsDtype};
use std::path::Path;

/// A convolution's weights in PyTorch layout: `w` is `[out, in, k]` (1-D) or
/// `[out, in, k, k]` (2-D), row-major.
#[derive(Debug, Clone)]
pub struct Conv {
    pub w: Vec<f32>,
    pub b: Vec<f32>,
    pub out_ch: usize,
    pub in_ch: usize,
    pub kernel: usize,
    pub stride: usize,
}

/// A dense layer in PyTorch layout: `w` is `[out, in]`, row-major.
#[derive(Debug, Clone)]
pub struct Dense {
    pub w: Vec<f32>,
    pub b: Vec<f32>,
    pub out: usize,
    pub inp: usize,
}

/// One camera's branch.
#[derive(Debug, Clone)]
pub struct Camera {
    /// `STEREO_CAMERAS` (two greyscale eyes) or `FRONT_FACING_CAMERA` (one greyscale image).
    pub sensor: String,
    pub channels: usize,
    pub height: usize,
    pub width: usize,
    /// Per stereo eye (`left`, `right`), or the front camera's one CNN (`grey`): `[conv1, conv2]`.
    pub eyes: Vec<[Conv; 2]>,
    pub fuse: Conv,
    pub proj: Dense,
}

#[derive(Debug, Clone)]
pub struct Lidar {
    pub sensor: String,
    pub beams: usize,
    pub conv1: Conv,
    pub conv2: Conv,
    pub proj: Dense,
}

/// What the actor's output means.
#[derive(Debug, Clone, PartialEq)]
pub enum Head {
    /// Logits over `n` actions: exported as their softmax (action probabilities).
    Discrete(usize),
    /// The Gaussian's mean in [-1, 1]-scaled action units, one per action dimension.
    Continuous(usize),
}

/// The actor network of a checkpoint.
#[derive(Debug, Clone)]
pub struct PolicyNet {
    /// In the latent's concatenation order (the observation spec's, cameras before LiDAR).
    pub cameras: Vec<Camera>,
    pub lidar: Option<Lidar>,
    pub hidden: Vec<Dense>,
    pub out: Dense,
    pub head: Head,
}

/// The weights of a safetensors file by name.
struct Weights {
    bytes: Vec<u8>,
    file: String,
}

impl Weights {
    fn get(&self, name: &str, shape: &[usize]) -> anyhow::Result<Vec<f32>> {
        let st = safetensors::SafeTensors::deserialize(&self.bytes)
            .map_err(|e| anyhow!("{}: not a safetensors file ({e})", self.file))?;
        let t = st
            .tensor(name)
            .map_err(|_| anyhow!("{}: no tensor `{name}`", self.file))?;
        if t.dtype() != safetensors::Dtype::F32 || t.shape() != shape {
            bail!(
                "{}: `{name}` is {:?} {:?}; expected F32 {shape:?}",
                self.file,
                t.dtype(),
                t.shape()
            );
        }
        Ok(t.data()
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect())
    }

    fn conv(&self, prefix: &str, in_ch: usize, spec: &ConvSpec, two_d: bool) -> anyhow::Result<Conv> {
        let (o, k) = (spec.out_channels as usize, spec.kernel as usize);
        let shape: Vec<usize> = if two_d { vec![o, in_ch, k, k] } else { vec![o, in_ch, k] };
        Ok(Conv {
            w: self.get(&format!("{prefix}.weight"), &shape)?,
            b: self.get(&format!("{prefix}.bias"), &[o])?,
            out_ch: o,
            in_ch,
            kernel: k,
            stride: spec.stride as usize,
        })
    }

    fn dense(&self, prefix: &str, inp: usize, out: usize) -> anyhow::Result<Dense> {
        Ok(Dense {
            w: self.get(&format!("{prefix}.weight"), &[out, inp])?,
            b: self.get(&format!("{prefix}.bias"), &[out])?,
            out,
            inp,
        })
    }
}

fn out_len(n: usize, c: &ConvSpec) -> usize {
    c.out_len(n as i64).max(0) as usize
}

impl PolicyNet {
    /// Reads the checkpoint JSON `json` and its weight file.
    pub fn load(json: &Path) -> anyhow::Result<(PolicyNet, CheckpointMeta)> {
        let meta = racer_rl::checkpoint::read_meta(json)?;
        let file = json.with_file_name(&meta.weights);
        let weights = Weights {
            bytes: std::fs::read(&file).with_context(|| format!("reading {}", file.display()))?,
            file: file.display().to_string(),
        };
        let cfg = &meta.config.policy;
        if cfg.frame_stack > 1 {
            bail!(
                "{}: a frame-stacking policy (policy.frame_stack = {}) cannot be exported: the car \
                 feeds its model one frame per sensor, as model_metadata.json describes it",
                json.display(),
                cfg.frame_stack
            );
        }
        if cfg.gru_hidden > 0 {
            bail!(
                "{}: a recurrent policy (policy.gru_hidden = {}) cannot be exported: the car's \
                 inference runs one frame at a time through a feed-forward graph and keeps no memory",
                json.display(),
                cfg.gru_hidden
            );
        }
        let mut cameras = Vec::new();
        let mut lidar = None;
        let mut latent = 0;
        for part in &meta.observation_spec.parts {
            match (part.name.as_str(), part.dtype) {
                (name @ ("STEREO_CAMERAS" | "FRONT_FACING_CAMERA"), ObsDtype::U8) => {
                    let stereo = name == "STEREO_CAMERAS";
                    let &[c, h, w] = part.shape.as_slice() else {
                        bail!(
                            "{}: `{name}` has shape {:?}; expected [channels, height, width]",
                            json.display(),
                            part.shape
                        );
                    };
                    let want = if stereo { 2 } else { FRONT_CAMERA_CHANNELS };
                    if c != want {
                        bail!(
                            "{}: `{name}` has shape {:?} ({c} channels); expected [{want}, height, width]{}",
                            json.display(),
                            part.shape,
                            if stereo {
                                String::new()
                            } else {
                                format!(": {RGB_FRONT_CAMERA_HINT}")
                            }
                        );
                    }
                    let base = if stereo { "encoder.stereo" } else { "encoder.front" };
                    let eye_names: &[&str] = if stereo { &["left", "right"] } else { &["grey"] };
                    // Each eye (and the front camera) is one grey channel per frame.
                    let eye_in = 1;
                    let mut eyes = Vec::new();
                    for e in eye_names {
                        eyes.push([
                            weights.conv(&format!("{base}.{e}.conv1"), eye_in, &cfg.camera_conv1, true)?,
                            weights.conv(
                                &format!("{base}.{e}.conv2"),
                                cfg.camera_conv1.out_channels as usize,
                                &cfg.camera_conv2,
                                true,
                            )?,
                        ]);
                    }
                    let fuse_in = cfg.camera_conv2.out_channels as usize * eyes.len();
                    let fuse = weights.conv(&format!("{base}.fuse"), fuse_in, &cfg.camera_fuse_conv, true)?;
                    let (mut oh, mut ow) = (h, w);
                    for conv in [&cfg.camera_conv1, &cfg.camera_conv2, &cfg.camera_fuse_conv] {
                        oh = out_len(oh, conv);
                        ow = out_len(ow, conv);
                    }
                    let flat = cfg.camera_fuse_conv.out_channels as usize * oh * ow;
                    let proj = weights.dense(&format!("{base}.proj"), flat, cfg.camera_latent as usize)?;
                    latent += proj.out;
                    cameras.push(Camera {
                        sensor: name.to_string(),
                        channels: c,
                        height: h,
                        width: w,
                        eyes,
                        fuse,
                        proj,
                    });
                }
                ("LIDAR", ObsDtype::F32) => {
                    let &[n] = part.shape.as_slice() else {
                        bail!(
                            "{}: `LIDAR` has shape {:?}; expected [beams]",
                            json.display(),
                            part.shape
                        );
                    };
                    let conv1 = weights.conv("encoder.lidar.conv1", 1, &cfg.lidar_conv1, false)?;
                    let conv2 = weights.conv(
                        "encoder.lidar.conv2",
                        cfg.lidar_conv1.out_channels as usize,
                        &cfg.lidar_conv2,
                        false,
                    )?;
                    let l = out_len(out_len(n, &cfg.lidar_conv1), &cfg.lidar_conv2);
                    let proj = weights.dense(
                        "encoder.lidar.proj",
                        cfg.lidar_conv2.out_channels as usize * l,
                        cfg.lidar_latent as usize,
                    )?;
                    latent += proj.out;
                    lidar = Some(Lidar {
                        sensor: "LIDAR".into(),
                        beams: n,
                        conv1,
                        conv2,
                        proj,
                    });
                }
                (other, _) => bail!(
                    "{}: the observation part `{other}` is not a DeepRacer sensor the car has \
                     (STEREO_CAMERAS, FRONT_FACING_CAMERA, LIDAR); such a model cannot be exported",
                    json.display()
                ),
            }
        }
        let head = match &meta.action_spec {
            ActionSpec::Discrete { n } => Head::Discrete(*n),
            ActionSpec::Continuous { low, .. } => Head::Continuous(low.len()),
        };
        let out_dim = match head {
            Head::Discrete(n) | Head::Continuous(n) => n,
        };
        let mut hidden = Vec::new();
        let mut dim = latent;
        for (k, &h) in cfg.head_hidden.iter().enumerate() {
            hidden.push(weights.dense(&format!("actor.hidden.{k}"), dim, h as usize)?);
            dim = h as usize;
        }
        let out = weights.dense("actor.out", dim, out_dim)?;
        Ok((
            PolicyNet {
                cameras,
                lidar,
                hidden,
                out,
                head,
            },
            meta,
        ))
    }

    /// The sensors the graph takes, in input order.
    pub fn inputs(&self) -> Vec<(&str, Vec<usize>)> {
        let mut v: Vec<(&str, Vec<usize>)> = self
            .cameras
            .iter()
            .map(|c| (c.sensor.as_str(), vec![1, c.height, c.width, c.channels]))
            .collect();
        if let Some(l) = &self.lidar {
            v.push((l.sensor.as_str(), vec![1, l.beams]));
        }
        v
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use racer_rl::{DeviceChoice, Trainer, TrainerConfig};
    use racer_sim::ObsSpec;

    fn front(channels: usize) -> ObsSpec {
        ObsSpec::new(&[("FRONT_FACING_CAMERA", ObsDtype::U8, vec![channels, 40, 60], 0.0, 255.0)])
    }

    /// A front-camera checkpoint exports with the car's one grey channel as its input (NHWC,
    /// `[1, H, W, 1]`), and one of racer's former RGB front camera is refused, naming why.
    #[test]
    fn front_camera_exports_one_grey_channel() {
        let dir = std::env::temp_dir().join(format!("racer-export-front-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let cfg = TrainerConfig {
            device: DeviceChoice::Cpu,
            ..TrainerConfig::default()
        };
        let t = Trainer::new(cfg, &front(1), &ActionSpec::Discrete { n: 3 }).unwrap();
        let json = t.save_checkpoint(&dir, "ckpt", None).unwrap();
        let (net, _) = PolicyNet::load(&json).unwrap();
        assert_eq!(net.inputs(), vec![("FRONT_FACING_CAMERA", vec![1, 40, 60, 1])]);
        let cam = &net.cameras[0];
        assert_eq!((cam.channels, cam.eyes.len(), cam.eyes[0][0].in_ch), (1, 1, 1));

        let mut meta = racer_rl::checkpoint::read_meta(&json).unwrap();
        meta.observation_spec = front(3);
        let old = dir.join("old.json");
        std::fs::write(&old, serde_json::to_string(&meta).unwrap()).unwrap();
        let e = PolicyNet::load(&old).unwrap_err().to_string();
        assert!(
            e.contains("old.json") && e.contains("[3, 40, 60]") && e.contains("former 3-channel RGB"),
            "{e}"
        );
        let _ = std::fs::remove_dir_all(dir);
    }
}
