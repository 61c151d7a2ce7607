//! `racer eval`'s evaluation sim-traces (DeepRacer-for-Cloud's layout,
//! `OUT/evaluation-<YYYYMMDDHHMMSS>/evaluation-simtrace/0-iteration.csv`): one folder per
//! track, each episode opening with its prepare row and ending in the row whose status
//! results.json reports, trial k numbered k on one running clock, the same bytes from the
//! same seed; and a name that is taken or a folder that cannot be made is a clear error.
//!
//! The agent has one action, a 3° left turn at 1.5 m/s, so on a circle of radius 3 m (2 m
//! of road either side) every trial completes its lap, and on reInvent2019_wide none does:
//! both endings are in the traces, in about a second of simulation.

use racer_sim::trace::SIM_TRACE_HEADER;
use std::path::{Path, PathBuf};
use std::time::{SystemTime, UNIX_EPOCH};

mod common;
use common::{racer, s, text};

const EPISODES: usize = 3;

/// A one-iteration LiDAR agent with the one action, and the circle track it laps.
fn circling_agent(name: &str) -> (PathBuf, PathBuf) {
    let d = std::env::temp_dir().join(format!("racer-evaltrace-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    let circle = d.join("circle.csv");
    let rows: String = (0..=60)
        .map(|i| {
            let a = std::f64::consts::TAU * f64::from(i) / 60.0;
            let (c, s) = (a.cos(), a.sin());
            format!("{},{},{},{},{},{}\n", 3.0 * c, 3.0 * s, c, s, 5.0 * c, 5.0 * s)
        })
        .collect();
    std::fs::write(&circle, rows).unwrap();
    let exp = d.join("exp.toml");
    std::fs::write(
        &exp,
        format!(
            "name = \"circling\"\nnum_envs = 2\nthreads = 1\ndevice = \"cpu\"\niterations = 1\n\
             eval_episodes = 0\ncheckpoint_interval = 1\n[env]\nsensor = [\"LIDAR\"]\n\
             world_name = {:?}\naction_space = [{{ steering_angle = 3.0, speed = 1.5 }}]\n\
             [ppo]\nrollout_steps = 64\nminibatch_size = 32\nepochs = 1\n",
            circle.display().to_string()
        ),
    )
    .unwrap();
    let run = d.join("run");
    let o = racer(&["train", s(&exp), "--out", s(&run)]);
    assert!(o.status.success(), "{}", text(&o));
    (run.join("checkpoints/iter_000001.json"), circle)
}

/// `racer eval CK --track TRACKS --episodes 3 --out OUT`.
fn eval(ck: &Path, tracks: &str, out: &Path) -> std::process::Output {
    let episodes = EPISODES.to_string();
    racer(&[
        "eval",
        s(ck),
        "--track",
        tracks,
        "--episodes",
        &episodes,
        "--out",
        s(out),
    ])
}

/// OUT's evaluation folders, in name order.
fn evaluation_folders(out: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(out)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.file_name().unwrap().to_str().unwrap().starts_with("evaluation-"))
        .collect();
    v.sort();
    v
}

fn json(p: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))).unwrap()
}

fn trace_of(folder: &Path) -> PathBuf {
    folder.join("evaluation-simtrace/0-iteration.csv")
}

/// Checks one evaluation's trace against its cell of results.json.
fn check_trace(path: &Path, cell: &serde_json::Value) {
    let text = std::fs::read_to_string(path).unwrap();
    assert_eq!(text.lines().next(), Some(SIM_TRACE_HEADER), "{}", path.display());
    let mut rdr = csv::Reader::from_path(path).unwrap();
    let rows: Vec<csv::StringRecord> = rdr.records().map(Result::unwrap).collect();
    let col = |name: &str| SIM_TRACE_HEADER.split(',').position(|c| c == name).unwrap();
    let (episode, steps, done, progress, tstamp, status) = (
        col("episode"),
        col("steps"),
        col("done"),
        col("progress"),
        col("tstamp"),
        col("episode_status"),
    );
    let f = |row: &csv::StringRecord, i: usize| row[i].parse::<f64>().unwrap();
    let results = cell["episodes"].as_array().unwrap();
    assert_eq!(results.len(), EPISODES);
    // The rows, episode by episode: 0, 1, 2 in order, each a contiguous block.
    let mut blocks: Vec<Vec<&csv::StringRecord>> = Vec::new();
    for row in &rows {
        let k: usize = row[episode].parse().unwrap();
        if k != blocks.len().wrapping_sub(1) {
            assert_eq!(k, blocks.len(), "{}: episode {k} out of order", path.display());
            blocks.push(Vec::new());
        }
        blocks[k].push(row);
    }
    assert_eq!(blocks.len(), EPISODES, "{}", path.display());
    let mut clock = 0.0;
    for (k, (block, result)) in blocks.iter().zip(results).enumerate() {
        let what = format!("{} episode {k}", path.display());
        let (first, last) = (block[0], *block.last().unwrap());
        // One prepare row, the first; one done row, the last.
        let prepares: Vec<usize> = (0..block.len()).filter(|&i| &block[i][status] == "prepare").collect();
        assert_eq!(prepares, [0], "{what}");
        let dones: Vec<usize> = (0..block.len()).filter(|&i| &block[i][done] == "True").collect();
        assert_eq!(dones, [block.len() - 1], "{what}");
        // The simapp's `steps` counts the prepare step: results' steps are the rows.
        assert_eq!(block.len() as u64, result["steps"].as_u64().unwrap(), "{what}");
        assert_eq!(last[steps].parse::<u64>().unwrap(), block.len() as u64, "{what}");
        assert_eq!(&last[status], result["status"].as_str().unwrap(), "{what}");
        let want = result["progress"].as_f64().unwrap();
        assert!(
            (f(last, progress) - want).abs() < 1e-4,
            "{what}: {} vs {want}",
            &last[progress]
        );
        // One clock: trial k starts where trial k − 1 ended, and lasts 1/15 s a step.
        assert!(
            (f(first, tstamp) - clock).abs() < 1e-9,
            "{what}: starts at {}",
            &first[tstamp]
        );
        let time = f(last, tstamp) - f(first, tstamp);
        assert!((time - (block.len() - 1) as f64 / 15.0).abs() < 2e-3, "{what}: {time}");
        if let Some(lap) = result["lap_time"].as_f64() {
            assert!((time - lap).abs() < 2e-3, "{what}: {time} vs lap {lap}");
        }
        clock = f(last, tstamp);
    }
}

#[test]
fn eval_writes_one_drfc_evaluation_trace_per_track() {
    let (ck, circle) = circling_agent("layout");
    let out = ck.with_file_name("eval");
    let tracks = format!("{},reInvent2019_wide", circle.display());
    let o = eval(&ck, &tracks, &out);
    let log = text(&o);
    assert!(o.status.success(), "{log}");
    let results = json(&out.join("results.json"));
    let cells = results["cells"].as_array().unwrap();
    // One folder per track, named as deepracer-utils reads them, in evaluation order.
    let folders = evaluation_folders(&out);
    assert_eq!(folders.len(), 2, "{folders:?}");
    for (folder, cell) in folders.iter().zip(cells) {
        let name = folder.file_name().unwrap().to_str().unwrap();
        let digits = name.strip_prefix("evaluation-").unwrap();
        assert!(
            digits.len() == 14 && digits.bytes().all(|b| b.is_ascii_digit()),
            "{name}"
        );
        assert_eq!(json(&folder.join("racer-evaluation.json"))["track"], cell["track"]);
        assert!(log.contains(&trace_of(folder).display().to_string()), "{log}");
        check_trace(&trace_of(folder), cell);
    }
    let completed = |c: &serde_json::Value| {
        c["episodes"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|e| e["completed"] == true)
            .count()
    };
    assert_eq!((completed(&cells[0]), completed(&cells[1])), (EPISODES, 0), "{results}");
    assert!(
        out.join("model/model_metadata.json").is_file(),
        "deepracer-utils needs model/ to see a model folder"
    );

    // The same seed gives the same bytes; a second evaluation into OUT replaces the first's
    // traces (the names may repeat when both fall in one second).
    let first: Vec<Vec<u8>> = folders.iter().map(|f| std::fs::read(trace_of(f)).unwrap()).collect();
    let o = eval(&ck, &tracks, &out);
    assert!(o.status.success(), "{}", text(&o));
    let again = evaluation_folders(&out);
    assert_eq!(again.len(), 2, "{again:?}");
    for (bytes, folder) in first.iter().zip(&again) {
        let path = trace_of(folder);
        assert!(
            *bytes == std::fs::read(&path).unwrap(),
            "{} differs from the first run's",
            path.display()
        );
    }

    // `--out` the stage: the stage's own model/ stays, and deepracer-utils reads the stage
    // (training-simtrace/) with its evaluations.
    let stage = ck.parent().unwrap().parent().unwrap();
    let metadata = std::fs::read(stage.join("model/model_metadata.json")).unwrap();
    let o = racer(&[
        "eval",
        s(&ck),
        "--track",
        s(&circle),
        "--episodes",
        "1",
        "--out",
        s(stage),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    assert_eq!(
        std::fs::read(stage.join("model/model_metadata.json")).unwrap(),
        metadata
    );
    assert_eq!(evaluation_folders(stage).len(), 1);

    // --no-simtrace: results only.
    let bare = ck.with_file_name("bare");
    let o = racer(&[
        "eval",
        s(&ck),
        "--track",
        s(&circle),
        "--episodes",
        "1",
        "--out",
        s(&bare),
        "--no-simtrace",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(bare.join("results.json").is_file() && evaluation_folders(&bare).is_empty());
    let _ = std::fs::remove_dir_all(stage.parent().unwrap());
}

/// `YYYYMMDDHHMMSS` in UTC (days to a civil date, H. Hinnant's algorithm).
fn utc_stamp(secs: u64) -> String {
    let z = (secs / 86_400) as i64 + 719_468;
    let (era, doe) = (z.div_euclid(146_097), z.rem_euclid(146_097));
    let yoe = (doe - doe / 1_460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let (day, month) = (doy - (153 * mp + 2) / 5 + 1, if mp < 10 { mp + 3 } else { mp - 9 });
    let year = yoe + era * 400 + i64::from(month <= 2);
    let rem = secs % 86_400;
    format!(
        "{year:04}{month:02}{day:02}{:02}{:02}{:02}",
        rem / 3_600,
        rem / 60 % 60,
        rem % 60
    )
}

#[test]
fn a_taken_name_or_an_unwritable_out_is_an_error_naming_the_path() {
    let (ck, circle) = circling_agent("errors");
    // Every name of the next minute is taken by folders racer did not write (a DRfC
    // evaluation's, say): they are neither removed nor written into.
    let out = ck.with_file_name("taken");
    let now = SystemTime::now().duration_since(UNIX_EPOCH).unwrap().as_secs();
    for t in now - 2..now + 60 {
        std::fs::create_dir_all(out.join(format!("evaluation-{}", utc_stamp(t)))).unwrap();
    }
    let o = eval(&ck, s(&circle), &out);
    let t = text(&o);
    assert_eq!(o.status.code(), Some(2), "{t}");
    assert!(
        t.contains("already exists") && t.contains(s(&out.join("evaluation-"))),
        "{t}"
    );
    assert!(!t.contains("panicked"), "{t}");
    assert_eq!(evaluation_folders(&out).len(), 62);
    assert!(evaluation_folders(&out)
        .iter()
        .all(|f| std::fs::read_dir(f).unwrap().next().is_none()));

    // An --out below a file: the error names it, before any episode is run.
    let file = ck.with_file_name("a_file");
    std::fs::write(&file, "").unwrap();
    let bad = file.join("eval");
    let o = eval(&ck, s(&circle), &bad);
    let t = text(&o);
    assert_eq!(o.status.code(), Some(2), "{t}");
    assert!(
        t.contains(s(&bad)) && !t.contains("panicked") && !t.contains(" compl "),
        "{t}"
    );
    let _ = std::fs::remove_dir_all(ck.parent().unwrap().parent().unwrap().parent().unwrap());
}
