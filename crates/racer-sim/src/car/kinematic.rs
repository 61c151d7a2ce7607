//! `model = "kinematic"` (the default): the rear axle rolls without slipping sideways and
//! the car turns with curvature tan(δ)/L. It cannot slide, whatever the speed.
//!
//! This is the simulator's original car model, moved here unchanged: the pose, speed and
//! steering it computes are bit-for-bit those of earlier versions (the test
//! `kinematic_trajectory_bits_are_frozen` in `car/mod.rs` holds it to that).

use super::{lag_blend, CarParams, CarState};
use crate::geometry::{Pose, Vec2};

/// Advances `car` `dt` seconds in `params.substeps` exact-arc sub-steps.
pub(super) fn advance(car: &mut CarState, params: &CarParams, steering_cmd: f64, speed_cmd: f64, dt: f64) {
    let n = params.substeps.max(1);
    let h = dt / n as f64;
    let a_speed = lag_blend(params.speed_time_constant, h);
    let a_steer = lag_blend(params.steering_time_constant, h);
    let wheelbase = params.wheelbase();
    let rear_x = params.rear_axle_x;
    for _ in 0..n {
        car.speed += (speed_cmd - car.speed) * a_speed;
        car.steering += (steering_cmd - car.steering) * a_steer;
        // Exact arc of the rear axle for this sub-step (constant speed and curvature).
        let yaw0 = car.pose.yaw;
        let rear0 = car.pose.to_world(Vec2::new(rear_x, 0.0));
        let kappa = car.steering.tan() / wheelbase;
        let ds = car.speed * h;
        let dyaw = kappa * ds;
        let rear1 = if dyaw.abs() < 1e-9 {
            rear0 + Vec2::from_angle(yaw0 + 0.5 * dyaw) * ds
        } else {
            let yaw1 = yaw0 + dyaw;
            rear0 + Vec2::new(yaw1.sin() - yaw0.sin(), yaw0.cos() - yaw1.cos()) * (1.0 / kappa)
        };
        let yaw1 = crate::geometry::wrap_angle(yaw0 + dyaw);
        car.pose = Pose {
            pos: rear1 - Vec2::from_angle(yaw1) * rear_x,
            yaw: yaw1,
        };
        // Reported only: the rear axle never slides, and the yaw rate is speed × curvature.
        car.lateral_velocity = 0.0;
        car.yaw_rate = kappa * car.speed;
    }
}
