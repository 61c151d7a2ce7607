//! `racer line TRACK`: the minimum-curvature racing line of a track with its speed profile
//! ([`racer_sim::track::racing_line`]), as `line.csv` (for reward functions) and `line.png`.

use super::report::traces::{colormap, draw_colour_bar};
use crate::pictures::{draw_track, register_font, TopDownView};
use anyhow::{anyhow, Context};
use plotters::prelude::*;
use racer_sim::track::{LoadOptions, RacingLine, RacingLineOptions, Track};
use std::path::{Path, PathBuf};

/// `racer line` arguments. The limits default to the car's ([`RacingLineOptions::for_car`]).
#[derive(clap::Args)]
pub struct LineArgs {
    /// Track: a built-in WORLD_NAME or a .npy/.csv waypoint file (the same as --track).
    #[arg(value_name = "TRACK", conflicts_with = "track")]
    track_name: Option<String>,
    #[command(flatten)]
    venue: super::TrackArgs,
    /// Output directory for line.csv and line.png [default: runs/line/<track>, with
    /// `-reversed` for --reverse].
    #[arg(long)]
    out: Option<PathBuf>,
    /// Least distance from the line to either border, m [default: half the car's width +
    /// 0.05 = 0.148].
    #[arg(long, value_name = "M", value_parser = non_negative, allow_negative_numbers = true)]
    margin: Option<f64>,
    /// Top speed, m/s [default: 4, DeepRacer's highest speed action].
    #[arg(long, value_name = "M/S", value_parser = positive, allow_negative_numbers = true)]
    max_speed: Option<f64>,
    /// Highest lateral acceleration, m/s² [default: μ·g = 7.85 of the dynamic car's tyres].
    #[arg(long, value_name = "M/S²", value_parser = positive, allow_negative_numbers = true)]
    lateral_accel: Option<f64>,
    /// Highest forward acceleration, m/s² [default: μ·g = 7.85].
    #[arg(long, value_name = "M/S²", value_parser = positive, allow_negative_numbers = true)]
    accel: Option<f64>,
    /// Highest braking deceleration, m/s² [default: μ·g = 7.85].
    #[arg(long, value_name = "M/S²", value_parser = positive, allow_negative_numbers = true)]
    brake: Option<f64>,
    /// Distance between the line's points along the centreline, m (0.005 to 1) [default: 0.05].
    #[arg(long, value_name = "M", value_parser = spacing, allow_negative_numbers = true)]
    spacing: Option<f64>,
}

fn number(s: &str) -> Result<f64, String> {
    let v: f64 = s.trim().parse().map_err(|_| format!("{s:?} is not a number"))?;
    if !v.is_finite() {
        return Err(format!("{s:?} is not a finite number"));
    }
    Ok(v)
}

fn positive(s: &str) -> Result<f64, String> {
    let v = number(s)?;
    if v <= 0.0 {
        return Err(format!("{v} must be greater than 0"));
    }
    Ok(v)
}

fn non_negative(s: &str) -> Result<f64, String> {
    let v = number(s)?;
    if v < 0.0 {
        return Err(format!("{v} must be 0 or more"));
    }
    Ok(v)
}

fn spacing(s: &str) -> Result<f64, String> {
    let v = number(s)?;
    if !(0.005..=1.0).contains(&v) {
        return Err(format!("{v} must be between 0.005 and 1 (metres)"));
    }
    Ok(v)
}

impl LineArgs {
    fn options(&self) -> RacingLineOptions {
        let d = RacingLineOptions::default();
        RacingLineOptions {
            margin: self.margin.unwrap_or(d.margin),
            spacing: self.spacing.unwrap_or(d.spacing),
            max_speed: self.max_speed.unwrap_or(d.max_speed),
            max_lateral_accel: self.lateral_accel.unwrap_or(d.max_lateral_accel),
            max_accel: self.accel.unwrap_or(d.max_accel),
            max_brake: self.brake.unwrap_or(d.max_brake),
        }
    }
}

pub fn run(args: LineArgs) -> anyhow::Result<()> {
    let name = args.track_name.clone().unwrap_or_else(|| args.venue.track.clone());
    let mut track = Track::resolve(&name, LoadOptions::default()).with_context(|| format!("loading track {name}"))?;
    if args.venue.reverse {
        track = track.reversed();
    }
    let opts = args.options();
    let line = RacingLine::compute(&track, &opts).with_context(|| format!("computing the racing line of {name}"))?;
    let centre = RacingLine::centreline(&track, &opts)?;
    let out = args.out.clone().unwrap_or_else(|| {
        let dir = if track.is_reversed() {
            format!("{}-reversed", track.name())
        } else {
            track.name().to_string()
        };
        Path::new("runs/line").join(dir)
    });
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let csv = out.join("line.csv");
    let mut w =
        std::io::BufWriter::new(std::fs::File::create(&csv).with_context(|| format!("creating {}", csv.display()))?);
    line.write_csv(&mut w)
        .and_then(|()| std::io::Write::flush(&mut w))
        .with_context(|| format!("writing {}", csv.display()))?;
    let png = out.join("line.png");
    write_line_png(&png, &track, &line, centre.lap_time)?;
    let (vmin, vmax) = speed_range(&line);
    println!(
        "{}{}: racing line {:.2} m, lap {:.2} s at {:.2} to {:.2} m/s (the centreline at the same limits: {:.2} s); \
         wrote {} and {}",
        track.name(),
        if track.is_reversed() { " (reversed)" } else { "" },
        line.length,
        line.lap_time,
        vmin,
        vmax,
        centre.lap_time,
        csv.display(),
        png.display()
    );
    Ok(())
}

fn speed_range(line: &RacingLine) -> (f64, f64) {
    line.points
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
            (lo.min(p.speed), hi.max(p.speed))
        })
}

/// Size of `line.png`, pixels.
pub const LINE_PNG_SIZE: (u32, u32) = (1400, 900);
const TITLE_H: u32 = 64;
const BAR_W: u32 = 190;

fn de<E: std::error::Error + Send + Sync>(e: DrawingAreaErrorKind<E>) -> anyhow::Error {
    anyhow!("drawing the racing line: {e}")
}

/// The track top-down (as `racer drive` and `racer report` draw it) with the line coloured
/// by its speed and a colour bar from 0 to the top speed.
fn write_line_png(path: &Path, track: &Track, line: &RacingLine, centre_lap: f64) -> anyhow::Result<()> {
    register_font();
    let root = BitMapBackend::new(path, LINE_PNG_SIZE).into_drawing_area();
    root.fill(&WHITE).map_err(de)?;
    let (top, body) = root.split_vertically(TITLE_H);
    let o = &line.options;
    top.draw(&Text::new(
        format!(
            "{}{}: minimum-curvature line, lap {:.2} s (centreline {:.2} s)",
            track.name(),
            if track.is_reversed() { ", reversed" } else { "" },
            line.lap_time,
            centre_lap
        ),
        (16, 10),
        ("sans-serif", 21).into_font().color(&BLACK),
    ))
    .map_err(de)?;
    top.draw(&Text::new(
        format!(
            "{:.2} m; margin {:.3} m from the borders; top speed {:.2} m/s, lateral {:.3} m/s², accel {:.3} m/s², brake {:.3} m/s²",
            line.length, o.margin, o.max_speed, o.max_lateral_accel, o.max_accel, o.max_brake
        ),
        (16, 38),
        ("sans-serif", 15).into_font().color(&RGBColor(90, 90, 90)),
    ))
    .map_err(de)?;
    let (map, bar) = body.split_horizontally(LINE_PNG_SIZE.0 - BAR_W);
    let (mw, mh) = map.dim_in_pixel();
    let view = TopDownView::fit(track, mw.saturating_sub(20).max(1), mh.saturating_sub(20).max(1));
    let sub = map.clone().shrink(
        (mw.saturating_sub(view.width) / 2, mh.saturating_sub(view.height) / 2),
        (view.width, view.height),
    );
    draw_track(&sub, &view, track)?;
    let hi = o.max_speed;
    let n = line.points.len();
    // A dark halo under the coloured pieces keeps yellow and grey apart from the road.
    let mut all: Vec<(i32, i32)> = line.points.iter().map(|p| view.pixel(p.pos())).collect();
    all.push(all[0]);
    sub.draw(&PathElement::new(all, RGBColor(25, 25, 30).stroke_width(7)))
        .map_err(de)?;
    for i in 0..n {
        let (a, b) = (&line.points[i], &line.points[(i + 1) % n]);
        let c = colormap(0.5 * (a.speed + b.speed) / hi);
        sub.draw(&PathElement::new(
            vec![view.pixel(a.pos()), view.pixel(b.pos())],
            c.stroke_width(4),
        ))
        .map_err(de)?;
    }
    draw_colour_bar(&bar, (0.0, hi), "speed of the profile (m/s)")?;
    root.present().map_err(|e| anyhow!("writing {}: {e}", path.display()))
}
