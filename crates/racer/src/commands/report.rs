//! `racer report`: the paper's Figures 1–3 (PNG + SVG, drawn with plotters) and `report.md`
//! (Table 6 from `eval/results.json`, the figures, final training metrics per stage, and a
//! line for every input that was missing) from a run directory.
//!
//! Inputs, all optional: `RUN_DIR/<stage>/progress.csv` for the paper's stages (`tt_wide`,
//! `tt_track`, `tt_vegas`, `oa_part2`, `h2b_part2`) and any other stage folder holding a
//! `progress.csv`, and `RUN_DIR/eval/results.json`. What exists is plotted; what does not is
//! named in the report. Malformed files are errors naming the file and line.
//!
//! Stages with training sim-traces (`<stage>/training-simtrace/<N>-iteration.csv`) also get
//! the log-analysis notebooks' view of their last iteration with an episode (and of any
//! `--analyse STAGE:ITERATION`): the track with every step coloured by reward and by speed,
//! reward per waypoint, the actions taken, and the per-episode table in report.md.

mod figures;
pub(crate) mod traces;
use crate::tables as table;

use crate::commands::race::CheckpointRace;
use crate::progress::{Progress, STEPS};
use crate::results::EvalResults;
use anyhow::Context;
use figures::{BoxCell, BoxPanel, Figure, Line, LinePanel, Panel, Rule, YRange, SMOOTH_WINDOW};
use plotters::prelude::{RGBColor, SeriesLabelPosition};
use std::fmt::Write;
use std::path::{Path, PathBuf};

/// The time-trial curriculum, in training order (Figure 1).
pub const TIME_TRIAL_STAGES: [&str; 3] = ["tt_wide", "tt_track", "tt_vegas"];
/// The Part II stages (Figure 2).
pub const PART2_STAGES: [&str; 2] = ["oa_part2", "h2b_part2"];
/// PPO's early-stop threshold on the approximate KL (paper Table 3), drawn dashed.
pub const TARGET_KL: f64 = 0.05;

/// Figure file stems and sizes (pixels), also used by the tests.
pub const FIGURE1: (&str, (u32, u32)) = ("figure1_time_trial", (1800, 520));
pub const FIGURE2: (&str, (u32, u32)) = ("figure2_part2", (1800, 520));
pub const FIGURE_OTHER: (&str, (u32, u32)) = ("figure_other_stages", (1800, 520));
pub const FIGURE3: &str = "figure3_evaluation";
pub const FIGURE_LAP_TIME: (&str, (u32, u32)) = ("figure_lap_time_vs_training_time", (1400, 520));
/// The training wall-clock column of progress.csv.
const WALL_SECONDS: &str = "time/wall_seconds";
/// Figure 3's height; its width grows with the number of cells ([`figure3_width`]).
pub const FIGURE3_HEIGHT: u32 = 1000;

/// Figure 3's width for `cells` evaluated cells.
pub fn figure3_width(cells: usize) -> u32 {
    (140 + 120 * cells as u32).max(900)
}

/// `racer report` arguments.
#[derive(clap::Args)]
pub struct ReportArgs {
    /// The run directory: `<stage>/progress.csv` per training stage and `eval/results.json`.
    run_dir: PathBuf,
    /// Output directory for report.md and the figures [default: RUN_DIR/report].
    #[arg(long)]
    out: Option<PathBuf>,
    /// Also draw the sim-trace figures and episode table of this iteration of a stage (N of
    /// `STAGE/training-simtrace/N-iteration.csv`), besides each stage's last; repeatable.
    #[arg(long, value_name = "STAGE:ITERATION", value_parser = parse_analyse)]
    analyse: Vec<(String, u64)>,
}

/// `STAGE:ITERATION` of `--analyse` (the stage is everything before the last colon).
fn parse_analyse(s: &str) -> Result<(String, u64), String> {
    let (stage, iteration) = s
        .rsplit_once(':')
        .ok_or_else(|| format!("{s:?}: expected STAGE:ITERATION, e.g. tt_wide:12"))?;
    if stage.is_empty() {
        return Err(format!("{s:?}: no stage before the colon"));
    }
    let iteration = iteration
        .parse()
        .map_err(|_| format!("{s:?}: the iteration {iteration:?} is not a whole number ≥ 0"))?;
    Ok((stage.to_string(), iteration))
}

/// What `racer report` draws besides the default figures.
#[derive(Debug, Clone, Default)]
pub struct ReportOptions {
    /// `(stage, iteration)` pairs whose sim-traces are analysed besides each stage's last.
    pub analyse: Vec<(String, u64)>,
}

/// Runs `racer report`.
pub fn run(args: ReportArgs) -> anyhow::Result<()> {
    let out = args.out.clone().unwrap_or_else(|| args.run_dir.join("report"));
    let options = ReportOptions { analyse: args.analyse };
    let md = write_report_with(&args.run_dir, &out, &options)?;
    println!("wrote {}", md.display());
    Ok(())
}

/// Writes the report of `run_dir` into `run_dir/report/` and returns the path of report.md.
pub fn write_report(run_dir: &Path) -> anyhow::Result<PathBuf> {
    write_report_to(run_dir, &run_dir.join("report"))
}

/// One training stage's log.
struct Stage {
    name: String,
    progress: Progress,
}

/// The colour of a stage or agent in every figure (the paper's: tt_wide blue, tt_track cyan,
/// tt_vegas purple, oa_part2 red, h2b_part2 green; others from a fixed palette).
fn color_of(name: &str, others: &[String]) -> RGBColor {
    match name {
        "tt_wide" => RGBColor(31, 119, 180),
        "tt_track" => RGBColor(23, 190, 207),
        "tt_vegas" => RGBColor(148, 103, 189),
        "oa_part2" => RGBColor(214, 39, 40),
        "h2b_part2" => RGBColor(44, 160, 44),
        _ => {
            const PALETTE: [RGBColor; 6] = [
                RGBColor(255, 127, 14),
                RGBColor(140, 86, 75),
                RGBColor(227, 119, 194),
                RGBColor(127, 127, 127),
                RGBColor(188, 189, 34),
                RGBColor(31, 70, 120),
            ];
            let i = others.iter().position(|o| o == name).unwrap_or(0);
            PALETTE[i % PALETTE.len()]
        }
    }
}

fn rel(run_dir: &Path, p: &Path) -> String {
    p.strip_prefix(run_dir).unwrap_or(p).display().to_string()
}

/// Reads every stage log: the paper's stages that exist, then other folders of `run_dir`
/// with a `progress.csv` (sorted by name). Notes the paper's stages that are missing.
fn load_stages(run_dir: &Path, missing: &mut Vec<String>) -> anyhow::Result<Vec<Stage>> {
    let mut stages = Vec::new();
    for name in TIME_TRIAL_STAGES.iter().chain(&PART2_STAGES) {
        let path = run_dir.join(name).join("progress.csv");
        if path.is_file() {
            stages.push(Stage {
                name: name.to_string(),
                progress: Progress::read(&path)?,
            });
        } else {
            let fig = if TIME_TRIAL_STAGES.contains(name) {
                "Figure 1"
            } else {
                "Figure 2"
            };
            missing.push(format!(
                "stage `{name}`: `{}` not found; left out of {fig} and the training table.",
                rel(run_dir, &path)
            ));
        }
    }
    let mut others: Vec<(String, PathBuf)> = Vec::new();
    if let Ok(rd) = std::fs::read_dir(run_dir) {
        for e in rd.flatten() {
            let name = e.file_name().to_string_lossy().to_string();
            let path = e.path().join("progress.csv");
            let known = TIME_TRIAL_STAGES.contains(&name.as_str()) || PART2_STAGES.contains(&name.as_str());
            if !known && name != "eval" && name != "report" && path.is_file() {
                others.push((name, path));
            }
        }
    }
    others.sort();
    for (name, path) in others {
        stages.push(Stage {
            name,
            progress: Progress::read(&path)?,
        });
    }
    for s in &stages {
        if s.progress.is_empty() {
            missing.push(format!(
                "stage `{}`: `{}` has a header but no rows.",
                s.name,
                rel(run_dir, &s.progress.path)
            ));
        } else if s.progress.x_name() != STEPS {
            missing.push(format!(
                "stage `{}`: no `{STEPS}` column; its curves use `{}` as the x axis.",
                s.name,
                s.progress.x_name()
            ));
        }
    }
    Ok(stages)
}

/// Notes a stage that has rows but no values in `column` (its curve is missing from `what`).
fn note_column(stage: &Stage, column: &str, what: &str, run_dir: &Path, missing: &mut Vec<String>) {
    if !stage.progress.is_empty() && !stage.progress.has(column) {
        missing.push(format!(
            "stage `{}`: `{}` has no values in `{column}`; no curve in {what}.",
            stage.name,
            rel(run_dir, &stage.progress.path)
        ));
    }
}

fn line(stage: &Stage, column: &str, others: &[String]) -> Line {
    Line {
        label: stage.name.clone(),
        color: color_of(&stage.name, others),
        points: stage.progress.series(column),
    }
}

fn kl_rule() -> Rule {
    Rule {
        y: TARGET_KL,
        label: format!("early stop {TARGET_KL}"),
        dotted: false,
    }
}

fn progress_range() -> YRange {
    YRange::AtLeast(0.0, 105.0)
}

/// Figure 1: (a) mean progress of the time-trial stages end to end on one env-step axis,
/// (b) tt_wide mean episode reward, (c) tt_wide approx KL with the early-stop line.
fn figure1(run_dir: &Path, stages: &[Stage], others: &[String], missing: &mut Vec<String>) -> Option<Figure> {
    let tt: Vec<&Stage> = TIME_TRIAL_STAGES
        .iter()
        .filter_map(|n| stages.iter().find(|s| s.name == *n))
        .collect();
    if tt.is_empty() {
        missing.push("Figure 1 not drawn: none of tt_wide, tt_track, tt_vegas has a progress.csv.".into());
        return None;
    }
    let mut offset = 0.0;
    let mut lines = Vec::new();
    let mut marks = Vec::new();
    for (k, s) in tt.iter().enumerate() {
        note_column(s, "race/progress_mean", "Figure 1 (a)", run_dir, missing);
        let mut l = line(s, "race/progress_mean", others);
        for p in &mut l.points {
            p.0 += offset;
        }
        if k > 0 {
            marks.push((offset, format!(" {} starts", s.name)));
        }
        lines.push(l);
        offset += s.progress.final_x().unwrap_or(0.0);
    }
    let wide = tt.iter().find(|s| s.name == "tt_wide");
    let wide_line = |col: &str, missing: &mut Vec<String>| -> Vec<Line> {
        match wide {
            Some(s) => {
                note_column(s, col, "Figure 1", run_dir, missing);
                vec![line(s, col, others)]
            }
            None => vec![],
        }
    };
    let why = |col: &str| match wide {
        Some(_) => format!("no {col} values in tt_wide/progress.csv"),
        None => "no tt_wide/progress.csv".to_string(),
    };
    let reward = wide_line("rollout/ep_rew_mean", missing);
    let kl = wide_line("train/approx_kl", missing);
    Some(Figure {
        title: "Figure 1: time-trial training dynamics".into(),
        size: FIGURE1.1,
        grid: (1, 3),
        panels: vec![
            Panel::Line(LinePanel {
                title: "(a) mean lap progress (stages end to end)".into(),
                x_label: "env steps (all stages)".into(),
                y_label: "mean progress (%)".into(),
                lines,
                rules: vec![],
                marks,
                y_range: progress_range(),
                legend: SeriesLabelPosition::LowerRight,
                empty: "no race/progress_mean values".into(),
                smooth: true,
            }),
            Panel::Line(LinePanel {
                title: "(b) mean episode reward (tt_wide)".into(),
                x_label: "env steps".into(),
                y_label: "mean episode reward".into(),
                lines: reward,
                rules: vec![],
                marks: vec![],
                y_range: YRange::Auto,
                legend: SeriesLabelPosition::LowerRight,
                empty: why("rollout/ep_rew_mean"),
                smooth: true,
            }),
            Panel::Line(LinePanel {
                title: "(c) approx. KL divergence (tt_wide)".into(),
                x_label: "env steps".into(),
                y_label: "approx KL".into(),
                lines: kl,
                rules: vec![kl_rule()],
                marks: vec![],
                y_range: YRange::AtLeast(0.0, 0.06),
                legend: SeriesLabelPosition::UpperRight,
                empty: why("train/approx_kl"),
                smooth: true,
            }),
        ],
    })
}

/// Three panels (progress, crash rate, KL) of a set of stages, each on its own env steps.
fn dynamics_figure(
    title: &str,
    size: (u32, u32),
    group: &[&Stage],
    others: &[String],
    run_dir: &Path,
    fig_name: &str,
    missing: &mut Vec<String>,
) -> Figure {
    let panel = |col: &str, t: &str, y: &str, range: YRange, rules: Vec<Rule>, legend, missing: &mut Vec<String>| {
        for s in group {
            note_column(s, col, fig_name, run_dir, missing);
        }
        Panel::Line(LinePanel {
            title: t.into(),
            x_label: "env steps".into(),
            y_label: y.into(),
            lines: group.iter().map(|s| line(s, col, others)).collect(),
            rules,
            marks: vec![],
            y_range: range,
            legend,
            empty: format!("no {col} values"),
            smooth: true,
        })
    };
    Figure {
        title: title.into(),
        size,
        grid: (1, 3),
        panels: vec![
            panel(
                "race/progress_mean",
                "(a) mean lap progress",
                "mean progress (%)",
                progress_range(),
                vec![],
                SeriesLabelPosition::LowerRight,
                missing,
            ),
            panel(
                "race/crash_rate",
                "(b) crash rate",
                "crashed episodes (fraction)",
                YRange::AtLeast(0.0, 1.0),
                vec![],
                SeriesLabelPosition::UpperRight,
                missing,
            ),
            panel(
                "train/approx_kl",
                "(c) approx. KL divergence",
                "approx KL",
                YRange::AtLeast(0.0, 0.06),
                vec![kl_rule()],
                SeriesLabelPosition::UpperRight,
                missing,
            ),
        ],
    }
}

/// Training minutes of `stage` at `iteration`, from its progress.csv.
fn training_minutes(stages: &[Stage], stage: &str, iteration: u64) -> Option<f64> {
    let s = stages.iter().find(|s| s.name == stage)?;
    Some(s.progress.at_iteration(WALL_SECONDS, iteration)? / 60.0)
}

/// The stages of `races` in first-seen order (the pipeline writes them in stage order).
fn stage_order(races: &[CheckpointRace]) -> Vec<&str> {
    let mut names: Vec<&str> = Vec::new();
    for r in races {
        if !names.contains(&r.stage.as_str()) {
            names.push(&r.stage);
        }
    }
    names
}

/// The lap-time-vs-training-time figure of the pipeline's checkpoint races.
fn lap_time_figure(races: &[CheckpointRace], stages: &[Stage], others: &[String], missing: &mut Vec<String>) -> Figure {
    let names = stage_order(races);
    let mut laps = Vec::new();
    let mut resets = Vec::new();
    for name in names {
        let (mut lap_points, mut reset_points) = (Vec::new(), Vec::new());
        for r in races.iter().filter(|r| r.stage == name) {
            let Some(minutes) = training_minutes(stages, name, r.iteration) else {
                missing.push(format!(
                    "checkpoint race `{name}` iteration {}: no `{WALL_SECONDS}` for that iteration in \
                     `{name}/progress.csv`; left out of the lap-time figure.",
                    r.iteration
                ));
                continue;
            };
            if let Some(lap) = r.race.finished_mean_lap() {
                lap_points.push((minutes, lap));
            }
            reset_points.push((minutes, f64::from(r.race.resets.total())));
        }
        let color = color_of(name, others);
        laps.push(Line {
            label: name.to_string(),
            color,
            points: lap_points,
        });
        resets.push(Line {
            label: name.to_string(),
            color,
            points: reset_points,
        });
    }
    let panel = |title: &str, y: &str, lines, range, empty: &str| {
        Panel::Line(LinePanel {
            title: title.into(),
            x_label: "training wall time (min)".into(),
            y_label: y.into(),
            lines,
            rules: vec![],
            marks: vec![],
            y_range: range,
            legend: SeriesLabelPosition::UpperRight,
            empty: empty.into(),
            smooth: false,
        })
    };
    Figure {
        title: "Lap time against training time (league-format races of every checkpoint)".into(),
        size: FIGURE_LAP_TIME.1,
        grid: (1, 2),
        panels: vec![
            panel(
                "(a) mean lap time, penalties included",
                "mean lap (s)",
                laps,
                YRange::Auto,
                "no finished race",
            ),
            panel(
                "(b) resets per race",
                "resets",
                resets,
                YRange::AtLeast(0.0, 1.0),
                "no checkpoint race",
            ),
        ],
    }
}

/// One row per checkpoint race, and each stage's fastest clean checkpoint.
fn checkpoint_race_table(races: &[CheckpointRace], stages: &[Stage]) -> String {
    let mut md = String::from(
        "| Stage | Iteration | Training (min) | Finished | Resets | Mean lap (s) | Best lap (s) | Total (s) |\n\
         |---|---:|---:|---|---:|---:|---:|---:|\n",
    );
    for r in races {
        let best = r.race.lap_times.iter().copied().reduce(f64::min);
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {} | {} | {} | {:.2} |",
            r.stage,
            r.iteration,
            fmt_opt(training_minutes(stages, &r.stage, r.iteration), 1),
            if r.race.finished { "yes" } else { "DNF" },
            r.race.resets.total(),
            fmt_opt(r.race.clean_mean_lap(), 2),
            fmt_opt(best, 2),
            r.race.total_time
        );
    }
    let names = stage_order(races);
    md.push('\n');
    for name in names {
        let best = races
            .iter()
            .filter(|r| r.stage == name)
            .filter_map(|r| Some((r.race.clean_mean_lap()?, r)))
            .min_by(|a, b| a.0.total_cmp(&b.0));
        let _ = match best {
            Some((lap, r)) => writeln!(
                md,
                "- `{name}`: fastest clean race at iteration {} ({} min of training): mean lap {lap:.2} s.",
                r.iteration,
                fmt_opt(training_minutes(stages, name, r.iteration), 1)
            ),
            None => writeln!(md, "- `{name}`: no clean race."),
        };
    }
    md
}

/// Figure 3: per-episode progress (with the 100 % line dotted) and lap time of completed
/// episodes, one box per evaluated cell.
fn figure3(results: &EvalResults) -> Figure {
    let cells = table::ordered_cells(results);
    let agents = table::agents(results);
    let boxes = |lap: bool| -> Vec<BoxCell> {
        cells
            .iter()
            .map(|c| BoxCell {
                label: vec![
                    c.agent.clone(),
                    format!(
                        "{}{}",
                        table::scenario_abbrev(&c.scenario),
                        match table::cell_role(results, c) {
                            "native" => "",
                            "transfer" => " (transfer)",
                            _ => " (baseline)",
                        }
                    ),
                    c.track.clone(),
                ],
                color: color_of(&c.agent, &agents),
                values: if lap {
                    c.episodes
                        .iter()
                        .filter(|e| e.completed)
                        .filter_map(|e| e.lap_time)
                        .collect()
                } else {
                    c.episodes.iter().map(|e| e.progress).collect()
                },
            })
            .collect()
    };
    let n_eps: Vec<usize> = cells.iter().map(|c| c.episodes.len()).collect();
    let n_text = match (n_eps.iter().min(), n_eps.iter().max()) {
        (Some(a), Some(b)) if a == b => format!("n = {a} episodes per cell"),
        (Some(a), Some(b)) => format!("n = {a}–{b} episodes per cell"),
        _ => "no cells".into(),
    };
    Figure {
        title: format!("Figure 3: final evaluation ({n_text})"),
        size: (figure3_width(cells.len()), FIGURE3_HEIGHT),
        grid: (2, 1),
        panels: vec![
            Panel::Box(BoxPanel {
                title: "(a) lap progress per episode".into(),
                y_label: "progress (%)".into(),
                cells: boxes(false),
                rules: vec![Rule {
                    y: 100.0,
                    label: "100 % (lap completed)".into(),
                    dotted: true,
                }],
                y_range: YRange::AtLeast(0.0, 105.0),
                no_values: "no episodes".into(),
            }),
            Panel::Box(BoxPanel {
                title: "(b) lap time per completed episode".into(),
                y_label: "lap time (simulated s)".into(),
                cells: boxes(true),
                rules: vec![],
                y_range: YRange::Auto,
                no_values: "n/a".into(),
            }),
        ],
    }
}

fn read_results(path: &Path) -> anyhow::Result<EvalResults> {
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    serde_json::from_str(&text).map_err(|e| {
        anyhow::anyhow!(
            "{}: line {} column {}: not an evaluation results file: {e}",
            path.display(),
            e.line(),
            e.column()
        )
    })
}

fn fmt_opt(v: Option<f64>, digits: usize) -> String {
    v.map_or("—".into(), |x| format!("{x:.digits$}"))
}

/// The final-metrics table: one row per stage.
fn training_table(stages: &[Stage]) -> String {
    let mut t = String::from(
        "| Stage | Iterations | Env steps | Final progress (%) | Final smoothed progress (%) | Final ep. reward | \
         Final explained var. | Mean approx KL | Max approx KL | Final crash rate | Final completion rate |\n\
         |---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n",
    );
    for s in stages {
        let p = &s.progress;
        let kl = p.values("train/approx_kl");
        let mean_kl = (!kl.is_empty()).then(|| kl.iter().sum::<f64>() / kl.len() as f64);
        let max_kl = kl.iter().cloned().reduce(f64::max);
        let prog = p.values("race/progress_mean");
        let smooth = (!prog.is_empty()).then(|| {
            let w = prog.len().min(SMOOTH_WINDOW);
            prog[prog.len() - w..].iter().sum::<f64>() / w as f64
        });
        let _ = writeln!(
            t,
            "| `{}` | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            s.name,
            p.last("time/iterations")
                .map_or(p.len().to_string(), |v| format!("{v:.0}")),
            fmt_opt(p.last(STEPS), 0),
            fmt_opt(p.last("race/progress_mean"), 1),
            fmt_opt(smooth, 1),
            fmt_opt(p.last("rollout/ep_rew_mean"), 1),
            fmt_opt(p.last("train/explained_variance"), 2),
            fmt_opt(mean_kl, 4),
            fmt_opt(max_kl, 4),
            fmt_opt(p.last("race/crash_rate"), 2),
            fmt_opt(p.last("race/completion_rate"), 2),
        );
    }
    t
}

/// The stages whose sim-traces the report looks at: those with a progress.csv in report
/// order, then other folders of `run_dir` holding a `training-simtrace/` (sorted).
fn trace_stages(run_dir: &Path, stages: &[Stage]) -> Vec<String> {
    let mut names: Vec<String> = stages.iter().map(|s| s.name.clone()).collect();
    let mut others = Vec::new();
    if let Ok(rd) = std::fs::read_dir(run_dir) {
        for e in rd.flatten() {
            let name = e.file_name().to_string_lossy().to_string();
            if !names.contains(&name)
                && name != "eval"
                && name != "report"
                && e.path().join(crate::simtrace::TRAINING_SIMTRACE).is_dir()
            {
                others.push(name);
            }
        }
    }
    others.sort();
    names.extend(others);
    names
}

/// File stem of one sim-trace figure.
pub fn trace_figure_stem(stage: &str, iteration: u64, what: &str) -> String {
    format!("simtrace_{stage}_iter{iteration}_{what}")
}

/// The figure stems of one analysed iteration, in the order the report shows them, with
/// their captions.
const TRACE_FIGURES: [(&str, &str); 4] = [
    (
        "track_reward",
        "the track with every step of every episode at the car's position, coloured by the step's reward \
         (dots: steps, lines: the path between them)",
    ),
    (
        "track_speed",
        "the same paths coloured by the speed driven (distance from the previous row over the simulated \
         time since it, as the analysis notebooks compute it)",
    ),
    (
        "waypoints",
        "(a) mean reward per step and (b) steps recorded at each waypoint (the closest waypoint ahead of \
         the car, numbered on the forward track also for episodes driven the other way)",
    ),
    (
        "actions",
        "how often each action was taken (continuous actions: counts per steering × speed bin)",
    ),
];

/// The per-episode table of an analysed iteration (the notebooks' `simulation_agg` columns).
fn episode_table(a: &crate::analysis::IterationAnalysis) -> String {
    let mut t = String::from(
        "| Episode | Direction | Start waypoint | Steps | Progress (%) | Time (s) | Distance (m) | \
         Mean speed (m/s) | Reward | Ended |\n|---:|---|---:|---:|---:|---:|---:|---:|---:|---|\n",
    );
    for e in &a.episodes {
        let _ = writeln!(
            t,
            "| {} | {} | {} | {} | {:.1} | {:.2} | {:.2} | {:.2} | {:.2} | {} |",
            e.episode,
            if e.reversed { "reversed" } else { "forward" },
            e.start_at,
            e.steps,
            e.progress,
            e.time_s,
            e.distance_m,
            e.mean_speed,
            e.reward,
            e.status
        );
    }
    t
}

/// The sim-trace analysis of each stage's last iteration with an episode and of the
/// iterations `--analyse` names: four PNGs and the per-episode table each.
fn sim_trace_section(
    run_dir: &Path,
    out: &Path,
    stages: &[Stage],
    options: &ReportOptions,
    md: &mut String,
    missing: &mut Vec<String>,
) -> anyhow::Result<()> {
    use crate::analysis;
    let names = trace_stages(run_dir, stages);
    for (stage, iteration) in &options.analyse {
        let dir = run_dir.join(stage);
        if !dir.is_dir() {
            anyhow::bail!(
                "--analyse {stage}:{iteration}: no stage folder {} (stages: {})",
                dir.display(),
                if names.is_empty() {
                    "none".to_string()
                } else {
                    names.join(", ")
                }
            );
        }
    }
    let mut wanted: Vec<(String, u64)> = Vec::new();
    let mut tracks: Vec<(String, racer_sim::track::Track)> = Vec::new();
    let mut with_traces = names.clone();
    for (stage, _) in &options.analyse {
        if !with_traces.contains(stage) {
            with_traces.push(stage.clone());
        }
    }
    for name in &with_traces {
        let dir = run_dir.join(name);
        let iterations = analysis::trace_iterations(&dir)?;
        let asked: Vec<u64> = options
            .analyse
            .iter()
            .filter(|(s, _)| s == name)
            .map(|(_, i)| *i)
            .collect();
        if iterations.is_empty() && asked.is_empty() {
            missing.push(format!(
                "stage `{name}`: no `{}` files (written by training unless `training_simtrace = false`); \
                 no sim-trace figures.",
                rel(
                    run_dir,
                    &dir.join(crate::simtrace::TRAINING_SIMTRACE).join("N-iteration.csv")
                )
            ));
            continue;
        }
        // A track that does not load (a custom track file named relative to somewhere else)
        // costs the stage its default figures, not the report; one asked for is an error.
        match analysis::stage_track(&dir) {
            Ok(track) => tracks.push((name.clone(), track)),
            Err(e) if asked.is_empty() => {
                missing.push(format!(
                    "stage `{name}`: its track is unknown ({e:#}); no sim-trace figures."
                ));
                continue;
            }
            Err(e) => return Err(e.context(format!("--analyse {name}:{}", asked[0]))),
        }
        match analysis::last_iteration_with_episodes(&dir)? {
            Some(i) => wanted.push((name.clone(), i)),
            None if asked.is_empty() => missing.push(format!(
                "stage `{name}`: no trace file holds an episode; no sim-trace figures."
            )),
            None => {}
        }
        for i in asked {
            if !wanted.contains(&(name.clone(), i)) {
                wanted.push((name.clone(), i));
            }
        }
    }
    if wanted.is_empty() {
        return Ok(());
    }
    md.push_str("## Training sim-traces\n\n");
    md.push_str(
        "Env 0's episodes as the training wrote them to `<stage>/training-simtrace/<N>-iteration.csv` (N from 0), \
         drawn as the DeepRacer log-analysis notebooks draw them: each stage's last iteration that ended an \
         episode, and any named with `racer report --analyse STAGE:ITERATION`. Time: simulated seconds from the \
         prepare row to the last; steps: rows, the prepare row included; mean speed: distance over time; \
         reward: the episode's sum; \"reversed\": driven against the track's direction \
         (`alternate_driving_direction`).\n\n",
    );
    for (stage, iteration) in wanted {
        let dir = run_dir.join(&stage);
        let track = tracks
            .iter()
            .find(|(n, _)| *n == stage)
            .map(|(_, t)| t.clone())
            .context("every stage drawn has its track loaded")?;
        let a = analysis::analyse_on(&dir, iteration, track)
            .with_context(|| format!("analysing the sim-trace of stage `{stage}`, iteration {iteration}"))?;
        let s = &a.analysis.summary;
        let _ = writeln!(md, "### `{stage}`, iteration {iteration} ({})\n", a.analysis.track);
        let _ = writeln!(
            md,
            "Episodes: {}, rows: {}; mean progress {:.1} %; laps completed: {} of {}{}; mean episode reward \
             {:.2}; mean speed {:.2} m/s. Source: `{}`.\n",
            s.episodes,
            s.rows,
            s.mean_progress,
            s.completed,
            s.episodes,
            s.fastest_lap_s
                .map_or(String::new(), |t| format!(" (fastest {t:.2} s)")),
            s.mean_reward,
            s.mean_speed,
            rel(run_dir, Path::new(&a.analysis.file)),
        );
        for (what, caption) in TRACE_FIGURES {
            let stem = trace_figure_stem(&stage, iteration, what);
            let path = out.join(format!("{stem}.png"));
            match what {
                "track_reward" => traces::write_track_figure(&path, &a, traces::PathValue::Reward)?,
                "track_speed" => traces::write_track_figure(&path, &a, traces::PathValue::Speed)?,
                "waypoints" => traces::write_waypoint_figure(&path, &a)?,
                _ => traces::write_action_figure(&path, &a)?,
            }
            let caption = format!("`{stage}` iteration {iteration}: {caption}.");
            let _ = writeln!(md, "![{caption}]({stem}.png)\n\n{caption}\n");
        }
        md.push_str(&episode_table(&a.analysis));
        md.push('\n');
    }
    Ok(())
}

fn embed(md: &mut String, stem: &str, caption: &str) {
    let _ = writeln!(md, "![{caption}]({stem}.png)\n\n{caption} ([SVG]({stem}.svg))\n");
}

/// Writes report.md and the figures of `run_dir` into `out`; returns the path of report.md.
pub fn write_report_to(run_dir: &Path, out: &Path) -> anyhow::Result<PathBuf> {
    write_report_with(run_dir, out, &ReportOptions::default())
}

/// [`write_report_to`] with the options of `racer report`.
pub fn write_report_with(run_dir: &Path, out: &Path, options: &ReportOptions) -> anyhow::Result<PathBuf> {
    if !run_dir.is_dir() {
        anyhow::bail!("run directory {} does not exist", run_dir.display());
    }
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let mut missing = Vec::new();
    let stages = load_stages(run_dir, &mut missing)?;
    let results_path = run_dir.join("eval").join("results.json");
    let results = if results_path.is_file() {
        let r = read_results(&results_path)?;
        if r.cells.is_empty() {
            missing.push(format!(
                "`{}` has no cells: the results tables and Figure 3 are empty.",
                rel(run_dir, &results_path)
            ));
        }
        Some(r)
    } else {
        missing.push(format!(
            "`{}` not found: no results tables and no Figure 3.",
            rel(run_dir, &results_path)
        ));
        None
    };
    let is_paper = |n: &str| TIME_TRIAL_STAGES.contains(&n) || PART2_STAGES.contains(&n);
    let mut other_names: Vec<String> = stages
        .iter()
        .filter(|s| !is_paper(&s.name))
        .map(|s| s.name.clone())
        .collect();
    if let Some(r) = &results {
        for a in table::agents(r) {
            if !is_paper(&a) && !other_names.contains(&a) {
                other_names.push(a);
            }
        }
    }

    let smoothing = format!(
        "Solid lines are a trailing moving average over the last {SMOOTH_WINDOW} iterations of each stage \
         (fewer at a stage's start); the faint lines under them are the raw per-iteration values. Stages with \
         fewer than {SMOOTH_WINDOW} iterations are drawn raw, with a dot per iteration."
    );
    let mut md = String::new();
    let _ = writeln!(md, "# racer report\n\nRun directory: `{}`\n", run_dir.display());

    // Evaluation.
    md.push_str("## Final evaluation (Table 6)\n\n");
    match &results {
        Some(r) => {
            md.push_str(
                "\"Compl.\": fraction of evaluation episodes reaching 100 % progress; \"Prog.\": mean progress; \
                 \"Lap\": mean lap time over completed episodes (simulated seconds). 95 % bootstrap confidence \
                 intervals in brackets. \"—\": not evaluated; \"n/a\": no episode completed a lap. An agent's cells \
                 outside its native race type are the no-adaptation baseline (paper §5.2); where an agent was \
                 evaluated on several tracks, the table shows its native track.\n\n",
            );
            md.push_str(&table::render_table6(r));
            md.push_str("\n### Time-trial agents per track\n\n");
            md.push_str("Criterion: 5 consecutive evaluation episodes at 100 % progress (the project's goal).\n\n");
            md.push_str(&table::render_per_track(r));
            md.push_str("\n### Every cell\n\n");
            md.push_str(&table::render_details(r));
            md.push_str("\n### Checkpoints evaluated\n\n");
            md.push_str(&table::render_checkpoints(r));
            md.push('\n');
            let fig = figure3(r);
            figures::write_figure(&fig, out, FIGURE3)?;
            embed(
                &mut md,
                FIGURE3,
                "Figure 3: per-episode lap progress (dotted line: 100 %, lap completed) and lap time of the \
                 completed episodes, one box per evaluated cell (box: quartiles, black bar: median, whiskers: \
                 min and max, dots: episodes).",
            );
        }
        None => md.push_str("Not available: `eval/results.json` was not found.\n\n"),
    }
    let league_path = run_dir.join("eval").join("league.json");
    if league_path.is_file() {
        let text =
            std::fs::read_to_string(&league_path).with_context(|| format!("reading {}", league_path.display()))?;
        let races: Vec<crate::commands::race::RaceResult> =
            serde_json::from_str(&text).with_context(|| format!("parsing {}", league_path.display()))?;
        md.push_str(
            "### League-format races

",
        );
        let laps = races.first().map_or(3, |r| r.rules.laps);
        let _ = write!(
            md,
            "As the DeepRacer evaluation runs a race with resets allowed (`racer race`): {laps} laps from the start \
             line, deterministic policy; off track, reversed or stuck puts the car back on the track after a 5 s \
             penalty, a crash 1 m behind the object after 5 s; total and lap times include the penalties. DNF: \
             more than 100 resets or the time limit.\n\n",
        );
        md.push_str(&crate::commands::race::league_table(&races));
        md.push('\n');
    }
    let checkpoint_path = run_dir.join("eval").join("checkpoint_races.json");
    if checkpoint_path.is_file() {
        let text = std::fs::read_to_string(&checkpoint_path)
            .with_context(|| format!("reading {}", checkpoint_path.display()))?;
        let races: Vec<CheckpointRace> =
            serde_json::from_str(&text).with_context(|| format!("parsing {}", checkpoint_path.display()))?;
        md.push_str(
            "### Lap time against training time

",
        );
        md.push_str(
            "The same league-format race for every saved checkpoint of each stage (`race_checkpoints = true`), \
             against the stage's training wall time at that checkpoint (`time/wall_seconds` in its \
             progress.csv). The figure's mean lap includes the reset penalties (a race with resets sits \
             higher); the table's mean lap is given only for a clean race: every lap driven, no reset.\n\n",
        );
        let fig = lap_time_figure(&races, &stages, &other_names, &mut missing);
        figures::write_figure(&fig, out, FIGURE_LAP_TIME.0)?;
        embed(
            &mut md,
            FIGURE_LAP_TIME.0,
            "Lap time against training time: (a) mean lap time of each finished race, penalties included, \
             (b) resets in each race (a reset costs the off-track or collision penalty), one line per stage.",
        );
        md.push_str(&checkpoint_race_table(&races, &stages));
        md.push('\n');
    }

    // Training.
    md.push_str("## Training dynamics\n\n");
    let _ = writeln!(md, "{smoothing}\n");
    if let Some(fig) = figure1(run_dir, &stages, &other_names, &mut missing) {
        figures::write_figure(&fig, out, FIGURE1.0)?;
        embed(
            &mut md,
            FIGURE1.0,
            "Figure 1: time-trial training dynamics. (a) mean lap progress (`race/progress_mean`) of the \
             curriculum stages laid end to end on one env-step axis (dashed: where each warm-started stage \
             starts); (b) mean episode reward and (c) approximate KL (dashed: the 0.05 early-stop threshold) \
             of `tt_wide`.",
        );
    }
    let part2: Vec<&Stage> = PART2_STAGES
        .iter()
        .filter_map(|n| stages.iter().find(|s| s.name == *n))
        .collect();
    if part2.is_empty() {
        missing.push("Figure 2 not drawn: neither oa_part2 nor h2b_part2 has a progress.csv.".into());
    } else {
        let fig = dynamics_figure(
            "Figure 2: Part II training dynamics",
            FIGURE2.1,
            &part2,
            &other_names,
            run_dir,
            "Figure 2",
            &mut missing,
        );
        figures::write_figure(&fig, out, FIGURE2.0)?;
        embed(
            &mut md,
            FIGURE2.0,
            "Figure 2: Part II training dynamics of the object-avoidance (`oa_part2`) and head-to-bot \
             (`h2b_part2`) agents, each on its own env steps: mean lap progress, crash rate \
             (`race/crash_rate`), approximate KL.",
        );
    }
    let extra: Vec<&Stage> = stages.iter().filter(|s| !is_paper(&s.name)).collect();
    if !extra.is_empty() {
        let fig = dynamics_figure(
            "Other stages: training dynamics",
            FIGURE_OTHER.1,
            &extra,
            &other_names,
            run_dir,
            "the other-stages figure",
            &mut missing,
        );
        figures::write_figure(&fig, out, FIGURE_OTHER.0)?;
        let names: Vec<String> = extra.iter().map(|s| format!("`{}`", s.name)).collect();
        embed(
            &mut md,
            FIGURE_OTHER.0,
            &format!(
                "Stages outside the paper's five ({}): mean lap progress, crash rate, approximate KL.",
                names.join(", ")
            ),
        );
    }

    md.push_str("## Final training metrics per stage\n\n");
    if stages.is_empty() {
        md.push_str("No stage has a progress.csv.\n\n");
    } else {
        let _ = writeln!(
            md,
            "Last non-empty value of each column; smoothed progress is the mean of the last {SMOOTH_WINDOW} \
             iterations; KL mean and max over all iterations.\n"
        );
        md.push_str(&training_table(&stages));
        md.push('\n');
    }

    sim_trace_section(run_dir, out, &stages, options, &mut md, &mut missing)?;

    md.push_str("## Missing inputs\n\n");
    if missing.is_empty() {
        md.push_str("None: every input was found.\n");
    } else {
        for m in &missing {
            let _ = writeln!(md, "- {m}");
        }
    }
    let path = out.join("report.md");
    std::fs::write(&path, md).with_context(|| format!("writing {}", path.display()))?;
    Ok(path)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tables::tests::cell;

    fn tmp(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("racer-report-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    /// A plausible progress.csv: logistic progress from `p0`, eval columns every 10th
    /// iteration only, no episode statistics on the first iteration.
    fn write_progress(run: &Path, stage: &str, iters: usize, p0: f64) {
        let mut t = String::from(
            "time/iterations,time/total_timesteps,time/fps,rollout/ep_rew_mean,rollout/ep_len_mean,\
             train/approx_kl,train/clip_fraction,train/explained_variance,race/progress_mean,race/progress_max,\
             race/crash_rate,race/off_track_rate,race/completion_rate,eval/mean_reward,eval/progress_mean\n",
        );
        for i in 1..=iters {
            let f = i as f64 / iters as f64;
            let wobble = ((i * 7919) % 13) as f64 / 13.0 - 0.5;
            let prog = p0 + (95.0 - p0) / (1.0 + (-10.0 * (f - 0.4)).exp()) + 4.0 * wobble;
            let kl = 0.008 + 0.004 * wobble;
            let (rew, len) = if i == 1 {
                (String::new(), String::new())
            } else {
                (format!("{:.3}", 1.5 * prog), format!("{:.1}", 3.0 * prog))
            };
            let eval = if i.is_multiple_of(10) {
                format!("{:.2},{:.2}", 1.4 * prog, prog)
            } else {
                ",".into()
            };
            let _ = writeln!(
                t,
                "{i},{},{:.1},{rew},{len},{kl:.5},0.05,{:.3},{prog:.3},{:.1},{:.3},{:.3},{:.3},{eval}",
                i * 2048,
                300.0,
                0.2 + 0.3 * f,
                (prog + 10.0).min(100.0),
                (0.9 - 0.6 * f).max(0.0),
                0.1,
                (f - 0.5).max(0.0)
            );
        }
        std::fs::create_dir_all(run.join(stage)).unwrap();
        std::fs::write(run.join(stage).join("progress.csv"), t).unwrap();
    }

    fn spread(n: usize, center: f64, width: f64, seed: u64) -> Vec<f64> {
        (0..n)
            .map(|i| {
                let u = ((i as u64 * 2654435761 + seed * 40503) % 1000) as f64 / 1000.0;
                (center + width * (u - 0.5)).min(100.0)
            })
            .collect()
    }

    fn write_results(run: &Path) -> EvalResults {
        let mut r = EvalResults::default();
        for (agent, scenario, track, native, c, w) in [
            ("tt_wide", "time_trial", "reInvent2019_wide", true, 100.0, 30.0),
            ("tt_wide", "time_trial", "reInvent2019_track", false, 80.0, 40.0),
            ("tt_wide", "time_trial", "Vegas_track", false, 70.0, 40.0),
            ("tt_track", "time_trial", "reInvent2019_track", true, 100.0, 10.0),
            ("tt_vegas", "time_trial", "Vegas_track", true, 110.0, 5.0),
            ("tt_wide", "object_avoidance", "reInvent2019_wide", false, 15.0, 10.0),
            ("tt_wide", "head_to_bot", "reInvent2019_wide", false, 60.0, 50.0),
            ("oa_part2", "object_avoidance", "reInvent2019_wide", true, 90.0, 30.0),
            ("h2b_part2", "head_to_bot", "reInvent2019_wide", true, 10.0, 5.0),
        ] {
            let seed = r.cells.len() as u64;
            r.cells
                .push(cell(agent, scenario, track, native, &spread(20, c, w, seed)));
            if !r.checkpoints.iter().any(|(a, _)| a == agent) {
                r.checkpoints
                    .push((agent.into(), format!("{agent}/checkpoints/iter_000100.json")));
            }
        }
        std::fs::create_dir_all(run.join("eval")).unwrap();
        std::fs::write(
            run.join("eval").join("results.json"),
            serde_json::to_string_pretty(&r).unwrap(),
        )
        .unwrap();
        r
    }

    fn png_size(path: &Path) -> (u32, u32) {
        let f = std::fs::File::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let mut reader = png::Decoder::new(std::io::BufReader::new(f)).read_info().unwrap();
        let mut buf = vec![0; reader.output_buffer_size()];
        let info = reader.next_frame(&mut buf).unwrap();
        (info.width, info.height)
    }

    fn check_figure(out: &Path, stem: &str, size: (u32, u32)) {
        assert_eq!(png_size(&out.join(format!("{stem}.png"))), size, "{stem}.png");
        let svg = std::fs::read_to_string(out.join(format!("{stem}.svg"))).unwrap();
        assert!(svg.starts_with("<svg") && svg.len() > 1000, "{stem}.svg");
    }

    #[test]
    fn synthetic_run_dir_gives_every_figure_and_the_tables() {
        let run = tmp("synthetic");
        write_progress(&run, "tt_wide", 60, 10.0);
        write_progress(&run, "tt_track", 30, 80.0);
        // tt_vegas is missing.
        write_progress(&run, "oa_part2", 40, 22.0);
        write_progress(&run, "h2b_part2", 8, 67.0);
        let results = write_results(&run);
        let md_path = write_report(&run).unwrap();
        assert_eq!(md_path, run.join("report").join("report.md"));
        let out = run.join("report");
        check_figure(&out, FIGURE1.0, FIGURE1.1);
        check_figure(&out, FIGURE2.0, FIGURE2.1);
        check_figure(&out, FIGURE3, (figure3_width(results.cells.len()), FIGURE3_HEIGHT));
        assert!(!out.join(format!("{}.png", FIGURE_OTHER.0)).exists());
        let md = std::fs::read_to_string(&md_path).unwrap();
        for row in [
            "| `tt_wide` | 0.",
            // Criterion met (20 episodes at 100 %): marked, as in results.md.
            "| `tt_vegas` | 1.00 [1.00, 1.00] ✓ | 100.0 [100.0, 100.0] |",
            "| `tt_track` |",
            "| `tt_vegas` |",
            "| `oa_part2` | — | — | — |",
            "| `h2b_part2` | — | — | — | — | — | — | 0.00",
        ] {
            assert!(md.contains(row), "report.md lacks {row:?}:\n{md}");
        }
        assert!(
            md.contains("stage `tt_vegas`: `tt_vegas/progress.csv` not found"),
            "{md}"
        );
        assert!(md.contains("![Figure 1"), "{md}");
        assert!(md.contains(&format!("({}.png)", FIGURE3)), "{md}");
        assert!(md.contains("| `tt_wide` | `Vegas_track` | 20 |"), "{md}");
        // The training table: one row per present stage, none for tt_vegas.
        let train = md.split("## Final training metrics per stage").nth(1).unwrap();
        assert!(train.contains("| `tt_wide` | 60 | 122880 |"), "{train}");
        assert!(train.contains("| `h2b_part2` | 8 |"), "{train}");
        assert!(!train.contains("| `tt_vegas` |"), "{train}");
        if std::env::var_os("RACER_KEEP_REPORT").is_some() {
            eprintln!("report in {}", out.display());
        } else {
            let _ = std::fs::remove_dir_all(run);
        }
    }

    #[test]
    fn other_stage_names_and_no_results() {
        let run = tmp("other");
        write_progress(&run, "quick_tt", 3, 5.0);
        let out = run.join("elsewhere");
        let md = write_report_to(&run, &out).unwrap();
        let md = std::fs::read_to_string(md).unwrap();
        check_figure(&out, FIGURE_OTHER.0, FIGURE_OTHER.1);
        assert!(!out.join(format!("{}.png", FIGURE1.0)).exists());
        assert!(md.contains("Figure 1 not drawn"), "{md}");
        assert!(md.contains("Figure 2 not drawn"), "{md}");
        assert!(md.contains("`eval/results.json` not found"), "{md}");
        assert!(md.contains("| `quick_tt` | 3 | 6144 |"), "{md}");
        let _ = std::fs::remove_dir_all(run);
    }

    fn checkpoint_race(stage: &str, iteration: u64, laps: &[f64], resets: u32) -> CheckpointRace {
        use crate::commands::race::{RaceResult, RaceRules, Resets};
        CheckpointRace {
            stage: stage.into(),
            iteration,
            race: RaceResult {
                agent: stage.into(),
                checkpoint: format!("{stage}/checkpoints/iter_{iteration:06}.json"),
                track: "reInvent2019_wide".into(),
                race_type: "time_trial".into(),
                rules: RaceRules {
                    laps: 3,
                    off_track_penalty: 5.0,
                    collision_penalty: 5.0,
                    max_resets: 100,
                    max_seconds: 600.0,
                },
                finished: laps.len() == 3,
                total_time: laps.iter().sum(),
                lap_times: laps.to_vec(),
                resets: Resets {
                    off_track: resets,
                    ..Resets::default()
                },
                penalty_seconds: 5.0 * f64::from(resets),
                last_lap_progress: 0.0,
                steps: 0,
            },
        }
    }

    #[test]
    fn checkpoint_races_give_the_lap_time_figure_and_table() {
        let run = tmp("checkpoint-races");
        let stage = run.join("fast_wide");
        std::fs::create_dir_all(&stage).unwrap();
        // 30 s of training per iteration.
        let mut csv = String::from("time/iterations,time/total_timesteps,time/wall_seconds\n");
        for i in 1..=30u64 {
            let _ = writeln!(csv, "{i},{},{}", i * 2048, 30 * i);
        }
        std::fs::write(stage.join("progress.csv"), csv).unwrap();
        std::fs::create_dir_all(run.join("eval")).unwrap();
        let races = vec![
            checkpoint_race("fast_wide", 10, &[9.0, 13.0], 2),
            checkpoint_race("fast_wide", 20, &[8.5, 8.25, 8.0], 0),
            // A clean race that is slower than iteration 20's, and one the log does not know.
            checkpoint_race("fast_wide", 30, &[9.0, 9.0, 9.0], 0),
            checkpoint_race("fast_wide", 40, &[7.0, 7.0, 7.0], 0),
        ];
        std::fs::write(
            run.join("eval").join("checkpoint_races.json"),
            serde_json::to_string(&races).unwrap(),
        )
        .unwrap();
        let md = std::fs::read_to_string(write_report(&run).unwrap()).unwrap();
        check_figure(&run.join("report"), FIGURE_LAP_TIME.0, FIGURE_LAP_TIME.1);
        for row in [
            "| fast_wide | 10 | 5.0 | DNF | 2 | — | 9.00 | 22.00 |",
            "| fast_wide | 20 | 10.0 | yes | 0 | 8.25 | 8.00 | 24.75 |",
            "| fast_wide | 40 | — | yes | 0 | 7.00 | 7.00 | 21.00 |",
            // The fastest clean race is named even when the log has no time for it.
            "- `fast_wide`: fastest clean race at iteration 40 (— min of training): mean lap 7.00 s.",
            "checkpoint race `fast_wide` iteration 40: no `time/wall_seconds`",
        ] {
            assert!(md.contains(row), "report.md lacks {row:?}:\n{md}");
        }
        let _ = std::fs::remove_dir_all(run);
    }

    #[test]
    fn analyse_argument_is_stage_colon_iteration() {
        assert_eq!(parse_analyse("tt_wide:12"), Ok(("tt_wide".into(), 12)));
        // The stage is everything before the last colon.
        assert_eq!(parse_analyse("a:b:3"), Ok(("a:b".into(), 3)));
        for bad in ["tt_wide", ":3", "tt_wide:", "tt_wide:-1", "tt_wide:x"] {
            assert!(parse_analyse(bad).is_err(), "{bad}");
        }
        assert_eq!(
            trace_figure_stem("tt_wide", 7, "actions"),
            "simtrace_tt_wide_iter7_actions"
        );
    }

    #[test]
    fn malformed_inputs_are_errors_naming_file_and_line() {
        let run = tmp("malformed");
        std::fs::create_dir_all(run.join("tt_wide")).unwrap();
        std::fs::write(
            run.join("tt_wide").join("progress.csv"),
            "time/total_timesteps,race/progress_mean\n2048,1\n4096,oops\n",
        )
        .unwrap();
        let e = format!("{:#}", write_report(&run).unwrap_err());
        assert!(e.contains("tt_wide/progress.csv") && e.contains("line 3"), "{e}");
        std::fs::remove_file(run.join("tt_wide").join("progress.csv")).unwrap();
        std::fs::create_dir_all(run.join("eval")).unwrap();
        std::fs::write(
            run.join("eval").join("results.json"),
            "{\n  \"cells\": [\n  {\"agent\": 3}\n]}\n",
        )
        .unwrap();
        let e = format!("{:#}", write_report(&run).unwrap_err());
        assert!(e.contains("eval/results.json") && e.contains("line 3"), "{e}");
        let _ = std::fs::remove_dir_all(run);
    }
}
