//! Every simapp track shipped in the binary (`crates/racer-sim/tracks/`, provenance in
//! `tracks/SOURCES.md`) against the loader's limits: each loop loads in both directions
//! within `MAX_COORDINATE`, `MIN_TRACK_WIDTH` and `MAX_ROWS` (chosen so that they do), and
//! the one open file, `Straight_track`, is refused with an error that says what it is.

use racer_sim::track::{
    builtin_track_is_open, builtin_track_names, builtin_track_rows, LoadOptions, Track, TrackError, MAX_COORDINATE,
    MAX_ROWS, MIN_TRACK_WIDTH,
};
use std::collections::HashSet;

/// The simapp's `bundle/routes` holds 127 `.npy` files; all are built in.
const SHIPPED: usize = 127;

#[test]
fn names_are_the_127_simapp_tracks_project_tracks_first() {
    let names = builtin_track_names();
    assert_eq!(names.len(), SHIPPED, "{names:?}");
    assert_eq!(&names[..3], ["reInvent2019_wide", "reInvent2019_track", "Vegas_track"]);
    let unique: HashSet<&str> = names.iter().copied().collect();
    assert_eq!(unique.len(), names.len(), "duplicate names");
    // After the project tracks: sorted case-insensitively, a stable order.
    let rest: Vec<String> = names[3..].iter().map(|n| n.to_ascii_lowercase()).collect();
    assert!(rest.windows(2).all(|w| w[0] <= w[1]), "{rest:?}");
    for n in [
        "2022_reinvent_champ_ccw",
        "penbay_pro",
        "Straight_track",
        "reInvent2019_wide_mirrored",
    ] {
        assert!(unique.contains(n), "{n}");
    }
    assert_eq!(builtin_track_names(), names, "the same order every call");
}

/// What one track's checks measured.
struct Checked {
    name: &'static str,
    max_abs: f64,
    rows: usize,
    /// The narrowest gap between the borders over both directions; `None` for an open track.
    gap: Option<f64>,
    length: f64,
}

/// Loads one built-in track both ways (and unsanitized where that differs) and checks it.
fn check(name: &'static str) -> Checked {
    let rows = builtin_track_rows(name).unwrap();
    let max_abs = rows.iter().flatten().fold(0.0f64, |m, v| m.max(v.abs()));
    assert!(max_abs <= MAX_COORDINATE, "{name}: |coordinate| {max_abs}");
    assert!(rows.len() <= MAX_ROWS, "{name}: {} rows", rows.len());
    let mut out = Checked {
        name,
        max_abs,
        rows: rows.len(),
        gap: None,
        length: 0.0,
    };
    if name == "Straight_track" {
        assert!(builtin_track_is_open(name));
        return out;
    }
    assert!(!builtin_track_is_open(name), "{name}");
    let t = Track::builtin(name, LoadOptions::default()).unwrap_or_else(|e| panic!("{name}: {e}"));
    assert_eq!(t.name(), name);
    assert_eq!(t.file_rows(), rows.len(), "{name}");
    let r = t.reversed();
    assert_ne!(t.is_ccw(), r.is_ccw(), "{name}: reversing flips the direction");
    assert!((t.length() - r.length()).abs() < 1e-9, "{name}");
    let mut gap = f64::INFINITY;
    for (dir, t) in [("forward", &t), ("reversed", &r)] {
        // The narrowest gap between the borders, as the loader measures it.
        let (inner, outer) = (t.inner_border(), t.outer_border());
        let g = (0..inner.points().len())
            .map(|k| {
                let a = outer.project(inner.points()[k]).dist;
                let b = inner.project(outer.points()[k]).dist;
                a.min(b)
            })
            .fold(f64::INFINITY, f64::min);
        assert!(g >= MIN_TRACK_WIDTH, "{name} {dir}: {g}");
        gap = gap.min(g);
        assert!(
            t.on_road(t.center().point_at(0.0)),
            "{name} {dir}: the start is on the road"
        );
    }
    // Where the file repeats a centre point, it also loads unsanitized (older simapps'
    // waypoint indices), one waypoint per row.
    let dups = rows.windows(2).filter(|w| w[0][..2] == w[1][..2]).count();
    if dups > 0 {
        let raw = Track::builtin(
            name,
            LoadOptions {
                sanitize_waypoints: false,
            },
        )
        .unwrap();
        assert_eq!(raw.waypoints().len(), rows.len(), "{name}");
        assert_eq!(t.waypoints().len(), rows.len() - dups, "{name}");
        assert!((raw.length() - t.length()).abs() < 1e-9, "{name}");
    }
    out.gap = Some(gap);
    out.length = t.length();
    out
}

#[test]
fn every_loop_loads_in_both_directions_within_the_limits() {
    let t0 = std::time::Instant::now();
    let names = builtin_track_names();
    // Loading builds lookup grids (tens of ms a track and direction): use every core.
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get()).min(8);
    let mut all: Vec<Checked> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..threads)
            .map(|k| {
                let names = &names;
                s.spawn(move || {
                    names
                        .iter()
                        .skip(k)
                        .step_by(threads)
                        .map(|n| check(n))
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        handles.into_iter().flat_map(|h| h.join().unwrap()).collect()
    });
    all.sort_by_key(|c| c.name);
    assert_eq!(all.len(), SHIPPED);
    let loops: Vec<&Checked> = all.iter().filter(|c| c.gap.is_some()).collect();
    assert_eq!(loops.len(), SHIPPED - 1, "every track but Straight_track is a loop");
    let shortest = loops.iter().min_by(|a, b| a.length.total_cmp(&b.length)).unwrap();
    let longest = loops.iter().max_by(|a, b| a.length.total_cmp(&b.length)).unwrap();
    let max_abs = all.iter().map(|c| c.max_abs).fold(0.0, f64::max);
    let max_rows = all.iter().map(|c| c.rows).max().unwrap();
    let min_gap = loops.iter().filter_map(|c| c.gap).fold(f64::INFINITY, f64::min);
    // tracks/SOURCES.md: lengths from 16.6 m (reInvent2019_wide and its _ccw/_cw) to 89.2 m
    // (penbay_pro); coordinates within ±20.1 m; at most 401 rows; narrowest road 0.596 m.
    assert!(
        shortest.name.starts_with("reInvent2019_wide") && (shortest.length - 16.6).abs() < 0.05,
        "{} {}",
        shortest.name,
        shortest.length
    );
    assert!(
        longest.name == "penbay_pro" && (longest.length - 89.2).abs() < 0.05,
        "{} {}",
        longest.name,
        longest.length
    );
    assert!(max_abs < 20.1 && max_rows <= 401, "{max_abs} {max_rows}");
    assert!((min_gap - 0.596).abs() < 0.001, "{min_gap}");
    eprintln!(
        "{SHIPPED} built-in tracks ({} loops, both directions) on {threads} threads in {:.2?}: max |coordinate| \
         {max_abs:.3} m, narrowest road {min_gap:.4} m, most rows {max_rows}, shortest {} {:.3} m, longest {} {:.3} m",
        loops.len(),
        t0.elapsed(),
        shortest.name,
        shortest.length,
        longest.name,
        longest.length
    );
}

#[test]
fn straight_track_is_refused_as_an_open_drag_strip() {
    let rows = builtin_track_rows("Straight_track").unwrap();
    assert_eq!(rows.len(), 22, "tracks/SOURCES.md: 22 rows");
    for opts in [
        LoadOptions::default(),
        LoadOptions {
            sanitize_waypoints: false,
        },
    ] {
        let err = Track::builtin("Straight_track", opts).unwrap_err();
        assert!(
            matches!(&err, TrackError::OpenTrack { name, waypoints: 22, length } if name == "Straight_track" && (length - 5.71).abs() < 0.01),
            "{err:?}"
        );
        let msg = err.to_string();
        for part in [
            "Straight_track",
            "open drag strip",
            "not a closed loop",
            "lap races",
            "not supported",
        ] {
            assert!(msg.contains(part), "{part:?} missing from: {msg}");
        }
    }
    // `resolve` (what `world_name` goes through) gives the same error.
    let msg = Track::resolve("Straight_track", LoadOptions::default())
        .unwrap_err()
        .to_string();
    assert!(msg.contains("open drag strip"), "{msg}");
    assert!(!builtin_track_is_open("no_such_track"));
}
