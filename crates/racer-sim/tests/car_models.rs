//! The two car models on the project tracks: the scripted pure-pursuit driver's fastest
//! constant speed that still laps each track, on the kinematic car (it cannot slide) and on
//! the dynamic car (tyres with a grip limit: too fast and it slides off).

use racer_sim::car::CarModel;
use racer_sim::config::{CarConfig, EnvConfig};
use racer_sim::fastest_lapping_speed;
use racer_sim::EnvShared;

const TRACKS: [&str; 3] = ["reInvent2019_wide", "reInvent2019_track", "Vegas_track"];

fn config(track: &str, reverse: bool, model: CarModel) -> EnvConfig {
    EnvConfig {
        world_name: track.into(),
        reverse_dir: reverse,
        sensor: vec![],
        car: CarConfig {
            model,
            ..CarConfig::default()
        },
        ..EnvConfig::default()
    }
    .for_evaluation()
}

#[test]
fn the_dynamic_car_laps_no_faster_than_the_kinematic_car() {
    // 0.5, 0.75, ..., 4.0 m/s (the simapp's MAX_SPEED).
    let speeds: Vec<f64> = (0..=14).map(|i| 0.5 + 0.25 * i as f64).collect();
    let mut report = Vec::new();
    let mut strictly_slower = 0;
    for track in TRACKS {
        for reverse in [false, true] {
            let mut found = Vec::new();
            for model in [CarModel::Kinematic, CarModel::Dynamic] {
                let shared = EnvShared::new(&config(track, reverse, model)).unwrap();
                let best = fastest_lapping_speed(&shared, &speeds).unwrap();
                report.push(match best {
                    Some((v, lap)) => format!(
                        "{track} reverse={reverse} {}: {v:.2} m/s, lap {:.2} s",
                        model.name(),
                        lap.time
                    ),
                    None => format!("{track} reverse={reverse} {}: no lap", model.name()),
                });
                found.push(best.map(|(v, _)| v));
            }
            let (kinematic, dynamic) = (found[0], found[1]);
            let what = report[report.len() - 2..].join("; ");
            let dynamic = dynamic.unwrap_or_else(|| panic!("the dynamic car never laps: {what}"));
            // Faster than the paper's 0.6 m/s, no faster than a car that cannot slide.
            assert!(dynamic > 0.6, "{what}");
            assert!(kinematic.is_some_and(|k| dynamic <= k), "{what}");
            strictly_slower += usize::from(kinematic.is_some_and(|k| dynamic < k));
        }
    }
    println!("{}", report.join("\n"));
    // The grip limit must show somewhere, or the dynamic car is just the kinematic one.
    assert!(strictly_slower > 0, "{}", report.join("\n"));
}
