//! The episode's other objects: static obstacle boxes (object avoidance) and moving bot cars
//! (head-to-bot), their placement, motion and collisions with the agent.
//!
//! Sources: `shared/reference/deepracer_sim_facts.md` §6 (`obstacles_agent_ctrl.py`), §7
//! (`bot_cars_agent_ctrl.py`) and §3 (footprints). Where this module departs from the simapp
//! it says so next to the code:
//! - collisions use the exact rectangle–rectangle test, not the simapp's corner-in-rectangle
//!   test (see [`World::check_collision`]);
//! - bots follow a C¹ cubic Hermite (Catmull-Rom) curve through their lane's vertices instead of
//!   scipy's periodic interpolating B-spline (see [`LaneCurve`]);
//! - `MIN_DISTANCE_BETWEEN_OBSTACLES` is in metres (2021 bundle), not v6's self-shrinking
//!   percentage.
//!
//! Every buffer is sized at [`World::new`] / [`World::reset`]; [`World::advance`] and
//! [`World::check_collision`] allocate nothing and do O(objects) work (plus an
//! O(log waypoints) curve look-up per bot).

use crate::geometry::{OrientedRect, Pose, Vec2};
use crate::scene::{ObjectKind, SceneObject};
use crate::track::{wrap_arc, Track, TrackLine};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;

/// Drawn size of a `box_obstacle` (model.sdf collision box): length along its heading.
pub const BOX_LENGTH: f64 = 0.4;
/// Drawn width of a `box_obstacle`.
pub const BOX_WIDTH: f64 = 0.3;
/// Drawn height of a `box_obstacle`.
pub const BOX_HEIGHT: f64 = 0.25;
/// Crash footprint of a box, `BOX_OBSTACLE_DIMENSION`: 0.5 m along its heading (box + 0.1 m).
pub const BOX_CRASH_LENGTH: f64 = 0.5;
/// Crash footprint width of a box: 0.4 m across (box + 0.1 m).
pub const BOX_CRASH_WIDTH: f64 = 0.4;
/// `BOT_CAR_DIMENSION` length (x): the footprint of the agent and of every bot car.
pub const CAR_LENGTH: f64 = 0.32352;
/// `BOT_CAR_DIMENSION` width (y).
pub const CAR_WIDTH: f64 = 0.1961;
/// Height of the DeepRacer body (drawn size of a bot car).
pub const CAR_HEIGHT: f64 = 0.19;
/// `CLOSEST_OBJ_GAP`: an object this close (centreline arc, m) to the agent's start moves the
/// agent to the opposite lane.
pub const CLOSEST_OBJ_GAP: f64 = 1.0;

/// A lane of the track. In `OBJECT_POSITIONS`, lane `1` is [`Lane::Inner`] and `-1` is
/// [`Lane::Outer`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Lane {
    /// Between the centreline and the inner border (`(inner + center) / 2`).
    Inner,
    /// Between the centreline and the outer border.
    Outer,
}

impl Lane {
    /// The other lane.
    pub fn other(self) -> Lane {
        match self {
            Lane::Inner => Lane::Outer,
            Lane::Outer => Lane::Inner,
        }
    }

    /// The simapp's `OBJECT_POSITIONS` lane code: `1` inner, `-1` outer; anything else is `None`.
    pub fn from_simapp(code: i64) -> Option<Lane> {
        match code {
            1 => Some(Lane::Inner),
            -1 => Some(Lane::Outer),
            _ => None,
        }
    }

    fn line(self, track: &Track) -> &TrackLine {
        match self {
            Lane::Inner => track.inner_lane(),
            Lane::Outer => track.outer_lane(),
        }
    }
}

/// Static obstacle boxes (`NUMBER_OF_OBSTACLES` and friends).
#[derive(Debug, Clone, PartialEq)]
pub struct ObstacleParams {
    /// `NUMBER_OF_OBSTACLES` (default 0). Ignored when `positions` is non-empty.
    pub count: usize,
    /// `RANDOMIZE_OBSTACLE_LOCATIONS` (default true): perturb the even spacing and pick lanes at
    /// random every episode.
    pub randomize: bool,
    /// `OBJECT_POSITIONS`: (fraction of the lap from waypoint 0 in [0, 1), lane). Non-empty
    /// overrides `count` and `randomize`.
    pub positions: Vec<(f64, Lane)>,
    /// `MIN_DISTANCE_BETWEEN_OBSTACLES`, metres of centreline arc (default 2.0). This is the
    /// 2021-bundle meaning; simapp v6 reads it as a percentage of the track length and
    /// re-applies it to itself on every reset (a bug we do not reproduce).
    pub min_distance: f64,
}

impl Default for ObstacleParams {
    fn default() -> Self {
        ObstacleParams {
            count: 0,
            randomize: true,
            positions: Vec::new(),
            min_distance: 2.0,
        }
    }
}

impl ObstacleParams {
    /// Rejects impossible values: a negative or non-finite `min_distance`, a position outside [0, 1).
    pub fn validate(&self) -> Result<(), String> {
        if !(self.min_distance.is_finite() && self.min_distance >= 0.0) {
            return Err(format!(
                "MIN_DISTANCE_BETWEEN_OBSTACLES must be a finite number ≥ 0 m, got {}",
                self.min_distance
            ));
        }
        for (i, (f, _)) in self.positions.iter().enumerate() {
            if !(f.is_finite() && (0.0..1.0).contains(f)) {
                return Err(format!(
                    "OBJECT_POSITIONS[{i}]: fraction of the lap must be in [0, 1), got {f}"
                ));
            }
        }
        Ok(())
    }

    /// How many obstacles an episode has.
    pub fn effective_count(&self) -> usize {
        if self.positions.is_empty() {
            self.count
        } else {
            self.positions.len()
        }
    }
}

/// Bot cars (`NUMBER_OF_BOT_CARS` and friends).
#[derive(Debug, Clone, PartialEq)]
pub struct BotParams {
    /// `NUMBER_OF_BOT_CARS` (default 0).
    pub count: usize,
    /// `BOT_CAR_SPEED`, m/s of **centreline** arc length (default 0.2).
    pub speed: f64,
    /// `RANDOMIZE_BOT_CAR_LOCATIONS` (default true).
    pub randomize: bool,
    /// `MIN_DISTANCE_BETWEEN_BOT_CARS`, metres of centreline arc (default 2.0).
    pub min_distance: f64,
    /// `IS_LANE_CHANGE` (default false).
    pub lane_change: bool,
    /// `LOWER_LANE_CHANGE_TIME`, s (default 3.0).
    pub lower_lane_change_time: f64,
    /// `UPPER_LANE_CHANGE_TIME`, s (default 5.0).
    pub upper_lane_change_time: f64,
    /// `LANE_CHANGE_DISTANCE`, metres of centreline arc a lane change takes (default 1.0).
    pub lane_change_distance: f64,
    /// `PENALTY_SECONDS`: how long a bot that hit the agent from behind stands still (default 2.0).
    pub penalty_seconds: f64,
}

impl Default for BotParams {
    fn default() -> Self {
        BotParams {
            count: 0,
            speed: 0.2,
            randomize: true,
            min_distance: 2.0,
            lane_change: false,
            lower_lane_change_time: 3.0,
            upper_lane_change_time: 5.0,
            lane_change_distance: 1.0,
            penalty_seconds: 2.0,
        }
    }
}

impl BotParams {
    /// Rejects impossible values: negative or non-finite speeds, distances or times, and a
    /// lower lane-change time above the upper one.
    pub fn validate(&self) -> Result<(), String> {
        let non_negative = [
            ("BOT_CAR_SPEED", self.speed),
            ("MIN_DISTANCE_BETWEEN_BOT_CARS", self.min_distance),
            ("LOWER_LANE_CHANGE_TIME", self.lower_lane_change_time),
            ("UPPER_LANE_CHANGE_TIME", self.upper_lane_change_time),
            ("LANE_CHANGE_DISTANCE", self.lane_change_distance),
            ("PENALTY_SECONDS", self.penalty_seconds),
        ];
        for (name, v) in non_negative {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("{name} must be a finite number ≥ 0, got {v}"));
            }
        }
        if self.lower_lane_change_time > self.upper_lane_change_time {
            return Err(format!(
                "LOWER_LANE_CHANGE_TIME ({}) must not exceed UPPER_LANE_CHANGE_TIME ({})",
                self.lower_lane_change_time, self.upper_lane_change_time
            ));
        }
        Ok(())
    }
}

/// What the agent's footprint touched this step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Collision {
    /// Nothing.
    None,
    /// A crash that ends a training episode: the agent overlaps an obstacle, or it ran into a
    /// bot from behind. `object` indexes [`World::objects`].
    Crashed { object: usize },
    /// A bot ran into the agent from behind: not a crash (`is_crashed` is False), the bot pauses
    /// for `PENALTY_SECONDS`. `bot` indexes [`World::objects`] (not the bot list).
    HitFromBehind { bot: usize },
}

/// A closed C¹ curve through a lane's vertices, parametrised by the **centreline** arc length
/// of the corresponding centreline vertex (lane vertex `i` is built from row `i`, so it sits
/// across the road from centre vertex `i`).
///
/// The simapp fits scipy's periodic interpolating cubic B-spline (C²) through the same points
/// with the same parametrisation; this is the cubic Hermite curve with Catmull-Rom tangents
/// (`m_i = (p_{i+1} − p_{i−1}) / (u_{i+1} − u_{i−1})`), which also interpolates every vertex, is
/// C¹ (continuous heading), and is local, so it cannot ring on the tracks' short segments.
/// Rows whose centre point repeats the previous one (possible with `sanitize_waypoints` off)
/// are skipped: they carry no arc length.
#[derive(Debug, Clone, Default)]
pub struct LaneCurve {
    /// Knots: centreline arc length at each kept vertex; last = track length (closing vertex).
    u: Vec<f64>,
    /// Lane points at the knots (closing duplicate included).
    p: Vec<Vec2>,
    /// d p / d u at the knots (closing duplicate included).
    m: Vec<Vec2>,
    length: f64,
}

impl LaneCurve {
    /// Builds the curve of `lane` on `track`, reusing this curve's buffers.
    pub fn rebuild(&mut self, track: &Track, lane: Lane) {
        let cum = track.center().cumulative();
        let pts = lane.line(track).points();
        let length = track.length();
        self.u.clear();
        self.p.clear();
        self.m.clear();
        self.length = length;
        // Both lines have one vertex per kept row (closing duplicate included).
        let n = cum.len().min(pts.len());
        for i in 0..n.saturating_sub(1) {
            if self.u.last().is_some_and(|&u| cum[i] - u <= 1e-12) {
                continue;
            }
            self.u.push(cum[i]);
            self.p.push(pts[i]);
        }
        let k = self.u.len();
        if k == 0 {
            return;
        }
        for i in 0..k {
            let (ip, inx) = ((i + k - 1) % k, (i + 1) % k);
            let u_prev = if i == 0 { self.u[ip] - length } else { self.u[ip] };
            let u_next = if i + 1 == k { self.u[inx] + length } else { self.u[inx] };
            let du = u_next - u_prev;
            let m = if du > 0.0 {
                (self.p[inx] - self.p[ip]) * (1.0 / du)
            } else {
                Vec2::ZERO
            };
            self.m.push(m);
        }
        self.u.push(length);
        self.p.push(self.p[0]);
        self.m.push(self.m[0]);
    }

    /// Point and derivative (d p / d centreline-arc) at centreline arc `d` (wrapped).
    #[inline]
    pub fn eval(&self, d: f64) -> (Vec2, Vec2) {
        if self.u.len() < 2 || self.length.is_nan() || self.length <= 0.0 || !d.is_finite() {
            return (self.p.first().copied().unwrap_or(Vec2::ZERO), Vec2::new(1.0, 0.0));
        }
        let d = d.rem_euclid(self.length);
        let i = self
            .u
            .partition_point(|&u| u <= d)
            .saturating_sub(1)
            .min(self.u.len() - 2);
        let h = self.u[i + 1] - self.u[i];
        let t = if h > 0.0 {
            ((d - self.u[i]) / h).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let (p0, p1) = (self.p[i], self.p[i + 1]);
        let (m0, m1) = (self.m[i] * h, self.m[i + 1] * h);
        let t2 = t * t;
        let t3 = t2 * t;
        let pos =
            p0 * (2.0 * t3 - 3.0 * t2 + 1.0) + m0 * (t3 - 2.0 * t2 + t) + p1 * (-2.0 * t3 + 3.0 * t2) + m1 * (t3 - t2);
        let dt = m0 * (3.0 * t2 - 4.0 * t + 1.0) + m1 * (3.0 * t2 - 2.0 * t) + (p1 - p0) * (6.0 * t - 6.0 * t2);
        let deriv = if h > 0.0 { dt * (1.0 / h) } else { Vec2::new(1.0, 0.0) };
        (pos, deriv)
    }
}

/// Cubic smoothstep `3x² − 2x³` on [0, 1] and its derivative: the lateral blend profile of a
/// lane change (zero lateral velocity at both ends).
#[inline]
fn smoothstep(x: f64) -> (f64, f64) {
    let x = x.clamp(0.0, 1.0);
    (x * x * (3.0 - 2.0 * x), 6.0 * x * (1.0 - x))
}

/// A lane change in progress.
#[derive(Debug, Clone, Copy, PartialEq)]
struct LaneChange {
    /// Arc travelled (since reset, unpaused) at which it started.
    start_arc: f64,
    /// Bot clock (s, pause excluded) at which it ends.
    end_clock: f64,
}

/// One bot car's state.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Bot {
    /// Centreline arc at reset.
    d0: f64,
    /// The lane it is in, or changing away from.
    lane: Lane,
    /// Arc travelled since reset (its own clock × speed).
    travelled: f64,
    /// Centreline arc now, wrapped to [0, L).
    d: f64,
    /// Seconds of pause already served (bot clock = sim_time − paused_total − current pause).
    paused_total: f64,
    /// The current pause: (start, end) in sim time.
    pause: Option<(f64, f64)>,
    /// Bot clock at which the next lane change starts.
    next_change_clock: f64,
    change: Option<LaneChange>,
}

/// The obstacles and bots of one env, for one episode at a time.
#[derive(Debug, Clone)]
pub struct World {
    obstacle_params: ObstacleParams,
    bot_params: BotParams,
    /// Drawn objects: obstacles first, then bots.
    objects: Vec<SceneObject>,
    /// Crash footprints, same order.
    footprints: Vec<OrientedRect>,
    /// Centreline arc of each object (placement distance for obstacles, current for bots).
    arcs: Vec<f64>,
    lanes: Vec<Lane>,
    speeds: Vec<f64>,
    headings: Vec<f64>,
    bots: Vec<Bot>,
    inner_curve: LaneCurve,
    outer_curve: LaneCurve,
    /// Lane-change timing draws during the episode (seeded from the reset rng).
    rng: Pcg64,
    /// Scratch for placement.
    scratch_d: Vec<f64>,
    scratch_order: Vec<usize>,
    track_length: f64,
}

/// `numpy.linspace(start, end, n)`.
fn linspace(start: f64, end: f64, n: usize, out: &mut Vec<f64>) {
    out.clear();
    match n {
        0 => {}
        1 => out.push(start),
        _ => {
            let step = (end - start) / (n - 1) as f64;
            out.extend((0..n).map(|i| if i + 1 == n { end } else { start + step * i as f64 }));
        }
    }
}

/// Uniform draw in [lo, hi) that never panics (`gen_range` does on an empty range).
#[inline]
fn uniform(rng: &mut impl Rng, lo: f64, hi: f64) -> f64 {
    lo + (hi - lo) * rng.gen::<f64>()
}

/// [`OrientedRect::overlaps`] behind a bounding-circle reject: rectangles whose centres are
/// farther apart than the sum of their half-diagonals cannot overlap, and that is most pairs,
/// so the exact test (a dozen `sin_cos`) runs only for objects near the agent.
#[inline]
fn overlaps_fast(a: &OrientedRect, b: &OrientedRect) -> bool {
    let reach = 0.5 * (a.length.hypot(a.width) + b.length.hypot(b.width));
    (a.pose.pos - b.pose.pos).norm_sq() <= reach * reach && a.overlaps(b)
}

/// The simapp's lane choice: random when randomised, else alternating from the inner lane.
fn pick_lane(randomize: bool, i: usize, rng: &mut impl Rng) -> Lane {
    if randomize {
        if rng.gen_bool(0.5) {
            Lane::Inner
        } else {
            Lane::Outer
        }
    } else if i.is_multiple_of(2) {
        Lane::Inner
    } else {
        Lane::Outer
    }
}

/// The simapp's placement (§6, §7): `linspace(min_dist, L − 1, n)` from waypoint 0; if
/// randomised, each object in shuffled order is redrawn uniformly in
/// `[d[i−1] + min_dist, d[i+1] − min_dist]` (the first's lower bound is `min_dist`, the last's
/// upper bound `L − 1`), and kept where it is when that interval is empty. So the objects stay
/// ordered and at least `min_dist` apart whenever the even spacing allowed it; when the track is
/// too short for `n` objects at `min_dist`, the even spacing is kept unchanged (closer than
/// `min_dist`, as in the simapp).
fn place(
    n: usize,
    min_dist: f64,
    randomize: bool,
    length: f64,
    rng: &mut impl Rng,
    d: &mut Vec<f64>,
    order: &mut Vec<usize>,
) {
    let (start, end) = (min_dist, length - 1.0);
    linspace(start, end, n, d);
    if randomize {
        order.clear();
        order.extend(0..n);
        order.shuffle(rng);
        for &i in order.iter() {
            let lo = if i == 0 { start } else { d[i - 1] + min_dist };
            let hi = if i + 1 == n { end } else { d[i + 1] - min_dist };
            if lo < hi {
                d[i] = uniform(rng, lo, hi);
            }
        }
    }
    for v in d.iter_mut() {
        *v = v.rem_euclid(length.max(f64::MIN_POSITIVE));
    }
}

impl World {
    /// A world with these parameters and no objects until the first [`World::reset`].
    /// Call the parameters' `validate` first: invalid values do not panic but give
    /// meaningless poses.
    pub fn new(obstacles: ObstacleParams, bots: BotParams) -> Self {
        let n = obstacles.effective_count().saturating_add(bots.count);
        World {
            objects: Vec::with_capacity(n),
            footprints: Vec::with_capacity(n),
            arcs: Vec::with_capacity(n),
            lanes: Vec::with_capacity(n),
            speeds: Vec::with_capacity(n),
            headings: Vec::with_capacity(n),
            bots: Vec::with_capacity(bots.count),
            obstacle_params: obstacles,
            bot_params: bots,
            inner_curve: LaneCurve::default(),
            outer_curve: LaneCurve::default(),
            rng: Pcg64::seed_from_u64(0),
            scratch_d: Vec::new(),
            scratch_order: Vec::new(),
            track_length: 0.0,
        }
    }

    /// The obstacle parameters.
    pub fn obstacle_params(&self) -> &ObstacleParams {
        &self.obstacle_params
    }

    /// The bot parameters.
    pub fn bot_params(&self) -> &BotParams {
        &self.bot_params
    }

    /// New layout for a new episode on `track` (the current driving direction), bots at their
    /// `sim_time = 0` poses. Draws from `rng` (placement, lanes, and a seed for the episode's
    /// lane-change timings), so the same rng state gives the same episode.
    pub fn reset(&mut self, track: &Track, rng: &mut impl Rng) {
        let length = track.length();
        self.track_length = length;
        self.objects.clear();
        self.footprints.clear();
        self.arcs.clear();
        self.lanes.clear();
        self.speeds.clear();
        self.headings.clear();
        self.bots.clear();
        let has_bots = self.bot_params.count > 0;
        let obj_speed = if has_bots { self.bot_params.speed } else { 0.0 };

        // Obstacles.
        let op = &self.obstacle_params;
        if op.positions.is_empty() {
            place(
                op.count,
                op.min_distance,
                op.randomize,
                length,
                rng,
                &mut self.scratch_d,
                &mut self.scratch_order,
            );
            for (i, &d) in self.scratch_d.iter().enumerate() {
                let lane = pick_lane(op.randomize, i, rng);
                self.arcs.push(d);
                self.lanes.push(lane);
            }
        } else {
            for &(f, lane) in &op.positions {
                self.arcs.push((f * length).rem_euclid(length.max(f64::MIN_POSITIVE)));
                self.lanes.push(lane);
            }
        }
        for i in 0..self.arcs.len() {
            let line = self.lanes[i].line(track);
            let s = line.project(track.center().point_at(self.arcs[i])).s;
            let pose = Pose {
                pos: line.point_at(s),
                yaw: line.heading_at(s),
            };
            self.objects.push(SceneObject {
                kind: ObjectKind::Box,
                pose,
                length: BOX_LENGTH,
                width: BOX_WIDTH,
                height: BOX_HEIGHT,
            });
            self.footprints
                .push(OrientedRect::new(pose, BOX_CRASH_LENGTH, BOX_CRASH_WIDTH));
            self.speeds.push(obj_speed);
            // objects_heading: the yaw of every object when bots are present, else 0.0.
            self.headings.push(if has_bots { pose.yaw } else { 0.0 });
        }

        // Bots.
        if has_bots {
            self.inner_curve.rebuild(track, Lane::Inner);
            self.outer_curve.rebuild(track, Lane::Outer);
            let bp = &self.bot_params;
            place(
                bp.count,
                bp.min_distance,
                bp.randomize,
                length,
                rng,
                &mut self.scratch_d,
                &mut self.scratch_order,
            );
            self.rng = Pcg64::seed_from_u64(rng.gen());
            for (i, &d0) in self.scratch_d.iter().enumerate() {
                let lane = pick_lane(bp.randomize, i, rng);
                let next_change_clock = uniform(&mut self.rng, bp.lower_lane_change_time, bp.upper_lane_change_time);
                self.bots.push(Bot {
                    d0,
                    lane,
                    travelled: 0.0,
                    d: d0,
                    paused_total: 0.0,
                    pause: None,
                    next_change_clock,
                    change: None,
                });
                let placeholder = Pose::default();
                self.objects.push(SceneObject {
                    kind: ObjectKind::BotCar,
                    pose: placeholder,
                    length: CAR_LENGTH,
                    width: CAR_WIDTH,
                    height: CAR_HEIGHT,
                });
                self.footprints
                    .push(OrientedRect::new(placeholder, CAR_LENGTH, CAR_WIDTH));
                self.arcs.push(d0);
                self.lanes.push(lane);
                self.speeds.push(bp.speed);
                self.headings.push(0.0);
            }
            self.advance(track, 0.0);
        }
    }

    /// Advances the bots to simulated time `sim_time` (seconds since the episode's reset;
    /// expected not to decrease within an episode); obstacles are static. A bot's centreline
    /// arc is `d0 + speed · (sim_time − paused time)`, mod L.
    pub fn advance(&mut self, track: &Track, sim_time: f64) {
        let _ = track; // The lane curves were built for this track at reset.
        let first_bot = self.objects.len() - self.bots.len();
        let bp = &self.bot_params;
        let length = self.track_length;
        let lane_change = bp.lane_change && bp.speed > 0.0;
        let change_secs = if bp.speed > 0.0 {
            bp.lane_change_distance / bp.speed
        } else {
            f64::INFINITY
        };
        for (k, bot) in self.bots.iter_mut().enumerate() {
            // The bot's own clock: sim time minus the pauses served.
            let mut clock = sim_time - bot.paused_total;
            if let Some((start, end)) = bot.pause {
                if sim_time >= end {
                    bot.paused_total += end - start;
                    bot.pause = None;
                    clock = sim_time - bot.paused_total;
                } else {
                    clock = sim_time.min(start) - bot.paused_total;
                }
            }
            let clock = clock.max(0.0);
            bot.travelled = bp.speed * clock;
            // Lane-change events up to now. Bounded: with zero interval and zero distance every
            // iteration is a whole change, and a step needs at most a couple.
            if lane_change {
                for _ in 0..16 {
                    match bot.change {
                        Some(ch) if clock >= ch.end_clock => {
                            bot.lane = bot.lane.other();
                            bot.change = None;
                            bot.next_change_clock = ch.end_clock
                                + uniform(&mut self.rng, bp.lower_lane_change_time, bp.upper_lane_change_time);
                        }
                        None if clock >= bot.next_change_clock => {
                            bot.change = Some(LaneChange {
                                start_arc: bp.speed * bot.next_change_clock,
                                end_clock: bot.next_change_clock + change_secs,
                            });
                        }
                        _ => break,
                    }
                }
            }
            let d = (bot.d0 + bot.travelled).rem_euclid(length.max(f64::MIN_POSITIVE));
            bot.d = d;
            let (from, to) = match bot.lane {
                Lane::Inner => (&self.inner_curve, &self.outer_curve),
                Lane::Outer => (&self.outer_curve, &self.inner_curve),
            };
            let (p, dp) = from.eval(d);
            let (pos, dir, lane_now) = match bot.change {
                Some(ch) if bp.lane_change_distance > 0.0 => {
                    let x = (bot.travelled - ch.start_arc) / bp.lane_change_distance;
                    let (w, dw) = smoothstep(x);
                    let (q, dq) = to.eval(d);
                    let pos = p.lerp(q, w);
                    let dir = dp * (1.0 - w) + dq * w + (q - p) * (dw / bp.lane_change_distance);
                    (pos, dir, if w < 0.5 { bot.lane } else { bot.lane.other() })
                }
                _ => (p, dp, bot.lane),
            };
            let pose = Pose { pos, yaw: dir.angle() };
            let j = first_bot + k;
            self.objects[j].pose = pose;
            self.footprints[j].pose = pose;
            self.arcs[j] = d;
            self.lanes[j] = lane_now;
            self.headings[j] = pose.yaw;
        }
    }

    /// Every object this step (obstacles first, then bots), at their drawn sizes: boxes
    /// 0.4 (along heading) × 0.3 × 0.25 m tall; bots 0.3235 × 0.1961 × 0.19 m.
    pub fn objects(&self) -> &[SceneObject] {
        &self.objects
    }

    /// Crash footprints (same order as [`World::objects`]): obstacle 0.5 × 0.4 m
    /// (`BOX_OBSTACLE_DIMENSION`, box + 0.1 m buffer), bot 0.3235 × 0.1961 m (`BOT_CAR_DIMENSION`).
    pub fn crash_footprints(&self) -> &[OrientedRect] {
        &self.footprints
    }

    /// Number of obstacles (the first entries of [`World::objects`]).
    pub fn num_obstacles(&self) -> usize {
        self.objects.len() - self.bots.len()
    }

    /// Number of bots (the last entries of [`World::objects`]).
    pub fn num_bots(&self) -> usize {
        self.bots.len()
    }

    /// Centreline arc (m from waypoint 0, current direction) of each object: the placement
    /// distance for obstacles, the current arc position for bots. Not the projection of the
    /// object's centre (the reward parameters compute `objects_distance` from the pose).
    pub fn arc_positions(&self) -> &[f64] {
        &self.arcs
    }

    /// The lane of each object (a bot changing lanes is in its target lane from halfway).
    pub fn lanes(&self) -> &[Lane] {
        &self.lanes
    }

    /// `objects_speed`: `BOT_CAR_SPEED` for every object when the episode has bots, else 0.0.
    pub fn speeds(&self) -> &[f64] {
        &self.speeds
    }

    /// `objects_heading`, radians (as the simapp's code, not its docs): every object's yaw when
    /// the episode has bots, else 0.0.
    pub fn headings(&self) -> &[f64] {
        &self.headings
    }

    /// `objects_speed` of object `i` (0.0 for an index out of range).
    pub fn speed(&self, i: usize) -> f64 {
        self.speeds.get(i).copied().unwrap_or(0.0)
    }

    /// `objects_heading` of object `i` (0.0 for an index out of range).
    pub fn heading(&self, i: usize) -> f64 {
        self.headings.get(i).copied().unwrap_or(0.0)
    }

    /// Whether bot object `i` (index into [`World::objects`]) is pausing at `sim_time`.
    pub fn is_paused(&self, i: usize, sim_time: f64) -> bool {
        i.checked_sub(self.num_obstacles())
            .and_then(|k| self.bots.get(k))
            .and_then(|b| b.pause)
            .is_some_and(|(_, end)| sim_time < end)
    }

    /// Checks the agent's footprint (0.3235 × 0.1961 m centred on base_link) against every
    /// crash footprint with the **exact** rectangle–rectangle test ([`OrientedRect::overlaps`],
    /// separating axes). The simapp instead asks whether any corner of one rectangle lies inside
    /// the other, which misses crossings where no corner is inside (e.g. a thin diamond across
    /// a box); we detect those too.
    ///
    /// `agent_s` is the agent's centreline arc (current direction). A bot whose arc is behind
    /// the agent's (wrapped `bot_s − agent_s` in (−L/2, L/2] is < 0) hit the agent from behind:
    /// that is not a crash, and the bot pauses for `PENALTY_SECONDS` from `sim_time` (a hit
    /// while it already pauses does not extend the pause). Otherwise the agent ran into the bot:
    /// a crash. Any crash takes precedence over hits from behind; the lowest index is reported.
    pub fn check_collision(&mut self, track: &Track, agent: &OrientedRect, agent_s: f64, sim_time: f64) -> Collision {
        let length = track.length();
        let first_bot = self.num_obstacles();
        let mut behind: Option<usize> = None;
        for (i, fp) in self.footprints.iter().enumerate() {
            if !overlaps_fast(agent, fp) {
                continue;
            }
            if i < first_bot {
                return Collision::Crashed { object: i };
            }
            if wrap_arc(self.arcs[i] - agent_s, length) < 0.0 {
                behind.get_or_insert(i);
            } else {
                return Collision::Crashed { object: i };
            }
        }
        let Some(first) = behind else {
            return Collision::None;
        };
        // Pause every bot that hit the agent from behind (usually just one).
        let penalty = self.bot_params.penalty_seconds;
        for k in 0..self.bots.len() {
            let i = first_bot + k;
            if i < first || !overlaps_fast(agent, &self.footprints[i]) {
                continue;
            }
            let bot = &mut self.bots[k];
            if bot.pause.is_none() && penalty > 0.0 {
                bot.pause = Some((sim_time, sim_time + penalty));
            }
        }
        Collision::HitFromBehind { bot: first }
    }

    /// Signed centreline arc distance (wrapped into (−L/2, L/2], positive = ahead in the
    /// driving direction) from start distance `s` to the nearest object, and that object's
    /// lane; `None` without objects. The start rule moves the agent to the opposite lane when
    /// `|distance| < CLOSEST_OBJ_GAP`.
    pub fn nearest_object_along(&self, track: &Track, s: f64) -> Option<(f64, Lane)> {
        let length = track.length();
        self.arcs
            .iter()
            .zip(&self.lanes)
            .map(|(&d, &lane)| (wrap_arc(d - s, length), lane))
            .min_by(|a, b| a.0.abs().total_cmp(&b.0.abs()))
    }
}

#[cfg(test)]
mod tests;
