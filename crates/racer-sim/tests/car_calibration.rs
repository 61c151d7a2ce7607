//! The dynamic car against the simapp's own car (issue 28, item 1): speed from rest and
//! between speeds, and the path curvature in held corners, compared with the reference
//! reduced from public sim-traces (`tests/data/simapp_car_reference.csv`, sources in its
//! header). The car is driven through a one-env [`VecEnv`] with scripted commands, as
//! `racer drive` does, and measured the way the reference was: distance between
//! consecutive steps' positions × 15, and yaw change per metre.
//!
//! With the parameters before the calibration (μ 0.5, a 0.1 s speed lag, no locked-drive
//! moment) the from-rest, the speed-change and the corner checks all fail.

use racer_sim::car::{CarModel, CarState, Command};
use racer_sim::config::{EnvConfig, Sensor};
use racer_sim::geometry::Pose;
use racer_sim::EnvShared;
use racer_sim::EpisodeStatus;
use racer_sim::VecEnv;
use racer_sim::{drive_episode, PurePursuit};
use racer_sim::{Actions, VectorEnv};

#[path = "common/simapp_car.rs"]
mod simapp_car;
use simapp_car::{corner_ratio, reference, STEP};

fn dynamic_config() -> EnvConfig {
    let mut cfg = EnvConfig {
        world_name: "reInvent2019_wide".into(),
        sensor: vec![Sensor::Lidar],
        ..EnvConfig::default()
    }
    .for_evaluation();
    cfg.car.model = CarModel::Dynamic;
    cfg
}

/// Per-step speeds (distance × 15) of env 0 driven from its start at `speed` straight for
/// `steps` steps. Panics if the episode ends on the way (the start straight is long enough).
fn speeds_from_rest(cfg: &EnvConfig, speed: f64, steps: usize) -> Vec<f64> {
    let mut env = VecEnv::from_shared(EnvShared::new(cfg).unwrap(), 1, 0, Some(1));
    env.reset(3);
    let cmd = [Command {
        steering_angle_deg: 0.0,
        speed,
    }];
    let mut out = Vec::new();
    for k in 0..steps {
        let before = env.envs()[0].car().pose.pos;
        let batch = env.step(Actions::Commands(&cmd)).unwrap();
        assert!(!batch.terminated[0] && !batch.truncated[0], "episode ended at step {k}");
        out.push(env.envs()[0].car().pose.pos.dist(before) / STEP);
    }
    out
}

/// The first step (1-based) whose speed is within 5 % of `target`.
fn steps_to_reach(speeds: &[f64], target: f64) -> Option<usize> {
    speeds.iter().position(|&v| v >= 0.95 * target).map(|k| k + 1)
}

/// The dynamic car's parameters before the calibration: the URDF's μ 0.5, the kinematic
/// car's 0.1 s speed lag, an open differential.
fn old_config() -> EnvConfig {
    let mut cfg = dynamic_config();
    cfg.car.friction = 0.5;
    cfg.car.speed_time_constant = Some(0.1);
    cfg.car.drive_slip_stiffness = 0.0;
    cfg
}

/// From rest to 2.5 m/s against the simapp trace: the step it is reached (±1 step, 67 ms:
/// the reference is one trace whose per-step speeds scatter ±0.3 m/s about the command) and
/// the mean acceleration over steps 1..=5 (±20 %).
fn check_from_rest(cfg: &EnvConfig) -> Result<String, String> {
    let simapp: Vec<f64> = reference()
        .iter()
        .filter(|r| r.kind == "rest")
        .map(|r| r.speed)
        .collect();
    let simapp_steps = steps_to_reach(&simapp, 2.5).ok_or("the reference never reaches 2.5")?;
    let racer = speeds_from_rest(cfg, 2.5, simapp.len());
    let steps = steps_to_reach(&racer, 2.5).unwrap_or(usize::MAX);
    let accel = |v: &[f64]| (v[4] - v[0]) / (4.0 * STEP);
    let (a_racer, a_simapp) = (accel(&racer), accel(&simapp));
    let what = format!(
        "2.5 m/s in {steps} steps (simapp {simapp_steps}), ramp {a_racer:.2} m/s² (simapp {a_simapp:.2}); \
         racer {racer:.2?}, simapp {simapp:.2?}"
    );
    if steps.abs_diff(simapp_steps) <= 1 && (a_racer / a_simapp - 1.0).abs() < 0.2 {
        Ok(what)
    } else {
        Err(what)
    }
}

/// Settled at 1.5 m/s, then told 2.5: the step it is within 5 % of 2.5 against the mean of
/// the simapp's 6 such events (±1 step).
fn check_speed_change(cfg: &EnvConfig) -> Result<String, String> {
    let simapp: Vec<f64> = reference()
        .iter()
        .filter(|r| r.kind == "change" && r.from == 1.5 && r.to == 2.5 && r.step >= 0)
        .map(|r| r.speed)
        .collect();
    let p = cfg.car_params();
    let mut c = CarState::at_rest(Pose::default());
    for _ in 0..30 {
        c.advance(&p, 0.0, 1.5, STEP);
    }
    let mut racer = Vec::new();
    for _ in 0..simapp.len() {
        let before = c.pose.pos;
        c.advance(&p, 0.0, 2.5, STEP);
        racer.push(c.pose.pos.dist(before) / STEP);
    }
    let s = steps_to_reach(&simapp, 2.5).ok_or("the reference never reaches 2.5")?;
    let r = steps_to_reach(&racer, 2.5).unwrap_or(usize::MAX);
    let what = format!("1.5 -> 2.5 m/s in {r} steps (simapp {s}); racer {racer:.2?}, simapp {simapp:.2?}");
    if s.abs_diff(r) <= 1 {
        Ok(what)
    } else {
        Err(what)
    }
}

/// Held corners: the path curvature over the kinematic one against the simapp's medians
/// (0.48-0.55), ±0.06 (their spread between speeds is 0.07).
fn check_corners(cfg: &EnvConfig) -> Result<String, String> {
    let p = cfg.car_params();
    let mut report = Vec::new();
    let mut ok = true;
    for row in reference().into_iter().filter(|r| r.kind == "corner") {
        let (ratio, speed) = corner_ratio(&p, row.from, row.to);
        ok &= (ratio - row.ratio).abs() < 0.06 && (speed - row.to).abs() < 0.05;
        report.push(format!(
            "{}° at {} m/s: racer {ratio:.3} (at {speed:.2} m/s), simapp {:.3} (at {:.2} m/s)",
            row.from, row.to, row.ratio, row.speed
        ));
    }
    ok &= report.len() == 3;
    let what = report.join("; ");
    if ok {
        Ok(what)
    } else {
        Err(what)
    }
}

#[test]
fn the_calibrated_dynamic_car_matches_the_simapp() {
    for check in [check_from_rest, check_speed_change, check_corners] {
        let what = check(&dynamic_config()).unwrap_or_else(|e| panic!("{e}"));
        println!("{what}");
    }
    // 1 and 4 m/s from rest: the grip-limited ramp reaches them in 3 and 8 steps (the
    // simapp traces hold no other clean start to compare with).
    let cfg = dynamic_config();
    assert_eq!(steps_to_reach(&speeds_from_rest(&cfg, 1.0, 10), 1.0), Some(3));
    assert_eq!(steps_to_reach(&speeds_from_rest(&cfg, 4.0, 12), 4.0), Some(8));
    // After the ramp the car holds the command (the simapp's scatter, ±0.6 m/s, is noise).
    let racer = speeds_from_rest(&cfg, 2.5, 10);
    assert!(racer[6..].iter().all(|v| (v - 2.5).abs() < 0.02), "{racer:?}");
}

#[test]
fn the_old_dynamic_car_fails_every_check() {
    // So that the checks above do test the calibration.
    let old = old_config();
    for check in [check_from_rest, check_speed_change, check_corners] {
        let e = check(&old).expect_err("the old parameters passed");
        println!("old: {e}");
    }
}

#[test]
fn pure_pursuit_on_reinvent_base_with_the_dynamic_car() {
    // The calibrated car turns on twice the kinematic radius, as the simapp's does; pure
    // pursuit steers for the kinematic radius and so runs wide. It laps at 1.5 m/s; at
    // 2.5 m/s it leaves the track in the first hairpin (as it did before, after 37 steps).
    let mut cfg = dynamic_config();
    cfg.world_name = "reinvent_base".into();
    let mut env = VecEnv::from_shared(EnvShared::new(&cfg).unwrap(), 1, 0, Some(1));
    let end = drive_episode(&mut env, &PurePursuit::new(1.5), 0, 3000, &mut ()).unwrap();
    assert_eq!(end.status, EpisodeStatus::LapComplete, "{end:?}");
    let fast = drive_episode(&mut env, &PurePursuit::new(2.5), 0, 3000, &mut ()).unwrap();
    println!("reinvent_base, dynamic car: 1.5 m/s {end:?}; 2.5 m/s {fast:?}");
    assert_eq!(fast.status, EpisodeStatus::OffTrack, "{fast:?}");
    assert!(fast.progress < 50.0, "{fast:?}");
}
