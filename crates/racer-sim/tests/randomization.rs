//! Per-episode domain randomisation (`[randomization]`): off by default and then bit-for-bit
//! the simulator it was before; each option changes what it should and nothing else; the
//! same seed gives the same randomised episodes; bad values are errors naming the key.

use racer_sim::car::CarModel;
use racer_sim::config::{EnvConfig, RaceType, Sensor};
use racer_sim::vec_env::VecEnv;
use racer_sim::vector::{Actions, VectorEnv};
use rand::{Rng, SeedableRng};

/// FNV-1a over bytes: a fingerprint of a run's observations.
fn fnv(hash: &mut u64, bytes: &[u8]) {
    for &b in bytes {
        *hash ^= b as u64;
        *hash = hash.wrapping_mul(0x100_0000_01b3);
    }
}

/// Random discrete driving of 4 envs for `steps` steps: a fingerprint of every image, LiDAR
/// reading and reward, and the number of finished episodes.
fn fingerprint(cfg: &EnvConfig, threads: usize, steps: usize) -> (u64, usize) {
    let mut env = VecEnv::new(cfg, 4, 42, Some(threads)).unwrap();
    env.reset(42);
    let mut rng = rand_pcg::Pcg64::seed_from_u64(5);
    let mut hash = 0xcbf2_9ce4_8422_2325u64;
    let mut episodes = 0;
    for _ in 0..steps {
        let actions: Vec<i64> = (0..4).map(|_| rng.gen_range(0..5)).collect();
        let b = env.step(Actions::Discrete(&actions)).unwrap();
        fnv(&mut hash, &b.obs.u8_data);
        for v in &b.obs.f32_data {
            fnv(&mut hash, &v.to_le_bytes());
        }
        for r in &b.rewards {
            fnv(&mut hash, &r.to_le_bytes());
        }
        episodes += b.finished.len();
    }
    (hash, episodes)
}

/// Bots, obstacles and LiDAR noise: every RNG consumer the simulator had before
/// `[randomization]` existed.
fn busy_config() -> EnvConfig {
    let mut cfg = EnvConfig::default().with_race_type(RaceType::HeadToBot);
    cfg.number_of_obstacles = 3;
    cfg.lidar.noise_std = 0.01;
    cfg
}

#[test]
fn observations_are_frozen() {
    // Recorded before `[randomization]` was added: the default simulator must produce the
    // same observations, bit for bit.
    let (hash, episodes) = fingerprint(&busy_config(), 1, 150);
    println!("hash {hash:#018x}, {episodes} episodes");
    assert!(episodes > 0, "random driving must end some episodes");
    assert_eq!(hash, 0x4942_1776_36f5_59d3);
    // The RGB camera, the sector LiDAR and the dynamic car.
    let mut rgb = busy_config();
    rgb.sensor = vec![Sensor::FrontFacingCamera, Sensor::SectorLidar];
    rgb.car.model = CarModel::Dynamic;
    let (hash, episodes) = fingerprint(&rgb, 2, 150);
    println!("hash {hash:#018x}, {episodes} episodes");
    assert!(episodes > 0, "random driving must end some episodes");
    assert_eq!(hash, 0x69f7_7d9c_aa80_9b5a);
}
