//! Figures drawn with plotters, each written as PNG (bitmap backend, text with the embedded
//! DejaVu Sans through `ab_glyph`) and SVG: line panels for training curves, box panels for
//! per-episode evaluation results.

use anyhow::anyhow;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::path::{Path, PathBuf};

/// Iterations in the trailing moving average drawn over each raw training curve; curves with
/// fewer points are drawn raw with markers.
pub const SMOOTH_WINDOW: usize = 10;

/// One curve.
pub struct Line {
    pub label: String,
    pub color: RGBColor,
    pub points: Vec<(f64, f64)>,
}

/// A horizontal reference line.
pub struct Rule {
    pub y: f64,
    pub label: String,
    /// Dotted (else dashed).
    pub dotted: bool,
}

/// How a panel picks its y range.
#[derive(Clone, Copy)]
pub enum YRange {
    /// The data (and rules) with a 5 % margin.
    Auto,
    /// At least this range, widened to the data.
    AtLeast(f64, f64),
}

/// A panel of curves against env steps.
pub struct LinePanel {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub lines: Vec<Line>,
    pub rules: Vec<Rule>,
    /// Vertical markers `(x, label)` (stage starts).
    pub marks: Vec<(f64, String)>,
    pub y_range: YRange,
    /// Preferred legend corner; another is used when data would be hidden under it.
    pub legend: SeriesLabelPosition,
    /// Shown instead of the chart when there are no points.
    pub empty: String,
    /// Draw a moving average over long curves (training curves); else every point is drawn
    /// as it is, with a dot (a handful of measurements).
    pub smooth: bool,
}

/// One box of a box panel.
pub struct BoxCell {
    /// Label lines under the box.
    pub label: Vec<String>,
    pub color: RGBColor,
    pub values: Vec<f64>,
}

/// Box plots (quartiles, whiskers to min/max, every value as a dot) of several cells.
pub struct BoxPanel {
    pub title: String,
    pub y_label: String,
    pub cells: Vec<BoxCell>,
    pub rules: Vec<Rule>,
    pub y_range: YRange,
    /// Written where a cell has no values.
    pub no_values: String,
}

/// A panel of a figure.
pub enum Panel {
    Line(LinePanel),
    Box(BoxPanel),
}

/// A figure: a title and a grid of panels.
pub struct Figure {
    pub title: String,
    pub size: (u32, u32),
    /// Grid (rows, columns); panels fill it row by row.
    pub grid: (usize, usize),
    pub panels: Vec<Panel>,
}

fn de<E: std::error::Error + Send + Sync>(e: DrawingAreaErrorKind<E>) -> anyhow::Error {
    anyhow!("drawing a figure: {e}")
}

/// Writes `dir/<stem>.png` and `dir/<stem>.svg`; returns both paths.
pub fn write_figure(fig: &Figure, dir: &Path, stem: &str) -> anyhow::Result<[PathBuf; 2]> {
    crate::pictures::register_font();
    let png = dir.join(format!("{stem}.png"));
    let svg = dir.join(format!("{stem}.svg"));
    {
        let root = BitMapBackend::new(&png, fig.size).into_drawing_area();
        draw_figure(&root, fig)?;
        root.present().map_err(|e| anyhow!("writing {}: {e}", png.display()))?;
    }
    {
        let root = SVGBackend::new(&svg, fig.size).into_drawing_area();
        draw_figure(&root, fig)?;
        root.present().map_err(|e| anyhow!("writing {}: {e}", svg.display()))?;
    }
    Ok([png, svg])
}

fn draw_figure<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, fig: &Figure) -> anyhow::Result<()> {
    root.fill(&WHITE).map_err(de)?;
    let body = root.titled(&fig.title, ("sans-serif", 22)).map_err(de)?;
    let areas = body.split_evenly(fig.grid);
    for (area, panel) in areas.iter().zip(&fig.panels) {
        match panel {
            Panel::Line(p) => draw_line_panel(area, p)?,
            Panel::Box(p) => draw_box_panel(area, p)?,
        }
    }
    Ok(())
}

/// Trailing moving average over `w` points (fewer at the start).
pub fn moving_average(points: &[(f64, f64)], w: usize) -> Vec<(f64, f64)> {
    let w = w.max(1);
    let mut sum = 0.0;
    let mut out = Vec::with_capacity(points.len());
    for (i, &(x, y)) in points.iter().enumerate() {
        sum += y;
        if i >= w {
            sum -= points[i - w].1;
        }
        out.push((x, sum / (i + 1).min(w) as f64));
    }
    out
}

/// Axis numbers: `250k`, `1.2M`, plain below 1000.
pub fn fmt_steps(v: f64) -> String {
    let a = v.abs();
    let trim = |s: String| s.strip_suffix(".0").map(str::to_string).unwrap_or(s);
    if a >= 1e6 {
        trim(format!("{:.1}", v / 1e6)) + "M"
    } else if a >= 1e3 {
        trim(format!("{:.1}", v / 1e3)) + "k"
    } else {
        trim(format!("{v:.1}"))
    }
}

pub fn fmt_value(v: f64) -> String {
    let a = v.abs();
    // Whole numbers as such (resets, counts: "5", not "5.00"); else enough decimals that
    // neighbouring ticks differ (10.5 is not "10").
    let whole = (v - v.round()).abs() < 1e-9;
    if a == 0.0 {
        "0".into()
    } else if whole && a < 1000.0 {
        format!("{v:.0}")
    } else if a < 0.1 {
        format!("{v:.3}")
    } else if a < 10.0 {
        format!("{v:.2}")
    } else if a < 1000.0 {
        format!("{v:.1}")
    } else {
        fmt_steps(v)
    }
}

fn y_bounds(values: impl Iterator<Item = f64>, rules: &[Rule], range: YRange) -> (f64, f64) {
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    for v in values.chain(rules.iter().map(|r| r.y)) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    match range {
        YRange::AtLeast(a, b) => {
            if !lo.is_finite() {
                return (a, b);
            }
            let pad = 0.03 * (hi.max(b) - lo.min(a));
            (if lo < a { lo - pad } else { a }, if hi > b { hi + pad } else { b })
        }
        YRange::Auto => {
            if !lo.is_finite() {
                return (0.0, 1.0);
            }
            if hi - lo < 1e-12 {
                let d = if lo.abs() > 1e-12 { 0.1 * lo.abs() } else { 1.0 };
                return (lo - d, hi + d);
            }
            let pad = 0.05 * (hi - lo);
            (lo - pad, hi + pad)
        }
    }
}

fn draw_empty<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, title: &str, note: &str) -> anyhow::Result<()> {
    let (w, h) = area.dim_in_pixel();
    let centre = |y: i32| (w as i32 / 2, y);
    area.draw(&Text::new(
        title.to_string(),
        centre(12),
        ("sans-serif", 17)
            .into_font()
            .color(&BLACK)
            .pos(Pos::new(HPos::Center, VPos::Top)),
    ))
    .map_err(de)?;
    area.draw(&Text::new(
        note.to_string(),
        centre(h as i32 / 2),
        ("sans-serif", 15)
            .into_font()
            .color(&RGBColor(120, 120, 120))
            .pos(Pos::new(HPos::Center, VPos::Center)),
    ))
    .map_err(de)?;
    Ok(())
}

/// The series legend of a panel, in one style for every figure.
fn draw_legend<'a, DB: DrawingBackend + 'a>(
    chart: &mut ChartContext<
        'a,
        DB,
        Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
    >,
    position: SeriesLabelPosition,
) -> anyhow::Result<()> {
    chart
        .configure_series_labels()
        .position(position)
        .label_font(("sans-serif", 13))
        .background_style(WHITE.mix(0.85))
        .border_style(RGBColor(180, 180, 180))
        .draw()
        .map_err(de)
}

fn draw_rules<'a, DB: DrawingBackend + 'a>(
    chart: &mut ChartContext<
        'a,
        DB,
        Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
    >,
    rules: &[Rule],
    (x0, x1): (f64, f64),
) -> anyhow::Result<()> {
    let grey = RGBColor(70, 70, 70);
    for r in rules {
        let pts = vec![(x0, r.y), (x1, r.y)];
        if r.dotted {
            chart
                .draw_series(DottedLineSeries::new(pts, 0, 6, move |c| {
                    Circle::new(c, 1, grey.filled())
                }))
                .map_err(de)?
                .label(r.label.clone())
                .legend(move |(x, y)| {
                    EmptyElement::at((x, y))
                        + Circle::new((0, 0), 1, grey.filled())
                        + Circle::new((6, 0), 1, grey.filled())
                        + Circle::new((12, 0), 1, grey.filled())
                        + Circle::new((18, 0), 1, grey.filled())
                });
        } else {
            chart
                .draw_series(DashedLineSeries::new(pts, 8, 5, grey.stroke_width(1)))
                .map_err(de)?
                .label(r.label.clone())
                .legend(move |(x, y)| {
                    EmptyElement::at((x, y))
                        + PathElement::new(vec![(0, 0), (8, 0)], grey.stroke_width(1))
                        + PathElement::new(vec![(13, 0), (21, 0)], grey.stroke_width(1))
                });
        }
    }
    Ok(())
}

fn draw_line_panel<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, p: &LinePanel) -> anyhow::Result<()> {
    let xs = || p.lines.iter().flat_map(|l| l.points.iter().map(|q| q.0));
    if xs().next().is_none() {
        return draw_empty(area, &p.title, &p.empty);
    }
    let (mut x0, mut x1) = xs().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| (a.min(x), b.max(x)));
    // Steps and iterations count from 0; a 2 % margin keeps end markers inside the frame.
    if x0 > 0.0 {
        x0 = 0.0;
    }
    if x1 - x0 < 1e-12 {
        x0 -= 1.0;
        x1 += 1.0;
    }
    x1 += 0.02 * (x1 - x0);
    let (y0, y1) = y_bounds(
        p.lines.iter().flat_map(|l| l.points.iter().map(|q| q.1)),
        &p.rules,
        p.y_range,
    );
    let mut chart = ChartBuilder::on(area)
        .caption(&p.title, ("sans-serif", 17))
        .margin(12)
        .x_label_area_size(44)
        .y_label_area_size(64)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(de)?;
    chart
        .configure_mesh()
        .x_desc(p.x_label.as_str())
        .y_desc(p.y_label.as_str())
        .x_label_formatter(&|v| fmt_steps(*v))
        .y_label_formatter(&|v| fmt_value(*v))
        .label_style(("sans-serif", 13))
        .axis_desc_style(("sans-serif", 14))
        .light_line_style(RGBColor(238, 238, 238))
        .bold_line_style(RGBColor(215, 215, 215))
        .draw()
        .map_err(de)?;
    let mark_color = RGBColor(150, 150, 150);
    for (x, label) in &p.marks {
        chart
            .draw_series(DashedLineSeries::new(
                vec![(*x, y0), (*x, y1)],
                4,
                4,
                mark_color.stroke_width(1),
            ))
            .map_err(de)?;
        chart
            .draw_series(std::iter::once(Text::new(
                label.clone(),
                (*x, y1),
                ("sans-serif", 12)
                    .into_font()
                    .color(&RGBColor(110, 110, 110))
                    .pos(Pos::new(HPos::Left, VPos::Top)),
            )))
            .map_err(de)?;
    }
    draw_rules(&mut chart, &p.rules, (x0, x1))?;
    for l in &p.lines {
        let c = l.color;
        let legend = move |(x, y): (i32, i32)| PathElement::new(vec![(x, y), (x + 22, y)], c.stroke_width(2));
        if p.smooth && l.points.len() >= SMOOTH_WINDOW {
            chart
                .draw_series(LineSeries::new(l.points.iter().copied(), c.mix(0.3).stroke_width(1)))
                .map_err(de)?;
            chart
                .draw_series(LineSeries::new(
                    moving_average(&l.points, SMOOTH_WINDOW),
                    c.stroke_width(2),
                ))
                .map_err(de)?
                .label(l.label.clone())
                .legend(legend);
        } else {
            chart
                .draw_series(LineSeries::new(l.points.iter().copied(), c.stroke_width(2)))
                .map_err(de)?
                .label(l.label.clone())
                .legend(legend);
            chart
                .draw_series(l.points.iter().map(|&q| Circle::new(q, 3, c.filled())))
                .map_err(de)?;
        }
    }
    draw_legend(&mut chart, line_legend_corner(p, (x0, x1), (y0, y1)))
}

/// `(min, q1, median, q3, max)` with linear interpolation between order statistics.
pub fn five_numbers(values: &[f64]) -> Option<[f64; 5]> {
    if values.is_empty() {
        return None;
    }
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    let q = |p: f64| {
        let r = p * (v.len() - 1) as f64;
        let (i, f) = (r.floor() as usize, r - r.floor());
        if i + 1 < v.len() {
            v[i] + f * (v[i + 1] - v[i])
        } else {
            v[i]
        }
    };
    Some([v[0], q(0.25), q(0.5), q(0.75), v[v.len() - 1]])
}

fn draw_box_panel<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, p: &BoxPanel) -> anyhow::Result<()> {
    if p.cells.is_empty() {
        return draw_empty(area, &p.title, "no evaluated cells");
    }
    let n = p.cells.len();
    let label_lines = p.cells.iter().map(|c| c.label.len()).max().unwrap_or(1);
    let (y0, y1) = y_bounds(
        p.cells.iter().flat_map(|c| c.values.iter().copied()),
        &p.rules,
        p.y_range,
    );
    let mut chart = ChartBuilder::on(area)
        .caption(&p.title, ("sans-serif", 17))
        .margin(12)
        .x_label_area_size(14 + 16 * label_lines as u32)
        .y_label_area_size(64)
        .build_cartesian_2d(-0.5..(n as f64 - 0.5), y0..y1)
        .map_err(de)?;
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_labels(0)
        .x_label_formatter(&|_| String::new())
        .y_desc(p.y_label.as_str())
        .y_label_formatter(&|v| fmt_value(*v))
        .label_style(("sans-serif", 13))
        .axis_desc_style(("sans-serif", 14))
        .light_line_style(RGBColor(238, 238, 238))
        .bold_line_style(RGBColor(215, 215, 215))
        .draw()
        .map_err(de)?;
    draw_rules(&mut chart, &p.rules, (-0.5, n as f64 - 0.5))?;
    let span = y1 - y0;
    for (i, cell) in p.cells.iter().enumerate() {
        let x = i as f64;
        let c = cell.color;
        let Some([lo, q1, med, q3, hi]) = five_numbers(&cell.values) else {
            chart
                .draw_series(std::iter::once(Text::new(
                    p.no_values.clone(),
                    (x, y0 + 0.5 * span),
                    ("sans-serif", 14)
                        .into_font()
                        .color(&RGBColor(120, 120, 120))
                        .pos(Pos::new(HPos::Center, VPos::Center)),
                )))
                .map_err(de)?;
            continue;
        };
        let (hw, cap) = (0.3, 0.12);
        let whisk = c.stroke_width(1);
        chart
            .draw_series([
                PathElement::new(vec![(x, q1), (x, lo)], whisk),
                PathElement::new(vec![(x, q3), (x, hi)], whisk),
                PathElement::new(vec![(x - cap, lo), (x + cap, lo)], whisk),
                PathElement::new(vec![(x - cap, hi), (x + cap, hi)], whisk),
            ])
            .map_err(de)?;
        chart
            .draw_series([
                Rectangle::new([(x - hw, q1), (x + hw, q3)], c.mix(0.3).filled()),
                Rectangle::new([(x - hw, q1), (x + hw, q3)], c.stroke_width(2)),
            ])
            .map_err(de)?;
        chart
            .draw_series(std::iter::once(PathElement::new(
                vec![(x - hw, med), (x + hw, med)],
                BLACK.stroke_width(2),
            )))
            .map_err(de)?;
        // Every episode as a dot, spread deterministically across the box.
        chart
            .draw_series(cell.values.iter().enumerate().map(|(k, &v)| {
                let jitter = ((k as f64 * 0.618_034).fract() - 0.5) * 0.4;
                Circle::new((x + jitter, v), 3, c.mix(0.85).filled())
            }))
            .map_err(de)?;
    }
    // Labels under each box, one line each.
    let base = area.get_base_pixel();
    for (i, cell) in p.cells.iter().enumerate() {
        let (px, py) = chart.backend_coord(&(i as f64, y0));
        for (k, line) in cell.label.iter().enumerate() {
            let size = if k == 0 { 13 } else { 12 };
            let color = if k == 0 { BLACK } else { RGBColor(90, 90, 90) };
            area.draw(&Text::new(
                line.clone(),
                (px - base.0, py - base.1 + 6 + 16 * k as i32),
                ("sans-serif", size)
                    .into_font()
                    .color(&color)
                    .pos(Pos::new(HPos::Center, VPos::Top)),
            ))
            .map_err(de)?;
        }
    }
    if p.rules.iter().any(|r| !r.label.is_empty()) {
        draw_legend(&mut chart, box_legend_corner(&p.cells, (y0, y1)))?;
    }
    Ok(())
}

/// The legend corner that hides the fewest data points. `points` are in panel units (both axes
/// scaled to [0, 1]); the legend is taken to cover `size` = (width, height) of the panel from
/// its corner. Ties go to `preferred`, then lower right, lower left, upper right, upper left.
fn emptiest_corner(
    points: impl Iterator<Item = (f64, f64)> + Clone,
    size: (f64, f64),
    preferred: SeriesLabelPosition,
) -> SeriesLabelPosition {
    use SeriesLabelPosition::{LowerLeft, LowerRight, UpperLeft, UpperRight};
    let (w, h) = size;
    let covered = |pos: &SeriesLabelPosition| -> usize {
        let (right, upper) = match pos {
            LowerRight => (true, false),
            LowerLeft => (false, false),
            UpperRight => (true, true),
            _ => (false, true),
        };
        points
            .clone()
            .filter(|&(x, y)| {
                let in_x = if right { x >= 1.0 - w } else { x <= w };
                let in_y = if upper { y >= 1.0 - h } else { y <= h };
                in_x && in_y
            })
            .count()
    };
    let mut order = vec![preferred];
    for c in [LowerRight, LowerLeft, UpperRight, UpperLeft] {
        if !order.contains(&c) {
            order.push(c);
        }
    }
    // min_by_key keeps the first of equal keys: the preference order.
    order.into_iter().min_by_key(covered).unwrap_or(LowerRight)
}

/// [`emptiest_corner`] for a box panel: each episode dot at its cell's x; the legend spans
/// about 3 cells and 15 % of the height.
fn box_legend_corner(cells: &[BoxCell], (y0, y1): (f64, f64)) -> SeriesLabelPosition {
    let n = cells.len().max(1) as f64;
    let span = (y1 - y0).max(f64::MIN_POSITIVE);
    let points = cells
        .iter()
        .enumerate()
        .flat_map(move |(i, c)| c.values.iter().map(move |&v| ((i as f64 + 0.5) / n, (v - y0) / span)));
    emptiest_corner(points, (3.0 / n, 0.15), SeriesLabelPosition::LowerRight)
}

/// [`emptiest_corner`] for a line panel: the raw points of every line; the legend spans about
/// a quarter of the width and one text row per entry. `p.legend` wins ties.
fn line_legend_corner(p: &LinePanel, (x0, x1): (f64, f64), (y0, y1): (f64, f64)) -> SeriesLabelPosition {
    let (sx, sy) = ((x1 - x0).max(f64::MIN_POSITIVE), (y1 - y0).max(f64::MIN_POSITIVE));
    let points = p
        .lines
        .iter()
        .flat_map(|l| l.points.iter())
        .map(move |&(x, y)| ((x - x0) / sx, (y - y0) / sy));
    let rows = (p.lines.len() + p.rules.iter().filter(|r| !r.label.is_empty()).count()) as f64;
    emptiest_corner(points, (0.28, 0.04 + 0.07 * rows), p.legend.clone())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cell(values: &[f64]) -> BoxCell {
        BoxCell {
            label: vec!["x".into()],
            color: BLACK,
            values: values.to_vec(),
        }
    }

    #[test]
    fn box_legend_avoids_the_dots() {
        use SeriesLabelPosition::*;
        let pos = |cells: &[BoxCell]| box_legend_corner(cells, (0.0, 100.0));
        // Low dots on the right (an unsolved cell last), nothing low on the left.
        let mut right_low: Vec<BoxCell> = (0..6).map(|_| cell(&[100.0])).collect();
        right_low.push(cell(&[2.0, 5.0]));
        assert_eq!(pos(&right_low), LowerLeft);
        // Low dots everywhere at the bottom, none at the top right.
        let all_low = [cell(&[1.0]), cell(&[3.0]), cell(&[50.0]), cell(&[4.0])];
        assert_eq!(pos(&all_low), UpperRight);
        // Nothing in the way: the default corner.
        assert_eq!(pos(&[cell(&[50.0])]), LowerRight);
    }

    #[test]
    fn axis_values_keep_neighbouring_ticks_apart() {
        assert_eq!(fmt_value(10.5), "10.5");
        assert_eq!(fmt_value(10.0), "10");
        assert_eq!(fmt_value(5.0), "5");
        assert_eq!(fmt_value(8.25), "8.25");
        assert_eq!(fmt_value(0.05), "0.050");
        assert_eq!(fmt_value(0.0), "0");
    }

    #[test]
    fn line_legend_prefers_its_corner_unless_data_is_there() {
        use SeriesLabelPosition::*;
        let panel = |pts: Vec<(f64, f64)>| LinePanel {
            title: String::new(),
            x_label: String::new(),
            y_label: String::new(),
            lines: vec![Line {
                label: "a".into(),
                color: BLACK,
                points: pts,
            }],
            rules: vec![],
            marks: vec![],
            y_range: YRange::Auto,
            legend: UpperRight,
            empty: String::new(),
            smooth: true,
        };
        // A curve low on the right: the preferred upper right is free.
        let low = panel((0..100).map(|i| (i as f64, 10.0)).collect());
        assert_eq!(line_legend_corner(&low, (0.0, 100.0), (0.0, 100.0)), UpperRight);
        // A curve that ends high on the right: go elsewhere (lower right is free).
        let rising = panel((0..100).map(|i| (i as f64, i as f64)).collect());
        assert_eq!(line_legend_corner(&rising, (0.0, 100.0), (0.0, 100.0)), LowerRight);
    }

    #[test]
    fn moving_average_is_trailing() {
        let p: Vec<(f64, f64)> = (0..5).map(|i| (i as f64, i as f64)).collect();
        let m = moving_average(&p, 2);
        assert_eq!(m, vec![(0.0, 0.0), (1.0, 0.5), (2.0, 1.5), (3.0, 2.5), (4.0, 3.5)]);
    }

    #[test]
    fn quartiles_and_labels() {
        assert_eq!(
            five_numbers(&[4.0, 1.0, 3.0, 2.0, 5.0]),
            Some([1.0, 2.0, 3.0, 4.0, 5.0])
        );
        assert_eq!(five_numbers(&[]), None);
        assert_eq!(fmt_steps(250_000.0), "250k");
        assert_eq!(fmt_steps(1_200_000.0), "1.2M");
        assert_eq!(fmt_steps(1500.0), "1.5k");
        assert_eq!(fmt_steps(20.0), "20");
    }
}
