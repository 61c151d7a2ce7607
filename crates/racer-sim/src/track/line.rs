//! Closed polylines with arc-length bookkeeping (the simapp's shapely `LinearRing`) and the
//! grid that makes nearest-segment queries exact and fast.

use super::*;

/// A closed polyline with arc-length bookkeeping: the shapely `LinearRing` of the simapp.
#[derive(Debug, Clone)]
pub struct TrackLine {
    /// Vertices including the closing duplicate (`pts[0] == pts[n]`).
    pub(super) pts: Vec<Vec2>,
    /// Arc length at each vertex; `cum[0] = 0`, `cum[n] = length`.
    pub(super) cum: Vec<f64>,
    pub(super) length: f64,
    /// Candidate segments per grid cell, so `project` looks at a handful of segments.
    pub(super) grid: SegmentGrid,
}

/// A uniform grid over a line's neighbourhood listing, for each cell, every segment that can
/// be the nearest one to some point of the cell. A point in cell c is at most `h` (the
/// half-diagonal) from c's centre, so a segment whose distance to the centre exceeds the
/// smallest one by more than 2h can never be nearest there. Queries outside the grid, or in
/// a cell left without a list by the memory budget, scan every segment; either way the
/// answer is the exact brute-force one. Cells grow beyond `CELL` when a track is so large
/// or so finely sampled that the default would cost too much to build.
#[derive(Debug, Clone)]
pub(super) struct SegmentGrid {
    pub(super) origin: Vec2,
    pub(super) cell: f64,
    pub(super) nx: usize,
    pub(super) ny: usize,
    /// `starts[k]..starts[k+1]` indexes `segs` for cell k (row-major).
    pub(super) starts: Vec<u32>,
    pub(super) segs: Vec<u32>,
}

impl SegmentGrid {
    pub(super) const CELL: f64 = 0.2;
    pub(super) const MARGIN: f64 = 1.5;
    /// Most (cell, segment) distances a build may compute. The simapp tracks need at most
    /// 3.4 million at the default cell size; beyond the budget the cells grow, which only
    /// lengthens the candidate lists (the answers stay exact).
    pub(super) const MAX_WORK: f64 = 2e7;
    /// Most candidate entries over all cells (4 bytes each). The simapp tracks need at most
    /// 130 000; a long loop of dense waypoints can put most segments in every inner cell.
    pub(super) const MAX_CANDIDATES: usize = 1 << 21;
    /// Most cells, whatever the segment count: every cell costs a few distance evaluations
    /// even for a handful of segments. The simapp tracks need at most 11 400.
    pub(super) const MAX_CELLS: f64 = (1u32 << 16) as f64;

    /// A grid with no cells: every query scans all segments.
    pub(super) fn empty() -> Self {
        SegmentGrid {
            origin: Vec2::ZERO,
            cell: 1.0,
            nx: 0,
            ny: 0,
            starts: vec![0],
            segs: Vec::new(),
        }
    }

    pub(super) fn build(pts: &[Vec2]) -> Self {
        Self::build_capped(pts, Self::MAX_CANDIDATES)
    }

    pub(super) fn build_capped(pts: &[Vec2], max_candidates: usize) -> Self {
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
    pub(super) fn candidates(&self, p: Vec2) -> Option<&[u32]> {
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
pub(super) fn grid_bounds<'a>(pts: impl Iterator<Item = &'a Vec2>) -> Option<(Vec2, Vec2)> {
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
pub(super) fn grid_dims(base: f64, w: f64, h: f64, extra: usize, max_cells: f64) -> Option<(f64, usize, usize)> {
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
    pub(super) fn project_among(&self, p: Vec2, segments: impl Iterator<Item = usize>) -> LineProjection {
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
    pub(super) fn segment_at(&self, s: f64) -> (usize, f64) {
        let s = s.rem_euclid(self.length);
        // First vertex with cum > s, minus one.
        let i = self.cum.partition_point(|&c| c <= s).saturating_sub(1);
        (i.min(self.pts.len() - 2), s)
    }

    /// The segment at arc length `s` (wrapping) and the fraction of it that `s` lies along,
    /// in [0, 1) (0 on a zero-length segment). The borders' rows correspond to the
    /// centreline's, so the same segment and fraction of a border give the cross-section.
    pub(super) fn segment_fraction(&self, s: f64) -> (usize, f64) {
        let (i, s) = self.segment_at(s);
        let seg_len = self.cum[i + 1] - self.cum[i];
        (
            i,
            if seg_len > 0.0 {
                (s - self.cum[i]) / seg_len
            } else {
                0.0
            },
        )
    }

    /// The point at arc length `s`, wrapping around the loop.
    pub fn point_at(&self, s: f64) -> Vec2 {
        let (i, f) = self.segment_fraction(s);
        if f == 0.0 {
            return self.pts[i];
        }
        self.pts[i].lerp(self.pts[i + 1], f)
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
