//! Training sim-traces in DeepRacer-for-Cloud's layout: `STAGE/training-simtrace/<N>-iteration.csv`,
//! N counting iterations from 0 as the simapp's uploads do, so deepracer-utils' `DeepRacerLog`
//! and the analysis notebooks read a racer stage as a DRfC model folder with one worker.
//!
//! Env 0 of the training envs is traced (the simapp's rollout worker traces the one car it
//! runs, and the log tools expect one episode at a time per worker; with
//! `extra_world_names` env 0 drives the first track). Each file holds the episodes that
//! ended in its iteration, whole, each opening with its `prepare` row; episode numbers and
//! `tstamp` (simulated seconds) run on across files. An episode the trainer cuts short by
//! replacing its envs after a checkpoint ends where it stood, in that iteration's file.
//!
//! **Episode numbers.** The simapp's iterations each hold the same number of episodes, and
//! deepracer-utils relies on it: it numbers episodes across files as `episode % E +
//! iteration × E`, E being iteration 0's count, and sorts rows by that. racer's iterations
//! have a fixed number of steps, so their episode counts vary, and consecutive numbers would
//! make that formula collide (seen: an episode time of −450 s from `simulation_agg`).
//! So iteration k's episodes are numbered `k × B + (B − c) … k × B + B − 1`: increasing
//! through the stage, each iteration's block of B ending at its last episode, B being the
//! most episodes an iteration can end (its steps per env, plus the one a checkpoint cuts).
//! Then E = B, the formula gives back the episode number, and every tool sees each episode
//! whole and in order. The numbers have gaps; nothing reads them as counts.
//!
//! Resume: the files of iterations after the resumed checkpoint are removed and the clock is
//! read back from the last row before it, so a resumed stage writes the same files as an
//! uninterrupted one (the trainer resets its envs at every checkpoint, whichever way it got
//! there).

use crate::evaluation::write_atomic;
use anyhow::Context;
use racer_sim::trace::{to_csv, SimTrace, TraceRow};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

/// The folder under a stage directory.
pub const TRAINING_SIMTRACE: &str = "training-simtrace";

/// Where the training envs' trace goes, and the trace they fill.
pub struct TrainingTraces {
    dir: PathBuf,
    sink: Arc<Mutex<SimTrace>>,
    /// Episode numbers per iteration (B above).
    block: u64,
}

fn file_name(index: u64) -> String {
    format!("{index}-iteration.csv")
}

/// `N` of an `N-iteration.csv` name.
fn index_of(name: &str) -> Option<u64> {
    name.strip_suffix("-iteration.csv")?.parse().ok()
}

/// The `tstamp` of the last data row of a trace file, if it has one.
fn last_tstamp(path: &Path) -> anyhow::Result<Option<f64>> {
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let Some(line) = text.lines().skip(1).filter(|l| !l.trim().is_empty()).last() else {
        return Ok(None);
    };
    let fields: Vec<&str> = line.split(',').collect();
    let tstamp = (fields.len() == racer_sim::trace::SIM_TRACE_HEADER.split(',').count())
        .then(|| fields[14].parse().ok())
        .flatten();
    tstamp
        .map(Some)
        .with_context(|| format!("{}: the last row is not a sim-trace row: {line:?}", path.display()))
}

impl TrainingTraces {
    /// The traces of a stage that starts (or resumes) at `iteration` completed iterations,
    /// whose iterations step the traced env `steps_per_env` times: files of later
    /// iterations are removed, and the clock continues from the last row of earlier ones.
    pub fn open(stage_dir: &Path, iteration: u64, steps_per_env: u64) -> anyhow::Result<Self> {
        let dir = stage_dir.join(TRAINING_SIMTRACE);
        std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
        racer_rl::files::remove_temporaries(&dir)?;
        let mut kept = vec![];
        for entry in std::fs::read_dir(&dir).with_context(|| format!("reading {}", dir.display()))? {
            let path = entry?.path();
            let Some(index) = path.file_name().and_then(|n| n.to_str()).and_then(index_of) else {
                continue;
            };
            if index >= iteration {
                std::fs::remove_file(&path).with_context(|| format!("removing {}", path.display()))?;
            } else {
                kept.push((index, path));
            }
        }
        kept.sort();
        let mut clock = 0.0;
        for (_, path) in kept.iter().rev() {
            if let Some(tstamp) = last_tstamp(path)? {
                clock = tstamp;
                break;
            }
        }
        Ok(TrainingTraces {
            dir,
            sink: Arc::new(Mutex::new(SimTrace::starting_at(clock))),
            block: steps_per_env + 1,
        })
    }

    /// The trace a [`racer_sim::VecEnv::trace_env`] fills.
    pub fn sink(&self) -> Arc<Mutex<SimTrace>> {
        Arc::clone(&self.sink)
    }

    /// After iteration `iteration` (1-based): writes `<iteration − 1>-iteration.csv` with the
    /// episodes that ended in it; `envs_replaced`: the trainer dropped its envs after this
    /// iteration (a checkpoint), which ends the open episode too.
    pub fn write_iteration(&self, iteration: u64, envs_replaced: bool) -> anyhow::Result<PathBuf> {
        let episodes = {
            let mut trace = self.sink.lock().unwrap_or_else(|e| e.into_inner());
            if envs_replaced {
                trace.cut();
            }
            trace.take_finished()
        };
        let index = iteration.saturating_sub(1);
        // No iteration ends more episodes than its block holds (if one did, the numbers would
        // still increase; only deepracer-utils' grouping would suffer).
        let first = index * self.block + self.block.saturating_sub(episodes.len() as u64);
        let rows: Vec<_> = (first..)
            .zip(episodes)
            .flat_map(|(number, rows)| rows.into_iter().map(move |row| TraceRow { episode: number, ..row }))
            .collect();
        let path = self.dir.join(file_name(index));
        write_atomic(&path, &to_csv(&rows))?;
        Ok(path)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row_at(tstamp: f64) -> TraceRow<'static> {
        TraceRow {
            steps: 1,
            tstamp,
            episode_status: "prepare",
            ..Default::default()
        }
    }

    #[test]
    fn open_removes_later_files_and_continues_from_the_last_row() {
        let dir = std::env::temp_dir().join(format!("racer-simtrace-{}", std::process::id()));
        let traces = dir.join(TRAINING_SIMTRACE);
        std::fs::create_dir_all(&traces).unwrap();
        let header = racer_sim::trace::SIM_TRACE_HEADER;
        let row = |ep: u64, t: f64| format!("{ep},2,0,0,0,0,0,1,1,False,True,1,1,10,{t},in_progress,0\n");
        std::fs::write(
            traces.join("0-iteration.csv"),
            format!("{header}\n{}{}", row(0, 0.5), row(1, 1.5)),
        )
        .unwrap();
        std::fs::write(traces.join("1-iteration.csv"), format!("{header}\n")).unwrap();
        std::fs::write(traces.join("2-iteration.csv"), format!("{header}\n{}", row(2, 9.0))).unwrap();
        std::fs::write(traces.join("notes.txt"), "kept").unwrap();
        let t = TrainingTraces::open(&dir, 2, 9).unwrap();
        assert!(
            !traces.join("2-iteration.csv").exists(),
            "iterations after the checkpoint go"
        );
        assert!(traces.join("1-iteration.csv").exists() && traces.join("notes.txt").exists());
        // 1-iteration.csv has no rows: the clock is 0-iteration.csv's last row's.
        assert_eq!(t.sink.lock().unwrap().clock(), 1.5);
        // Iteration 3's two episodes close its block of 10 numbers: 28 and 29.
        {
            let mut sink = t.sink.lock().unwrap();
            for _ in 0..2 {
                sink.start(row_at(0.0));
                sink.step(TraceRow {
                    steps: 2,
                    done: true,
                    ..row_at(0.1)
                });
            }
        }
        let written = std::fs::read_to_string(t.write_iteration(3, false).unwrap()).unwrap();
        let episodes: Vec<&str> = written.lines().skip(1).map(|l| l.split(',').next().unwrap()).collect();
        assert_eq!(episodes, ["28", "28", "29", "29"]);
        let fresh = TrainingTraces::open(&dir, 0, 9).unwrap();
        assert_eq!(fresh.sink.lock().unwrap().clock(), 0.0);
        assert!(!traces.join("0-iteration.csv").exists());
        std::fs::write(traces.join("0-iteration.csv"), format!("{header}\nnot,a,row\n")).unwrap();
        let err = TrainingTraces::open(&dir, 1, 9).err().unwrap();
        assert!(format!("{err:#}").contains("0-iteration.csv"), "{err:#}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
