//! `racer train`: one experiment into one stage directory.

use crate::experiment::{resolve_init_path, Experiment};
use crate::training::train_stage;
use std::path::{Path, PathBuf};

#[derive(clap::Args)]
pub struct TrainArgs {
    /// Experiment TOML: `name`, `seed`, `num_envs`, `iterations`, `init_from`, `race_type`,
    /// `[env]`, `[ppo]`, `[policy]` (see configs/paper.toml for the keys; a manifest's
    /// experiment tables have the same form).
    #[arg(required_unless_present = "drfc", conflicts_with = "drfc")]
    config: Option<PathBuf>,
    /// Train a DeepRacer-for-Cloud model folder instead (model_metadata.json,
    /// hyperparameters.json, reward_function.py, run.env), as `racer import-drfc` maps it.
    #[arg(long)]
    drfc: Option<PathBuf>,
    /// Iterations of a --drfc run (DRfC itself trains until stopped).
    #[arg(long, default_value_t = 100, requires = "drfc")]
    iterations: u64,
    /// Stage directory (default: runs/<name>). Gets config.toml, progress.csv/jsonl,
    /// TensorBoard events, checkpoints/ and DONE.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Continue from the latest checkpoint in OUT/checkpoints (exact: same weights as an
    /// uninterrupted run). Without it, an OUT that has checkpoints is an error.
    #[arg(long)]
    resume: bool,
    #[command(flatten)]
    view: crate::view::ViewFlags,
}

pub fn run(args: TrainArgs) -> anyhow::Result<()> {
    let exp = match (&args.config, &args.drfc) {
        (Some(config), _) => Experiment::from_file(config)?,
        (None, Some(dir)) => {
            let (exp, text) = crate::commands::import_drfc::import_validated(dir, None, args.iterations)?;
            let mapped = text.lines().take_while(|l| l.starts_with('#')).count();
            println!(
                "{}: imported from {} ({mapped} comment lines list what maps where)",
                exp.name,
                dir.display()
            );
            exp
        }
        (None, None) => unreachable!("clap requires CONFIG or --drfc"),
    };
    let out = args.out.unwrap_or_else(|| Path::new("runs").join(&exp.name));
    let init = exp
        .init_from
        .as_deref()
        .map(|p| resolve_init_path(Path::new(p)))
        .transpose()?;
    crate::view::serve_while(&args.view, crate::view::run_dir::RunDir::stage(&out), || {
        train_stage(&exp, init.as_deref(), &out, args.resume)
    })?;
    Ok(())
}
