//! `racer pipeline`: every stage of a manifest in dependency order, then the final
//! evaluation (and the report).

use crate::commands::race::{league_table, race, CheckpointRace, RaceResult, RaceRules};
use crate::evaluation::{eval_cell, write_results, Agent};
use crate::experiment::{resolve_init_path, Manifest};
use crate::results::EvalResults;
use crate::training::train_stage;
use anyhow::Context;
use racer_sim::scenario::{race_config, EvalProtocol, RaceType};
use std::path::{Path, PathBuf};

/// Runs a manifest into OUT_DIR/<stage>/ in dependency order. Run again after an
/// interruption, it resumes: stages with DONE are skipped, a stage with checkpoints but no
/// DONE resumes exactly from its latest checkpoint. Then the final evaluation (paper §5.2,
/// Table 6) into OUT_DIR/eval/results.{json,md}: every agent on its native scenario, every
/// time-trial agent on the manifest's `final_eval_tracks` (the three project tracks),
/// time-trial agents trained from scratch also on the object-avoidance and head-to-bot
/// scenarios of the manifest (the no-adaptation
/// baseline); see `racer eval --help` for the protocol. Then a league-format race of every
/// agent on its native scenario into OUT_DIR/eval/league.{json,md} (`racer race`; the
/// manifest's `race_laps`), and with `race_checkpoints = true` of every saved checkpoint
/// into OUT_DIR/eval/checkpoint_races.json (the report's lap time against training time).
#[derive(clap::Args)]
pub struct PipelineArgs {
    /// Manifest TOML: out_dir, final_eval_episodes, [defaults], [[experiment]] (see
    /// configs/paper.toml).
    manifest: PathBuf,
    /// Shrink the manifest to finish in minutes (same stages and artefacts): iterations ÷ 50
    /// (at least 2), 4 envs, 256-step rollouts in minibatches of 64, 80×60 cameras,
    /// evaluation and checkpoints every 2 iterations (2 episodes), 5 final-evaluation
    /// episodes per cell, out_dir + "-quick". configs/quick.toml is the same, spelled out.
    #[arg(long)]
    quick: bool,
    /// Train every stage with this seed instead of the manifest's, into out_dir + "-seedN"
    /// (the final evaluation's episodes stay the same, so seeds compare cell by cell).
    #[arg(long)]
    seed: Option<u64>,
    /// Skip the final evaluation.
    #[arg(long)]
    no_eval: bool,
    #[command(flatten)]
    view: crate::view::ViewFlags,
}

/// One planned cell of the final evaluation.
#[derive(Debug, Clone, PartialEq)]
pub struct PlannedCell {
    pub agent: String,
    pub race: RaceType,
    pub track: String,
    pub native: bool,
}

/// The final-evaluation matrix of a manifest (see [`PipelineArgs`]).
pub fn plan(m: &Manifest) -> Vec<PlannedCell> {
    let mut cells: Vec<PlannedCell> = Vec::new();
    let mut add = |agent: &str, race: RaceType, track: &str, native: bool| {
        if !cells
            .iter()
            .any(|c| c.agent == agent && c.race == race && c.track == track)
        {
            cells.push(PlannedCell {
                agent: agent.into(),
                race,
                track: track.into(),
                native,
            });
        }
    };
    let order = m.order().unwrap_or_else(|_| (0..m.experiments.len()).collect());
    for &i in &order {
        let e = &m.experiments[i];
        let race = e.env.race_type();
        add(&e.name, race, &e.env.world_name, true);
        if race == RaceType::TimeTrial {
            for t in &m.final_eval_tracks {
                add(&e.name, race, t, false);
            }
        }
    }
    // No-adaptation baseline: from-scratch time-trial agents on the other race types.
    for &i in &order {
        let e = &m.experiments[i];
        if e.env.race_type() != RaceType::TimeTrial || e.init_from.is_some() {
            continue;
        }
        for &j in &order {
            let o = &m.experiments[j];
            let r = o.env.race_type();
            if r != RaceType::TimeTrial {
                add(&e.name, r, &o.env.world_name, false);
            }
        }
    }
    cells
}

pub fn run(args: PipelineArgs) -> anyhow::Result<()> {
    let mut m = Manifest::from_file(&args.manifest)?;
    if let Some(seed) = args.seed {
        m = m.with_seed(seed);
    }
    if args.quick {
        m = m.quick();
    }
    let out = m.out_dir.clone();
    crate::view::serve_while(&args.view, crate::view::run_dir::RunDir::pipeline(&out), || {
        run_manifest(&args, &m, &out)
    })
}

/// Trains, evaluates and reports manifest `m` into `out`.
fn run_manifest(args: &PipelineArgs, m: &Manifest, out: &Path) -> anyhow::Result<()> {
    let out = out.to_path_buf();
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let _lock = crate::run_lock::RunLock::acquire(&out)?;
    for d in [out.clone(), out.join("eval")] {
        racer_rl::files::remove_temporaries(&d)?;
    }
    let mut text = m.text.clone();
    if args.quick {
        text.push_str("\n# Run with --quick (see `racer pipeline --help`).\n");
    }
    if let Some(seed) = args.seed {
        text.push_str(&format!("\n# Run with --seed {seed}: every stage's seed is {seed}.\n"));
    }
    crate::files::write_atomic(&out.join("manifest.toml"), text.as_bytes())?;
    let mut finals: Vec<(String, PathBuf)> = Vec::new();
    for i in m.order()? {
        let e = &m.experiments[i];
        let dir = out.join(&e.name);
        let init = match (m.parent(e), e.init_from.as_deref()) {
            (Some(p), _) => Some(
                resolve_init_path(&out.join(&p.name))
                    .with_context(|| format!("`{}` warm-starts from `{}`", e.name, p.name))?,
            ),
            (None, Some(path)) => Some(resolve_init_path(Path::new(path))?),
            (None, None) => None,
        };
        println!("== stage {} ({} iterations) -> {}", e.name, e.iterations, dir.display());
        let ck = train_stage(e, init.as_deref(), &dir, true)?;
        finals.push((e.name.clone(), ck));
    }
    if !args.no_eval {
        let results = final_evaluation(m, &finals)?;
        let dir = out.join("eval");
        write_results(&dir, &results)?;
        println!("wrote {}/results.json and results.md", dir.display());
        let races = league_races(m, &finals, &dir.join("league"))?;
        crate::files::write_atomic(
            &dir.join("league.json"),
            serde_json::to_string_pretty(&races)?.as_bytes(),
        )?;
        crate::files::write_atomic(&dir.join("league.md"), league_table(&races).as_bytes())?;
        println!("wrote {}/league.json and league.md", dir.display());
        if m.race_checkpoints {
            let races = checkpoint_races(m, &dir.join("checkpoint_races"))?;
            crate::files::write_atomic(
                &dir.join("checkpoint_races.json"),
                serde_json::to_string_pretty(&races)?.as_bytes(),
            )?;
            println!("wrote {}/checkpoint_races.json", dir.display());
        }
    }
    let report = crate::commands::report::write_report(&out).context("writing the report")?;
    println!("wrote {}", report.display());
    Ok(())
}

/// Runs the evaluation matrix of [`plan`] over the stages' final checkpoints. Each agent's
/// cells also leave their sim-traces in OUT_DIR/eval/<agent>/, a DeepRacer-for-Cloud model
/// folder with one `evaluation-<YYYYMMDDHHMMSS>/` per cell (scenario and track in its
/// `racer-evaluation.json`): `DeepRacerLog("OUT_DIR/eval/<agent>").load_evaluation_trace()`
/// loads them all, one `stream` per cell, as a DRfC user's evaluations of one model. A
/// resumed run's evaluation replaces the folders an interrupted one left.
pub fn final_evaluation(m: &Manifest, finals: &[(String, PathBuf)]) -> anyhow::Result<EvalResults> {
    let cells = plan(m);
    let protocol = EvalProtocol::final_eval(m.final_eval_episodes, m.final_eval_seed, m.final_eval_max_steps);
    let mut results = EvalResults::default();
    for (name, ck) in finals {
        if !cells.iter().any(|c| &c.agent == name) {
            continue;
        }
        let agent = Agent::load(name, ck, None)?;
        let mut traces =
            crate::simtrace::EvaluationTraces::open(&m.out_dir.join("eval").join(name), &agent.env.model_metadata())?;
        results
            .checkpoints
            .push((name.clone(), agent.checkpoint.display().to_string()));
        for c in cells.iter().filter(|c| &c.agent == name) {
            results.cells.push(eval_cell(
                &agent,
                c.race,
                &c.track,
                c.native,
                &protocol,
                Some(&mut traces),
            )?);
            racer_rl::fault::kill_point("final_evaluation");
        }
    }
    Ok(results)
}

/// The rules of the pipeline's league-format races: `racer race`'s defaults (5 s off-track
/// and collision penalties, 100 resets, 600 s) with the manifest's `race_laps`; the time
/// limit grows with the laps (60 s a lap) so that a long race is not cut short.
pub fn race_rules(m: &Manifest) -> RaceRules {
    RaceRules {
        laps: m.race_laps,
        off_track_penalty: 5.0,
        collision_penalty: 5.0,
        max_resets: 100,
        max_seconds: 600f64.max(60.0 * f64::from(m.race_laps)),
    }
}

/// One league-format race of `name`'s checkpoint `ck` on its stage's native track and race
/// type, obstacles and bots from the final evaluation's seed; the sim trace goes to `dir`.
fn race_stage(m: &Manifest, name: &str, ck: &Path, dir: &Path) -> anyhow::Result<Option<RaceResult>> {
    let Some(e) = m.get(name) else { return Ok(None) };
    let agent = Agent::load(name, ck, None)?;
    let cfg = race_config(&agent.env, &e.env.world_name, e.env.race_type(), false);
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let r = race(&agent, &cfg, &race_rules(m), m.final_eval_seed, dir, false)
        .with_context(|| format!("league race of `{name}` ({})", ck.display()))?;
    Ok(Some(r))
}

fn describe(r: &RaceResult) -> String {
    if r.finished {
        format!("{:.2} s, {} resets", r.total_time, r.resets.total())
    } else {
        format!("DNF after {} laps, {} resets", r.lap_times.len(), r.resets.total())
    }
}

/// A league-format race ([`race_rules`]) of every stage's final agent on its native track
/// and race type; sim traces under `dir/<stage>/`.
pub fn league_races(m: &Manifest, finals: &[(String, PathBuf)], dir: &Path) -> anyhow::Result<Vec<RaceResult>> {
    let mut out = Vec::new();
    for (name, ck) in finals {
        if let Some(r) = race_stage(m, name, ck, &dir.join(name))? {
            println!("league race {name} on {}: {}", r.track, describe(&r));
            out.push(r);
        }
    }
    Ok(out)
}

/// With `race_checkpoints = true`: the same race for every saved checkpoint of every stage
/// (the report's lap-time-vs-training-time figure); sim traces under
/// `dir/<stage>/iter_NNNNNN/`.
pub fn checkpoint_races(m: &Manifest, dir: &Path) -> anyhow::Result<Vec<CheckpointRace>> {
    let mut out = Vec::new();
    for i in m.order()? {
        let name = &m.experiments[i].name;
        let checkpoints = racer_rl::checkpoint::all_in(&m.out_dir.join(name).join("checkpoints"))?;
        for (iteration, ck) in checkpoints {
            let sub = dir.join(name).join(format!("iter_{iteration:06}"));
            if let Some(race) = race_stage(m, name, &ck, &sub)? {
                println!("checkpoint race {name} iteration {iteration}: {}", describe(&race));
                out.push(CheckpointRace {
                    stage: name.clone(),
                    iteration,
                    race,
                });
            }
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::evaluation::TRACKS;

    #[test]
    fn paper_plan_is_table6_plus_tracks() {
        let m = Manifest::from_file(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/paper.toml")).unwrap();
        let p = plan(&m);
        let has = |a: &str, r: RaceType, t: &str| p.iter().any(|c| c.agent == a && c.race == r && c.track == t);
        for a in ["tt_wide", "tt_track", "tt_vegas"] {
            for t in TRACKS {
                assert!(has(a, RaceType::TimeTrial, t), "{a} {t}");
            }
        }
        assert!(has("oa_part2", RaceType::ObjectAvoidance, TRACKS[0]));
        assert!(has("h2b_part2", RaceType::HeadToBot, TRACKS[0]));
        assert!(has("tt_wide", RaceType::ObjectAvoidance, TRACKS[0]));
        assert!(has("tt_wide", RaceType::HeadToBot, TRACKS[0]));
        assert_eq!(p.len(), 9 + 2 + 2);
        assert_eq!(p.iter().filter(|c| c.native).count(), 5);
    }
}
