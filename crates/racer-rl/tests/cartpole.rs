//! The paper's §4.2 smoke test: PPO with an MLP policy solves CartPole-v1 (mean return ≥ 475
//! over 20 deterministic evaluation episodes) within 100 000 env steps from a fixed seed.
//! Also: the Gaussian head learns a continuous task with a known optimum.

use racer_rl::envs::{CartPole, Target1D};
use racer_rl::policy::{PolicyConfig, Precision};
use racer_rl::{evaluate, DeviceChoice, PpoConfig, Trainer, TrainerConfig};
use racer_sim::VectorEnv;

/// rl-zoo's CartPole-v1 PPO hyperparameters (a test config, not the paper's defaults).
fn cartpole_config(seed: u64) -> TrainerConfig {
    TrainerConfig {
        ppo: PpoConfig {
            rollout_steps: 8 * 32,
            gamma: 0.98,
            gae_lambda: 0.8,
            epochs: 20,
            minibatch_size: 256,
            clip_range: 0.2,
            ent_coef: 0.0,
            learning_rate: 1e-3,
            anneal_lr: true,
            total_iterations: 100_000 / 256,
            target_kl: None,
            ..PpoConfig::default()
        },
        policy: PolicyConfig {
            mlp_hidden: vec![],
            head_hidden: vec![64, 64],
            ..PolicyConfig::default()
        },
        seed,
        device: DeviceChoice::Cpu,
    }
}

#[test]
fn ppo_solves_cartpole_v1_within_100k_steps() {
    // RACER_CARTPOLE_SEED checks other seeds by hand; the suite uses seed 1.
    let seed = std::env::var("RACER_CARTPOLE_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(1);
    solve_cartpole(cartpole_config(seed));
}

#[test]
fn bf16_mixed_precision_solves_cartpole_too() {
    let mut cfg = cartpole_config(1);
    cfg.policy.precision = Precision::Bf16;
    solve_cartpole(cfg);
}

fn solve_cartpole(cfg: TrainerConfig) {
    tch::set_num_threads(1);
    let mut env = CartPole::new(8);
    let mut trainer = Trainer::new(cfg.clone(), env.observation_spec(), env.action_spec()).unwrap();
    let start = std::time::Instant::now();
    let mut solved_at = None;
    let mut curve = Vec::new();
    while trainer.global_step() < 100_000 {
        let stats = trainer.train_iteration(&mut env).unwrap();
        if stats.iteration.is_multiple_of(20) || trainer.global_step() >= 100_000 {
            let mut eval_env = CartPole::new(4);
            let ev = evaluate(trainer.policy(), trainer.device(), &mut eval_env, 20, 12345, true).unwrap();
            curve.push((stats.global_step, stats.ep_rew_mean.unwrap_or(0.0), ev.mean_return));
            eprintln!(
                "step {:>6}  ep_rew_mean {:>6.1}  eval {:>6.1}  kl {:.4}  clip {:.3}  ev {:.3}  {:.1}s",
                stats.global_step,
                stats.ep_rew_mean.unwrap_or(f64::NAN),
                ev.mean_return,
                stats.mean.approx_kl,
                stats.mean.clip_fraction,
                stats.explained_variance,
                start.elapsed().as_secs_f64()
            );
            if ev.mean_return >= 475.0 && ev.episodes == 20 {
                solved_at = Some(stats.global_step);
                break;
            }
        }
    }
    eprintln!("curve (steps, ep_rew_mean, eval mean return): {curve:?}");
    let solved_at = solved_at.expect("PPO did not reach mean return ≥ 475 within 100 000 steps");
    assert!(solved_at <= 100_000);
}

#[test]
fn gaussian_head_learns_target1d() {
    tch::set_num_threads(1);
    let mut env = Target1D::new(16);
    let cfg = TrainerConfig {
        ppo: PpoConfig {
            rollout_steps: 256,
            epochs: 10,
            minibatch_size: 64,
            ent_coef: 0.0,
            learning_rate: 3e-3,
            target_kl: None,
            ..PpoConfig::default()
        },
        policy: PolicyConfig {
            mlp_hidden: vec![],
            head_hidden: vec![32],
            ..PolicyConfig::default()
        },
        seed: 3,
        device: DeviceChoice::Cpu,
    };
    let mut trainer = Trainer::new(cfg, env.observation_spec(), env.action_spec()).unwrap();
    let before = evaluate(trainer.policy(), trainer.device(), &mut Target1D::new(16), 200, 9, true).unwrap();
    let mut std = 0.0;
    for _ in 0..60 {
        std = trainer.train_iteration(&mut env).unwrap().std.unwrap();
    }
    let after = evaluate(trainer.policy(), trainer.device(), &mut Target1D::new(16), 200, 9, true).unwrap();
    eprintln!(
        "Target1D mean reward {:.4} → {:.4}, σ {std:.3}",
        before.mean_return, after.mean_return
    );
    assert!(
        after.mean_return > -0.02,
        "deterministic mean reward {}",
        after.mean_return
    );
    assert!(std < (-0.5f64).exp(), "σ should shrink from its initial e^−0.5");
}
