//! `racer tracks`: every built-in track as a table (or JSON), optionally a thumbnail sheet.

use crate::pictures::{draw_track, register_font, TopDownView};
use anyhow::Context;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use racer_sim::geometry::{signed_area, Vec2};
use racer_sim::track::{builtin_track_names, builtin_track_rows, LoadOptions, Track};
use rayon::prelude::*;
use serde::Serialize;
use std::io::Write;
use std::path::{Path, PathBuf};

/// Lists the built-in tracks (the 127 files of the DeepRacer simapp's `bundle/routes`):
/// centreline length, road width (|inner − outer| per waypoint: median and minimum),
/// waypoints (after dropping repeated centre points, as the simapp does) and direction.
/// `Straight_track` is an open drag strip: it is listed, but races (laps) refuse it.
#[derive(clap::Args)]
pub struct TracksArgs {
    /// Print JSON (an array, one object per track) instead of the table.
    #[arg(long)]
    json: bool,
    /// Also draw every track, top-down, into this PNG: a grid of thumbnails with their names.
    #[arg(long, value_name = "OUT.png")]
    sheet: Option<PathBuf>,
    /// Thumbnails per row of the sheet.
    #[arg(long, default_value_t = 8, value_parser = clap::value_parser!(u32).range(1..=64))]
    columns: u32,
    /// Size of one thumbnail (a square), pixels.
    #[arg(long, default_value_t = 200, value_parser = clap::value_parser!(u32).range(64..=1000))]
    thumb: u32,
}

/// One built-in track's facts, measured on its file.
#[derive(Debug, Clone, Serialize)]
pub struct TrackInfo {
    pub name: &'static str,
    /// Sum of the centreline's segment lengths (the simapp's `track_length` for a loop).
    pub length_m: f64,
    /// Median over the waypoints of |inner − outer|.
    pub width_median_m: f64,
    /// Smallest |inner − outer| over the waypoints.
    pub width_min_m: f64,
    /// Waypoints after dropping a centre point that repeats the previous one (the simapp's
    /// `waypoints`; a loop's closing row included).
    pub waypoints: usize,
    /// Rows in the file.
    pub file_rows: usize,
    /// "ccw" or "cw" for a loop (forward direction), "open" for a drag strip.
    pub direction: &'static str,
    /// An open track (two ends, no lap): not usable for races.
    pub open: bool,
}

/// Measures a track from its rows `[cx, cy, ix, iy, ox, oy]`.
fn measure(name: &'static str, rows: &[[f64; 6]]) -> TrackInfo {
    let pt = |r: &[f64; 6], k: usize| Vec2::new(r[2 * k], r[2 * k + 1]);
    let open = rows.len() < 2 || pt(&rows[0], 0).dist(pt(&rows[rows.len() - 1], 0)) > 1e-3;
    let length_m = rows.windows(2).map(|w| pt(&w[0], 0).dist(pt(&w[1], 0))).sum();
    // A loop's last row repeats the first: count each waypoint once.
    let distinct = if open { rows } else { &rows[..rows.len() - 1] };
    let mut widths: Vec<f64> = distinct.iter().map(|r| pt(r, 1).dist(pt(r, 2))).collect();
    widths.sort_by(f64::total_cmp);
    let n = widths.len();
    let width_median_m = match n {
        0 => f64::NAN,
        _ if n % 2 == 1 => widths[n / 2],
        _ => 0.5 * (widths[n / 2 - 1] + widths[n / 2]),
    };
    let dups = rows.windows(2).filter(|w| w[0][..2] == w[1][..2]).count();
    let direction = if open {
        "open"
    } else {
        let centre: Vec<Vec2> = rows.iter().map(|r| pt(r, 0)).collect();
        if signed_area(&centre) > 0.0 {
            "ccw"
        } else {
            "cw"
        }
    };
    TrackInfo {
        name,
        length_m,
        width_median_m,
        width_min_m: widths.first().copied().unwrap_or(f64::NAN),
        waypoints: rows.len() - dups,
        file_rows: rows.len(),
        direction,
        open,
    }
}

/// Every built-in track, in `builtin_track_names()` order, with its rows.
fn all_tracks() -> anyhow::Result<Vec<(TrackInfo, Vec<[f64; 6]>)>> {
    builtin_track_names()
        .into_iter()
        .map(|name| {
            let rows = builtin_track_rows(name)?;
            Ok((measure(name, &rows), rows))
        })
        .collect()
}

pub fn run(args: TracksArgs) -> anyhow::Result<()> {
    let tracks = all_tracks()?;
    let mut out = std::io::stdout().lock();
    if args.json {
        let infos: Vec<&TrackInfo> = tracks.iter().map(|(i, _)| i).collect();
        serde_json::to_writer_pretty(&mut out, &infos)?;
        writeln!(out)?;
    } else {
        let w = tracks.iter().map(|(i, _)| i.name.len()).max().unwrap_or(5).max(5);
        writeln!(
            out,
            "{:<w$}  {:>10}  {:>16}  {:>13}  {:>9}  direction",
            "track", "length (m)", "width median (m)", "width min (m)", "waypoints"
        )?;
        for (i, _) in &tracks {
            writeln!(
                out,
                "{:<w$}  {:>10.3}  {:>16.3}  {:>13.3}  {:>9}  {}",
                i.name,
                i.length_m,
                i.width_median_m,
                i.width_min_m,
                i.waypoints,
                if i.open {
                    "open (drag strip, no laps: races refuse it)"
                } else {
                    i.direction
                }
            )?;
        }
        let open: Vec<&str> = tracks.iter().filter(|(i, _)| i.open).map(|(i, _)| i.name).collect();
        writeln!(
            out,
            "{} built-in tracks: {} loops{}",
            tracks.len(),
            tracks.len() - open.len(),
            if open.is_empty() {
                String::new()
            } else {
                format!(", {} open ({})", open.len(), open.join(", "))
            }
        )?;
    }
    out.flush()?;
    drop(out);
    if let Some(path) = &args.sheet {
        let (w, h) = write_sheet(path, &tracks, args.columns, args.thumb)?;
        // The table or JSON owns stdout; say where the sheet went on stderr.
        eprintln!("wrote {} ({w} × {h} px, {} tracks)", path.display(), tracks.len());
    }
    Ok(())
}

/// Gap between thumbnails and around the sheet, pixels.
const GAP: u32 = 6;
/// Height of the label above each thumbnail (name, then length · width · direction).
const LABEL_H: u32 = 34;
/// The floor colour of `draw_track`, for the whole thumbnail square.
const FLOOR: RGBColor = RGBColor(120, 170, 110);

/// Sheet size in pixels for `n` thumbnails.
pub fn sheet_size(n: usize, columns: u32, thumb: u32) -> (u32, u32) {
    let cols = columns.min(n.max(1) as u32);
    let rows = (n as u32).div_ceil(columns).max(1);
    (
        cols * thumb + (cols + 1) * GAP,
        rows * (thumb + LABEL_H) + (rows + 1) * GAP,
    )
}

fn draw_err<E: std::error::Error + Send + Sync>(r: Result<(), DrawingAreaErrorKind<E>>) -> anyhow::Result<()> {
    r.map_err(|e| anyhow::anyhow!("drawing the track sheet: {e}"))
}

/// Draws every track as a `thumb`-pixel square thumbnail, `columns` per row, each under its
/// name; returns the image size.
fn write_sheet(
    path: &Path,
    tracks: &[(TrackInfo, Vec<[f64; 6]>)],
    columns: u32,
    thumb: u32,
) -> anyhow::Result<(u32, u32)> {
    // Building a track's lookup grids takes tens of milliseconds: load them on all cores.
    let loaded: Vec<Option<Track>> = tracks
        .par_iter()
        .map(|(info, _)| {
            (!info.open)
                .then(|| Track::builtin(info.name, LoadOptions::default()))
                .transpose()
                .with_context(|| format!("loading track {}", info.name))
        })
        .collect::<anyhow::Result<_>>()?;
    register_font();
    let (w, h) = sheet_size(tracks.len(), columns, thumb);
    let mut rgb = vec![0u8; w as usize * h as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, (w, h)).into_drawing_area();
        draw_err(root.fill(&WHITE))?;
        for (k, ((info, rows), track)) in tracks.iter().zip(&loaded).enumerate() {
            let (col, row) = (k as u32 % columns, k as u32 / columns);
            let x = GAP + col * (thumb + GAP);
            let y = GAP + row * (thumb + LABEL_H + GAP);
            let label = root.clone().shrink((x, y), (thumb, LABEL_H));
            draw_label(&label, info, thumb)?;
            let square = root.clone().shrink((x, y + LABEL_H), (thumb, thumb));
            draw_err(square.fill(&FLOOR))?;
            match track {
                Some(t) => {
                    let view = TopDownView::fit(t, thumb, thumb);
                    let area = square.shrink(
                        ((thumb - view.width) / 2, (thumb - view.height) / 2),
                        (view.width, view.height),
                    );
                    draw_track(&area, &view, t)?;
                }
                None => draw_open_strip(&square, rows, thumb)?,
            }
        }
        root.present()
            .map_err(|e| anyhow::anyhow!("drawing the track sheet: {e}"))?;
    }
    crate::pictures::write_rgb_png(path, w as usize, h as usize, &rgb)?;
    Ok((w, h))
}

/// The name (shrunk to fit) and a second line: length · median width · direction.
fn draw_label<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, info: &TrackInfo, thumb: u32) -> anyhow::Result<()> {
    let mut size = 14.0;
    while size > 8.0 {
        let style: TextStyle = ("sans-serif", size).into_font().into();
        match area.estimate_text_size(info.name, &style) {
            Ok((tw, _)) if tw + 4 > thumb => size -= 0.5,
            _ => break,
        }
    }
    let centre = thumb as i32 / 2;
    draw_err(
        area.draw(&Text::new(
            info.name,
            (centre, 2),
            ("sans-serif", size)
                .into_font()
                .color(&BLACK)
                .pos(Pos::new(HPos::Center, VPos::Top)),
        )),
    )?;
    let facts = if info.open {
        format!("{:.1} m · open drag strip (no laps)", info.length_m)
    } else {
        format!(
            "{:.1} m · {:.2} m wide · {}",
            info.length_m, info.width_median_m, info.direction
        )
    };
    draw_err(
        area.draw(&Text::new(
            facts,
            (centre, 19),
            ("sans-serif", 11.5)
                .into_font()
                .color(&RGBColor(80, 80, 80))
                .pos(Pos::new(HPos::Center, VPos::Top)),
        )),
    )
}

/// An open track (no `Track` exists for it): the road between its borders, the borders, the
/// centre line, a red start line at the first row and a chequered-style black one at the last.
fn draw_open_strip<DB: DrawingBackend>(
    square: &DrawingArea<DB, Shift>,
    rows: &[[f64; 6]],
    thumb: u32,
) -> anyhow::Result<()> {
    let pts = |k: usize| -> Vec<Vec2> { rows.iter().map(|r| Vec2::new(r[2 * k], r[2 * k + 1])).collect() };
    let (center, inner, outer) = (pts(0), pts(1), pts(2));
    let all = inner.iter().chain(&outer).chain(&center);
    let (mut lo, mut hi) = (
        Vec2::new(f64::INFINITY, f64::INFINITY),
        Vec2::new(f64::NEG_INFINITY, f64::NEG_INFINITY),
    );
    for p in all {
        lo = Vec2::new(lo.x.min(p.x), lo.y.min(p.y));
        hi = Vec2::new(hi.x.max(p.x), hi.y.max(p.y));
    }
    let margin = 0.4;
    let s = thumb as f64 / (hi.x - lo.x + 2.0 * margin).max(hi.y - lo.y + 2.0 * margin);
    // Centred in the square, y up.
    let (cx, cy) = ((lo.x + hi.x) / 2.0, (lo.y + hi.y) / 2.0);
    let half = thumb as f64 / 2.0;
    let px = |p: &Vec2| -> (i32, i32) { ((half + (p.x - cx) * s) as i32, (half - (p.y - cy) * s) as i32) };
    let road: Vec<(i32, i32)> = inner.iter().chain(outer.iter().rev()).map(px).collect();
    draw_err(square.draw(&Polygon::new(road, RGBColor(70, 70, 75).filled())))?;
    let stroke = ((s / 110.0 * 3.0).round() as u32).max(1);
    for line in [&inner, &outer] {
        draw_err(square.draw(&PathElement::new(
            line.iter().map(px).collect::<Vec<_>>(),
            WHITE.stroke_width(stroke),
        )))?;
    }
    draw_err(square.draw(&PathElement::new(
        center.iter().map(px).collect::<Vec<_>>(),
        RGBColor(240, 210, 60).stroke_width(stroke),
    )))?;
    if let (Some(first), Some(last)) = (rows.first(), rows.last()) {
        for (r, color) in [(first, RED), (last, BLACK)] {
            let (a, b) = (Vec2::new(r[2], r[3]), Vec2::new(r[4], r[5]));
            draw_err(square.draw(&PathElement::new(vec![px(&a), px(&b)], color.stroke_width(stroke + 1))))?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn measures_match_the_loader() {
        let tracks = all_tracks().unwrap();
        for (info, _) in tracks.iter().filter(|(i, _)| !i.open).take(12) {
            let t = Track::builtin(info.name, LoadOptions::default()).unwrap();
            assert!((info.length_m - t.length()).abs() < 1e-9, "{}", info.name);
            assert_eq!(info.waypoints, t.waypoints().len(), "{}", info.name);
            assert_eq!(info.direction == "ccw", t.is_ccw(), "{}", info.name);
            assert_eq!(info.file_rows, t.file_rows());
        }
        let straight = tracks.iter().find(|(i, _)| i.name == "Straight_track").unwrap();
        assert!(straight.0.open && straight.0.direction == "open" && straight.0.waypoints == 22);
        assert!((straight.0.length_m - 5.71).abs() < 0.01, "{}", straight.0.length_m);
    }

    #[test]
    fn sheet_size_fits_the_grid() {
        assert_eq!(
            sheet_size(127, 8, 200),
            (8 * 200 + 9 * GAP, 16 * (200 + LABEL_H) + 17 * GAP)
        );
        assert_eq!(sheet_size(3, 8, 100), (3 * 100 + 4 * GAP, 100 + LABEL_H + 2 * GAP));
    }
}
