//! The one outer training loop (`racer train`, each stage of `racer pipeline`, and anything
//! else that trains to a schedule): iterations, a training-time evaluation every
//! `eval_interval` iterations on a separate env, a checkpoint every `checkpoint_interval`
//! iterations and at the end, and one metrics row per iteration.
//!
//! **Exact resume.** The training env is made afresh (same seed) after every checkpoint, so
//! the env state at a checkpoint boundary is a function of the seed and the iteration; with
//! the checkpoint's weights, Adam state, RNG, counters and episode window, a run stopped at
//! any moment and resumed from its last checkpoint logs and learns exactly what an
//! uninterrupted run does.

use std::path::{Path, PathBuf};
use std::time::Instant;

use racer_sim::VectorEnv;

use crate::eval::{evaluate, EvalStats};
use crate::metrics::MetricsLogger;
use crate::ppo::Trainer;
use crate::stats::IterationStats;
use crate::RlError;

/// Schedule of a run (paper Table 3: evaluation and checkpoint every 10 iterations).
#[derive(Debug, Clone, PartialEq)]
pub struct RunOptions {
    /// Stop when the trainer has completed this many iterations (counting resumed ones).
    pub iterations: u64,
    /// Evaluate every this many iterations (10), when an evaluation env is given.
    pub eval_interval: u64,
    /// Episodes per evaluation (deterministic actions).
    pub eval_episodes: usize,
    /// Seed of the evaluation env's reset.
    pub eval_seed: u64,
    /// Checkpoint every this many iterations (10), and at the end.
    pub checkpoint_interval: u64,
    /// Where checkpoints go (`iter_000010.{json,safetensors,adam.safetensors}`).
    pub checkpoint_dir: PathBuf,
    /// DeepRacer `model_metadata.json` fields stored in every checkpoint.
    pub model_metadata: Option<serde_json::Value>,
    /// Seconds earlier processes of a resumed run spent, added to `time/wall_seconds`.
    pub wall_seconds_offset: f64,
}

/// What the loop reports after each iteration (progress bars, console lines).
#[derive(Debug, Clone, Copy)]
pub struct IterationReport<'a> {
    pub stats: &'a IterationStats,
    /// This iteration's training-time evaluation, if it had one.
    pub eval: Option<&'a EvalStats>,
    /// The checkpoint this iteration ends with, if it has one: written right after this
    /// report (so that a record the caller writes of the iteration is never missing
    /// from a run resumed from that checkpoint), and the training env is then replaced.
    pub checkpoint: Option<&'a Path>,
}

/// A source of fresh envs.
pub type EnvFactory<'a> = &'a mut dyn FnMut() -> Box<dyn VectorEnv>;

/// Trains until `opts.iterations` and returns the final checkpoint's JSON.
///
/// `make_env` builds the training env (called now and after every checkpoint);
/// `make_eval_env`, if given, a fresh evaluation env for each evaluation. `last_checkpoint`
/// holds the newest checkpoint on disk (the caller passes the one it resumed or warm-started
/// from): after an error it names the last good checkpoint, since nothing is saved after a
/// failure.
pub fn run(
    trainer: &mut Trainer,
    make_env: EnvFactory<'_>,
    mut make_eval_env: Option<EnvFactory<'_>>,
    logger: &mut MetricsLogger,
    opts: &RunOptions,
    last_checkpoint: &mut Option<PathBuf>,
    mut on_iteration: impl FnMut(IterationReport<'_>),
) -> Result<PathBuf, RlError> {
    let t0 = Instant::now();
    let mut env = make_env();
    trainer.reset_rollout_state();
    while trainer.iteration() < opts.iterations {
        let stats = trainer.train_iteration(env.as_mut())?;
        crate::fault::kill_point("iteration");
        let mut scalars = stats.scalars();
        scalars.push((
            "time/wall_seconds".into(),
            opts.wall_seconds_offset + t0.elapsed().as_secs_f64(),
        ));
        let mut eval = None;
        if let Some(make_eval) = make_eval_env.as_deref_mut() {
            if stats.iteration.is_multiple_of(opts.eval_interval.max(1)) {
                let mut eval_env = make_eval();
                let ev = evaluate(
                    trainer.policy(),
                    trainer.device(),
                    eval_env.as_mut(),
                    opts.eval_episodes,
                    opts.eval_seed,
                    true,
                )?;
                scalars.extend(ev.scalars());
                eval = Some(ev);
            }
        }
        logger.log(stats.global_step, &scalars)?;
        let finished = trainer.iteration() >= opts.iterations;
        let stem = format!("iter_{:06}", stats.iteration);
        let due = finished || stats.iteration.is_multiple_of(opts.checkpoint_interval.max(1));
        let ck_path = due.then(|| opts.checkpoint_dir.join(format!("{stem}.json")));
        // Before the checkpoint: what the caller records of this iteration (its sim-trace
        // file) is on disk before a checkpoint that a resume would start after.
        on_iteration(IterationReport {
            stats: &stats,
            eval: eval.as_ref(),
            checkpoint: ck_path.as_deref(),
        });
        if due {
            let ck = trainer.save_checkpoint(&opts.checkpoint_dir, &stem, opts.model_metadata.clone())?;
            debug_assert_eq!(Some(&ck), ck_path.as_ref());
            crate::fault::kill_point("checkpoint");
            *last_checkpoint = Some(ck);
            env = make_env();
            trainer.reset_rollout_state();
        }
    }
    match last_checkpoint {
        // The loop's last iteration saved one, or the run was resumed already at `iterations`
        // (killed between its last checkpoint and the caller's end).
        Some(ck) => Ok(ck.clone()),
        None => {
            let stem = format!("iter_{:06}", trainer.iteration());
            let ck = trainer.save_checkpoint(&opts.checkpoint_dir, &stem, opts.model_metadata.clone())?;
            *last_checkpoint = Some(ck.clone());
            Ok(ck)
        }
    }
}
