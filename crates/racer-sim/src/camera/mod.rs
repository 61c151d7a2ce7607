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
//! Every image is greyscale: the PIL `'L'` luma (ITU-R 601) of the colours, as the simapp's
//! `STEREO_CAMERAS` observation, and as its network sees `FRONT_FACING_CAMERA` (the RGB frame
//! goes through Coach's `ObservationRGBToYFilter` before the network, deepracer-simapp
//! `bundle/markov/sagemaker_graph_manager.py`; the car converts its frame to grey too). The
//! texture and the object colours are luma already, so a frame is one bilinear grey tap per
//! pixel, not three. All per-pixel work is `f32`; `render` allocates nothing.

use crate::geometry::{Pose, Vec2};
use crate::scene::{ObjectKind, SceneObject};
use crate::track::Track;
use std::sync::Arc;

/// Why a model whose `FRONT_FACING_CAMERA` has 3 channels does not fit: racer rendered that
/// camera as RGB `[3, H, W]` before it matched the car, so such a model is most likely one of
/// those. Every place that refuses one (the layout check, the policy, the export) says this.
pub const RGB_FRONT_CAMERA_HINT: &str = "racer's FRONT_FACING_CAMERA is one grey channel [1, H, W], as the \
     DeepRacer car feeds it; a network trained on the former 3-channel RGB front camera cannot \
     read it (retrain the model)";

/// Which camera rig the car carries (the simapp's sensor names).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CameraKind {
    /// `STEREO_CAMERAS`: two greyscale images, channel 0 = left camera, channel 1 = right.
    Stereo,
    /// `FRONT_FACING_CAMERA`: one camera on the car's axis, one grey (luma) channel: what the
    /// simapp's network and the car's model read (see the module docs).
    Front,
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
    /// [`CameraKind::Front`].
    pub baseline: f64,
    /// Objects whose footprint is farther than this from the camera are not drawn (m);
    /// default 10 (they would be a few pixels at most).
    pub object_range: f64,
    /// Yaw of the rig about the vertical axis through (`mount_x`, 0) (rad, positive = left);
    /// default 0. The DeepRacer's bracket points straight ahead; `[randomization]` turns it
    /// a little to stand in for a camera that is not mounted quite straight.
    pub yaw: f64,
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
            yaw: 0.0,
        }
    }
}

/// Largest accepted image width (the object pass keeps one row of depths on the stack).
const MAX_WIDTH: usize = 2048;
/// Largest accepted image height.
const MAX_HEIGHT: usize = 2048;

impl CameraConfig {
    /// Channels per image, one grey image each: 2 for stereo (left, right), 1 for the front
    /// camera.
    pub fn channels(&self) -> usize {
        match self.kind {
            CameraKind::Stereo => 2,
            CameraKind::Front => 1,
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
        if !(self.yaw.is_finite() && self.yaw.abs() < std::f64::consts::FRAC_PI_2) {
            return Err(format!("camera yaw {} rad must be within ±π/2", self.yaw));
        }
        Ok(())
    }
}

mod rays;
mod slab;
#[cfg(test)]
mod tests;
mod texture;

use rays::*;
use slab::*;
use texture::*;

// ---------------------------------------------------------------------------------------
// The renderer.

/// The paint of the floor texture, sRGB. [`Default`] is the palette close to the DeepRacer
/// worlds; `[randomization] floor_shade` draws others.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FloorColours {
    /// Off the road (a light green carpet).
    pub floor: [u8; 3],
    /// Asphalt.
    pub road: [u8; 3],
    /// Border lines.
    pub border: [u8; 3],
    /// Centre line dashes.
    pub dash: [u8; 3],
}

impl Default for FloorColours {
    fn default() -> Self {
        FloorColours {
            floor: FLOOR,
            road: ROAD,
            border: BORDER,
            dash: DASH,
        }
    }
}

/// Renders camera images of one track. Built once per track (and camera config), then shared
/// by any number of environments (it is immutable: `Send + Sync`).
pub struct CameraRenderer {
    cfg: CameraConfig,
    cam: Pinhole,
    /// Shared by the renderers of one track's rig variants ([`CameraRenderer::variants`]).
    texture: Arc<FloorTexture>,
    /// Shared by the renderers of one rig over several floor variants.
    rig: Arc<RigTables>,
    /// One per pixel, row-major (what `runs` and `taps` are made of; the tests read it).
    #[cfg(test)]
    rays: Vec<FloorRay>,
    /// The sky's grey.
    sky: u8,
    /// Object face greys: [kind][face] (kind 0 = box, 1 = bot).
    faces: [[u8; 3]; 2],
}

/// What a rig's geometry fixes for every frame: the pixels' floor taps, in texels of a given
/// texel size.
struct RigTables {
    #[cfg(test)]
    rays: Vec<FloorRay>,
    /// The floor pixels (all pixels after the sky rows) as runs of one level and tap count.
    runs: Vec<FloorRun>,
    /// Per pixel: the camera-frame taps of the rays (texels of their level), as x0, y0, x1,
    /// y1 arrays (padded by a chunk, so the floor pass reads whole chunks).
    taps: [Vec<f32>; 4],
    /// Leading rows that see no floor at all.
    sky_rows: usize,
    /// Per column: the camera-frame left component of its rays (optical component 1), padded
    /// by a chunk.
    col_dy: Vec<f32>,
}

impl RigTables {
    fn build(cfg: &CameraConfig, cam: &Pinhole, texel: f64, opts: RayOptions) -> Self {
        let rays = floor_rays(cfg, cam, texel, opts);
        let sky_rays = rays.iter().take_while(|r| r.count == 0).count();
        let sky_rows = sky_rays / cfg.width;
        // A ray misses the floor or not by its row alone (the camera pitches and yaws, but
        // does not roll).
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
        RigTables {
            #[cfg(test)]
            rays,
            runs,
            taps,
            sky_rows,
            col_dy,
        }
    }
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
        let texture = FloorTexture::build(track, &FloorColours::default(), FloorTexture::texel_for(track));
        let cam = Pinhole::new(cfg);
        let rig = RigTables::build(cfg, &cam, texture.texel, opts);
        Self::assemble(cfg, Arc::new(texture), Arc::new(rig))
    }

    /// Renderers for every rig of `rigs` (camera configs differing only in pose and field
    /// of view: `kind`, `width` and `height` are the first one's) over every floor of
    /// `floors` (a track and its paint), rig-major: renderer `r · floors.len() + f` is rig
    /// `r` over floor `f`. Each floor's texture and each rig's tables are built once and
    /// shared, so this costs `rigs + floors` builds, not their product. All textures get the
    /// texel size of the largest floor, so every rig's taps fit every texture.
    pub fn variants(rigs: &[CameraConfig], floors: &[(&Track, FloorColours)]) -> Vec<CameraRenderer> {
        let Some(first) = rigs.first() else {
            return Vec::new();
        };
        let texel = floors
            .iter()
            .map(|(t, _)| FloorTexture::texel_for(t))
            .fold(0.0, f64::max);
        let textures: Vec<Arc<FloorTexture>> = floors
            .iter()
            .map(|(track, colours)| Arc::new(FloorTexture::build(track, colours, texel)))
            .collect();
        let mut out = Vec::with_capacity(rigs.len() * floors.len());
        for rig in rigs {
            let cfg = CameraConfig {
                kind: first.kind,
                width: first.width,
                height: first.height,
                ..rig.clone()
            };
            debug_assert!(cfg.validate().is_ok(), "invalid camera config: {:?}", cfg.validate());
            let cam = Pinhole::new(&cfg);
            let tables = Arc::new(RigTables::build(&cfg, &cam, texel, RayOptions { mipmaps: true }));
            for texture in &textures {
                out.push(Self::assemble(&cfg, Arc::clone(texture), Arc::clone(&tables)));
            }
        }
        out
    }

    fn assemble(cfg: &CameraConfig, texture: Arc<FloorTexture>, rig: Arc<RigTables>) -> Self {
        // Shade the colour, then take its luma: the grey a camera would see of the shaded face.
        let shade = |c: Rgb, k: f32| -> Rgb { c.map(|x| (x as f32 * k).round().min(255.0) as u8) };
        let faces = [BOX_COLOUR, BOT_COLOUR].map(|c| FACE_SHADE.map(|k| luma(shade(c, k))));
        let sky = luma(SKY);
        CameraRenderer {
            cfg: cfg.clone(),
            cam: Pinhole::new(cfg),
            texture,
            #[cfg(test)]
            rays: rig.rays.clone(),
            rig,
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
        // The passes below work in the rig's frame: the car's pose turned by the rig's yaw
        // (the rays are fixed in that frame). Only the eyes need the car itself.
        let view = Pose {
            pos: car.pos,
            yaw: car.yaw + self.cfg.yaw,
        };
        match self.cfg.kind {
            CameraKind::Stereo => {
                let (left, right) = out.split_at_mut(plane);
                let half = 0.5 * self.cfg.baseline;
                // The bracket turns about its centre, so the baseline turns with it.
                let (sin, cos) = self.cfg.yaw.sin_cos();
                let eyes = [half, -half].map(|side| car.to_world(Vec2::new(self.cfg.mount_x - side * sin, side * cos)));
                self.render_floor(&view, eyes, [&mut *left, &mut *right]);
                self.render_objects(&view, eyes[0], objects, &mut [left]);
                self.render_objects(&view, eyes[1], objects, &mut [right]);
            }
            CameraKind::Front => {
                let eye = car.to_world(Vec2::new(self.cfg.mount_x, 0.0));
                self.render_floor(&view, [eye], [&mut *out]);
                self.render_objects(&view, eye, objects, &mut [out]);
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

    /// The floor (and sky) of `N` cameras at `eyes` (the stereo pair, or the front camera)
    /// into `outs`, in one pass over the rays (the cameras' rays are the same in the rig
    /// frame; only the offsets differ). `view` is the car's pose turned by the rig's yaw, here
    /// and in the passes below.
    fn render_floor<const N: usize>(&self, view: &Pose, eyes: [Vec2; N], mut outs: [&mut [u8]; N]) {
        let (s, c) = view.yaw.sin_cos();
        let (c, s) = (c as f32, s as f32);
        let offsets = eyes.map(|eye| self.tap_offsets(eye));
        let sky_len = self.rig.sky_rows * self.cfg.width;
        for out in outs.iter_mut() {
            out[..sky_len].fill(self.sky);
        }
        let mut shade = [[0.0f32; CHUNK]; N];
        for run in &self.rig.runs {
            let lv = &self.texture.levels[run.level];
            let end = run.start + run.len;
            for at in (run.start..end).step_by(CHUNK) {
                let n = CHUNK.min(end - at);
                let taps = |k: usize| -> &[f32; CHUNK] {
                    let Some(t) = self.rig.taps[k].get(at..at + CHUNK).and_then(|t| t.try_into().ok()) else {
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

    /// Culls and prepares the objects for the camera at `eye`; returns how many are drawn.
    fn prepare(
        &self,
        view: &Pose,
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
            let centre = rel.rotate(-view.yaw);
            let rot = obj.pose.yaw - view.yaw;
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

    /// Draws the objects seen by the camera at `eye` into its grey image (`planes`: one per
    /// caller today). The const-generic array of planes is kept for speed, not generality:
    /// the same pass over a plain `&mut [u8]` (with or without `#[inline]`) took the six-box
    /// stereo frame from 175 to 245 µs in `benches/camera.rs`.
    fn render_objects<const C: usize>(
        &self,
        view: &Pose,
        eye: Vec2,
        objects: &[SceneObject],
        planes: &mut [&mut [u8]; C],
    ) {
        if objects.is_empty() {
            return;
        }
        let mut prepared = [PreparedObject::default(); MAX_DRAWN_OBJECTS];
        let n = self.prepare(view, eye, objects, &mut prepared);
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
        let palette: [u8; 6] = [0, 1, 2, 3, 4, 5].map(|k| self.faces[k / 3][k % 3]);
        for row in row_lo..row_hi {
            // Ray direction (forward, left, up) in the rig frame, optical component 1: the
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
                    let Some(dys) = self.rig.col_dy.get(start..start + CHUNK) else {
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
                    let grey = palette[(*h - 1) as usize % 6];
                    for plane in planes.iter_mut() {
                        plane[base + col] = grey;
                    }
                    *h = 0;
                }
            }
        }
    }
}
