//! The outer training loop the `racer` program drives: iterations, evaluation every
//! `eval_interval` iterations on a separate env, checkpoints every `checkpoint_interval`
//! iterations and at the end, and one metrics row per iteration.

use std::path::PathBuf;

use racer_sim::vector::VectorEnv;
use serde::{Deserialize, Serialize};

use crate::eval::{evaluate, EvalStats};
use crate::metrics::MetricsLogger;
use crate::ppo::{IterationStats, Trainer};
use crate::RlError;

/// Schedule of a run (paper Table 3: evaluation and checkpoint every 10 iterations).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RunOptions {
    /// Stop when the trainer has completed this many iterations (counting resumed ones).
    pub iterations: u64,
    /// Evaluate every this many iterations (10); 0 never.
    pub eval_interval: u64,
    /// Episodes per evaluation (deterministic actions).
    pub eval_episodes: usize,
    /// Seed of the evaluation env's reset.
    pub eval_seed: u64,
    /// Checkpoint every this many iterations (10) and at the end; 0 only at the end.
    pub checkpoint_interval: u64,
    /// Where checkpoints go (`iter_000010.{json,safetensors,adam.safetensors}`); None: none.
    pub checkpoint_dir: Option<PathBuf>,
    /// DeepRacer `model_metadata.json` fields stored in every checkpoint.
    pub model_metadata: Option<serde_json::Value>,
}

impl Default for RunOptions {
    fn default() -> Self {
        RunOptions {
            iterations: 200,
            eval_interval: 10,
            eval_episodes: 5,
            eval_seed: 1_000_000,
            checkpoint_interval: 10,
            checkpoint_dir: None,
            model_metadata: None,
        }
    }
}

/// Trains until `opts.iterations`, logging every iteration (with `eval/*` scalars on
/// evaluation iterations) and checkpointing. `on_iteration` sees every iteration's stats
/// (for progress bars). Returns the last checkpoint's JSON path.
pub fn run(
    trainer: &mut Trainer,
    env: &mut dyn VectorEnv,
    mut eval_env: Option<&mut dyn VectorEnv>,
    mut logger: Option<&mut MetricsLogger>,
    opts: &RunOptions,
    mut on_iteration: impl FnMut(&IterationStats, Option<&EvalStats>),
) -> Result<Option<PathBuf>, RlError> {
    let mut last = None;
    while trainer.iteration() < opts.iterations {
        let stats = trainer.train_iteration(env)?;
        let mut scalars = stats.scalars();
        let mut eval = None;
        if opts.eval_interval > 0 && stats.iteration % opts.eval_interval == 0 {
            if let Some(e) = eval_env.as_deref_mut() {
                let ev = evaluate(
                    trainer.policy(),
                    trainer.device(),
                    e,
                    opts.eval_episodes,
                    opts.eval_seed,
                    true,
                )?;
                scalars.extend(ev.scalars());
                eval = Some(ev);
            }
        }
        if let Some(l) = logger.as_deref_mut() {
            l.log(stats.global_step, &scalars)?;
        }
        let done = trainer.iteration() >= opts.iterations;
        if let Some(dir) = &opts.checkpoint_dir {
            let due = opts.checkpoint_interval > 0 && stats.iteration % opts.checkpoint_interval == 0;
            if due || done {
                let stem = format!("iter_{:06}", stats.iteration);
                last = Some(trainer.save_checkpoint(dir, &stem, opts.model_metadata.clone())?);
            }
        }
        on_iteration(&stats, eval.as_ref());
    }
    Ok(last)
}
