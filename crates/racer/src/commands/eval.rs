//! `racer eval`: one checkpoint on one scenario (the final evaluation's protocol).

use crate::evaluation::{eval_cell, write_results};
use crate::results::EvalResults;
use crate::simtrace::EvaluationTraces;
use racer_sim::scenario::EvalProtocol;
use std::path::PathBuf;

/// Evaluates a checkpoint with the final-evaluation protocol: deterministic (argmax)
/// policy, forward direction, episode k of N starting at k/N of the lap, obstacles and bots
/// placed from a fixed seed, at most 100 000 steps per episode. Reports completion rate,
/// mean progress and mean lap time (completed episodes, simulated s) with bootstrap 95 %
/// intervals, and the project criterion (5 consecutive 100 % episodes). Writes
/// results.json and results.md into --out, and each track's sim-trace as DeepRacer-for-Cloud
/// writes an evaluation's: --out/evaluation-<YYYYMMDDHHMMSS>/evaluation-simtrace/0-iteration.csv
/// (episode k = trial k), with --out/model/model_metadata.json, so deepracer-utils'
/// `DeepRacerLog(OUT).load_evaluation_trace()` loads them (one `stream` per track). A new
/// evaluation into the same --out replaces the sim-traces of the previous one.
#[derive(clap::Args)]
pub struct EvalArgs {
    /// A checkpoint JSON (`…/checkpoints/iter_NNNNNN.json`).
    checkpoint: PathBuf,
    /// Track: reInvent2019_wide, reInvent2019_track, Vegas_track, another built-in track
    /// (`racer tracks`) or a waypoint file. Several, comma-separated or repeated, give one
    /// cell each in one results file (e.g. a set of held-out tracks).
    #[arg(long, default_value = "reInvent2019_wide", value_delimiter = ',', num_args = 1..)]
    track: Vec<String>,
    #[command(flatten)]
    race: super::RaceTypeArgs,
    /// Evaluation episodes.
    #[arg(long, default_value_t = 20)]
    episodes: usize,
    /// Seed of obstacle and bot placement.
    #[arg(long, default_value_t = EvalProtocol::FINAL_SEED)]
    seed: u64,
    /// Step cap per episode (at most 100 000).
    #[arg(long, default_value_t = EvalProtocol::MAX_STEPS)]
    max_steps: u64,
    #[command(flatten)]
    agent_env: super::AgentEnvArgs,
    /// Agent name in the table (default: the stage directory's name).
    #[arg(long)]
    agent: Option<String>,
    /// Output directory (default: CHECKPOINT without .json, plus `_eval`, beside it).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Write no sim-traces (results.json and results.md only).
    #[arg(long)]
    no_simtrace: bool,
}

pub fn run(args: EvalArgs) -> anyhow::Result<()> {
    if args.episodes == 0 {
        anyhow::bail!("--episodes must be at least 1");
    }
    if args.max_steps == 0 || args.max_steps > EvalProtocol::MAX_STEPS {
        anyhow::bail!(
            "--max-steps = {}: expected 1 ..= {}",
            args.max_steps,
            EvalProtocol::MAX_STEPS
        );
    }
    let name = args.agent.clone().unwrap_or_else(|| {
        args.checkpoint
            .parent()
            .and_then(|p| p.parent())
            .and_then(|p| p.file_name())
            .and_then(|n| n.to_str())
            .unwrap_or("agent")
            .to_string()
    });
    let agent = args.agent_env.load_agent(&name, &args.checkpoint)?;
    let race_type = args.race.race_type;
    crate::experiment::check_tracks(&args.track, |_, t| format!("--track {t:?}"))?;
    let protocol = EvalProtocol::final_eval(args.episodes, args.seed, args.max_steps);
    let out = args.out.unwrap_or_else(|| {
        let stem = args
            .checkpoint
            .file_stem()
            .and_then(|s| s.to_str())
            .unwrap_or("checkpoint");
        args.checkpoint.with_file_name(format!("{stem}_eval"))
    });
    // Before the episodes: an output directory that cannot be written fails now.
    let mut traces = if args.no_simtrace {
        None
    } else {
        Some(EvaluationTraces::open(&out, &agent.env.model_metadata())?)
    };
    let mut cells = Vec::with_capacity(args.track.len());
    for track in &args.track {
        let native = agent.env.race_type() == race_type && agent.env.world_name == *track;
        cells.push(eval_cell(&agent, race_type, track, native, &protocol, traces.as_mut())?);
    }
    let results = EvalResults {
        checkpoints: vec![(name, args.checkpoint.display().to_string())],
        cells,
    };
    write_results(&out, &results)?;
    println!("wrote {}/results.json and results.md", out.display());
    Ok(())
}
