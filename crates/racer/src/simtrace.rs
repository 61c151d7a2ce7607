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
//!
//! Evaluation sim-traces ([`EvaluationTraces`]) follow DRfC's evaluation uploads:
//! `MODEL/evaluation-<YYYYMMDDHHMMSS>/evaluation-simtrace/0-iteration.csv`, one folder per
//! evaluated cell, the trials numbered 0..n−1 on one running clock.

use crate::files::write_atomic;
use anyhow::Context;
use racer_sim::trace::{to_csv, SimTrace, TraceRow, SIM_TRACE_HEADER};
use std::io::Write;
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

    /// The trace a [`racer_sim::VecEnv::tap_env`] fills.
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

/// The folder of an evaluation's trace files, in its `evaluation-<stamp>` folder.
pub const EVALUATION_SIMTRACE: &str = "evaluation-simtrace";
/// Beside an evaluation's `evaluation-simtrace/`: which cell it is (deepracer-utils names an
/// evaluation only by its timestamp, its `stream`), and the mark of a folder racer wrote.
pub const EVALUATION_ABOUT: &str = "racer-evaluation.json";
/// The prefix of an evaluation folder's name; 14 digits follow.
const EVALUATION_PREFIX: &str = "evaluation-";

/// A model folder that evaluations are written into as DeepRacer-for-Cloud uploads them, so
/// deepracer-utils' `DeepRacerLog(dir).load_evaluation_trace()` loads them:
/// `dir/evaluation-<YYYYMMDDHHMMSS>/evaluation-simtrace/0-iteration.csv`, one folder per
/// evaluated cell (each of DRfC's evaluations is one track), and `dir/model/model_metadata.json`.
///
/// - **Names.** deepracer-utils reads the stamp with `evaluation-([0-9]{14})/` and fails on
///   a trace in any other `evaluation-*` folder, so the name is exactly that: the UTC time the cell's
///   trace is written, one second past the previous cell's at least, so the cells of one
///   run never share a name and their `stream`s sort in the order they were evaluated.
///   A folder of that name that racer did not write is an error that names it.
/// - **Model folder.** deepracer-utils only looks for evaluations in a folder it recognises
///   as DRfC's: one with `training-simtrace/` (a racer stage) or `model/` (a model upload).
///   So `model/model_metadata.json` (the agent's action space and sensors, which the loader
///   reads) is written unless `dir` is a stage, whose `model/` is the trainer's.
/// - **Replacing.** Opening `dir` removes the evaluation folders an earlier racer evaluation
///   wrote there (they hold [`EVALUATION_ABOUT`]), as `results.json` beside them is
///   replaced: the traces in `dir` are those of its results. Other folders are kept.
pub struct EvaluationTraces {
    dir: PathBuf,
    /// The last stamp written (seconds since the Unix epoch).
    last: Option<u64>,
}

/// `YYYYMMDDHHMMSS` of `secs` seconds since the Unix epoch, in UTC (days to a civil date:
/// H. Hinnant's algorithm).
pub fn utc_stamp(secs: u64) -> String {
    let days = (secs / 86_400) as i64;
    let rem = secs % 86_400;
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1_460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!(
        "{year:04}{month:02}{day:02}{:02}{:02}{:02}",
        rem / 3_600,
        rem / 60 % 60,
        rem % 60
    )
}

/// Whether `name` is an evaluation folder's name as deepracer-utils reads it.
fn is_evaluation_name(name: &str) -> bool {
    name.strip_prefix(EVALUATION_PREFIX)
        .is_some_and(|d| d.len() == 14 && d.bytes().all(|b| b.is_ascii_digit()))
}

/// An evaluation's episodes (each its rows, `tstamp` from its own start) as one file's rows:
/// `episode` is the trial index 0..n−1, and `tstamp` runs on from trial to trial as the
/// simapp's evaluation clock does (its trials run one after another; racer's run side by
/// side, so each starts here where the one before ended). The clock is [`SimTrace`]'s, as
/// in the training traces.
pub fn evaluation_rows(episodes: Vec<Vec<TraceRow<'static>>>) -> Vec<TraceRow<'static>> {
    let mut clock = SimTrace::starting_at(0.0);
    let mut out = Vec::with_capacity(episodes.iter().map(Vec::len).sum());
    for (k, rows) in episodes.into_iter().enumerate() {
        let mut rows = rows.into_iter();
        let Some(first) = rows.next() else { continue };
        clock.start(first);
        for row in rows {
            clock.step(row);
        }
        // An episode the run stopped before its end (none in an evaluation: every one
        // counted ended) is closed where it stands.
        clock.cut();
        let episode = k as u64;
        for rows in clock.take_finished() {
            out.extend(rows.into_iter().map(|row| TraceRow { episode, ..row }));
        }
    }
    out
}

impl EvaluationTraces {
    /// Opens `dir` as a model folder for evaluations (see the type's docs): creates it,
    /// writes `model/model_metadata.json` unless `dir` is a stage, and removes the evaluation
    /// folders an earlier racer evaluation left there.
    pub fn open(dir: &Path, model_metadata: &serde_json::Value) -> anyhow::Result<Self> {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        if !dir.join(TRAINING_SIMTRACE).is_dir() {
            let model = dir.join("model");
            std::fs::create_dir_all(&model).with_context(|| format!("creating {}", model.display()))?;
            write_atomic(
                &model.join("model_metadata.json"),
                serde_json::to_string_pretty(model_metadata)?.as_bytes(),
            )?;
        }
        for entry in std::fs::read_dir(dir).with_context(|| format!("reading {}", dir.display()))? {
            let path = entry.with_context(|| format!("reading {}", dir.display()))?.path();
            let ours = path
                .file_name()
                .and_then(|n| n.to_str())
                .is_some_and(is_evaluation_name)
                && path.join(EVALUATION_ABOUT).is_file();
            if ours {
                std::fs::remove_dir_all(&path)
                    .with_context(|| format!("removing the earlier evaluation {}", path.display()))?;
            }
        }
        Ok(EvaluationTraces {
            dir: dir.to_path_buf(),
            last: None,
        })
    }

    /// Writes one evaluation now: `episodes` (in the results' order, each its rows from its
    /// prepare row on) as `evaluation-<stamp>/evaluation-simtrace/0-iteration.csv`
    /// ([`evaluation_rows`]), and `about` (which cell) as its [`EVALUATION_ABOUT`]. Returns
    /// the trace file's path.
    pub fn write(
        &mut self,
        episodes: Vec<Vec<TraceRow<'static>>>,
        about: &serde_json::Value,
    ) -> anyhow::Result<PathBuf> {
        let now = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_secs());
        self.write_at(now, episodes, about)
    }

    /// [`EvaluationTraces::write`] at `now` (seconds since the Unix epoch).
    fn write_at(
        &mut self,
        now: u64,
        episodes: Vec<Vec<TraceRow<'static>>>,
        about: &serde_json::Value,
    ) -> anyhow::Result<PathBuf> {
        let secs = self.last.map_or(now, |last| now.max(last + 1));
        let folder = self.dir.join(format!("{EVALUATION_PREFIX}{}", utc_stamp(secs)));
        match std::fs::create_dir(&folder) {
            Ok(()) => {}
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => anyhow::bail!(
                "the evaluation folder {} already exists and racer did not write it (another \
                 evaluation of the same second?): deepracer-utils names evaluations by the second \
                 they ran in, so move it away or choose another --out",
                folder.display()
            ),
            Err(e) => return Err(e).with_context(|| format!("creating {}", folder.display())),
        }
        self.last = Some(secs);
        // The mark first: a folder a killed run leaves half-written is still racer's, and the
        // next run into this model folder removes it.
        write_atomic(
            &folder.join(EVALUATION_ABOUT),
            serde_json::to_string_pretty(about)?.as_bytes(),
        )?;
        let traces = folder.join(EVALUATION_SIMTRACE);
        std::fs::create_dir(&traces).with_context(|| format!("creating {}", traces.display()))?;
        let path = traces.join("0-iteration.csv");
        let rows = evaluation_rows(episodes);
        racer_rl::files::write_atomic_with(&path, |tmp| {
            let io = |e| racer_rl::RlError::io(tmp, e);
            let mut out = std::io::BufWriter::new(std::fs::File::create(tmp).map_err(io)?);
            writeln!(out, "{SIM_TRACE_HEADER}").map_err(io)?;
            for row in &rows {
                row.write(&mut out).map_err(io)?;
            }
            out.flush().map_err(io)
        })
        .with_context(|| format!("writing {}", path.display()))?;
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

    /// An episode of `n` rows (its prepare row, then `n − 1` steps of 1/15 s, the last done).
    fn episode(n: u64) -> Vec<TraceRow<'static>> {
        (1..=n)
            .map(|steps| TraceRow {
                steps,
                tstamp: (steps - 1) as f64 / 15.0,
                done: steps == n,
                episode_status: if steps == 1 { "prepare" } else { "in_progress" },
                ..Default::default()
            })
            .collect()
    }

    #[test]
    fn utc_stamps_are_the_fourteen_digits_deepracer_utils_reads() {
        assert_eq!(utc_stamp(0), "19700101000000");
        assert_eq!(utc_stamp(951_782_400 + 3_661), "20000229010101");
        assert_eq!(utc_stamp(4_102_444_799), "20991231235959");
        assert!(is_evaluation_name("evaluation-20000229010101"));
        for name in [
            "evaluation-2000022901010",
            "evaluation-2000022901010x",
            "evaluation-20000229010101x",
        ] {
            assert!(!is_evaluation_name(name), "{name}");
        }
    }

    #[test]
    fn evaluation_trials_are_numbered_in_order_on_one_running_clock() {
        let rows = evaluation_rows(vec![episode(3), episode(2), vec![]]);
        let eps: Vec<u64> = rows.iter().map(|r| r.episode).collect();
        assert_eq!(eps, [0, 0, 0, 1, 1]);
        let t: Vec<f64> = rows.iter().map(|r| r.tstamp).collect();
        // Trial 1 starts where trial 0 ended, on the clock as the file records it (ms).
        let want = [0.0, 1.0 / 15.0, 2.0 / 15.0, 0.133, 0.133 + 1.0 / 15.0];
        for (got, want) in t.iter().zip(want) {
            assert!((got - want).abs() < 1e-9, "{t:?}");
        }
    }

    #[test]
    fn evaluation_folders_are_unique_replace_racers_own_and_name_a_collision() {
        let dir = std::env::temp_dir().join(format!("racer-evaltrace-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let md = serde_json::json!({ "action_space": [] });
        let about = serde_json::json!({ "track": "t" });
        let mut t = EvaluationTraces::open(&dir, &md).unwrap();
        assert!(dir.join("model/model_metadata.json").is_file());
        // Two cells in one second: the second takes the next second.
        let a = t.write_at(1_000, vec![episode(2)], &about).unwrap();
        let b = t.write_at(1_000, vec![episode(3)], &about).unwrap();
        let folder = |secs: u64| dir.join(format!("evaluation-{}", utc_stamp(secs)));
        assert_eq!(a, folder(1_000).join("evaluation-simtrace/0-iteration.csv"));
        assert_eq!(b, folder(1_001).join("evaluation-simtrace/0-iteration.csv"));
        let text = std::fs::read_to_string(&b).unwrap();
        assert_eq!(text.lines().next(), Some(SIM_TRACE_HEADER));
        assert_eq!(text.lines().count(), 1 + 3);
        assert!(folder(1_000).join(EVALUATION_ABOUT).is_file());
        // Opened again, racer's folders go and a folder it did not write stays...
        let foreign = folder(5_000);
        std::fs::create_dir(&foreign).unwrap();
        let mut t = EvaluationTraces::open(&dir, &md).unwrap();
        assert!(!folder(1_000).exists() && !folder(1_001).exists() && foreign.is_dir());
        // ... and is not written over: the error names it.
        let err = format!("{:#}", t.write_at(5_000, vec![episode(2)], &about).unwrap_err());
        assert!(
            err.contains(&foreign.display().to_string()) && err.contains("already exists"),
            "{err}"
        );
        assert!(std::fs::read_dir(&foreign).unwrap().next().is_none());
        // A stage's model/ is the trainer's.
        let stage = dir.join("stage");
        std::fs::create_dir_all(stage.join(TRAINING_SIMTRACE)).unwrap();
        EvaluationTraces::open(&stage, &md).unwrap();
        assert!(!stage.join("model").exists());
        // A folder that cannot be made: the error names it.
        std::fs::write(dir.join("file"), "").unwrap();
        let bad = dir.join("file/eval");
        let err = format!("{:#}", EvaluationTraces::open(&bad, &md).err().unwrap());
        assert!(err.contains(&bad.display().to_string()), "{err}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
