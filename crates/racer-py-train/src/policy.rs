//! `racer.Policy`: a checkpoint's network, run by racer-rl itself (the reference the exported
//! `model.pb` / `model.onnx` are checked against, and a way to act from Python).

use crate::value_error;
use numpy::{PyArray2, PyArrayDyn, PyArrayMethods};
use pyo3::exceptions::PyRuntimeError;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use racer_rl::checkpoint::LoadedPolicy;
use racer_rl::policy::{ActionKind, ObsTensors};
use racer_rl::DeviceChoice;
use racer_sim::{ObsBatch, ObsDtype};
use std::path::PathBuf;
use tch::Kind;

#[pyclass(module = "racer_train._racer_train", unsendable)]
pub struct Policy {
    loaded: LoadedPolicy,
}

#[pymethods]
impl Policy {
    /// Loads a checkpoint JSON on the CPU.
    #[new]
    fn new(checkpoint: PathBuf) -> PyResult<Self> {
        let loaded = LoadedPolicy::load(&checkpoint, Some(DeviceChoice::Cpu))
            .map_err(|e| PyRuntimeError::new_err(format!("{}: {e}", checkpoint.display())))?;
        if loaded.policy.frame_stack() > 1 {
            return Err(value_error(format!(
                "{}: a frame-stacking policy (policy.frame_stack = {}) needs the frames before each \
                 observation; Policy.actor_output takes independent observations. Evaluate it with \
                 racer eval or racer.Trainer.evaluate",
                checkpoint.display(),
                loaded.policy.frame_stack()
            )));
        }
        if let Some(h) = loaded.policy.recurrent_dim() {
            return Err(value_error(format!(
                "{}: a recurrent policy (policy.gru_hidden = {h}) needs its memory of the episode; \
                 Policy.actor_output takes independent observations. Evaluate it with racer eval or \
                 racer.Trainer.evaluate",
                checkpoint.display()
            )));
        }
        Ok(Policy { loaded })
    }

    /// The actor's output for a batch of observations (a dict of arrays shaped
    /// `[B, *part shape]` with the env's dtypes): action probabilities `[B, n]` for a discrete
    /// action space, the Gaussian's mean `[B, dim]` for a continuous one (what the exported
    /// graphs' `policy` output gives).
    fn actor_output<'py>(&self, py: Python<'py>, obs: &Bound<'py, PyDict>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let spec = &self.loaded.meta.observation_spec;
        let mut batch: Option<ObsBatch> = None;
        for part in &spec.parts {
            let arr = obs
                .get_item(&part.name)?
                .ok_or_else(|| value_error(format!("observation has no `{}`", part.name)))?;
            let b = arr.getattr("shape")?.get_item(0)?.extract::<usize>()?;
            let batch = batch.get_or_insert_with(|| ObsBatch::zeros(spec, b));
            if batch.num_envs != b {
                return Err(value_error("observation parts have different batch sizes"));
            }
            match part.dtype {
                ObsDtype::U8 => {
                    let a = arr.cast::<PyArrayDyn<u8>>()?.readonly();
                    let row = batch.u8_len;
                    copy_part(
                        &part.name,
                        a.as_slice()?,
                        part.len(),
                        &mut batch.u8_data,
                        row,
                        part.offset,
                    )?;
                }
                ObsDtype::F32 => {
                    let a = arr.cast::<PyArrayDyn<f32>>()?.readonly();
                    let row = batch.f32_len;
                    copy_part(
                        &part.name,
                        a.as_slice()?,
                        part.len(),
                        &mut batch.f32_data,
                        row,
                        part.offset,
                    )?;
                }
            }
        }
        let batch = batch.ok_or_else(|| value_error("empty observation spec"))?;
        let t = ObsTensors::from_batch(&batch, self.loaded.device);
        let out = tch::no_grad(|| self.loaded.policy.forward(&t).dist);
        let out = match self.loaded.policy.action_kind() {
            ActionKind::Discrete(_) => out.softmax(-1, Kind::Float),
            ActionKind::Continuous(_) => out,
        };
        let (rows, cols) = (out.size()[0] as usize, out.size()[1] as usize);
        let flat: Vec<f32> = Vec::<f32>::try_from(out.flatten(0, -1)).map_err(value_error)?;
        let arr = numpy::PyArray1::from_vec(py, flat);
        arr.reshape([rows, cols])
    }
}

/// Copies the rows of one observation part (`len` values each) into the batch buffer `dst`,
/// whose rows are `row_len` long, at `offset` in each row.
fn copy_part<T: Copy>(name: &str, src: &[T], len: usize, dst: &mut [T], row_len: usize, offset: usize) -> PyResult<()> {
    let b = dst.len() / row_len.max(1);
    if src.len() != b * len {
        return Err(value_error(format!(
            "`{name}` has {} values; expected {}",
            src.len(),
            b * len
        )));
    }
    for (i, row) in src.chunks_exact(len.max(1)).enumerate() {
        dst[i * row_len + offset..i * row_len + offset + len].copy_from_slice(row);
    }
    Ok(())
}
