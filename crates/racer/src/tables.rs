//! The evaluation tables: Table 6 (agents × race types; the one renderer of `results.md` and
//! `report.md`), the per-track table of the time-trial cells, and per-cell details.

use crate::results::{EvalCell, EvalResults};
use racer_sim::scenario::{RaceType, PAPER_TRACKS};
use std::fmt::Write;

/// The paper's agents, in Table 6's row order.
pub const PAPER_AGENTS: [&str; 5] = ["tt_wide", "tt_track", "tt_vegas", "oa_part2", "h2b_part2"];

/// Table 6's column-group title for a scenario (results.json `scenario`, a race type's name).
pub fn scenario_title(s: &str) -> String {
    RaceType::from_name(s).map_or_else(|| s.to_string(), |r| r.info().title.to_string())
}

/// Short scenario label for figures (TT, OA, H2B).
pub fn scenario_abbrev(s: &str) -> String {
    RaceType::from_name(s).map_or_else(|| s.to_string(), |r| r.info().abbrev.to_string())
}

/// Agents in row order: the paper's five first (those present), then the others as they
/// first appear in the file.
pub fn agents(results: &EvalResults) -> Vec<String> {
    let mut out: Vec<String> = PAPER_AGENTS
        .iter()
        .filter(|a| results.cells.iter().any(|c| c.agent == **a))
        .map(|a| a.to_string())
        .collect();
    for c in &results.cells {
        if !out.contains(&c.agent) {
            out.push(c.agent.clone());
        }
    }
    out
}

/// Scenario columns: the race types, then any other scenario names in the file.
pub fn scenarios(results: &EvalResults) -> Vec<String> {
    let mut out: Vec<String> = RaceType::ALL.iter().map(|i| i.name.to_string()).collect();
    for c in &results.cells {
        if !out.contains(&c.scenario) {
            out.push(c.scenario.clone());
        }
    }
    out
}

/// Cells in figure/table order: by agent row, then scenario column, then file order.
pub fn ordered_cells(results: &EvalResults) -> Vec<&EvalCell> {
    let mut out = Vec::new();
    for a in agents(results) {
        for s in scenarios(results) {
            out.extend(results.cells.iter().filter(|c| c.agent == a && c.scenario == s));
        }
    }
    out
}

/// The cell Table 6 shows for (agent, scenario): the native one if any, else the one on the
/// paper's Part II track (reInvent2019_wide, where its baselines are evaluated), else the
/// first in the file. Also says whether there was a choice (several tracks).
pub fn table_cell<'a>(results: &'a EvalResults, agent: &str, scenario: &str) -> Option<(&'a EvalCell, bool)> {
    let cands: Vec<&EvalCell> = results
        .cells
        .iter()
        .filter(|c| c.agent == agent && c.scenario == scenario)
        .collect();
    let pick = cands
        .iter()
        .find(|c| c.native)
        .or_else(|| cands.iter().find(|c| c.track == PAPER_TRACKS[0]))
        .or(cands.first())?;
    Some((pick, cands.len() > 1))
}

/// What a cell is to its agent: `native` (its own race type and track), `transfer` (its own
/// race type on another track) or `baseline` (another race type: the no-adaptation baseline).
pub fn cell_role(results: &EvalResults, c: &EvalCell) -> &'static str {
    if c.native {
        "native"
    } else if results
        .cells
        .iter()
        .any(|d| d.agent == c.agent && d.scenario == c.scenario && d.native)
    {
        "transfer"
    } else {
        "baseline"
    }
}

/// Completion rate with its CI: `0.50 [0.00, 1.00]`.
pub fn fmt_completion(c: &EvalCell) -> String {
    let e = c.completion_rate;
    format!("{:.2} [{:.2}, {:.2}]", e.mean, e.lo, e.hi)
}

/// [`fmt_completion`] with ` ✓` when the project criterion is met.
pub fn fmt_completion_marked(c: &EvalCell) -> String {
    format!("{}{}", fmt_completion(c), if c.criterion_met { " ✓" } else { "" })
}

/// Mean progress (%) with its CI: `85.4 [71.0, 99.8]`.
pub fn fmt_progress(c: &EvalCell) -> String {
    let e = c.progress;
    format!("{:.1} [{:.1}, {:.1}]", e.mean, e.lo, e.hi)
}

/// Mean lap time (s) over completed episodes with its CI, or `n/a` when none completed.
pub fn fmt_lap(c: &EvalCell) -> String {
    match c.lap_time {
        Some(e) => format!("{:.2} [{:.2}, {:.2}]", e.mean, e.lo, e.hi),
        None => "n/a".into(),
    }
}

/// Table 6: rows = agents, column groups = race types × (Compl., Prog. (%), Lap (s)); "—"
/// where a cell was not evaluated, "n/a" where no episode completed; 95 % bootstrap CIs in
/// brackets; ` ✓` where the project criterion is met. Followed by a note for each (agent,
/// race type) evaluated on several tracks.
pub fn render_table6(results: &EvalResults) -> String {
    let used = scenarios(results);
    let mut t = String::new();
    t.push_str("| Agent |");
    for s in &used {
        let _ = write!(t, " {} | | |", scenario_title(s));
    }
    t.push('\n');
    t.push_str("|---|");
    for _ in &used {
        t.push_str("---:|---:|---:|");
    }
    t.push('\n');
    t.push_str("| |");
    for _ in &used {
        t.push_str(" Compl. | Prog. (%) | Lap (s) |");
    }
    t.push('\n');
    let mut notes = Vec::new();
    let mut marked = false;
    for a in agents(results) {
        let _ = write!(t, "| `{a}` |");
        for s in &used {
            match table_cell(results, &a, s) {
                Some((c, several)) => {
                    marked |= c.criterion_met;
                    let _ = write!(
                        t,
                        " {} | {} | {} |",
                        fmt_completion_marked(c),
                        fmt_progress(c),
                        fmt_lap(c)
                    );
                    if several {
                        notes.push(format!("`{a}` / {} on `{}`", scenario_title(s), c.track));
                    }
                }
                None => t.push_str(" — | — | — |"),
            }
        }
        t.push('\n');
    }
    if !notes.is_empty() {
        let _ = writeln!(
            t,
            "\nEvaluated on several tracks; the table shows {} (all tracks below).",
            notes.join(", ")
        );
    }
    if marked {
        t.push_str("\n✓: the project criterion is met (5 consecutive episodes at 100 % progress).\n");
    }
    t
}

/// Every time-trial cell, one row per (agent, track).
pub fn render_per_track(results: &EvalResults) -> String {
    let cells: Vec<&EvalCell> = ordered_cells(results)
        .into_iter()
        .filter(|c| c.scenario == "time_trial")
        .collect();
    if cells.is_empty() {
        return "No time-trial cells were evaluated.\n".into();
    }
    let mut t = String::from(
        "| Agent | Track | n | Compl. | Prog. (%) | Lap (s) | Criterion |\n|---|---|---:|---:|---:|---:|---|\n",
    );
    for c in cells {
        let _ = writeln!(
            t,
            "| `{}` | `{}` | {} | {} | {} | {} | {} |",
            c.agent,
            c.track,
            c.episodes.len(),
            fmt_completion(c),
            fmt_progress(c),
            fmt_lap(c),
            if c.criterion_met { "met" } else { "not met" }
        );
    }
    t
}

/// Every cell: episodes, criterion, how episodes ended, mean steps and return.
pub fn render_details(results: &EvalResults) -> String {
    let mut t = String::from(
        "| Agent | Race type | Track | Role | n | Criterion | Episode ends | Mean steps | Mean return |\n\
         |---|---|---|---|---:|---|---|---:|---:|\n",
    );
    for c in ordered_cells(results) {
        let mut ends: Vec<(String, usize)> = Vec::new();
        for e in &c.episodes {
            match ends.iter_mut().find(|(s, _)| *s == e.status) {
                Some((_, k)) => *k += 1,
                None => ends.push((e.status.clone(), 1)),
            }
        }
        let ends = ends
            .iter()
            .map(|(s, k)| format!("{s} ×{k}"))
            .collect::<Vec<_>>()
            .join(", ");
        let n = c.episodes.len().max(1) as f64;
        let steps = c.episodes.iter().map(|e| e.steps as f64).sum::<f64>() / n;
        let ret = c.episodes.iter().map(|e| e.episode_return).sum::<f64>() / n;
        let _ = writeln!(
            t,
            "| `{}` | {} | `{}` | {} | {} | {} | {} | {:.0} | {:.1} |",
            c.agent,
            scenario_title(&c.scenario),
            c.track,
            cell_role(results, c),
            c.episodes.len(),
            if c.criterion_met { "met" } else { "not met" },
            if ends.is_empty() { "—".into() } else { ends },
            steps,
            ret
        );
    }
    t
}

/// The checkpoint each agent was evaluated from, as a list.
pub fn render_checkpoints(results: &EvalResults) -> String {
    if results.checkpoints.is_empty() {
        return "The results file names no checkpoints.\n".into();
    }
    results
        .checkpoints
        .iter()
        .map(|(a, p)| format!("- `{a}`: `{p}`\n"))
        .collect()
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::results::{EpisodeResult, Estimate};

    fn est(mean: f64, lo: f64, hi: f64) -> Estimate {
        Estimate { mean, lo, hi }
    }

    /// A cell from per-episode progress values (100 = completed, lap time 40 + index).
    pub fn cell(agent: &str, scenario: &str, track: &str, native: bool, progress: &[f64]) -> EvalCell {
        let episodes: Vec<EpisodeResult> = progress
            .iter()
            .enumerate()
            .map(|(i, &p)| EpisodeResult {
                progress: p,
                lap_time: (p >= 100.0).then_some(40.0 + i as f64),
                completed: p >= 100.0,
                status: if p >= 100.0 { "lap_complete" } else { "off_track" }.into(),
                steps: 300 + i as u64,
                episode_return: p,
            })
            .collect();
        let n = episodes.len() as f64;
        let done: Vec<f64> = episodes.iter().filter_map(|e| e.lap_time).collect();
        let compl = done.len() as f64 / n;
        let prog = progress.iter().sum::<f64>() / n;
        let lo = progress.iter().cloned().fold(f64::MAX, f64::min);
        let hi = progress.iter().cloned().fold(f64::MIN, f64::max);
        EvalCell {
            agent: agent.into(),
            scenario: scenario.into(),
            track: track.into(),
            native,
            completion_rate: est(
                compl,
                if compl == 1.0 { 1.0 } else { 0.0 },
                if compl > 0.0 { 1.0 } else { 0.0 },
            ),
            progress: est(prog, lo, hi),
            lap_time: (!done.is_empty()).then(|| {
                let m = done.iter().sum::<f64>() / done.len() as f64;
                est(m, done[0], *done.last().unwrap())
            }),
            criterion_met: progress.len() >= 5 && progress.iter().all(|&p| p >= 100.0),
            episodes,
        }
    }

    #[test]
    fn table6_two_cells_exact() {
        let r = EvalResults {
            checkpoints: vec![("tt_wide".into(), "run/tt_wide/checkpoints/iter_000200.json".into())],
            cells: vec![
                cell("tt_wide", "time_trial", "reInvent2019_wide", true, &[100.0, 70.8]),
                cell("tt_wide", "object_avoidance", "reInvent2019_wide", false, &[15.0, 16.2]),
            ],
        };
        let expected = "\
| Agent | Time-Trial | | | Object-Avoidance | | | Head-to-Bot | | |
|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|
| | Compl. | Prog. (%) | Lap (s) | Compl. | Prog. (%) | Lap (s) | Compl. | Prog. (%) | Lap (s) |
| `tt_wide` | 0.50 [0.00, 1.00] | 85.4 [70.8, 100.0] | 40.00 [40.00, 40.00] | 0.00 [0.00, 0.00] | 15.6 [15.0, 16.2] | n/a | — | — | — |
";
        assert_eq!(render_table6(&r), expected);
    }

    #[test]
    fn table6_rows_in_paper_order_and_several_tracks_noted() {
        let r = EvalResults {
            checkpoints: vec![],
            cells: vec![
                cell("oa_part2", "object_avoidance", "reInvent2019_wide", true, &[100.0]),
                cell("tt_wide", "time_trial", "reInvent2019_track", false, &[50.0]),
                cell("tt_wide", "time_trial", "reInvent2019_wide", true, &[100.0]),
                cell("my_agent", "time_trial", "Vegas_track", true, &[10.0]),
            ],
        };
        let t = render_table6(&r);
        let rows: Vec<&str> = t.lines().filter(|l| l.starts_with("| `")).collect();
        assert!(rows[0].starts_with("| `tt_wide` | 1.00"), "{t}");
        assert!(rows[1].starts_with("| `oa_part2` | — | — | — | 1.00"), "{t}");
        assert!(rows[2].starts_with("| `my_agent` |"), "{t}");
        assert!(t.contains("`tt_wide` / Time-Trial on `reInvent2019_wide`"), "{t}");
        let per = render_per_track(&r);
        assert_eq!(per.lines().count(), 2 + 3, "{per}");
        assert!(per.contains("| `tt_wide` | `reInvent2019_track` | 1 | 0.00"), "{per}");
        let d = render_details(&r);
        assert!(d.contains("lap_complete ×1"), "{d}");
        assert!(
            d.contains("| `tt_wide` | Time-Trial | `reInvent2019_track` | transfer |"),
            "{d}"
        );
        assert!(
            d.contains("| `oa_part2` | Object-Avoidance | `reInvent2019_wide` | native |"),
            "{d}"
        );
    }
}
