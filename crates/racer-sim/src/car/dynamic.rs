//! `model = "dynamic"`: a single-track (bicycle) model with tyre slip and a grip limit.
//!
//! # State
//! The car's body moves in the plane with forward velocity `u` (the [`CarState::speed`]),
//! sideways velocity and yaw rate `r`. Internally the sideways velocity is taken at the
//! centre of gravity (`v`); [`CarState::lateral_velocity`] stores it at the rear axle,
//! `v_rear = v − b·r`, which is 0 when the rear tyres do not slide.
//!
//! # Forces
//! Geometry: `a = front_axle_x − cg_x`, `b = cg_x − rear_axle_x`, `L = a + b`.
//! - Normal loads: static split, `N_f = m·g·b/L`, `N_r = m·g·a/L` (no load transfer: the CG
//!   height and the suspension are not modelled).
//! - Slip: each axle's contact point moves at (`along`, `across`) in its wheel's frame (the
//!   front one turned by the steering angle δ): front (u cos δ + (v + a r) sin δ,
//!   −u sin δ + (v + a r) cos δ), rear (u, v − b r). The lateral slip is
//!   `z = tan α = −across / max(|along|, SLIP_SPEED_FLOOR)`.
//! - Tyre law: Fiala's brush model, `F_y = μ N (1 − (1 − s)³) sign z` with
//!   `s = min(|z| / z_sl, 1)` and `z_sl = 3μ/c`: slope `c·N` (the cornering stiffness) at
//!   zero slip, a smooth fall to full sliding (`F_y = μ N`) at `|z| = z_sl`, never above.
//! - Drive: all four wheels get one speed command (facts §3.1), so the motor is a force
//!   `D` shared by the axles in proportion to their load, sized so the forward speed follows
//!   the first-order lag `speed_time_constant` when grip allows. The dynamic car's default
//!   lag is 0 (see [`super::CarModel::default_speed_time_constant`]): the motor asks for the
//!   command at once and the friction circle limits it, so the car ramps up at μ g, as the
//!   simapp's does.
//! - Locked drive: one wheel speed for all four wheels also means no differential. In a turn
//!   at yaw rate `r` the two wheels of an axle with track `t` and load `N` slip by
//!   `∓ r t / (2u)` against the common wheel speed, and a longitudinal slip stiffness `k`
//!   (`drive_slip_stiffness`, per unit load) turns that into a yaw moment
//!   `M = −k N t² r / (4u)`, summed over the axles and capped at every wheel's `μ N / 2` (the
//!   cap ignores what the lateral force already uses of the circle). It resists turning at
//!   any speed: with the default `k` the car turns on about twice the kinematic radius, as
//!   the simapp's sim-traces show (`tests/car_calibration.rs`).
//! - Combined grip (friction circle), lateral force first: each axle keeps its lateral force
//!   (at most `μ N` by the tyre law) and the drive gets what is left,
//!   `|F_x| ≤ √((μ N)² − F_y²)`. So each axle's force is at most `μ N`, the total at most
//!   `μ m g` and the steady lateral acceleration at most `μ g`. (Scaling the whole vector
//!   down instead let the motor take the rear's grip at the limit, and the car spun out at
//!   full lock from about 1.4 m/s.) The price: hard acceleration in a corner does not cost
//!   cornering grip.
//! - Body frame sums: `X = F_xf cos δ − F_yf sin δ + F_xr`, `Y = F_xf sin δ + F_yf cos δ + F_yr`,
//!   `M = a (F_xf sin δ + F_yf cos δ) − b F_yr`; `u̇ = X/m + v r`, `v̇ = Y/m − u r`, `ṙ = M/I`.
//!
//! # Integration
//! `substeps` (default 16) sub-steps per control step, each:
//! 1. the steering lag, as in the kinematic model;
//! 2. the `v r`, `−u r` terms exactly: the velocity vector turns by `−r h` in the car frame
//!    (a rotation: it cannot add speed, whatever the step);
//! 3. the tyre forces: linearly implicit Euler on (v, r), explicit on u. The Jacobian uses
//!    each tyre's secant slope F/α rather than its tangent (and the locked drive's M/r), so
//!    it is negative semi-definite even where a tyre slides (the tangent is 0 there) and a
//!    step never overshoots zero slip. Implicit Euler keeps the steady states of the
//!    equations exactly and is stable however stiff the tyres are — and they are stiffest
//!    at low speed, where the slip relaxes at a rate `c g / u` (≈ 980 /s at
//!    0.05 m/s). With the slip speed floor this makes low speeds safe without switching
//!    models: at rest every force is 0, and below the floor the tyres act as stiff dampers
//!    on sideways sliding, i.e. the car moves kinematically;
//! 4. the pose: the exact arc of the rear axle for constant body velocity and yaw rate.
//!
//! The cornering stiffness per unit load is the same on both axles and the loads are
//! static, so with `drive_slip_stiffness = 0` the car is neutral-steer below the grip
//! limit: it follows the kinematic turning radius L/tan δ (plus the transient of the slip),
//! and above it both axles slide and the radius grows as v²/(μ g). The default locked drive
//! adds the same understeer at every speed (the moment and the tyre forces both scale as
//! 1/u): about twice the kinematic radius.

use super::{lag_blend, CarParams, CarState};
use crate::geometry::{wrap_angle, Pose, Vec2};

/// Gravity (m/s²), standard gravity. (Gazebo's default world gravity is 9.8.)
pub const GRAVITY: f64 = 9.81;

/// Slip ratios divide by the contact point's speed along the wheel, but by no less than
/// this (m/s), so that a car at rest or barely rolling has finite slip. It is half the
/// simapp's `MIN_SPEED` (0.1 m/s): a car moving at a commanded speed is never affected.
pub const SLIP_SPEED_FLOOR: f64 = 0.05;

/// A link of the simapp URDF that moves with the chassis, for the default mass properties:
/// (name, mass kg, x m, y m in base_link, own izz kg·m²).
///
/// Source: bundle/urdf/deepracer/deepracer_*.urdf (facts §3: "chassis 5.0 kg; 4 wheels
/// 0.34055 kg each; 2 hinges 0.1 kg; body link 0.3 kg"): `chassis` inertial at the chassis
/// origin (x 0), mass 5.0, izz 0.05865; wheels 0.34055, izz 0.00026046, at the wheel joints
/// (−0.081663, ±0.08105) and the hinge joints (0.082311, ±0.079601); steering hinges 0.1,
/// izz 4e-6; `car_body_link_v3` 0.3, izz 0.003, at `car_body_joint` x −0.0762. The sensor
/// links (cameras, LiDAR) are left out: their inertials are placeholders copied from the
/// wheel (0.34055 kg, the wheel's inertia) and their number changes with the sensor set.
pub const URDF_LINKS: [(&str, f64, f64, f64, f64); 8] = [
    ("chassis", 5.0, 0.0, 0.0, 0.05865),
    ("left_rear_wheel", 0.34055, -0.081663, 0.08105, 0.00026046),
    ("right_rear_wheel", 0.34055, -0.081663, -0.08105, 0.00026046),
    ("left_front_wheel", 0.34055, 0.082311, 0.079601, 0.00026046),
    ("right_front_wheel", 0.34055, 0.082311, -0.079601, 0.00026046),
    ("left_steering_hinge", 0.1, 0.082311, 0.079601, 4e-6),
    ("right_steering_hinge", 0.1, 0.082311, -0.079601, 4e-6),
    ("car_body_link_v3", 0.3, -0.0762, 0.0, 0.003),
];

/// Mass, inertia and tyres of the dynamic model. `[car]` keys `mass`, `yaw_inertia`,
/// `cg_x`, `friction`, `cornering_stiffness`, `drive_slip_stiffness`, `dynamic_substeps`.
#[derive(Debug, Clone, PartialEq)]
pub struct DynamicParams {
    /// Total mass (kg). Default 6.8622: the sum of [`URDF_LINKS`].
    pub mass: f64,
    /// Yaw moment of inertia about the CG (kg·m²). Default ≈ 0.0850: the links' own izz plus
    /// m·d² of each link's offset from the CG (parallel axes), from [`URDF_LINKS`].
    pub yaw_inertia: f64,
    /// CG position along the car in base_link (m). Default ≈ −0.00087: the mass-weighted
    /// mean x of [`URDF_LINKS`] (the CG is 0.0012 m behind the wheelbase's middle, so the
    /// front axle carries 49.3 % of the weight).
    pub cg_x: f64,
    /// Tyre–floor friction coefficient μ. Default 0.8, calibrated: the simapp's URDF says
    /// mu1 = mu2 = 0.5 (`racecar.gazebo`, facts §3), but its car accelerates from rest at
    /// about 7.7 m/s² (DeepRacer-on-AWS sim-traces, `tests/data/simapp_car_reference.csv`),
    /// more than μ g = 4.9 m/s² allows; μ = 0.8 (7.8 m/s²) reproduces the 5 steps it takes
    /// to reach 2.5 m/s. No trace reaches the lateral limit, so it is not measured.
    pub friction: f64,
    /// Cornering stiffness per unit normal load, C_α / N (1/rad): the lateral force per
    /// newton of load per radian of slip at small slip. Default 5.0: the F1TENTH gym's
    /// single-track model of a 1/10-scale RC car (f110_gym `f110_env.py` defaults: mu
    /// 1.0489, C_Sf 4.718, C_Sr 5.4562 /rad, force mu·C_S·N·α) gives 4.95 front and 5.72 rear.
    /// Gazebo's ODE wheel contacts (kp 1e6, Coulomb friction) slip much less below the limit:
    /// a larger value moves the dynamic car towards that stiff-tyre behaviour. With μ = 0.5
    /// the tyres slide fully at tan α = 3μ/c = 0.3 (16.7°).
    pub cornering_stiffness: f64,
    /// Longitudinal slip stiffness per unit load (force per newton of load per unit of slip
    /// ratio) of the locked drive. Default 3.5, calibrated. The simapp commands one wheel
    /// speed to all four wheels (facts §3.1): there is no differential, so in a turn the
    /// outer wheels are braked and the inner ones driven, a moment that resists the yaw.
    /// Its sim-traces turn on about twice the kinematic radius L/tan δ at any speed from
    /// 1 to 2 m/s (curvature 0.48–0.55 of kinematic): this reproduces that. 0 = an open
    /// differential (the car before the calibration, neutral steer).
    pub drive_slip_stiffness: f64,
    /// Integration sub-steps per control step. Default 16 (4.2 ms at 15 Hz): the implicit
    /// tyre step is stable with any count; 16 keeps the transients accurate.
    pub substeps: u32,
}

impl Default for DynamicParams {
    fn default() -> Self {
        let (mass, cg_x, yaw_inertia) = urdf_mass_properties();
        DynamicParams {
            mass,
            yaw_inertia,
            cg_x,
            friction: 0.8,
            cornering_stiffness: 5.0,
            drive_slip_stiffness: 3.5,
            substeps: 16,
        }
    }
}

/// (mass, CG x, yaw inertia about the CG) of [`URDF_LINKS`].
pub fn urdf_mass_properties() -> (f64, f64, f64) {
    let mass: f64 = URDF_LINKS.iter().map(|l| l.1).sum();
    let cg_x = URDF_LINKS.iter().map(|l| l.1 * l.2).sum::<f64>() / mass;
    let izz = URDF_LINKS
        .iter()
        .map(|&(_, m, x, y, izz)| izz + m * ((x - cg_x).powi(2) + y * y))
        .sum();
    (mass, cg_x, izz)
}

impl DynamicParams {
    /// Checks for values that cannot describe a car whose axles are at `rear_x` and `front_x`.
    /// The bounds are wide (a 1/10 car is ~7 kg, ~0.1 kg·m², μ ~ 0.5–1.5, C_α/N ~ 5–20) but keep
    /// the integration well away from overflow.
    pub fn validate(&self, rear_x: f64, front_x: f64) -> Result<(), String> {
        let ranges = [
            ("mass", self.mass, 0.01, 1000.0, "kg"),
            ("yaw_inertia", self.yaw_inertia, 1e-6, 1000.0, "kg·m²"),
            ("friction", self.friction, 0.01, 5.0, "(friction coefficient μ)"),
            (
                "cornering_stiffness",
                self.cornering_stiffness,
                0.1,
                1000.0,
                "per radian per unit load",
            ),
            // 0: no locked-drive moment (an open differential).
            (
                "drive_slip_stiffness",
                self.drive_slip_stiffness,
                0.0,
                1000.0,
                "per unit slip per unit load",
            ),
        ];
        for (name, v, lo, hi, unit) in ranges {
            if !(v.is_finite() && (lo..=hi).contains(&v)) {
                return Err(format!("{name} must be a number in [{lo}, {hi}] {unit}, got {v}"));
            }
        }
        // The radius of gyration: near 0 (a point mass) or over 1 m (a ring) is not a car.
        let gyration = (self.yaw_inertia / self.mass).sqrt();
        if !(0.01..=1.0).contains(&gyration) {
            return Err(format!(
                "yaw_inertia must give a radius of gyration sqrt(yaw_inertia / mass) in [0.01, 1] m \
                 (the URDF car: 0.11 m), got {gyration:.4} m for yaw_inertia {} and mass {}",
                self.yaw_inertia, self.mass
            ));
        }
        if !(self.cg_x.is_finite() && self.cg_x > rear_x && self.cg_x < front_x) {
            return Err(format!(
                "cg_x must lie between the axles, in ({rear_x}, {front_x}) m, got {}",
                self.cg_x
            ));
        }
        if self.substeps == 0 || self.substeps > 1000 {
            return Err(format!("dynamic_substeps must be in 1..=1000, got {}", self.substeps));
        }
        Ok(())
    }
}

/// The car's mass properties and tyres in the form the equations use.
struct Chassis {
    /// CG to front / rear axle (m).
    a: f64,
    b: f64,
    mass: f64,
    inertia: f64,
    /// Static normal loads (N).
    load_front: f64,
    load_rear: f64,
    /// Share of the drive force on the front axle (its share of the load).
    front_share: f64,
    mu: f64,
    /// Slip (tan α) at which the tyre slides fully: 3μ/c.
    full_slide: f64,
    /// Locked-drive yaw damping times the forward speed (N·m·s): the moment is
    /// `−scrub / max(|u|, SLIP_SPEED_FLOOR) · r`, at most `scrub_limit`.
    scrub: f64,
    /// The largest locked-drive moment (N·m): every wheel at its friction limit μ N / 2.
    scrub_limit: f64,
}

/// The car-frame force and moment on the car at its CG.
#[derive(Debug, Clone, Copy)]
struct Wrench {
    x: f64,
    y: f64,
    yaw: f64,
}

impl Chassis {
    fn new(p: &CarParams) -> Self {
        let d = &p.dynamics;
        let a = p.front_axle_x - d.cg_x;
        let b = d.cg_x - p.rear_axle_x;
        let weight = d.mass * GRAVITY;
        Chassis {
            a,
            b,
            mass: d.mass,
            inertia: d.yaw_inertia,
            load_front: weight * b / (a + b),
            load_rear: weight * a / (a + b),
            front_share: b / (a + b),
            mu: d.friction,
            full_slide: 3.0 * d.friction / d.cornering_stiffness,
            // Each wheel of an axle with load N and track t (= 2 × half track) slips by
            // ±r (t/2) / u against the common wheel speed: the pair's forces differ by
            // k (N/2) r t / u and act t/2 from the centre line, a moment k N t² r / (4u).
            scrub: d.drive_slip_stiffness
                * (weight * b / (a + b) * (2.0 * p.front_half_track).powi(2)
                    + weight * a / (a + b) * (2.0 * p.rear_half_track).powi(2))
                / 4.0,
            scrub_limit: d.friction
                * (weight * b / (a + b) * p.front_half_track + weight * a / (a + b) * p.rear_half_track),
        }
    }

    /// The locked drive's yaw moment (N·m) at forward speed `u` and yaw rate `r`, and its
    /// secant gain `−M / r` (≥ 0) for the implicit step.
    fn scrub_moment(&self, u: f64, r: f64) -> (f64, f64) {
        let gain = self.scrub / u.abs().max(SLIP_SPEED_FLOOR);
        let m = (-gain * r).clamp(-self.scrub_limit, self.scrub_limit);
        let secant = if r.abs() > 1e-12 { -m / r } else { gain };
        (m, secant)
    }

    /// Fiala lateral force (N) of a tyre with load `load` whose contact point moves at
    /// `along`, `across` (m/s) in the wheel's frame, and its secant gain `F / −across`
    /// (N·s/m, > 0): the force is exactly `−gain · across`.
    fn tyre(&self, along: f64, across: f64, load: f64) -> (f64, f64) {
        let den = along.abs().max(SLIP_SPEED_FLOOR);
        let z = -across / den;
        let s = (z.abs() / self.full_slide).min(1.0);
        let f = self.mu * load * (1.0 - (1.0 - s).powi(3));
        let f = if z < 0.0 { -f } else { f };
        // F / z: the cornering stiffness c·N = 3μN / z_sl at zero slip, less as it slides.
        let secant = if s > 1e-9 {
            f / z
        } else {
            3.0 * self.mu * load / self.full_slide
        };
        (f, secant / den)
    }

    /// The front tyre's lateral force and secant gain.
    fn front_tyre(&self, u: f64, v: f64, r: f64, (sin_d, cos_d): (f64, f64)) -> (f64, f64) {
        let vf = v + self.a * r;
        self.tyre(u * cos_d + vf * sin_d, -u * sin_d + vf * cos_d, self.load_front)
    }

    /// Tyre forces for body velocity (u, v at the CG), yaw rate r, steering (sin δ, cos δ),
    /// the front tyre's force and gain `front` ([`Self::front_tyre`] of the same state: the
    /// motor has needed it already) and drive force `drive` (N, before the grip limit), with
    /// the front and rear secant gains.
    fn wrench(
        &self,
        (u, v, r): (f64, f64, f64),
        (sin_d, cos_d): (f64, f64),
        (fy_front, gain_front): (f64, f64),
        drive: f64,
    ) -> (Wrench, f64, f64) {
        let (fy_rear, gain_rear) = self.tyre(u, v - self.b * r, self.load_rear);
        let (fx_f, fy_f) = friction_circle(drive * self.front_share, fy_front, self.mu * self.load_front);
        let (fx_r, fy_r) = friction_circle(drive * (1.0 - self.front_share), fy_rear, self.mu * self.load_rear);
        let front_y = fx_f * sin_d + fy_f * cos_d;
        let w = Wrench {
            x: fx_f * cos_d - fy_f * sin_d + fx_r,
            y: front_y + fy_r,
            yaw: self.a * front_y - self.b * fy_r,
        };
        (w, gain_front, gain_rear)
    }
}

/// The friction circle with the lateral force first: `fy` (already at most `limit`) keeps
/// its value and the drive force `fx` gets what is left of the circle of radius `limit`.
fn friction_circle(fx: f64, fy: f64, limit: f64) -> (f64, f64) {
    let left = (limit * limit - fy * fy).max(0.0).sqrt();
    (fx.clamp(-left, left), fy)
}

/// Advances `car` `dt` seconds in `params.dynamics.substeps` sub-steps (see the module docs).
pub(super) fn advance(car: &mut CarState, params: &CarParams, steering_cmd: f64, speed_cmd: f64, dt: f64) {
    let n = params.dynamics.substeps.max(1);
    let h = dt / n as f64;
    let a_speed = lag_blend(params.speed_time_constant, h);
    let a_steer = lag_blend(params.steering_time_constant, h);
    let ch = Chassis::new(params);
    let rear_x = params.rear_axle_x;
    let (m, inertia) = (ch.mass, ch.inertia);
    for _ in 0..n {
        car.steering += (steering_cmd - car.steering) * a_steer;
        let sc = car.steering.sin_cos();
        let (u0, r) = (car.speed, car.yaw_rate);
        let v0 = car.lateral_velocity + ch.b * r;
        // The car frame turns by r·h under the moving body: rotate the velocity back.
        let (sin_t, cos_t) = (r * h).sin_cos();
        let (u, v) = (u0 * cos_t + v0 * sin_t, v0 * cos_t - u0 * sin_t);
        // The motor: the drive force that makes u follow the lag, also paying for the
        // front tyre's drag component (−F_yf sin δ).
        let u_target = u0 + (speed_cmd - u0) * a_speed;
        let front = ch.front_tyre(u, v, r, sc);
        let drive = (m * (u_target - u) / h + front.0 * sc.0) / (ch.front_share * sc.1 + 1.0 - ch.front_share);
        // Linearly implicit Euler on (v, r), (I − hJ)·Δ = h·f, with J from the tyres'
        // secant gains g (F = −g·across): J is negative semi-definite, det(I − hJ) ≥ 1, and
        // a sliding tyre cannot overshoot zero slip however large the step.
        let (w, g_f, g_r) = ch.wrench((u, v, r), sc, front, drive);
        let (scrub, g_s) = ch.scrub_moment(u, r);
        let gf = g_f * sc.1 * sc.1;
        let (a, b) = (ch.a, ch.b);
        let lhs = [
            [1.0 + h * (gf + g_r) / m, h * (a * gf - b * g_r) / m],
            [
                h * (a * gf - b * g_r) / inertia,
                1.0 + h * (a * a * gf + b * b * g_r + g_s) / inertia,
            ],
        ];
        let rhs = [h * w.y / m, h * (w.yaw + scrub) / inertia];
        let det = lhs[0][0] * lhs[1][1] - lhs[0][1] * lhs[1][0];
        let dv = (rhs[0] * lhs[1][1] - lhs[0][1] * rhs[1]) / det;
        let dr = (lhs[0][0] * rhs[1] - lhs[1][0] * rhs[0]) / det;
        let (mut u1, mut v1, mut r1) = (u + h * w.x / m, v + dv, r + dr);
        if !(u1.is_finite() && v1.is_finite() && r1.is_finite()) {
            // Last-resort guard (validated parameters do not get here): grip again.
            (u1, v1, r1) = (u_target, 0.0, u_target * car.steering.tan() / params.wheelbase());
        }
        car.speed = u1;
        car.yaw_rate = r1;
        car.lateral_velocity = v1 - ch.b * r1;
        // Exact arc of the rear axle for constant body velocity and yaw rate.
        let theta = r1 * h;
        let (sinc, cosc) = if theta.abs() < 1e-6 {
            (1.0 - theta * theta / 6.0, 0.5 * theta)
        } else {
            (theta.sin() / theta, (1.0 - theta.cos()) / theta)
        };
        let (du, dl) = (car.speed * h, car.lateral_velocity * h);
        let local = Vec2::new(sinc * du - cosc * dl, cosc * du + sinc * dl);
        let yaw0 = car.pose.yaw;
        let rear0 = car.pose.to_world(Vec2::new(rear_x, 0.0));
        let rear1 = rear0 + local.rotate(yaw0);
        let yaw1 = wrap_angle(yaw0 + theta);
        car.pose = Pose {
            pos: rear1 - Vec2::from_angle(yaw1) * rear_x,
            yaw: yaw1,
        };
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::car::CarModel;

    fn dynamic() -> CarParams {
        CarParams {
            model: CarModel::Dynamic,
            ..CarParams::default()
        }
    }

    const DT: f64 = 1.0 / 15.0;

    /// World-frame velocity of the CG.
    fn cg_velocity(p: &CarParams, c: &CarState) -> Vec2 {
        let v_cg = c.lateral_velocity + (p.dynamics.cg_x - p.rear_axle_x) * c.yaw_rate;
        Vec2::new(c.speed, v_cg).rotate(c.pose.yaw)
    }

    /// Drives `seconds` at constant commands from rest. Returns the rear-axle turning radius
    /// and the lateral acceleration (ground speed of the CG × yaw rate) at the end, the
    /// largest CG acceleration over any control step, whether the yaw rate had settled,
    /// and the final state.
    fn steady(p: &CarParams, delta: f64, speed: f64, seconds: f64) -> (f64, f64, f64, bool, CarState) {
        let mut c = CarState::at_rest(Pose::default());
        let mut most: f64 = 0.0;
        let mut yaw_rates = Vec::new();
        for _ in 0..(seconds / DT) as usize {
            let before = cg_velocity(p, &c);
            c.advance(p, delta, speed, DT);
            most = most.max((cg_velocity(p, &c) - before).norm() / DT);
            yaw_rates.push(c.yaw_rate);
        }
        let last = &yaw_rates[yaw_rates.len() - 15..];
        let settled = last.iter().all(|r| (r - c.yaw_rate).abs() <= 1e-3 * c.yaw_rate.abs());
        let radius = c.ground_speed() / c.yaw_rate.abs();
        (radius, cg_velocity(p, &c).norm() * c.yaw_rate.abs(), most, settled, c)
    }

    #[test]
    fn steady_cornering_never_beats_the_grip_limit() {
        // The parameters before the calibration (μ 0.5, an open differential: no
        // locked-drive moment) make a neutral-steer car that follows the kinematic radius
        // at low speed and slides wide at full lock. With the defaults (μ 0.8, the locked
        // drive) it turns on about twice that radius (the simapp's car,
        // tests/car_calibration.rs).
        let open = CarParams {
            dynamics: DynamicParams {
                friction: 0.5,
                drive_slip_stiffness: 0.0,
                ..DynamicParams::default()
            },
            ..dynamic()
        };
        for (p, locked) in [(open, false), (dynamic(), true)] {
            let limit = p.dynamics.friction * GRAVITY;
            let kin_params = CarParams::default();
            let mut settled_runs = 0;
            for deg in [10.0f64, 20.0, 30.0] {
                let delta = deg.to_radians();
                let kinematic_radius = p.wheelbase() / delta.tan();
                for i in 1..=20 {
                    let speed = 0.2 * i as f64;
                    let (radius, lateral, most, settled, c) = steady(&p, delta, speed, 30.0);
                    let what = format!(
                        "locked {locked}, {deg}° {speed:.1} m/s: radius {radius:.4} (kinematic \
                         {kinematic_radius:.4}), a {lateral:.4}, max a {most:.4}, settled {settled}, {c:?}"
                    );
                    // The tyres never push the car harder than μ g, steady or not.
                    assert!(most.is_finite() && most <= limit * 1.01, "{what}");
                    if settled {
                        settled_runs += 1;
                        assert!(lateral <= limit * 1.001, "{what}");
                    }
                    if speed <= 0.6 {
                        assert!(settled, "{what}");
                        if locked {
                            assert!((1.7..2.3).contains(&(radius / kinematic_radius)), "{what}");
                        } else {
                            let tolerance = if speed <= 0.4 { 0.01 } else { 0.03 };
                            assert!((radius / kinematic_radius - 1.0).abs() < tolerance, "{what}");
                        }
                    }
                    if deg == 30.0 && speed >= 2.0 && !locked {
                        // Full lock, too fast: the front slides wide and the car cannot hold speed.
                        assert!(settled, "{what}");
                        assert!(radius > 1.2 * kinematic_radius && c.speed < speed - 0.3, "{what}");
                        assert!(lateral > 0.75 * limit, "{what}");
                        // The same measure catches a car that never slides.
                        let (_, kin_lateral, _, _, _) = steady(&kin_params, delta, speed, 2.0);
                        assert!(kin_lateral > 2.0 * limit, "kinematic {kin_lateral}");
                    }
                }
            }
            // Near the limit at small steering angles the speed hunts (the motor pushes, the
            // tyres saturate, the front drag slows the car), but most runs settle.
            assert!(settled_runs >= 45, "locked {locked}: {settled_runs} of 60 settled");
        }
    }

    #[test]
    fn slip_and_yaw_decay_when_driving_straight() {
        let p = dynamic();
        let mut c = CarState {
            speed: 1.5,
            lateral_velocity: 0.5,
            yaw_rate: 3.0,
            ..CarState::at_rest(Pose::new(0.0, 0.0, 0.2))
        };
        for _ in 0..30 {
            c.advance(&p, 0.0, 1.5, DT);
        }
        assert!(c.lateral_velocity.abs() < 1e-6 && c.yaw_rate.abs() < 1e-6, "{c:?}");
        assert!((c.speed - 1.5).abs() < 1e-6 && c.steering == 0.0, "{c:?}");
        // Straight on from there: the heading no longer changes.
        let yaw = c.pose.yaw;
        for _ in 0..15 {
            c.advance(&p, 0.0, 1.5, DT);
        }
        assert!((c.pose.yaw - yaw).abs() < 1e-6, "{c:?}");
    }

    #[test]
    fn rest_and_crawling_are_finite_and_deterministic() {
        let p = CarParams {
            min_speed: 0.0,
            ..dynamic()
        };
        // At rest with a zero command: nothing moves.
        let mut c = CarState::at_rest(Pose::new(1.0, 2.0, 0.5));
        for _ in 0..30 {
            c.advance(&p, 0.5, 0.0, DT);
        }
        assert_eq!(
            (c.pose, c.speed, c.lateral_velocity, c.yaw_rate),
            (Pose::new(1.0, 2.0, 0.5), 0.0, 0.0, 0.0)
        );
        // Crawling, stopping, full lock both ways, fast: always finite, and the same bits twice.
        let run = || {
            let mut c = CarState::at_rest(Pose::default());
            let mut states = Vec::new();
            for k in 0..600 {
                let steer = if (k / 40) % 2 == 0 {
                    std::f64::consts::FRAC_PI_6
                } else {
                    -std::f64::consts::FRAC_PI_6
                };
                let speed = [0.0, 0.1, 0.05, 4.0, 0.0, 2.0][(k / 100) % 6];
                c.advance(&p, steer, speed, DT);
                assert!(c.pose.pos.is_finite() && c.pose.yaw.is_finite(), "{k}: {c:?}");
                assert!(c.speed.is_finite() && c.lateral_velocity.is_finite() && c.yaw_rate.is_finite());
                states.push(c);
            }
            states
        };
        let (a, b) = (run(), run());
        assert!(a
            .iter()
            .zip(&b)
            .all(|(x, y)| x.pose.pos.x.to_bits() == y.pose.pos.x.to_bits()
                && x.pose.yaw.to_bits() == y.pose.yaw.to_bits()
                && x.yaw_rate.to_bits() == y.yaw_rate.to_bits()));
    }

    #[test]
    fn hard_acceleration_is_grip_limited() {
        let p = CarParams {
            speed_time_constant: 0.0,
            ..dynamic()
        };
        let mut c = CarState::at_rest(Pose::default());
        c.advance(&p, 0.0, 4.0, DT);
        // The kinematic car would be at 4 m/s; the tyres give at most μ g.
        let most = p.dynamics.friction * GRAVITY * DT;
        assert!(c.speed <= most * (1.0 + 1e-9) && c.speed > 0.95 * most, "{}", c.speed);
        // With the default lag (τ 0.1 s) a gentle 0.3 m/s start needs at most 3 m/s² < μ g:
        // the speed follows the same lag as the kinematic car's.
        let p = dynamic();
        let mut d = CarState::at_rest(Pose::default());
        let mut k = CarState::at_rest(Pose::default());
        for _ in 0..15 {
            d.advance(&p, 0.0, 0.3, DT);
            k.advance(&CarParams::default(), 0.0, 0.3, DT);
            assert!((d.speed - k.speed).abs() < 1e-9, "{} vs {}", d.speed, k.speed);
        }
    }

    #[test]
    fn mass_properties_come_from_the_urdf() {
        let (mass, cg_x, izz) = urdf_mass_properties();
        // 5.0 + 4 × 0.34055 + 2 × 0.1 + 0.3.
        assert!((mass - 6.8622).abs() < 1e-12, "{mass}");
        assert!((cg_x + 0.000868).abs() < 1e-5, "{cg_x}");
        assert!((izz - 0.0850).abs() < 5e-4, "{izz}");
        let d = DynamicParams::default();
        assert_eq!((d.mass, d.cg_x, d.yaw_inertia, d.friction), (mass, cg_x, izz, 0.8));
        let p = CarParams::default();
        assert!(d.validate(p.rear_axle_x, p.front_axle_x).is_ok());
        let cases = [
            (DynamicParams { mass: 0.0, ..d.clone() }, "mass"),
            (
                DynamicParams {
                    yaw_inertia: f64::NAN,
                    ..d.clone()
                },
                "yaw_inertia",
            ),
            (
                DynamicParams {
                    friction: -0.5,
                    ..d.clone()
                },
                "friction",
            ),
            (
                DynamicParams {
                    cornering_stiffness: f64::INFINITY,
                    ..d.clone()
                },
                "cornering_stiffness",
            ),
            (DynamicParams { cg_x: 0.1, ..d.clone() }, "cg_x"),
            (
                DynamicParams {
                    substeps: 0,
                    ..d.clone()
                },
                "dynamic_substeps",
            ),
        ];
        for (bad, field) in cases {
            let e = bad.validate(p.rear_axle_x, p.front_axle_x).unwrap_err();
            assert!(e.starts_with(field), "{e}");
        }
    }

    #[test]
    fn extreme_valid_parameters_stay_finite() {
        // Every corner of the validated ranges, with the command thrashing between limits.
        let base = CarParams::default();
        let (rear, front) = (base.rear_axle_x, base.front_axle_x);
        for bits in 0..128u32 {
            let pick = |k: u32, lo: f64, hi: f64| if bits >> k & 1 == 0 { lo } else { hi };
            let p = CarParams {
                model: CarModel::Dynamic,
                speed_time_constant: pick(5, 0.0, 0.1),
                dynamics: DynamicParams {
                    mass: pick(0, 0.01, 1000.0),
                    yaw_inertia: pick(1, 1e-4, 1.0) * pick(0, 0.01, 1000.0),
                    friction: pick(2, 0.01, 5.0),
                    cornering_stiffness: pick(3, 0.1, 1000.0),
                    drive_slip_stiffness: pick(2, 0.0, 1000.0),
                    cg_x: pick(4, rear + 1e-6, front - 1e-6),
                    substeps: if bits >> 6 & 1 == 0 { 1 } else { 16 },
                },
                ..base.clone()
            };
            p.validate().unwrap();
            let mut c = CarState::at_rest(Pose::default());
            for k in 0..300 {
                let steer = if k % 7 < 3 {
                    std::f64::consts::FRAC_PI_6
                } else {
                    -std::f64::consts::FRAC_PI_6
                };
                let speed = if k % 11 < 5 { 4.0 } else { 0.1 };
                c.advance(&p, steer, speed, DT);
                let ok = c.pose.pos.is_finite() && c.pose.yaw.is_finite() && c.speed.is_finite();
                assert!(
                    ok && c.lateral_velocity.is_finite() && c.yaw_rate.is_finite(),
                    "{bits:b} {k}: {c:?}"
                );
                // Bounded: no speed beyond the command by more than the slip allows.
                assert!(
                    c.ground_speed() < 10.0 && c.yaw_rate.abs() < 100.0,
                    "{bits:b} {k}: {c:?}"
                );
            }
        }
    }
}
