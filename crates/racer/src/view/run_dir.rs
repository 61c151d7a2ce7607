//! What a run directory holds, read fresh at each request: its stages in training order,
//! each one's state and curves, the final tables. Every file is optional (a stage not yet
//! started, a run still training) and a file being rewritten is read as it stands: the
//! view shows what there is and never writes into a stage but its heartbeat
//! (`STAGE/live/watching`, only while that stage trains).

use crate::live::{LIVE_DIR, WATCHING_FILE};
use crate::progress::Progress;
use crate::run_lock;
use anyhow::bail;
use serde::Serialize;
use std::path::{Path, PathBuf};

/// A `racer pipeline` output directory (`manifest.toml`, one folder per stage) or one
/// `racer train` stage directory.
#[derive(Debug, Clone)]
pub struct RunDir {
    pub root: PathBuf,
    pipeline: bool,
}

/// Where a stage is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum StageStatus {
    /// Nothing trained yet.
    Pending,
    /// A process holds the stage's run lock.
    Training,
    /// `DONE` is written.
    Done,
    /// Started, not done, and no process holds it: killed, crashed or stopped (resume it
    /// with `--resume`).
    Stopped,
}

/// One stage as the page shows it.
#[derive(Debug, Clone, Serialize)]
pub struct StageState {
    pub name: String,
    pub status: StageStatus,
    /// From the stage's `config.toml`.
    pub iterations: Option<u64>,
    pub track: Option<String>,
    pub race_type: Option<String>,
    /// From the last row of `progress.csv`.
    pub iteration: Option<u64>,
    pub steps: Option<u64>,
    pub fps: Option<f64>,
    pub wall_seconds: Option<f64>,
    /// The remaining iterations at this run's mean seconds per iteration.
    pub eta_seconds: Option<f64>,
    /// Iterations with a training sim-trace (the analysis page's choices).
    pub trace_iterations: Vec<u64>,
}

/// One stage's curve: the console's reward graph columns per iteration (`null`: not
/// logged at that iteration).
#[derive(Debug, Clone, Serialize)]
pub struct Curve {
    pub stage: String,
    /// `[iteration, env steps, training reward, training progress %, training completion %,
    /// evaluation completion %, evaluation progress %]` per row.
    pub rows: Vec<[Option<f64>; 7]>,
}

/// The columns of [`Curve::rows`] (SB3 names as `progress.csv` has them).
pub const CURVE_COLUMNS: [&str; 7] = [
    crate::progress::ITERATIONS,
    crate::progress::STEPS,
    "rollout/ep_rew_mean",
    "race/progress_mean",
    "race/completion_rate",
    "eval/completion_rate",
    "eval/progress_mean",
];

impl RunDir {
    /// Opens `root`: a pipeline directory (it has `manifest.toml`) or a stage directory (it
    /// has `config.toml`, `progress.csv` or `checkpoints/`). Anything else is an error that
    /// says what was expected.
    pub fn open(root: &Path) -> anyhow::Result<RunDir> {
        if !root.exists() {
            bail!(
                "run directory {} does not exist: give the directory a `racer train --out` or a \
                 manifest's out_dir names (e.g. runs/quick)",
                root.display()
            );
        }
        if !root.is_dir() {
            bail!("{} is a file, not a run directory", root.display());
        }
        if root.join("manifest.toml").is_file() {
            return Ok(RunDir::pipeline(root));
        }
        if ["config.toml", "progress.csv", "checkpoints"]
            .iter()
            .any(|f| root.join(f).exists())
        {
            return Ok(RunDir::stage(root));
        }
        bail!(
            "{} holds no racer run: expected manifest.toml (a `racer pipeline` directory) or \
             config.toml / progress.csv (a `racer train` stage directory)",
            root.display()
        )
    }

    /// A pipeline's directory (its manifest may not be written yet).
    pub fn pipeline(root: &Path) -> RunDir {
        RunDir {
            root: root.to_path_buf(),
            pipeline: true,
        }
    }

    /// One stage's directory (it may not exist yet).
    pub fn stage(root: &Path) -> RunDir {
        RunDir {
            root: root.to_path_buf(),
            pipeline: false,
        }
    }

    pub fn is_pipeline(&self) -> bool {
        self.pipeline
    }

    /// The stage names in training order: the manifest's experiments, parents before the
    /// stages that warm-start from them; a stage directory's own name.
    pub fn stage_names(&self) -> Vec<String> {
        if !self.pipeline {
            return vec![self
                .root
                .file_name()
                .map_or("stage".into(), |n| n.to_string_lossy().into_owned())];
        }
        let text = std::fs::read_to_string(self.root.join("manifest.toml")).unwrap_or_default();
        let Ok(doc) = text.parse::<toml::Table>() else {
            return Vec::new();
        };
        let experiments: Vec<(String, Option<String>)> = doc
            .get("experiment")
            .and_then(|e| e.as_array())
            .map(|a| {
                a.iter()
                    .filter_map(|e| {
                        let name = e.get("name")?.as_str()?.to_string();
                        let parent = e.get("init_from").and_then(|p| p.as_str()).map(String::from);
                        Some((name, parent))
                    })
                    .collect()
            })
            .unwrap_or_default();
        dependency_order(&experiments)
    }

    /// The directory of stage `name` (one of [`RunDir::stage_names`]).
    pub fn stage_dir(&self, name: &str) -> PathBuf {
        if self.pipeline {
            self.root.join(name)
        } else {
            self.root.clone()
        }
    }

    /// The directory of a stage given by name in a request, if it is one of this run's.
    pub fn known_stage_dir(&self, name: &str) -> Option<PathBuf> {
        self.stage_names()
            .iter()
            .any(|n| n == name)
            .then(|| self.stage_dir(name))
    }

    /// Every stage's state.
    pub fn stages(&self) -> Vec<StageState> {
        self.stage_names()
            .iter()
            .map(|n| stage_state(n, &self.stage_dir(n)))
            .collect()
    }

    /// Every stage's curve (stages without `progress.csv` have none; a malformed one is
    /// skipped: it is being written, or the report command names it).
    pub fn curves(&self) -> Vec<Curve> {
        self.stage_names()
            .iter()
            .filter_map(|n| {
                let p = Progress::read(&self.stage_dir(n).join("progress.csv")).ok()?;
                let cols: Vec<Vec<Option<f64>>> = CURVE_COLUMNS.iter().map(|c| p.column(c)).collect();
                let rows = (0..p.len())
                    .map(|i| std::array::from_fn(|k| cols[k].get(i).copied().flatten()))
                    .collect();
                Some(Curve { stage: n.clone(), rows })
            })
            .collect()
    }

    /// A final table's markdown (`eval/results.md`, `eval/league.md`), if written.
    pub fn table(&self, file: &str) -> Option<String> {
        std::fs::read_to_string(self.root.join("eval").join(file)).ok()
    }
}

/// `experiments` (name, warm-start parent) with every parent that is one of them before
/// its children, otherwise in the given order (a cycle keeps the given order).
fn dependency_order(experiments: &[(String, Option<String>)]) -> Vec<String> {
    let mut out: Vec<String> = Vec::with_capacity(experiments.len());
    let mut left: Vec<&(String, Option<String>)> = experiments.iter().collect();
    while !left.is_empty() {
        let ready = left.iter().position(|(_, parent)| {
            parent
                .as_ref()
                .is_none_or(|p| out.contains(p) || !experiments.iter().any(|(n, _)| n == p))
        });
        let (name, _) = left.remove(ready.unwrap_or(0));
        out.push(name.clone());
    }
    out
}

fn stage_state(name: &str, dir: &Path) -> StageState {
    let config = std::fs::read_to_string(dir.join("config.toml"))
        .ok()
        .and_then(|t| t.parse::<toml::Table>().ok());
    let get = |path: &[&str]| -> Option<toml::Value> {
        let mut v: &toml::Value = config.as_ref()?.get(path[0])?;
        for k in &path[1..] {
            v = v.get(k)?;
        }
        Some(v.clone())
    };
    let iterations = get(&["iterations"]).and_then(|v| v.as_integer()).map(|v| v as u64);
    let progress = Progress::read(&dir.join("progress.csv")).ok();
    let last = |c: &str| progress.as_ref().and_then(|p| p.last(c));
    let iteration = last(crate::progress::ITERATIONS).map(|v| v as u64);
    let wall = last("time/wall_seconds");
    let training = run_lock::holder(dir).is_some();
    let status = if training {
        StageStatus::Training
    } else if dir.join("DONE").is_file() {
        StageStatus::Done
    } else if progress.is_some() || dir.join("checkpoints").is_dir() {
        StageStatus::Stopped
    } else {
        StageStatus::Pending
    };
    let eta_seconds = match (status, iterations, iteration, wall) {
        (StageStatus::Training, Some(total), Some(it), Some(wall)) if it > 0 => {
            Some(wall / it as f64 * total.saturating_sub(it) as f64)
        }
        _ => None,
    };
    StageState {
        name: name.to_string(),
        status,
        iterations,
        track: get(&["env", "world_name"]).and_then(|v| v.as_str().map(String::from)),
        race_type: get(&["race_type"]).and_then(|v| v.as_str().map(String::from)),
        iteration,
        steps: last(crate::progress::STEPS).map(|v| v as u64),
        fps: last("time/fps"),
        wall_seconds: wall,
        eta_seconds,
        trace_iterations: crate::analysis::trace_iterations(dir).unwrap_or_default(),
    }
}

/// Tells the stage's trainer that a page is watching (see [`crate::live`]): only a stage
/// that is training gets the heartbeat, so a finished run is never written to.
pub fn touch_heartbeat(stage_dir: &Path) {
    if run_lock::holder(stage_dir).is_none() {
        return;
    }
    let live = stage_dir.join(LIVE_DIR);
    let _ = std::fs::create_dir_all(&live).and_then(|_| std::fs::write(live.join(WATCHING_FILE), b"1\n"));
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parents_come_before_the_stages_that_warm_start_from_them() {
        let e = |n: &str, p: Option<&str>| (n.to_string(), p.map(String::from));
        let order = dependency_order(&[
            e("oa", Some("vegas")),
            e("wide", None),
            e("vegas", Some("track")),
            e("track", Some("wide")),
            e("other", Some("/some/checkpoint.json")),
        ]);
        assert_eq!(order, ["wide", "track", "vegas", "oa", "other"]);
        // A cycle cannot be ordered: every stage still appears once.
        let cyc = dependency_order(&[e("a", Some("b")), e("b", Some("a"))]);
        assert_eq!(cyc.len(), 2);
    }

    #[test]
    fn a_missing_or_empty_directory_is_a_clear_error() {
        let base = std::env::temp_dir().join(format!("racer-view-rundir-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&base);
        let e = format!("{:#}", RunDir::open(&base).unwrap_err());
        assert!(e.contains("does not exist"), "{e}");
        std::fs::create_dir_all(&base).unwrap();
        let e = format!("{:#}", RunDir::open(&base).unwrap_err());
        assert!(e.contains("holds no racer run") && e.contains("manifest.toml"), "{e}");
        std::fs::write(base.join("progress.csv"), "time/iterations\n1\n").unwrap();
        let run = RunDir::open(&base).unwrap();
        assert!(!run.is_pipeline());
        let stages = run.stages();
        assert_eq!(stages.len(), 1);
        assert_eq!(stages[0].status, StageStatus::Stopped, "started, not done, not held");
        assert_eq!(stages[0].iteration, Some(1));
        std::fs::write(base.join("DONE"), "x\n").unwrap();
        assert_eq!(run.stages()[0].status, StageStatus::Done);
        let _ = std::fs::remove_dir_all(base);
    }
}
