//! The outer loop writes progress.csv, progress.jsonl, a TensorBoard event file and
//! checkpoints on schedule, and a resumed run continues from the last checkpoint.

use racer_rl::envs::CartPole;
use racer_rl::policy::PolicyConfig;
use racer_rl::{run, DeviceChoice, MetricsLogger, PpoConfig, RunOptions, Trainer, TrainerConfig};
use racer_sim::VectorEnv;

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
    let mut trainer = Trainer::new(cfg, CartPole::new(2).observation_spec(), CartPole::new(2).action_spec()).unwrap();
    let mut logger = MetricsLogger::create(&dir.join("logs")).unwrap();
    let opts = RunOptions {
        iterations: 5,
        eval_interval: 2,
        eval_episodes: 2,
        eval_seed: 1_000_000,
        checkpoint_interval: 2,
        checkpoint_dir: dir.join("ckpt"),
        model_metadata: None,
        wall_seconds_offset: 0.0,
    };
    let mut made = 0;
    let mut make_env = || -> Box<dyn VectorEnv> {
        made += 1;
        Box::new(CartPole::new(2))
    };
    let mut make_eval = || -> Box<dyn VectorEnv> { Box::new(CartPole::new(2)) };
    let (mut evals, mut checkpoints) = (0, Vec::new());
    let mut last_ck = None;
    let last = run(
        &mut trainer,
        &mut make_env,
        Some(&mut make_eval),
        &mut logger,
        &opts,
        &mut last_ck,
        |r| {
            evals += r.eval.is_some() as usize;
            if let Some(c) = r.checkpoint {
                checkpoints.push((r.stats.iteration, c.to_path_buf()));
            }
        },
    )
    .unwrap();
    assert_eq!(evals, 2);
    assert!(last.ends_with("iter_000005.json"));
    assert_eq!(last_ck.as_deref(), Some(last.as_path()));
    assert_eq!(checkpoints.iter().map(|(i, _)| *i).collect::<Vec<_>>(), vec![2, 4, 5]);
    // A fresh training env at the start and after every checkpoint (exact resume).
    assert_eq!(made, 1 + 3);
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
        "time/wall_seconds",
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
    // Resume from the last checkpoint and go on to 7 iterations, without evaluation.
    let mut resumed = Trainer::resume(&last).unwrap();
    let opts = RunOptions { iterations: 7, ..opts };
    let mut make_env = || -> Box<dyn VectorEnv> { Box::new(CartPole::new(2)) };
    let mut last_ck = Some(last);
    let end = run(
        &mut resumed,
        &mut make_env,
        None,
        &mut logger,
        &opts,
        &mut last_ck,
        |_| {},
    )
    .unwrap();
    assert!(end.ends_with("iter_000007.json"));
    assert_eq!(resumed.iteration(), 7);
    assert_eq!(resumed.global_step(), 7 * 64);
    let _ = std::fs::remove_dir_all(dir);
}
