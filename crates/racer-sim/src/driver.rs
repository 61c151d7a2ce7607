//! A scripted driver: pure pursuit along the centreline, switching to the lane away from
//! the next object when one is close ahead. It is the baseline that proves the simulator
//! can be driven (laps on every track, obstacle avoidance) and the engine of `racer drive`.
//! [`fastest_lapping_speed`] measures how fast a car model lets it lap a track.

use crate::action::Command;
use crate::car::{CarParams, CarState};
use crate::env::{EnvShared, RacerEnv, RewardFailure};
use crate::episode::EpisodeStatus;
use crate::geometry::{wrap_angle, Vec2};
use crate::objects::World;
use crate::track::{Track, TrackLine};
use std::sync::Arc;

/// Pure pursuit with a fixed look-ahead and speed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PurePursuit {
    /// Look-ahead distance along the path, m.
    pub lookahead: f64,
    /// Commanded speed, m/s.
    pub speed: f64,
    /// Switch to the lane opposite an object this far ahead (m of centreline); 0 = never.
    pub avoid_distance: f64,
    /// Keep avoiding until the object is this far behind the car (m).
    pub clear_distance: f64,
}

impl PurePursuit {
    /// Look-ahead grows with speed (about 0.25 s of travel, at least 0.35 m).
    pub fn new(speed: f64) -> Self {
        PurePursuit {
            lookahead: (0.35_f64).max(0.25 * speed + 0.2),
            speed,
            avoid_distance: 1.6,
            clear_distance: 0.45,
        }
    }

    /// The path to follow now: the centreline, or the lane away from the nearest object
    /// in the avoidance window.
    pub fn choose_line<'t>(&self, track: &'t Track, world: &World, car_s: f64) -> &'t TrackLine {
        if self.avoid_distance <= 0.0 {
            return track.center();
        }
        let len = track.length();
        let mut best: Option<(f64, crate::objects::Lane)> = None;
        for (s, lane) in world.arc_positions().iter().zip(world.lanes()) {
            let d = crate::track::wrap_arc(s - car_s, len);
            if d > -self.clear_distance && d < self.avoid_distance && best.is_none_or(|(b, _)| d.abs() < b.abs()) {
                best = Some((d, *lane));
            }
        }
        match best {
            Some((_, crate::objects::Lane::Inner)) => track.outer_lane(),
            Some((_, crate::objects::Lane::Outer)) => track.inner_lane(),
            None => track.center(),
        }
    }

    /// The steering and speed command that steers the rear axle towards the point
    /// `lookahead` metres ahead on `line`.
    pub fn command(&self, car: &CarState, params: &CarParams, line: &TrackLine) -> Command {
        let rear = car.pose.to_world(Vec2::new(params.rear_axle_x, 0.0));
        let s = line.project(rear).s;
        let target = line.point_at(s + self.lookahead);
        let to = target - rear;
        let alpha = wrap_angle(to.angle() - car.pose.yaw);
        let ld = to.norm().max(1e-6);
        let delta = (2.0 * params.wheelbase() * alpha.sin() / ld).atan();
        Command {
            steering_angle_deg: delta.to_degrees(),
            speed: self.speed,
        }
    }
}

/// How one scripted episode ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpisodeEnd {
    pub status: EpisodeStatus,
    /// Progress (%) at the end.
    pub progress: f64,
    /// Simulated seconds since the reset (the lap time when `status` is `LapComplete`).
    pub time: f64,
}

/// Resets `env` and drives one episode with `driver` (avoiding objects), for at most
/// `max_steps` steps. Fails only when a user reward function does.
pub fn drive_episode(env: &mut RacerEnv, driver: &PurePursuit, max_steps: usize) -> Result<EpisodeEnd, RewardFailure> {
    let spec = env.shared().obs_spec().clone();
    let mut f = vec![0.0; spec.f32_len];
    let mut u = vec![0; spec.u8_len];
    env.reset(&mut f, &mut u);
    let mut status = env.status();
    for _ in 0..max_steps {
        let car_s = env.track().center().project(env.car().pose.pos).s;
        let line = driver.choose_line(env.track(), env.world(), car_s);
        let cmd = driver.command(env.car(), env.shared().car_params(), line);
        status = env.step(cmd, &mut f, &mut u)?.status;
        if status.is_done() {
            break;
        }
    }
    Ok(EpisodeEnd {
        status,
        progress: env.params().progress,
        time: env.sim_time(),
    })
}

/// The fastest of `speeds` (ascending, m/s) at which [`PurePursuit::new`] at that constant
/// speed completes a lap from the config's start, with the lap it drove: the speeds are
/// tried upwards and the search stops at the first that fails (off track, crash, too slow),
/// so every slower speed in the list laps too. `None` when the slowest fails.
///
/// Each try may take three times the centreline length at its speed before it counts as
/// failed. Use an evaluation config (`for_evaluation`) so that every try starts alike.
pub fn fastest_lapping_speed(
    shared: &Arc<EnvShared>,
    speeds: &[f64],
) -> Result<Option<(f64, EpisodeEnd)>, RewardFailure> {
    let mut env = RacerEnv::new(Arc::clone(shared), 0, 0, 1);
    let step = shared.config().step_seconds;
    let mut best = None;
    for &speed in speeds {
        let length = env.track().length();
        let max_steps = (3.0 * length / speed.max(0.01) / step).ceil() as usize + 15;
        let end = drive_episode(&mut env, &PurePursuit::new(speed), max_steps)?;
        if end.status != EpisodeStatus::LapComplete {
            break;
        }
        best = Some((speed, end));
    }
    Ok(best)
}
