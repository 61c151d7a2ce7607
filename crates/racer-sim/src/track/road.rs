//! The on-road test's lookup grid: each cell off the road, on it, or mixed (tested exactly).

use super::*;

/// Cells of the plane that lie wholly on or wholly off the road (no border within the
/// cell's half-diagonal of its centre), so `on_road` needs the exact polygon test only near
/// the borders.
#[derive(Debug, Clone)]
pub(super) struct RoadGrid {
    pub(super) origin: Vec2,
    pub(super) cell: f64,
    pub(super) nx: usize,
    pub(super) ny: usize,
    /// 0 off the road, 1 on it, 2 mixed (test exactly).
    pub(super) class: Vec<u8>,
}

impl RoadGrid {
    pub(super) const CELL: f64 = 0.05;
    pub(super) const MIXED: u8 = 2;
    /// Most cells (a byte each, built in linear time). The simapp tracks need at most
    /// 150 000; a bigger track gets bigger cells instead.
    pub(super) const MAX_CELLS: f64 = (1u32 << 20) as f64;

    /// A grid with no cells: every query takes the exact test.
    pub(super) fn empty() -> Self {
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
    pub(super) fn build(inner: &TrackLine, outer: &TrackLine) -> Self {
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
    pub(super) fn class(&self, p: Vec2) -> u8 {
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
