//! The LiDAR: a planar ray fan cast exactly against the objects' footprints.
//!
//! What it sees: the obstacle boxes and bot cars only. The track borders are flat paint, and
//! the mount height (0.16145 m) is below the box height (0.25 m) and about the bot height
//! (0.19 m), so both kinds are hit at their drawn footprints (box 0.4 × 0.3 m, bot
//! 0.3235 × 0.1961 m: pass [`crate::scene::SceneObject::footprint`]s as targets).
//! Facts: `shared/reference/deepracer_sim_facts.md` §5 (LiDAR) and §10 item 1–2.
//!
//! Each scan is O(beams × targets) with no allocation: per target the ray origin and the car's
//! rotation are moved into the target's frame once, then every beam is a slab test with
//! multiplications only (the same arithmetic as [`OrientedRect::ray_hit`], checked against it
//! in the tests).

use crate::geometry::{wrap_angle, OrientedRect, Pose, Vec2};
use rand::Rng;
use rand_distr::StandardNormal;
use std::f64::consts::{PI, TAU};

/// How beam indices map to angles in the car frame (0 = straight ahead, positive =
/// counter-clockwise, i.e. to the left). The real layout is an open question (facts §10.1).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LidarLayout {
    /// The GT v0 handout: "readings uniformly spread over 360°, starting from ∼−2.8°
    /// counter-clockwise": `θ_i = (i − ½) · 360° / beams`. With 64 beams: beam 0 at −2.8125°,
    /// beam 1 at +2.8125°, beam 16 at 87.1875° (left), beam 32 at 177.1875° (behind), beam 48
    /// at 267.1875° = −92.8° (right).
    #[default]
    Uniform360,
    /// The Gazebo sensor of the simapp: ±150° in the sensor frame, mounted with yaw π:
    /// `θ_i = π + (−150° + i · 300° / (beams − 1))`, wrapped to (−π, π]. Beam 0 is at 30°
    /// (front-left), the middle beams point behind, the last is at 330° = −30°; nothing covers
    /// the 60° straight ahead. One beam points straight behind.
    Simapp300,
}

/// LiDAR settings.
#[derive(Debug, Clone, PartialEq)]
pub struct LidarParams {
    /// Number of beams (64).
    pub beams: usize,
    /// Beam index → angle map.
    pub layout: LidarLayout,
    /// Readings are clipped up to this (0.15 m); a target nearer (or a ray starting inside
    /// one) reads `min_range`.
    pub min_range: f64,
    /// Readings are clipped down to this; no return reads `max_range`. 1.0 m is the GT/paper
    /// clip (`ObservationClippingFilter(0.15, 1.0)`); the community simapp's sensor reaches 12 m.
    pub max_range: f64,
    /// Standard deviation of the Gaussian range noise (m). 0.0 by default; 0.01 is the simapp's.
    pub noise_std: f64,
    /// Mount point ahead of base_link along the body x axis (0.02913 m, `hokuyo_joint`).
    pub mount_x: f64,
}

impl Default for LidarParams {
    fn default() -> Self {
        LidarParams {
            beams: 64,
            layout: LidarLayout::Uniform360,
            min_range: 0.15,
            max_range: 1.0,
            noise_std: 0.0,
            mount_x: 0.02913,
        }
    }
}

impl LidarParams {
    /// Angle of beam `i` in the car frame, radians in (−π, π] (0 = ahead, positive = left);
    /// see [`LidarLayout`] for the two maps.
    pub fn beam_angle(&self, i: usize) -> f64 {
        let n = self.beams.max(1) as f64;
        match self.layout {
            LidarLayout::Uniform360 => wrap_angle((i as f64 - 0.5) * TAU / n),
            LidarLayout::Simapp300 => {
                let half = 150f64.to_radians();
                let step = if self.beams > 1 { 2.0 * half / (n - 1.0) } else { 0.0 };
                let sensor = if self.beams > 1 { -half + i as f64 * step } else { 0.0 };
                wrap_angle(PI + sensor)
            }
        }
    }

    /// Rejects impossible settings: no beams, non-finite or negative ranges, `min_range >
    /// max_range`, a negative or non-finite noise, a non-finite mount offset.
    pub fn validate(&self) -> Result<(), String> {
        if self.beams == 0 {
            return Err("LiDAR needs at least one beam".into());
        }
        if !(self.min_range.is_finite() && self.min_range >= 0.0) {
            return Err(format!(
                "LiDAR min_range must be finite and ≥ 0, got {}",
                self.min_range
            ));
        }
        if !(self.max_range.is_finite() && self.max_range > 0.0) {
            return Err(format!(
                "LiDAR max_range must be finite and > 0, got {}",
                self.max_range
            ));
        }
        if self.min_range > self.max_range {
            return Err(format!(
                "LiDAR min_range ({}) must not exceed max_range ({})",
                self.min_range, self.max_range
            ));
        }
        if !(self.noise_std.is_finite() && self.noise_std >= 0.0) {
            return Err(format!(
                "LiDAR noise_std must be finite and ≥ 0, got {}",
                self.noise_std
            ));
        }
        if !self.mount_x.is_finite() {
            return Err(format!("LiDAR mount_x must be finite, got {}", self.mount_x));
        }
        Ok(())
    }
}

/// A LiDAR with its beam directions precomputed.
#[derive(Debug, Clone)]
pub struct Lidar {
    params: LidarParams,
    /// Unit beam directions in the car frame.
    dirs: Vec<Vec2>,
}

impl Lidar {
    /// Precomputes the beam directions (car frame). Call [`LidarParams::validate`] first; invalid
    /// settings do not panic but give meaningless ranges.
    pub fn new(params: LidarParams) -> Self {
        let dirs = (0..params.beams)
            .map(|i| Vec2::from_angle(params.beam_angle(i)))
            .collect();
        Lidar { params, dirs }
    }

    /// The settings.
    pub fn params(&self) -> &LidarParams {
        &self.params
    }

    /// Number of beams (the length `scan` fills).
    pub fn beams(&self) -> usize {
        self.dirs.len()
    }

    /// Ranges in metres for the car at `car` (base_link pose), one per beam in index order,
    /// written to `out[..beams]` (a shorter `out` gets its first beams only). Each range is the
    /// exact distance from the mount point (`mount_x` ahead of base_link) along the beam to the
    /// nearest target rectangle (2-D ray vs oriented rectangle, as [`OrientedRect::ray_hit`]);
    /// plus Gaussian noise of `noise_std` when there is a return (drawn from `rng`, before
    /// clipping; a no-return stays exactly `max_range`, since Gazebo reports a miss, not a
    /// noisy distance); then clipped to [`min_range`, `max_range`].
    pub fn scan(&self, car: &Pose, targets: &[OrientedRect], rng: &mut impl Rng, out: &mut [f32]) {
        let p = &self.params;
        let origin = car.to_world(Vec2::new(p.mount_x, 0.0));
        let n = self.dirs.len().min(out.len());
        let out = &mut out[..n];
        out.iter_mut().for_each(|v| *v = f32::INFINITY);
        for t in targets {
            let half_l = 0.5 * t.length;
            let half_w = 0.5 * t.width;
            // Ray origin in the target's frame, and the rotation car frame → target frame.
            let o = t.pose.to_local(origin);
            let (s, c) = (car.yaw - t.pose.yaw).sin_cos();
            // Cheap reject: a target farther than max_range (plus its half-diagonal) is unseen.
            let reach = p.max_range + half_l.hypot(half_w);
            if o.norm_sq() > reach * reach {
                continue;
            }
            for (r, d) in out.iter_mut().zip(&self.dirs) {
                let dx = c * d.x - s * d.y;
                let dy = s * d.x + c * d.y;
                if let Some(hit) = slab(o.x, o.y, dx, dy, half_l, half_w) {
                    let hit = hit as f32;
                    if hit < *r {
                        *r = hit;
                    }
                }
            }
        }
        let (lo, hi) = (p.min_range as f32, p.max_range as f32);
        let noisy = p.noise_std > 0.0;
        for r in out.iter_mut() {
            let mut v = *r;
            if v.is_finite() {
                if noisy {
                    let z: f64 = rng.sample(StandardNormal);
                    v += (z * p.noise_std) as f32;
                }
            } else {
                v = hi;
            }
            // max/min rather than clamp: no panic even for settings that failed validation.
            *r = v.max(lo).min(hi);
        }
    }

    /// `SECTOR_LIDAR` (`ObservationSectorDiscretizeFilter` with one value per sector): the beams
    /// are split into `sectors` runs of consecutive beams (sector `k` holds beams
    /// `[k·n/sectors, (k+1)·n/sectors)`, i.e. `n/8` each for 8 sectors); sector `k` is 1.0 when
    /// its smallest range is below `clip` (`SECTOR_LIDAR_CLIPPING_DIST`, 0.5 m), else 0.0.
    /// Writes `out[..sectors]` (as much of it as `out` holds); an empty sector reads 0.0.
    pub fn sectors(ranges: &[f32], sectors: usize, clip: f32, out: &mut [f32]) {
        let n = ranges.len();
        for (k, o) in out.iter_mut().take(sectors).enumerate() {
            let (a, b) = (k * n / sectors, (k + 1) * n / sectors);
            let near = ranges[a..b].iter().any(|&r| r < clip);
            *o = if near { 1.0 } else { 0.0 };
        }
    }
}

/// Slab test of the ray `o + t·d` (t ≥ 0) against the centred box `|x| ≤ hl, |y| ≤ hw`:
/// [`OrientedRect::ray_hit`] in the box's own frame.
#[inline(always)]
fn slab(ox: f64, oy: f64, dx: f64, dy: f64, hl: f64, hw: f64) -> Option<f64> {
    let mut t0 = 0.0_f64;
    let mut t1 = f64::INFINITY;
    for (o, d, h) in [(ox, dx, hl), (oy, dy, hw)] {
        if d.abs() < 1e-15 {
            if o.abs() > h {
                return None;
            }
        } else {
            let inv = 1.0 / d;
            let ta = (-h - o) * inv;
            let tb = (h - o) * inv;
            let (ta, tb) = if ta > tb { (tb, ta) } else { (ta, tb) };
            t0 = t0.max(ta);
            t1 = t1.min(tb);
            if t0 > t1 {
                return None;
            }
        }
    }
    Some(t0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use rand::SeedableRng;
    use rand_pcg::Pcg64;

    fn rng() -> Pcg64 {
        Pcg64::seed_from_u64(7)
    }

    fn box_at(x: f64, y: f64, yaw: f64) -> OrientedRect {
        OrientedRect::new(Pose::new(x, y, yaw), 0.4, 0.3)
    }

    #[test]
    fn uniform_angle_map() {
        let p = LidarParams::default();
        let deg = |i| p.beam_angle(i).to_degrees();
        assert!((deg(0) + 2.8125).abs() < 1e-9);
        assert!((deg(1) - 2.8125).abs() < 1e-9);
        assert!((deg(16) - 87.1875).abs() < 1e-9);
        assert!((deg(32) - 177.1875).abs() < 1e-9);
        assert!((deg(48) + 92.8125).abs() < 1e-9);
        assert!((deg(63) + 8.4375).abs() < 1e-9);
    }

    #[test]
    fn simapp300_has_a_front_gap() {
        let p = LidarParams {
            layout: LidarLayout::Simapp300,
            ..LidarParams::default()
        };
        let angles: Vec<f64> = (0..64).map(|i| p.beam_angle(i).to_degrees()).collect();
        assert!(angles.iter().all(|a| a.abs() >= 30.0 - 1e-9), "{angles:?}");
        assert!((angles[0] - 30.0).abs() < 1e-9);
        assert!((angles[63] + 30.0).abs() < 1e-9);
        // Monotone CCW sweep through the back.
        let unwrapped: Vec<f64> = angles.iter().map(|a| a.rem_euclid(360.0)).collect();
        assert!(unwrapped.windows(2).all(|w| w[1] > w[0]));
        // A box straight ahead is invisible, one straight behind is seen.
        let lidar = Lidar::new(p);
        let mut out = [0f32; 64];
        lidar.scan(&Pose::default(), &[box_at(0.5, 0.0, 0.0)], &mut rng(), &mut out);
        assert!(out.iter().all(|&r| r == 1.0));
        lidar.scan(&Pose::default(), &[box_at(-0.5, 0.0, 0.0)], &mut rng(), &mut out);
        assert!(out.iter().any(|&r| r < 1.0));
    }

    #[test]
    fn box_straight_ahead_exact_ranges() {
        let p = LidarParams::default();
        let lidar = Lidar::new(p.clone());
        // Box centre 0.5 m ahead of the mount: its near face is 0.5 − 0.2 = 0.3 m ahead.
        let car = Pose::new(1.0, 2.0, 0.7);
        let centre = car.to_world(Vec2::new(p.mount_x + 0.5, 0.0));
        let target = OrientedRect::new(
            Pose {
                pos: centre,
                yaw: car.yaw,
            },
            0.4,
            0.3,
        );
        let mut out = [0f32; 64];
        lidar.scan(&car, &[target], &mut rng(), &mut out);
        let expect = (0.3 / 2.8125f64.to_radians().cos()) as f32;
        assert!((out[0] - expect).abs() < 1e-5, "{} vs {expect}", out[0]);
        assert!((out[1] - expect).abs() < 1e-5);
        // Beams hitting the 0.3 m wide face: |0.3·tan θ| ≤ 0.15 → θ ≤ 26.6°: beams 0–5, 60–63.
        for (i, &r) in out.iter().enumerate() {
            let a = p.beam_angle(i);
            if a.abs() < 26.0f64.to_radians() {
                assert!((r as f64 - 0.3 / a.cos()).abs() < 1e-5, "beam {i}: {r}");
            } else if a.abs() > 60.0f64.to_radians() {
                assert_eq!(r, 1.0, "beam {i}");
            }
        }
    }

    #[test]
    fn near_target_reads_min_range_and_far_reads_max() {
        let lidar = Lidar::new(LidarParams::default());
        let mut out = [0f32; 64];
        // Face 0.05 m ahead of the mount.
        let t = box_at(0.02913 + 0.25, 0.0, 0.0);
        lidar.scan(&Pose::default(), &[t], &mut rng(), &mut out);
        assert_eq!(out[0], 0.15);
        assert_eq!(out[1], 0.15);
        // The mount inside a box: every beam reads min_range.
        lidar.scan(&Pose::default(), &[box_at(0.0, 0.0, 0.3)], &mut rng(), &mut out);
        assert!(out.iter().all(|&r| r == 0.15));
        // Nothing: max_range, also with a longer range configured.
        let far = Lidar::new(LidarParams {
            max_range: 12.0,
            ..LidarParams::default()
        });
        far.scan(&Pose::default(), &[], &mut rng(), &mut out);
        assert!(out.iter().all(|&r| r == 12.0));
        let wall = OrientedRect::new(Pose::new(5.0 + 0.02913 + 0.2, 0.0, 0.0), 0.4, 2.0);
        far.scan(&Pose::default(), &[wall], &mut rng(), &mut out);
        assert!((out[0] - (5.0 / 2.8125f64.to_radians().cos()) as f32).abs() < 1e-4);
    }

    #[test]
    fn left_box_is_seen_by_beam_16() {
        let lidar = Lidar::new(LidarParams::default());
        let mut out = [0f32; 64];
        let car = Pose::new(0.0, 0.0, 1.2);
        let mount = car.to_world(Vec2::new(0.02913, 0.0));
        // 0.5 m to the car's left of the mount.
        let c = mount + Vec2::from_angle(car.yaw).perp() * 0.5;
        lidar.scan(&car, &[box_at(c.x, c.y, car.yaw)], &mut rng(), &mut out);
        let nearest = (0..64).min_by(|&a, &b| out[a].total_cmp(&out[b])).unwrap();
        assert!((15..=17).contains(&nearest), "nearest beam {nearest}: {out:?}");
        assert!(out[16] < 0.5 && out[48] == 1.0);
    }

    #[test]
    fn noise_has_the_configured_std() {
        let lidar = Lidar::new(LidarParams {
            noise_std: 0.01,
            ..LidarParams::default()
        });
        let t = box_at(0.02913 + 0.7, 0.0, 0.0);
        let mut out = [0f32; 64];
        let mut r = rng();
        let (mut n, mut sum, mut sum_sq) = (0.0, 0.0, 0.0);
        let truth = 0.5 / 2.8125f64.to_radians().cos();
        for _ in 0..4000 {
            lidar.scan(&Pose::default(), &[t], &mut r, &mut out);
            for &v in &out[..2] {
                let e = v as f64 - truth;
                n += 1.0;
                sum += e;
                sum_sq += e * e;
            }
            // No return stays exact.
            assert_eq!(out[32], 1.0);
        }
        let mean = sum / n;
        let std = (sum_sq / n - mean * mean).sqrt();
        assert!((std - 0.01).abs() < 0.001, "std {std}");
        assert!(mean.abs() < 0.001, "mean {mean}");
    }

    #[test]
    fn sectors_are_binary() {
        let mut ranges = [1.0f32; 64];
        ranges[3] = 0.4; // sector 0
        ranges[17] = 0.5; // sector 2: not below the clip
        ranges[63] = 0.2; // sector 7
        let mut out = [9f32; 8];
        Lidar::sectors(&ranges, 8, 0.5, &mut out);
        assert_eq!(out, [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]);
        // Never panics on odd inputs.
        Lidar::sectors(&ranges[..5], 8, 0.5, &mut out);
        Lidar::sectors(&ranges, 0, 0.5, &mut out);
        Lidar::sectors(&ranges, 8, 0.5, &mut out[..3]);
    }

    #[test]
    fn validate_rejects_nonsense() {
        assert!(LidarParams::default().validate().is_ok());
        for bad in [
            LidarParams {
                beams: 0,
                ..LidarParams::default()
            },
            LidarParams {
                min_range: 2.0,
                ..LidarParams::default()
            },
            LidarParams {
                max_range: f64::NAN,
                ..LidarParams::default()
            },
            LidarParams {
                noise_std: -0.1,
                ..LidarParams::default()
            },
        ] {
            assert!(bad.validate().is_err(), "{bad:?}");
        }
    }

    proptest! {
        #[test]
        fn scan_matches_ray_hit(
            cx in -1.0..1.0f64, cy in -1.0..1.0f64, cyaw in -PI..PI,
            tx in -1.5..1.5f64, ty in -1.5..1.5f64, tyaw in -PI..PI,
        ) {
            let p = LidarParams { max_range: 12.0, min_range: 0.0, ..LidarParams::default() };
            let lidar = Lidar::new(p.clone());
            let car = Pose::new(cx, cy, cyaw);
            let t = box_at(tx, ty, tyaw);
            let mut out = [0f32; 64];
            lidar.scan(&car, &[t], &mut rng(), &mut out);
            let origin = car.to_world(Vec2::new(p.mount_x, 0.0));
            for (i, &r) in out.iter().enumerate() {
                let dir = Vec2::from_angle(car.yaw + p.beam_angle(i));
                let expect = t.ray_hit(origin, dir).map_or(12.0, |h| h.min(12.0));
                prop_assert!((r as f64 - expect).abs() < 1e-5, "beam {} {} vs {}", i, r, expect);
                // Consistent with point sampling: a point just short of a hit in front of the
                // origin is outside the box (the hit really is the first boundary crossing).
                if expect > 1e-3 && expect < 12.0 {
                    prop_assert!(!t.contains(origin + dir * (expect - 1e-4)));
                }
            }
        }
    }
}
