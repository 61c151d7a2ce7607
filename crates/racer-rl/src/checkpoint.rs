//! Checkpoints: `<stem>.safetensors` (the network's weights under their `VarStore` names),
//! `<stem>.adam.safetensors` (Adam's moments) and `<stem>.json` ([`CheckpointMeta`]: config,
//! observation and action spaces, DeepRacer `model_metadata`-style fields given by the
//! caller, counters, Adam's step and the RNG state).
//!
//! Every file is written to a temporary name and renamed into place, and the JSON, which names
//! the other two, is renamed last: a run killed at any moment leaves the previous checkpoint
//! whole, and a JSON on disk always refers to complete weight files.

use std::path::{Path, PathBuf};

use racer_sim::vector::{ActionSpec, ObsSpec};
use rand_pcg::Pcg64;
use serde::{Deserialize, Serialize};
use tch::Tensor;

use crate::adam::Adam;
use crate::policy::Policy;
use crate::ppo::{Trainer, TrainerConfig};
use crate::RlError;

/// Format version of [`CheckpointMeta`].
pub const CHECKPOINT_FORMAT: u32 = 1;

/// The JSON half of a checkpoint.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CheckpointMeta {
    pub format: u32,
    pub config: TrainerConfig,
    pub observation_spec: ObsSpec,
    pub action_spec: ActionSpec,
    /// Caller-given DeepRacer `model_metadata.json` fields (`action_space`, `sensor`, …).
    #[serde(default)]
    pub model_metadata: Option<serde_json::Value>,
    pub iteration: u64,
    pub global_step: u64,
    /// Weight file name, beside the JSON.
    pub weights: String,
    /// Adam moment file name, beside the JSON.
    pub optimizer: String,
    /// Adam's step count.
    pub optimizer_step: i64,
    /// The sampling and shuffling RNG.
    pub rng: Pcg64,
    /// `(name, shape)` of every network variable.
    pub layout: Vec<(String, Vec<i64>)>,
}

/// How [`Trainer::load`] uses a checkpoint.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LoadMode {
    /// Continue the run: weights, Adam moments and step, RNG, counters.
    Resume,
    /// Warm-start (paper §4.1, `init_from`): weights only; fresh Adam; counters at 0.
    WeightsOnly,
}

fn write_atomic(path: &Path, write: impl FnOnce(&Path) -> Result<(), RlError>) -> Result<(), RlError> {
    let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("checkpoint");
    // Keep the extension last: VarStore::save picks the format from it.
    let tmp = path.with_file_name(format!(".tmp-{}-{name}", std::process::id()));
    write(&tmp)?;
    std::fs::rename(&tmp, path).map_err(|e| RlError::io(path, e))
}

/// Reads a checkpoint's JSON.
pub fn read_meta(json: &Path) -> Result<CheckpointMeta, RlError> {
    let text = std::fs::read_to_string(json).map_err(|e| RlError::io(json, e))?;
    let meta: CheckpointMeta = serde_json::from_str(&text).map_err(|e| RlError::Json {
        path: json.into(),
        source: e,
    })?;
    if meta.format != CHECKPOINT_FORMAT {
        return Err(RlError::CheckpointMismatch {
            path: json.into(),
            what: format!("format {} (this build reads {CHECKPOINT_FORMAT})", meta.format),
        });
    }
    Ok(meta)
}

/// The JSON of the newest checkpoint in `dir` (by iteration), if any.
pub fn latest_in(dir: &Path) -> Result<Option<PathBuf>, RlError> {
    let rd = match std::fs::read_dir(dir) {
        Ok(rd) => rd,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(RlError::io(dir, e)),
    };
    let mut best: Option<(u64, PathBuf)> = None;
    for entry in rd.flatten() {
        let p = entry.path();
        let is_ckpt = p.extension().is_some_and(|e| e == "json")
            && !p.file_name().and_then(|n| n.to_str()).unwrap_or(".").starts_with('.');
        if !is_ckpt {
            continue;
        }
        if let Ok(m) = read_meta(&p) {
            if best.as_ref().is_none_or(|(it, _)| m.iteration >= *it) {
                best = Some((m.iteration, p));
            }
        }
    }
    Ok(best.map(|(_, p)| p))
}

/// True when two specs have the same parts (names, dtypes, shapes, offsets) in the same
/// order; value bounds are not compared (they do not change the network).
pub fn same_obs_layout(a: &ObsSpec, b: &ObsSpec) -> bool {
    a.f32_len == b.f32_len
        && a.u8_len == b.u8_len
        && a.parts.len() == b.parts.len()
        && a.parts
            .iter()
            .zip(&b.parts)
            .all(|(p, q)| p.name == q.name && p.dtype == q.dtype && p.shape == q.shape && p.offset == q.offset)
}

/// JSON has no infinity: store unbounded parts with gymnasium's ±f32::MAX.
fn json_safe(spec: &ObsSpec) -> ObsSpec {
    let mut s = spec.clone();
    for p in &mut s.parts {
        p.low = p.low.clamp(f32::MIN, f32::MAX);
        p.high = p.high.clamp(f32::MIN, f32::MAX);
    }
    s
}

fn diff_obs(a: &ObsSpec, b: &ObsSpec) -> Option<String> {
    if same_obs_layout(a, b) {
        return None;
    }
    for p in &a.parts {
        match b.part(&p.name) {
            None => {
                return Some(format!(
                    "observation part '{}' is in the checkpoint but not in the env",
                    p.name
                ))
            }
            Some(q) if q.shape != p.shape || q.dtype != p.dtype => {
                return Some(format!(
                    "observation part '{}' is {:?} {:?} in the checkpoint, {:?} {:?} now",
                    p.name, p.dtype, p.shape, q.dtype, q.shape
                ))
            }
            _ => {}
        }
    }
    for q in &b.parts {
        if a.part(&q.name).is_none() {
            return Some(format!(
                "observation part '{}' is in the env but not in the checkpoint",
                q.name
            ));
        }
    }
    let order = |s: &ObsSpec| s.parts.iter().map(|p| p.name.clone()).collect::<Vec<_>>();
    Some(format!(
        "observation layout differs: parts {:?} vs {:?}",
        order(a),
        order(b)
    ))
}

fn diff_layout(ckpt: &[(String, Vec<i64>)], now: &[(String, Vec<i64>)]) -> Option<String> {
    for (name, shape) in now {
        match ckpt.iter().find(|(n, _)| n == name) {
            None => return Some(format!("network variable '{name}' is missing from the checkpoint")),
            Some((_, s)) if s != shape => {
                return Some(format!(
                    "network variable '{name}' has shape {s:?} in the checkpoint, {shape:?} here"
                ))
            }
            _ => {}
        }
    }
    ckpt.iter()
        .find(|(n, _)| !now.iter().any(|(m, _)| m == n))
        .map(|(n, _)| format!("checkpoint variable '{n}' has no place in this network"))
}

impl Trainer {
    /// Saves a checkpoint as `dir/<stem>.{safetensors,adam.safetensors,json}` and returns the
    /// JSON's path. `model_metadata` is stored as given (DeepRacer `action_space`/`sensor`).
    pub fn save_checkpoint(
        &self,
        dir: &Path,
        stem: &str,
        model_metadata: Option<serde_json::Value>,
    ) -> Result<PathBuf, RlError> {
        std::fs::create_dir_all(dir).map_err(|e| RlError::io(dir, e))?;
        let weights = format!("{stem}.safetensors");
        let optimizer = format!("{stem}.adam.safetensors");
        write_atomic(&dir.join(&weights), |p| Ok(self.vs.save(p)?))?;
        write_atomic(&dir.join(&optimizer), |p| {
            let mut named: Vec<(String, Tensor)> = Vec::new();
            for (name, m, v) in self.optimizer.moments() {
                named.push((format!("m.{name}"), m.shallow_clone()));
                named.push((format!("v.{name}"), v.shallow_clone()));
            }
            Ok(Tensor::write_safetensors(&named, p)?)
        })?;
        let meta = CheckpointMeta {
            format: CHECKPOINT_FORMAT,
            config: self.config.clone(),
            observation_spec: json_safe(&self.obs_spec),
            action_spec: self.action_spec.clone(),
            model_metadata,
            iteration: self.iteration,
            global_step: self.global_step,
            weights,
            optimizer,
            optimizer_step: self.optimizer.step,
            rng: self.rng.clone(),
            layout: Policy::layout(&self.vs),
        };
        let json = dir.join(format!("{stem}.json"));
        let text = serde_json::to_string_pretty(&meta).map_err(|e| RlError::Json {
            path: json.clone(),
            source: e,
        })?;
        write_atomic(&json, |p| std::fs::write(p, text).map_err(|e| RlError::io(p, e)))?;
        Ok(json)
    }

    /// Resumes a run from a checkpoint's JSON: the same config, weights, Adam state, RNG and
    /// counters. The env is reset on the next iteration (env state is not checkpointed).
    pub fn resume(json: &Path) -> Result<Trainer, RlError> {
        let meta = read_meta(json)?;
        let mut t = Trainer::new(meta.config.clone(), &meta.observation_spec, &meta.action_spec)?;
        t.load(json, LoadMode::Resume)?;
        Ok(t)
    }

    /// Loads a checkpoint into this trainer. The network and observation layout must fit,
    /// else [`RlError::CheckpointMismatch`] names the first difference.
    pub fn load(&mut self, json: &Path, mode: LoadMode) -> Result<(), RlError> {
        let meta = read_meta(json)?;
        let mismatch = |what: String| RlError::CheckpointMismatch {
            path: json.into(),
            what,
        };
        if let Some(d) = diff_obs(&meta.observation_spec, &self.obs_spec) {
            return Err(mismatch(d));
        }
        if meta.action_spec != self.action_spec {
            return Err(mismatch(format!(
                "action space {:?} in the checkpoint, {:?} here",
                meta.action_spec, self.action_spec
            )));
        }
        if let Some(d) = diff_layout(&meta.layout, &Policy::layout(&self.vs)) {
            return Err(mismatch(d));
        }
        let dir = json.parent().unwrap_or(Path::new("."));
        let wpath = dir.join(&meta.weights);
        let tensors =
            Tensor::read_safetensors(&wpath).map_err(|e| mismatch(format!("weights {}: {e}", wpath.display())))?;
        let vars = self.vs.variables();
        for (name, value) in &tensors {
            let Some(dst) = vars.get(name) else {
                return Err(mismatch(format!(
                    "checkpoint variable '{name}' has no place in this network"
                )));
            };
            if dst.size() != value.size() {
                return Err(mismatch(format!(
                    "variable '{name}' has shape {:?} in the file, {:?} here",
                    value.size(),
                    dst.size()
                )));
            }
        }
        for name in vars.keys() {
            if !tensors.iter().any(|(n, _)| n == name) {
                return Err(mismatch(format!(
                    "network variable '{name}' is missing from the weights file"
                )));
            }
        }
        tch::no_grad(|| {
            for (name, value) in &tensors {
                let mut dst = vars[name].shallow_clone();
                dst.copy_(&value.to_device(self.device));
            }
        });
        match mode {
            LoadMode::WeightsOnly => {
                self.optimizer = Adam::new(
                    self.vs.variables().into_iter().collect(),
                    self.config.ppo.learning_rate,
                    self.config.ppo.adam_eps,
                );
                self.iteration = 0;
                self.global_step = 0;
            }
            LoadMode::Resume => {
                let opath = dir.join(&meta.optimizer);
                let moments = Tensor::read_safetensors(&opath)
                    .map_err(|e| mismatch(format!("optimizer {}: {e}", opath.display())))?;
                for (name, value) in &moments {
                    let (first, pname) = match name.split_once('.') {
                        Some(("m", rest)) => (true, rest),
                        Some(("v", rest)) => (false, rest),
                        _ => return Err(mismatch(format!("unknown optimizer entry '{name}'"))),
                    };
                    if !self.optimizer.set_moment(pname, first, &value.to_device(self.device)) {
                        return Err(mismatch(format!("optimizer entry '{name}' does not fit this network")));
                    }
                }
                self.optimizer.step = meta.optimizer_step;
                self.rng = meta.rng.clone();
                self.iteration = meta.iteration;
                self.global_step = meta.global_step;
            }
        }
        self.reset_rollout_state();
        Ok(())
    }
}
