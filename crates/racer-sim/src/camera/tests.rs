use super::*;
use crate::track::LoadOptions;

fn wide() -> Track {
    Track::builtin("reInvent2019_wide", LoadOptions::default()).expect("built-in track")
}

/// The car on the centreline at arc length `s`, heading along it.
fn car_at(track: &Track, s: f64) -> Pose {
    let p = track.center().point_at(s);
    Pose::new(p.x, p.y, track.center().heading_at(s))
}

/// An object whose footprint centre is `ahead` m in front of and `left` m to the left of
/// base_link, turned `yaw` relative to the car.
fn object_at(kind: ObjectKind, car: &Pose, ahead: f64, left: f64, yaw: f64) -> SceneObject {
    let p = car.to_world(Vec2::new(ahead, left));
    let (length, width, height) = match kind {
        ObjectKind::Box => (0.4, 0.3, 0.25),
        ObjectKind::BotCar => (0.3235, 0.1961, 0.19),
    };
    SceneObject {
        kind,
        pose: Pose::new(p.x, p.y, car.yaw + yaw),
        length,
        width,
        height,
    }
}

fn render(r: &CameraRenderer, car: &Pose, objects: &[SceneObject]) -> Vec<u8> {
    let mut out = vec![0u8; r.config().image_len()];
    r.render(car, objects, &mut out);
    out
}

/// Mean column (pixel centres) of the pixels of `plane` where `a` and `b` differ.
fn diff_centroid(a: &[u8], b: &[u8], w: usize, h: usize, plane: usize) -> Option<f64> {
    let (mut sum, mut n) = (0.0, 0usize);
    for i in 0..w * h {
        let k = plane * w * h + i;
        if a[k] != b[k] {
            sum += (i % w) as f64 + 0.5;
            n += 1;
        }
    }
    (n > 0).then(|| sum / n as f64)
}

#[test]
fn config_defaults_and_validation() {
    let cfg = CameraConfig::default();
    assert_eq!(cfg.validate(), Ok(()));
    assert_eq!(cfg.channels(), 2);
    assert_eq!(cfg.image_len(), 2 * 120 * 160);
    // The front camera is one grey channel (what the simapp's network and the car see).
    let front = CameraConfig {
        kind: CameraKind::Front,
        ..CameraConfig::default()
    };
    assert_eq!(front.channels(), 1);
    assert_eq!(front.image_len(), 120 * 160);
    for bad in [
        CameraConfig {
            width: 0,
            ..cfg.clone()
        },
        CameraConfig {
            hfov: 0.0,
            ..cfg.clone()
        },
        CameraConfig {
            pitch: 1.4,
            ..cfg.clone()
        },
        CameraConfig {
            mount_z: 0.0,
            ..cfg.clone()
        },
        CameraConfig {
            baseline: f64::NAN,
            ..cfg.clone()
        },
    ] {
        assert!(bad.validate().is_err(), "{bad:?} should be rejected");
    }
}

#[test]
fn start_of_wide_track_is_straight() {
    let t = wide();
    let h0 = t.center().heading_at(0.0);
    for k in 0..=30 {
        let s = k as f64 * 0.1;
        assert!(
            crate::geometry::wrap_angle(t.center().heading_at(s) - h0).abs() < 0.02,
            "s = {s}"
        );
    }
}

/// Far from the track only the floor and the sky show, split at the pitch's horizon.
#[test]
fn horizon_row_matches_pitch() {
    let t = wide();
    let cfg = CameraConfig::default();
    let r = CameraRenderer::new(&cfg, &t);
    let img = render(&r, &Pose::new(500.0, -300.0, 0.7), &[]);
    let (w, h) = (cfg.width, cfg.height);
    let f = (w as f64 / 2.0) / (cfg.hfov / 2.0).tan();
    let cy = h as f64 / 2.0;
    let expected = (0..h)
        .find(|&row| ((row as f64 + 0.5 - cy) / f).atan() > -cfg.pitch)
        .expect("a floor row");
    // 15° down with f ≈ 126 px puts the horizon about 34 rows above the centre.
    assert!((24..=28).contains(&expected), "{expected}");
    let (sky, floor) = (luma(SKY), luma(FLOOR));
    assert_ne!(sky, floor);
    for plane in 0..2 {
        for row in 0..h {
            for col in 0..w {
                let v = img[plane * w * h + row * w + col];
                let want = if row < expected { sky } else { floor };
                assert_eq!(v, want, "plane {plane} row {row} col {col}");
            }
        }
    }
}

#[test]
fn stereo_disparity_matches_baseline() {
    let t = wide();
    let cfg = CameraConfig::default();
    let r = CameraRenderer::new(&cfg, &t);
    let car = car_at(&t, 0.2);
    let empty = render(&r, &car, &[]);
    let f = (cfg.width as f64 / 2.0) / (cfg.hfov / 2.0).tan();
    for z in [0.6, 1.0, 1.6] {
        // The box's near face `z` m ahead of the optical centres.
        let b = object_at(ObjectKind::Box, &car, cfg.mount_x + z + 0.2, 0.0, 0.0);
        let img = render(&r, &car, &[b]);
        let left = diff_centroid(&empty, &img, cfg.width, cfg.height, 0).expect("box seen on the left");
        let right = diff_centroid(&empty, &img, cfg.width, cfg.height, 1).expect("box seen on the right");
        let want = f * cfg.baseline / z;
        assert!(
            (left - right - want).abs() < 1.5,
            "z = {z}: disparity {} px, expected {want:.2}",
            left - right
        );
        // The right camera sees the box further left.
        assert!(right < left);
    }
}

#[test]
fn left_is_left() {
    let t = wide();
    let cfg = CameraConfig::default();
    let r = CameraRenderer::new(&cfg, &t);
    let car = car_at(&t, 0.2);
    let empty = render(&r, &car, &[]);
    let mid = cfg.width as f64 / 2.0;
    for (side, left_of_car) in [(0.3, true), (-0.3, false)] {
        let b = object_at(ObjectKind::Box, &car, 1.0, side, 0.0);
        let img = render(&r, &car, &[b]);
        for plane in 0..2 {
            let c = diff_centroid(&empty, &img, cfg.width, cfg.height, plane).expect("box seen");
            // A mirrored image would put it > 20 px on the other side.
            if left_of_car {
                assert!(c < mid - 20.0, "plane {plane}: {c}");
            } else {
                assert!(c > mid + 20.0, "plane {plane}: {c}");
            }
        }
    }
}

#[test]
fn near_box_hides_far_one_and_covers_road() {
    let t = wide();
    let cfg = CameraConfig::default();
    let r = CameraRenderer::new(&cfg, &t);
    let car = car_at(&t, 0.2);
    let near = object_at(ObjectKind::Box, &car, 1.0, 0.0, 0.0);
    // A bot car (other colour) behind it, smaller on screen: must not show.
    let far = object_at(ObjectKind::BotCar, &car, 2.0, 0.0, 0.0);
    let only_near = render(&r, &car, &[near]);
    assert_eq!(render(&r, &car, &[near, far]), only_near);
    assert_eq!(render(&r, &car, &[far, near]), only_near);
    // The far one alone does show.
    let empty = render(&r, &car, &[]);
    assert_ne!(render(&r, &car, &[far]), empty);
    // Straight ahead, around the horizon row +20, the road gives way to the box colour.
    let (w, h) = (cfg.width, cfg.height);
    let box_greys: Vec<u8> = r.faces[0].to_vec();
    let probe = |img: &[u8], plane: usize| img[plane * w * h + 50 * w + w / 2];
    for plane in 0..2 {
        assert!(!box_greys.contains(&probe(&empty, plane)));
        assert!(
            box_greys.contains(&probe(&only_near, plane)),
            "{}",
            probe(&only_near, plane)
        );
    }
}

#[test]
fn box_faces_differ() {
    let t = wide();
    let cfg = CameraConfig::default();
    let r = CameraRenderer::new(&cfg, &t);
    let car = car_at(&t, 0.2);
    let empty = render(&r, &car, &[]);
    for kind in [ObjectKind::Box, ObjectKind::BotCar] {
        let b = object_at(kind, &car, 1.0, 0.0, std::f64::consts::FRAC_PI_4);
        let img = render(&r, &car, &[b]);
        let mut counts = std::collections::BTreeMap::new();
        for i in 0..cfg.width * cfg.height {
            if img[i] != empty[i] {
                *counts.entry(img[i]).or_insert(0usize) += 1;
            }
        }
        let big = counts.values().filter(|&&n| n >= 30).count();
        assert!(big >= 2, "{kind:?}: {counts:?}");
    }
}

/// Mean absolute difference over the far floor (pixels whose footprint picks mip level
/// ≥ `min_level`) when the car creeps forward by `step` m at arc length `s`.
fn far_flicker(r: &CameraRenderer, mask: &CameraRenderer, s: f64, yaw: f64, step: f64, min_level: u8) -> f64 {
    let t = wide();
    let mut car = car_at(&t, s);
    car.yaw += yaw;
    let fwd = car.forward();
    let moved = Pose::new(car.pos.x + step * fwd.x, car.pos.y + step * fwd.y, car.yaw);
    let (w, h) = (r.config().width, r.config().height);
    let (a, b) = (render(r, &car, &[]), render(r, &moved, &[]));
    let mut sum = 0.0;
    let mut n = 0;
    for plane in 0..2 {
        for i in 0..w * h {
            let ray = mask.rays[i];
            if ray.count > 0 && ray.level >= min_level {
                let k = plane * w * h + i;
                sum += (a[k] as f64 - b[k] as f64).abs();
                n += 1;
            }
        }
    }
    sum / n as f64
}

/// Far texture must not flicker as the car creeps forward. Measured (1 mm steps, far
/// pixels = mip level ≥ 2 straight / ≥ 3 on the curve): mip-mapped 0.0057 / 0.016 grey
/// levels, level 0 everywhere 0.0179 / 0.049, i.e. three times more.
#[test]
fn mipmaps_keep_far_texture_steady() {
    let t = wide();
    let cfg = CameraConfig::default();
    let mipmapped = CameraRenderer::new(&cfg, &t);
    let level0 = CameraRenderer::with_options(&cfg, &t, RayOptions { mipmaps: false });
    for (s, min_level) in [(0.2, 2), (6.0, 3)] {
        let with = far_flicker(&mipmapped, &mipmapped, s, 0.0, 0.001, min_level);
        let without = far_flicker(&level0, &mipmapped, s, 0.0, 0.001, min_level);
        assert!(with < 0.025, "s = {s}: {with}");
        assert!(without > 2.5 * with, "s = {s}: {without} without mip-maps vs {with}");
    }
}

/// The front camera is one channel: the luma of what it looks at (PIL `'L'` of the paint),
/// at pixels found with an independent pinhole.
#[test]
fn front_camera_is_one_luma_channel() {
    let t = wide();
    let cfg = CameraConfig {
        kind: CameraKind::Front,
        ..CameraConfig::default()
    };
    let r = CameraRenderer::new(&cfg, &t);
    let car = car_at(&t, 0.2);
    let img = render(&r, &car, &[]);
    let (w, h) = (cfg.width, cfg.height);
    assert_eq!(img.len(), w * h);
    // Project a floor point (car frame, m) to its pixel with an independent pinhole.
    let f = (w as f64 / 2.0) / (cfg.hfov / 2.0).tan();
    let pixel = |ahead: f64, left: f64| -> usize {
        let (x, y, z) = (ahead - cfg.mount_x, left, -cfg.mount_z);
        let (c, s) = (cfg.pitch.cos(), cfg.pitch.sin());
        let fwd = c * x - s * z;
        let up = s * x + c * z;
        let u = w as f64 / 2.0 - f * y / fwd;
        let v = h as f64 / 2.0 - f * up / fwd;
        assert!(u >= 0.0 && u < w as f64 && v >= 0.0 && v < h as f64);
        v as usize * w + u as usize
    };
    // On the road between the centre line and the border line: the asphalt's grey.
    assert!(t.on_road(car.to_world(Vec2::new(1.0, 0.25))));
    assert_eq!(img[pixel(1.0, 0.25)], luma(ROAD));
    // Off the road, beyond the border: the carpet's grey (PIL 'L' of (120, 168, 96) = 145).
    assert!(!t.on_road(car.to_world(Vec2::new(1.5, 0.8))));
    assert_eq!(luma(FLOOR), 145);
    assert_eq!(img[pixel(1.5, 0.8)], luma(FLOOR));
    // Above the horizon: the sky's grey.
    assert!(img[..w].iter().all(|&g| g == luma(SKY)));
}

/// The front camera sees exactly what a stereo eye at the rig's centre sees (a zero
/// baseline puts both eyes there): the same floor, objects and greys, one channel.
#[test]
fn front_camera_is_a_centred_stereo_eye() {
    let t = wide();
    let centred = CameraConfig {
        baseline: 0.0,
        ..CameraConfig::default()
    };
    let front = CameraConfig {
        kind: CameraKind::Front,
        ..centred.clone()
    };
    let (stereo, front) = (CameraRenderer::new(&centred, &t), CameraRenderer::new(&front, &t));
    let plane = centred.width * centred.height;
    for s in [0.2, 6.0, 12.0] {
        let car = car_at(&t, s);
        let objects = [
            object_at(ObjectKind::Box, &car, 1.2, 0.2, 0.3),
            object_at(ObjectKind::BotCar, &car, 2.5, -0.3, -0.2),
        ];
        let pair = render(&stereo, &car, &objects);
        let one = render(&front, &car, &objects);
        assert_eq!(one.len(), plane);
        assert!(one == pair[..plane], "s = {s}");
        assert!(one == pair[plane..], "s = {s}");
    }
}

#[test]
fn rendering_is_deterministic() {
    let t = wide();
    let r = CameraRenderer::new(&CameraConfig::default(), &t);
    let car = car_at(&t, 5.0);
    let objects = [
        object_at(ObjectKind::Box, &car, 1.2, 0.2, 0.3),
        object_at(ObjectKind::BotCar, &car, 2.5, -0.3, -0.2),
    ];
    assert_eq!(render(&r, &car, &objects), render(&r, &car, &objects));
}

/// A rig turned by ψ sees what an unturned rig sees from a car turned by ψ about the rig's
/// centre: the floor and the objects, in both rigs (measured: bit for bit).
#[test]
fn rig_yaw_is_a_turn_of_the_view() {
    let t = wide();
    let psi = 0.15;
    for kind in [CameraKind::Stereo, CameraKind::Front] {
        let straight = CameraConfig {
            kind,
            ..CameraConfig::default()
        };
        let turned = CameraConfig {
            yaw: psi,
            ..straight.clone()
        };
        let car = car_at(&t, 5.0);
        let objects = [
            object_at(ObjectKind::Box, &car, 1.2, 0.2, 0.3),
            object_at(ObjectKind::BotCar, &car, 2.5, -0.3, -0.2),
        ];
        // The car turned about the rig's centre (mount_x ahead of base_link).
        let centre = car.to_world(Vec2::new(straight.mount_x, 0.0));
        let yaw = car.yaw + psi;
        let back = Vec2::new(straight.mount_x, 0.0).rotate(yaw);
        let car_turned = Pose::new(centre.x - back.x, centre.y - back.y, yaw);
        let variants = CameraRenderer::variants(&[straight.clone(), turned], &[(&t, FloorColours::default())]);
        let a = render(&variants[1], &car, &objects);
        let b = render(&variants[0], &car_turned, &objects);
        assert!(a == b, "{kind:?}: the turned rig and the turned car see differently");
        // And the turn shows: the unturned rig on the unturned car sees otherwise.
        let c = render(&variants[0], &car, &objects);
        assert!(
            a.iter().zip(&c).filter(|(x, y)| x != y).count() * 10 > a.len(),
            "{kind:?}"
        );
        // The variants renderer without jitter is the plain renderer.
        assert_eq!(
            c,
            render(&CameraRenderer::new(&straight, &t), &car, &objects),
            "{kind:?}"
        );
    }
}

/// Writes raw renders of a fixed set of scenes to `$CAMERA_DUMP` (for comparing two
/// versions of the renderer byte by byte): `CAMERA_DUMP=/tmp/a.bin cargo test -p racer-sim
/// --release camera::tests::dump_raw -- --ignored`.
#[test]
#[ignore]
fn dump_raw() {
    let Ok(path) = std::env::var("CAMERA_DUMP") else {
        return;
    };
    let t = wide();
    let mut all = Vec::new();
    for kind in [CameraKind::Stereo, CameraKind::Front] {
        let cfg = CameraConfig {
            kind,
            ..CameraConfig::default()
        };
        let r = CameraRenderer::new(&cfg, &t);
        for k in 0..40 {
            let s = k as f64 * 0.77;
            let mut car = car_at(&t, s);
            car.yaw += 0.3 * ((k % 5) as f64 - 2.0);
            let objects: Vec<SceneObject> = (0..(k % 7))
                .map(|j| {
                    let kind = if j % 3 == 2 {
                        ObjectKind::BotCar
                    } else {
                        ObjectKind::Box
                    };
                    let left = 0.6 * (((j * 7 + k) % 5) as f64 - 2.0) / 2.0;
                    object_at(kind, &car, 0.5 + 0.45 * j as f64, left, 0.4 * (j + k) as f64)
                })
                .collect();
            all.extend(render(&r, &car, &objects));
        }
    }
    std::fs::write(&path, &all).expect("write dump");
}

/// Writes sample images to the temp dir for eyeballing: `cargo test -p racer-sim
/// --release camera::tests::dump_pngs -- --ignored`.
#[test]
#[ignore]
fn dump_pngs() {
    let t = wide();
    let dir = std::env::temp_dir();
    for kind in [CameraKind::Stereo, CameraKind::Front] {
        let cfg = CameraConfig {
            kind,
            ..CameraConfig::default()
        };
        let start = std::time::Instant::now();
        let r = CameraRenderer::new(&cfg, &t);
        eprintln!("{kind:?}: built in {:?}", start.elapsed());
        for s in [0.2, 6.0, 12.0] {
            let car = car_at(&t, s);
            let objects = [
                object_at(ObjectKind::Box, &car, 1.8, 0.25, 0.0),
                object_at(ObjectKind::Box, &car, 3.0, -0.3, 0.8),
                object_at(ObjectKind::BotCar, &car, 1.2, -0.25, 0.1),
            ];
            let img = render(&r, &car, &objects);
            let (w, h) = (cfg.width, cfg.height);
            let name = dir.join(format!("camera_{kind:?}_{s}.png"));
            let file = std::fs::File::create(&name).expect("create png");
            let (pw, colour, data) = match kind {
                // Left and right side by side.
                CameraKind::Stereo => {
                    let mut d = vec![0u8; 2 * w * h];
                    for row in 0..h {
                        for col in 0..w {
                            d[row * 2 * w + col] = img[row * w + col];
                            d[row * 2 * w + w + col] = img[w * h + row * w + col];
                        }
                    }
                    (2 * w, png::ColorType::Grayscale, d)
                }
                CameraKind::Front => (w, png::ColorType::Grayscale, img.clone()),
            };
            let mut enc = png::Encoder::new(std::io::BufWriter::new(file), pw as u32, h as u32);
            enc.set_color(colour);
            enc.set_depth(png::BitDepth::Eight);
            enc.write_header()
                .and_then(|mut wr| wr.write_image_data(&data))
                .expect("write png");
            eprintln!("wrote {}", name.display());
        }
    }
}
