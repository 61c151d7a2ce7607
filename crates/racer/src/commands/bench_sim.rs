//! `racer bench-sim`: simulator throughput, in env steps per second.

use anyhow::Context;
use racer_python::PythonReward;
use racer_sim::config::{EnvConfig, Sensor};
use racer_sim::scenario::RaceType;
use racer_sim::EnvShared;
use racer_sim::VecEnv;
use racer_sim::{Actions, VectorEnv};
use rand::{Rng, SeedableRng};
use std::time::{Duration, Instant};

#[derive(clap::Args)]
pub struct BenchSimArgs {
    /// Seconds of stepping per scenario (after a short warm-up).
    #[arg(long, default_value_t = 3.0)]
    seconds: f64,
    /// Envs in the all-cores scenarios.
    #[arg(long, default_value_t = 8)]
    envs: usize,
    /// Threads in the all-cores scenarios (default: one per core).
    #[arg(long)]
    threads: Option<usize>,
}

struct Scenario {
    name: &'static str,
    cfg: EnvConfig,
    envs: usize,
    threads: Option<usize>,
    /// A Python reward function (source, label) instead of `cfg.reward_function`.
    python_reward: Option<(&'static str, &'static str)>,
}

/// The two console-style reward functions of `examples/rewards/`, built into the binary so
/// the benchmark runs from anywhere.
const FOLLOW_CENTER_LINE: &str = include_str!("../../../../examples/rewards/follow_center_line.py");
const WAYPOINT_HEADING: &str = include_str!("../../../../examples/rewards/waypoint_heading.py");

pub fn run(args: BenchSimArgs) -> anyhow::Result<()> {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let threads = args.threads.unwrap_or(cores);
    let tt = EnvConfig::default();
    let off = EnvConfig {
        sensor: vec![],
        ..EnvConfig::default()
    };
    let lidar_only = EnvConfig {
        sensor: vec![Sensor::Lidar],
        ..EnvConfig::default()
    };
    let scenarios = vec![
        Scenario {
            name: "(a) time trial, stereo + LiDAR, 1 env, 1 thread",
            cfg: tt.clone(),
            envs: 1,
            threads: Some(1),
            python_reward: None,
        },
        Scenario {
            name: "(b) time trial, stereo + LiDAR, all cores",
            cfg: tt.clone(),
            envs: args.envs,
            threads: Some(threads),
            python_reward: None,
        },
        Scenario {
            name: "(c) object avoidance (6 boxes), stereo + LiDAR, 1 thread",
            cfg: tt.clone().with_race_type(RaceType::ObjectAvoidance),
            envs: 1,
            threads: Some(1),
            python_reward: None,
        },
        Scenario {
            name: "(c) head-to-bot (3 bots), stereo + LiDAR, 1 thread",
            cfg: tt.clone().with_race_type(RaceType::HeadToBot),
            envs: 1,
            threads: Some(1),
            python_reward: None,
        },
        Scenario {
            name: "(c) head-to-bot (3 bots), stereo + LiDAR, all cores",
            cfg: tt.clone().with_race_type(RaceType::HeadToBot),
            envs: args.envs,
            threads: Some(threads),
            python_reward: None,
        },
        Scenario {
            name: "(d) time trial, sensors off, 1 env, 1 thread",
            cfg: off.clone(),
            envs: 1,
            threads: Some(1),
            python_reward: None,
        },
        Scenario {
            name: "(d) time trial, LiDAR only, 1 env, 1 thread",
            cfg: lidar_only,
            envs: 1,
            threads: Some(1),
            python_reward: None,
        },
        Scenario {
            name: "(d) head-to-bot, sensors off, 1 env, 1 thread",
            cfg: off.clone().with_race_type(RaceType::HeadToBot),
            envs: 1,
            threads: Some(1),
            python_reward: None,
        },
        Scenario {
            name: "(d) time trial, sensors off, all cores",
            cfg: off,
            envs: args.envs * 8,
            threads: Some(threads),
            python_reward: None,
        },
        Scenario {
            name: "(e) time trial, stereo + LiDAR, all cores, Python follow-centre-line reward",
            cfg: tt.clone(),
            envs: args.envs,
            threads: Some(threads),
            python_reward: Some((FOLLOW_CENTER_LINE, "follow_center_line.py")),
        },
        Scenario {
            name: "(e) time trial, stereo + LiDAR, all cores, Python waypoint-heading reward",
            cfg: tt.clone(),
            envs: args.envs,
            threads: Some(threads),
            python_reward: Some((WAYPOINT_HEADING, "waypoint_heading.py")),
        },
    ];
    println!(
        "racer bench-sim: {cores} cores, {:.1} s per scenario, random discrete actions (episodes end and auto-reset)",
        args.seconds
    );
    println!();
    println!("| scenario | envs | threads | env steps/s |");
    println!("|---|---|---|---|");
    for s in scenarios {
        let rate = measure(&s, args.seconds).with_context(|| format!("scenario {}", s.name))?;
        println!(
            "| {} | {} | {} | {:.0} |",
            s.name,
            s.envs,
            s.threads.unwrap_or(cores),
            rate
        );
    }
    Ok(())
}

fn measure(s: &Scenario, seconds: f64) -> anyhow::Result<f64> {
    let shared = match s.python_reward {
        None => EnvShared::with_provider(&s.cfg, racer_python::PYTHON_REWARDS)?,
        Some((source, label)) => {
            let limit = std::time::Duration::from_secs_f64(s.cfg.reward_time_limit);
            EnvShared::with_reward(&s.cfg, PythonReward::from_source(source, label, limit)?)?
        }
    };
    let mut env = VecEnv::from_shared(shared, s.envs, 1, s.threads);
    env.reset(1);
    let mut rng = rand_pcg::Pcg64::seed_from_u64(9);
    let n = env.num_envs();
    // Pre-drawn actions so the measurement is the simulator's, not the RNG's.
    let table: Vec<i64> = (0..4096 * n).map(|_| rng.gen_range(0..5)).collect();
    let mut k = 0;
    let mut step = |env: &mut VecEnv| -> anyhow::Result<()> {
        let a = &table[(k % 4096) * n..(k % 4096 + 1) * n];
        k += 1;
        env.step(Actions::Discrete(a))?;
        Ok(())
    };
    let warm = Instant::now();
    while warm.elapsed() < Duration::from_millis(300) {
        step(&mut env)?;
    }
    let start = Instant::now();
    let mut steps = 0u64;
    while start.elapsed().as_secs_f64() < seconds {
        for _ in 0..16 {
            step(&mut env)?;
        }
        steps += 16 * n as u64;
    }
    Ok(steps as f64 / start.elapsed().as_secs_f64())
}
