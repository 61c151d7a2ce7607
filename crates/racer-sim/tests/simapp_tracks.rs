//! The track loader's limits against the real DeepRacer tracks: every `.npy` of the simapp's
//! `routes` directory must load (`MAX_COORDINATE`, `MIN_TRACK_WIDTH` and `MAX_ROWS` are
//! chosen so that they do). The directory is not part of the repository: set
//! `RACER_SIMAPP_TRACKS`, or keep the workspace next to `shared/tracks/simapp`; without
//! either the test says so and passes.

use racer_sim::track::{LoadOptions, Track, MAX_COORDINATE, MAX_ROWS, MIN_TRACK_WIDTH};
use std::path::PathBuf;

/// Simapp files that are not loops (the straight test strip), rejected as such.
const NOT_LOOPS: &[&str] = &["Straight_track"];

fn simapp_dir() -> Option<PathBuf> {
    let dir = match std::env::var_os("RACER_SIMAPP_TRACKS") {
        Some(d) => PathBuf::from(d),
        None => PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/tracks/simapp"),
    };
    dir.is_dir().then_some(dir)
}

#[test]
fn every_simapp_track_loads_within_the_limits() {
    let Some(dir) = simapp_dir() else {
        eprintln!("simapp tracks not found (set RACER_SIMAPP_TRACKS); skipped");
        return;
    };
    let mut paths: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "npy"))
        .collect();
    paths.sort();
    assert!(!paths.is_empty(), "no .npy files in {}", dir.display());
    let (mut max_abs, mut min_gap, mut max_rows) = (0.0f64, f64::INFINITY, 0usize);
    for path in &paths {
        let stem = path.file_stem().unwrap().to_string_lossy().into_owned();
        // The raw values, so the non-loops are measured too.
        let bytes = std::fs::read(path).unwrap();
        let npy = npyz::NpyFile::new(&bytes[..]).unwrap();
        let rows = npy.shape()[0] as usize;
        let values: Vec<f64> = npy.into_vec().unwrap();
        let file_max = values.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        assert!(file_max <= MAX_COORDINATE, "{stem}: |coordinate| {file_max}");
        assert!(rows <= MAX_ROWS, "{stem}: {rows} rows");
        max_abs = max_abs.max(file_max);
        max_rows = max_rows.max(rows);
        match Track::from_path(path, LoadOptions::default()) {
            Ok(t) => {
                assert!(!NOT_LOOPS.contains(&stem.as_str()), "{stem} loaded");
                // The narrowest gap between the borders, as the loader measures it.
                let (inner, outer) = (t.inner_border(), t.outer_border());
                let gap = (0..inner.points().len())
                    .map(|k| {
                        let a = outer.project(inner.points()[k]).dist;
                        let b = inner.project(outer.points()[k]).dist;
                        a.min(b)
                    })
                    .fold(f64::INFINITY, f64::min);
                assert!(gap >= MIN_TRACK_WIDTH, "{stem}: {gap}");
                min_gap = min_gap.min(gap);
            }
            Err(e) => {
                let e = e.to_string();
                assert!(
                    NOT_LOOPS.contains(&stem.as_str()) && e.contains("not a closed loop"),
                    "{stem}: {e}"
                );
            }
        }
    }
    eprintln!(
        "{} simapp tracks: max |coordinate| {max_abs:.3} m, narrowest road {min_gap:.4} m, most rows {max_rows}",
        paths.len()
    );
}
