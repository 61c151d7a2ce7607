//! The DeepRacer car: dimensions and a kinematic bicycle with first-order actuator lag.
//!
//! The simapp drives the car through Gazebo joint controllers (facts §3.1): the same steering
//! angle on both front hinges (no Ackermann geometry) and one wheel speed for all four
//! wheels. With the v6 "kinematics" controllers the joints follow their commands almost at
//! once, so a kinematic bicycle is the faithful fast model. The first-order lags below
//! stand in for the controller transient of the older effort controllers; set a time
//! constant to 0 to get the instant v6 behaviour.

use crate::geometry::{OrientedRect, Pose, Vec2};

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
    /// Integration sub-steps per control step. Default 4.
    pub substeps: u32,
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
        }
    }
}

impl CarParams {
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
        Ok(())
    }
}

/// The car's dynamic state. `pose` is base_link in the world frame.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CarState {
    pub pose: Pose,
    /// Actual speed of the rear axle (m/s).
    pub speed: f64,
    /// Actual steering angle (radians, positive = left).
    pub steering: f64,
}

impl CarState {
    /// At rest at `pose`.
    pub fn at_rest(pose: Pose) -> Self {
        CarState {
            pose,
            speed: 0.0,
            steering: 0.0,
        }
    }

    /// Advances `dt` seconds towards the commanded steering (radians) and speed (m/s),
    /// which must already be clipped to the car's limits.
    pub fn advance(&mut self, params: &CarParams, steering_cmd: f64, speed_cmd: f64, dt: f64) {
        let n = params.substeps.max(1);
        let h = dt / n as f64;
        let blend = |tau: f64| if tau > 0.0 { 1.0 - (-h / tau).exp() } else { 1.0 };
        let a_speed = blend(params.speed_time_constant);
        let a_steer = blend(params.steering_time_constant);
        let wheelbase = params.wheelbase();
        let rear_x = params.rear_axle_x;
        for _ in 0..n {
            self.speed += (speed_cmd - self.speed) * a_speed;
            self.steering += (steering_cmd - self.steering) * a_steer;
            // Exact arc of the rear axle for this sub-step (constant speed and curvature).
            let yaw0 = self.pose.yaw;
            let rear0 = self.pose.to_world(Vec2::new(rear_x, 0.0));
            let kappa = self.steering.tan() / wheelbase;
            let ds = self.speed * h;
            let dyaw = kappa * ds;
            let rear1 = if dyaw.abs() < 1e-9 {
                rear0 + Vec2::from_angle(yaw0 + 0.5 * dyaw) * ds
            } else {
                let yaw1 = yaw0 + dyaw;
                rear0 + Vec2::new(yaw1.sin() - yaw0.sin(), yaw0.cos() - yaw1.cos()) * (1.0 / kappa)
            };
            let yaw1 = crate::geometry::wrap_angle(yaw0 + dyaw);
            self.pose = Pose {
                pos: rear1 - Vec2::from_angle(yaw1) * rear_x,
                yaw: yaw1,
            };
        }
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
}
