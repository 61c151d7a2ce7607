//! Planar geometry shared by the track, the car, the sensors and the objects.
//!
//! Everything here is in metres and radians, in the Gazebo world frame of the track
//! (x east, y north, yaw counter-clockwise from +x). `f64` throughout: the reward
//! parameters must match the simapp's shapely computations to many digits.

use serde::{Deserialize, Serialize};
use std::ops::{Add, Mul, Neg, Sub};

/// A 2-D point or vector.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Vec2 {
    pub x: f64,
    pub y: f64,
}

impl Vec2 {
    pub const ZERO: Vec2 = Vec2 { x: 0.0, y: 0.0 };

    #[inline]
    pub const fn new(x: f64, y: f64) -> Self {
        Vec2 { x, y }
    }
    /// Unit vector at angle `a` (radians) from +x.
    #[inline]
    pub fn from_angle(a: f64) -> Self {
        let (s, c) = a.sin_cos();
        Vec2 { x: c, y: s }
    }
    #[inline]
    pub fn dot(self, o: Vec2) -> f64 {
        self.x * o.x + self.y * o.y
    }
    /// z component of the 3-D cross product: > 0 when `o` is counter-clockwise of `self`.
    #[inline]
    pub fn cross(self, o: Vec2) -> f64 {
        self.x * o.y - self.y * o.x
    }
    #[inline]
    pub fn norm_sq(self) -> f64 {
        self.dot(self)
    }
    #[inline]
    pub fn norm(self) -> f64 {
        self.norm_sq().sqrt()
    }
    #[inline]
    pub fn dist(self, o: Vec2) -> f64 {
        (self - o).norm()
    }
    /// Angle from +x, in (−π, π].
    #[inline]
    pub fn angle(self) -> f64 {
        self.y.atan2(self.x)
    }
    /// Rotated 90° counter-clockwise.
    #[inline]
    pub fn perp(self) -> Vec2 {
        Vec2 { x: -self.y, y: self.x }
    }
    /// Rotated by `a` radians counter-clockwise.
    #[inline]
    pub fn rotate(self, a: f64) -> Vec2 {
        let (s, c) = a.sin_cos();
        Vec2 {
            x: c * self.x - s * self.y,
            y: s * self.x + c * self.y,
        }
    }
    #[inline]
    pub fn lerp(self, o: Vec2, t: f64) -> Vec2 {
        self + (o - self) * t
    }
    #[inline]
    pub fn is_finite(self) -> bool {
        self.x.is_finite() && self.y.is_finite()
    }
}

impl Add for Vec2 {
    type Output = Vec2;
    #[inline]
    fn add(self, o: Vec2) -> Vec2 {
        Vec2::new(self.x + o.x, self.y + o.y)
    }
}
impl Sub for Vec2 {
    type Output = Vec2;
    #[inline]
    fn sub(self, o: Vec2) -> Vec2 {
        Vec2::new(self.x - o.x, self.y - o.y)
    }
}
impl Mul<f64> for Vec2 {
    type Output = Vec2;
    #[inline]
    fn mul(self, k: f64) -> Vec2 {
        Vec2::new(self.x * k, self.y * k)
    }
}
impl Neg for Vec2 {
    type Output = Vec2;
    #[inline]
    fn neg(self) -> Vec2 {
        Vec2::new(-self.x, -self.y)
    }
}

/// A planar pose: position and yaw (radians, counter-clockwise from +x).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Pose {
    pub pos: Vec2,
    pub yaw: f64,
}

impl Pose {
    pub const fn new(x: f64, y: f64, yaw: f64) -> Self {
        Pose {
            pos: Vec2::new(x, y),
            yaw,
        }
    }
    /// Body-frame point (forward, left) to world frame.
    #[inline]
    pub fn to_world(&self, local: Vec2) -> Vec2 {
        self.pos + local.rotate(self.yaw)
    }
    /// World point to body frame (forward, left).
    #[inline]
    pub fn to_local(&self, world: Vec2) -> Vec2 {
        (world - self.pos).rotate(-self.yaw)
    }
    /// Unit vector along the body x axis.
    #[inline]
    pub fn forward(&self) -> Vec2 {
        Vec2::from_angle(self.yaw)
    }
}

/// Wraps an angle into (−π, π].
pub fn wrap_angle(a: f64) -> f64 {
    let mut r = a.rem_euclid(std::f64::consts::TAU);
    if r > std::f64::consts::PI {
        r -= std::f64::consts::TAU;
    }
    r
}

/// Closest point on segment `a`–`b` to `p`, as the parameter `t ∈ [0, 1]`.
#[inline]
pub fn segment_param(p: Vec2, a: Vec2, b: Vec2) -> f64 {
    let ab = b - a;
    let len_sq = ab.norm_sq();
    if len_sq == 0.0 {
        return 0.0;
    }
    ((p - a).dot(ab) / len_sq).clamp(0.0, 1.0)
}

/// Squared distance from `p` to segment `a`–`b`.
#[inline]
pub fn segment_dist_sq(p: Vec2, a: Vec2, b: Vec2) -> f64 {
    let t = segment_param(p, a, b);
    (a.lerp(b, t) - p).norm_sq()
}

/// Whether segments `p1`–`p2` and `q1`–`q2` properly cross (touching endpoints do not count).
pub fn segments_cross(p1: Vec2, p2: Vec2, q1: Vec2, q2: Vec2) -> bool {
    let d1 = (p2 - p1).cross(q1 - p1);
    let d2 = (p2 - p1).cross(q2 - p1);
    let d3 = (q2 - q1).cross(p1 - q1);
    let d4 = (q2 - q1).cross(p2 - q1);
    d1 * d2 < 0.0 && d3 * d4 < 0.0
}

/// Even-odd point-in-polygon test on a closed ring given without the closing duplicate.
/// Points exactly on an edge may land either way, as with any floating-point test; shapely's
/// `contains` excludes the boundary, which only matters on a set of measure zero.
pub fn point_in_ring(p: Vec2, ring: &[Vec2]) -> bool {
    let mut inside = false;
    let n = ring.len();
    let mut j = n - 1;
    for i in 0..n {
        let a = ring[i];
        let b = ring[j];
        if (a.y > p.y) != (b.y > p.y) {
            let x = a.x + (p.y - a.y) * (b.x - a.x) / (b.y - a.y);
            if p.x < x {
                inside = !inside;
            }
        }
        j = i;
    }
    inside
}

/// Signed area of a ring (without closing duplicate): > 0 when counter-clockwise.
pub fn signed_area(ring: &[Vec2]) -> f64 {
    let n = ring.len();
    let mut s = 0.0;
    for i in 0..n {
        let a = ring[i];
        let b = ring[(i + 1) % n];
        s += a.cross(b);
    }
    0.5 * s
}

/// An oriented rectangle: a centre pose plus full length (along the pose's x axis) and width.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OrientedRect {
    pub pose: Pose,
    pub length: f64,
    pub width: f64,
}

impl OrientedRect {
    pub fn new(pose: Pose, length: f64, width: f64) -> Self {
        OrientedRect { pose, length, width }
    }

    /// The four corners, counter-clockwise starting front-left.
    pub fn corners(&self) -> [Vec2; 4] {
        let hl = 0.5 * self.length;
        let hw = 0.5 * self.width;
        [
            self.pose.to_world(Vec2::new(hl, hw)),
            self.pose.to_world(Vec2::new(-hl, hw)),
            self.pose.to_world(Vec2::new(-hl, -hw)),
            self.pose.to_world(Vec2::new(hl, -hw)),
        ]
    }

    /// Whether a world point lies strictly inside.
    pub fn contains(&self, p: Vec2) -> bool {
        let l = self.pose.to_local(p);
        l.x.abs() < 0.5 * self.length && l.y.abs() < 0.5 * self.width
    }

    /// Exact overlap test (separating axis theorem on the four edge normals).
    /// Rectangles that only touch along an edge count as not overlapping.
    pub fn overlaps(&self, other: &OrientedRect) -> bool {
        let a = self.corners();
        let b = other.corners();
        let axes = [
            self.pose.forward(),
            self.pose.forward().perp(),
            other.pose.forward(),
            other.pose.forward().perp(),
        ];
        for axis in axes {
            let (amin, amax) = project_onto(&a, axis);
            let (bmin, bmax) = project_onto(&b, axis);
            if amax <= bmin || bmax <= amin {
                return false;
            }
        }
        true
    }

    /// Distance along the ray `origin + t·dir` (`dir` a unit vector) to the rectangle's
    /// boundary, for `t ≥ 0`. A ray starting inside returns 0.
    pub fn ray_hit(&self, origin: Vec2, dir: Vec2) -> Option<f64> {
        // Slab test in the rectangle's frame.
        let o = self.pose.to_local(origin);
        let d = dir.rotate(-self.pose.yaw);
        let half = [0.5 * self.length, 0.5 * self.width];
        let oc = [o.x, o.y];
        let dc = [d.x, d.y];
        let mut t0 = 0.0_f64;
        let mut t1 = f64::INFINITY;
        for k in 0..2 {
            if dc[k].abs() < 1e-15 {
                if oc[k].abs() > half[k] {
                    return None;
                }
            } else {
                let inv = 1.0 / dc[k];
                let mut ta = (-half[k] - oc[k]) * inv;
                let mut tb = (half[k] - oc[k]) * inv;
                if ta > tb {
                    std::mem::swap(&mut ta, &mut tb);
                }
                t0 = t0.max(ta);
                t1 = t1.min(tb);
                if t0 > t1 {
                    return None;
                }
            }
        }
        Some(t0)
    }
}

fn project_onto(pts: &[Vec2; 4], axis: Vec2) -> (f64, f64) {
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    for p in pts {
        let v = p.dot(axis);
        lo = lo.min(v);
        hi = hi.max(v);
    }
    (lo, hi)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use std::f64::consts::PI;

    #[test]
    fn wrap_angle_range() {
        assert!((wrap_angle(3.0 * PI) - PI).abs() < 1e-12);
        assert!((wrap_angle(-PI) - PI).abs() < 1e-12);
        assert!((wrap_angle(0.5) - 0.5).abs() < 1e-12);
        assert!((wrap_angle(-2.0 * PI - 0.25) + 0.25).abs() < 1e-12);
    }

    #[test]
    fn ring_orientation_and_containment() {
        let sq = [
            Vec2::new(0.0, 0.0),
            Vec2::new(1.0, 0.0),
            Vec2::new(1.0, 1.0),
            Vec2::new(0.0, 1.0),
        ];
        assert!(signed_area(&sq) > 0.0);
        let mut rev = sq;
        rev.reverse();
        assert!(signed_area(&rev) < 0.0);
        assert!(point_in_ring(Vec2::new(0.5, 0.5), &sq));
        assert!(!point_in_ring(Vec2::new(1.5, 0.5), &sq));
        assert!(!point_in_ring(Vec2::new(0.5, -0.01), &sq));
    }

    #[test]
    fn rect_overlap_cases() {
        let a = OrientedRect::new(Pose::new(0.0, 0.0, 0.0), 2.0, 1.0);
        // Separated along x.
        let b = OrientedRect::new(Pose::new(2.5, 0.0, 0.0), 2.0, 1.0);
        assert!(!a.overlaps(&b));
        // Overlapping.
        let c = OrientedRect::new(Pose::new(1.5, 0.4, 0.3), 2.0, 1.0);
        assert!(c.overlaps(&a) && a.overlaps(&c));
        // A diamond whose corners are all outside `a` but whose edges cross `a`: the
        // corner-in-rectangle test of the simapp misses this, SAT does not.
        let d = OrientedRect::new(Pose::new(0.0, 0.0, PI / 4.0), 3.0, 0.2);
        assert!(d.corners().iter().all(|p| !a.contains(*p)));
        assert!(d.overlaps(&a));
        // Rotated but separated on a rotated axis only.
        let e = OrientedRect::new(Pose::new(1.9, 1.4, PI / 4.0), 1.0, 1.0);
        assert!(!a.overlaps(&e));
    }

    #[test]
    fn ray_hits_rect_faces() {
        let r = OrientedRect::new(Pose::new(2.0, 0.0, 0.0), 1.0, 0.5);
        let t = r.ray_hit(Vec2::ZERO, Vec2::new(1.0, 0.0)).unwrap();
        assert!((t - 1.5).abs() < 1e-12);
        assert!(r.ray_hit(Vec2::ZERO, Vec2::new(-1.0, 0.0)).is_none());
        assert!(r.ray_hit(Vec2::ZERO, Vec2::new(0.0, 1.0)).is_none());
        assert_eq!(r.ray_hit(Vec2::new(2.0, 0.0), Vec2::new(0.0, 1.0)), Some(0.0));
        // Rotated 90°: now 0.5 long in x.
        let r2 = OrientedRect::new(Pose::new(2.0, 0.0, PI / 2.0), 1.0, 0.5);
        let t2 = r2.ray_hit(Vec2::ZERO, Vec2::new(1.0, 0.0)).unwrap();
        assert!((t2 - 1.75).abs() < 1e-12);
    }

    proptest! {
        #[test]
        fn overlap_is_symmetric_and_matches_sampling(
            ax in -2.0..2.0f64, ay in -2.0..2.0f64, ayaw in -PI..PI,
            bx in -2.0..2.0f64, by in -2.0..2.0f64, byaw in -PI..PI,
        ) {
            let a = OrientedRect::new(Pose::new(ax, ay, ayaw), 1.0, 0.6);
            let b = OrientedRect::new(Pose::new(bx, by, byaw), 0.8, 0.4);
            prop_assert_eq!(a.overlaps(&b), b.overlaps(&a));
            // If any sampled point of b lies inside a, they must overlap.
            let mut found = false;
            for i in 0..=10 {
                for j in 0..=10 {
                    let l = Vec2::new((i as f64 / 10.0 - 0.5) * 0.8, (j as f64 / 10.0 - 0.5) * 0.4);
                    if a.contains(b.pose.to_world(l)) { found = true; }
                }
            }
            if found { prop_assert!(a.overlaps(&b)); }
        }

        #[test]
        fn ray_hit_point_is_on_boundary(
            ox in -3.0..3.0f64, oy in -3.0..3.0f64, ang in -PI..PI, yaw in -PI..PI,
        ) {
            let r = OrientedRect::new(Pose::new(0.3, -0.2, yaw), 1.2, 0.7);
            let o = Vec2::new(ox, oy);
            let d = Vec2::from_angle(ang);
            if let Some(t) = r.ray_hit(o, d) {
                let p = r.pose.to_local(o + d * t);
                if t > 0.0 {
                    let on_x = (p.x.abs() - 0.6).abs() < 1e-9 && p.y.abs() <= 0.35 + 1e-9;
                    let on_y = (p.y.abs() - 0.35).abs() < 1e-9 && p.x.abs() <= 0.6 + 1e-9;
                    prop_assert!(on_x || on_y);
                } else {
                    prop_assert!(p.x.abs() <= 0.6 + 1e-9 && p.y.abs() <= 0.35 + 1e-9);
                }
            }
        }

        #[test]
        fn pose_round_trip(x in -5.0..5.0f64, y in -5.0..5.0f64, yaw in -PI..PI, px in -5.0..5.0f64, py in -5.0..5.0f64) {
            let pose = Pose::new(x, y, yaw);
            let p = Vec2::new(px, py);
            let q = pose.to_world(pose.to_local(p));
            prop_assert!((p - q).norm() < 1e-9);
        }
    }
}
