//! `racer export`: a checkpoint as a DeepRacer model folder and car upload (see [`crate::export`]).

use std::path::PathBuf;

#[derive(clap::Args)]
pub struct ExportArgs {
    /// Checkpoint JSON (`RUN_DIR/<stage>/checkpoints/iter_NNNNNN.json`, or a stage's DONE target).
    checkpoint: PathBuf,
    /// Output folder; the car upload is written beside it as FOLDER.tar.gz.
    #[arg(long)]
    out: PathBuf,
    /// Experiment or environment TOML the agent was trained with [default: the stage's
    /// config.toml beside checkpoints/, else the checkpoint's model_metadata].
    #[arg(long)]
    config: Option<PathBuf>,
}

pub fn run(args: ExportArgs) -> anyhow::Result<()> {
    let e = crate::export::export(&args.checkpoint, args.config.as_deref(), &args.out)?;
    println!(
        "wrote {}: model_metadata.json, agent/model.pb, model.onnx",
        e.dir.display()
    );
    println!("wrote {} (upload this to the car)", e.tarball.display());
    let names: Vec<&str> = e.inputs.iter().map(|(n, _)| n.as_str()).collect();
    let shapes: Vec<String> = e
        .inputs
        .iter()
        .map(|(_, s)| format!("[{}]", s.iter().map(|d| d.to_string()).collect::<Vec<_>>().join(",")))
        .collect();
    println!(
        "inputs {} with shapes {}; output {}",
        names.join(","),
        shapes.join(","),
        crate::export::OUTPUT_NAME
    );
    Ok(())
}
