//! The AWS DeepRacer reward-function input (`params`), with the simapp's exact semantics.
//!
//! One typed struct whose JSON form uses exactly the AWS key names, so a reward function
//! written for the console reads it unchanged. Sources: the AWS developer guide page
//! "deepracer-reward-function-input" and the simapp's `agent_ctrl/utils.py` (facts §2).

use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// The `params` dict passed to a DeepRacer reward function.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct RewardParams {
    /// Model point (0.14 m ahead of base_link), world frame, m.
    pub x: f64,
    pub y: f64,
    /// Yaw of the car, degrees in (−180, 180].
    pub heading: f64,
    /// Model point to the closest point of the centreline, m.
    pub distance_from_center: f64,
    pub is_left_of_center: bool,
    /// Local width between the borders, m.
    pub track_width: f64,
    /// Centreline length, m.
    pub track_length: f64,
    /// Centreline coordinates in the current direction, including the closing duplicate.
    pub waypoints: Arc<Vec<[f64; 2]>>,
    /// `[prev, next]` waypoint indices bracketing the model point's projection.
    pub closest_waypoints: [usize; 2],
    /// Percentage of the lap completed, ≤ 100 (the simapp's formula: `compute_progress`).
    pub progress: f64,
    /// Steps since reset; 1 on the prepare step. A float, as in the simapp.
    pub steps: f64,
    /// Commanded speed (m/s), not measured.
    pub speed: f64,
    /// Commanded steering (degrees, positive = left), not clipped.
    pub steering_angle: f64,
    pub all_wheels_on_track: bool,
    /// No wheel inside the road polygon.
    pub is_offtrack: bool,
    pub is_crashed: bool,
    /// The driving direction is the file's reversed (clockwise for the project tracks).
    pub is_reversed: bool,
    /// Centreline projection of the model point, m.
    pub projection_distance: f64,
    /// `[prev, next]` object indices around the agent along the centreline.
    pub closest_objects: [usize; 2],
    pub objects_location: Vec<[f64; 2]>,
    pub objects_left_of_center: Vec<bool>,
    /// Centreline projection of each object, m.
    pub objects_distance: Vec<f64>,
    pub objects_distance_from_center: Vec<f64>,
    /// `BOT_CAR_SPEED` for every object when bots are present, else 0.
    pub objects_speed: Vec<f64>,
    /// Object yaw in **radians** (as the simapp code does; the AWS docs say degrees).
    pub objects_heading: Vec<f64>,
    /// The next object is in the camera frustum.
    pub object_in_camera: bool,
    /// Simulated seconds since the episode's reset.
    pub sim_time: f64,
}

/// The simapp's `compute_current_prog`: progress (%) from the model point's normalised
/// centreline projection `ndist`, the episode's start `start_ndist` and the previous
/// step's progress (0 after a step where progress reached 100). Handles the finish line:
/// crossing it forward keeps counting up, crossing it backwards goes negative.
pub(crate) fn compute_progress(ndist: f64, start_ndist: f64, prev_progress: f64) -> f64 {
    let mut p = 100.0 * (ndist - start_ndist);
    if p <= 0.0 {
        p += 100.0;
    }
    if prev_progress > p + 50.0 {
        p += 100.0;
    }
    if p > prev_progress + 50.0 {
        p -= 100.0;
    }
    p.min(100.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn json_uses_the_aws_key_names() {
        let p = RewardParams::default();
        let v = serde_json::to_value(&p).unwrap();
        let keys: Vec<&str> = v.as_object().unwrap().keys().map(String::as_str).collect();
        let expected = [
            "all_wheels_on_track",
            "closest_objects",
            "closest_waypoints",
            "distance_from_center",
            "heading",
            "is_crashed",
            "is_left_of_center",
            "is_offtrack",
            "is_reversed",
            "object_in_camera",
            "objects_distance",
            "objects_distance_from_center",
            "objects_heading",
            "objects_left_of_center",
            "objects_location",
            "objects_speed",
            "progress",
            "projection_distance",
            "sim_time",
            "speed",
            "steering_angle",
            "steps",
            "track_length",
            "track_width",
            "waypoints",
            "x",
            "y",
        ];
        let mut sorted = keys.clone();
        sorted.sort();
        assert_eq!(sorted, expected);
    }

    #[test]
    fn progress_hand_examples() {
        // Start at 0.3 of the lap; 0.1 of a lap later → 10 %.
        assert!((compute_progress(0.4, 0.3, 9.0) - 10.0).abs() < 1e-9);
        // Just behind the start on the first step: p ≤ 0 wraps to ~99.9, then the jump rule
        // (p > prev + 50) brings it back to a small negative.
        assert!((compute_progress(0.299, 0.3, 0.0) - (-0.1)).abs() < 1e-9);
        // Forward across the file's finish line (ndist wraps 0.99 → 0.01), start 0.5.
        assert!((compute_progress(0.99, 0.5, 48.0) - 49.0).abs() < 1e-9);
        assert!((compute_progress(0.01, 0.5, 49.0) - 51.0).abs() < 1e-9);
        // Completing the lap: capped at 100.
        assert!((compute_progress(0.5, 0.5, 99.5) - 100.0).abs() < 1e-9);
        assert!((compute_progress(0.502, 0.5, 99.5) - 100.0).abs() < 1e-9);
    }

    proptest! {
        #[test]
        fn forward_driving_progress_is_monotone(start in 0.0..1.0f64, step in 0.0005..0.01f64) {
            // Drive a full lap forward in small steps from any start; progress rises to 100.
            let mut prev = 0.0;
            let mut travelled = 0.0;
            let mut nd = start;
            while travelled < 1.0 - step {
                travelled += step;
                nd = (nd + step) % 1.0;
                let p = compute_progress(nd, start, prev);
                prop_assert!(p >= prev - 1e-9, "p {} prev {} nd {}", p, prev, nd);
                prop_assert!((p - 100.0 * travelled).abs() < 1e-6);
                prev = p;
            }
        }

        #[test]
        fn backward_driving_progress_goes_negative(start in 0.0..1.0f64, step in 0.0005..0.01f64) {
            let mut prev = 0.0;
            let mut nd = start;
            for k in 1..20 {
                nd = (nd - step).rem_euclid(1.0);
                let p = compute_progress(nd, start, prev);
                prop_assert!((p + 100.0 * step * k as f64).abs() < 1e-6, "p {}", p);
                prev = p;
            }
        }
    }
}
