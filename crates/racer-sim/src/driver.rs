//! A scripted driver: pure pursuit along the centreline, switching to the lane away from
//! the next object when one is close ahead. It is the baseline that proves the simulator
//! can be driven (laps on every track, obstacle avoidance) and the engine of `racer drive`.
//! [`fastest_lapping_speed`] measures how fast a car model lets it lap a track.
//!
//! It drives through the one episode runner ([`run_episodes`]) like a policy does: a
//! [`PursuitDriver`] reads each car's state from the [`VecEnv`] and sends
//! [`Actions::Commands`], degrees and m/s outside any action space.

use crate::car::{CarParams, CarState, Command};
use crate::env::{EnvShared, RacerEnv};
use crate::episode::EpisodeStatus;
use crate::episodes::{run_episodes, Driver, EpisodePlan, Observer, RunError};
use crate::geometry::{wrap_angle, Vec2};
use crate::objects::World;
use crate::track::{Track, TrackLine};
use crate::vec_env::VecEnv;
use crate::vector::{Actions, ObsBatch};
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

impl PurePursuit {
    /// The command for `env` as it stands: the line to follow (avoiding objects), then the
    /// steering towards its look-ahead point.
    pub fn command_for(&self, env: &RacerEnv) -> Command {
        let car_s = env.track().center().project(env.car().pose.pos).s;
        let line = self.choose_line(env.track(), env.world(), car_s);
        self.command(env.car(), env.shared().car_params(), line)
    }
}

/// Drives every env of a [`VecEnv`] with one [`PurePursuit`], for [`run_episodes`].
#[derive(Debug, Clone)]
pub struct PursuitDriver {
    pub pursuit: PurePursuit,
    commands: Vec<Command>,
}

impl PursuitDriver {
    pub fn new(pursuit: PurePursuit) -> Self {
        PursuitDriver {
            pursuit,
            commands: Vec::new(),
        }
    }
}

impl Driver<VecEnv> for PursuitDriver {
    fn act(&mut self, env: &VecEnv, _obs: &ObsBatch) -> Actions<'_> {
        self.commands.clear();
        self.commands
            .extend(env.envs().iter().map(|e| self.pursuit.command_for(e)));
        Actions::Commands(&self.commands)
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

impl EpisodeEnd {
    /// Where `env`'s episode stands now.
    pub fn of(env: &RacerEnv) -> Self {
        EpisodeEnd {
            status: env.status(),
            progress: env.params().progress,
            time: env.sim_time(),
        }
    }
}

/// Resets env 0 of `env` (a one-env vector; see [`VecEnv::from_shared`]) with `seed` and
/// drives one episode with `pursuit` for at most `max_steps` steps, `observer` seeing every
/// step. Returns how it ended, or where it stood after `max_steps`. Fails only when a user
/// reward function or the observer does.
pub fn drive_episode(
    env: &mut VecEnv,
    pursuit: &PurePursuit,
    seed: u64,
    max_steps: u64,
    observer: &mut dyn Observer<VecEnv>,
) -> Result<EpisodeEnd, RunError> {
    let plan = EpisodePlan {
        max_steps,
        ..EpisodePlan::new(1, seed)
    };
    run_episodes(env, &mut PursuitDriver::new(*pursuit), &plan, observer)?;
    // One episode owed by one env: the runner held the env at its end.
    Ok(EpisodeEnd::of(&env.envs()[0]))
}

/// The fastest of `speeds` (ascending, m/s) at which [`PurePursuit::new`] at that constant
/// speed completes a lap from the config's start, with the lap it drove: the speeds are
/// tried upwards and the search stops at the first that fails (off track, crash, too slow),
/// so every slower speed in the list laps too. `None` when the slowest fails.
///
/// Each try may take three times the centreline length at its speed before it counts as
/// failed. Use an evaluation config (`for_evaluation`) so that every try starts alike.
pub fn fastest_lapping_speed(shared: &Arc<EnvShared>, speeds: &[f64]) -> Result<Option<(f64, EpisodeEnd)>, RunError> {
    let mut env = VecEnv::from_shared(Arc::clone(shared), 1, 0, Some(1));
    let step = shared.config().step_seconds;
    let mut best = None;
    for &speed in speeds {
        let length = env.envs()[0].track().length();
        let max_steps = (3.0 * length / speed.max(0.01) / step).ceil() as u64 + 15;
        let end = drive_episode(&mut env, &PurePursuit::new(speed), 0, max_steps, &mut ())?;
        if end.status != EpisodeStatus::LapComplete {
            break;
        }
        best = Some((speed, end));
    }
    Ok(best)
}
