//! A user's own Python `reward_function(params)` in `racer train` (issue 9, item 1): the
//! console example trains exactly as its built-in twin, the file travels with the run, and
//! every kind of broken reward function stops the run with a message that says what and
//! where, keeping the last checkpoint.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

mod common;
use common::text;

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("racer-pyreward-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A tiny LiDAR-only experiment in `dir` whose reward is `reward` (a built-in name or a
/// file relative to `dir`): 2 envs, 64-step rollouts, a checkpoint every iteration.
fn experiment(dir: &Path, iterations: u64, reward: &str) -> PathBuf {
    let p = dir.join("exp.toml");
    std::fs::write(
        &p,
        format!(
            "name = \"tiny\"\nnum_envs = 2\nthreads = 1\ndevice = \"cpu\"\niterations = {iterations}\n\
             eval_episodes = 0\ncheckpoint_interval = 1\n\n[env]\nsensor = [\"LIDAR\"]\n\
             reward_function = \"{reward}\"\n\n[ppo]\nrollout_steps = 64\nminibatch_size = 32\nepochs = 1\n"
        ),
    )
    .unwrap();
    p
}

/// `racer train EXP --out OUT`, run from a different working directory than the
/// experiment's, so relative reward paths must be resolved against the experiment file.
fn train(exp: &Path, out: &Path) -> Output {
    train_in(exp, out, &std::env::temp_dir(), None)
}

/// `racer train` run from `cwd`, with `RACING_LINE_CSV` set to `line` or removed (so a
/// variable in the caller's shell cannot decide a test).
fn train_in(exp: &Path, out: &Path, cwd: &Path, line: Option<&Path>) -> Output {
    let mut c = Command::new(env!("CARGO_BIN_EXE_racer"));
    c.env("OMP_NUM_THREADS", "1").env_remove("RACING_LINE_CSV");
    if let Some(line) = line {
        c.env("RACING_LINE_CSV", line);
    }
    c.current_dir(cwd)
        .arg("train")
        .arg(exp)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap()
}

fn examples() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/rewards")
}

/// `progress.csv` without its wall-clock columns.
fn progress_without_times(dir: &Path) -> Vec<Vec<String>> {
    let mut r = csv::Reader::from_path(dir.join("progress.csv")).unwrap();
    let header: Vec<String> = r.headers().unwrap().iter().map(String::from).collect();
    let keep: Vec<usize> = (0..header.len()).filter(|&i| !header[i].starts_with("time/")).collect();
    let mut rows = vec![keep.iter().map(|&i| header[i].clone()).collect()];
    for rec in r.records() {
        let rec = rec.unwrap();
        rows.push(keep.iter().map(|&i| rec[i].to_string()).collect());
    }
    rows
}

#[test]
fn the_console_example_trains_exactly_as_its_builtin_twin() {
    let d = tmp("twin");
    std::fs::copy(examples().join("follow_center_line.py"), d.join("my_reward.py")).unwrap();
    let py = train(&experiment(&d, 2, "my_reward.py"), &d.join("py"));
    assert!(py.status.success(), "{}", text(&py));
    std::fs::remove_file(d.join("exp.toml")).unwrap();
    let rust = train(&experiment(&d, 2, "follow_center_line"), &d.join("rust"));
    assert!(rust.status.success(), "{}", text(&rust));
    let (a, b) = (
        progress_without_times(&d.join("py")),
        progress_without_times(&d.join("rust")),
    );
    assert_eq!(a.len(), 3, "a header and two iterations");
    assert_eq!(a, b, "same rewards, same updates, same logs");

    // The run keeps the file it trained with, and says so in every checkpoint.
    let kept = d.join("py/reward_function.py");
    assert_eq!(
        std::fs::read(&kept).unwrap(),
        std::fs::read(d.join("my_reward.py")).unwrap()
    );
    let cfg = std::fs::read_to_string(d.join("py/config.toml")).unwrap();
    assert!(cfg.contains("reward_function = \"reward_function.py\""), "{cfg}");
    let meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("py/checkpoints/iter_000002.json")).unwrap()).unwrap();
    let rf = &meta["model_metadata"]["reward_function"];
    assert_eq!(rf["file"], "reward_function.py");
    assert_eq!(
        rf["sha256"].as_str().unwrap(),
        racer_rl::files::sha256_file(&kept).unwrap()
    );

    // Resuming (an unfinished run) with an edited reward file is refused: one run, one reward.
    std::fs::remove_file(d.join("py/DONE")).unwrap();
    std::fs::write(d.join("my_reward.py"), "def reward_function(params):\n    return 2.0\n").unwrap();
    std::fs::remove_file(d.join("exp.toml")).unwrap();
    let exp = experiment(&d, 3, "my_reward.py");
    let o = Command::new(env!("CARGO_BIN_EXE_racer"))
        .args([
            "train",
            exp.to_str().unwrap(),
            "--out",
            d.join("py").to_str().unwrap(),
            "--resume",
        ])
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(text(&o).contains("the reward this run started with"), "{}", text(&o));
}

/// Trains with a reward file holding `source`; returns the output and the run directory.
fn train_with(name: &str, source: &str, iterations: u64) -> (Output, PathBuf) {
    let d = tmp(name);
    std::fs::write(d.join("reward.py"), source).unwrap();
    let out = d.join("run");
    (train(&experiment(&d, iterations, "reward.py"), &out), out)
}

#[test]
fn an_exception_at_step_n_stops_the_run_with_where_and_why() {
    // 64 steps (2 envs × 32) per iteration: call 100 is in the second iteration.
    let src = "calls = 0\n\ndef reward_function(params):\n    global calls\n    calls += 1\n    \
               if calls == 100:\n        raise ValueError('bad corner')\n    return 1.0\n";
    let (o, out) = train_with("raise", src, 5);
    let t = text(&o);
    assert!(!o.status.success(), "{t}");
    for want in [
        "Traceback",
        "ValueError: bad corner",
        "reward_function.py\", line 7",
        "reInvent2019_wide",
        "episode 0",
        "params: {\"x\":",
        "\"closest_waypoints\":",
        "last good checkpoint",
    ] {
        assert!(t.contains(want), "missing {want:?} in:\n{t}");
    }
    assert!(t.contains(", step "), "{t}");
    assert!(out.join("checkpoints/iter_000001.json").is_file(), "{t}");
    assert!(!out.join("checkpoints/iter_000002.json").exists());
    assert!(!out.join("DONE").exists());
}

#[test]
fn broken_files_are_refused_before_training() {
    for (name, src, want) in [
        ("syntax", "def reward_function(params)\n    return 1.0\n", "SyntaxError"),
        (
            "missing",
            "def reward(params):\n    return 1.0\n",
            "defines no `reward_function`",
        ),
    ] {
        let (o, out) = train_with(name, src, 1);
        let t = text(&o);
        assert_eq!(o.status.code(), Some(2), "{t}");
        assert!(
            t.contains(want) && t.contains("exp.toml:11: experiment `tiny`: `env.reward_function`"),
            "{t}"
        );
        assert!(!out.join("checkpoints").exists(), "{t}");
    }
    let d = tmp("nofile");
    let o = train(&experiment(&d, 1, "nowhere.py"), &d.join("run"));
    assert!(text(&o).contains("nowhere.py: cannot read it"), "{}", text(&o));
}

#[test]
fn bad_return_values_and_slow_functions_stop_the_run() {
    for (name, body, want) in [
        ("str", "return 'fast'", "returned 'fast' (str); expected a number"),
        ("nan", "return float('nan')", "returned NaN; expected a finite number"),
        ("inf", "return float('inf')", "returned inf; expected a finite number"),
        ("slow", "import time; time.sleep(1.0); return 1.0", "took 1.0"),
    ] {
        let src = format!("def reward_function(params):\n    {body}\n");
        let (o, _) = train_with(name, &src, 1);
        let t = text(&o);
        assert!(!o.status.success(), "{name}: {t}");
        assert!(t.contains(want) && t.contains("params: {"), "{name}: {t}");
    }
}

/// `examples/rewards/follow_racing_line.py` trains with the `line.csv` that `racer line`
/// wrote (it reads the CSV at import, here named by RACING_LINE_CSV since the run loads its
/// own copy of the file); without a CSV, loading it says how to make one.
#[test]
fn the_racing_line_example_trains_with_its_line() {
    let d = tmp("racing-line");
    std::fs::copy(
        examples().join("follow_racing_line.py"),
        d.join("follow_racing_line.py"),
    )
    .unwrap();
    let exp = experiment(&d, 1, "follow_racing_line.py");
    // Run from `d`, where no line.csv lies (the example also looks in the working directory).
    let missing = train_in(&exp, &d.join("no-line"), &d, None);
    assert!(!missing.status.success());
    assert!(text(&missing).contains("racer line TRACK"), "{}", text(&missing));

    let o = Command::new(env!("CARGO_BIN_EXE_racer"))
        .args(["line", "reInvent2019_wide", "--out"])
        .arg(d.join("line"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let run = train_in(&exp, &d.join("run"), &d, Some(&d.join("line/line.csv")));
    assert!(run.status.success(), "{}", text(&run));
    let progress = std::fs::read_to_string(d.join("run/progress.csv")).unwrap();
    assert_eq!(progress.lines().count(), 2, "a header and one iteration: {progress}");
}
