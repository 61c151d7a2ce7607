//! `racer_train._racer_train`: the training half of the racer Python package (the
//! `racer-deepracer-train` wheel). It links libtorch, which it takes from the `torch` package
//! installed beside it (see build.rs); the simulator half (`racer._racer`) does not, so a gym
//! user never needs torch.
//!
//! - [`trainer::Trainer`] and [`policy::Policy`], wrapped by `racer.Trainer` and `racer.Policy`;
//! - [`cli`], the `racer` command: the whole program (`racer_cli::run`) inside the user's
//!   interpreter, so reward files import what that environment has installed.

use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

mod policy;
mod trainer;

pub(crate) fn value_error(e: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(format!("{e:#}"))
}

/// Runs the racer program on `argv` (`sys.argv`: the program name first) and returns its
/// exit status. The GIL is released while it runs: its envs call Python reward functions
/// from worker threads, each taking the GIL for its call.
#[pyfunction]
fn cli(py: Python<'_>, argv: Vec<String>) -> u8 {
    py.detach(|| racer_cli::run(argv))
}

#[pymodule]
fn _racer_train(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<trainer::Trainer>()?;
    m.add_class::<policy::Policy>()?;
    m.add_function(wrap_pyfunction!(cli, m)?)?;
    Ok(())
}
