//! `racer import-drfc`: a DRfC model folder as a racer experiment TOML (see [`crate::drfc`]).

use crate::drfc;
use crate::experiment::{Experiment, Origin};
use anyhow::Context;
use std::path::{Path, PathBuf};

#[derive(clap::Args)]
pub struct ImportDrfcArgs {
    /// The DRfC folder: model_metadata.json, reward_function.py, and optionally
    /// hyperparameters.json and run.env (DRfC's custom_files plus its run.env).
    dir: PathBuf,
    /// Where to write the experiment TOML (default: print it).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Experiment name (default: the folder's name).
    #[arg(long)]
    name: Option<String>,
    /// PPO iterations to train (DRfC trains until stopped).
    #[arg(long, default_value_t = 100)]
    iterations: u64,
}

/// The experiment name a folder gets: its name, with anything but letters, digits, '_' and
/// '-' replaced by '_'.
pub fn default_name(dir: &Path) -> String {
    let base = std::path::absolute(dir)
        .ok()
        .and_then(|d| d.file_name().map(|n| n.to_string_lossy().to_string()))
        .unwrap_or_else(|| "drfc".into());
    base.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '_' || c == '-' {
                c
            } else {
                '_'
            }
        })
        .collect()
}

/// Imports `dir` and validates the result as any experiment is validated (the track, the
/// sensors, the reward file, the PPO values), citing the generated TOML's lines.
pub fn import_validated(dir: &Path, name: Option<&str>, iterations: u64) -> anyhow::Result<(Experiment, String)> {
    let name = name.map(String::from).unwrap_or_else(|| default_name(dir));
    let imported = drfc::import(dir, &name, iterations)?;
    let text = imported.to_toml(dir)?;
    let label = format!("{} (imported)", dir.display());
    let table: toml::Table = text.parse().context("re-reading the imported experiment")?;
    let origin = Origin::whole_file(&label, &text, format!("experiment `{name}`"));
    let exp = Experiment::from_table_in(&table, &origin)?;
    exp.validate(&origin, true)?;
    Ok((exp, text))
}

pub fn run(args: ImportDrfcArgs) -> anyhow::Result<()> {
    let (_, text) = import_validated(&args.dir, args.name.as_deref(), args.iterations)?;
    match &args.out {
        Some(out) => {
            racer_rl::files::write_atomic(out, text.as_bytes())?;
            eprintln!(
                "wrote {} (train it with `racer train {}`)",
                out.display(),
                out.display()
            );
        }
        None => print!("{text}"),
    }
    Ok(())
}
