//! What the DeepRacer's cameras see: a small, deterministic software renderer.
//!
//! The world the cameras look at is simple: a flat floor carrying the track (asphalt, white
//! border lines, a dashed centre line), a constant wall/sky shade above the horizon, and
//! solid boxes standing on the floor (obstacles and bot cars). That allows a renderer much
//! cheaper than a rasteriser:
//!
//! - The cameras are rigid on the car and the floor is flat, so each pixel's floor hit point
//!   *in the car frame* is fixed. [`CameraRenderer::new`] computes it once; a frame then costs
//!   one affine transform and one or two bilinear lookups per pixel into a top-down texture of
//!   the track.
//! - The texture is a box-filtered mip pyramid and every pixel's level (and, for strongly
//!   foreshortened pixels, a second tap along the long axis of its footprint) is chosen once
//!   from the pixel's floor footprint, which is also constant in the car frame. This stands
//!   in for the simapp's pipeline (a 640×480 Gazebo image shrunk to 160×120 by PIL's bilinear
//!   `resize`, which averages over about a 2×2-pixel footprint) and keeps far texture from
//!   flickering as the car moves.
//! - Objects are ray-cast (slab test in the box frame) only inside their screen bounding
//!   rectangle, nearest hit wins (depth = distance along the pixel's ray).
//!
//! Greyscale values are the PIL `'L'` luma (ITU-R 601) of the colours, as the simapp's
//! `STEREO_CAMERAS` observation. All per-pixel work is `f32`; `render` allocates nothing.

use crate::geometry::{Pose, Vec2};
use crate::scene::{ObjectKind, SceneObject};
use crate::track::Track;

/// Which camera rig the car carries (the simapp's sensor names).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CameraKind {
    /// `STEREO_CAMERAS`: two greyscale images, channel 0 = left camera, channel 1 = right.
    Stereo,
    /// `FRONT_FACING_CAMERA`: one RGB camera on the car's axis, channels R, G, B.
    FrontRgb,
}

/// Camera geometry and image size. [`Default`] gives the DeepRacer values
/// (deepracer_sim_facts.md §5: `racecar.gazebo`, the camera URDFs, `sensors_rollout.py`).
#[derive(Debug, Clone, PartialEq)]
pub struct CameraConfig {
    /// The rig; default [`CameraKind::Stereo`].
    pub kind: CameraKind,
    /// Image width in pixels; default 160 (640 from Gazebo, resized by PIL).
    pub width: usize,
    /// Image height in pixels; default 120.
    pub height: usize,
    /// Horizontal field of view (rad); default 1.13 (Gazebo camera `horizontal_fov`).
    pub hfov: f64,
    /// Downward pitch of the optical axis (rad); default 15° = 0.2618 (`zed_camera_joint`).
    pub pitch: f64,
    /// Optical centre ahead of base_link (m); default 0.145 (joint + camera link offsets).
    pub mount_x: f64,
    /// Optical centre height above the floor (m); default 0.130.
    pub mount_z: f64,
    /// Stereo baseline (m): the cameras sit at y = ±baseline/2; default 0.06. Unused by
    /// [`CameraKind::FrontRgb`].
    pub baseline: f64,
    /// Objects whose footprint is farther than this from the camera are not drawn (m);
    /// default 10 (they would be a few pixels at most).
    pub object_range: f64,
}

impl Default for CameraConfig {
    fn default() -> Self {
        CameraConfig {
            kind: CameraKind::Stereo,
            width: 160,
            height: 120,
            hfov: 1.13,
            pitch: 15.0_f64.to_radians(),
            mount_x: 0.145,
            mount_z: 0.130,
            baseline: 0.06,
            object_range: 10.0,
        }
    }
}

/// Largest accepted image width (the object pass keeps one row of depths on the stack).
const MAX_WIDTH: usize = 2048;
/// Largest accepted image height.
const MAX_HEIGHT: usize = 2048;

impl CameraConfig {
    /// Channels per image: 2 for stereo (left, right), 3 for RGB.
    pub fn channels(&self) -> usize {
        match self.kind {
            CameraKind::Stereo => 2,
            CameraKind::FrontRgb => 3,
        }
    }

    /// Bytes of one rendered observation: `channels × height × width`.
    pub fn image_len(&self) -> usize {
        self.channels() * self.height * self.width
    }

    /// Checks that the values make a usable camera.
    pub fn validate(&self) -> Result<(), String> {
        if self.width == 0 || self.width > MAX_WIDTH || self.height == 0 || self.height > MAX_HEIGHT {
            return Err(format!(
                "camera image {}×{} must be between 1×1 and {MAX_WIDTH}×{MAX_HEIGHT}",
                self.width, self.height
            ));
        }
        if !(self.hfov > 0.0 && self.hfov < 3.0) {
            return Err(format!("camera hfov {} must be in (0, 3) rad", self.hfov));
        }
        let vfov = 2.0 * ((self.hfov / 2.0).tan() * self.height as f64 / self.width as f64).atan();
        if !(self.pitch.is_finite() && self.pitch.abs() + vfov / 2.0 < std::f64::consts::FRAC_PI_2) {
            return Err(format!(
                "camera pitch {} rad: the view (vertical FOV {vfov:.3} rad) must stay within ±90° of horizontal",
                self.pitch
            ));
        }
        if !self.mount_x.is_finite() {
            return Err(format!("camera mount_x {} must be finite", self.mount_x));
        }
        if !(self.mount_z > 0.0 && self.mount_z.is_finite()) {
            return Err(format!("camera mount_z {} must be above the floor (> 0)", self.mount_z));
        }
        if !(self.baseline >= 0.0 && self.baseline.is_finite()) {
            return Err(format!("camera baseline {} must be ≥ 0", self.baseline));
        }
        if self.object_range.is_nan() || self.object_range <= 0.0 {
            return Err(format!("camera object_range {} must be > 0", self.object_range));
        }
        Ok(())
    }
}

// ---------------------------------------------------------------------------------------
// Colours (sRGB), close to the DeepRacer worlds.

type Rgb = [u8; 3];
/// Asphalt.
const ROAD: Rgb = [72, 72, 72];
/// Border lines.
const BORDER: Rgb = [240, 240, 240];
/// Centre line dashes.
const DASH: Rgb = [235, 190, 40];
/// Floor off the road (a light green carpet).
const FLOOR: Rgb = [120, 168, 96];
/// Everything above the horizon (walls / sky): one constant shade.
const SKY: Rgb = [200, 212, 228];
/// Obstacle boxes (orange) and bot cars (dark blue), before face shading.
const BOX_COLOUR: Rgb = [245, 150, 40];
const BOT_COLOUR: Rgb = [40, 60, 140];
/// Flat shading per face, so faces are told apart: ends (±x of the object), sides (±y), top.
const FACE_SHADE: [f32; 3] = [0.85, 0.62, 1.0];

/// Border line width, inside the road edge (m).
const BORDER_WIDTH: f64 = 0.05;
/// Centre line width (m), and its dashes along the centreline arc length (m).
const DASH_WIDTH: f64 = 0.05;
const DASH_ON: f64 = 0.3;
const DASH_PERIOD: f64 = 0.6;

/// PIL `'L'` conversion (ITU-R 601 luma, PIL's fixed-point rounding).
fn luma(c: Rgb) -> u8 {
    ((c[0] as u32 * 19595 + c[1] as u32 * 38470 + c[2] as u32 * 7471 + 0x8000) >> 16) as u8
}

// ---------------------------------------------------------------------------------------
// The floor texture.

/// Level-0 texel size (m), unless the track is too big for `MAX_TEXELS` texels a side.
const TEXEL: f64 = 0.01;
const MAX_TEXELS: usize = 4096;
/// Floor-coloured margin around the track bounds (m), so the texture's edge is invisible.
const MARGIN: f64 = 0.6;
/// Mip levels (level k has texels 2^k × `TEXEL`).
const LEVELS: usize = 8;
/// Level-0 texels are the average of SUPERSAMPLE² exact samples (anti-aliased edges).
const SUPERSAMPLE: usize = 3;

/// A top-down mip pyramid of the track, in the output colour space, ready for bilinear taps.
struct FloorTexture {
    /// World position of level 0's texel (0, 0) corner (before padding).
    origin: Vec2,
    /// Level-0 texel size (m).
    texel: f64,
    levels: [TexLevel; LEVELS],
}

/// One level of the pyramid as built (no padding): `C` = 1 luma byte per texel, or RGB with a
/// stride of 4 bytes.
struct MipLevel {
    width: usize,
    height: usize,
    data: Vec<u8>,
}

/// Floor-coloured texels added on every side of a level, so a tap outside the texture is a
/// clamp (onto pure floor), not a branch.
const PAD: i32 = 2;

/// One level, padded by [`PAD`] floor texels, as `u32` texels: for luma, texel (i, j) packs
/// the 2×2 block (i, j), (i+1, j), (i, j+1), (i+1, j+1) in bytes 0..4, so a bilinear tap is
/// one load; for RGB it holds R, G, B, 0 of texel (i, j) alone.
struct TexLevel {
    /// Padded width (the row stride in texels).
    width: usize,
    texels: Vec<u32>,
    /// Tap blocks' top-left texels (unpadded coordinates) are clamped to [−PAD, max]: a block
    /// clamped there is all floor, which is the colour outside the texture.
    max_i: i32,
    max_j: i32,
}

impl TexLevel {
    fn new(lv: &MipLevel, rgb: bool, outside: [u8; 3]) -> Self {
        let pad = PAD as usize;
        let (w, h) = (lv.width + 2 * pad, lv.height + 2 * pad);
        let stride = if rgb { 4 } else { 1 };
        // The padded level, texel by texel (R, G, B, 0 or luma in byte 0).
        let fill = u32::from_le_bytes([outside[0], outside[1], outside[2], 0]);
        let mut texel = vec![fill; w * h];
        for j in 0..lv.height {
            for i in 0..lv.width {
                let t = (j * lv.width + i) * stride;
                let mut b = [0u8; 4];
                b[..stride.min(3)].copy_from_slice(&lv.data[t..t + stride.min(3)]);
                texel[(j + pad) * w + i + pad] = u32::from_le_bytes(b);
            }
        }
        let texels = if rgb {
            texel
        } else {
            let mut quads = vec![0u32; w * h];
            for j in 0..h - 1 {
                for i in 0..w - 1 {
                    let at = |x: usize, y: usize| (texel[y * w + x] & 0xff) as u8;
                    quads[j * w + i] = u32::from_le_bytes([at(i, j), at(i + 1, j), at(i, j + 1), at(i + 1, j + 1)]);
                }
            }
            quads
        };
        TexLevel {
            width: w,
            texels,
            max_i: (lv.width + pad - 2) as i32,
            max_j: (lv.height + pad - 2) as i32,
        }
    }

    /// The texel index of the 2×2 block of a bilinear tap at (`u`, `v`) (texel units of
    /// this level, from unpadded texel (0, 0)'s centre) and the tap's weights.
    #[inline(always)]
    fn locate(&self, u: f32, v: f32) -> (usize, f32, f32) {
        // floor(u) without `f32::floor` (a libm call on baseline x86-64) or a saturating
        // cast: round(u − 0.5) by the 1.5·2²³ trick. At exact ties it may give u − 1 with a
        // weight of 1, the same value. Anything beyond 2²² (e.g. far away) gives some
        // integer, which the clamp puts in the padding.
        let (iu, iv) = (round_to_int(u - 0.5), round_to_int(v - 0.5));
        let (fu, fv) = (u - iu as f32, v - iv as f32);
        let i = (iu.max(-PAD).min(self.max_i) + PAD) as usize;
        let j = (iv.max(-PAD).min(self.max_j) + PAD) as usize;
        (j * self.width + i, fu, fv)
    }

    /// [`CHUNK`] luma taps at car-frame points (`x`, `y`) (texels of this level), rotated by
    /// (`c`, `s`) and offset by `o`. Three simple loops over the chunk (coordinates, texel
    /// loads, blends), so the first and last vectorise.
    #[inline(always)]
    fn taps_luma(&self, o: [f32; 2], c: f32, s: f32, x: &[f32; CHUNK], y: &[f32; CHUNK], out: &mut [f32; CHUNK]) {
        let mut at = [0i32; CHUNK];
        let mut fu = [0.0f32; CHUNK];
        let mut fv = [0.0f32; CHUNK];
        let (lo, hi_i, hi_j) = (-PAD as f32, self.max_i as f32, self.max_j as f32);
        let w = self.width as i32;
        for k in 0..CHUNK {
            let u = o[0] + c * x[k] - s * y[k];
            let v = o[1] + s * x[k] + c * y[k];
            // floor(u) as round(u − 0.5), clamped onto the padding (see `locate`); the
            // clamp is on floats (minps/maxps) and the integers are then in range.
            let (iu, iv) = (
                round_to_int(clamp(u - 0.5, lo, hi_i)),
                round_to_int(clamp(v - 0.5, lo, hi_j)),
            );
            fu[k] = u - iu as f32;
            fv[k] = v - iv as f32;
            at[k] = (iv + PAD) * w + iu + PAD;
        }
        let mut q = [0u32; CHUNK];
        for k in 0..CHUNK {
            q[k] = self.texels[at[k] as usize];
        }
        for k in 0..CHUNK {
            let [a, b, c, d] = q[k].to_le_bytes().map(|x| x as f32);
            out[k] = bilinear(a, b, c, d, fu[k], fv[k]);
        }
    }

    /// An RGB tap.
    #[inline(always)]
    fn tap_rgb(&self, u: f32, v: f32) -> [f32; 3] {
        let (at, fu, fv) = self.locate(u, v);
        let w = self.width;
        let (p, q, r, s) = (
            self.texels[at].to_le_bytes(),
            self.texels[at + 1].to_le_bytes(),
            self.texels[at + w].to_le_bytes(),
            self.texels[at + w + 1].to_le_bytes(),
        );
        [0, 1, 2].map(|k| bilinear(p[k] as f32, q[k] as f32, r[k] as f32, s[k] as f32, fu, fv))
    }
}

/// Pixels per chunk of the floor pass.
const CHUNK: usize = 16;

/// `x` clamped to [`lo`, `hi`] by comparisons (minss/maxss; NaN gives `lo`).
#[inline(always)]
fn clamp(x: f32, lo: f32, hi: f32) -> f32 {
    let x = if x > lo { x } else { lo };
    if x < hi {
        x
    } else {
        hi
    }
}

/// Bilinear blend of a 2×2 block (a b / c d) at fractions (`fu`, `fv`).
#[inline(always)]
fn bilinear(a: f32, b: f32, c: f32, d: f32, fu: f32, fv: f32) -> f32 {
    let top = a + (b - a) * fu;
    let bot = c + (d - c) * fu;
    top + (bot - top) * fv
}

/// A shade in [0, 255] to a byte, rounding to nearest without a saturating cast.
#[inline(always)]
fn to_byte(x: f32) -> u8 {
    round_to_int(x) as u8
}

/// The mean of two taps, to a byte.
#[inline(always)]
fn pair_to_byte(x: f32, y: f32) -> u8 {
    to_byte(0.5 * (x + y))
}

/// Texel classes of the exact top-down map.
const CLASS_FLOOR: u8 = 0;
const CLASS_ROAD: u8 = 1;
const CLASS_BORDER: u8 = 2;
const CLASS_DASH: u8 = 3;

impl FloorTexture {
    fn build(track: &Track, rgb: bool) -> Self {
        let (lo, hi) = track.bounds();
        let lo = Vec2::new(lo.x - MARGIN, lo.y - MARGIN);
        let span = (hi.x - lo.x + MARGIN).max(hi.y - lo.y + MARGIN);
        let texel = TEXEL.max(span / MAX_TEXELS as f64);
        // Level-0 sizes are a multiple of 2^(LEVELS-1) so every level halves exactly.
        let align = 1usize << (LEVELS - 1);
        let round_up = |len: f64| ((len / texel).ceil() as usize).div_ceil(align) * align;
        let w0 = round_up(hi.x + MARGIN - lo.x);
        let h0 = round_up(hi.y + MARGIN - lo.y);
        let classes = classify(
            track,
            lo,
            texel / SUPERSAMPLE as f64,
            w0 * SUPERSAMPLE,
            h0 * SUPERSAMPLE,
        );

        let palette: [Rgb; 4] = [FLOOR, ROAD, BORDER, DASH];
        let stride = if rgb { 4 } else { 1 };
        let colour = |class: u8| -> [u32; 3] {
            let c = palette[class as usize];
            if rgb {
                [c[0] as u32, c[1] as u32, c[2] as u32]
            } else {
                [luma(c) as u32, 0, 0]
            }
        };
        // Level 0: box filter of the supersampled classes.
        let ws = w0 * SUPERSAMPLE;
        let n = (SUPERSAMPLE * SUPERSAMPLE) as u32;
        let mut data = vec![0u8; w0 * h0 * stride];
        for j in 0..h0 {
            for i in 0..w0 {
                let mut acc = [0u32; 3];
                for sj in 0..SUPERSAMPLE {
                    let row = (j * SUPERSAMPLE + sj) * ws + i * SUPERSAMPLE;
                    for &class in &classes[row..row + SUPERSAMPLE] {
                        let c = colour(class);
                        acc[0] += c[0];
                        acc[1] += c[1];
                        acc[2] += c[2];
                    }
                }
                let t = (j * w0 + i) * stride;
                for (k, a) in acc.iter().enumerate().take(stride.min(3)) {
                    data[t + k] = ((a + n / 2) / n) as u8;
                }
            }
        }
        let mut levels = vec![MipLevel {
            width: w0,
            height: h0,
            data,
        }];
        for _ in 1..LEVELS {
            let prev = &levels[levels.len() - 1];
            let (w, h) = (prev.width / 2, prev.height / 2);
            let mut data = vec![0u8; w * h * stride];
            for j in 0..h {
                for i in 0..w {
                    for k in 0..stride {
                        let at = |x: usize, y: usize| prev.data[(y * prev.width + x) * stride + k] as u32;
                        let sum =
                            at(2 * i, 2 * j) + at(2 * i + 1, 2 * j) + at(2 * i, 2 * j + 1) + at(2 * i + 1, 2 * j + 1);
                        data[(j * w + i) * stride + k] = ((sum + 2) / 4) as u8;
                    }
                }
            }
            levels.push(MipLevel {
                width: w,
                height: h,
                data,
            });
        }
        let out = colour(CLASS_FLOOR).map(|x| x as u8);
        let levels: Vec<TexLevel> = levels.iter().map(|lv| TexLevel::new(lv, rgb, out)).collect();
        let Ok(levels) = <[TexLevel; LEVELS]>::try_from(levels) else {
            unreachable!("the loop above builds exactly LEVELS levels")
        };
        FloorTexture {
            origin: lo,
            texel,
            levels,
        }
    }
}

/// 1.5·2²³: adding it to an f32 of magnitude < 2²² leaves round-to-nearest(x) in the low
/// mantissa bits.
const ROUNDING_MAGIC: f32 = 12_582_912.0;

/// round(x) for |x| < 2²² (ties to even), anything for other inputs; branch-free.
#[inline(always)]
fn round_to_int(x: f32) -> i32 {
    (x + ROUNDING_MAGIC).to_bits() as i32 - ROUNDING_MAGIC.to_bits() as i32
}

/// The exact class of every sample of a `w × h` grid of `cell`-sized cells from `lo`
/// (sampled at cell centres): road by even-odd scanlines over both borders (the same rule
/// as [`Track::on_road`]), then lines stamped segment by segment near each polyline.
fn classify(track: &Track, lo: Vec2, cell: f64, w: usize, h: usize) -> Vec<u8> {
    let mut classes = vec![CLASS_FLOOR; w * h];
    let centre_x = |i: usize| lo.x + (i as f64 + 0.5) * cell;
    let centre_y = |j: usize| lo.y + (j as f64 + 0.5) * cell;

    // Road: outer ring XOR inner ring, one scanline per row of samples.
    let mut edges: Vec<(Vec2, Vec2)> = Vec::new();
    for ring in [track.outer_border().ring(), track.inner_border().ring()] {
        for k in 0..ring.len() {
            edges.push((ring[k], ring[(k + 1) % ring.len()]));
        }
    }
    let mut xs: Vec<f64> = Vec::new();
    for j in 0..h {
        let y = centre_y(j);
        xs.clear();
        for &(a, b) in &edges {
            if (a.y > y) != (b.y > y) {
                xs.push(a.x + (y - a.y) * (b.x - a.x) / (b.y - a.y));
            }
        }
        xs.sort_by(f64::total_cmp);
        for pair in xs.chunks_exact(2) {
            // Samples with pair[0] <= x < pair[1] are inside (point_in_ring counts p.x < x).
            let first = ((pair[0] - lo.x) / cell - 0.5).ceil().max(0.0) as usize;
            let end = (((pair[1] - lo.x) / cell - 0.5).ceil().max(0.0) as usize).min(w);
            for i in first..end {
                if centre_x(i) >= pair[0] && centre_x(i) < pair[1] {
                    classes[j * w + i] = CLASS_ROAD;
                }
            }
        }
    }

    // Visits every sample within `radius` of segment a–b with its distance and parameter.
    let mut stamp = |a: Vec2, b: Vec2, radius: f64, f: &mut dyn FnMut(&mut u8, f64, f64)| {
        let i0 = ((a.x.min(b.x) - radius - lo.x) / cell - 0.5).floor().max(0.0) as usize;
        let i1 = (((a.x.max(b.x) + radius - lo.x) / cell - 0.5).ceil().max(0.0) as usize).min(w - 1);
        let j0 = ((a.y.min(b.y) - radius - lo.y) / cell - 0.5).floor().max(0.0) as usize;
        let j1 = (((a.y.max(b.y) + radius - lo.y) / cell - 0.5).ceil().max(0.0) as usize).min(h - 1);
        let ab = b - a;
        let len_sq = ab.norm_sq();
        for j in j0..=j1 {
            for i in i0..=i1 {
                let p = Vec2::new(centre_x(i), centre_y(j));
                let t = if len_sq > 0.0 {
                    ((p - a).dot(ab) / len_sq).clamp(0.0, 1.0)
                } else {
                    0.0
                };
                let d = (a.lerp(b, t) - p).norm();
                if d < radius {
                    f(&mut classes[j * w + i], d, t);
                }
            }
        }
    };

    // Border lines: road samples within BORDER_WIDTH of either border.
    for line in [track.outer_border(), track.inner_border()] {
        for seg in line.points().windows(2) {
            stamp(seg[0], seg[1], BORDER_WIDTH, &mut |c, _, _| {
                if *c == CLASS_ROAD {
                    *c = CLASS_BORDER;
                }
            });
        }
    }
    // Centre dashes: within DASH_WIDTH/2 of the centreline, "on" for the first DASH_ON of
    // every DASH_PERIOD of arc length. Near a vertex both segments agree on the arc length
    // to within the line width's share of the turn, so either may decide.
    let center = track.center();
    let cum = center.cumulative();
    for (k, seg) in center.points().windows(2).enumerate() {
        let seg_len = cum[k + 1] - cum[k];
        stamp(seg[0], seg[1], DASH_WIDTH / 2.0, &mut |c, _, t| {
            let s = cum[k] + t * seg_len;
            if s.rem_euclid(DASH_PERIOD) < DASH_ON && *c != CLASS_FLOOR {
                *c = CLASS_DASH;
            }
        });
    }
    classes
}

// ---------------------------------------------------------------------------------------
// Per-pixel rays.

/// What one pixel sees of the floor, in the car frame relative to its camera's optical
/// centre (the same for every camera of the rig: they differ by a translation only).
#[derive(Debug, Clone, Copy)]
struct FloorRay {
    /// Texture taps (car frame, in texels of `level`): one, or two along the long axis of
    /// the footprint.
    taps: [[f32; 2]; 2],
    /// Mip level of the taps.
    level: u8,
    /// 0: the ray misses the floor (sky); 1 or 2: taps used.
    count: u8,
}

/// Pinhole model shared by the precomputation and the object pass.
#[derive(Debug, Clone, Copy)]
struct Pinhole {
    /// Focal length in pixels.
    f: f64,
    cx: f64,
    cy: f64,
    cos_p: f64,
    sin_p: f64,
}

impl Pinhole {
    fn new(cfg: &CameraConfig) -> Self {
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
    fn ray(&self, u: f64, v: f64) -> [f64; 3] {
        let left = (self.cx - u) / self.f;
        let up = (self.cy - v) / self.f;
        [self.cos_p + self.sin_p * up, left, -self.sin_p + self.cos_p * up]
    }
}

/// Options that exist for the tests (to show what mip-mapping buys).
#[derive(Debug, Clone, Copy)]
struct RayOptions {
    mipmaps: bool,
}

fn floor_rays(cfg: &CameraConfig, cam: &Pinhole, texel: f64, opts: RayOptions) -> Vec<FloorRay> {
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

// ---------------------------------------------------------------------------------------
// The renderer.

/// Renders camera images of one track. Built once per track (and camera config), then shared
/// by any number of environments (it is immutable: `Send + Sync`).
pub struct CameraRenderer {
    cfg: CameraConfig,
    cam: Pinhole,
    texture: FloorTexture,
    /// One per pixel, row-major (what `runs` and `taps` are made of; the tests read it).
    #[cfg(test)]
    rays: Vec<FloorRay>,
    /// The floor pixels (all pixels after the sky rows) as runs of one level and tap count.
    runs: Vec<FloorRun>,
    /// Per pixel: the car-frame taps of `rays` (texels of their level), as x0, y0, x1, y1
    /// arrays (padded by a chunk, so the floor pass reads whole chunks).
    taps: [Vec<f32>; 4],
    /// Leading rows that see no floor at all.
    sky_rows: usize,
    /// The sky shade in the output colour space.
    sky: [f32; 3],
    /// Per column: the car-frame left component of its rays (optical component 1), padded
    /// by a chunk.
    col_dy: Vec<f32>,
    /// Object face colours in the output colour space: [kind][face] (kind 0 = box, 1 = bot).
    faces: [[[u8; 3]; 3]; 2],
}

/// Consecutive floor pixels (row-major indices `start..start + len`) whose rays share a
/// mip level and tap count.
#[derive(Debug, Clone, Copy)]
struct FloorRun {
    start: usize,
    len: usize,
    level: usize,
    two: bool,
}

/// At most this many objects (the nearest ones in range) are drawn per camera.
const MAX_DRAWN_OBJECTS: usize = 32;

/// An object prepared for one camera: the camera in the object's frame and its screen box.
#[derive(Debug, Clone, Copy, Default)]
struct PreparedObject {
    /// Camera origin in the object frame (x along its length, z up from the floor).
    origin: [f32; 3],
    /// Rotation from the car frame to the object frame (cos, sin of car yaw − object yaw).
    cos: f32,
    sin: f32,
    half: [f32; 3],
    kind: usize,
    /// Pixel rectangle to ray-cast: columns `cols.0..cols.1`, rows `rows.0..rows.1`.
    cols: (usize, usize),
    rows: (usize, usize),
    dist: f64,
}

impl CameraRenderer {
    /// Builds the renderer for `track`: the track texture and the per-pixel rays (tens of ms).
    /// `cfg` must pass [`CameraConfig::validate`].
    pub fn new(cfg: &CameraConfig, track: &Track) -> Self {
        Self::with_options(cfg, track, RayOptions { mipmaps: true })
    }

    fn with_options(cfg: &CameraConfig, track: &Track, opts: RayOptions) -> Self {
        debug_assert!(cfg.validate().is_ok(), "invalid camera config: {:?}", cfg.validate());
        let rgb = cfg.kind == CameraKind::FrontRgb;
        let texture = FloorTexture::build(track, rgb);
        let cam = Pinhole::new(cfg);
        let rays = floor_rays(cfg, &cam, texture.texel, opts);
        let to_out = |c: Rgb| -> [u8; 3] {
            if rgb {
                c
            } else {
                [luma(c), 0, 0]
            }
        };
        let shade = |c: Rgb, k: f32| -> Rgb { c.map(|x| (x as f32 * k).round().min(255.0) as u8) };
        let faces = [BOX_COLOUR, BOT_COLOUR].map(|c| FACE_SHADE.map(|k| to_out(shade(c, k))));
        let sky = to_out(SKY).map(|x| x as f32);
        let sky_rays = rays.iter().take_while(|r| r.count == 0).count();
        let sky_rows = sky_rays / cfg.width;
        // A ray misses the floor or not by its row alone (the camera only pitches).
        debug_assert!(rays[sky_rows * cfg.width..].iter().all(|r| r.count > 0));
        let mut runs: Vec<FloorRun> = Vec::new();
        for (i, ray) in rays.iter().enumerate().skip(sky_rows * cfg.width) {
            let (level, two) = (ray.level as usize & (LEVELS - 1), ray.count == 2);
            match runs.last_mut() {
                Some(run) if run.level == level && run.two == two => run.len += 1,
                _ => runs.push(FloorRun {
                    start: i,
                    len: 1,
                    level,
                    two,
                }),
            }
        }
        let taps = [(0, 0), (0, 1), (1, 0), (1, 1)].map(|(tap, axis)| {
            let mut v: Vec<f32> = rays.iter().map(|r| r.taps[tap][axis]).collect();
            v.resize(rays.len() + CHUNK, 0.0);
            v
        });
        let (cx, f) = (cam.cx as f32, cam.f as f32);
        let mut col_dy: Vec<f32> = (0..cfg.width).map(|col| (cx - (col as f32 + 0.5)) / f).collect();
        col_dy.resize(cfg.width + CHUNK, 0.0);
        CameraRenderer {
            cfg: cfg.clone(),
            cam,
            col_dy,
            texture,
            sky_rows,
            #[cfg(test)]
            rays,
            runs,
            taps,
            sky,
            faces,
        }
    }

    /// The configuration this renderer was built with.
    pub fn config(&self) -> &CameraConfig {
        &self.cfg
    }

    /// Renders all channels for the car at base_link pose `car` among `objects`, into `out`
    /// (length [`CameraConfig::image_len`]), CHW row-major: channel, then row from the top,
    /// then column from the left.
    pub fn render(&self, car: &Pose, objects: &[SceneObject], out: &mut [u8]) {
        let plane = self.cfg.width * self.cfg.height;
        assert_eq!(
            out.len(),
            self.cfg.image_len(),
            "camera output buffer has the wrong length"
        );
        match self.cfg.kind {
            CameraKind::Stereo => {
                let (left, right) = out.split_at_mut(plane);
                let half = 0.5 * self.cfg.baseline;
                let eyes = [half, -half].map(|side| car.to_world(Vec2::new(self.cfg.mount_x, side)));
                self.render_floor_stereo(car, eyes, left, right);
                self.render_objects(car, eyes[0], objects, &mut [left]);
                self.render_objects(car, eyes[1], objects, &mut [right]);
            }
            CameraKind::FrontRgb => {
                let (r, gb) = out.split_at_mut(plane);
                let (g, b) = gb.split_at_mut(plane);
                let eye = car.to_world(Vec2::new(self.cfg.mount_x, 0.0));
                let mut planes = [r, g, b];
                self.render_floor_rgb(car, eye, &mut planes);
                self.render_objects(car, eye, objects, &mut planes);
            }
        }
    }

    /// Per mip level: the texture coordinates (texels of that level, from texel (0, 0)'s
    /// centre) of the camera at `eye`, to which a frame adds the rotated car-frame taps.
    fn tap_offsets(&self, eye: Vec2) -> [[f32; 2]; LEVELS] {
        let tex = &self.texture;
        let mut offsets = [[0.0f32; 2]; LEVELS];
        for (level, o) in offsets.iter_mut().enumerate() {
            let k = 1.0 / (tex.texel * (1u32 << level) as f64);
            *o = [
                ((eye.x - tex.origin.x) * k - 0.5) as f32,
                ((eye.y - tex.origin.y) * k - 0.5) as f32,
            ];
        }
        offsets
    }

    /// The floor (and sky) of both stereo cameras in one pass over the rays (the cameras'
    /// rays are the same in the car frame; only the offsets differ).
    fn render_floor_stereo(&self, car: &Pose, eyes: [Vec2; 2], left: &mut [u8], right: &mut [u8]) {
        let (s, c) = car.yaw.sin_cos();
        let (c, s) = (c as f32, s as f32);
        let offsets = [self.tap_offsets(eyes[0]), self.tap_offsets(eyes[1])];
        let sky_len = self.sky_rows * self.cfg.width;
        let sky = to_byte(self.sky[0]);
        left[..sky_len].fill(sky);
        right[..sky_len].fill(sky);
        let mut outs = [left, right];
        let mut shade = [[0.0f32; CHUNK]; 2];
        for run in &self.runs {
            let lv = &self.texture.levels[run.level];
            let end = run.start + run.len;
            for at in (run.start..end).step_by(CHUNK) {
                let n = CHUNK.min(end - at);
                let taps = |k: usize| -> &[f32; CHUNK] {
                    let Some(t) = self.taps[k].get(at..at + CHUNK).and_then(|t| t.try_into().ok()) else {
                        unreachable!("the tap arrays are padded by a chunk")
                    };
                    t
                };
                for (eye, out) in outs.iter_mut().enumerate() {
                    let o = offsets[eye][run.level];
                    let shade = &mut shade[eye];
                    lv.taps_luma(o, c, s, taps(0), taps(1), shade);
                    let dst = &mut out[at..at + n];
                    if run.two {
                        let mut second = [0.0f32; CHUNK];
                        lv.taps_luma(o, c, s, taps(2), taps(3), &mut second);
                        for (d, (&a, &b)) in dst.iter_mut().zip(shade.iter().zip(&second)) {
                            *d = pair_to_byte(a, b);
                        }
                    } else {
                        for (d, &a) in dst.iter_mut().zip(shade.iter()) {
                            *d = to_byte(a);
                        }
                    }
                }
            }
        }
    }

    /// The floor (and sky) of the RGB camera at `eye`.
    fn render_floor_rgb(&self, car: &Pose, eye: Vec2, planes: &mut [&mut [u8]; 3]) {
        let (s, c) = car.yaw.sin_cos();
        let (c, s) = (c as f32, s as f32);
        let offsets = self.tap_offsets(eye);
        let sky_len = self.sky_rows * self.cfg.width;
        for (plane, &value) in planes.iter_mut().zip(&self.sky) {
            plane[..sky_len].fill(to_byte(value));
        }
        let [r, g, b] = planes;
        for run in &self.runs {
            let range = run.start..run.start + run.len;
            let lv = &self.texture.levels[run.level];
            let o = offsets[run.level];
            let tap = |x: f32, y: f32| lv.tap_rgb(o[0] + c * x - s * y, o[1] + s * x + c * y);
            let pixels = r[range.clone()]
                .iter_mut()
                .zip(g[range.clone()].iter_mut())
                .zip(b[range.clone()].iter_mut())
                .zip(range);
            for (((r, g), b), i) in pixels {
                let t = self.taps.each_ref().map(|v| v[i]);
                let p = tap(t[0], t[1]);
                let v = if run.two {
                    let q = tap(t[2], t[3]);
                    [0, 1, 2].map(|k| pair_to_byte(p[k], q[k]))
                } else {
                    p.map(to_byte)
                };
                (*r, *g, *b) = (v[0], v[1], v[2]);
            }
        }
    }

    /// Culls and prepares the objects for the camera at `eye`; returns how many are drawn.
    fn prepare(
        &self,
        car: &Pose,
        eye: Vec2,
        objects: &[SceneObject],
        out: &mut [PreparedObject; MAX_DRAWN_OBJECTS],
    ) -> usize {
        let cam = &self.cam;
        let (w, h) = (self.cfg.width, self.cfg.height);
        let mut n = 0;
        for obj in objects {
            let half = [0.5 * obj.length, 0.5 * obj.width, obj.height];
            if !(half[0] > 0.0 && half[1] > 0.0 && half[2] > 0.0) {
                continue;
            }
            let rel = obj.pose.pos - eye;
            let dist = rel.norm() - half[0].hypot(half[1]);
            if dist > self.cfg.object_range {
                continue;
            }
            // Screen rectangle from the 8 corners, in the camera's (forward, left, up) axes.
            let centre = rel.rotate(-car.yaw);
            let rot = obj.pose.yaw - car.yaw;
            let (mut umin, mut umax, mut vmin, mut vmax) =
                (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
            let (mut ahead, mut near) = (0, false);
            for k in 0..8 {
                let corner = Vec2::new(
                    if k & 1 == 0 { half[0] } else { -half[0] },
                    if k & 2 == 0 { half[1] } else { -half[1] },
                );
                let q = centre + corner.rotate(rot);
                let z = if k & 4 == 0 { 0.0 } else { half[2] } - self.cfg.mount_z;
                let fwd = cam.cos_p * q.x - cam.sin_p * z;
                let up = cam.sin_p * q.x + cam.cos_p * z;
                if fwd > 0.0 {
                    ahead += 1;
                }
                if fwd < 1e-3 {
                    near = true;
                    continue;
                }
                let u = cam.cx - cam.f * q.y / fwd;
                let v = cam.cy - cam.f * up / fwd;
                umin = umin.min(u);
                umax = umax.max(u);
                vmin = vmin.min(v);
                vmax = vmax.max(v);
            }
            if ahead == 0 {
                continue;
            }
            // A corner at or behind the camera plane: the projection is unbounded, so test
            // every pixel (the ray cast decides).
            let (cols, rows) = if near {
                ((0, w), (0, h))
            } else {
                // Pixels whose centre (i + 0.5) lies in [min, max], plus one for rounding.
                let span = |lo: f64, hi: f64, len: usize| -> (usize, usize) {
                    let a = (lo - 1.5).ceil().clamp(0.0, len as f64) as usize;
                    let b = (hi + 0.5).floor().clamp(0.0, len as f64) as usize;
                    (a, b.max(a))
                };
                (span(umin, umax, w), span(vmin, vmax, h))
            };
            if cols.0 >= cols.1 || rows.0 >= rows.1 {
                continue;
            }
            let origin = (-rel).rotate(-obj.pose.yaw);
            let (sin, cos) = (-rot).sin_cos();
            let prepared = PreparedObject {
                origin: [origin.x as f32, origin.y as f32, self.cfg.mount_z as f32],
                cos: cos as f32,
                sin: sin as f32,
                half: half.map(|x| x as f32),
                kind: match obj.kind {
                    ObjectKind::Box => 0,
                    ObjectKind::BotCar => 1,
                },
                cols,
                rows,
                dist,
            };
            if n < MAX_DRAWN_OBJECTS {
                out[n] = prepared;
                n += 1;
            } else if let Some(far) = (0..n).max_by(|&i, &j| out[i].dist.total_cmp(&out[j].dist)) {
                // Full: keep the nearest ones.
                if out[far].dist > prepared.dist {
                    out[far] = prepared;
                }
            }
        }
        n
    }

    fn render_objects<const C: usize>(
        &self,
        car: &Pose,
        eye: Vec2,
        objects: &[SceneObject],
        planes: &mut [&mut [u8]; C],
    ) {
        if objects.is_empty() {
            return;
        }
        let mut prepared = [PreparedObject::default(); MAX_DRAWN_OBJECTS];
        let n = self.prepare(car, eye, objects, &mut prepared);
        let prepared = &prepared[..n];
        if prepared.is_empty() {
            return;
        }
        let w = self.cfg.width;
        let row_lo = prepared.iter().map(|o| o.rows.0).min().unwrap_or(0);
        let row_hi = prepared.iter().map(|o| o.rows.1).max().unwrap_or(0);
        let cam = &self.cam;
        let (cos_p, sin_p, f) = (cam.cos_p as f32, cam.sin_p as f32, cam.f as f32);
        let cy = cam.cy as f32;
        let mount_z = self.cfg.mount_z as f32;
        // Per column: the nearest hit so far, and what it hit (0: nothing; else 1 + face
        // index into `palette`). Padded by a chunk: the pass reads whole chunks.
        let mut depth = [0.0f32; MAX_WIDTH + CHUNK];
        let mut hit = [0u8; MAX_WIDTH + CHUNK];
        let palette: [[u8; 3]; 6] = [0, 1, 2, 3, 4, 5].map(|k| self.faces[k / 3][k % 3]);
        for row in row_lo..row_hi {
            // Ray direction (forward, left, up) in the car frame, optical component 1: the
            // forward and up parts depend on the row only, so the floor depth does too.
            let up_c = (cy - (row as f32 + 0.5)) / f;
            let dx = cos_p + sin_p * up_c;
            let dz = -sin_p + cos_p * up_c;
            let floor_t = if dz < 0.0 { mount_z / -dz } else { f32::INFINITY };
            depth.fill(floor_t);
            let (mut lo, mut hi) = (w, 0);
            for obj in prepared.iter().filter(|o| o.rows.0 <= row && row < o.rows.1) {
                // The vertical slab depends on the row only.
                let Some(z_slab) = slab_interval(obj.origin[2], dz, 0.0, obj.half[2]) else {
                    continue;
                };
                let (first, end) = obj.cols;
                (lo, hi) = (lo.min(first), hi.max(end));
                let code = 1 + 3 * obj.kind as u8;
                for start in (first..end).step_by(CHUNK) {
                    let Some(dys) = self.col_dy.get(start..start + CHUNK) else {
                        unreachable!("col_dy is padded by a chunk")
                    };
                    let depth = &mut depth[start..start + CHUNK];
                    let hit = &mut hit[start..start + CHUNK];
                    // Branch-free slab test over the chunk (vectorises), then the depth
                    // test of the first n lanes.
                    let mut ts = [0.0f32; CHUNK];
                    let mut faces = [0u8; CHUNK];
                    for k in 0..CHUNK {
                        let dy = dys[k];
                        let bx = obj.cos * dx - obj.sin * dy;
                        let by = obj.sin * dx + obj.cos * dy;
                        let x_slab = slab_interval_or_empty(obj.origin[0], bx, -obj.half[0], obj.half[0]);
                        let y_slab = slab_interval_or_empty(obj.origin[1], by, -obj.half[1], obj.half[1]);
                        // (No NaN here: plain comparisons are `f32::max`/`min`.)
                        let t_in = max(max(x_slab.0, y_slab.0), z_slab.0);
                        let t_out = min(min(x_slab.1, y_slab.1), z_slab.1);
                        // Entry distance, 0 when the camera is inside the box; +∞ on a miss.
                        let t = max(t_in, 0.0);
                        ts[k] = if t > t_out { f32::INFINITY } else { t };
                        faces[k] = if t_in == z_slab.0 {
                            2
                        } else if t_in == x_slab.0 {
                            0
                        } else {
                            1
                        };
                    }
                    let lanes = depth.iter_mut().zip(hit.iter_mut()).zip(ts.iter().zip(&faces));
                    for ((d, h), (&t, &face)) in lanes.take(end - start) {
                        if t < *d {
                            *d = t;
                            *h = code + face;
                        }
                    }
                }
            }
            let base = row * w;
            for (col, h) in hit.iter_mut().enumerate().take(hi).skip(lo) {
                if *h != 0 {
                    let colour = &palette[(*h - 1) as usize % 6];
                    for k in 0..C {
                        planes[k][base + col] = colour[k];
                    }
                    *h = 0;
                }
            }
        }
    }
}

/// The parameter interval where `origin + t·dir` lies within [lo, hi] on one axis (with
/// ±∞ when the ray is parallel and inside), `None` when parallel and outside.
#[inline(always)]
fn slab_interval(origin: f32, dir: f32, lo: f32, hi: f32) -> Option<(f32, f32)> {
    if dir == 0.0 {
        return (lo <= origin && origin <= hi).then_some((f32::NEG_INFINITY, f32::INFINITY));
    }
    let inv = 1.0 / dir;
    let (t0, t1) = ((lo - origin) * inv, (hi - origin) * inv);
    Some(if t0 < t1 { (t0, t1) } else { (t1, t0) })
}

/// max and min by one comparison (maxss/minss), for values that are not NaN.
#[inline(always)]
fn max(a: f32, b: f32) -> f32 {
    if a > b {
        a
    } else {
        b
    }
}
#[inline(always)]
fn min(a: f32, b: f32) -> f32 {
    if a < b {
        a
    } else {
        b
    }
}

/// [`slab_interval`] without branches: an empty interval (+∞, −∞) instead of `None`.
#[inline(always)]
fn slab_interval_or_empty(origin: f32, dir: f32, lo: f32, hi: f32) -> (f32, f32) {
    let inv = 1.0 / dir;
    let (t0, t1) = ((lo - origin) * inv, (hi - origin) * inv);
    let (a, b) = if t0 < t1 { (t0, t1) } else { (t1, t0) };
    let inside = lo <= origin && origin <= hi;
    let (pa, pb) = if inside {
        (f32::NEG_INFINITY, f32::INFINITY)
    } else {
        (f32::INFINITY, f32::NEG_INFINITY)
    };
    if dir == 0.0 {
        (pa, pb)
    } else {
        (a, b)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::track::LoadOptions;

    fn wide() -> Track {
        Track::builtin("reInvent2019_wide", LoadOptions::default()).expect("built-in track")
    }

    /// The car on the centreline at arc length `s`, heading along it.
    fn car_at(track: &Track, s: f64) -> Pose {
        let p = track.center().point_at(s);
        Pose::new(p.x, p.y, track.center().heading_at(s))
    }

    /// An object whose footprint centre is `ahead` m in front of and `left` m to the left of
    /// base_link, turned `yaw` relative to the car.
    fn object_at(kind: ObjectKind, car: &Pose, ahead: f64, left: f64, yaw: f64) -> SceneObject {
        let p = car.to_world(Vec2::new(ahead, left));
        let (length, width, height) = match kind {
            ObjectKind::Box => (0.4, 0.3, 0.25),
            ObjectKind::BotCar => (0.3235, 0.1961, 0.19),
        };
        SceneObject {
            kind,
            pose: Pose::new(p.x, p.y, car.yaw + yaw),
            length,
            width,
            height,
        }
    }

    fn render(r: &CameraRenderer, car: &Pose, objects: &[SceneObject]) -> Vec<u8> {
        let mut out = vec![0u8; r.config().image_len()];
        r.render(car, objects, &mut out);
        out
    }

    /// Mean column (pixel centres) of the pixels of `plane` where `a` and `b` differ.
    fn diff_centroid(a: &[u8], b: &[u8], w: usize, h: usize, plane: usize) -> Option<f64> {
        let (mut sum, mut n) = (0.0, 0usize);
        for i in 0..w * h {
            let k = plane * w * h + i;
            if a[k] != b[k] {
                sum += (i % w) as f64 + 0.5;
                n += 1;
            }
        }
        (n > 0).then(|| sum / n as f64)
    }

    #[test]
    fn config_defaults_and_validation() {
        let cfg = CameraConfig::default();
        assert_eq!(cfg.validate(), Ok(()));
        assert_eq!(cfg.channels(), 2);
        assert_eq!(cfg.image_len(), 2 * 120 * 160);
        let rgb = CameraConfig {
            kind: CameraKind::FrontRgb,
            ..CameraConfig::default()
        };
        assert_eq!(rgb.image_len(), 3 * 120 * 160);
        for bad in [
            CameraConfig {
                width: 0,
                ..cfg.clone()
            },
            CameraConfig {
                hfov: 0.0,
                ..cfg.clone()
            },
            CameraConfig {
                pitch: 1.4,
                ..cfg.clone()
            },
            CameraConfig {
                mount_z: 0.0,
                ..cfg.clone()
            },
            CameraConfig {
                baseline: f64::NAN,
                ..cfg.clone()
            },
        ] {
            assert!(bad.validate().is_err(), "{bad:?} should be rejected");
        }
    }

    #[test]
    fn start_of_wide_track_is_straight() {
        let t = wide();
        let h0 = t.center().heading_at(0.0);
        for k in 0..=30 {
            let s = k as f64 * 0.1;
            assert!(
                crate::geometry::wrap_angle(t.center().heading_at(s) - h0).abs() < 0.02,
                "s = {s}"
            );
        }
    }

    /// Far from the track only the floor and the sky show, split at the pitch's horizon.
    #[test]
    fn horizon_row_matches_pitch() {
        let t = wide();
        let cfg = CameraConfig::default();
        let r = CameraRenderer::new(&cfg, &t);
        let img = render(&r, &Pose::new(500.0, -300.0, 0.7), &[]);
        let (w, h) = (cfg.width, cfg.height);
        let f = (w as f64 / 2.0) / (cfg.hfov / 2.0).tan();
        let cy = h as f64 / 2.0;
        let expected = (0..h)
            .find(|&row| ((row as f64 + 0.5 - cy) / f).atan() > -cfg.pitch)
            .expect("a floor row");
        // 15° down with f ≈ 126 px puts the horizon about 34 rows above the centre.
        assert!((24..=28).contains(&expected), "{expected}");
        let (sky, floor) = (luma(SKY), luma(FLOOR));
        assert_ne!(sky, floor);
        for plane in 0..2 {
            for row in 0..h {
                for col in 0..w {
                    let v = img[plane * w * h + row * w + col];
                    let want = if row < expected { sky } else { floor };
                    assert_eq!(v, want, "plane {plane} row {row} col {col}");
                }
            }
        }
    }

    #[test]
    fn stereo_disparity_matches_baseline() {
        let t = wide();
        let cfg = CameraConfig::default();
        let r = CameraRenderer::new(&cfg, &t);
        let car = car_at(&t, 0.2);
        let empty = render(&r, &car, &[]);
        let f = (cfg.width as f64 / 2.0) / (cfg.hfov / 2.0).tan();
        for z in [0.6, 1.0, 1.6] {
            // The box's near face `z` m ahead of the optical centres.
            let b = object_at(ObjectKind::Box, &car, cfg.mount_x + z + 0.2, 0.0, 0.0);
            let img = render(&r, &car, &[b]);
            let left = diff_centroid(&empty, &img, cfg.width, cfg.height, 0).expect("box seen on the left");
            let right = diff_centroid(&empty, &img, cfg.width, cfg.height, 1).expect("box seen on the right");
            let want = f * cfg.baseline / z;
            assert!(
                (left - right - want).abs() < 1.5,
                "z = {z}: disparity {} px, expected {want:.2}",
                left - right
            );
            // The right camera sees the box further left.
            assert!(right < left);
        }
    }

    #[test]
    fn left_is_left() {
        let t = wide();
        let cfg = CameraConfig::default();
        let r = CameraRenderer::new(&cfg, &t);
        let car = car_at(&t, 0.2);
        let empty = render(&r, &car, &[]);
        let mid = cfg.width as f64 / 2.0;
        for (side, left_of_car) in [(0.3, true), (-0.3, false)] {
            let b = object_at(ObjectKind::Box, &car, 1.0, side, 0.0);
            let img = render(&r, &car, &[b]);
            for plane in 0..2 {
                let c = diff_centroid(&empty, &img, cfg.width, cfg.height, plane).expect("box seen");
                // A mirrored image would put it > 20 px on the other side.
                if left_of_car {
                    assert!(c < mid - 20.0, "plane {plane}: {c}");
                } else {
                    assert!(c > mid + 20.0, "plane {plane}: {c}");
                }
            }
        }
    }

    #[test]
    fn near_box_hides_far_one_and_covers_road() {
        let t = wide();
        let cfg = CameraConfig::default();
        let r = CameraRenderer::new(&cfg, &t);
        let car = car_at(&t, 0.2);
        let near = object_at(ObjectKind::Box, &car, 1.0, 0.0, 0.0);
        // A bot car (other colour) behind it, smaller on screen: must not show.
        let far = object_at(ObjectKind::BotCar, &car, 2.0, 0.0, 0.0);
        let only_near = render(&r, &car, &[near]);
        assert_eq!(render(&r, &car, &[near, far]), only_near);
        assert_eq!(render(&r, &car, &[far, near]), only_near);
        // The far one alone does show.
        let empty = render(&r, &car, &[]);
        assert_ne!(render(&r, &car, &[far]), empty);
        // Straight ahead, around the horizon row +20, the road gives way to the box colour.
        let (w, h) = (cfg.width, cfg.height);
        let box_greys: Vec<u8> = r.faces[0].iter().map(|c| c[0]).collect();
        let probe = |img: &[u8], plane: usize| img[plane * w * h + 50 * w + w / 2];
        for plane in 0..2 {
            assert!(!box_greys.contains(&probe(&empty, plane)));
            assert!(
                box_greys.contains(&probe(&only_near, plane)),
                "{}",
                probe(&only_near, plane)
            );
        }
    }

    #[test]
    fn box_faces_differ() {
        let t = wide();
        let cfg = CameraConfig::default();
        let r = CameraRenderer::new(&cfg, &t);
        let car = car_at(&t, 0.2);
        let empty = render(&r, &car, &[]);
        for kind in [ObjectKind::Box, ObjectKind::BotCar] {
            let b = object_at(kind, &car, 1.0, 0.0, std::f64::consts::FRAC_PI_4);
            let img = render(&r, &car, &[b]);
            let mut counts = std::collections::BTreeMap::new();
            for i in 0..cfg.width * cfg.height {
                if img[i] != empty[i] {
                    *counts.entry(img[i]).or_insert(0usize) += 1;
                }
            }
            let big = counts.values().filter(|&&n| n >= 30).count();
            assert!(big >= 2, "{kind:?}: {counts:?}");
        }
    }

    /// Mean absolute difference over the far floor (pixels whose footprint picks mip level
    /// ≥ `min_level`) when the car creeps forward by `step` m at arc length `s`.
    fn far_flicker(r: &CameraRenderer, mask: &CameraRenderer, s: f64, yaw: f64, step: f64, min_level: u8) -> f64 {
        let t = wide();
        let mut car = car_at(&t, s);
        car.yaw += yaw;
        let fwd = car.forward();
        let moved = Pose::new(car.pos.x + step * fwd.x, car.pos.y + step * fwd.y, car.yaw);
        let (w, h) = (r.config().width, r.config().height);
        let (a, b) = (render(r, &car, &[]), render(r, &moved, &[]));
        let mut sum = 0.0;
        let mut n = 0;
        for plane in 0..2 {
            for i in 0..w * h {
                let ray = mask.rays[i];
                if ray.count > 0 && ray.level >= min_level {
                    let k = plane * w * h + i;
                    sum += (a[k] as f64 - b[k] as f64).abs();
                    n += 1;
                }
            }
        }
        sum / n as f64
    }

    /// Far texture must not flicker as the car creeps forward. Measured (1 mm steps, far
    /// pixels = mip level ≥ 2 straight / ≥ 3 on the curve): mip-mapped 0.0057 / 0.016 grey
    /// levels, level 0 everywhere 0.0179 / 0.049, i.e. three times more.
    #[test]
    fn mipmaps_keep_far_texture_steady() {
        let t = wide();
        let cfg = CameraConfig::default();
        let mipmapped = CameraRenderer::new(&cfg, &t);
        let level0 = CameraRenderer::with_options(&cfg, &t, RayOptions { mipmaps: false });
        for (s, min_level) in [(0.2, 2), (6.0, 3)] {
            let with = far_flicker(&mipmapped, &mipmapped, s, 0.0, 0.001, min_level);
            let without = far_flicker(&level0, &mipmapped, s, 0.0, 0.001, min_level);
            assert!(with < 0.025, "s = {s}: {with}");
            assert!(without > 2.5 * with, "s = {s}: {without} without mip-maps vs {with}");
        }
    }

    #[test]
    fn rgb_road_is_grey_floor_is_not() {
        let t = wide();
        let cfg = CameraConfig {
            kind: CameraKind::FrontRgb,
            ..CameraConfig::default()
        };
        let r = CameraRenderer::new(&cfg, &t);
        let car = car_at(&t, 0.2);
        let img = render(&r, &car, &[]);
        let (w, h) = (cfg.width, cfg.height);
        // Project a floor point (car frame, m) to its pixel with an independent pinhole.
        let f = (w as f64 / 2.0) / (cfg.hfov / 2.0).tan();
        let pixel = |ahead: f64, left: f64| -> usize {
            let (x, y, z) = (ahead - cfg.mount_x, left, -cfg.mount_z);
            let (c, s) = (cfg.pitch.cos(), cfg.pitch.sin());
            let fwd = c * x - s * z;
            let up = s * x + c * z;
            let u = w as f64 / 2.0 - f * y / fwd;
            let v = h as f64 / 2.0 - f * up / fwd;
            assert!(u >= 0.0 && u < w as f64 && v >= 0.0 && v < h as f64);
            v as usize * w + u as usize
        };
        let rgb = |i: usize| [img[i], img[w * h + i], img[2 * w * h + i]];
        // On the road between the centre line and the border line.
        let road_at = car.to_world(Vec2::new(1.0, 0.25));
        assert!(t.on_road(road_at));
        let road = rgb(pixel(1.0, 0.25));
        assert_eq!(road, ROAD, "{road:?}");
        // Off the road, beyond the border.
        let floor_at = car.to_world(Vec2::new(1.5, 0.8));
        assert!(!t.on_road(floor_at));
        let floor = rgb(pixel(1.5, 0.8));
        assert!(floor[1] as i32 - floor[0] as i32 > 20, "{floor:?}");
        assert_eq!(floor, FLOOR);
    }

    #[test]
    fn rendering_is_deterministic() {
        let t = wide();
        let r = CameraRenderer::new(&CameraConfig::default(), &t);
        let car = car_at(&t, 5.0);
        let objects = [
            object_at(ObjectKind::Box, &car, 1.2, 0.2, 0.3),
            object_at(ObjectKind::BotCar, &car, 2.5, -0.3, -0.2),
        ];
        assert_eq!(render(&r, &car, &objects), render(&r, &car, &objects));
    }

    /// Writes raw renders of a fixed set of scenes to `$CAMERA_DUMP` (for comparing two
    /// versions of the renderer byte by byte): `CAMERA_DUMP=/tmp/a.bin cargo test -p racer-sim
    /// --release camera::tests::dump_raw -- --ignored`.
    #[test]
    #[ignore]
    fn dump_raw() {
        let Ok(path) = std::env::var("CAMERA_DUMP") else {
            return;
        };
        let t = wide();
        let mut all = Vec::new();
        for kind in [CameraKind::Stereo, CameraKind::FrontRgb] {
            let cfg = CameraConfig {
                kind,
                ..CameraConfig::default()
            };
            let r = CameraRenderer::new(&cfg, &t);
            for k in 0..40 {
                let s = k as f64 * 0.77;
                let mut car = car_at(&t, s);
                car.yaw += 0.3 * ((k % 5) as f64 - 2.0);
                let objects: Vec<SceneObject> = (0..(k % 7))
                    .map(|j| {
                        let kind = if j % 3 == 2 {
                            ObjectKind::BotCar
                        } else {
                            ObjectKind::Box
                        };
                        let left = 0.6 * (((j * 7 + k) % 5) as f64 - 2.0) / 2.0;
                        object_at(kind, &car, 0.5 + 0.45 * j as f64, left, 0.4 * (j + k) as f64)
                    })
                    .collect();
                all.extend(render(&r, &car, &objects));
            }
        }
        std::fs::write(&path, &all).expect("write dump");
    }

    /// Writes sample images to the temp dir for eyeballing: `cargo test -p racer-sim
    /// --release camera::tests::dump_pngs -- --ignored`.
    #[test]
    #[ignore]
    fn dump_pngs() {
        let t = wide();
        let dir = std::env::temp_dir();
        for kind in [CameraKind::Stereo, CameraKind::FrontRgb] {
            let cfg = CameraConfig {
                kind,
                ..CameraConfig::default()
            };
            let start = std::time::Instant::now();
            let r = CameraRenderer::new(&cfg, &t);
            eprintln!("{kind:?}: built in {:?}", start.elapsed());
            for s in [0.2, 6.0, 12.0] {
                let car = car_at(&t, s);
                let objects = [
                    object_at(ObjectKind::Box, &car, 1.8, 0.25, 0.0),
                    object_at(ObjectKind::Box, &car, 3.0, -0.3, 0.8),
                    object_at(ObjectKind::BotCar, &car, 1.2, -0.25, 0.1),
                ];
                let img = render(&r, &car, &objects);
                let (w, h) = (cfg.width, cfg.height);
                let name = dir.join(format!("camera_{kind:?}_{s}.png"));
                let file = std::fs::File::create(&name).expect("create png");
                let (pw, colour, data) = match kind {
                    // Left and right side by side.
                    CameraKind::Stereo => {
                        let mut d = vec![0u8; 2 * w * h];
                        for row in 0..h {
                            for col in 0..w {
                                d[row * 2 * w + col] = img[row * w + col];
                                d[row * 2 * w + w + col] = img[w * h + row * w + col];
                            }
                        }
                        (2 * w, png::ColorType::Grayscale, d)
                    }
                    CameraKind::FrontRgb => {
                        let d = (0..w * h)
                            .flat_map(|i| [img[i], img[w * h + i], img[2 * w * h + i]])
                            .collect();
                        (w, png::ColorType::Rgb, d)
                    }
                };
                let mut enc = png::Encoder::new(std::io::BufWriter::new(file), pw as u32, h as u32);
                enc.set_color(colour);
                enc.set_depth(png::BitDepth::Eight);
                enc.write_header()
                    .and_then(|mut wr| wr.write_image_data(&data))
                    .expect("write png");
                eprintln!("wrote {}", name.display());
            }
        }
    }
}
