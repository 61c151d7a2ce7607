//! `racer report` and `racer video` as a user runs them: exit codes, output files, messages.

use racer_rl::policy::PolicyConfig;
use racer_rl::{DeviceChoice, Trainer, TrainerConfig};
use racer_sim::config::EnvConfig;
use racer_sim::EnvShared;
use std::path::{Path, PathBuf};
use std::process::Command;

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("racer-cli-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn racer(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_racer")).args(args).output().unwrap()
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn video_of_a_checkpoint() {
    let dir = tmp("video");
    let toml = "[camera]\nwidth = 60\nheight = 40\n";
    let cfg_path = dir.join("env.toml");
    std::fs::write(&cfg_path, toml).unwrap();
    let env = EnvConfig::from_toml_str(toml, "env.toml").unwrap();
    let shared = EnvShared::new(&env).unwrap();
    let tc = TrainerConfig {
        policy: PolicyConfig {
            camera_latent: 16,
            head_hidden: vec![16],
            ..PolicyConfig::default()
        },
        device: DeviceChoice::Cpu,
        ..TrainerConfig::default()
    };
    let t = Trainer::new(tc, shared.obs_spec(), &shared.action_space().spec()).unwrap();
    let ckpt = t
        .save_checkpoint(&dir.join("tt").join("checkpoints"), "iter_000000", None)
        .unwrap();
    let gif_path = dir.join("ep.gif");
    let out = racer(&[
        "video",
        s(&ckpt),
        "--track",
        "reInvent2019_wide",
        "--config",
        s(&cfg_path),
        "--max-steps",
        "10",
        "--out",
        s(&gif_path),
    ]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}{}", String::from_utf8_lossy(&out.stderr));
    assert!(stdout.contains("wrote") && stdout.contains("ep.gif"), "{stdout}");
    let mut d = gif::DecodeOptions::new()
        .read_info(std::fs::File::open(&gif_path).unwrap())
        .unwrap();
    let mut frames = 0;
    while d.read_next_frame().unwrap().is_some() {
        frames += 1;
    }
    assert!((2..=11).contains(&frames), "{frames} frames");
    if stdout.contains("in_progress after 10 steps") {
        assert_eq!(frames, 11);
    }

    // The default (160×120) camera does not fit this checkpoint: a clear error, exit code 2.
    let out = racer(&["video", s(&ckpt), "--track", "reInvent2019_wide", "--max-steps", "2"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("cannot drive this environment") && stderr.contains("--config"),
        "{stderr}"
    );
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn report_of_a_partial_run_dir() {
    let dir = tmp("report");
    std::fs::create_dir_all(dir.join("tt_wide")).unwrap();
    std::fs::write(
        dir.join("tt_wide").join("progress.csv"),
        "time/iterations,time/total_timesteps,rollout/ep_rew_mean,train/approx_kl,race/progress_mean\n\
         1,2048,,0.01,8\n2,4096,20,0.012,15\n3,6144,30,0.008,25\n",
    )
    .unwrap();
    let out = racer(&["report", s(&dir)]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let md = std::fs::read_to_string(dir.join("report").join("report.md")).unwrap();
    assert!(dir.join("report").join("figure1_time_trial.png").is_file());
    assert!(dir.join("report").join("figure1_time_trial.svg").is_file());
    assert!(
        md.contains("stage `tt_track`") && md.contains("Figure 2 not drawn"),
        "{md}"
    );

    let other = dir.join("custom-out");
    let out = racer(&["report", s(&dir), "--out", s(&other)]);
    assert!(out.status.success());
    assert!(other.join("report.md").is_file());

    let out = racer(&["report", s(&dir.join("nope"))]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr.contains("does not exist"), "{stderr}");
    let _ = std::fs::remove_dir_all(dir);
}
