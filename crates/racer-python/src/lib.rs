//! # racer-python
//!
//! The DeepRacer user's own `def reward_function(params): ... return float(reward)`, called
//! from racer-sim's environments through CPython (pyo3), with no subprocess per step.
//!
//! - In the `racer` program the interpreter is embedded: the program passes
//!   [`PythonRewardProvider`] to racer-sim wherever it builds an env, so any
//!   `reward_function = "some/file.py"` in a config loads the file (the interpreter starts on
//!   the first such load).
//! - In the Python package (`racer-py`) the host interpreter is used, and a Python callable
//!   can be passed directly ([`PythonReward::from_callable`]).
//!
//! What a reward function receives is [`params_dict`]: every key of [`RewardParams`] under
//! its AWS name, with the AWS types (floats, bools, `closest_waypoints` a list of two ints,
//! `waypoints` and `objects_location` lists of `(x, y)` tuples). Each call gets fresh lists,
//! so a function that mutates them cannot change what the next step sees.
//!
//! A failing function (an exception, a return value that is not a finite number, a call
//! longer than `reward_time_limit`) becomes a [`RewardError`] carrying the Python traceback;
//! racer-sim adds the track, episode, step and params, and the run stops with that message.
//!
//! Envs step on several threads; each call takes the GIL, so the Python part of a step runs
//! one env at a time while the others render their cameras.

use pyo3::intern;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList, PyTuple};
use racer_sim::reward::{RewardError, RewardFactory, RewardFn, RewardInput, RewardProvider};
use racer_sim::RewardParams;
use std::ffi::CString;
use std::path::Path;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Largest reward file read (a console reward function is a few kB).
const MAX_SOURCE_BYTES: u64 = 1 << 20;

/// racer-sim's [`RewardProvider`] for `*.py` reward files. The interpreter starts on the
/// first load of a reward file.
pub struct PythonRewardProvider;

/// The provider, to pass where an env is built (`EnvShared::with_provider`).
pub const PYTHON_REWARDS: &PythonRewardProvider = &PythonRewardProvider;

impl RewardProvider for PythonRewardProvider {
    fn load(&self, file: &Path, time_limit: Duration) -> Result<Arc<dyn RewardFactory>, RewardError> {
        Ok(PythonReward::from_file(file, time_limit)?)
    }
}

/// A loaded Python reward function: the callable and its time limit. One per
/// [`racer_sim::EnvShared`]; every env gets its own [`RewardFn`] from it.
pub struct PythonReward {
    func: Py<PyAny>,
    /// Where it came from, for messages (`rewards/my_reward.py`, `<callable f>`).
    label: String,
    limit: Duration,
}

impl PythonReward {
    /// Reads and runs `path` as a module and takes its `reward_function`. A syntax error, an
    /// exception at import, or a file without a callable `reward_function` is an error that
    /// names the file (and the line, for syntax errors).
    pub fn from_file(path: &Path, limit: Duration) -> Result<Arc<Self>, RewardError> {
        let label = path.display().to_string();
        let bad = |m: String| RewardError::new(format!("reward file {label}: {m}"));
        let meta = std::fs::metadata(path).map_err(|e| bad(format!("cannot read it ({e})")))?;
        if !meta.is_file() {
            return Err(bad("not a regular file".into()));
        }
        if meta.len() > MAX_SOURCE_BYTES {
            return Err(bad(format!(
                "{} bytes; a reward file is at most {} kB of Python",
                meta.len(),
                MAX_SOURCE_BYTES >> 10
            )));
        }
        let source = std::fs::read_to_string(path).map_err(|e| bad(format!("cannot read it as UTF-8 text ({e})")))?;
        Self::from_source(&source, &label, limit)
    }

    /// Like [`PythonReward::from_file`] for source text; `label` stands for the file in
    /// tracebacks and messages.
    pub fn from_source(source: &str, label: &str, limit: Duration) -> Result<Arc<Self>, RewardError> {
        static MODULES: AtomicUsize = AtomicUsize::new(0);
        let bad = |m: String| RewardError::new(format!("reward file {label}: {m}"));
        let code = CString::new(source).map_err(|_| bad("contains a NUL byte".into()))?;
        let file = CString::new(label).map_err(|_| bad("its path contains a NUL byte".into()))?;
        let module = CString::new(format!("racer_reward_{}", MODULES.fetch_add(1, Ordering::Relaxed)))
            .expect("no NUL in a generated name");
        Python::initialize();
        Python::attach(|py| {
            let m = PyModule::from_code(py, &code, &file, &module).map_err(|e| {
                bad(format!(
                    "loading it failed:\n{}{}",
                    format_exception(py, &e),
                    missing_module_hint(py, &e)
                ))
            })?;
            let f = m.getattr("reward_function").map_err(|_| {
                bad(
                    "defines no `reward_function`; expected `def reward_function(params): ... return float(reward)`"
                        .into(),
                )
            })?;
            if !f.is_callable() {
                return Err(bad(format!("`reward_function` is a {}, not a function", type_name(&f))));
            }
            Ok(Arc::new(PythonReward {
                func: f.unbind(),
                label: label.to_string(),
                limit,
            }))
        })
    }

    /// Wraps a Python callable (the Python package's `reward_function=` argument).
    pub fn from_callable(func: Py<PyAny>, label: String, limit: Duration) -> Arc<Self> {
        Arc::new(PythonReward { func, label, limit })
    }

    /// Where the function came from.
    pub fn label(&self) -> &str {
        &self.label
    }
}

impl RewardFactory for PythonReward {
    fn make(&self) -> Box<dyn RewardFn> {
        let func = Python::attach(|py| self.func.clone_ref(py));
        Box::new(PythonRewardFn {
            func,
            label: self.label.clone(),
            limit: self.limit,
            waypoints: Vec::new(),
        })
    }
}

/// One env's handle on the function, with its cache of waypoint tuples.
struct PythonRewardFn {
    func: Py<PyAny>,
    label: String,
    limit: Duration,
    /// `(address of the track's waypoint vector, its (x, y) tuples)`, one per driving
    /// direction seen: the tuples are immutable, so they are built once per track and put
    /// into a fresh list at every call.
    waypoints: Vec<(usize, Vec<Py<PyTuple>>)>,
}

impl RewardFn for PythonRewardFn {
    fn name(&self) -> &'static str {
        "python"
    }

    fn reward(&mut self, input: &RewardInput<'_>) -> Result<f64, RewardError> {
        Python::attach(|py| {
            let key = Arc::as_ptr(&input.params.waypoints) as usize;
            let pos = match self.waypoints.iter().position(|(k, _)| *k == key) {
                Some(i) => i,
                None => {
                    let tuples = input
                        .params
                        .waypoints
                        .iter()
                        .map(|w| PyTuple::new(py, w).map(Bound::unbind))
                        .collect::<PyResult<Vec<_>>>()
                        .map_err(|e| RewardError::new(format_exception(py, &e)))?;
                    self.waypoints.push((key, tuples));
                    self.waypoints.len() - 1
                }
            };
            let waypoints = &self.waypoints[pos].1;
            let params = params_dict_with(py, input.params, waypoints)
                .map_err(|e| RewardError::new(format!("building params: {}", format_exception(py, &e))))?;
            let start = Instant::now();
            let out = self.func.call1(py, (params,));
            let took = start.elapsed();
            let out = out.map_err(|e| {
                RewardError::new(format!(
                    "{} raised an exception:\n{}",
                    self.label,
                    format_exception(py, &e)
                ))
            })?;
            if took > self.limit {
                return Err(RewardError::new(format!(
                    "{} took {:.3} s for one step; the limit is {} s (env.reward_time_limit). \
                     A reward function runs every step: it must take microseconds, not seconds",
                    self.label,
                    took.as_secs_f64(),
                    self.limit.as_secs_f64()
                )));
            }
            to_reward(out.bind(py)).map_err(|m| RewardError::new(format!("{} {m}", self.label)))
        })
    }
}

/// The function's return value as a reward: a finite number (a float, an int, a numpy
/// scalar; not a bool, a string or None).
/// For an import that failed: which interpreter looked, and how to install the module into
/// it (the `racer` command runs reward files in the Python it was started from, the binary
/// built from source in the Python it was built against).
fn missing_module_hint(py: Python<'_>, e: &PyErr) -> String {
    if !e.is_instance_of::<pyo3::exceptions::PyImportError>(py) {
        return String::new();
    }
    let sys = match py.import("sys") {
        Ok(sys) => sys,
        Err(_) => return String::new(),
    };
    let get = |name: &str| sys.getattr(name).map(|v| v.to_string()).unwrap_or_else(|_| "?".into());
    let (exe, version, prefix) = (get("executable"), get("version"), get("prefix"));
    let version = version.split_whitespace().next().unwrap_or("?").to_string();
    let module = e
        .value(py)
        .getattr("name")
        .ok()
        .filter(|n| !n.is_none())
        .map(|n| n.to_string())
        .unwrap_or_else(|| "the module".into());
    format!(
        "\nThe reward file runs in Python {version} ({exe}, environment {prefix}), which cannot import \
         {module}; install it there: {exe} -m pip install {module}"
    )
}

fn to_reward(v: &Bound<'_, PyAny>) -> Result<f64, String> {
    let shown = || {
        v.repr()
            .map(|r| r.to_string())
            .unwrap_or_else(|_| "?".into())
            .chars()
            .take(80)
            .collect::<String>()
    };
    if v.is_instance_of::<pyo3::types::PyBool>() || v.is_none() || v.is_instance_of::<pyo3::types::PyString>() {
        return Err(format!(
            "returned {} ({}); expected a number, e.g. `return float(reward)`",
            shown(),
            type_name(v)
        ));
    }
    let x: f64 = v.extract().map_err(|_| {
        format!(
            "returned {} ({}); expected a number, e.g. `return float(reward)`",
            shown(),
            type_name(v)
        )
    })?;
    if !x.is_finite() {
        return Err(format!(
            "returned {x}; expected a finite number (a NaN or infinite reward would poison the learner)"
        ));
    }
    Ok(x)
}

fn type_name(v: &Bound<'_, PyAny>) -> String {
    v.get_type()
        .name()
        .map(|n| n.to_string())
        .unwrap_or_else(|_| "?".into())
}

/// An exception with its traceback, as Python prints it.
pub fn format_exception(py: Python<'_>, e: &PyErr) -> String {
    let formatted = (|| -> PyResult<String> {
        let tb = py.import("traceback")?;
        let lines = tb.call_method1("format_exception", (e.get_type(py), e.value(py), e.traceback(py)))?;
        pyo3::types::PyString::new(py, "")
            .call_method1("join", (lines,))?
            .extract()
    })();
    formatted.unwrap_or_else(|_| e.to_string()).trim_end().to_string()
}

/// The AWS `params` dict for `p` (what a reward function receives).
pub fn params_dict<'py>(py: Python<'py>, p: &RewardParams) -> PyResult<Bound<'py, PyDict>> {
    let tuples = p
        .waypoints
        .iter()
        .map(|w| PyTuple::new(py, w).map(Bound::unbind))
        .collect::<PyResult<Vec<_>>>()?;
    params_dict_with(py, p, &tuples)
}

fn params_dict_with<'py>(py: Python<'py>, p: &RewardParams, waypoints: &[Py<PyTuple>]) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item(intern!(py, "all_wheels_on_track"), p.all_wheels_on_track)?;
    d.set_item(intern!(py, "x"), p.x)?;
    d.set_item(intern!(py, "y"), p.y)?;
    d.set_item(intern!(py, "heading"), p.heading)?;
    d.set_item(intern!(py, "distance_from_center"), p.distance_from_center)?;
    d.set_item(intern!(py, "is_left_of_center"), p.is_left_of_center)?;
    d.set_item(intern!(py, "track_width"), p.track_width)?;
    d.set_item(intern!(py, "track_length"), p.track_length)?;
    d.set_item(
        intern!(py, "waypoints"),
        PyList::new(py, waypoints.iter().map(|t| t.bind(py)))?,
    )?;
    d.set_item(intern!(py, "closest_waypoints"), PyList::new(py, p.closest_waypoints)?)?;
    d.set_item(intern!(py, "progress"), p.progress)?;
    d.set_item(intern!(py, "steps"), p.steps)?;
    d.set_item(intern!(py, "speed"), p.speed)?;
    d.set_item(intern!(py, "steering_angle"), p.steering_angle)?;
    d.set_item(intern!(py, "is_offtrack"), p.is_offtrack)?;
    d.set_item(intern!(py, "is_crashed"), p.is_crashed)?;
    d.set_item(intern!(py, "is_reversed"), p.is_reversed)?;
    d.set_item(intern!(py, "projection_distance"), p.projection_distance)?;
    d.set_item(intern!(py, "closest_objects"), PyList::new(py, p.closest_objects)?)?;
    let locations = p
        .objects_location
        .iter()
        .map(|o| PyTuple::new(py, o))
        .collect::<PyResult<Vec<_>>>()?;
    d.set_item(intern!(py, "objects_location"), PyList::new(py, locations)?)?;
    d.set_item(
        intern!(py, "objects_left_of_center"),
        PyList::new(py, &p.objects_left_of_center)?,
    )?;
    d.set_item(intern!(py, "objects_distance"), PyList::new(py, &p.objects_distance)?)?;
    d.set_item(
        intern!(py, "objects_distance_from_center"),
        PyList::new(py, &p.objects_distance_from_center)?,
    )?;
    d.set_item(intern!(py, "objects_speed"), PyList::new(py, &p.objects_speed)?)?;
    d.set_item(intern!(py, "objects_heading"), PyList::new(py, &p.objects_heading)?)?;
    d.set_item(intern!(py, "object_in_camera"), p.object_in_camera)?;
    d.set_item(intern!(py, "sim_time"), p.sim_time)?;
    Ok(d)
}

#[cfg(test)]
mod tests {
    use super::*;
    use racer_sim::EpisodeStatus;

    fn input(p: &RewardParams) -> RewardInput<'_> {
        RewardInput {
            params: p,
            status: EpisodeStatus::InProgress,
            max_speed: 1.0,
        }
    }

    fn params() -> RewardParams {
        RewardParams {
            track_width: 1.0,
            distance_from_center: 0.05,
            waypoints: Arc::new(vec![[0.0, 0.0], [1.0, 0.5]]),
            closest_waypoints: [0, 1],
            steps: 3.0,
            ..RewardParams::default()
        }
    }

    fn load(src: &str) -> Result<Arc<PythonReward>, RewardError> {
        PythonReward::from_source(src, "test_reward.py", Duration::from_secs(1))
    }

    #[test]
    fn the_function_sees_aws_types() {
        let src = r#"
def reward_function(params):
    assert isinstance(params["closest_waypoints"], list) and params["closest_waypoints"] == [0, 1]
    assert all(isinstance(i, int) for i in params["closest_waypoints"])
    assert params["waypoints"] == [(0.0, 0.0), (1.0, 0.5)]
    assert isinstance(params["waypoints"][1], tuple)
    assert params["all_wheels_on_track"] is False
    assert isinstance(params["steps"], float) and params["steps"] == 3.0
    assert params["objects_location"] == []
    params["waypoints"].clear()  # must not leak into the next call
    return params["distance_from_center"] * 2
"#;
        let mut f = load(src).unwrap().make();
        let p = params();
        for _ in 0..3 {
            assert_eq!(f.reward(&input(&p)).unwrap(), 0.1);
        }
    }

    #[test]
    fn bad_functions_get_clear_errors() {
        let e = load("def reward_function(params)\n    return 1.0\n").err().unwrap();
        assert!(e.message.contains("SyntaxError") && e.message.contains("line 1"), "{e}");
        let e = load("def reward(params):\n    return 1.0\n").err().unwrap();
        assert!(e.message.contains("defines no `reward_function`"), "{e}");
        let e = load("reward_function = 3\n").err().unwrap();
        assert!(e.message.contains("is a int, not a function"), "{e}");
        // A missing module names itself, the interpreter that looked, and the install command.
        let e = load("import no_such_module_xyz\ndef reward_function(params):\n    return 1.0\n")
            .err()
            .unwrap();
        let exe = Python::attach(|py| py.import("sys").unwrap().getattr("executable").unwrap().to_string());
        assert!(e.message.contains("No module named 'no_such_module_xyz'"), "{e}");
        assert!(
            e.message.contains(&format!("{exe} -m pip install no_such_module_xyz")),
            "{e}"
        );
        let e = load("def reward_function(params):\n    return 1.0\nraise ValueError('x')\n")
            .err()
            .unwrap();
        assert!(
            !e.message.contains("pip install"),
            "only an import error gets the hint: {e}"
        );

        let p = params();
        let call = |src: &str| load(src).unwrap().make().reward(&input(&p)).unwrap_err().message;
        let m = call("def reward_function(params):\n    return 1 / 0\n");
        assert!(m.contains("ZeroDivisionError") && m.contains("line 2"), "{m}");
        let m = call("def reward_function(params):\n    return 'fast'\n");
        assert!(m.contains("returned 'fast' (str)"), "{m}");
        let m = call("def reward_function(params):\n    return None\n");
        assert!(m.contains("returned None"), "{m}");
        let m = call("def reward_function(params):\n    return float('nan')\n");
        assert!(m.contains("returned NaN") && m.contains("finite"), "{m}");
        let m = call("def reward_function(params):\n    return float('inf')\n");
        assert!(m.contains("returned inf"), "{m}");
    }

    #[test]
    fn a_slow_function_is_stopped_with_its_time() {
        let f = PythonReward::from_source(
            "import time\ndef reward_function(params):\n    time.sleep(0.3)\n    return 1.0\n",
            "slow.py",
            Duration::from_millis(100),
        )
        .unwrap();
        let m = f.make().reward(&input(&params())).unwrap_err().message;
        assert!(m.contains("slow.py took 0.3") && m.contains("limit is 0.1 s"), "{m}");
    }

    #[test]
    fn numbers_of_every_kind_are_rewards() {
        let p = params();
        for (src, want) in [("3", 3.0), ("2.5", 2.5), ("-1", -1.0)] {
            let code = format!("def reward_function(params):\n    return {src}\n");
            assert_eq!(load(&code).unwrap().make().reward(&input(&p)).unwrap(), want);
        }
        let m = load("def reward_function(params):\n    return True\n")
            .unwrap()
            .make()
            .reward(&input(&p))
            .unwrap_err()
            .message;
        assert!(m.contains("(bool)"), "{m}");
    }
}
