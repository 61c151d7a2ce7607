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

mod files;
mod line;
pub mod racing_line;
mod road;
#[cfg(test)]
mod tests;

use files::*;
use line::*;
pub use line::{LineProjection, TrackLine};
pub use racing_line::{RacingLine, RacingLineError, RacingLineOptions, RacingLinePoint};
use road::*;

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

    /// This track with the road `scale` times as wide: every border point moved along its
    /// row's centre-to-border segment (lanes follow, being the midpoints). The result passes
    /// the same checks as a loaded file, so a scale that makes the borders cross or the road
    /// too narrow is an error, not a broken track.
    pub fn with_width_scale(&self, scale: f64) -> Result<Track, TrackError> {
        let file = format!("{} with the road {scale}× as wide", self.name);
        if !(scale.is_finite() && scale > 0.0) {
            return Err(invalid(&file, "the width scale must be a positive number"));
        }
        let (c, i, o) = (self.center.points(), self.inner.points(), self.outer.points());
        let rows = (0..c.len())
            .map(|k| {
                let inner = c[k].lerp(i[k], scale);
                let outer = c[k].lerp(o[k], scale);
                [c[k].x, c[k].y, inner.x, inner.y, outer.x, outer.y]
            })
            .collect();
        // The lines are already sanitised; keeping every row keeps the waypoint indices.
        let opts = LoadOptions {
            sanitize_waypoints: false,
        };
        let mut track = Track::from_rows(&self.name, &file, rows, opts)?;
        track.reversed = self.reversed;
        track.file_rows = self.file_rows;
        Ok(track)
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
