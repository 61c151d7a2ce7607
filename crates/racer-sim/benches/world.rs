//! One simulator step's world work: `World::advance` + `World::check_collision` +
//! `Lidar::scan` (64 beams), with 3 bot cars and with 6 obstacle boxes.

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use racer_sim::geometry::{OrientedRect, Pose};
use racer_sim::lidar::{Lidar, LidarParams};
use racer_sim::objects::{BotParams, ObstacleParams, World, CAR_LENGTH, CAR_WIDTH};
use racer_sim::track::{LoadOptions, Track};
use rand::SeedableRng;
use rand_pcg::Pcg64;

/// `lidar_on: false` times the sensors-off path (`advance` + `check_collision` only).
fn step_bench(
    c: &mut Criterion,
    name: &str,
    obstacles: ObstacleParams,
    bots: BotParams,
    noise_std: f64,
    lidar_on: bool,
) {
    let track = Track::builtin("reInvent2019_wide", LoadOptions::default()).expect("built-in track");
    let mut rng = Pcg64::seed_from_u64(1);
    let mut world = World::new(obstacles, bots);
    world.reset(&track, &mut rng);
    let lidar = Lidar::new(LidarParams {
        noise_std,
        ..LidarParams::default()
    });
    let mut targets: Vec<OrientedRect> = Vec::with_capacity(world.objects().len());
    let mut ranges = vec![0f32; lidar.beams()];
    let length = track.length();
    let mut t = 0.0;
    c.bench_function(name, |b| {
        b.iter(|| {
            t += 1.0 / 15.0;
            // The agent drives the centreline at 1 m/s, so it keeps meeting the objects.
            let s = (t * 1.0) % length;
            let pos = track.center().point_at(s);
            let car = Pose {
                pos,
                yaw: track.center().heading_at(s),
            };
            world.advance(&track, t);
            let agent = OrientedRect::new(car, CAR_LENGTH, CAR_WIDTH);
            let hit = world.check_collision(&track, &agent, s, t);
            if lidar_on {
                targets.clear();
                targets.extend(world.objects().iter().map(|o| o.footprint()));
                lidar.scan(&car, &targets, &mut rng, &mut ranges);
            }
            black_box((hit, &ranges));
        })
    });
}

fn benches(c: &mut Criterion) {
    let three_bots = BotParams {
        count: 3,
        lane_change: true,
        ..BotParams::default()
    };
    let six_boxes = ObstacleParams {
        count: 6,
        ..ObstacleParams::default()
    };
    let none = ObstacleParams::default;
    step_bench(c, "world_step_3_bots", none(), three_bots.clone(), 0.0, true);
    step_bench(
        c,
        "world_step_6_boxes",
        six_boxes.clone(),
        BotParams::default(),
        0.0,
        true,
    );
    step_bench(
        c,
        "world_step_6_boxes_noise",
        six_boxes.clone(),
        BotParams::default(),
        0.01,
        true,
    );
    step_bench(c, "world_no_lidar_3_bots", none(), three_bots, 0.0, false);
    step_bench(c, "world_no_lidar_6_boxes", six_boxes, BotParams::default(), 0.0, false);
}

criterion_group!(world_benches, benches);
criterion_main!(world_benches);
