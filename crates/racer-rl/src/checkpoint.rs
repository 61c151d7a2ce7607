//! Checkpoints: `<stem>.safetensors` (the network's weights under their `VarStore` names),
//! `<stem>.adam.safetensors` (Adam's moments) and `<stem>.json` ([`CheckpointMeta`]: config,
//! observation and action spaces, DeepRacer `model_metadata`-style fields given by the
//! caller, counters, Adam's step and the RNG state).
//!
//! Every file is written to a temporary name and renamed into place, and the JSON, which names
//! the other two, is renamed last: a run killed at any moment leaves the previous checkpoint
//! whole, and a JSON on disk always refers to complete weight files. The JSON records the
//! SHA-256 of both weight files, checked on load, so a corrupted copy is an error rather than
//! a silently different network; and weights with a NaN or infinity are never written.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use racer_sim::{ActionSpec, ObsSpec};
use rand_pcg::Pcg64;
use serde::{Deserialize, Serialize};
use tch::{nn, Tensor};

use crate::adam::Adam;
use crate::config::TrainerConfig;
use crate::files::{sha256_file, write_atomic_with};
use crate::policy::Policy;
use crate::ppo::Trainer;
use crate::reward_scale::RunningMeanStd;
use crate::stats::WindowEpisode;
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
    /// SHA-256 (hex) of the weight and optimizer files, by file name; verified on load.
    /// Checkpoints written before checksums existed have none and load unchecked.
    #[serde(default)]
    pub sha256: BTreeMap<String, String>,
    /// The episodes behind `rollout/ep_rew_mean` and `race/*` at this checkpoint, oldest
    /// first, so a resumed run logs what an uninterrupted one logs.
    #[serde(default)]
    pub episode_window: Vec<WindowEpisode>,
    /// `ppo.normalize_reward`'s running return statistics (absent when it is off).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reward_stats: Option<RunningMeanStd>,
}

/// How [`Trainer::load`] uses a checkpoint.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LoadMode {
    /// Continue the run: weights, Adam moments and step, RNG, counters.
    Resume,
    /// Warm-start (paper §4.1, `init_from`): weights only; fresh Adam; counters at 0.
    WeightsOnly,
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

/// An observation of checkpoint `json` that this build has no encoder for (e.g. the 3-channel
/// front camera racer trained on before it matched the car's one grey channel) is the
/// checkpoint not fitting: [`RlError::CheckpointMismatch`], naming the file.
fn unfit(json: &Path, e: RlError) -> RlError {
    match e {
        RlError::UnsupportedObservation(what) => RlError::CheckpointMismatch {
            path: json.into(),
            what,
        },
        e => e,
    }
}

/// The JSON of the newest checkpoint in `dir` (by iteration), if any.
pub fn latest_in(dir: &Path) -> Result<Option<PathBuf>, RlError> {
    Ok(all_in(dir)?.pop().map(|(_, p)| p))
}

/// Every readable checkpoint in `dir` as `(iteration, JSON path)`, oldest first (a missing
/// `dir` has none). Files that are not checkpoints of this build are skipped.
pub fn all_in(dir: &Path) -> Result<Vec<(u64, PathBuf)>, RlError> {
    let rd = match std::fs::read_dir(dir) {
        Ok(rd) => rd,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(RlError::io(dir, e)),
    };
    let mut found = Vec::new();
    for entry in rd.flatten() {
        let p = entry.path();
        let is_ckpt = p.extension().is_some_and(|e| e == "json")
            && !p.file_name().and_then(|n| n.to_str()).unwrap_or(".").starts_with('.');
        if !is_ckpt {
            continue;
        }
        if let Ok(m) = read_meta(&p) {
            found.push((m.iteration, p));
        }
    }
    // Ties (two files of one iteration) keep a fixed order: by path.
    found.sort();
    Ok(found)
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

/// Checks `file` (in `dir`) against the checksum `meta` recorded for it, if any.
fn verify(dir: &Path, file: &str, meta: &CheckpointMeta) -> Result<(), RlError> {
    let Some(expected) = meta.sha256.get(file) else {
        return Ok(());
    };
    let path = dir.join(file);
    let actual = sha256_file(&path)?;
    if &actual != expected {
        return Err(RlError::Corrupt {
            path,
            expected: expected.clone(),
            actual,
        });
    }
    Ok(())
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

/// The checkpoint's weight tensors, after checking the file against its recorded checksum.
fn read_weights(json: &Path, meta: &CheckpointMeta) -> Result<Vec<(String, Tensor)>, RlError> {
    let dir = json.parent().unwrap_or(Path::new("."));
    let wpath = dir.join(&meta.weights);
    verify(dir, &meta.weights, meta)?;
    Tensor::read_safetensors(&wpath).map_err(|e| RlError::CheckpointMismatch {
        path: json.into(),
        what: format!("weights {}: {e}", wpath.display()),
    })
}

/// Copies a checkpoint's weights into `vs` after checking the file's checksum and that every
/// variable exists with the same shape on both sides: [`fit_weights`] allowing no growth
/// (the checkpoint's own policy config), after naming a layout difference from the JSON.
fn load_weights(vs: &nn::VarStore, json: &Path, meta: &CheckpointMeta) -> Result<(), RlError> {
    if let Some(d) = diff_layout(&meta.layout, &Policy::layout(vs)) {
        return Err(RlError::CheckpointMismatch {
            path: json.into(),
            what: d,
        });
    }
    fit_weights(vs, json, meta, &meta.config.policy).map(|_| ())
}

/// How a warm start fitted a checkpoint's network into a larger one (see
/// [`Trainer::warm_start`]). Both lists are empty when the two networks are the same.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct WarmStart {
    /// First-layer weights widened with zero columns: the encoder's for a longer frame stack
    /// (the checkpoint's weights on the newest frames, zeros on the older ones), and the
    /// heads' for a GRU added (zeros on the GRU's state, the checkpoint's weights on the
    /// encoder's latent). Either way the grown network first acts as the checkpoint's did.
    pub widened: Vec<String>,
    /// Variables left at their fresh initialisation: the GRU the checkpoint lacks.
    pub fresh: Vec<String>,
}

/// Whether `name` is a head layer that reads the latent (the actor's `log_std` reads nothing).
fn reads_latent(name: &str) -> bool {
    (name.starts_with("actor.") || name.starts_with("critic.")) && name != "actor.log_std"
}

/// Copies a checkpoint's weights into `vs`, a network that may have grown from the
/// checkpoint's by what `now` (this network's policy config) adds: a longer frame stack
/// (`policy.frame_stack`) or a GRU the checkpoint has not (`policy.gru_hidden`). Anything
/// else that differs is an error naming the variable; `now` = the checkpoint's own config
/// allows no growth.
fn fit_weights(
    vs: &nn::VarStore,
    json: &Path,
    meta: &CheckpointMeta,
    now: &crate::policy::PolicyConfig,
) -> Result<WarmStart, RlError> {
    let mismatch = |what: String| RlError::CheckpointMismatch {
        path: json.into(),
        what,
    };
    let was = &meta.config.policy;
    let (k_was, k_now) = (was.frame_stack as i64, now.frame_stack as i64);
    if k_now < k_was {
        return Err(mismatch(format!(
            "the checkpoint's network stacks {k_was} frames, this one {k_now}: a warm start can add frames, not drop them"
        )));
    }
    let memory_added = was.gru_hidden == 0 && now.gru_hidden > 0;
    if was.gru_hidden > 0 && now.gru_hidden != was.gru_hidden {
        return Err(mismatch(format!(
            "the checkpoint's network has a GRU of {}, this one {}: a warm start can add a GRU to a \
             feed-forward network, not remove or resize one",
            was.gru_hidden, now.gru_hidden
        )));
    }
    let tensors = read_weights(json, meta)?;
    let vars = vs.variables();
    if let Some((name, _)) = tensors.iter().find(|(n, _)| !vars.contains_key(n)) {
        return Err(mismatch(format!(
            "checkpoint variable '{name}' has no place in this network"
        )));
    }
    let mut fit = WarmStart::default();
    let mut names: Vec<&String> = vars.keys().collect();
    names.sort();
    tch::no_grad(|| {
        for name in names {
            let mut dst = vars[name].shallow_clone();
            let fresh = memory_added && name.starts_with("memory.");
            let src = tensors.iter().find(|(n, _)| n == name).map(|(_, t)| t);
            let src = match (fresh, src) {
                (true, _) => {
                    fit.fresh.push(name.clone());
                    continue;
                }
                (false, None) => {
                    return Err(mismatch(format!(
                        "network variable '{name}' is missing from the weights file"
                    )))
                }
                (false, Some(src)) => src.to_device(dst.device()),
            };
            let (have, want) = (src.size(), dst.size());
            if have == want {
                dst.copy_(&src);
                continue;
            }
            // A first layer reads every frame of the stack, oldest first: the checkpoint's
            // frames become the newest ones and the older frames get zero weights. A head's
            // first layer reads the GRU's state before the encoder's latent: the state gets
            // zero weights. Either way the network computes what the checkpoint's did,
            // whatever the older frames or the GRU hold.
            let same_rows = have.len() >= 2 && have.len() == want.len() && have[0] == want[0] && have[2..] == want[2..];
            let widened = same_rows && {
                let frames_added = have[1] * k_now == want[1] * k_was;
                let memory_columns = memory_added && reads_latent(name) && want[1] == have[1] + now.gru_hidden;
                frames_added || memory_columns
            };
            if !widened {
                return Err(mismatch(format!(
                    "variable '{name}' has shape {have:?} in the file, {want:?} here"
                )));
            }
            let _ = dst.zero_();
            dst.narrow(1, want[1] - have[1], have[1]).copy_(&src);
            fit.widened.push(name.clone());
        }
        Ok(())
    })?;
    Ok(fit)
}

/// A checkpoint's network, ready to act: what evaluation, video and export need, without
/// a trainer's optimizer, RNG or rollout buffers.
pub struct LoadedPolicy {
    pub policy: Policy,
    /// The checkpoint's JSON half (spaces, config, model_metadata).
    pub meta: CheckpointMeta,
    pub device: tch::Device,
    /// Owns the variables `policy` reads.
    _vs: nn::VarStore,
}

impl LoadedPolicy {
    /// Builds the checkpoint's network on `device` (`None`: the device it was trained with)
    /// and loads its weights (checksum verified).
    pub fn load(json: &Path, device: Option<crate::DeviceChoice>) -> Result<LoadedPolicy, RlError> {
        let meta = read_meta(json)?;
        let device = device.unwrap_or(meta.config.device).resolve()?;
        let vs = nn::VarStore::new(device);
        let policy = Policy::new(
            &vs.root(),
            &meta.observation_spec,
            &meta.action_spec,
            &meta.config.policy,
        )
        .map_err(|e| unfit(json, e))?;
        load_weights(&vs, json, &meta)?;
        Ok(LoadedPolicy {
            policy,
            meta,
            device,
            _vs: vs,
        })
    }

    /// The observation layout the network reads.
    pub fn observation_spec(&self) -> &ObsSpec {
        &self.meta.observation_spec
    }

    /// The action space the network acts in.
    pub fn action_spec(&self) -> &ActionSpec {
        &self.meta.action_spec
    }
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
        if let Some(name) = self.optimizer.first_non_finite_parameter() {
            return Err(RlError::NonFinite {
                iteration: self.iteration,
                quantity: format!("network parameter '{name}' (checkpoint {stem} not written)"),
                value: f64::NAN,
                hint: "the weights were corrupted before saving".into(),
            });
        }
        std::fs::create_dir_all(dir).map_err(|e| RlError::io(dir, e))?;
        let weights = format!("{stem}.safetensors");
        let optimizer = format!("{stem}.adam.safetensors");
        let mut sha256 = BTreeMap::new();
        write_atomic_with(&dir.join(&weights), |p| {
            self.vs.save(p)?;
            sha256.insert(weights.clone(), sha256_file(p)?);
            Ok(())
        })?;
        write_atomic_with(&dir.join(&optimizer), |p| {
            let mut named: Vec<(String, Tensor)> = Vec::new();
            for (name, m, v) in self.optimizer.moments() {
                named.push((format!("m.{name}"), m.shallow_clone()));
                named.push((format!("v.{name}"), v.shallow_clone()));
            }
            Tensor::write_safetensors(&named, p)?;
            sha256.insert(optimizer.clone(), sha256_file(p)?);
            Ok(())
        })?;
        // A kill here leaves weight files without a JSON: the previous checkpoint stays the
        // latest, and the orphans are overwritten when this one is written again.
        crate::fault::kill_point("checkpoint_weights");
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
            sha256,
            episode_window: self.window.episodes.iter().cloned().collect(),
            reward_stats: self
                .config
                .ppo
                .normalize_reward
                .then(|| self.reward_scaler.stats.clone()),
        };
        let json = dir.join(format!("{stem}.json"));
        let text = serde_json::to_string_pretty(&meta).map_err(|e| RlError::Json {
            path: json.clone(),
            source: e,
        })?;
        crate::files::write_atomic(&json, text.as_bytes())?;
        Ok(json)
    }

    /// Resumes a run from a checkpoint's JSON: the same config, weights, Adam state, RNG and
    /// counters. The env is reset on the next iteration (env state is not checkpointed).
    pub fn resume(json: &Path) -> Result<Trainer, RlError> {
        let meta = read_meta(json)?;
        let mut t =
            Trainer::new(meta.config.clone(), &meta.observation_spec, &meta.action_spec).map_err(|e| unfit(json, e))?;
        t.load(json, LoadMode::Resume)?;
        Ok(t)
    }

    /// Resumes from `json` as the run is configured now (`config`: the experiment's
    /// settings). Every key must equal the checkpoint's, except two that a resume may change
    /// and that then take `config`'s value: `ppo.total_iterations` (a run extended to more
    /// iterations: with `ppo.anneal_lr` the learning rate is annealed to 0 at the new end,
    /// from where it stands) and `device` (resuming on another machine). Any other
    /// difference is [`RlError::ResumeMismatch`], naming each key: a checkpoint's
    /// learning state means nothing under other hyperparameters, and silently keeping the
    /// checkpoint's would train something other than the config says.
    pub fn resume_as(json: &Path, config: &TrainerConfig) -> Result<Trainer, RlError> {
        let meta = read_meta(json)?;
        check_resumable(json, &meta, config)?;
        let mut t =
            Trainer::new(config.clone(), &meta.observation_spec, &meta.action_spec).map_err(|e| unfit(json, e))?;
        t.load(json, LoadMode::Resume)?;
        Ok(t)
    }

    /// Loads a checkpoint into this trainer. The observation layout must fit, and the
    /// network too (exactly for [`LoadMode::Resume`]; for [`LoadMode::WeightsOnly`] it may
    /// have grown, as [`Trainer::warm_start`] says), else [`RlError::CheckpointMismatch`]
    /// names the first difference.
    pub fn load(&mut self, json: &Path, mode: LoadMode) -> Result<(), RlError> {
        self.load_fitted(json, mode).map(|_| ())
    }

    /// A warm start (paper §4.1, `init_from`; [`LoadMode::WeightsOnly`]): the checkpoint's
    /// weights, a fresh Adam and counters at 0. This network may be the checkpoint's grown
    /// in two ways, so a feed-forward agent can be the start of a memory one:
    /// - a longer frame stack: each first layer gets the checkpoint's weights on the newest
    ///   frames and zeros on the older ones, so it starts acting exactly as the checkpoint;
    /// - a GRU added (`gru_hidden > 0` here, 0 in the checkpoint): the encoder and heads
    ///   load, each head's first layer with zero weights on the GRU's state, which it reads
    ///   beside the encoder's latent; the GRU starts fresh. It too starts acting exactly as
    ///   the checkpoint, and the GRU's influence grows as those weights train.
    ///
    /// Returns which variables were widened and which left fresh.
    pub fn warm_start(&mut self, json: &Path) -> Result<WarmStart, RlError> {
        self.load_fitted(json, LoadMode::WeightsOnly)
    }

    fn load_fitted(&mut self, json: &Path, mode: LoadMode) -> Result<WarmStart, RlError> {
        let meta = read_meta(json)?;
        let mismatch = |what: String| RlError::CheckpointMismatch {
            path: json.into(),
            what,
        };
        racer_sim::check_spaces_fit(
            (&meta.observation_spec, &meta.action_spec),
            (&self.obs_spec, &self.action_spec),
        )
        .map_err(mismatch)?;
        let dir = json.parent().unwrap_or(Path::new("."));
        let fit = match mode {
            LoadMode::WeightsOnly => {
                let fit = fit_weights(&self.vs, json, &meta, &self.config.policy)?;
                self.optimizer = Adam::new(
                    self.vs.variables().into_iter().collect(),
                    self.config.ppo.learning_rate,
                    self.config.ppo.adam_eps,
                );
                self.iteration = 0;
                self.global_step = 0;
                self.window = Default::default();
                // A new stage may score with another reward: its scale is learned afresh.
                self.reward_scaler = Default::default();
                fit
            }
            LoadMode::Resume => {
                load_weights(&self.vs, json, &meta)?;
                let opath = dir.join(&meta.optimizer);
                verify(dir, &meta.optimizer, &meta)?;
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
                self.window.episodes = meta.episode_window.iter().cloned().collect();
                self.reward_scaler.stats = meta.reward_stats.clone().unwrap_or_default();
                WarmStart::default()
            }
        };
        self.reset_rollout_state();
        Ok(fit)
    }
}

/// Whether the run of checkpoint `json` (its `meta`) may go on under `config`: the keys a
/// resume may not change ([`Trainer::resume_as`]) equal, else [`RlError::ResumeMismatch`]
/// naming each one.
pub fn check_resumable(json: &Path, meta: &CheckpointMeta, config: &TrainerConfig) -> Result<(), RlError> {
    let differences = config_differences(&meta.config, config)?;
    if differences.is_empty() {
        Ok(())
    } else {
        Err(RlError::ResumeMismatch {
            path: json.to_path_buf(),
            differences,
        })
    }
}

/// The keys of `now` that differ from `trained` (dotted, `ppo.learning_rate`), with both
/// values, except those a resume may change ([`Trainer::resume_as`]).
fn config_differences(trained: &TrainerConfig, now: &TrainerConfig) -> Result<Vec<String>, RlError> {
    const MAY_CHANGE: [&str; 2] = ["ppo.total_iterations", "device"];
    let json = |c: &TrainerConfig| serde_json::to_value(c).map_err(|e| RlError::Config(format!("trainer config: {e}")));
    let (a, b) = (json(trained)?, json(now)?);
    let mut out = Vec::new();
    diff_values("", &a, &b, &mut out);
    out.retain(|(k, _)| !MAY_CHANGE.contains(&k.as_str()));
    Ok(out.into_iter().map(|(_, d)| d).collect())
}

fn diff_values(prefix: &str, a: &serde_json::Value, b: &serde_json::Value, out: &mut Vec<(String, String)>) {
    use serde_json::Value;
    match (a, b) {
        (Value::Object(x), Value::Object(y)) => {
            let mut keys: Vec<&String> = x.keys().chain(y.keys()).collect();
            keys.sort();
            keys.dedup();
            for k in keys {
                let key = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                let null = Value::Null;
                diff_values(&key, x.get(k).unwrap_or(&null), y.get(k).unwrap_or(&null), out);
            }
        }
        _ if a != b => out.push((prefix.to_string(), format!("{prefix}: {a} in the checkpoint, {b} now"))),
        _ => {}
    }
}
