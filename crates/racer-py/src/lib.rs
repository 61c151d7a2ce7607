//! `racer._racer`: the native half of the `racer` Python package's simulator wheel
//! (`racer-deepracer`). It links no libtorch, so `pip install racer-deepracer` gives the
//! gymnasium envs without torch; training is the `racer-deepracer-train` wheel
//! (crates/racer-py-train).
//!
//! One class, [`Sim`]: N racer-sim environments stepped together in Rust (all cores, the GIL
//! released while the physics and cameras run). The gymnasium classes in
//! `python/racer/env.py` are thin wrappers over it. Observations are copied into numpy arrays
//! the Python side allocates once, so a step creates no Python object per env; the reward
//! params dict is built only when asked for ([`Sim::params`]).

use numpy::PyReadonlyArray1;
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use racer_python::PythonReward;
use racer_sim::config::EnvConfig;
use racer_sim::geometry::Pose;
use racer_sim::EnvShared;
use racer_sim::VecEnv;
use racer_sim::{ActionSpec, Actions, ObsDtype, VectorEnv};
use std::time::Duration;

/// `(env index, episode return, length, {metric: value})` of an ended episode.
type Finished<'py> = (usize, f64, u64, Bound<'py, PyDict>);

/// N environments of one config.
#[pyclass(module = "racer._racer", unsendable)]
struct Sim {
    env: VecEnv,
}

fn value_error(e: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(format!("{e:#}"))
}

#[pymethods]
impl Sim {
    /// `config_json`: the environment config as JSON (the `[env]` keys of a racer TOML);
    /// `reward`: a Python callable `reward_function(params) -> float` overriding the
    /// config's `reward_function`; `autoreset`: same-step auto-reset of ended episodes.
    #[new]
    #[pyo3(signature = (config_json, num_envs, seed, threads=None, reward=None, autoreset=true))]
    fn new(
        config_json: &str,
        num_envs: usize,
        seed: u64,
        threads: Option<usize>,
        reward: Option<Py<PyAny>>,
        autoreset: bool,
    ) -> PyResult<Self> {
        let cfg: EnvConfig = serde_json::from_str(config_json).map_err(|e| value_error(format!("env config: {e}")))?;
        cfg.validate().map_err(value_error)?;
        // One per track (`extra_world_names`): the envs split over them as in `racer train`.
        let tracks = match reward {
            None => EnvShared::new_per_track(&cfg, racer_python::PYTHON_REWARDS).map_err(value_error)?,
            Some(f) => {
                let label = Python::attach(|py| {
                    f.bind(py)
                        .getattr("__name__")
                        .map(|n| n.to_string())
                        .unwrap_or_else(|_| "reward_function".into())
                });
                let limit = Duration::from_secs_f64(cfg.reward_time_limit);
                let factory = PythonReward::from_callable(f, format!("<python function {label}>"), limit);
                EnvShared::per_track_with_reward(&cfg, factory).map_err(value_error)?
            }
        };
        let mut env = VecEnv::from_track_set(tracks, num_envs, seed, threads);
        env.set_autoreset(autoreset);
        Ok(Sim { env })
    }

    #[getter]
    fn num_envs(&self) -> usize {
        self.env.num_envs()
    }

    /// `[(name, dtype, shape, low, high)]` in the observation dict's key order.
    fn observation_parts(&self) -> Vec<(String, &'static str, Vec<usize>, f32, f32)> {
        self.env
            .observation_spec()
            .parts
            .iter()
            .map(|p| (p.name.clone(), p.dtype.as_str(), p.shape.clone(), p.low, p.high))
            .collect()
    }

    /// `("discrete", n, [], [])` or `("continuous", dim, low, high)`.
    fn action_spec(&self) -> (&'static str, usize, Vec<f32>, Vec<f32>) {
        match self.env.action_spec() {
            ActionSpec::Discrete { n } => ("discrete", *n, vec![], vec![]),
            ActionSpec::Continuous { low, high } => ("continuous", low.len(), low.clone(), high.clone()),
        }
    }

    /// The env config as JSON, every key filled in.
    fn config_json(&self) -> PyResult<String> {
        serde_json::to_string(self.env.shared().config()).map_err(value_error)
    }

    /// The DeepRacer action space (`model_metadata.json`'s `action_space`) as JSON.
    fn action_space_json(&self) -> PyResult<String> {
        serde_json::to_string(self.env.shared().action_space()).map_err(value_error)
    }

    /// Resets every env (env `i` seeded from `(seed, i)` and rewound to its first start, so
    /// a seed always gives the same episodes) and writes the observations.
    fn reset(&mut self, py: Python<'_>, seed: u64) {
        py.detach(|| {
            for i in 0..self.env.num_envs() {
                self.env.reset_env(i, Some(seed));
            }
        });
    }

    /// Resets env `i` only (after an episode ended without auto-reset).
    #[pyo3(signature = (i, seed=None))]
    fn reset_env(&mut self, py: Python<'_>, i: usize, seed: Option<u64>) -> PyResult<()> {
        self.check_index(i)?;
        py.detach(|| self.env.reset_env(i, seed));
        Ok(())
    }

    /// One step of every env. `actions`: int64 `[n]` (discrete) or float32 `[n·dim]`
    /// (continuous). The results land in the arrays of [`Sim::views`]; returns the indices
    /// of the envs whose episode ended.
    fn step(&mut self, py: Python<'_>, actions: &Bound<'_, PyAny>) -> PyResult<Vec<usize>> {
        let result = if let Ok(a) = actions.extract::<PyReadonlyArray1<'_, i64>>() {
            let a = a.as_slice()?;
            py.detach(|| self.env.step(Actions::Discrete(a)).map(|_| ()))
        } else if let Ok(a) = actions.extract::<PyReadonlyArray1<'_, f32>>() {
            let a = a.as_slice()?;
            py.detach(|| self.env.step(Actions::Continuous(a)).map(|_| ()))
        } else {
            return Err(PyValueError::new_err(
                "actions must be a 1-D numpy array of int64 (discrete) or float32 (continuous)",
            ));
        };
        result.map_err(|e| match e {
            racer_sim::EnvError::Reward(f) => PyRuntimeError::new_err(f.to_string()),
            other => value_error(other),
        })?;
        Ok(self.env.batch().finished.iter().map(|f| f.env_index).collect())
    }

    /// Read-only numpy views of the simulator's own step buffers, valid as long as this
    /// object lives and overwritten by every step and reset (no copy, no per-env object):
    /// `(obs parts, final-obs parts, rewards, terminated, truncated)`, each obs part shaped
    /// `[n, *shape]` in the parts' order.
    #[allow(clippy::type_complexity)]
    fn views<'py>(
        this: Bound<'py, Self>,
    ) -> PyResult<(
        Vec<Bound<'py, PyAny>>,
        Vec<Bound<'py, PyAny>>,
        Bound<'py, PyAny>,
        Bound<'py, PyAny>,
        Bound<'py, PyAny>,
    )> {
        let me = this.borrow();
        let spec = me.env.observation_spec().clone();
        let b = me.env.batch();
        let n = me.env.num_envs();
        let container = this.clone().into_any();
        let parts = |batch: &racer_sim::ObsBatch| -> PyResult<Vec<Bound<'py, PyAny>>> {
            spec.parts
                .iter()
                .map(|p| {
                    let mut shape = vec![n];
                    shape.extend(&p.shape);
                    // SAFETY: the batch buffers are allocated once when the VecEnv is built
                    // and never reallocated; `container` (this Sim) keeps them alive.
                    let a = unsafe {
                        match p.dtype {
                            ObsDtype::U8 => view(&batch.u8_data, batch.u8_len, p.offset, &shape, &container)?,
                            ObsDtype::F32 => view(&batch.f32_data, batch.f32_len, p.offset, &shape, &container)?,
                        }
                    };
                    Ok(a)
                })
                .collect()
        };
        let obs = parts(&b.obs)?;
        let final_obs = parts(&b.final_obs)?;
        // SAFETY: as above (rewards, terminated and truncated are sized once).
        let (r, t, u) = unsafe {
            (
                view(&b.rewards, 1, 0, &[n], &container)?,
                view(&b.terminated, 1, 0, &[n], &container)?,
                view(&b.truncated, 1, 0, &[n], &container)?,
            )
        };
        Ok((obs, final_obs, r, t, u))
    }

    /// The episode summaries of the last step's ended episodes: `[(env, return, length,
    /// {metric: value})]`.
    fn finished<'py>(&self, py: Python<'py>) -> PyResult<Vec<Finished<'py>>> {
        self.env
            .batch()
            .finished
            .iter()
            .map(|f| {
                let d = PyDict::new(py);
                for (k, v) in &f.metrics {
                    d.set_item(*k, *v)?;
                }
                Ok((f.env_index, f.episode_return, f.length, d))
            })
            .collect()
    }

    /// The AWS reward params of env `i`'s last step, as a reward function receives them.
    fn params<'py>(&self, py: Python<'py>, i: usize) -> PyResult<Bound<'py, PyDict>> {
        self.check_index(i)?;
        racer_python::params_dict(py, self.env.envs()[i].params())
    }

    /// Env `i`'s episode status (`in_progress`, `lap_complete`, `off_track`, …).
    fn episode_status(&self, i: usize) -> PyResult<&'static str> {
        self.check_index(i)?;
        Ok(self.env.envs()[i].status().as_str())
    }

    /// Env `i`'s car: `(x, y, yaw)` of base_link, m and radians.
    fn car_pose(&self, i: usize) -> PyResult<(f64, f64, f64)> {
        self.check_index(i)?;
        let p = self.env.envs()[i].car().pose;
        Ok((p.pos.x, p.pos.y, p.yaw))
    }

    /// The current direction's track of env `i`: `(centre, inner, outer)` borders as
    /// `[(x, y)]` lists.
    #[allow(clippy::type_complexity)]
    fn track_lines(&self, i: usize) -> PyResult<(Vec<[f64; 2]>, Vec<[f64; 2]>, Vec<[f64; 2]>)> {
        self.check_index(i)?;
        let t = self.env.envs()[i].track();
        let pts = |l: &racer_sim::track::TrackLine| l.points().iter().map(|p| [p.x, p.y]).collect();
        Ok((pts(t.center()), pts(t.inner_border()), pts(t.outer_border())))
    }

    /// `racer probe`: the params of a car whose base_link is at `(x, y)` with heading
    /// `heading_deg`, on the first step of an episode started at waypoint 0. Env 0 is used
    /// and must be reset afterwards.
    fn probe<'py>(&mut self, py: Python<'py>, x: f64, y: f64, heading_deg: f64) -> PyResult<Bound<'py, PyDict>> {
        let pose = Pose {
            pos: racer_sim::geometry::Vec2::new(x, y),
            yaw: heading_deg.to_radians(),
        };
        let p = self.env.envs_mut()[0].probe(pose).clone();
        racer_python::params_dict(py, &p)
    }
}

impl Sim {
    fn check_index(&self, i: usize) -> PyResult<()> {
        if i < self.env.num_envs() {
            Ok(())
        } else {
            Err(PyValueError::new_err(format!(
                "env index {i} out of range (0..{})",
                self.env.num_envs()
            )))
        }
    }
}

/// A read-only `[shape]` numpy view of `data`, whose rows are `row_len` elements long, of the
/// part at `offset` in every row (rows are `shape[0]`).
///
/// # Safety
/// `data` must not be reallocated or freed while `container` lives.
unsafe fn view<'py, T: numpy::Element>(
    data: &[T],
    row_len: usize,
    offset: usize,
    shape: &[usize],
    container: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyAny>> {
    use numpy::ndarray::{ArrayViewD, IxDyn, ShapeBuilder};
    let mut strides = vec![0usize; shape.len()];
    let mut s = 1;
    for k in (1..shape.len()).rev() {
        strides[k] = s;
        s *= shape[k];
    }
    strides[0] = row_len;
    let rows = shape[0];
    let need = if rows == 0 {
        0
    } else {
        (rows - 1) * row_len + offset + s
    };
    if need > data.len() {
        return Err(PyRuntimeError::new_err("observation layout does not fit its buffer"));
    }
    let v = unsafe { ArrayViewD::from_shape_ptr(IxDyn(shape).strides(IxDyn(&strides)), data.as_ptr().add(offset)) };
    let a = unsafe { numpy::PyArrayDyn::<T>::borrow_from_array(&v, container.clone()) };
    a.getattr("flags")?.setattr("writeable", false)?;
    Ok(a.into_any())
}

/// The names of the tracks built into racer.
#[pyfunction]
fn track_names() -> Vec<String> {
    racer_sim::track::builtin_track_names()
        .into_iter()
        .map(String::from)
        .collect()
}

/// The default env config, as JSON.
#[pyfunction]
fn default_config_json() -> PyResult<String> {
    serde_json::to_string(&EnvConfig::default()).map_err(value_error)
}

/// The race types (racer-sim's `RaceType::ALL`, the one place they are named) as JSON:
/// `[[name, {number_of_obstacles, number_of_bot_cars, reward_function}], ...]` in the
/// paper's order.
#[pyfunction]
fn race_types_json() -> PyResult<String> {
    let table: Vec<serde_json::Value> = racer_sim::scenario::RaceType::ALL
        .iter()
        .map(|i| {
            serde_json::json!([i.name, {
                "number_of_obstacles": i.obstacles,
                "number_of_bot_cars": i.bots,
                "reward_function": i.reward,
            }])
        })
        .collect();
    serde_json::to_string(&table).map_err(value_error)
}

/// The env config of a TOML file (a simulator TOML), as JSON; a relative reward file is
/// resolved against the file's folder.
#[pyfunction]
fn config_json_from_toml(path: &str) -> PyResult<String> {
    let cfg = EnvConfig::from_toml_file(std::path::Path::new(path)).map_err(value_error)?;
    serde_json::to_string(&cfg).map_err(value_error)
}

#[pymodule]
fn _racer(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Sim>()?;
    m.add_function(wrap_pyfunction!(track_names, m)?)?;
    m.add_function(wrap_pyfunction!(default_config_json, m)?)?;
    m.add_function(wrap_pyfunction!(race_types_json, m)?)?;
    m.add_function(wrap_pyfunction!(config_json_from_toml, m)?)?;
    Ok(())
}
