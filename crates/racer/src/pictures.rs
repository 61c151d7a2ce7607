//! Pictures for people: camera frames and top-down views as PNG files.

use anyhow::Context;
use plotters::coord::Shift;
use plotters::prelude::*;
use racer_sim::camera::CameraConfig;
use racer_sim::geometry::{OrientedRect, Vec2};
use racer_sim::track::{RacingLine, RacingLineOptions, Track};
use racer_sim::{ObjectKind, SceneObject};
use std::path::Path;

/// DejaVu Sans (see assets/DejaVuSans-LICENSE.txt), embedded so that text in PNGs needs
/// nothing from the system (plotters' `ab_glyph` font backend).
static FONT: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");

/// Registers the embedded font as plotters' `sans-serif` (once; later calls do nothing).
pub fn register_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let ok = plotters::style::register_font("sans-serif", plotters::style::FontStyle::Normal, FONT).is_ok();
        debug_assert!(ok, "the embedded font parses");
    });
}

/// The camera image(s) the agent saw as one RGB8 picture `(width, height, pixels)`: every
/// camera image is grey (the stereo eyes, the front camera's luma), drawn side by side (left
/// eye on the left), each enlarged `scale`× with nearest-neighbour so single pixels stay
/// visible.
pub fn camera_rgb(cfg: &CameraConfig, image: &[u8], scale: usize) -> (usize, usize, Vec<u8>) {
    let (w, h) = (cfg.width, cfg.height);
    let scale = scale.max(1);
    let plane = w * h;
    // One picture per channel: each is one camera's grey image.
    let views = cfg.channels();
    let gap = 4;
    let out_w = views * w * scale + (views - 1) * gap;
    let out_h = h * scale;
    let mut buf = vec![255u8; out_w * out_h * 3];
    for v in 0..views {
        for y in 0..out_h {
            for x in 0..w * scale {
                let (sx, sy) = (x / scale, y / scale);
                let g = image[v * plane + sy * w + sx];
                let ox = v * (w * scale + gap) + x;
                let o = (y * out_w + ox) * 3;
                buf[o..o + 3].copy_from_slice(&[g, g, g]);
            }
        }
    }
    (out_w, out_h, buf)
}

/// Writes the camera image(s) the agent saw as a PNG ([`camera_rgb`]).
pub fn write_camera_png(path: &Path, cfg: &CameraConfig, image: &[u8], scale: usize) -> anyhow::Result<()> {
    let (w, h, buf) = camera_rgb(cfg, image, scale);
    write_rgb_png(path, w, h, &buf)
}

/// Writes an RGB8 buffer as PNG, compressed as far as the encoder goes (the pictures are
/// mostly flat colour, so this roughly halves them for little time).
pub fn write_rgb_png(path: &Path, w: usize, h: usize, rgb: &[u8]) -> anyhow::Result<()> {
    let file = std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?;
    let mut enc = png::Encoder::new(std::io::BufWriter::new(file), w as u32, h as u32);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    enc.set_compression(png::Compression::Best);
    enc.set_adaptive_filter(png::AdaptiveFilterType::Adaptive);
    let mut writer = enc
        .write_header()
        .with_context(|| format!("writing {}", path.display()))?;
    writer
        .write_image_data(rgb)
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

/// Where a top-down view puts the world: a window of the plane mapped to pixels.
#[derive(Debug, Clone, Copy)]
pub struct TopDownView {
    x0: f64,
    y1: f64,
    px_per_m: f64,
    /// Image size in pixels.
    pub width: u32,
    pub height: u32,
}

impl TopDownView {
    /// The track's bounds with a 0.4 m margin at `px_per_m` pixels per metre.
    pub fn at_scale(track: &Track, px_per_m: f64) -> Self {
        let (lo, hi) = track.bounds();
        let margin = 0.4;
        let (x0, x1, y0, y1) = (lo.x - margin, hi.x + margin, lo.y - margin, hi.y + margin);
        TopDownView {
            x0,
            y1,
            px_per_m,
            width: ((x1 - x0) * px_per_m).max(1.0) as u32,
            height: ((y1 - y0) * px_per_m).max(1.0) as u32,
        }
    }

    /// The scale at which the view is `width` pixels wide and at most `max_height` tall.
    pub fn fit(track: &Track, width: u32, max_height: u32) -> Self {
        let (lo, hi) = track.bounds();
        let (w_m, h_m) = (hi.x - lo.x + 0.8, hi.y - lo.y + 0.8);
        let s = (width as f64 / w_m).min(max_height as f64 / h_m);
        Self::at_scale(track, s)
    }

    /// Pixel of a world point (y up in the world, down in the image).
    pub fn pixel(&self, p: Vec2) -> (i32, i32) {
        (
            ((p.x - self.x0) * self.px_per_m) as i32,
            ((self.y1 - p.y) * self.px_per_m) as i32,
        )
    }

    fn poly(&self, pts: &[Vec2]) -> Vec<(i32, i32)> {
        pts.iter().map(|p| self.pixel(*p)).collect()
    }

    /// Line width in pixels for `w` at the reference scale of 110 px/m (at least 1).
    fn stroke(&self, w: f64) -> u32 {
        (w * self.px_per_m / 110.0).round().max(1.0) as u32
    }
}

fn draw_err<E: std::error::Error + Send + Sync>(r: Result<(), DrawingAreaErrorKind<E>>) -> anyhow::Result<()> {
    r.map_err(|e| anyhow::anyhow!("drawing the top-down view: {e}"))
}

/// Draws the static track: floor, road, borders, dashed centre line, start line and
/// direction arrow.
pub fn draw_track<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    view: &TopDownView,
    track: &Track,
) -> anyhow::Result<()> {
    let floor = RGBColor(120, 170, 110);
    draw_err(root.fill(&floor))?;
    draw_err(root.draw(&Polygon::new(
        view.poly(track.outer_border().ring()),
        RGBColor(70, 70, 75).filled(),
    )))?;
    draw_err(root.draw(&Polygon::new(view.poly(track.inner_border().ring()), floor.filled())))?;
    for line in [track.outer_border(), track.inner_border()] {
        draw_err(root.draw(&PathElement::new(
            view.poly(line.points()),
            WHITE.stroke_width(view.stroke(3.0)),
        )))?;
    }
    // Dashed centre line: 0.3 m on, 0.3 m off.
    let c = track.center();
    let mut s = 0.0;
    while s < c.length() {
        let seg: Vec<(i32, i32)> = (0..=6).map(|k| view.pixel(c.point_at(s + 0.05 * k as f64))).collect();
        draw_err(root.draw(&PathElement::new(
            seg,
            RGBColor(240, 210, 60).stroke_width(view.stroke(2.0)),
        )))?;
        s += 0.6;
    }
    // Start line and direction arrow.
    let p0 = c.point_at(0.0);
    let d0 = c.direction_at(0.0);
    let n0 = d0.perp() * (0.5 * track.locate(p0).track_width);
    let red = RED.stroke_width(view.stroke(3.0));
    draw_err(root.draw(&PathElement::new(vec![view.pixel(p0 + n0), view.pixel(p0 - n0)], red)))?;
    draw_err(root.draw(&PathElement::new(vec![view.pixel(p0), view.pixel(p0 + d0 * 0.5)], red)))?;
    Ok(())
}

/// Draws what moves over the track: objects (boxes orange, bots blue), the trail (magenta)
/// and the car (an oriented red rectangle with a white nose mark), when given.
pub fn draw_scene<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    view: &TopDownView,
    trail: &[Vec2],
    objects: &[SceneObject],
    car: Option<&OrientedRect>,
) -> anyhow::Result<()> {
    for o in objects {
        let color = match o.kind {
            ObjectKind::Box => RGBColor(240, 140, 40),
            ObjectKind::BotCar => RGBColor(40, 80, 200),
        };
        draw_err(root.draw(&Polygon::new(view.poly(&o.footprint().corners()), color.filled())))?;
    }
    if trail.len() > 1 {
        draw_err(root.draw(&PathElement::new(
            view.poly(trail),
            RGBColor(230, 30, 200).stroke_width(view.stroke(2.0)),
        )))?;
    }
    if let Some(rect) = car {
        let corners = rect.corners();
        draw_err(root.draw(&Polygon::new(view.poly(&corners), RGBColor(220, 20, 30).filled())))?;
        let mut outline = view.poly(&corners);
        outline.push(outline[0]);
        draw_err(root.draw(&PathElement::new(outline, BLACK.stroke_width(1))))?;
        // Nose: the front edge (corners 0 and 3 are the front ones).
        draw_err(root.draw(&PathElement::new(
            vec![view.pixel(corners[0]), view.pixel(corners[3])],
            WHITE.stroke_width(view.stroke(3.0)),
        )))?;
    }
    Ok(())
}

/// A top-down view of the track with a trajectory (model points) and objects, as a PNG.
pub fn write_topdown_png(path: &Path, track: &Track, trail: &[Vec2], objects: &[SceneObject]) -> anyhow::Result<()> {
    let view = TopDownView::at_scale(track, 110.0);
    let root = BitMapBackend::new(path, (view.width, view.height)).into_drawing_area();
    draw_track(&root, &view, track)?;
    draw_scene(&root, &view, trail, objects, None)?;
    root.present()
        .map_err(|e| anyhow::anyhow!("writing {}: {e}", path.display()))?;
    Ok(())
}

/// Draws a path of model points whose every step has its own colour (`colors[i]` for the
/// segment that ends at `points[i]`, and a dot there), as the log-analysis notebooks scatter a
/// value over an episode's positions, over a dark halo that keeps yellow and grey steps
/// apart from the centre line and the road. `colors[0]` is unused: the first point is where
/// the episode was prepared, before any step; it gets a white ring.
pub fn draw_coloured_path<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    view: &TopDownView,
    points: &[Vec2],
    colors: &[RGBColor],
) -> anyhow::Result<()> {
    let width = view.stroke(2.5);
    let radius = view.stroke(3.5).max(2);
    let halo = RGBColor(25, 25, 30);
    if points.len() > 1 {
        draw_err(root.draw(&PathElement::new(view.poly(points), halo.stroke_width(width + 3))))?;
    }
    for (w, c) in points.windows(2).zip(colors.iter().skip(1)) {
        draw_err(root.draw(&PathElement::new(
            vec![view.pixel(w[0]), view.pixel(w[1])],
            c.stroke_width(width),
        )))?;
        draw_err(root.draw(&Circle::new(view.pixel(w[1]), radius, c.filled())))?;
    }
    if let Some(&start) = points.first() {
        let p = view.pixel(start);
        draw_err(root.draw(&Circle::new(p, radius + 3, halo.filled())))?;
        draw_err(root.draw(&Circle::new(p, radius + 2, WHITE.stroke_width(2))))?;
    }
    Ok(())
}

/// The racing line's colour where it is drawn for reference (video, sim-trace figures):
/// a light cyan that neither the road, the floor, the trail nor the speed colours use much,
/// and that the video's palette keeps.
pub const RACING_LINE_COLOUR: RGBColor = RGBColor(150, 230, 255);

/// Draws `line` as a thin closed polyline in `colour` (a reference line under what moves).
pub fn draw_racing_line<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    view: &TopDownView,
    line: &RacingLine,
    colour: RGBColor,
) -> anyhow::Result<()> {
    let mut pts = view.poly(&line.positions());
    if let Some(&first) = pts.first() {
        pts.push(first);
    }
    draw_err(root.draw(&PathElement::new(pts, colour.stroke_width(view.stroke(1.5)))))
}

/// The racing line of a track with the default options, for drawing: `None` where it has
/// none (a road narrower than the car plus its margin), which leaves a picture without it.
/// Computed once per track and direction in a process (about 0.3 s each; `racer report`
/// draws it in two figures per analysed iteration).
pub fn reference_racing_line(track: &Track) -> Option<std::sync::Arc<RacingLine>> {
    use std::collections::HashMap;
    use std::sync::{Arc, Mutex, OnceLock};
    type Key = (String, bool, u64);
    static LINES: OnceLock<Mutex<HashMap<Key, Option<Arc<RacingLine>>>>> = OnceLock::new();
    // The length tells apart a track file and its width-scaled variants of one name.
    let key = (track.name().to_string(), track.is_reversed(), track.length().to_bits());
    let mut lines = LINES
        .get_or_init(Default::default)
        .lock()
        .unwrap_or_else(|e| e.into_inner());
    lines
        .entry(key)
        .or_insert_with(|| {
            RacingLine::compute(track, &RacingLineOptions::default())
                .ok()
                .map(Arc::new)
        })
        .clone()
}
