//! `racer race`: a league-format race, as the DeepRacer evaluation runs one with resets
//! allowed (DRfC's `DR_EVAL_*` settings): the car drives N laps from the start line; going
//! off track, reversing or standing still re-places it on the track after the off-track
//! penalty, a crash after the collision penalty (racer-sim's `race_reset`), and the race goes
//! on. The result is the total time (penalties included), each lap's time, the resets and
//! the penalty seconds; the sim trace and an optional GIF show the race.

use super::video::{shot, write_gif, GifOptions, Shot};
use crate::evaluation::Agent;
use crate::files::write_atomic;
use anyhow::{bail, Context};
use racer_rl::eval::PolicyDriver;
use racer_sim::config::EnvConfig;
use racer_sim::scenario::race_config;
use racer_sim::trace::{TraceRow, SIM_TRACE_HEADER};
use racer_sim::EpisodeStatus;
use racer_sim::VecEnv;
use racer_sim::{run_episodes, AtEpisodeEnd, EpisodePlan, Observer, ObserverError};
use racer_sim::{EpisodeSummary, ObsBatch, ObsDtype};
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::{Path, PathBuf};

#[derive(clap::Args)]
pub struct RaceArgs {
    /// Checkpoint JSON(s) (`RUN_DIR/<stage>/checkpoints/iter_NNNNNN.json`). Several race one
    /// after the other on the same track and object placement, ranked in one league table.
    #[arg(required = true, num_args = 1..)]
    checkpoints: Vec<PathBuf>,
    #[command(flatten)]
    venue: super::TrackArgs,
    #[command(flatten)]
    race: super::RaceTypeArgs,
    /// Laps to drive (DR_EVAL_NUMBER_OF_TRIALS with DR_EVAL_IS_CONTINUOUS).
    #[arg(long, default_value_t = 3)]
    laps: u32,
    /// Seconds added for going off track, reversing or standing still (DR_EVAL_OFF_TRACK_PENALTY).
    #[arg(long, default_value_t = 5.0)]
    off_track_penalty: f64,
    /// Seconds added for a crash into an obstacle or a bot (DR_EVAL_COLLISION_PENALTY).
    #[arg(long, default_value_t = 5.0)]
    collision_penalty: f64,
    /// The race ends unfinished after this many resets (DR_EVAL_MAX_RESETS).
    #[arg(long, default_value_t = 100)]
    max_resets: u32,
    /// The race ends unfinished after this many seconds of race time.
    #[arg(long, default_value_t = 600.0)]
    max_seconds: f64,
    #[command(flatten)]
    agent_env: super::AgentEnvArgs,
    /// Seed for obstacle and bot placement.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Output directory [default: the first CHECKPOINT without .json, plus `_race`]; with
    /// several checkpoints each agent's files go to OUT/<agent>/ and the league to OUT/.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Also film the race as OUT/race.gif.
    #[arg(long)]
    gif: bool,
}

/// How the race was run.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RaceRules {
    pub laps: u32,
    pub off_track_penalty: f64,
    pub collision_penalty: f64,
    pub max_resets: u32,
    pub max_seconds: f64,
}

/// `race.json`: one league-format race.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RaceResult {
    pub agent: String,
    pub checkpoint: String,
    pub track: String,
    pub race_type: String,
    pub rules: RaceRules,
    /// All laps driven before the limits.
    pub finished: bool,
    /// Race time, penalties included (s). For an unfinished race: the time when it stopped.
    pub total_time: f64,
    /// Each completed lap's time, its penalties included (s).
    pub lap_times: Vec<f64>,
    pub resets: Resets,
    /// Seconds of penalties served.
    pub penalty_seconds: f64,
    /// Progress (%) of the lap in progress when an unfinished race stopped.
    pub last_lap_progress: f64,
    pub steps: u64,
}

/// One entry of the pipeline's `eval/checkpoint_races.json`: the league-format race of one
/// saved checkpoint of a stage (`race_checkpoints = true` in the manifest).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CheckpointRace {
    pub stage: String,
    /// The checkpoint's PPO iteration.
    pub iteration: u64,
    pub race: RaceResult,
}

impl RaceResult {
    /// Mean lap time (s) when every lap was driven without a reset, else `None`: the
    /// league's clean-race figure (a reset's penalty would hide in a mean).
    pub fn clean_mean_lap(&self) -> Option<f64> {
        self.finished_mean_lap().filter(|_| self.resets.total() == 0)
    }

    /// Mean lap time (s) of a finished race, penalties included, else `None`.
    pub fn finished_mean_lap(&self) -> Option<f64> {
        (self.finished && !self.lap_times.is_empty())
            .then(|| self.lap_times.iter().sum::<f64>() / self.lap_times.len() as f64)
    }
}

/// Resets by cause.
#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize)]
pub struct Resets {
    pub off_track: u32,
    pub crashed: u32,
    pub reversed: u32,
    pub immobilized: u32,
}

impl Resets {
    pub fn total(&self) -> u32 {
        self.off_track + self.crashed + self.reversed + self.immobilized
    }
}

pub fn run(args: RaceArgs) -> anyhow::Result<()> {
    if args.laps == 0 {
        bail!("--laps must be at least 1");
    }
    for (name, v) in [
        ("--off-track-penalty", args.off_track_penalty),
        ("--collision-penalty", args.collision_penalty),
    ] {
        if !(v.is_finite() && (0.0..=600.0).contains(&v)) {
            bail!("{name} = {v}: expected seconds in 0 ..= 600");
        }
    }
    if !(args.max_seconds.is_finite() && args.max_seconds > 0.0) {
        bail!("--max-seconds = {}: expected a positive number", args.max_seconds);
    }
    let rules = RaceRules {
        laps: args.laps,
        off_track_penalty: args.off_track_penalty,
        collision_penalty: args.collision_penalty,
        max_resets: args.max_resets,
        max_seconds: args.max_seconds,
    };
    let out = args.out.clone().unwrap_or_else(|| {
        let stem = args.checkpoints[0].with_extension("");
        PathBuf::from(format!("{}_race", stem.display()))
    });
    let several = args.checkpoints.len() > 1;
    let mut results = Vec::new();
    // Agents are named by their stage; checkpoints of one stage by stage and file
    // (`tt_wide/iter_000040`), and repeats of one file by their place in the list.
    let stages: Vec<String> = args.checkpoints.iter().map(|c| agent_name(c)).collect();
    let mut names: Vec<String> = Vec::new();
    for (k, ck) in args.checkpoints.iter().enumerate() {
        let mut name = stages[k].clone();
        if stages.iter().filter(|s| **s == name).count() > 1 {
            let stem = ck
                .file_stem()
                .map(|s| s.to_string_lossy().to_string())
                .unwrap_or_default();
            name = format!("{name}/{stem}");
        }
        if names.contains(&name) {
            name = format!("{name} ({})", k + 1);
        }
        names.push(name.clone());
        let agent = args.agent_env.load_agent(&name, ck)?;
        let env = race_config(&agent.env, &args.venue.track, args.race.race_type, args.venue.reverse);
        let dir = if several {
            out.join(name.replace(['/', ' ', '(', ')'], "_"))
        } else {
            out.clone()
        };
        std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
        let r = race(&agent, &env, &rules, args.seed, &dir, args.gif)?;
        write_atomic(&dir.join("race.json"), serde_json::to_string_pretty(&r)?.as_bytes())?;
        results.push(r);
    }
    let table = league_table(&results);
    if several {
        write_atomic(
            &out.join("league.json"),
            serde_json::to_string_pretty(&results)?.as_bytes(),
        )?;
        write_atomic(&out.join("league.md"), table.as_bytes())?;
    } else {
        write_atomic(&out.join("race.md"), table.as_bytes())?;
    }
    print!("{table}");
    println!(
        "\nwrote {} ({}race.json, sim-trace.csv{}{})",
        out.display(),
        if several {
            "league.json, league.md, <agent>/"
        } else {
            "race.md, "
        },
        if args.gif { ", race.gif" } else { "" },
        if several { " per agent" } else { "" }
    );
    Ok(())
}

/// The stage name of `RUN/<stage>/checkpoints/iter_N.json`, else the file stem.
pub fn agent_name(checkpoint: &Path) -> String {
    checkpoint
        .parent()
        .filter(|d| d.file_name().is_some_and(|n| n == "checkpoints"))
        .and_then(Path::parent)
        .and_then(|d| d.file_name())
        .or_else(|| checkpoint.file_stem())
        .map(|n| n.to_string_lossy().to_string())
        .unwrap_or_else(|| "agent".into())
}

/// The rules of a league race as an observer of the episode runner: a lap or a reset
/// continues the one episode the race is, the trace and the GIF's frames are written as it
/// goes, and the race's limits stop the run.
struct RaceRun<'a> {
    rules: &'a RaceRules,
    trace: std::io::BufWriter<std::fs::File>,
    gif: bool,
    trail: Vec<racer_sim::geometry::Vec2>,
    shots: Vec<Shot>,
    lap_times: Vec<f64>,
    resets: Resets,
    penalty_seconds: f64,
    lap_start: f64,
    steps: u64,
    finished: bool,
    /// The penalty the step just taken earned (a reset follows it).
    pause: f64,
    stop: bool,
}

impl Observer<VecEnv> for RaceRun<'_> {
    fn on_step(&mut self, venv: &VecEnv) -> Result<(), ObserverError> {
        let env = &venv.envs()[0];
        let status = env.status();
        self.steps += 1;
        self.pause = 0.0;
        match status {
            EpisodeStatus::LapComplete => {
                self.lap_times.push(env.sim_time() - self.lap_start);
                self.lap_start = env.sim_time();
                self.finished = self.lap_times.len() as u32 >= self.rules.laps;
            }
            EpisodeStatus::OffTrack | EpisodeStatus::Reversed | EpisodeStatus::Immobilized | EpisodeStatus::Crashed => {
                match status {
                    EpisodeStatus::OffTrack => self.resets.off_track += 1,
                    EpisodeStatus::Reversed => self.resets.reversed += 1,
                    EpisodeStatus::Immobilized => self.resets.immobilized += 1,
                    _ => self.resets.crashed += 1,
                }
                self.pause = if status == EpisodeStatus::Crashed {
                    self.rules.collision_penalty
                } else {
                    self.rules.off_track_penalty
                };
                self.penalty_seconds += self.pause;
            }
            _ => {}
        }
        // One race is one trace episode; its steps count across the resets.
        TraceRow {
            steps: self.steps,
            reward: env.last_reward(),
            ..env.trace_row(-1, self.finished, self.pause)
        }
        .write(&mut self.trace)?;
        if self.gif {
            let text = format!(
                "lap {}/{}   {:.1} s   resets {}   {}",
                (self.lap_times.len() as u32 + 1).min(self.rules.laps),
                self.rules.laps,
                env.sim_time(),
                self.resets.total(),
                status.as_str()
            );
            self.shots.push(shot(env, &venv.batch().obs, &mut self.trail, text));
        }
        self.stop = self.finished
            || self.resets.total() > self.rules.max_resets
            || env.sim_time() + self.pause >= self.rules.max_seconds;
        Ok(())
    }

    fn on_episode_end(
        &mut self,
        venv: &mut VecEnv,
        _summary: &EpisodeSummary,
        obs: &mut ObsBatch,
    ) -> Result<AtEpisodeEnd, ObserverError> {
        if self.stop {
            return Ok(AtEpisodeEnd::Count);
        }
        let env = &mut venv.envs_mut()[0];
        if self.pause > 0.0 {
            let (f, u) = obs.rows_mut(0);
            env.race_reset(self.pause, f, u);
        } else if env.status() == EpisodeStatus::LapComplete {
            env.race_next_lap();
        } else {
            // The episode's own step cap, far beyond the race's time limit.
            return Ok(AtEpisodeEnd::Count);
        }
        venv.resume_env(0);
        Ok(AtEpisodeEnd::Continue)
    }

    fn should_stop(&self) -> bool {
        self.stop
    }
}

/// Drives one race (deterministic policy) in a [`race_config`] env; writes
/// `out/sim-trace.csv` and, with `gif`, `out/race.gif`.
pub fn race(
    agent: &Agent,
    cfg: &EnvConfig,
    rules: &RaceRules,
    seed: u64,
    out: &Path,
    gif: bool,
) -> anyhow::Result<RaceResult> {
    let shared = agent.env_for(cfg, "race")?;
    let spec = shared.obs_spec().clone();
    let mut env = VecEnv::from_shared(shared, 1, seed, Some(1));
    let mut driver = PolicyDriver::new(&agent.policy.policy, agent.policy.device, true, seed);

    let trace_path = out.join("sim-trace.csv");
    let mut trace = std::io::BufWriter::new(
        std::fs::File::create(&trace_path).with_context(|| format!("creating {}", trace_path.display()))?,
    );
    writeln!(trace, "{SIM_TRACE_HEADER}")?;
    let mut run = RaceRun {
        rules,
        trace,
        gif,
        trail: Vec::new(),
        shots: Vec::new(),
        lap_times: Vec::new(),
        resets: Resets::default(),
        penalty_seconds: 0.0,
        lap_start: 0.0,
        steps: 0,
        finished: false,
        pause: 0.0,
        stop: false,
    };
    run_episodes(&mut env, &mut driver, &EpisodePlan::new(1, seed), &mut run)
        .with_context(|| format!("racing {}", agent.checkpoint.display()))?;
    run.trace.flush()?;
    let racer = &env.envs()[0];
    if gif {
        let cam_cfg = cfg
            .camera_config()
            .filter(|_| spec.parts.iter().any(|p| p.dtype == ObsDtype::U8));
        write_gif(
            &out.join("race.gif"),
            &run.shots,
            &run.trail,
            racer.track(),
            cam_cfg.as_ref(),
            &GifOptions {
                fps: 15,
                every: None,
                width: 640,
            },
        )?;
    }
    Ok(RaceResult {
        agent: agent.name.clone(),
        checkpoint: agent.checkpoint.display().to_string(),
        track: cfg.world_name.clone(),
        race_type: cfg.race_type().name().to_string(),
        rules: rules.clone(),
        finished: run.finished,
        total_time: racer.sim_time(),
        lap_times: run.lap_times,
        resets: run.resets,
        penalty_seconds: run.penalty_seconds,
        last_lap_progress: if run.finished {
            100.0
        } else {
            racer.params().progress.max(0.0)
        },
        steps: run.steps,
    })
}

/// A markdown league table, fastest finished race first (unfinished races after, by laps
/// and progress).
pub fn league_table(results: &[RaceResult]) -> String {
    let mut rows: Vec<&RaceResult> = results.iter().collect();
    rows.sort_by(|a, b| {
        b.finished
            .cmp(&a.finished)
            .then(b.lap_times.len().cmp(&a.lap_times.len()))
            .then(if a.finished {
                a.total_time.total_cmp(&b.total_time)
            } else {
                b.last_lap_progress.total_cmp(&a.last_lap_progress)
            })
    });
    let mut s = String::from(
        "| # | agent | track | race | laps | total time (s) | lap times (s) | resets (off track / crash / reversed / stuck) | penalties (s) |\n\
         |---|---|---|---|---|---|---|---|---|\n",
    );
    for (i, r) in rows.iter().enumerate() {
        let laps: Vec<String> = r.lap_times.iter().map(|t| format!("{t:.2}")).collect();
        let total = if r.finished {
            format!("{:.2}", r.total_time)
        } else {
            format!("DNF ({:.0} % of lap {})", r.last_lap_progress, r.lap_times.len() + 1)
        };
        s += &format!(
            "| {} | {} | {} | {} | {}/{} | {} | {} | {} ({} / {} / {} / {}) | {:.1} |\n",
            i + 1,
            r.agent,
            r.track,
            r.race_type,
            r.lap_times.len(),
            r.rules.laps,
            total,
            if laps.is_empty() { "—".into() } else { laps.join(", ") },
            r.resets.total(),
            r.resets.off_track,
            r.resets.crashed,
            r.resets.reversed,
            r.resets.immobilized,
            r.penalty_seconds
        );
    }
    s
}
