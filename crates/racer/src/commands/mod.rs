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

/// `--randomization` of `racer eval` and `racer race`: `off` clears the agent's
/// `[randomization]` table (a nominal evaluation of an agent trained with it); a path takes
/// the `[randomization]` table of that env TOML (e.g. `configs/randomization.toml`), so an
/// agent trained without randomisation can be evaluated with it; none keeps the agent's.
pub fn apply_randomization(env: &mut EnvConfig, arg: Option<&str>) -> anyhow::Result<()> {
    match arg {
        None => {}
        Some("off") => env.randomization = Default::default(),
        Some(path) => env.randomization = load_env_config(Some(Path::new(path)))?.randomization,
    }
    Ok(())
}

/// Parses `--race-type`.
pub fn parse_race_type(s: &str) -> Result<RaceType, String> {
    s.parse()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn randomization_flag_clears_replaces_or_keeps_the_agents_table() {
        let shipped = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/randomization.toml");
        let table = load_env_config(Some(&shipped)).unwrap().randomization;
        assert_ne!(
            table,
            Default::default(),
            "configs/randomization.toml turns something on"
        );
        let mut env = EnvConfig::default();
        apply_randomization(&mut env, shipped.to_str()).unwrap();
        assert_eq!(env.randomization, table);
        apply_randomization(&mut env, None).unwrap();
        assert_eq!(env.randomization, table);
        apply_randomization(&mut env, Some("off")).unwrap();
        assert_eq!(env.randomization, Default::default());
        let e = format!("{:#}", apply_randomization(&mut env, Some("no/such.toml")).unwrap_err());
        assert!(e.contains("no/such.toml"), "{e}");
    }
}
