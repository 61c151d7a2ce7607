//! One module per subcommand.
pub mod bench_learn;
pub mod bench_sim;
pub mod drive;
pub mod eval;
pub mod export;
pub mod import_drfc;
pub mod pipeline;
pub mod probe;
pub mod race;
pub mod report;
pub mod tracks;
pub mod train;
pub mod video;

use anyhow::Context;
use racer_sim::config::{EnvConfig, RaceType};
use std::path::Path;

/// The environment config a command starts from: a TOML file if given, else the defaults.
pub fn load_env_config(path: Option<&Path>) -> anyhow::Result<EnvConfig> {
    match path {
        Some(p) => EnvConfig::from_toml_file(p).with_context(|| format!("loading environment config {}", p.display())),
        None => Ok(EnvConfig::default()),
    }
}

/// Parses `--race-type`.
pub fn parse_race_type(s: &str) -> Result<RaceType, String> {
    s.parse()
}
