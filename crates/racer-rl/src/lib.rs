//! racer-rl: the PPO learner of racer (paper §3, Algorithm 1, Table 3).
//!
//! The learner talks to environments only through [`racer_sim::VectorEnv`]. One
//! iteration, in the paper's order ([`Trainer::train_iteration`]): collect a fixed-length
//! rollout from N envs ([`rollout`]), bootstrap truncations and compute GAE ([`gae`]), run
//! `epochs` of shuffled minibatch updates with the clipped surrogate, clipped value loss and
//! entropy bonus ([`ppo`]), and report SB3/CleanRL-named metrics ([`metrics`]).
//!
//! - [`policy`]: the paper's stereo-CNN + LiDAR encoder (or an MLP for vector observations)
//!   and separate actor/critic heads, built from a `tch::nn::Path` so layer names are the
//!   checkpoint keys; optionally a GRU (`gru_hidden`) and a frame stack (`frame_stack`).
//! - [`frames`]: frame stacks gathered by index, from a ring when acting and from the
//!   rollout's single frames when training.
//! - [`checkpoint`]: safetensors weights + a JSON description, resume and warm-start.
//! - [`envs`]: CartPole-v1 (gymnasium's dynamics), a 1-D continuous task and a cue-recall
//!   memory task, for smoke tests.
//!
//! libtorch comes from `scripts/setup-libtorch.sh` (see `.cargo/config.toml`).

pub mod act;
pub mod adam;
pub mod bench;
pub mod checkpoint;
pub mod config;
pub mod device;
pub mod envs;
pub mod error;
pub mod eval;
pub mod fault;
pub mod files;
pub mod frames;
pub mod gae;
pub mod loss;
pub mod metrics;
pub mod policy;
pub mod ppo;
pub mod reward_scale;
pub mod rollout;
pub mod run;
pub mod stats;
pub mod tensorboard;

pub use checkpoint::{CheckpointMeta, LoadMode, WarmStart};
pub use config::{PpoConfig, TrainerConfig};
pub use device::DeviceChoice;
pub use error::RlError;
pub use eval::{evaluate, EvalStats, PolicyDriver};
pub use metrics::MetricsLogger;
pub use policy::{Policy, PolicyConfig};
pub use ppo::Trainer;
pub use run::{run, IterationReport, RunOptions};
pub use stats::IterationStats;
