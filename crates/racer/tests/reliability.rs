//! Reliability as a user meets it (issue 8): NaN never reaches a checkpoint, a checkpoint
//! never drives an env it does not fit, two runs never share a directory, and bad
//! hyperparameters and corrupted weights are clear errors. The kill-and-resume fault
//! injection lives in tests/pipeline.rs, beside the uninterrupted reference run.

use racer_rl::policy::PolicyConfig;
use racer_rl::{DeviceChoice, Trainer, TrainerConfig};
use racer_sim::config::EnvConfig;
use racer_sim::EnvShared;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("racer-reliability-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn racer() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_racer"));
    c.env("OMP_NUM_THREADS", "1").env_remove("RACER_FAULT");
    c
}

fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// `racer train EXP --out OUT [--resume]`, waited for.
fn train(exp: &Path, out: &Path, resume: bool) -> Output {
    let mut c = racer();
    c.arg("train").arg(exp).arg("--out").arg(out);
    if resume {
        c.arg("--resume");
    }
    c.output().unwrap()
}

/// A tiny LiDAR-only experiment: 2 envs, 64-step rollouts, one epoch of 2 minibatches, so
/// minibatch step k belongs to iteration ⌈k/2⌉.
fn experiment(dir: &Path, iterations: u64, extra: &str) -> PathBuf {
    let p = dir.join("exp.toml");
    std::fs::write(
        &p,
        format!(
            "name = \"tiny\"\nnum_envs = 2\nthreads = 1\ndevice = \"cpu\"\niterations = {iterations}\n\
             eval_episodes = 0\ncheckpoint_interval = 2\n{extra}\n[env]\nsensor = [\"LIDAR\"]\n\
             [ppo]\nrollout_steps = 64\nminibatch_size = 32\nepochs = 1\n"
        ),
    )
    .unwrap();
    p
}

/// Every f32 of a safetensors file (the format: u64 header length, JSON header, raw data).
fn safetensors_floats(path: &Path) -> Vec<f32> {
    let b = std::fs::read(path).unwrap();
    let n = u64::from_le_bytes(b[..8].try_into().unwrap()) as usize;
    let header: serde_json::Value = serde_json::from_slice(&b[8..8 + n]).unwrap();
    let data = &b[8 + n..];
    let mut out = Vec::new();
    for (k, v) in header.as_object().unwrap() {
        if k == "__metadata__" {
            continue;
        }
        assert_eq!(v["dtype"], "F32", "{k}");
        let off = v["data_offsets"].as_array().unwrap();
        let (a, z) = (off[0].as_u64().unwrap() as usize, off[1].as_u64().unwrap() as usize);
        out.extend(
            data[a..z]
                .chunks_exact(4)
                .map(|c| f32::from_le_bytes(c.try_into().unwrap())),
        );
    }
    out
}

#[test]
fn a_nan_gradient_stops_the_run_and_keeps_the_last_good_checkpoint() {
    let dir = tmp("nan");
    let exp = experiment(&dir, 6, "");
    let out_dir = dir.join("run");
    // Minibatch step 7 is the first of iteration 4; checkpoints are at 2, 4 and 6.
    let out = racer()
        .args(["train", exp.to_str().unwrap(), "--out", out_dir.to_str().unwrap()])
        .env("RACER_FAULT", "nan_gradient@7")
        .output()
        .unwrap();
    let msg = text(&out);
    assert_eq!(out.status.code(), Some(2), "an error, not a panic or success: {msg}");
    for needle in [
        "iteration 4",
        "gradient norm",
        "not finite",
        "update was not applied",
        "last good checkpoint",
        "iter_000002.json",
    ] {
        assert!(msg.contains(needle), "{needle:?} missing from: {msg}");
    }
    let ck = out_dir.join("checkpoints");
    assert!(ck.join("iter_000002.json").is_file());
    assert!(
        !ck.join("iter_000004.json").exists(),
        "a checkpoint after the NaN was written"
    );
    assert!(!out_dir.join("DONE").exists());
    let marker = std::fs::read_to_string(ck.join("LAST_GOOD")).unwrap();
    assert!(marker.trim().ends_with("iter_000002.json"), "{marker}");
    for entry in std::fs::read_dir(&ck).unwrap() {
        let p = entry.unwrap().path();
        if p.to_string_lossy().ends_with(".safetensors") {
            let v = safetensors_floats(&p);
            assert!(!v.is_empty() && v.iter().all(|x| x.is_finite()), "{}", p.display());
        }
    }
    // The progress log stops at the last completed iteration.
    let csv = std::fs::read_to_string(out_dir.join("progress.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + 3, "{csv}");

    // Resuming without the fault finishes the run from the last good checkpoint.
    let out = train(&exp, &out_dir, true);
    assert!(out.status.success(), "{}", text(&out));
    assert!(text(&out).contains("resuming from") && out_dir.join("DONE").is_file());
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn an_absurd_learning_rate_is_rejected_before_training() {
    let dir = tmp("lr");
    let exp = experiment(&dir, 2, "");
    let t = std::fs::read_to_string(&exp).unwrap();
    std::fs::write(&exp, t.replace("epochs = 1\n", "epochs = 1\nlearning_rate = 1e30\n")).unwrap();
    let out = racer()
        .args([
            "train",
            exp.to_str().unwrap(),
            "--out",
            dir.join("run").to_str().unwrap(),
        ])
        .output()
        .unwrap();
    let msg = text(&out);
    assert_eq!(out.status.code(), Some(2), "{msg}");
    let line = t.lines().position(|l| l.starts_with("epochs")).unwrap() + 2;
    assert!(
        msg.contains(&format!("exp.toml:{line}:")) && msg.contains("`ppo.learning_rate` = 1e30"),
        "{msg}"
    );
    assert!(msg.contains("0 < learning_rate ≤ 0.1"), "{msg}");
    assert!(!dir.join("run").join("checkpoints").exists());
    let _ = std::fs::remove_dir_all(dir);
}

/// A checkpoint of an untrained network for `env_toml` (an experiment file's [env] table).
fn checkpoint_for(dir: &Path, env_toml: &str) -> PathBuf {
    let env = EnvConfig::from_toml_str(env_toml, "env.toml").unwrap();
    let shared = EnvShared::new(&env).unwrap();
    let tc = TrainerConfig {
        policy: PolicyConfig {
            camera_latent: 16,
            lidar_latent: 16,
            head_hidden: vec![16],
            ..PolicyConfig::default()
        },
        device: DeviceChoice::Cpu,
        ..TrainerConfig::default()
    };
    let t = Trainer::new(tc, shared.obs_spec(), &shared.action_space().spec()).unwrap();
    t.save_checkpoint(&dir.join("checkpoints"), "iter_000000", None)
        .unwrap()
}

/// `racer eval` (one episode) or `racer video` of `ck` on reInvent2019_wide, for at most
/// `max_steps` steps, with `--config` if given; outputs go under `dir`.
fn eval_or_video(cmd: &str, ck: &Path, config: Option<&Path>, max_steps: u32, dir: &Path) -> Output {
    let mut c = racer();
    c.arg(cmd).arg(ck).args(["--track", "reInvent2019_wide", "--max-steps"]);
    c.arg(max_steps.to_string());
    if let Some(cfg) = config {
        c.arg("--config").arg(cfg);
    }
    if cmd == "eval" {
        c.args(["--episodes", "1", "--out"]).arg(dir.join("e"));
    } else {
        c.arg("--out").arg(dir.join("v.gif"));
    }
    c.output().unwrap()
}

#[test]
fn eval_and_video_refuse_an_env_the_checkpoint_does_not_fit() {
    let dir = tmp("layout");
    let lidar = "sensor = [\"LIDAR\"]\n";
    let stereo = "sensor = [\"STEREO_CAMERAS\", \"LIDAR\"]\n[camera]\nwidth = 60\nheight = 40\n";
    let lidar_ck = checkpoint_for(&dir.join("lidar"), lidar);
    let stereo_ck = checkpoint_for(&dir.join("stereo"), stereo);
    let write = |name: &str, body: &str| {
        let p = dir.join(name);
        std::fs::write(&p, body).unwrap();
        p
    };
    let stereo_cfg = write("stereo.toml", stereo);
    let lidar_cfg = write("lidar.toml", lidar);
    // Both directions (a camera env for a LiDAR-only network used to run silently; the
    // reverse panicked in tch), for eval and for video.
    for (ck, cfg, sensor) in [
        (&lidar_ck, &stereo_cfg, "STEREO_CAMERAS"),
        (&stereo_ck, &lidar_cfg, "STEREO_CAMERAS"),
    ] {
        for cmd in ["eval", "video"] {
            let out = eval_or_video(cmd, ck, Some(cfg), 5, &dir);
            let msg = text(&out);
            assert_eq!(out.status.code(), Some(2), "racer {cmd}: {msg}");
            assert!(
                msg.contains("cannot drive this environment") && msg.contains(sensor) && msg.contains("--config"),
                "racer {cmd}: {msg}"
            );
        }
    }
    // The right config, given as an experiment file (what a stage's config.toml is), works.
    let exp_cfg = write(
        "exp.toml",
        &format!(
            "name = \"x\"\niterations = 1\n[env]\n{}",
            stereo.replace("[camera]", "[env.camera]")
        ),
    );
    for cmd in ["eval", "video"] {
        let out = eval_or_video(cmd, &stereo_ck, Some(&exp_cfg), 3, &dir);
        assert!(
            out.status.success(),
            "racer {cmd} with an experiment config: {}",
            text(&out)
        );
    }
    // Without --config, both read the stage's own config.toml beside checkpoints/.
    std::fs::copy(&exp_cfg, dir.join("stereo").join("config.toml")).unwrap();
    for cmd in ["eval", "video"] {
        let out = eval_or_video(cmd, &stereo_ck, None, 3, &dir);
        assert!(
            out.status.success(),
            "racer {cmd} with the stage's config.toml: {}",
            text(&out)
        );
    }
    // --max-steps 0 is an error, not an empty result.
    let out = racer()
        .args(["eval", stereo_ck.to_str().unwrap(), "--max-steps", "0"])
        .output()
        .unwrap();
    assert!(text(&out).contains("--max-steps") && out.status.code() == Some(2));
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn a_bit_flip_in_the_weights_is_detected_on_load() {
    let dir = tmp("bitflip");
    let ck = checkpoint_for(&dir, "sensor = [\"LIDAR\"]\n");
    let weights = ck.with_extension("safetensors");
    let mut b = std::fs::read(&weights).unwrap();
    let last = b.len() - 3;
    b[last] ^= 0x10;
    std::fs::write(&weights, b).unwrap();
    let cfg = dir.join("lidar.toml");
    std::fs::write(&cfg, "sensor = [\"LIDAR\"]\n").unwrap();
    let out = racer()
        .args(["eval", ck.to_str().unwrap(), "--episodes", "1", "--max-steps", "3"])
        .args(["--config", cfg.to_str().unwrap()])
        .output()
        .unwrap();
    let msg = text(&out);
    assert_eq!(out.status.code(), Some(2), "{msg}");
    assert!(msg.contains("is corrupt") && msg.contains("SHA-256"), "{msg}");
    let _ = std::fs::remove_dir_all(dir);
}

/// Starts `cmd` and returns once it holds the run lock of `dir` (the lock file names its
/// holder once the run owns the directory).
fn spawn_holding_lock(mut cmd: Command, dir: &Path) -> std::process::Child {
    let child = cmd
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let lock = dir.join(".racer.lock");
    let t0 = Instant::now();
    while std::fs::read_to_string(&lock)
        .map(|s| s.trim().is_empty())
        .unwrap_or(true)
    {
        assert!(t0.elapsed() < Duration::from_secs(60), "no lock appeared");
        std::thread::sleep(Duration::from_millis(5));
    }
    child
}

#[test]
fn a_second_run_on_a_busy_directory_is_refused_and_a_stale_lock_is_taken_over() {
    let dir = tmp("lock");
    let exp = experiment(&dir, 400, "");
    let out_dir = dir.join("run");
    let mut first_cmd = racer();
    first_cmd.arg("train").arg(&exp).arg("--out").arg(&out_dir);
    let mut first = spawn_holding_lock(first_cmd, &out_dir);
    let lock = out_dir.join(".racer.lock");
    let out = train(&exp, &out_dir, true);
    let msg = text(&out);
    assert_eq!(out.status.code(), Some(2), "{msg}");
    assert!(
        msg.contains("is in use by process") && msg.contains(&first.id().to_string()),
        "{msg}"
    );
    // kill -9: the lock dies with its holder; the file stays behind, stale.
    first.kill().unwrap();
    first.wait().unwrap();
    assert!(lock.is_file());
    let exp_short = experiment(&dir, 2, "");
    let out = train(&exp_short, &out_dir, true);
    assert!(out.status.success(), "a stale lock must be taken over: {}", text(&out));
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn two_pipelines_on_one_out_dir_do_not_both_run() {
    let dir = tmp("pipelines");
    let out_dir = dir.join("run");
    let m = dir.join("manifest.toml");
    std::fs::write(
        &m,
        format!(
            "out_dir = \"{}\"\n[defaults]\nnum_envs = 2\nthreads = 1\ndevice = \"cpu\"\neval_episodes = 0\n\
             env.sensor = [\"LIDAR\"]\nppo.rollout_steps = 64\nppo.minibatch_size = 32\n\
             [[experiment]]\nname = \"long\"\niterations = 400\n",
            out_dir.display()
        ),
    )
    .unwrap();
    let mut pipeline = racer();
    pipeline.arg("pipeline").arg(&m);
    let mut first = spawn_holding_lock(pipeline, &out_dir);
    let out = racer().arg("pipeline").arg(&m).output().unwrap();
    let msg = text(&out);
    first.kill().unwrap();
    first.wait().unwrap();
    assert_eq!(out.status.code(), Some(2), "{msg}");
    assert!(
        msg.contains(&format!("{} is in use by process {}", out_dir.display(), first.id())),
        "{msg}"
    );
    assert!(
        !msg.contains("long: resuming"),
        "the second pipeline started training: {msg}"
    );
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn a_resume_with_other_hyperparameters_is_refused_by_name_and_more_iterations_are_taken() {
    let d = tmp("resume-config");
    let out = d.join("run");
    let exp = experiment(&d, 2, "");
    let o = train(&exp, &out, false);
    assert!(o.status.success(), "{}", text(&o));
    let config_before = std::fs::read_to_string(out.join("config.toml")).unwrap();

    // A changed learning rate: refused before anything is rewritten, naming the key.
    let text_with = |extra: &str| {
        std::fs::read_to_string(&exp)
            .unwrap()
            .replace("epochs = 1\n", &format!("epochs = 1\n{extra}\n"))
    };
    std::fs::write(&exp, text_with("learning_rate = 0.0001")).unwrap();
    let o = train(&exp, &out, true);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    let t = text(&o);
    assert!(
        t.contains("ppo.learning_rate: 0.0003 in the checkpoint, 0.0001 now"),
        "{t}"
    );
    assert_eq!(std::fs::read_to_string(out.join("config.toml")).unwrap(), config_before);

    // More iterations with an annealed learning rate: the schedule ends at the new end, so
    // iteration 3 of 4 trains at 3e-4 · (1 − 2/4), not at 0 (the checkpoint's old end).
    let annealed = |iterations: u64| {
        let p = experiment(&d, iterations, "");
        let t = std::fs::read_to_string(&p)
            .unwrap()
            .replace("epochs = 1\n", "epochs = 1\nanneal_lr = true\n");
        std::fs::write(&p, t).unwrap();
        p
    };
    let _ = std::fs::remove_dir_all(&out);
    let o = train(&annealed(2), &out, false);
    assert!(o.status.success(), "{}", text(&o));
    let o = train(&annealed(4), &out, true);
    assert!(o.status.success(), "{}", text(&o));
    assert!(
        text(&o).contains("the learning rate now anneals to 0 at iteration 4"),
        "{}",
        text(&o)
    );
    let csv = std::fs::read_to_string(out.join("progress.csv")).unwrap();
    let mut rows = csv.lines();
    let header: Vec<&str> = rows.next().unwrap().split(',').collect();
    let col = header.iter().position(|h| *h == "train/learning_rate").unwrap();
    let lrs: Vec<f64> = rows.map(|r| r.split(',').nth(col).unwrap().parse().unwrap()).collect();
    assert_eq!(lrs.len(), 4, "{csv}");
    assert!(
        (lrs[2] - 1.5e-4).abs() < 1e-9 && (lrs[3] - 0.75e-4).abs() < 1e-9,
        "{lrs:?}"
    );
}

#[test]
fn a_road_width_the_track_cannot_take_is_clamped_and_said_in_the_runs_config() {
    let d = tmp("width-clamp");
    let out = d.join("run");
    let exp = d.join("exp.toml");
    // LGSWide's borders fold past about 1.008× wide: ±4 % used to refuse the env.
    std::fs::write(
        &exp,
        "name = \"tiny\"\nnum_envs = 2\nthreads = 1\ndevice = \"cpu\"\niterations = 1\neval_episodes = 0\n\
         [env]\nworld_name = \"LGSWide\"\nsensor = [\"LIDAR\"]\n[env.randomization]\ntrack_width = 0.04\n\
         [ppo]\nrollout_steps = 32\nminibatch_size = 32\nepochs = 1\n",
    )
    .unwrap();
    let o = train(&exp, &out, false);
    assert!(o.status.success(), "{}", text(&o));
    assert!(
        text(&o).contains("note: LGSWide: randomization.track_width"),
        "{}",
        text(&o)
    );
    let config = std::fs::read_to_string(out.join("config.toml")).unwrap();
    assert!(
        config
            .starts_with("# note: LGSWide: randomization.track_width: this track's borders stay valid only up to 1.00"),
        "{config}"
    );
    // The note is a comment: the run's config still reads back as it was (a resume works).
    let o = train(&exp, &out, true);
    assert!(o.status.success(), "{}", text(&o));
}
