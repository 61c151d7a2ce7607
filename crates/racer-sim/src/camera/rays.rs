//! Per-pixel rays: the pinhole model and each pixel's fixed floor point and mip level in
//! the car frame.

use crate::geometry::Vec2;

use super::texture::LEVELS;
use super::CameraConfig;

/// What one pixel sees of the floor, in the car frame relative to its camera's optical
/// centre (the same for every camera of the rig: they differ by a translation only).
#[derive(Debug, Clone, Copy)]
pub(super) struct FloorRay {
    /// Texture taps (car frame, in texels of `level`): one, or two along the long axis of
    /// the footprint.
    pub(super) taps: [[f32; 2]; 2],
    /// Mip level of the taps.
    pub(super) level: u8,
    /// 0: the ray misses the floor (sky); 1 or 2: taps used.
    pub(super) count: u8,
}

/// Pinhole model shared by the precomputation and the object pass.
#[derive(Debug, Clone, Copy)]
pub(super) struct Pinhole {
    /// Focal length in pixels.
    pub(super) f: f64,
    pub(super) cx: f64,
    pub(super) cy: f64,
    pub(super) cos_p: f64,
    pub(super) sin_p: f64,
}

impl Pinhole {
    pub(super) fn new(cfg: &CameraConfig) -> Self {
        Pinhole {
            f: (cfg.width as f64 / 2.0) / (cfg.hfov / 2.0).tan(),
            cx: cfg.width as f64 / 2.0,
            cy: cfg.height as f64 / 2.0,
            cos_p: cfg.pitch.cos(),
            sin_p: cfg.pitch.sin(),
        }
    }

    /// Car-frame ray direction (forward, left, up) through image point (`u`, `v`) (pixel
    /// units, `v` down from the top), scaled so the optical-axis component is 1.
    pub(super) fn ray(&self, u: f64, v: f64) -> [f64; 3] {
        let left = (self.cx - u) / self.f;
        let up = (self.cy - v) / self.f;
        [self.cos_p + self.sin_p * up, left, -self.sin_p + self.cos_p * up]
    }
}

/// Options that exist for the tests (to show what mip-mapping buys).
#[derive(Debug, Clone, Copy)]
pub(super) struct RayOptions {
    pub(super) mipmaps: bool,
}

pub(super) fn floor_rays(cfg: &CameraConfig, cam: &Pinhole, texel: f64, opts: RayOptions) -> Vec<FloorRay> {
    let hit = |u: f64, v: f64| -> Option<Vec2> {
        let d = cam.ray(u, v);
        (d[2] < 0.0).then(|| {
            let t = cfg.mount_z / -d[2];
            Vec2::new(t * d[0], t * d[1])
        })
    };
    let mut rays = Vec::with_capacity(cfg.width * cfg.height);
    for row in 0..cfg.height {
        for col in 0..cfg.width {
            let (u, v) = (col as f64 + 0.5, row as f64 + 0.5);
            let Some(p) = hit(u, v) else {
                rays.push(FloorRay {
                    taps: [[0.0; 2]; 2],
                    level: 0,
                    count: 0,
                });
                continue;
            };
            // Taps are stored in the texel units of their level, so a frame only rotates
            // and offsets them.
            let one = |q: Vec2, level: usize| {
                let k = 1.0 / (texel * (1u32 << level) as f64);
                [(q.x * k) as f32, (q.y * k) as f32]
            };
            let single = |level: usize| FloorRay {
                taps: [one(p, level), one(p, level)],
                level: level as u8,
                count: 1,
            };
            if !opts.mipmaps {
                rays.push(single(0));
                continue;
            }
            // The pixel's footprint on the floor: the images of its horizontal and vertical
            // extents. Pixels next to the horizon see the far floor, which is uniform.
            let (Some(l), Some(r), Some(t), Some(b)) =
                (hit(u - 0.5, v), hit(u + 0.5, v), hit(u, v - 0.5), hit(u, v + 0.5))
            else {
                rays.push(single(LEVELS - 1));
                continue;
            };
            let (du, dv) = (r - l, b - t);
            let (major, other) = if du.norm() >= dv.norm() { (du, dv) } else { (dv, du) };
            let rho_max = major.norm();
            let rho_min = major.cross(other).abs() / rho_max.max(1e-12);
            // A bilinear tap on a box-filtered level of texel size T averages over about
            // ±T, about what PIL's bilinear downscale averages over (±1 output pixel). Two
            // taps split the long axis between them when the footprint is elongated.
            let level_for =
                |size: f64| (size.max(1e-9) / texel).log2().round().clamp(0.0, (LEVELS - 1) as f64) as usize;
            let single_level = level_for(rho_max / 2.0);
            // Where one level-0 tap already covers the footprint, a second buys nothing.
            if single_level == 0 || rho_max <= 2.0 * rho_min {
                rays.push(single(single_level));
            } else {
                let level = level_for((rho_max / 4.0).max(rho_min / 2.0));
                let off = major * 0.25;
                rays.push(FloorRay {
                    taps: [one(p - off, level), one(p + off, level)],
                    level: level as u8,
                    count: 2,
                });
            }
        }
    }
    rays
}
