//! The final evaluation (paper §5.2, Table 6) and its files.
//!
//! **Protocol.** For each (agent, scenario, track) cell, N episodes (default 20):
//! - the policy acts deterministically (argmax of the discrete head, mean of a Gaussian);
//! - the car drives the track's forward direction only (no alternation);
//! - episode k of N starts at fraction k/N of the lap, so the episodes differ and cover the
//!   whole track (the simapp's evaluation starts every episode at the same place, which makes
//!   a deterministic time-trial policy's N episodes identical);
//! - obstacles and bots are placed from a fixed evaluation seed (episode k uses the env RNG
//!   seeded from `(seed, k)`), so every agent meets the same layouts;
//! - an episode ends as in training (lap complete, crash, off track, reversed, immobilised)
//!   or after at most 100 000 steps.
//!
//! Per cell: completion rate, mean progress and mean lap time over completed episodes
//! (simulated seconds), each with a percentile-bootstrap 95 % interval (10 000 resamples,
//! seeded), and the project criterion (5 consecutive episodes at 100 % progress, in episode
//! order).
//!
//! Each cell's episodes also go to an evaluation sim-trace in DeepRacer-for-Cloud's layout
//! ([`crate::simtrace::EvaluationTraces`]): the rows of each env's episode, recorded by the
//! same observer that reads its result ([`EpisodeResults`]), episode k being trial k.

use crate::experiment::{Experiment, Origin};
use crate::files::write_atomic;
use crate::results::{EpisodeResult, Estimate, EvalCell, EvalResults};
use crate::simtrace::EvaluationTraces;
use crate::stats::{bootstrap_mean, consecutive_completions, RESAMPLES};
use anyhow::Context;
use racer_rl::checkpoint::LoadedPolicy;
use racer_rl::eval::PolicyDriver;
use racer_sim::config::EnvConfig;
use racer_sim::scenario::{evaluation_config, evaluation_env, EvalProtocol, RaceType, Venue};
use racer_sim::trace::TraceRow;
use racer_sim::EnvShared;
use racer_sim::EpisodeStatus;
use racer_sim::VecEnv;
use racer_sim::{run_episodes, AtEpisodeEnd, Driver, EpisodePlan, Observer, ObserverError};
use racer_sim::{Actions, EpisodeSummary, ObsBatch};
use std::cell::RefCell;
use std::path::{Path, PathBuf};
use std::rc::Rc;

/// The three tracks of the project.
pub use racer_sim::scenario::PAPER_TRACKS as TRACKS;

/// An evaluation's episodes, in env order (env k starting at k/N of the lap).
pub struct Evaluation {
    pub episodes: Vec<EpisodeResult>,
    /// When asked for: each episode's sim-trace rows (its prepare row, then one per step,
    /// `tstamp` from its own start), in the same order.
    pub traces: Vec<Vec<TraceRow<'static>>>,
}

/// A trained agent ready to evaluate: its network and the env settings it was trained with.
pub struct Agent {
    pub name: String,
    pub checkpoint: PathBuf,
    pub policy: LoadedPolicy,
    /// Sensors, camera, action space etc. of its training env.
    pub env: EnvConfig,
}

/// Turns each counted episode of an evaluation into an [`EpisodeResult`], read off the env
/// that holds its final state, and with `trace` records every env's sim-trace rows.
struct EpisodeResults<F: FnMut(&EpisodeResult)> {
    /// (env index, its episode).
    results: Vec<(usize, EpisodeResult)>,
    on_episode: F,
    trace: Option<TraceRecorder>,
}

/// The sim-trace rows of each env's one episode, as the simapp writes them: the `prepare`
/// row at the reset, then one row per step until the step that ends it (the env then holds
/// its final state, auto-reset being off). Read off the envs between steps, so the stepping
/// threads do nothing more; the cost is one row (a copy of the env's figures) per env step.
struct TraceRecorder {
    rows: Vec<Vec<TraceRow<'static>>>,
    /// `running[i]`: env i's episode has not ended yet.
    running: Vec<bool>,
    /// The discrete actions of the step just taken ([`ActionTap`]).
    actions: Rc<RefCell<Vec<i64>>>,
}

/// Passes a driver's actions on and keeps the discrete indices for the trace's `action`
/// column (an observer sees the envs, not what the driver chose; a continuous action is −1,
/// as in the training traces).
struct ActionTap<'a> {
    inner: &'a mut dyn Driver<VecEnv>,
    actions: Rc<RefCell<Vec<i64>>>,
}

impl Driver<VecEnv> for ActionTap<'_> {
    fn act(&mut self, env: &VecEnv, obs: &ObsBatch) -> Actions<'_> {
        let actions = self.inner.act(env, obs);
        let mut kept = self.actions.borrow_mut();
        kept.clear();
        if let Actions::Discrete(a) = &actions {
            kept.extend_from_slice(a);
        }
        actions
    }
    fn episodes_ended(&mut self, done: &[bool]) {
        self.inner.episodes_ended(done);
    }
}

impl<F: FnMut(&EpisodeResult)> Observer<VecEnv> for EpisodeResults<F> {
    fn on_reset(&mut self, env: &VecEnv, _obs: &ObsBatch) -> Result<(), ObserverError> {
        if let Some(t) = self.trace.as_mut() {
            t.rows = env.envs().iter().map(|e| vec![e.trace_row(-1, false, 0.0)]).collect();
            t.running = vec![true; env.envs().len()];
        }
        Ok(())
    }

    fn on_step(&mut self, env: &VecEnv) -> Result<(), ObserverError> {
        let Some(t) = self.trace.as_mut() else { return Ok(()) };
        let actions = t.actions.borrow();
        let finished = &env.batch().finished;
        for (i, e) in env.envs().iter().enumerate() {
            if !t.running[i] {
                continue;
            }
            let done = finished.iter().any(|f| f.env_index == i);
            if done && env.is_running(i) {
                // Auto-reset on: the env already shows its next episode's start.
                return Err("an evaluation sim-trace needs one episode per env (auto-reset off)".into());
            }
            let action = actions.get(i).copied().unwrap_or(-1);
            t.rows[i].push(e.trace_row(action, done, 0.0));
            t.running[i] = !done;
        }
        Ok(())
    }

    fn on_episode_end(
        &mut self,
        env: &mut VecEnv,
        summary: &EpisodeSummary,
        _obs: &mut ObsBatch,
    ) -> Result<AtEpisodeEnd, ObserverError> {
        let env = &env.envs()[summary.env_index];
        let completed = env.status() == EpisodeStatus::LapComplete;
        let r = EpisodeResult {
            progress: env.params().progress,
            lap_time: completed.then(|| env.sim_time()),
            completed,
            status: env.status().as_str().to_string(),
            steps: summary.length,
            episode_return: summary.episode_return,
        };
        (self.on_episode)(&r);
        self.results.push((summary.env_index, r));
        Ok(AtEpisodeEnd::Count)
    }
}

impl Agent {
    /// Loads a checkpoint and the env settings it was trained with
    /// ([`agent_env_config`]).
    pub fn load(name: &str, checkpoint: &Path, config: Option<&Path>) -> anyhow::Result<Agent> {
        let policy = LoadedPolicy::load(checkpoint, None)
            .with_context(|| format!("loading checkpoint {}", checkpoint.display()))?;
        let env = agent_env_config(checkpoint, config)?;
        Ok(Agent {
            name: name.to_string(),
            checkpoint: checkpoint.to_path_buf(),
            policy,
            env,
        })
    }

    /// Builds the env of `cfg` and checks that this agent's network can drive it.
    pub fn env_for(&self, cfg: &EnvConfig, what: &str) -> anyhow::Result<std::sync::Arc<EnvShared>> {
        let shared = EnvShared::with_provider(cfg, racer_python::PYTHON_REWARDS)
            .with_context(|| format!("building the {what} env on {}", cfg.world_name))?;
        if let Some(clamp) = shared.track_width_clamp() {
            eprintln!("{}: note: {}: {clamp}", self.name, cfg.world_name);
        }
        check_agent_fits(&self.checkpoint, &self.policy, &shared)?;
        Ok(shared)
    }

    /// Runs one evaluation of `protocol` at `venue` (racer-sim's scenario layer and episode
    /// runner); `on_episode` is called as each episode ends. Results are in env order, env k
    /// starting at k/N of the lap: the order the project criterion reads them in. With
    /// `trace`, each episode's sim-trace rows come with them.
    pub fn evaluate(
        &self,
        venue: &Venue<'_>,
        protocol: &EvalProtocol,
        trace: bool,
        on_episode: impl FnMut(&EpisodeResult),
    ) -> anyhow::Result<Evaluation> {
        let cfg = evaluation_config(&self.env, venue, protocol);
        let mut env = evaluation_env(self.env_for(&cfg, "evaluation")?, protocol, None);
        let mut policy = PolicyDriver::new(&self.policy.policy, self.policy.device, true, protocol.seed);
        let actions = Rc::new(RefCell::new(Vec::new()));
        let mut driver = ActionTap {
            inner: &mut policy,
            actions: Rc::clone(&actions),
        };
        let mut observer = EpisodeResults {
            results: Vec::with_capacity(protocol.episodes),
            on_episode,
            trace: trace.then(|| TraceRecorder {
                rows: Vec::new(),
                running: Vec::new(),
                actions,
            }),
        };
        let plan = EpisodePlan::new(protocol.episodes.max(1), protocol.seed);
        run_episodes(&mut env, &mut driver, &plan, &mut observer)?;
        let mut results = observer.results;
        results.sort_by_key(|(k, _)| *k);
        let traces = match observer.trace {
            Some(mut t) => results.iter().map(|(k, _)| std::mem::take(&mut t.rows[*k])).collect(),
            None => Vec::new(),
        };
        Ok(Evaluation {
            episodes: results.into_iter().map(|(_, r)| r).collect(),
            traces,
        })
    }
}

/// The env settings (sensors, camera, action space, …) a checkpoint was trained with:
/// `config` if given (an experiment TOML such as the stage's own `config.toml`, or a bare
/// `[env]`-style simulator TOML), else the stage's `config.toml` (the checkpoint's
/// `../../config.toml`), else the simulator's defaults with the checkpoint's `sensor` and
/// `action_space`.
pub fn agent_env_config(checkpoint: &Path, config: Option<&Path>) -> anyhow::Result<EnvConfig> {
    let stage_cfg = checkpoint
        .parent()
        .and_then(Path::parent)
        .map(|d| d.join("config.toml"))
        .filter(|p| p.is_file());
    match config.map(Path::to_path_buf).or(stage_cfg) {
        Some(p) => {
            let file = p.display().to_string();
            let text = std::fs::read_to_string(&p).with_context(|| format!("reading {file}"))?;
            let table: toml::Table = text.parse().with_context(|| format!("parsing {file}"))?;
            // An experiment has a name and keeps the simulator keys under [env].
            if table.contains_key("name") || table.get("env").is_some_and(|v| v.is_table()) {
                let origin = Origin::whole_file(&file, &text, "experiment".into());
                Ok(Experiment::from_table_in(&table, &origin)?.env)
            } else {
                EnvConfig::from_toml_file(&p).with_context(|| format!("loading environment config {file}"))
            }
        }
        None => {
            let meta = racer_rl::checkpoint::read_meta(checkpoint)?;
            let mut env = EnvConfig::default();
            if let Some(md) = meta.model_metadata {
                if let Some(s) = md.get("sensor") {
                    env.sensor = serde_json::from_value(s.clone()).context("model_metadata.sensor")?;
                }
                if let Some(a) = md.get("action_space") {
                    env.action_space = serde_json::from_value(a.clone()).context("model_metadata.action_space")?;
                }
            }
            Ok(env)
        }
    }
}

/// The one check between a checkpoint's network and an env it is about to drive (eval, the
/// pipeline's final evaluation, video): the error names the sensor or size that differs.
pub fn check_agent_fits(checkpoint: &Path, policy: &LoadedPolicy, env: &EnvShared) -> anyhow::Result<()> {
    racer_sim::check_spaces_fit(
        (policy.observation_spec(), policy.action_spec()),
        (env.obs_spec(), &env.action_space().spec()),
    )
    .map_err(|d| {
        anyhow::anyhow!(
            "checkpoint {} cannot drive this environment: {d}. Pass the experiment or environment TOML \
             the agent was trained with (--config; the stage's config.toml is used when it lies beside \
             checkpoints/): its sensors, [camera] size and action_space decide what the network reads",
            checkpoint.display()
        )
    })
}

/// Summarises a cell's episodes (bootstrap seeds derived from `seed`).
pub fn make_cell(
    agent: &str,
    scenario: RaceType,
    track: &str,
    native: bool,
    episodes: Vec<EpisodeResult>,
    seed: u64,
) -> EvalCell {
    let completed: Vec<bool> = episodes.iter().map(|e| e.completed).collect();
    let flags: Vec<f64> = completed.iter().map(|&c| if c { 1.0 } else { 0.0 }).collect();
    let progress: Vec<f64> = episodes.iter().map(|e| e.progress).collect();
    let laps: Vec<f64> = episodes.iter().filter_map(|e| e.lap_time).collect();
    let zero = Estimate {
        mean: 0.0,
        lo: 0.0,
        hi: 0.0,
    };
    EvalCell {
        agent: agent.to_string(),
        scenario: scenario.name().to_string(),
        track: track.to_string(),
        native,
        completion_rate: bootstrap_mean(&flags, RESAMPLES, seed).unwrap_or(zero),
        progress: bootstrap_mean(&progress, RESAMPLES, seed.wrapping_add(1)).unwrap_or(zero),
        lap_time: bootstrap_mean(&laps, RESAMPLES, seed.wrapping_add(2)),
        criterion_met: consecutive_completions(&completed, 5),
        episodes,
    }
}

/// A cell's Compl. / Prog. / Lap columns (Table 6's formats), or dashes.
fn cell_columns(c: Option<&EvalCell>) -> [String; 3] {
    use crate::tables::{fmt_completion_marked, fmt_lap, fmt_progress};
    match c {
        None => ["—".into(), "—".into(), "—".into()],
        Some(c) => [fmt_completion_marked(c), fmt_progress(c), fmt_lap(c)],
    }
}

/// `results.md`: a table laid out like the paper's Table 6, then the per-track time-trial
/// cells.
pub fn markdown(r: &EvalResults) -> String {
    let mut agents: Vec<&str> = Vec::new();
    for c in &r.cells {
        if !agents.contains(&c.agent.as_str()) {
            agents.push(&c.agent);
        }
    }
    let n_eps = r.cells.iter().map(|c| c.episodes.len()).max().unwrap_or(0);
    let mut s = String::new();
    s.push_str(&format!(
        "# Final evaluation\n\nn = {n_eps} episodes per cell (deterministic policy, forward direction, \
         episode k of n starting at k/n of the lap, fixed obstacle/bot seed). Compl. = fraction of \
         episodes reaching 100 % progress; Prog. = mean progress (%); Lap = mean lap time over \
         completed episodes (simulated s). Brackets: bootstrap 95 % CI. ✓ = project criterion met \
         (5 consecutive episodes at 100 %). “—”: not evaluated; “n/a”: no completed lap.\n\n"
    ));
    s.push_str(&crate::tables::render_table6(r));
    let tt_agents: Vec<&str> = agents
        .iter()
        .copied()
        .filter(|a| r.cells.iter().any(|c| c.agent == *a && c.scenario == "time_trial"))
        .collect();
    if !tt_agents.is_empty() {
        let mut tracks: Vec<&str> = TRACKS.to_vec();
        for c in &r.cells {
            if c.scenario == "time_trial" && !tracks.contains(&c.track.as_str()) {
                tracks.push(&c.track);
            }
        }
        if tracks.len() <= TRACKS.len() {
            s.push_str(&tracks_as_columns(r, &tt_agents, &tracks));
        } else {
            s.push_str(&tracks_as_rows(r, &tt_agents, &tracks));
        }
    }
    s.push_str("\n## Checkpoints\n\n");
    for (a, p) in &r.checkpoints {
        s.push_str(&format!("- `{a}`: `{p}`\n"));
    }
    s
}

/// The per-track time-trial table with a column group per track: one row per agent (the
/// three project tracks fit across a page).
fn tracks_as_columns(r: &EvalResults, agents: &[&str], tracks: &[&str]) -> String {
    let mut s = per_track_header("Agent", tracks.iter().map(|t| t.to_string()));
    for a in agents {
        s.push_str(&format!("| `{a}` |"));
        for t in tracks {
            for col in cell_columns(time_trial_cell(r, a, t)) {
                s.push_str(&format!(" {col} |"));
            }
        }
        s.push('\n');
    }
    s
}

/// The per-track time-trial table with a row per track (held-out track sets are too many
/// for columns), then each agent's mean and lowest completion over the tracks other than
/// its native one: the generalisation summary.
fn tracks_as_rows(r: &EvalResults, agents: &[&str], tracks: &[&str]) -> String {
    let mut s = per_track_header("Track", agents.iter().map(|a| format!("`{a}`")));
    for t in tracks {
        if agents.iter().all(|a| time_trial_cell(r, a, t).is_none()) {
            continue;
        }
        s.push_str(&format!("| {t} |"));
        for a in agents {
            for col in cell_columns(time_trial_cell(r, a, t)) {
                s.push_str(&format!(" {col} |"));
            }
        }
        s.push('\n');
    }
    let mut mean_row = String::from("| **mean, other tracks** |");
    let mut low_row = String::from("| **lowest, other tracks** |");
    for a in agents {
        let cells: Vec<&EvalCell> = tracks
            .iter()
            .filter_map(|t| time_trial_cell(r, a, t))
            .filter(|c| !c.native)
            .collect();
        let lowest = cells
            .iter()
            .min_by(|x, y| x.completion_rate.mean.total_cmp(&y.completion_rate.mean));
        match lowest {
            None => {
                mean_row.push_str(" — | — | — |");
                low_row.push_str(" — | — | — |");
            }
            Some(low) => {
                let n = cells.len() as f64;
                let mean = |f: fn(&EvalCell) -> f64| cells.iter().map(|c| f(c)).sum::<f64>() / n;
                mean_row.push_str(&format!(
                    " {:.2} ({} tracks) | {:.1} | |",
                    mean(|c| c.completion_rate.mean),
                    cells.len(),
                    mean(|c| c.progress.mean)
                ));
                low_row.push_str(&format!(" {:.2} ({}) | | |", low.completion_rate.mean, low.track));
            }
        }
    }
    s.push_str(&format!("{mean_row}\n{low_row}\n"));
    s
}

/// The heading and header rows of a per-track table: `first`, then a Compl. / Prog. / Lap
/// column group per label.
fn per_track_header(first: &str, groups: impl Iterator<Item = String>) -> String {
    let mut s = format!("\n## Time trial on every track\n\n| {first} |");
    let mut rule = String::from("|---|");
    for g in groups {
        s.push_str(&format!(" {g} Compl. | Prog. (%) | Lap (s) |"));
        rule.push_str("---|---|---|");
    }
    s.push('\n');
    s.push_str(&rule);
    s.push('\n');
    s
}

fn time_trial_cell<'a>(r: &'a EvalResults, agent: &str, track: &str) -> Option<&'a EvalCell> {
    r.cells
        .iter()
        .find(|c| c.agent == agent && c.scenario == "time_trial" && c.track == track)
}

/// Writes `dir/results.json` and `dir/results.md`.
pub fn write_results(dir: &Path, r: &EvalResults) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let json = dir.join("results.json");
    let text = serde_json::to_string_pretty(r)?;
    write_atomic(&json, text.as_bytes())?;
    write_atomic(&dir.join("results.md"), markdown(r).as_bytes())
}

/// A progress bar over evaluation episodes.
pub fn episode_bar(total: u64, prefix: String) -> indicatif::ProgressBar {
    let pb = indicatif::ProgressBar::new(total);
    pb.set_style(
        indicatif::ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} episodes {msg} ({elapsed})")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    pb.set_prefix(prefix);
    pb
}

/// Evaluates one cell (`protocol` on `track` with `race`) with a progress bar; returns the
/// cell. With `traces`, its sim-trace goes there as one evaluation folder.
pub fn eval_cell(
    agent: &Agent,
    race: RaceType,
    track: &str,
    native: bool,
    protocol: &EvalProtocol,
    traces: Option<&mut EvaluationTraces>,
) -> anyhow::Result<EvalCell> {
    let pb = episode_bar(
        protocol.episodes as u64,
        format!("eval {} {} {}", agent.name, race, track),
    );
    let (mut done, mut completed, mut prog) = (0usize, 0usize, 0.0f64);
    let evaluation = agent.evaluate(&Venue::Track { track, race }, protocol, traces.is_some(), |e| {
        done += 1;
        completed += e.completed as usize;
        prog += e.progress;
        pb.set_message(format!("compl {completed}/{done} prog {:.1}%", prog / done as f64));
        pb.inc(1);
    })?;
    pb.finish_and_clear();
    let cell = make_cell(&agent.name, race, track, native, evaluation.episodes, protocol.seed);
    let written = match traces {
        Some(traces) => {
            let about = serde_json::json!({
                "agent": cell.agent,
                "checkpoint": agent.checkpoint.display().to_string(),
                "scenario": cell.scenario,
                "track": cell.track,
                "native": native,
                "episodes": protocol.episodes,
                "seed": protocol.seed,
                "max_steps": protocol.max_steps,
            });
            Some(traces.write(evaluation.traces, &about)?)
        }
        None => None,
    };
    let line = format!(
        "eval {:<10} {:<16} {:<18} compl {:.2} prog {:.1}% lap {}{}",
        cell.agent,
        cell.scenario,
        cell.track,
        cell.completion_rate.mean,
        cell.progress.mean,
        cell.lap_time.map_or("n/a".into(), |l| format!("{:.2}s", l.mean)),
        if cell.criterion_met { " (criterion met)" } else { "" }
    );
    println!("{line}");
    if let Some(path) = written {
        println!("     sim-trace {}", path.display());
    }
    Ok(cell)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ep(progress: f64, lap: Option<f64>) -> EpisodeResult {
        EpisodeResult {
            progress,
            lap_time: lap,
            completed: lap.is_some(),
            status: if lap.is_some() { "lap_complete" } else { "off_track" }.into(),
            steps: 10,
            episode_return: 1.0,
        }
    }

    #[test]
    fn markdown_has_table6_layout() {
        let a = make_cell(
            "tt_wide",
            RaceType::TimeTrial,
            TRACKS[0],
            true,
            vec![ep(100.0, Some(40.0)), ep(50.0, None)],
            1,
        );
        let b = make_cell(
            "tt_wide",
            RaceType::ObjectAvoidance,
            TRACKS[0],
            false,
            vec![ep(10.0, None)],
            1,
        );
        let r = EvalResults {
            checkpoints: vec![("tt_wide".into(), "x.json".into())],
            cells: vec![a, b],
        };
        let md = markdown(&r);
        assert!(md.contains("| `tt_wide` | 0.50 [0.00, 1.00] | 75.0 [50.0, 100.0] | 40.00 [40.00, 40.00] | 0.00 [0.00, 0.00] | 10.0 [10.0, 10.0] | n/a | — | — | — |"), "{md}");
        assert!(md.contains("Time trial on every track"));
    }

    #[test]
    fn many_tracks_are_rows_with_the_mean_and_lowest_of_the_other_tracks() {
        let tt = |track: &str, native: bool, eps: Vec<EpisodeResult>| {
            make_cell("gen", RaceType::TimeTrial, track, native, eps, 1)
        };
        let r = EvalResults {
            checkpoints: vec![("gen".into(), "x.json".into())],
            cells: vec![
                // The native track is left out of the summary rows.
                tt(TRACKS[0], true, vec![ep(10.0, None), ep(10.0, None)]),
                tt("Monaco", false, vec![ep(100.0, Some(30.0)), ep(50.0, None)]),
                tt("Austin", false, vec![ep(100.0, Some(20.0)), ep(100.0, Some(22.0))]),
                tt("Oval_track", false, vec![ep(100.0, Some(9.0)), ep(100.0, Some(9.0))]),
            ],
        };
        let md = markdown(&r);
        let rows: Vec<&str> = md.lines().filter(|l| l.starts_with("| Monaco |")).collect();
        assert_eq!(rows.len(), 1, "{md}");
        assert!(
            rows[0].starts_with("| Monaco | 0.50 [0.00, 1.00] | 75.0 [50.0, 100.0] | 30.00"),
            "{md}"
        );
        // Tracks without a cell (two project tracks here) get no row.
        assert!(!md.contains("| Vegas_track |"), "{md}");
        // Mean completion of (0.5, 1, 1) and mean progress of (75, 100, 100).
        assert!(
            md.contains("| **mean, other tracks** | 0.83 (3 tracks) | 91.7 | |"),
            "{md}"
        );
        assert!(md.contains("| **lowest, other tracks** | 0.50 (Monaco) | | |"), "{md}");
    }
}
