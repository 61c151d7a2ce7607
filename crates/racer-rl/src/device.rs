//! Where the network runs.

use serde::{Deserialize, Serialize};

use crate::RlError;

/// Device selection from config: `auto` picks CUDA when libtorch sees a GPU, else the CPU.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DeviceChoice {
    #[default]
    Auto,
    Cpu,
    Cuda,
}

impl DeviceChoice {
    /// The libtorch device; `cuda` without a usable GPU is an error.
    pub fn resolve(self) -> Result<tch::Device, RlError> {
        match self {
            DeviceChoice::Auto => Ok(tch::Device::cuda_if_available()),
            DeviceChoice::Cpu => Ok(tch::Device::Cpu),
            DeviceChoice::Cuda => {
                if tch::Cuda::is_available() {
                    Ok(tch::Device::Cuda(0))
                } else {
                    Err(RlError::CudaUnavailable)
                }
            }
        }
    }
}

impl std::str::FromStr for DeviceChoice {
    type Err = RlError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "auto" => Ok(DeviceChoice::Auto),
            "cpu" => Ok(DeviceChoice::Cpu),
            "cuda" => Ok(DeviceChoice::Cuda),
            other => Err(RlError::Config(format!(
                "device must be auto, cpu or cuda, not '{other}'"
            ))),
        }
    }
}
