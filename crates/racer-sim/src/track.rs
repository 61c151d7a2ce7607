//! Track loading and the geometric queries the reward parameters are made of.
//!
//! A track file holds one row per waypoint: `[center x, y | inner x, y | outer x, y]`, metres,
//! as a closed loop (the last row repeats the first). This is the AWS `routes/<name>.npy`
//! layout; CSV with the same six columns (and an optional header line) is accepted too.
//!
//! The semantics follow the simapp's `markov/track_geom/track_data.py` (shapely `LinearRing`s):
//! see `shared/reference/deepracer_sim_facts.md` §1–§2 for the sources. A [`Track`] is one
//! driving direction; [`Track::reversed`] gives the other (rows reversed, as the simapp does).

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
    #[error("unknown track {name:?}; built-in tracks are: {known}")]
    UnknownBuiltin { name: String, known: String },
}

fn invalid(file: &str, problem: impl Into<String>) -> TrackError {
    TrackError::Invalid {
        file: file.to_string(),
        problem: problem.into(),
    }
}

/// The track files shipped inside the binary (copied from the simapp's `bundle/routes`,
/// provenance in `crates/racer-sim/tracks/SOURCES.md`).
const BUILTIN: &[(&str, &[u8])] = &[
    ("reInvent2019_wide", include_bytes!("../tracks/reInvent2019_wide.npy")),
    ("reInvent2019_track", include_bytes!("../tracks/reInvent2019_track.npy")),
    ("Vegas_track", include_bytes!("../tracks/Vegas_track.npy")),
    (
        "reInvent2019_wide_mirrored",
        include_bytes!("../tracks/reInvent2019_wide_mirrored.npy"),
    ),
    (
        "reInvent2019_wide_ccw",
        include_bytes!("../tracks/reInvent2019_wide_ccw.npy"),
    ),
    (
        "reInvent2019_wide_cw",
        include_bytes!("../tracks/reInvent2019_wide_cw.npy"),
    ),
    (
        "reInvent2019_track_ccw",
        include_bytes!("../tracks/reInvent2019_track_ccw.npy"),
    ),
    (
        "reInvent2019_track_cw",
        include_bytes!("../tracks/reInvent2019_track_cw.npy"),
    ),
    ("reinvent_base", include_bytes!("../tracks/reinvent_base.npy")),
    ("Oval_track", include_bytes!("../tracks/Oval_track.npy")),
];

/// Names of the built-in tracks, in a stable order (the three project tracks first).
pub fn builtin_track_names() -> Vec<&'static str> {
    BUILTIN.iter().map(|(n, _)| *n).collect()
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
/// smallest one by more than 2h can never be nearest there. Queries outside the grid fall
/// back to scanning every segment; either way the answer is the exact brute-force one.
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

    fn build(pts: &[Vec2]) -> Self {
        let mut lo = Vec2::new(f64::INFINITY, f64::INFINITY);
        let mut hi = Vec2::new(f64::NEG_INFINITY, f64::NEG_INFINITY);
        for p in pts {
            lo = Vec2::new(lo.x.min(p.x), lo.y.min(p.y));
            hi = Vec2::new(hi.x.max(p.x), hi.y.max(p.y));
        }
        let origin = Vec2::new(lo.x - Self::MARGIN, lo.y - Self::MARGIN);
        let cell = Self::CELL;
        let nx = ((hi.x - lo.x + 2.0 * Self::MARGIN) / cell).ceil() as usize + 1;
        let ny = ((hi.y - lo.y + 2.0 * Self::MARGIN) / cell).ceil() as usize + 1;
        let h = 0.5 * cell * std::f64::consts::SQRT_2;
        let nseg = pts.len() - 1;
        let mut starts = Vec::with_capacity(nx * ny + 1);
        let mut segs = Vec::new();
        let mut d = vec![0.0; nseg];
        for j in 0..ny {
            for i in 0..nx {
                starts.push(segs.len() as u32);
                let c = Vec2::new(origin.x + (i as f64 + 0.5) * cell, origin.y + (j as f64 + 0.5) * cell);
                let mut m = f64::INFINITY;
                for (k, dk) in d.iter_mut().enumerate() {
                    *dk = segment_dist_sq(c, pts[k], pts[k + 1]).sqrt();
                    m = m.min(*dk);
                }
                // 1e-9 absorbs rounding in the distances.
                let bound = m + 2.0 * h + 1e-9;
                segs.extend((0..nseg).filter(|&k| d[k] <= bound).map(|k| k as u32));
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

    /// The candidate segments for `p`, or `None` outside the grid.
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
        Some(&self.segs[self.starts[k] as usize..self.starts[k + 1] as usize])
    }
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

    fn build(inner: &TrackLine, outer: &TrackLine) -> Self {
        let mut lo = Vec2::new(f64::INFINITY, f64::INFINITY);
        let mut hi = Vec2::new(f64::NEG_INFINITY, f64::NEG_INFINITY);
        for p in outer.points().iter().chain(inner.points()) {
            lo = Vec2::new(lo.x.min(p.x), lo.y.min(p.y));
            hi = Vec2::new(hi.x.max(p.x), hi.y.max(p.y));
        }
        let margin = 0.5;
        let origin = Vec2::new(lo.x - margin, lo.y - margin);
        let cell = Self::CELL;
        let nx = ((hi.x - lo.x + 2.0 * margin) / cell).ceil() as usize;
        let ny = ((hi.y - lo.y + 2.0 * margin) / cell).ceil() as usize;
        let h = 0.5 * cell * std::f64::consts::SQRT_2 + 1e-9;
        let mut class = Vec::with_capacity(nx * ny);
        for j in 0..ny {
            for i in 0..nx {
                let c = Vec2::new(origin.x + (i as f64 + 0.5) * cell, origin.y + (j as f64 + 0.5) * cell);
                let near = inner.project(c).dist.min(outer.project(c).dist) <= h;
                class.push(if near {
                    Self::MIXED
                } else {
                    (point_in_ring(c, outer.ring()) && !point_in_ring(c, inner.ring())) as u8
                });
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
    pub fn builtin(name: &str, opts: LoadOptions) -> Result<Track, TrackError> {
        let (_, bytes) = BUILTIN
            .iter()
            .find(|(n, _)| *n == name)
            .ok_or_else(|| TrackError::UnknownBuiltin {
                name: name.to_string(),
                known: builtin_track_names().join(", "),
            })?;
        Track::from_npy_bytes(name, bytes, opts)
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
        let file = path.display().to_string();
        let bytes = std::fs::read(path).map_err(|source| TrackError::Io {
            file: file.clone(),
            source,
        })?;
        let name = path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| file.clone());
        let rows = match path.extension().and_then(|e| e.to_str()) {
            Some("npy") => rows_from_npy(&file, &bytes)?,
            Some("csv") => {
                let text = String::from_utf8(bytes).map_err(|_| invalid(&file, "not UTF-8 text"))?;
                rows_from_csv(&file, &text)?
            }
            _ => return Err(invalid(&file, "expected a .npy or .csv file")),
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
        for (i, r) in rows.iter().enumerate() {
            if let Some(c) = r.iter().position(|v| !v.is_finite()) {
                return Err(invalid(
                    file,
                    format!("row {i}, column {c}: value {} is not a finite number", r[c]),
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
        let first = rows[0];
        let last = rows[rows.len() - 1];
        let gap = (0..3)
            .map(|k| Vec2::new(first[2 * k], first[2 * k + 1]).dist(Vec2::new(last[2 * k], last[2 * k + 1])))
            .fold(0.0, f64::max);
        if gap > 1e-3 {
            return Err(invalid(
                file,
                format!("not a closed loop: the last row differs from the first by {gap:.4} m (it must repeat row 0)"),
            ));
        }
        let mut kept: Vec<[f64; 6]> = Vec::with_capacity(rows.len());
        for r in &rows {
            let dup = kept.last().is_some_and(|p| p[0] == r[0] && p[1] == r[1]);
            if !(opts.sanitize_waypoints && dup) {
                kept.push(*r);
            }
        }
        // Make the closure exact so every line is a proper ring.
        let n = kept.len();
        kept[n - 1] = kept[0];
        let distinct = kept[..n - 1]
            .iter()
            .enumerate()
            .filter(|(i, r)| *i == 0 || (r[0], r[1]) != (kept[i - 1][0], kept[i - 1][1]))
            .count();
        if distinct < 3 {
            return Err(invalid(
                file,
                format!("only {distinct} distinct centre points; at least 3 are needed"),
            ));
        }
        let col = |k: usize| -> Vec<Vec2> { kept.iter().map(|r| Vec2::new(r[2 * k], r[2 * k + 1])).collect() };
        let (center, inner, outer) = (col(0), col(1), col(2));
        for (label, line) in [("inner border", &inner), ("outer border", &outer)] {
            if let Some((i, j)) = first_self_crossing(line) {
                return Err(invalid(
                    file,
                    format!("the {label} crosses itself (segments {i} and {j})"),
                ));
            }
        }
        if let Some((i, j)) = first_crossing_between(&inner, &outer) {
            return Err(invalid(
                file,
                format!("the inner and outer borders cross (inner segment {i}, outer segment {j})"),
            ));
        }
        let track = Track::build(name, false, center, inner, outer, file_rows);
        if track.center.length() <= 0.0 {
            return Err(invalid(file, "the centreline has zero length"));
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

fn first_self_crossing(pts: &[Vec2]) -> Option<(usize, usize)> {
    let n = pts.len() - 1; // segments
    for i in 0..n {
        for j in (i + 2)..n {
            if i == 0 && j == n - 1 {
                continue; // adjacent through the closing vertex
            }
            if segments_cross(pts[i], pts[i + 1], pts[j], pts[j + 1]) {
                return Some((i, j));
            }
        }
    }
    None
}

fn first_crossing_between(a: &[Vec2], b: &[Vec2]) -> Option<(usize, usize)> {
    for i in 0..a.len() - 1 {
        for j in 0..b.len() - 1 {
            if segments_cross(a[i], a[i + 1], b[j], b[j + 1]) {
                return Some((i, j));
            }
        }
    }
    None
}

fn rows_from_npy(file: &str, bytes: &[u8]) -> Result<Vec<[f64; 6]>, TrackError> {
    let npy = npyz::NpyFile::new(bytes).map_err(|e| invalid(file, format!("not a readable .npy file: {e}")))?;
    let shape = npy.shape().to_vec();
    if shape.len() != 2 || shape[1] != 6 {
        return Err(invalid(
            file,
            format!("array shape is {shape:?}; expected (N, 6): center x,y | inner x,y | outer x,y"),
        ));
    }
    if npy.order() == npyz::Order::Fortran {
        return Err(invalid(
            file,
            "Fortran-ordered arrays are not supported; save with C order",
        ));
    }
    let dtype = npy.dtype();
    let values: Vec<f64> = if dtype == <f64 as npyz::AutoSerialize>::default_dtype() {
        npy.into_vec::<f64>()
            .map_err(|e| invalid(file, format!("cannot read f64 data: {e}")))?
    } else if dtype == <f32 as npyz::AutoSerialize>::default_dtype() {
        npy.into_vec::<f32>()
            .map_err(|e| invalid(file, format!("cannot read f32 data: {e}")))?
            .into_iter()
            .map(f64::from)
            .collect()
    } else {
        return Err(invalid(
            file,
            format!("dtype {} is not supported; expected float64 or float32", dtype.descr()),
        ));
    };
    Ok(values
        .chunks_exact(6)
        .map(|c| [c[0], c[1], c[2], c[3], c[4], c[5]])
        .collect())
}

fn rows_from_csv(file: &str, text: &str) -> Result<Vec<[f64; 6]>, TrackError> {
    let mut rows = Vec::new();
    for (lineno, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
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
            Err(_) if rows.is_empty() && lineno == 0 => continue, // header line
            Err(_) => {
                return Err(invalid(
                    file,
                    format!("line {}: {line:?} is not six comma-separated numbers", lineno + 1),
                ))
            }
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
