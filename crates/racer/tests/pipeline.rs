//! End to end: a tiny two-stage manifest through `racer pipeline`, with a warm start, the
//! evaluation files, and fault injection: a run killed with SIGKILL five times (from
//! outside at a checkpoint, then through `RACER_FAULT` during an iteration, between a
//! checkpoint's weight files and its JSON, and during the final evaluation) and resumed
//! each time ends with the same weights, logs and results as the uninterrupted run.
//! LiDAR-only, 2 envs, 64-step rollouts: about a minute and a half in release on 2 cores.

#[path = "../src/results.rs"]
#[allow(dead_code)]
mod results;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

fn manifest(out: &Path) -> String {
    format!(
        r#"
out_dir = "{}"
final_eval_episodes = 2
final_eval_max_steps = 400
race_laps = 1
race_checkpoints = true
[defaults]
num_envs = 2
threads = 1
device = "cpu"
eval_episodes = 0
checkpoint_interval = 2
env.sensor = ["LIDAR"]
ppo.rollout_steps = 64
ppo.minibatch_size = 32
[[experiment]]
name = "first"
iterations = 6
[[experiment]]
name = "second"
iterations = 3
init_from = "first"
env.world_name = "reInvent2019_track"
"#,
        out.display()
    )
}

fn setup(name: &str) -> (PathBuf, PathBuf) {
    let root = std::env::temp_dir().join(format!("racer-pipeline-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    std::fs::create_dir_all(&root).unwrap();
    let out = root.join("run");
    let m = root.join("manifest.toml");
    std::fs::write(&m, manifest(&out)).unwrap();
    (m, out)
}

fn racer() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_racer"));
    c.env("OMP_NUM_THREADS", "1").env_remove("RACER_FAULT");
    c
}

/// Runs the pipeline with `RACER_FAULT=fault` and checks that it died by SIGKILL.
fn run_killed_at(m: &Path, fault: &str) {
    use std::os::unix::process::ExitStatusExt;
    let out = racer()
        .arg("pipeline")
        .arg(m)
        .env("RACER_FAULT", fault)
        .output()
        .unwrap();
    assert_eq!(
        out.status.signal(),
        Some(9),
        "RACER_FAULT={fault}: expected death by SIGKILL, got {:?}:\n{}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Columns that measure time, not learning: they differ between any two runs.
const WALL_CLOCK: [&str; 4] = [
    "time/fps",
    "time/rollout_seconds",
    "time/update_seconds",
    "time/wall_seconds",
];

/// progress.csv as rows of (column, cell), without the wall-clock columns.
fn csv_without_wall_clock(p: &Path) -> Vec<Vec<(String, String)>> {
    let text = std::fs::read_to_string(p).unwrap();
    let mut lines = text.lines();
    let header: Vec<String> = lines.next().unwrap().split(',').map(str::to_string).collect();
    lines
        .map(|l| {
            header
                .iter()
                .cloned()
                .zip(l.split(',').map(str::to_string))
                .filter(|(c, _)| !WALL_CLOCK.contains(&c.as_str()))
                .collect()
        })
        .collect()
}

/// progress.jsonl as JSON objects, without the wall-clock keys.
fn jsonl_without_wall_clock(p: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(p)
        .unwrap()
        .lines()
        .map(|l| {
            let mut v: serde_json::Value = serde_json::from_str(l).unwrap();
            for k in WALL_CLOCK {
                v.as_object_mut().unwrap().remove(k);
            }
            v
        })
        .collect()
}

fn run_ok(m: &Path) {
    let out = racer().arg("pipeline").arg(m).output().unwrap();
    assert!(
        out.status.success(),
        "racer pipeline failed:\n{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

fn json(p: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}

fn iterations_column(csv: &Path) -> Vec<u64> {
    let text = std::fs::read_to_string(csv).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let i = header.iter().position(|c| *c == "time/iterations").unwrap();
    assert!(header.contains(&"time/total_timesteps") && header.contains(&"time/wall_seconds"));
    lines
        .map(|l| l.split(',').nth(i).unwrap().parse::<f64>().unwrap() as u64)
        .collect()
}

#[test]
fn pipeline_end_to_end_with_warm_start_and_exact_resume() {
    // Uninterrupted reference run.
    let (ma, a) = setup("a");
    run_ok(&ma);
    for s in ["first", "second"] {
        assert!(a.join(s).join("DONE").is_file());
        assert!(a.join(s).join("config.toml").is_file());
        assert!(a.join(s).join("progress.jsonl").is_file());
    }
    assert!(a.join("manifest.toml").is_file());
    let done = std::fs::read_to_string(a.join("first/DONE")).unwrap();
    assert!(done.trim().ends_with("iter_000006.json"), "{done}");
    let ck = a.join("first/checkpoints");
    for it in [2, 4, 6] {
        for ext in ["json", "safetensors", "adam.safetensors"] {
            assert!(ck.join(format!("iter_{it:06}.{ext}")).is_file(), "iter {it} {ext}");
        }
    }
    let meta = json(&ck.join("iter_000006.json"));
    assert_eq!(meta["iteration"], 6);
    assert_eq!(meta["global_step"], 6 * 64);
    assert_eq!(meta["model_metadata"]["training_algorithm"], "clipped_ppo");
    assert_eq!(meta["model_metadata"]["version"], "5");
    assert_eq!(meta["model_metadata"]["action_space_type"], "discrete");

    // Warm start: iteration 0 with the first stage's final weights; counters restart.
    let w0 = a.join("second/checkpoints/iter_000000");
    let m0 = json(&w0.with_extension("json"));
    assert_eq!(
        (m0["iteration"].as_u64(), m0["global_step"].as_u64()),
        (Some(0), Some(0))
    );
    assert_eq!(
        std::fs::read(w0.with_extension("safetensors")).unwrap(),
        std::fs::read(ck.join("iter_000006.safetensors")).unwrap(),
        "warm-start weights differ from the first stage's final weights"
    );
    let m3 = json(&a.join("second/checkpoints/iter_000003.json"));
    assert_eq!(m3["global_step"], 3 * 64);
    assert_eq!(iterations_column(&a.join("second/progress.csv")), vec![1, 2, 3]);

    // Evaluation files.
    let r: results::EvalResults =
        serde_json::from_str(&std::fs::read_to_string(a.join("eval/results.json")).unwrap()).unwrap();
    assert_eq!(r.checkpoints.len(), 2);
    for agent in ["first", "second"] {
        for t in ["reInvent2019_wide", "reInvent2019_track", "Vegas_track"] {
            let c = r
                .cells
                .iter()
                .find(|c| c.agent == agent && c.track == t && c.scenario == "time_trial")
                .unwrap_or_else(|| panic!("no cell {agent} {t}"));
            assert_eq!(c.episodes.len(), 2);
            assert!(c.progress.lo <= c.progress.mean && c.progress.mean <= c.progress.hi);
        }
    }
    assert_eq!(r.cells.iter().filter(|c| c.native).count(), 2);
    let md = std::fs::read_to_string(a.join("eval/results.md")).unwrap();
    assert!(md.contains("| `first` |") && md.contains("Time-Trial"));

    // Interrupted run: kill once the first stage has a checkpoint but no DONE, run again.
    let (mb, b) = setup("b");
    let mut child = racer()
        .arg("pipeline")
        .arg(&mb)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let first_ck = b.join("first/checkpoints/iter_000002.json");
    let t0 = Instant::now();
    while !first_ck.is_file() {
        assert!(t0.elapsed() < Duration::from_secs(300), "no checkpoint appeared");
        assert!(
            child.try_wait().unwrap().is_none(),
            "pipeline ended before its first checkpoint"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    assert!(
        !b.join("first/DONE").exists(),
        "killed too late: the stage had finished"
    );
    let before = iterations_column(&b.join("first/progress.csv"));
    assert!(!before.is_empty() && before.len() < 6, "{before:?}");
    // Killed after an update, before its metrics row and checkpoint (the 2nd iteration of
    // this process, after resuming from iteration 2 or 4) ...
    run_killed_at(&mb, "iteration@2");
    // ... between the weight files of the next checkpoint and its JSON ...
    run_killed_at(&mb, "checkpoint_weights@1");
    // ... just after a checkpoint (its iteration's sim-trace file must already be written:
    // the resume starts after it) ...
    run_killed_at(&mb, "checkpoint@1");
    // ... and after the first cell of the final evaluation.
    run_killed_at(&mb, "final_evaluation@1");
    assert!(b.join("second/DONE").is_file() && !b.join("eval/results.json").exists());
    let out = racer().arg("pipeline").arg(&mb).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let log = String::from_utf8_lossy(&out.stdout);
    assert!(log.contains("first: already done"), "{log}");
    // Each iteration logged once, in order, across the processes.
    assert_eq!(iterations_column(&b.join("first/progress.csv")), vec![1, 2, 3, 4, 5, 6]);
    // Resume is exact: the same weights and Adam state as the uninterrupted run at every
    // checkpoint, in both stages ...
    for (stage, its) in [("first", &[2, 4, 6][..]), ("second", &[0, 2, 3][..])] {
        for it in its {
            for ext in ["safetensors", "adam.safetensors"] {
                let f = format!("{stage}/checkpoints/iter_{it:06}.{ext}");
                assert_eq!(
                    std::fs::read(a.join(&f)).unwrap(),
                    std::fs::read(b.join(&f)).unwrap(),
                    "{f} differs between the resumed and the uninterrupted run"
                );
            }
        }
        // ... the same logs, every column but the wall-clock ones ...
        assert_eq!(
            csv_without_wall_clock(&a.join(stage).join("progress.csv")),
            csv_without_wall_clock(&b.join(stage).join("progress.csv")),
            "{stage}/progress.csv differs"
        );
        assert_eq!(
            jsonl_without_wall_clock(&a.join(stage).join("progress.jsonl")),
            jsonl_without_wall_clock(&b.join(stage).join("progress.jsonl")),
            "{stage}/progress.jsonl differs"
        );
        // ... the same training sim-traces, one file per iteration, byte for byte ...
        let traces = |d: &Path| {
            let dir = d.join(stage).join("training-simtrace");
            let mut files: Vec<(String, Vec<u8>)> = std::fs::read_dir(&dir)
                .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
                .map(|e| e.unwrap().path())
                .map(|p| {
                    (
                        p.file_name().unwrap().to_string_lossy().into_owned(),
                        std::fs::read(&p).unwrap(),
                    )
                })
                .collect();
            files.sort();
            files
        };
        let (ta, tb) = (traces(&a), traces(&b));
        let iterations = if stage == "first" { 6 } else { 3 };
        let names: Vec<String> = (0..iterations).map(|i| format!("{i}-iteration.csv")).collect();
        assert_eq!(
            ta.iter().map(|(n, _)| n.clone()).collect::<Vec<_>>(),
            names,
            "{stage}: trace files"
        );
        for ((name, x), (_, y)) in ta.iter().zip(&tb) {
            assert!(
                x == y,
                "{stage}/training-simtrace/{name} differs between the resumed and the uninterrupted run"
            );
        }
    }
    // ... and the same final evaluation.
    let cells = |d: &Path| json(&d.join("eval/results.json"))["cells"].clone();
    assert_eq!(cells(&a), cells(&b), "results.json cells differ");
    // The league races: one per stage, the same after the kills, and in the report.
    let league = |d: &Path| {
        let mut v = json(&d.join("eval/league.json"));
        for r in v.as_array_mut().unwrap() {
            r.as_object_mut().unwrap().remove("checkpoint"); // the run directory's path
        }
        v
    };
    assert_eq!(league(&a).as_array().unwrap().len(), 2);
    assert_eq!(league(&a), league(&b), "league.json differs");
    let report = std::fs::read_to_string(a.join("report/report.md")).unwrap();
    assert!(
        report.contains("### League-format races") && report.contains("| 1 | "),
        "{report}"
    );
    // `race_checkpoints = true`: a 1-lap race of every saved checkpoint of each stage, in
    // stage order, the same after the kills, and the lap-time figure in the report.
    let checkpoint_races = |d: &Path| {
        let mut v = json(&d.join("eval/checkpoint_races.json"));
        for r in v.as_array_mut().unwrap() {
            r["race"].as_object_mut().unwrap().remove("checkpoint");
        }
        v
    };
    let races = checkpoint_races(&a);
    let order: Vec<(String, u64)> = races
        .as_array()
        .unwrap()
        .iter()
        .map(|r| {
            (
                r["stage"].as_str().unwrap().to_string(),
                r["iteration"].as_u64().unwrap(),
            )
        })
        .collect();
    let expect: Vec<(String, u64)> = [
        ("first", 2),
        ("first", 4),
        ("first", 6),
        ("second", 0),
        ("second", 2),
        ("second", 3),
    ]
    .iter()
    .map(|(s, i)| (s.to_string(), *i))
    .collect();
    assert_eq!(order, expect);
    assert!(races
        .as_array()
        .unwrap()
        .iter()
        .all(|r| r["race"]["rules"]["laps"] == 1));
    assert_eq!(races, checkpoint_races(&b), "checkpoint_races.json differs");
    assert!(report.contains("### Lap time against training time"), "{report}");
    assert!(report.contains("| first | 6 |"), "{report}");
    assert!(a.join("report/figure_lap_time_vs_training_time.png").is_file());
    // No temporary or empty files were left behind by the kills.
    for stage in ["first", "second"] {
        for dir in [b.join(stage), b.join(stage).join("checkpoints")] {
            for e in std::fs::read_dir(&dir).unwrap() {
                let e = e.unwrap();
                let name = e.file_name().to_string_lossy().into_owned();
                let len = e.metadata().unwrap().len();
                assert!(
                    name == ".racer.lock" || (!name.starts_with(".tmp-") && len > 0),
                    "leftover {}/{name} ({len} bytes)",
                    dir.display()
                );
            }
        }
    }
    // Running a finished pipeline again skips every stage.
    let out = racer().arg("pipeline").arg(&mb).arg("--no-eval").output().unwrap();
    assert!(String::from_utf8_lossy(&out.stdout).contains("second: already done"));
    let _ = std::fs::remove_dir_all(a.parent().unwrap());
    let _ = std::fs::remove_dir_all(b.parent().unwrap());
}

/// `(time/iterations, eval/progress_mean)` of the rows of `csv` that have an evaluation.
fn eval_progress(csv: &Path) -> Vec<(u64, f64)> {
    let text = std::fs::read_to_string(csv).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |n: &str| header.iter().position(|c| *c == n).unwrap();
    let (it, prog) = (col("time/iterations"), col("eval/progress_mean"));
    lines
        .filter_map(|l| {
            let cells: Vec<&str> = l.split(',').collect();
            Some((cells[it].parse::<f64>().ok()? as u64, cells[prog].parse::<f64>().ok()?))
        })
        .collect()
}

#[test]
fn final_checkpoint_best_hands_on_the_best_evaluated_checkpoint() {
    let root = std::env::temp_dir().join(format!("racer-pipeline-test-{}-best", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    std::fs::create_dir_all(&root).unwrap();
    let out = root.join("run");
    let m = root.join("manifest.toml");
    let text = manifest(&out)
        .replace(
            "eval_episodes = 0",
            "eval_episodes = 2\neval_interval = 2\nfinal_checkpoint = \"best\"",
        )
        .replace("iterations = 6", "iterations = 8\nseed = 3");
    std::fs::write(&m, text).unwrap();
    let o = racer().arg("pipeline").arg(&m).arg("--no-eval").output().unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{stdout}\n{}", String::from_utf8_lossy(&o.stderr));

    // The best row, ties to the later one, among the checkpointed iterations 2, 4, 6, 8.
    let evals = eval_progress(&out.join("first/progress.csv"));
    assert_eq!(evals.iter().map(|e| e.0).collect::<Vec<_>>(), [2, 4, 6, 8]);
    let best = evals
        .iter()
        .copied()
        .reduce(|a, b| if b.1 >= a.1 { b } else { a })
        .unwrap();
    let done = std::fs::read_to_string(out.join("first/DONE")).unwrap();
    assert!(
        done.trim().ends_with(&format!("iter_{:06}.json", best.0)),
        "{done} {evals:?}"
    );
    assert!(
        stdout.contains(&format!("first: best checkpoint: iteration {}", best.0)),
        "{stdout}"
    );
    // This seed's best is not the last checkpoint, so the test tells "best" from "last".
    assert_ne!(best.0, 8, "{evals:?}");
    // The next stage warm-starts from it.
    assert_eq!(
        std::fs::read(out.join("second/checkpoints/iter_000000.safetensors")).unwrap(),
        std::fs::read(out.join(format!("first/checkpoints/iter_{:06}.safetensors", best.0))).unwrap()
    );
    // The second stage's warm start competes, evaluated on the same episodes unless a
    // trained checkpoint evaluated at 100 % (which it could only tie): it is handed on
    // exactly when it evaluates above every trained checkpoint. The printout has one
    // decimal, so each direction allows its rounding.
    let warm: Option<f64> = stdout.lines().find_map(|l| {
        l.strip_prefix("second: warm start (iteration 0): evaluation progress ")?
            .strip_suffix(" %")?
            .parse()
            .ok()
    });
    let trained = eval_progress(&out.join("second/progress.csv"))
        .into_iter()
        .reduce(|a, b| if b.1 >= a.1 { b } else { a })
        .unwrap();
    let done = std::fs::read_to_string(out.join("second/DONE")).unwrap();
    match warm {
        None => assert!(trained.1 >= 100.0, "no warm-start evaluation in {stdout}"),
        Some(w) if done.trim().ends_with("iter_000000.json") => {
            assert!(w + 0.05 > trained.1, "{done} {w} {trained:?}")
        }
        Some(w) => {
            assert!(
                done.trim().ends_with(&format!("iter_{:06}.json", trained.0)),
                "{done} {w} {trained:?}"
            );
            assert!(w <= trained.1 + 0.05, "{done} {w} {trained:?}");
        }
    }
    let _ = std::fs::remove_dir_all(&root);
}
