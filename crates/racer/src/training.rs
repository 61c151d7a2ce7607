//! One training stage into a stage directory (`racer train`, and each stage of `racer
//! pipeline`).
//!
//! Layout: `DIR/config.toml` (the resolved experiment), `DIR/progress.{csv,jsonl}` and
//! `DIR/events.out.tfevents.*` (one row per iteration), `DIR/checkpoints/iter_NNNNNN.{json,
//! safetensors,adam.safetensors}` every `checkpoint_interval` iterations and at the end, and
//! `DIR/DONE` (the final checkpoint's JSON path), written atomically last.
//!
//! A warm start (`init_from`) loads weights only, with a fresh Adam and counters at 0 (paper
//! §4.1), and is recorded as `checkpoints/iter_000000` (the loaded weights, iteration 0).
//!
//! **Resume is exact**: the training envs are rebuilt (same seed) after every checkpoint, so
//! the env state at a checkpoint boundary is a function of the seed and the iteration; with
//! the learner's exact resume (weights, Adam, RNG, counters) a run stopped at any moment and
//! resumed from its last checkpoint produces the same weights as an uninterrupted run.
//! Metric rows logged after that checkpoint are dropped on resume, so each iteration appears
//! once.

use crate::evaluation::write_atomic;
use crate::experiment::Experiment;
use anyhow::{bail, Context};
use racer_rl::{evaluate, LoadMode, MetricsLogger, Trainer, TrainerConfig};
use racer_sim::env::EnvShared;
use racer_sim::vec_env::VecEnv;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Seed offset of the training-time evaluation env.
pub const EVAL_SEED_OFFSET: u64 = 1_000_000;

/// Step cap of a training-time evaluation episode.
pub const TRAIN_EVAL_MAX_STEPS: u64 = 5_000;

/// Drops metric rows with `time/iterations > iteration` from `progress.csv` and
/// `progress.jsonl`; returns the last kept row's `time/wall_seconds`.
fn truncate_logs(dir: &Path, iteration: u64) -> anyhow::Result<f64> {
    let mut wall = 0.0;
    let csv = dir.join("progress.csv");
    if let Ok(text) = std::fs::read_to_string(&csv) {
        let mut lines = text.lines();
        if let Some(header) = lines.next() {
            let cols: Vec<&str> = header.split(',').collect();
            let it_col = cols.iter().position(|c| *c == "time/iterations");
            let wall_col = cols.iter().position(|c| *c == "time/wall_seconds");
            let mut out = format!("{header}\n");
            for l in lines {
                let cells: Vec<&str> = l.split(',').collect();
                let it = it_col.and_then(|i| cells.get(i)).and_then(|v| v.parse::<f64>().ok());
                if it.is_some_and(|v| v as u64 > iteration) {
                    continue;
                }
                if let Some(w) = wall_col.and_then(|i| cells.get(i)).and_then(|v| v.parse::<f64>().ok()) {
                    wall = w;
                }
                out.push_str(l);
                out.push('\n');
            }
            write_atomic(&csv, out.as_bytes())?;
        }
    }
    let jl = dir.join("progress.jsonl");
    if let Ok(text) = std::fs::read_to_string(&jl) {
        let mut out = String::new();
        for l in text.lines() {
            let it = serde_json::from_str::<serde_json::Value>(l)
                .ok()
                .and_then(|v| v.get("time/iterations").and_then(|x| x.as_f64()));
            if it.is_some_and(|v| v as u64 > iteration) {
                continue;
            }
            out.push_str(l);
            out.push('\n');
        }
        write_atomic(&jl, out.as_bytes())?;
    }
    Ok(wall)
}

/// Prints a line above the bar (or plainly when the bar is hidden, e.g. in a log file).
pub fn say(pb: &indicatif::ProgressBar, line: String) {
    if pb.is_hidden() {
        println!("{line}");
    } else {
        pb.println(line);
    }
}

/// Trains one stage into `dir`. `init`: the checkpoint to warm-start from. `resume`: continue
/// from the latest checkpoint in `dir/checkpoints` (a finished stage returns at once);
/// without it a directory that already has checkpoints is an error. Returns the final
/// checkpoint's JSON path.
pub fn train_stage(exp: &Experiment, init: Option<&Path>, dir: &Path, resume: bool) -> anyhow::Result<PathBuf> {
    let done_path = dir.join("DONE");
    let ckdir = dir.join("checkpoints");
    let latest = racer_rl::checkpoint::latest_in(&ckdir)?;
    if resume && done_path.is_file() {
        let text = std::fs::read_to_string(&done_path).with_context(|| format!("reading {}", done_path.display()))?;
        println!("{}: already done ({})", exp.name, done_path.display());
        return Ok(PathBuf::from(text.trim()));
    }
    if !resume && latest.is_some() {
        bail!(
            "{} already has checkpoints: pass --resume to continue that run, or choose another --out",
            ckdir.display()
        );
    }
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let mut resolved = exp.clone();
    resolved.init_from = init.map(|p| p.display().to_string());
    write_atomic(&dir.join("config.toml"), resolved.to_toml()?.as_bytes())?;

    let shared = EnvShared::new(&exp.env).with_context(|| format!("building the env of `{}`", exp.name))?;
    let make_env = || VecEnv::from_shared(shared.clone(), exp.num_envs, exp.seed, exp.threads);
    let mut env = make_env();
    let eval_shared = if exp.eval_interval > 0 {
        let mut cfg = exp.env.clone().for_evaluation();
        cfg.change_start_position = true; // env k starts at k/N of the lap
        cfg.start_position = 0.0;
        // A deterministic untrained policy can circle on the track without ever being
        // reversed or immobilised: cap training-time evaluation episodes (~5 slow laps).
        cfg.max_steps = cfg.max_steps.min(TRAIN_EVAL_MAX_STEPS);
        Some(EnvShared::new(&cfg)?)
    } else {
        None
    };
    let eval_seed = exp.seed.wrapping_add(EVAL_SEED_OFFSET);

    let mut wall0 = 0.0;
    let mut trainer = match (&latest, resume) {
        (Some(ck), true) => {
            let t = Trainer::resume(ck).with_context(|| format!("resuming from {}", ck.display()))?;
            wall0 = truncate_logs(dir, t.iteration())?;
            println!(
                "{}: resuming from {} (iteration {}, {} steps)",
                exp.name,
                ck.display(),
                t.iteration(),
                t.global_step()
            );
            t
        }
        _ => {
            let cfg = TrainerConfig {
                ppo: exp.ppo.clone(),
                policy: exp.policy.clone(),
                seed: exp.seed,
                device: exp.device,
            };
            // A fresh start forgets rows of an attempt killed before its first checkpoint.
            truncate_logs(dir, 0)?;
            let spec = shared.obs_spec().clone();
            let mut t = Trainer::new(cfg, &spec, &shared.action_space().spec())?;
            if let Some(init) = init {
                t.load(init, LoadMode::WeightsOnly)
                    .with_context(|| format!("warm-starting `{}` from {}", exp.name, init.display()))?;
                t.save_checkpoint(&ckdir, "iter_000000", Some(exp.model_metadata()))?;
                println!("{}: warm start from {} (weights only)", exp.name, init.display());
            }
            t
        }
    };
    let mut logger = MetricsLogger::create(dir)?;
    let total = exp.iterations;
    let pb = indicatif::ProgressBar::new(total);
    pb.set_style(
        indicatif::ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} it {msg} ({elapsed}, eta {eta})")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    pb.set_prefix(exp.name.clone());
    pb.set_position(trainer.iteration().min(total));
    let t0 = Instant::now();
    let mut last_ck = latest.clone().filter(|_| resume);
    let mut last_eval: Option<f64> = None;
    while trainer.iteration() < total {
        let stats = trainer.train_iteration(&mut env)?;
        let mut scalars = stats.scalars();
        scalars.push(("time/wall_seconds".into(), wall0 + t0.elapsed().as_secs_f64()));
        let mut eval_prog = None;
        if let Some(es) = &eval_shared {
            if stats.iteration % exp.eval_interval == 0 {
                let mut eval_env = VecEnv::from_shared(es.clone(), exp.eval_episodes, eval_seed, exp.threads);
                let ev = evaluate(
                    trainer.policy(),
                    trainer.device(),
                    &mut eval_env,
                    exp.eval_episodes,
                    eval_seed,
                    true,
                )?;
                eval_prog = ev.metric_means.iter().find(|(k, _)| k == "progress").map(|(_, v)| *v);
                last_eval = eval_prog.or(last_eval);
                scalars.extend(ev.scalars());
            }
        }
        logger.log(stats.global_step, &scalars)?;
        let finished = trainer.iteration() >= total;
        let due = exp.checkpoint_interval > 0 && stats.iteration % exp.checkpoint_interval == 0;
        if due || finished {
            let stem = format!("iter_{:06}", stats.iteration);
            last_ck = Some(trainer.save_checkpoint(&ckdir, &stem, Some(exp.model_metadata()))?);
            // Exact resume: the env state after a checkpoint depends only on the seed.
            env = make_env();
            trainer.reset_rollout_state();
        }
        let race = |k: &str| stats.race.iter().find(|(n, _)| n == k).map(|(_, v)| *v);
        let rew = stats.ep_rew_mean.map_or("-".into(), |r| format!("{r:.1}"));
        let prog = race("race/progress_mean").map_or("-".into(), |p| format!("{p:.1}%"));
        let eval = eval_prog.map_or("-".into(), |p| format!("{p:.1}%"));
        say(
            &pb,
            format!(
                "{} it {}/{} steps {} rew {} prog {} eval {} kl {:.3} fps {:.0}",
                exp.name, stats.iteration, total, stats.global_step, rew, prog, eval, stats.mean.approx_kl, stats.fps
            ),
        );
        pb.set_position(stats.iteration);
        pb.set_message(format!(
            "rew {rew} prog {prog} eval {} fps {:.0}",
            last_eval.map_or("-".into(), |p| format!("{p:.1}%")),
            stats.fps
        ));
    }
    pb.finish_and_clear();
    let final_ck = match last_ck {
        Some(c) => c,
        // Already at `iterations` when resumed (killed between the last checkpoint and DONE).
        None => trainer.save_checkpoint(
            &ckdir,
            &format!("iter_{:06}", trainer.iteration()),
            Some(exp.model_metadata()),
        )?,
    };
    let abs = final_ck.canonicalize().unwrap_or(final_ck.clone());
    write_atomic(&done_path, format!("{}\n", abs.display()).as_bytes())?;
    println!("{}: done, final checkpoint {}", exp.name, abs.display());
    Ok(abs)
}
