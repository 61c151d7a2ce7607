//! The vectorised environment interface: the one contract between environments and learners.
//!
//! It plays the role gymnasium's `VectorEnv` plays for Stable-Baselines3: spaces, a batched
//! `reset`, and a batched `step` that returns rewards, `terminated` and `truncated` apart, and
//! the final observation of every episode that ended (so a learner can bootstrap truncations).
//!
//! Conventions (fixed, documented once here):
//! - **Auto-reset is same-step** (gymnasium's `AutoresetMode.SAME_STEP`): when env `i` ends
//!   in a step, that step's `obs` row `i` is already the first observation of its next
//!   episode, and `final_obs` row `i` holds the last observation of the one that ended.
//! - **Observations are typed, not flattened**: a batch has one `f32` buffer and one `u8`
//!   buffer, each `num_envs` rows long; an [`ObsSpec`] says which named part lives where.
//!   Images stay `u8` (0–255) end to end; scaling to [0, 1] is the network's job.
//!   [`ObsSpec::flatten_row`] gives gymnasium's `FlattenObservation` vector when one is needed.
//! - **Buffers are owned by the env** and reused every step: `step` returns a borrow, so the
//!   hot loop allocates nothing.

use crate::car::Command;
use serde::{Deserialize, Serialize};

/// The element type of an observation part.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ObsDtype {
    U8,
    F32,
}

impl ObsDtype {
    /// `u8` or `f32`.
    pub fn as_str(self) -> &'static str {
        match self {
            ObsDtype::U8 => "u8",
            ObsDtype::F32 => "f32",
        }
    }
}

/// One named part of an observation (e.g. `LIDAR`, `STEREO_CAMERAS`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ObsPart {
    /// The DeepRacer sensor name (`LIDAR`, `STEREO_CAMERAS`, `FRONT_FACING_CAMERA`, …) or a
    /// plain name for other envs (`state` for CartPole).
    pub name: String,
    pub dtype: ObsDtype,
    /// Row-major shape of one env's part: `[64]`, `[2, 120, 160]` (channels, height, width).
    pub shape: Vec<usize>,
    /// Offset of this part inside one env's row of the buffer of its dtype.
    pub offset: usize,
    /// Bounds of the values, as in a gymnasium `Box`.
    pub low: f32,
    pub high: f32,
}

impl ObsPart {
    /// Number of elements in one env's part.
    pub fn len(&self) -> usize {
        self.shape.iter().product()
    }
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// The layout of one env's observation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ObsSpec {
    /// Parts in flattening order (for DeepRacer: `LIDAR` first, then the camera).
    pub parts: Vec<ObsPart>,
    /// Length of one env's row in the `f32` buffer.
    pub f32_len: usize,
    /// Length of one env's row in the `u8` buffer.
    pub u8_len: usize,
}

impl ObsSpec {
    /// Builds a spec from (name, dtype, shape, low, high), assigning offsets in order.
    pub fn new(parts: &[(&str, ObsDtype, Vec<usize>, f32, f32)]) -> Self {
        let mut f32_len = 0;
        let mut u8_len = 0;
        let parts = parts
            .iter()
            .map(|(name, dtype, shape, low, high)| {
                let len: usize = shape.iter().product();
                let slot = match dtype {
                    ObsDtype::F32 => &mut f32_len,
                    ObsDtype::U8 => &mut u8_len,
                };
                let offset = *slot;
                *slot += len;
                ObsPart {
                    name: name.to_string(),
                    dtype: *dtype,
                    shape: shape.clone(),
                    offset,
                    low: *low,
                    high: *high,
                }
            })
            .collect();
        ObsSpec { parts, f32_len, u8_len }
    }

    /// The part with this name.
    pub fn part(&self, name: &str) -> Option<&ObsPart> {
        self.parts.iter().find(|p| p.name == name)
    }

    /// True when `other` has the same parts (names, dtypes, shapes, offsets) in the same
    /// order; value bounds are not compared (they do not change a network's input).
    pub fn same_layout(&self, other: &ObsSpec) -> bool {
        self.layout_difference(other).is_none()
    }

    /// The first difference between this layout (e.g. a checkpoint's, "trained with") and
    /// `now` (an env's), in words that name the sensor and the size, or `None` when a network
    /// built for one reads the other correctly. This is the one check every place where a
    /// checkpoint meets an env goes through (training, resume, eval, video, the pipeline).
    pub fn layout_difference(&self, now: &ObsSpec) -> Option<String> {
        let same = self.f32_len == now.f32_len
            && self.u8_len == now.u8_len
            && self.parts.len() == now.parts.len()
            && self
                .parts
                .iter()
                .zip(&now.parts)
                .all(|(p, q)| p.name == q.name && p.dtype == q.dtype && p.shape == q.shape && p.offset == q.offset);
        if same {
            return None;
        }
        let names = |s: &ObsSpec| s.parts.iter().map(|p| p.name.as_str()).collect::<Vec<_>>().join(", ");
        for p in &self.parts {
            match now.part(&p.name) {
                None => {
                    return Some(format!(
                        "sensor {} (shape {:?}) was used in training but the env has no such sensor \
                         (trained with [{}], the env has [{}])",
                        p.name,
                        p.shape,
                        names(self),
                        names(now)
                    ))
                }
                Some(q) if q.shape != p.shape || q.dtype != p.dtype => {
                    return Some(format!(
                        "sensor {} is {} {:?} in training but {} {:?} in the env{}",
                        p.name,
                        p.dtype.as_str(),
                        p.shape,
                        q.dtype.as_str(),
                        q.shape,
                        if p.shape.len() == 3 && q.shape.len() == 3 {
                            format!(
                                " (channels × height × width: {}×{}×{} vs {}×{}×{}){}",
                                p.shape[0],
                                p.shape[1],
                                p.shape[2],
                                q.shape[0],
                                q.shape[1],
                                q.shape[2],
                                // racer rendered the front camera as RGB before it matched the
                                // car's one grey channel: name the likely cause.
                                if p.name == "FRONT_FACING_CAMERA" && p.shape[0] == 3 && q.shape[0] == 1 {
                                    format!("; {}", crate::camera::RGB_FRONT_CAMERA_HINT)
                                } else {
                                    String::new()
                                }
                            )
                        } else {
                            String::new()
                        }
                    ));
                }
                _ => {}
            }
        }
        for q in &now.parts {
            if self.part(&q.name).is_none() {
                return Some(format!(
                    "the env has sensor {} (shape {:?}) that training did not use (trained with [{}], \
                     the env has [{}])",
                    q.name,
                    q.shape,
                    names(self),
                    names(now)
                ));
            }
        }
        Some(format!(
            "the sensors are the same but in another order: [{}] in training, [{}] in the env",
            names(self),
            names(now)
        ))
    }

    /// Length of gymnasium's flattened vector (38 464 for stereo + LiDAR).
    pub fn flat_len(&self) -> usize {
        self.f32_len + self.u8_len
    }

    /// Appends env `row`'s observation to `out` as one `f32` vector, parts in spec order,
    /// each part row-major, `u8` values as 0–255 floats: gymnasium `FlattenObservation`.
    pub fn flatten_row(&self, batch: &ObsBatch, row: usize, out: &mut Vec<f32>) {
        let f = batch.f32_row(row);
        let u = batch.u8_row(row);
        for p in &self.parts {
            match p.dtype {
                ObsDtype::F32 => out.extend_from_slice(&f[p.offset..p.offset + p.len()]),
                ObsDtype::U8 => out.extend(u[p.offset..p.offset + p.len()].iter().map(|&v| v as f32)),
            }
        }
    }
}

/// A batch of observations, one row per env, in the layout of an [`ObsSpec`].
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ObsBatch {
    pub num_envs: usize,
    pub f32_len: usize,
    pub u8_len: usize,
    /// `num_envs × f32_len` values, row-major.
    pub f32_data: Vec<f32>,
    /// `num_envs × u8_len` values, row-major.
    pub u8_data: Vec<u8>,
}

impl ObsBatch {
    /// A zeroed batch for `num_envs` envs of this spec.
    pub fn zeros(spec: &ObsSpec, num_envs: usize) -> Self {
        ObsBatch {
            num_envs,
            f32_len: spec.f32_len,
            u8_len: spec.u8_len,
            f32_data: vec![0.0; num_envs * spec.f32_len],
            u8_data: vec![0; num_envs * spec.u8_len],
        }
    }
    pub fn f32_row(&self, i: usize) -> &[f32] {
        &self.f32_data[i * self.f32_len..(i + 1) * self.f32_len]
    }
    pub fn u8_row(&self, i: usize) -> &[u8] {
        &self.u8_data[i * self.u8_len..(i + 1) * self.u8_len]
    }
    pub fn f32_row_mut(&mut self, i: usize) -> &mut [f32] {
        &mut self.f32_data[i * self.f32_len..(i + 1) * self.f32_len]
    }
    pub fn u8_row_mut(&mut self, i: usize) -> &mut [u8] {
        &mut self.u8_data[i * self.u8_len..(i + 1) * self.u8_len]
    }
    /// Row `i` of both buffers at once (to write a whole observation).
    pub fn rows_mut(&mut self, i: usize) -> (&mut [f32], &mut [u8]) {
        (
            &mut self.f32_data[i * self.f32_len..(i + 1) * self.f32_len],
            &mut self.u8_data[i * self.u8_len..(i + 1) * self.u8_len],
        )
    }
    /// Copies row `j` of `other` into row `i` of `self`.
    pub fn copy_row_from(&mut self, i: usize, other: &ObsBatch, j: usize) {
        self.f32_row_mut(i).copy_from_slice(other.f32_row(j));
        self.u8_row_mut(i).copy_from_slice(other.u8_row(j));
    }
}

/// The action space of every env in a vector.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "lowercase")]
pub enum ActionSpec {
    /// `Discrete(n)`: one `i64` index per env.
    Discrete { n: usize },
    /// `Box(low, high, (dim,))`: `dim` `f32` values per env. Environments clip to the bounds;
    /// a learner samples unclipped and keeps the unclipped log-probability.
    Continuous { low: Vec<f32>, high: Vec<f32> },
}

impl ActionSpec {
    /// Values per env in an action batch (1 for discrete).
    pub fn dim(&self) -> usize {
        match self {
            ActionSpec::Discrete { .. } => 1,
            ActionSpec::Continuous { low, .. } => low.len(),
        }
    }
}

/// One step's actions for every env.
#[derive(Debug, Clone, Copy)]
pub enum Actions<'a> {
    /// One index per env.
    Discrete(&'a [i64]),
    /// `num_envs × dim` values, row-major.
    Continuous(&'a [f32]),
    /// One command per env in degrees and m/s, outside any action space: a scripted driver
    /// (pure pursuit) drives the racing env with these. Other envs refuse them.
    Commands(&'a [Command]),
}

/// Summary of one finished episode, reported in the step it ended.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeSummary {
    pub env_index: usize,
    /// Sum of rewards (gymnasium `RecordEpisodeStatistics` `r`).
    pub episode_return: f64,
    /// Steps taken (`l`).
    pub length: u64,
    /// Whether it ended by termination (else truncation).
    pub terminated: bool,
    /// Env-specific scalars under stable names, e.g. `progress`, `crashed`, `off_track`,
    /// `completed`, `lap_time` for the racing env. Learners log their means.
    pub metrics: Vec<(&'static str, f64)>,
}

/// Why a step could not be taken. The env's state is unchanged when this is returned,
/// except after [`EnvError::Reward`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EnvError {
    #[error("env {env}: {reason}")]
    InvalidAction { env: usize, reason: String },
    #[error("action batch has {got} values; expected {expected} ({num_envs} envs × {dim})")]
    ActionBatchSize {
        got: usize,
        expected: usize,
        num_envs: usize,
        dim: usize,
    },
    #[error("{0} actions given to an env with a {1} action space")]
    WrongActionKind(&'static str, &'static str),
    /// A user reward function failed (the exception: the env's state is undefined, and it
    /// must not be stepped again).
    #[error(transparent)]
    Reward(#[from] Box<crate::reward::RewardFailure>),
}

/// What one batched step returns. All vectors have `num_envs` entries.
#[derive(Debug, Clone, Default)]
pub struct StepBatch {
    /// Next observations (already reset for envs that ended: same-step auto-reset).
    pub obs: ObsBatch,
    pub rewards: Vec<f32>,
    /// The episode reached a terminal state of the MDP (no bootstrap).
    pub terminated: Vec<bool>,
    /// The episode was cut short for a reason outside the MDP (bootstrap from `final_obs`).
    pub truncated: Vec<bool>,
    /// Row `i` is the last observation of the episode that ended, valid only where
    /// `terminated[i] || truncated[i]`.
    pub final_obs: ObsBatch,
    /// Episodes that ended in this step.
    pub finished: Vec<EpisodeSummary>,
}

impl StepBatch {
    /// Buffers sized for `num_envs` envs of this spec.
    pub fn new(spec: &ObsSpec, num_envs: usize) -> Self {
        StepBatch {
            obs: ObsBatch::zeros(spec, num_envs),
            rewards: vec![0.0; num_envs],
            terminated: vec![false; num_envs],
            truncated: vec![false; num_envs],
            final_obs: ObsBatch::zeros(spec, num_envs),
            finished: Vec::new(),
        }
    }
}

/// N environments stepped together.
pub trait VectorEnv {
    fn num_envs(&self) -> usize;
    fn observation_spec(&self) -> &ObsSpec;
    fn action_spec(&self) -> &ActionSpec;
    /// Starts a new episode in every env; env `i` draws its randomness from `(seed, i)`.
    fn reset(&mut self, seed: u64) -> &ObsBatch;
    /// Advances every env by one step.
    fn step(&mut self, actions: Actions<'_>) -> Result<&StepBatch, EnvError>;
    /// Turns same-step auto-reset on (the default) or off. Off, an env whose episode ended
    /// holds its final state and is not stepped again until the next [`VectorEnv::reset`]:
    /// its rows keep the step it ended in, its reward 0, and it reports no more episodes.
    /// Returns false for an env that always auto-resets (the setting is then ignored).
    fn set_autoreset(&mut self, _on: bool) -> bool {
        false
    }
}

/// Whether a network trained on `trained` (observation, action) can act in an env with
/// `now`: `Err` says which sensor, size or action space differs. Every place a checkpoint
/// meets an env uses this (training, resume, warm start, eval, video, the pipeline).
pub fn check_spaces_fit(trained: (&ObsSpec, &ActionSpec), now: (&ObsSpec, &ActionSpec)) -> Result<(), String> {
    if let Some(d) = trained.0.layout_difference(now.0) {
        return Err(d);
    }
    if trained.1 != now.1 {
        return Err(format!(
            "the action space differs: {} in training, {} in the env",
            describe_action(trained.1),
            describe_action(now.1)
        ));
    }
    Ok(())
}

fn describe_action(a: &ActionSpec) -> String {
    match a {
        ActionSpec::Discrete { n } => format!("{n} discrete actions"),
        ActionSpec::Continuous { low, high } => format!("continuous, low {low:?}, high {high:?}"),
    }
}

/// Checks the shape and kind of an action batch against a spec. [`Actions::Commands`] fit
/// no space: an env that takes them checks them before.
pub fn check_action_batch(spec: &ActionSpec, actions: &Actions<'_>, num_envs: usize) -> Result<(), EnvError> {
    let (got, kind) = match actions {
        Actions::Discrete(a) => (a.len(), "discrete"),
        Actions::Continuous(a) => (a.len(), "continuous"),
        // Only the racing env takes them (VecEnv checks them itself).
        Actions::Commands(c) => (c.len(), "scripted command"),
    };
    let space = match spec {
        ActionSpec::Discrete { .. } => "discrete",
        ActionSpec::Continuous { .. } => "continuous",
    };
    if kind != space {
        return Err(EnvError::WrongActionKind(kind, space));
    }
    let expected = num_envs * spec.dim();
    if got != expected {
        return Err(EnvError::ActionBatchSize {
            got,
            expected,
            num_envs,
            dim: spec.dim(),
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spec_offsets_and_flatten_order() {
        let spec = ObsSpec::new(&[
            ("LIDAR", ObsDtype::F32, vec![3], 0.15, 1.0),
            ("STEREO_CAMERAS", ObsDtype::U8, vec![2, 1, 2], 0.0, 255.0),
        ]);
        assert_eq!(spec.f32_len, 3);
        assert_eq!(spec.u8_len, 4);
        assert_eq!(spec.flat_len(), 7);
        let mut b = ObsBatch::zeros(&spec, 2);
        b.f32_row_mut(1).copy_from_slice(&[0.2, 0.3, 0.4]);
        b.u8_row_mut(1).copy_from_slice(&[1, 2, 3, 255]);
        let mut out = Vec::new();
        spec.flatten_row(&b, 1, &mut out);
        assert_eq!(out, vec![0.2, 0.3, 0.4, 1.0, 2.0, 3.0, 255.0]);
    }

    #[test]
    fn layout_difference_names_the_sensor_and_size() {
        let stereo = |w: usize| ("STEREO_CAMERAS", ObsDtype::U8, vec![2, 120, w], 0.0, 255.0);
        let lidar = ("LIDAR", ObsDtype::F32, vec![64], 0.15, 1.0);
        let both = ObsSpec::new(&[lidar.clone(), stereo(160)]);
        let lidar_only = ObsSpec::new(std::slice::from_ref(&lidar));
        assert!(both.layout_difference(&both.clone()).is_none());
        // Bounds do not matter to a network.
        let other_bounds = ObsSpec::new(&[("LIDAR", ObsDtype::F32, vec![64], 0.0, 12.0), stereo(160)]);
        assert!(both.same_layout(&other_bounds));
        let d = both.layout_difference(&lidar_only).unwrap();
        assert!(d.contains("STEREO_CAMERAS") && d.contains("no such sensor"), "{d}");
        let d = lidar_only.layout_difference(&both).unwrap();
        assert!(d.contains("STEREO_CAMERAS") && d.contains("did not use"), "{d}");
        let d = both
            .layout_difference(&ObsSpec::new(&[lidar.clone(), stereo(80)]))
            .unwrap();
        assert!(d.contains("2×120×160 vs 2×120×80"), "{d}");
        let d = both.layout_difference(&ObsSpec::new(&[stereo(160), lidar])).unwrap();
        assert!(d.contains("another order"), "{d}");
        // A model of racer's former RGB front camera in today's grey one: both shapes, and why.
        let front = |c: usize| ObsSpec::new(&[("FRONT_FACING_CAMERA", ObsDtype::U8, vec![c, 120, 160], 0.0, 255.0)]);
        let d = front(3).layout_difference(&front(1)).unwrap();
        assert!(d.contains("[3, 120, 160]") && d.contains("[1, 120, 160]"), "{d}");
        assert!(
            d.contains("3×120×160 vs 1×120×160") && d.contains("former 3-channel RGB"),
            "{d}"
        );
    }

    #[test]
    fn action_batch_checks() {
        let d = ActionSpec::Discrete { n: 5 };
        assert!(check_action_batch(&d, &Actions::Discrete(&[0, 1]), 2).is_ok());
        assert!(matches!(
            check_action_batch(&d, &Actions::Discrete(&[0]), 2),
            Err(EnvError::ActionBatchSize { .. })
        ));
        assert!(matches!(
            check_action_batch(&d, &Actions::Continuous(&[0.0, 0.0]), 2),
            Err(EnvError::WrongActionKind(..))
        ));
        let c = ActionSpec::Continuous {
            low: vec![-1.0; 2],
            high: vec![1.0; 2],
        };
        assert!(check_action_batch(&c, &Actions::Continuous(&[0.0; 4]), 2).is_ok());
        // Scripted commands are not actions of a space (CartPole refuses them).
        let cmds = [Command::default(); 2];
        for spec in [&d, &c] {
            assert!(matches!(
                check_action_batch(spec, &Actions::Commands(&cmds), 2),
                Err(EnvError::WrongActionKind("scripted command", _))
            ));
        }
    }
}
