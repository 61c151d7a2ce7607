//! The sim-trace figures of one analysed iteration ([`crate::analysis`]), as the DeepRacer
//! log-analysis notebooks draw them: the track with every step of every episode coloured by
//! its reward and by its speed, the reward per waypoint, and how often each action was taken.
//! PNG only: the track figures hold thousands of marks, which would make heavy SVGs.

use super::figures::fmt_value;
use crate::analysis::{ActionCount, Analysed, TracePoint, PREPARE, STEER_BIN_DEG, THROTTLE_BIN_MS};
use crate::pictures::{
    draw_coloured_path, draw_racing_line, draw_track, reference_racing_line, register_font, TopDownView,
};
use anyhow::anyhow;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use racer_sim::geometry::Vec2;
use std::path::Path;

/// Sizes (pixels) of the figures, also used by the tests.
pub const TRACK_SIZE: (u32, u32) = (1400, 860);
pub const WAYPOINT_SIZE: (u32, u32) = (1400, 760);
pub const ACTION_SIZE: (u32, u32) = (1200, 640);
/// The strip above each figure with its title and a line of context.
const TITLE_H: u32 = 64;
/// The colour bar's strip at the right of a track figure.
const BAR_W: u32 = 190;

/// What colours a track figure's steps.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PathValue {
    Reward,
    Speed,
}

impl PathValue {
    fn of(self, p: &TracePoint) -> f64 {
        match self {
            PathValue::Reward => p.reward,
            PathValue::Speed => p.speed,
        }
    }

    fn label(self) -> &'static str {
        match self {
            PathValue::Reward => "reward of the step",
            PathValue::Speed => "speed (m/s, measured)",
        }
    }
}

fn de<E: std::error::Error + Send + Sync>(e: DrawingAreaErrorKind<E>) -> anyhow::Error {
    anyhow!("drawing a sim-trace figure: {e}")
}

/// A turbo-like colour map without its near-black ends, so that both ends stand out on the
/// grey road and the green floor: blue (low) through cyan, green and yellow to red (high).
pub fn colormap(t: f64) -> RGBColor {
    const STOPS: [(f64, (u8, u8, u8)); 7] = [
        (0.0, (60, 70, 210)),
        (0.2, (40, 150, 250)),
        (0.4, (30, 225, 205)),
        (0.55, (130, 250, 80)),
        (0.7, (240, 225, 40)),
        (0.85, (250, 140, 30)),
        (1.0, (205, 30, 20)),
    ];
    let t = if t.is_finite() { t.clamp(0.0, 1.0) } else { 0.0 };
    let k = STOPS.iter().position(|s| s.0 >= t).unwrap_or(STOPS.len() - 1).max(1);
    let ((t0, a), (t1, b)) = (STOPS[k - 1], STOPS[k]);
    let f = ((t - t0) / (t1 - t0)).clamp(0.0, 1.0);
    let mix = |x: u8, y: u8| (f64::from(x) + f * (f64::from(y) - f64::from(x))).round() as u8;
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

/// The values a track figure's colours span (`lo..hi`) and all the values (`min..max`).
struct ValueRange {
    lo: f64,
    hi: f64,
    min: f64,
    max: f64,
}

/// Speed runs from 0 to its highest. Reward spans the steps before each episode's last: the
/// last step carries what ended it (an off-track or crash penalty, a lap bonus), often far
/// from every other reward, and spanning it would draw the rest in one colour. A range of
/// one value is widened so that the colour bar has an extent.
fn value_range(a: &Analysed, value: PathValue) -> ValueRange {
    let steps = || {
        a.episodes.iter().flat_map(|e| {
            let last = e.points.len().saturating_sub(1);
            e.points
                .iter()
                .enumerate()
                .filter(|(_, p)| p.status != PREPARE)
                .map(move |(i, p)| (i == last, value.of(p)))
        })
    };
    let span = |vals: &mut dyn Iterator<Item = f64>| {
        vals.fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), v| (l.min(v), h.max(v)))
    };
    let (min, max) = span(&mut steps().map(|(_, v)| v));
    if !min.is_finite() {
        return ValueRange {
            lo: 0.0,
            hi: 1.0,
            min: 0.0,
            max: 1.0,
        };
    }
    let (mut lo, mut hi) = match value {
        PathValue::Speed => (min.min(0.0), max),
        PathValue::Reward => span(&mut steps().filter(|(last, _)| !last).map(|(_, v)| v)),
    };
    if !lo.is_finite() || hi - lo < 1e-9 {
        (lo, hi) = (min, max);
    }
    if hi - lo < 1e-9 {
        let d = if lo.abs() > 1e-9 { 0.1 * lo.abs() } else { 0.5 };
        lo -= d;
        hi += d;
    }
    ValueRange { lo, hi, min, max }
}

fn title<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, main: &str, sub: &str) -> anyhow::Result<()> {
    area.draw(&Text::new(
        main.to_string(),
        (16, 10),
        ("sans-serif", 21).into_font().color(&BLACK),
    ))
    .map_err(de)?;
    area.draw(&Text::new(
        sub.to_string(),
        (16, 38),
        ("sans-serif", 15).into_font().color(&RGBColor(90, 90, 90)),
    ))
    .map_err(de)
}

fn heading(a: &Analysed) -> String {
    format!(
        "{}, iteration {} on {}",
        a.analysis.stage, a.analysis.iteration, a.analysis.track
    )
}

/// `n` and the noun, plural unless `n` is 1.
fn count(n: usize, noun: &str) -> String {
    if n == 1 {
        format!("1 {noun}")
    } else {
        format!("{n} {noun}s")
    }
}

fn context(a: &Analysed) -> String {
    let s = &a.analysis.summary;
    let reversed = a.episodes.iter().filter(|e| e.reversed).count();
    format!(
        "{} ({reversed} driven the other way), {}; mean progress {:.1} %, {} completed",
        count(s.episodes, "episode"),
        count(s.rows, "row"),
        s.mean_progress,
        count(s.completed, "lap")
    )
}

/// The track top-down with its racing line drawn faintly, every episode's path, each step
/// coloured by `value`, and a colour bar.
pub fn write_track_figure(path: &Path, a: &Analysed, value: PathValue) -> anyhow::Result<()> {
    register_font();
    let root = BitMapBackend::new(path, TRACK_SIZE).into_drawing_area();
    root.fill(&WHITE).map_err(de)?;
    let (top, body) = root.split_vertically(TITLE_H);
    let what = match value {
        PathValue::Reward => "each step coloured by its reward",
        PathValue::Speed => "each step coloured by the speed driven",
    };
    let range = value_range(a, value);
    let (lo, hi) = (range.lo, range.hi);
    let mut sub_title = context(a);
    if range.min < lo || range.max > hi {
        sub_title.push_str(&format!(
            "; the colour bar spans the steps before each episode's last (all: {} to {})",
            fmt_value(range.min),
            fmt_value(range.max)
        ));
    }
    sub_title.push_str("; white rings: starts; grey line: racing line");
    title(&top, &format!("{}: {what}", heading(a)), &sub_title)?;
    let (map, bar) = body.split_horizontally(TRACK_SIZE.0 - BAR_W);
    let (mw, mh) = map.dim_in_pixel();
    let view = TopDownView::fit(&a.track, mw.saturating_sub(20).max(1), mh.saturating_sub(20).max(1));
    let sub = map.clone().shrink(
        (mw.saturating_sub(view.width) / 2, mh.saturating_sub(view.height) / 2),
        (view.width, view.height),
    );
    draw_track(&sub, &view, &a.track)?;
    // The racing line (`racer line`) faintly, for reference: where the paths could go.
    if let Some(line) = reference_racing_line(&a.track) {
        draw_racing_line(&sub, &view, &line, RGBColor(125, 150, 160))?;
    }
    // A point far off the track (a hand-edited file) is drawn at the edge of a box around it,
    // so that no segment runs for billions of pixels.
    let (lo_b, hi_b) = a.track.bounds();
    let clamp = |v: f64, lo: f64, hi: f64| v.clamp(lo - 50.0, hi + 50.0);
    for e in &a.episodes {
        let points: Vec<Vec2> = e
            .points
            .iter()
            .map(|p| Vec2::new(clamp(p.x, lo_b.x, hi_b.x), clamp(p.y, lo_b.y, hi_b.y)))
            .collect();
        let colors: Vec<RGBColor> = e
            .points
            .iter()
            .map(|p| colormap((value.of(p) - lo) / (hi - lo)))
            .collect();
        draw_coloured_path(&sub, &view, &points, &colors)?;
    }
    draw_colour_bar(&bar, (lo, hi), value.label())?;
    root.present().map_err(|e| anyhow!("writing {}: {e}", path.display()))
}

/// A vertical colour bar of [`colormap`] from `lo` (bottom) to `hi` (top), with its label.
pub(crate) fn draw_colour_bar<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    (lo, hi): (f64, f64),
    label: &str,
) -> anyhow::Result<()> {
    let mut chart = ChartBuilder::on(area)
        .margin_top(40)
        .margin_bottom(50)
        .margin_left(8)
        .margin_right(70)
        .y_label_area_size(82)
        .x_label_area_size(0)
        .build_cartesian_2d(0.0..1.0, lo..hi)
        .map_err(de)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .disable_x_axis()
        .set_all_tick_mark_size(6)
        .y_desc(label)
        .y_labels(8)
        .y_label_formatter(&|v| fmt_value(*v))
        .label_style(("sans-serif", 14))
        .axis_desc_style(("sans-serif", 15))
        .draw()
        .map_err(de)?;
    let steps = 200;
    chart
        .draw_series((0..steps).map(|k| {
            let (a, b) = (k as f64 / steps as f64, (k + 1) as f64 / steps as f64);
            let y = |t: f64| lo + t * (hi - lo);
            Rectangle::new([(0.0, y(a)), (1.0, y(b))], colormap(0.5 * (a + b)).filled())
        }))
        .map_err(de)?;
    chart
        .draw_series(std::iter::once(Rectangle::new(
            [(0.0, lo), (1.0, hi)],
            RGBColor(90, 90, 90).stroke_width(1),
        )))
        .map_err(de)?;
    Ok(())
}

fn empty_note<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, note: &str) -> anyhow::Result<()> {
    let (w, h) = area.dim_in_pixel();
    area.draw(&Text::new(
        note.to_string(),
        (w as i32 / 2, h as i32 / 2),
        ("sans-serif", 16)
            .into_font()
            .color(&RGBColor(120, 120, 120))
            .pos(Pos::new(HPos::Center, VPos::Center)),
    ))
    .map_err(de)
}

type Chart<'a, DB> =
    ChartContext<'a, DB, Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>>;

fn styled_mesh<DB: DrawingBackend>(chart: &mut Chart<'_, DB>, x: &str, y: &str, x_labels: usize) -> anyhow::Result<()> {
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_desc(x)
        .y_desc(y)
        .x_labels(x_labels)
        .x_label_formatter(&|v| {
            if (v - v.round()).abs() < 1e-6 {
                format!("{v:.0}")
            } else {
                String::new()
            }
        })
        .y_label_formatter(&|v| fmt_value(*v))
        .label_style(("sans-serif", 13))
        .axis_desc_style(("sans-serif", 14))
        .light_line_style(TRANSPARENT)
        .bold_line_style(RGBColor(225, 225, 225))
        .draw()
        .map_err(de)
}

/// Bars of `values` at x = 0, 1, …; `None` draws nothing there.
fn bar_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    caption: &str,
    y_label: &str,
    values: &[Option<f64>],
    color: RGBColor,
) -> anyhow::Result<()> {
    let n = values.len().max(1);
    let (lo, hi) = values
        .iter()
        .flatten()
        .fold((0.0_f64, 0.0_f64), |(l, h), &v| (l.min(v), h.max(v)));
    let pad = 0.06 * (hi - lo).max(1e-9);
    let (y0, y1) = (
        if lo < 0.0 { lo - pad } else { 0.0 },
        if hi > 0.0 { hi + pad } else { 1.0 },
    );
    let mut chart = ChartBuilder::on(area)
        .caption(caption, ("sans-serif", 17))
        .margin(12)
        .x_label_area_size(44)
        .y_label_area_size(70)
        .build_cartesian_2d(-0.5..(n as f64 - 0.5), y0..y1)
        .map_err(de)?;
    styled_mesh(
        &mut chart,
        "closest waypoint ahead (forward track numbering)",
        y_label,
        n.min(30),
    )?;
    chart
        .draw_series(values.iter().enumerate().filter_map(|(i, v)| {
            let x = i as f64;
            v.map(|v| Rectangle::new([(x - 0.4, 0.0), (x + 0.4, v)], color.filled()))
        }))
        .map_err(de)?;
    if values.iter().all(Option::is_none) {
        empty_note(area, "no steps")?;
    }
    Ok(())
}

/// Reward per waypoint: (a) mean reward per step, (b) steps recorded, at each waypoint.
pub fn write_waypoint_figure(path: &Path, a: &Analysed) -> anyhow::Result<()> {
    register_font();
    let root = BitMapBackend::new(path, WAYPOINT_SIZE).into_drawing_area();
    root.fill(&WHITE).map_err(de)?;
    let (top, body) = root.split_vertically(TITLE_H);
    title(
        &top,
        &format!("{}: reward per waypoint", heading(a)),
        &format!(
            "{}; a step counts at the waypoint ahead of the car, prepare rows left out",
            context(a)
        ),
    )?;
    let panels = body.split_evenly((2, 1));
    let w = &a.analysis.waypoint_rewards;
    let means: Vec<Option<f64>> = w.iter().map(|w| w.mean_reward).collect();
    let counts: Vec<Option<f64>> = w.iter().map(|w| (w.steps > 0).then_some(w.steps as f64)).collect();
    bar_panel(
        &panels[0],
        "(a) mean reward per step",
        "mean reward",
        &means,
        RGBColor(31, 119, 180),
    )?;
    bar_panel(
        &panels[1],
        "(b) steps recorded",
        "steps",
        &counts,
        RGBColor(140, 140, 140),
    )?;
    root.present().map_err(|e| anyhow!("writing {}: {e}", path.display()))
}

/// How often each action was taken: bars per discrete action, or for continuous actions a
/// steering × throttle grid of counts.
pub fn write_action_figure(path: &Path, a: &Analysed) -> anyhow::Result<()> {
    register_font();
    let root = BitMapBackend::new(path, ACTION_SIZE).into_drawing_area();
    root.fill(&WHITE).map_err(de)?;
    let (top, body) = root.split_vertically(TITLE_H);
    let actions = &a.analysis.actions;
    let total: u64 = actions.iter().map(|c| c.count).sum();
    title(
        &top,
        &format!("{}: actions taken", heading(a)),
        &format!(
            "{} of {} (prepare rows left out)",
            count(total as usize, "step"),
            count(a.analysis.summary.episodes, "episode")
        ),
    )?;
    let discrete: Vec<&ActionCount> = actions.iter().filter(|c| c.action.is_some()).collect();
    let binned: Vec<&ActionCount> = actions.iter().filter(|c| c.action.is_none()).collect();
    match (discrete.is_empty(), binned.is_empty()) {
        (true, true) => empty_note(&body, "no steps"),
        (false, true) => discrete_bars(&body, &discrete, total),
        (true, false) => continuous_grid(&body, &binned),
        (false, false) => {
            let halves = body.split_evenly((1, 2));
            discrete_bars(&halves[0], &discrete, total)?;
            continuous_grid(&halves[1], &binned)
        }
    }?;
    root.present().map_err(|e| anyhow!("writing {}: {e}", path.display()))
}

fn discrete_bars<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    actions: &[&ActionCount],
    total: u64,
) -> anyhow::Result<()> {
    let n = actions.len();
    let max = actions.iter().map(|c| c.count).max().unwrap_or(1).max(1) as f64;
    let mut chart = ChartBuilder::on(area)
        .caption("steps per discrete action", ("sans-serif", 17))
        .margin(14)
        .x_label_area_size(62)
        .y_label_area_size(70)
        .build_cartesian_2d(-0.5..(n as f64 - 0.5), 0.0..max * 1.15)
        .map_err(de)?;
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_labels(0)
        .x_label_formatter(&|_| String::new())
        .y_desc("steps")
        .y_label_formatter(&|v| fmt_value(*v))
        .label_style(("sans-serif", 13))
        .axis_desc_style(("sans-serif", 14))
        .light_line_style(TRANSPARENT)
        .bold_line_style(RGBColor(215, 215, 215))
        .draw()
        .map_err(de)?;
    let steer_max = actions.iter().map(|c| c.steer[0].abs()).fold(0.0, f64::max).max(1e-9);
    for (i, c) in actions.iter().enumerate() {
        let x = i as f64;
        // Left (positive) steering blue, right red, straight green: the bars read like the
        // steering.
        let color = colormap(0.5 - 0.5 * c.steer[0] / steer_max);
        chart
            .draw_series([
                Rectangle::new([(x - 0.38, 0.0), (x + 0.38, c.count as f64)], color.filled()),
                Rectangle::new(
                    [(x - 0.38, 0.0), (x + 0.38, c.count as f64)],
                    RGBColor(60, 60, 60).stroke_width(1),
                ),
            ])
            .map_err(de)?;
        let pct = if total > 0 {
            100.0 * c.count as f64 / total as f64
        } else {
            0.0
        };
        chart
            .draw_series(std::iter::once(Text::new(
                format!("{} ({pct:.0} %)", c.count),
                (x, c.count as f64 + 0.02 * max),
                ("sans-serif", 13)
                    .into_font()
                    .color(&BLACK)
                    .pos(Pos::new(HPos::Center, VPos::Bottom)),
            )))
            .map_err(de)?;
    }
    let base = area.get_base_pixel();
    for (i, c) in actions.iter().enumerate() {
        let (px, py) = chart.backend_coord(&(i as f64, 0.0));
        let lines = [
            format!("action {}", c.action.unwrap_or(-1)),
            format!("{:+.1}°", c.steer[0]),
            format!("{:.2} m/s", c.throttle[0]),
        ];
        for (k, line) in lines.iter().enumerate() {
            area.draw(&Text::new(
                line.clone(),
                (px - base.0, py - base.1 + 6 + 17 * k as i32),
                ("sans-serif", if k == 0 { 13 } else { 12 })
                    .into_font()
                    .color(&if k == 0 { BLACK } else { RGBColor(90, 90, 90) })
                    .pos(Pos::new(HPos::Center, VPos::Top)),
            ))
            .map_err(de)?;
        }
    }
    Ok(())
}

fn continuous_grid<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, bins: &[&ActionCount]) -> anyhow::Result<()> {
    let centre = |r: [f64; 2]| 0.5 * (r[0] + r[1]);
    let (sx0, sx1) = bins.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), c| {
        (l.min(c.steer[0]), h.max(c.steer[1]))
    });
    let (ty0, ty1) = bins.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), c| {
        (l.min(c.throttle[0]), h.max(c.throttle[1]))
    });
    let max = bins.iter().map(|c| c.count).max().unwrap_or(1).max(1) as f64;
    let mut chart = ChartBuilder::on(area)
        .caption(
            format!("continuous actions: steps per {STEER_BIN_DEG}° × {THROTTLE_BIN_MS} m/s bin"),
            ("sans-serif", 17),
        )
        .margin(14)
        .x_label_area_size(46)
        .y_label_area_size(70)
        .build_cartesian_2d(sx0..sx1, ty0..ty1)
        .map_err(de)?;
    chart
        .configure_mesh()
        .x_desc("commanded steering (°)")
        .y_desc("commanded speed (m/s)")
        .x_label_formatter(&|v| fmt_value(*v))
        .y_label_formatter(&|v| fmt_value(*v))
        .label_style(("sans-serif", 13))
        .axis_desc_style(("sans-serif", 14))
        .light_line_style(TRANSPARENT)
        .bold_line_style(RGBColor(215, 215, 215))
        .draw()
        .map_err(de)?;
    for c in bins {
        let color = colormap(c.count as f64 / max);
        chart
            .draw_series([
                Rectangle::new(
                    [(c.steer[0], c.throttle[0]), (c.steer[1], c.throttle[1])],
                    color.filled(),
                ),
                Rectangle::new(
                    [(c.steer[0], c.throttle[0]), (c.steer[1], c.throttle[1])],
                    WHITE.stroke_width(1),
                ),
            ])
            .map_err(de)?;
        chart
            .draw_series(std::iter::once(Text::new(
                c.count.to_string(),
                (centre(c.steer), centre(c.throttle)),
                ("sans-serif", 13)
                    .into_font()
                    .color(&BLACK)
                    .pos(Pos::new(HPos::Center, VPos::Center)),
            )))
            .map_err(de)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn colormap_runs_from_blue_to_red() {
        assert_eq!(colormap(0.0), RGBColor(60, 70, 210));
        assert_eq!(colormap(1.0), RGBColor(205, 30, 20));
        assert_eq!(colormap(f64::NAN), colormap(0.0));
        assert_eq!(colormap(7.0), colormap(1.0));
        // 40 % of the way from the 0.4 stop to the 0.55 one.
        assert_eq!(colormap(0.46), RGBColor(70, 235, 155));
    }
}
