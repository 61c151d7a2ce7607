//! A racing line for a track: the minimum-curvature line (in the spirit of Rémi Coulom's
//! K1999), then the fastest speed profile along it under grip and acceleration limits.
//!
//! **The line.** The road is cut into cross-sections every [`RacingLineOptions::spacing`]
//! metres of centreline, each the segment between the inner and outer border points of the
//! track file's rows (interpolated between rows, so both ends lie on the border polylines).
//! A point of the line is one position (its lane α_i) on each section, within the part of
//! the section that keeps the margin. The line minimises Σ κ_i², κ_i the Menger curvature of
//! point i and its two neighbours (the circle through them), over those box constraints: the
//! "minimum curvature" formulation of Braghin et al. (2008) and TUM's
//! global_racetrajectory_optimization, and the line K1999 (Coulom's 2002 thesis; the TORCS
//! robot `K1999.cpp`) approximates by curvature smoothing. On a closed loop it swings wide
//! before a corner, clips the apex and runs out wide again; on a ring it is the outermost
//! circle. Two deterministic, dependency-free solvers run in turn:
//!
//! 1. projected Gauss–Seidel with over-relaxation, coarse to fine (every 16th section, then
//!    every 8th, …, then all; each level starts from the coarser one's lanes, interpolated),
//!    which settles the line's short-wavelength shape quickly (`min_curvature`);
//! 2. projected Gauss–Newton (Bertsekas' projected Newton method with the Gauss–Newton
//!    Hessian 2JᵀJ, re-linearised every iteration, a cyclic pentadiagonal system solved in
//!    O(n)), which settles the long wavelengths Gauss–Seidel is slow on, until an iteration
//!    moves no point by more than [`NEWTON_MOVE`] (a nanometre; 40–50 iterations on the
//!    project's tracks) (`polish`).
//!
//! The minimum-curvature line is not the minimum-time line: it is longer than a line that
//! cuts the inside. On DeepRacer's tight tracks, where the corner speed √(a·r) grows only
//! with the square root of the radius, the inside-hugging line K1999's smoothing gave before
//! was the quicker lap of the two (docs/racing_line.md gives both).
//!
//! **The margin.** Every point stays at least [`RacingLineOptions::margin`] from both border
//! polylines, measured as the true distance to the border (the sections are not always at
//! right angles to it): half the car's footprint width plus [`SAFETY_MARGIN`], so that the
//! car's body, centred on the line, stays on the road. A road narrower than twice the margin
//! anywhere is a [`RacingLineError::TooNarrow`].
//!
//! **The speed.** `v = min(v_max, √(a_lat / |κ|))` at each point, then a forward pass that
//! limits speed gains to `√(v² + 2·a_accel·ds)` and a backward one that limits losses to
//! braking at `a_brake`, both starting from the slowest point and going once round the loop
//! (the slowest point's speed can only be the curvature limit, so one lap settles it). The
//! lap time is `Σ 2·ds / (v_i + v_{i+1})` (constant acceleration on each piece).
//!
//! Everything is deterministic: fixed sweep and iteration orders, no randomness, no threads.

use super::Track;
use crate::car::dynamic::GRAVITY;
use crate::car::CarParams;
use crate::geometry::Vec2;

/// Added to the car's half width to make the default margin, metres: room for the car's
/// yaw relative to the line and for steering that does not follow the line exactly.
pub const SAFETY_MARGIN: f64 = 0.05;

/// Fewest cross-sections a line has, however short the track or coarse the spacing: the
/// coarse-to-fine descent needs a handful of points per level and the speed profile needs some resolution.
pub const MIN_SECTIONS: usize = 32;

/// Most cross-sections: 20 000 at the default 5 cm is a 1 km track, far beyond any
/// DeepRacer track; it bounds the cost of a tiny `spacing` on user input.
pub const MAX_SECTIONS: usize = 20_000;

/// Why a racing line could not be computed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RacingLineError {
    /// The road is narrower than twice the margin somewhere: no line can keep the margin.
    #[error(
        "track {track:?}: the road is {width:.3} m wide {distance:.2} m along the centreline, too narrow for a \
         racing line {margin:.3} m from both borders (the margin is half the car's width plus a safety \
         margin); a margin below {max_margin:.3} m would fit"
    )]
    TooNarrow {
        track: String,
        /// The section's width (inner to outer border point), metres.
        width: f64,
        /// Centreline distance of the section, metres.
        distance: f64,
        margin: f64,
        /// The largest margin every section of the track allows (half its narrowest width).
        max_margin: f64,
    },
    /// An option out of its range.
    #[error("racing line option `{name}` = {value}: {expected}")]
    InvalidOption {
        name: &'static str,
        value: f64,
        expected: &'static str,
    },
}

/// How the line and its speed profile are computed. [`Default`] is [`Self::for_car`] of the
/// default car.
#[derive(Debug, Clone, PartialEq)]
pub struct RacingLineOptions {
    /// Least distance from the line to either border, metres.
    pub margin: f64,
    /// Centreline distance between cross-sections, metres (the line's point spacing is
    /// about this on average).
    pub spacing: f64,
    /// Highest speed, m/s.
    pub max_speed: f64,
    /// Highest lateral (centripetal) acceleration, m/s².
    pub max_lateral_accel: f64,
    /// Highest forward acceleration, m/s².
    pub max_accel: f64,
    /// Highest braking deceleration, m/s² (positive).
    pub max_brake: f64,
}

impl RacingLineOptions {
    /// Limits taken from a car: margin = half its footprint width + [`SAFETY_MARGIN`];
    /// top speed = its speed command limit (DeepRacer's 4 m/s); lateral, forward and braking
    /// accelerations = μ·g of its dynamic model's tyres (0.8 · 9.81 = 7.85 m/s² with the
    /// calibrated μ = 0.8), the grip beyond which the dynamic car slides. The kinematic model has
    /// no grip limit and its speed lag allows more, so the dynamic car is the binding one.
    pub fn for_car(car: &CarParams) -> Self {
        let grip = car.dynamics.friction * GRAVITY;
        RacingLineOptions {
            margin: 0.5 * car.footprint_width + SAFETY_MARGIN,
            spacing: 0.05,
            max_speed: car.max_speed,
            max_lateral_accel: grip,
            max_accel: grip,
            max_brake: grip,
        }
    }

    /// Checks every option is a finite number in its range.
    pub fn validate(&self) -> Result<(), RacingLineError> {
        let check = |name, value: f64, ok: bool, expected| {
            if value.is_finite() && ok {
                Ok(())
            } else {
                Err(RacingLineError::InvalidOption { name, value, expected })
            }
        };
        check("margin", self.margin, self.margin >= 0.0, "must be a distance ≥ 0 m")?;
        check(
            "spacing",
            self.spacing,
            (0.005..=1.0).contains(&self.spacing),
            "must be between 0.005 and 1 m",
        )?;
        check(
            "max_speed",
            self.max_speed,
            self.max_speed > 0.0,
            "must be a speed > 0 m/s",
        )?;
        for (name, v) in [
            ("max_lateral_accel", self.max_lateral_accel),
            ("max_accel", self.max_accel),
            ("max_brake", self.max_brake),
        ] {
            check(name, v, v > 0.0, "must be an acceleration > 0 m/s²")?;
        }
        Ok(())
    }
}

impl Default for RacingLineOptions {
    fn default() -> Self {
        Self::for_car(&CarParams::default())
    }
}

/// One point of a racing line.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RacingLinePoint {
    pub x: f64,
    pub y: f64,
    /// Distance along the line from its first point, metres.
    pub distance: f64,
    /// Signed distance from the centreline, metres, + to the left of the driving direction.
    pub offset: f64,
    /// Signed curvature, 1/m, + turning left.
    pub curvature: f64,
    /// Speed of the profile, m/s.
    pub speed: f64,
}

impl RacingLinePoint {
    pub fn pos(&self) -> Vec2 {
        Vec2::new(self.x, self.y)
    }
}

/// A closed line round a track with its speed profile. The first point is on the start
/// line (the section at centreline distance 0); the line runs in the track's driving
/// direction and closes from the last point back to the first.
#[derive(Debug, Clone, PartialEq)]
pub struct RacingLine {
    /// The track's name.
    pub track: String,
    /// Whether the track was the reversed direction.
    pub reversed: bool,
    pub points: Vec<RacingLinePoint>,
    /// Length of the closed line, metres.
    pub length: f64,
    /// Time of one lap at the speed profile, seconds.
    pub lap_time: f64,
    pub options: RacingLineOptions,
}

/// The CSV header of [`RacingLine::write_csv`]: snake_case, as DeepRacer tooling names columns.
pub const RACING_LINE_CSV_HEADER: &str = "x,y,distance,offset,curvature,speed";

/// One cross-section of the road: the segment from the inner to the outer border point and
/// the part of it at least the margin from both borders.
#[derive(Debug, Clone, Copy)]
struct Section {
    inner: Vec2,
    outer: Vec2,
    /// Feasible lane range: the point `inner + t·(outer − inner)` keeps the margin for
    /// `lo ≤ t ≤ hi`.
    lo: f64,
    hi: f64,
}

impl Section {
    fn at(&self, t: f64) -> Vec2 {
        self.inner.lerp(self.outer, t)
    }
}

impl RacingLine {
    /// The minimum-curvature line of `track` (in its driving direction) with its speed
    /// profile.
    pub fn compute(track: &Track, opts: &RacingLineOptions) -> Result<RacingLine, RacingLineError> {
        opts.validate()?;
        let (sections, centre_t) = sections(track, opts)?;
        let mut lane = centre_t;
        min_curvature(&sections, &mut lane);
        polish(&sections, &mut lane);
        let pts: Vec<Vec2> = sections.iter().zip(&lane).map(|(s, &t)| s.at(t)).collect();
        Ok(Self::from_points(track, pts, opts))
    }

    /// The centreline through the track's waypoints, with the speed profile under the same
    /// limits: what the racing line is measured against. Its curvature is that of the circle
    /// through each waypoint and its neighbours, as DeepRacer reward functions compute it
    /// (points sampled between waypoints would see the polyline's corners as kinks).
    pub fn centreline(track: &Track, opts: &RacingLineOptions) -> Result<RacingLine, RacingLineError> {
        opts.validate()?;
        Ok(Self::from_points(track, track.center().ring().to_vec(), opts))
    }

    fn from_points(track: &Track, pts: Vec<Vec2>, opts: &RacingLineOptions) -> RacingLine {
        let n = pts.len();
        let curvature: Vec<f64> = loop_curvatures(&pts).collect();
        // ds[i]: from point i to point i + 1 (the last closes the loop).
        let ds: Vec<f64> = (0..n).map(|i| pts[i].dist(pts[(i + 1) % n])).collect();
        let (speed, lap_time) = speed_profile(&curvature, &ds, opts);
        let centre = track.center();
        let mut distance = 0.0;
        let points = (0..n)
            .map(|i| {
                let p = pts[i];
                let proj = centre.project(p);
                let side = centre.direction_at(proj.s).cross(p - proj.point);
                let point = RacingLinePoint {
                    x: p.x,
                    y: p.y,
                    distance,
                    offset: proj.dist.copysign(side),
                    curvature: curvature[i],
                    speed: speed[i],
                };
                distance += ds[i];
                point
            })
            .collect();
        RacingLine {
            track: track.name().to_string(),
            reversed: track.is_reversed(),
            points,
            length: ds.iter().sum(),
            lap_time,
            options: opts.clone(),
        }
    }

    /// The points' positions.
    pub fn positions(&self) -> Vec<Vec2> {
        self.points.iter().map(RacingLinePoint::pos).collect()
    }

    /// ∫|κ| ds round the loop, radians: how much the line turns in all.
    pub fn total_curvature(&self) -> f64 {
        let n = self.points.len();
        (0..n)
            .map(|i| {
                // Half of each neighbouring piece belongs to point i.
                let prev = self.points[(i + n - 1) % n].pos();
                let next = self.points[(i + 1) % n].pos();
                let p = self.points[i].pos();
                self.points[i].curvature.abs() * 0.5 * (p.dist(prev) + p.dist(next))
            })
            .sum()
    }

    /// Writes the line as CSV: [`RACING_LINE_CSV_HEADER`], then one row per point.
    pub fn write_csv(&self, w: &mut impl std::io::Write) -> std::io::Result<()> {
        writeln!(w, "{RACING_LINE_CSV_HEADER}")?;
        for p in &self.points {
            writeln!(
                w,
                "{:.4},{:.4},{:.4},{:.4},{:.5},{:.4}",
                p.x, p.y, p.distance, p.offset, p.curvature, p.speed
            )?;
        }
        Ok(())
    }
}

/// How many cross-sections `track` gets: one every `spacing` metres, within the bounds.
fn section_count(track: &Track, opts: &RacingLineOptions) -> usize {
    let n = (track.length() / opts.spacing).round();
    (n as usize).clamp(MIN_SECTIONS, MAX_SECTIONS)
}

/// The road's cross-sections, evenly spaced along the centreline from its start, with each
/// one's feasible lane range, and the lane of the centreline on each (where the descent
/// starts).
fn sections(track: &Track, opts: &RacingLineOptions) -> Result<(Vec<Section>, Vec<f64>), RacingLineError> {
    let n = section_count(track, opts);
    let (c, inner, outer) = (track.center(), track.inner_border(), track.outer_border());
    let (cp, ip, op) = (c.points(), inner.points(), outer.points());
    let mut out = Vec::with_capacity(n);
    let mut centre_t = Vec::with_capacity(n);
    let mut narrowest = f64::INFINITY;
    let mut too_narrow = None;
    for j in 0..n {
        let s = j as f64 * c.length() / n as f64;
        // The rows' centre, inner and outer points correspond, so the same fraction of the
        // same row interval gives a section whose ends lie on both border polylines.
        let (k, f) = c.segment_fraction(s);
        let (a, b) = (ip[k].lerp(ip[k + 1], f), op[k].lerp(op[k + 1], f));
        let centre = cp[k].lerp(cp[k + 1], f);
        let w = b - a;
        let t_centre = if w.norm_sq() > 0.0 {
            ((centre - a).dot(w) / w.norm_sq()).clamp(0.0, 1.0)
        } else {
            0.5
        };
        let clearance = |t: f64| {
            let p = a.lerp(b, t);
            inner.project(p).dist.min(outer.project(p).dist)
        };
        // The margin is a true distance to the borders, found on a grid of the section and
        // refined by bisection at both ends of the feasible run around the best point.
        const GRID: usize = 64;
        let vals: Vec<f64> = (0..=GRID).map(|g| clearance(g as f64 / GRID as f64)).collect();
        let best = (0..=GRID).fold(0, |b, g| if vals[g] > vals[b] { g } else { b });
        narrowest = narrowest.min(vals[best]);
        if vals[best] < opts.margin {
            too_narrow.get_or_insert((w.norm(), s));
            out.push(Section {
                inner: a,
                outer: b,
                lo: 0.5,
                hi: 0.5,
            });
            centre_t.push(0.5);
            continue;
        }
        let mut lo_g = best;
        while lo_g > 0 && vals[lo_g - 1] >= opts.margin {
            lo_g -= 1;
        }
        let mut hi_g = best;
        while hi_g < GRID && vals[hi_g + 1] >= opts.margin {
            hi_g += 1;
        }
        let refine = |mut ok: f64, mut bad: f64| {
            for _ in 0..30 {
                let mid = 0.5 * (ok + bad);
                if clearance(mid) >= opts.margin {
                    ok = mid;
                } else {
                    bad = mid;
                }
            }
            ok
        };
        let g = |i: usize| i as f64 / GRID as f64;
        let lo = if lo_g > 0 { refine(g(lo_g), g(lo_g - 1)) } else { 0.0 };
        let hi = if hi_g < GRID { refine(g(hi_g), g(hi_g + 1)) } else { 1.0 };
        out.push(Section {
            inner: a,
            outer: b,
            lo,
            hi,
        });
        centre_t.push(t_centre.clamp(lo, hi));
    }
    if let Some((width, distance)) = too_narrow {
        return Err(RacingLineError::TooNarrow {
            track: track.name().to_string(),
            width,
            distance,
            margin: opts.margin,
            max_margin: narrowest.max(0.0),
        });
    }
    Ok((out, centre_t))
}

/// Signed Menger curvature of the turn a → b → c, 1/m: 4·area / (product of the sides),
/// positive when it turns left. Zero for coincident points.
pub fn menger(a: Vec2, b: Vec2, c: Vec2) -> f64 {
    let d = (b - a).norm() * (c - b).norm() * (c - a).norm();
    if d <= 0.0 {
        return 0.0;
    }
    2.0 * (b - a).cross(c - a) / d
}

/// The lateral step of the numerical derivatives in `min_curvature`, metres.
const DERIV_STEP: f64 = 1e-5;

/// `min_curvature` stops the finest level when no point moved more than this in a sweep,
/// metres.
const CONVERGED_MOVE: f64 = 1e-5;

/// The same for the coarser levels, which only give the finest one its start, metres.
const COARSE_MOVE: f64 = 1e-4;

/// Over-relaxation of each point's Newton step (successive over-relaxation: 1 is plain
/// Gauss–Seidel; between 1 and 2 the 1-D quadratic still decreases, and the slow,
/// long-wavelength part of the error settles in several times fewer sweeps).
const OMEGA: f64 = 1.6;

/// Most Gauss–Seidel sweeps `min_curvature` makes on one level: a bound that the tracks'
/// levels stay below (they take up to a few thousand cheap sweeps at the coarse levels), so
/// that a pathological road cannot make the command hang.
const MAX_SWEEPS: usize = 20_000;

/// κ_i of every point of the closed polyline `pts`: the Menger curvature of point i and its
/// two neighbours, 1/m.
fn loop_curvatures(pts: &[Vec2]) -> impl Iterator<Item = f64> + '_ {
    let n = pts.len();
    (0..n).map(move |i| menger(pts[(i + n - 1) % n], pts[i], pts[(i + 1) % n]))
}

/// The objective: Σ κ_i² over the closed polyline `pts` ([`loop_curvatures`]), 1/m²; the
/// line search evaluates it per trial step, so it allocates nothing.
fn curvature_cost(pts: &[Vec2]) -> f64 {
    loop_curvatures(pts).map(|k| k * k).sum()
}

/// The minimum-curvature line: the lanes `lane[i] ∈ [lo_i, hi_i]` that minimise Σ κ_i²
/// (Menger curvature of each point and its neighbours), by projected Gauss–Seidel with
/// over-relaxation, coarse to fine. On each level (every `step`-th section, step halving
/// from 16 down to 1) every point in turn, its neighbours held, moves along its section by
/// [`OMEGA`] times the Newton step on the three curvature terms it appears in (central
/// differences of [`DERIV_STEP`]), clamped to the section's feasible range and halved until
/// those terms decrease. Sweeps repeat until no point moves more than [`COARSE_MOVE`]
/// ([`CONVERGED_MOVE`] on the finest level) in a sweep, or [`MAX_SWEEPS`]; the points between
/// a level's points then start from lanes interpolated between them. `lane` holds the start
/// and receives the result.
fn min_curvature(sections: &[Section], lane: &mut [f64]) {
    let n = sections.len();
    let mut pts: Vec<Vec2> = sections.iter().zip(lane.iter()).map(|(s, &t)| s.at(t)).collect();
    let width: Vec<f64> = sections.iter().map(|s| s.inner.dist(s.outer).max(1e-9)).collect();
    // The coarsest level has at least 16 points and chords of at most 16 sections.
    let mut step = 16usize;
    while step > 1 && n / step < 16 {
        step /= 2;
    }
    loop {
        let coarse: Vec<usize> = (0..=(n - step) / step).map(|k| k * step).collect();
        let m = coarse.len();
        for _ in 0..MAX_SWEEPS {
            let mut moved: f64 = 0.0;
            for k in 0..m {
                let at = |d: isize| coarse[(k as isize + d).rem_euclid(m as isize) as usize];
                let (pp, p, i, nx, nn) = (at(-2), at(-1), coarse[k], at(1), at(2));
                let s = &sections[i];
                let (a, b, c, d) = (pts[pp], pts[p], pts[nx], pts[nn]);
                // The three terms that depend on point i, as a function of its lane.
                let cost = |t: f64| {
                    let q = s.at(t);
                    menger(a, b, q).powi(2) + menger(b, q, c).powi(2) + menger(q, c, d).powi(2)
                };
                let t0 = lane[i];
                let h = DERIV_STEP / width[i];
                let (f0, fp, fm) = (cost(t0), cost(t0 + h), cost(t0 - h));
                let g = (fp - fm) / (2.0 * h);
                let curv = (fp - 2.0 * f0 + fm) / (h * h);
                let mut dt = if curv > 0.0 { -OMEGA * g / curv } else { -g.signum() };
                let mut t = t0;
                for _ in 0..30 {
                    let cand = (t0 + dt).clamp(s.lo, s.hi);
                    if cost(cand) < f0 {
                        t = cand;
                        break;
                    }
                    dt *= 0.5;
                }
                if t != t0 {
                    moved = moved.max((t - t0).abs() * width[i]);
                    lane[i] = t;
                    pts[i] = s.at(t);
                }
            }
            let tol = if step == 1 { CONVERGED_MOVE } else { COARSE_MOVE };
            if moved < tol {
                break;
            }
        }
        if step == 1 {
            break;
        }
        // Points between consecutive coarse points (the last pair wraps to 0) start on the
        // straight line between them, in lane terms.
        for k in 0..m {
            let (a, b) = (coarse[k], coarse[(k + 1) % m]);
            let span = if b > a { b - a } else { b + n - a };
            for d in 1..span {
                let x = d as f64 / span as f64;
                let i = (a + d) % n;
                let s = &sections[i];
                lane[i] = ((1.0 - x) * lane[a] + x * lane[b]).clamp(s.lo, s.hi);
                pts[i] = s.at(lane[i]);
            }
        }
        step /= 2;
    }
}

/// Most projected Gauss–Newton iterations of `polish`; the tracks need a few dozen.
const MAX_NEWTON: usize = 200;

/// `polish` stops when an iteration moves no point more than this, metres.
const NEWTON_MOVE: f64 = 1e-9;

/// Finishes `min_curvature`'s descent with projected Gauss–Newton (Bertsekas' projected
/// Newton method with the Gauss–Newton Hessian): linearise every κ_i in the three lanes it
/// depends on (central differences), hold the points at a bound whose gradient pushes them
/// out, solve `2JᵀJ d = −∇Σκ²` for the others (a cyclic pentadiagonal system, by an
/// envelope Cholesky factorisation in O(n)), and step along `d`, projected onto the boxes
/// and halved until Σκ² decreases. Gauss–Seidel is quick on short wavelengths and slow on
/// the long ones, where this is exact, so the pair converges in well under a second.
fn polish(sections: &[Section], lane: &mut [f64]) {
    let n = sections.len();
    let width: Vec<f64> = sections.iter().map(|s| s.inner.dist(s.outer).max(1e-9)).collect();
    let at = |i: usize, d: isize| (i as isize + d).rem_euclid(n as isize) as usize;
    let place = |lane: &[f64]| -> Vec<Vec2> { sections.iter().zip(lane).map(|(s, &t)| s.at(t)).collect() };
    let mut pts = place(lane);
    let mut cost = curvature_cost(&pts);
    for _ in 0..MAX_NEWTON {
        // jac[i][c]: ∂κ_i / ∂lane[i + c − 1].
        let kappa: Vec<f64> = loop_curvatures(&pts).collect();
        let jac: Vec<[f64; 3]> = (0..n)
            .map(|i| {
                let mut row = [0.0; 3];
                for (c, r) in row.iter_mut().enumerate() {
                    let j = at(i, c as isize - 1);
                    let h = DERIV_STEP / width[j];
                    let mut tri = [pts[at(i, -1)], pts[i], pts[at(i, 1)]];
                    tri[c] = sections[j].at(lane[j] + h);
                    let up = menger(tri[0], tri[1], tri[2]);
                    tri[c] = sections[j].at(lane[j] - h);
                    *r = (up - menger(tri[0], tri[1], tri[2])) / (2.0 * h);
                }
                row
            })
            .collect();
        // ∂κ_i/∂lane[j] is jac[i][j − i + 1]; lane j appears in κ_{j−1}, κ_j, κ_{j+1}.
        let d_of = |i: usize, j: usize| {
            let c = (j + n + 1 - i) % n;
            if c < 3 {
                jac[i][c]
            } else {
                0.0
            }
        };
        let grad: Vec<f64> = (0..n)
            .map(|j| (-1..=1).map(|e| 2.0 * kappa[at(j, e)] * d_of(at(j, e), j)).sum())
            .collect();
        let fixed: Vec<bool> = (0..n)
            .map(|j| {
                let s = &sections[j];
                ((lane[j] - s.lo) * width[j] < 1e-6 && grad[j] > 0.0)
                    || ((s.hi - lane[j]) * width[j] < 1e-6 && grad[j] < 0.0)
            })
            .collect();
        // band[j][e] = H[j][j + e], e = 0..=2, H = 2JᵀJ over the free lanes.
        let band: Vec<[f64; 3]> = (0..n)
            .map(|j| {
                let mut row = [0.0; 3];
                for (e, r) in row.iter_mut().enumerate() {
                    let k = at(j, e as isize);
                    if fixed[j] || fixed[k] {
                        *r = if e == 0 { 1.0 } else { 0.0 };
                        continue;
                    }
                    // κ_i that depend on both j and k: i from k − 1 to j + 1.
                    *r = (e as isize - 1..=1)
                        .map(|o| {
                            let i = at(j, o);
                            2.0 * d_of(i, j) * d_of(i, k)
                        })
                        .sum();
                    if e == 0 {
                        *r += 1e-12;
                    }
                }
                row
            })
            .collect();
        let rhs: Vec<f64> = (0..n).map(|j| if fixed[j] { 0.0 } else { -grad[j] }).collect();
        let Some(step) = solve_cyclic_penta(&band, &rhs) else {
            break;
        };
        let mut scale = 1.0;
        let mut accepted = None;
        for _ in 0..40 {
            let cand: Vec<f64> = (0..n)
                .map(|j| (lane[j] + scale * step[j]).clamp(sections[j].lo, sections[j].hi))
                .collect();
            let cand_pts = place(&cand);
            let c = curvature_cost(&cand_pts);
            if c < cost {
                accepted = Some((cand, cand_pts, c));
                break;
            }
            scale *= 0.5;
        }
        let Some((cand, cand_pts, c)) = accepted else {
            break;
        };
        let moved = (0..n).map(|j| (cand[j] - lane[j]).abs() * width[j]).fold(0.0, f64::max);
        lane.copy_from_slice(&cand);
        pts = cand_pts;
        cost = c;
        if moved < NEWTON_MOVE {
            break;
        }
    }
}

/// Solves `H x = b` for a symmetric positive definite cyclic pentadiagonal `H` given as
/// `band[j][e] = H[j][(j + e) mod n]`, e = 0..=2, by Cholesky factorisation in envelope
/// form: rows hold their entries from the first non-zero column, which is two before the
/// diagonal except in the last two rows (they reach column 0 through the wrap), so the
/// factor has no fill outside that envelope. `None` if `H` is not positive definite.
fn solve_cyclic_penta(band: &[[f64; 3]], b: &[f64]) -> Option<Vec<f64>> {
    let n = band.len();
    let first = |i: usize| if i + 2 >= n { 0 } else { i.saturating_sub(2) };
    let entry = |i: usize, j: usize| {
        // H[i][j] for j ≤ i.
        let d = i - j;
        if d <= 2 {
            band[j][d]
        } else if n - d <= 2 {
            band[i][n - d]
        } else {
            0.0
        }
    };
    let mut l: Vec<Vec<f64>> = (0..n).map(|i| vec![0.0; i - first(i) + 1]).collect();
    for i in 0..n {
        for j in first(i)..=i {
            let mut sum = entry(i, j);
            for k in first(i).max(first(j))..j {
                sum -= l[i][k - first(i)] * l[j][k - first(j)];
            }
            if j == i {
                if sum.is_nan() || sum <= 0.0 {
                    return None;
                }
                l[i][i - first(i)] = sum.sqrt();
            } else {
                l[i][j - first(i)] = sum / l[j][j - first(j)];
            }
        }
    }
    let mut y = b.to_vec();
    for i in 0..n {
        for k in first(i)..i {
            y[i] -= l[i][k - first(i)] * y[k];
        }
        y[i] /= l[i][i - first(i)];
    }
    for i in (0..n).rev() {
        y[i] /= l[i][i - first(i)];
        for k in first(i)..i {
            y[k] -= l[i][k - first(i)] * y[i];
        }
    }
    Some(y)
}

/// The fastest speeds at points with curvature `curvature` and spacing `ds` (`ds[i]` from
/// point i to i + 1, the last back to 0) under `opts`' limits, and the lap time.
pub fn speed_profile(curvature: &[f64], ds: &[f64], opts: &RacingLineOptions) -> (Vec<f64>, f64) {
    let n = curvature.len();
    let mut v: Vec<f64> = curvature
        .iter()
        .map(|k| {
            let k = k.abs();
            if k > 0.0 {
                (opts.max_lateral_accel / k).sqrt().min(opts.max_speed)
            } else {
                opts.max_speed
            }
        })
        .collect();
    if n == 0 {
        return (v, 0.0);
    }
    // The slowest point cannot be made slower by either pass, so a lap from it settles all.
    let start = (0..n).fold(0, |b, i| if v[i] < v[b] { i } else { b });
    for k in 0..n {
        let i = (start + k) % n;
        let j = (i + 1) % n;
        v[j] = v[j].min((v[i] * v[i] + 2.0 * opts.max_accel * ds[i]).sqrt());
    }
    let start = (0..n).fold(0, |b, i| if v[i] < v[b] { i } else { b });
    for k in 0..n {
        let j = (start + n - k) % n;
        let i = (j + n - 1) % n;
        v[i] = v[i].min((v[j] * v[j] + 2.0 * opts.max_brake * ds[i]).sqrt());
    }
    let lap = (0..n).map(|i| 2.0 * ds[i] / (v[i] + v[(i + 1) % n])).sum();
    (v, lap)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::track::LoadOptions;

    fn builtin(name: &str) -> Track {
        Track::builtin(name, LoadOptions::default()).unwrap()
    }

    /// A CCW ring of `n` rows: centre radius `r`, road `width` wide.
    fn ring(r: f64, width: f64, n: usize) -> Track {
        let rows = (0..=n)
            .map(|k| {
                let a = std::f64::consts::TAU * (k % n) as f64 / n as f64;
                let (s, c) = a.sin_cos();
                let (ri, ro) = (r - 0.5 * width, r + 0.5 * width);
                [r * c, r * s, ri * c, ri * s, ro * c, ro * s]
            })
            .collect();
        Track::from_rows("ring", "ring", rows, LoadOptions::default()).unwrap()
    }

    /// Checks every point, and the middle of every piece between points, against the
    /// track's own borders: on the road and at least `margin − slack` from both.
    fn assert_inside(track: &Track, line: &RacingLine, slack: f64) {
        let pts = line.positions();
        let n = pts.len();
        let m = line.options.margin;
        for i in 0..n {
            for (what, p, tol) in [
                ("point", pts[i], 1e-9),
                ("mid-piece", pts[i].lerp(pts[(i + 1) % n], 0.5), slack),
            ] {
                let d_in = track.inner_border().project_brute_force(p).dist;
                let d_out = track.outer_border().project_brute_force(p).dist;
                assert!(
                    track.on_road_exact(p),
                    "{}: {what} {i} {p:?} is off the road",
                    track.name()
                );
                assert!(
                    d_in >= m - tol && d_out >= m - tol,
                    "{}: {what} {i} is {d_in:.4} m from the inner and {d_out:.4} m from the outer border (margin {m})",
                    track.name()
                );
            }
        }
    }

    #[test]
    fn line_keeps_the_margin_on_the_project_tracks() {
        for name in ["reInvent2019_wide", "reInvent2019_track", "Vegas_track"] {
            let track = builtin(name);
            let line = RacingLine::compute(&track, &RacingLineOptions::default()).unwrap();
            assert_inside(&track, &line, 1e-3);
            assert_inside(
                &track.reversed(),
                &RacingLine::compute(&track.reversed(), &line.options).unwrap(),
                1e-3,
            );
        }
    }

    #[test]
    fn line_turns_less_and_laps_faster_than_the_centreline() {
        for name in ["reInvent2019_track", "Vegas_track", "reInvent2019_wide"] {
            let track = builtin(name);
            let opts = RacingLineOptions::default();
            let line = RacingLine::compute(&track, &opts).unwrap();
            let centre = RacingLine::centreline(&track, &opts).unwrap();
            let max_k = |l: &RacingLine| l.points.iter().map(|p| p.curvature.abs()).fold(0.0, f64::max);
            // It minimises ∫κ² (its turning ∫|κ|ds is at least 2π on any loop, and lower
            // than the centreline's wiggles, but that is not what it minimises).
            assert!(
                bending(&line) < 0.8 * bending(&centre),
                "{name}: ∫κ²ds {} vs the centreline's {}",
                bending(&line),
                bending(&centre)
            );
            assert!(
                line.total_curvature() < centre.total_curvature(),
                "{name}: ∫|κ|ds {} vs the centreline's {}",
                line.total_curvature(),
                centre.total_curvature()
            );
            assert!(
                max_k(&line) < max_k(&centre),
                "{name}: max |κ| {} vs {}",
                max_k(&line),
                max_k(&centre)
            );
            assert!(
                line.lap_time < 0.95 * centre.lap_time,
                "{name}: lap {} s vs the centreline's {} s",
                line.lap_time,
                centre.lap_time
            );
            // It uses the road: somewhere within a centimetre of the margin on each side.
            let half = 0.5 * 1.066 - opts.margin;
            let most = |sign: f64| line.points.iter().map(|p| sign * p.offset).fold(f64::MIN, f64::max);
            if name != "reInvent2019_wide" {
                assert!(
                    most(1.0) > half - 0.01 && most(-1.0) > half - 0.01,
                    "{name}: {} {}",
                    most(1.0),
                    most(-1.0)
                );
            }
        }
    }

    #[test]
    fn on_a_ring_the_line_is_the_outer_circle_at_the_margin() {
        // Every concentric circle has constant curvature 1/r, so Σκ² is least on the largest
        // one the margin allows: the outer border less the margin.
        // Small enough that the corner speed stays under the 4 m/s top speed.
        let (r, width) = (1.5, 1.0);
        let track = ring(r, width, 180);
        let opts = RacingLineOptions::default();
        let line = RacingLine::compute(&track, &opts).unwrap();
        let want = r + 0.5 * width - opts.margin;
        for p in &line.points {
            // The border is a 180-gon, so the margin is to its edges, within r(1 − cos 1°).
            let rad = p.pos().norm();
            assert!((rad - want).abs() < 2e-3, "radius {rad} vs {want}");
            assert!(
                (p.offset - (r - want)).abs() < 2e-3,
                "offset {} (the outside is to the right)",
                p.offset
            );
            assert!((p.curvature - 1.0 / want).abs() < 0.01, "curvature {}", p.curvature);
        }
        // Constant curvature: constant speed √(a r) under 4 m/s, and the lap is 2πr / v.
        let v = (opts.max_lateral_accel * want).sqrt();
        assert!(v < opts.max_speed, "{v}");
        assert!(line.points.iter().all(|p| (p.speed - v).abs() < 0.02));
        let lap = std::f64::consts::TAU * want / v;
        assert!((line.lap_time - lap).abs() < 0.01 * lap, "{} vs {lap}", line.lap_time);
    }

    /// ∫κ² ds of a line, 1/m: Σκ² weighted by each point's share of the length, so that
    /// lines with different point counts (the centreline's are its waypoints) compare.
    fn bending(line: &RacingLine) -> f64 {
        let pts = line.positions();
        let n = pts.len();
        (0..n)
            .map(|i| {
                let ds = 0.5 * (pts[i].dist(pts[(i + n - 1) % n]) + pts[i].dist(pts[(i + 1) % n]));
                line.points[i].curvature.powi(2) * ds
            })
            .sum()
    }

    #[test]
    fn on_a_real_track_the_line_uses_the_width_and_bends_less_than_the_centreline_and_inner_lane() {
        let track = builtin("reInvent2019_track");
        let opts = RacingLineOptions::default();
        let line = RacingLine::compute(&track, &opts).unwrap();
        // Within a centimetre of the margin on both sides, each at several places (runs of
        // points apart by at least a metre of line).
        let (sections, _) = sections(&track, &opts).unwrap();
        let lane: Vec<f64> = line
            .points
            .iter()
            .zip(&sections)
            .map(|(p, s)| (p.pos() - s.inner).dot(s.outer - s.inner) / (s.outer - s.inner).norm_sq())
            .collect();
        let places = |near: &dyn Fn(usize) -> bool| {
            let mut count = 0;
            let mut last = f64::NEG_INFINITY;
            for (i, p) in line.points.iter().enumerate() {
                if near(i) && p.distance - last > 1.0 {
                    count += 1;
                }
                if near(i) {
                    last = p.distance;
                }
            }
            count
        };
        let w = |i: usize| sections[i].inner.dist(sections[i].outer);
        let inner = places(&|i| (lane[i] - sections[i].lo) * w(i) < 0.01);
        let outer = places(&|i| (sections[i].hi - lane[i]) * w(i) < 0.01);
        assert!(
            inner >= 3 && outer >= 3,
            "at the inner margin at {inner} places, the outer at {outer}"
        );

        // Lower ∫κ² ds than the centreline and the inner lane (which the K1999 smoothing this
        // replaced hugged).
        let centre = RacingLine::centreline(&track, &opts).unwrap();
        let lane_line = RacingLine::from_points(&track, track.inner_lane().ring().to_vec(), &opts);
        for (what, other) in [("centreline", &centre), ("inner lane", &lane_line)] {
            assert!(
                bending(&line) < 0.8 * bending(other),
                "∫κ²ds {} vs the {what}'s {}",
                bending(&line),
                bending(other)
            );
        }
    }

    #[test]
    fn speed_profile_obeys_the_limits() {
        // A straight of 10 m between two sharp points: accelerate, cap, brake.
        let mut k = vec![0.0; 200];
        k[0] = 10.0;
        k[100] = 10.0;
        let ds = vec![0.1; 200];
        let opts = RacingLineOptions::default();
        let (v, lap) = speed_profile(&k, &ds, &opts);
        let corner = (opts.max_lateral_accel / 10.0).sqrt();
        assert!((v[0] - corner).abs() < 1e-12 && (v[100] - corner).abs() < 1e-12);
        assert!(v.iter().all(|&s| s <= opts.max_speed + 1e-12));
        assert_eq!(v[50], opts.max_speed);
        for i in 0..200 {
            let j = (i + 1) % 200;
            assert!(v[j] * v[j] <= v[i] * v[i] + 2.0 * opts.max_accel * 0.1 + 1e-9);
            assert!(v[i] * v[i] <= v[j] * v[j] + 2.0 * opts.max_brake * 0.1 + 1e-9);
        }
        assert!(lap > 20.0 / opts.max_speed && lap.is_finite());
    }

    #[test]
    fn deterministic_and_the_reverse_is_the_same_line_backwards() {
        let track = builtin("reInvent2019_track");
        let opts = RacingLineOptions::default();
        let a = RacingLine::compute(&track, &opts).unwrap();
        assert_eq!(a, RacingLine::compute(&track, &opts).unwrap());
        let rev = track.reversed();
        let b = RacingLine::compute(&rev, &opts).unwrap();
        assert!(b.reversed && !a.reversed);
        let fwd = crate::track::TrackLine::new(a.positions());
        let mut worst: f64 = 0.0;
        for p in &b.points {
            worst = worst.max(fwd.project_brute_force(p.pos()).dist);
        }
        assert!(
            worst < 0.005,
            "the reversed line is up to {worst} m from the forward one"
        );
        // Backwards, left is right: offsets and curvatures change sign.
        let near = |p: &RacingLinePoint| {
            a.points
                .iter()
                .min_by(|x, y| x.pos().dist(p.pos()).total_cmp(&y.pos().dist(p.pos())))
                .unwrap()
        };
        for p in b.points.iter().step_by(20) {
            let q = near(p);
            assert!(
                (p.offset + q.offset).abs() < 0.03,
                "offset {} vs {}",
                p.offset,
                q.offset
            );
        }
        assert!((a.length - b.length).abs() < 0.01 * a.length);
        assert!(
            (a.lap_time - b.lap_time).abs() < 0.02 * a.lap_time,
            "{} vs {}",
            a.lap_time,
            b.lap_time
        );
    }

    #[test]
    fn a_road_too_narrow_for_the_margin_is_an_error_naming_the_track() {
        let track = ring(2.0, 0.35, 90);
        let opts = RacingLineOptions {
            margin: 0.2,
            ..Default::default()
        };
        let e = RacingLine::compute(&track, &opts).unwrap_err();
        assert!(matches!(e, RacingLineError::TooNarrow { .. }), "{e:?}");
        let msg = e.to_string();
        assert!(msg.contains("\"ring\"") && msg.contains("0.350 m wide"), "{msg}");
        // The margin it suggests does fit.
        let RacingLineError::TooNarrow { max_margin, .. } = e else {
            unreachable!()
        };
        let ok = RacingLineOptions {
            margin: max_margin - 1e-3,
            ..Default::default()
        };
        assert!(RacingLine::compute(&track, &ok).is_ok());
    }

    #[test]
    fn bad_options_name_the_option() {
        let track = ring(2.0, 1.0, 60);
        for (opts, name) in [
            (
                RacingLineOptions {
                    max_speed: 0.0,
                    ..Default::default()
                },
                "max_speed",
            ),
            (
                RacingLineOptions {
                    spacing: f64::NAN,
                    ..Default::default()
                },
                "spacing",
            ),
            (
                RacingLineOptions {
                    margin: -0.1,
                    ..Default::default()
                },
                "margin",
            ),
            (
                RacingLineOptions {
                    max_brake: -1.0,
                    ..Default::default()
                },
                "max_brake",
            ),
        ] {
            let e = RacingLine::compute(&track, &opts).unwrap_err().to_string();
            assert!(e.contains(&format!("`{name}`")), "{e}");
        }
    }

    #[test]
    fn csv_has_the_header_and_one_row_per_point() {
        let track = ring(2.0, 1.0, 60);
        let line = RacingLine::compute(&track, &RacingLineOptions::default()).unwrap();
        let mut buf = Vec::new();
        line.write_csv(&mut buf).unwrap();
        let text = String::from_utf8(buf).unwrap();
        let mut rows = text.lines();
        assert_eq!(rows.next(), Some(RACING_LINE_CSV_HEADER));
        assert_eq!(rows.count(), line.points.len());
    }
}
