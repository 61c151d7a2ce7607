//! Track loading and the geometric queries the reward parameters are made of.
//!
//! A track file holds one row per waypoint: `[center x, y | inner x, y | outer x, y]`, metres,
//! as a closed loop (the last row repeats the first). This is the AWS `routes/<name>.npy`
//! layout; CSV with the same six columns (and an optional header line) is accepted too.
//!
//! The semantics follow the simapp's `markov/track_geom/track_data.py` (shapely `LinearRing`s):
//! see `shared/reference/deepracer_sim_facts.md` §1–§2 for the sources. A [`Track`] is one
//! driving direction; [`Track::reversed`] gives the other (rows reversed, as the simapp does).
//!
//! A file is user input, so loading bounds its cost and refuses what cannot be a track, each
//! refusal a [`TrackError::Invalid`] naming the file, the row and the limit: more than
//! [`MAX_ROWS`] rows, a coordinate beyond ±[`MAX_COORDINATE`] m, a road narrower than
//! [`MIN_TRACK_WIDTH`] m, fewer than 3 distinct points, an open loop, crossing borders.
//! The lookup grids behind [`TrackLine::project`] and [`Track::on_road`] have capped cell
//! counts, so a large track gets coarser cells (the answers stay exact), not a huge grid.

use crate::geometry::{point_in_ring, segment_dist_sq, segment_param, segments_cross, signed_area, Vec2};
use std::path::Path;
use std::sync::Arc;

/// Why a track could not be loaded. Every variant names the file (or built-in name).
#[derive(Debug, thiserror::Error)]
pub enum TrackError {
    #[error("track file {file}: {problem}")]
    Invalid { file: String, problem: String },
    #[error("cannot read track file {file}: {source}")]
    Io {
        file: String,
        #[source]
        source: std::io::Error,
    },
    #[error("unknown track {name:?}{suggestion}; `racer tracks` lists the {count} built-in tracks, or give a .npy/.csv waypoint file")]
    UnknownBuiltin {
        name: String,
        /// ", did you mean …?" with the closest names, or empty.
        suggestion: String,
        count: usize,
    },
    /// A built-in track with two ends (`Straight_track`): no lap, so no race.
    #[error(
        "track {name:?} is an open drag strip ({waypoints} waypoints, {length:.2} m from end to end), not a \
         closed loop: lap races (time_trial, object_avoidance, head_to_bot) are not supported on it; pick a \
         loop track (`racer tracks` lists them)"
    )]
    OpenTrack {
        name: String,
        waypoints: usize,
        length: f64,
    },
}

/// Largest absolute coordinate a track file may hold, metres. The 127 simapp tracks lie
/// within ±20.1 m and span at most 24.1 m; 1e4 m leaves room for any custom track, while a
/// value beyond it is almost always a unit mistake (millimetres) or corrupt data. Bounding
/// the coordinates also bounds the grids' cell arithmetic and keeps f64 resolution at the
/// borders below 2e-12 m.
pub const MAX_COORDINATE: f64 = 1e4;

/// Narrowest road accepted, metres, measured as the gap between the inner and outer border.
/// The narrowest of the 127 simapp tracks is 0.596 m (most are 1.067 m); below 0.3 m the
/// 0.196 m-wide car has under 5 cm either side, which only a broken or degenerate file gives.
pub const MIN_TRACK_WIDTH: f64 = 0.3;

/// Most rows a track file may have. The simapp tracks have at most 401; the border checks
/// are quadratic in the worst case, so an absurd row count is refused rather than left to
/// run for minutes. 10 000 rows is a waypoint every 6 mm on a 60 m track.
pub const MAX_ROWS: usize = 10_000;

/// Largest track file [`Track::from_path`] reads, bytes: far above what [`MAX_ROWS`] rows
/// take as `.npy` (480 kB) or generously formatted CSV, and small enough that pointing
/// `world_name` at the wrong file fails fast.
pub const MAX_FILE_BYTES: u64 = 16 << 20;

fn invalid(file: &str, problem: impl Into<String>) -> TrackError {
    TrackError::Invalid {
        file: file.to_string(),
        problem: problem.into(),
    }
}

/// The track files shipped inside the binary: every `.npy` of the simapp's `bundle/routes`
/// (127 files, in `crates/racer-sim/tracks/` and `tracks/simapp/`; provenance and license in
/// `tracks/SOURCES.md`). `build.rs` generates the table from the directory listing, the three
/// project tracks first and the others sorted case-insensitively.
const BUILTIN: &[(&str, &[u8])] = include!(concat!(env!("OUT_DIR"), "/builtin_tracks.rs"));

/// Names of the built-in tracks, in a stable order: the three project tracks
/// (reInvent2019_wide, reInvent2019_track, Vegas_track) first, then the rest sorted
/// case-insensitively. Includes `Straight_track`, which is open (see [`builtin_track_is_open`]).
pub fn builtin_track_names() -> Vec<&'static str> {
    BUILTIN.iter().map(|(n, _)| *n).collect()
}

/// The rows `[cx, cy, ix, iy, ox, oy]` of a built-in track's file, unvalidated: what listing
/// and drawing need, open tracks included.
pub fn builtin_track_rows(name: &str) -> Result<Vec<[f64; 6]>, TrackError> {
    rows_from_npy(name, builtin_bytes(name)?)
}

/// Whether a built-in track is open: its last row does not return to the first, so it has
/// two ends and no lap (of the simapp's files only `Straight_track`, a drag strip).
/// [`Track::builtin`] refuses such a track with [`TrackError::OpenTrack`]. False for an
/// unknown name.
pub fn builtin_track_is_open(name: &str) -> bool {
    builtin_track_rows(name).is_ok_and(|rows| closure_gap(&rows) > CLOSURE_TOLERANCE)
}

fn builtin_bytes(name: &str) -> Result<&'static [u8], TrackError> {
    BUILTIN
        .iter()
        .find(|(n, _)| *n == name)
        .map(|(_, b)| *b)
        .ok_or_else(|| TrackError::UnknownBuiltin {
            name: name.to_string(),
            suggestion: suggest(name),
            count: BUILTIN.len(),
        })
}

/// ", did you mean `a`, `b`?" for the built-in names closest to a mistyped `name`: those that
/// contain it or that it contains (case-insensitively), else those within a small edit
/// distance; empty when nothing is close.
fn suggest(name: &str) -> String {
    let want = name.to_lowercase();
    let names = builtin_track_names();
    let mut close: Vec<&str> = names
        .iter()
        .copied()
        .filter(|n| {
            let n = n.to_lowercase();
            !want.is_empty() && (n.contains(&want) || want.contains(&n))
        })
        .collect();
    if close.is_empty() {
        let mut scored: Vec<(usize, &str)> = names
            .iter()
            .map(|n| (edit_distance(&want, &n.to_lowercase()), *n))
            .filter(|(d, _)| *d <= 3.max(want.len() / 4))
            .collect();
        scored.sort();
        close = scored.into_iter().map(|(_, n)| n).collect();
    }
    close.truncate(5);
    if close.is_empty() {
        return String::new();
    }
    let list: Vec<String> = close.iter().map(|n| format!("`{n}`")).collect();
    format!(", did you mean {}?", list.join(", "))
}

/// Levenshtein distance over chars.
fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut row: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut prev = row[0];
        row[0] = i + 1;
        for (j, &cb) in b.iter().enumerate() {
            let cur = row[j + 1];
            row[j + 1] = (prev + usize::from(ca != cb)).min(row[j] + 1).min(cur + 1);
            prev = cur;
        }
    }
    row[b.len()]
}

/// How far a closed track's last row may be from its first, metres.
const CLOSURE_TOLERANCE: f64 = 1e-3;

/// The largest distance between the first and the last row's centre, inner and outer points
/// (0 for an empty file).
fn closure_gap(rows: &[[f64; 6]]) -> f64 {
    let (Some(first), Some(last)) = (rows.first(), rows.last()) else {
        return 0.0;
    };
    (0..3)
        .map(|k| Vec2::new(first[2 * k], first[2 * k + 1]).dist(Vec2::new(last[2 * k], last[2 * k + 1])))
        .fold(0.0, f64::max)
}

/// A closed polyline with arc-length bookkeeping: the shapely `LinearRing` of the simapp.
#[derive(Debug, Clone)]
pub struct TrackLine {
    /// Vertices including the closing duplicate (`pts[0] == pts[n]`).
    pts: Vec<Vec2>,
    /// Arc length at each vertex; `cum[0] = 0`, `cum[n] = length`.
    cum: Vec<f64>,
    length: f64,
    /// Candidate segments per grid cell, so `project` looks at a handful of segments.
    grid: SegmentGrid,
}

/// A uniform grid over a line's neighbourhood listing, for each cell, every segment that can
/// be the nearest one to some point of the cell. A point in cell c is at most `h` (the
/// half-diagonal) from c's centre, so a segment whose distance to the centre exceeds the
/// smallest one by more than 2h can never be nearest there. Queries outside the grid, or in
/// a cell left without a list by the memory budget, scan every segment; either way the
/// answer is the exact brute-force one. Cells grow beyond `CELL` when a track is so large
/// or so finely sampled that the default would cost too much to build.
#[derive(Debug, Clone)]
struct SegmentGrid {
    origin: Vec2,
    cell: f64,
    nx: usize,
    ny: usize,
    /// `starts[k]..starts[k+1]` indexes `segs` for cell k (row-major).
    starts: Vec<u32>,
    segs: Vec<u32>,
}

impl SegmentGrid {
    const CELL: f64 = 0.2;
    const MARGIN: f64 = 1.5;
    /// Most (cell, segment) distances a build may compute. The simapp tracks need at most
    /// 3.4 million at the default cell size; beyond the budget the cells grow, which only
    /// lengthens the candidate lists (the answers stay exact).
    const MAX_WORK: f64 = 2e7;
    /// Most candidate entries over all cells (4 bytes each). The simapp tracks need at most
    /// 130 000; a long loop of dense waypoints can put most segments in every inner cell.
    const MAX_CANDIDATES: usize = 1 << 21;
    /// Most cells, whatever the segment count: every cell costs a few distance evaluations
    /// even for a handful of segments. The simapp tracks need at most 11 400.
    const MAX_CELLS: f64 = (1u32 << 16) as f64;

    /// A grid with no cells: every query scans all segments.
    fn empty() -> Self {
        SegmentGrid {
            origin: Vec2::ZERO,
            cell: 1.0,
            nx: 0,
            ny: 0,
            starts: vec![0],
            segs: Vec::new(),
        }
    }

    fn build(pts: &[Vec2]) -> Self {
        Self::build_capped(pts, Self::MAX_CANDIDATES)
    }

    fn build_capped(pts: &[Vec2], max_candidates: usize) -> Self {
        let nseg = pts.len().saturating_sub(1);
        let Some((lo, hi)) = grid_bounds(pts.iter()) else {
            return Self::empty();
        };
        if nseg == 0 {
            return Self::empty();
        }
        let origin = Vec2::new(lo.x - Self::MARGIN, lo.y - Self::MARGIN);
        let (w, h) = (hi.x - lo.x + 2.0 * Self::MARGIN, hi.y - lo.y + 2.0 * Self::MARGIN);
        let max_cells = (Self::MAX_WORK / nseg as f64).clamp(1.0, Self::MAX_CELLS);
        let Some((cell, nx, ny)) = grid_dims(Self::CELL, w, h, 1, max_cells) else {
            return Self::empty();
        };
        let h = 0.5 * cell * std::f64::consts::SQRT_2;
        // Runs of CHUNK segments with their bounding boxes: the distance to a box bounds the
        // distance to its segments from below, so most runs are skipped whole.
        const CHUNK: usize = 8;
        let chunks: Vec<(usize, usize, Vec2, Vec2)> = (0..nseg)
            .step_by(CHUNK)
            .map(|s| {
                let e = (s + CHUNK).min(nseg);
                let (mut lo, mut hi) = (pts[s], pts[s]);
                for p in &pts[s + 1..=e] {
                    lo = Vec2::new(lo.x.min(p.x), lo.y.min(p.y));
                    hi = Vec2::new(hi.x.max(p.x), hi.y.max(p.y));
                }
                (s, e, lo, hi)
            })
            .collect();
        let mut lower = vec![0.0; chunks.len()];
        let mut starts = Vec::with_capacity(nx * ny + 1);
        let mut segs = Vec::new();
        for j in 0..ny {
            for i in 0..nx {
                starts.push(segs.len() as u32);
                let c = Vec2::new(origin.x + (i as f64 + 0.5) * cell, origin.y + (j as f64 + 0.5) * cell);
                let mut nearest = 0;
                for (k, &(_, _, lo, hi)) in chunks.iter().enumerate() {
                    let dx = (lo.x - c.x).max(c.x - hi.x).max(0.0);
                    let dy = (lo.y - c.y).max(c.y - hi.y).max(0.0);
                    lower[k] = dx * dx + dy * dy;
                    if lower[k] < lower[nearest] {
                        nearest = k;
                    }
                }
                // The exact smallest squared distance, starting from the nearest box.
                let mut m2 = f64::INFINITY;
                for k in std::iter::once(nearest).chain(0..chunks.len()) {
                    if lower[k] < m2 {
                        let (s, e, _, _) = chunks[k];
                        for q in s..e {
                            m2 = m2.min(segment_dist_sq(c, pts[q], pts[q + 1]));
                        }
                    }
                }
                // 1e-9 absorbs rounding in the distances.
                let bound = m2.sqrt() + 2.0 * h + 1e-9;
                let cell_start = segs.len();
                for (k, &(s, e, _, _)) in chunks.iter().enumerate() {
                    if lower[k] <= bound * bound {
                        segs.extend(
                            (s..e)
                                .filter(|&q| segment_dist_sq(c, pts[q], pts[q + 1]).sqrt() <= bound)
                                .map(|q| q as u32),
                        );
                    }
                }
                // Past the budget a cell keeps no list (an empty list means "scan them all").
                if segs.len() > max_candidates {
                    segs.truncate(cell_start);
                }
            }
        }
        starts.push(segs.len() as u32);
        SegmentGrid {
            origin,
            cell,
            nx,
            ny,
            starts,
            segs,
        }
    }

    /// The candidate segments for `p`, or `None` outside the grid or where the cell has no
    /// list (a cell always has its nearest segment, so an empty list can mean "all").
    #[inline]
    fn candidates(&self, p: Vec2) -> Option<&[u32]> {
        let fx = (p.x - self.origin.x) / self.cell;
        let fy = (p.y - self.origin.y) / self.cell;
        if !(fx >= 0.0 && fy >= 0.0) {
            return None;
        }
        let (i, j) = (fx as usize, fy as usize);
        if i >= self.nx || j >= self.ny {
            return None;
        }
        let k = j * self.nx + i;
        let c = &self.segs[self.starts[k] as usize..self.starts[k + 1] as usize];
        (!c.is_empty()).then_some(c)
    }
}

/// The bounding box of `pts`, or `None` when a grid over it would be meaningless: no
/// points, a non-finite coordinate, or one beyond [`MAX_COORDINATE`] (where the grids'
/// rounding slack would no longer cover f64 rounding). Queries then scan every segment.
fn grid_bounds<'a>(pts: impl Iterator<Item = &'a Vec2>) -> Option<(Vec2, Vec2)> {
    let mut lo = Vec2::new(f64::INFINITY, f64::INFINITY);
    let mut hi = Vec2::new(f64::NEG_INFINITY, f64::NEG_INFINITY);
    for p in pts {
        if !(p.x.abs() <= MAX_COORDINATE && p.y.abs() <= MAX_COORDINATE) {
            return None;
        }
        lo = Vec2::new(lo.x.min(p.x), lo.y.min(p.y));
        hi = Vec2::new(hi.x.max(p.x), hi.y.max(p.y));
    }
    (lo.x <= hi.x && lo.y <= hi.y).then_some((lo, hi))
}

/// Cell size and counts for a `w` × `h` m grid with `extra` cells added per axis: `base` m
/// cells unless that needs more than `max_cells`, else the smallest cells (to 25 %) that fit.
fn grid_dims(base: f64, w: f64, h: f64, extra: usize, max_cells: f64) -> Option<(f64, usize, usize)> {
    let counts = |cell: f64| ((w / cell).ceil() + extra as f64, (h / cell).ceil() + extra as f64);
    let fits = |cell: f64| {
        let (nx, ny) = counts(cell);
        nx * ny <= max_cells
    };
    let mut cell = base;
    if !fits(cell) {
        cell = (w * h / max_cells).sqrt().max(base);
        while !fits(cell) {
            cell *= 1.25;
        }
    }
    let (nx, ny) = counts(cell);
    (cell.is_finite() && nx >= 1.0 && ny >= 1.0).then_some((cell, nx as usize, ny as usize))
}

/// The closest point of a [`TrackLine`] to a query point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LineProjection {
    /// Arc length from vertex 0 to the closest point (shapely `project`).
    pub s: f64,
    /// Index of the segment `pts[seg]..pts[seg+1]` holding the closest point.
    pub seg: usize,
    /// The closest point.
    pub point: Vec2,
    /// Distance from the query point.
    pub dist: f64,
}

impl TrackLine {
    /// Builds a line from vertices; closes it if the last vertex does not repeat the first.
    pub fn new(mut pts: Vec<Vec2>) -> Self {
        assert!(pts.len() >= 2, "a track line needs at least two vertices");
        if pts.first() != pts.last() {
            pts.push(pts[0]);
        }
        let mut cum = Vec::with_capacity(pts.len());
        let mut acc = 0.0;
        cum.push(0.0);
        for w in pts.windows(2) {
            acc += w[0].dist(w[1]);
            cum.push(acc);
        }
        let grid = SegmentGrid::build(&pts);
        TrackLine {
            pts,
            cum,
            length: acc,
            grid,
        }
    }

    /// Vertices, including the closing duplicate.
    pub fn points(&self) -> &[Vec2] {
        &self.pts
    }
    /// Vertices without the closing duplicate (a ring).
    pub fn ring(&self) -> &[Vec2] {
        &self.pts[..self.pts.len() - 1]
    }
    /// Arc length at each vertex.
    pub fn cumulative(&self) -> &[f64] {
        &self.cum
    }
    pub fn length(&self) -> f64 {
        self.length
    }

    /// The closest point on the line (first segment wins a tie, as in GEOS).
    pub fn project(&self, p: Vec2) -> LineProjection {
        match self.grid.candidates(p) {
            Some(c) => self.project_among(p, c.iter().map(|&k| k as usize)),
            None => self.project_among(p, 0..self.pts.len() - 1),
        }
    }

    /// `project` by scanning every segment (the reference the grid must agree with).
    pub fn project_brute_force(&self, p: Vec2) -> LineProjection {
        self.project_among(p, 0..self.pts.len() - 1)
    }

    #[inline]
    fn project_among(&self, p: Vec2, segments: impl Iterator<Item = usize>) -> LineProjection {
        let mut best = f64::INFINITY;
        let mut best_seg = 0;
        let mut best_t = 0.0;
        for i in segments {
            let a = self.pts[i];
            let b = self.pts[i + 1];
            let d = segment_dist_sq(p, a, b);
            if d < best {
                best = d;
                best_seg = i;
                best_t = segment_param(p, a, b);
            }
        }
        let a = self.pts[best_seg];
        let b = self.pts[best_seg + 1];
        let seg_len = self.cum[best_seg + 1] - self.cum[best_seg];
        LineProjection {
            s: self.cum[best_seg] + best_t * seg_len,
            seg: best_seg,
            point: a.lerp(b, best_t),
            dist: best.sqrt(),
        }
    }

    /// The segment holding arc length `s` (wrapped onto `[0, length)`), and `s` wrapped.
    fn segment_at(&self, s: f64) -> (usize, f64) {
        let s = s.rem_euclid(self.length);
        // First vertex with cum > s, minus one.
        let i = self.cum.partition_point(|&c| c <= s).saturating_sub(1);
        (i.min(self.pts.len() - 2), s)
    }

    /// The point at arc length `s`, wrapping around the loop.
    pub fn point_at(&self, s: f64) -> Vec2 {
        let (i, s) = self.segment_at(s);
        let seg_len = self.cum[i + 1] - self.cum[i];
        if seg_len == 0.0 {
            return self.pts[i];
        }
        self.pts[i].lerp(self.pts[i + 1], (s - self.cum[i]) / seg_len)
    }

    /// Unit direction of travel at arc length `s`: the direction of its segment, skipping
    /// zero-length segments (the simapp's forward difference to the next distinct vertex).
    pub fn direction_at(&self, s: f64) -> Vec2 {
        let (mut i, _) = self.segment_at(s);
        for _ in 0..self.pts.len() {
            let d = self.pts[i + 1] - self.pts[i];
            let n = d.norm();
            if n > 0.0 {
                return d * (1.0 / n);
            }
            i = (i + 1) % (self.pts.len() - 1);
        }
        Vec2::new(1.0, 0.0)
    }

    /// Heading (radians) of the line at arc length `s`.
    pub fn heading_at(&self, s: f64) -> f64 {
        self.direction_at(s).angle()
    }

    /// shapely `LinearRing.is_ccw`.
    pub fn is_ccw(&self) -> bool {
        signed_area(self.ring()) > 0.0
    }
}

/// Where a point is relative to the track, as the reward parameters see it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackLocation {
    /// Centreline projection of the point: `projection_distance`.
    pub s: f64,
    /// `s / track_length`, in [0, 1].
    pub ndist: f64,
    /// The projected point on the centreline.
    pub center_point: Vec2,
    /// `distance_from_center`.
    pub distance_from_center: f64,
    /// `[prev, next]` waypoint indices bracketing the projection.
    pub closest_waypoints: [usize; 2],
    /// Distance between the inner and outer border points nearest the centre point.
    pub track_width: f64,
    /// The simapp's `is_left_of_center` rule.
    pub is_left_of_center: bool,
}

/// One driving direction of a loaded track.
#[derive(Debug, Clone)]
pub struct Track {
    name: String,
    reversed: bool,
    center: TrackLine,
    inner: TrackLine,
    outer: TrackLine,
    inner_lane: TrackLine,
    outer_lane: TrackLine,
    is_ccw: bool,
    /// `TrackLine.ndists` of the centreline: normalised arc length of every vertex but the
    /// last, then 1.0.
    ndists: Vec<f64>,
    /// `list(center_line.coords)` in the AWS `[x, y]` form, shared by every step's params.
    waypoints: Arc<Vec<[f64; 2]>>,
    /// How many rows the file had before duplicate centre points were removed.
    file_rows: usize,
    /// Pre-classified cells for `on_road`.
    road: RoadGrid,
}

/// Cells of the plane that lie wholly on or wholly off the road (no border within the
/// cell's half-diagonal of its centre), so `on_road` needs the exact polygon test only near
/// the borders.
#[derive(Debug, Clone)]
struct RoadGrid {
    origin: Vec2,
    cell: f64,
    nx: usize,
    ny: usize,
    /// 0 off the road, 1 on it, 2 mixed (test exactly).
    class: Vec<u8>,
}

impl RoadGrid {
    const CELL: f64 = 0.05;
    const MIXED: u8 = 2;
    /// Most cells (a byte each, built in linear time). The simapp tracks need at most
    /// 150 000; a bigger track gets bigger cells instead.
    const MAX_CELLS: f64 = (1u32 << 20) as f64;

    /// A grid with no cells: every query takes the exact test.
    fn empty() -> Self {
        RoadGrid {
            origin: Vec2::ZERO,
            cell: 1.0,
            nx: 0,
            ny: 0,
            class: Vec::new(),
        }
    }

    /// Classifies every cell in time linear in the cells, the border crossings of each row
    /// of cells and the cells each border segment passes near: the inside test runs as one
    /// scanline per row, and each segment marks its near cells, instead of a polygon test
    /// and two projections per cell.
    fn build(inner: &TrackLine, outer: &TrackLine) -> Self {
        let Some((lo, hi)) = grid_bounds(outer.points().iter().chain(inner.points())) else {
            return Self::empty();
        };
        let margin = 0.5;
        let origin = Vec2::new(lo.x - margin, lo.y - margin);
        let (w, h) = (hi.x - lo.x + 2.0 * margin, hi.y - lo.y + 2.0 * margin);
        let Some((cell, nx, ny)) = grid_dims(Self::CELL, w, h, 0, Self::MAX_CELLS) else {
            return Self::empty();
        };
        let centre_x = |i: usize| origin.x + (i as f64 + 0.5) * cell;
        let centre_y = |j: usize| origin.y + (j as f64 + 0.5) * cell;
        // Bit 0: inside the outer ring, bit 1: inside the inner ring, at the cell's centre,
        // by `point_in_ring`'s rule: edge a–b (a = ring[k], b = ring[k − 1]) counts when
        // min(a.y, b.y) ≤ y < max(a.y, b.y) and the centre is left of its crossing. Rows
        // are swept upwards with the edges spanning the current row active, so each row
        // costs its crossings, not the whole ring.
        let mut edges: Vec<(f64, f64, Vec2, Vec2, u8)> = Vec::new();
        for (ring, bit) in [(outer.ring(), 1u8), (inner.ring(), 2u8)] {
            let mut prev = ring.len() - 1;
            for (k, &a) in ring.iter().enumerate() {
                let b = ring[prev];
                if a.y != b.y {
                    edges.push((a.y.min(b.y), a.y.max(b.y), a, b, bit));
                }
                prev = k;
            }
        }
        edges.sort_by(|p, q| p.0.total_cmp(&q.0));
        let mut inside = vec![0u8; nx * ny];
        let (mut active, mut next) = (Vec::new(), 0);
        let mut xs: [Vec<f64>; 2] = [Vec::new(), Vec::new()];
        for j in 0..ny {
            let y = centre_y(j);
            while next < edges.len() && edges[next].0 <= y {
                active.push(next);
                next += 1;
            }
            active.retain(|&e| edges[e].1 > y);
            xs[0].clear();
            xs[1].clear();
            for &e in &active {
                let (_, _, a, b, bit) = edges[e];
                xs[bit as usize - 1].push(a.x + (y - a.y) * (b.x - a.x) / (b.y - a.y));
            }
            for (xs, bit) in xs.iter_mut().zip([1u8, 2u8]) {
                xs.sort_by(f64::total_cmp);
                let mut passed = 0;
                for i in 0..nx {
                    let x = centre_x(i);
                    while passed < xs.len() && xs[passed] <= x {
                        passed += 1;
                    }
                    if (xs.len() - passed) % 2 == 1 {
                        inside[j * nx + i] |= bit;
                    }
                }
            }
        }
        let mut class: Vec<u8> = inside.iter().map(|&b| (b == 1) as u8).collect();
        // A cell is pure only if no border comes within its half-diagonal of the centre.
        let hd = 0.5 * cell * std::f64::consts::SQRT_2 + 1e-9;
        let col = |x: f64| ((x - origin.x) / cell - 0.5).clamp(0.0, (nx - 1) as f64);
        let row = |y: f64| ((y - origin.y) / cell - 0.5).clamp(0.0, (ny - 1) as f64);
        for line in [inner, outer] {
            for seg in line.points().windows(2) {
                let (a, b) = (seg[0], seg[1]);
                // One cell of slack on every side covers rounding in the index arithmetic.
                let j0 = row(a.y.min(b.y) - hd).floor() as usize;
                let j1 = (row(a.y.max(b.y) + hd).ceil() as usize + 1).min(ny - 1);
                for j in j0.saturating_sub(1)..=j1 {
                    let y = centre_y(j);
                    // The part of the segment within hd of this row's centre line.
                    let (x0, x1) = if a.y == b.y {
                        (a.x.min(b.x), a.x.max(b.x))
                    } else {
                        let ta = ((y - hd - a.y) / (b.y - a.y)).clamp(0.0, 1.0);
                        let tb = ((y + hd - a.y) / (b.y - a.y)).clamp(0.0, 1.0);
                        let (xa, xb) = (a.x + ta * (b.x - a.x), a.x + tb * (b.x - a.x));
                        (xa.min(xb), xa.max(xb))
                    };
                    let i0 = (col(x0 - hd).floor() as usize).saturating_sub(1);
                    let i1 = (col(x1 + hd).ceil() as usize + 1).min(nx - 1);
                    for i in i0..=i1 {
                        let c = Vec2::new(centre_x(i), y);
                        if segment_dist_sq(c, a, b).sqrt() <= hd {
                            class[j * nx + i] = Self::MIXED;
                        }
                    }
                }
            }
        }
        RoadGrid {
            origin,
            cell,
            nx,
            ny,
            class,
        }
    }

    /// The cell's class, or `MIXED` outside the grid.
    #[inline]
    fn class(&self, p: Vec2) -> u8 {
        let fx = (p.x - self.origin.x) / self.cell;
        let fy = (p.y - self.origin.y) / self.cell;
        if !(fx >= 0.0 && fy >= 0.0) {
            return Self::MIXED;
        }
        let (i, j) = (fx as usize, fy as usize);
        if i >= self.nx || j >= self.ny {
            return Self::MIXED;
        }
        self.class[j * self.nx + i]
    }
}

/// How to read a track file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LoadOptions {
    /// Drop rows whose centre point repeats the previous one, as simapp v6.0.5+ does
    /// (`_sanitize_waypoints`). Off reproduces older simapps (and GT v0) index for index.
    pub sanitize_waypoints: bool,
}

impl Default for LoadOptions {
    fn default() -> Self {
        LoadOptions {
            sanitize_waypoints: true,
        }
    }
}

impl Track {
    /// A built-in track by its `WORLD_NAME`.
    /// An open one (`Straight_track`) is refused with [`TrackError::OpenTrack`]: every race
    /// type is a lap race.
    pub fn builtin(name: &str, opts: LoadOptions) -> Result<Track, TrackError> {
        let rows = rows_from_npy(name, builtin_bytes(name)?)?;
        if rows.len() >= 2 && closure_gap(&rows) > CLOSURE_TOLERANCE {
            let length = rows
                .windows(2)
                .map(|w| Vec2::new(w[0][0], w[0][1]).dist(Vec2::new(w[1][0], w[1][1])))
                .sum();
            return Err(TrackError::OpenTrack {
                name: name.to_string(),
                waypoints: rows.len(),
                length,
            });
        }
        Track::from_rows(name, name, rows, opts)
    }

    /// A built-in track name, or else a path to a `.npy` / `.csv` file.
    pub fn resolve(name_or_path: &str, opts: LoadOptions) -> Result<Track, TrackError> {
        if BUILTIN.iter().any(|(n, _)| *n == name_or_path) {
            return Track::builtin(name_or_path, opts);
        }
        let looks_like_path =
            name_or_path.ends_with(".npy") || name_or_path.ends_with(".csv") || name_or_path.contains('/');
        if looks_like_path {
            Track::from_path(Path::new(name_or_path), opts)
        } else {
            Track::builtin(name_or_path, opts)
        }
    }

    /// Loads a `.npy` or `.csv` file.
    pub fn from_path(path: &Path, opts: LoadOptions) -> Result<Track, TrackError> {
        use std::io::Read;
        let file = path.display().to_string();
        let io = |source| TrackError::Io {
            file: file.clone(),
            source,
        };
        let ext = path.extension().and_then(|e| e.to_str());
        if !matches!(ext, Some("npy" | "csv")) {
            return Err(invalid(&file, "expected a .npy or .csv file"));
        }
        // Devices and pipes never end (opening a pipe blocks), so look before opening; a
        // huge file is not a track either.
        if !std::fs::metadata(path).map_err(io)?.is_file() {
            return Err(invalid(&file, "not a regular file"));
        }
        let f = std::fs::File::open(path).map_err(io)?;
        let mut bytes = Vec::new();
        f.take(MAX_FILE_BYTES + 1).read_to_end(&mut bytes).map_err(io)?;
        if bytes.len() as u64 > MAX_FILE_BYTES {
            return Err(invalid(
                &file,
                format!(
                    "larger than {} MiB; a track file is at most a few hundred kB",
                    MAX_FILE_BYTES >> 20
                ),
            ));
        }
        let name = path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| file.clone());
        let rows = if ext == Some("npy") {
            rows_from_npy(&file, &bytes)?
        } else {
            let text = String::from_utf8(bytes).map_err(|_| invalid(&file, "not UTF-8 text"))?;
            rows_from_csv(&file, &text)?
        };
        Track::from_rows(&name, &file, rows, opts)
    }

    /// Loads `.npy` bytes; `name` is used as the track name and in errors.
    pub fn from_npy_bytes(name: &str, bytes: &[u8], opts: LoadOptions) -> Result<Track, TrackError> {
        let rows = rows_from_npy(name, bytes)?;
        Track::from_rows(name, name, rows, opts)
    }

    /// Loads CSV text; `name` is used as the track name and in errors.
    pub fn from_csv_str(name: &str, text: &str, opts: LoadOptions) -> Result<Track, TrackError> {
        let rows = rows_from_csv(name, text)?;
        Track::from_rows(name, name, rows, opts)
    }

    /// Validates rows (`[cx, cy, ix, iy, ox, oy]`) and builds the forward direction.
    pub fn from_rows(name: &str, file: &str, rows: Vec<[f64; 6]>, opts: LoadOptions) -> Result<Track, TrackError> {
        let file_rows = rows.len();
        if rows.len() > MAX_ROWS {
            return Err(too_many_rows(file, &rows.len().to_string()));
        }
        for (i, r) in rows.iter().enumerate() {
            if let Some(c) = r.iter().position(|v| !v.is_finite()) {
                return Err(invalid(
                    file,
                    format!("row {i}, column {c}: value {} is not a finite number", r[c]),
                ));
            }
            if let Some(c) = r.iter().position(|v| v.abs() > MAX_COORDINATE) {
                return Err(invalid(
                    file,
                    format!(
                        "row {i}, column {c}: coordinate {} m is beyond ±{MAX_COORDINATE} m (DeepRacer tracks are \
                         tens of metres across; is the file in millimetres?)",
                        r[c]
                    ),
                ));
            }
        }
        if rows.len() < 4 {
            return Err(invalid(
                file,
                format!(
                    "{} rows; a closed track needs at least 3 distinct waypoints plus the closing row",
                    rows.len()
                ),
            ));
        }
        let gap = closure_gap(&rows);
        if gap > CLOSURE_TOLERANCE {
            return Err(invalid(
                file,
                format!("not a closed loop: the last row differs from the first by {gap:.4} m (it must repeat row 0)"),
            ));
        }
        // Unique centre points of the loop (the closing row repeats row 0); `+ 0.0` makes
        // -0.0 and 0.0 one point.
        let mut centres: Vec<(u64, u64)> = rows[..rows.len() - 1]
            .iter()
            .map(|r| ((r[0] + 0.0).to_bits(), (r[1] + 0.0).to_bits()))
            .collect();
        centres.sort_unstable();
        centres.dedup();
        let distinct = centres.len();
        if distinct < 3 {
            return Err(invalid(
                file,
                format!(
                    "only {distinct} distinct centre point{}; at least 3 are needed",
                    if distinct == 1 { "" } else { "s" }
                ),
            ));
        }
        // `kept[k]` came from file row `row_of[k]`, for errors in the file's own numbering.
        let mut kept: Vec<[f64; 6]> = Vec::with_capacity(rows.len());
        let mut row_of: Vec<usize> = Vec::with_capacity(rows.len());
        for (i, r) in rows.iter().enumerate() {
            let dup = kept.last().is_some_and(|p| p[0] == r[0] && p[1] == r[1]);
            if !(opts.sanitize_waypoints && dup) {
                kept.push(*r);
                row_of.push(i);
            }
        }
        // Make the closure exact so every line is a proper ring.
        let n = kept.len();
        kept[n - 1] = kept[0];
        for (k, r) in kept[..n - 1].iter().enumerate() {
            let w = Vec2::new(r[2], r[3]).dist(Vec2::new(r[4], r[5]));
            if w < MIN_TRACK_WIDTH {
                return Err(too_narrow(
                    file,
                    row_of[k],
                    w,
                    "between its inner and outer border points",
                ));
            }
        }
        let col = |k: usize| -> Vec<Vec2> { kept.iter().map(|r| Vec2::new(r[2 * k], r[2 * k + 1])).collect() };
        let (center, inner, outer) = (col(0), col(1), col(2));
        for (label, line) in [("inner border", &inner), ("outer border", &outer)] {
            if let Some((i, j)) = first_crossing(line, line, true) {
                return Err(invalid(
                    file,
                    format!(
                        "the {label} crosses itself (segments {i} and {j}, from rows {} and {})",
                        row_of[i], row_of[j]
                    ),
                ));
            }
        }
        if let Some((i, j)) = first_crossing(&inner, &outer, false) {
            return Err(invalid(
                file,
                format!(
                    "the inner and outer borders cross (inner segment {i}, outer segment {j}, from rows {} and {})",
                    row_of[i], row_of[j]
                ),
            ));
        }
        let track = Track::build(name, false, center, inner, outer, file_rows);
        if track.center.length() <= 0.0 {
            return Err(invalid(file, "the centreline has zero length"));
        }
        // The borders do not cross, so their closest approach is from a vertex of one to the
        // other: this is the road's narrowest width, wherever it is.
        let pairs = track.inner.points().iter().zip(track.outer.points());
        for (k, (&i, &o)) in pairs.take(n - 1).enumerate() {
            let to_outer = track.outer.project(i).dist;
            let to_inner = track.inner.project(o).dist;
            let (w, which) = if to_outer <= to_inner {
                (to_outer, "from its inner border point to the outer border")
            } else {
                (to_inner, "from its outer border point to the inner border")
            };
            if w < MIN_TRACK_WIDTH {
                return Err(too_narrow(file, row_of[k], w, which));
            }
        }
        Ok(track)
    }

    fn build(
        name: &str,
        reversed: bool,
        center: Vec<Vec2>,
        inner: Vec<Vec2>,
        outer: Vec<Vec2>,
        file_rows: usize,
    ) -> Track {
        let inner_lane: Vec<Vec2> = inner.iter().zip(&center).map(|(a, c)| a.lerp(*c, 0.5)).collect();
        let outer_lane: Vec<Vec2> = outer.iter().zip(&center).map(|(a, c)| a.lerp(*c, 0.5)).collect();
        let center = TrackLine::new(center);
        let length = center.length();
        let mut ndists: Vec<f64> = center.cumulative()[..center.points().len() - 1]
            .iter()
            .map(|c| c / length)
            .collect();
        ndists.push(1.0);
        let waypoints = Arc::new(center.points().iter().map(|p| [p.x, p.y]).collect());
        let is_ccw = center.is_ccw();
        let inner = TrackLine::new(inner);
        let outer = TrackLine::new(outer);
        let road = RoadGrid::build(&inner, &outer);
        Track {
            name: name.to_string(),
            reversed,
            is_ccw,
            inner,
            outer,
            road,
            inner_lane: TrackLine::new(inner_lane),
            outer_lane: TrackLine::new(outer_lane),
            center,
            ndists,
            waypoints,
            file_rows,
        }
    }

    /// The other driving direction (rows reversed; inner stays the inside of the loop).
    pub fn reversed(&self) -> Track {
        let rev = |l: &TrackLine| -> Vec<Vec2> { l.points().iter().rev().copied().collect() };
        Track::build(
            &self.name,
            !self.reversed,
            rev(&self.center),
            rev(&self.inner),
            rev(&self.outer),
            self.file_rows,
        )
    }

    pub fn name(&self) -> &str {
        &self.name
    }
    /// `is_reversed`: this is the file's rows reversed.
    pub fn is_reversed(&self) -> bool {
        self.reversed
    }
    /// Whether this direction runs counter-clockwise (the simapp's `is_ccw`).
    pub fn is_ccw(&self) -> bool {
        self.is_ccw
    }
    pub fn center(&self) -> &TrackLine {
        &self.center
    }
    pub fn inner_border(&self) -> &TrackLine {
        &self.inner
    }
    pub fn outer_border(&self) -> &TrackLine {
        &self.outer
    }
    /// The lane between the centreline and the inner border (`(inner+center)/2`).
    pub fn inner_lane(&self) -> &TrackLine {
        &self.inner_lane
    }
    /// The lane between the centreline and the outer border.
    pub fn outer_lane(&self) -> &TrackLine {
        &self.outer_lane
    }
    /// `track_length`.
    pub fn length(&self) -> f64 {
        self.center.length()
    }
    /// `waypoints`, including the closing duplicate.
    pub fn waypoints(&self) -> &Arc<Vec<[f64; 2]>> {
        &self.waypoints
    }
    /// Rows in the file before sanitising.
    pub fn file_rows(&self) -> usize {
        self.file_rows
    }
    /// The simapp's `ndists`.
    pub fn ndists(&self) -> &[f64] {
        &self.ndists
    }

    /// Axis-aligned bounds of all three lines: (min, max).
    pub fn bounds(&self) -> (Vec2, Vec2) {
        let mut lo = Vec2::new(f64::INFINITY, f64::INFINITY);
        let mut hi = Vec2::new(f64::NEG_INFINITY, f64::NEG_INFINITY);
        for l in [&self.center, &self.inner, &self.outer] {
            for p in l.points() {
                lo = Vec2::new(lo.x.min(p.x), lo.y.min(p.y));
                hi = Vec2::new(hi.x.max(p.x), hi.y.max(p.y));
            }
        }
        (lo, hi)
    }

    /// `find_prev_next(ndists, x)`: the waypoint indices bracketing normalised distance `x`.
    pub fn find_prev_next(&self, x: f64) -> [usize; 2] {
        find_prev_next(&self.ndists, x)
    }

    /// Everything the reward parameters need about a point's place on the track.
    pub fn locate(&self, p: Vec2) -> TrackLocation {
        let proj = self.center.project(p);
        let length = self.center.length();
        let ndist = proj.s / length;
        let c = proj.point;
        let inner_pt = self.inner.project(c).point;
        let outer_pt = self.outer.project(c).point;
        let d_inner = p.dist(inner_pt);
        let d_outer = p.dist(outer_pt);
        TrackLocation {
            s: proj.s,
            ndist,
            center_point: c,
            distance_from_center: proj.dist,
            closest_waypoints: self.find_prev_next(ndist),
            track_width: inner_pt.dist(outer_pt),
            is_left_of_center: (d_inner < d_outer) ^ !self.is_ccw,
        }
    }

    /// Whether a point is inside the road polygon (outer border, with the inner border as a hole).
    pub fn on_road(&self, p: Vec2) -> bool {
        match self.road.class(p) {
            RoadGrid::MIXED => self.on_road_exact(p),
            c => c == 1,
        }
    }

    /// `on_road` by the polygon test alone (the reference the grid must agree with).
    pub fn on_road_exact(&self, p: Vec2) -> bool {
        point_in_ring(p, self.outer.ring()) && !point_in_ring(p, self.inner.ring())
    }

    /// The simapp's rule for objects: inside the band between the centreline and the inner
    /// border, XOR not counter-clockwise.
    pub fn object_is_left_of_center(&self, p: Vec2) -> bool {
        let in_band = point_in_ring(p, self.center.ring()) && !point_in_ring(p, self.inner.ring());
        in_band ^ !self.is_ccw
    }
}

/// Wraps an arc-length difference on a loop of `length` into (−length/2, length/2]: the
/// signed distance along the track, > 0 ahead. Returns `diff` unchanged for a degenerate loop.
#[inline]
pub fn wrap_arc(diff: f64, length: f64) -> f64 {
    if length.is_nan() || length <= 0.0 {
        return diff;
    }
    let mut r = diff.rem_euclid(length);
    if r > 0.5 * length {
        r -= length;
    }
    r
}

/// The simapp's `find_prev_next`: `next = bisect_right(ndists, x)`, `prev = next − 1`, with
/// `prev = −1` wrapping to the last index and `next = len` wrapping to 0.
pub fn find_prev_next(ndists: &[f64], x: f64) -> [usize; 2] {
    let len = ndists.len();
    let next = ndists.partition_point(|&v| v <= x);
    let prev = if next == 0 { len - 1 } else { next - 1 };
    let next = if next == len { 0 } else { next };
    [prev, next]
}

/// The lowest pair `(i, j)` of a segment `a[i]–a[i+1]` and a segment `b[j]–b[j+1]` that
/// properly cross; with `same` (`a` is `b`), pairs with `i < j` that share no vertex. A
/// sweep over the segments' x extents tests only pairs whose bounding boxes overlap, so a
/// real track costs about n log n instead of n².
fn first_crossing(a: &[Vec2], b: &[Vec2], same: bool) -> Option<(usize, usize)> {
    #[derive(Clone, Copy)]
    struct Seg {
        line: u8,
        idx: usize,
        lo: Vec2,
        hi: Vec2,
    }
    let segs_of = |pts: &[Vec2], line: u8| -> Vec<Seg> {
        pts.windows(2)
            .enumerate()
            .map(|(idx, w)| Seg {
                line,
                idx,
                lo: Vec2::new(w[0].x.min(w[1].x), w[0].y.min(w[1].y)),
                hi: Vec2::new(w[0].x.max(w[1].x), w[0].y.max(w[1].y)),
            })
            .collect()
    };
    let mut segs = segs_of(a, 0);
    if !same {
        segs.extend(segs_of(b, 1));
    }
    segs.sort_by(|p, q| p.lo.x.total_cmp(&q.lo.x));
    let last = a.len().saturating_sub(2); // the last segment of `a`
    let mut best: Option<(usize, usize)> = None;
    for (k, p) in segs.iter().enumerate() {
        for q in &segs[k + 1..] {
            if q.lo.x > p.hi.x {
                break;
            }
            if q.lo.y > p.hi.y || q.hi.y < p.lo.y || (!same && p.line == q.line) {
                continue;
            }
            // (i, j): i indexes `a`; in the same line, i < j.
            let (i, j) = if same {
                (p.idx.min(q.idx), p.idx.max(q.idx))
            } else if p.line == 0 {
                (p.idx, q.idx)
            } else {
                (q.idx, p.idx)
            };
            // Neighbours share a vertex, the first and last through the closing one.
            if same && (j < i + 2 || (i == 0 && j == last)) {
                continue;
            }
            if best.is_some_and(|bst| bst <= (i, j)) {
                continue;
            }
            if segments_cross(a[i], a[i + 1], b[j], b[j + 1]) {
                best = Some((i, j));
            }
        }
    }
    best
}

fn too_many_rows(file: &str, count: &str) -> TrackError {
    invalid(
        file,
        format!("{count} rows; at most {MAX_ROWS} are accepted (the simapp tracks have under 500)"),
    )
}

fn too_narrow(file: &str, row: usize, width: f64, how: &str) -> TrackError {
    invalid(
        file,
        format!("row {row}: the road is only {width:.3e} m wide there ({how}); at least {MIN_TRACK_WIDTH} m is needed"),
    )
}

/// numpy's own default `max_header_size`: it writes headers of about 128 bytes and refuses
/// to parse longer ones than this without being told to.
const NPY_MAX_HEADER: usize = 10_000;

/// Checks what npyz trusts in a `.npy` header before it parses it: it allocates the header
/// length it reads, parses the text recursively, and multiplies the shape's dimensions
/// unchecked (a panic in debug builds). Bytes without the magic are left to npyz's errors.
fn check_npy_header(file: &str, bytes: &[u8]) -> Result<(), TrackError> {
    if bytes.len() < 10 || &bytes[..6] != b"\x93NUMPY" {
        return Ok(());
    }
    let (len, start) = match bytes[6] {
        1 => (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10),
        2 | 3 if bytes.len() >= 12 => (
            u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize,
            12,
        ),
        _ => return Ok(()),
    };
    if len > NPY_MAX_HEADER {
        return Err(invalid(
            file,
            format!("the .npy header claims {len} bytes; numpy writes about 128 and at most {NPY_MAX_HEADER} are read"),
        ));
    }
    let Some(text) = bytes.get(start..start + len) else {
        return Err(invalid(
            file,
            format!(
                "truncated .npy file: the header claims {len} bytes but only {} follow",
                bytes.len() - start
            ),
        ));
    };
    let (mut depth, mut max_depth, mut quote, mut escaped) = (0usize, 0usize, None, false);
    for &c in text {
        match quote {
            Some(_) if escaped => escaped = false,
            Some(_) if c == b'\\' => escaped = true,
            Some(q) if c == q => quote = None,
            Some(_) => {}
            None => match c {
                b'\'' | b'"' => quote = Some(c),
                b'(' | b'[' | b'{' => {
                    depth += 1;
                    max_depth = max_depth.max(depth);
                }
                b')' | b']' | b'}' => depth = depth.saturating_sub(1),
                _ => {}
            },
        }
    }
    // A float array's header nests two deep; record dtypes a few more.
    if max_depth > 8 {
        return Err(invalid(
            file,
            format!("the .npy header nests brackets {max_depth} deep; expected a plain dict such as {{'descr': '<f8', 'fortran_order': False, 'shape': (112, 6)}}"),
        ));
    }
    for key in [&b"'shape'"[..], &b"\"shape\""[..]] {
        let mut from = 0;
        while let Some(at) = find(&text[from..], key) {
            from += at + key.len();
            let rest = &text[from..];
            let Some(open) = rest.iter().position(|&c| !(c.is_ascii_whitespace() || c == b':')) else {
                break;
            };
            if !matches!(rest[open], b'(' | b'[') {
                continue;
            }
            let Some(close) = rest[open..].iter().position(|&c| matches!(c, b')' | b']')) else {
                break;
            };
            let dims = &rest[open + 1..open + close];
            let mut elements: Option<u64> = Some(1);
            for d in String::from_utf8_lossy(dims).split(',') {
                let d: String = d
                    .trim()
                    .trim_end_matches(['L', 'l'])
                    .chars()
                    .filter(|&c| c != '_')
                    .collect();
                if d.is_empty() {
                    continue;
                }
                // Zero dimensions still enter npyz's stride products, so count them as 1.
                elements = match d.parse::<u64>() {
                    Ok(v) => elements.and_then(|e| e.checked_mul(v.max(1))),
                    Err(_) => None,
                };
            }
            if elements.is_none() {
                return Err(invalid(
                    file,
                    format!(
                        "the .npy shape ({}) is not a tuple of integers with a representable product; expected (N, 6)",
                        String::from_utf8_lossy(dims).chars().take(80).collect::<String>()
                    ),
                ));
            }
        }
    }
    Ok(())
}

fn find(haystack: &[u8], needle: &[u8]) -> Option<usize> {
    haystack.windows(needle.len()).position(|w| w == needle)
}

fn rows_from_npy(file: &str, bytes: &[u8]) -> Result<Vec<[f64; 6]>, TrackError> {
    check_npy_header(file, bytes)?;
    let npy = npyz::NpyFile::new(bytes).map_err(|e| invalid(file, format!("not a readable .npy file: {e}")))?;
    let shape = npy.shape().to_vec();
    if shape.len() != 2 || shape[1] != 6 {
        return Err(invalid(
            file,
            format!("array shape is {shape:?}; expected (N, 6): center x,y | inner x,y | outer x,y"),
        ));
    }
    if shape[0] > MAX_ROWS as u64 {
        return Err(too_many_rows(file, &shape[0].to_string()));
    }
    if npy.order() == npyz::Order::Fortran {
        return Err(invalid(
            file,
            "Fortran-ordered arrays are not supported; save with C order",
        ));
    }
    let dtype = npy.dtype();
    let f64_dtype = <f64 as npyz::AutoSerialize>::default_dtype();
    let f32_dtype = <f32 as npyz::AutoSerialize>::default_dtype();
    let item = if dtype == f64_dtype {
        8
    } else if dtype == f32_dtype {
        4
    } else {
        return Err(invalid(
            file,
            format!("dtype {} is not supported; expected float64 or float32", dtype.descr()),
        ));
    };
    let needed = shape[0] as usize * 6 * item;
    let header = npy.header().clone();
    let data = npy.into_inner();
    if data.len() < needed {
        return Err(invalid(
            file,
            format!(
                "truncated .npy file: shape ({}, 6) of {} needs {needed} data bytes, the file has {}",
                shape[0],
                dtype.descr(),
                data.len()
            ),
        ));
    }
    let npy = npyz::NpyFile::with_header(header, data);
    let values: Vec<f64> = if item == 8 {
        npy.into_vec::<f64>()
            .map_err(|e| invalid(file, format!("cannot read f64 data: {e}")))?
    } else {
        npy.into_vec::<f32>()
            .map_err(|e| invalid(file, format!("cannot read f32 data: {e}")))?
            .into_iter()
            .map(f64::from)
            .collect()
    };
    Ok(values
        .chunks_exact(6)
        .map(|c| [c[0], c[1], c[2], c[3], c[4], c[5]])
        .collect())
}

/// A line as quoted in an error: its start, so a megabyte-long line makes a short message.
fn quote_line(line: &str) -> String {
    const MAX: usize = 60;
    match line.char_indices().nth(MAX) {
        Some((at, _)) => format!("{:?}…", &line[..at]),
        None => format!("{line:?}"),
    }
}

fn rows_from_csv(file: &str, text: &str) -> Result<Vec<[f64; 6]>, TrackError> {
    // Spreadsheet exports often start with a byte-order mark, which would make the first
    // row look like a header and silently drop it.
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let mut rows = Vec::new();
    let mut seen_content = false;
    for (lineno, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let first_content = !seen_content;
        seen_content = true;
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        let parsed: Result<Vec<f64>, _> = fields.iter().map(|f| f.parse::<f64>()).collect();
        match parsed {
            Ok(v) if v.len() == 6 => rows.push([v[0], v[1], v[2], v[3], v[4], v[5]]),
            Ok(v) => {
                return Err(invalid(
                    file,
                    format!(
                        "line {}: {} values; expected 6 (center x,y, inner x,y, outer x,y)",
                        lineno + 1,
                        v.len()
                    ),
                ))
            }
            // A header names the columns; a first line with some numbers is a broken row.
            Err(_) if first_content && fields.iter().all(|f| f.parse::<f64>().is_err()) => continue,
            Err(_) => {
                return Err(invalid(
                    file,
                    format!(
                        "line {}: {} is not six comma-separated numbers",
                        lineno + 1,
                        quote_line(line)
                    ),
                ))
            }
        }
        if rows.len() > MAX_ROWS {
            return Err(too_many_rows(file, &format!("more than {MAX_ROWS}")));
        }
    }
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// Loaded once: property tests query the same tracks hundreds of times.
    fn cached(name: &'static str) -> &'static Track {
        use std::collections::HashMap;
        use std::sync::{Mutex, OnceLock};
        static CACHE: OnceLock<Mutex<HashMap<&'static str, &'static Track>>> = OnceLock::new();
        let mut m = CACHE.get_or_init(Default::default).lock().unwrap();
        m.entry(name)
            .or_insert_with(|| Box::leak(Box::new(Track::builtin(name, LoadOptions::default()).unwrap())))
    }

    fn wide() -> &'static Track {
        cached("reInvent2019_wide")
    }

    fn wide_reversed() -> &'static Track {
        static R: std::sync::OnceLock<Track> = std::sync::OnceLock::new();
        R.get_or_init(|| wide().reversed())
    }

    /// A 4 × 2 m rectangle track, 1 m wide, CCW, with a start on the bottom edge.
    fn rect_rows() -> Vec<[f64; 6]> {
        let c = [(0.0, 0.0), (4.0, 0.0), (4.0, 2.0), (0.0, 2.0), (0.0, 0.0)];
        let i = [(0.5, 0.5), (3.5, 0.5), (3.5, 1.5), (0.5, 1.5), (0.5, 0.5)];
        let o = [(-0.5, -0.5), (4.5, -0.5), (4.5, 2.5), (-0.5, 2.5), (-0.5, -0.5)];
        (0..5)
            .map(|k| [c[k].0, c[k].1, i[k].0, i[k].1, o[k].0, o[k].1])
            .collect()
    }

    #[test]
    fn builtin_tracks_match_shared_statistics() {
        // Figures from tracks/SOURCES.md (computed from the files independently).
        let cases = [
            ("reInvent2019_wide", 112, 111, 16.635),
            ("reInvent2019_track", 155, 154, 23.118),
            ("Vegas_track", 151, 150, 22.551),
            ("reinvent_base", 119, 119, 17.709),
            ("Oval_track", 102, 101, 19.550),
        ];
        for (name, rows, used, len) in cases {
            let t = Track::builtin(name, LoadOptions::default()).unwrap();
            assert_eq!(t.file_rows(), rows, "{name}");
            assert_eq!(t.waypoints().len(), used, "{name}");
            assert!((t.length() - len).abs() < 0.001, "{name}: {}", t.length());
            assert!(t.is_ccw(), "{name} runs CCW forward");
            assert!(!t.reversed().is_ccw());
            let raw = Track::builtin(
                name,
                LoadOptions {
                    sanitize_waypoints: false,
                },
            )
            .unwrap();
            assert_eq!(raw.waypoints().len(), rows);
            assert!((raw.length() - t.length()).abs() < 1e-9);
        }
        assert!(Track::builtin("nope", LoadOptions::default()).is_err());
    }

    #[test]
    fn track_width_on_project_tracks() {
        for name in ["reInvent2019_wide", "reInvent2019_track", "Vegas_track"] {
            let t = Track::builtin(name, LoadOptions::default()).unwrap();
            let loc = t.locate(t.center().point_at(1.0));
            assert!((loc.track_width - 1.0668).abs() < 2e-3, "{name}: {}", loc.track_width);
        }
    }

    #[test]
    fn find_prev_next_matches_bisect() {
        let nd = [0.0, 0.25, 0.5, 0.75, 1.0];
        assert_eq!(find_prev_next(&nd, 0.0), [0, 1]);
        assert_eq!(find_prev_next(&nd, 0.1), [0, 1]);
        assert_eq!(find_prev_next(&nd, 0.25), [1, 2]);
        assert_eq!(find_prev_next(&nd, 0.99), [3, 4]);
        assert_eq!(find_prev_next(&nd, 1.0), [4, 0]);
        assert_eq!(find_prev_next(&nd, -0.1), [4, 0]);
    }

    #[test]
    fn rectangle_track_locate() {
        let t = Track::from_rows("rect", "rect", rect_rows(), LoadOptions::default()).unwrap();
        assert!((t.length() - 12.0).abs() < 1e-12);
        // On the bottom edge, 0.2 m inside (towards the inner border, left of travel when CCW).
        let loc = t.locate(Vec2::new(1.0, 0.2));
        assert!((loc.s - 1.0).abs() < 1e-12);
        assert!((loc.distance_from_center - 0.2).abs() < 1e-12);
        assert!(loc.is_left_of_center);
        assert_eq!(loc.closest_waypoints, [0, 1]);
        assert!((loc.track_width - 1.0).abs() < 1e-12);
        let right = t.locate(Vec2::new(1.0, -0.2));
        assert!(!right.is_left_of_center);
        // Reversed: the same point on the inner side is now on the right.
        let r = t.reversed();
        assert!(r.is_reversed());
        assert!(!r.locate(Vec2::new(1.0, 0.2)).is_left_of_center);
        assert!(r.locate(Vec2::new(1.0, -0.2)).is_left_of_center);
        // Reversed arc length runs the other way: (1,0) is 1 m before the end.
        assert!((r.locate(Vec2::new(1.0, 0.0)).s - 11.0).abs() < 1e-12);
        // Objects use the band test.
        assert!(t.object_is_left_of_center(Vec2::new(1.0, 0.2)));
        assert!(!t.object_is_left_of_center(Vec2::new(1.0, -0.2)));
        assert!(!r.object_is_left_of_center(Vec2::new(1.0, 0.2)));
        // Road membership.
        assert!(t.on_road(Vec2::new(1.0, 0.4)));
        assert!(!t.on_road(Vec2::new(1.0, 0.6)));
        assert!(!t.on_road(Vec2::new(1.0, -0.6)));
        assert!(t.on_road(Vec2::new(1.0, -0.4)));
    }

    #[test]
    fn unknown_names_get_a_short_message_with_suggestions() {
        let msg = |n: &str| Track::builtin(n, LoadOptions::default()).unwrap_err().to_string();
        let m = msg("Vegas_trak");
        assert!(
            m.contains("did you mean `Vegas_track`?") && m.contains("racer tracks"),
            "{m}"
        );
        let m = msg("2022_reinvent_champ");
        assert!(
            m.contains("`2022_reinvent_champ_ccw`") && m.contains("`2022_reinvent_champ_cw`"),
            "{m}"
        );
        let m = msg("xyzzy");
        assert!(!m.contains("did you mean") && m.len() < 200, "{m}");
        assert_eq!(edit_distance("kitten", "sitting"), 3);
        assert_eq!(edit_distance("", "abc"), 3);
    }

    #[test]
    fn malformed_files_are_clear_errors() {
        let opts = LoadOptions::default();
        let mut open = rect_rows();
        open[4] = [0.1, 0.0, 0.5, 0.5, -0.5, -0.5];
        let e = Track::from_rows("t", "open.csv", open, opts).unwrap_err().to_string();
        assert!(e.contains("open.csv") && e.contains("closed"), "{e}");

        let mut nan = rect_rows();
        nan[2][3] = f64::NAN;
        let e = Track::from_rows("t", "nan.npy", nan, opts).unwrap_err().to_string();
        assert!(e.contains("nan.npy") && e.contains("row 2, column 3"), "{e}");

        let short = vec![[0.0; 6], [1.0, 0.0, 1.0, 0.5, 1.0, -0.5], [0.0; 6]];
        let e = Track::from_rows("t", "short.csv", short, opts).unwrap_err().to_string();
        assert!(e.contains("short.csv") && e.contains("at least 3"), "{e}");

        // Inner border crossing itself: swap two inner points into a bow-tie.
        let mut bow = rect_rows();
        bow[1][2..4].copy_from_slice(&[3.5, 1.5]);
        bow[2][2..4].copy_from_slice(&[3.5, 0.5]);
        let e = Track::from_rows("t", "bow.csv", bow, opts).unwrap_err().to_string();
        assert!(e.contains("bow.csv") && e.contains("crosses itself"), "{e}");

        let e = Track::from_csv_str("x.csv", "a,b,c\n1,2,3\n", opts)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("x.csv") && e.contains("line 2") && e.contains("expected 6"),
            "{e}"
        );

        let e = Track::from_csv_str("y.csv", "1,2,3,4,5,6\n1,2,x,4,5,6\n", opts)
            .unwrap_err()
            .to_string();
        assert!(e.contains("y.csv") && e.contains("line 2"), "{e}");

        let e = Track::from_npy_bytes("bad.npy", b"not numpy", opts)
            .unwrap_err()
            .to_string();
        assert!(e.contains("bad.npy"), "{e}");

        let e = Track::from_path(Path::new("/nonexistent/t.npy"), opts)
            .unwrap_err()
            .to_string();
        assert!(e.contains("/nonexistent/t.npy"), "{e}");
    }

    #[test]
    fn npy_wrong_shape_is_an_error() {
        use npyz::WriterBuilder;
        let mut buf = Vec::new();
        {
            let mut w = npyz::WriteOptions::new()
                .default_dtype()
                .shape(&[4, 3])
                .writer(&mut buf)
                .begin_nd()
                .unwrap();
            w.extend([0.0f64; 12]).unwrap();
            w.finish().unwrap();
        }
        let e = Track::from_npy_bytes("shape.npy", &buf, LoadOptions::default())
            .unwrap_err()
            .to_string();
        assert!(e.contains("shape.npy") && e.contains("(N, 6)"), "{e}");
    }

    #[test]
    fn csv_round_trip_matches_npy() {
        let t = wide();
        let mut text = String::from("center_x,center_y,inner_x,inner_y,outer_x,outer_y\n");
        let raw = Track::builtin(
            "reInvent2019_wide",
            LoadOptions {
                sanitize_waypoints: false,
            },
        )
        .unwrap();
        for ((c, i), o) in raw
            .center()
            .points()
            .iter()
            .zip(raw.inner_border().points())
            .zip(raw.outer_border().points())
        {
            text.push_str(&format!(
                "{:.17},{:.17},{:.17},{:.17},{:.17},{:.17}\n",
                c.x, c.y, i.x, i.y, o.x, o.y
            ));
        }
        let c = Track::from_csv_str("wide.csv", &text, LoadOptions::default()).unwrap();
        assert_eq!(c.waypoints().len(), t.waypoints().len());
        assert!((c.length() - t.length()).abs() < 1e-12);
    }

    /// The rows of a built-in track as stored (no sanitising).
    fn raw_rows(name: &str) -> Vec<[f64; 6]> {
        let t = Track::builtin(
            name,
            LoadOptions {
                sanitize_waypoints: false,
            },
        )
        .unwrap();
        let (c, i, o) = (
            t.center().points(),
            t.inner_border().points(),
            t.outer_border().points(),
        );
        (0..c.len())
            .map(|k| [c[k].x, c[k].y, i[k].x, i[k].y, o[k].x, o[k].y])
            .collect()
    }

    fn scaled(rows: &[[f64; 6]], k: f64) -> Vec<[f64; 6]> {
        rows.iter().map(|r| r.map(|v| v * k)).collect()
    }

    /// A circular track of `n` waypoints (plus the closing row), `width` m wide.
    fn circle_rows(n: usize, radius: f64, width: f64) -> Vec<[f64; 6]> {
        let mut rows: Vec<[f64; 6]> = (0..n)
            .map(|k| {
                let (s, c) = (std::f64::consts::TAU * k as f64 / n as f64).sin_cos();
                let (ri, ro) = (radius - width / 2.0, radius + width / 2.0);
                [radius * c, radius * s, ri * c, ri * s, ro * c, ro * s]
            })
            .collect();
        rows.push(rows[0]);
        rows
    }

    /// Runs `f` on another thread and fails if it takes longer than `secs` (a hang stays a
    /// failure instead of stalling the test run).
    fn within<T: Send + 'static>(secs: f64, what: &str, f: impl FnOnce() -> T + Send + 'static) -> T {
        let (tx, rx) = std::sync::mpsc::channel();
        let t0 = std::time::Instant::now();
        std::thread::spawn(move || {
            let _ = tx.send(f());
        });
        match rx.recv_timeout(std::time::Duration::from_secs_f64(secs)) {
            Ok(v) => v,
            Err(std::sync::mpsc::RecvTimeoutError::Timeout) => panic!("{what}: still running after {secs} s"),
            Err(_) => panic!("{what}: panicked after {:.2} s", t0.elapsed().as_secs_f64()),
        }
    }

    /// The grids' answers equal the exact ones on a lattice over the track and around it.
    fn assert_grids_exact(t: &Track, n: usize) {
        let (lo, hi) = t.bounds();
        let pad = 0.1 * (hi.x - lo.x).max(hi.y - lo.y);
        for a in 0..n {
            for b in 0..n {
                let p = Vec2::new(
                    lo.x - pad + (hi.x - lo.x + 2.0 * pad) * (a as f64 + 0.37) / n as f64,
                    lo.y - pad + (hi.y - lo.y + 2.0 * pad) * (b as f64 + 0.61) / n as f64,
                );
                for line in [t.center(), t.inner_border(), t.outer_border()] {
                    assert_eq!(line.project(p), line.project_brute_force(p), "{} at {p:?}", t.name());
                }
                assert_eq!(t.on_road(p), t.on_road_exact(p), "{} at {p:?}", t.name());
            }
        }
    }

    #[test]
    fn scaled_up_tracks_load_in_bounded_time_or_are_rejected() {
        let rows = raw_rows("reInvent2019_wide");
        // ×1e3 spans 7.3 km, inside MAX_COORDINATE: it loads, on coarser grids.
        let big = within(5.0, "×1e3", {
            let r = scaled(&rows, 1e3);
            move || Track::from_rows("x1e3", "x1e3.csv", r, LoadOptions::default())
        })
        .unwrap();
        assert!((big.length() - 1e3 * wide().length()).abs() < 1e-6 * big.length());
        assert_grids_exact(&big, 60);
        for k in [1e6, 1e9, 1e300] {
            let r = scaled(&rows, k);
            let e = within(5.0, &format!("×{k:e}"), move || {
                Track::from_rows("t", "huge.csv", r, LoadOptions::default())
            })
            .unwrap_err()
            .to_string();
            assert!(
                e.contains("huge.csv") && e.contains("row 0, column 0") && e.contains("beyond ±10000 m"),
                "×{k:e}: {e}"
            );
        }
    }

    #[test]
    fn row_count_is_bounded() {
        let e = within(5.0, "100k rows", || {
            Track::from_rows("t", "many.csv", circle_rows(100_000, 10.0, 1.0), LoadOptions::default())
        })
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("many.csv") && e.contains("100001 rows") && e.contains("at most 10000"),
            "{e}"
        );
        // The largest accepted file still loads in bounded time, on grids that stay exact.
        let t = within(20.0, "MAX_ROWS rows", || {
            Track::from_rows(
                "t",
                "max.csv",
                circle_rows(MAX_ROWS - 1, 10.0, 1.0),
                LoadOptions::default(),
            )
        })
        .unwrap();
        assert_grids_exact(&t, 12);
        let text: String = circle_rows(MAX_ROWS + 1, 10.0, 1.0)
            .iter()
            .map(|r| format!("{},{},{},{},{},{}\n", r[0], r[1], r[2], r[3], r[4], r[5]))
            .collect();
        let e = Track::from_csv_str("many.csv", &text, LoadOptions::default())
            .unwrap_err()
            .to_string();
        assert!(e.contains("many.csv") && e.contains("more than 10000 rows"), "{e}");
    }

    #[test]
    fn grid_cells_past_the_candidate_budget_scan_everything() {
        let mut line = TrackLine::new(
            circle_rows(400, 5.0, 1.0)
                .iter()
                .map(|r| Vec2::new(r[0], r[1]))
                .collect(),
        );
        let full = SegmentGrid::build(line.points());
        line.grid = SegmentGrid::build_capped(line.points(), full.segs.len() / 3);
        let g = &line.grid;
        let empty = g.starts.windows(2).filter(|w| w[0] == w[1]).count();
        assert!(empty > 0 && empty < g.nx * g.ny, "{empty} of {} cells", g.nx * g.ny);
        for a in 0..80 {
            for b in 0..80 {
                let p = Vec2::new(
                    -7.0 + 14.0 * (a as f64 + 0.3) / 80.0,
                    -7.0 + 14.0 * (b as f64 + 0.7) / 80.0,
                );
                assert_eq!(line.project(p), line.project_brute_force(p), "{p:?}");
            }
        }
    }

    #[test]
    fn hairline_tracks_are_rejected() {
        // Borders 1e-9 m apart at every row.
        let hair: Vec<[f64; 6]> = rect_rows()
            .iter()
            .map(|r| {
                let (cx, cy) = (r[0], r[1]);
                let (dx, dy) = ((r[2] - cx).signum() * 0.5e-9, (r[3] - cy).signum() * 0.5e-9);
                [
                    cx,
                    cy,
                    cx + dx * 0.5f64.sqrt(),
                    cy + dy * 0.5f64.sqrt(),
                    cx - dx * 0.5f64.sqrt(),
                    cy - dy * 0.5f64.sqrt(),
                ]
            })
            .collect();
        let e = Track::from_rows("t", "hair.csv", hair, LoadOptions::default())
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("hair.csv") && e.contains("row 0") && e.contains("1.000e-9 m wide") && e.contains("0.3 m"),
            "{e}"
        );
        // Wide at every row, but an outer vertex comes within 5 cm of the inner border.
        let mut pinched = rect_rows();
        pinched.insert(1, [2.0, 0.0, 3.0, 0.5, 1.0, 0.45]);
        let e = Track::from_rows("t", "pinch.csv", pinched, LoadOptions::default())
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("pinch.csv")
                && e.contains("row 1")
                && e.contains("5.000e-2 m wide")
                && e.contains("inner border"),
            "{e}"
        );
        // A track just wider than the limit loads.
        Track::from_rows("t", "ok.csv", circle_rows(64, 3.0, 0.31), LoadOptions::default()).unwrap();
    }

    #[test]
    fn identical_rows_count_as_one_distinct_point() {
        for sanitize in [true, false] {
            let rows = vec![[1.0, 2.0, 1.0, 2.5, 1.0, 1.5]; 10];
            let e = Track::from_rows(
                "t",
                "same.csv",
                rows,
                LoadOptions {
                    sanitize_waypoints: sanitize,
                },
            )
            .unwrap_err()
            .to_string();
            assert!(
                e.contains("same.csv") && e.contains("only 1 distinct centre point;"),
                "{e}"
            );
        }
        // Alternating between two points is two distinct points, however many rows.
        let (a, b) = ([0.0, 0.0, 0.0, 0.5, 0.0, -0.5], [1.0, 0.0, 1.0, 0.5, 1.0, -0.5]);
        let e = Track::from_rows("t", "ab.csv", vec![a, b, a, b, a], LoadOptions::default())
            .unwrap_err()
            .to_string();
        assert!(e.contains("only 2 distinct centre points"), "{e}");
    }

    #[test]
    fn csv_quirks() {
        let opts = LoadOptions::default();
        let body: String = rect_rows()
            .iter()
            .map(|r| format!("{},{},{},{},{},{}\n", r[0], r[1], r[2], r[3], r[4], r[5]))
            .collect();
        // A byte-order mark, CRLF line ends, comments before the header.
        let text = format!("\u{feff}{}", body.replace('\n', "\r\n"));
        assert_eq!(
            Track::from_csv_str("bom.csv", &text, opts).unwrap().waypoints().len(),
            5
        );
        let text = format!("# exported\ncx,cy,ix,iy,ox,oy\n{body}");
        assert_eq!(
            Track::from_csv_str("hdr.csv", &text, opts).unwrap().waypoints().len(),
            5
        );
        // A first line with numbers and a typo is a broken row, not a header.
        let text = format!("0,0,0.5,0.5,-0.5,-0.5x\n{body}");
        let e = Track::from_csv_str("typo.csv", &text, opts).unwrap_err().to_string();
        assert!(e.contains("typo.csv") && e.contains("line 1"), "{e}");
        // A megabyte-long line is quoted by its start only.
        let text = format!("{body}{}\n", "9,".repeat(500_000));
        let e = Track::from_csv_str("long.csv", &text, opts).unwrap_err().to_string();
        assert!(e.contains("long.csv") && e.contains("line 6") && e.len() < 300, "{e}");
        let text = format!("{body}1,2,3,4,5,6,x\n");
        let e = Track::from_csv_str("cols.csv", &text, opts).unwrap_err().to_string();
        assert!(e.contains("line 6") && e.contains("not six"), "{e}");
    }

    /// A valid `.npy` header with `shape` and `descr` replaced by the given text.
    fn npy_with_header(dict: &str, data: &[u8]) -> Vec<u8> {
        let mut header = dict.to_string();
        while !(10 + header.len() + 1).is_multiple_of(64) {
            header.push(' ');
        }
        header.push('\n');
        let mut out = b"\x93NUMPY\x01\x00".to_vec();
        out.extend_from_slice(&(header.len() as u16).to_le_bytes());
        out.extend_from_slice(header.as_bytes());
        out.extend_from_slice(data);
        out
    }

    #[test]
    fn npy_headers_that_npyz_trusts_are_checked_first() {
        let opts = LoadOptions::default();
        let data: Vec<u8> = rect_rows().iter().flatten().flat_map(|v| v.to_le_bytes()).collect();
        let good = npy_with_header("{'descr': '<f8', 'fortran_order': False, 'shape': (5, 6), }", &data);
        Track::from_npy_bytes("good.npy", &good, opts).unwrap();
        let cases = [
            // Dimensions whose product overflows u64 (npyz multiplies them unchecked).
            (
                "{'descr': '<f8', 'fortran_order': False, 'shape': (4294967296, 4294967296, 6), }",
                "product",
            ),
            (
                "{'descr': '<f8', 'fortran_order': False, 'shape': (0, 4294967296, 4294967296), }",
                "product",
            ),
            (
                "{'descr': '<f8', 'fortran_order': False, 'shape': (99999999999999999999999, 6), }",
                "product",
            ),
            // More rows than the data holds, or than are accepted.
            (
                "{'descr': '<f8', 'fortran_order': False, 'shape': (9, 6), }",
                "truncated",
            ),
            (
                "{'descr': '<f8', 'fortran_order': False, 'shape': (123456789, 6), }",
                "at most 10000",
            ),
            ("{'descr': '<i8', 'fortran_order': False, 'shape': (5, 6), }", "float64"),
        ];
        for (dict, expect) in cases {
            let bytes = npy_with_header(dict, &data);
            let e = within(5.0, dict, move || Track::from_npy_bytes("h.npy", &bytes, opts))
                .unwrap_err()
                .to_string();
            assert!(e.contains("h.npy") && e.contains(expect), "{dict}: {e}");
        }
        // Deep nesting (the header parser recurses per bracket).
        let deep = format!(
            "{{'descr': '<f8', 'fortran_order': False, 'shape': {}6{}, }}",
            "(".repeat(3000),
            ")".repeat(3000)
        );
        let e = Track::from_npy_bytes("deep.npy", &npy_with_header(&deep, &data), opts)
            .unwrap_err()
            .to_string();
        assert!(e.contains("deep.npy") && e.contains("3001 deep"), "{e}");
        // A header length beyond the file, and one beyond numpy's limit (version 2: u32).
        let mut cut = good.clone();
        cut.truncate(40);
        let e = Track::from_npy_bytes("cut.npy", &cut, opts).unwrap_err().to_string();
        assert!(e.contains("cut.npy") && e.contains("truncated"), "{e}");
        let mut v2 = b"\x93NUMPY\x02\x00".to_vec();
        v2.extend_from_slice(&u32::MAX.to_le_bytes());
        let e = Track::from_npy_bytes("v2.npy", &v2, opts).unwrap_err().to_string();
        assert!(e.contains("v2.npy") && e.contains("4294967295 bytes"), "{e}");
    }

    #[test]
    fn from_path_refuses_what_is_not_a_track_file() {
        let opts = LoadOptions::default();
        let e = Track::from_path(Path::new("/dev/zero"), opts).unwrap_err().to_string();
        assert!(e.contains("/dev/zero") && e.contains(".npy or .csv"), "{e}");
        let dir = std::env::temp_dir().join(format!("racer-track-{}", std::process::id()));
        std::fs::create_dir_all(dir.join("d.csv")).unwrap();
        let e = Track::from_path(&dir.join("d.csv"), opts).unwrap_err().to_string();
        assert!(e.contains("d.csv"), "{e}");
        let big = dir.join("big.csv");
        std::fs::write(&big, vec![b'#'; MAX_FILE_BYTES as usize + 1]).unwrap();
        let e = Track::from_path(&big, opts).unwrap_err().to_string();
        assert!(e.contains("big.csv") && e.contains("larger than 16 MiB"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn border_crossing_search_matches_the_quadratic_scan() {
        // The sweep must report the same (lowest) pair as trying every pair in order.
        fn quadratic(a: &[Vec2], b: &[Vec2], same: bool) -> Option<(usize, usize)> {
            let n = a.len() - 1;
            for i in 0..n {
                for j in 0..b.len() - 1 {
                    if same && (j < i + 2 || (i == 0 && j == n - 1)) {
                        continue;
                    }
                    if segments_cross(a[i], a[i + 1], b[j], b[j + 1]) {
                        return Some((i, j));
                    }
                }
            }
            None
        }
        let mut rng = rand_pcg::Pcg64::new(7, 11);
        use rand::Rng;
        for case in 0..300 {
            let n = 4 + case % 40;
            let mut pts: Vec<Vec2> = (0..n)
                .map(|_| Vec2::new(rng.gen_range(0.0..10.0), rng.gen_range(0.0..10.0)))
                .collect();
            pts.push(pts[0]);
            let mut other: Vec<Vec2> = (0..n)
                .map(|_| Vec2::new(rng.gen_range(0.0..10.0), rng.gen_range(0.0..10.0)))
                .collect();
            other.push(other[0]);
            assert_eq!(first_crossing(&pts, &pts, true), quadratic(&pts, &pts, true));
            assert_eq!(first_crossing(&pts, &other, false), quadratic(&pts, &other, false));
        }
    }

    proptest! {
        #[test]
        fn projection_is_the_nearest_point(px in 0.0..8.0f64, py in 0.0..5.5f64) {
            let t = wide();
            let p = Vec2::new(px, py);
            let proj = t.center().project(p);
            // No vertex and no sampled point is nearer than the projection.
            let pts = t.center().points();
            for w in pts.windows(2) {
                for k in 0..=8 {
                    let q = w[0].lerp(w[1], k as f64 / 8.0);
                    prop_assert!(p.dist(q) + 1e-9 >= proj.dist);
                }
            }
            // The projected point is at arc length s.
            prop_assert!((t.center().point_at(proj.s) - proj.point).norm() < 1e-9);
        }

        #[test]
        fn grid_projection_equals_brute_force(px in -2.0..10.0f64, py in -2.0..7.5f64) {
            for name in ["reInvent2019_wide", "Vegas_track"] {
                let t = cached(name);
                let p = Vec2::new(px, py);
                for line in [t.center(), t.inner_border(), t.outer_border(), t.inner_lane()] {
                    prop_assert_eq!(line.project(p), line.project_brute_force(p));
                }
            }
        }

        #[test]
        fn road_grid_equals_polygon_test(px in -1.0..9.5f64, py in -1.0..7.0f64) {
            for name in ["reInvent2019_wide", "reInvent2019_track"] {
                let t = cached(name);
                let p = Vec2::new(px, py);
                prop_assert_eq!(t.on_road(p), t.on_road_exact(p));
            }
        }

        #[test]
        fn reversed_projection_mirrors_arc_length(s in 0.01..16.6f64) {
            let t = wide();
            let r = wide_reversed();
            let p = t.center().point_at(s);
            let sf = t.locate(p).s;
            let sr = r.locate(p).s;
            prop_assert!(((sf + sr) - t.length()).abs() < 1e-6, "sf {} sr {}", sf, sr);
        }

        #[test]
        fn closest_waypoints_bracket_the_projection(s in 0.0..16.63f64) {
            let t = wide();
            let loc = t.locate(t.center().point_at(s));
            let [prev, next] = loc.closest_waypoints;
            let nd = t.ndists();
            prop_assert!(nd[prev] <= loc.ndist);
            if next != 0 { prop_assert!(loc.ndist < nd[next]); }
            prop_assert_eq!(next, (prev + 1) % nd.len());
        }

        #[test]
        fn left_of_center_flips_with_direction(s in 0.0..16.63f64, off in 0.05..0.45f64) {
            let t = wide();
            let r = wide_reversed();
            let c = t.center().point_at(s);
            let left = t.center().direction_at(s).perp();
            let p = c + left * off;   // left of travel in the forward (CCW) direction
            prop_assert!(t.locate(p).is_left_of_center);
            prop_assert!(!r.locate(p).is_left_of_center);
            let q = c - left * off;
            prop_assert!(!t.locate(q).is_left_of_center);
            prop_assert!(r.locate(q).is_left_of_center);
        }
    }
}
