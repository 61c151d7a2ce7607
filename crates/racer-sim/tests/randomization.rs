//! Per-episode domain randomisation (`[randomization]`): off by default and then bit-for-bit
//! the simulator it was before; each option changes what it should and nothing else; the
//! same seed gives the same randomised episodes; bad values are errors naming the key.

use racer_sim::car::CarModel;
use racer_sim::config::{EnvConfig, RandomizationConfig, Sensor};
use racer_sim::scenario::RaceType;
use racer_sim::PurePursuit;
use racer_sim::VecEnv;
use racer_sim::{Actions, VectorEnv};
use racer_sim::{EnvShared, RacerEnv};
use rand::{Rng, SeedableRng};

/// FNV-1a over bytes: a fingerprint of a run's observations.
fn fnv(hash: &mut u64, bytes: &[u8]) {
    for &b in bytes {
        *hash ^= b as u64;
        *hash = hash.wrapping_mul(0x100_0000_01b3);
    }
}

/// Random discrete driving of 4 envs for `steps` steps: a fingerprint of every image, LiDAR
/// reading and reward, and the number of finished episodes.
fn fingerprint(cfg: &EnvConfig, threads: usize, steps: usize) -> (u64, usize) {
    let mut env = VecEnv::new(cfg, 4, 42, Some(threads)).unwrap();
    env.reset(42);
    let mut rng = rand_pcg::Pcg64::seed_from_u64(5);
    let mut hash = 0xcbf2_9ce4_8422_2325u64;
    let mut episodes = 0;
    for _ in 0..steps {
        let actions: Vec<i64> = (0..4).map(|_| rng.gen_range(0..5)).collect();
        let b = env.step(Actions::Discrete(&actions)).unwrap();
        fnv(&mut hash, &b.obs.u8_data);
        for v in &b.obs.f32_data {
            fnv(&mut hash, &v.to_le_bytes());
        }
        for r in &b.rewards {
            fnv(&mut hash, &r.to_le_bytes());
        }
        episodes += b.finished.len();
    }
    (hash, episodes)
}

/// Bots, obstacles and LiDAR noise: every RNG consumer the simulator had before
/// `[randomization]` existed.
fn busy_config() -> EnvConfig {
    let mut cfg = EnvConfig::default().with_race_type(RaceType::HeadToBot);
    cfg.number_of_obstacles = 3;
    cfg.lidar.noise_std = 0.01;
    cfg
}

#[test]
fn observations_are_frozen() {
    // Recorded before `[randomization]` was added: the default simulator must produce the
    // same observations, bit for bit.
    let (hash, episodes) = fingerprint(&busy_config(), 1, 150);
    println!("hash {hash:#018x}, {episodes} episodes");
    assert!(episodes > 0, "random driving must end some episodes");
    assert_eq!(hash, 0x4942_1776_36f5_59d3);
    // The front camera, the sector LiDAR and the dynamic car. Re-recorded when the front
    // camera became one grey channel (it was 3-channel RGB, hash 0x69f7_7d9c_aa80_9b5a).
    let mut front = busy_config();
    front.sensor = vec![Sensor::FrontFacingCamera, Sensor::SectorLidar];
    front.car.model = CarModel::Dynamic;
    let (hash, episodes) = fingerprint(&front, 2, 150);
    println!("hash {hash:#018x}, {episodes} episodes");
    assert!(episodes > 0, "random driving must end some episodes");
    // Re-recorded when the dynamic car was calibrated to the simapp (issue 28, item 1: μ,
    // the locked-drive moment, no speed lag) and the front camera became one grey channel
    // (item 5); the default kinematic car with stereo cameras above is unchanged.
    assert_eq!(hash, 0x2520_0b18_61bb_f5df);
}

#[test]
fn an_explicit_all_zero_table_is_the_default() {
    let text = "[randomization]\nvariants = 3\ncamera_height = 0.0\ncamera_pitch_deg = 0.0\n\
                camera_yaw_deg = 0.0\ncamera_hfov_deg = 0.0\nbrightness = 0.0\ncontrast = 0.0\n\
                pixel_noise = 0.0\nfloor_shade = 0.0\ntrack_width = 0.0\nlidar_noise = 0.0\n\
                lidar_dropout = 0.0\nspeed_lag = 0.0\nsteering_lag = 0.0\nspeed_noise = 0.0\n";
    let zero = EnvConfig::from_toml_str(text, "zero.toml").unwrap();
    assert_eq!(EnvConfig::default().randomization, RandomizationConfig::default());
    assert!(!zero.randomization.is_active() && !RandomizationConfig::default().is_active());
    let mut busy = busy_config();
    busy.randomization = zero.randomization;
    assert_eq!(fingerprint(&busy, 2, 150), fingerprint(&busy_config(), 1, 150));
}

/// The start of a lap with the pure-pursuit driver on the track file's outer lane (which no
/// option moves), past boxes in the inner lane for the LiDAR: every step's image, LiDAR
/// ranges, pose (bits), and the reward parameters' speed and track width.
struct Run {
    images: Vec<Vec<u8>>,
    lidar: Vec<Vec<f32>>,
    poses: Vec<[u64; 3]>,
    speeds: Vec<f64>,
    widths: Vec<f64>,
}

fn drive_config() -> EnvConfig {
    let mut cfg = EnvConfig::from_toml_str(r#"OBJECT_POSITIONS = ["0.08,1", "0.12,1"]"#, "boxes.toml").unwrap();
    cfg.randomize_obstacle_locations = false;
    cfg.for_evaluation()
}

fn drive(cfg: &EnvConfig, seed: u64, steps: usize) -> Run {
    let shared = EnvShared::new(cfg).unwrap();
    let mut env = RacerEnv::new(shared.clone(), seed, 0, 1);
    let spec = shared.obs_spec().clone();
    let (mut f, mut u) = (vec![0.0; spec.f32_len], vec![0u8; spec.u8_len]);
    env.reset(&mut f, &mut u);
    let driver = PurePursuit::new(0.8);
    let mut run = Run {
        images: vec![u.clone()],
        lidar: vec![f.clone()],
        poses: vec![],
        speeds: vec![],
        widths: vec![env.params().track_width],
    };
    for _ in 0..steps {
        let cmd = driver.command(env.car(), shared.car_params(), shared.track(false).outer_lane());
        let out = env.step(cmd, &mut f, &mut u).unwrap();
        let pose = env.car().pose;
        run.images.push(u.clone());
        run.lidar.push(f.clone());
        run.poses.push([pose.pos.x, pose.pos.y, pose.yaw].map(f64::to_bits));
        run.speeds.push(env.params().speed);
        run.widths.push(env.params().track_width);
        if out.status.is_done() {
            break;
        }
    }
    run
}

fn with(key: &str, value: f64) -> EnvConfig {
    let mut cfg = drive_config();
    let text = format!("[randomization]\n{key} = {value}");
    cfg.randomization = EnvConfig::from_toml_str(&text, "dr.toml").unwrap().randomization;
    cfg
}

#[test]
fn each_option_changes_what_it_should_and_nothing_else() {
    let base = drive(&drive_config(), 3, 40);
    assert!(
        base.poses.len() >= 30,
        "the drive must last: {} steps",
        base.poses.len()
    );
    let seen = base.lidar.iter().flatten().filter(|&&r| r < 1.0).count();
    assert!(seen > 100, "the LiDAR must see the boxes: {seen} returns");
    // (key, value, changes the image, changes the LiDAR, changes the motion)
    let cases = [
        ("camera_height", 0.02, true, false, false),
        ("camera_pitch_deg", 3.0, true, false, false),
        ("camera_yaw_deg", 3.0, true, false, false),
        ("camera_hfov_deg", 5.0, true, false, false),
        ("brightness", 30.0, true, false, false),
        ("contrast", 0.3, true, false, false),
        ("pixel_noise", 5.0, true, false, false),
        ("floor_shade", 0.3, true, false, false),
        // The boxes stand in the lanes, which move with the borders.
        ("track_width", 0.1, true, true, false),
        ("lidar_noise", 0.02, false, true, false),
        ("lidar_dropout", 0.2, false, true, false),
        ("speed_lag", 0.2, true, true, true),
        ("steering_lag", 0.2, true, true, true),
        ("speed_noise", 0.2, true, true, true),
    ];
    for (key, value, image, lidar, motion) in cases {
        let r = drive(&with(key, value), 3, 40);
        assert_eq!(r.images != base.images, image, "{key}: image");
        assert_eq!(r.lidar != base.lidar, lidar, "{key}: LiDAR");
        assert_eq!(r.poses != base.poses, motion, "{key}: motion");
        // What the car sees before it moves depends on no actuator.
        if motion {
            assert_eq!((&r.images[0], &r.lidar[0]), (&base.images[0], &base.lidar[0]), "{key}");
        }
        // The commanded speed is what the reward sees, noise or not.
        let n = r.speeds.len().min(base.speeds.len());
        assert_eq!(r.speeds[..n], base.speeds[..n], "{key}: params.speed");
        // (`track_width` is measured where the car is, so motion changes it too.)
        if !motion {
            assert_eq!(
                r.widths != base.widths,
                key == "track_width",
                "{key}: params.track_width"
            );
        }
    }
}

#[test]
fn lidar_dropout_reads_the_max_range_at_about_the_rate() {
    let base = drive(&drive_config(), 3, 40);
    let r = drive(&with("lidar_dropout", 0.3), 3, 40);
    let (mut returns, mut dropped) = (0usize, 0usize);
    for (a, b) in base.lidar.iter().flatten().zip(r.lidar.iter().flatten()) {
        if *a < 1.0 {
            returns += 1;
            if *b == 1.0 {
                dropped += 1;
            } else {
                assert_eq!(a, b, "a beam that is not dropped reads as before");
            }
        } else {
            assert_eq!(*b, 1.0, "a no-return stays a no-return");
        }
    }
    let rate = dropped as f64 / returns as f64;
    // Hundreds of returns: the rate's standard error is a few percent.
    assert!(returns > 200 && (rate - 0.3).abs() < 0.1, "{dropped} of {returns}");
}

#[test]
fn brightness_shifts_the_mean_pixel_by_the_drawn_offset() {
    let cfg = with("brightness", 40.0);
    let shared = EnvShared::new(&cfg).unwrap();
    let spec = shared.obs_spec().clone();
    let (mut f, mut u) = (vec![0.0; spec.f32_len], vec![0u8; spec.u8_len]);
    let mut plain = RacerEnv::new(EnvShared::new(&drive_config()).unwrap(), 1, 0, 1);
    plain.reset(&mut f, &mut u);
    let reference = u.clone();
    let mut env = RacerEnv::new(shared, 1, 0, 1);
    let mut offsets = Vec::new();
    for _ in 0..6 {
        env.reset(&mut f, &mut u);
        let b = env.randomization().brightness;
        assert!(b.abs() <= 40.0 && env.randomization().contrast == 1.0);
        // Pixels the offset cannot clamp.
        let (mut sum, mut n) = (0.0, 0);
        for (&a, &v) in reference.iter().zip(&u) {
            if (45..=210).contains(&a) {
                sum += v as f64 - a as f64;
                n += 1;
            }
        }
        let shift = sum / n as f64;
        assert!((shift - b).abs() < 0.51, "mean shift {shift} for an offset of {b}");
        offsets.push(b);
    }
    assert!(
        offsets.windows(2).all(|w| w[0] != w[1]),
        "a new offset every episode: {offsets:?}"
    );
}

#[test]
fn track_width_scale_moves_the_border_for_the_wheels_the_params_and_the_camera() {
    // (reInvent2019_wide's inner border crosses itself in its hairpin once the road is
    // about 14 % wider.)
    let cfg = with("track_width", 0.12);
    let shared = EnvShared::new(&cfg).unwrap();
    let file = shared.track(false);
    // A point 2 % of the half-width beyond the file's outer border, at a waypoint of the
    // start's straight.
    let k = 3;
    let (c, o) = (file.center().points()[k], file.outer_border().points()[k]);
    let beyond = c.lerp(o, 1.02);
    assert!(!file.on_road(beyond));
    let nominal = file.locate(c).track_width;
    let spec = shared.obs_spec().clone();
    let (mut f, mut u) = (vec![0.0; spec.f32_len], vec![0u8; spec.u8_len]);
    let mut env = RacerEnv::new(shared, 1, 0, 1);
    let mut seen = Vec::new();
    for _ in 0..24 {
        env.reset(&mut f, &mut u);
        let scale = env.randomization().track_width_scale;
        assert!((0.88..=1.12).contains(&scale), "{scale}");
        if (scale - 1.02).abs() > 0.005 {
            assert_eq!(env.track().on_road(beyond), scale > 1.02, "scale {scale}");
        }
        let width = env.params().track_width;
        assert!(
            (width / nominal - scale).abs() < 0.02,
            "track_width {width} at scale {scale}"
        );
        // Asphalt pixels (luma 72) in the rows of the left image that see the floor beyond
        // 0.5 m (nearer, the road fills the rows whatever its width).
        let road = u[30 * 160..60 * 160]
            .iter()
            .filter(|&&v| (60..=85).contains(&v))
            .count();
        seen.push((scale, road, env.track().on_road(beyond)));
    }
    assert!(seen.iter().any(|s| s.2) && seen.iter().any(|s| !s.2), "{seen:?}");
    for a in &seen {
        for b in &seen {
            if a.0 > b.0 + 0.03 {
                assert!(a.1 > b.1, "a wider road must look wider: {a:?} vs {b:?}");
            }
        }
    }
}

#[test]
fn the_same_seed_gives_the_same_randomised_episodes() {
    let text = "[randomization]\ncamera_height = 0.01\ncamera_pitch_deg = 2.0\ncamera_yaw_deg = 2.0\n\
                camera_hfov_deg = 3.0\nbrightness = 20.0\ncontrast = 0.2\npixel_noise = 4.0\n\
                floor_shade = 0.2\ntrack_width = 0.1\nlidar_noise = 0.01\nlidar_dropout = 0.05\n\
                speed_lag = 0.1\nsteering_lag = 0.05\nspeed_noise = 0.1\n";
    let mut cfg = busy_config();
    cfg.randomization = EnvConfig::from_toml_str(text, "all.toml").unwrap().randomization;
    let one = fingerprint(&cfg, 1, 150);
    assert!(one.1 > 0, "random driving must end some episodes");
    assert_eq!(one, fingerprint(&cfg, 2, 150));
    assert_ne!(one.0, fingerprint(&busy_config(), 1, 150).0);
    // Reseeding replays the episodes.
    let shared = EnvShared::new(&cfg).unwrap();
    let spec = shared.obs_spec().clone();
    let mut env = RacerEnv::new(shared, 9, 0, 1);
    let episodes = |env: &mut RacerEnv| {
        let (mut f, mut u) = (vec![0.0; spec.f32_len], vec![0u8; spec.u8_len]);
        (0..3)
            .map(|_| {
                env.reset(&mut f, &mut u);
                (*env.randomization(), u.clone(), f.clone())
            })
            .collect::<Vec<_>>()
    };
    let first = episodes(&mut env);
    env.seed(9);
    assert_eq!(episodes(&mut env), first);
    assert_ne!(first[0], first[1]);
}

#[test]
fn bad_values_name_the_key() {
    let cases = [
        (
            "[randomization]\ncamera_pitch_deg = -1.0",
            "randomization.camera_pitch_deg",
        ),
        ("[randomization]\ncamera_height = nan", "randomization.camera_height"),
        ("[randomization]\ncamera_height = 0.2", "randomization.camera_height"),
        ("[randomization]\ncamera_yaw_deg = inf", "randomization.camera_yaw_deg"),
        (
            "[randomization]\ncamera_hfov_deg = 25.0",
            "randomization.camera_hfov_deg",
        ),
        ("[randomization]\nbrightness = 300.0", "randomization.brightness"),
        ("[randomization]\ncontrast = 1.0", "randomization.contrast"),
        ("[randomization]\npixel_noise = -2.0", "randomization.pixel_noise"),
        ("[randomization]\nfloor_shade = 2.0", "randomization.floor_shade"),
        ("[randomization]\ntrack_width = 0.6", "randomization.track_width"),
        ("[randomization]\nlidar_noise = -0.1", "randomization.lidar_noise"),
        ("[randomization]\nlidar_dropout = 1.5", "randomization.lidar_dropout"),
        ("[randomization]\nspeed_lag = -inf", "randomization.speed_lag"),
        ("[randomization]\nsteering_lag = 2.0", "randomization.steering_lag"),
        ("[randomization]\nspeed_noise = 0.9", "randomization.speed_noise"),
        ("[randomization]\nvariants = 0", "randomization.variants"),
        ("[randomization]\nvariants = 33", "randomization.variants"),
        ("[randomization]\nvariants = -1", "variants"),
        ("[randomization]\nbrightness = \"high\"", "brightness"),
        ("[randomization]\ngamma = 0.1", "gamma"),
        // The jitter must keep the camera valid: 60° of pitch + 20° + half the vertical FOV
        // looks past straight down.
        (
            "[camera]\npitch_deg = 60.0\n[randomization]\ncamera_pitch_deg = 20.0",
            "randomization.camera_pitch_deg",
        ),
        (
            "[camera]\nhfov = 0.3\n[randomization]\ncamera_hfov_deg = 20.0",
            "randomization.camera_hfov_deg",
        ),
    ];
    for (text, field) in cases {
        let e = EnvConfig::from_toml_str(text, "bad.toml").unwrap_err().to_string();
        assert!(e.contains("bad.toml") && e.contains(field), "{text}: {e}");
    }
    // Without a camera, the camera's extremes do not matter.
    let text = "sensor = [\"LIDAR\"]\n[camera]\npitch_deg = 60.0\n[randomization]\ncamera_pitch_deg = 20.0";
    EnvConfig::from_toml_str(text, "lidar.toml").unwrap();
}

#[test]
fn a_road_width_the_track_cannot_take_is_an_error() {
    // Round tracks 0.31 m and 0.6 m wide: the first cannot be narrowed at all (0.3 m is
    // the minimum), the second by 30 %.
    let round = |half_width: f64| -> std::path::PathBuf {
        let rows: Vec<String> = (0..=40)
            .map(|k| {
                let a = std::f64::consts::TAU * (k % 40) as f64 / 40.0;
                let (s, c) = a.sin_cos();
                let (i, o) = (3.0 - half_width, 3.0 + half_width);
                format!("{},{},{},{},{},{}", 3.0 * c, 3.0 * s, i * c, i * s, o * c, o * s)
            })
            .collect();
        let name = format!("racer-round-{}-{half_width}.csv", std::process::id());
        let path = std::env::temp_dir().join(name);
        std::fs::write(&path, rows.join("\n")).unwrap();
        path
    };
    let (narrow, wide) = (round(0.155), round(0.3));
    let mut cfg = with("track_width", 0.3);
    cfg.world_name = narrow.display().to_string();
    let e = EnvShared::new(&cfg).err().map(|e| e.to_string());
    cfg.world_name = wide.display().to_string();
    let ok = EnvShared::new(&cfg).map(|_| ());
    std::fs::remove_file(&narrow).unwrap();
    std::fs::remove_file(&wide).unwrap();
    let e = e.expect("too narrow");
    assert!(e.contains("randomization.track_width") && e.contains("wide"), "{e}");
    ok.unwrap();
    // Widening reInvent2019_wide's hairpin folds its inner border beyond about 1.14×: the
    // widening is clamped there instead of refused.
    let clamp = EnvShared::new(&with("track_width", 0.3))
        .unwrap()
        .track_width_clamp()
        .expect("too wide");
    assert!((1.13..1.15).contains(&clamp.limit), "{clamp:?}");
    assert!(clamp.to_string().contains("up to 1.14"), "{clamp}");
}

#[test]
fn the_shipped_config_builds_on_the_project_tracks() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/randomization.toml");
    let cfg = EnvConfig::from_toml_file(&path).unwrap();
    assert!(cfg.randomization.is_active());
    for track in ["reInvent2019_wide", "reInvent2019_track", "Vegas_track"] {
        let cfg = EnvConfig {
            world_name: track.into(),
            ..cfg.clone()
        };
        EnvShared::new(&cfg).unwrap_or_else(|e| panic!("{track}: {e}"));
    }
}

#[test]
fn the_shipped_config_builds_on_held_out_tracks_that_cannot_take_its_widening() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs");
    let full = EnvConfig::from_toml_file(&dir.join("randomization.toml")).unwrap();
    assert!(full.randomization.track_width > 0.0);
    // The fixed-width table (kept to reproduce the rows docs/results.md marks *) is the
    // shipped one without the road width.
    let fixed = EnvConfig::from_toml_file(&dir.join("randomization_fixed_width.toml")).unwrap();
    let mut same = fixed.randomization.clone();
    same.track_width = full.randomization.track_width;
    assert_eq!(
        (fixed.randomization.track_width, same),
        (0.0, full.randomization.clone())
    );
    // The held-out tracks of configs/generalization.toml whose borders fold at 4 % wider
    // roads: they used to refuse the config (the evaluation could not be built).
    for track in ["LGSWide", "2022_july_open", "dubai_open"] {
        let cfg = EnvConfig {
            world_name: track.into(),
            ..full.clone()
        };
        let shared = EnvShared::new(&cfg).unwrap_or_else(|e| panic!("{track}: {e}"));
        let clamp = shared
            .track_width_clamp()
            .unwrap_or_else(|| panic!("{track} is clamped"));
        assert!(clamp.limit >= 1.0 && clamp.limit < clamp.asked, "{track}: {clamp:?}");
    }
}

#[test]
fn track_width_is_clamped_per_track_where_the_borders_would_fold() {
    // red_star_open's borders fold past about 1.003× wide: ±4 % used to refuse the config.
    let mut cfg = with("track_width", 0.04);
    cfg.world_name = "red_star_open".into();
    let shared = EnvShared::new(&cfg).expect("a clamped width builds");
    let clamp = shared.track_width_clamp().expect("the widening is clamped");
    assert!(clamp.asked > 1.0 && clamp.asked <= 1.04, "{clamp:?}");
    assert!((1.0..clamp.asked).contains(&clamp.limit), "{clamp:?}");
    assert!(shared.track(false).with_width_scale(clamp.limit).is_ok());
    let message = clamp.to_string();
    assert!(message.contains("randomization.track_width") && message.contains(&format!("{:.3}", clamp.limit)));
    // No episode drives a road wider than the limit; narrower ones keep their draw.
    let spec = shared.obs_spec().clone();
    let (mut f, mut u) = (vec![0.0; spec.f32_len], vec![0u8; spec.u8_len]);
    let mut env = RacerEnv::new(shared, 1, 0, 1);
    let mut scales = Vec::new();
    for _ in 0..24 {
        env.reset(&mut f, &mut u);
        scales.push(env.randomization().track_width_scale);
    }
    assert!(scales.iter().all(|&s| (0.96..=clamp.limit).contains(&s)), "{scales:?}");
    assert!(scales.iter().any(|&s| s < 0.99), "the narrowing is kept: {scales:?}");
    // A track that takes the widening is not clamped.
    let wide = EnvShared::new(&with("track_width", 0.04)).unwrap();
    assert_eq!(wide.track_width_clamp(), None);
}
