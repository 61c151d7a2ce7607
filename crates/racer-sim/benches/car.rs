//! One control step (1/15 s) of each car model: `CarState::advance` on a weaving command,
//! so that the dynamic car's tyres work at changing slip (its 8 sub-steps each solve the
//! tyre forces and a 2 × 2 implicit step) and the kinematic car's 4 sub-steps turn.

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use racer_sim::car::{CarModel, CarParams, CarState};
use racer_sim::geometry::Pose;

fn advance_bench(c: &mut Criterion, name: &str, params: CarParams) {
    let mut car = CarState::at_rest(Pose::default());
    let mut k = 0u32;
    c.bench_function(name, |b| {
        b.iter(|| {
            k = k.wrapping_add(1);
            // ±20° every 30 steps (2 s) at 2.5 m/s: corners, transitions and straights.
            let steer = if (k / 30).is_multiple_of(2) { 20f64 } else { -20.0 };
            car.advance(&params, steer.to_radians(), 2.5, 1.0 / 15.0);
            black_box(&car);
        })
    });
}

fn benches(c: &mut Criterion) {
    advance_bench(c, "car_step_kinematic", CarParams::for_model(CarModel::Kinematic));
    advance_bench(c, "car_step_dynamic", CarParams::for_model(CarModel::Dynamic));
}

criterion_group!(car_benches, benches);
criterion_main!(car_benches);
