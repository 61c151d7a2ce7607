//! `racer train`: one experiment into one stage directory.

use crate::experiment::{resolve_init_path, Experiment};
use crate::training::train_stage;
use std::path::{Path, PathBuf};

#[derive(clap::Args)]
pub struct TrainArgs {
    /// Experiment TOML: `name`, `seed`, `num_envs`, `iterations`, `init_from`, `race_type`,
    /// `[env]`, `[ppo]`, `[policy]` (see configs/paper.toml for the keys; a manifest's
    /// experiment tables have the same form).
    config: PathBuf,
    /// Stage directory (default: runs/<name>). Gets config.toml, progress.csv/jsonl,
    /// TensorBoard events, checkpoints/ and DONE.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Continue from the latest checkpoint in OUT/checkpoints (exact: same weights as an
    /// uninterrupted run). Without it, an OUT that has checkpoints is an error.
    #[arg(long)]
    resume: bool,
}

pub fn run(args: TrainArgs) -> anyhow::Result<()> {
    let exp = Experiment::from_file(&args.config)?;
    let out = args.out.unwrap_or_else(|| Path::new("runs").join(&exp.name));
    let init = exp
        .init_from
        .as_deref()
        .map(|p| resolve_init_path(Path::new(p)))
        .transpose()?;
    train_stage(&exp, init.as_deref(), &out, args.resume)?;
    Ok(())
}
