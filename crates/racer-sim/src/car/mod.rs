//! The DeepRacer car: dimensions, actuator lag, and two ways to move it.
//!
//! The simapp drives the car through Gazebo joint controllers (facts §3.1): the same steering
//! angle on both front hinges (no Ackermann geometry) and one wheel speed for all four
//! wheels. With the v6 "kinematics" controllers the joints follow their commands almost at
//! once, so a kinematic bicycle is a fast model of them — except in turns: with no
//! differential the simapp's car turns on about twice the kinematic radius (its
//! sim-traces, `tests/car_calibration.rs`), which only the dynamic model reproduces. The
//! first-order lags below stand in for the controller transient of the older effort
//! controllers; set a time constant to 0 to get the instant v6 behaviour.
//!
//! [`CarModel`] picks the motion model (`[car] model` in the config):
//! - [`kinematic`] (default): the rear axle never slides; the car turns on radius L/tan δ at
//!   any speed. Unchanged from earlier versions, bit for bit.
//! - [`dynamic`]: a single-track (bicycle) model with tyre slip and a friction limit, so a
//!   car that corners too fast slides wide. Its parameters are [`DynamicParams`].
//!
//! This file holds what both share: geometry, limits, the lag, the state and the dispatch.

pub mod dynamic;
pub mod kinematic;

pub use dynamic::DynamicParams;

use crate::geometry::{OrientedRect, Pose, Vec2};
use serde::{Deserialize, Serialize};

/// What the car is told to do this step, before the car's own limits are applied.
/// These are the values the reward parameters report as `steering_angle` and `speed`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Command {
    pub steering_angle_deg: f64,
    pub speed: f64,
}

/// How [`CarState::advance`] moves the car.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub enum CarModel {
    /// Kinematic bicycle: no slip (see [`kinematic`]).
    #[default]
    Kinematic,
    /// Single-track model with tyre slip and a grip limit (see [`dynamic`]).
    Dynamic,
}

impl CarModel {
    /// The names `[car] model` accepts.
    pub const NAMES: [&'static str; 2] = ["kinematic", "dynamic"];

    pub fn name(self) -> &'static str {
        match self {
            CarModel::Kinematic => "kinematic",
            CarModel::Dynamic => "dynamic",
        }
    }

    /// `[car] speed_time_constant` when the config does not set it (s).
    ///
    /// The kinematic car stands in for the whole drive train with a 0.1 s lag. The dynamic
    /// car's drive is friction-limited instead, like the simapp v6 car, whose wheel joints
    /// are set to the commanded speed at once (`racecar_control_kinematics.yaml`, velocity
    /// interface): its sim-traces ramp up at a nearly constant 7.7 m/s² and stop at the
    /// command. A lag on top of the grip limit made the dynamic car reach 2.5 m/s in 9
    /// steps instead of the simapp's 5, so it has none.
    pub fn default_speed_time_constant(self) -> f64 {
        match self {
            CarModel::Kinematic => CarParams::default().speed_time_constant,
            CarModel::Dynamic => 0.0,
        }
    }
}

impl TryFrom<String> for CarModel {
    type Error = String;
    fn try_from(s: String) -> Result<Self, String> {
        s.parse()
    }
}

impl From<CarModel> for String {
    fn from(m: CarModel) -> String {
        m.name().to_string()
    }
}

impl std::str::FromStr for CarModel {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "kinematic" => Ok(CarModel::Kinematic),
            "dynamic" => Ok(CarModel::Dynamic),
            _ => Err(format!(
                "unknown car model {s:?}; expected one of {}",
                CarModel::NAMES.map(|n| format!("{n:?}")).join(", ")
            )),
        }
    }
}

/// Car geometry and actuator response. Defaults are the simapp's URDF values (facts §3).
#[derive(Debug, Clone, PartialEq)]
pub struct CarParams {
    /// Rear axle x in base_link (m). URDF: −0.081663.
    pub rear_axle_x: f64,
    /// Front hinge x in base_link (m). URDF: +0.082311 (wheelbase 0.16397 m).
    pub front_axle_x: f64,
    /// Half of the rear wheel track (m). URDF: 0.08105.
    pub rear_half_track: f64,
    /// Half of the front wheel track (m). URDF: 0.079601.
    pub front_half_track: f64,
    /// Collision footprint length along x, centred on base_link (m). `BOT_CAR_DIMENSION`: 0.32352.
    pub footprint_length: f64,
    /// Collision footprint width (m). `BOT_CAR_DIMENSION`: 0.1961.
    pub footprint_width: f64,
    /// The reward "model point" ahead of base_link (m). `RELATIVE_POSITION_OF_FRONT_OF_CAR`: 0.14.
    pub model_point_x: f64,
    /// Steering command limit (degrees). simapp `MAX_ANGLE`: 30.
    pub max_steering_deg: f64,
    /// Speed command limits (m/s). simapp `MIN_SPEED`/`MAX_SPEED`: 0.1 / 4.0.
    pub min_speed: f64,
    pub max_speed: f64,
    /// Time constant of the speed response (s). Default 0.1: a 0.6 m/s command is 95 % reached
    /// in 0.3 s (about 5 steps), like a light car on a velocity PID. 0 = instant (v6).
    pub speed_time_constant: f64,
    /// Time constant of the steering response (s). Default 0.05 (a servo slews 30° in ~0.15 s).
    pub steering_time_constant: f64,
    /// Integration sub-steps per control step of the kinematic model. Default 4.
    pub substeps: u32,
    /// The motion model. Default [`CarModel::Kinematic`].
    pub model: CarModel,
    /// Mass, inertia and tyres of the dynamic model (unused by the kinematic one).
    pub dynamics: DynamicParams,
}

impl Default for CarParams {
    fn default() -> Self {
        CarParams {
            rear_axle_x: -0.081663,
            front_axle_x: 0.082311,
            rear_half_track: 0.08105,
            front_half_track: 0.079601,
            footprint_length: 0.32352,
            footprint_width: 0.1961,
            model_point_x: 0.14,
            max_steering_deg: 30.0,
            min_speed: 0.1,
            max_speed: 4.0,
            speed_time_constant: 0.1,
            steering_time_constant: 0.05,
            substeps: 4,
            model: CarModel::Kinematic,
            dynamics: DynamicParams::default(),
        }
    }
}

impl CarParams {
    /// The default car of `model`: the URDF geometry with that model's own speed lag
    /// ([`CarModel::default_speed_time_constant`]), as `[car] model = "…"` builds it when no
    /// other key is set. `CarParams { model, ..Default::default() }` keeps the kinematic lag.
    pub fn for_model(model: CarModel) -> CarParams {
        CarParams {
            model,
            speed_time_constant: model.default_speed_time_constant(),
            ..CarParams::default()
        }
    }

    /// Distance between the axles.
    pub fn wheelbase(&self) -> f64 {
        self.front_axle_x - self.rear_axle_x
    }

    /// Checks for values that cannot describe a car.
    pub fn validate(&self) -> Result<(), String> {
        if self.wheelbase().partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) {
            return Err(format!(
                "front_axle_x ({}) must be ahead of rear_axle_x ({})",
                self.front_axle_x, self.rear_axle_x
            ));
        }
        let positive = [
            ("footprint_length", self.footprint_length),
            ("footprint_width", self.footprint_width),
            ("max_steering_deg", self.max_steering_deg),
            ("max_speed", self.max_speed),
        ];
        for (name, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("{name} must be a positive number, got {v}"));
            }
        }
        if !(self.min_speed.is_finite() && self.min_speed >= 0.0 && self.min_speed <= self.max_speed) {
            return Err(format!(
                "min_speed must be in [0, max_speed = {}], got {}",
                self.max_speed, self.min_speed
            ));
        }
        for (name, v) in [
            ("speed_time_constant", self.speed_time_constant),
            ("steering_time_constant", self.steering_time_constant),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("{name} must be ≥ 0 seconds, got {v}"));
            }
        }
        if self.substeps == 0 || self.substeps > 1000 {
            return Err(format!("substeps must be in 1..=1000, got {}", self.substeps));
        }
        self.dynamics.validate(self.rear_axle_x, self.front_axle_x)
    }
}

/// The car's dynamic state. `pose` is base_link in the world frame.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CarState {
    pub pose: Pose,
    /// Actual speed of the rear axle along the car's heading (m/s). The kinematic car's rear
    /// axle never moves sideways, so this is its whole speed; the dynamic car's can also
    /// slide ([`CarState::lateral_velocity`]).
    pub speed: f64,
    /// Actual steering angle (radians, positive = left).
    pub steering: f64,
    /// Sideways velocity of the rear axle (m/s, positive = left, in the car's frame): how
    /// fast the rear tyres slide. Always 0 in the kinematic model.
    pub lateral_velocity: f64,
    /// Yaw rate (rad/s, positive = turning left). The kinematic model reports speed × tan δ / L.
    pub yaw_rate: f64,
}

impl CarState {
    /// At rest at `pose`.
    pub fn at_rest(pose: Pose) -> Self {
        CarState {
            pose,
            ..CarState::default()
        }
    }

    /// Advances `dt` seconds towards the commanded steering (radians) and speed (m/s),
    /// which must already be clipped to the car's limits, with the model `params.model`.
    pub fn advance(&mut self, params: &CarParams, steering_cmd: f64, speed_cmd: f64, dt: f64) {
        match params.model {
            CarModel::Kinematic => kinematic::advance(self, params, steering_cmd, speed_cmd, dt),
            CarModel::Dynamic => dynamic::advance(self, params, steering_cmd, speed_cmd, dt),
        }
    }

    /// Ground speed of the rear axle (m/s): `speed` and `lateral_velocity` together.
    pub fn ground_speed(&self) -> f64 {
        self.speed.hypot(self.lateral_velocity)
    }
}

/// The fraction of the way a first-order lag with time constant `tau` moves towards its
/// command in `h` seconds (1 when `tau` is 0: instant).
pub(crate) fn lag_blend(tau: f64, h: f64) -> f64 {
    if tau > 0.0 {
        1.0 - (-h / tau).exp()
    } else {
        1.0
    }
}

/// Where the car's points of interest are, for a given base_link pose.
impl CarParams {
    /// The reward "model point" (front of car).
    pub fn model_point(&self, pose: &Pose) -> Vec2 {
        pose.to_world(Vec2::new(self.model_point_x, 0.0))
    }

    /// Wheel centres: front-left, front-right, rear-left, rear-right.
    pub fn wheels(&self, pose: &Pose) -> [Vec2; 4] {
        [
            pose.to_world(Vec2::new(self.front_axle_x, self.front_half_track)),
            pose.to_world(Vec2::new(self.front_axle_x, -self.front_half_track)),
            pose.to_world(Vec2::new(self.rear_axle_x, self.rear_half_track)),
            pose.to_world(Vec2::new(self.rear_axle_x, -self.rear_half_track)),
        ]
    }

    /// The collision footprint.
    pub fn footprint(&self, pose: &Pose) -> OrientedRect {
        OrientedRect::new(*pose, self.footprint_length, self.footprint_width)
    }

    /// Clips a commanded steering angle (degrees) and speed to the limits; returns radians, m/s.
    pub fn clip_command(&self, steering_deg: f64, speed: f64) -> (f64, f64) {
        let s = steering_deg.clamp(-self.max_steering_deg, self.max_steering_deg);
        (s.to_radians(), speed.clamp(self.min_speed, self.max_speed))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    fn instant() -> CarParams {
        CarParams {
            speed_time_constant: 0.0,
            steering_time_constant: 0.0,
            ..CarParams::default()
        }
    }

    #[test]
    fn straight_line_distance() {
        let p = instant();
        let mut c = CarState::at_rest(Pose::new(0.0, 0.0, 0.3));
        for _ in 0..15 {
            c.advance(&p, 0.0, 0.6, 1.0 / 15.0);
        }
        let d = c.pose.pos.norm();
        assert!((d - 0.6).abs() < 1e-9, "{d}");
        assert!((c.pose.pos.angle() - 0.3).abs() < 1e-9);
    }

    #[test]
    fn turning_circle_radius_matches_bicycle() {
        // Rear axle circles with radius L / tan(delta); after a full circle it is back.
        let p = instant();
        let delta = 30f64.to_radians();
        let radius = p.wheelbase() / delta.tan();
        let speed = 0.6;
        let period = 2.0 * PI * radius / speed;
        let steps = 300;
        let mut c = CarState::at_rest(Pose::new(1.0, 2.0, 0.0));
        let rear0 = c.pose.to_world(Vec2::new(p.rear_axle_x, 0.0));
        for _ in 0..steps {
            c.advance(&p, delta, speed, period / steps as f64);
        }
        let rear1 = c.pose.to_world(Vec2::new(p.rear_axle_x, 0.0));
        assert!((rear1 - rear0).norm() < 1e-9);
        assert!(crate::geometry::wrap_angle(c.pose.yaw).abs() < 1e-9);
        // Turning left: after a quarter circle the car is north of where it started.
        let mut q = CarState::at_rest(Pose::new(0.0, 0.0, 0.0));
        for _ in 0..steps / 4 {
            q.advance(&p, delta, speed, period / steps as f64);
        }
        assert!(q.pose.pos.y > 0.25 && (q.pose.yaw - PI / 2.0).abs() < 1e-6);
    }

    #[test]
    fn first_order_lag_reaches_command() {
        let p = CarParams::default();
        let mut c = CarState::at_rest(Pose::default());
        c.advance(&p, 0.0, 0.6, 0.1);
        // After one time constant: 1 − e⁻¹ ≈ 63 %.
        assert!((c.speed / 0.6 - (1.0 - (-1.0f64).exp())).abs() < 1e-9, "{}", c.speed);
        for _ in 0..20 {
            c.advance(&p, 0.2, 0.6, 1.0 / 15.0);
        }
        assert!((c.speed - 0.6).abs() < 1e-4 && (c.steering - 0.2).abs() < 1e-4);
    }

    #[test]
    fn clip_and_wheels() {
        let p = CarParams::default();
        let (s, v) = p.clip_command(45.0, 9.0);
        assert!((s - 30f64.to_radians()).abs() < 1e-12 && v == 4.0);
        let (_, v) = p.clip_command(0.0, 0.0);
        assert_eq!(v, 0.1);
        let w = p.wheels(&Pose::new(0.0, 0.0, PI / 2.0));
        // Facing north: front-left wheel is at negative x (west), ahead in y.
        assert!(w[0].x < 0.0 && w[0].y > 0.08);
        assert!((p.model_point(&Pose::new(1.0, 1.0, 0.0)) - Vec2::new(1.14, 1.0)).norm() < 1e-12);
        assert!(p.validate().is_ok());
        let bad = CarParams {
            substeps: 0,
            ..CarParams::default()
        };
        assert!(bad.validate().unwrap_err().contains("substeps"));
    }

    /// Drives a fixed 300-step command sequence (steering past the lock both ways, speeds
    /// from below the minimum to the maximum) and returns the final state.
    pub(crate) fn fixed_drive(p: &CarParams) -> CarState {
        let mut c = CarState::at_rest(Pose::new(1.0, 2.0, 0.3));
        for k in 0..300 {
            let kf = k as f64;
            let (steer, speed) = p.clip_command(35.0 * (0.11 * kf).sin(), 0.05 + 2.5 * (1.0 + (0.07 * kf).cos()));
            c.advance(p, steer, speed, 1.0 / 15.0);
        }
        c
    }

    #[test]
    fn kinematic_trajectory_bits_are_frozen() {
        // Recorded with the kinematic model before the dynamic model was added: the default
        // car must move exactly as it did, bit for bit.
        let c = fixed_drive(&CarParams::default());
        let bits = [c.pose.pos.x, c.pose.pos.y, c.pose.yaw, c.speed, c.steering].map(f64::to_bits);
        assert_eq!(
            bits,
            [
                0x3fbefd44b0b47d2e,
                0x40035eec30803d32,
                0xbff701c000a62364,
                0x3ff7fd78e48654ec,
                0x3fe0c0c6b7efa99c
            ],
            "{c:?}"
        );
        assert_eq!(c.lateral_velocity, 0.0);
        assert!((c.yaw_rate - c.speed * c.steering.tan() / CarParams::default().wheelbase()).abs() < 1e-12);
        // The dynamic car on the same commands goes elsewhere.
        let d = fixed_drive(&CarParams {
            model: CarModel::Dynamic,
            ..CarParams::default()
        });
        assert!(d.pose.pos.dist(c.pose.pos) > 0.05, "{d:?}");
    }

    #[test]
    fn model_names() {
        for name in CarModel::NAMES {
            assert_eq!(name.parse::<CarModel>().unwrap().name(), name);
        }
        let e = "drift".parse::<CarModel>().unwrap_err();
        assert!(e.contains("drift") && e.contains("\"kinematic\", \"dynamic\""), "{e}");
        assert_eq!(CarModel::default(), CarModel::Kinematic);
    }
}
