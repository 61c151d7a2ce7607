//! Draws `docs/car_calibration.png`: the dynamic car's speed from rest and its path
//! curvature in held corners, calibrated (solid) and before the calibration (dashed),
//! against the simapp's sim-trace points (`crates/racer-sim/tests/data/simapp_car_reference.csv`).
//!
//! `cargo run --release -p racer-sim --example car_calibration [OUT.png]`

use plotters::prelude::*;
use racer_sim::car::{CarModel, CarParams, CarState, DynamicParams};
use racer_sim::geometry::Pose;

#[path = "../tests/common/simapp_car.rs"]
mod simapp_car;
use simapp_car::{corner_ratio, reference, STEP};
/// DejaVu Sans from the racer crate's assets, so the text needs no system font.
static FONT: &[u8] = include_bytes!("../../racer/assets/DejaVuSans.ttf");

/// The calibrated dynamic car, as `[car] model = "dynamic"` builds it.
fn calibrated() -> CarParams {
    CarParams::for_model(CarModel::Dynamic)
}

/// The dynamic car before the calibration.
fn old() -> CarParams {
    CarParams {
        model: CarModel::Dynamic,
        speed_time_constant: 0.1,
        dynamics: DynamicParams {
            friction: 0.5,
            drive_slip_stiffness: 0.0,
            ..DynamicParams::default()
        },
        ..CarParams::default()
    }
}

/// (time at the end of each step, that step's mean speed) from rest at `speed`.
fn from_rest(p: &CarParams, speed: f64, steps: usize) -> Vec<(f64, f64)> {
    let mut c = CarState::at_rest(Pose::default());
    let mut out = vec![(0.0, 0.0)];
    for k in 1..=steps {
        let before = c.pose.pos;
        c.advance(p, 0.0, speed, STEP);
        out.push((k as f64 * STEP, c.pose.pos.dist(before) / STEP));
    }
    out
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let out = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "docs/car_calibration.png".into());
    plotters::style::register_font("sans-serif", FontStyle::Normal, FONT).map_err(|_| "the embedded font")?;
    let rows = reference();
    // The simapp's from-rest trace: the k-th commanded step ends at k/15 s.
    let rest: Vec<(f64, f64)> = rows
        .iter()
        .filter(|r| r.kind == "rest")
        .map(|r| (r.step as f64 * STEP, r.speed))
        .collect();
    let corners: Vec<(f64, f64, f64)> = rows
        .iter()
        .filter(|r| r.kind == "corner")
        .map(|r| (r.from, r.to, r.ratio))
        .collect();

    let root = BitMapBackend::new(&out, (1200, 480)).into_drawing_area();
    root.fill(&WHITE)?;
    let (left, right) = root.split_horizontally(720);
    let colours = [RGBColor(31, 119, 180), RGBColor(214, 39, 40), RGBColor(44, 160, 44)];

    let mut chart = ChartBuilder::on(&left)
        .caption("Speed from rest, dynamic car vs simapp", ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(50)
        .build_cartesian_2d(0.0..1.0f64, 0.0..4.5f64)?;
    chart
        .configure_mesh()
        .x_desc("time from rest (s; 15 steps per second)")
        .y_desc("speed (m/s, distance per step x 15)")
        .label_style(("sans-serif", 14))
        .draw()?;
    for (i, &speed) in [1.0, 2.5, 4.0].iter().enumerate() {
        let c = colours[i];
        chart
            .draw_series(LineSeries::new(from_rest(&calibrated(), speed, 15), c.stroke_width(3)))?
            .label(format!("racer, {speed} m/s commanded"))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(3)));
        chart.draw_series(DashedLineSeries::new(
            from_rest(&old(), speed, 15),
            6,
            4,
            c.stroke_width(1),
        ))?;
    }
    chart
        .draw_series(rest.iter().map(|&p| Circle::new(p, 5, colours[1].filled())))?
        .label("simapp sim-trace, 2.5 m/s commanded")
        .legend(|(x, y)| Circle::new((x + 10, y), 5, colours[1].filled()));
    chart
        .draw_series(DashedLineSeries::new(
            [(0.0, -1.0), (0.0, -1.0)],
            6,
            4,
            BLACK.stroke_width(1),
        ))?
        .label("before the calibration (dashed)")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK.stroke_width(1)));
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::LowerRight)
        .background_style(WHITE.mix(0.9))
        .border_style(BLACK)
        .label_font(("sans-serif", 14))
        .draw()?;

    let mut chart = ChartBuilder::on(&right)
        .caption("Held corners: curvature / kinematic", ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(50)
        .build_cartesian_2d(0.0..3.0f64, 0.0..1.3f64)?;
    chart
        .configure_mesh()
        .x_desc("speed (m/s)")
        .y_desc("path curvature / (tan(steer) / L)")
        .label_style(("sans-serif", 14))
        .draw()?;
    for (i, &(deg, _, _)) in corners.iter().enumerate() {
        let c = colours[i];
        let speeds: Vec<f64> = (2..=28).map(|k| k as f64 * 0.1).collect();
        chart
            .draw_series(LineSeries::new(
                speeds.iter().map(|&v| (v, corner_ratio(&calibrated(), deg, v).0)),
                c.stroke_width(3),
            ))?
            .label(format!("racer, {deg}° steer"))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(3)));
        chart.draw_series(DashedLineSeries::new(
            speeds.iter().map(|&v| (v, corner_ratio(&old(), deg, v).0)),
            6,
            4,
            c.stroke_width(1),
        ))?;
    }
    chart
        .draw_series(
            corners
                .iter()
                .enumerate()
                .map(|(i, &(_, v, ratio))| Circle::new((v, ratio), 6, colours[i].filled())),
        )?
        .label("simapp sim-traces (median)")
        .legend(|(x, y)| Circle::new((x + 10, y), 5, BLACK.filled()));
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::LowerLeft)
        .background_style(WHITE.mix(0.9))
        .border_style(BLACK)
        .label_font(("sans-serif", 14))
        .draw()?;
    root.present()?;
    println!("wrote {out}");
    Ok(())
}
