//! Reward parameters computed by the environment for known poses and drives.

use racer_sim::config::{EnvConfig, Sensor};
use racer_sim::geometry::Pose;
use racer_sim::EpisodeStatus;
use racer_sim::PurePursuit;
use racer_sim::{EnvShared, RacerEnv};

fn env(track: &str, reverse: bool, start: f64) -> RacerEnv {
    let cfg = EnvConfig {
        world_name: track.into(),
        reverse_dir: reverse,
        start_position: start,
        sensor: vec![Sensor::Lidar],
        ..EnvConfig::default()
    }
    .for_evaluation();
    RacerEnv::new(EnvShared::new(&cfg).unwrap(), 0, 0, 1)
}

#[test]
fn off_track_exactly_when_no_wheel_is_on_the_road() {
    let mut e = env("reInvent2019_wide", false, 0.0);
    // The start straight runs along +x at y ≈ 1.062 with the road 1.0668 m wide: the outer
    // border is at y ≈ 0.528. Wheels sit 0.08 m either side of the car's axis.
    let on = e.probe(Pose::new(3.0, 1.062, 0.0)).clone();
    assert!(on.all_wheels_on_track && !on.is_offtrack);
    // Axis 0.05 m outside the outer border: the left wheels (y + 0.08) are still on the road.
    let straddle = e.probe(Pose::new(3.0, 0.528 - 0.05, 0.0)).clone();
    assert!(!straddle.all_wheels_on_track && !straddle.is_offtrack);
    // Axis 0.1 m outside: all four wheels off.
    let off = e.probe(Pose::new(3.0, 0.528 - 0.1, 0.0)).clone();
    assert!(!off.all_wheels_on_track && off.is_offtrack);
    // Heading is reported in degrees, model point 0.14 m ahead.
    let p = e.probe(Pose::new(3.0, 1.062, 90f64.to_radians())).clone();
    assert!((p.heading - 90.0).abs() < 1e-9);
    assert!((p.x - 3.0).abs() < 1e-9 && (p.y - 1.202).abs() < 1e-9);
    assert_eq!(p.steps, 1.0);
}

#[test]
fn progress_crosses_the_finish_line_in_both_directions() {
    // Start half a lap from waypoint 0, so the lap crosses the file's finish line mid-way.
    for reverse in [false, true] {
        let mut e = env("reInvent2019_track", reverse, 0.5);
        let spec = e.shared().obs_spec().clone();
        let mut f = vec![0.0; spec.f32_len];
        let mut u = vec![0; spec.u8_len];
        e.reset(&mut f, &mut u);
        let driver = PurePursuit::new(1.0);
        let mut prev = e.params().progress;
        assert!(prev > 0.0 && prev < 2.0, "prepare-step progress {prev}");
        let mut wrapped_waypoints = false;
        for _ in 0..5000 {
            let cmd = driver.command(e.car(), e.shared().car_params(), e.track().center());
            let out = e.step(cmd, &mut f, &mut u).unwrap();
            let p = e.params();
            assert!(p.progress >= prev - 1e-9, "progress fell from {prev} to {}", p.progress);
            assert_eq!(p.is_reversed, reverse);
            if p.closest_waypoints[0] == 0 {
                wrapped_waypoints = true;
            }
            prev = p.progress;
            if out.status.is_done() {
                assert_eq!(out.status, EpisodeStatus::LapComplete);
                break;
            }
        }
        assert_eq!(prev, 100.0);
        assert!(wrapped_waypoints, "the lap passes waypoint 0");
    }
}

#[test]
fn driving_backwards_is_reversed() {
    // An env driving the reversed direction whose car follows the forward centreline (so it
    // turns round and drives against the direction of travel): progress falls every step,
    // and after 15 in a row the episode terminates as reversed.
    let mut r = env("reInvent2019_wide", true, 0.3);
    let spec = r.shared().obs_spec().clone();
    let mut f = vec![0.0; spec.f32_len];
    let mut u = vec![0; spec.u8_len];
    r.reset(&mut f, &mut u);
    let fwd = racer_sim::track::Track::builtin("reInvent2019_wide", Default::default()).unwrap();
    let driver = PurePursuit::new(0.6);
    let mut status = EpisodeStatus::InProgress;
    let mut steps = 0;
    for _ in 0..200 {
        let cmd = driver.command(r.car(), r.shared().car_params(), fwd.center());
        status = r.step(cmd, &mut f, &mut u).unwrap().status;
        steps += 1;
        if status.is_done() {
            break;
        }
    }
    assert_eq!(status, EpisodeStatus::Reversed);
    assert!((15..120).contains(&steps), "{steps}");
}
