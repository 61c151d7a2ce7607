//! One training stage into a stage directory (`racer train`, and each stage of `racer
//! pipeline`).
//!
//! Layout: `DIR/config.toml` (the resolved experiment), `DIR/progress.{csv,jsonl}` and
//! `DIR/events.out.tfevents.*` (one row per iteration), `DIR/checkpoints/iter_NNNNNN.{json,
//! safetensors,adam.safetensors}` every `checkpoint_interval` iterations and at the end, and
//! `DIR/model/model_metadata.json` and `DIR/training-simtrace/<N>-iteration.csv` (a
//! DeepRacer-for-Cloud model folder's names; env 0's episodes in the simapp's sim-trace
//! columns, N from 0: [`crate::simtrace`]), and `DIR/DONE` (the stage's result: the final
//! checkpoint's JSON path, or with `final_checkpoint = "best"` the best-evaluated one's),
//! written atomically last. While `racer view` watches, `DIR/live/frame.json` holds env 0's
//! latest frame ([`crate::live`]).
//!
//! A warm start (`init_from`) loads weights only, with a fresh Adam and counters at 0 (paper
//! §4.1), and is recorded as `checkpoints/iter_000000` (the loaded weights, iteration 0).
//!
//! The loop itself is [`racer_rl::run`]: **resume is exact** (see there). Metric rows and
//! TensorBoard events logged after the resumed checkpoint are dropped, so each iteration
//! appears once. The episode-statistics window is part of the checkpoint, so the resumed rows equal
//! the uninterrupted run's in every column but the wall-clock ones (`time/fps`,
//! `time/*_seconds`).
//!
//! **Failures lose nothing**: the stage directory is locked for the run ([`RunLock`]); a
//! non-finite loss, gradient or weight stops the run before anything is saved, and any
//! failure inside the training loop writes `checkpoints/LAST_GOOD` (the newest checkpoint,
//! every one of which has finite weights) and names it in the error.

use crate::experiment::{Experiment, FinalCheckpoint};
use crate::files::write_atomic;
use crate::live::LiveTap;
use crate::progress::Progress;
use crate::run_lock::RunLock;
use crate::simtrace::TrainingTraces;
use anyhow::{bail, Context};
use racer_rl::run::{run, EnvFactory, RunOptions};
use racer_rl::{MetricsLogger, Trainer};
use racer_sim::scenario::{evaluation_config, evaluation_env, EvalProtocol, Venue};
use racer_sim::EnvShared;
use racer_sim::VecEnv;
use racer_sim::VectorEnv;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

/// Drops metric rows with `time/iterations > iteration` from `progress.csv` and
/// `progress.jsonl`, and events after `global_step` from the TensorBoard files; returns the
/// last kept row's `time/wall_seconds`.
fn truncate_logs(dir: &Path, iteration: u64, global_step: u64) -> anyhow::Result<f64> {
    racer_rl::tensorboard::truncate_events(dir, global_step as i64)?;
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

/// Writes `ckdir/LAST_GOOD` naming `last` (the newest checkpoint before a failure) and adds
/// it to `err`, so the user knows which checkpoint to go back to.
fn mark_last_good(ckdir: &Path, last: Option<&Path>, err: anyhow::Error) -> anyhow::Error {
    let Some(last) = last else {
        return err.context("training stopped before its first checkpoint; nothing was saved");
    };
    let abs = last.canonicalize().unwrap_or(last.to_path_buf());
    let marker = ckdir.join("LAST_GOOD");
    match write_atomic(&marker, format!("{}\n", abs.display()).as_bytes()) {
        Ok(()) => err.context(format!(
            "training stopped; the last good checkpoint is {} (named in {})",
            abs.display(),
            marker.display()
        )),
        Err(_) => err.context(format!(
            "training stopped; the last good checkpoint is {}",
            abs.display()
        )),
    }
}

/// A stage's copy of its Python reward file, beside its `config.toml`.
pub const STAGE_REWARD_FILE: &str = "reward_function.py";

/// Copies a Python reward file into the stage directory (`reward_function.py`), so the run
/// says which reward trained it. On resume the file must be unchanged: a run is trained by
/// one reward function. Returns the copy's SHA-256 (`None`: a built-in reward).
fn keep_reward_file(exp: &Experiment, dir: &Path, resume: bool) -> anyhow::Result<Option<String>> {
    if !racer_sim::reward::is_reward_file(&exp.env.reward_function) {
        return Ok(None);
    }
    let src = Path::new(&exp.env.reward_function);
    let dest = dir.join(STAGE_REWARD_FILE);
    let text = std::fs::read(src).with_context(|| format!("reading the reward file {}", src.display()))?;
    let same_file = src.canonicalize().ok() == dest.canonicalize().ok();
    if resume && dest.is_file() && !same_file {
        let kept = std::fs::read(&dest).with_context(|| format!("reading {}", dest.display()))?;
        if kept != text {
            bail!(
                "{} differs from {}, the reward this run started with: a run is trained by one reward \
                 function (start a new run with another --out, or put the old file back)",
                src.display(),
                dest.display()
            );
        }
    }
    if !same_file {
        write_atomic(&dest, &text)?;
    }
    Ok(Some(racer_rl::files::sha256_file(&dest)?))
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
    let _lock = RunLock::acquire(dir)?;
    let done_path = dir.join("DONE");
    let ckdir = dir.join("checkpoints");
    for d in [dir, ckdir.as_path()] {
        racer_rl::files::remove_temporaries(d)?;
    }
    let latest = racer_rl::checkpoint::latest_in(&ckdir)?;
    let trainer_config = exp.trainer_config();
    if resume && done_path.is_file() {
        // A finished stage is done unless the config now asks for more iterations; a
        // config that differs otherwise is refused as for any resume.
        let trained = match &latest {
            Some(ck) => {
                let meta = racer_rl::checkpoint::read_meta(ck)?;
                racer_rl::checkpoint::check_resumable(ck, &meta, &trainer_config)?;
                Some(meta)
            }
            None => None,
        };
        match trained {
            Some(meta) if meta.iteration < exp.iterations => {
                println!(
                    "{}: done at iteration {}; continuing to {} (iterations raised)",
                    exp.name, meta.iteration, exp.iterations
                );
                std::fs::remove_file(&done_path).with_context(|| format!("removing {}", done_path.display()))?;
            }
            _ => {
                let text =
                    std::fs::read_to_string(&done_path).with_context(|| format!("reading {}", done_path.display()))?;
                println!("{}: already done ({})", exp.name, done_path.display());
                return Ok(PathBuf::from(text.trim()));
            }
        }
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
    // Train with what the run directory holds, so the run is what it records.
    let mut exp = exp.clone();
    let reward_sha256 = keep_reward_file(&exp, dir, resume)?;
    if reward_sha256.is_some() {
        resolved.env.reward_function = STAGE_REWARD_FILE.into();
        exp.env.reward_function = dir.join(STAGE_REWARD_FILE).display().to_string();
    }
    let exp = &exp;
    let mut model_metadata = exp.model_metadata();
    if let Some(sha256) = &reward_sha256 {
        model_metadata["reward_function"] = serde_json::json!({ "file": STAGE_REWARD_FILE, "sha256": sha256 });
    }
    // Where a DRfC model folder keeps it, so log tools reading training-simtrace/ find the
    // action space.
    let metadata_dir = dir.join("model");
    std::fs::create_dir_all(&metadata_dir).with_context(|| format!("creating {}", metadata_dir.display()))?;
    write_atomic(
        &metadata_dir.join("model_metadata.json"),
        serde_json::to_string_pretty(&model_metadata)?.as_bytes(),
    )?;

    // One per training track (`env.extra_world_names`); the first is `world_name`'s.
    let tracks = EnvShared::new_per_track(&exp.env, racer_python::PYTHON_REWARDS)
        .with_context(|| format!("building the env of `{}`", exp.name))?;
    let shared = Arc::clone(&tracks[0]);
    // Where `[randomization] track_width` had to be limited: said now, and in config.toml.
    let width_notes: Vec<String> = tracks
        .iter()
        .filter_map(|t| t.track_width_clamp().map(|c| format!("{}: {c}", t.track(false).name())))
        .collect();
    for note in &width_notes {
        eprintln!("{}: note: {note}", exp.name);
    }
    let eval_protocol = EvalProtocol::training_time(&exp.env, exp.seed, exp.eval_episodes);
    let eval_shared = if exp.eval_episodes > 0 {
        let cfg = evaluation_config(&exp.env, &Venue::AsTrained, &eval_protocol);
        // The training env's reward function, not a second load (compile) of its file.
        Some(EnvShared::with_reward(&cfg, tracks[0].reward())?)
    } else {
        None
    };
    let eval_seed = eval_protocol.seed;

    let mut wall0 = 0.0;
    let mut trainer = match (&latest, resume) {
        (Some(ck), true) => {
            // The config as it is now must be the one the run trained with (bar iterations
            // and device), or the resume is refused before anything is rewritten.
            let before = racer_rl::checkpoint::read_meta(ck)?.config.ppo.total_iterations;
            let t =
                Trainer::resume_as(ck, &trainer_config).with_context(|| format!("resuming from {}", ck.display()))?;
            let ppo = &trainer_config.ppo;
            let annealed = match (ppo.anneal_lr, ppo.anneal_ent) {
                (true, true) => Some("the learning rate and the entropy coefficient now anneal"),
                (true, false) => Some("the learning rate now anneals"),
                (false, true) => Some("the entropy coefficient now anneals"),
                (false, false) => None,
            };
            if let (true, Some(what)) = (before != ppo.total_iterations, annealed) {
                println!(
                    "{}: iterations {} → {}: {what} to 0 at iteration {}",
                    exp.name, before, ppo.total_iterations, ppo.total_iterations
                );
            }
            wall0 = truncate_logs(dir, t.iteration(), t.global_step())?;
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
            let cfg = trainer_config.clone();
            // A fresh start forgets rows of an attempt killed before its first checkpoint.
            truncate_logs(dir, 0, 0)?;
            let spec = shared.obs_spec().clone();
            let mut t = Trainer::new(cfg, &spec, &shared.action_space().spec())?;
            if let Some(init) = init {
                let fit = t
                    .warm_start(init)
                    .with_context(|| format!("warm-starting `{}` from {}", exp.name, init.display()))?;
                t.save_checkpoint(&ckdir, "iter_000000", Some(model_metadata.clone()))?;
                println!("{}: warm start from {} (weights only)", exp.name, init.display());
                if !fit.widened.is_empty() {
                    println!(
                        "{}: widened, its new inputs (older frames, the GRU's state) weighted 0, so it \
                         starts acting as the checkpoint: {}",
                        exp.name,
                        fit.widened.join(", ")
                    );
                }
                if !fit.fresh.is_empty() {
                    println!(
                        "{}: new in this network, left fresh: {}",
                        exp.name,
                        fit.fresh.join(", ")
                    );
                }
            }
            t
        }
    };
    let notes: String = width_notes.iter().map(|n| format!("# note: {n}\n")).collect();
    write_atomic(
        &dir.join("config.toml"),
        format!("{notes}{}", resolved.to_toml()?).as_bytes(),
    )?;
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
    let opts = RunOptions {
        iterations: total,
        eval_interval: exp.eval_interval,
        eval_episodes: exp.eval_episodes,
        eval_seed,
        checkpoint_interval: exp.checkpoint_interval,
        checkpoint_dir: ckdir.clone(),
        model_metadata: Some(model_metadata),
        wall_seconds_offset: wall0,
    };
    let traces = exp
        .training_simtrace
        .then(|| {
            TrainingTraces::open(
                dir,
                trainer.iteration(),
                (exp.ppo.rollout_steps / exp.num_envs.max(1)) as u64,
            )
        })
        .transpose()?;
    let mut trace_error = None;
    // `racer view`'s frames, from env 0 (the traced car) while a view watches.
    let lidar_angles = exp
        .env
        .lidar_params()
        .map(|l| (0..l.beams).map(|i| l.beam_angle(i).to_degrees()).collect())
        .unwrap_or_default();
    let live = Arc::new(Mutex::new(LiveTap::new(
        dir,
        shared.obs_spec().parts.clone(),
        lidar_angles,
    )));
    let mut make_env = || -> Box<dyn VectorEnv> {
        let mut venv = VecEnv::from_track_set(tracks.clone(), exp.num_envs, exp.seed, exp.threads);
        if let Some(traces) = &traces {
            venv.tap_env(0, traces.sink());
        }
        venv.tap_env(0, live.clone());
        Box::new(venv)
    };
    let mut make_eval_env = eval_shared
        .map(|es| move || -> Box<dyn VectorEnv> { Box::new(evaluation_env(es.clone(), &eval_protocol, exp.threads)) });
    // The newest checkpoint on disk: the resumed one, the warm start's iter_000000, or none.
    let mut last_ck = racer_rl::checkpoint::latest_in(&ckdir)?;
    let mut last_eval: Option<f64> = None;
    let result = run(
        &mut trainer,
        &mut make_env,
        make_eval_env.as_mut().map(|f| f as EnvFactory<'_>),
        &mut logger,
        &opts,
        &mut last_ck,
        |r| {
            let stats = r.stats;
            let eval_prog = r.eval.and_then(|ev| ev.metric_mean("progress"));
            last_eval = eval_prog.or(last_eval);
            let race = |k: &str| stats.race.iter().find(|(n, _)| n == k).map(|(_, v)| *v);
            let rew = stats.ep_rew_mean.map_or("-".into(), |r| format!("{r:.1}"));
            let prog = race("race/progress_mean").map_or("-".into(), |p| format!("{p:.1}%"));
            let eval = eval_prog.map_or("-".into(), |p| format!("{p:.1}%"));
            say(
                &pb,
                format!(
                    "{} it {}/{} steps {} rew {} prog {} eval {} kl {:.3} fps {:.0}",
                    exp.name,
                    stats.iteration,
                    total,
                    stats.global_step,
                    rew,
                    prog,
                    eval,
                    stats.mean.approx_kl,
                    stats.fps
                ),
            );
            if let Some(Err(e)) = traces
                .as_ref()
                .map(|t| t.write_iteration(stats.iteration, r.checkpoint.is_some()))
            {
                trace_error.get_or_insert(e);
            }
            pb.set_position(stats.iteration);
            pb.set_message(format!(
                "rew {rew} prog {prog} eval {} fps {:.0}",
                last_eval.map_or("-".into(), |p| format!("{p:.1}%")),
                stats.fps
            ));
        },
    );
    pb.finish_and_clear();
    let final_ck = result.map_err(|e| mark_last_good(&ckdir, last_ck.as_deref(), anyhow::Error::new(e)))?;
    if let Some(e) = trace_error {
        // The training itself is saved; only a trace file could not be written.
        return Err(e.context(format!("{}: writing the training sim-trace", exp.name)));
    }
    let chosen = match exp.final_checkpoint {
        FinalCheckpoint::Last => final_ck,
        FinalCheckpoint::Best => {
            let progress = Progress::read(&dir.join("progress.csv"))?;
            let checkpoints = racer_rl::checkpoint::all_in(&ckdir)?;
            // The warm start competes too, on the same episodes: a stage whose training made
            // the agent worse than it came (seed 2's tt_vegas of the recommended recipe, 1.00
            // → 0.10 on Vegas_track) hands on what it was given rather than its least bad
            // checkpoint. It is evaluated here, once, rather than before the first iteration,
            // so that a resumed stage needs no record of it; not at all when a trained
            // checkpoint evaluated at 100 %, which it could only tie (and a tie goes to the
            // later checkpoint).
            let trained_best = best_checkpoint(&progress, &checkpoints, None).map(|b| b.1);
            let warm_start = checkpoints.iter().find(|(it, _)| *it == 0);
            let warm = match (make_eval_env.as_mut(), warm_start) {
                (Some(make_eval), Some((_, ck))) if trained_best.is_none_or(|p| p < 100.0) => {
                    let p = racer_rl::checkpoint::LoadedPolicy::load(ck, None)
                        .with_context(|| format!("loading the warm start {}", ck.display()))?;
                    let mut env = make_eval();
                    let ev = racer_rl::evaluate(&p.policy, p.device, env.as_mut(), exp.eval_episodes, eval_seed, true)
                        .with_context(|| format!("{}: evaluating the warm start", exp.name))?;
                    let prog = ev.metric_mean("progress").unwrap_or(0.0);
                    println!(
                        "{}: warm start (iteration 0): evaluation progress {prog:.1} %",
                        exp.name
                    );
                    Some((0, prog, ck.clone()))
                }
                _ => None,
            };
            let (iteration, eval_progress, ck) = best_checkpoint(&progress, &checkpoints, warm).with_context(|| {
                format!(
                    "{}: final_checkpoint = \"best\", but no checkpoint in {} has a training-time evaluation \
                     ({EVAL_PROGRESS} in {})",
                    exp.name,
                    ckdir.display(),
                    progress.path.display()
                )
            })?;
            println!(
                "{}: best checkpoint: iteration {iteration} (evaluation progress {eval_progress:.1} %)",
                exp.name
            );
            ck
        }
    };
    let abs = chosen.canonicalize().unwrap_or(chosen.clone());
    write_atomic(&done_path, format!("{}\n", abs.display()).as_bytes())?;
    println!("{}: done, final checkpoint {}", exp.name, abs.display());
    Ok(abs)
}

/// The training-time evaluation's mean progress column of `progress.csv`.
const EVAL_PROGRESS: &str = "eval/progress_mean";

/// The checkpoint whose iteration's training-time evaluation had the highest mean
/// progress, ties to the later one, as `(iteration, progress, path)`. Checkpoints without an
/// evaluation row at their iteration are not candidates; `warm_start`, the warm start's
/// `iter_000000` with its evaluation, is one (it loses every tie, being the earliest).
fn best_checkpoint(
    progress: &Progress,
    checkpoints: &[(u64, PathBuf)],
    warm_start: Option<(u64, f64, PathBuf)>,
) -> Option<(u64, f64, PathBuf)> {
    checkpoints
        .iter()
        .filter_map(|(it, ck)| Some((*it, progress.at_iteration(EVAL_PROGRESS, *it)?, ck.clone())))
        .chain(warm_start)
        .max_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn checkpoints(iterations: &[u64]) -> Vec<(u64, PathBuf)> {
        iterations
            .iter()
            .map(|i| (*i, PathBuf::from(format!("iter_{i:06}.json"))))
            .collect()
    }

    /// A `progress.csv` with `eval/progress_mean` at the given iterations and empty cells at
    /// the others, as the metrics logger writes it.
    fn progress(rows: &[(u64, Option<f64>)]) -> Progress {
        let mut text = String::from("time/iterations,rollout/ep_rew_mean,eval/progress_mean\n");
        for (it, p) in rows {
            text.push_str(&format!("{it},1.5,{}\n", p.map(|p| p.to_string()).unwrap_or_default()));
        }
        Progress::parse(&text, Path::new("s/progress.csv")).unwrap()
    }

    #[test]
    fn best_checkpoint_is_the_highest_evaluated_one_with_ties_to_the_later() {
        let evals = progress(&[
            (5, None),
            (10, Some(80.0)),
            (20, Some(100.0)),
            (30, Some(71.8)),
            (40, Some(100.0)),
            (45, None),
            (50, Some(77.8)),
        ]);
        let (it, p, ck) = best_checkpoint(&evals, &checkpoints(&[0, 10, 20, 30, 40, 50]), None).unwrap();
        assert_eq!((it, p), (40, 100.0));
        assert_eq!(ck, PathBuf::from("iter_000040.json"));
        // A higher evaluation at an iteration without a checkpoint is not a candidate, nor
        // is a checkpoint without an evaluation (the warm start's iteration 0, iteration 25).
        let evals = progress(&[(5, Some(100.0)), (10, Some(60.0)), (20, Some(90.0)), (25, None)]);
        let (it, ..) = best_checkpoint(&evals, &checkpoints(&[0, 10, 20, 25]), None).unwrap();
        assert_eq!(it, 20);
        assert!(best_checkpoint(&evals, &checkpoints(&[0, 25]), None).is_none());
        // A log without the evaluation column has no candidate at all.
        let no_eval = Progress::parse("time/iterations,rollout/ep_rew_mean\n10,1.5\n", Path::new("p.csv")).unwrap();
        assert!(best_checkpoint(&no_eval, &checkpoints(&[10]), None).is_none());
    }

    #[test]
    fn the_warm_start_is_handed_on_only_when_every_trained_checkpoint_evaluates_lower() {
        let warm = |p: f64| Some((0, p, PathBuf::from("iter_000000.json")));
        let evals = progress(&[(10, Some(63.8)), (20, Some(90.0))]);
        let cks = checkpoints(&[0, 10, 20]);
        let (it, p, ck) = best_checkpoint(&evals, &cks, warm(100.0)).unwrap();
        assert_eq!((it, p, ck), (0, 100.0, PathBuf::from("iter_000000.json")));
        // A tie goes to the trained checkpoint, as every tie goes to the later one.
        assert_eq!(best_checkpoint(&evals, &cks, warm(90.0)).unwrap().0, 20);
        assert_eq!(best_checkpoint(&evals, &cks, warm(50.0)).unwrap().0, 20);
        // With no evaluated trained checkpoint the warm start is the only candidate.
        let none = progress(&[(10, None)]);
        assert_eq!(best_checkpoint(&none, &checkpoints(&[0, 10]), warm(12.0)).unwrap().0, 0);
    }
}
