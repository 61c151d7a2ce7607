//! The outer loop writes progress.csv, progress.jsonl, a TensorBoard event file and
//! checkpoints on schedule, and a resumed run continues from the last checkpoint.

use racer_rl::envs::CartPole;
use racer_rl::policy::PolicyConfig;
use racer_rl::{run, DeviceChoice, MetricsLogger, PpoConfig, RunOptions, Trainer, TrainerConfig};
use racer_sim::vector::VectorEnv;

#[test]
fn run_logs_evaluates_and_checkpoints() {
    let dir = std::env::temp_dir().join(format!("racer-run-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let cfg = TrainerConfig {
        ppo: PpoConfig {
            rollout_steps: 64,
            minibatch_size: 32,
            epochs: 1,
            ..PpoConfig::default()
        },
        policy: PolicyConfig {
            mlp_hidden: vec![8],
            head_hidden: vec![8],
            ..PolicyConfig::default()
        },
        seed: 0,
        device: DeviceChoice::Cpu,
    };
    let mut env = CartPole::new(2);
    let mut eval_env = CartPole::new(2);
    let mut trainer = Trainer::new(cfg, env.observation_spec(), env.action_spec()).unwrap();
    let mut logger = MetricsLogger::create(&dir.join("logs")).unwrap();
    let opts = RunOptions {
        iterations: 5,
        eval_interval: 2,
        eval_episodes: 2,
        checkpoint_interval: 2,
        checkpoint_dir: Some(dir.join("ckpt")),
        ..RunOptions::default()
    };
    let mut evals = 0;
    let last = run(
        &mut trainer,
        &mut env,
        Some(&mut eval_env),
        Some(&mut logger),
        &opts,
        |_, e| evals += e.is_some() as usize,
    )
    .unwrap()
    .unwrap();
    assert_eq!(evals, 2);
    assert!(last.ends_with("iter_000005.json"));
    for stem in ["iter_000002", "iter_000004", "iter_000005"] {
        assert!(dir.join("ckpt").join(format!("{stem}.safetensors")).exists());
    }
    let csv = std::fs::read_to_string(dir.join("logs/progress.csv")).unwrap();
    let header = csv.lines().next().unwrap();
    for col in [
        "rollout/ep_rew_mean",
        "train/approx_kl",
        "train/clip_fraction",
        "time/fps",
        "eval/mean_reward",
    ] {
        assert!(header.split(',').any(|c| c == col), "missing {col} in {header}");
    }
    assert_eq!(csv.lines().count(), 6);
    let tb = std::fs::read_dir(dir.join("logs"))
        .unwrap()
        .flatten()
        .any(|e| e.file_name().to_string_lossy().starts_with("events.out.tfevents."));
    assert!(tb);
    // Resume from the last checkpoint and go on to 7 iterations.
    let mut resumed = Trainer::resume(&last).unwrap();
    let opts = RunOptions { iterations: 7, ..opts };
    run(&mut resumed, &mut env, None, None, &opts, |_, _| {}).unwrap();
    assert_eq!(resumed.iteration(), 7);
    assert_eq!(resumed.global_step(), 7 * 64);
    let _ = std::fs::remove_dir_all(dir);
}
