//! Pictures for people: camera frames and top-down views as PNG files.

use anyhow::Context;
use plotters::prelude::*;
use racer_sim::camera::{CameraConfig, CameraKind};
use racer_sim::geometry::Vec2;
use racer_sim::scene::{ObjectKind, SceneObject};
use racer_sim::track::Track;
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

/// Writes the camera image(s) the agent saw, side by side (left eye on the left), each
/// enlarged `scale`× with nearest-neighbour so single pixels stay visible.
pub fn write_camera_png(path: &Path, cfg: &CameraConfig, image: &[u8], scale: usize) -> anyhow::Result<()> {
    let (w, h) = (cfg.width, cfg.height);
    let plane = w * h;
    let (views, rgb) = match cfg.kind {
        CameraKind::Stereo => (2, false),
        CameraKind::FrontRgb => (1, true),
    };
    let gap = 4;
    let out_w = views * w * scale + (views - 1) * gap;
    let out_h = h * scale;
    let mut buf = vec![255u8; out_w * out_h * 3];
    for v in 0..views {
        for y in 0..out_h {
            for x in 0..w * scale {
                let (sx, sy) = (x / scale, y / scale);
                let px = if rgb {
                    [
                        image[sy * w + sx],
                        image[plane + sy * w + sx],
                        image[2 * plane + sy * w + sx],
                    ]
                } else {
                    let g = image[v * plane + sy * w + sx];
                    [g, g, g]
                };
                let ox = v * (w * scale + gap) + x;
                let o = (y * out_w + ox) * 3;
                buf[o..o + 3].copy_from_slice(&px);
            }
        }
    }
    write_rgb_png(path, out_w, out_h, &buf)
}

/// Writes an RGB8 buffer as PNG.
pub fn write_rgb_png(path: &Path, w: usize, h: usize, rgb: &[u8]) -> anyhow::Result<()> {
    let file = std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?;
    let mut enc = png::Encoder::new(std::io::BufWriter::new(file), w as u32, h as u32);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    let mut writer = enc
        .write_header()
        .with_context(|| format!("writing {}", path.display()))?;
    writer
        .write_image_data(rgb)
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

/// A top-down view of the track with a trajectory (model points) and objects.
pub fn write_topdown_png(path: &Path, track: &Track, trail: &[Vec2], objects: &[SceneObject]) -> anyhow::Result<()> {
    let (lo, hi) = track.bounds();
    let margin = 0.4;
    let (x0, x1, y0, y1) = (lo.x - margin, hi.x + margin, lo.y - margin, hi.y + margin);
    let px_per_m = 110.0;
    let w = ((x1 - x0) * px_per_m) as u32;
    let h = ((y1 - y0) * px_per_m) as u32;
    let root = BitMapBackend::new(path, (w, h)).into_drawing_area();
    let floor = RGBColor(120, 170, 110);
    root.fill(&floor).map_err(|e| anyhow::anyhow!("{e}"))?;
    let to_px = |p: Vec2| -> (i32, i32) { (((p.x - x0) * px_per_m) as i32, ((y1 - p.y) * px_per_m) as i32) };
    let poly = |pts: &[Vec2]| -> Vec<(i32, i32)> { pts.iter().map(|p| to_px(*p)).collect() };
    fn draw<E: std::error::Error + Send + Sync>(r: Result<(), DrawingAreaErrorKind<E>>) -> anyhow::Result<()> {
        r.map_err(|e| anyhow::anyhow!("drawing the top-down view: {e}"))
    }
    draw(root.draw(&Polygon::new(
        poly(track.outer_border().ring()),
        RGBColor(70, 70, 75).filled(),
    )))?;
    draw(root.draw(&Polygon::new(poly(track.inner_border().ring()), floor.filled())))?;
    for line in [track.outer_border(), track.inner_border()] {
        draw(root.draw(&PathElement::new(poly(line.points()), WHITE.stroke_width(3))))?;
    }
    // Dashed centre line: 0.3 m on, 0.3 m off.
    let c = track.center();
    let mut s = 0.0;
    while s < c.length() {
        let seg: Vec<(i32, i32)> = (0..=6).map(|k| to_px(c.point_at(s + 0.05 * k as f64))).collect();
        draw(root.draw(&PathElement::new(seg, RGBColor(240, 210, 60).stroke_width(2))))?;
        s += 0.6;
    }
    // Start line and direction arrow.
    let p0 = c.point_at(0.0);
    let d0 = c.direction_at(0.0);
    let n0 = d0.perp() * (0.5 * track.locate(p0).track_width);
    draw(root.draw(&PathElement::new(
        vec![to_px(p0 + n0), to_px(p0 - n0)],
        RED.stroke_width(3),
    )))?;
    draw(root.draw(&PathElement::new(
        vec![to_px(p0), to_px(p0 + d0 * 0.5)],
        RED.stroke_width(3),
    )))?;
    for o in objects {
        let color = match o.kind {
            ObjectKind::Box => RGBColor(240, 140, 40),
            ObjectKind::BotCar => RGBColor(40, 80, 200),
        };
        draw(root.draw(&Polygon::new(poly(&o.footprint().corners()), color.filled())))?;
    }
    if trail.len() > 1 {
        draw(root.draw(&PathElement::new(poly(trail), RGBColor(230, 30, 200).stroke_width(2))))?;
    }
    root.present()
        .map_err(|e| anyhow::anyhow!("writing {}: {e}", path.display()))?;
    Ok(())
}
