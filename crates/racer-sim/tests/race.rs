//! League-format races (racer race): continuous laps, and the simapp's reset rules when
//! resets are allowed: off track → back where the car was, on the nearer lane, at rest,
//! after the penalty; a crash → 1 m behind the object, in the other lane.

use racer_sim::car::Command;
use racer_sim::config::{EnvConfig, Sensor};
use racer_sim::scenario::RaceType;
use racer_sim::EpisodeStatus;
use racer_sim::PurePursuit;
use racer_sim::{EnvShared, RacerEnv};

fn race_config(race: RaceType) -> EnvConfig {
    let mut cfg = EnvConfig {
        sensor: vec![Sensor::Lidar],
        ..EnvConfig::default()
    }
    .with_race_type(race)
    .for_evaluation();
    cfg.change_start_position = false;
    cfg.alternate_driving_direction = false;
    cfg
}

struct Race {
    env: RacerEnv,
    f: Vec<f32>,
    u: Vec<u8>,
}

impl Race {
    fn new(cfg: &EnvConfig, seed: u64) -> Race {
        let shared = EnvShared::new(cfg).unwrap();
        let spec = shared.obs_spec().clone();
        let mut r = Race {
            env: RacerEnv::new(shared, seed, 0, 1),
            f: vec![0.0; spec.f32_len],
            u: vec![0; spec.u8_len],
        };
        r.env.reset(&mut r.f, &mut r.u);
        r
    }
    fn step(&mut self, cmd: Command) -> EpisodeStatus {
        self.env.step(cmd, &mut self.f, &mut self.u).unwrap().status
    }
    fn pursue(&mut self, driver: &PurePursuit) -> EpisodeStatus {
        let cmd = driver.command_for(&self.env);
        self.step(cmd)
    }
}

#[test]
fn laps_run_on_without_a_stop_and_each_counts_from_the_line() {
    let mut r = Race::new(&race_config(RaceType::TimeTrial), 0);
    let driver = PurePursuit::new(1.0);
    let (mut laps, mut lap_start) = (Vec::new(), 0.0);
    for _ in 0..20_000 {
        let status = r.pursue(&driver);
        assert!(
            !matches!(status, EpisodeStatus::OffTrack | EpisodeStatus::Crashed),
            "{status:?}"
        );
        if status == EpisodeStatus::LapComplete {
            laps.push(r.env.sim_time() - lap_start);
            lap_start = r.env.sim_time();
            let speed = r.env.car().speed;
            r.env.race_next_lap();
            assert!(
                speed > 0.5 && r.env.car().speed == speed,
                "the car keeps its speed into the next lap"
            );
            if laps.len() == 3 {
                break;
            }
        }
    }
    assert_eq!(laps.len(), 3, "three laps");
    // The same line at the same speed: every lap takes the same time, to a step or two (a
    // lap ends on the step that crosses the line, so the next starts just past it).
    for l in &laps {
        assert!((l - laps[1]).abs() <= 2.0 / 15.0 + 1e-9, "{laps:?}");
    }
    // Progress restarts from the line after each lap.
    assert_eq!(r.pursue(&driver), EpisodeStatus::InProgress);
    let p = r.env.params().progress;
    assert!((0.0..5.0).contains(&p), "{p}");
}

#[test]
fn off_track_puts_the_car_back_where_it_was_after_the_penalty() {
    let mut r = Race::new(&race_config(RaceType::TimeTrial), 0);
    let driver = PurePursuit::new(0.8);
    for _ in 0..60 {
        r.pursue(&driver);
    }
    // Straight on at the next bend.
    let straight = Command {
        steering_angle_deg: 0.0,
        speed: 1.0,
    };
    let mut status = EpisodeStatus::InProgress;
    for _ in 0..500 {
        status = r.step(straight);
        if status.is_done() {
            break;
        }
    }
    assert_eq!(status, EpisodeStatus::OffTrack);
    let progress_before = r.env.params().progress;
    let t = r.env.sim_time();
    r.env.race_reset(5.0, &mut r.f, &mut r.u);
    let p = r.env.params().clone();
    assert_eq!(r.env.status(), EpisodeStatus::InProgress);
    assert!(p.all_wheels_on_track && !p.is_offtrack, "{p:?}");
    assert_eq!(r.env.car().speed, 0.0);
    assert!((r.env.sim_time() - (t + 5.0)).abs() < 1e-9);
    // Back on a lane (a quarter of the width from the centre line), near where it left.
    assert!((p.distance_from_center - 0.25 * p.track_width).abs() < 0.1, "{p:?}");
    assert!(
        (p.progress - progress_before).abs() < 3.0,
        "{} vs {progress_before}",
        p.progress
    );
    // Heading along the track: the driver takes it on from here without leaving the road.
    for _ in 0..200 {
        let s = r.pursue(&driver);
        assert!(!s.is_done() || s == EpisodeStatus::LapComplete, "{s:?}");
    }
    assert!(r.env.params().progress > p.progress + 5.0);
}

#[test]
fn a_crash_puts_the_car_behind_the_box_in_the_other_lane() {
    let mut cfg = race_config(RaceType::ObjectAvoidance);
    cfg.number_of_obstacles = 0;
    cfg.object_positions = vec![racer_sim::config::ObjectPosition::Text("0.1,1".into())];
    let mut r = Race::new(&cfg, 0);
    // Follow the centre line (which the box, in a lane, reaches into) until the crash.
    let centre = PurePursuit::new(0.6);
    let shared = r.env.shared().clone();
    let track = shared.track(false);
    let mut status = EpisodeStatus::InProgress;
    for _ in 0..2000 {
        let cmd = centre.command(r.env.car(), shared.car_params(), track.center());
        status = r.step(cmd);
        if status.is_done() {
            break;
        }
    }
    assert_eq!(status, EpisodeStatus::Crashed, "the centre line runs into the box");
    let boxed = r.env.world().objects()[0].pose.pos;
    let track_len = r.env.track().length();
    let box_s = r.env.track().center().project(boxed).s;
    let box_left = r.env.track().locate(boxed).is_left_of_center;
    r.env.race_reset(5.0, &mut r.f, &mut r.u);
    let p = r.env.params().clone();
    let car_s = r.env.track().center().project(r.env.car().pose.pos).s;
    let behind = (box_s - car_s).rem_euclid(track_len);
    assert!((behind - 1.0).abs() < 0.05, "{behind} m behind the box");
    assert_ne!(p.is_left_of_center, box_left, "the other lane");
    assert!(!p.is_crashed && p.all_wheels_on_track);
    // From there the car passes the box in its lane.
    let lane = if box_left {
        track.outer_lane()
    } else {
        track.inner_lane()
    };
    let mut statuses = Vec::new();
    for _ in 0..60 {
        let cmd = centre.command(r.env.car(), shared.car_params(), lane);
        statuses.push(r.step(cmd));
    }
    assert!(statuses.iter().all(|s| !s.is_done()), "{statuses:?}");
}
