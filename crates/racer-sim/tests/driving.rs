//! End-to-end driving: the scripted pure-pursuit driver must lap every project track in both
//! directions at 0.6 and 2 m/s, avoid obstacles by changing lanes, and crashes must be
//! reported as crashes.

use racer_sim::config::{EnvConfig, Sensor};
use racer_sim::scenario::RaceType;
use racer_sim::EpisodeStatus;
use racer_sim::VecEnv;
use racer_sim::{drive_episode, PurePursuit};
use racer_sim::{EnvShared, RacerEnv};

const TRACKS: [&str; 3] = ["reInvent2019_wide", "reInvent2019_track", "Vegas_track"];

fn eval_config(track: &str, reverse: bool) -> EnvConfig {
    EnvConfig {
        world_name: track.into(),
        reverse_dir: reverse,
        sensor: vec![Sensor::Lidar],
        ..EnvConfig::default()
    }
    .for_evaluation()
}

/// Drives one episode of env 0 from `reset(seed)` through the episode runner; returns the
/// final status, progress and lap time (sim seconds).
fn drive(env: &mut VecEnv, driver: &PurePursuit, seed: u64, max_steps: u64) -> (EpisodeStatus, f64, f64) {
    let end = drive_episode(env, driver, seed, max_steps, &mut ()).unwrap();
    (end.status, end.progress, end.time)
}

fn one_env(cfg: &EnvConfig) -> VecEnv {
    VecEnv::from_shared(EnvShared::new(cfg).unwrap(), 1, 0, Some(1))
}

#[test]
fn scripted_driver_laps_every_track_both_directions() {
    let mut report = Vec::new();
    for track in TRACKS {
        for reverse in [false, true] {
            for speed in [0.6, 2.0] {
                let mut env = one_env(&eval_config(track, reverse));
                let (status, progress, time) = drive(&mut env, &PurePursuit::new(speed), 7, 5000);
                report.push(format!(
                    "{track} reverse={reverse} {speed} m/s: {status:?} {progress:.1}% {time:.2} s"
                ));
                assert_eq!(status, EpisodeStatus::LapComplete, "{}", report.last().unwrap());
                assert_eq!(progress, 100.0);
                // A lap cannot be faster than the centreline length at the commanded speed
                // allows (minus the corner cuts pure pursuit takes: at most a few percent).
                let length = env.envs()[0].track().length();
                assert!(time > 0.9 * length / speed, "{}", report.last().unwrap());
                assert!(time < 1.3 * length / speed, "{}", report.last().unwrap());
            }
        }
    }
    println!("{}", report.join("\n"));
}

#[test]
fn driver_avoids_obstacles_by_changing_lanes() {
    for track in TRACKS {
        let cfg = EnvConfig {
            world_name: track.into(),
            sensor: vec![Sensor::Lidar],
            ..EnvConfig::default()
        }
        .with_race_type(RaceType::ObjectAvoidance)
        .for_evaluation();
        let mut env = one_env(&cfg);
        let mut completed = 0;
        let mut layouts = Vec::new();
        for seed in 11..15 {
            let (status, progress, _) = drive(&mut env, &PurePursuit::new(0.6), seed, 5000);
            assert!(
                status == EpisodeStatus::LapComplete,
                "{track}: {status:?} at {progress:.1}%"
            );
            completed += 1;
            let boxes = env.envs()[0].world().objects();
            assert_eq!(boxes.len(), 6);
            layouts.push(format!("{:?}", boxes.iter().map(|b| b.pose.pos).collect::<Vec<_>>()));
        }
        assert_eq!(completed, 4);
        // Every seed drew a new layout of 6 boxes.
        layouts.sort();
        layouts.dedup();
        assert_eq!(layouts.len(), 4, "{track}: repeated box layouts");
    }
}

#[test]
fn driving_into_a_box_or_a_bot_is_a_crash() {
    // The centreline passes within 0.07 m of every box's crash footprint edge: without
    // avoidance the car hits the first box.
    let cfg = EnvConfig {
        sensor: vec![Sensor::Lidar],
        ..EnvConfig::default()
    }
    .with_race_type(RaceType::ObjectAvoidance)
    .for_evaluation();
    let mut env = one_env(&cfg);
    let blind = PurePursuit {
        avoid_distance: 0.0,
        ..PurePursuit::new(0.6)
    };
    let (status, progress, _) = drive(&mut env, &blind, 3, 5000);
    assert_eq!(status, EpisodeStatus::Crashed, "progress {progress}");
    assert!(env.envs()[0].params().is_crashed);
    assert!(progress < 100.0);

    // Head-to-bot: bots drive at 0.2 m/s in their lane; following a lane at 1 m/s rear-ends one.
    let cfg = EnvConfig {
        sensor: vec![Sensor::Lidar],
        randomize_bot_car_locations: false,
        ..EnvConfig::default()
    }
    .with_race_type(RaceType::HeadToBot)
    .for_evaluation();
    let mut env = RacerEnv::new(EnvShared::new(&cfg).unwrap(), 3, 0, 1);
    let mut f = vec![0.0; env.shared().obs_spec().f32_len];
    let mut u = vec![];
    env.reset(&mut f, &mut u);
    let driver = PurePursuit::new(1.0);
    let mut status = EpisodeStatus::InProgress;
    for _ in 0..3000 {
        let line = env.track().inner_lane();
        let cmd = driver.command(env.car(), env.shared().car_params(), line);
        status = env.step(cmd, &mut f, &mut u).unwrap().status;
        if status.is_done() {
            break;
        }
    }
    assert_eq!(status, EpisodeStatus::Crashed);
}
