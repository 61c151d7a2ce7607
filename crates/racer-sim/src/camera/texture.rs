//! The floor texture: colours, the exact top-down classification of the track, and the
//! packed mip pyramid the floor pass samples.

use super::FloorColours;
use crate::geometry::Vec2;
use crate::track::Track;

/// An sRGB colour (the palette below is close to the DeepRacer worlds).
pub(super) type Rgb = [u8; 3];
/// Asphalt.
pub(super) const ROAD: Rgb = [72, 72, 72];
/// Border lines.
pub(super) const BORDER: Rgb = [240, 240, 240];
/// Centre line dashes.
pub(super) const DASH: Rgb = [235, 190, 40];
/// Floor off the road (a light green carpet).
pub(super) const FLOOR: Rgb = [120, 168, 96];
/// Everything above the horizon (walls / sky): one constant shade.
pub(super) const SKY: Rgb = [200, 212, 228];
/// Obstacle boxes (orange) and bot cars (dark blue), before face shading.
pub(super) const BOX_COLOUR: Rgb = [245, 150, 40];
pub(super) const BOT_COLOUR: Rgb = [40, 60, 140];
/// Flat shading per face, so faces are told apart: ends (±x of the object), sides (±y), top.
pub(super) const FACE_SHADE: [f32; 3] = [0.85, 0.62, 1.0];

/// Border line width, inside the road edge (m).
pub(super) const BORDER_WIDTH: f64 = 0.05;
/// Centre line width (m), and its dashes along the centreline arc length (m).
pub(super) const DASH_WIDTH: f64 = 0.05;
pub(super) const DASH_ON: f64 = 0.3;
pub(super) const DASH_PERIOD: f64 = 0.6;

/// PIL `'L'` conversion (ITU-R 601 luma, PIL's fixed-point rounding).
pub(super) fn luma(c: Rgb) -> u8 {
    ((c[0] as u32 * 19595 + c[1] as u32 * 38470 + c[2] as u32 * 7471 + 0x8000) >> 16) as u8
}

// ---------------------------------------------------------------------------------------
// The floor texture.

/// Level-0 texel size (m), unless the track is too big for `MAX_TEXELS` texels a side.
pub(super) const TEXEL: f64 = 0.01;
pub(super) const MAX_TEXELS: usize = 4096;
/// Floor-coloured margin around the track bounds (m), so the texture's edge is invisible.
pub(super) const MARGIN: f64 = 0.6;
/// Mip levels (level k has texels 2^k × `TEXEL`).
pub(super) const LEVELS: usize = 8;
/// Level-0 texels are the average of SUPERSAMPLE² exact samples (anti-aliased edges).
pub(super) const SUPERSAMPLE: usize = 3;

/// A top-down mip pyramid of the track in luma, ready for bilinear taps.
pub(super) struct FloorTexture {
    /// World position of level 0's texel (0, 0) corner (before padding).
    pub(super) origin: Vec2,
    /// Level-0 texel size (m).
    pub(super) texel: f64,
    pub(super) levels: [TexLevel; LEVELS],
}

/// One level of the pyramid as built (no padding): one luma byte per texel.
pub(super) struct MipLevel {
    pub(super) width: usize,
    pub(super) height: usize,
    pub(super) data: Vec<u8>,
}

/// Floor-coloured texels added on every side of a level, so a tap outside the texture is a
/// clamp (onto pure floor), not a branch.
pub(super) const PAD: i32 = 2;

/// One level, padded by [`PAD`] floor texels, as `u32` texels: texel (i, j) packs the 2×2
/// block (i, j), (i+1, j), (i, j+1), (i+1, j+1) in bytes 0..4, so a bilinear tap is one load.
pub(super) struct TexLevel {
    /// Padded width (the row stride in texels).
    pub(super) width: usize,
    pub(super) texels: Vec<u32>,
    /// Tap blocks' top-left texels (unpadded coordinates) are clamped to [−PAD, max]: a block
    /// clamped there is all floor, which is the colour outside the texture.
    pub(super) max_i: i32,
    pub(super) max_j: i32,
}

impl TexLevel {
    pub(super) fn new(lv: &MipLevel, outside: u8) -> Self {
        let pad = PAD as usize;
        let (w, h) = (lv.width + 2 * pad, lv.height + 2 * pad);
        // The padded level, texel by texel.
        let mut texel = vec![outside; w * h];
        for j in 0..lv.height {
            let row = (j + pad) * w + pad;
            texel[row..row + lv.width].copy_from_slice(&lv.data[j * lv.width..(j + 1) * lv.width]);
        }
        let mut quads = vec![0u32; w * h];
        for j in 0..h - 1 {
            for i in 0..w - 1 {
                let at = |x: usize, y: usize| texel[y * w + x];
                quads[j * w + i] = u32::from_le_bytes([at(i, j), at(i + 1, j), at(i, j + 1), at(i + 1, j + 1)]);
            }
        }
        TexLevel {
            width: w,
            texels: quads,
            max_i: (lv.width + pad - 2) as i32,
            max_j: (lv.height + pad - 2) as i32,
        }
    }

    /// [`CHUNK`] luma taps at car-frame points (`x`, `y`) (texels of this level), rotated by
    /// (`c`, `s`) and offset by `o`. Three simple loops over the chunk (coordinates, texel
    /// loads, blends), so the first and last vectorise.
    #[inline(always)]
    pub(super) fn taps_luma(
        &self,
        o: [f32; 2],
        c: f32,
        s: f32,
        x: &[f32; CHUNK],
        y: &[f32; CHUNK],
        out: &mut [f32; CHUNK],
    ) {
        let mut at = [0i32; CHUNK];
        let mut fu = [0.0f32; CHUNK];
        let mut fv = [0.0f32; CHUNK];
        let (lo, hi_i, hi_j) = (-PAD as f32, self.max_i as f32, self.max_j as f32);
        let w = self.width as i32;
        for k in 0..CHUNK {
            let u = o[0] + c * x[k] - s * y[k];
            let v = o[1] + s * x[k] + c * y[k];
            // floor(u) without `f32::floor` (a libm call on baseline x86-64) or a saturating
            // cast: round(u − 0.5) by the 1.5·2²³ trick (at exact ties it may give u − 1 with
            // a weight of 1, the same value), clamped onto the padding so anything far away
            // reads floor. The clamp is on floats (minps/maxps); the integers are then in
            // range.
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
}

/// Pixels per chunk of the floor pass.
pub(super) const CHUNK: usize = 16;

/// `x` clamped to [`lo`, `hi`] by comparisons (minss/maxss; NaN gives `lo`).
#[inline(always)]
pub(super) fn clamp(x: f32, lo: f32, hi: f32) -> f32 {
    let x = if x > lo { x } else { lo };
    if x < hi {
        x
    } else {
        hi
    }
}

/// Bilinear blend of a 2×2 block (a b / c d) at fractions (`fu`, `fv`).
#[inline(always)]
pub(super) fn bilinear(a: f32, b: f32, c: f32, d: f32, fu: f32, fv: f32) -> f32 {
    let top = a + (b - a) * fu;
    let bot = c + (d - c) * fu;
    top + (bot - top) * fv
}

/// A shade in [0, 255] to a byte, rounding to nearest without a saturating cast.
#[inline(always)]
pub(super) fn to_byte(x: f32) -> u8 {
    round_to_int(x) as u8
}

/// The mean of two taps, to a byte.
#[inline(always)]
pub(super) fn pair_to_byte(x: f32, y: f32) -> u8 {
    to_byte(0.5 * (x + y))
}

/// Texel classes of the exact top-down map.
pub(super) const CLASS_FLOOR: u8 = 0;
pub(super) const CLASS_ROAD: u8 = 1;
pub(super) const CLASS_BORDER: u8 = 2;
pub(super) const CLASS_DASH: u8 = 3;

impl FloorTexture {
    /// The level-0 texel size for `track`: [`TEXEL`], or coarser for a track too big for
    /// [`MAX_TEXELS`] texels a side.
    pub(super) fn texel_for(track: &Track) -> f64 {
        let (lo, hi) = track.bounds();
        let lo = Vec2::new(lo.x - MARGIN, lo.y - MARGIN);
        let span = (hi.x - lo.x + MARGIN).max(hi.y - lo.y + MARGIN);
        TEXEL.max(span / MAX_TEXELS as f64)
    }

    /// The texture of `track` painted in `colours`, with level-0 texels of `texel` m (at
    /// least [`FloorTexture::texel_for`] of the track, or the texture exceeds its size cap).
    pub(super) fn build(track: &Track, colours: &FloorColours, texel: f64) -> Self {
        let (lo, hi) = track.bounds();
        let lo = Vec2::new(lo.x - MARGIN, lo.y - MARGIN);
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

        // The paint's luma (the grey every camera sees of it).
        let palette: [u32; 4] = [colours.floor, colours.road, colours.border, colours.dash].map(|c| luma(c) as u32);
        // Level 0: box filter of the supersampled classes.
        let ws = w0 * SUPERSAMPLE;
        let n = (SUPERSAMPLE * SUPERSAMPLE) as u32;
        let mut data = vec![0u8; w0 * h0];
        for j in 0..h0 {
            for i in 0..w0 {
                let mut acc = 0u32;
                for sj in 0..SUPERSAMPLE {
                    let row = (j * SUPERSAMPLE + sj) * ws + i * SUPERSAMPLE;
                    for &class in &classes[row..row + SUPERSAMPLE] {
                        acc += palette[class as usize];
                    }
                }
                data[j * w0 + i] = ((acc + n / 2) / n) as u8;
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
            let mut data = vec![0u8; w * h];
            for j in 0..h {
                for i in 0..w {
                    let at = |x: usize, y: usize| prev.data[y * prev.width + x] as u32;
                    let sum = at(2 * i, 2 * j) + at(2 * i + 1, 2 * j) + at(2 * i, 2 * j + 1) + at(2 * i + 1, 2 * j + 1);
                    data[j * w + i] = ((sum + 2) / 4) as u8;
                }
            }
            levels.push(MipLevel {
                width: w,
                height: h,
                data,
            });
        }
        let outside = palette[CLASS_FLOOR as usize] as u8;
        let levels: Vec<TexLevel> = levels.iter().map(|lv| TexLevel::new(lv, outside)).collect();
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
pub(super) const ROUNDING_MAGIC: f32 = 12_582_912.0;

/// round(x) for |x| < 2²² (ties to even), anything for other inputs; branch-free.
#[inline(always)]
pub(super) fn round_to_int(x: f32) -> i32 {
    (x + ROUNDING_MAGIC).to_bits() as i32 - ROUNDING_MAGIC.to_bits() as i32
}

/// The exact class of every sample of a `w × h` grid of `cell`-sized cells from `lo`
/// (sampled at cell centres): road by even-odd scanlines over both borders (the same rule
/// as [`Track::on_road`]), then lines stamped segment by segment near each polyline.
pub(super) fn classify(track: &Track, lo: Vec2, cell: f64, w: usize, h: usize) -> Vec<u8> {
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
