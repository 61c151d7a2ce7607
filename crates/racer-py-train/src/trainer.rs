//! `racer.Trainer`: racer's own PPO (racer-rl on libtorch), driven from Python one iteration
//! at a time: the trainable of Ray Tune's population based training, or any Python loop.

use crate::value_error;
use pyo3::exceptions::PyRuntimeError;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use racer_rl::{evaluate, DeviceChoice, PolicyConfig, PpoConfig, Trainer as RlTrainer, TrainerConfig};
use racer_sim::config::EnvConfig;
use racer_sim::scenario::{evaluation_config, evaluation_env, EvalProtocol, Venue};
use racer_sim::EnvShared;
use racer_sim::VecEnv;
use racer_sim::VectorEnv;
use serde::Deserialize;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// The checkpoint stem [`Trainer::save`] writes in its directory.
const CHECKPOINT: &str = "checkpoint";

/// What `racer.Trainer` is configured by: the keys of a racer experiment TOML that concern
/// one stage's training (`name`, `eval_*` and `checkpoint_*` are the caller's business).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct TrainerSpec {
    #[serde(default)]
    seed: u64,
    #[serde(default = "default_num_envs")]
    num_envs: usize,
    #[serde(default)]
    threads: Option<usize>,
    #[serde(default)]
    device: DeviceChoice,
    /// For the learning-rate schedule (`ppo.anneal_lr`): the iterations the run will take.
    #[serde(default)]
    iterations: Option<u64>,
    env: EnvConfig,
    #[serde(default)]
    ppo: PpoConfig,
    #[serde(default)]
    policy: PolicyConfig,
}

fn default_num_envs() -> usize {
    8
}

fn rl_error(e: racer_rl::RlError) -> PyErr {
    PyRuntimeError::new_err(e.to_string())
}

/// racer's PPO on N racer-sim envs.
#[pyclass(module = "racer_train._racer_train", unsendable)]
pub struct Trainer {
    trainer: RlTrainer,
    env: VecEnv,
    shared: Arc<EnvShared>,
    seed: u64,
}

#[pymethods]
impl Trainer {
    /// `spec_json`: `{seed, num_envs, threads, device, iterations, env, ppo, policy}` with
    /// the keys of a racer experiment (the Python side builds it from a dict or TOML).
    #[new]
    fn new(py: Python<'_>, spec_json: &str) -> PyResult<Self> {
        let mut spec: TrainerSpec =
            serde_json::from_str(spec_json).map_err(|e| value_error(format!("trainer config: {e}")))?;
        if let Some(n) = spec.iterations {
            spec.ppo.total_iterations = n;
        }
        spec.ppo.validate(spec.num_envs).map_err(rl_error)?;
        // Every training track (`env.extra_world_names`), as `racer train` builds them.
        let env = VecEnv::with_provider(
            &spec.env,
            racer_python::PYTHON_REWARDS,
            spec.num_envs,
            spec.seed,
            spec.threads,
        )
        .map_err(value_error)?;
        let shared = Arc::clone(env.shared());
        let cfg = TrainerConfig {
            ppo: spec.ppo,
            policy: spec.policy,
            seed: spec.seed,
            device: spec.device,
        };
        let trainer = py
            .detach(|| RlTrainer::new(cfg, shared.obs_spec(), &shared.action_space().spec()))
            .map_err(rl_error)?;
        Ok(Trainer {
            trainer,
            env,
            shared,
            seed: spec.seed,
        })
    }

    /// One PPO iteration (rollout, GAE, update); returns its metrics under racer's
    /// TensorBoard names (`rollout/ep_rew_mean`, `train/approx_kl`, `race/progress`, …).
    fn train_iteration<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let (trainer, env) = (&mut self.trainer, &mut self.env);
        let stats = py.detach(|| trainer.train_iteration(env)).map_err(rl_error)?;
        let d = PyDict::new(py);
        for (k, v) in stats.scalars() {
            d.set_item(k, v)?;
        }
        d.set_item("iteration", stats.iteration)?;
        d.set_item("global_step", stats.global_step)?;
        Ok(d)
    }

    /// Runs `episodes` deterministic episodes as `racer train`'s training-time evaluation
    /// does (racer-sim's `EvalProtocol::training_time`: the first training track as
    /// trained, env k of N starting at k/N of the lap, seed `seed + 1 000 000`, each episode
    /// at most 5 000 steps, since an untrained deterministic policy can circle forever);
    /// `seed` and `max_steps` override the protocol's. Returns `mean_return`,
    /// `completion_rate`, `progress`, ….
    #[pyo3(signature = (episodes=8, seed=None, max_steps=None))]
    fn evaluate<'py>(
        &mut self,
        py: Python<'py>,
        episodes: usize,
        seed: Option<u64>,
        max_steps: Option<u64>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let agent = self.shared.config();
        let mut protocol = EvalProtocol::training_time(agent, self.seed, episodes.max(1));
        if let Some(seed) = seed {
            protocol.seed = seed;
        }
        if let Some(m) = max_steps {
            protocol.max_steps = agent.max_steps.min(m.max(1));
        }
        let cfg = evaluation_config(agent, &Venue::AsTrained, &protocol);
        // The training env's reward function, not a second load of its file.
        let shared = EnvShared::with_reward(&cfg, self.shared.reward()).map_err(value_error)?;
        let mut env = evaluation_env(shared, &protocol, None);
        let seed = protocol.seed;
        // With the GIL held: a libtorch module is not Sync, so `&Trainer` cannot cross into
        // `detach`. The envs' worker threads never need the GIL.
        let t = &self.trainer;
        let stats = evaluate(t.policy(), t.device(), &mut env, episodes, seed, true).map_err(rl_error)?;
        let d = PyDict::new(py);
        d.set_item("episodes", stats.episodes)?;
        d.set_item("mean_return", stats.mean_return)?;
        d.set_item("mean_length", stats.mean_length)?;
        if let Some(c) = stats.completion_rate {
            d.set_item("completion_rate", c)?;
        }
        for (k, v) in &stats.metric_means {
            d.set_item(k, v)?;
        }
        Ok(d)
    }

    /// Writes a checkpoint (weights, Adam state, RNG, counters; racer's checkpoint format)
    /// into `dir`; returns its JSON path.
    fn save(&self, dir: PathBuf) -> PyResult<PathBuf> {
        // The DeepRacer model_metadata fields racer train stores too, so `racer eval`,
        // `racer race` and `racer export` know the sensors and the action space.
        let metadata = self.shared.config().model_metadata();
        self.trainer
            .save_checkpoint(&dir, CHECKPOINT, Some(metadata))
            .map_err(rl_error)
    }

    /// Continues from the checkpoint [`Trainer::save`] wrote in `dir` (or a checkpoint JSON):
    /// weights, Adam state, RNG and counters. The envs start new episodes.
    fn restore(&mut self, py: Python<'_>, dir: PathBuf) -> PyResult<()> {
        let json = if dir.is_dir() {
            dir.join(format!("{CHECKPOINT}.json"))
        } else {
            dir
        };
        let t = py.detach(|| RlTrainer::resume(Path::new(&json))).map_err(rl_error)?;
        racer_sim::check_spaces_fit(
            (t.observation_spec(), t.action_spec()),
            (self.shared.obs_spec(), &self.shared.action_space().spec()),
        )
        .map_err(|d| value_error(format!("{} does not fit this trainer's env: {d}", json.display())))?;
        self.trainer = t;
        self.trainer.reset_rollout_state();
        Ok(())
    }

    /// Sets PPO hyperparameters between iterations (population based training's explore
    /// step): any of `learning_rate`, `ent_coef`, `clip_range`, … as in `[ppo]`.
    fn set_hyperparameters(&mut self, values_json: &str) -> PyResult<()> {
        let mut ppo = serde_json::to_value(&self.trainer.config().ppo).map_err(value_error)?;
        let new: serde_json::Map<String, serde_json::Value> =
            serde_json::from_str(values_json).map_err(|e| value_error(format!("hyperparameters: {e}")))?;
        for (k, v) in new {
            if ppo.get(&k).is_none() {
                return Err(value_error(format!("`{k}` is not a [ppo] key")));
            }
            ppo[k] = v;
        }
        let ppo: PpoConfig = serde_json::from_value(ppo).map_err(value_error)?;
        ppo.validate(self.env.num_envs()).map_err(rl_error)?;
        self.trainer.set_ppo_config(ppo);
        Ok(())
    }

    /// The current `[ppo]` settings, as JSON.
    fn hyperparameters_json(&self) -> PyResult<String> {
        serde_json::to_string(&self.trainer.config().ppo).map_err(value_error)
    }

    #[getter]
    fn iteration(&self) -> u64 {
        self.trainer.iteration()
    }

    #[getter]
    fn global_step(&self) -> u64 {
        self.trainer.global_step()
    }
}
