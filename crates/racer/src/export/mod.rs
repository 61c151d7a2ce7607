//! `racer export`: a checkpoint as a DeepRacer model folder the physical car loads, and its
//! `.tar.gz`: `model_metadata.json`, `model.pb` (a frozen TensorFlow GraphDef, written here
//! from the protobuf schema; no TensorFlow in the build) and `model.onnx` (for everything
//! else). Both graphs take the inputs and give the output under the names the car's software
//! looks up (sources cited at [`input_name`] and [`OUTPUT_NAME`]).

pub mod net;
pub mod onnx;
pub mod proto;
pub mod tf;

/// The input placeholder of a sensor: `main_level/agent/main/online/network_0/<SENSOR>/<SENSOR>`.
/// aws-deepracer-inference-pkg feeds the model through these names, and
/// aws-deepracer-model-optimizer-pkg passes them to OpenVINO's model optimizer as the inputs.
pub fn input_name(sensor: &str) -> String {
    format!("main_level/agent/main/online/network_0/{sensor}/{sensor}")
}

/// The PPO policy output the car reads (action probabilities for a discrete action space,
/// the Gaussian's mean for a continuous one).
pub const OUTPUT_NAME: &str = "main_level/agent/main/online/network_1/ppo_head_0/policy";

use crate::evaluation::agent_env_config;
use anyhow::Context;
use racer_sim::config::EnvConfig;
use std::path::{Path, PathBuf};

/// What `racer export` wrote.
pub struct Exported {
    pub dir: PathBuf,
    pub tarball: PathBuf,
    pub inputs: Vec<(String, Vec<usize>)>,
}

/// The DeepRacer `model_metadata.json` of a model trained with `env` (the keys the car's
/// model loader and DRfC read), with `lidar_config` in the car's form (every key it
/// requires) when the network has a LiDAR input of `lidar_beams` values.
pub fn model_metadata(env: &EnvConfig, lidar_beams: Option<usize>) -> serde_json::Value {
    let mut m = env.model_metadata();
    if let Some(beams) = lidar_beams {
        let (min_angle, max_angle) = if env.lidar.layout == "simapp300" {
            (-150.0, 150.0)
        } else {
            (-180.0, 180.0)
        };
        m["lidar_config"] = serde_json::json!({
            "num_values": beams,
            "num_sectors": beams,
            "min_angle": min_angle,
            "max_angle": max_angle,
            "min_distance": env.lidar.min_range,
            "max_distance": env.lidar.max_range,
            "clipping_distance": env.lidar.max_range,
        });
    }
    m
}

/// Writes `out/model_metadata.json`, `out/agent/model.pb`, `out/model.onnx` and
/// `out.tar.gz` (what the car's upload takes: the metadata at the root and the one `.pb`)
/// for `checkpoint`, trained with the env of `config` (default: the stage's config.toml).
pub fn export(checkpoint: &Path, config: Option<&Path>, out: &Path) -> anyhow::Result<Exported> {
    let (net, _meta) = net::PolicyNet::load(checkpoint)?;
    let env = agent_env_config(checkpoint, config)?;
    std::fs::create_dir_all(out.join("agent")).with_context(|| format!("creating {}", out.display()))?;
    let metadata = serde_json::to_string_pretty(&model_metadata(&env, net.lidar.as_ref().map(|l| l.beams)))?;
    let write = |rel: &str, bytes: &[u8]| racer_rl::files::write_atomic(&out.join(rel), bytes);
    write("model_metadata.json", metadata.as_bytes())?;
    write("agent/model.pb", &tf::graph_def(&net))?;
    write("model.onnx", &onnx::model(&net))?;
    let name = out
        .file_name()
        .map(|n| n.to_string_lossy().to_string())
        .unwrap_or_else(|| "model".into());
    let tarball = out.with_file_name(format!("{name}.tar.gz"));
    racer_rl::files::write_atomic_with(&tarball, |tmp| {
        let f = std::fs::File::create(tmp).map_err(|e| racer_rl::RlError::io(tmp, e))?;
        let gz = flate2::write::GzEncoder::new(f, flate2::Compression::default());
        let mut tar = tar::Builder::new(gz);
        for rel in ["model_metadata.json", "agent/model.pb"] {
            tar.append_path_with_name(out.join(rel), rel)
                .map_err(|e| racer_rl::RlError::io(tmp, e))?;
        }
        tar.into_inner()
            .and_then(|gz| gz.finish())
            .map_err(|e| racer_rl::RlError::io(tmp, e))?;
        Ok(())
    })?;
    Ok(Exported {
        dir: out.to_path_buf(),
        tarball,
        inputs: net
            .inputs()
            .into_iter()
            .map(|(s, shape)| (input_name(s), shape))
            .collect(),
    })
}
