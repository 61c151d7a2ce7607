//! PPO learns to drive on the simulator from pixels: the paper's stereo-CNN + LiDAR policy
//! on reInvent2019_wide (cameras at 80 × 60 to fit CI), paper hyper-parameters except a
//! 512-step rollout and minibatches of 128, fixed seed. The trained policy's evaluation
//! progress must clearly beat a uniformly random policy's, measured in the same test on the
//! same evaluation episodes.

use racer_rl::{evaluate, DeviceChoice, PpoConfig, Trainer, TrainerConfig};
use racer_sim::config::EnvConfig;
use racer_sim::VecEnv;
use racer_sim::{Actions, VectorEnv};
use rand::{Rng, SeedableRng};

fn env_config() -> EnvConfig {
    let mut cfg = EnvConfig::default();
    cfg.camera.width = 80;
    cfg.camera.height = 60;
    cfg
}

/// Evaluation: forward direction, starts spread round the lap (env i starts at i/8).
fn eval_env() -> VecEnv {
    let cfg = EnvConfig {
        alternate_driving_direction: false,
        ..env_config()
    };
    VecEnv::new(&cfg, 8, 777, Some(2)).unwrap()
}

fn mean_progress(metrics: &[(String, f64)]) -> f64 {
    metrics.iter().find(|(k, _)| k == "progress").unwrap().1
}

fn random_policy_progress(episodes: usize) -> f64 {
    let mut env = eval_env();
    env.reset(777);
    let mut rng = rand_pcg::Pcg64::seed_from_u64(3);
    let mut progress = Vec::new();
    while progress.len() < episodes {
        let a: Vec<i64> = (0..8).map(|_| rng.gen_range(0..5)).collect();
        let b = env.step(Actions::Discrete(&a)).unwrap();
        for e in &b.finished {
            progress.push(e.metrics.iter().find(|(k, _)| *k == "progress").unwrap().1);
        }
    }
    progress.truncate(episodes);
    progress.iter().sum::<f64>() / episodes as f64
}

#[test]
fn ppo_learns_to_drive_from_pixels() {
    let episodes = 16;
    let random = random_policy_progress(episodes);
    let mut env = VecEnv::new(&env_config(), 8, 1, Some(2)).unwrap();
    let mut trainer = Trainer::new(
        TrainerConfig {
            ppo: PpoConfig {
                rollout_steps: 512,
                minibatch_size: 128,
                ..PpoConfig::default()
            },
            seed: std::env::var("RACER_LEARN_SEED")
                .ok()
                .and_then(|s| s.parse().ok())
                .unwrap_or(1),
            device: DeviceChoice::Cpu,
            ..TrainerConfig::default()
        },
        env.observation_spec(),
        env.action_spec(),
    )
    .unwrap();
    let before = evaluate(trainer.policy(), trainer.device(), &mut eval_env(), episodes, 5, true).unwrap();
    let mut curve = Vec::new();
    for it in 1..=ITERATIONS {
        let s = trainer.train_iteration(&mut env).unwrap();
        if it.is_multiple_of(10) {
            curve.push((s.global_step, s.race.clone()));
        }
    }
    let after = evaluate(trainer.policy(), trainer.device(), &mut eval_env(), episodes, 5, true).unwrap();
    let (b, a) = (mean_progress(&before.metric_means), mean_progress(&after.metric_means));
    println!(
        "random policy {random:.1} %, untrained (argmax) {b:.1} %, trained {a:.1} % after {} steps",
        ITERATIONS * 512
    );
    for (step, race) in &curve {
        println!("  {step}: {race:?}");
    }
    assert!(
        a > 2.0 * random && a > random + THRESHOLD_ABOVE_RANDOM,
        "trained {a:.1} % vs random {random:.1} %"
    );
}

/// 80 iterations × 512 steps = 40 960 env steps (about 30 s on 2 cores). Measured on the
/// development machine, evaluation mean progress over the same 16 episodes: random policy
/// 10.2 %, untrained argmax policy 11.4 %; trained with the default precision (`auto`, bf16
/// on that CPU) 100.0 % for seeds 1 (the test's) and 2 — every evaluation episode a lap;
/// trained in fp32, 30.5 % and 35.5 %. After only 40 iterations (fp32) it was 29.5 %, 6.5 %
/// and 51.1 % for seeds 1–3: learning is still noisy this early, hence the budget and a
/// threshold far below what the runs reached. `RACER_LEARN_SEED` re-measures.
const ITERATIONS: u64 = 80;
const THRESHOLD_ABOVE_RANDOM: f64 = 10.0;
