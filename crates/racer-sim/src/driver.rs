//! A scripted driver: pure pursuit along the centreline, switching to the lane away from
//! the next object when one is close ahead. It is the baseline that proves the simulator
//! can be driven (laps on every track, obstacle avoidance) and the engine of `racer drive`.

use crate::action::Command;
use crate::car::{CarParams, CarState};
use crate::geometry::{wrap_angle, Vec2};
use crate::objects::World;
use crate::track::{Track, TrackLine};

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
