//! The simapp car reference (`tests/data/simapp_car_reference.csv`) and the held-corner
//! measurement, shared by the calibration test and the example that draws
//! `docs/car_calibration.png`, so the figure shows what the test checks.

use racer_sim::car::{CarParams, CarState};
use racer_sim::geometry::{wrap_angle, Pose};

/// The simulator's control step (15 Hz), as in the simapp.
pub const STEP: f64 = 1.0 / 15.0;

/// One row of the reference CSV (`kind,from,to,step,speed,ratio`; empty fields are NaN, an
/// empty step 0).
pub struct Row {
    /// `rest` (from rest), `change` (between speeds) or `corner` (a held corner).
    pub kind: String,
    /// From speed (m/s), or the corner's steering angle (degrees).
    pub from: f64,
    /// To speed (m/s), or the corner's commanded speed.
    pub to: f64,
    /// The step after the command (1-based; ≤ 0 before it).
    pub step: i64,
    /// Measured speed (m/s): distance between consecutive positions × 15.
    pub speed: f64,
    /// A corner's path curvature over the kinematic tan δ / L.
    pub ratio: f64,
}

/// Every data row of the reference.
pub fn reference() -> Vec<Row> {
    let text = include_str!("../data/simapp_car_reference.csv");
    let num = |s: &str| {
        if s.is_empty() {
            f64::NAN
        } else {
            s.parse::<f64>().unwrap()
        }
    };
    text.lines()
        .filter(|l| !l.starts_with('#') && !l.starts_with("kind,"))
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            Row {
                kind: f[0].to_string(),
                from: num(f[1]),
                to: num(f[2]),
                step: if f[3].is_empty() { 0 } else { f[3].parse().unwrap() },
                speed: num(f[4]),
                ratio: num(f[5]),
            }
        })
        .collect()
}

/// Path curvature over the kinematic tan δ / L after 6 s (90 steps) of a held `deg` and
/// `speed`, and the speed then (the car alone: a held corner leaves any track).
pub fn corner_ratio(p: &CarParams, deg: f64, speed: f64) -> (f64, f64) {
    let mut c = CarState::at_rest(Pose::default());
    let (s, v) = p.clip_command(deg, speed);
    let mut prev = c;
    for _ in 0..90 {
        prev = c;
        c.advance(p, s, v, STEP);
    }
    let d = c.pose.pos.dist(prev.pose.pos);
    let curvature = wrap_angle(c.pose.yaw - prev.pose.yaw) / d;
    (curvature / (deg.to_radians().tan() / p.wheelbase()), d / STEP)
}
