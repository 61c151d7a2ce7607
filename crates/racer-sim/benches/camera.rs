//! Camera render time: one stereo observation (both 160×120 images) and one front-camera
//! observation on reInvent2019_wide.

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use racer_sim::camera::{CameraConfig, CameraKind, CameraRenderer};
use racer_sim::geometry::{Pose, Vec2};
use racer_sim::track::{LoadOptions, Track};
use racer_sim::{ObjectKind, SceneObject};

fn camera(c: &mut Criterion) {
    let track = Track::builtin("reInvent2019_wide", LoadOptions::default()).expect("built-in track");
    let cfg = CameraConfig::default();
    let renderer = CameraRenderer::new(&cfg, &track);
    let s = 0.2;
    let p = track.center().point_at(s);
    let car = Pose::new(p.x, p.y, track.center().heading_at(s));
    let mut out = vec![0u8; cfg.image_len()];

    c.bench_function("camera/stereo_160x120_no_objects", |b| {
        b.iter(|| renderer.render(black_box(&car), &[], &mut out))
    });

    // Six obstacle boxes within 3 m ahead, on both lanes.
    let boxes: Vec<SceneObject> = (0..6)
        .map(|k| {
            let ahead = 0.8 + 0.4 * k as f64;
            let left = if (k as u32).is_multiple_of(2) { 0.25 } else { -0.25 };
            let q = car.to_world(Vec2::new(ahead, left));
            SceneObject {
                kind: ObjectKind::Box,
                pose: Pose::new(q.x, q.y, car.yaw + 0.3 * k as f64),
                length: 0.4,
                width: 0.3,
                height: 0.25,
            }
        })
        .collect();
    c.bench_function("camera/stereo_160x120_6_boxes", |b| {
        b.iter(|| renderer.render(black_box(&car), black_box(&boxes), &mut out))
    });

    let front_cfg = CameraConfig {
        kind: CameraKind::Front,
        ..CameraConfig::default()
    };
    let front = CameraRenderer::new(&front_cfg, &track);
    let mut front_out = vec![0u8; front_cfg.image_len()];
    c.bench_function("camera/front_160x120_no_objects", |b| {
        b.iter(|| front.render(black_box(&car), &[], &mut front_out))
    });
    c.bench_function("camera/front_160x120_6_boxes", |b| {
        b.iter(|| front.render(black_box(&car), black_box(&boxes), &mut front_out))
    });

    c.bench_function("camera/new_reInvent2019_wide", |b| {
        b.iter(|| CameraRenderer::new(black_box(&cfg), &track))
    });
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20);
    targets = camera
}
criterion_main!(benches);
