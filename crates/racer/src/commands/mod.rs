//! One module per subcommand.
pub mod bench_learn;
pub mod bench_sim;
pub mod drive;
pub mod eval;
pub mod export;
pub mod import_drfc;
pub mod line;
pub mod pipeline;
pub mod probe;
pub mod race;
pub mod report;
pub mod tracks;
pub mod train;
pub mod video;

use anyhow::Context;
use racer_sim::config::EnvConfig;
use racer_sim::scenario::RaceType;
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

/// Where a command drives (`race`, `video`, `drive`, `probe`): one track, one direction.
#[derive(clap::Args, Debug, Clone)]
pub struct TrackArgs {
    /// Track: a built-in WORLD_NAME or a path to a .npy/.csv waypoint file.
    #[arg(long, default_value = "reInvent2019_wide")]
    pub track: String,
    /// Drive the reversed (clockwise) direction (DR_EVAL_REVERSE_DIRECTION).
    #[arg(long)]
    pub reverse: bool,
}

/// The race type a command drives (`eval`, `race`, `video`, `drive`).
#[derive(clap::Args, Debug, Clone)]
pub struct RaceTypeArgs {
    /// time_trial, object_avoidance or head_to_bot (obstacles, bots and the reward).
    #[arg(long, default_value = "time_trial", value_parser = parse_race_type)]
    pub race_type: RaceType,
}

/// The env a checkpoint trained in, and its randomisation now (`eval`, `race`, `video`).
#[derive(clap::Args, Debug, Clone)]
pub struct AgentEnvArgs {
    /// Experiment or environment TOML the agent was trained with [default: the stage's
    /// config.toml beside checkpoints/, else the checkpoint's model_metadata].
    #[arg(long)]
    pub config: Option<std::path::PathBuf>,
    /// Domain randomisation: `off`, or an env TOML whose `[randomization]` table replaces
    /// the agent's (e.g. configs/randomization.toml) [default: the agent's].
    #[arg(long)]
    pub randomization: Option<String>,
}

impl AgentEnvArgs {
    /// The agent of `checkpoint`, named `name`, with `--randomization` applied.
    pub fn load_agent(&self, name: &str, checkpoint: &Path) -> anyhow::Result<crate::evaluation::Agent> {
        let mut agent = crate::evaluation::Agent::load(name, checkpoint, self.config.as_deref())?;
        apply_randomization(&mut agent.env, self.randomization.as_deref())?;
        Ok(agent)
    }

    /// The env `checkpoint` trained in, with `--randomization` applied.
    pub fn env_of(&self, checkpoint: &Path) -> anyhow::Result<EnvConfig> {
        let mut env = crate::evaluation::agent_env_config(checkpoint, self.config.as_deref())?;
        apply_randomization(&mut env, self.randomization.as_deref())?;
        Ok(env)
    }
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
