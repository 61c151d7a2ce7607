//! `racer bench-learn`: learner speed — forward latency, one PPO minibatch step with the
//! paper's network, one whole PPO iteration on the simulator — and achieved FLOP/s.

use anyhow::Context;
use racer_rl::bench::{bench_learner, paper_forward_flops, ppo_iteration_flops};
use racer_rl::policy::{ConvLayout, Precision};
use racer_rl::{DeviceChoice, PpoConfig, Trainer, TrainerConfig};
use racer_sim::config::EnvConfig;
use racer_sim::VecEnv;
use racer_sim::VectorEnv;
use std::time::Instant;

#[derive(clap::Args)]
pub struct BenchLearnArgs {
    /// auto, cpu or cuda.
    #[arg(long, default_value = "auto")]
    device: DeviceChoice,
    /// auto (the training default), fp32 or bf16 (mixed precision: fp32 master weights).
    #[arg(long, default_value = "auto", value_parser = parse_precision)]
    precision: Precision,
    /// Memory layout of the camera convolutions: channels_last (the default) or plain (NCHW,
    /// what racer ran before; for the before/after comparison in README).
    #[arg(long, default_value = "channels_last", value_parser = parse_layout)]
    conv_layout: ConvLayout,
    /// Repetitions per timing.
    #[arg(long, default_value_t = 5)]
    reps: usize,
    /// Envs for the batch-N forward and the full iteration.
    #[arg(long, default_value_t = 8)]
    envs: usize,
    /// Also time whole PPO iterations (2048 env steps on time trial + 4 epochs).
    #[arg(long, default_value_t = 2)]
    iterations: usize,
}

/// The paper's camera image (rows, columns) and discrete action count.
const H: usize = 120;
const W: usize = 160;
const ACTIONS: i64 = 5;

fn parse_precision(s: &str) -> Result<Precision, String> {
    match s {
        "auto" => Ok(Precision::Auto),
        "fp32" => Ok(Precision::Fp32),
        "bf16" => Ok(Precision::Bf16),
        _ => Err(format!("{s:?}: expected auto, fp32 or bf16")),
    }
}

fn parse_layout(s: &str) -> Result<ConvLayout, String> {
    match s {
        "channels_last" => Ok(ConvLayout::ChannelsLast),
        "plain" => Ok(ConvLayout::Plain),
        _ => Err(format!("{s:?}: expected channels_last or plain")),
    }
}

pub fn run(args: BenchLearnArgs) -> anyhow::Result<()> {
    let device = args.device.resolve()?;
    println!(
        "racer bench-learn: device {device:?}, precision {:?} (resolves to {:?}), conv layout {:?}, libtorch threads {}, {} reps",
        args.precision,
        args.precision.resolve(device, true),
        args.conv_layout,
        tch::get_num_threads(),
        args.reps
    );
    let policy = racer_rl::PolicyConfig {
        precision: args.precision,
        conv_layout: args.conv_layout,
        ..racer_rl::PolicyConfig::default()
    };
    // The timed iterations below run PPO's defaults (Table 3): the floor counts the same.
    let ppo = PpoConfig::default();
    let b = bench_learner(device, &policy, H, W, args.envs, ppo.minibatch_size, args.reps)?;
    let flops = paper_forward_flops(H as i64, W as i64, ACTIONS);
    println!();
    println!("| measurement | value |");
    println!("|---|---|");
    println!(
        "| forward FLOPs per sample (2×{H}×{W} + 64) | {:.2} MFLOP |",
        flops / 1e6
    );
    println!("| forward, batch 1 | {:.2} ms |", b.forward_batch1_ms);
    println!("| forward, batch {} | {:.2} ms |", b.batch_n, b.forward_batch_n_ms);
    println!(
        "| PPO minibatch step (fwd + bwd + clip + Adam), {} | {:.1} ms |",
        b.minibatch, b.train_step_ms
    );
    println!(
        "| achieved in the minibatch step (forward + backward FLOPs) | {:.1} GFLOP/s |",
        b.train_flops_per_s / 1e9
    );
    println!(
        "| libtorch 2048² fp32 matmul | {:.1} GFLOP/s |",
        b.matmul_flops_per_s / 1e9
    );
    // The floor: an iteration's FLOPs at the best rate libtorch's kernels reach here. No
    // implementation on these kernels, simulator free, gets below it.
    let it_flops = ppo_iteration_flops(H as i64, W as i64, ACTIONS, ppo.rollout_steps, ppo.epochs);
    println!(
        "| one PPO iteration's FLOPs ({} acting forwards + {} epochs of training) | {:.0} GFLOP |",
        ppo.rollout_steps,
        ppo.epochs,
        it_flops / 1e9
    );
    println!(
        "| that at the fp32 matmul rate: a floor on the iteration | {:.2} s |",
        it_flops / b.matmul_flops_per_s
    );
    if args.iterations == 0 {
        return Ok(());
    }
    let cfg = EnvConfig::default();
    let mut env = VecEnv::new(&cfg, args.envs, 1, None).context("building the time-trial env")?;
    env.reset(1);
    let mut trainer = Trainer::new(
        TrainerConfig {
            ppo: ppo.clone(),
            policy,
            seed: 1,
            device: args.device,
        },
        env.observation_spec(),
        env.action_spec(),
    )?;
    for i in 0..args.iterations {
        let t = Instant::now();
        let stats = trainer.train_iteration(&mut env)?;
        let scalars = stats.scalars();
        let get = |k: &str| scalars.iter().find(|(n, _)| n == k).map_or(f64::NAN, |(_, v)| *v);
        println!(
            "| PPO iteration {} ({} steps, {} envs, {} epochs × {} minibatches) | {:.2} s (rollout {:.2} s at {:.0} steps/s, update {:.2} s) |",
            i + 1,
            ppo.rollout_steps,
            args.envs,
            ppo.epochs,
            ppo.rollout_steps / ppo.minibatch_size,
            t.elapsed().as_secs_f64(),
            get("time/rollout_seconds"),
            get("time/fps"),
            get("time/update_seconds"),
        );
    }
    Ok(())
}
